"""Detectability: detection against crack severity under each operating condition.

Two tables built from the pooled out-of-fold scores of :func:`detect.evaluation.evaluate`
(``EvaluationResult.scores``), and the rule that picks one detector per feature set:

- :func:`detectability_map`: one row per (detector, feature_set, protocol, condition
  levels..., severity): the ROC-AUC and the detection rate at a false-alarm rate (TPR at
  ``far``, 5 % by default) of the cracked windows of that severity against the *matched*
  healthy windows of the same condition (the healthy twins: ``label.scenario_severity_percent``
  equal, and every condition column equal), with their cluster-bootstrap intervals. The
  metrics are those of :func:`detect.evaluation.metric_by` (which calls
  :func:`detect.metrics.metric_table`); this module only arranges them.
- :func:`minimum_detectable_severity`: per (detector, feature_set, protocol, condition
  levels...), the lowest severity from which on the detection rate stays at or above
  ``tpr`` (0.9): the minimum detectable severity (MDS).
- :func:`best_detector_per_feature_set`: per (protocol, feature set) the detector with the
  highest pooled ROC-AUC (the report's scenario matrix, MDS table and detectability figure
  all use it).

**Conditions.** A condition column (``label.snr_db``, ``label.quality``, ...) that is in
neither the scores nor the frame is skipped: a table without SNR labels gives one SNR
level, i.e. no SNR column in the map. Condition values are compared as text after
:func:`condition_level`: numbers (:func:`detect.groups.label_number`) are written with ``%g`` (``"30"`` and ``"30.0"`` are one
level) and a missing value (None, NaN, ``""``, ``"none"``) is the level ``"none"`` (e.g.
the noise-free recordings of a table whose other recordings carry an SNR). Cracked and
healthy rows of different condition levels are never compared: the conditions are part of
the grouping of :func:`detect.evaluation.metric_by`, so a healthy row at 0 dB is never a
negative for cracked rows at 30 dB.

**Negatives.** ``negatives="auto"`` (default): the healthy rows of the same condition whose
severity column equals the cracked rows' severity (the scenario's healthy twins) when
there are any, else every healthy row of the same condition (e.g. after
:func:`detect.groups.deduplicate_twins`, or with ``severity="label.severity_percent"``,
which is 0 on every healthy row). The rule used is the map's ``negatives`` column.

**Which AUC.** ``auc`` is ``roc_auc``: pairs of rows scored by the same fold model only,
as everywhere in the reports; under grouped CV the healthy twin is often tested by another
fold than its cracked recording, and a cell can then have no such pair (NaN, with the
reason). ``auc_pooled`` (``roc_auc_pooled``) compares every pair of the pooled decision
values ``score - threshold`` -- the values ``tpr_at_far`` is read off -- and is defined
whenever both classes are present.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pandas as pd

from .evaluation import metric_by
from .groups import label_number
from .metrics import BootstrapParams, metric_names

__all__ = [
    "DEFAULT_CONDITIONS",
    "MAP_PROTOCOLS",
    "MAP_COLUMNS",
    "MDS_COLUMNS",
    "MISSING_LEVEL",
    "condition_level",
    "condition_columns",
    "label_values",
    "detectability_map",
    "minimum_detectable_severity",
    "best_detector_per_feature_set",
    "select_detectors",
]

#: the operating conditions of the map, by default (those absent from a table are skipped)
DEFAULT_CONDITIONS = ("label.snr_db", "label.quality", "label.speed")
#: the protocols of the map, by default (those absent from the scores are skipped)
MAP_PROTOCOLS = ("leave_one_wind_out", "grouped_cv")
#: the level of a missing condition value
MISSING_LEVEL = "none"
_MISSING_TEXT = {"", "none", "nan", "null", "<na>"}
_KEYS = ("detector", "feature_set", "protocol")
#: the columns of :func:`detectability_map` after the keys and the condition columns
MAP_COLUMNS = (
    "severity_percent",
    "negatives",
    "far",
    "auc",
    "auc_ci_low",
    "auc_ci_high",
    "auc_pooled",
    "tpr_at_far",
    "tpr_ci_low",
    "tpr_ci_high",
    "n_cracked_windows",
    "n_healthy_windows",
    "n_cracked_groups",
    "n_test_groups",
    "n_boot_valid",
    "reason",
)
#: the columns of :func:`minimum_detectable_severity` after its ``by`` columns
MDS_COLUMNS = (
    "minimum_detectable_severity",
    "detected",
    "label",
    "first_severity_meeting",
    "monotone",
    "max_severity",
    "n_severities",
    "metric",
    "threshold",
)


def condition_level(value) -> str:
    """The level of one condition value, as text: numbers with ``%g`` ("30.0" -> "30"),
    other values stripped, a missing value (None, NaN, "", "none", "nan") ``"none"``.

    >>> [condition_level(v) for v in (30, "20.0", None, float("nan"), " iso5 ", "")]
    ['30', '20', 'none', 'none', 'iso5', 'none']
    """
    if value is None:
        return MISSING_LEVEL
    if isinstance(value, float | np.floating) and math.isnan(value):
        return MISSING_LEVEL
    text = str(value).strip()
    if text.lower() in _MISSING_TEXT:
        return MISSING_LEVEL
    number = label_number(text)
    return text if number is None else f"{number:g}"


def _level_sort_key(level: str) -> tuple[int, float, str]:
    """Numbers ascending, then text ascending, then the missing level."""
    if level == MISSING_LEVEL:
        return (2, 0.0, "")
    number = label_number(level)
    return (1, 0.0, level) if number is None else (0, number, "")


def label_values(scores: pd.DataFrame, frame: pd.DataFrame | None, name: str) -> np.ndarray | None:
    """The values of ``name`` per scores row: from the scores, else from the frame by the
    ``row`` positions; None when neither has it."""
    if name in scores.columns:
        return scores[name].to_numpy(dtype=object)
    if frame is not None and name in frame.columns:
        if "row" not in scores.columns:
            raise ValueError(f"scores have no 'row' column to take {name!r} from the frame")
        return frame[name].to_numpy(dtype=object)[scores["row"].to_numpy(dtype=int)]
    return None


def condition_columns(map_table: pd.DataFrame) -> list[str]:
    """The condition columns of a :func:`detectability_map` table, in order: its columns
    between the keys (detector, feature_set, protocol) and ``severity_percent``."""
    known = set(_KEYS) | set(MAP_COLUMNS)
    return [str(c) for c in map_table.columns if c not in known]


def detectability_map(
    scores: pd.DataFrame,
    frame: pd.DataFrame | None = None,
    *,
    severity: str = "label.scenario_severity_percent",
    conditions: Sequence[str] = DEFAULT_CONDITIONS,
    protocols: Sequence[str] | None = MAP_PROTOCOLS,
    far: float = 0.05,
    negatives: str = "auto",
    params: BootstrapParams = BootstrapParams(n_boot=200),
) -> pd.DataFrame:
    """AUC and detection rate at ``far`` false alarms per crack severity and condition.

    Parameters
    ----------
    scores : DataFrame, (n_rows, ...)
        Pooled out-of-fold rows, ``EvaluationResult.scores``: detector, feature_set,
        protocol, fold, row, group, y, decision, verdict and label columns.
    frame : DataFrame, optional
        The evaluated features table, for the severity and condition columns the scores
        lack (taken by the scores' ``row`` positions into ``frame.reset_index()``).
    severity : str
        The severity column. ``label.scenario_severity_percent`` (default) is the
        scenario's severity on healthy rows too, so that the healthy twins of each
        severity are its negatives; ``label.severity_percent`` (0 on healthy rows) scores
        each severity against every healthy row of the condition.
    conditions : sequence of str
        Condition columns; those in neither ``scores`` nor ``frame`` are skipped.
    protocols : sequence of str or None
        The protocols kept (those absent from the scores are skipped); None: every one.
    far : float
        The false-alarm rate of ``tpr_at_far``, in (0, 1).
    negatives : {"auto", "matched", "all"}
        Which healthy rows of the same condition are the negatives (module docstring;
        :func:`detect.evaluation.metric_by`).
    params : BootstrapParams
        Replicates, seed and coverage of the cluster-bootstrap intervals; its
        ``far_levels`` are replaced by ``(far,)``. ``n_boot=0``: no intervals (NaN).
        The default is 200 replicates: the map has many cells, each resampling only the
        few recordings of one condition and severity.

    Returns
    -------
    DataFrame, one row per (detector, feature_set, protocol, condition levels...,
    severity) with cracked rows
        Columns: detector, feature_set, protocol, one column per condition present (named
        as the condition, values :func:`condition_level` strings), then
        :data:`MAP_COLUMNS`: severity_percent (float), negatives (rule used), far, auc
        (``roc_auc``, pairs within a fold) with auc_ci_low / auc_ci_high, auc_pooled
        (``roc_auc_pooled``), tpr_at_far with tpr_ci_low / tpr_ci_high,
        n_cracked_windows, n_healthy_windows, n_cracked_groups, n_test_groups (physical
        recordings), n_boot_valid (replicates where tpr_at_far was defined), reason (why
        tpr_at_far or auc is NaN, else ""). Sorted by detector and feature set (the
        scores' order), protocol (the order of ``protocols``), condition levels (numbers
        ascending, then text, then "none"), severity.

    Raises
    ------
    ValueError
        When the severity column is in neither ``scores`` nor ``frame``, or ``far`` is
        not in (0, 1).

    Examples
    --------
    >>> from gearcm.detect import evaluate
    >>> from gearcm.detect.synthetic import SyntheticParams, synthetic_features
    >>> table = synthetic_features(SyntheticParams(severities=(2.0, 10.0), windows=4, effect=2.0))
    >>> result = evaluate(table, ["logistic"], ["wavelet"], ["leave_one_wind_out"], n_boot=0)
    >>> m = detectability_map(result.scores, table)
    >>> print(m[["severity_percent", "negatives", "n_cracked_windows", "n_healthy_windows"]].to_string())
       severity_percent negatives  n_cracked_windows  n_healthy_windows
    0               2.0   matched                 24                 24
    1              10.0   matched                 24                 24
    >>> bool(m["auc"].iloc[1] > m["auc"].iloc[0])
    True
    """
    if not 0.0 < float(far) < 1.0:
        raise ValueError(f"far must be in (0, 1), got {far!r}")
    conditions = (conditions,) if isinstance(conditions, str) else tuple(conditions)
    protocols = (protocols,) if isinstance(protocols, str) else protocols
    scores = scores.reset_index(drop=True)
    frame = None if frame is None else frame.reset_index(drop=True)
    if protocols is not None:
        scores = scores[scores["protocol"].isin(list(protocols))].reset_index(drop=True)
    sev = label_values(scores, frame, severity)
    if sev is None:
        raise ValueError(f"the severity column {severity!r} is neither in the scores nor in the frame")
    present = [c for c in dict.fromkeys(conditions) if c != severity and label_values(scores, frame, c) is not None]
    # groups and folds only need to be told apart: integer codes (metric_by slices every
    # column per cell, and text columns are slow to slice)
    work = pd.DataFrame(
        {
            "y": scores["y"].to_numpy().astype(int),
            "decision": scores["decision"].to_numpy(dtype=float),
            "verdict": scores["verdict"].to_numpy().astype(int),
            "group": pd.factorize(scores["group"].astype(str))[0],
        }
    )
    if "fold" in scores.columns:
        work["fold"] = pd.factorize(scores["fold"].astype(str))[0]
    work[severity] = pd.to_numeric(pd.Series(sev, dtype=object), errors="coerce").to_numpy(dtype=float)
    keys = scores[list(_KEYS)].copy()
    for c in present:
        codes, uniques = pd.factorize(pd.Series(label_values(scores, frame, c), dtype=object), use_na_sentinel=False)
        keys[c] = np.array([condition_level(v) for v in uniques], dtype=object)[codes]
    by = [*_KEYS, *present]
    columns = [*by, *MAP_COLUMNS]
    if work.empty:
        return pd.DataFrame(columns=columns)
    # one integer key per (detector, feature_set, protocol, condition levels): metric_by's
    # cost is per cell and per key column
    cell_codes, cell_keys = pd.factorize(pd.MultiIndex.from_frame(keys[by]))
    work["_cell"] = cell_codes
    params = replace(params, far_levels=(float(far),))
    long = metric_by(work, severity, negatives=negatives, by=("_cell",), params=params)
    if long.empty:
        return pd.DataFrame(columns=columns)
    tpr_name = metric_names(params.far_levels)[-1]
    cell = {
        name: long[long["metric"] == name].reset_index(drop=True) for name in ("roc_auc", "roc_auc_pooled", tpr_name)
    }
    head = cell[tpr_name]
    cell_of = head["_cell"].to_numpy(dtype=int)
    out = pd.DataFrame(list(cell_keys[cell_of]), columns=by) if len(head) else pd.DataFrame(columns=by)
    out["severity_percent"] = pd.to_numeric(head["level"], errors="coerce").astype(float).to_numpy()
    out["negatives"] = head["negatives"].astype(str).to_numpy()
    out["far"] = float(far)
    auc, pooled = cell["roc_auc"], cell["roc_auc_pooled"]
    out["auc"] = auc["value"].to_numpy(dtype=float)
    out["auc_ci_low"] = auc["ci_low"].to_numpy(dtype=float)
    out["auc_ci_high"] = auc["ci_high"].to_numpy(dtype=float)
    out["auc_pooled"] = pooled["value"].to_numpy(dtype=float)
    out["tpr_at_far"] = head["value"].to_numpy(dtype=float)
    out["tpr_ci_low"] = head["ci_low"].to_numpy(dtype=float)
    out["tpr_ci_high"] = head["ci_high"].to_numpy(dtype=float)
    # the cracked rows of each cell (the healthy ones are the rest of its test rows)
    cracked = work[work["y"].to_numpy().astype(int) == 1]
    counts = cracked.groupby(["_cell", severity], sort=False).agg(
        n_cracked_windows=("group", "size"), n_cracked_groups=("group", "nunique")
    )
    counts = counts.reindex(pd.MultiIndex.from_arrays([cell_of, out["severity_percent"].to_numpy()]))
    out["n_cracked_windows"] = counts["n_cracked_windows"].to_numpy(dtype=np.int64)
    out["n_healthy_windows"] = head["n_test_windows"].to_numpy(dtype=np.int64) - out["n_cracked_windows"].to_numpy()
    out["n_cracked_groups"] = counts["n_cracked_groups"].to_numpy(dtype=np.int64)
    out["n_test_groups"] = head["n_test_groups"].to_numpy(dtype=np.int64)
    out["n_boot_valid"] = head["n_boot_valid"].to_numpy(dtype=np.int64)
    reasons = [t or a for t, a in zip(head["reason"].astype(str), auc["reason"].astype(str), strict=True)]
    out["reason"] = reasons
    # order: keys as the scores have them, condition levels, severity
    sort_columns, helpers = [], {}
    for c in _KEYS:
        first = list(protocols) if c == "protocol" and protocols is not None else []
        order = {v: i for i, v in enumerate(dict.fromkeys([*first, *scores[c]]))}
        helpers[f"_{c}"] = out[c].map(order)
        sort_columns.append(f"_{c}")
    for c in present:
        levels = sorted(set(out[c]), key=_level_sort_key)
        helpers[f"_{c}"] = out[c].map({v: i for i, v in enumerate(levels)})
        sort_columns.append(f"_{c}")
    out = out.assign(**helpers).sort_values([*sort_columns, "severity_percent"], kind="stable")
    return out.drop(columns=sort_columns).reset_index(drop=True)[columns]


def best_detector_per_feature_set(
    metrics: pd.DataFrame,
    *,
    protocols: Sequence[str] | None = None,
    metric: str = "roc_auc",
    fold: str = "all",
) -> pd.DataFrame:
    """Per (protocol, feature set), the detector with the highest pooled ``metric``.

    Parameters
    ----------
    metrics : DataFrame
        ``EvaluationResult.metrics`` (detector, feature_set, protocol, fold, metric, value).
    protocols : sequence of str, optional
        The protocols considered (default: every one of ``metrics``).
    metric, fold : str
        The row of each (detector, feature set, protocol) compared: by default the ROC-AUC
        pooled over the protocol's folds.

    Returns
    -------
    DataFrame, one row per (protocol, feature set) with a finite value
        Columns protocol, feature_set, detector, value; protocols and feature sets in the
        order of ``metrics``. Among equal values the detector listed first in ``metrics``
        is chosen. NaN values (e.g. a failed fit) never win.

    Examples
    --------
    >>> metrics = pd.DataFrame({"detector": ["a", "b", "a", "b"], "feature_set": ["f", "f", "g", "g"],
    ...     "protocol": "grouped_cv", "fold": "all", "metric": "roc_auc", "value": [0.7, 0.9, 0.8, 0.8]})
    >>> best_detector_per_feature_set(metrics)
         protocol feature_set detector  value
    0  grouped_cv           f        b    0.9
    1  grouped_cv           g        a    0.8
    """
    columns = ["protocol", "feature_set", "detector", "value"]
    if metrics is None or metrics.empty:
        return pd.DataFrame(columns=columns)
    table = metrics[(metrics["fold"] == fold) & (metrics["metric"] == metric)]
    if protocols is not None:
        table = table[table["protocol"].isin(list(protocols))]
    table = table[np.isfinite(table["value"].astype(float))]
    rows = []
    for protocol, block in table.groupby("protocol", sort=False):
        for feature_set, candidates in block.groupby("feature_set", sort=False):
            top = candidates.sort_values("value", ascending=False, kind="stable").iloc[0]
            rows.append((protocol, feature_set, str(top["detector"]), float(top["value"])))
    return pd.DataFrame(rows, columns=columns)


def select_detectors(table: pd.DataFrame, best: pd.DataFrame) -> pd.DataFrame:
    """The rows of ``table`` (with detector, feature_set, protocol columns, e.g. a map or
    scores) of the (protocol, feature set, detector) triples of ``best``
    (:func:`best_detector_per_feature_set`), in the order of ``table``."""
    chosen = set(zip(best["protocol"], best["feature_set"], best["detector"], strict=True))
    keep = [
        (p, f, d) in chosen for p, f, d in zip(table["protocol"], table["feature_set"], table["detector"], strict=True)
    ]
    return table[np.asarray(keep, dtype=bool)].reset_index(drop=True)


def minimum_detectable_severity(
    map_table: pd.DataFrame,
    *,
    tpr: float = 0.9,
    metric: str = "tpr_at_far",
    by: Sequence[str] | None = None,
    best: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """The minimum detectable severity (MDS) per detector, feature set, protocol and condition.

    The MDS of a curve (one (detector, feature_set, protocol, condition levels...) of the
    map, its severities ascending) is the lowest severity s such that ``metric`` is at
    least ``tpr`` at s **and at every larger severity tested**: detection must not be lost
    again as the crack grows. A NaN value (e.g. no healthy rows) counts as not meeting it.
    When the largest severity tested does not meet it, the curve is "not detected" (MDS
    NaN). ``first_severity_meeting`` is the lowest severity meeting it regardless of what
    follows; ``monotone`` is False when some larger severity then falls below ``tpr``
    again (the MDS is then above the first crossing).

    Parameters
    ----------
    map_table : DataFrame
        A :func:`detectability_map` table.
    tpr : float
        The level ``metric`` must reach (0.9: 90 % of the cracked windows detected).
    metric : str
        The map column compared with ``tpr``: ``tpr_at_far`` (default: the detection rate
        at the map's false-alarm rate, 5 %), or e.g. ``auc``.
    by : sequence of str, optional
        The columns of a curve (default: detector, feature_set, protocol and the map's
        condition columns, :func:`condition_columns`).
    best : DataFrame, optional
        :func:`best_detector_per_feature_set`: keep only each (protocol, feature set)'s
        chosen detector, one curve per feature set and condition.

    Returns
    -------
    DataFrame, one row per curve
        The ``by`` columns, then :data:`MDS_COLUMNS`: minimum_detectable_severity (float
        % or NaN), detected (bool), label ("4 %" or "not detected"),
        first_severity_meeting (float or NaN), monotone (bool), max_severity (the largest
        severity tested), n_severities, metric, threshold (``tpr``).

    Examples
    --------
    >>> m = pd.DataFrame({"detector": "d", "feature_set": "f", "protocol": "grouped_cv",
    ...     "severity_percent": [1.0, 2.0, 4.0, 8.0], "tpr_at_far": [0.2, 0.95, 0.85, 0.99]})
    >>> minimum_detectable_severity(m)[["minimum_detectable_severity", "label", "first_severity_meeting", "monotone"]]
       minimum_detectable_severity label  first_severity_meeting  monotone
    0                          8.0   8 %                     2.0     False
    """
    table = map_table if best is None else select_detectors(map_table, best)
    if by is None:
        by = [*_KEYS, *condition_columns(table)]
    by = list(by)
    columns = [*by, *MDS_COLUMNS]
    if metric not in table.columns:
        raise ValueError(f"the map has no column {metric!r}")
    if table.empty:
        return pd.DataFrame(columns=columns)
    rows = []
    for key, block in table.groupby(by, sort=False):
        keys = key if isinstance(key, tuple) else (key,)
        block = block.sort_values("severity_percent", kind="stable")
        severities = block["severity_percent"].to_numpy(dtype=float)
        values = block[metric].to_numpy(dtype=float)
        meets = np.isfinite(values) & (values >= tpr)
        # the trailing run of severities that meet the level
        start = severities.size
        while start > 0 and meets[start - 1]:
            start -= 1
        mds = float(severities[start]) if start < severities.size else math.nan
        first = float(severities[meets][0]) if meets.any() else math.nan
        detected = math.isfinite(mds)
        rows.append(
            (
                *keys,
                mds,
                detected,
                f"{mds:g} %" if detected else "not detected",
                first,
                bool(not meets.any() or meets[np.argmax(meets) :].all()),
                float(severities[-1]),
                int(severities.size),
                metric,
                float(tpr),
            )
        )
    return pd.DataFrame(rows, columns=columns)
