"""Reports: report.json schema, self-contained report.html, report.md, figures, CLI evaluate."""

from __future__ import annotations

import html
import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from gearcm.pipelines.cli import app
from gearcm.pipelines.formats.mcap import Recording, Signal, write_recording
from gearcm.pipelines.formats.tables import read_features
from gearcm.pipelines.report import METRIC_KEYS, REPORT_KEYS, SCHEMA, build_report, write_report
from gearcm.pipelines.stages.detect import DetectSection, evaluate_features

# the tests share one evaluated table and its reports (seconds to draw): one xdist worker builds them
pytestmark = pytest.mark.xdist_group("report")

SMALL_FEATURES = {
    "methods": ["mrdmd", "wavelet"],
    "windows": {"delay_revolutions": 2.0, "extra_samples": 1000, "levels": 3, "overlap": 0.5},
}
SECTION = DetectSection(detectors=["logistic", "threshold"], feature_sets=["mrdmd", "wavelet", "fourier"], n_boot=50)


def _recording(cracked: bool, rate=20000.0, shaft=50.0, teeth=16, seconds=1.0) -> Recording:
    t = np.arange(int(rate * seconds)) / rate
    angle = 2 * np.pi * shaft * t
    acc = np.sin(teeth * angle) + 0.01 * np.random.default_rng(0).normal(size=t.size)
    meta = {
        "gearcm.parameters.physical": {"teeth_driving": json.dumps(teeth)},
        "gearcm.parameters.derived": {"shaft_frequency_hz": json.dumps(shaft)},
        "gearcm.crack": {"severity": "0.0"},
    }
    if cracked:
        pos = np.degrees(angle) % 360.0
        window = (pos >= 67.0) & (pos < 67.0 + 2.0 * 360.0 / teeth)
        acc = acc * np.where(window, 1.5, 1.0)
        meta["gearcm.crack"] = {"angle_deg": "67.0", "recovery_mesh_periods": "2.0", "severity": "0.1"}
    signals = {
        "acceleration": Signal("acceleration", acc, rate, "m/s^2"),
        "shaft_angle": Signal("shaft_angle", angle, rate, "rad"),
    }
    return Recording(signals=signals, metadata=meta)


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory, synthetic_frame, write_table):
    root = tmp_path_factory.mktemp("report")
    table = write_table(
        root / "features.parquet", synthetic_frame(effect=3.0, windows=2), features_config=SMALL_FEATURES
    )
    frame, provenance = read_features(table)
    result = evaluate_features(table, SECTION)
    dataset = root / "dataset"
    dataset.mkdir()
    base = frame["recording_id"].iloc[-1].removesuffix("-cracked").removesuffix("-healthy")
    for health in ("healthy", "cracked"):
        write_recording(dataset / f"{base}-{health}.mcap", _recording(health == "cracked"), library="test")
    out = root / "out"
    page = write_report(out, result, frame, provenance, dataset_dir=dataset)
    return {
        "root": root,
        "table": table,
        "frame": frame,
        "provenance": provenance,
        "result": result,
        "out": out,
        "page": page,
        "dataset": dataset,
    }


