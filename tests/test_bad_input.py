"""Bad input across every command: one clear message naming the file or field, exit 2 for
usage errors and 1 for data errors, no traceback unless --debug (issue 7, items 1 and 2).

Every bad file is built for real (tests/fuzz_inputs.py): a tiny dataset simulated by the
simulate stage, recordings re-written by mcap_io with one thing wrong, MCAP files of another
program, CSV files written by pandas, TOML configs.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fuzz_inputs import (
    CRACKED,
    HEALTHY,
    bad_dataset,
    copy_dataset,
    cut_all,
    flipped,
    make_dataset,
    refresh_manifest,
    run_cli,
    to_toml,
    truncated,
    with_samples,
    write_foreign_mcap,
    write_signal_mcap,
)

from gearcm.pipelines.formats.mcap import Signal

GEARCM = [str(Path(sys.executable).with_name("gearcm"))]  # the console script of this environment


def assert_error(code: int, out: str, crash, expected_code: int, *names: str) -> str:
    """A clean refusal: the exit code, one 'error:' line naming every item of ``names``."""
    assert crash is None, f"crashed: {type(crash).__name__}: {crash}\n{out}"
    assert code == expected_code, out
    assert "Traceback" not in out, out
    lines = [line for line in out.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), out
    for name in names:
        assert str(name) in lines[0], f"{name!r} not in {lines[0]!r}"
    return lines[0]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny dataset, its config, its features table and a model trained on it."""
    root = tmp_path_factory.mktemp("bad-input")
    config, dataset = make_dataset(root)
    code, out, crash = run_cli("features", dataset, "--config", config, "--out", root / "feat", "--jobs", 1)
    assert code == 0 and crash is None, out
    table = root / "feat" / "features.parquet"
    model = root / "model.skops"
    code, out, crash = run_cli("detect", "train", table, "--config", config, "--out", model)
    assert code == 0 and crash is None, out
    return {"root": root, "config": config, "dataset": dataset, "table": table, "model": model}


# --------------------------------------------------------------------------- one MCAP file: inspect, export

MAGIC = b"\x89MCAP0\r\n"


