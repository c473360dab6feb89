"""The import stage: real recordings (CSV, WAV, MATLAB .mat, ROS 2 MCAP) in, a gearcm dataset out.

An *index CSV* lists the recordings, one row each: the source file, its health label, the
shaft speed and the tooth counts, and any further label columns. :func:`import_dataset`
reads every source file into one 1-D float64 signal and its sample rate (one reader per
format, each returning a :class:`SourceSignal`), converts it to SI units and writes it as
``<recording_id>.mcap`` with the single channel ``acceleration`` (via :mod:`.mcap_io`), plus
the ``manifest.json`` that ``gearcm simulate`` writes, so that ``gearcm features`` and
``gearcm detect`` read an imported dataset exactly as a simulated one.

Formats (chosen by extension, or forced with ``ImportOptions.file_format``):

- **csv**: a header row of column names, delimiter ``,``, ``;`` or tab (detected), ``#``
  comment lines; the value column ``column``; the rate from ``sample_rate`` or from the
  uniform times (s) of ``time_column``.
- **wav**: via :func:`scipy.io.wavfile.read`; the rate from the header; integer PCM scaled
  to full scale 1.0 (uint8 ``(x - 128) / 128``, int16 ``x / 2**15``, int24/int32
  ``x / 2**31``), float kept; ``channel`` of a multi-channel file.
- **mat**: via :func:`scipy.io.loadmat` (MATLAB v4 to v7; v7.3 files are HDF5 and rejected
  with a hint); the numeric ``variable`` (default: the only one); a matrix is one signal
  per row or column, time along its longer axis, ``channel`` picks one; the rate must be
  given.
- **mcap**: a ROS 2 bag, decoded with ``mcap_ros2``. A ``sensor_msgs/msg/Imu`` topic gives
  one sample per message, ``linear_acceleration.<axis>``; its rate from the header stamps
  (checked uniform) unless given. A ``std_msgs/msg/Float64MultiArray`` topic gives either
  one sample per message, ``data[element]`` (rate from the log times unless given), or,
  without ``element``, the whole ``data`` array of each message as consecutive samples
  (the rate must then be given: the messages carry no per-sample times).

A sample rate given on the command line (or in the index column ``sample_rate_hz``, which
wins for its row) must agree to 0.1 % with a rate stored in the file (WAV header, CSV time
column); for an MCAP topic it replaces the stamps.

Values are multiplied by ``scale`` and converted from ``units`` (``m/s^2``, ``g``,
``mm/s^2``, or ``1`` for an uncalibrated signal, kept as is) to the stored unit.

Errors: a bad command line or index *structure* is a :class:`ConfigError` (exit 2); a bad
source file or index *row* a :class:`DataError` (exit 1), whose message names the file
and the index line. With ``keep_going`` the other rows are imported and
:class:`ImportFailures` lists the failed rows at the end.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Callable, Optional

import numpy as np
import typer

from gearcm import __version__
from gearcm.pipelines.errors import BatchFailures, ConfigError, DataError
from gearcm.pipelines.common import section_hash
from gearcm.pipelines.formats.torque import first_non_increasing, header_and_delimiter, locate_column, read_text
from gearcm.pipelines.errors import DatasetFileError
from gearcm.pipelines.formats.mcap import Recording, Signal, _wrap_errors, open_mcap_reader, write_recording
from gearcm.pipelines.common import atomic_write_json, sha256_file

__all__ = [
    "FORMATS",
    "INDEX_COLUMNS",
    "ImportFailures",
    "ImportOptions",
    "IndexRow",
    "SourceSignal",
    "import_command",
    "import_dataset",
    "parse_index_row",
    "rate_from_times",
    "read_csv_signal",
    "read_index",
    "read_mat_signal",
    "read_mcap_signal",
    "read_source",
    "read_wav_signal",
]

FORMATS = ("csv", "wav", "mat", "mcap")
_EXTENSIONS = {".csv": "csv", ".wav": "wav", ".mat": "mat", ".mcap": "mcap"}
SIGNAL_NAME = "acceleration"
IMPORT_FORMAT = "gearcm-import/1"
IMU_SCHEMA = "sensor_msgs/msg/Imu"
ARRAY_SCHEMA = "std_msgs/msg/Float64MultiArray"
AXES = ("x", "y", "z")

#: Units accepted by ``--units``: name -> (stored unit, factor to it).
UNITS = {
    "m/s^2": ("m/s^2", 1.0),
    "m/s2": ("m/s^2", 1.0),
    "g": ("m/s^2", 9.80665),
    "mm/s^2": ("m/s^2", 1e-3),
    "mm/s2": ("m/s^2", 1e-3),
    "1": ("1", 1.0),
}

#: Index CSV columns with a meaning of their own (every other column becomes a label);
#: the first four are required.
INDEX_COLUMNS = {
    "file": "the source file, relative to the index CSV's folder",
    "health": "healthy or cracked",
    "shaft_speed_rpm": "speed of the monitored shaft, r/min",
    "teeth_driving": "tooth count of the gear on the monitored shaft",
    "teeth_driven": "tooth count of the mating gear (optional)",
    "recording_id": "name of the recording and its .mcap file (optional; default: the file's stem)",
    "sample_rate_hz": "sample rate of this row's file, Hz (optional; overrides --sample-rate)",
}
_REQUIRED = ("file", "health", "shaft_speed_rpm", "teeth_driving")
_HEALTH = ("healthy", "cracked")
_RESERVED_LABELS = ("cracked",)  # derived from health

RATE_TOLERANCE = 1e-3  # relative: a given rate vs the file's own
STAMP_TOLERANCE = 0.1  # sample periods: how far a time stamp may lie off the uniform grid
_ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*")


# --------------------------------------------------------------------------- options and results


@dataclass(frozen=True)
class ImportOptions:
    """How to read the source files; every field applies to the rows of its format.

    file_format: one of :data:`FORMATS`, or None to choose by extension. column /
    time_column: CSV value and time (s) columns. sample_rate: Hz. channel: WAV channel or
    MAT matrix column (0-based). variable: MAT variable. topic: MCAP topic. axis:
    ``linear_acceleration`` axis of an Imu topic. element: ``data`` index of a
    Float64MultiArray topic (None: the whole array, consecutive samples). units: unit of
    the values after ``scale`` (a key of :data:`UNITS`). scale: factor applied first, e.g.
    a sensor sensitivity.
    """

    file_format: str | None = None
    column: str | None = None
    time_column: str | None = None
    sample_rate: float | None = None
    channel: int | None = None
    variable: str | None = None
    topic: str | None = None
    axis: str | None = None
    element: int | None = None
    units: str = "m/s^2"
    scale: float = 1.0

    def __post_init__(self) -> None:
        if self.file_format is not None and self.file_format not in FORMATS:
            raise ConfigError(f"--format: unknown format {self.file_format!r}; expected one of {', '.join(FORMATS)}")
        if self.sample_rate is not None and not (math.isfinite(self.sample_rate) and self.sample_rate > 0):
            raise ConfigError(f"--sample-rate: expected a finite rate > 0 Hz, got {self.sample_rate!r}")
        if not (math.isfinite(self.scale) and self.scale != 0):
            raise ConfigError(f"--scale: expected a finite non-zero factor, got {self.scale!r}")
        if self.units not in UNITS:
            raise ConfigError(f"--units: unknown unit {self.units!r}; expected one of {', '.join(UNITS)}")
        if self.axis is not None and self.axis not in AXES:
            raise ConfigError(f"--axis: expected x, y or z, got {self.axis!r}")
        for name, value in (("--channel", self.channel), ("--index", self.element)):
            if value is not None and value < 0:
                raise ConfigError(f"{name}: expected an index >= 0, got {value}")

    @property
    def stored_unit(self) -> str:
        return UNITS[self.units][0]

    @property
    def factor(self) -> float:
        """Factor from the file's values to the stored unit: scale x unit conversion."""
        return self.scale * UNITS[self.units][1]


