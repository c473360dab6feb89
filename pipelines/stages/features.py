"""The features stage: MCAP dataset in, one Parquet table of per-window features out.

One row per window: the recording id, its labels, the scenario parameters, the window's
position, where the shaft angle came from (``angle_source``, with TSA), and feature columns
named ``<method>.<level>.<feature>``, or ``<channel>.<method>.<level>.<feature>`` when
``[features] channels`` lists several channels (:func:`analysed_channels`). The shaft angle
of each recording is estimated once, on the whole record (:func:`recording_shaft_angle`).
The table carries its provenance in the Parquet schema metadata: the dataset manifest's
SHA-256, the feature config's hash, the package version and each recording's angle source.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from gearcm import __version__
from gearcm.detect.features import feature_columns
from gearcm.features.methods import FeatureParams, WindowFeatures, WindowSizeError
from gearcm.features.tsa import shaft_angle_from_pulses, tacho_pulse_times
from gearcm.pipelines.common import atomic_output, section_hash
from gearcm.pipelines.config import FeaturesSection, resolved
from gearcm.pipelines.config.schema import TSASection
from gearcm.pipelines.errors import BatchFailures, ConfigError, DataError
from gearcm.pipelines.executors import ExecutorSpec, TaskPool
from gearcm.pipelines.formats.manifest import RecordingInput, dataset_inputs, read_manifest
from gearcm.pipelines.formats.mcap import read_recording
from gearcm.pipelines.formats.tables import COMPONENTS_DIR, FEATURES_FILE, write_features_table
from gearcm.simulate.recording import CHANNEL_UNITS


def _float(mapping: dict, key: str) -> float | None:
    try:
        return float(json.loads(mapping[key]))
    except (KeyError, ValueError, TypeError):
        return None


def shaft_and_teeth(recording, path: str) -> tuple[float, int]:
    """Shaft frequency (Hz) and tooth count of the monitored shaft, from the metadata."""
    derived = recording.metadata.get("gearcm.parameters.derived", {})
    physical = recording.metadata.get("gearcm.parameters.physical", {})
    shaft = _float(derived, "shaft_frequency_hz")
    teeth = _float(physical, "teeth_driving")
    if shaft is None or not (np.isfinite(shaft) and shaft > 0):
        raise DataError(f"{path}: no shaft frequency in the metadata (gearcm.parameters.derived)")
    if teeth is None or not (np.isfinite(teeth) and teeth >= 1):
        raise DataError(f"{path}: no tooth count in the metadata (gearcm.parameters.physical)")
    return shaft, int(teeth)


def _check_signal(path: str, name: str, signal, shaft: float) -> None:
    """DataError unless the analysed signal is finite, not constant, and sampled fast enough."""
    samples = np.asarray(signal.samples, dtype=np.float64)
    if samples.size and not np.all(np.isfinite(samples)):
        raise DataError(f"{path}: channel {name!r} holds NaN or infinite values")
    if samples.size > 1 and np.ptp(samples) == 0:
        raise DataError(f"{path}: channel {name!r} is constant; nothing to analyse")
    if not shaft < signal.sample_rate / 2:
        raise DataError(
            f"{path}: shaft frequency {shaft:g} Hz is not below half the sample rate of {name!r} "
            f"({signal.sample_rate:g} Hz); the sample rate and shaft speed are inconsistent"
        )


def _scenario_columns(recording, path: str = "recording") -> dict[str, object]:
    """Scenario parameters as typed columns: labels, then the dimensionless groups."""
    columns: dict[str, object] = {}
    for key, value in recording.metadata.get("gearcm.labels", {}).items():
        columns[f"label.{key}"] = value
    for key, value in recording.metadata.get("gearcm.parameters.dimensionless", {}).items():
        try:
            parsed = json.loads(value)
            if isinstance(parsed, list):
                for i, item in enumerate(parsed, 1):
                    columns[f"param.{key}.{i}"] = float(item)
            else:
                columns[f"param.{key}"] = float(parsed)
        except (ValueError, TypeError):
            raise DataError(
                f"{path}: metadata gearcm.parameters.dimensionless.{key} = {value!r}; expected a number "
                "or a JSON list of numbers"
            ) from None
    return columns


@functools.lru_cache(maxsize=4)
def _calculator(params: FeatureParams, sample_rate: float, shaft_frequency: float, teeth: int) -> WindowFeatures:
    """One WindowFeatures per window size and worker process, shared by its recordings (and
    their channels): the embedded-wavelet plan (about 1.5 s for a Table 5 window) is built
    once per size instead of once per recording. The plan is deterministic, so the features
    are the same bytes."""
    return WindowFeatures(params, sample_rate, shaft_frequency, teeth)


#: Channels a recording may hold that are not vibration: the simulator's other outputs (the
#: shaft's angle and tacho, the model's torque, stiffness, transmission error, mesh force).
NON_VIBRATION_CHANNELS = frozenset(CHANNEL_UNITS) - {"acceleration"}


def analysed_channels(recording, section: FeaturesSection, path: str) -> list[str]:
    """The channels of ``recording`` whose features are computed.

    ``features.channels`` (or ``features.signal``) when the config names them, each checked
    to be in the recording; else ``acceleration`` when the recording has it, else its only
    vibration channel (not one of :data:`NON_VIBRATION_CHANNELS`). DataError otherwise,
    naming the recording, its channels and the line to add."""
    has = list(recording.signals)
    configured = section.configured_channels()
    if configured is not None:
        field = "features.channels" if section.channels is not None else "features.signal"
        missing = [name for name in configured if name not in recording.signals]
        if missing:
            raise DataError(f"{path}: no channel {missing[0]!r} ({field}); has {sorted(has)}")
        return configured
    if section.signal in recording.signals:
        return [section.signal]
    vibration = [name for name in has if name not in NON_VIBRATION_CHANNELS]
    if len(vibration) == 1:
        return vibration
    line = "channels = [" + ", ".join(f'"{name}"' for name in vibration) + "]"
    if not vibration:
        raise DataError(
            f"{path}: no channel {section.signal!r} (features.signal) nor another vibration channel to analyse; "
            f"has {sorted(has)}; name the channels to analyse in features.channels"
        )
    raise DataError(
        f"{path}: no channel {section.signal!r} but {len(vibration)} vibration channels {vibration}; choose with "
        f"features.channels: add `{line}` (or some of them) to [features]"
    )


@dataclass(frozen=True)
class ShaftAngle:
    """The shaft angle of one recording and where it came from (docs/features.md).

    angle: (n,) rad, unwrapped and increasing, sampled with the analysed channels; source:
    "tacho", "shaft_angle", "tracked" or "nominal"; reason: why a preferred source was not
    used (tracking that found no clear ridge), or None; tracked_frequency: the tracked mean
    shaft speed, Hz, when source is "tracked"."""

    angle: np.ndarray
    source: str
    reason: str | None = None
    tracked_frequency: float | None = None

    def record(self) -> dict[str, object]:
        """The provenance entry: source, and the reason and tracked speed when there are."""
        entry: dict[str, object] = {"source": self.source}
        if self.reason is not None:
            entry["reason"] = self.reason
        if self.tracked_frequency is not None:
            entry["tracked_shaft_frequency"] = self.tracked_frequency
        return entry


def _angle_channel(recording, name: str, reference: str, path: str) -> np.ndarray:
    """The samples of channel ``name``, DataError unless finite and sampled as ``reference``."""
    signal, ref = recording.signals[name], recording.signals[reference]
    if signal.sample_rate != ref.sample_rate or signal.n_samples != ref.n_samples:
        raise DataError(
            f"{path}: channel {name!r} ({signal.sample_rate:g} Hz, {signal.n_samples} samples) does not match "
            f"{reference!r} ({ref.sample_rate:g} Hz, {ref.n_samples} samples); expected the same rate and length"
        )
    values = np.asarray(signal.samples, dtype=np.float64)
    if not np.all(np.isfinite(values)):
        raise DataError(f"{path}: channel {name!r} holds NaN or infinite values")
    return values


def tacho_pulses_per_revolution(recording, tsa: TSASection) -> int:
    """Pulses per revolution of the recording's tacho: what its import recorded (metadata
    ``gearcm.import``), or its simulation (``simulate.sensor`` of the attached resolved
    config), else ``features.tsa.tacho_pulses_per_revolution``."""
    recorded = _float(recording.metadata.get("gearcm.import", {}), "tacho_pulses_per_revolution")
    if recorded is None and "config.resolved.json" in recording.attachments:
        try:
            config = json.loads(recording.attachments["config.resolved.json"][1])
            recorded = float(config["simulate"]["sensor"]["tacho_pulses_per_revolution"])
        except (ValueError, KeyError, TypeError):
            recorded = None
    if recorded is not None and recorded >= 1 and recorded == int(recorded):
        return int(recorded)
    return tsa.tacho_pulses_per_revolution


def _tacho_angle(recording, tsa: TSASection, reference: str, path: str) -> np.ndarray:
    samples = _angle_channel(recording, "tacho", reference, path)
    signal = recording.signals[reference]
    pulses = tacho_pulse_times(samples, signal.sample_rate)
    if pulses.size < 2:
        raise DataError(
            f"{path}: channel 'tacho' holds {pulses.size} pulse(s); need two or more for a shaft angle "
            "(features.tsa.angle_source: choose 'tracked' or 'nominal' for this dataset)"
        )
    per_rev = tacho_pulses_per_revolution(recording, tsa)
    return shaft_angle_from_pulses(pulses, signal.n_samples, signal.sample_rate, per_rev)


def _nominal_angle(signal, shaft: float) -> np.ndarray:
    """2 pi f_shaft t at the samples t_k = k / fs (constant speed)."""
    return 2.0 * np.pi * shaft * np.arange(signal.n_samples) / signal.sample_rate


def _tracked_angle(recording, section: FeaturesSection, channels: list[str], shaft: float, teeth: int, path: str):
    from gearcm.features.order_tracking import track_shaft_angle

    name = section.tsa.tracking_channel or channels[0]
    if name not in recording.signals:
        raise DataError(f"{path}: no channel {name!r} (features.tsa.tracking_channel); has {sorted(recording.signals)}")
    samples = _angle_channel(recording, name, channels[0], path)
    signal = recording.signals[name]
    try:
        estimate = track_shaft_angle(samples, signal.sample_rate, shaft, teeth, params=section.tsa.tracking_params())
    except ValueError as error:
        if section.tsa.angle_source == "tracked":  # forced: used or refused, never replaced
            raise DataError(
                f"{path}: features.tsa.angle_source = 'tracked' but order tracking on {name!r} failed: {error}; "
                "choose 'auto' (falls back to the nominal speed) or 'nominal' for this dataset",
                path=path,
                field="features.tsa.angle_source",
            ) from None
        return ShaftAngle(_nominal_angle(signal, shaft), "nominal", f"order tracking on {name!r}: {error}")
    return ShaftAngle(
        np.asarray(estimate.shaft_angle, dtype=np.float64), "tracked", None, float(estimate.mean_shaft_frequency)
    )


def recording_shaft_angle(
    recording, section: FeaturesSection, channels: list[str], shaft: float, teeth: int, path: str
) -> ShaftAngle:
    """The shaft angle of a whole recording, from ``features.tsa.angle_source``.

    "auto" takes the first available of: the recorded ``shaft_angle`` channel (exact: a
    simulation's true angle), a ``tacho`` channel (its pulses, interpolated by
    :func:`gearcm.features.tsa.shaft_angle_from_pulses`), the angle tracked from a mesh
    harmonic of the tracking channel (:func:`gearcm.features.order_tracking.track_shaft_angle`),
    and, when tracking finds no clear ridge, the nominal constant speed 2 pi f_shaft t (the
    reason kept). A forced source is used or refused: one the recording lacks, or forced
    tracking that finds no clear ridge, is a DataError.
    """
    source = section.tsa.angle_source
    reference = recording.signals[channels[0]]
    if source == "auto":
        source = next((name for name in ("shaft_angle", "tacho") if name in recording.signals), "tracked")
    elif source in ("shaft_angle", "tacho") and source not in recording.signals:
        raise DataError(
            f"{path}: no channel {source!r} (features.tsa.angle_source = {source!r}); has {sorted(recording.signals)}"
        )
    if source == "shaft_angle":
        result = ShaftAngle(_angle_channel(recording, "shaft_angle", channels[0], path), "shaft_angle")
    elif source == "tacho":
        result = ShaftAngle(_tacho_angle(recording, section.tsa, channels[0], path), "tacho")
    elif source == "tracked":
        result = _tracked_angle(recording, section, channels, shaft, teeth, path)
    else:
        result = ShaftAngle(_nominal_angle(reference, shaft), "nominal")
    if result.angle.size > 1 and not np.all(np.diff(result.angle) > 0):
        raise DataError(
            f"{path}: the shaft angle from {result.source!r} does not increase at every sample; expected an "
            "unwrapped angle of a shaft turning forward (features.tsa.angle_source)"
        )
    return result


@dataclass(frozen=True)
class RecordingFeatures:
    """What the features stage learns of one recording: its rows (one per window) and its
    shaft angle's provenance entry (None when TSA is not computed)."""

    rows: list[dict[str, object]]
    angle: dict[str, object] | None


