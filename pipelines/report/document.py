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
      "failures": [ {detector, feature_set, protocol, fold, reason} ... ],
      "figures": [ {name, file, caption} ... ],   # file relative to out_dir
      "figure_errors": [ {name, reason} ... ]     # figures that could not be drawn
    }

metrics: see :class:`detect.evaluation.EvaluationResult` (fold "all" pools a protocol's
folds; metric one of roc_auc, balanced_accuracy, precision, recall, f1, false_alarm_rate,
tpr_at_far_1pct, tpr_at_far_5pct). A protocol the table cannot support is listed in
failures with fold "*".
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from gearcm import __version__
from gearcm.pipelines.common import atomic_output, atomic_write_json, atomic_write_text, json_safe
from gearcm.pipelines.stages.features import shaft_and_teeth

SCHEMA = "gearcm-report/1"
REPORT_KEYS = ("schema", "verdict", "summary", "provenance", "metrics", "per_scenario", "scenario_matrix", "failures",
               "figures", "figure_errors")
METRIC_KEYS = ("detector", "feature_set", "protocol", "fold", "metric", "value", "ci_low", "ci_high",
               "n_test_windows", "n_test_groups")
PROTOCOL_NAMES = {
    "grouped_cv": "grouped cross-validation",
    "leave_one_wind_out": "leave-one-wind-out",
    "leave_one_setting_out": "leave-one-setting-out",
    "train_one_severity": "train-on-one-severity",
}
CLASSICAL_SETS = ("fourier", "tsa")
DECOMPOSITION_SETS = ("mrdmd", "wavelet")


def set_family(feature_set: str) -> str:
    """The method a feature set is built from: "mrdmd:sideband_amplitude" -> "mrdmd"."""
    return str(feature_set).split(":", 1)[0].strip()


def _in_family(table, families) -> "object":
    return table["feature_set"].map(set_family).isin(families)


def _records(frame) -> list[dict]:
    if frame is None or len(frame) == 0:
        return []
    return [json_safe(r) for r in frame.to_dict("records")]


# --------------------------------------------------------------------------- numbers


def _pooled(metrics, metric: str = "roc_auc"):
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
        "detector": r["detector"], "feature_set": r["feature_set"],
        "auc": json_safe(r["value"]), "ci_low": json_safe(r["ci_low"]), "ci_high": json_safe(r["ci_high"]),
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
    auc = _pooled(result.metrics)
    summary: dict[str, Any] = {"best": None, "protocols": {}, "baseline": None, "classical": None, "decomposition": None}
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
            key = [float(mean.get((d, f), -1.0)) for d, f in zip(tied["detector"], tied["feature_set"])]
            low = tied["ci_low"].astype(float).fillna(-1.0).to_numpy()
            pick = sorted(range(len(tied)), key=lambda i: (-key[i], -low[i]))[0]
            best = _row(tied.iloc[[pick]])
    summary["best"] = best
    if best is not None:
        summary["best"]["protocol"] = str(reference["protocol"].iloc[0])
        for protocol in dict.fromkeys(auc["protocol"]):
            row = _row(auc, detector=best["detector"], feature_set=best["feature_set"], protocol=protocol)
            summary["protocols"][protocol] = None if row is None else {
                k: row[k] for k in ("auc", "ci_low", "ci_high", "n_test_groups")
            }
        summary["best"]["n_tied"] = int((candidates["value"].astype(float) >= float(best["auc"]) - 0.005).sum())
    summary["baseline"] = _best(reference[reference["detector"] == "threshold"])
    summary["classical"] = _best(reference[_in_family(reference, CLASSICAL_SETS)])
    summary["decomposition"] = _best(reference[_in_family(reference, DECOMPOSITION_SETS)])
    return summary


def _fmt(x, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}f}"


def _ci(row: dict | None) -> str:
    if row is None:
        return "n/a"
    text = f"AUC {_fmt(row['auc'])}"
    if row.get("ci_low") is not None and row.get("ci_high") is not None:
        text += f" (95 % CI {_fmt(row['ci_low'])}-{_fmt(row['ci_high'])})"
    return text


