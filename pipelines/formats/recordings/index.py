"""The index CSV of an import: one row per recording, with its labels.

A row names the source file, its health label, the shaft speed and the tooth counts, and
any further label columns (:data:`INDEX_COLUMNS`). :func:`read_index` checks the file's
*structure* (a :class:`ConfigError`: it concerns every row); :func:`parse_index_row` checks
one row (a :class:`DataError` naming the index and the line).
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.formats.torque import header_and_delimiter, read_text

__all__ = ["INDEX_COLUMNS", "IndexRow", "parse_index_row", "read_index"]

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
    "tacho_pulses_per_revolution": "tacho pulses per shaft revolution of this row's file "
    "(optional; a whole number >= 1; overrides --pulses-per-revolution)",
}
_REQUIRED = ("file", "health", "shaft_speed_rpm", "teeth_driving")
_HEALTH = ("healthy", "cracked")
_RESERVED_LABELS = ("cracked",)  # derived from health

_ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*")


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
    tacho_pulses_per_revolution: int | None = None

    @property
    def shaft_frequency(self) -> float:
        """Hz."""
        return self.shaft_speed_rpm / 60.0


def read_index(index_csv: str | Path) -> tuple[list[tuple[int, dict[str, str]]], bytes]:
    """The rows of the index CSV, unchecked, and the file's bytes.

    Parameters
    ----------
    index_csv : str or Path
        The index CSV; ``#`` lines and blank lines are skipped, the delimiter (``,``,
        ``;`` or tab) is detected from the header.

    Returns
    -------
    rows : list of (int, dict of str to str)
        Per data row, its line number and {column: cell}; column names stripped and
        lower-cased, cells stripped, missing trailing cells empty.
    raw : bytes
        The file's bytes (its hash identifies the import).

    Raises
    ------
    ConfigError
        When the file is missing or unreadable, has no header or no rows, repeats a
        column, lacks a required one (:data:`INDEX_COLUMNS`), has a ``cracked`` column, or
        a row has more cells than the header.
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
        (n, line)
        for n, line in enumerate(text_lines[header_index:], header_line)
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
        rows.append((number, {n: c.strip() for n, c in zip(names, cells, strict=True)}))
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
    """Check one row of the index CSV.

    Parameters
    ----------
    index_csv : Path
        The index CSV; relative source files are relative to its folder.
    line : int
        The row's line number in the index.
    cells : dict of str to str
        The row as :func:`read_index` returns it.

    Returns
    -------
    IndexRow
        The row, with the labels (every column without a meaning of its own, plus
        ``recording_id``, ``health`` and ``cracked``).

    Raises
    ------
    DataError
        Naming the index, the line and the field, when a required cell is empty or a
        value is invalid.
    """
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
        tacho_pulses_per_revolution=_positive(
            where, cells, "tacho_pulses_per_revolution", required=False, integer=True
        ),
    )