def recording_features(
    item: RecordingInput, section: FeaturesSection, components_dir: str | None
) -> list[dict[str, object]]:
    """The feature rows of one recording, one per window."""
    return analyse_recording(item, section, components_dir).rows


def analyse_recording(item: RecordingInput, section: FeaturesSection, components_dir: str | None) -> RecordingFeatures:
    """The feature rows of one recording and where its shaft angle came from."""
    # One BLAS thread per worker: the workers already use every core, and oversubscribed
    # OpenBLAS threads slow the small dense solves of mrDMD several times over.
    with threadpool_limits(limits=1):
        return _recording_features(item, section, components_dir)


def analyse_recording_or_failure(item: RecordingInput, section: FeaturesSection, components_dir: str | None):
    """:func:`analyse_recording`, or the DataError's message when the recording cannot be
    used (``--keep-going``: the batch goes on and the failures are summarised after it)."""
    try:
        return analyse_recording(item, section, components_dir)
    except DataError as error:
        return str(error)


def _recording_features(item: RecordingInput, section: FeaturesSection, components_dir: str | None):
    recording = read_recording(item.path)
    channels = analysed_channels(recording, section, item.path)
    signal = recording.signals[channels[0]]
    shaft, teeth = shaft_and_teeth(recording, item.path)
    samples = {}
    for name in channels:
        other = recording.signals[name]
        if other.sample_rate != signal.sample_rate or other.n_samples != signal.n_samples:
            raise DataError(
                f"{item.path}: channel {name!r} ({other.sample_rate:g} Hz, {other.n_samples} samples) does not match "
                f"{channels[0]!r} ({signal.sample_rate:g} Hz, {signal.n_samples} samples); the channels of "
                "features.channels must share rate and length"
            )
        _check_signal(item.path, name, other, shaft)
        samples[name] = np.asarray(other.samples, dtype=np.float64)
    # the angle only serves TSA: without it, no estimate (tracking takes ~0.13 s per 10^5 samples)
    shaft_angle = (
        recording_shaft_angle(recording, section, channels, shaft, teeth, item.path)
        if "tsa" in section.methods
        else None
    )
    angle = None if shaft_angle is None else shaft_angle.angle
    try:
        calculator = _calculator(section.params(), signal.sample_rate, shaft, teeth)
    except WindowSizeError as error:  # the window spec cannot be met at this rate and speed
        field = f"features.windows.{error.field}"
        raise ConfigError(f"{field}: {error}", field=field) from None
    except ValueError as error:
        raise ConfigError(f"features.windows: {error}", field="features.windows") from None
    starts = calculator.starts(signal.n_samples)
    if starts.size == 0:
        raise DataError(
            f"{item.path}: {signal.n_samples} samples are shorter than one window of {calculator.length} "
            f"(delay {calculator.delay} = {section.windows.delay_revolutions:g} revolutions + extra)"
        )
    scenario = _scenario_columns(recording, item.path)
    rows = []
    for index, start in enumerate(starts):
        row: dict[str, object] = {
            "recording_id": item.recording_id,
            "window": index,
            "start_sample": int(start),
            "start_time": float(signal.start_time + start / signal.sample_rate),
            "n_samples": int(calculator.length),
            "delay_samples": int(calculator.delay),
            "sample_rate": float(signal.sample_rate),
            "shaft_frequency": float(shaft),
        }
        if shaft_angle is not None:
            row["angle_source"] = shaft_angle.source
            if shaft_angle.tracked_frequency is not None:
                row["tracked_shaft_frequency"] = shaft_angle.tracked_frequency
        row.update(scenario)
        rows.append(row)
    # one channel: columns <method>.<level>.<feature> as always; several: <channel>.<method>...
    prefixed = len(channels) > 1
    saved: dict[str, list[np.ndarray]] = {}
    for name in channels:
        prefix = f"{name}." if prefixed else ""
        for index, (_, values, components) in enumerate(calculator.windows(samples[name], angle)):
            rows[index].update({prefix + key: value for key, value in values.items()})
            for method, stack in components.items():
                saved.setdefault(prefix + method, []).append(stack.astype(np.float32))
    if components_dir is not None and saved:
        target = Path(components_dir) / f"{item.recording_id}.npz"
        with atomic_output(target) as fh:
            np.savez_compressed(fh, starts=starts, **{m: np.stack(v) for m, v in saved.items()})
    return RecordingFeatures(rows, None if shaft_angle is None else shaft_angle.record())


