"""Operating conditions through the CLI: --condition / [detect] condition on train, apply and evaluate,
the outside_training column and the reports' Extrapolation flag."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from gearcm.pipelines.cli import app
from gearcm.pipelines.config.loader import resolved
from gearcm.pipelines.config.schema import Config

#: the load of each internal setting: constant within every physical recording
LOAD = {"first": "0", "second": "20", "third": "40"}


@pytest.fixture()
def table(tmp_path, synthetic_frame, write_table):
    frame = synthetic_frame(windows=4)  # 24 healthy windows per load: enough to calibrate at 5 % false alarms
    frame["label.load_percent"] = frame["label.internal_setting"].map(LOAD)
    return write_table(tmp_path / "features.parquet", frame), frame


def config(tmp_path, body: str = ""):
    path = tmp_path / "run.toml"
    path.write_text('[detect]\ndetectors = ["mahalanobis"]\nfeature_sets = ["wavelet"]\nn_boot = 0\n' + body)
    return path


def run(*args):
    result = CliRunner().invoke(app, [str(a) for a in args], env={"COLUMNS": "300"})  # the table unfolded
    return result, " ".join(result.output.split())


def test_train_with_a_condition_and_apply_beyond_its_range(tmp_path, table):
    path, frame = table
    model = tmp_path / "m.skops"
    args = ("detect", "train", path, "-c", config(tmp_path), "-o", model, "--detector", "mahalanobis")
    result, out = run(*args, "--condition", "load_percent", "--where", "load_percent <= 20")
    assert result.exit_code == 0, out
    assert "baseline over load_percent (trained 0-20)" in out
    result, _ = run("detect", "apply", model, path, "--json")
    assert result.exit_code == 0
    rows = json.loads(result.stdout)
    load = dict(zip(frame["recording_id"], frame["label.load_percent"], strict=True))
    for row in rows:
        expected = "load_percent 40 above the trained 0-20" if load[row["recording_id"]] == "40" else ""
        assert row["outside_training"] == expected, row["recording_id"]
    result, out = run("detect", "apply", model, path)
    assert result.exit_code == 0
    assert "outside training" in out and "! load_percent 40 above the trained 0-20" in out
    assert "! 12 recording(s) lie outside the conditions the model was trained on" in out
    # within the trained range nothing is marked
    result, out = run("detect", "apply", model, path, "--where", "load_percent < 40")
    assert result.exit_code == 0 and "outside training" not in out


def test_the_config_condition_and_the_option_that_overrides_it(tmp_path, table):
    path, _ = table
    model = tmp_path / "m.skops"
    args = ("detect", "train", path, "-o", model, "--detector", "mahalanobis")
    result, out = run(*args, "-c", config(tmp_path, 'condition = ["speed"]\n'))
    assert result.exit_code == 2
    assert "detect.condition:" in out and "has no label 'speed'; its labels are:" in out and "load_percent" in out
    result, out = run(*args, "-c", config(tmp_path, 'condition = ["speed"]\n'), "--condition", "load_percent")
    assert result.exit_code == 0 and "baseline over load_percent (trained 0-40)" in out
    result, out = run(*args, "-c", config(tmp_path, 'condition = ["label.load_percent"]\n'))
    assert result.exit_code == 0 and "baseline over load_percent" in out
    result, out = run(*args, "-c", config(tmp_path, 'condition = ["load percent"]\n'))
    assert result.exit_code == 2 and "detect.condition" in out and "is not a label name" in out
    # a condition that is not a number
    result, out = run(*args, "-c", config(tmp_path), "--condition", "wind")
    assert result.exit_code == 1 and "must be a finite number" in out and "'steady'" in out


def test_an_unset_condition_keeps_the_config_hash():
    without = Config()
    assert "condition" not in resolved(without)["detect"]
    assert resolved(Config(detect={"condition": []})) == resolved(without)
    assert resolved(Config(detect={"condition": ["load_percent"]}))["detect"]["condition"] == ["load_percent"]


def test_evaluate_flags_the_folds_that_test_outside_the_trained_range(tmp_path, table):
    path, _ = table
    body = 'protocols = ["grouped_cv", "forward:load_percent"]\n'
    out_dir = tmp_path / "report"
    result, out = run(
        "detect", "evaluate", path, "-c", config(tmp_path, body), "-o", out_dir, "--condition", "load_percent"
    )
    assert result.exit_code == 0, out
    doc = json.loads((out_dir / "report.json").read_text())
    rows = {(r["protocol"], r["fold"]): r for r in doc["extrapolation"]}
    assert set(rows) == {
        ("forward:load_percent", "train_load_percent<=0"),
        ("forward:load_percent", "train_load_percent<=20"),
    }
    assert rows[("forward:load_percent", "train_load_percent<=0")]["outside_training"] == (
        "load_percent 20-40 above the trained 0"
    )
    assert all(r["n_test_outside"] == r["n_test"] > 0 for r in rows.values())
    assert "outside their healthy training range" in doc["verdict"]
    assert doc["provenance"]["detect.condition"] == "load_percent"
    assert "## Extrapolation" in (out_dir / "report.md").read_text()
    assert 'id="extrapolation"' in (out_dir / "report.html").read_text()
    # grouped CV trains on every load: no fold extrapolates, and without conditions nothing is flagged
    assert not any(p == "grouped_cv" for p, _ in rows)
    plain_dir = tmp_path / "plain"
    result, out = run("detect", "evaluate", path, "-c", config(tmp_path, body), "-o", plain_dir)
    assert result.exit_code == 0, out
    plain = json.loads((plain_dir / "report.json").read_text())
    assert plain["extrapolation"] == [] and "Extrapolation" not in (plain_dir / "report.md").read_text()
    auc = [m for m in plain["metrics"] if m["metric"] == "roc_auc"]
    assert len(auc) == 4 and all(m["value"] is not None for m in auc), auc
