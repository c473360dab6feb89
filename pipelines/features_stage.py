"""The features stage: MCAP dataset in, one Parquet table of per-window features out.

One row per window: the recording id, its labels, the scenario parameters, the window's
position, and feature columns named ``<method>.<level>.<feature>``. The table carries its
provenance in the Parquet schema metadata: the dataset manifest's SHA-256, the feature
config's hash and the package version.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from . import __version__
from .config import FeaturesSection, section_hash
from .executors import ExecutorSpec, TaskPool
from .errors import BatchFailures, ConfigError, DataError
from .mcap_io import DatasetFileError, atomic_output, read_recording, sha256_file

FEATURES_FILE = "features.parquet"
COMPONENTS_DIR = "components"


@dataclass(frozen=True)
class RecordingInput:
    """What the features stage needs of one recording."""

    recording_id: str
    path: str
    labels: dict[str, str]


def read_manifest(dataset: Path) -> tuple[dict, str]:
    """The dataset manifest and its SHA-256."""
    manifest_path = dataset / "manifest.json"
    if not manifest_path.is_file():
        raise DataError(f"{dataset}: not a gearcm dataset (no manifest.json)")
    try:
        manifest = json.loads(manifest_path.read_text())
        manifest["recordings"]
    except (ValueError, KeyError, TypeError):
        raise DataError(f"{manifest_path}: not a valid gearcm manifest") from None
    except OSError as error:
        raise DataError(f"{manifest_path}: cannot read the manifest ({error.strerror})") from None
    _check_entries(manifest_path, manifest)
    return manifest, sha256_file(manifest_path)


def _check_entries(manifest_path: Path, manifest: dict) -> None:
    """Each recording entry has a file name, a SHA-256 and labels with a recording_id."""
    entries = manifest["recordings"] if isinstance(manifest, dict) else None
    if not isinstance(entries, list):
        raise DataError(f"{manifest_path}: not a valid gearcm manifest (recordings must be a list)")
    for i, entry in enumerate(entries):
        problem = None
        if not isinstance(entry, dict):
            problem = "is not a table"
        elif not isinstance(entry.get("file"), str) or not entry["file"] or Path(entry["file"]).name != entry["file"]:
            problem = "lacks a plain 'file' name"
        elif not isinstance(entry.get("sha256"), str):
            problem = "lacks 'sha256'"
        elif not isinstance(entry.get("labels"), dict) or not isinstance(entry["labels"].get("recording_id"), str):
            problem = "lacks 'labels.recording_id'"
        if problem:
            raise DataError(f"{manifest_path}: not a valid gearcm manifest (recordings[{i}] {problem})")


def dataset_inputs(
    dataset: Path, manifest: dict, *, verify: bool = True, failures: list[str] | None = None
) -> list[RecordingInput]:
    """The recordings a manifest lists, each checked against its SHA-256. A recording that
    fails the check raises DataError, or, given a ``failures`` list, is left out and its
    message appended there."""
    inputs = []
    for entry in manifest["recordings"]:
        path = dataset / entry["file"]
        problem = None
        if not path.is_file():
            problem = f"{path}: listed in the manifest but missing"
        elif verify and sha256_file(path) != entry["sha256"]:
            problem = f"{path}: SHA-256 differs from the manifest (modified or corrupt)"
        if problem is None:
            inputs.append(RecordingInput(entry["labels"]["recording_id"], str(path), dict(entry["labels"])))
        elif failures is None:
            raise DataError(problem)
        else:
            failures.append(problem)
    return inputs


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


class WindowFeatures:
    """Computes every configured method's features on windows of one size.

    Built once per (sample rate, shaft frequency), so that per-size work such as the
    embedded-wavelet plan is reused across windows and recordings.
    """

    def __init__(self, section: FeaturesSection, sample_rate: float, shaft_frequency: float, teeth: int):
        from gearcm.features.windows import window_size

        self.section = section
        self.sample_rate = sample_rate
        self.shaft_frequency = shaft_frequency
        self.teeth = teeth
        self.spec = section.windows.spec()
        self.delay, self.length = window_size(self.spec, sample_rate, shaft_frequency)
        if self.delay < 1:
            raise ConfigError(
                f"features.windows.delay_revolutions: {self.spec.delay_revolutions:g} revolutions give a delay of "
                f"{self.delay} samples at {sample_rate:g} Hz and {shaft_frequency:g} Hz shaft speed; expected >= 1"
            )
        self._wavelet_plan = None

    def _check_levels(self) -> None:
        from gearcm.features.wavelet import WaveletParams, max_levels

        params = WaveletParams(self.section.wavelet.wavelet, self.section.wavelet.mode, self.spec.levels)
        limit = max_levels(self.length - self.delay + 1, params)
        if self.spec.levels > limit:
            raise ConfigError(
                f"features.windows.levels: {self.spec.levels} levels are too deep for windows of "
                f"{self.length} samples with delay {self.delay} (at most {limit} with {params.wavelet})"
            )

    def compute(self, window: np.ndarray, shaft_angle: np.ndarray | None) -> tuple[dict[str, float], dict[str, np.ndarray]]:
        """Features of one window (m,) and, per decomposition, its components (L, m)."""
        from gearcm.features.levels import level_features

        s = self.section
        values: dict[str, float] = {}
        components: dict[str, np.ndarray] = {}
        common = dict(
            sample_rate=self.sample_rate,
            shaft_frequency=self.shaft_frequency,
            teeth=self.teeth,
            singular_values=s.singular_values,
            delay=self.delay,
        )
        if "mrdmd" in s.methods:
            from gearcm.features.mrdmd import MrDMDParams, mrdmd

            params = MrDMDParams(
                levels=self.spec.levels,
                max_cycles=s.mrdmd.max_cycles,
                rank=s.mrdmd.rank,
                nyquist_factor=s.mrdmd.nyquist_factor,
            )
            result = mrdmd(window, self.delay, 1.0 / self.sample_rate, params)
            stack = np.vstack([lv.component for lv in result.levels] + [result.residual])
            components["mrdmd"] = stack
            values.update(level_features(stack, method="mrdmd", last_label="residual", **common))
            for lv in result.levels:
                values[f"mrdmd.{lv.level}.n_modes"] = float(lv.frequency.size)
        if "wavelet" in s.methods:
            from gearcm.features.wavelet import WaveletParams, embedded_wavelet_components, plan_embedded_wavelet

            params = WaveletParams(s.wavelet.wavelet, s.wavelet.mode, self.spec.levels)
            if self._wavelet_plan is None:
                self._check_levels()
                self._wavelet_plan = plan_embedded_wavelet(self.length, self.delay, params)
            stack = embedded_wavelet_components(window, self.delay, params, plan=self._wavelet_plan)
            components["wavelet"] = stack
            values.update(level_features(stack, method="wavelet", last_label="approx", **common))
        if "fourier" in s.methods:
            from gearcm.features.spectral import fourier_features

            values.update(fourier_features(window, self.sample_rate, self.shaft_frequency, self.teeth))
        if "tsa" in s.methods and shaft_angle is not None:
            from gearcm.features.indicators import gear_condition_indicators
            from gearcm.features.tsa import OrderFilter, TSAParams, time_synchronous_average

            tsa = time_synchronous_average(
                window,
                self.sample_rate,
                shaft_angle=shaft_angle,
                params=TSAParams(points_per_revolution=s.tsa.points_per_revolution),
            )
            order_filter = OrderFilter(
                teeth=self.teeth, shaft_harmonics=s.tsa.shaft_harmonics, sidebands=s.tsa.sidebands
            )
            values.update(gear_condition_indicators(tsa.average, order_filter))
        if "emd" in s.methods:
            from gearcm.features.emd import EMDParams, emd_features

            values.update(emd_features(window, self.sample_rate, EMDParams(max_imfs=s.emd.max_imfs)))
        return values, components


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
    from gearcm.features.windows import tile_windows

    try:
        recording = read_recording(item.path)
    except DatasetFileError as error:
        raise DataError(str(error)) from None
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
        calculator = WindowFeatures(section, signal.sample_rate, shaft, teeth)
    except ValueError as error:  # e.g. a window spec the features config cannot give
        raise ConfigError(f"features.windows: {error}") from None
    starts = tile_windows(samples.size, calculator.length, section.windows.overlap)
    if starts.size == 0:
        raise DataError(
            f"{item.path}: {samples.size} samples are shorter than one window of {calculator.length} "
            f"(delay {calculator.delay} = {section.windows.delay_revolutions:g} revolutions + extra)"
        )
    scenario = _scenario_columns(recording, item.path)
    rows = []
    saved: dict[str, list[np.ndarray]] = {}
    for index, start in enumerate(starts):
        stop = start + calculator.length
        window_angle = angle[start:stop] if angle is not None else None
        values, components = calculator.compute(samples[start:stop], window_angle)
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
    feature_columns = sorted(c for c in frame.columns if c.split(".")[0] not in ("label", "param") and "." in c)
    other = [c for c in frame.columns if c not in feature_columns]
    return frame[other + feature_columns]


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
    import pyarrow as pa
    import pyarrow.parquet as pq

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
        raise BatchFailures(dataset, [(None, f) for f in failures], total, "no features table written",
                            action="could not be analysed")
    frame = _table(rows)
    table = pa.Table.from_pandas(frame, preserve_index=False)
    features_config = section.model_dump(mode="json")
    provenance = {
        "gearcm.version": __version__,
        "gearcm.dataset_manifest_sha256": manifest_sha,
        "gearcm.dataset_config_hash": str(manifest.get("dataset", {}).get("config_hash", "")),
        "gearcm.features_config_hash": section_hash(features_config),
        "gearcm.features_config": json.dumps(features_config, sort_keys=True),
        **({"gearcm.failed_recordings": json.dumps(failures)} if failures else {}),
    }
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **provenance})
    target = out / FEATURES_FILE
    with atomic_output(target) as fh:
        pq.write_table(table, fh)
    if failures:
        raise BatchFailures(dataset, [(None, f) for f in failures], total,
                            f"the table of the other {total - len(failures)} was written to {target}",
                            action="could not be analysed")
    return target


def read_features(path: str | Path):
    """A features table and its provenance: (pandas.DataFrame, dict of str)."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except FileNotFoundError:
        raise DataError(f"{path}: features table not found") from None
    except Exception as error:  # pyarrow raises several types for a corrupt file
        raise DataError(f"{path}: not a readable Parquet features table ({error})") from None
    metadata = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items() if k.startswith(b"gearcm.")}
    return table.to_pandas(), metadata


def feature_columns(frame) -> list[str]:
    """The measured feature columns of a features table: ``<method>.<level>.<feature>``."""
    return [c for c in frame.columns if "." in c and c.split(".")[0] not in ("label", "param")]
