"""The features stage on several channels: `[features] channels`, prefixed columns, the
default channel, and feature sets that choose channels (issue 15, item 2)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gearcm.detect.features import feature_channels, feature_columns, feature_sets, resolve_feature_set
from gearcm.pipelines.common import section_hash
from gearcm.pipelines.config import DetectSection, FeaturesSection, load_config, parse_config, resolved
from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.formats.manifest import LIBRARY
from gearcm.pipelines.formats.mcap import Recording, Signal, write_recording
from gearcm.pipelines.formats.tables import read_features
from gearcm.pipelines.stages.features import analysed_channels, extract_features

FS, SHAFT, TEETH = 5000.0, 25.0, 16  # mesh at 400 Hz, 200 samples per revolution
UNITS = {"shaft_angle": "rad", "tacho": "1", "torque": "N m"}
ROOT = Path(__file__).resolve().parents[1]


def true_angle(n: int, phase: float = 0.0) -> np.ndarray:
    """2 pi f t + phase at t_k = k / fs: a constant-speed shaft."""
    return 2 * np.pi * SHAFT * np.arange(n) / FS + phase


#: (shaft order, amplitude) of the gear signal's tones: mesh, its first sidebands, 2nd harmonic.
GEAR_ORDERS = ((TEETH, 1.0), (TEETH - 1, 0.1), (TEETH + 1, 0.1), (2 * TEETH, 0.4))


def gear_signal(theta: np.ndarray, seed: int, fault: float = 0.0, noise: float = 0.05) -> np.ndarray:
    """Mesh harmonics with shaft-order sidebands (:data:`GEAR_ORDERS`), a once-per-revolution
    burst of size ``fault`` and white noise: a vibration channel of a gearbox turning at ``theta``."""
    rng = np.random.default_rng(seed)
    x = np.cos(TEETH * theta) * (1 + 0.2 * np.cos(theta)) + 0.4 * np.cos(2 * TEETH * theta + 0.3)
    x += fault * np.exp(-(((theta % (2 * np.pi)) - 1.0) ** 2) / 0.01) * np.cos(3 * TEETH * theta)
    return x + noise * rng.standard_normal(theta.size)


def write_dataset(
    root: Path,
    recordings: dict[str, dict[str, np.ndarray]],
    metadata: dict[str, dict] | None = None,
    sample_rate: float = FS,
) -> Path:
    """A dataset as the import and simulate stages write it: one MCAP file per recording
    (the given channels at ``sample_rate``, shaft speed and tooth count in the metadata) and
    the manifest."""
    root.mkdir(parents=True, exist_ok=True)
    entries = []
    for recording_id, channels in recordings.items():
        labels = {"recording_id": recording_id, "health": "cracked" if "cracked" in recording_id else "healthy"}
        records = {
            "gearcm.labels": labels,
            "gearcm.parameters.derived": {"shaft_frequency_hz": repr(SHAFT)},
            "gearcm.parameters.physical": {"teeth_driving": str(TEETH)},
            **(metadata or {}).get(recording_id, {}),
        }
        signals = {
            name: Signal(name, values, sample_rate, UNITS.get(name, "m/s^2")) for name, values in channels.items()
        }
        path = root / f"{recording_id}.mcap"
        sha = write_recording(path, Recording(signals, records), library=LIBRARY)
        n = next(iter(channels.values())).size
        entries.append({"file": path.name, "sha256": sha, "labels": labels, "sample_rate": sample_rate, "n_samples": n})
    manifest = {"dataset": {"format": "gearcm-dataset/1", "source": "test"}, "recordings": entries}
    (root / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True))
    return root


WINDOWS = {"delay_revolutions": 2, "extra_samples": 600, "levels": 3, "overlap": 0.5}


def section(**fields) -> FeaturesSection:
    """A [features] table of small windows (delay 400 + 600 samples), as a config gives it."""
    return parse_config({"features": {"windows": WINDOWS, **fields}}).features


@pytest.fixture(scope="module")
def two_sensors(tmp_path_factory) -> Path:
    n = int(1.2 * FS)
    theta = true_angle(n)
    recordings = {
        f"r0-{health}": {
            "sensor_1": gear_signal(theta, seed=1 + i, fault=i * 2.0),
            "sensor_2": 0.5 * gear_signal(theta + 0.7, seed=11 + i, fault=i * 0.5),
            "shaft_angle": theta,
        }
        for i, health in enumerate(("healthy", "cracked"))
    }
    return write_dataset(tmp_path_factory.mktemp("two") / "dataset", recordings)


def _features(dataset: Path, out: Path, features: FeaturesSection, **kw) -> tuple[pd.DataFrame, dict]:
    return read_features(extract_features(dataset, features, out, jobs=1, **kw))


def test_several_channels_give_prefixed_columns_equal_to_each_channel_alone(two_sensors, tmp_path):
    both, provenance = _features(two_sensors, tmp_path / "both", section(channels=["sensor_1", "sensor_2"]))
    assert feature_channels(both) == ["sensor_1", "sensor_2"]
    columns = feature_columns(both)
    assert columns and all(c.split(".", 1)[0] in ("sensor_1", "sensor_2") for c in columns)
    assert "sensor_1.wavelet.3.energy" in columns and "sensor_2.gcm.tsa.fm0" in columns
    assert "wavelet.3.energy" not in both.columns  # no unprefixed copy
    ids = ["recording_id", "window", "start_sample", "start_time", "n_samples", "delay_samples"]
    for channel in ("sensor_1", "sensor_2"):
        alone, _ = _features(two_sensors, tmp_path / channel, section(channels=[channel]))
        assert feature_channels(alone) == []  # one channel: the names of a one-channel table
        pd.testing.assert_frame_equal(both[ids], alone[ids])
        own = [c for c in columns if c.startswith(f"{channel}.")]
        assert sorted(c.removeprefix(f"{channel}.") for c in own) == feature_columns(alone)
        for column in own:  # the same numbers, bit for bit: each channel is analysed as if alone
            np.testing.assert_array_equal(both[column].to_numpy(), alone[column.removeprefix(f"{channel}.")].to_numpy())
    # the older `signal` field is the one-channel case
    by_signal, _ = _features(two_sensors, tmp_path / "signal", section(signal="sensor_2"))
    pd.testing.assert_frame_equal(by_signal, _features(two_sensors, tmp_path / "s2", section(channels=["sensor_2"]))[0])
    assert json.loads(provenance["gearcm.features_config"])["channels"] == ["sensor_1", "sensor_2"]


def test_components_of_several_channels_are_saved_under_prefixed_names(two_sensors, tmp_path):
    _features(
        two_sensors, tmp_path, section(channels=["sensor_1", "sensor_2"], methods=["wavelet"], save_components=True)
    )
    with np.load(tmp_path / "components" / "r0-cracked.npz") as saved:
        assert sorted(saved.files) == ["sensor_1.wavelet", "sensor_2.wavelet", "starts"]
        assert saved["sensor_1.wavelet"].shape[1] == 4  # 3 levels + approximation


def _recording(*names: str) -> Recording:
    return Recording({name: Signal(name, np.arange(10.0), FS, UNITS.get(name, "1")) for name in names})


def test_the_default_channel_is_acceleration_or_the_only_vibration_channel():
    default = FeaturesSection()
    assert analysed_channels(_recording("acceleration", "torque", "shaft_angle", "tacho"), default, "r") == [
        "acceleration"
    ]
    assert analysed_channels(_recording("acceleration", "sensor_1"), default, "r") == ["acceleration"]
    # a real recording with one sensor (plus a tacho): that sensor
    assert analysed_channels(_recording("sensor_1", "tacho"), default, "r") == ["sensor_1"]
    # the simulator's other outputs are not vibration
    only_model = _recording("torque", "mesh_stiffness", "shaft_angle", "tacho", "transmission_error", "mesh_force")
    with pytest.raises(DataError, match=r"r: no channel 'acceleration' .*features\.channels") as error:
        analysed_channels(only_model, default, "r")
    assert "'mesh_force'" in str(error.value)  # the channels it has
    with pytest.raises(DataError) as several:
        analysed_channels(_recording("sensor_1", "sensor_2", "tacho"), default, "data/x.mcap")
    message = str(several.value)
    assert message.startswith("data/x.mcap: ") and "['sensor_1', 'sensor_2']" in message
    assert 'channels = ["sensor_1", "sensor_2"]' in message and "features.channels" in message
    # named channels are checked against the recording
    with pytest.raises(DataError, match=r"no channel 'sensor_3' \(features\.channels\); has \['sensor_1', 'tacho'\]"):
        analysed_channels(_recording("sensor_1", "tacho"), FeaturesSection(channels=["sensor_1", "sensor_3"]), "r")
    with pytest.raises(DataError, match=r"no channel 'vibration' \(features\.signal\); has \['sensor_1'\]"):
        analysed_channels(_recording("sensor_1"), FeaturesSection(signal="vibration"), "r")
    # signal at its default is the default, however spelt (a resolved config spells it out)
    assert analysed_channels(_recording("sensor_1"), FeaturesSection(signal="acceleration"), "r") == ["sensor_1"]


def test_a_recording_with_several_sensors_and_no_channels_is_refused_by_the_stage(tmp_path):
    n = int(1.2 * FS)
    theta = true_angle(n)
    dataset = write_dataset(
        tmp_path / "ds", {"r0-healthy": {"sensor_1": gear_signal(theta, 1), "sensor_2": gear_signal(theta, 2)}}
    )
    with pytest.raises(DataError, match=r'r0-healthy\.mcap: .*add `channels = \["sensor_1", "sensor_2"\]`'):
        extract_features(dataset, section(methods=["fourier"]), tmp_path / "out", jobs=1)


@pytest.mark.parametrize(
    "channels, says",
    [
        (["Sensor 1"], "not a channel name"),
        (["sensor-1"], "not a channel name"),
        (["wavelet"], "feature-set word"),
        (["sensor_1", "gcm"], "feature-set word"),
        (["all"], "feature-set word"),
        (["label"], "feature-set word"),
        (["tacho"], "'tacho' is a shaft-angle channel, not vibration"),  # read for the angle, never analysed
        (["sensor_1", "shaft_angle"], "'shaft_angle' is a shaft-angle channel, not vibration"),
        (["sensor_1", "sensor_1"], "listed twice"),
        ([], "at least one channel"),
    ],
)
def test_bad_channel_names_are_config_errors_naming_the_field(channels, says):
    with pytest.raises(ConfigError, match=says) as error:
        parse_config({"features": {"channels": channels}})
    assert error.value.field == "features.channels"


def test_channels_and_signal_together_are_refused():
    with pytest.raises(ConfigError, match="either channels or the older signal") as error:
        parse_config({"features": {"signal": "sensor_1", "channels": ["sensor_1", "sensor_2"]}})
    assert error.value.field == "features.channels"
    # a resolved config (`gearcm config show`, a table's provenance) reads back as the same run
    config = parse_config({"features": {"channels": ["sensor_1", "sensor_2"]}})
    again = parse_config(resolved(config))
    assert again.features.configured_channels() == ["sensor_1", "sensor_2"]
    assert section_hash(resolved(again)) == section_hash(resolved(config))


# The [features] hashes of the shipped configs before channels and angle sources were added
# (gearcm 0.1 at commit 37ad62f): a table computed with them keeps its features_config_hash,
# so models trained on it still apply.
FEATURES_HASHES = {
    "paper.toml": "dc1598e9e65e7a46edd032c02bd76ca734fd131fe47c8559477ca4cec1ad0434",
    "benchmark.toml": "bac65aeb97442b5722fd3d64f4ef12f5a4c206a46cf58f2cfa7be586d46a89fe",
    "impact-paper.toml": "0f6e1f0ab92df93bcd2273100ae15f5447c567e2adc833eb1eac9731d9ec9dfd",
}


@pytest.mark.parametrize("name", sorted(FEATURES_HASHES))
def test_old_features_tables_keep_their_hash(name):
    config, _ = load_config(ROOT / "configs" / name)
    features = resolved(config)["features"]
    assert "channels" not in features and set(features["tsa"]) == {
        "points_per_revolution",
        "shaft_harmonics",
        "sidebands",
    }
    assert section_hash(features) == FEATURES_HASHES[name]
    # what the new fields say, when set, is part of the hash
    changed = parse_config({"features": {"channels": ["acceleration"]}})
    assert section_hash(resolved(changed)["features"]) != section_hash(resolved(parse_config({}))["features"])


def test_old_config_tables_are_unchanged_by_the_stage(two_sensors, tmp_path):
    """The hash in the table's provenance is the resolved section's (fields added later left
    out at their defaults), and a one-channel run names its columns as before."""
    one = parse_config({"features": {"windows": WINDOWS, "signal": "sensor_1", "methods": ["fourier"]}})
    frame, provenance = _features(two_sensors, tmp_path, one.features)
    assert provenance["gearcm.features_config_hash"] == section_hash(resolved(one)["features"])
    assert all(c.startswith("fourier.") for c in feature_columns(frame))
    assert "angle_source" not in frame.columns  # no TSA, no angle


# --------------------------------------------------------------------------- feature sets


def _two_channel_table() -> pd.DataFrame:
    columns = [
        "recording_id",
        "angle_source",
        "tracked_shaft_frequency",
        "label.health",
        "param.stiffness_harmonics.1",
        "sensor_1.mrdmd.1.damage_index",
        "sensor_1.mrdmd.1.energy",
        "sensor_1.wavelet.1.energy",
        "sensor_1.gcm.tsa.fm0",
        "sensor_3.mrdmd.2.damage_index",
        "sensor_3.wavelet.1.energy",
        "sensor_3.gcm.difference.fm4",
    ]
    return pd.DataFrame([[0.0] * len(columns)], columns=columns)


def test_feature_sets_combine_or_choose_channels():
    t = _two_channel_table()
    assert feature_columns(t) == t.columns[5:].tolist()  # ids, labels, params, angle columns are not features
    assert feature_channels(t) == ["sensor_1", "sensor_3"]
    sets = feature_sets(t)
    assert sets["wavelet"] == ["sensor_1.wavelet.1.energy", "sensor_3.wavelet.1.energy"]  # every channel's
    assert sets["sensor_3.tsa"] == ["sensor_3.gcm.difference.fm4"]
    assert resolve_feature_set(t, "sensor_1.wavelet") == ["sensor_1.wavelet.1.energy"]
    assert resolve_feature_set(t, "sensor_1.wavelet+sensor_3.tsa") == [
        "sensor_1.wavelet.1.energy",
        "sensor_3.gcm.difference.fm4",
    ]
    assert resolve_feature_set(t, "mrdmd:damage_index") == [
        "sensor_1.mrdmd.1.damage_index",
        "sensor_3.mrdmd.2.damage_index",
    ]
    assert resolve_feature_set(t, "sensor_1.mrdmd:damage_index") == ["sensor_1.mrdmd.1.damage_index"]
    assert resolve_feature_set(t, "sensor_3.all") == [c for c in feature_columns(t) if c.startswith("sensor_3.")]
    assert resolve_feature_set(t, "all") == feature_columns(t)
    with pytest.raises(ValueError, match=r"no channel 'sensor_2'; its channels are \['sensor_1', 'sensor_3'\]"):
        resolve_feature_set(t, "sensor_2.wavelet")
    with pytest.raises(ValueError, match="unknown feature set 'sensor_1.spectrogram'"):
        resolve_feature_set(t, "sensor_1.spectrogram")
    one_channel = pd.DataFrame(columns=["wavelet.1.energy"])
    with pytest.raises(ValueError, match="one-channel table"):
        resolve_feature_set(one_channel, "sensor_1.wavelet")
    assert list(feature_sets(one_channel)) == ["mrdmd", "wavelet", "fourier", "tsa", "emd"]  # as before


@pytest.mark.parametrize(
    "name, says",
    [
        ("sensor_1.spectrogram", "unknown feature set"),
        ("Sensor 1.wavelet", "not a channel name"),
        ("wavelet.wavelet", "feature-set word"),
        ("tacho.wavelet", "shaft-angle channel"),
        ("sensor_1.mrdmd:", "name at least one feature"),
    ],
)
def test_detect_config_checks_channel_feature_sets(name, says):
    assert DetectSection(feature_sets=["sensor_1.wavelet", "sensor_2.all", "sensor_1.mrdmd:damage_index+wavelet"])
    with pytest.raises(ConfigError, match=says) as error:
        parse_config({"detect": {"feature_sets": [name]}})
    assert error.value.field == "detect.feature_sets"