def verdict_paragraph(result, summary: dict | None = None) -> str:
    """A plain-language paragraph generated from the numbers (module docstring)."""
    summary = summary or summarise(result)
    best = summary["best"]
    if best is None:
        return ("No detector produced a usable score on this table, so nothing can be said about crack "
                "detection; see the failures list.")
    protocol = best.get("protocol", "grouped_cv")
    parts = []
    strength = "clearly" if (best["ci_low"] or 0) >= 0.9 else "moderately" if (best["auc"] or 0) >= 0.75 else "barely"
    parts.append(
        f"Under {PROTOCOL_NAMES.get(protocol, protocol)} (splits over physical recordings), the best combination "
        f"is the {best['detector']} detector on {best['feature_set']} features with {_ci(best)}: cracked windows are "
        f"{strength} separated from healthy ones."
    )
    if (best.get("n_tied") or 1) > 1:
        parts.append(f"{best['n_tied']} detector/feature-set combinations come within 0.005 of this AUC; the one with "
                     "the highest mean AUC over all protocols is named.")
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
    other, kind = (classical, "classical") if set_family(best["feature_set"]) not in CLASSICAL_SETS else (summary["decomposition"], "decomposition")
    names = CLASSICAL_SETS if kind == "classical" else DECOMPOSITION_SETS
    if other is not None:
        cmp.append(f"the best {kind} ({'/'.join(names)}) features reach {_ci(other)} "
                   f"with {other['detector']} on {other['feature_set']}")
    if cmp:
        parts.append("For comparison, " + " and ".join(cmp) + ".")
    caveats = []
    widths = {p: n["ci_high"] - n["ci_low"] for p, n in summary["protocols"].items()
              if n and n["ci_low"] is not None and n["ci_high"] is not None}
    if best["ci_low"] is None:
        caveats.append("no confidence intervals were computed (n_boot = 0 or too few groups)")
    elif widths and max(widths.values()) > 0.2:
        widest = max(widths, key=widths.get)
        groups = (summary["protocols"][widest] or {}).get("n_test_groups")
        caveats.append(f"the {PROTOCOL_NAMES.get(widest, widest)} interval is wide ({widths[widest]:.2f}): the "
                       f"bootstrap resamples only {groups} physical recordings, so small differences between "
                       "combinations are not significant")
    failures = getattr(result, "failures", None)
    if failures is not None and len(failures):
        skipped = sorted({str(p) for p, f in zip(failures["protocol"], failures["fold"]) if f == "*"})
        n_failed = int((failures["fold"] != "*").sum())
        if skipped:
            caveats.append("protocol(s) " + ", ".join(skipped) + " could not run on this table")
        if n_failed:
            caveats.append(f"{n_failed} fold fit(s) failed and were left out (see failures)")
    if caveats:
        parts.append("Caveat: " + "; ".join(caveats) + ".")
    else:
        parts.append("The intervals are narrow and every protocol ran, but these are simulated recordings; "
                     "field data will be noisier.")
    return " ".join(parts)


# --------------------------------------------------------------------------- figures


class _Figures:
    def __init__(self, out_dir: Path):
        self.dir = out_dir / "figures"
        self.items: list[dict] = []
        self.errors: list[dict] = []
        self.png: dict[str, bytes] = {}

    def add(self, name: str, caption: str, draw) -> None:
        import matplotlib

        matplotlib.use("Agg", force=True)
        import matplotlib.pyplot as plt

        try:
            fig = draw()
        except Exception as error:  # a figure that cannot be drawn must not sink the report
            plt.close("all")
            self.errors.append({"name": name, "reason": f"{type(error).__name__}: {error}"})
            return
        if fig is None:
            return
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=90, bbox_inches="tight")
        plt.close(fig)
        data = buffer.getvalue()
        self.dir.mkdir(parents=True, exist_ok=True)
        with atomic_output(self.dir / f"{name}.png") as fh:
            fh.write(data)
        self.png[name] = data
        self.items.append({"name": name, "file": f"figures/{name}.png", "caption": caption})