def _table(rows: list[dict[str, object]]):
    import pandas as pd

    frame = pd.DataFrame(rows)
    frame = frame.sort_values(["recording_id", "window"], kind="stable").reset_index(drop=True)
    features = sorted(feature_columns(frame))
    other = [c for c in frame.columns if c not in features]
    return frame[other + features]


def extract_features(
    dataset: str | Path,
    section: FeaturesSection,
    out: str | Path,
    *,
    jobs: int | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    pool: TaskPool | None = None,
    keep_going: bool = False,
) -> Path:
    """Compute the features of every recording of ``dataset`` into ``out/features.parquet``.

    keep_going: a recording that cannot be analysed does not stop the others; the table of
    the rest is written (its metadata lists the failures) and :class:`BatchFailures`
    summarises them.

    jobs: worker processes of the default local pool; pool: another executor
    (:mod:`pipelines.executors`), which gives the same bytes."""
    dataset, out = Path(dataset), Path(out)
    manifest, manifest_sha = read_manifest(dataset)
    unusable: list[str] | None = [] if keep_going else None
    inputs = dataset_inputs(dataset, manifest, failures=unusable)
    if not inputs and not unusable:
        raise DataError(f"{dataset}: the manifest lists no recordings")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory; expected a directory for {FEATURES_FILE}")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise DataError(f"{out}: cannot create the output directory ({error.strerror})") from None
    components_dir = None
    if section.save_components:
        components_dir = str(out / COMPONENTS_DIR)
        Path(components_dir).mkdir(exist_ok=True)
    pool = pool or TaskPool(ExecutorSpec(workers=jobs))
    batches = pool.run(
        analyse_recording_or_failure if keep_going else analyse_recording,
        [(item, section, components_dir) for item in inputs],
        names=[item.recording_id for item in inputs],
        progress=progress,
    )
    failures = sorted((unusable or []) + [b for b in batches if isinstance(b, str)])
    total = len(manifest["recordings"])
    results = [batch for batch in batches if not isinstance(batch, str)]
    rows = [row for result in results for row in result.rows]
    if not rows:
        raise BatchFailures(
            dataset, [(None, f) for f in failures], total, "no features table written", action="could not be analysed"
        )
    frame = _table(rows)
    # resolved: the fields added later leave the hash of an older [features] table unchanged
    features_config = resolved(section)
    provenance = {
        "gearcm.version": __version__,
        "gearcm.dataset_manifest_sha256": manifest_sha,
        "gearcm.dataset_config_hash": str(manifest.get("dataset", {}).get("config_hash", "")),
        "gearcm.features_config_hash": section_hash(features_config),
        "gearcm.features_config": json.dumps(features_config, sort_keys=True),
        **({"gearcm.failed_recordings": json.dumps(failures)} if failures else {}),
    }
    angles = {r.rows[0]["recording_id"]: r.angle for r in results if r.angle is not None and r.rows}
    if angles:
        provenance["gearcm.angle_sources"] = json.dumps(dict(sorted(angles.items())), sort_keys=True)
    target = write_features_table(frame, provenance, out / FEATURES_FILE)
    if failures:
        raise BatchFailures(
            dataset,
            [(None, f) for f in failures],
            total,
            f"the table of the other {total - len(failures)} was written to {target}",
            action="could not be analysed",
        )
    return target
