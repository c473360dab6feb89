"""A shaft angle for every recording: the recorded angle, a tacho, order tracking, or the
nominal speed (`[features.tsa] angle_source`; issue 15, item 3)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_features_channels import FS, GEAR_ORDERS, SHAFT, TEETH, UNITS, gear_signal, section, true_angle, write_dataset

from gearcm.detect.features import feature_columns
from gearcm.features.order_tracking import track_shaft_angle
from gearcm.features.tsa import tacho_pulse_times, time_synchronous_average
from gearcm.pipelines.errors import DataError
from gearcm.pipelines.formats.mcap import Recording, Signal
from gearcm.pipelines.formats.tables import read_features
from gearcm.pipelines.stages.features import extract_features, recording_shaft_angle, tacho_pulses_per_revolution
from gearcm.simulate.recording import tacho_pulses

N = int(4 * FS)
PHASE = 0.25 * 2 * np.pi  # the record starts a quarter revolution after a tacho mark


def _recording(channels: dict[str, np.ndarray], metadata=None, attachments=None, sample_rate=FS) -> Recording:
    signals = {name: Signal(name, x, sample_rate, UNITS.get(name, "m/s^2")) for name, x in channels.items()}
    return Recording(signals, metadata or {}, attachments or {})


def _angle(recording: Recording, **tsa):
    return recording_shaft_angle(recording, section(tsa=tsa), ["acceleration"], SHAFT, TEETH, "rec.mcap")


@pytest.fixture(scope="module")
def channels() -> dict[str, np.ndarray]:
    theta = true_angle(N, PHASE)
    return {"acceleration": gear_signal(theta, 1), "shaft_angle": theta, "tacho": tacho_pulses(theta, 1)}


@pytest.mark.parametrize(
    "available, chosen",
    [
        (("acceleration", "shaft_angle", "tacho"), "shaft_angle"),  # exact; the tacho is its sampled version
        (("acceleration", "shaft_angle"), "shaft_angle"),
        (("acceleration", "tacho"), "tacho"),
        (("acceleration",), "tracked"),
    ],
)
def test_auto_takes_the_best_angle_the_recording_has(channels, available, chosen):
    angle = _angle(_recording({name: channels[name] for name in available}))
    assert angle.source == chosen and angle.reason is None
    assert angle.angle.shape == (N,)
    if chosen == "shaft_angle":  # the recorded channel itself, untouched
        np.testing.assert_array_equal(angle.angle, channels["shaft_angle"])
    # every source measures the same shaft: one revolution per 1 / SHAFT s, within an angle
    # error far below one revolution
    turns = (angle.angle[-1] - angle.angle[0]) / (2 * np.pi)
    assert turns == pytest.approx(SHAFT * (N - 1) / FS, abs=0.05)


def test_a_forced_source_is_used_or_refused(channels):
    every = _recording(channels)
    assert _angle(every, angle_source="tacho").source == "tacho"
    assert _angle(every, angle_source="tracked").source == "tracked"
    nominal = _angle(every, angle_source="nominal")
    assert nominal.source == "nominal"
    np.testing.assert_allclose(nominal.angle, 2 * np.pi * SHAFT * np.arange(N) / FS, rtol=0, atol=0)
    bare = _recording({"acceleration": channels["acceleration"]})
    for source in ("tacho", "shaft_angle"):
        with pytest.raises(DataError, match=rf"rec.mcap: no channel '{source}' \(features.tsa.angle_source"):
            _angle(bare, angle_source=source)


def test_tracking_without_a_clear_ridge_falls_back_to_the_nominal_speed():
    noise = np.random.default_rng(0).standard_normal(N)  # no mesh harmonic to follow
    angle = _angle(_recording({"acceleration": noise}))
    assert angle.source == "nominal" and angle.tracked_frequency is None
    assert angle.reason.startswith("order tracking on 'acceleration': ")
    np.testing.assert_array_equal(angle.angle, 2 * np.pi * SHAFT * np.arange(N) / FS)


def test_forced_tracking_without_a_clear_ridge_is_refused_not_replaced():
    """angle_source = "tracked" is the tracked angle or a DataError naming the recording, the
    field and the tracker's reason; only "auto" falls back to the nominal speed."""
    noise = _recording({"acceleration": np.random.default_rng(0).standard_normal(N)})  # no mesh harmonic
    reason = _angle(noise).reason.removeprefix("order tracking on 'acceleration': ")
    with pytest.raises(DataError) as error:
        _angle(noise, angle_source="tracked")
    message = str(error.value)
    assert message.startswith("rec.mcap: ") and "features.tsa.angle_source = 'tracked'" in message
    assert f"order tracking on 'acceleration' failed: {reason}" in message
    assert error.value.path == "rec.mcap" and error.value.field == "features.tsa.angle_source"


