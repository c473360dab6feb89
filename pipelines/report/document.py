"""Evaluation reports: ``report.json``, ``report.md`` and a self-contained ``report.html``.

:func:`write_report` turns a :class:`detect.evaluation.EvaluationResult` (and the features
table it was computed on) into three files in ``out_dir``, each written atomically, plus
the figures as PNG files under ``out_dir/figures/`` (referenced by report.md; embedded as
``data:image/png;base64`` URIs in report.html, which fetches nothing).

report.json schema ("gearcm-report/1"); every NaN / infinity is written as null::

    {
      "schema": "gearcm-report/1",
      "verdict": str,              # the plain-language paragraph at the top of the reports
      "summary": {                 # the numbers the verdict is built from (null when absent)
        "best": {detector, feature_set, protocol, auc, ci_low, ci_high, n_test_groups, n_tied} | null,
        "protocols": {protocol: {auc, ci_low, ci_high, n_test_groups} | null},  # best pair
        "baseline": {detector, feature_set, auc, ci_low, ci_high} | null,  # threshold detector
        "classical": {detector, feature_set, auc, ci_low, ci_high} | null,     # best fourier/tsa pair
        "decomposition": {detector, feature_set, auc, ci_low, ci_high} | null  # best mrdmd/wavelet pair
      },
      "provenance": {              # the features table's gearcm.* metadata, and the run's
        "gearcm.version": str, "gearcm.features_config_hash": str, ...,
        "report.gearcm_version": str, "report.n_boot": int, "report.seed": int,
        "report.dataset_dir": str | null
      },
      "metrics": [ {detector, feature_set, protocol, fold, metric, value, ci_low, ci_high,
                    n_test_windows, n_test_groups, n_boot_valid, reason} ... ],
      "per_scenario": [ {detector, feature_set, protocol, internal_setting,
                         severity_percent, wind, scenario, n_cracked_windows,
                         n_healthy_windows, n_cracked_recordings, detection_rate,
                         false_alarm_rate, auc, healthy_source, twin_group,
                         twin_shared_by} ... ],
      "scenario_matrix": {         # the paper's layout: scenarios x feature sets
        "protocol": str | null, "detectors": {feature_set: detector}, "cell": "auc / detection_rate",
        "rows": [ {internal_setting, wind, severity_percent, <feature_set>: "0.98 / 0.75", ...} ... ]
      },
      "detectability": {           # detection against severity per condition (docs/report.md)
        "protocols": [str], "far": 0.05, "conditions": [str], "levels": {condition: [str]},
        "severity_column": str | null, "severities": [float], "n_boot": int,
        "trained_within": bool,    # detectors trained within each condition ([detect] train_within)
        "detectors": {protocol: {feature_set: detector}},   # each feature set's best detector
        "reason": str | null,      # why the map does not apply (then rows is empty)
        "rows": [ {detector, feature_set, protocol, <condition>..., severity_percent, negatives,
                   far, auc, auc_ci_low, auc_ci_high, auc_pooled, tpr_at_far, tpr_ci_low,
                   tpr_ci_high, n_cracked_windows, n_healthy_windows, n_cracked_groups,
                   n_test_groups, n_boot_valid, reason} ... ]
      },
      "minimum_detectable_severity": {
        "tpr": 0.9, "far": 0.05, "metric": "tpr_at_far", "rule": str, "reason": str | null,
        "rows": [ {detector, feature_set, protocol, <condition>..., minimum_detectable_severity,
                   detected, label, first_severity_meeting, monotone, max_severity,
                   n_severities, metric, threshold} ... ]
      },
      "failures": [ {detector, feature_set, protocol, fold, reason} ... ],
      "extrapolation": [ {protocol, fold, n_test, n_test_outside, outside_training} ... ],  # folds
                   # testing outside the healthy training range of a condition ([detect] condition)
      "figures": [ {name, file, caption} ... ],   # file relative to out_dir
      "figure_errors": [ {name, reason} ... ]     # figures that could not be drawn
    }

metrics: see :class:`detect.evaluation.EvaluationResult` (fold "all" pools a protocol's
folds; metric one of roc_auc, balanced_accuracy, precision, recall, f1, false_alarm_rate,
tpr_at_far_1pct, tpr_at_far_5pct). A protocol the table cannot support is listed in
failures with fold "*". detectability and minimum_detectable_severity: see
:func:`gearcm.pipelines.report.tables.detectability` and :mod:`gearcm.detect.detectability`;
the keys are always present (new in the same schema: no existing key changed).
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

from gearcm import __version__
from gearcm.pipelines.common import atomic_write_json, atomic_write_text, json_safe
from gearcm.pipelines.formats.mcap import read_recording
from gearcm.pipelines.report.figures import (
    FigureSet,
    fig_by,
    fig_components,
    fig_detectability,
    fig_distributions,
    fig_revolution,
    fig_roc,
    fig_spectrum,
    healthy_cracked_pair,
    report_channel,
)
from gearcm.pipelines.report.summary import (
    METRIC_KEYS,
    SCHEMA,
    extrapolated_folds,
    records,
    summarise,
    verdict_paragraph,
)
from gearcm.pipelines.report.tables import (
    Detectability,
    detectability,
    html_table,
    markdown_table,
    mds_tables,
    metrics_table,
    scenario_matrix,
    scenario_table,
)


def _matrix_document(result) -> dict[str, Any]:
    protocol, table, chosen = scenario_matrix(result)
    return {"protocol": protocol, "detectors": chosen, "cell": "auc / detection_rate", "rows": records(table)}


EXTRAPOLATION_CAPTION = (
    "Folds whose test windows lie outside the range of an operating condition over the fold's healthy training "
    "windows: the condition-aware detectors extrapolate their healthy baseline there (n_test_outside of n_test "
    "test windows)."
)

#: the rule of report.json's minimum_detectable_severity
MDS_RULE = (
    "the lowest crack severity whose detection rate at the false-alarm rate far (tpr_at_far) is at least "
    "tpr, at that severity and at every larger severity tested (a missing value counts as below); otherwise not detected"
)


def _detectability_documents(det: Detectability) -> tuple[dict[str, Any], dict[str, Any]]:
    """report.json's "detectability" and "minimum_detectable_severity" (module docstring)."""
    base = {
        "protocols": det.protocols,
        "far": det.far,
        "conditions": det.conditions,
        "levels": det.levels(),
        "severity_column": det.severity,
        "severities": det.severities,
        "detectors": det.detectors(),
        "n_boot": det.n_boot,
        "trained_within": det.trained_within,
        "reason": det.reason,
    }
    mds = {
        "tpr": det.tpr,
        "far": det.far,
        "metric": "tpr_at_far",
        "rule": MDS_RULE,
        "reason": det.reason,
    }
    if not det.applies:
        return {**base, "rows": []}, {**mds, "rows": []}
    return {**base, "rows": records(det.map)}, {**mds, "rows": records(det.mds)}


