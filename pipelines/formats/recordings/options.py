"""How to read real recordings: the options of ``gearcm import`` and the signal a reader returns.

:class:`ImportOptions` holds every choice a source file may need (the format, the CSV
columns, the sample rate, the WAV / MAT channel, the MAT variable, the MCAP topic, axis and
element, the units and a scale). Its checks are :func:`import_option_problems`, which
reports each bad value with the option's field name, so that ``gearcm import`` (through
:class:`ImportOptions`) and the ``[recordings]`` table of a run config (field by field)
refuse the same values with the same messages.

Values are multiplied by ``scale`` and converted from ``units`` (``m/s^2``, ``g``,
``mm/s^2``, or ``1`` for an uncalibrated signal, kept as is) to the stored unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gearcm.pipelines.errors import ConfigError

__all__ = ["AXES", "FORMATS", "OPTION_FLAGS", "UNITS", "ImportOptions", "SourceSignal", "import_option_problems"]

FORMATS = ("csv", "wav", "mat", "mcap")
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

#: The checked fields of :class:`ImportOptions` and the ``gearcm import`` flag that sets each,
#: in the order :func:`import_option_problems` checks them.
OPTION_FLAGS = {
    "file_format": "--format",
    "sample_rate": "--sample-rate",
    "scale": "--scale",
    "units": "--units",
    "axis": "--axis",
    "channel": "--channel",
    "element": "--index",
}


def import_option_problems(
    *,
    file_format: str | None,
    sample_rate: float | None,
    scale: float,
    units: str,
    axis: str | None,
    channel: int | None,
    element: int | None,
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
    channel, element : int or None
        Indices, >= 0 when given.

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
    for name, value in (("channel", channel), ("element", element)):
        if value is not None and value < 0:
            problems.append((name, f"expected an index >= 0, got {value}"))
    return problems


@dataclass(frozen=True)
class ImportOptions:
    """How to read the source files; every field applies to the rows of its format.

    Parameters
    ----------
    file_format : str or None
        One of :data:`FORMATS`, or None to choose by extension.
    column, time_column : str or None
        CSV value and time (s) columns.
    sample_rate : float or None
        Hz.
    channel : int or None
        WAV channel or MAT matrix column (0-based).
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
        Unit of the values after ``scale`` (a key of :data:`UNITS`).
    scale : float
        Factor applied first, e.g. a sensor sensitivity.

    Raises
    ------
    ConfigError
        For the first of :func:`import_option_problems`, as ``"<flag>: <message>"`` with
        the flag of ``gearcm import`` and ``field`` the option's field name.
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
        problems = import_option_problems(**{name: getattr(self, name) for name in OPTION_FLAGS})
        if problems:
            name, message = problems[0]
            raise ConfigError(f"{OPTION_FLAGS[name]}: {message}", field=name)

    @property
    def stored_unit(self) -> str:
        """The unit the samples are stored in (``m/s^2``, or ``1`` for uncalibrated ones)."""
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
