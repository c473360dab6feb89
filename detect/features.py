"""Feature sets of a features table, and the design matrix of a set.

The features table has one row per analysis window: ids (``recording_id``, ``window``,
``start_sample``, ...), labels ``label.*`` (strings), scenario parameters ``param.*``
(floats) and features ``<method>.<level>.<feature>`` with method one of "mrdmd",
"wavelet", "fourier", "gcm" (TSA-based gear condition indicators) and "emd".

Feature sets (:func:`feature_sets`), side by side, in the table's column order:

========  ============================================
name      columns
========  ============================================
mrdmd     ``mrdmd.*``
wavelet   ``wavelet.*``
fourier   ``fourier.*``
tsa       ``gcm.*`` (TSA, difference, residual, envelope indicators)
emd       ``emd.*``
========  ============================================

:func:`resolve_feature_set` also accepts "all" (every feature column), a "+"-joined union
such as "wavelet+tsa", a set narrowed to some per-level features, ``"<set>:<feature>,..."``
(e.g. "mrdmd:sideband_amplitude,damage_index": the ``mrdmd.<level>.sideband_amplitude``
and ``mrdmd.<level>.damage_index`` columns of every level), or an explicit list of columns.

NaN policy: :func:`select` returns the values as float64 with NaN kept and +-inf turned
into NaN; it never imputes. Imputation is part of every detector (:mod:`detect.detectors`):
a ``SimpleImputer(strategy="median")`` fitted in ``fit`` on that detector's training rows
only (for novelty detectors: the training *healthy* rows), so no test value informs it. A
column with no finite value in the training rows is dropped by the imputer (it carries no
information the detector could have learnt). The threshold detector replaces a missing
value by the healthy training median (robust z = 0: a missing value is no evidence of
damage).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

__all__ = ["METHOD_PREFIXES", "feature_columns", "feature_sets", "resolve_feature_set", "select"]

#: feature-set name -> column prefix (the ``<method>`` of ``<method>.<level>.<feature>``)
METHOD_PREFIXES: dict[str, str] = {
    "mrdmd": "mrdmd",
    "wavelet": "wavelet",
    "fourier": "fourier",
    "tsa": "gcm",
    "emd": "emd",
}


def feature_columns(frame: pd.DataFrame) -> list[str]:
    """Every feature column of ``frame`` (a known method prefix), in column order."""
    prefixes = set(METHOD_PREFIXES.values())
    return [c for c in frame.columns if isinstance(c, str) and "." in c and c.split(".", 1)[0] in prefixes]


def feature_sets(frame: pd.DataFrame) -> dict[str, list[str]]:
    """The feature sets of ``frame``: {"mrdmd", "wavelet", "fourier", "tsa", "emd"} -> columns
    of that method in column order (an empty list when the table has none)."""
    columns = feature_columns(frame)
    return {name: [c for c in columns if c.split(".", 1)[0] == prefix] for name, prefix in METHOD_PREFIXES.items()}


def resolve_feature_set(frame: pd.DataFrame, feature_set: str | Sequence[str]) -> list[str]:
    """The columns of a feature set given by name ("wavelet", "tsa", "all", "wavelet+tsa")
    or as an explicit list of columns (checked to exist)."""
    if isinstance(feature_set, str):
        sets = feature_sets(frame)
        columns: list[str] = []
        for part in feature_set.split("+"):
            name, _, narrowed = (x.strip() for x in part.partition(":"))
            if name == "all":
                chosen = feature_columns(frame)
            elif name in sets:
                chosen = sets[name]
            else:
                raise ValueError(f"unknown feature set {name!r}; expected one of {sorted(sets) + ['all']}")
            if narrowed:
                keep = {f.strip() for f in narrowed.split(",") if f.strip()}
                chosen = [c for c in chosen if c.rsplit(".", 1)[-1] in keep]
            columns += chosen
        return list(dict.fromkeys(columns))
    columns = list(feature_set)
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise KeyError(f"columns not in the table: {missing[:5]}")
    return columns


def select(frame: pd.DataFrame, columns: Sequence[str]) -> np.ndarray:
    """Design matrix X (n, p) float64 of ``columns`` (p of them) for the n rows of ``frame``.

    NaN is kept and +-inf becomes NaN (module docstring: imputation happens inside each
    detector, on its training rows). Raises KeyError for a missing column and ValueError
    for a non-numeric one.
    """
    columns = list(columns)
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise KeyError(f"columns not in the table: {missing[:5]}")
    try:
        X = np.array(frame[columns].to_numpy(dtype=np.float64, na_value=np.nan), dtype=np.float64, copy=True)
    except (TypeError, ValueError) as error:
        bad = [c for c in columns if not pd.api.types.is_numeric_dtype(frame[c])]
        named = f" ({', '.join(bad[:5])}{', ...' if len(bad) > 5 else ''})" if bad else ""
        raise ValueError(f"feature columns must be numeric{named}: {error}") from None
    X = X.reshape(len(frame), len(columns))
    X[~np.isfinite(X)] = np.nan
    return X