@dataclass(frozen=True)
class SourceSignal:
    """One signal read from a source file: samples (n,) float64 in the file's units, the
    sample rate (Hz), and facts of the reading (what was chosen, where the rate came
    from) as strings, for the recording's metadata."""

    samples: np.ndarray
    sample_rate: float
    facts: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class IndexRow:
    """One row of the index CSV, checked. ``line`` is its line number in the index."""

    line: int
    source: Path
    recording_id: str
    health: str
    shaft_speed_rpm: float
    teeth_driving: int
    teeth_driven: int | None
    sample_rate: float | None
    labels: dict[str, str]

    @property
    def shaft_frequency(self) -> float:
        """Hz."""
        return self.shaft_speed_rpm / 60.0


class ImportFailures(BatchFailures):
    """Rows that failed under ``keep_going``: ``failures`` is a list of (index line,
    message); ``manifest`` is the manifest of the rows that were imported (None when none
    were, and no manifest was written)."""

    def __init__(self, index: Path, failures: list[tuple[int, str]], total: int, manifest: dict | None):
        self.manifest = manifest
        note = f"{total - len(failures)} imported, listed in the manifest" if manifest else "nothing imported"
        super().__init__(index, failures, total, note, action="failed to import")


# --------------------------------------------------------------------------- shared checks


def _agree(path: Path, stored: float, given: float | None, what: str) -> None:
    """DataError unless a given rate agrees with the file's own ``stored`` rate."""
    if given is not None and abs(given - stored) > RATE_TOLERANCE * stored:
        raise DataError(
            f"{path}: inconsistent sample rates: {what} gives {stored:g} Hz, but {given:g} Hz was given "
            "(--sample-rate or the index column sample_rate_hz)"
        )


