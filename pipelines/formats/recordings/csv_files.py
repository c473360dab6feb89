"""CSV recordings: value columns of a text table with a header row.

A header row of column names, delimiter ``,``, ``;`` or tab (detected), ``#`` comment
lines; the value column ``column``, or several, and a ``tacho_column`` (each found exactly,
then case-insensitively); the rate from
``sample_rate`` or from the uniform times (s) of ``time_column``, which must agree when
both are given. Cells are parsed as exact decimals; the first empty, non-numeric or
non-finite one is named with its data row. Rows at the end of the file whose cells are all
empty (``,,,``, as spreadsheet exporters write them) are dropped, and the number dropped is
recorded in the facts (``dropped_empty_rows``); an empty row anywhere else stays an error.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.formats.recordings.options import SourceSignal
from gearcm.pipelines.formats.recordings.sampling import check_given_rate, rate_from_times
from gearcm.pipelines.formats.torque import header_and_delimiter, locate_column

__all__ = ["read_csv_signal"]


def _sniff_delimiter(path: Path) -> tuple[str, str]:
    """(delimiter, header line) from the first non-empty line not starting with ``#``."""
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        header = header_and_delimiter(fh)
    if header is None:
        raise DataError(f"{path}: empty CSV file; expected a header row of column names")
    _index, line, delimiter = header
    return delimiter, line


def _trailing_empty_rows(path: Path, delimiter: str, tail_bytes: int = 1 << 16) -> int:
    """How many rows at the end of the file hold only empty cells (delimiters and blanks).

    Only the last ``tail_bytes`` of the file are read; blank lines (which the CSV reader
    skips anyway) are not rows."""
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        size = fh.tell()
        fh.seek(max(0, size - tail_bytes))
        tail = fh.read().decode("utf-8", errors="replace")
    count = 0
    for line in reversed(tail.splitlines()):
        if not line.strip():
            continue
        if line.replace(delimiter, "").strip():
            break
        count += 1
    return count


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
        raise DataError(
            f"{path}: data row {row}: non-finite value {cells[row - 1]!r} in column {column!r}; expected a finite number"
        )
    for row, cell in enumerate(cells, 1):
        try:
            float(cell)
        except ValueError:
            shown = "an empty cell" if not str(cell).strip() else f"non-numeric value {cell!r}"
            raise DataError(f"{path}: data row {row}: {shown} in column {column!r}; expected a number") from None
    raise AssertionError("unreachable: some cell failed to parse")


def read_csv_signal(
    path: str | Path,
    column: str | Sequence[str],
    *,
    time_column: str | None = None,
    sample_rate: float | None = None,
    tacho_column: str | None = None,
) -> SourceSignal:
    """Read the value column(s) of a CSV file with a header row.

    Parameters
    ----------
    path : str or Path
        The CSV file.
    column : str or sequence of str
        The value column (exact name, else case-insensitive), or several.
    time_column : str, optional
        A time column (s, uniformly spaced) giving the sample rate.
    sample_rate : float, optional
        Hz; must agree with ``time_column`` when both are given.
    tacho_column : str, optional
        The column of a tachometer pulse train.

    Returns
    -------
    SourceSignal
        Samples (n,), or (n, k) for a sequence of k columns, in the file's units; the tacho
        (n,) or None; the rate; and the column(s), delimiter and rate source as facts.

    Raises
    ------
    ConfigError
        When neither ``sample_rate`` nor ``time_column`` is given.
    DataError
        When the file is empty or unreadable, a column is missing, a cell is not a finite
        number, the times are not uniform, or the rates disagree.
    """
    import pandas as pd

    path = Path(path)
    delimiter, header = _sniff_delimiter(path)
    names = [n.strip() for n in next(csv.reader([header], delimiter=delimiter))]
    single = isinstance(column, str)
    value_names = [_locate(path, names, c, "value") for c in ([column] if single else column)]
    time_name = _locate(path, names, time_column, "time") if time_column else None
    tacho_name = _locate(path, names, tacho_column, "tacho") if tacho_column else None
    wanted = {*value_names, *(n for n in (time_name, tacho_name) if n)}
    try:
        frame = pd.read_csv(
            path,
            sep=delimiter,
            comment="#",
            dtype=str,
            keep_default_na=False,
            na_filter=False,
            usecols=lambda name: name.strip() in wanted,
            encoding="utf-8-sig",
            skipinitialspace=True,
        )
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as error:
        raise DataError(f"{path}: not a readable CSV file ({error})") from None
    frame.columns = [c.strip() for c in frame.columns]
    dropped = _trailing_empty_rows(path, delimiter)
    if dropped:
        frame = frame.iloc[: len(frame) - dropped]
    if len(frame) == 0:
        raise DataError(f"{path}: no data rows below the header; expected samples in column {value_names[0]!r}")
    columns = [_numbers(path, frame[name].to_numpy(), name) for name in value_names]
    values = columns[0] if single else np.column_stack(columns)
    facts = {"column": value_names[0]} if single else {"columns": json.dumps(value_names)}
    facts["delimiter"] = delimiter
    tacho = None
    if tacho_name is not None:
        tacho = _numbers(path, frame[tacho_name].to_numpy(), tacho_name)
        facts["tacho_column"] = tacho_name
    if dropped:
        facts["dropped_empty_rows"] = str(dropped)
    if time_name is None:
        if sample_rate is None:
            raise ConfigError(
                f"{path}: a CSV file needs its sample rate: give --sample-rate HZ, a sample_rate_hz "
                "column in the index, or --time-column NAME"
            )
        return SourceSignal(values, float(sample_rate), {**facts, "sample_rate_source": "given"}, tacho)
    times = _numbers(path, frame[time_name].to_numpy(), time_name)
    rate = rate_from_times(times, f"{path}: time column {time_name!r}")
    check_given_rate(path, rate, sample_rate, f"time column {time_name!r}")
    facts.update(time_column=time_name, sample_rate_source="time column", start_time_s=repr(float(times[0])))
    return SourceSignal(values, float(sample_rate) if sample_rate is not None else rate, facts, tacho)