def _pair(frame, dataset_dir: Path) -> tuple[str, Path, Path] | None:
    ids = frame["recording_id"].astype(str) if "recording_id" in frame.columns else []
    for rec in dict.fromkeys(ids):
        if rec.endswith("-cracked"):
            base = rec[: -len("-cracked")]
            cracked, healthy = dataset_dir / f"{rec}.mcap", dataset_dir / f"{base}-healthy.mcap"
            if cracked.is_file() and healthy.is_file():
                return base, healthy, cracked
    for cracked in sorted(dataset_dir.glob("*-cracked.mcap")):
        base = cracked.name[: -len("-cracked.mcap")]
        healthy = dataset_dir / f"{base}-healthy.mcap"
        if healthy.is_file():
            return base, healthy, cracked
    if "label.health" in frame.columns:  # real recordings, named freely: the first of each
        health = frame.drop_duplicates("recording_id").set_index("recording_id")["label.health"].astype(str)
        first = {h: next((r for r, v in health.items() if v == h and (dataset_dir / f"{r}.mcap").is_file()), None)
                 for h in ("healthy", "cracked")}
        if first["healthy"] and first["cracked"]:
            return (f"{first['cracked']} vs {first['healthy']}", dataset_dir / f"{first['healthy']}.mcap",
                    dataset_dir / f"{first['cracked']}.mcap")
    return None


def _meta_float(recording, record: str, key: str) -> float:
    return float(json.loads(recording.metadata[record][key]))


def _shaft_angle(recording) -> np.ndarray:
    """The shaft angle [rad] per acceleration sample: the recorded channel, else (a real
    recording without one) the nominal speed times time."""
    if "shaft_angle" in recording.signals:
        return np.asarray(recording.signals["shaft_angle"].samples, dtype=float)
    signal = recording.signals["acceleration"]
    shaft = shaft_and_teeth(recording, "the recording")[0]
    return 2 * np.pi * shaft * np.arange(len(signal.samples)) / signal.sample_rate


def _fig_revolution(base, healthy, cracked):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.5))
    teeth = shaft_and_teeth(cracked, "the cracked recording")[1]
    for rec, label, color in ((healthy, "healthy", "tab:blue"), (cracked, "cracked", "tab:red")):
        theta = _shaft_angle(rec)
        acc = np.asarray(rec.signals["acceleration"].samples, dtype=float)
        turn = np.floor((theta - theta[0]) / (2 * np.pi))
        k = 1 if np.any(turn == 1) else 0
        take = turn == k
        ax.plot(np.degrees(theta[take] - theta[0] - 2 * np.pi * k), acc[take], lw=0.8, color=color, label=label, alpha=0.85)
    crack = cracked.metadata.get("gearcm.crack", {})
    if "angle_deg" in crack:  # simulated: the crack window is known; real recordings: not shaded
        width = _meta_float(cracked, "gearcm.crack", "recovery_mesh_periods") * 360.0 / teeth
        start = _meta_float(cracked, "gearcm.crack", "angle_deg") % 360.0
        ax.axvspan(start, min(start + width, 360.0), color="orange", alpha=0.3, label="crack window")
    ax.set_xlim(0, 360)
    ax.set_xlabel("shaft angle in the revolution [deg]")
    ax.set_ylabel(f"acceleration [{cracked.signals['acceleration'].unit}]")
    ax.set_title(f"{base}: one revolution, healthy vs cracked")
    ax.legend(loc="upper right", fontsize=8)
    return fig


def _fig_spectrum(base, healthy, cracked):
    import matplotlib.pyplot as plt

    shaft, teeth = shaft_and_teeth(cracked, "the cracked recording")
    mesh = teeth * shaft
    fig, ax = plt.subplots(figsize=(9, 3.8))
    for rec, label, color in ((healthy, "healthy", "tab:blue"), (cracked, "cracked", "tab:red")):
        sig = rec.signals["acceleration"]
        x = np.asarray(sig.samples, dtype=float)
        x = x - x.mean()
        amp = np.abs(np.fft.rfft(x * np.hanning(x.size))) * 2.0 / np.hanning(x.size).sum()
        freq = np.fft.rfftfreq(x.size, 1.0 / sig.sample_rate)
        keep = freq <= 3.5 * mesh
        ax.semilogy(freq[keep], np.maximum(amp[keep], 1e-300), lw=0.7, color=color, label=label, alpha=0.8)
    for h in range(1, 4):
        ax.axvline(h * mesh, color="k", ls="--", lw=0.9, label="mesh harmonics" if h == 1 else None)
        for k in (1, 2, 3):
            for sign in (-1, 1):
                ax.axvline(h * mesh + sign * k * shaft, color="green", ls=":", lw=0.7,
                           label="±shaft-order sidebands" if (h, k, sign) == (1, 1, -1) else None)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("amplitude")
    ax.set_title(f"{base}: amplitude spectra (mesh {mesh:.0f} Hz = {teeth:g} x {shaft:.1f} Hz)")
    ax.legend(fontsize=8, loc="upper right")
    return fig