def test_the_tracked_angle_is_the_order_trackers_on_the_tracking_channel():
    """The stage hands the whole record to track_shaft_angle (tests/test_order_tracking.py
    validates it) with [features.tsa.order_tracking] and the tracking channel; the speed it
    reports is the tracked one, 3 % above the nominal speed of the metadata."""
    theta = 1.03 * true_angle(N, PHASE)
    recording = _recording({"acceleration": gear_signal(theta, 3), "other": gear_signal(theta, 4)})
    features = section(tsa={"tracking_channel": "other", "order_tracking": {"frame_revolutions": 6}})
    angle = recording_shaft_angle(recording, features, ["acceleration"], SHAFT, TEETH, "rec.mcap")
    expected = track_shaft_angle(recording.signals["other"].samples, FS, SHAFT, TEETH, features.tsa.tracking_params())
    assert angle.source == "tracked"
    np.testing.assert_array_equal(angle.angle, expected.shaft_angle)
    # the mean speed within one STFT resolution of the shaft order tracked, 1 / (T Z), T = 6 / f_0
    assert angle.tracked_frequency == expected.mean_shaft_frequency
    assert abs(angle.tracked_frequency - 1.03 * SHAFT) < SHAFT / (6 * TEETH) < 0.03 * SHAFT
    with pytest.raises(DataError, match=r"no channel 'nope' \(features.tsa.tracking_channel\)"):
        recording_shaft_angle(recording, section(tsa={"tracking_channel": "nope"}), ["acceleration"], SHAFT, TEETH, "r")


def test_pulses_per_revolution_come_from_the_recording_else_the_config():
    tsa = section(tsa={"tacho_pulses_per_revolution": 3}).tsa
    imported = _recording({"tacho": np.zeros(4)}, metadata={"gearcm.import": {"tacho_pulses_per_revolution": "4"}})
    assert tacho_pulses_per_revolution(imported, tsa) == 4
    config = {"simulate": {"sensor": {"tacho_pulses_per_revolution": 2}}}
    simulated = _recording(
        {"tacho": np.zeros(4)}, attachments={"config.resolved.json": ("a", json.dumps(config).encode())}
    )
    assert tacho_pulses_per_revolution(simulated, tsa) == 2
    assert tacho_pulses_per_revolution(_recording({"tacho": np.zeros(4)}), tsa) == 3


# Angle error of a tacho angle at constant speed f, sample rate fs. A mark between samples j
# and j + 1 is a one-sample pulse at j + 1 (simulate.recording.tacho_pulses), read at
# j + 1/2 (tacho_pulse_times): each pulse time is off by at most 1/(2 fs), its angle by
# pi f / fs. Between pulses (spacing h ~ 1 / (f P)) the PCHIP cubic departs from the chord
# by h (4/27) (|d_p - s| + |d_p+1 - s|), its slopes d within the neighbouring chords'
# slopes s = (2 pi / P) / h, which differ by at most (2 pi / P) (2 / fs) / h^2: by
# (32 pi / 27) f / fs in all. Beyond the first and last pulse the end chord's slope error
# over at most one spacing adds 2 pi f / fs to the pulse's pi f / fs.
INSIDE = (np.pi + 32 * np.pi / 27) * 1.02  # x f / fs; 2 % for h a sample shorter than 1 / (f P)
OUTSIDE = 3 * np.pi * 1.02


def _spline_bound(sample_rate: float) -> float:
    """Two cubic-spline evaluations of the gear signal: 2 (5/384) sum_k A_k (2 pi k f / fs)^4."""
    return 2 * (5 / 384) * sum(a * (2 * np.pi * k * SHAFT / sample_rate) ** 4 for k, a in GEAR_ORDERS)


