"""The features stage: MCAP dataset in, Parquet features out."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from gearcm.detect.features import feature_columns
from gearcm.pipelines.cli import app
from gearcm.pipelines.common import section_hash, sha256_file
from gearcm.pipelines.config import load_config, parse_config, resolved
from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.formats.tables import read_features
from gearcm.pipelines.stages.features import extract_features
from gearcm.pipelines.stages.simulate import simulate_dataset

runner = CliRunner()

CONFIG = """
[run]
name = "features-test"
seed = 3

[simulate]
revolutions = 8
transient_revolutions = 1

[simulate.scenarios]
severities_percent = [16.0]
wind = ["steady"]

[simulate.scenarios.internal_settings]
first = [0.01, 0.004, 0.002]

[simulate.sensor]
sample_rate = 40000.0

[features.windows]
delay_revolutions = 2
extra_samples = 400
levels = 4
overlap = 0.5
"""


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("features")
    path = root / "run.toml"
    path.write_text(CONFIG)
    config, raw = load_config(path)
    simulate_dataset(config, raw, root / "dataset", jobs=1)
    return path, root / "dataset"


def test_one_row_per_window_with_labels_and_provenance(dataset, tmp_path: Path):
    config_path, data = dataset
    config, _ = load_config(config_path)
    target = extract_features(data, config.features, tmp_path, jobs=2)
    frame, provenance = read_features(target)
    # 7 kept revolutions at 40 kHz and 197.8 Hz ... windows of 2 revolutions + 400 samples.
    fs, shaft = 40000.0, frame["shaft_frequency"].iloc[0]
    n_kept = frame["label.recording_id"].nunique()
    assert n_kept == 2
    delay = round(2 * fs / shaft)
    assert (frame["delay_samples"] == delay).all() and (frame["n_samples"] == delay + 400).all()
    hop = round((delay + 400) * 0.5)
    per_recording = frame.groupby("recording_id")["start_sample"].apply(list)
    for starts in per_recording:
        assert starts == list(range(0, hop * len(starts), hop))
    assert set(frame["label.health"]) == {"healthy", "cracked"}
    assert set(frame["param.damping_ratio"]) == {0.05}
    columns = feature_columns(frame)
    methods = {c.split(".")[0] for c in columns}
    assert methods == {"mrdmd", "wavelet", "fourier", "gcm", "emd"}
    for level in ("1", "2", "3", "4"):
        assert f"mrdmd.{level}.energy" in columns and f"wavelet.{level}.damage_index" in columns
    assert "mrdmd.residual.energy" in columns and "wavelet.approx.energy" in columns
    assert all(len(c.split(".")) == 3 for c in columns)
    # The levels of a decomposition share the window's energy.
    shares = frame[[f"wavelet.{lv}.energy_share" for lv in ("1", "2", "3", "4", "approx")]].sum(axis=1)
    np.testing.assert_allclose(shares, 1.0, rtol=1e-9)
    assert provenance["gearcm.dataset_manifest_sha256"] == sha256_file(data / "manifest.json")
    assert provenance["gearcm.features_config_hash"] == section_hash(resolved(config)["features"])
    assert json.loads(provenance["gearcm.features_config"])["windows"]["levels"] == 4


def test_crack_raises_the_once_per_revolution_index(dataset, tmp_path: Path):
    """A 16 % crack acts once per revolution: the wavelet level that holds the mesh band
    changes more with shaft angle in the cracked recording than in the healthy one."""
    config_path, data = dataset
    config, _ = load_config(config_path)
    frame, _ = read_features(extract_features(data, config.features, tmp_path, jobs=1))
    by_health = frame.groupby("label.health")
    index = by_health[[f"wavelet.{lv}.damage_index" for lv in ("1", "2", "3", "4")]].mean()
    assert (index.loc["cracked"] > index.loc["healthy"]).any()


def test_components_are_saved_on_request(dataset, tmp_path: Path):
    config_path, data = dataset
    config, _ = load_config(config_path)
    section = config.features.model_copy(update={"save_components": True, "methods": ["wavelet"]})
    extract_features(data, section, tmp_path, jobs=1)
    saved = np.load(tmp_path / "components" / "first-sev16-steady-r0-cracked.npz")
    frame, _ = read_features(tmp_path / "features.parquet")
    n_windows = int((frame["recording_id"] == "first-sev16-steady-r0-cracked").sum())
    assert saved["wavelet"].shape[:2] == (n_windows, 5)  # 4 levels + approximation
    assert saved["wavelet"].shape[2] == frame["n_samples"].iloc[0]


def test_levels_too_deep_for_the_window_name_the_field(dataset, tmp_path: Path):
    config_path, data = dataset
    deep = parse_config({"features": {"windows": {"delay_revolutions": 2, "extra_samples": 400, "levels": 12}}})
    with pytest.raises(ConfigError, match="features.windows.levels"):
        extract_features(data, deep.features, tmp_path, jobs=1)


def test_recordings_shorter_than_a_window_are_refused(dataset, tmp_path: Path):
    _, data = dataset
    long = parse_config({})  # Table 5 windows: 15 revolutions + 15,000 samples > 7 revolutions
    with pytest.raises(DataError, match="shorter than one window"):
        extract_features(data, long.features, tmp_path, jobs=1)


def test_a_modified_recording_is_refused(dataset, tmp_path: Path):
    config_path, data = dataset
    copy = tmp_path / "copy"
    copy.mkdir()
    for item in data.iterdir():
        (copy / item.name).write_bytes(item.read_bytes())
    victim = next(copy.glob("*.mcap"))
    blob = bytearray(victim.read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    victim.write_bytes(bytes(blob))
    config, _ = load_config(config_path)
    with pytest.raises(DataError, match="SHA-256"):
        extract_features(copy, config.features, tmp_path / "out", jobs=1)


def test_features_command(dataset, tmp_path: Path):
    config_path, data = dataset
    result = runner.invoke(
        app, ["features", str(data), "--config", str(config_path), "--out", str(tmp_path), "--jobs", "1"]
    )
    assert result.exit_code == 0, result.output
    assert "windows x" in result.output
    missing = runner.invoke(app, ["features", str(tmp_path / "nothing"), "--out", str(tmp_path / "o")])
    assert missing.exit_code == 1 and "manifest.json" in missing.output and "Traceback" not in missing.output


def test_recordings_of_one_window_size_share_one_calculator(dataset, tmp_path: Path):
    """The wavelet plan is per window size: a worker builds it once, not once per recording,
    and the features are the same as with a calculator per recording."""
    from gearcm.pipelines.stages import features as stage

    config_path, data = dataset
    config, _ = load_config(config_path)
    stage._calculator.cache_clear()
    extract_features(data, config.features, tmp_path / "shared", jobs=1)
    info = stage._calculator.cache_info()
    frame, _ = read_features(tmp_path / "shared" / "features.parquet")
    n_recordings = frame["recording_id"].nunique()
    assert n_recordings == 2 and info.misses == 1 and info.hits == n_recordings - 1

    # the same rows when every recording gets a calculator of its own
    own = []
    for item in stage.dataset_inputs(data, stage.read_manifest(data)[0]):
        stage._calculator.cache_clear()  # a calculator of its own
        own.extend(stage.recording_features(item, config.features, None))
    rows = {(r["recording_id"], r["window"]): r for r in own}
    for record in frame.to_dict("records"):
        expected = rows[(record["recording_id"], record["window"])]
        for column in feature_columns(frame):
            np.testing.assert_equal(record[column], expected[column])