def test_three_reports_and_figures_are_written(evaluated):
    out = evaluated["out"]
    for name in ("report.json", "report.md", "report.html"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    assert evaluated["page"] == out / "report.html"
    assert not list(out.glob(".*.tmp")) and not list((out / "figures").glob(".*.tmp"))
    doc = json.loads((out / "report.json").read_text())
    names = {f["name"] for f in doc["figures"]}
    assert doc["figure_errors"] == []
    assert names == {"revolution", "spectrum", "components", "distributions", "roc", "severity"}
    for item in doc["figures"]:
        data = (out / item["file"]).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_json_follows_the_documented_schema(evaluated):
    text = (evaluated["out"] / "report.json").read_text()
    assert not re.search(r"\b(NaN|Infinity)\b", text)

    def reject(token):
        raise AssertionError(f"non-JSON constant {token}")

    doc = json.loads(text, parse_constant=reject)
    assert set(doc) == set(REPORT_KEYS)
    assert doc["schema"] == SCHEMA == "gearcm-report/1"
    assert isinstance(doc["verdict"], str) and len(doc["verdict"]) > 100
    assert doc["provenance"]["gearcm.features_config_hash"] == "a" * 64
    assert doc["provenance"]["report.n_boot"] == 50
    assert doc["metrics"] and all(set(METRIC_KEYS) <= set(row) for row in doc["metrics"])
    result = evaluated["result"]
    assert len(doc["metrics"]) == len(result.metrics)
    protocols = {r["protocol"] for r in doc["metrics"]}
    assert protocols == {"grouped_cv", "leave_one_wind_out", "leave_one_setting_out", "train_one_severity"}
    for row in doc["metrics"]:
        for key in ("value", "ci_low", "ci_high"):
            assert row[key] is None or isinstance(row[key], float)
    # per scenario: the paper grid (3 settings x 3 severities x 2 winds) for every (detector, set, protocol)
    best = doc["summary"]["best"]
    rows = [
        r
        for r in doc["per_scenario"]
        if (r["detector"], r["feature_set"], r["protocol"]) == (best["detector"], best["feature_set"], "grouped_cv")
    ]
    assert len(rows) == 18
    assert isinstance(doc["failures"], list)


def test_nan_values_become_null(evaluated, tmp_path):
    result = evaluate_features(
        evaluated["table"],
        DetectSection(detectors=["logistic"], feature_sets=["wavelet"], protocols=["grouped_cv"], n_boot=0),
    )
    doc = build_report(result, evaluated["frame"], evaluated["provenance"])
    assert all(r["ci_low"] is None and r["ci_high"] is None for r in doc["metrics"])
    json.dumps(doc, allow_nan=False)  # raises on any NaN left
    assert "no confidence intervals" in doc["verdict"]


def test_verdict_is_generated_from_the_numbers(evaluated):
    doc = json.loads((evaluated["out"] / "report.json").read_text())
    best = doc["summary"]["best"]
    metrics = evaluated["result"].metrics
    auc = metrics[
        (metrics["fold"] == "all")
        & (metrics["metric"] == "roc_auc")
        & (metrics["protocol"] == "grouped_cv")
        & (metrics["detector"] != "threshold")
    ]
    top = auc.sort_values("value", ascending=False).iloc[0]
    assert top["value"] - 0.005 <= best["auc"] <= top["value"]
    assert best["n_tied"] == int((auc["value"] >= top["value"] - 0.005).sum())
    verdict = doc["verdict"]
    assert f"{best['detector']} detector on {best['feature_set']} features" in verdict
    assert f"AUC {best['auc']:.2f}" in verdict
    for name in ("leave-one-wind-out", "leave-one-setting-out", "train-on-one-severity", "threshold baseline"):
        assert name in verdict


def test_html_is_self_contained_and_holds_the_verdict(evaluated):
    page = (evaluated["out"] / "report.html").read_text()
    doc = json.loads((evaluated["out"] / "report.json").read_text())
    assert html.escape(doc["verdict"]) in page
    sources = re.findall(r'<img[^>]*\ssrc="([^"]*)"', page)
    assert len(sources) == len(doc["figures"]) == 6
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    assert "http://" not in page and "https://" not in page
    assert not re.search(r"<(script|link|iframe)\b", page)
    assert "<table>" in page and "leave_one_setting_out" in page


def test_markdown_references_the_figure_files(evaluated):
    out = evaluated["out"]
    md = (out / "report.md").read_text()
    refs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert len(refs) == 6
    assert all(r.startswith("figures/") and (out / r).is_file() for r in refs)
    assert "## Verdict" in md and "| detector | feature_set | protocol | auc |" in md
    # the paper's layout (18 scenario rows, a column per feature set) and the best pair's rows
    assert md.count("\n| first |") + md.count("\n| second |") + md.count("\n| third |") == 2 * 18
    assert "| internal_setting | wind | severity_percent | mrdmd | wavelet | fourier |" in md


def test_scenario_matrix_has_every_scenario_and_feature_set(evaluated):
    doc = json.loads((evaluated["out"] / "report.json").read_text())
    matrix = doc["scenario_matrix"]
    assert matrix["protocol"] == "leave_one_wind_out"
    assert set(matrix["detectors"]) == {"mrdmd", "wavelet", "fourier"}
    keys = {(r["internal_setting"], r["wind"], r["severity_percent"]) for r in matrix["rows"]}
    assert len(matrix["rows"]) == len(keys) == 18
    # every cell agrees with the per-scenario row of the chosen detector
    per = {
        (r["feature_set"], r["detector"], r["internal_setting"], r["wind"], float(r["severity_percent"])): r
        for r in doc["per_scenario"]
        if r["protocol"] == "leave_one_wind_out"
    }
    for row in matrix["rows"]:
        for fs, det in matrix["detectors"].items():
            source = per[(fs, det, row["internal_setting"], row["wind"], float(row["severity_percent"]))]
            assert row[fs].endswith(f"{source['detection_rate']:.2f}")


def test_report_without_dataset_skips_signal_figures(evaluated, tmp_path):
    write_report(tmp_path, evaluated["result"], evaluated["frame"], evaluated["provenance"])
    doc = json.loads((tmp_path / "report.json").read_text())
    assert {f["name"] for f in doc["figures"]} == {"distributions", "roc", "severity"}


@pytest.mark.slow
def test_cli_evaluate_writes_the_reports(evaluated, tmp_path):
    config = tmp_path / "c.toml"
    config.write_text(
        '[detect]\ndetectors = ["logistic", "threshold"]\nfeature_sets = ["wavelet"]\nn_boot = 20\n'
        'protocols = ["grouped_cv", "leave_one_wind_out"]\n'
    )
    out = tmp_path / "rep"
    result = CliRunner().invoke(
        app,
        [
            "detect",
            "evaluate",
            str(evaluated["table"]),
            "--config",
            str(config),
            "--out",
            str(out),
            "--dataset",
            str(evaluated["dataset"]),
        ],
    )
    assert result.exit_code == 0, result.output
    assert str(out / "report.html") in result.output
    assert "grouped_cv" in result.output and "logistic" in result.output
    for name in ("report.json", "report.md", "report.html"):
        assert (out / name).is_file()
    result = CliRunner().invoke(
        app,
        [
            "detect",
            "evaluate",
            str(evaluated["table"]),
            "--config",
            str(config),
            "--out",
            str(out),
            "--dataset",
            str(tmp_path / "missing"),
        ],
    )
    assert result.exit_code == 1 and "Traceback" not in result.output


CHROMIUM = Path("/usr/bin/chromium")


@pytest.mark.chromium
@pytest.mark.skipif(not CHROMIUM.exists(), reason="no /usr/bin/chromium")
def test_report_renders_headless_with_images(evaluated, tmp_path):
    page = evaluated["out"] / "report.html"
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={tmp_path / 'profile'}",
    ]
    dom = subprocess.run(
        [str(CHROMIUM), *flags, "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120
    )
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert len(re.findall(r'<img[^>]*src="data:image/png;base64,', dom.stdout)) == 6
    assert 'id="verdict"' in dom.stdout
    shot = tmp_path / "shot.png"
    subprocess.run(
        [str(CHROMIUM), *flags, f"--screenshot={shot}", "--window-size=1200,3000", page.as_uri()],
        capture_output=True,
        timeout=120,
    )
    assert shot.is_file() and shot.stat().st_size > 10_000


@pytest.mark.slow
def test_saved_components_are_used_when_present(evaluated, tmp_path):
    frame = evaluated["frame"]
    base = frame["recording_id"].iloc[-1].removesuffix("-cracked").removesuffix("-healthy")
    components = tmp_path / "components"
    components.mkdir()
    for health in ("healthy", "cracked"):
        stack = np.tile(np.sin(np.linspace(0, 60, 1800)), (4, 1))[None]
        np.savez(components / f"{base}-{health}.npz", starts=np.array([0]), mrdmd=stack, wavelet=stack)
    # a features config the recordings cannot be decomposed with: only the saved files can work
    provenance = {**evaluated["provenance"], "gearcm.features_config": json.dumps({"signal": "no_such_channel"})}
    out = tmp_path / "with"
    write_report(
        out, evaluated["result"], frame, provenance, dataset_dir=evaluated["dataset"], components_dir=components
    )
    doc = json.loads((out / "report.json").read_text())
    assert "components" in {f["name"] for f in doc["figures"]}
    out = tmp_path / "without"
    write_report(out, evaluated["result"], frame, provenance, dataset_dir=evaluated["dataset"])
    doc = json.loads((out / "report.json").read_text())
    assert [e["name"] for e in doc["figure_errors"]] == ["components"]
    assert "components" not in {f["name"] for f in doc["figures"]}
    assert "figure components not drawn" in (out / "report.md").read_text()


@pytest.mark.slow
def test_snr_figure_when_the_table_has_snr(evaluated, tmp_path):
    frame = evaluated["frame"].copy()
    frame["label.snr_db"] = np.where(frame["label.wind"] == "steady", "20", "40")
    write_report(tmp_path, evaluated["result"], frame, evaluated["provenance"])
    doc = json.loads((tmp_path / "report.json").read_text())
    assert "snr" in {f["name"] for f in doc["figures"]}, doc["figure_errors"]