def _components(provenance, recordings):
    from dataclasses import replace

    from gearcm.features.methods import WindowFeatures
    from gearcm.pipelines.config import FeaturesSection

    values = json.loads(provenance.get("gearcm.features_config", "{}") or "{}")
    section = FeaturesSection(**values) if values else FeaturesSection()
    params = replace(section.params(), methods=("mrdmd", "wavelet"))
    out = []
    for rec in recordings:
        sig = rec.signals[section.signal]
        shaft, teeth = shaft_and_teeth(rec, "a report recording")
        calc = WindowFeatures(params, sig.sample_rate, shaft, teeth)
        window = np.asarray(sig.samples[: calc.length], dtype=float)
        _, comps = calc.compute(window, None)
        out.append((comps, sig.sample_rate, shaft))
    return out


def _saved_components(components_dir, base, recordings):
    """Window 0 of each method from ``components/<recording>.npz`` of both recordings, or None."""
    if components_dir is None:
        return None
    paths = [Path(components_dir) / f"{base}-{health}.npz" for health in ("healthy", "cracked")]
    if not all(p.is_file() for p in paths):
        return None
    out = []
    for path, rec in zip(paths, recordings):
        with np.load(path) as data:
            comps = {m: np.asarray(data[m][0], dtype=float) for m in ("mrdmd", "wavelet") if m in data.files}
        if not comps:
            return None
        sig = rec.signals["acceleration"]
        out.append((comps, sig.sample_rate, shaft_and_teeth(rec, "a report recording")[0]))
    return out


