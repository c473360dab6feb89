"""The notebook API, ``import gearcm``: the same behaviour, files and history as the CLI."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

import gearcm
from gearcm.pipelines.cli import app
from gearcm.pipelines.formats.mcap import read_recording
from gearcm.pipelines.formats.tables import read_features
from gearcm.pipelines.history import open_history, runs, trend


@pytest.fixture
def tiny(tmp_path, tiny_run_toml):
    """The tiny run of tests/conftest.py, as a config file of this test."""
    path = tmp_path / "tiny.toml"
    path.write_text(tiny_run_toml)
    return path


def test_the_public_names_are_documented_and_load():
    assert set(gearcm.__all__) == set(gearcm._API) | {"__version__"}
    for name in gearcm._API:
        value = getattr(gearcm, name)
        assert (value.__doc__ or "").strip(), f"gearcm.{name} has no docstring"
    with pytest.raises(AttributeError, match="no attribute 'simulate_dataset'"):
        gearcm.simulate_dataset  # noqa: B018


def test_import_gearcm_loads_no_pipeline():
    code = "import sys, gearcm; print(sorted(m for m in sys.modules if m.startswith('gearcm.') or m == 'pandas'))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


@pytest.mark.slow
def test_run_records_the_history_as_the_cli_does(tiny, tmp_path):
    outcome = gearcm.run(tiny, out=tmp_path / "api")
    assert outcome.ran == ["simulate", "features", "evaluate"]
    assert outcome.history_run == 1 and outcome.history_db.endswith("history.sqlite")
    again = gearcm.run(tiny, out=tmp_path / "api")
    assert again.ran == [] and again.history_run is None  # nothing new evaluated, nothing recorded
    changed = gearcm.run(tiny, out=tmp_path / "api", overrides=["detect.seed=1"])
    assert changed.ran == ["evaluate"] and changed.history_run == 2

    result = CliRunner().invoke(app, ["run", str(tiny), "--out", str(tmp_path / "cli")])
    assert result.exit_code == 0, result.output
    with (
        open_history(tmp_path / "api" / "history.sqlite") as api,
        open_history(tmp_path / "cli" / "history.sqlite") as cli,
    ):
        api_runs, cli_runs = runs(api), runs(cli)
        assert len(api_runs) == 2 and len(cli_runs) == 1
        columns = ["config_name", "config_hash", "dataset_hash", "features_hash", "code_version", "n_metrics"]
        assert api_runs.iloc[0][columns].to_dict() == cli_runs.iloc[0][columns].to_dict()
        api_auc = trend(api, metric="roc_auc").query("run_id == 1")["value"].to_numpy()
        cli_auc = trend(cli, metric="roc_auc")["value"].to_numpy()
        np.testing.assert_array_equal(api_auc, cli_auc)
        assert np.all(np.isfinite(api_auc)) and api_auc.size > 0


@pytest.mark.slow
def test_one_recording_and_its_features_are_the_stages(tiny, tmp_path):
    """simulate_recording gives the samples `gearcm run` stores; WindowFeatures on them gives
    the features table's rows."""
    outcome = gearcm.run(tiny, out=tmp_path / "run", record="never")
    config, _ = gearcm.load_config(tiny)
    job, record = gearcm.simulate_recording(config, "second-sev16-steady-r0-cracked")
    stored = read_recording(outcome.out / "dataset" / f"{job.recording_id}.mcap")
    for name, samples in record.channels.items():
        np.testing.assert_array_equal(stored.signals[name].samples, samples)
    assert stored.signals["acceleration"].sample_rate == record.sample_rate

    calculator = gearcm.WindowFeatures(
        config.features.params(), record.sample_rate, job.physical.shaft_frequency, job.physical.teeth_driving
    )
    table = calculator.table(record.channels["acceleration"], record.channels["shaft_angle"])
    frame, _ = read_features(outcome.out / "features" / "features.parquet")
    rows = frame[frame["recording_id"] == job.recording_id].reset_index(drop=True)
    features = [c for c in table.columns if c not in ("window", "start_sample")]
    assert features and set(features) <= set(frame.columns)
    np.testing.assert_array_equal(rows["start_sample"].to_numpy(), table["start_sample"].to_numpy())
    np.testing.assert_array_equal(rows[features].to_numpy(), table[features].to_numpy())

    with pytest.raises(gearcm.ConfigError, match="recording_id: 'nope'") as error:
        gearcm.simulate_recording(config, "nope")
    assert error.value.field == "recording_id"


def test_config_errors_carry_their_field(tiny):
    with pytest.raises(gearcm.ConfigError, match="detect.false_alarm_rate") as error:
        gearcm.load_config(tiny, overrides=["detect.false_alarm_rate=2"])
    assert error.value.field == "detect.false_alarm_rate" and error.value.exit_code == 2