def rate_from_times(times: np.ndarray, where: str) -> float:
    """The sample rate (Hz) of uniformly spaced times (n,) in s, n >= 2.

    The times must increase strictly and each lie within :data:`STAMP_TOLERANCE` sample
    periods of the grid ``t[0] + i / rate``, ``rate = (n - 1) / (t[-1] - t[0])``; otherwise
    DataError names ``where`` and the first offending sample.
    """
    t = np.asarray(times, dtype=np.float64)
    if t.size < 2:
        raise DataError(f"{where}: {t.size} time stamp(s); need at least 2 to find the sample rate")
    if not np.all(np.isfinite(t)):
        raise DataError(f"{where}: time stamps hold NaN or infinite values")
    i = first_non_increasing(t)
    if i is not None:
        raise DataError(
            f"{where}: time stamps must increase strictly, but sample {i} is at {t[i]!r} s after "
            f"{t[i - 1]!r} s; give the sample rate with --sample-rate instead"
        )
    rate = (t.size - 1) / (t[-1] - t[0])
    offset = np.abs(t - (t[0] + np.arange(t.size) / rate)) * rate
    worst = int(np.argmax(offset))
    if offset[worst] > STAMP_TOLERANCE:
        raise DataError(
            f"{where}: inconsistent sample rates: the time stamps are not uniform (sample {worst} lies "
            f"{offset[worst]:.2f} sample periods off the uniform grid of {rate:g} Hz; dropped or "
            "repeated samples?); give the sample rate with --sample-rate instead"
        )
    return float(rate)


def _check_samples(path: Path, samples: np.ndarray, what: str) -> np.ndarray:
    """The samples (n,) float64, or DataError when empty, non-finite or constant."""
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    if x.size == 0:
        raise DataError(f"{path}: {what} holds no samples")
    finite = np.isfinite(x)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise DataError(f"{path}: {what}: sample {i} is {float(x[i])!r}; expected finite numbers only")
    if x.size < 2 or np.ptp(x) == 0:
        raise DataError(f"{path}: {what} is constant ({x.size} samples, all {float(x[0])!r}); nothing to analyse")
    return x


def _pick_channel(path: Path, data: np.ndarray, channel: int | None, what: str, option: str) -> tuple[np.ndarray, str]:
    """One signal (n,) of ``data`` (n,) or (n, c); DataError when the choice is missing or out of range."""
    if data.ndim == 1:
        if channel not in (None, 0):
            raise DataError(f"{path}: {what} has one channel; {option} {channel} is out of range (only 0)")
        return data, "0"
    count = data.shape[1]
    if channel is None:
        if count == 1:
            return data[:, 0], "0"
        raise DataError(f"{path}: {what} has {count} channels; choose one with {option} 0..{count - 1}")
    if channel >= count:
        raise DataError(f"{path}: {what} has {count} channels; {option} {channel} is out of range (0..{count - 1})")
    return data[:, channel], str(channel)


# --------------------------------------------------------------------------- CSV


def _sniff_delimiter(path: Path) -> tuple[str, str]:
    """(delimiter, header line) from the first non-empty line not starting with ``#``."""
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        header = header_and_delimiter(fh)
    if header is None:
        raise DataError(f"{path}: empty CSV file; expected a header row of column names")
    _index, line, delimiter = header
    return delimiter, line


def _locate(path: Path, names: list[str], wanted: str, role: str) -> str:
    """The header name matching ``wanted`` (exact, then case-insensitive)."""
    return names[locate_column(names, wanted, role, DataError, path)]


def _numbers(path: Path, cells: np.ndarray, column: str) -> np.ndarray:
    """CSV cells (n,) str -> finite float64 (exact decimal parsing), DataError naming the first bad cell."""
    try:
        values = np.asarray(cells, dtype=np.float64)
    except ValueError:
        values = None
    if values is not None:
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size == 0:
            return values
        row = int(bad[0]) + 1
        raise DataError(f"{path}: data row {row}: non-finite value {cells[row - 1]!r} in column {column!r}; expected a finite number")
    for row, cell in enumerate(cells, 1):
        try:
            float(cell)
        except ValueError:
            shown = "an empty cell" if not str(cell).strip() else f"non-numeric value {cell!r}"
            raise DataError(f"{path}: data row {row}: {shown} in column {column!r}; expected a number") from None
    raise AssertionError("unreachable: some cell failed to parse")


def read_csv_signal(
    path: str | Path, column: str, *, time_column: str | None = None, sample_rate: float | None = None
) -> SourceSignal:
    """Read the value column ``column`` of a CSV file with a header row.

    The rate comes from ``sample_rate`` (Hz) or from ``time_column`` (s, uniformly spaced);
    both may be given when they agree. Returns samples (n,) in the file's units.
    """
    import pandas as pd

    path = Path(path)
    delimiter, header = _sniff_delimiter(path)
    names = [n.strip() for n in next(csv.reader([header], delimiter=delimiter))]
    value_name = _locate(path, names, column, "value")
    time_name = _locate(path, names, time_column, "time") if time_column else None
    wanted = [value_name] + ([time_name] if time_name and time_name != value_name else [])
    try:
        frame = pd.read_csv(
            path, sep=delimiter, comment="#", dtype=str, keep_default_na=False, na_filter=False,
            usecols=lambda name: name.strip() in wanted, encoding="utf-8-sig", skipinitialspace=True,
        )
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as error:
        raise DataError(f"{path}: not a readable CSV file ({error})") from None
    frame.columns = [c.strip() for c in frame.columns]
    if len(frame) == 0:
        raise DataError(f"{path}: no data rows below the header; expected samples in column {value_name!r}")
    values = _numbers(path, frame[value_name].to_numpy(), value_name)
    facts = {"column": value_name, "delimiter": delimiter}
    if time_name is None:
        if sample_rate is None:
            raise ConfigError(
                f"{path}: a CSV file needs its sample rate: give --sample-rate HZ, a sample_rate_hz "
                "column in the index, or --time-column NAME"
            )
        return SourceSignal(values, float(sample_rate), {**facts, "sample_rate_source": "given"})
    times = _numbers(path, frame[time_name].to_numpy(), time_name)
    rate = rate_from_times(times, f"{path}: time column {time_name!r}")
    _agree(path, rate, sample_rate, f"time column {time_name!r}")
    facts.update(time_column=time_name, sample_rate_source="time column", start_time_s=repr(float(times[0])))
    return SourceSignal(values, float(sample_rate) if sample_rate is not None else rate, facts)