def build_report(
    result,
    frame,
    provenance: dict,
    dataset_dir=None,
    figures: list | None = None,
    figure_errors: list | None = None,
    *,
    detectability_result: Detectability | None = None,
) -> dict[str, Any]:
    """The report.json document (module docstring). detectability_result: the
    :func:`detectability` of ``result`` when already computed."""
    summary = summarise(result)
    det = detectability_result if detectability_result is not None else detectability(result, frame)
    det_doc, mds_doc = _detectability_documents(det)
    prov = dict(provenance)
    if "gearcm.features_config" in prov:
        try:
            prov["gearcm.features_config"] = json.loads(prov["gearcm.features_config"])
        except (TypeError, ValueError):
            pass
    prov.update(
        {
            "report.gearcm_version": __version__,
            "report.n_boot": int(result.params.n_boot),
            "report.seed": int(result.params.seed),
            "report.dataset_dir": str(dataset_dir) if dataset_dir is not None else None,
        }
    )
    metric_cols = [c for c in METRIC_KEYS if c in result.metrics.columns]
    # the two large tables are JSON-ready as records() returns them; json_safe the rest
    tables = {
        "metrics": records(result.metrics[metric_cols]),
        "per_scenario": records(result.per_scenario),
        "detectability": det_doc,
        "minimum_detectable_severity": mds_doc,
    }
    document = json_safe(
        {
            "schema": SCHEMA,
            "verdict": verdict_paragraph(result, summary),
            "summary": summary,
            "provenance": prov,
            "metrics": [],
            "per_scenario": [],
            "scenario_matrix": _matrix_document(result),
            "detectability": {},
            "minimum_detectable_severity": {},
            "failures": records(result.failures),
            "extrapolation": records(extrapolated_folds(result)),
            "figures": figures or [],
            "figure_errors": figure_errors or [],
        }
    )
    return {key: tables.get(key, value) for key, value in document.items()}