#: sum_k k A_k: the gear signal's largest slope per radian of shaft angle
ORDER_WEIGHT = sum(k * a for k, a in GEAR_ORDERS)


@pytest.mark.parametrize("per_rev", [1, 2, 5])
def test_a_tacho_angle_is_the_true_angle_within_the_pulse_timing_bound(per_rev):
    theta = true_angle(N, PHASE)
    metadata = {"gearcm.import": {"tacho_pulses_per_revolution": str(per_rev)}}
    x = gear_signal(theta, 1, noise=0.0)
    recording = _recording({"acceleration": x, "tacho": tacho_pulses(theta, per_rev)}, metadata)
    angle = _angle(recording)
    assert angle.source == "tacho"
    # angle 0 is the first pulse: the offset from the true angle is a whole number of pulses
    spacing = 2 * np.pi / per_rev
    error = angle.angle - theta
    error -= spacing * np.round(np.median(error) / spacing)
    pulses = tacho_pulse_times(recording.signals["tacho"].samples, FS)
    assert pulses.size == pytest.approx(SHAFT * per_rev * N / FS, abs=1)
    inside = (np.arange(N) >= pulses[0] * FS) & (np.arange(N) <= pulses[-1] * FS)
    assert np.max(np.abs(error[inside])) <= INSIDE * SHAFT / FS
    assert np.max(np.abs(error)) <= OUTSIDE * SHAFT / FS
    # the bound is not loose by orders of magnitude: the error reaches a fifth of it
    assert np.max(np.abs(error[inside])) > 0.2 * INSIDE * SHAFT / FS
    # The TSA of x = sum_k A_k cos(k theta + phi_k) resampled at theta + e, |e| <= E, moves
    # by at most E sum_k k A_k at each point (the revolutions start at a pulse: inside);
    # the two cubic-spline evaluations add their interpolation error.
    reference = angle.angle - error  # the true angle, counted from the same pulse
    true_tsa = time_synchronous_average(x, FS, shaft_angle=reference).average
    tacho_tsa = time_synchronous_average(x, FS, shaft_angle=angle.angle).average
    deviation = np.max(np.abs(tacho_tsa - true_tsa))
    assert deviation <= INSIDE * SHAFT / FS * ORDER_WEIGHT + _spline_bound(FS)


def test_a_tacho_gives_the_tsa_indicators_of_the_true_angle(tmp_path):
    """The features stage on a tacho-only and an angle-only recording of the same signal:
    every window's TSA rms differs by at most what the angle error allows. For
    x = sum_k A_k cos(k theta + phi_k) resampled at theta + e, |e| <= E, each TSA point
    moves by at most E sum_k k A_k, and the rms by no more; the two cubic-spline evaluations
    add 2 (5/384) sum_k A_k (2 pi k f / fs)^4 at most (noise-free, so nothing else differs)."""
    fs = 50_000.0
    n = int(2 * fs)
    theta = 2 * np.pi * SHAFT * np.arange(n) / fs + PHASE
    x = gear_signal(theta, 1, noise=0.0)
    dataset = write_dataset(
        tmp_path / "ds",
        {
            "r0-angle": {"acceleration": x, "shaft_angle": theta},
            "r0-tacho": {"acceleration": x, "tacho": tacho_pulses(theta, 1)},
        },
        sample_rate=fs,
    )
    frame, provenance = read_features(extract_features(dataset, section(methods=["tsa"]), tmp_path / "out", jobs=1))
    by = {rid: part.set_index("window") for rid, part in frame.groupby("recording_id")}
    assert set(by["r0-angle"]["angle_source"]) == {"shaft_angle"} and set(by["r0-tacho"]["angle_source"]) == {"tacho"}
    assert json.loads(provenance["gearcm.angle_sources"]) == {
        "r0-angle": {"source": "shaft_angle"},
        "r0-tacho": {"source": "tacho"},
    }
    spline = _spline_bound(fs)
    bound = INSIDE * SHAFT / fs * ORDER_WEIGHT + spline  # the revolutions start at a pulse: inside
    true_rms = np.sqrt(sum(a**2 for _, a in GEAR_ORDERS) / 2)  # Parseval: the TSA of x is x
    np.testing.assert_allclose(by["r0-angle"]["gcm.tsa.rms"], true_rms, rtol=0, atol=spline)
    deviation = (by["r0-tacho"]["gcm.tsa.rms"] - by["r0-angle"]["gcm.tsa.rms"]).abs()
    assert len(deviation) == len(by["r0-angle"]) > 5 and deviation.max() <= bound


