"""`gearcm import`: real recordings (CSV, WAV, MAT, ROS 2 MCAP) into a dataset that the
features and detect stages read unchanged.

Every source file is built with the library users' tools use: pandas for CSV,
scipy.io.wavfile / scipy.io.savemat, and mcap_ros2.writer with the ROS 2 message
definitions of sensor_msgs/msg/Imu and std_msgs/msg/Float64MultiArray. The signals are
gear-mesh vibration: mesh harmonics plus noise; a cracked tooth adds a decaying resonance
burst once per revolution (higher kurtosis, impulsive wavelet levels).
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.io
import typer
from mcap_ros2.writer import Writer as Ros2Writer
from scipy.io import wavfile
from typer.testing import CliRunner

from gearcm.pipelines.cli.importing import import_command
from gearcm.pipelines.common import sha256_file
from gearcm.pipelines.config import DetectSection, FeaturesSection, WindowsSection
from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.formats.mcap import read_recording
from gearcm.pipelines.formats.recordings import ImportOptions
from gearcm.pipelines.formats.tables import read_features
from gearcm.pipelines.stages.detect import apply_model, evaluate_features, train_model
from gearcm.pipelines.stages.features import extract_features
from gearcm.pipelines.stages.importing import ImportFailures, import_dataset

FS = 5000.0  # Hz
RPM = 1500.0  # shaft 25 Hz
TEETH = 20  # mesh 500 Hz
N = 6000  # 1.2 s, 30 revolutions

# ROS 2 message definitions (ros2/common_interfaces; comments left out), as rosbag2 stores them.
IMU_MSGDEF = """\
std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
"""
ARRAY_MSGDEF = """\
MultiArrayLayout  layout
float64[]         data
================================================================================
MSG: std_msgs/MultiArrayLayout
MultiArrayDimension[] dim
uint32 data_offset
================================================================================
MSG: std_msgs/MultiArrayDimension
string label
uint32 size
uint32 stride
"""
STRING_MSGDEF = "string data\n"

FEATURES = FeaturesSection(
    methods=["wavelet", "fourier"],
    windows=WindowsSection(delay_revolutions=2, extra_samples=300, levels=3, overlap=0.5),
)


def gear_vibration(cracked: bool, seed: int, n: int = N) -> np.ndarray:
    """Acceleration (n,) m/s^2 at FS: three mesh harmonics and noise; cracked: plus a 1.8 kHz
    burst decaying in 1.5 ms once per revolution."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    shaft = RPM / 60.0
    theta = 2 * np.pi * shaft * t
    x = 4.0 * np.sin(TEETH * theta) + 1.5 * np.sin(2 * TEETH * theta + 0.3) + 0.6 * np.sin(3 * TEETH * theta + 1.1)
    x += 0.3 * rng.standard_normal(n)
    if cracked:
        since = (t - 0.1 / shaft) % (1.0 / shaft)  # s since the cracked tooth last meshed
        x += 6.0 * np.exp(-since / 1.5e-3) * np.sin(2 * np.pi * 1800.0 * since)
    return x


# --------------------------------------------------------------------------- writers


def write_csv(path: Path, x: np.ndarray, *, time: bool = True) -> None:
    frame = pd.DataFrame({"time": np.arange(x.size) / FS, "acc": x} if time else {"acc": x})
    frame.to_csv(path, index=False, float_format="%.17g")


