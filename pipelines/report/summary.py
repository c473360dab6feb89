"""The numbers of a report: the pooled metrics, the best pairs, the verdict paragraph."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gearcm.detect.evaluation import METRIC_COLUMNS
from gearcm.pipelines.common import json_safe

SCHEMA = "gearcm-report/1"
REPORT_KEYS = (
    "schema",
    "verdict",
    "summary",
    "provenance",
    "metrics",
    "per_scenario",
    "scenario_matrix",
    "detectability",
    "minimum_detectable_severity",
    "failures",
    "extrapolation",
    "figures",
    "figure_errors",
)
METRIC_KEYS = METRIC_COLUMNS  # a row of report.json's metrics: the evaluation's columns
PROTOCOL_NAMES = {
    "grouped_cv": "grouped cross-validation",
    "leave_one_wind_out": "leave-one-wind-out",
    "leave_one_setting_out": "leave-one-setting-out",
    "train_one_severity": "train-on-one-severity",
}
CLASSICAL_SETS = ("fourier", "tsa")
DECOMPOSITION_SETS = ("mrdmd", "wavelet")


#: the columns of report.json's extrapolation rows (:func:`extrapolated_folds`)
EXTRAPOLATION_KEYS = ("protocol", "fold", "n_test", "n_test_outside", "outside_training")


def extrapolated_folds(result):
    """The folds whose test windows lie outside the healthy training range of a condition:
    rows of ``result.folds`` with n_test_outside > 0 (columns :data:`EXTRAPOLATION_KEYS`;
    empty when the evaluation had no conditions)."""
    import pandas as pd

    folds = getattr(result, "folds", None)
    if folds is None or "n_test_outside" not in folds.columns:
        return pd.DataFrame(columns=list(EXTRAPOLATION_KEYS))
    return folds.loc[folds["n_test_outside"] > 0, list(EXTRAPOLATION_KEYS)].reset_index(drop=True)


def set_family(feature_set: str) -> str:
    """The method a feature set is built from: "mrdmd:sideband_amplitude" -> "mrdmd",
    "sensor_1.wavelet" -> "wavelet" (one channel's set)."""
    name = str(feature_set).split(":", 1)[0].strip()
    return name if "+" in name else name.rpartition(".")[2]


def _in_family(table, families) -> object:
    return table["feature_set"].map(set_family).isin(families)


def _column_values(column) -> list:
    """``[json_safe(v) for v in column]``, a whole float, integer or boolean column at once."""
    kind = column.dtype.kind if isinstance(column.dtype, np.dtype) else None
    if kind == "f":
        return [v if math.isfinite(v) else None for v in column.to_numpy().tolist()]
    if kind in ("i", "u", "b"):
        return column.to_numpy().tolist()
    return [json_safe(v) for v in column.tolist()]


def records(frame) -> list[dict]:
    """The rows of ``frame`` as JSON-ready dicts: ``[json_safe(r) for r in
    frame.to_dict("records")]``, built column by column (the report's tables have
    thousands of rows)."""
    if frame is None or len(frame) == 0:
        return []
    keys = [str(k) for k in frame.columns]
    columns = [_column_values(frame.iloc[:, j]) for j in range(frame.shape[1])]
    return [dict(zip(keys, row, strict=True)) for row in zip(*columns, strict=True)]


# --------------------------------------------------------------------------- numbers


def pooled_metrics(metrics, metric: str = "roc_auc"):
    if metrics is None or metrics.empty:
        return metrics
    return metrics[(metrics["fold"] == "all") & (metrics["metric"] == metric)]


def _row(table, **where) -> dict | None:
    for key, value in where.items():
        table = table[table[key] == value]
    if table.empty:
        return None
    r = table.iloc[0]
    return {
        "detector": r["detector"],
        "feature_set": r["feature_set"],
        "auc": json_safe(r["value"]),
        "ci_low": json_safe(r["ci_low"]),
        "ci_high": json_safe(r["ci_high"]),
        "n_test_groups": json_safe(r.get("n_test_groups")),
    }


def _best(table) -> dict | None:
    table = table[np.isfinite(table["value"].astype(float))]
    if table.empty:
        return None
    order = table.assign(_low=table["ci_low"].astype(float).fillna(-1.0)).sort_values(
        ["value", "_low"], ascending=False, kind="stable"
    )
    return _row(order)


def summarise(result) -> dict[str, Any]:
    """The numbers the verdict paragraph is built from (module docstring: summary)."""
    auc = pooled_metrics(result.metrics)
    summary: dict[str, Any] = {
        "best": None,
        "protocols": {},
        "baseline": None,
        "classical": None,
        "decomposition": None,
    }
    if auc is None or auc.empty:
        return summary
    cv = auc[auc["protocol"] == "grouped_cv"]
    reference = cv if not cv.empty else auc[auc["protocol"] == auc["protocol"].iloc[0]]
    candidates = reference[reference["detector"] != "threshold"]
    if not np.isfinite(candidates["value"].astype(float)).any():
        candidates = reference
    best = _best(candidates)
    if best is not None:
        # among combinations tied (within 0.005) at the top, the one that transfers best:
        # highest mean AUC over all protocols, then highest lower CI bound
        values = candidates["value"].astype(float)
        tied = candidates[values >= float(best["auc"]) - 0.005]
        if len(tied) > 1:
            mean = auc.groupby(["detector", "feature_set"])["value"].mean()
            key = [float(mean.get((d, f), -1.0)) for d, f in zip(tied["detector"], tied["feature_set"], strict=True)]
            low = tied["ci_low"].astype(float).fillna(-1.0).to_numpy()
            pick = sorted(range(len(tied)), key=lambda i: (-key[i], -low[i]))[0]
            best = _row(tied.iloc[[pick]])
    summary["best"] = best
    if best is not None:
        summary["best"]["protocol"] = str(reference["protocol"].iloc[0])
        for protocol in dict.fromkeys(auc["protocol"]):
            row = _row(auc, detector=best["detector"], feature_set=best["feature_set"], protocol=protocol)
            summary["protocols"][protocol] = (
                None if row is None else {k: row[k] for k in ("auc", "ci_low", "ci_high", "n_test_groups")}
            )
        summary["best"]["n_tied"] = int((candidates["value"].astype(float) >= float(best["auc"]) - 0.005).sum())
    summary["baseline"] = _best(reference[reference["detector"] == "threshold"])
    summary["classical"] = _best(reference[_in_family(reference, CLASSICAL_SETS)])
    summary["decomposition"] = _best(reference[_in_family(reference, DECOMPOSITION_SETS)])
    return summary


def format_number(x, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}f}"


