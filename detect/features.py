"""Feature sets of a features table, and the design matrix of a set.

The features table has one row per analysis window: ids (``recording_id``, ``window``,
``start_sample``, ...), labels ``label.*`` (strings), scenario parameters ``param.*``
(floats) and features ``<method>.<level>.<feature>`` with method one of "mrdmd",
"wavelet", "fourier", "gcm" (TSA-based gear condition indicators) and "emd". A table of
several channels (``[features] channels``) prefixes every feature column by its channel:
``<channel>.<method>.<level>.<feature>``, e.g. ``sensor_1.wavelet.3.energy``; a channel
name is lower-case letters, digits and underscores and not one of the words of the
feature-set grammar nor an angle channel (:data:`RESERVED_CHANNEL_NAMES`). Other columns (``angle_source``,
``tracked_shaft_frequency``) are never features.

Feature sets (:func:`feature_sets`), side by side, in the table's column order:

===================  ====================================================================
name                 columns
===================  ====================================================================
mrdmd                ``mrdmd.*`` (and ``<channel>.mrdmd.*`` of every channel)
wavelet              ``wavelet.*`` (and ``<channel>.wavelet.*`` of every channel)
fourier              ``fourier.*`` (and ``<channel>.fourier.*``)
tsa                  ``gcm.*`` (TSA, difference, residual, envelope indicators; and
                     ``<channel>.gcm.*``)
emd                  ``emd.*`` (and ``<channel>.emd.*``)
<channel>.<set>      that set's columns of one channel, e.g. ``sensor_1.wavelet``
===================  ====================================================================

So a detector on ``wavelet`` combines the wavelet features of every channel, and one on
``sensor_1.wavelet`` reads one sensor. :func:`resolve_feature_set` also accepts "all"
(every feature column) and ``"<channel>.all"`` (every feature column of one channel), a
"+"-joined union such as "wavelet+tsa" or "sensor_1.wavelet+sensor_3.tsa", a set narrowed
to some per-level features, ``"<set>:<feature>,..."`` (e.g.
"mrdmd:sideband_amplitude,damage_index": the ``mrdmd.<level>.sideband_amplitude`` and
``mrdmd.<level>.damage_index`` columns of every level; "sensor_1.mrdmd:damage_index"), a
set without some per-level features, ``"<set>:-<feature>,..."`` (e.g.
"wavelet:-dominant_frequency,-dominant_order": every wavelet column but the argmax ones), or
an explicit list of columns.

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

import re
from collections.abc import Sequence

import numpy as np
import pandas as pd

__all__ = [
    "ANGLE_CHANNEL_NAMES",
    "CHANNEL_PATTERN",
    "METHOD_PREFIXES",
    "RESERVED_CHANNEL_NAMES",
    "channel_name_problem",
    "feature_channels",
    "feature_columns",
    "feature_set_parts",
    "feature_sets",
    "resolve_feature_set",
    "select",
]

#: feature-set name -> column prefix (the ``<method>`` of ``<method>.<level>.<feature>``)
METHOD_PREFIXES: dict[str, str] = {
    "mrdmd": "mrdmd",
    "wavelet": "wavelet",
    "fourier": "fourier",
    "tsa": "gcm",
    "emd": "emd",
}
_PREFIXES = frozenset(METHOD_PREFIXES.values())

#: What a channel name of a several-channel table matches (the whole name).
CHANNEL_PATTERN = re.compile(r"[a-z0-9_]+")
#: The channels a recording's shaft angle is read from; they are not vibration to analyse.
ANGLE_CHANNEL_NAMES = frozenset({"shaft_angle", "tacho"})
#: Words no vibration channel may be named (the one list: ``gearcm import`` refuses them as
#: channel names and ``[features] channels`` as analysed channels): a column
#: ``<word>.<method>...`` or a feature set ``<word>.<set>`` would read as something else (a
#: set, ``all``, a label or a parameter), and the angle channels are no vibration.
RESERVED_CHANNEL_NAMES = frozenset({*METHOD_PREFIXES, *_PREFIXES, "all", "label", "param", *ANGLE_CHANNEL_NAMES})


def channel_name_problem(name: object) -> str | None:
    """Why ``name`` cannot name a (vibration) channel of a features table (a sentence), or None."""
    if not isinstance(name, str) or not CHANNEL_PATTERN.fullmatch(name):
        return f"{name!r} is not a channel name: expected lower-case letters, digits and '_' only"
    if name in RESERVED_CHANNEL_NAMES:
        kind = "a shaft-angle channel, not vibration" if name in ANGLE_CHANNEL_NAMES else "a feature-set word"
        return f"{name!r} is {kind}; a channel may not be named one of {sorted(RESERVED_CHANNEL_NAMES)}"
    return None


def _column_parts(column: object) -> tuple[str | None, str] | None:
    """(channel or None, method prefix) of a feature column; None for any other column."""
    if not isinstance(column, str) or "." not in column:
        return None
    parts = column.split(".", 2)
    if parts[0] in _PREFIXES:
        return None, parts[0]
    if len(parts) == 3 and parts[1] in _PREFIXES and channel_name_problem(parts[0]) is None:
        return parts[0], parts[1]
    return None


def feature_columns(frame: pd.DataFrame) -> list[str]:
    """Every feature column of ``frame`` in column order: ``<method>.*`` with a known method
    prefix, or ``<channel>.<method>.*``."""
    return [c for c in frame.columns if _column_parts(c) is not None]


def feature_channels(frame: pd.DataFrame) -> list[str]:
    """The channels of a several-channel table, in column order ([] for a one-channel one)."""
    channels = (_column_parts(c) for c in frame.columns)
    return list(dict.fromkeys(parts[0] for parts in channels if parts is not None and parts[0] is not None))


def feature_sets(frame: pd.DataFrame) -> dict[str, list[str]]:
    """The feature sets of ``frame``: {"mrdmd", "wavelet", "fourier", "tsa", "emd"} -> the
    columns of that method, of every channel, in column order (an empty list when the table
    has none); then, for a several-channel table, ``"<channel>.<set>"`` -> that channel's."""
    parts = {c: p for c in feature_columns(frame) if (p := _column_parts(c)) is not None}
    sets = {name: [c for c, (_, m) in parts.items() if m == prefix] for name, prefix in METHOD_PREFIXES.items()}
    for channel in feature_channels(frame):
        for name, prefix in METHOD_PREFIXES.items():
            sets[f"{channel}.{name}"] = [c for c, (ch, m) in parts.items() if ch == channel and m == prefix]
    return sets