def write_imu_bag(path: Path, x: np.ndarray, axis: str = "z", stamps_ns: np.ndarray | None = None) -> None:
    if stamps_ns is None:
        stamps_ns = np.arange(x.size, dtype=np.int64) * int(round(1e9 / FS)) + 1_700_000_000 * 10**9
    with open(path, "wb") as fh:
        writer = Ros2Writer(fh)
        schema = writer.register_msgdef("sensor_msgs/msg/Imu", IMU_MSGDEF)
        zero = [0.0] * 9
        for i, (value, stamp) in enumerate(zip(x, stamps_ns, strict=True)):
            acc = {"x": 0.1, "y": -9.81, "z": 0.2}
            acc[axis] = float(value)
            message = {
                "header": {"stamp": {"sec": int(stamp // 10**9), "nanosec": int(stamp % 10**9)}, "frame_id": "gearbox"},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                "orientation_covariance": zero,
                "angular_velocity": {"x": 0.0, "y": 0.0, "z": 0.0},
                "angular_velocity_covariance": zero,
                "linear_acceleration": acc,
                "linear_acceleration_covariance": zero,
            }
            writer.write_message("/imu/data", schema, message, log_time=int(stamp) + 5000, sequence=i)
        writer.finish()


def write_array_bag(path: Path, messages: list[list[float]], period_ns: int) -> None:
    with open(path, "wb") as fh:
        writer = Ros2Writer(fh)
        schema = writer.register_msgdef("std_msgs/msg/Float64MultiArray", ARRAY_MSGDEF)
        for i, data in enumerate(messages):
            layout = {"dim": [{"label": "samples", "size": len(data), "stride": len(data)}], "data_offset": 0}
            writer.write_message(
                "/daq/vibration", schema, {"layout": layout, "data": data}, log_time=10**9 + i * period_ns, sequence=i
            )
        writer.finish()


def write_index(path: Path, rows: list[dict]) -> Path:
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def row(file: str, health: str, **extra) -> dict:
    return {"file": file, "health": health, "shaft_speed_rpm": RPM, "teeth_driving": TEETH, "teeth_driven": 31, **extra}


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict:
    """Two imported datasets: 'train' from CSV, WAV and MAT files, 'test' from ROS 2 bags."""
    root = tmp_path_factory.mktemp("import")
    raw = root / "raw"
    raw.mkdir()
    signals = {}
    train_rows = []
    for k, health in enumerate(("healthy", "cracked")):
        cracked = health == "cracked"
        x = signals[f"csv-{health}"] = gear_vibration(cracked, seed=10 + k)
        write_csv(raw / f"run1-{health}.csv", x)
        x = signals[f"wav-{health}"] = gear_vibration(cracked, seed=20 + k)
        wavfile.write(raw / f"run2-{health}.wav", int(FS), x.astype(np.float32))
        x = signals[f"mat-{health}"] = gear_vibration(cracked, seed=30 + k)
        scipy.io.savemat(raw / f"run3-{health}.mat", {"vib": x[:, None], "rpm": np.array([[RPM]])})
        train_rows += [
            row(f"raw/run1-{health}.csv", health, scenario="bench-a", severity_percent=15 if cracked else ""),
            row(f"raw/run2-{health}.wav", health, scenario="bench-b", severity_percent=15 if cracked else ""),
            row(
                f"raw/run3-{health}.mat",
                health,
                scenario="bench-c",
                severity_percent=15 if cracked else "",
                sample_rate_hz=FS,
            ),
        ]
    # Test bags: Imu (rate from the header stamps) and Float64MultiArray, both modes.
    signals["imu-healthy"] = gear_vibration(False, seed=40)
    signals["imu-cracked"] = gear_vibration(True, seed=41)
    write_imu_bag(raw / "imu-healthy.mcap", signals["imu-healthy"])
    write_imu_bag(raw / "imu-cracked.mcap", signals["imu-cracked"])
    x = signals["array-healthy"] = gear_vibration(False, seed=42)
    write_array_bag(raw / "array-healthy.mcap", [list(b) for b in np.split(x, 60)], period_ns=20_000_000)
    x = signals["element-cracked"] = gear_vibration(True, seed=43)
    write_array_bag(raw / "element-cracked.mcap", [[1.0, float(v), -1.0] for v in x], period_ns=200_000)
    index_train = write_index(root / "train.csv", train_rows)
    index_test = write_index(
        root / "test.csv",
        [
            row("raw/imu-healthy.mcap", "healthy"),
            row("raw/imu-cracked.mcap", "cracked"),
            row("raw/array-healthy.mcap", "healthy", sample_rate_hz=FS),
        ],
    )
    index_element = write_index(root / "element.csv", [row("raw/element-cracked.mcap", "cracked")])
    train = import_dataset(index_train, root / "train", ImportOptions(column="acc", time_column="time", variable="vib"))
    test = import_dataset(index_test, root / "test", ImportOptions(axis="z"))
    element = import_dataset(index_element, root / "element", ImportOptions(element=1))
    return {
        "root": root,
        "signals": signals,
        "manifests": {"train": train, "test": test, "element": element},
        "index": {"train": index_train, "test": index_test},
    }


@pytest.fixture(scope="module")
def feature_tables(sources) -> dict:
    root = sources["root"]
    return {
        name: extract_features(root / name, FEATURES, root / f"features-{name}", jobs=1)
        for name in ("train", "test", "element")
    }


def imported(sources, dataset: str, recording_id: str):
    return read_recording(sources["root"] / dataset / f"{recording_id}.mcap")


# --------------------------------------------------------------------------- round trip


@pytest.mark.parametrize(
    "dataset, recording_id, key, precision",
    [
        ("train", "run1-healthy", "csv-healthy", np.float64),
        ("train", "run1-cracked", "csv-cracked", np.float64),
        ("train", "run2-healthy", "wav-healthy", np.float32),
        ("train", "run3-cracked", "mat-cracked", np.float64),
        ("test", "imu-healthy", "imu-healthy", np.float64),
        ("test", "array-healthy", "array-healthy", np.float64),
        ("element", "element-cracked", "element-cracked", np.float64),
    ],
)
def test_round_trip_samples_rate_and_labels(sources, dataset, recording_id, key, precision):
    recording = imported(sources, dataset, recording_id)
    signal = recording.signals["acceleration"]
    expected = sources["signals"][key].astype(precision).astype(np.float64)
    np.testing.assert_array_equal(signal.samples, expected)
    assert signal.unit == "m/s^2"
    assert signal.sample_rate == pytest.approx(FS, rel=1e-9)
    labels = recording.metadata["gearcm.labels"]
    health = key.split("-")[1]
    assert labels["recording_id"] == recording_id and labels["health"] == health
    assert labels["cracked"] == str(health == "cracked").lower()
    assert json.loads(recording.metadata["gearcm.parameters.derived"]["shaft_frequency_hz"]) == RPM / 60
    assert recording.metadata["gearcm.parameters.physical"]["teeth_driving"] == str(TEETH)
    assert recording.metadata["gearcm.parameters.physical"]["teeth_driven"] == "31"


def test_extra_index_columns_become_labels(sources):
    labels = imported(sources, "train", "run3-cracked").metadata["gearcm.labels"]
    assert labels["scenario"] == "bench-c" and labels["severity_percent"] == "15"
    assert "severity_percent" not in imported(sources, "train", "run3-healthy").metadata["gearcm.labels"]


def test_rate_sources_are_recorded(sources):
    rate_source = {
        rid: imported(sources, ds, rid).metadata["gearcm.import"]["sample_rate_source"]
        for ds, rid in [
            ("train", "run1-healthy"),
            ("train", "run2-healthy"),
            ("train", "run3-healthy"),
            ("test", "imu-healthy"),
            ("test", "array-healthy"),
            ("element", "element-cracked"),
        ]
    }
    assert rate_source == {
        "run1-healthy": "time column",
        "run2-healthy": "wav header",
        "run3-healthy": "given",
        "imu-healthy": "header stamps",
        "array-healthy": "given",
        "element-cracked": "log times",
    }


def test_manifest_is_a_dataset_manifest(sources):
    root = sources["root"]
    on_disk = json.loads((root / "train" / "manifest.json").read_text())
    assert on_disk == sources["manifests"]["train"]
    dataset = on_disk["dataset"]
    assert dataset["source"] == "import" and dataset["format"] == "gearcm-dataset/1"
    assert dataset["index_sha256"] == hashlib.sha256(sources["index"]["train"].read_bytes()).hexdigest()
    assert dataset["n_recordings"] == 6
    for entry in on_disk["recordings"]:
        assert entry["sha256"] == sha256_file(root / "train" / entry["file"])
        assert entry["n_samples"] == N
    assert [e["file"] for e in on_disk["recordings"]] == sorted(e["file"] for e in on_disk["recordings"])


def test_reimport_of_the_same_index_is_byte_identical(sources, tmp_path):
    again = import_dataset(
        sources["index"]["train"],
        sources["root"] / "train",
        ImportOptions(column="acc", time_column="time", variable="vib"),
    )
    assert again == sources["manifests"]["train"]


# --------------------------------------------------------------------------- features and detect


def test_features_and_detectors_work_unchanged(sources, feature_tables, tmp_path):
    train, _ = read_features(feature_tables["train"])
    assert set(train["label.health"]) == {"healthy", "cracked"}
    assert (train["shaft_frequency"] == RPM / 60).all() and (train["sample_rate"] == FS).all()
    # The physics: the once-per-revolution burst makes the finest wavelet level impulsive.
    kurtosis = train.groupby("label.health")["wavelet.1.kurtosis"].mean()
    assert kurtosis["cracked"] > kurtosis["healthy"] + 1.0

    model = tmp_path / "model.skops"
    summary = train_model(feature_tables["train"], DetectSection(), model, detector="logistic", feature_set="wavelet")
    assert summary["training"]["n_recordings"] == 6
    verdicts = pd.concat([apply_model(model, feature_tables[name]) for name in ("test", "element")], ignore_index=True)
    by_id = verdicts.set_index("recording_id")
    assert dict(by_id["verdict"]) == {
        "imu-healthy": "healthy",
        "imu-cracked": "cracked",
        "array-healthy": "healthy",
        "element-cracked": "cracked",
    }
    cracked = by_id.loc[["imu-cracked", "element-cracked"], "score"]
    healthy = by_id.loc[["imu-healthy", "array-healthy"], "score"]
    assert cracked.min() > healthy.max()


def test_evaluate_runs_on_imported_recordings(feature_tables):
    section = DetectSection(detectors=["logistic"], feature_sets=["wavelet"], protocols=["grouped_cv"], n_boot=20)
    result = evaluate_features(feature_tables["train"], section)
    metrics = result.metrics
    auc = metrics[(metrics["protocol"] == "grouped_cv") & (metrics["fold"] == "all") & (metrics["metric"] == "roc_auc")]
    assert len(auc) == 1 and auc["value"].iloc[0] > 0.9


def test_cli_imports_and_reports_errors_with_exit_codes(sources, tmp_path):
    app = typer.Typer()
    app.callback()(lambda: None)
    from gearcm.pipelines.cli.app import user_errors

    app.command("import")(user_errors(import_command))
    runner = CliRunner()
    index = str(sources["index"]["train"])
    ok = runner.invoke(
        app,
        [
            "import",
            index,
            "--out",
            str(tmp_path / "ds"),
            "--column",
            "acc",
            "--time-column",
            "time",
            "--variable",
            "vib",
        ],
    )
    assert ok.exit_code == 0, ok.output
    assert "6 recordings (3 healthy, 3 cracked)" in ok.stdout
    assert (
        json.loads((tmp_path / "ds" / "manifest.json").read_text())["recordings"]
        == sources["manifests"]["train"]["recordings"]
    )

    usage = runner.invoke(app, ["import", index, "--out", str(tmp_path / "x"), "--column", "acc", "--axis", "w"])
    assert usage.exit_code == 2 and "--axis: expected x, y or z, got 'w'" in usage.stderr
    data = runner.invoke(
        app, ["import", index, "--out", str(tmp_path / "y"), "--column", "vibration", "--time-column", "time"]
    )
    assert data.exit_code == 1
    assert "value column 'vibration' not found; available columns: time, acc" in data.stderr
    assert "run1-healthy.csv" in data.stderr and "line 2" in data.stderr


# --------------------------------------------------------------------------- source formats in detail


def test_int16_wav_is_scaled_to_full_scale_then_by_scale_and_units(tmp_path):
    x = gear_vibration(True, seed=5)
    pcm = np.round(x / 20.0 * 32767).astype(np.int16)
    stereo = np.column_stack([np.zeros_like(pcm) + 7, pcm])
    wavfile.write(tmp_path / "pcm.wav", int(FS), stereo)
    index = write_index(tmp_path / "index.csv", [row("pcm.wav", "cracked")])
    with pytest.raises(DataError, match=r"has 2 channels; choose one with --channel 0\.\.1"):
        import_dataset(index, tmp_path / "a", ImportOptions())
    # Full scale 1.0 = 2 g: --scale 2 --units g.
    import_dataset(index, tmp_path / "b", ImportOptions(channel=1, scale=2.0, units="g"))
    got = read_recording(tmp_path / "b" / "pcm.mcap").signals["acceleration"].samples
    np.testing.assert_array_equal(got, pcm / 32768.0 * 2.0 * 9.80665)


def test_mat_variable_choice_and_matrix_channels(tmp_path):
    x = gear_vibration(False, seed=6)
    scipy.io.savemat(tmp_path / "two.mat", {"a": x, "b": np.vstack([x, -x])})  # b: 2 x N, time along rows' length
    index = write_index(tmp_path / "index.csv", [row("two.mat", "healthy", sample_rate_hz=FS)])
    with pytest.raises(
        DataError, match=r"2 numeric variables; choose one with --variable \(a 1x6000 double, b 2x6000 double\)"
    ):
        import_dataset(index, tmp_path / "a", ImportOptions())
    with pytest.raises(DataError, match=r"no variable 'c'; variables: a 1x6000 double"):
        import_dataset(index, tmp_path / "a", ImportOptions(variable="c"))
    import_dataset(index, tmp_path / "b", ImportOptions(variable="b", channel=1))
    np.testing.assert_array_equal(read_recording(tmp_path / "b" / "two.mcap").signals["acceleration"].samples, -x)


def test_float64_array_whole_arrays_need_a_rate(tmp_path):
    write_array_bag(tmp_path / "blocks.mcap", [[0.0, 1.0, 2.0, 3.0]] * 4, period_ns=10**6)
    index = write_index(tmp_path / "index.csv", [row("blocks.mcap", "healthy")])
    with pytest.raises(ConfigError, match="carry no per-sample times; give --sample-rate") as info:
        import_dataset(index, tmp_path / "out", ImportOptions())
    assert info.value.exit_code == 2


# --------------------------------------------------------------------------- bad input


def _bad(tmp_path: Path, rows: list[dict], options: ImportOptions, error=DataError):
    index = write_index(tmp_path / "index.csv", rows)
    with pytest.raises(error) as info:
        import_dataset(index, tmp_path / "out", options)
    return str(info.value), info.value.exit_code


CSV = ImportOptions(column="acc", sample_rate=FS)


def test_missing_index_and_missing_index_column_are_usage_errors(tmp_path):
    with pytest.raises(ConfigError, match="nothere.csv: index CSV not found") as info:
        import_dataset(tmp_path / "nothere.csv", tmp_path / "out", CSV)
    assert info.value.exit_code == 2
    pd.DataFrame([{"file": "a.csv", "health": "healthy", "teeth_driving": 20}]).to_csv(tmp_path / "i.csv", index=False)
    with pytest.raises(ConfigError, match=r"missing column\(s\) shaft_speed_rpm: speed of the monitored shaft, r/min"):
        import_dataset(tmp_path / "i.csv", tmp_path / "out", CSV)


@pytest.mark.parametrize(
    "cells, message",
    [
        ({"shaft_speed_rpm": ""}, r"line 2: shaft_speed_rpm is empty; expected speed of the monitored shaft, r/min"),
        ({"shaft_speed_rpm": "fast"}, r"line 2: shaft_speed_rpm 'fast' is not a number"),
        ({"shaft_speed_rpm": -5}, r"line 2: shaft_speed_rpm '-5(\.0)?' is not a finite number > 0"),
        ({"health": "broken"}, r"line 2: health 'broken' is not healthy or cracked"),
        ({"teeth_driving": 2.5}, r"line 2: teeth_driving '2\.5' is not a whole number >= 1"),
    ],
)
def test_bad_index_rows_name_the_line_and_field(tmp_path, cells, message):
    write_csv(tmp_path / "a.csv", gear_vibration(False, 1), time=False)
    text, code = _bad(tmp_path, [{**row("a.csv", "healthy"), **cells}], CSV)
    assert code == 1 and "index.csv" in text
    assert re.search(message, text), text


@pytest.mark.parametrize(
    "content, message",
    [
        (
            "acc\n1.0\n2.0\nabc\n4.0\n",
            r"a\.csv: data row 3: non-numeric value 'abc' in column 'acc'; expected a number",
        ),
        ("acc\n1.0\n\n2.0\n,\n3.0\n", r"a\.csv: data row 3: an empty cell in column 'acc'"),  # not the exported tail
        ("acc\n1.0\nnan\n2.0\n", r"a\.csv: data row 2: non-finite value 'nan' in column 'acc'"),
        ("acc\n1.0\ninf\n", r"a\.csv: data row 2: non-finite value 'inf' in column 'acc'"),
        ("acc\n", r"a\.csv: no data rows below the header"),
        ("acc\n3.5\n3.5\n3.5\n", r"a\.csv: the signal is constant \(3 samples, all 3\.5\); nothing to analyse"),
        ("", r"a\.csv: empty CSV file; expected a header row"),
        ("time,accel\n0,1\n", r"a\.csv: value column 'acc' not found; available columns: time, accel"),
    ],
)
def test_bad_csv_files_name_file_row_and_column(tmp_path, content, message):
    (tmp_path / "a.csv").write_text(content)
    text, code = _bad(tmp_path, [row("a.csv", "healthy")], CSV)
    assert code == 1
    assert re.search(message, text), text
    assert "(" + str(tmp_path / "index.csv") + ", line 2)" in text


def test_missing_source_file(tmp_path):
    text, code = _bad(tmp_path, [row("gone.wav", "healthy")], ImportOptions())
    assert code == 1 and f"{tmp_path / 'gone.wav'}: file not found" in text


def test_inconsistent_sample_rates(tmp_path):
    x = gear_vibration(False, 2)
    keep = np.r_[0:3000, 3001:N]  # one dropped sample
    pd.DataFrame({"time": keep / FS, "acc": x[keep]}).to_csv(tmp_path / "gap.csv", index=False)
    text, _ = _bad(tmp_path, [row("gap.csv", "healthy")], ImportOptions(column="acc", time_column="time"))
    assert "gap.csv: time column 'time': inconsistent sample rates: the time stamps are not uniform" in text
    wavfile.write(tmp_path / "w.wav", 8000, x.astype(np.float32))
    text, _ = _bad(tmp_path, [row("w.wav", "healthy")], ImportOptions(sample_rate=FS))
    assert "w.wav: inconsistent sample rates: the WAV header gives 8000 Hz, but 5000 Hz was given" in text
    stamps = (np.arange(N) * 2e5).astype(np.int64)
    stamps[100:] += 10**5  # a half-period jump
    write_imu_bag(tmp_path / "jitter.mcap", x, stamps_ns=stamps)
    text, _ = _bad(tmp_path, [row("jitter.mcap", "healthy")], ImportOptions(axis="z"))
    assert "jitter.mcap: topic '/imu/data' header stamps: inconsistent sample rates" in text
    assert "give the sample rate with --sample-rate instead" in text


def test_foreign_mcap_and_non_mcap(tmp_path):
    with open(tmp_path / "chat.mcap", "wb") as fh:
        writer = Ros2Writer(fh)
        schema = writer.register_msgdef("std_msgs/msg/String", STRING_MSGDEF)
        writer.write_message("/chatter", schema, {"data": "hello"}, log_time=1)
        writer.finish()
    text, code = _bad(tmp_path, [row("chat.mcap", "healthy")], ImportOptions(axis="x"))
    assert code == 1
    assert (
        "chat.mcap: foreign MCAP: no sensor_msgs/msg/Imu or std_msgs/msg/Float64MultiArray topic; topics: /chatter (std_msgs/msg/String)"
        in text
    )
    text, _ = _bad(tmp_path, [row("chat.mcap", "healthy")], ImportOptions(topic="/imu"))
    assert "chat.mcap: no topic '/imu'; topics: /chatter (std_msgs/msg/String)" in text
    (tmp_path / "fake.mcap").write_bytes(b"not a bag at all")
    text, _ = _bad(tmp_path, [row("fake.mcap", "healthy")], ImportOptions(axis="x"))
    assert "fake.mcap: not an MCAP file" in text


def test_imu_needs_an_axis(tmp_path):
    write_imu_bag(tmp_path / "imu.mcap", gear_vibration(False, 3)[:50])
    text, code = _bad(tmp_path, [row("imu.mcap", "healthy")], ImportOptions(), error=ConfigError)
    assert code == 2 and "choose its linear_acceleration axis with --axis x, y or z" in text


def test_matlab_v73_files_get_a_hint(tmp_path):
    # h5py is no dependency, so the v7.3 file is its defining part: the 128-byte MATLAB header
    # with version 0x0200 in a 512-byte user block, then the HDF5 signature.
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
    block = header.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    (tmp_path / "new.mat").write_bytes(block.ljust(512, b"\x00") + b"\x89HDF\r\n\x1a\n" + b"\x00" * 64)
    text, code = _bad(tmp_path, [row("new.mat", "healthy")], ImportOptions(sample_rate=FS))
    assert (
        code == 1 and "new.mat: a MATLAB v7.3 (HDF5) file, which scipy cannot read; re-save it in MATLAB as v7" in text
    )
    (tmp_path / "junk.mat").write_bytes(b"junk" * 50)
    text, _ = _bad(tmp_path, [row("junk.mat", "healthy")], ImportOptions(sample_rate=FS))
    assert "junk.mat: not a readable MATLAB .mat file" in text


def test_mat_with_infinite_values(tmp_path):
    x = gear_vibration(False, 4)
    x[17] = np.inf
    scipy.io.savemat(tmp_path / "inf.mat", {"vib": x})
    text, _ = _bad(tmp_path, [row("inf.mat", "healthy")], ImportOptions(sample_rate=FS))
    assert "inf.mat: the signal: sample 17 is inf; expected finite numbers only" in text


@pytest.mark.parametrize(
    "options, message",
    [
        (dict(axis="w"), "--axis: expected x, y or z, got 'w'"),
        (dict(sample_rate=-1.0), "--sample-rate: expected a finite rate > 0 Hz"),
        (dict(units="furlong"), "--units: unknown unit 'furlong'; expected one of m/s^2"),
        (dict(file_format="xls"), "--format: unknown format 'xls'"),
        (dict(scale=0.0), "--scale: expected a finite non-zero factor"),
    ],
)
def test_bad_options_are_usage_errors(options, message):
    with pytest.raises(ConfigError, match=message.replace("^", r"\^")) as info:
        ImportOptions(**options)
    assert info.value.exit_code == 2


def test_csv_without_a_rate_is_a_usage_error(tmp_path):
    write_csv(tmp_path / "a.csv", gear_vibration(False, 1), time=False)
    text, code = _bad(tmp_path, [row("a.csv", "healthy")], ImportOptions(column="acc"), error=ConfigError)
    assert code == 2 and "a CSV file needs its sample rate" in text


def test_duplicate_recording_ids(tmp_path):
    write_csv(tmp_path / "a.csv", gear_vibration(False, 1), time=False)
    (tmp_path / "b").mkdir()
    write_csv(tmp_path / "b" / "a.csv", gear_vibration(True, 1), time=False)
    text, _ = _bad(tmp_path, [row("a.csv", "healthy"), row("b/a.csv", "cracked")], CSV)
    assert "line 3: recording_id 'a' is already used on line 2" in text


# --------------------------------------------------------------------------- keep going and overwriting


def test_keep_going_imports_the_other_rows_and_lists_failures(tmp_path):
    write_csv(tmp_path / "good.csv", gear_vibration(False, 1), time=False)
    write_csv(tmp_path / "also.csv", gear_vibration(True, 2), time=False)
    (tmp_path / "bad.csv").write_text("acc\n1\nx\n")
    index = write_index(
        tmp_path / "index.csv",
        [
            row("good.csv", "healthy"),
            row("bad.csv", "cracked"),
            row("also.csv", "cracked"),
            row("good.csv", "sick", recording_id="g2"),
        ],
    )
    with pytest.raises(DataError, match="bad.csv: data row 2"):
        import_dataset(index, tmp_path / "strict", CSV)
    assert not (tmp_path / "strict" / "manifest.json").exists()

    with pytest.raises(ImportFailures) as info:
        import_dataset(index, tmp_path / "out", CSV, keep_going=True)
    error = info.value
    assert error.exit_code == 1 and [line for line, _ in error.failures] == [3, 5]
    assert "2 of 4 recordings failed to import (2 imported, listed in the manifest)" in str(error)
    assert "bad.csv: data row 2" in str(error) and "line 5: health 'sick'" in str(error)
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest == error.manifest and [e["file"] for e in manifest["recordings"]] == ["also.mcap", "good.mcap"]


def test_refuses_to_overwrite_another_dataset_unless_forced(sources, tmp_path):
    out = tmp_path / "ds"
    write_csv(tmp_path / "a.csv", gear_vibration(False, 1), time=False)
    index = write_index(tmp_path / "index.csv", [row("a.csv", "healthy")])
    import_dataset(index, out, CSV)
    with pytest.raises(DataError, match="holds a dataset of another config") as info:
        import_dataset(index, out, ImportOptions(column="acc", sample_rate=2 * FS))
    assert info.value.exit_code == 1
    manifest = import_dataset(index, out, ImportOptions(column="acc", sample_rate=2 * FS), force=True)
    assert manifest["recordings"][0]["sample_rate"] == 2 * FS


def test_never_overwrites_a_source_file(tmp_path):
    write_imu_bag(tmp_path / "bag.mcap", gear_vibration(False, 3)[:100])
    before = (tmp_path / "bag.mcap").read_bytes()
    index = write_index(tmp_path / "index.csv", [row("bag.mcap", "healthy")])
    with pytest.raises(DataError, match="would be overwritten by the imported recording"):
        import_dataset(index, tmp_path, ImportOptions(axis="z"))
    assert (tmp_path / "bag.mcap").read_bytes() == before


# --------------------------------------------------------------------------- gearcm run / evaluate on recordings


RECORDINGS_RUN = """
[run]
name = "bench-rig"

[recordings]
index = "train.csv"
column = "acc"
time_column = "time"
variable = "vib"

[features]
methods = ["wavelet", "fourier"]

[features.windows]
delay_revolutions = 2
extra_samples = 300
levels = 3

[detect]
detectors = ["logistic"]
feature_sets = ["wavelet"]
protocols = ["grouped_cv"]
n_boot = 20
"""


@pytest.mark.slow
def test_run_and_evaluate_import_the_recordings_of_a_config(sources, tmp_path):
    """[recordings] puts an import stage first; a changed source file re-imports it."""
    import shutil

    from gearcm.pipelines.cli import app
    from gearcm.pipelines.run.lock import read_lock
    from gearcm.pipelines.run.pipeline import run_pipeline

    root = tmp_path / "rig"
    shutil.copytree(sources["root"] / "raw", root / "raw")
    shutil.copy(sources["index"]["train"], root / "train.csv")
    config = root / "rig.toml"
    config.write_text(RECORDINGS_RUN)
    out = tmp_path / "run"
    outcome = run_pipeline(config, out)
    assert [s.name for s in outcome.stages if s.ran] == ["import", "features", "evaluate"]
    manifest = json.loads((out / "dataset" / "manifest.json").read_text())
    by_file = {e["file"]: e["sha256"] for e in sources["manifests"]["train"]["recordings"]}
    assert {e["file"]: e["sha256"] for e in manifest["recordings"]} == by_file  # same bytes as gearcm import
    report = json.loads((out / "report" / "report.json").read_text())
    auc = [m["value"] for m in report["metrics"] if m["fold"] == "all" and m["metric"] == "roc_auc"]
    assert auc and auc[0] > 0.9
    # nothing changed: nothing runs; a re-recorded file: import reruns and names it
    lines: list[str] = []
    assert not [s for s in run_pipeline(config, out, log=lines.append).stages if s.ran]
    write_csv(root / "raw" / "run1-cracked.csv", gear_vibration(True, seed=99))
    lines.clear()
    outcome = run_pipeline(config, out, log=lines.append)
    assert [s.name for s in outcome.stages if s.ran][0] == "import"
    assert any("recording raw/run1-cracked.csv changed" in line for line in lines)
    assert "import" in read_lock(out)["stages"]
    # the scheduled evaluation works on them unchanged
    db = tmp_path / "history.sqlite"
    result = CliRunner().invoke(app, ["evaluate", str(config), "--out", str(out), "--db", str(db)])
    assert result.exit_code == 0, result.output
    assert "history: run 1 appended" in result.output


def test_a_recordings_table_is_checked_like_gearcm_import_at_config_load(tmp_path):
    """[recordings] options gearcm import would refuse are refused when the config loads."""
    from gearcm.pipelines.config import load_config

    config = tmp_path / "rig.toml"
    config.write_text(RECORDINGS_RUN.replace('variable = "vib"', 'variable = "vib"\nunits = "furlongs"'))
    with pytest.raises(ConfigError, match=r"recordings\.units: unknown unit 'furlongs'"):
        load_config(config)
    config.write_text(RECORDINGS_RUN.replace('variable = "vib"', 'variable = "vib"\nscale = 0.0'))
    with pytest.raises(ConfigError, match=r"recordings\.scale: expected a finite non-zero factor"):
        load_config(config)


# --------------------------------------------------------------------------- what exporters write

SPECTRAQUEST_EXCERPT = Path(__file__).parent / "data" / "spectraquest" / "h30hz0-excerpt.csv"


def test_the_spectraquest_excerpt_imports_with_its_trailing_empty_rows(tmp_path):
    """The excerpt (tests/data/spectraquest/README.md) ends, as every file of the dataset,
    in two rows of empty cells: they are dropped and the summary says so."""
    text = SPECTRAQUEST_EXCERPT.read_text()
    assert text.endswith(",,,\n,,,\n")  # the fixture is intact
    data_rows = [line for line in text.splitlines()[1:] if line.replace(",", "").strip()]
    import shutil

    shutil.copy(SPECTRAQUEST_EXCERPT, tmp_path / "h30hz0.csv")
    index = write_index(tmp_path / "index.csv", [row("h30hz0.csv", "healthy", sample_rate_hz=FS)])
    options = replace(CSV, column="sensor 1")
    manifest = import_dataset(index, tmp_path / "out", options)
    entry = manifest["recordings"][0]
    assert entry["n_samples"] == len(data_rows) == 2002
    assert entry["notes"] == ["dropped 2 trailing empty rows"]
    recording = read_recording(tmp_path / "out" / entry["file"])
    first = float(data_rows[0].split(",")[0])
    assert recording.signals["acceleration"].samples[0] == pytest.approx(first * options.scale)
    assert recording.metadata["gearcm.import"]["dropped_empty_rows"] == "2"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("a,b\n1,2\n,\n3,4\n", "data row 2: an empty cell in column 'a'"),  # an empty row before data
        ("a,b\n1,2\n,5\n,,\n", "data row 2: an empty cell in column 'a'"),  # an empty cell, then the empty tail
    ],
)
def test_empty_cells_that_are_not_the_exported_tail_stay_errors(tmp_path, content, message):
    (tmp_path / "a.csv").write_text(content)
    index = write_index(tmp_path / "index.csv", [row("a.csv", "healthy", sample_rate_hz=FS)])
    with pytest.raises(DataError, match=message):
        import_dataset(index, tmp_path / "out", replace(CSV, column="a"))


# --------------------------------------------------------------------------- several channels and a tacho


def _cli():
    from gearcm.pipelines.cli.app import user_errors

    app = typer.Typer()
    app.callback()(lambda: None)
    app.command("import")(user_errors(import_command))
    return app


def test_the_spectraquest_layout_imports_one_channel_per_sensor_column(tmp_path):
    """The four accelerometer columns of the SpectraQuest files, with the command of
    docs/import.md: channels sensor_1..sensor_4 holding exactly the CSV's numbers."""
    import shutil

    shutil.copy(SPECTRAQUEST_EXCERPT, tmp_path / "h30hz0.csv")
    index = write_index(tmp_path / "index.csv", [row("h30hz0.csv", "healthy")])
    columns = ["sensor 1", "sensor 2", "sensor 3", "sensor 4"]
    args = ["import", str(index), "--out", str(tmp_path / "sq")]
    args += [a for c in columns for a in ("--column", c)] + ["--sample-rate", "12906", "--units", "1"]
    result = CliRunner().invoke(_cli(), args)
    assert result.exit_code == 0, result.output
    assert (
        "h30hz0: healthy, 2002 samples x 4 channels (sensor_1, sensor_2, sensor_3, sensor_4) at 12906 Hz"
        in result.stdout
    )
    assert "dropped 2 trailing empty rows" in result.stdout

    data_rows = [line.split(",") for line in SPECTRAQUEST_EXCERPT.read_text().splitlines()[1:-2]]
    recording = read_recording(tmp_path / "sq" / "h30hz0.mcap")
    assert sorted(recording.signals) == ["sensor_1", "sensor_2", "sensor_3", "sensor_4"]
    for k in range(4):
        signal = recording.signals[f"sensor_{k + 1}"]
        np.testing.assert_array_equal(signal.samples, [float(cells[k]) for cells in data_rows])
        assert signal.unit == "1" and signal.sample_rate == 12906.0
    facts = recording.metadata["gearcm.import"]
    assert json.loads(facts["signal_channels"]) == ["sensor_1", "sensor_2", "sensor_3", "sensor_4"]
    assert json.loads(facts["columns"]) == columns
    entry = json.loads((tmp_path / "sq" / "manifest.json").read_text())["recordings"][0]
    assert entry["channels"] == ["sensor_1", "sensor_2", "sensor_3", "sensor_4"] and entry["n_samples"] == 2002


def test_several_wav_channels_and_a_tacho_channel(tmp_path):
    """--channel 0 --channel 1: one channel each, scaled alike; --tacho-channel 2 is kept as read."""
    x = gear_vibration(False, seed=7)
    pulses = (np.arange(N) % 40 == 0).astype(np.float64)  # 125 Hz, 5 per revolution of the 25 Hz shaft
    pcm = np.round(np.column_stack([x / 20.0, -x / 40.0, 0.5 * pulses]) * 32767).astype(np.int16)
    wavfile.write(tmp_path / "three.wav", int(FS), pcm)
    index = write_index(tmp_path / "index.csv", [row("three.wav", "healthy")])
    options = ImportOptions(channel=[0, 1], tacho_channel=2, pulses_per_revolution=5, scale=2.0, units="g")
    manifest = import_dataset(index, tmp_path / "out", options)
    assert manifest["recordings"][0]["channels"] == ["channel_0", "channel_1", "tacho"]
    recording = read_recording(tmp_path / "out" / "three.mcap")
    for k in (0, 1):
        signal = recording.signals[f"channel_{k}"]
        np.testing.assert_array_equal(signal.samples, pcm[:, k] / 32768.0 * 2.0 * 9.80665)
        assert signal.unit == "m/s^2"
    tacho = recording.signals["tacho"]
    np.testing.assert_array_equal(tacho.samples, pcm[:, 2] / 32768.0)  # full scale 1.0, no --scale or --units
    assert tacho.unit == "1" and tacho.n_samples == N and tacho.sample_rate == FS
    facts = recording.metadata["gearcm.import"]
    assert facts["channels"] == "[0, 1]" and facts["tacho_channel"] == "2"
    assert facts["tacho_pulses_per_revolution"] == "5"
    assert json.loads(facts["signal_channels"]) == ["channel_0", "channel_1"]


def test_mat_matrix_signals_and_tacho(tmp_path):
    """A 3 x N matrix (time along the longer axis): columns 0 and 2 signals, 1 the tacho."""
    x = gear_vibration(True, seed=8)
    pulses = (np.arange(N) % 200 == 0).astype(np.float64)
    scipy.io.savemat(tmp_path / "m.mat", {"daq": np.vstack([x, pulses, 0.5 * x + 1.0])})
    index = write_index(tmp_path / "index.csv", [row("m.mat", "cracked", sample_rate_hz=FS)])
    import_dataset(index, tmp_path / "out", ImportOptions(channel=(0, 2), tacho_channel=1, units="mm/s^2"))
    recording = read_recording(tmp_path / "out" / "m.mcap")
    assert sorted(recording.signals) == ["channel_0", "channel_2", "tacho"]
    np.testing.assert_array_equal(recording.signals["channel_0"].samples, x * 1e-3)
    np.testing.assert_array_equal(recording.signals["channel_2"].samples, (0.5 * x + 1.0) * 1e-3)
    np.testing.assert_array_equal(recording.signals["tacho"].samples, pulses)
    assert recording.metadata["gearcm.import"]["tacho_pulses_per_revolution"] == "1"  # the default


def test_tacho_column_round_trip_gives_the_shaft_speed(tmp_path):
    """A CSV tacho column comes back bit for bit as the channel tacho, with its pulses per
    revolution in gearcm.import (the option, or the row's index cell); the pulse times of
    features.tsa then give the shaft frequency of the index row."""
    from gearcm.features.tsa import shaft_frequency_from_pulses, tacho_pulse_times
    from gearcm.simulate.recording import tacho_pulses

    x = gear_vibration(False, seed=9)
    shaft_angle = 2 * np.pi * (RPM / 60.0) * np.arange(N) / FS
    for k in (2, 3):
        frame = pd.DataFrame({"acc": x, "tach": 5.0 * tacho_pulses(shaft_angle, k)})
        frame.to_csv(tmp_path / f"k{k}.csv", index=False, float_format="%.17g")
    index = write_index(
        tmp_path / "index.csv",
        [row("k2.csv", "healthy"), row("k3.csv", "healthy", tacho_pulses_per_revolution=3)],
    )
    import_dataset(index, tmp_path / "out", replace(CSV, tacho_column="tach", pulses_per_revolution=2))
    for k in (2, 3):
        recording = read_recording(tmp_path / "out" / f"k{k}.mcap")
        assert sorted(recording.signals) == ["acceleration", "tacho"]
        np.testing.assert_array_equal(recording.signals["acceleration"].samples, x)
        tacho = recording.signals["tacho"]
        np.testing.assert_array_equal(tacho.samples, 5.0 * tacho_pulses(shaft_angle, k))
        facts = recording.metadata["gearcm.import"]
        assert facts["tacho_pulses_per_revolution"] == str(k) and facts["tacho_column"] == "tach"
        assert facts["signal_channels"] == '["acceleration"]'
        pulses_per_rev = int(facts["tacho_pulses_per_revolution"])
        times = tacho_pulse_times(tacho.samples, tacho.sample_rate)
        # pulses land on the first sample after each mark: within one sample period of it
        assert shaft_frequency_from_pulses(times, pulses_per_rev) == pytest.approx(RPM / 60.0, rel=2 / N)


@pytest.mark.parametrize(
    "options, field, message",
    [
        (
            dict(column=["sensor 1", "Sensor-1"]),
            "column",
            "columns 'sensor 1' and 'Sensor-1' both give the channel name 'sensor_1'",
        ),
        (dict(column=["a", "Tacho"]), "column", "column 'Tacho' gives the channel name 'tacho', which is reserved"),
        (dict(column=["a", "shaft angle"]), "column", "gives the channel name 'shaft_angle', which is reserved"),
        (dict(column=["a", "Wavelet"]), "column", "gives the channel name 'wavelet', which is reserved"),
        (dict(column=["a", "GCM"]), "column", "gives the channel name 'gcm', which is reserved"),
        (dict(column=["a", "all"]), "column", "gives the channel name 'all', which is reserved"),
        (dict(column=["a", "Label"]), "column", "gives the channel name 'label', which is reserved"),
        (dict(column=["a", "param"]), "column", "gives the channel name 'param', which is reserved"),
        (dict(column=["a", "EMD"]), "column", "gives the channel name 'emd', which is reserved"),
        (dict(column=["a", "(%)"]), "column", "column '(%)' gives no channel name"),
        (dict(column="acc", tacho_column="ACC"), "tacho_column", "'ACC' is also a signal column"),
        (dict(channel=[1, 1]), "channel", "channel 1 is given more than once"),
        (dict(channel=[0, -1]), "channel", "expected an index >= 0, got -1"),
        (dict(channel=[0, 1], tacho_channel=1), "tacho_channel", "1 is also a signal channel"),
        (dict(tacho_channel=-2), "tacho_channel", "expected an index >= 0, got -2"),
        (dict(pulses_per_revolution=0), "pulses_per_revolution", "expected a whole number >= 1, got 0"),
    ],
)
def test_channel_name_collisions_are_usage_errors_naming_the_option(options, field, message):
    with pytest.raises(ConfigError) as info:
        ImportOptions(**options)
    flag = {"column": "--column", "tacho_column": "--tacho-column", "channel": "--channel"}.get(
        field, {"tacho_channel": "--tacho-channel", "pulses_per_revolution": "--pulses-per-revolution"}.get(field)
    )
    assert str(info.value).startswith(f"{flag}: ") and message in str(info.value)
    assert info.value.field == field and info.value.exit_code == 2


def test_import_and_features_reserve_the_same_channel_names():
    """One list: a channel name the import refuses is one features.channels refuses, and
    back: the feature-set words (sets, gcm, all, label, param) and the angle channels."""
    from gearcm.detect.features import RESERVED_CHANNEL_NAMES, channel_name_problem
    from gearcm.pipelines.formats.recordings import RESERVED_CHANNELS

    assert RESERVED_CHANNELS is RESERVED_CHANNEL_NAMES
    words = {"mrdmd", "wavelet", "fourier", "tsa", "emd", "gcm", "all", "label", "param", "shaft_angle", "tacho"}
    assert RESERVED_CHANNEL_NAMES == words
    for name in sorted(words | {"sensor_1", "acceleration", "torque"}):
        try:
            ImportOptions(column=["a", name])
            imported = True
        except ConfigError:
            imported = False
        assert imported == (channel_name_problem(name) is None) == (name not in words), name


def test_the_command_line_refuses_colliding_columns(tmp_path):
    index = write_index(tmp_path / "index.csv", [row("a.csv", "healthy")])
    args = ["import", str(index), "--out", str(tmp_path / "o"), "--column", "acc x", "--column", "ACC-X"]
    result = CliRunner().invoke(_cli(), args + ["--sample-rate", "5000"])
    assert result.exit_code == 2
    assert "--column: columns 'acc x' and 'ACC-X' both give the channel name 'acc_x'" in result.stderr
    assert not (tmp_path / "o").exists()


def test_one_signal_is_acceleration_whatever_its_name(tmp_path):
    """Reserved names concern channels named after columns: one column is `acceleration`."""
    (tmp_path / "a.csv").write_text("tacho,x\n1,0\n2,0\n4,0\n")
    index = write_index(tmp_path / "index.csv", [row("a.csv", "healthy", sample_rate_hz=FS)])
    import_dataset(index, tmp_path / "out", ImportOptions(column=["tacho"]))
    recording = read_recording(tmp_path / "out" / "a.mcap")
    assert list(recording.signals) == ["acceleration"]
    np.testing.assert_array_equal(recording.signals["acceleration"].samples, [1.0, 2.0, 4.0])


def test_a_tacho_that_is_the_default_signal_channel_is_refused(tmp_path):
    wavfile.write(tmp_path / "mono.wav", int(FS), gear_vibration(False, 3).astype(np.float32))
    text, code = _bad(tmp_path, [row("mono.wav", "healthy")], ImportOptions(tacho_channel=0))
    assert code == 1 and "mono.wav: the WAV file: --tacho-channel 0 is the signal channel too" in text


def test_bad_cells_of_a_second_column_and_a_constant_tacho_name_them(tmp_path):
    (tmp_path / "a.csv").write_text("p,q,t\n1,2,0\n3,x,1\n5,6,0\n")
    text, _ = _bad(tmp_path, [row("a.csv", "healthy")], ImportOptions(column=["p", "q"], sample_rate=FS))
    assert "a.csv: data row 2: non-numeric value 'x' in column 'q'" in text
    (tmp_path / "a.csv").write_text("p,q,t\n1,2,0\n3,2,0\n5,2,0\n")
    text, _ = _bad(tmp_path, [row("a.csv", "healthy")], ImportOptions(column=["p", "q"], sample_rate=FS))
    assert "a.csv: the signal 'q' is constant (3 samples, all 2.0)" in text
    text, _ = _bad(tmp_path, [row("a.csv", "healthy")], ImportOptions(column="p", tacho_column="t", sample_rate=FS))
    assert "a.csv: the tacho signal is constant" in text
    text, _ = _bad(tmp_path, [row("a.csv", "healthy")], ImportOptions(column="p", tacho_column="rpm", sample_rate=FS))
    assert "a.csv: tacho column 'rpm' not found; available columns: p, q, t" in text


# The import hashes of gearcm before --column / --channel could repeat and the tacho options
# existed, for two index files and option sets (computed with that code's _import_hash:
# section_hash of the index SHA-256 and dataclasses.asdict of its 11-field ImportOptions).
OLD_IMPORT_HASHES = {
    "csv": (
        ImportOptions(column="acc", sample_rate=5000.0),
        "27616de04ccf42e8d813f1850c3e3d916d5e120aea58fc38063629b0fab473d8",
    ),
    "wav": (
        ImportOptions(channel=1, scale=2.0, units="g"),
        "c42a885657e52097e5580e23c1507398dddf726a936b99b845051639b840832a",
    ),
}


@pytest.mark.parametrize("fmt", sorted(OLD_IMPORT_HASHES))
def test_a_single_signal_import_is_unchanged(tmp_path, fmt):
    """One --column / --channel: the channel acceleration, the old options record and the old
    import hash (so existing datasets are not refused as 'another config')."""
    options, old_hash = OLD_IMPORT_HASHES[fmt]
    (tmp_path / "index.csv").write_bytes(
        f"file,health,shaft_speed_rpm,teeth_driving\na.{fmt},healthy,1500,20\n".encode()
    )
    x = gear_vibration(False, seed=11)
    if fmt == "csv":
        write_csv(tmp_path / "a.csv", x, time=False)
    else:
        wavfile.write(tmp_path / "a.wav", int(FS), np.column_stack([x, -x]).astype(np.float32))
    manifest = import_dataset(tmp_path / "index.csv", tmp_path / "out", options)
    assert manifest["dataset"]["config_hash"] == old_hash
    assert manifest["dataset"]["options"] == {
        "file_format": None,
        "column": options.column,
        "time_column": None,
        "sample_rate": options.sample_rate,
        "channel": options.channel,
        "variable": None,
        "topic": None,
        "axis": None,
        "element": None,
        "units": options.units,
        "scale": options.scale,
    }
    assert "channels" not in manifest["recordings"][0]
    recording = read_recording(tmp_path / "out" / "a.mcap")
    assert list(recording.signals) == ["acceleration"]
    assert "tacho_pulses_per_revolution" not in recording.metadata["gearcm.import"]
    # the same signal given as a one-element list is the same import
    listed = replace(options, column=[options.column]) if fmt == "csv" else replace(options, channel=[1])
    assert listed == options
    assert import_dataset(tmp_path / "index.csv", tmp_path / "out", listed)["dataset"]["config_hash"] == old_hash


def test_tacho_options_change_the_import_hash(tmp_path):
    """An option added later is left out of the hash only while at its default."""
    write_csv(tmp_path / "a.csv", gear_vibration(False, 1), time=False)
    index = write_index(tmp_path / "index.csv", [row("a.csv", "healthy")])
    base = import_dataset(index, tmp_path / "a", CSV)["dataset"]["config_hash"]
    several = import_dataset(index, tmp_path / "b", replace(CSV, pulses_per_revolution=2))
    assert several["dataset"]["config_hash"] != base and several["dataset"]["options"]["pulses_per_revolution"] == 2


def test_a_recordings_table_takes_several_columns_and_a_tacho(tmp_path):
    """[recordings] takes the new options as gearcm import does, refuses the same values
    naming recordings.<field>, and an older table resolves (and so caches) as before."""
    from gearcm.pipelines.config import load_config
    from gearcm.pipelines.config.loader import resolved

    config = tmp_path / "rig.toml"
    config.write_text(RECORDINGS_RUN)
    old = resolved(load_config(config)[0])["recordings"]
    assert sorted(old) == [
        "axis", "channel", "column", "element", "file_format", "index", "sample_rate", "scale", "time_column", "topic",
        "units", "variable",
    ]  # fmt: skip
    config.write_text(
        RECORDINGS_RUN.replace('column = "acc"', 'column = ["sensor 1", "sensor 2"]\ntacho_column = "tach"').replace(
            'variable = "vib"', 'variable = "vib"\npulses_per_revolution = 2'
        )
    )
    section = load_config(config)[0].recordings
    options = ImportOptions(**section.model_dump(exclude={"index"}))  # as the run's import stage builds them
    assert options.columns == ("sensor 1", "sensor 2") and options.tacho_column == "tach"
    assert options.pulses_per_revolution == 2
    config.write_text(RECORDINGS_RUN.replace('column = "acc"', 'column = ["Sensor 1", "sensor_1"]'))
    with pytest.raises(ConfigError, match=r"recordings\.column: columns 'Sensor 1' and 'sensor_1' both give"):
        load_config(config)
    config.write_text(RECORDINGS_RUN.replace('variable = "vib"', 'variable = "vib"\nchannel = [0, -1]'))
    with pytest.raises(ConfigError, match=r"recordings\.channel: expected an index >= 0, got -1"):
        load_config(config)