def _ci(row: dict | None) -> str:
    if row is None:
        return "n/a"
    text = f"AUC {format_number(row['auc'])}"
    if row.get("ci_low") is not None and row.get("ci_high") is not None:
        text += f" (95 % CI {format_number(row['ci_low'])}-{format_number(row['ci_high'])})"
    return text


def verdict_paragraph(result, summary: dict | None = None) -> str:
    """A plain-language paragraph generated from the numbers (module docstring)."""
    summary = summary or summarise(result)
    best = summary["best"]
    if best is None:
        return (
            "No detector produced a usable score on this table, so nothing can be said about crack "
            "detection; see the failures list."
        )
    protocol = best.get("protocol", "grouped_cv")
    parts = []
    strength = "clearly" if (best["ci_low"] or 0) >= 0.9 else "moderately" if (best["auc"] or 0) >= 0.75 else "barely"
    parts.append(
        f"Under {PROTOCOL_NAMES.get(protocol, protocol)} (splits over physical recordings), the best combination "
        f"is the {best['detector']} detector on {best['feature_set']} features with {_ci(best)}: cracked windows are "
        f"{strength} separated from healthy ones."
    )
    if (best.get("n_tied") or 1) > 1:
        parts.append(
            f"{best['n_tied']} detector/feature-set combinations come within 0.005 of this AUC; the one with "
            "the highest mean AUC over all protocols is named."
        )
    transfer = []
    for other, numbers in summary["protocols"].items():
        if other == protocol:
            continue
        name = PROTOCOL_NAMES.get(other, other)
        if numbers is None or numbers["auc"] is None:
            transfer.append(f"{name}: no result")
            continue
        delta = numbers["auc"] - best["auc"] if best["auc"] is not None else 0.0
        trend = "holds up" if delta > -0.05 else "drops" if delta > -0.2 else "falls sharply"
        transfer.append(f"{name} {trend} ({_ci(numbers)})")
    if transfer:
        parts.append("Tested on conditions it was not trained on, the same combination: " + "; ".join(transfer) + ".")
    baseline, classical = summary["baseline"], summary["classical"]
    cmp = []
    if baseline is not None:
        cmp.append(f"the single-feature threshold baseline reaches {_ci(baseline)} on {baseline['feature_set']}")
    other, kind = (
        (classical, "classical")
        if set_family(best["feature_set"]) not in CLASSICAL_SETS
        else (summary["decomposition"], "decomposition")
    )
    names = CLASSICAL_SETS if kind == "classical" else DECOMPOSITION_SETS
    if other is not None:
        cmp.append(
            f"the best {kind} ({'/'.join(names)}) features reach {_ci(other)} "
            f"with {other['detector']} on {other['feature_set']}"
        )
    if cmp:
        parts.append("For comparison, " + " and ".join(cmp) + ".")
    caveats = []
    widths = {
        p: n["ci_high"] - n["ci_low"]
        for p, n in summary["protocols"].items()
        if n and n["ci_low"] is not None and n["ci_high"] is not None
    }
    if best["ci_low"] is None:
        caveats.append("no confidence intervals were computed (n_boot = 0 or too few groups)")
    elif widths and max(widths.values()) > 0.2:
        widest = max(widths, key=widths.get)
        groups = (summary["protocols"][widest] or {}).get("n_test_groups")
        caveats.append(
            f"the {PROTOCOL_NAMES.get(widest, widest)} interval is wide ({widths[widest]:.2f}): the "
            f"bootstrap resamples only {groups} physical recordings, so small differences between "
            "combinations are not significant"
        )
    failures = getattr(result, "failures", None)
    if failures is not None and len(failures):
        skipped = sorted({str(p) for p, f in zip(failures["protocol"], failures["fold"], strict=True) if f == "*"})
        n_failed = int((failures["fold"] != "*").sum())
        if skipped:
            caveats.append("protocol(s) " + ", ".join(skipped) + " could not run on this table")
        if n_failed:
            caveats.append(f"{n_failed} fold fit(s) failed and were left out (see failures)")
    outside = extrapolated_folds(result)
    if len(outside):
        caveats.append(
            f"{len(outside)} fold(s) test at operating conditions outside their healthy training range "
            f"(e.g. {outside['protocol'].iloc[0]} {outside['fold'].iloc[0]}: {outside['outside_training'].iloc[0]}), "
            "so their verdicts extrapolate the baseline (see Extrapolation)"
        )
    if caveats:
        parts.append("Caveat: " + "; ".join(caveats) + ".")
    else:
        parts.append(
            "The intervals are narrow and every protocol ran, but these are simulated recordings; "
            "field data will be noisier."
        )
    return " ".join(parts)