# --------------------------------------------------------------------------- WAV


def _pcm_full_scale(data: np.ndarray) -> np.ndarray:
    """WAV samples as float64 with full scale 1.0 (integer PCM scaled, float kept)."""
    if data.dtype == np.uint8:
        return (data.astype(np.float64) - 128.0) / 128.0
    if data.dtype.kind == "i":
        return data.astype(np.float64) / float(2 ** (8 * data.dtype.itemsize - 1))
    return data.astype(np.float64)


def read_wav_signal(path: str | Path, *, channel: int | None = None, sample_rate: float | None = None) -> SourceSignal:
    """Read one channel of a WAV file; the rate is the header's (a given rate must agree).

    Integer PCM is scaled to full scale 1.0 (24-bit files, read by scipy as left-justified
    int32, too). Returns samples (n,).
    """
    from scipy.io import wavfile

    path = Path(path)
    try:
        rate, data = wavfile.read(path)
    except FileNotFoundError:
        raise DataError(f"{path}: file not found") from None
    except (ValueError, EOFError, OSError) as error:
        raise DataError(f"{path}: not a readable WAV file ({error})") from None
    values, chosen = _pick_channel(path, np.asarray(data), channel, "the WAV file", "--channel")
    _agree(path, float(rate), sample_rate, "the WAV header")
    facts = {"channel": chosen, "wav_dtype": str(data.dtype), "sample_rate_source": "wav header"}
    return SourceSignal(_pcm_full_scale(values), float(rate), facts)


# --------------------------------------------------------------------------- MATLAB


def _mat_variables(path: Path) -> list[tuple[str, tuple, str]]:
    """(name, shape, MATLAB class) of every variable; DataError for v7.3 or non-MAT files."""
    from scipy.io import whosmat

    try:
        return whosmat(path)
    except NotImplementedError:
        raise DataError(
            f"{path}: a MATLAB v7.3 (HDF5) file, which scipy cannot read; re-save it in MATLAB as v7 "
            "(save(file, 'x', '-v7')) or export the signal to CSV or WAV"
        ) from None
    except Exception as error:  # scipy raises ValueError, MatReadError, TypeError... for non-MAT files
        raise DataError(f"{path}: not a readable MATLAB .mat file ({type(error).__name__}: {error})") from None


def read_mat_signal(
    path: str | Path, *, variable: str | None = None, channel: int | None = None, sample_rate: float | None = None
) -> SourceSignal:
    """Read a numeric variable of a MATLAB .mat file (v4 to v7) as one signal (n,).

    ``variable`` defaults to the file's only numeric variable. A matrix holds one signal
    per row or column with time along its longer axis; ``channel`` picks one. The rate
    must be given (.mat files have no standard place for it).
    """
    from scipy.io import loadmat

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    variables = _mat_variables(path)
    numeric = [v for v in variables if v[2] in ("double", "single") or v[2].startswith(("int", "uint"))]
    listing = ", ".join(f"{n} {'x'.join(map(str, s))} {c}" for n, s, c in variables) or "(none)"
    if variable is None:
        if len(numeric) != 1:
            raise DataError(f"{path}: {len(numeric)} numeric variables; choose one with --variable ({listing})")
        variable = numeric[0][0]
    elif variable not in [v[0] for v in variables]:
        raise DataError(f"{path}: no variable {variable!r}; variables: {listing}")
    data = np.asarray(loadmat(path, variable_names=[variable])[variable])
    if data.dtype.kind not in "iuf":
        raise DataError(f"{path}: variable {variable!r} is {data.dtype} data; expected a real numeric array")
    data = np.atleast_1d(np.squeeze(data))
    if data.ndim > 2:
        raise DataError(f"{path}: variable {variable!r} has shape {data.shape}; expected a vector or a matrix")
    if data.ndim == 2 and data.shape[0] < data.shape[1]:
        data = data.T  # time along the longer axis
    values, chosen = _pick_channel(path, data, channel, f"variable {variable!r}", "--channel")
    if sample_rate is None:
        raise ConfigError(
            f"{path}: a .mat file needs its sample rate: give --sample-rate HZ or a sample_rate_hz column in the index"
        )
    facts = {"variable": variable, "channel": chosen, "mat_dtype": str(data.dtype), "sample_rate_source": "given"}
    return SourceSignal(values.astype(np.float64), float(sample_rate), facts)