def _bad_mcap(kind: str, good: bytes, folder: Path) -> tuple[Path, str]:
    """(path, what the message must say) of one kind of bad recording file."""
    path = folder / f"{kind}.mcap"
    if kind == "missing":
        return path, "file not found"
    if kind == "directory":
        path.mkdir()
        return path, "is a directory"
    if kind == "empty":
        path.write_bytes(b"")
        return path, "the file is empty"
    if kind == "text":
        path.write_text("time,acceleration\n0,1\n")
        return path, "not an MCAP file"
    if kind.startswith("cut"):
        path.write_bytes(truncated(good, int(len(good) * float(kind[3:]) / 100)))
        return path, "truncated or incomplete MCAP"
    if kind == "closed-after-cut":  # cut in the middle, then the closing magic glued on
        path.write_bytes(good[: len(good) // 2] + MAGIC)
        return path, "corrupt MCAP file"
    if kind == "flipped-data":  # inside the first compressed chunk
        path.write_bytes(flipped(good, [len(good) // 4]))
        return path, "corrupt MCAP file"
    if kind == "foreign":
        return write_foreign_mcap(path), "foreign MCAP: no gearcm channels"
    if kind == "no-sample-rate":
        md = {"unit": "m/s^2", "n_samples": "4"}
        return write_signal_mcap(path, np.ones(4), channel_metadata=md, block_rate=1.0), "lacks sample_rate"
    if kind in ("rate-zero", "rate-nan", "rate-text"):
        rate = {"rate-zero": "0.0", "rate-nan": "nan", "rate-text": "fast"}[kind]
        md = {"unit": "m/s^2", "n_samples": "4", "sample_rate": rate}
        return write_signal_mcap(path, np.ones(4), channel_metadata=md, block_rate=1.0), "bad channel metadata"
    raise AssertionError(kind)


MCAP_KINDS = [
    "missing",
    "directory",
    "empty",
    "text",
    "cut1",
    "cut50",
    "cut99",
    "closed-after-cut",
    "flipped-data",
    "foreign",
    "no-sample-rate",
    "rate-zero",
    "rate-nan",
    "rate-text",
]


@pytest.mark.parametrize(
    "kind, command",
    # inspect reads the summary section only (it never decompresses chunks), so a byte
    # flipped inside a chunk is found by the commands that read the samples.
    [(k, c) for k in MCAP_KINDS for c in ("inspect", "export") if not (k == "flipped-data" and c == "inspect")],
)
def test_bad_recording_file(tiny, tmp_path, kind, command):
    path, reason = _bad_mcap(kind, (tiny["dataset"] / HEALTHY).read_bytes(), tmp_path)
    args = [path] if command == "inspect" else [path, "--channel", "acceleration", "--out", tmp_path / "a.npy"]
    assert_error(*run_cli(command, *args), 1, path, reason)
    assert not (tmp_path / "a.npy").exists()


def test_block_sample_rate_inconsistent_with_the_channel(tmp_path):
    """The channel says 1000 Hz, the block says 2000 Hz: export decodes blocks and refuses."""
    path = write_signal_mcap(
        tmp_path / "rate.mcap",
        np.ones(4),
        block_rate=2000.0,
        channel_metadata={"unit": "m/s^2", "n_samples": "4", "sample_rate": "1000.0", "block_size": "8192"},
    )
    assert_error(
        *run_cli("export", path, "-c", "acceleration", "-o", tmp_path / "a.csv"),
        1,
        path,
        "sample_rate 2000.0 differs from the channel's 1000.0",
    )
    assert not (tmp_path / "a.csv").exists()


def test_export_usage_errors(tiny, tmp_path):
    mcap = tiny["dataset"] / HEALTHY
    assert_error(*run_cli("export", mcap, "-c", "acceleration", "-o", tmp_path / "a.xlsx"), 2, "--out", ".xlsx")
    assert_error(
        *run_cli("export", mcap, "-c", "temperature", "-o", tmp_path / "a.npy"),
        1,
        mcap,
        "'temperature' not in the recording",
        "available: acceleration",
    )
    target = tmp_path / "no" / "such" / "dir" / "a.npy"
    assert_error(*run_cli("export", mcap, "-c", "acceleration", "-o", target), 1, target, "cannot write")


# --------------------------------------------------------------------------- datasets: features


def _features(dataset, config, out):
    return run_cli("features", dataset, "--config", config, "--out", out, "--jobs", 1)


def _manifest_without_file_key(dataset: Path) -> None:
    manifest = json.loads((dataset / "manifest.json").read_text())
    del manifest["recordings"][0]["file"]
    (dataset / "manifest.json").write_text(json.dumps(manifest))


DATASET_CASES = {
    # name: (make the bad dataset from a copy, file whose name the message gives, what it says)
    "manifest-not-json": (
        lambda d: (d / "manifest.json").write_text("{not json"),
        "manifest.json",
        "not a valid gearcm manifest",
    ),
    "manifest-entry-without-file": (_manifest_without_file_key, "manifest.json", "not a valid gearcm manifest"),
    "recording-missing": (lambda d: (d / HEALTHY).unlink(), HEALTHY, "listed in the manifest but missing"),
    "recording-modified": (
        lambda d: (d / HEALTHY).write_bytes(flipped((d / HEALTHY).read_bytes(), [5000])),
        HEALTHY,
        "SHA-256 differs from the manifest",
    ),
    "recording-truncated": (
        lambda d: ((d / HEALTHY).write_bytes((d / HEALTHY).read_bytes()[:9000]), refresh_manifest(d)),
        HEALTHY,
        "truncated or incomplete MCAP",
    ),
    "recording-foreign": (lambda d: (write_foreign_mcap(d / HEALTHY), refresh_manifest(d)), HEALTHY, "foreign MCAP"),
}


@pytest.mark.parametrize("case", sorted(DATASET_CASES))
def test_bad_dataset_files(tiny, tmp_path, case):
    make, culprit, reason = DATASET_CASES[case]
    dataset = copy_dataset(tiny["dataset"], tmp_path / "ds")
    make(dataset)
    line = assert_error(*_features(dataset, tiny["config"], tmp_path / "out"), 1, reason)
    assert str(dataset / culprit) in line or culprit in line
    assert not (tmp_path / "out" / "features.parquet").exists()


def _drop_shaft(md):
    del md["gearcm.parameters.derived"]["shaft_frequency_hz"]
    return md


def _set_shaft(value):
    def change(md):
        md["gearcm.parameters.derived"]["shaft_frequency_hz"] = value
        return md

    return change


def _shaft_angle_at_half_rate(sigs):
    old = sigs["shaft_angle"]
    sigs["shaft_angle"] = Signal("shaft_angle", old.samples[::2], old.sample_rate / 2, old.unit, old.start_time)
    return sigs


def _without(name):
    return lambda sigs: {k: v for k, v in sigs.items() if k != name}


def _nan_at(i):
    def make(x):
        x[i] = np.nan
        return x

    return make


SIGNAL_CASES = {
    # name: (rewrite_recording changes, what the message says)
    "nan": ({"signals": with_samples("acceleration", _nan_at(100))}, "'acceleration' holds NaN or infinite values"),
    "inf": (
        {"signals": with_samples("acceleration", lambda x: np.where(np.arange(x.size) == 7, np.inf, x))},
        "'acceleration' holds NaN or infinite values",
    ),
    "constant": (
        {"signals": with_samples("acceleration", lambda x: np.full_like(x, 3.0))},
        "'acceleration' is constant",
    ),
    "shorter-than-a-window": ({"signals": cut_all(500)}, "500 samples are shorter than one window of 796"),
    "empty-signal": ({"signals": cut_all(0)}, "0 samples are shorter than one window"),
    "no-acceleration-channel": ({"signals": _without("acceleration")}, "no channel 'acceleration' (features.signal)"),
    "no-shaft-speed": ({"metadata": _drop_shaft}, "no shaft frequency in the metadata"),
    "shaft-speed-negative": ({"metadata": _set_shaft("-202.0")}, "no shaft frequency in the metadata"),
    "shaft-speed-text": ({"metadata": _set_shaft("fast")}, "no shaft frequency in the metadata"),
    "shaft-speed-infinite": ({"metadata": _set_shaft("Infinity")}, "no shaft frequency in the metadata"),
    "shaft-speed-above-nyquist": (
        {"metadata": _set_shaft("30000.0")},
        "shaft frequency 30000 Hz is not below half the sample rate",
    ),
    "shaft-angle-other-rate": (
        {"signals": _shaft_angle_at_half_rate},
        "'shaft_angle' (20000 Hz, 693 samples) does not match 'acceleration'",
    ),
}


@pytest.mark.parametrize("case", sorted(SIGNAL_CASES))
def test_bad_signals(tiny, tmp_path, case):
    changes, reason = SIGNAL_CASES[case]
    dataset = bad_dataset(tiny["dataset"], tmp_path / "ds", **changes)
    line = assert_error(*_features(dataset, tiny["config"], tmp_path / "out"), 1, reason)
    assert str(dataset / CRACKED) in line  # the first recording in manifest order
    assert not (tmp_path / "out" / "features.parquet").exists()


def test_features_usage_errors(tiny, tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text(tiny["config"].read_text().replace("levels = 4", "levels = 12"))
    assert_error(
        *_features(tiny["dataset"], deep, tmp_path / "out"),
        2,
        "features.windows.levels",
        "too deep for windows of 796 samples",
    )
    a_file = tmp_path / "taken"
    a_file.write_text("")
    assert_error(*_features(tiny["dataset"], tiny["config"], a_file), 2, a_file, "not a directory")
    assert_error(
        *_features(tiny["dataset"], tmp_path / "nope.toml", tmp_path / "out"),
        2,
        tmp_path / "nope.toml",
        "config file not found",
    )


# --------------------------------------------------------------------------- configs


CONFIG_CASES = [
    # (TOML, field named, also what the message says)
    ("[simulate.scenarios]\nseverities_percent = [-5.0]\n", "simulate.scenarios", "(0, 100)"),
    ('[simulate]\nmodel = "planetary"\n', "simulate.model", "'gear_pair'"),
    ("[features.windows]\nlevels = 17\n", "features.windows.levels", "less than or equal to 16"),
    ("[features.windows]\noverlap = 1.0\n", "features.windows.overlap", "less than 1"),
    ('[features]\nmethods = ["fft"]\n', "features.methods.0", "'mrdmd'"),
    ('[features.wavelet]\nwavelet = "db99"\n', "features.wavelet", "unknown discrete wavelet 'db99'"),
    ('[detect]\ndetectors = ["neural_net"]\n', "detect.detectors", "unknown detector(s) ['neural_net']"),
    ("[detect]\nfalse_alarm_rate = 1.5\n", "detect.false_alarm_rate", "less than 1"),
    ('[simulate]\nrevolutions = "many"\n', "simulate.revolutions", "valid number"),
    ("[simulate.sensor]\nsample_rate = -40000.0\n", "simulate.sensor.sample_rate", "greater than 0"),
]


@pytest.mark.parametrize("body, field, says", CONFIG_CASES)
@pytest.mark.parametrize("command", ["config validate", "config show", "simulate", "features", "detect train"])
def test_invalid_config_values(tiny, tmp_path, body, field, says, command):
    config = tmp_path / "bad.toml"
    config.write_text(body)
    args = {
        "config validate": ["config", "validate", config],
        "config show": ["config", "show", config],
        "simulate": ["simulate", config, "--out", tmp_path / "out"],
        "features": ["features", tiny["dataset"], "--config", config, "--out", tmp_path / "out"],
        "detect train": ["detect", "train", tiny["table"], "--config", config, "--out", tmp_path / "out" / "m.skops"],
    }[command]
    assert_error(*run_cli(*args), 2, config, field, says)
    assert not (tmp_path / "out").exists()


NON_FINITE = [
    ("simulate", "revolutions", "inf"),
    ("simulate.wind", "duration", "inf"),
    ("simulate.gear_pair", "mean_load", "nan"),  # refused by the physics check, but as "simulate: mean_load"
    ("features.windows", "delay_revolutions", "inf"),
    ("features.mrdmd", "max_cycles", "nan"),  # already refused: nan > 0 is false
]


@pytest.mark.parametrize("table, field, value", NON_FINITE)
def test_non_finite_config_numbers_are_refused(tmp_path, table, field, value):
    config = tmp_path / "nan.toml"
    config.write_text(f"[{table}]\n{field} = {value}\n")
    assert_error(*run_cli("config", "validate", config), 2, config, f"{table}.{field}")


def test_unknown_torque_unit_is_a_config_error(tmp_path):
    config = tmp_path / "unit.toml"
    config.write_text(to_toml({"simulate": {"wind": {"source": "csv", "path": "t.csv", "torque_unit": "lbf ft"}}}))
    assert_error(*run_cli("config", "validate", config), 2, config, "simulate.wind.torque_unit", "'lbf ft'")


# --------------------------------------------------------------------------- torque CSV files: simulate


def _wind_config(tmp_path: Path, csv: Path, **wind) -> Path:
    config = tmp_path / "wind.toml"
    config.write_text(
        to_toml(
            {
                "simulate": {
                    "revolutions": 3,
                    "transient_revolutions": 1,
                    "wind": {"source": "csv", "path": str(csv), "channel": "torque", **wind},
                    "scenarios": {
                        "severities_percent": [13.0],
                        "wind": ["turbulent"],
                        "internal_settings": {"first": [0.01, 0.004, 0.002]},
                    },
                }
            }
        )
    )
    return config


def _write_csv(path: Path, frame: pd.DataFrame) -> Path:
    frame.to_csv(path, index=False)
    return path


GOOD_TORQUE = pd.DataFrame({"time": np.arange(50) * 0.1, "torque": 1000 + 50 * np.sin(np.arange(50))})

CSV_CASES = {
    "missing": (None, "file not found"),
    "wrong-columns": (
        GOOD_TORQUE.rename(columns={"torque": "power"}),
        "torque column 'torque' not found; available columns: time, power",
    ),
    "non-numeric": (
        GOOD_TORQUE.astype(object).assign(torque=lambda f: f["torque"].where(f.index != 7, "n/a")),
        "line 9: non-numeric value 'n/a' in column 'torque'",
    ),
    "infinite": (
        GOOD_TORQUE.assign(torque=lambda f: f["torque"].where(f.index != 3, np.inf)),
        "line 5: non-finite value 'inf' in column 'torque'",
    ),
    "nan": (
        GOOD_TORQUE.assign(torque=lambda f: f["torque"].where(f.index != 3, np.nan)),
        "line 5: non-numeric value '' in column 'torque'",
    ),
    "too-short": (GOOD_TORQUE.head(1), "expected at least 2 data rows, found 1"),
    "time-not-increasing": (
        GOOD_TORQUE.assign(time=lambda f: f["time"].where(f.index != 10, 0.0)),
        "line 12: time must be strictly increasing",
    ),
    "empty": (GOOD_TORQUE.head(0).iloc[:, :0], "empty file"),
}


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_bad_torque_csv(tmp_path, case):
    frame, reason = CSV_CASES[case]
    csv = tmp_path / "torque.csv"
    if frame is not None:
        _write_csv(csv, frame)
    out = tmp_path / "out"
    assert_error(*run_cli("simulate", _wind_config(tmp_path, csv), "--out", out, "--jobs", 1), 1, csv, reason)
    assert not list(out.glob("*.mcap")) and not (out / "manifest.json").exists()


def test_unsupported_torque_unit_names_the_file(tmp_path):
    """The reader's own refusal (the CLI refuses the config first once diff 2 lands)."""
    from gearcm.pipelines.errors import TorqueFileError
    from gearcm.pipelines.formats.torque import read_torque_csv

    csv = _write_csv(tmp_path / "torque.csv", GOOD_TORQUE)
    with pytest.raises(TorqueFileError, match="unsupported torque unit 'lbf ft'") as info:
        read_torque_csv(csv, "torque", torque_unit="lbf ft")
    assert str(info.value).startswith(f"{csv}: torque_unit: ")


# --------------------------------------------------------------------------- numerical failure: simulate

DIVERGING = {
    "simulate": {
        "revolutions": 4,
        "transient_revolutions": 1,
        "gear_pair": {"damping_ratio": 1000.0},  # valid (>= 0) but far beyond RK4's stability at max_step
        "scenarios": {
            "severities_percent": [13.0],
            "wind": ["steady"],
            "internal_settings": {"first": [0.01, 0.004, 0.002]},
        },
    }
}


@pytest.mark.parametrize("jobs", [1, 2])
def test_diverging_integration_names_the_scenario_and_time_and_writes_nothing(tmp_path, jobs):
    config = tmp_path / "diverge.toml"
    config.write_text(to_toml(DIVERGING))
    out = tmp_path / "out"
    line = assert_error(
        *run_cli("simulate", config, "--out", out, "--jobs", jobs),
        1,
        "first-sev13-steady-r0-",
        "the integration diverged at t = ",
    )
    assert line.rstrip().endswith(" s")  # the physical time too
    assert not list(out.glob("*.mcap")) and not (out / "manifest.json").exists()
    assert not list(out.glob(".*.tmp"))


def test_finite_blow_up_is_not_written_as_a_dataset(tmp_path):
    """max_step = 10 makes RK4 unstable: the response grows to ~1e200 but stays finite."""
    body = json.loads(json.dumps(DIVERGING))
    body["simulate"]["gear_pair"] = {}
    body["simulate"]["max_step"] = 10.0
    config = tmp_path / "blowup.toml"
    config.write_text(to_toml(body))
    out = tmp_path / "out"
    code, text, crash = run_cli("simulate", config, "--out", out, "--jobs", 1)
    assert crash is None and code == 2 and "simulate.max_step" in text, text
    assert not (out / "manifest.json").exists()


def test_simulate_out_is_a_file(tmp_path):
    config = tmp_path / "ok.toml"
    config.write_text(to_toml(DIVERGING))
    taken = tmp_path / "taken"
    taken.write_text("")
    assert_error(*run_cli("simulate", config, "--out", taken), 2, taken, "not a directory")


# --------------------------------------------------------------------------- features tables: detect


def _table_cases(tiny, folder: Path) -> dict[str, tuple[Path, str]]:
    good = tiny["table"].read_bytes()
    frame = pd.read_parquet(tiny["table"])
    cases = {}

    def put(name, write, reason):
        path = folder / f"{name}.parquet"
        write(path)
        cases[name] = (path, reason)

    put("missing", lambda p: None, "features table not found")
    put("text", lambda p: p.write_text("recording_id,window\nx,0\n"), "not a readable Parquet features table")
    put("truncated", lambda p: p.write_bytes(good[: len(good) // 2]), "not a readable Parquet features table")
    put("no-rows", lambda p: frame.head(0).to_parquet(p), "the features table has no rows")
    return cases


TABLE_KINDS = ["missing", "text", "truncated", "no-rows"]


def _detect_command(command: str, tiny, table: Path, tmp_path: Path) -> list:
    """The `gearcm detect train|apply|evaluate` arguments that read ``table``."""
    return {
        "train": ["detect", "train", table, "-c", tiny["config"], "-o", tmp_path / "m.skops"],
        "apply": ["detect", "apply", tiny["model"], table],
        "evaluate": ["detect", "evaluate", table, "-c", tiny["config"], "-o", tmp_path / "report"],
    }[command]


@pytest.mark.parametrize("kind", TABLE_KINDS)
@pytest.mark.parametrize("command", ["train", "apply", "evaluate"])
def test_bad_features_table(tiny, tmp_path, kind, command):
    path, reason = _table_cases(tiny, tmp_path)[kind]
    assert_error(*run_cli(*_detect_command(command, tiny, path, tmp_path)), 1, path, reason)
    assert not (tmp_path / "m.skops").exists() and not (tmp_path / "report").exists()


def _rewrite_table(src: Path, dst: Path, change) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(src)
    frame = change(table.to_pandas())
    out = pa.Table.from_pandas(frame, preserve_index=False)
    pq.write_table(out.replace_schema_metadata({**(out.schema.metadata or {}), **table.schema.metadata}), dst)
    return dst


def _text_feature(frame):
    frame["wavelet.1.rms"] = frame["wavelet.1.rms"].map(lambda v: f"{v:.3g} m/s^2")
    return frame


TABLE_CONTENT_CASES = {
    # name: (change of the real table, commands, what the message says)
    "no-labels": (
        lambda f: f.drop(columns=[c for c in f.columns if c.startswith("label.")]),
        ["train", "evaluate"],
        "cannot read the health labels",
    ),
    # NaN feature values are imputed by the detectors (documented policy, detect/detectors.py);
    # a column of text where the model expects numbers is refused.
    "text-feature": (_text_feature, ["train", "apply"], "wavelet.1.rms"),
    "healthy-only": (lambda f: f[f["label.health"] == "healthy"], ["train", "evaluate"], "healthy and cracked"),
}


@pytest.mark.parametrize(
    "case, command",
    [(case, command) for case, (_, commands, _) in sorted(TABLE_CONTENT_CASES.items()) for command in commands],
)
def test_bad_features_table_content(tiny, tmp_path, case, command):
    change, _, reason = TABLE_CONTENT_CASES[case]
    path = _rewrite_table(tiny["table"], tmp_path / "t.parquet", change)
    assert_error(*run_cli(*_detect_command(command, tiny, path, tmp_path)), 1, path, reason)
    assert not (tmp_path / "m.skops").exists()


def test_detect_usage_errors(tiny, tmp_path):
    table, config = tiny["table"], tiny["config"]
    assert_error(
        *run_cli("detect", "train", table, "-c", config, "-o", tmp_path / "m", "--feature-set", "fft"),
        2,
        "--feature-set 'fft'",
    )
    assert_error(
        *run_cli("detect", "train", table, "-c", config, "-o", tmp_path / "m", "--detector", "nn"),
        2,
        "--detector",
        "unknown detector 'nn'",
    )
    assert_error(
        *run_cli("detect", "evaluate", table, "-c", config, "-o", tmp_path / "r", "--dataset", tmp_path / "nope"),
        1,
        tmp_path / "nope",
        "--dataset is not a directory",
    )
    assert not (tmp_path / "m").exists()


# --------------------------------------------------------------------------- real processes: stderr, --debug


def _gearcm(*args, cwd=None):
    env = {**os.environ, "COLUMNS": "200"}
    return subprocess.run([*GEARCM, *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd, timeout=300)


@pytest.mark.cli
def test_subprocess_no_traceback_and_one_stderr_line(tiny, tmp_path):
    nan = bad_dataset(tiny["dataset"], tmp_path / "nan", signals=with_samples("acceleration", _nan_at(3)))
    runs = [
        (["inspect", tmp_path / "missing.mcap"], 1),
        (["features", nan, "--config", tiny["config"], "--out", tmp_path / "out", "-j", 1], 1),
        (["config", "validate", tmp_path / "missing.toml"], 2),
        (["detect", "apply", tiny["model"], tmp_path / "missing.parquet"], 1),
    ]
    for args, code in runs:
        done = _gearcm(*args)
        assert done.returncode == code, (args, done.stderr)
        assert "Traceback" not in done.stderr and "Traceback" not in done.stdout
        assert len(done.stderr.strip().splitlines()) == 1 and done.stderr.startswith("error: "), done.stderr


@pytest.mark.cli
def test_debug_shows_the_traceback(tiny, tmp_path):
    done = _gearcm("--debug", "inspect", tmp_path / "missing.mcap")
    assert done.returncode == 1
    assert "Traceback (most recent call last)" in done.stderr
    assert "DatasetFileError" in done.stderr and str(tmp_path / "missing.mcap") in done.stderr
    config = tmp_path / "bad.toml"
    config.write_text("[simulate]\nmodel = 'planetary'\n")
    done = _gearcm("--debug", "config", "validate", config)
    assert done.returncode != 0 and "Traceback" in done.stderr and "ConfigError" in done.stderr


# --------------------------------------------------------------------------- --keep-going


def test_features_keep_going_analyses_the_others_and_lists_the_failures(tiny, tmp_path):
    """One recording corrupt: the other is analysed; exit 1 with a summary of the failure."""
    from gearcm.pipelines.formats.tables import read_features

    data = copy_dataset(tiny["dataset"], tmp_path / "data")
    files = sorted(data.glob("*.mcap"))
    files[0].write_bytes(files[0].read_bytes()[:200])  # now disagrees with the manifest
    args = ("features", data, "--config", tiny["config"], "--jobs", 1)
    code, out, crash = run_cli(*args, "--out", tmp_path / "strict")
    assert_error(code, out, crash, 1, files[0].name)
    assert not (tmp_path / "strict" / "features.parquet").exists()
    code, out, crash = run_cli(*args, "--out", tmp_path / "out", "--keep-going")
    assert crash is None and code == 1 and "Traceback" not in out, out
    assert f"1 of {len(files)} recordings could not be analysed" in out
    assert files[0].name in out and "SHA-256 differs" in out
    frame, provenance = read_features(tmp_path / "out" / "features.parquet")
    assert set(frame["recording_id"]) == {f.stem for f in files[1:]}
    assert json.loads(provenance["gearcm.failed_recordings"])[0].startswith(str(files[0]))


def test_features_keep_going_with_nothing_usable_writes_no_table(tiny, tmp_path):
    data = bad_dataset(tiny["dataset"], tmp_path / "data", signals=with_samples("acceleration", np.zeros_like))
    code, out, crash = run_cli("features", data, "--config", tiny["config"], "--out", tmp_path / "out", "--keep-going")
    assert crash is None and code == 1, out
    assert "could not be analysed (no features table written)" in out and "constant" in out
    assert not (tmp_path / "out" / "features.parquet").exists()
