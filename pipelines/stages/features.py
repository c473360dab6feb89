"""The features stage: MCAP dataset in, one Parquet table of per-window features out.

One row per window: the recording id, its labels, the scenario parameters, the window's
position, and feature columns named ``<method>.<level>.<feature>``. The table carries its
provenance in the Parquet schema metadata: the dataset manifest's SHA-256, the feature
config's hash and the package version.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from gearcm import __version__
from gearcm.detect.features import feature_columns
from gearcm.features.methods import FeatureParams, WindowFeatures, WindowSizeError
from gearcm.pipelines.common import atomic_output, section_hash
from gearcm.pipelines.config import FeaturesSection
from gearcm.pipelines.errors import BatchFailures, ConfigError, DataError
from gearcm.pipelines.executors import ExecutorSpec, TaskPool
from gearcm.pipelines.formats.manifest import RecordingInput, dataset_inputs, read_manifest
from gearcm.pipelines.formats.mcap import read_recording
from gearcm.pipelines.formats.tables import COMPONENTS_DIR, FEATURES_FILE, write_features_table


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
    """One WindowFeatures per window size and worker process, shared by its recordings: the
    embedded-wavelet plan (about 1.5 s for a Table 5 window) is built once per size instead
    of once per recording. The plan is deterministic, so the features are the same bytes."""
    return WindowFeatures(params, sample_rate, shaft_frequency, teeth)


def recording_features(
    item: RecordingInput, section: FeaturesSection, components_dir: str | None
) -> list[dict[str, object]]:
    """The feature rows of one recording, one per window."""
    # One BLAS thread per worker: the workers already use every core, and oversubscribed
    # OpenBLAS threads slow the small dense solves of mrDMD several times over.
    with threadpool_limits(limits=1):
        return _recording_features(item, section, components_dir)


def recording_features_or_failure(item: RecordingInput, section: FeaturesSection, components_dir: str | None):
    """:func:`recording_features`, or the DataError's message when the recording cannot be
    used (``--keep-going``: the batch goes on and the failures are summarised after it)."""
    try:
        return recording_features(item, section, components_dir)
    except DataError as error:
        return str(error)


def _recording_features(item: RecordingInput, section: FeaturesSection, components_dir: str | None):
    recording = read_recording(item.path)
    if section.signal not in recording.signals:
        raise DataError(
            f"{item.path}: no channel {section.signal!r} (features.signal); has {sorted(recording.signals)}"
        )
    signal = recording.signals[section.signal]
    samples = np.asarray(signal.samples, dtype=np.float64)
    shaft, teeth = shaft_and_teeth(recording, item.path)
    _check_signal(item.path, section.signal, signal, shaft)
    angle = None
    if "tsa" in section.methods and "shaft_angle" in recording.signals:
        angle_signal = recording.signals["shaft_angle"]
        if angle_signal.sample_rate != signal.sample_rate or angle_signal.n_samples != signal.n_samples:
            raise DataError(
                f"{item.path}: channel 'shaft_angle' ({angle_signal.sample_rate:g} Hz, {angle_signal.n_samples} "
                f"samples) does not match {section.signal!r} ({signal.sample_rate:g} Hz, {signal.n_samples} "
                "samples); expected the same rate and length"
            )
        angle = np.asarray(angle_signal.samples, dtype=np.float64)
        if not np.all(np.isfinite(angle)):
            raise DataError(f"{item.path}: channel 'shaft_angle' holds NaN or infinite values")
    try:
        calculator = _calculator(section.params(), signal.sample_rate, shaft, teeth)
    except WindowSizeError as error:  # the window spec cannot be met at this rate and speed
        field = f"features.windows.{error.field}"
        raise ConfigError(f"{field}: {error}", field=field) from None
    except ValueError as error:
        raise ConfigError(f"features.windows: {error}", field="features.windows") from None
    starts = calculator.starts(samples.size)
    if starts.size == 0:
        raise DataError(
            f"{item.path}: {samples.size} samples are shorter than one window of {calculator.length} "
            f"(delay {calculator.delay} = {section.windows.delay_revolutions:g} revolutions + extra)"
        )
    scenario = _scenario_columns(recording, item.path)
    rows = []
    saved: dict[str, list[np.ndarray]] = {}
    for index, (start, values, components) in enumerate(calculator.windows(samples, angle)):
        row: dict[str, object] = {
            "recording_id": item.recording_id,
            "window": index,
            "start_sample": start,
            "start_time": float(signal.start_time + start / signal.sample_rate),
            "n_samples": int(calculator.length),
            "delay_samples": int(calculator.delay),
            "sample_rate": float(signal.sample_rate),
            "shaft_frequency": float(shaft),
        }
        row.update(scenario)
        row.update(values)
        rows.append(row)
        for method, stack in components.items():
            saved.setdefault(method, []).append(stack.astype(np.float32))
    if components_dir is not None and saved:
        target = Path(components_dir) / f"{item.recording_id}.npz"
        with atomic_output(target) as fh:
            np.savez_compressed(fh, starts=starts, **{m: np.stack(v) for m, v in saved.items()})
    return rows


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
        recording_features_or_failure if keep_going else recording_features,
        [(item, section, components_dir) for item in inputs],
        names=[item.recording_id for item in inputs],
        progress=progress,
    )
    failures = sorted((unusable or []) + [b for b in batches if isinstance(b, str)])
    total = len(manifest["recordings"])
    rows = [row for batch in batches if not isinstance(batch, str) for row in batch]
    if not rows:
        raise BatchFailures(
            dataset, [(None, f) for f in failures], total, "no features table written", action="could not be analysed"
        )
    frame = _table(rows)
    features_config = section.model_dump(mode="json")
    provenance = {
        "gearcm.version": __version__,
        "gearcm.dataset_manifest_sha256": manifest_sha,
        "gearcm.dataset_config_hash": str(manifest.get("dataset", {}).get("config_hash", "")),
        "gearcm.features_config_hash": section_hash(features_config),
        "gearcm.features_config": json.dumps(features_config, sort_keys=True),
        **({"gearcm.failed_recordings": json.dumps(failures)} if failures else {}),
    }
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