# --------------------------------------------------------------------------- ROS 2 MCAP


def _canonical_type(name: str) -> str:
    """'sensor_msgs/Imu' -> 'sensor_msgs/msg/Imu' (ROS 1 style names in ROS 2 bags)."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


def _choose_topic(path: Path, topics: dict[str, str], topic: str | None) -> str:
    """The topic to import from ``topics`` (topic -> canonical message type)."""
    listing = ", ".join(f"{t} ({k})" for t, k in sorted(topics.items())) or "(none)"
    supported = (IMU_SCHEMA, ARRAY_SCHEMA)
    if topic is not None:
        if topic not in topics:
            raise DataError(f"{path}: no topic {topic!r}; topics: {listing}")
        if topics[topic] not in supported:
            raise DataError(f"{path}: topic {topic!r} is {topics[topic]}; expected {IMU_SCHEMA} or {ARRAY_SCHEMA}")
        return topic
    candidates = [t for t, k in sorted(topics.items()) if k in supported]
    if not candidates:
        raise DataError(f"{path}: foreign MCAP: no {IMU_SCHEMA} or {ARRAY_SCHEMA} topic; topics: {listing}")
    if len(candidates) > 1:
        raise DataError(f"{path}: several signal topics ({', '.join(candidates)}); choose one with --topic")
    return candidates[0]


def _ros2_decoders() -> list | None:
    """The mcap reader decoder factories of ROS 2 messages; None without mcap-ros2-support."""
    try:
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:
        return None
    return [DecoderFactory()]


def _decoded_messages(path: Path, reader, topic: str):
    """(log_time ns, decoded ROS 2 message) of ``topic``, in log-time order."""
    with _wrap_errors(path, "decoding ROS 2 messages"):
        return [(message.log_time, decoded) for _s, _c, message, decoded in reader.iter_decoded_messages(topics=[topic])]


def _topic_types(path: Path, reader) -> dict[str, str]:
    """topic -> canonical message type, from the MCAP summary."""
    with _wrap_errors(path, "reading the summary"):
        summary = reader.get_summary()
    if summary is None:
        raise DataError(f"{path}: MCAP file without a summary section (unfinished recording; try `mcap recover`)")
    return {
        ch.topic: _canonical_type(summary.schemas[ch.schema_id].name) if ch.schema_id in summary.schemas else "(no schema)"
        for ch in summary.channels.values()
    }


def _imu_signal(path: Path, topic: str, messages: list, axis: str | None, element: int | None, sample_rate: float | None) -> SourceSignal:
    if axis is None:
        raise ConfigError(f"{path}: topic {topic!r} is {IMU_SCHEMA}; choose its linear_acceleration axis with --axis x, y or z")
    values = np.array([getattr(m.linear_acceleration, axis) for _t, m in messages], dtype=np.float64)
    facts = {"topic": topic, "message_type": IMU_SCHEMA, "axis": axis}
    if sample_rate is not None:
        return SourceSignal(values, float(sample_rate), {**facts, "sample_rate_source": "given"})
    stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _t, m in messages], dtype=np.int64)
    rate = rate_from_times((stamps - stamps[0]) * 1e-9 if stamps.size else stamps, f"{path}: topic {topic!r} header stamps")
    return SourceSignal(values, rate, {**facts, "sample_rate_source": "header stamps", "first_stamp_ns": str(int(stamps[0]))})


def _array_signal(path: Path, topic: str, messages: list, axis: str | None, element: int | None, sample_rate: float | None) -> SourceSignal:
    facts = {"topic": topic, "message_type": ARRAY_SCHEMA}
    if element is None:
        if sample_rate is None:
            raise ConfigError(
                f"{path}: topic {topic!r}: with the whole data array of each message as consecutive samples, "
                "the messages carry no per-sample times; give --sample-rate HZ (or a sample_rate_hz index "
                "column), or take one element per message with --index N"
            )
        parts = [np.asarray(m.data, dtype=np.float64) for _t, m in messages]
        values = np.concatenate(parts) if parts else np.empty(0)
        return SourceSignal(values, float(sample_rate), {**facts, "element": "all", "sample_rate_source": "given"})
    short = [i for i, (_t, m) in enumerate(messages) if len(m.data) <= element]
    if short:
        i = short[0]
        raise DataError(f"{path}: topic {topic!r}: message {i} has {len(messages[i][1].data)} data elements; --index {element} is out of range")
    values = np.array([m.data[element] for _t, m in messages], dtype=np.float64)
    facts.update(element=str(element))
    if sample_rate is not None:
        return SourceSignal(values, float(sample_rate), {**facts, "sample_rate_source": "given"})
    log_times = np.array([t for t, _m in messages], dtype=np.int64)
    rate = rate_from_times((log_times - log_times[0]) * 1e-9 if log_times.size else log_times, f"{path}: topic {topic!r} log times")
    return SourceSignal(values, rate, {**facts, "sample_rate_source": "log times"})


def read_mcap_signal(
    path: str | Path,
    *,
    topic: str | None = None,
    axis: str | None = None,
    element: int | None = None,
    sample_rate: float | None = None,
) -> SourceSignal:
    """Read one signal (n,) from a ROS 2 MCAP bag (module docstring: Imu or Float64MultiArray).

    ``topic`` defaults to the bag's only Imu / Float64MultiArray topic.
    """
    path = Path(path)
    decoders = _ros2_decoders()
    try:
        with open_mcap_reader(path, decoder_factories=decoders or []) as reader:
            types = _topic_types(path, reader)
            chosen = _choose_topic(path, types, topic)
            kind = types[chosen]
            if decoders is None:
                raise ConfigError(
                    "reading ROS 2 MCAP files needs the mcap-ros2-support package (pip install mcap-ros2-support)"
                )
            messages = _decoded_messages(path, reader, chosen)
    except DatasetFileError as error:
        raise DataError(str(error)) from None
    if not messages:
        raise DataError(f"{path}: topic {chosen!r} has no messages")
    build = _imu_signal if kind == IMU_SCHEMA else _array_signal
    return build(path, chosen, messages, axis, element, sample_rate)


# --------------------------------------------------------------------------- dispatch


def source_format(path: Path, options: ImportOptions) -> str:
    """The format of a source file: ``options.file_format`` or its extension's."""
    if options.file_format is not None:
        return options.file_format
    fmt = _EXTENSIONS.get(path.suffix.lower())
    if fmt is None:
        raise DataError(
            f"{path}: unknown file type {path.suffix or '(no extension)'!r}; expected "
            f"{', '.join(_EXTENSIONS)} or --format {'|'.join(FORMATS)}"
        )
    return fmt