def test_every_recording_gets_tsa_indicators_and_its_source_is_recorded(tmp_path):
    theta = true_angle(N, PHASE)
    x = gear_signal(theta, 1)
    dataset = write_dataset(
        tmp_path / "ds",
        {
            "a-healthy": {"acceleration": x, "shaft_angle": theta, "tacho": tacho_pulses(theta, 1)},
            "b-healthy": {"acceleration": x},  # a real recording without a tacho: tracked
            "c-healthy": {"acceleration": np.random.default_rng(5).standard_normal(N)},  # nothing to track
        },
    )
    frame, provenance = read_features(extract_features(dataset, section(methods=["tsa"]), tmp_path / "out", jobs=1))
    sources = frame.groupby("recording_id")["angle_source"].unique().map(list).to_dict()
    assert sources == {"a-healthy": ["shaft_angle"], "b-healthy": ["tracked"], "c-healthy": ["nominal"]}
    tracked = frame.groupby("recording_id")["tracked_shaft_frequency"].first()
    assert np.isnan(tracked["a-healthy"]) and np.isnan(tracked["c-healthy"])
    assert tracked["b-healthy"] == pytest.approx(SHAFT, abs=SHAFT / (8 * TEETH))
    assert "angle_source" not in feature_columns(frame) and "tracked_shaft_frequency" not in feature_columns(frame)
    assert frame[feature_columns(frame)].notna().all().all()  # gcm.* for every recording
    record = json.loads(provenance["gearcm.angle_sources"])
    assert record["a-healthy"] == {"source": "shaft_angle"}
    assert record["b-healthy"]["source"] == "tracked" and "reason" not in record["b-healthy"]
    assert record["c-healthy"]["source"] == "nominal" and record["c-healthy"]["reason"].startswith("order tracking on")


def test_angles_that_cannot_be_used_are_data_errors(channels):
    backwards = dict(channels, shaft_angle=channels["shaft_angle"][::-1].copy())
    with pytest.raises(DataError, match="'shaft_angle' does not increase at every sample"):
        _angle(_recording(backwards))
    silent = {"acceleration": channels["acceleration"], "tacho": np.zeros(N)}
    with pytest.raises(DataError, match="'tacho' holds 0 pulse"):
        _angle(_recording(silent))
    short = {"acceleration": channels["acceleration"], "tacho": channels["tacho"][: N // 2]}
    with pytest.raises(DataError, match=r"channel 'tacho' \(5000 Hz, 10000 samples\) does not match 'acceleration'"):
        _angle(_recording(short))


def test_the_order_tracking_table_is_the_libraries_params():
    """[features.tsa.order_tracking] has OrderTrackingParams' fields and defaults, and its
    checks, reported at the field."""
    from dataclasses import fields

    from gearcm.features.order_tracking import OrderTrackingParams
    from gearcm.pipelines.config import parse_config
    from gearcm.pipelines.config.schema import OrderTrackingSection
    from gearcm.pipelines.errors import ConfigError

    assert list(OrderTrackingSection.model_fields) == [f.name for f in fields(OrderTrackingParams)]
    assert OrderTrackingSection().params() == OrderTrackingParams()
    assert section(tsa={"order_tracking": {"mesh_harmonic": 2}}).tsa.tracking_params().mesh_harmonic == 2
    with pytest.raises(ConfigError, match="frame_revolutions must be a finite number >= 2, got 1.5") as error:
        parse_config({"features": {"tsa": {"order_tracking": {"frame_revolutions": 1.5}}}})
    assert error.value.field == "features.tsa.order_tracking.frame_revolutions"
    with pytest.raises(ConfigError) as error:
        parse_config({"features": {"tsa": {"angle_source": "encoder"}}})
    assert error.value.field == "features.tsa.angle_source"