def _fig_components(base, healthy, cracked, provenance, components_dir=None):
    import matplotlib.pyplot as plt

    pair = _saved_components(components_dir, base, [healthy, cracked]) or _components(provenance, [healthy, cracked])
    (h, rate, shaft), (c, _, _) = pair
    methods = [m for m in ("mrdmd", "wavelet") if m in h and m in c]
    levels = max(h[m].shape[0] for m in methods)
    fig, axes = plt.subplots(levels, len(methods), figsize=(5 * len(methods), 1.3 * levels), squeeze=False, sharex=True)
    for j, m in enumerate(methods):
        n = h[m].shape[1]
        # two shaft revolutions in the middle of the window: away from the edge effects
        half = min(int(round(rate / shaft)), n // 2)
        seg = slice(n // 2 - half, n // 2 + half)
        t = np.arange(n)[seg] / rate * 1e3
        for i in range(levels):
            ax = axes[i, j]
            if i < h[m].shape[0]:
                ax.plot(t, h[m][i][seg], lw=0.6, color="tab:blue", label="healthy")
                ax.plot(t, c[m][i][seg], lw=0.6, color="tab:red", alpha=0.8, label="cracked")
                last = "residual" if m == "mrdmd" else "approx"
                ax.set_ylabel(last if i == h[m].shape[0] - 1 else f"L{i + 1}", fontsize=8)
            ax.tick_params(labelsize=7)
        axes[0, j].set_title(f"{m} components (first window, middle two revolutions)", fontsize=9)
        axes[-1, j].set_xlabel("time [ms]")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle(base)
    return fig


def _separating(frame, k: int = 4) -> list[tuple[str, float]]:
    from gearcm.detect.features import feature_columns
    from gearcm.detect.groups import cracked_labels
    from gearcm.detect.metrics import roc_auc

    y = cracked_labels(frame)
    out = []
    for c in feature_columns(frame):
        x = frame[c].to_numpy(dtype=float, na_value=np.nan)
        ok = np.isfinite(x)
        if ok.sum() < 4 or len(set(y[ok])) < 2 or np.ptp(x[ok]) == 0:
            continue
        out.append((c, roc_auc(y[ok], x[ok])))
    out.sort(key=lambda item: -abs(item[1] - 0.5))
    return out[:k]


def _fig_distributions(frame):
    import matplotlib.pyplot as plt

    from gearcm.detect.groups import cracked_labels

    top = _separating(frame)
    if not top:
        raise ValueError("no feature column with both classes")
    y = cracked_labels(frame)
    fig, axes = plt.subplots(1, len(top), figsize=(3.3 * len(top), 3), squeeze=False)
    for ax, (c, auc) in zip(axes[0], top):
        x = frame[c].to_numpy(dtype=float, na_value=np.nan)
        ok = np.isfinite(x)
        bins = np.histogram_bin_edges(x[ok], bins=20)
        ax.hist(x[ok & (y == 0)], bins=bins, alpha=0.6, color="tab:blue", label="healthy")
        ax.hist(x[ok & (y == 1)], bins=bins, alpha=0.6, color="tab:red", label="cracked")
        ax.set_title(f"{c}\n(window AUC {auc:.2f})", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    return fig


def _roc(y, s):
    order = np.argsort(-s, kind="stable")
    y = y[order]
    tp = np.r_[0, np.cumsum(y)]
    fp = np.r_[0, np.cumsum(1 - y)]
    return fp / max(fp[-1], 1), tp / max(tp[-1], 1)


def _fig_roc(result, summary):
    import matplotlib.pyplot as plt

    best = summary["best"]
    if best is None:
        raise ValueError("no best detector")
    protocol = best.get("protocol", "grouped_cv")
    s = result.scores
    s = s[(s["detector"] == best["detector"]) & (s["protocol"] == protocol)]
    sets = list(dict.fromkeys(s["feature_set"]))
    fig, axes = plt.subplots(1, 1 + len(sets), figsize=(4 + 2.4 * len(sets), 3.6),
                             gridspec_kw={"width_ratios": [1.8] + [1] * len(sets)})
    ax = axes[0]
    for fs in sets:
        b = s[s["feature_set"] == fs]
        fpr, tpr = _roc(b["y"].to_numpy().astype(int), b["decision"].to_numpy(dtype=float))
        ax.plot(fpr, tpr, lw=1.2, label=fs)
    ax.plot([0, 1], [0, 1], color="grey", ls=":", lw=0.8)
    ax.set_xlabel("false-alarm rate")
    ax.set_ylabel("detection rate")
    ax.set_title(f"ROC, {best['detector']}, {protocol} (pooled out-of-fold)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    for ax, fs in zip(axes[1:], sets):
        b = s[s["feature_set"] == fs]
        y, v = b["y"].to_numpy().astype(int), b["verdict"].to_numpy().astype(int)
        m = np.array([[np.sum((y == 0) & (v == 0)), np.sum((y == 0) & (v == 1))],
                      [np.sum((y == 1) & (v == 0)), np.sum((y == 1) & (v == 1))]])
        ax.imshow(m, cmap="Blues")
        for i in range(2):
            for j in range(2):
                ax.text(j, i, str(m[i, j]), ha="center", va="center", fontsize=9)
        ax.set_xticks([0, 1], ["healthy", "cracked"], fontsize=7)
        ax.set_yticks([0, 1], ["healthy", "cracked"], fontsize=7)
        ax.set_xlabel("verdict", fontsize=7)
        ax.set_title(fs, fontsize=8)
    axes[1].set_ylabel("truth", fontsize=7)
    return fig


def _fig_by(result, summary, column: str, frame, xlabel: str):
    import matplotlib.pyplot as plt

    from gearcm.detect.evaluation import metric_by
    from gearcm.detect.metrics import BootstrapParams

    best = summary["best"]
    if best is None:
        raise ValueError("no best detector")
    protocol = best.get("protocol", "grouped_cv")
    s = result.scores
    s = s[(s["detector"] == best["detector"]) & (s["protocol"] == protocol)]
    table = metric_by(s, column, frame=frame.reset_index(drop=True), negatives="auto",
                      params=BootstrapParams(n_boot=min(int(result.params.n_boot), 200), seed=int(result.params.seed)))
    if table.empty:
        raise ValueError(f"no cracked rows with {column}")
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, metric, title in ((axes[0], "roc_auc", "AUC"), (axes[1], "recall", "detection rate (at the verdict threshold)")):
        t = table[table["metric"] == metric]
        for fs, b in t.groupby("feature_set", sort=False):
            x = np.array([float(v) for v in b["level"]])
            order = np.argsort(x)
            val = b["value"].to_numpy(dtype=float)[order]
            lo = b["ci_low"].to_numpy(dtype=float)[order]
            hi = b["ci_high"].to_numpy(dtype=float)[order]
            ax.errorbar(x[order], val, yerr=[np.nan_to_num(val - lo), np.nan_to_num(hi - val)], marker="o", capsize=3, label=fs)
        ax.set_xlabel(xlabel)
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"{title}, {best['detector']}, {protocol}", fontsize=9)
    axes[0].legend(fontsize=7)
    return fig


# --------------------------------------------------------------------------- tables


def metrics_table(result):
    """One row per (detector, feature set, protocol) of the pooled metrics (fold "all")."""
    import pandas as pd

    m = result.metrics
    if m is None or m.empty:
        return pd.DataFrame(columns=["detector", "feature_set", "protocol", "auc", "balanced_accuracy",
                                     "tpr_at_far_1pct", "tpr_at_far_5pct"])
    m = m[m["fold"] == "all"]
    rows = []
    for (d, fs, p), b in m.groupby(["detector", "feature_set", "protocol"], sort=False):
        get = {r["metric"]: r for r in b.to_dict("records")}

        def v(name):
            return get[name]["value"] if name in get else math.nan

        auc = get.get("roc_auc", {})
        auc_text = _fmt(auc.get("value"))
        if auc and np.isfinite(auc.get("ci_low", np.nan)) and np.isfinite(auc.get("ci_high", np.nan)):
            auc_text += f" [{_fmt(auc['ci_low'])}, {_fmt(auc['ci_high'])}]"
        rows.append({"detector": d, "feature_set": fs, "protocol": p, "auc": auc_text,
                     "balanced_accuracy": _fmt(v("balanced_accuracy")),
                     "tpr_at_far_1pct": _fmt(v("tpr_at_far_1pct")), "tpr_at_far_5pct": _fmt(v("tpr_at_far_5pct"))})
    return pd.DataFrame(rows)


def scenario_table(result, summary):
    """The per-scenario rows of the best (detector, feature set) under its protocol."""
    import pandas as pd

    ps = result.per_scenario
    best = summary["best"]
    if ps is None or ps.empty or best is None:
        return pd.DataFrame()
    t = ps[(ps["detector"] == best["detector"]) & (ps["feature_set"] == best["feature_set"])
           & (ps["protocol"] == best.get("protocol", "grouped_cv"))]
    out = t[["internal_setting", "severity_percent", "wind", "n_cracked_windows", "n_healthy_windows",
             "detection_rate", "false_alarm_rate", "auc"]].copy()
    for c in ("detection_rate", "false_alarm_rate", "auc"):
        out[c] = [_fmt(x) for x in out[c]]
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
    auc = _pooled(result.metrics)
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
        cells = t.assign(**{feature_set: [f"{_fmt(a)} / {_fmt(d)}" for a, d in zip(t["auc"], t["detection_rate"])]})
        cells = cells[["internal_setting", "wind", "severity_percent", feature_set]]
        table = cells if table is None else table.merge(cells, on=["internal_setting", "wind", "severity_percent"], how="outer")
    if table is None or table.empty:
        return protocol, pd.DataFrame(), chosen
    table = table.sort_values(["internal_setting", "wind", "severity_percent"], kind="stable").reset_index(drop=True)
    table["severity_percent"] = [f"{x:g}" for x in table["severity_percent"]]
    return protocol, table.fillna("n/a"), chosen


def _md_table(frame) -> str:
    if frame is None or frame.empty:
        return "_(no rows)_\n"
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in frame.itertuples(index=False):
        lines.append("| " + " | ".join(str(x).replace("|", "\\|") for x in r) + " |")
    return "\n".join(lines) + "\n"


def _html_table(frame) -> str:
    if frame is None or frame.empty:
        return "<p><em>(no rows)</em></p>"
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in r) + "</tr>" for r in frame.itertuples(index=False)
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


# --------------------------------------------------------------------------- write


def _matrix_document(result) -> dict[str, Any]:
    protocol, table, chosen = scenario_matrix(result)
    return {"protocol": protocol, "detectors": chosen, "cell": "auc / detection_rate", "rows": _records(table)}


def build_report(result, frame, provenance: dict, dataset_dir=None, figures: list | None = None,
                 figure_errors: list | None = None) -> dict[str, Any]:
    """The report.json document (module docstring)."""
    summary = summarise(result)
    prov = dict(provenance)
    if "gearcm.features_config" in prov:
        try:
            prov["gearcm.features_config"] = json.loads(prov["gearcm.features_config"])
        except (TypeError, ValueError):
            pass
    prov.update({
        "report.gearcm_version": __version__,
        "report.n_boot": int(result.params.n_boot),
        "report.seed": int(result.params.seed),
        "report.dataset_dir": str(dataset_dir) if dataset_dir is not None else None,
    })
    metric_cols = [c for c in (*METRIC_KEYS, "n_boot_valid", "reason") if c in result.metrics.columns]
    return json_safe({
        "schema": SCHEMA,
        "verdict": verdict_paragraph(result, summary),
        "summary": summary,
        "provenance": prov,
        "metrics": _records(result.metrics[metric_cols]),
        "per_scenario": _records(result.per_scenario),
        "scenario_matrix": _matrix_document(result),
        "failures": _records(result.failures),
        "figures": figures or [],
        "figure_errors": figure_errors or [],
    })


def write_report(out_dir, result, frame, provenance: dict, dataset_dir=None, components_dir=None) -> Path:
    """Write report.json, report.md and report.html (and figures/) into ``out_dir``; returns
    the path of report.html. dataset_dir: the MCAP dataset, for the signal figures;
    components_dir: the features stage's ``components/`` directory, whose saved
    decompositions are used (when present for both recordings) instead of recomputing them."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summarise(result)
    figs = _Figures(out_dir)
    if dataset_dir is not None:
        from gearcm.pipelines.formats.mcap import read_recording

        pair = _pair(frame, Path(dataset_dir))
        if pair is None:
            figs.errors.append({"name": "revolution", "reason": f"{dataset_dir}: no healthy/cracked MCAP pair found"})
        else:
            base, hp, cp = pair
            try:
                healthy, cracked = read_recording(hp), read_recording(cp)
            except Exception as error:
                figs.errors.append({"name": "revolution", "reason": f"cannot read {cp}: {error}"})
            else:
                figs.add("revolution", f"{base}: acceleration over one shaft revolution, healthy vs cracked, with the "
                         "crack window (crack angle + recovery) shaded.", lambda: _fig_revolution(base, healthy, cracked))
                figs.add("spectrum", f"{base}: amplitude spectra with the mesh harmonics (teeth x shaft frequency) and "
                         "±1-3 shaft-order sidebands.", lambda: _fig_spectrum(base, healthy, cracked))
                figs.add("components", f"{base}: mrDMD and embedded-wavelet components per level of the first window, "
                         "healthy vs cracked.", lambda: _fig_components(base, healthy, cracked, provenance, components_dir))
    figs.add("distributions", "Window distributions of the most separating single features, healthy vs cracked.",
             lambda: _fig_distributions(frame))
    figs.add("roc", "ROC curves of the pooled out-of-fold scores per feature set for the best detector, and "
             "confusion matrices of its verdicts (windows).", lambda: _fig_roc(result, summary))
    sev = "label.severity_percent" if "label.severity_percent" in frame.columns else "label.scenario_severity_percent"
    figs.add("severity", "Detection against crack severity (cracked windows of each severity vs the healthy windows), "
             "best detector, with 95 % cluster-bootstrap intervals.",
             lambda: _fig_by(result, summary, sev, frame, "crack severity [%]"))
    if "label.snr_db" in frame.columns and frame["label.snr_db"].dropna().nunique() > 1:
        figs.add("snr", "Detection against sensor SNR, best detector.",
                 lambda: _fig_by(result, summary, "label.snr_db", frame, "SNR [dB]"))

    document = build_report(result, frame, provenance, dataset_dir, figs.items, figs.errors)
    atomic_write_json(out_dir / "report.json", document)

    verdict = document["verdict"]
    metrics = metrics_table(result)
    scenarios = scenario_table(result, summary)
    failures = result.failures if result.failures is not None else None
    prov_rows = [(k, v if isinstance(v, str) else json.dumps(v, sort_keys=True)) for k, v in document["provenance"].items()]
    best = summary["best"]
    scen_title = (f"Per scenario ({best['detector']} on {best['feature_set']}, {best.get('protocol')})"
                  if best else "Per scenario")

    matrix_protocol, matrix, chosen = scenario_matrix(result)
    matrix_title = f"The scenarios side by side ({matrix_protocol})"
    matrix_caption = ("Each cell: AUC of the scenario's cracked windows against its healthy twin / detection rate at "
                      "the verdict threshold, for each feature set's best detector under this protocol ("
                      + ", ".join(f"{fs}: {d}" for fs, d in chosen.items()) + ").")

    md = ["# gearcm detection report", "", "## Verdict", "", verdict, ""]
    for item in figs.items:
        md += [f"![{item['name']}]({item['file']})", "", f"*{item['caption']}*", ""]
    for item in figs.errors:
        md += [f"> figure {item['name']} not drawn: {item['reason']}", ""]
    md += ["## Metrics (pooled over folds)", "",
           "AUC with 95 % cluster-bootstrap interval; balanced accuracy of the verdicts; detection rate at 1 % / 5 % "
           "false-alarm rate read off the test ROC.", "", _md_table(metrics),
           f"## {matrix_title}", "", matrix_caption, "", _md_table(matrix),
           f"## {scen_title}", "", _md_table(scenarios)]
    if failures is not None and len(failures):
        md += ["## Failures", "", _md_table(failures)]
    md += ["## Provenance", "", "| key | value |", "|---|---|"]
    md += [f"| {k} | {str(v).replace('|', '/')[:200]} |" for k, v in prov_rows]
    atomic_write_text(out_dir / "report.md", "\n".join(md) + "\n")

    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}"
             "table{border-collapse:collapse;font-size:12px;margin:1em 0}td,th{border:1px solid #ccc;padding:2px 6px}"
             "th{background:#eee}.verdict{font-size:1.05em;background:#f5f8ff;border-left:4px solid #36c;padding:.8em}"
             "figure{margin:1.5em 0}img{max-width:100%}figcaption{font-size:.9em;color:#555}")
    body = [f"<h1>gearcm detection report</h1><h2>Verdict</h2><p class=\"verdict\" id=\"verdict\">{html.escape(verdict)}</p>"]
    for item in figs.items:
        data = base64.b64encode(figs.png[item["name"]]).decode("ascii")
        body.append(f"<figure><img alt=\"{html.escape(item['name'])}\" src=\"data:image/png;base64,{data}\">"
                    f"<figcaption>{html.escape(item['caption'])}</figcaption></figure>")
    for item in figs.errors:
        body.append(f"<p><em>figure {html.escape(item['name'])} not drawn: {html.escape(item['reason'])}</em></p>")
    body.append("<h2>Metrics (pooled over folds)</h2>" + _html_table(metrics))
    body.append(f"<h2>{html.escape(matrix_title)}</h2><p>{html.escape(matrix_caption)}</p>" + _html_table(matrix))
    body.append(f"<h2>{html.escape(scen_title)}</h2>" + _html_table(scenarios))
    if failures is not None and len(failures):
        body.append("<h2>Failures</h2>" + _html_table(failures))
    body.append("<h2>Provenance</h2><table>" + "".join(
        f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v)[:300])}</td></tr>" for k, v in prov_rows) + "</table>")
    page = (f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>gearcm detection report</title>"
            f"<style>{style}</style></head><body>{''.join(body)}</body></html>\n")
    atomic_write_text(out_dir / "report.html", page)
    return out_dir / "report.html"
