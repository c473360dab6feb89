"""The detect stage: DetectSection, train -> apply round trip, refusals, CLI errors."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from typer.testing import CliRunner

from gearcm.pipelines.cli import app
from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.stages.detect import (
    DetectSection,
    apply_model,
    evaluate_features,
    load_detect_section,
    load_model,
    train_model,
)


@pytest.fixture()
def table(tmp_path, synthetic_frame, write_table):
    return write_table(tmp_path / "features.parquet", synthetic_frame())


def write_config(tmp_path, body: str):
    path = tmp_path / "run.toml"
    path.write_text(body)
    return path


# --------------------------------------------------------------------------- section


def test_section_defaults_and_errors_name_file_and_field(tmp_path):
    section = load_detect_section(write_config(tmp_path, "[run]\nname='x'\n"))
    assert section.n_boot == 1000 and section.seed == 0 and section.false_alarm_rate == 0.05
    assert "threshold" in section.detectors and "tsa" in section.feature_sets
    assert "leave_one_wind_out" in section.protocols
    path = write_config(tmp_path, "[detect]\nn_boot = -3\nn_bot = 5\n")
    with pytest.raises(ConfigError) as info:
        load_detect_section(path)
    message = str(info.value)
    assert f"{path}: detect.n_boot:" in message
    assert f"{path}: detect.n_bot: unknown field" in message
    with pytest.raises(ConfigError, match=r"detect\.detectors: .*unknown detector"):
        load_detect_section(write_config(tmp_path, "[detect]\ndetectors = ['nope']\n"))
    with pytest.raises(ConfigError, match=r"detect\.protocols"):
        load_detect_section(write_config(tmp_path, "[detect]\nprotocols = ['leave_all_out']\n"))


# --------------------------------------------------------------------------- train / apply


@pytest.mark.parametrize("detector", ["logistic", "threshold", "mahalanobis"])
def test_train_apply_round_trip_gives_the_right_verdicts(tmp_path, table, detector, informative_columns):
    model = tmp_path / "models" / "m.skops"
    summary = train_model(table, DetectSection(), model, detector=detector, feature_set="wavelet")
    assert model.is_file()
    assert not [p for p in model.parent.iterdir() if p.name != "m.skops"], "temporary files left behind"
    assert summary["features_config_hash"] == "a" * 64
    assert set(summary["versions"]) >= {"gearcm", "numpy", "scikit-learn", "pandas"}
    assert summary["columns"] == [c for c in pd.read_parquet(table).columns if c.startswith("wavelet.")]
    bundle = load_model(model)
    assert bundle["detector_name"] == detector and hasattr(bundle["detector"], "threshold_")
    assert [name for name, _ in bundle["schema"]][:3] == list(informative_columns)
    assert all(dtype == "float64" for _, dtype in bundle["schema"])
    out = apply_model(model, table)
    frame = pd.read_parquet(table)
    assert len(out) == frame["recording_id"].nunique() == 36
    truth = out["label.health"].to_numpy()
    assert (out["verdict"].to_numpy() == truth).mean() >= (1.0 if detector != "mahalanobis" else 0.9)
    cracked = out[out["label.health"] == "cracked"]
    assert (cracked["score"] > out[out["label.health"] == "healthy"]["score"].max()).all()
    # the informative feature drives the cracked verdicts
    assert all("wavelet.3.damage_index" in feats for feats in cracked["driver_features"])
    assert all(1 <= len(feats) <= 3 for feats in out["driver_features"])


def test_threshold_detector_uses_the_configured_feature(tmp_path, table):
    model = tmp_path / "t.skops"
    summary = train_model(
        table,
        DetectSection(threshold_feature="wavelet.3.damage_index"),
        model,
        detector="threshold",
        feature_set="wavelet",
    )
    assert summary["training"]["threshold_feature"] == "wavelet.3.damage_index"
    assert summary["detector_params"]["false_alarm_rate"] == 0.05


def test_apply_refuses_a_changed_schema(tmp_path, table, synthetic_frame, write_table):
    model = tmp_path / "m.skops"
    train_model(table, DetectSection(), model, detector="logistic", feature_set="wavelet")
    frame = synthetic_frame(seed=1)
    changed = frame.drop(columns=["wavelet.3.damage_index"]).assign(**{"wavelet.9.new_feature": 1.0})
    other = write_table(tmp_path / "other.parquet", changed)
    with pytest.raises(DataError) as info:
        apply_model(model, other)
    message = str(info.value)
    assert "missing columns: wavelet.3.damage_index" in message
    assert "extra columns: wavelet.9.new_feature" in message
    # a column of an unused feature set counts too: the schema is the whole table's
    other = write_table(tmp_path / "other2.parquet", frame.drop(columns=["fourier.1.sideband_sum"]))
    with pytest.raises(DataError, match="missing columns: fourier.1.sideband_sum"):
        apply_model(model, other)


def test_apply_refuses_a_changed_features_config_hash(tmp_path, table, synthetic_frame, write_table):
    model = tmp_path / "m.skops"
    train_model(table, DetectSection(), model, detector="logistic", feature_set="wavelet")
    other = write_table(tmp_path / "other.parquet", synthetic_frame(seed=2), config_hash="b" * 64)
    with pytest.raises(DataError, match=r"features config hash bbbbbbbbbbbb differs from the model's aaaaaaaaaaaa"):
        apply_model(model, other)
    # same hash, new windows: accepted
    same = write_table(tmp_path / "same.parquet", synthetic_frame(seed=2))
    assert len(apply_model(model, same)) == 36


def test_supervised_training_without_cracked_rows_is_a_data_error(tmp_path, synthetic_frame, write_table):
    frame = synthetic_frame()
    healthy = write_table(tmp_path / "h.parquet", frame[frame["label.health"] == "healthy"])
    with pytest.raises(DataError, match="cannot fit logistic"):
        train_model(healthy, DetectSection(), tmp_path / "m.skops", detector="logistic")
    assert not (tmp_path / "m.skops").exists()


def test_evaluate_features_lists_protocols_the_table_cannot_support(tmp_path, synthetic_frame, write_table):
    frame = synthetic_frame(effect=4.0, winds=("steady",))
    path = write_table(tmp_path / "f.parquet", frame)
    section = DetectSection(detectors=["logistic", "threshold"], feature_sets=["wavelet", "fourier"], n_boot=20)
    result = evaluate_features(path, section)
    assert set(result.metrics["protocol"]) == {"grouped_cv", "leave_one_setting_out", "train_one_severity"}
    skipped = result.failures[result.failures["fold"] == "*"]
    assert list(skipped["protocol"]) == ["leave_one_wind_out"]
    auc = result.metrics[(result.metrics["metric"] == "roc_auc") & (result.metrics["fold"] == "all")]
    # the threshold baseline runs only on the set holding its feature
    assert set(auc[auc["detector"] == "threshold"]["feature_set"]) == {"wavelet"}
    assert auc[(auc["detector"] == "logistic") & (auc["protocol"] == "grouped_cv")]["value"].min() > 0.9


# --------------------------------------------------------------------------- CLI


def run(*args):
    result = CliRunner().invoke(app, [str(a) for a in args])
    return result, result.output + (
        result.stderr if hasattr(result, "stderr") and result.stderr_bytes is not None else ""
    )


def test_cli_train_and_apply(tmp_path, table):
    config = write_config(tmp_path, "[detect]\nfalse_alarm_rate = 0.1\n")
    model = tmp_path / "m.skops"
    result, out = run(
        "detect",
        "train",
        table,
        "--config",
        config,
        "--out",
        model,
        "--detector",
        "threshold",
        "--feature-set",
        "wavelet",
    )
    assert result.exit_code == 0, out
    assert "threshold on wavelet" in out
    result, out = run("detect", "apply", model, table, "--json")
    assert result.exit_code == 0, out
    rows = json.loads(result.stdout)
    assert len(rows) == 36
    assert all(r["verdict"] == r["label.health"] for r in rows)
    result, out = run("detect", "apply", model, table)
    assert result.exit_code == 0 and "cracked" in out


@pytest.mark.parametrize(
    ("content", "said"),
    [
        (b"not a model at all", "not a gearcm model file"),
        (b"\x80\x04\x95garbage", "is a joblib model file from an earlier gearcm"),  # a pickle's first bytes
        (b"PK\x03\x04garbage", "not a readable gearcm model file"),  # a zip's
        (None, "not a readable gearcm model file"),
    ],
)
def test_cli_corrupt_model_is_exit_1_without_traceback(tmp_path, table, content, said):
    model = tmp_path / "m.skops"
    if content is None:  # a truncated real model
        train_model(table, DetectSection(), model, detector="logistic")
        data = model.read_bytes()
        model.write_bytes(data[: len(data) // 2])
    else:
        model.write_bytes(content)
    result, out = run("detect", "apply", model, table)
    assert result.exit_code == 1, out
    assert "Traceback" not in out
    assert f"{model}: {said}" in " ".join(out.split())


def test_cli_missing_model_and_bad_config(tmp_path, table):
    result, out = run("detect", "apply", tmp_path / "nope.skops", table)
    assert result.exit_code == 1 and "model file not found" in out
    config = write_config(tmp_path, "[detect]\nn_boot = 'many'\n")
    result, out = run("detect", "train", table, "--config", config, "--out", tmp_path / "m.skops")
    assert result.exit_code == 2 and "detect.n_boot" in out and "Traceback" not in out
    result, out = run(
        "detect",
        "train",
        table,
        "--config",
        write_config(tmp_path, ""),
        "--out",
        tmp_path / "m.skops",
        "--detector",
        "bogus",
    )
    assert result.exit_code == 2 and "unknown detector 'bogus'" in out


def test_cli_refusal_is_exit_1(tmp_path, table, synthetic_frame, write_table):
    model = tmp_path / "m.skops"
    train_model(table, DetectSection(), model, detector="logistic")
    other = write_table(tmp_path / "o.parquet", synthetic_frame(), config_hash="c" * 64)
    result, out = run("detect", "apply", model, other)
    assert result.exit_code == 1 and "features config hash" in out and "Traceback" not in out


def test_cli_evaluate_writes_the_same_report_with_one_and_two_jobs(tmp_path, synthetic_frame, write_table):
    """The evaluation tasks in 2 processes and the figures drawn in processes of their own:
    report.json, report.md, report.html and every figure byte for byte as with --jobs 1."""
    table = write_table(tmp_path / "features.parquet", synthetic_frame(effect=2.0))
    config = write_config(
        tmp_path,
        '[detect]\ndetectors = ["logistic", "isolation_forest", "threshold"]\n'
        'feature_sets = ["wavelet", "tsa"]\nn_boot = 30\n',
    )
    outputs = []
    for jobs in (1, 2):
        out = tmp_path / f"report-{jobs}"
        result, text = run("detect", "evaluate", table, "-c", config, "-o", out, "--jobs", jobs)
        assert result.exit_code == 0, text
        outputs.append({p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()})
    assert list(outputs[0]) == list(outputs[1]) and len(outputs[0]) >= 5
    for name, data in outputs[0].items():
        assert outputs[1][name] == data, name
