"""Labels and physical-recording groups of a features table.

A features table has one row per analysis window (see :mod:`detect.features`). Windows of
one recording are strongly dependent, and in the paper's scenario grid so are some
recordings: each scenario (internal_setting x severity x wind, per realisation) is simulated
healthy and cracked, and the healthy runs of the three severities of one (internal_setting,
wind, realisation) have the same inputs -- identical samples when noise-free, the same
physics seen through different sensor noise otherwise. They are one *physical recording*.

:func:`physical_groups` gives every row the key of its physical recording; every split and
every bootstrap in :mod:`detect.evaluation` works on these keys, never on windows or on
``recording_id``:

- healthy row: ``(model, internal_setting, wind, realisation, "healthy")``
- cracked row: ``(model, internal_setting, wind, realisation, severity)``

(``model`` only when the column is present; severities are compared as numbers, so "13"
and "13.0" are one severity.) A row lacking any of these labels -- a real recording without
scenario labels -- is its own recording: key ``"recording:<recording_id>"``.

``level="inputs"`` is the stricter alternative: one group per (model, internal_setting,
wind, realisation), i.e. a cracked recording and its healthy twin (which share wind and
noise seeds) are one group too.

Sensor-noise variants of one recording (e.g. a ``label.snr_db`` column with several SNRs of
the same run) have the same key: they are the same physical recording.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd

__all__ = [
    "physical_groups",
    "cracked_labels",
    "twin_groups",
    "deduplicate_twins",
    "check_no_leakage",
    "label_number",
    "NUMBER_PATTERN",
]

#: a plain decimal or scientific number: "10", "-3", "+5", ".5", "5.", "40.5", "1e3", "2.5E-2"
#: (ASCII digits only: no "1_000", no "nan"/"inf", no hexadecimal, no other scripts' digits)
NUMBER_PATTERN = r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_NUMBER_RE = re.compile(NUMBER_PATTERN)

_TRUE = {"true", "1", "yes", "cracked"}
_FALSE = {"false", "0", "no", "healthy"}


def label_number(text) -> float | None:
    """A label value as a finite number, or None when it is not one.

    The one reading of numbers in label values, shared by the ``--where`` filter
    (:mod:`detect.selection`), the protocols' levels (:mod:`detect.evaluation`), the
    condition columns (:func:`detect.conditions.condition_values`) and the detectability
    levels (:mod:`detect.detectability`), so that they agree on which values are numbers.
    ``text`` (a str; other values are read as ``str(text)``) must be :data:`NUMBER_PATTERN`,
    surrounding whitespace allowed; Python's ``float`` would also take "1_000", "nan",
    "inf" and non-ASCII digits, which are text here. A number too large for a float
    ("1e999") is None too.

    >>> [label_number(t) for t in ("10", " 40.5 ", "1e3", "-.5", "1_000", "nan", "inf", "", "iso5")]
    [10.0, 40.5, 1000.0, -0.5, None, None, None, None, None]
    """
    text = (text if isinstance(text, str) else str(text)).strip()
    if _NUMBER_RE.fullmatch(text) is None:
        return None
    value = float(text)
    return value if math.isfinite(value) else None


def _missing(value) -> bool:
    if value is None:
        return True
    if isinstance(value, float) and math.isnan(value):
        return True
    return isinstance(value, str) and value.strip() == ""


def _column(frame: pd.DataFrame, name: str) -> list:
    if name in frame.columns:
        return frame[name].tolist()
    return [None] * len(frame)


def _number(value) -> str | None:
    """A severity as a canonical string ("13.0", "13", 13 -> "13"); None when missing."""
    if _missing(value):
        return None
    try:
        return f"{float(value):g}"
    except (TypeError, ValueError):
        return str(value).strip()


def _health(cracked, health) -> int | None:
    """1 cracked, 0 healthy, None unknown, from label.cracked first, then label.health."""
    for value in (cracked, health):
        if _missing(value):
            continue
        text = str(value).strip().lower()
        if text in _TRUE:
            return 1
        if text in _FALSE:
            return 0
    return None


def _health_values(frame: pd.DataFrame) -> list[int | None]:
    return [_health(c, h) for c, h in zip(_column(frame, "label.cracked"), _column(frame, "label.health"), strict=True)]


def cracked_labels(frame: pd.DataFrame) -> np.ndarray:
    """Window labels y (n,) int: 1 cracked, 0 healthy.

    From ``label.cracked`` ("true"/"false"), else ``label.health`` ("cracked"/"healthy").
    Raises ValueError when a row has neither (pass the labels explicitly, e.g. from an
    index of real recordings, where a function accepts ``y=``).
    """
    values = _health_values(frame)
    unknown = [i for i, v in enumerate(values) if v is None]
    if unknown:
        raise ValueError(
            f"{len(unknown)} of {len(frame)} rows have no label.cracked / label.health "
            f"(first at row {unknown[0]}); pass y explicitly"
        )
    return np.asarray(values, dtype=int)


def physical_groups(frame: pd.DataFrame, *, level: str = "recording") -> np.ndarray:
    """The physical-recording key of every row, shape (n,), dtype object (str).

    level: "recording" (default; healthy twins of one (setting, wind, realisation) merged,
    each cracked severity its own recording) or "inputs" (one group per (setting, wind,
    realisation), healthy and cracked together). See the module docstring.
    """
    if level not in ("recording", "inputs"):
        raise ValueError(f"level must be 'recording' or 'inputs', got {level!r}")
    n = len(frame)
    if n and "recording_id" not in frame.columns and "label.recording_id" not in frame.columns:
        ids = [None] * n
    else:
        ids = _column(frame, "recording_id")
        fallback = _column(frame, "label.recording_id")
        ids = [a if not _missing(a) else b for a, b in zip(ids, fallback, strict=True)]
    model = _column(frame, "label.model")
    setting = _column(frame, "label.internal_setting")
    wind = _column(frame, "label.wind")
    realisation = _column(frame, "label.realisation")
    severity = _column(frame, "label.severity_percent")
    scenario_severity = _column(frame, "label.scenario_severity_percent")
    health = _health_values(frame)
    keys = np.empty(n, dtype=object)
    for i in range(n):
        base = (setting[i], wind[i], realisation[i])
        sev = _number(severity[i])
        if sev is None or sev == "0":
            sev = _number(scenario_severity[i]) if health[i] == 1 else sev
        if (
            any(_missing(v) for v in base)
            or health[i] is None
            or (health[i] == 1 and level == "recording" and sev is None)
        ):
            if _missing(ids[i]):
                raise ValueError(f"row {i}: no scenario labels and no recording_id to group by")
            keys[i] = f"recording:{ids[i]}"
            continue
        parts = [] if _missing(model[i]) else [str(model[i])]
        parts += [str(setting[i]), str(wind[i]), f"r{realisation[i]}"]
        if level == "recording":
            parts.append("healthy" if health[i] == 0 else f"sev{sev}")
        keys[i] = "|".join(parts)
    return keys


def twin_groups(frame: pd.DataFrame) -> np.ndarray:
    """For every row, the physical group of the healthy twin of its scenario, shape (n,)
    object: ``(model, setting, wind, realisation, "healthy")`` -- the row's own group for a
    healthy row. None where the scenario labels are missing."""
    keys = physical_groups(frame)
    out = np.empty(len(keys), dtype=object)
    for i, key in enumerate(keys):
        if key.startswith("recording:"):
            out[i] = None
        else:
            out[i] = key.rsplit("|", 1)[0] + "|healthy"
    return out


def deduplicate_twins(frame: pd.DataFrame, columns: list[str] | None = None) -> pd.DataFrame:
    """``frame`` without exact copies of healthy windows within one physical recording.

    Two healthy rows are copies when they share the physical group, the ``window`` index
    (when present) and every value of ``columns`` (default: every feature column, NaN equal
    to NaN). The first row in frame order is kept; the index is preserved. Cracked rows and
    healthy rows that differ (e.g. through sensor noise) are all kept.

    Use it when counting independent healthy evidence; :func:`detect.evaluation.evaluate`
    does not deduplicate by default (see its docstring).
    """
    from .features import feature_columns

    if columns is None:
        columns = feature_columns(frame)
    groups = physical_groups(frame)
    y = np.asarray(_health_values(frame), dtype=object)
    key = pd.DataFrame({"__group": groups}, index=frame.index)
    if "window" in frame.columns:
        key["__window"] = frame["window"].to_numpy()
    values = frame[list(columns)].astype(float).round(12)
    key = pd.concat([key, values.fillna(np.inf).rename(columns=lambda c: f"__v.{c}")], axis=1)
    duplicated = key.duplicated(keep="first").to_numpy() & (y == 0)
    return frame.loc[~duplicated]


def check_no_leakage(train_groups, test_groups) -> None:
    """Raise ValueError when a physical group has rows on both sides of a split.

    train_groups, test_groups: the group keys (any hashables) of the training and the test
    rows, e.g. ``groups[train_idx]`` and ``groups[test_idx]``.
    """
    shared = set(np.asarray(train_groups, dtype=object).tolist()) & set(np.asarray(test_groups, dtype=object).tolist())
    if shared:
        shown = ", ".join(sorted(map(str, shared))[:5])
        more = f" and {len(shared) - 5} more" if len(shared) > 5 else ""
        raise ValueError(f"leakage: {len(shared)} physical group(s) on both sides of the split: {shown}{more}")
