"""How to read real recordings: the options of ``gearcm import`` and what a reader returns.

:class:`ImportOptions` holds every choice a source file may need (the format, the CSV
signal and time columns, the sample rate, the WAV / MAT channels, the MAT variable, the MCAP
topic, axis and element, a tacho column or channel and its pulses per revolution, the units
and a scale). Its checks are :func:`import_option_problems`, which reports each bad value
with the option's field name, so that ``gearcm import`` (through :class:`ImportOptions`)
and the ``[recordings]`` table of a run config (field by field) refuse the same values with
the same messages.

Channels: one chosen signal is the channel ``acceleration`` (as before several could be
chosen); several are one channel each, named after the CSV column (:func:`channel_name`:
``sensor 1`` -> ``sensor_1``) or the WAV / MAT channel (``channel_<N>``). A tacho signal is
the channel ``tacho``. Names that other channels or the feature-set syntax use
(:data:`RESERVED_CHANNELS`) are refused.

Values of the signal channels are multiplied by ``scale`` and converted from ``units``
(``m/s^2``, ``g``, ``mm/s^2``, or ``1`` for an uncalibrated signal, kept as is) to the
stored unit; the tacho is kept as read.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gearcm.detect.features import RESERVED_CHANNEL_NAMES
from gearcm.pipelines.errors import ConfigError

__all__ = [
    "AXES",
    "FORMATS",
    "OPTION_FLAGS",
    "RESERVED_CHANNELS",
    "SIGNAL_NAME",
    "TACHO_NAME",
    "UNITS",
    "ImportOptions",
    "SourceRecording",
    "SourceSignal",
    "channel_name",
    "import_option_problems",
]

FORMATS = ("csv", "wav", "mat", "mcap")
AXES = ("x", "y", "z")

#: The channel of a recording with one chosen signal (what every import wrote before
#: several could be chosen), and the channel of the tacho signal.
SIGNAL_NAME = "acceleration"
TACHO_NAME = "tacho"
#: Channel names a signal channel may not take: the angle channels the features stage
#: reads, and the words of feature-column prefixes and feature sets (``sensor_1.wavelet``);
#: the same set as ``[features] channels`` refuses.
RESERVED_CHANNELS = RESERVED_CHANNEL_NAMES

#: Units accepted by ``--units``: name -> (stored unit, factor to it).
UNITS = {
    "m/s^2": ("m/s^2", 1.0),
    "m/s2": ("m/s^2", 1.0),
    "g": ("m/s^2", 9.80665),
    "mm/s^2": ("m/s^2", 1e-3),
    "mm/s2": ("m/s^2", 1e-3),
    "1": ("1", 1.0),
}

#: The checked fields of :class:`ImportOptions` and the ``gearcm import`` flag that sets each,
#: in the order :func:`import_option_problems` checks them.
OPTION_FLAGS = {
    "file_format": "--format",
    "column": "--column",
    "sample_rate": "--sample-rate",
    "scale": "--scale",
    "units": "--units",
    "axis": "--axis",
    "channel": "--channel",
    "element": "--index",
    "tacho_column": "--tacho-column",
    "tacho_channel": "--tacho-channel",
    "pulses_per_revolution": "--pulses-per-revolution",
}


def channel_name(column: str) -> str:
    """The channel name of a CSV column: lower-case, each run of characters other than
    ``a-z``, ``0-9`` and ``_`` replaced by one ``_``, ``_`` stripped at both ends
    (``"Sensor 1"`` -> ``"sensor_1"``, ``"acc Z (g)"`` -> ``"acc_z_g"``); empty when the
    name has no letter or digit."""
    return re.sub(r"[^a-z0-9_]+", "_", column.lower()).strip("_")


def _as_tuple(value) -> tuple:
    """An option that may be given once or several times, as a tuple (None: empty)."""
    if value is None:
        return ()
    if isinstance(value, (str, int)):
        return (value,)
    return tuple(value)


def _column_problems(columns: tuple[str, ...]) -> str | None:
    """What is wrong with the channel names of several signal columns (None: nothing)."""
    if len(columns) < 2:
        return None  # one signal is the channel acceleration, whatever the column's name
    seen: dict[str, str] = {}
    for column in columns:
        name = channel_name(column)
        if not name:
            return f"column {column!r} gives no channel name (it needs a letter or digit)"
        if name in RESERVED_CHANNELS:
            reserved = ", ".join(sorted(RESERVED_CHANNELS))
            return f"column {column!r} gives the channel name {name!r}, which is reserved ({reserved})"
        if name in seen:
            return f"columns {seen[name]!r} and {column!r} both give the channel name {name!r}"
        seen[name] = column
    return None


def import_option_problems(
    *,
    file_format: str | None,
    sample_rate: float | None,
    scale: float,
    units: str,
    axis: str | None,
    channel: int | Sequence[int] | None,
    element: int | None,
    column: str | Sequence[str] | None = None,
    tacho_column: str | None = None,
    tacho_channel: int | None = None,
    pulses_per_revolution: int = 1,
) -> list[tuple[str, str]]:
    """Every bad value among the import options, as (field name, message).

    Parameters
    ----------
    file_format : str or None
        One of :data:`FORMATS`, or None (by extension).
    sample_rate : float or None
        Hz; finite and > 0 when given.
    scale : float
        Finite and non-zero.
    units : str
        A key of :data:`UNITS`.
    axis : str or None
        One of :data:`AXES` when given.
    channel : int, sequence of int, or None
        WAV / MAT channel indices, >= 0 and distinct.
    element : int or None
        Index, >= 0 when given.
    column : str, sequence of str, or None
        CSV signal columns; several must give distinct channel names (:func:`channel_name`)
        outside :data:`RESERVED_CHANNELS`.
    tacho_column : str or None
        CSV tacho column; not one of ``column`` (compared case-insensitively).
    tacho_channel : int or None
        WAV / MAT tacho channel, >= 0 and not one of ``channel``.
    pulses_per_revolution : int
        Tacho pulses per shaft revolution, a whole number >= 1.

    Returns
    -------
    list of (str, str)
        The field name (a key of :data:`OPTION_FLAGS`) and what is wrong with its value,
        in the order of :data:`OPTION_FLAGS`; empty when all values are valid. The message
        does not name the flag or field: callers prefix the one their user wrote.
    """
    problems = []
    if file_format is not None and file_format not in FORMATS:
        problems.append(("file_format", f"unknown format {file_format!r}; expected one of {', '.join(FORMATS)}"))
    if sample_rate is not None and not (math.isfinite(sample_rate) and sample_rate > 0):
        problems.append(("sample_rate", f"expected a finite rate > 0 Hz, got {sample_rate!r}"))
    if not (math.isfinite(scale) and scale != 0):
        problems.append(("scale", f"expected a finite non-zero factor, got {scale!r}"))
    if units not in UNITS:
        problems.append(("units", f"unknown unit {units!r}; expected one of {', '.join(UNITS)}"))
    if axis is not None and axis not in AXES:
        problems.append(("axis", f"expected x, y or z, got {axis!r}"))
    columns, channels = _as_tuple(column), _as_tuple(channel)
    problem = _column_problems(columns)
    if problem:
        problems.append(("column", problem))
    for name, values in (
        ("channel", channels),
        ("element", _as_tuple(element)),
        ("tacho_channel", _as_tuple(tacho_channel)),
    ):
        negative = [v for v in values if v < 0]
        if negative:
            problems.append((name, f"expected an index >= 0, got {negative[0]}"))
    repeated = sorted({c for c in channels if channels.count(c) > 1})
    if repeated:
        problems.append(("channel", f"channel {repeated[0]} is given more than once"))
    # the header lookup's rule (exact, then case-insensitive): the same header, not just the same channel name
    if tacho_column is not None and tacho_column.strip().lower() in {c.strip().lower() for c in columns}:
        problems.append(
            ("tacho_column", f"{tacho_column!r} is also a signal column; the tacho needs a column of its own")
        )
    if tacho_channel is not None and tacho_channel in channels:
        problems.append(
            ("tacho_channel", f"{tacho_channel} is also a signal channel; the tacho needs a channel of its own")
        )
    if isinstance(pulses_per_revolution, bool) or not (
        isinstance(pulses_per_revolution, int) and pulses_per_revolution >= 1
    ):
        problems.append(("pulses_per_revolution", f"expected a whole number >= 1, got {pulses_per_revolution!r}"))
    order = list(OPTION_FLAGS)
    return sorted(problems, key=lambda p: order.index(p[0]))  # stable: each field's problems in check order


#: The mark of an :class:`ImportOptions` field added after the first imports: :meth:`ImportOptions.record`
#: leaves it out while it holds its default, so that an older command line keeps its import hash.
_ADDED_LATER = {"omit_at_default": True}


@dataclass(frozen=True)
class ImportOptions:
    """How to read the source files; every field applies to the rows of its format.

    Parameters
    ----------
    file_format : str or None
        One of :data:`FORMATS`, or None to choose by extension.
    column : str, sequence of str, or None
        CSV signal column(s): one is the channel ``acceleration``, several a channel each
        (:func:`channel_name`). Normalised: one name is kept as a str, several as a tuple.
    time_column : str or None
        CSV time column (s).
    sample_rate : float or None
        Hz.
    channel : int, sequence of int, or None
        WAV channel(s) or MAT matrix column(s), from 0: one is the channel ``acceleration``,
        several are ``channel_<N>`` each. Normalised like ``column``.
    variable : str or None
        MAT variable.
    topic : str or None
        MCAP topic.
    axis : str or None
        ``linear_acceleration`` axis of an Imu topic.
    element : int or None
        ``data`` index of a Float64MultiArray topic (None: the whole array, consecutive
        samples).
    units : str
        Unit of the signal values after ``scale`` (a key of :data:`UNITS`).
    scale : float
        Factor applied first to the signal values, e.g. a sensor sensitivity.
    tacho_column : str or None
        CSV column of a tachometer pulse train, written as the channel ``tacho``.
    tacho_channel : int or None
        WAV channel or MAT matrix column of a tachometer pulse train, from 0.
    pulses_per_revolution : int
        Tacho pulses per revolution of the monitored shaft (>= 1); the index column
        ``tacho_pulses_per_revolution`` overrides it for its row.

    Raises
    ------
    ConfigError
        For the first of :func:`import_option_problems`, as ``"<flag>: <message>"`` with
        the flag of ``gearcm import`` and ``field`` the option's field name.
    """

    file_format: str | None = None
    column: str | tuple[str, ...] | None = None
    time_column: str | None = None
    sample_rate: float | None = None
    channel: int | tuple[int, ...] | None = None
    variable: str | None = None
    topic: str | None = None
    axis: str | None = None
    element: int | None = None
    units: str = "m/s^2"
    scale: float = 1.0
    tacho_column: str | None = field(default=None, metadata=_ADDED_LATER)
    tacho_channel: int | None = field(default=None, metadata=_ADDED_LATER)
    pulses_per_revolution: int = field(default=1, metadata=_ADDED_LATER)

    def __post_init__(self) -> None:
        for name in ("column", "channel"):  # one value as itself (the old options, the old hash), several as a tuple
            values = _as_tuple(getattr(self, name))
            object.__setattr__(self, name, values[0] if len(values) == 1 else (values or None))
        problems = import_option_problems(**{name: getattr(self, name) for name in OPTION_FLAGS})
        if problems:
            name, message = problems[0]
            raise ConfigError(f"{OPTION_FLAGS[name]}: {message}", field=name)

    @property
    def columns(self) -> tuple[str, ...]:
        """The CSV signal columns (empty when none is given)."""
        return _as_tuple(self.column)

    @property
    def channels(self) -> tuple[int, ...]:
        """The WAV / MAT signal channels (empty when none is given: the file's only one)."""
        return _as_tuple(self.channel)

    @property
    def stored_unit(self) -> str:
        """The unit the samples are stored in (``m/s^2``, or ``1`` for uncalibrated ones)."""
        return UNITS[self.units][0]

    @property
    def factor(self) -> float:
        """Factor from the file's values to the stored unit: scale x unit conversion."""
        return self.scale * UNITS[self.units][1]

    def record(self) -> dict:
        """The options as the manifest and the import hash hold them: every field, except a
        field added after the first imports while it holds its default (so that an import
        without a tacho hashes as it did before the tacho options existed)."""
        values = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if not (f.metadata.get("omit_at_default") and getattr(self, f.name) == f.default)
        }
        return {name: list(v) if isinstance(v, tuple) else v for name, v in values.items()}  # as JSON holds it


@dataclass(frozen=True)
class SourceSignal:
    """What a reader returns: samples (n,) float64 of the one chosen signal, or (n, c) of
    c chosen signals, in the file's units; the tacho samples (n,) as read, or None; the
    sample rate (Hz); and facts of the reading (what was chosen, where the rate came from)
    as strings, for the recording's metadata."""

    samples: np.ndarray
    sample_rate: float
    facts: dict[str, str] = field(default_factory=dict)
    tacho: np.ndarray | None = None


@dataclass(frozen=True)
class SourceRecording:
    """The channels of one source file, checked: ``signals`` maps each signal channel's
    name to its samples (n,) float64 in the stored unit (one signal: ``acceleration``);
    ``tacho`` is the tacho pulse train (n,) as read, or None; all at ``sample_rate`` (Hz);
    ``facts`` as in :class:`SourceSignal`, with the format first."""

    signals: dict[str, np.ndarray]
    tacho: np.ndarray | None
    sample_rate: float
    facts: dict[str, str]