def read_source(path: Path, options: ImportOptions, sample_rate: float | None) -> SourceSignal:
    """One source file as a checked signal in the stored unit (options.factor applied)."""
    fmt = source_format(path, options)
    if not path.exists():
        raise DataError(f"{path}: file not found")
    if fmt == "csv":
        if options.column is None:
            raise ConfigError(f"{path}: a CSV file needs --column NAME (the column of the signal)")
        signal = read_csv_signal(path, options.column, time_column=options.time_column, sample_rate=sample_rate)
    elif fmt == "wav":
        signal = read_wav_signal(path, channel=options.channel, sample_rate=sample_rate)
    elif fmt == "mat":
        signal = read_mat_signal(path, variable=options.variable, channel=options.channel, sample_rate=sample_rate)
    else:
        signal = read_mcap_signal(path, topic=options.topic, axis=options.axis, element=options.element, sample_rate=sample_rate)
    what = "the signal"
    _check_samples(path, signal.samples, what)
    scaled = _check_samples(path, signal.samples * options.factor, f"{what} after --scale/--units")
    return SourceSignal(scaled, signal.sample_rate, {"format": fmt, **signal.facts})


# --------------------------------------------------------------------------- the index CSV


def read_index(index_csv: str | Path) -> tuple[list[tuple[int, dict[str, str]]], bytes]:
    """The rows of the index CSV as (line number, {column: cell}) and the file's bytes.

    Column names are stripped and lower-cased. ConfigError when the file is missing, has
    no header, repeats a column or lacks a required one (:data:`INDEX_COLUMNS`).
    """
    path = Path(index_csv)
    text, raw = read_text(path, ConfigError, "index CSV")
    text_lines = text.splitlines()
    found = header_and_delimiter(text_lines)
    if found is None:
        raise ConfigError(f"{path}: empty index CSV; expected a header row with {', '.join(_REQUIRED)}")
    header_index, header, delimiter = found
    header_line = header_index + 1
    lines = [
        (n, line) for n, line in enumerate(text_lines[header_index:], header_line)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    names = [n.strip().lower() for n in next(csv.reader([header], delimiter=delimiter))]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ConfigError(f"{path}, line {header_line}: column(s) {', '.join(repeated)} appear more than once")
    missing = [c for c in _REQUIRED if c not in names]
    if missing:
        described = "; ".join(f"{c}: {INDEX_COLUMNS[c]}" for c in missing)
        raise ConfigError(f"{path}: missing column(s) {described}; the header has: {', '.join(names)}")
    reserved = [c for c in _RESERVED_LABELS if c in names]
    if reserved:
        raise ConfigError(f"{path}: column(s) {', '.join(reserved)} are derived from health; remove them")
    rows = []
    for number, line in lines[1:]:
        cells = next(csv.reader([line], delimiter=delimiter))
        if len(cells) > len(names):
            raise ConfigError(f"{path}, line {number}: {len(cells)} cells but the header has {len(names)} columns")
        cells += [""] * (len(names) - len(cells))
        rows.append((number, {n: c.strip() for n, c in zip(names, cells)}))
    if not rows:
        raise ConfigError(f"{path}: the index CSV lists no recordings")
    return rows, raw


def _positive(where: str, cells: dict[str, str], name: str, *, required: bool, integer: bool = False):
    text = cells.get(name, "")
    if not text:
        if required:
            raise DataError(f"{where}: {name} is empty; expected {INDEX_COLUMNS[name]}")
        return None
    try:
        value = float(text)
    except ValueError:
        raise DataError(f"{where}: {name} {text!r} is not a number; expected {INDEX_COLUMNS[name]}") from None
    if not (math.isfinite(value) and value > 0) or (integer and value != int(value)):
        kind = "a whole number >= 1" if integer else "a finite number > 0"
        raise DataError(f"{where}: {name} {text!r} is not {kind}; expected {INDEX_COLUMNS[name]}")
    return int(value) if integer else value


def parse_index_row(index_csv: Path, line: int, cells: dict[str, str]) -> IndexRow:
    """Check one index row; DataError naming the index, the line and the field."""
    where = f"{index_csv}, line {line}"
    if not cells["file"]:
        raise DataError(f"{where}: file is empty; expected {INDEX_COLUMNS['file']}")
    source = Path(cells["file"])
    if not source.is_absolute():
        source = index_csv.parent / source
    health = cells["health"].lower()
    if health not in _HEALTH:
        raise DataError(f"{where}: health {cells['health']!r} is not healthy or cracked")
    recording_id = cells.get("recording_id") or source.stem
    if not _ID_PATTERN.fullmatch(recording_id):
        raise DataError(
            f"{where}: recording_id {recording_id!r} is not a valid file name (letters, digits, . _ + -); "
            "give a recording_id column"
        )
    labels = {k: v for k, v in cells.items() if k not in INDEX_COLUMNS and v}
    labels.update(recording_id=recording_id, health=health, cracked=str(health == "cracked").lower())
    return IndexRow(
        line=line,
        source=source,
        recording_id=recording_id,
        health=health,
        shaft_speed_rpm=_positive(where, cells, "shaft_speed_rpm", required=True),
        teeth_driving=_positive(where, cells, "teeth_driving", required=True, integer=True),
        teeth_driven=_positive(where, cells, "teeth_driven", required=False, integer=True),
        sample_rate=_positive(where, cells, "sample_rate_hz", required=False),
        labels=labels,
    )


# --------------------------------------------------------------------------- the dataset


def _import_hash(index_sha256: str, options: ImportOptions) -> str:
    """Identity of an import: the index CSV's bytes and the options."""
    return section_hash({"format": IMPORT_FORMAT, "index_sha256": index_sha256, "options": asdict(options)})


def recording_metadata(row: IndexRow, signal: SourceSignal, options: ImportOptions, digest: str) -> dict[str, dict[str, str]]:
    """The MCAP metadata records of one imported recording (the keys the features stage reads)."""
    physical = {"teeth_driving": str(row.teeth_driving), "shaft_speed_rpm": json.dumps(row.shaft_speed_rpm)}
    if row.teeth_driven is not None:
        physical["teeth_driven"] = str(row.teeth_driven)
    return {
        "gearcm.labels": dict(row.labels),
        "gearcm.parameters.physical": physical,
        "gearcm.parameters.derived": {
            "shaft_frequency_hz": json.dumps(row.shaft_frequency),
            "mesh_frequency_hz": json.dumps(row.shaft_frequency * row.teeth_driving),
        },
        "gearcm.import": {
            **signal.facts,
            "source_file": row.source.name,
            "source_sha256": sha256_file(row.source),
            "units": options.units,
            "scale": repr(options.scale),
        },
        "gearcm.provenance": {"package": "gearcm", "version": __version__, "config_hash": digest, "numpy": np.__version__},
    }


def _import_row(row: IndexRow, options: ImportOptions, out: Path, digest: str, index_attachment: tuple[str, bytes]) -> dict:
    """Read, convert and write one recording; returns its manifest entry."""
    from gearcm.pipelines.formats.manifest import LIBRARY

    target = out / f"{row.recording_id}.mcap"
    if target.exists() and row.source.exists() and target.resolve() == row.source.resolve():
        raise DataError(f"{row.source}: would be overwritten by the imported recording; choose another --out")
    signal = read_source(row.source, options, row.sample_rate if row.sample_rate is not None else options.sample_rate)
    channel = Signal(SIGNAL_NAME, signal.samples, signal.sample_rate, options.stored_unit)
    recording = Recording(
        {SIGNAL_NAME: channel},
        recording_metadata(row, signal, options, digest),
        {"index.csv": index_attachment},
    )
    sha = write_recording(target, recording, library=LIBRARY)
    return {
        "file": target.name,
        "sha256": sha,
        "labels": dict(row.labels),
        "sample_rate": signal.sample_rate,
        "n_samples": int(channel.n_samples),
        "source_file": str(row.source),
    }


def import_dataset(
    index_csv: str | Path,
    out_dir: str | Path,
    options: ImportOptions = ImportOptions(),
    *,
    force: bool = False,
    keep_going: bool = False,
    progress: Callable[[int, int, str], None] | None = None,
) -> dict:
    """Import every recording the index CSV lists into ``out_dir``; returns the manifest.

    Writes ``<recording_id>.mcap`` per row and ``manifest.json`` (format
    ``gearcm-dataset/1``, ``dataset.source = "import"``, the index CSV's SHA-256, the
    import hash as ``config_hash``). A directory holding a dataset with another hash is
    refused unless ``force``. The old manifest is removed before any recording is
    written, and the new one written last, so no manifest disagrees with its files.

    Raises ConfigError / DataError at the first failing row, or, with ``keep_going``,
    :class:`ImportFailures` after importing the other rows (ConfigErrors still stop at
    once: they concern every row).
    """
    from gearcm.pipelines.formats.manifest import MANIFEST, check_dataset_dir as _check_output_dir

    index_csv, out = Path(index_csv), Path(out_dir)
    rows, raw = read_index(index_csv)
    index_sha = hashlib.sha256(raw).hexdigest()
    digest = _import_hash(index_sha, options)
    _check_output_dir(out, digest, force)
    out.mkdir(parents=True, exist_ok=True)
    (out / MANIFEST).unlink(missing_ok=True)
    entries, failures, seen = [], [], {}
    for done, (line, cells) in enumerate(rows, 1):
        try:
            row = parse_index_row(index_csv, line, cells)
            if row.recording_id in seen:
                raise DataError(
                    f"{index_csv}, line {line}: recording_id {row.recording_id!r} is already used on line "
                    f"{seen[row.recording_id]}; give a recording_id column with unique names"
                )
            seen[row.recording_id] = line
            entries.append(_import_row(row, options, out, digest, ("text/csv", raw)))
        except (DataError, DatasetFileError) as error:
            message = str(error) if str(error).startswith(str(index_csv)) else f"{error} ({index_csv}, line {line})"
            if not keep_going:
                raise DataError(message) from None
            failures.append((line, message))
        if progress:
            progress(done, len(rows), cells.get("recording_id") or cells["file"])
    manifest = None
    if entries:
        entries.sort(key=lambda e: e["file"])
        manifest = {
            "dataset": {
                "format": "gearcm-dataset/1",
                "source": "import",
                "package_version": __version__,
                "config_hash": digest,
                "index": str(index_csv),
                "index_sha256": index_sha,
                "options": asdict(options),
                "run": index_csv.stem,
                "n_recordings": len(entries),
            },
            "recordings": entries,
        }
        atomic_write_json(out / MANIFEST, manifest)
    if failures:
        raise ImportFailures(index_csv, failures, len(rows), manifest)
    return manifest


# --------------------------------------------------------------------------- command line


def import_command(
    index: Annotated[Path, typer.Argument(help="Index CSV: one row per recording (file, health, shaft_speed_rpm, teeth_driving, labels...).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Directory for the MCAP files and manifest.json.")],
    file_format: Annotated[Optional[str], typer.Option("--format", help="csv, wav, mat or mcap (default: by extension).")] = None,
    column: Annotated[Optional[str], typer.Option("--column", help="CSV: the column of the signal.")] = None,
    time_column: Annotated[Optional[str], typer.Option("--time-column", help="CSV: a time column (s) giving the sample rate.")] = None,
    sample_rate: Annotated[Optional[float], typer.Option("--sample-rate", help="Sample rate, Hz (index column sample_rate_hz overrides).")] = None,
    channel: Annotated[Optional[int], typer.Option("--channel", help="WAV channel or MAT matrix column, from 0.")] = None,
    variable: Annotated[Optional[str], typer.Option("--variable", help="MAT: the variable (default: the only numeric one).")] = None,
    topic: Annotated[Optional[str], typer.Option("--topic", help="MCAP: the topic (default: the only Imu/Float64MultiArray one).")] = None,
    axis: Annotated[Optional[str], typer.Option("--axis", help="MCAP Imu: linear_acceleration axis x, y or z.")] = None,
    element: Annotated[
        Optional[int], typer.Option("--index", help="MCAP Float64MultiArray: take data[N] of each message (default: the whole array as consecutive samples).")
    ] = None,
    units: Annotated[str, typer.Option("--units", help="Unit of the values after --scale: m/s^2, g, mm/s^2, or 1 (uncalibrated).")] = "m/s^2",
    scale: Annotated[float, typer.Option("--scale", help="Factor applied to the values first (e.g. a sensitivity).")] = 1.0,
    force: Annotated[bool, typer.Option("--force", help="Replace a different dataset in --out.")] = False,
    keep_going: Annotated[bool, typer.Option("--keep-going", help="Import the other rows when one fails; list the failures at the end.")] = False,
) -> None:
    """Import real recordings listed in an index CSV into an MCAP dataset with a manifest."""
    options = ImportOptions(
        file_format=file_format, column=column, time_column=time_column, sample_rate=sample_rate, channel=channel,
        variable=variable, topic=topic, axis=axis, element=element, units=units, scale=scale,
    )
    manifest = import_dataset(index, out, options, force=force, keep_going=keep_going)
    _echo_summary(manifest, out)


def _echo_summary(manifest: dict, out: Path) -> None:
    recordings = manifest["recordings"]
    cracked = sum(1 for r in recordings if r["labels"]["health"] == "cracked")
    typer.echo(f"wrote {out}: {len(recordings)} recordings ({len(recordings) - cracked} healthy, {cracked} cracked)")
    for r in recordings:
        seconds = r["n_samples"] / r["sample_rate"]
        typer.echo(f"  {r['labels']['recording_id']}: {r['labels']['health']}, {r['n_samples']} samples at {r['sample_rate']:g} Hz ({seconds:.3g} s)")
