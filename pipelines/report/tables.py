"""The report's tables: metrics, per scenario, the scenario matrix, as Markdown and HTML."""

from __future__ import annotations

import html
import math

import numpy as np

from gearcm.pipelines.report.summary import format_number, pooled_metrics


def metrics_table(result):
    """One row per (detector, feature set, protocol) of the pooled metrics (fold "all")."""
    import pandas as pd

    m = result.metrics
    if m is None or m.empty:
        return pd.DataFrame(
            columns=[
                "detector",
                "feature_set",
                "protocol",
                "auc",
                "balanced_accuracy",
                "tpr_at_far_1pct",
                "tpr_at_far_5pct",
            ]
        )
    m = m[m["fold"] == "all"]
    rows = []
    for (d, fs, p), b in m.groupby(["detector", "feature_set", "protocol"], sort=False):
        get = {r["metric"]: r for r in b.to_dict("records")}

        def v(name, get=get):
            return get[name]["value"] if name in get else math.nan

        auc = get.get("roc_auc", {})
        auc_text = format_number(auc.get("value"))
        if auc and np.isfinite(auc.get("ci_low", np.nan)) and np.isfinite(auc.get("ci_high", np.nan)):
            auc_text += f" [{format_number(auc['ci_low'])}, {format_number(auc['ci_high'])}]"
        rows.append(
            {
                "detector": d,
                "feature_set": fs,
                "protocol": p,
                "auc": auc_text,
                "balanced_accuracy": format_number(v("balanced_accuracy")),
                "tpr_at_far_1pct": format_number(v("tpr_at_far_1pct")),
                "tpr_at_far_5pct": format_number(v("tpr_at_far_5pct")),
            }
        )
    return pd.DataFrame(rows)


def scenario_table(result, summary):
    """The per-scenario rows of the best (detector, feature set) under its protocol."""
    import pandas as pd

    ps = result.per_scenario
    best = summary["best"]
    if ps is None or ps.empty or best is None:
        return pd.DataFrame()
    t = ps[
        (ps["detector"] == best["detector"])
        & (ps["feature_set"] == best["feature_set"])
        & (ps["protocol"] == best.get("protocol", "grouped_cv"))
    ]
    out = t[
        [
            "internal_setting",
            "severity_percent",
            "wind",
            "n_cracked_windows",
            "n_healthy_windows",
            "detection_rate",
            "false_alarm_rate",
            "auc",
        ]
    ].copy()
    for c in ("detection_rate", "false_alarm_rate", "auc"):
        out[c] = [format_number(x) for x in out[c]]
    out["severity_percent"] = [f"{x:g}" for x in out["severity_percent"]]
    return out.reset_index(drop=True)


def _matrix_protocol(result) -> str | None:
    """Leave-one-wind-out when evaluated (the paper's question: does it hold under turbulent
    wind it was not trained on?), else the first protocol."""
    protocols = list(dict.fromkeys(result.per_scenario["protocol"])) if result.per_scenario is not None else []
    if not protocols:
        return None
    return "leave_one_wind_out" if "leave_one_wind_out" in protocols else protocols[0]


def scenario_matrix(result):
    """The paper's layout: one row per scenario (internal setting x wind x severity), one
    column per feature set, each cell "AUC / detection rate" of that feature set's best
    detector (highest pooled AUC) under :func:`_matrix_protocol`. Returns (protocol,
    frame, {feature_set: detector})."""
    import pandas as pd

    protocol = _matrix_protocol(result)
    auc = pooled_metrics(result.metrics)
    if protocol is None or auc is None or auc.empty:
        return protocol, pd.DataFrame(), {}
    auc = auc[(auc["protocol"] == protocol) & np.isfinite(auc["value"].astype(float))]
    chosen = {}
    for feature_set, rows in auc.groupby("feature_set", sort=False):
        chosen[feature_set] = str(rows.sort_values("value", ascending=False, kind="stable")["detector"].iloc[0])
    ps = result.per_scenario[result.per_scenario["protocol"] == protocol]
    table = None
    for feature_set, detector in chosen.items():
        t = ps[(ps["feature_set"] == feature_set) & (ps["detector"] == detector)]
        cells = t.assign(
            **{
                feature_set: [
                    f"{format_number(a)} / {format_number(d)}"
                    for a, d in zip(t["auc"], t["detection_rate"], strict=True)
                ]
            }
        )
        cells = cells[["internal_setting", "wind", "severity_percent", feature_set]]
        table = (
            cells
            if table is None
            else table.merge(cells, on=["internal_setting", "wind", "severity_percent"], how="outer")
        )
    if table is None or table.empty:
        return protocol, pd.DataFrame(), chosen
    table = table.sort_values(["internal_setting", "wind", "severity_percent"], kind="stable").reset_index(drop=True)
    table["severity_percent"] = [f"{x:g}" for x in table["severity_percent"]]
    return protocol, table.fillna("n/a"), chosen


def markdown_table(frame) -> str:
    if frame is None or frame.empty:
        return "_(no rows)_\n"
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in frame.itertuples(index=False):
        lines.append("| " + " | ".join(str(x).replace("|", "\\|") for x in r) + " |")
    return "\n".join(lines) + "\n"


def html_table(frame) -> str:
    if frame is None or frame.empty:
        return "<p><em>(no rows)</em></p>"
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in r) + "</tr>" for r in frame.itertuples(index=False)
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
