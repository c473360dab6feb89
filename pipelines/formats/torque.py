"""Read measured or aero-elastically simulated shaft-torque series from text files.

Two formats:

* OpenFAST / FAST text output (``.out``): free-text header lines, a line of channel names
  starting with ``Time``, a line of units in parentheses (``(s) (rpm) (kN-m)``), then one
  whitespace- (usually tab-) separated numeric row per time step.
* CSV with a header row of column names (delimiter ``,``, ``;`` or tab, detected).

Both readers return ``(time [s], torque [N m])`` as float64 arrays of equal length >= 2 with
strictly increasing time, and raise :class:`TorqueFileError` (a :class:`~gearcm.pipelines.errors.DataError`) naming the
file and what was expected when the file does not satisfy that.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ..errors import TorqueFileError

__all__ = [
    "TorqueFileError",
    "header_and_delimiter",
    "locate_column",
    "read_openfast_out",
    "read_text",
    "read_torque_csv",
    "torque_unit_factor",
]


# Accepted torque units and their factor to N m. Keys are normalised by _normalise_unit.
_TORQUE_UNITS = {"nm": 1.0, "knm": 1.0e3}


def _normalise_unit(unit: str) -> str:
    """'(kN-m)', 'kN·m', 'kN m', 'kNm', 'kN*m', 'kN.m' -> 'knm'; '(N-m)', 'N m', 'Nm' -> 'nm'."""
    text = unit.strip()
    if text.startswith("(") and text.endswith(")"):
        text = text[1:-1]
    return re.sub(r"[\s\-\u00b7\u22c5*.]", "", text).lower()


def torque_unit_factor(unit: str) -> float:
    """Factor converting a torque in ``unit`` to N m: 1 for N-m / N m / Nm, 1000 for kN-m / kNm.

    Raises
    ------
    ValueError
        For any other unit (the message lists the accepted spellings).
    """
    key = _normalise_unit(str(unit))
    if key not in _TORQUE_UNITS:
        raise ValueError(f"unsupported torque unit {unit!r}; expected N m (N-m, Nm, N·m) or kN m (kN-m, kNm, kN·m)")
    return _TORQUE_UNITS[key]


def read_text(path: Path, error: type[Exception], noun: str = "file") -> tuple[str, bytes]:
    """The text of ``path`` (UTF-8 with or without BOM, else Latin-1) and its bytes.

    Raises ``error`` with ``"{path}: {noun} not found"`` or
    ``"{path}: cannot read the {noun} ({reason})"``.
    """
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: {noun} not found") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {noun} ({exc.strerror})") from None
    try:
        return raw.decode("utf-8-sig"), raw
    except UnicodeDecodeError:
        return raw.decode("latin-1"), raw


def header_and_delimiter(lines: Iterable[str]) -> tuple[int, str, str] | None:
    """(index, line, delimiter) of the header: the first non-empty line not starting with ``#``.

    The delimiter is whichever of ``,``, ``;`` and tab occurs most often in it (``,`` on a
    tie, also when none occurs: callers needing one check ``line.count(delimiter)``).
    None when there is no such line. ``lines`` is consumed only up to the header.
    """
    for index, line in enumerate(lines):
        if line.strip() and not line.lstrip().startswith("#"):
            return index, line, max((",", ";", "\t"), key=line.count)
    return None


def locate_column(names: list[str], wanted: str, role: str, error: type[Exception], path: str | Path) -> int:
    """Index in ``names`` of ``wanted`` (stripped; exact match first, then case-insensitive).

    Raises ``error`` with ``"{path}: {role} column {wanted!r} not found; available columns: ..."``.
    """
    wanted = str(wanted).strip()
    if wanted in names:
        return names.index(wanted)
    folded = [n.lower() for n in names]
    if wanted.lower() in folded:
        return folded.index(wanted.lower())
    raise error(f"{path}: {role} column {wanted!r} not found; available columns: {_available(names)}")


def _read_lines(path: Path) -> list[str]:
    if not path.exists():
        raise TorqueFileError(f"{path}: file not found")
    if not path.is_file():
        raise TorqueFileError(f"{path}: not a regular file")
    return read_text(path, TorqueFileError, "file")[0].splitlines()


def _parse_number(token: str, path: Path, line_number: int, column: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise TorqueFileError(f"{path}, line {line_number}: non-numeric value {token!r} in column {column!r}") from None
    if not math.isfinite(value):
        raise TorqueFileError(f"{path}, line {line_number}: non-finite value {token!r} in column {column!r}")
    return value


def first_non_increasing(times: np.ndarray) -> int | None:
    """Index i of the first time with t[i] <= t[i - 1] (a series that does not increase
    strictly there), or None."""
    bad = np.flatnonzero(np.diff(times) <= 0.0)
    return int(bad[0]) + 1 if bad.size else None


def _finish(
    path: Path, time: list[float], torque: list[float], line_numbers: list[int], factor: float
) -> tuple[np.ndarray, np.ndarray]:
    if len(time) < 2:
        raise TorqueFileError(f"{path}: expected at least 2 data rows, found {len(time)}")
    t = np.asarray(time, dtype=float)
    i = first_non_increasing(t)
    if i is not None:
        raise TorqueFileError(
            f"{path}, line {line_numbers[i]}: time must be strictly increasing, "
            f"got {float(t[i])!r} after {float(t[i - 1])!r}"
        )
    return t, np.asarray(torque, dtype=float) * factor


def _available(names: Iterable[str]) -> str:
    return ", ".join(names)


def _find_openfast_header(lines: list[str], path: Path) -> tuple[int, list[str], list[str]]:
    """Index of the channel-name line, the channel names and their units (without parentheses).

    The channel line is the first line whose first word is ``Time`` and which is followed by a
    line with as many parenthesised units as there are names (a free-text header line may
    also start with "Time").
    """
    candidates = [i for i, line in enumerate(lines) if line.split() and line.split()[0].lower() == "time"]
    if not candidates:
        raise TorqueFileError(f"{path}: no channel header found; expected a line of channel names starting with 'Time'")
    for i in candidates:
        names = lines[i].split()
        units = re.findall(r"\(([^()]*)\)", lines[i + 1]) if i + 1 < len(lines) else []
        if len(units) == len(names):
            return i, names, units
    i = candidates[0]
    raise TorqueFileError(
        f"{path}, line {i + 2}: expected a units line with {len(lines[i].split())} parenthesised "
        "units (one per channel, e.g. '(s) (rpm) (kN-m)') after the channel names"
    )


def read_openfast_out(path: str | Path, channel: str) -> tuple[np.ndarray, np.ndarray]:
    """Read one torque channel of an OpenFAST/FAST text output file.

    Parameters
    ----------
    path : str or Path
        ``.out`` file: header lines, a channel-name line whose first name is ``Time``, a units
        line with one parenthesised unit per channel, then numeric rows.
    channel : str
        Channel name, e.g. ``"RotTorq"`` (LSS torque) or ``"GenTq"`` (generator torque); matched
        exactly first, then case-insensitively.

    Returns
    -------
    (time, torque) : tuple of np.ndarray, shapes (n,), (n,)
        Time [s] (strictly increasing, n >= 2) and torque [N m]; kN-m / kN·m / kNm channels are
        multiplied by 1000, N-m / Nm are kept.

    Raises
    ------
    TorqueFileError
        Missing file; no ``Time`` header or units line; channel not found (the message lists
        the available channels); a non-torque unit; a short row or a non-numeric/non-finite
        value (with its line number); non-increasing time; fewer than 2 rows.

    Only the ``Time`` and requested columns are parsed, so unrelated channels may hold
    anything (OpenFAST writes ``*****`` on overflow).
    """
    path = Path(path)
    lines = _read_lines(path)
    header_index, names, units = _find_openfast_header(lines, path)
    if channel in names:
        column = names.index(channel)
    else:
        folded = [n.lower() for n in names]
        if str(channel).lower() not in folded:
            raise TorqueFileError(f"{path}: channel {channel!r} not found; available channels: {_available(names)}")
        column = folded.index(str(channel).lower())
    if units[0].strip().lower() not in ("s", "sec"):
        raise TorqueFileError(f"{path}: expected the Time channel in (s), found ({units[0]})")
    try:
        factor = torque_unit_factor(units[column])
    except ValueError as error:
        raise TorqueFileError(f"{path}: channel {names[column]!r}: {error}") from None

    time: list[float] = []
    torque: list[float] = []
    line_numbers: list[int] = []
    for offset, line in enumerate(lines[header_index + 2 :]):
        line_number = header_index + 3 + offset
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) <= column:
            raise TorqueFileError(f"{path}, line {line_number}: expected {len(names)} columns, found {len(tokens)}")
        time.append(_parse_number(tokens[0], path, line_number, names[0]))
        torque.append(_parse_number(tokens[column], path, line_number, names[column]))
        line_numbers.append(line_number)
    return _finish(path, time, torque, line_numbers, factor)


def read_torque_csv(
    path: str | Path,
    torque_column: str,
    time_column: str = "time",
    torque_unit: str = "N m",
) -> tuple[np.ndarray, np.ndarray]:
    """Read a time and a torque column from a CSV file with a header row.

    Parameters
    ----------
    path : str or Path
        CSV file; the first non-empty line not starting with ``#`` is the header. The
        delimiter (``,``, ``;`` or tab) is detected from it.
    torque_column, time_column : str
        Column names (surrounding whitespace ignored; exact match first, then
        case-insensitive). Time is in seconds.
    torque_unit : str
        Unit of the torque values: N m (``"N m"``, ``"N-m"``, ``"Nm"``) or kN m (``"kN m"``,
        ``"kN-m"``, ``"kNm"``, ``"kN·m"``).

    Returns
    -------
    (time, torque) : tuple of np.ndarray, shapes (n,), (n,)
        Time [s], strictly increasing, n >= 2; torque [N m].

    Raises
    ------
    TorqueFileError
        ``torque_unit`` is not a supported unit (the message names the file); missing file,
        no header, column not found (lists the available ones), a short row or
        a non-numeric value (with its line number), non-increasing time, fewer than 2 rows.
    """
    path = Path(path)
    try:
        factor = torque_unit_factor(torque_unit)
    except ValueError as error:
        raise TorqueFileError(f"{path}: torque_unit: {error}") from None
    lines = _read_lines(path)
    header = header_and_delimiter(lines)
    if header is None:
        raise TorqueFileError(f"{path}: empty file; expected a header row of column names")
    header_index, header_line, delimiter = header
    if header_line.count(delimiter) == 0:
        raise TorqueFileError(
            f"{path}, line {header_index + 1}: expected a header row with at least two "
            f"delimited column names ({time_column!r} and {torque_column!r})"
        )
    names = [name.strip() for name in next(csv.reader([header_line], delimiter=delimiter))]

    time_index = locate_column(names, time_column, "time", TorqueFileError, path)
    torque_index = locate_column(names, torque_column, "torque", TorqueFileError, path)
    needed = max(time_index, torque_index) + 1

    time: list[float] = []
    torque: list[float] = []
    line_numbers: list[int] = []
    for offset, line in enumerate(lines[header_index + 1 :]):
        line_number = header_index + 2 + offset
        row = next(csv.reader([line], delimiter=delimiter), [])
        if not row or all(not cell.strip() for cell in row) or row[0].lstrip().startswith("#"):
            continue
        if len(row) < needed:
            raise TorqueFileError(f"{path}, line {line_number}: expected at least {needed} columns, found {len(row)}")
        time.append(_parse_number(row[time_index].strip(), path, line_number, names[time_index]))
        torque.append(_parse_number(row[torque_index].strip(), path, line_number, names[torque_index]))
        line_numbers.append(line_number)
    return _finish(path, time, torque, line_numbers, factor)