def feature_set_parts(feature_set: str) -> list[tuple[str | None, str, tuple[str, ...], tuple[str, ...]]]:
    """The parts of a feature-set name, checked for syntax only (not against a table).

    Returns, per "+"-joined part, (channel or None, set name or "all", the per-level
    features it is narrowed to (() for all), the per-level features it leaves out):
    "sensor_1.mrdmd:damage_index" -> [("sensor_1", "mrdmd", ("damage_index",), ())],
    "wavelet:-dominant_order" -> [(None, "wavelet", (), ("dominant_order",))]. Raises
    ValueError naming the part at fault (also for a part that both keeps and leaves out).
    """
    parts = []
    for part in str(feature_set).split("+"):
        name, colon, narrowed = (x.strip() for x in part.partition(":"))
        channel, dot, set_name = name.rpartition(".")
        if set_name not in (*METHOD_PREFIXES, "all"):
            raise ValueError(
                f"unknown feature set {name!r}; expected one of {sorted(METHOD_PREFIXES) + ['all']}, "
                "'<channel>.<set>' (e.g. 'sensor_1.wavelet'), a '+' union, or 'set:feature,...' "
                "(e.g. 'mrdmd:sideband_amplitude')"
            )
        if dot and (problem := channel_name_problem(channel)) is not None:
            raise ValueError(f"feature set {name!r}: {problem}")
        listed = tuple(dict.fromkeys(f.strip() for f in narrowed.split(",") if f.strip()))
        if colon and (not listed or not all(f.lstrip("-").strip() for f in listed)):
            raise ValueError(f"feature set {part.strip()!r}: name at least one feature after ':'")
        drop = tuple(f[1:].strip() for f in listed if f.startswith("-"))
        keep = tuple(f for f in listed if not f.startswith("-"))
        if keep and drop:
            raise ValueError(
                f"feature set {part.strip()!r}: either keep features ('set:a,b') or leave them out "
                "('set:-a,-b'), not both"
            )
        parts.append((channel if dot else None, set_name, keep, drop))
    return parts


def resolve_feature_set(frame: pd.DataFrame, feature_set: str | Sequence[str]) -> list[str]:
    """The columns of a feature set given by name ("wavelet", "tsa", "all", "wavelet+tsa",
    "sensor_1.wavelet", "sensor_2.all", "sensor_1.mrdmd:damage_index"; see the module
    docstring) or as an explicit list of columns (checked to exist).

    Raises ValueError for an unknown set or a channel the table does not have, KeyError for
    a listed column that is not in the table."""
    if isinstance(feature_set, str):
        sets = feature_sets(frame)
        channels = feature_channels(frame)
        everything = feature_columns(frame)
        columns: list[str] = []
        for channel, name, keep, drop in feature_set_parts(feature_set):
            if channel is not None and channel not in channels:
                raise ValueError(
                    f"feature set {channel}.{name}: the table has no channel {channel!r}; "
                    + (f"its channels are {channels}" if channels else "it is a one-channel table (no prefixes)")
                )
            if name == "all":
                chosen = everything if channel is None else [c for c in everything if c.startswith(f"{channel}.")]
            else:
                chosen = sets[name if channel is None else f"{channel}.{name}"]
            if keep:
                chosen = [c for c in chosen if c.rsplit(".", 1)[-1] in keep]
            if drop:
                chosen = [c for c in chosen if c.rsplit(".", 1)[-1] not in drop]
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