def write_report(
    out_dir, result, frame, provenance: dict, dataset_dir=None, components_dir=None, *, jobs: int | None = 1
) -> Path:
    """Write report.json, report.md and report.html (and figures/) into ``out_dir``; returns
    the path of report.html. dataset_dir: the MCAP dataset, for the signal figures;
    components_dir: the features stage's ``components/`` directory, whose saved
    decompositions are used (when present for both recordings) instead of recomputing them.
    jobs: 1 draws the figures one after the other; otherwise each is drawn in a process of
    its own while the tables are written (:class:`FigureSet`; the same files)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summarise(result)
    figs = FigureSet(out_dir, parallel=jobs != 1)
    if dataset_dir is not None:
        pair = healthy_cracked_pair(frame, Path(dataset_dir))
        if pair is None:
            figs.errors.append({"name": "revolution", "reason": f"{dataset_dir}: no healthy/cracked MCAP pair found"})
        else:
            base, hp, cp = pair
            try:
                healthy, cracked = read_recording(hp), read_recording(cp)
            except Exception as error:
                figs.errors.append({"name": "revolution", "reason": f"cannot read {cp}: {error}"})
            else:
                figs.add(
                    "revolution",
                    f"{base}: acceleration over one shaft revolution, healthy vs cracked, with the "
                    "crack window (crack angle + recovery) shaded.",
                    lambda: fig_revolution(base, healthy, cracked, report_channel(cracked, provenance)),
                )
                figs.add(
                    "spectrum",
                    f"{base}: amplitude spectra with the mesh harmonics (teeth x shaft frequency) and "
                    "±1-3 shaft-order sidebands.",
                    lambda: fig_spectrum(base, healthy, cracked, report_channel(cracked, provenance)),
                )
                figs.add(
                    "components",
                    f"{base}: mrDMD and embedded-wavelet components per level of the first window, healthy vs cracked.",
                    lambda: fig_components(base, healthy, cracked, provenance, components_dir),
                )
    figs.add(
        "distributions",
        "Window distributions of the most separating single features, healthy vs cracked.",
        lambda: fig_distributions(frame),
    )
    figs.add(
        "roc",
        "ROC curves of the pooled out-of-fold scores per feature set for the best detector, and "
        "confusion matrices of its verdicts (windows).",
        lambda: fig_roc(result, summary),
    )
    sev = "label.severity_percent" if "label.severity_percent" in frame.columns else "label.scenario_severity_percent"
    figs.add(
        "severity",
        "Detection against crack severity (cracked windows of each severity vs the healthy windows), "
        "best detector, with 95 % cluster-bootstrap intervals.",
        lambda: fig_by(result, summary, sev, frame, "crack severity [%]"),
    )
    if "label.snr_db" in frame.columns and frame["label.snr_db"].dropna().nunique() > 1:
        figs.add(
            "snr",
            "Detection against sensor SNR, best detector.",
            lambda: fig_by(result, summary, "label.snr_db", frame, "SNR [dB]"),
        )
    det = detectability(result, frame)
    if det.applies:
        conditions = " and ".join(c.removeprefix("label.") for c in det.conditions) or "all windows pooled"
        if det.trained_within:
            conditions += "; detectors trained and tested within each condition, [detect] train_within"
        figs.add(
            "detectability",
            f"Detectability map: detection rate at {100 * det.far:g} % false alarms (read off the "
            "test ROC) of the cracked windows of each severity against their healthy twins of the same condition "
            f"({conditions}), for each feature set's best detector (colour) under each protocol (line style); "
            f"dotted: the {det.tpr:g} level of the minimum detectable severity.",
            lambda: fig_detectability(det, "tpr_at_far"),
        )
        figs.add(
            "detectability_auc",
            "Detectability map: AUC of the cracked windows of each severity against their healthy twins of the "
            f"same condition ({conditions}), pairs scored by the same fold model; feature sets and protocols as "
            "in the detectability figure.",
            lambda: fig_detectability(det, "auc"),
        )

    document = build_report(result, frame, provenance, dataset_dir, detectability_result=det)  # figures below
    verdict = document["verdict"]
    metrics = metrics_table(result)
    scenarios = scenario_table(result, summary)
    failures = result.failures if result.failures is not None else None
    prov_rows = [
        (k, v if isinstance(v, str) else json.dumps(v, sort_keys=True)) for k, v in document["provenance"].items()
    ]
    best = summary["best"]
    scen_title = (
        f"Per scenario ({best['detector']} on {best['feature_set']}, {best.get('protocol')})"
        if best
        else "Per scenario"
    )

    matrix_protocol, matrix, chosen = scenario_matrix(result)
    matrix_title = f"The scenarios side by side ({matrix_protocol})"
    matrix_caption = (
        "Each cell: AUC of the scenario's cracked windows against its healthy twin / detection rate at "
        "the verdict threshold, for each feature set's best detector under this protocol ("
        + ", ".join(f"{fs}: {d}" for fs, d in chosen.items())
        + ")."
    )
    mds_title = "Minimum detectable severity"
    mds_caption = (
        f"The lowest crack severity detected at a rate of at least {det.tpr:g} at "
        f"{100 * det.far:g} % false alarms, at that severity and at every larger one tested "
        "(read off the test ROC of the cracked windows against their healthy twins of the same condition), "
        "for each feature set's best detector under the protocol; * : the rate reached the level at a lower "
        "severity and fell below it again at a larger one."
    )
    mds = mds_tables(det)
    figs.finish()
    document["figures"], document["figure_errors"] = json_safe(figs.items), json_safe(figs.errors)
    atomic_write_json(out_dir / "report.json", document)

    md = ["# gearcm detection report", "", "## Verdict", "", verdict, ""]
    for item in figs.items:
        md += [f"![{item['name']}]({item['file']})", "", f"*{item['caption']}*", ""]
    for item in figs.errors:
        md += [f"> figure {item['name']} not drawn: {item['reason']}", ""]
    md += [
        "## Metrics (pooled over folds)",
        "",
        "AUC with 95 % cluster-bootstrap interval; balanced accuracy of the verdicts; detection rate at 1 % / 5 % "
        "false-alarm rate read off the test ROC.",
        "",
        markdown_table(metrics),
        f"## {matrix_title}",
        "",
        matrix_caption,
        "",
        markdown_table(matrix),
        f"## {mds_title}",
        "",
    ]
    if mds:
        md += [mds_caption, ""]
        for protocol, table in mds.items():
            md += [f"### {protocol}", "", markdown_table(table)]
    else:
        md += [f"_Not computed: {det.reason}._", ""]
    md += [
        f"## {scen_title}",
        "",
        markdown_table(scenarios),
    ]
    if failures is not None and len(failures):
        md += ["## Failures", "", markdown_table(failures)]
    outside = extrapolated_folds(result)
    if len(outside):
        md += ["## Extrapolation", "", EXTRAPOLATION_CAPTION, "", markdown_table(outside)]
    md += ["## Provenance", "", "| key | value |", "|---|---|"]
    md += [f"| {k} | {str(v).replace('|', '/')[:200]} |" for k, v in prov_rows]
    atomic_write_text(out_dir / "report.md", "\n".join(md) + "\n")

    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}"
        "table{border-collapse:collapse;font-size:12px;margin:1em 0}td,th{border:1px solid #ccc;padding:2px 6px}"
        "th{background:#eee}.verdict{font-size:1.05em;background:#f5f8ff;border-left:4px solid #36c;padding:.8em}"
        "figure{margin:1.5em 0}img{max-width:100%}figcaption{font-size:.9em;color:#555}"
    )
    body = [
        f'<h1>gearcm detection report</h1><h2>Verdict</h2><p class="verdict" id="verdict">{html.escape(verdict)}</p>'
    ]
    for item in figs.items:
        data = base64.b64encode(figs.png[item["name"]]).decode("ascii")
        body.append(
            f'<figure><img alt="{html.escape(item["name"])}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(item['caption'])}</figcaption></figure>"
        )
    for item in figs.errors:
        body.append(f"<p><em>figure {html.escape(item['name'])} not drawn: {html.escape(item['reason'])}</em></p>")
    body.append("<h2>Metrics (pooled over folds)</h2>" + html_table(metrics))
    body.append(f"<h2>{html.escape(matrix_title)}</h2><p>{html.escape(matrix_caption)}</p>" + html_table(matrix))
    section = [f'<section id="minimum-detectable-severity"><h2>{mds_title}</h2>']
    if mds:
        section.append(f"<p>{html.escape(mds_caption)}</p>")
        for protocol, table in mds.items():
            section.append(f'<h3 id="mds-{html.escape(protocol)}">{html.escape(protocol)}</h3>' + html_table(table))
    else:
        section.append(f"<p><em>Not computed: {html.escape(str(det.reason))}.</em></p>")
    body.append("".join(section) + "</section>")
    body.append(f"<h2>{html.escape(scen_title)}</h2>" + html_table(scenarios))
    if failures is not None and len(failures):
        body.append("<h2>Failures</h2>" + html_table(failures))
    if len(outside):
        body.append(
            f'<section id="extrapolation"><h2>Extrapolation</h2><p>{html.escape(EXTRAPOLATION_CAPTION)}</p>'
            + html_table(outside)
            + "</section>"
        )
    body.append(
        "<h2>Provenance</h2><table>"
        + "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v)[:300])}</td></tr>" for k, v in prov_rows)
        + "</table>"
    )
    page = (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>gearcm detection report</title>'
        f"<style>{style}</style></head><body>{''.join(body)}</body></html>\n"
    )
    atomic_write_text(out_dir / "report.html", page)
    return out_dir / "report.html"
