"""The report's figures: signals of a healthy/cracked pair, components, distributions,
ROC curves, detection against severity (matplotlib, Agg)."""

from __future__ import annotations

import io
import json
import sys
import threading
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from gearcm.detect.evaluation import metric_by
from gearcm.detect.features import feature_columns
from gearcm.detect.groups import cracked_labels
from gearcm.detect.metrics import BootstrapParams, roc_auc
from gearcm.features.methods import WindowFeatures
from gearcm.pipelines.common import atomic_output
from gearcm.pipelines.config import FeaturesSection
from gearcm.pipelines.errors import DataError
from gearcm.pipelines.report.tables import condition_header
from gearcm.pipelines.stages.features import analysed_channels, shaft_and_teeth


def _render(draw) -> tuple[str, Any]:
    """Draw one figure: ("png", bytes), ("none", None) when ``draw`` returns no figure, or
    ("error", reason) when it raises (a figure that cannot be drawn must not sink the report)."""
    import matplotlib.pyplot as plt

    try:
        fig = draw()
    except Exception as error:
        plt.close("all")
        return "error", f"{type(error).__name__}: {error}"
    if fig is None:
        return "none", None
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return "png", buffer.getvalue()


def _render_in_child(draw, connection) -> None:
    try:
        connection.send(_render(draw))
    except BaseException:
        connection.send(("raise", traceback.format_exc()))
    finally:
        connection.close()


class FigureSet:
    """The report's figures, in the order they are added, as PNG files in ``out_dir/figures``.

    parallel: each figure is drawn in a forked process of its own as soon as it is added,
    and :meth:`finish` collects them (in the order added; the same bytes as drawn here).
    Only on Linux, and only when this process runs no other thread (a forked child could
    wait forever for a lock one of them held); otherwise each is drawn when added.
    """

    def __init__(self, out_dir: Path, parallel: bool = False):
        self.dir = out_dir / "figures"
        self.items: list[dict] = []
        self.errors: list[dict] = []
        self.png: dict[str, bytes] = {}
        self._parallel = parallel and sys.platform.startswith("linux") and threading.active_count() == 1
        self._pending: list[tuple] = []

    def add(self, name: str, caption: str, draw) -> None:
        import matplotlib

        matplotlib.use("Agg", force=True)
        import matplotlib.pyplot  # once here, not in each process that draws a figure

        if not self._parallel:
            self._store(name, caption, _render(draw))
            return
        import multiprocessing

        context = multiprocessing.get_context("fork")
        receive, send = context.Pipe(duplex=False)
        process = context.Process(target=_render_in_child, args=(draw, send), daemon=True)
        process.start()
        send.close()
        self._pending.append((name, caption, receive, process))

    def finish(self) -> None:
        """Wait for the figures drawn in other processes and store them, in the order added."""
        pending, self._pending = self._pending, []
        for name, caption, receive, process in pending:
            try:
                result = receive.recv()
            except EOFError:
                result = ("raise", f"the process drawing it exited with code {process.exitcode}")
            finally:
                receive.close()
                process.join()
            if result[0] == "raise":
                raise RuntimeError(f"figure {name!r} could not be written:\n{result[1]}")
            self._store(name, caption, result)

    def _store(self, name: str, caption: str, result: tuple[str, Any]) -> None:
        kind, data = result
        if kind == "error":
            self.errors.append({"name": name, "reason": data})
            return
        if kind == "none":
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        with atomic_output(self.dir / f"{name}.png") as fh:
            fh.write(data)
        self.png[name] = data
        self.items.append({"name": name, "file": f"figures/{name}.png", "caption": caption})


def healthy_cracked_pair(frame, dataset_dir: Path) -> tuple[str, Path, Path] | None:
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
        first = {
            h: next((r for r, v in health.items() if v == h and (dataset_dir / f"{r}.mcap").is_file()), None)
            for h in ("healthy", "cracked")
        }
        if first["healthy"] and first["cracked"]:
            return (
                f"{first['cracked']} vs {first['healthy']}",
                dataset_dir / f"{first['healthy']}.mcap",
                dataset_dir / f"{first['cracked']}.mcap",
            )
    return None


def _meta_float(recording, record: str, key: str) -> float:
    return float(json.loads(recording.metadata[record][key]))


def _features_section(provenance) -> FeaturesSection:
    values = json.loads(provenance.get("gearcm.features_config", "{}") or "{}")
    return FeaturesSection(**values) if values else FeaturesSection()


def report_channel(recording, provenance) -> str:
    """The channel the signal figures draw: the first one the features were computed on
    (``acceleration`` for simulated recordings, e.g. ``sensor_1`` for a multi-sensor import);
    ``acceleration`` when the recorded config names no channel of this recording."""
    try:
        return analysed_channels(recording, _features_section(provenance), "a report recording")[0]
    except DataError:
        if "acceleration" in recording.signals:
            return "acceleration"
        raise


def _shaft_angle(recording, channel: str) -> np.ndarray:
    """The shaft angle [rad] per sample of ``channel``: the recorded channel, else (a real
    recording without one) the nominal speed times time."""
    if "shaft_angle" in recording.signals:
        return np.asarray(recording.signals["shaft_angle"].samples, dtype=float)
    signal = recording.signals[channel]
    shaft = shaft_and_teeth(recording, "the recording")[0]
    return 2 * np.pi * shaft * np.arange(len(signal.samples)) / signal.sample_rate


def fig_revolution(base, healthy, cracked, channel: str = "acceleration"):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.5))
    teeth = shaft_and_teeth(cracked, "the cracked recording")[1]
    for rec, label, color in ((healthy, "healthy", "tab:blue"), (cracked, "cracked", "tab:red")):
        theta = _shaft_angle(rec, channel)
        acc = np.asarray(rec.signals[channel].samples, dtype=float)
        turn = np.floor((theta - theta[0]) / (2 * np.pi))
        k = 1 if np.any(turn == 1) else 0
        take = turn == k
        ax.plot(
            np.degrees(theta[take] - theta[0] - 2 * np.pi * k), acc[take], lw=0.8, color=color, label=label, alpha=0.85
        )
    crack = cracked.metadata.get("gearcm.crack", {})
    if "angle_deg" in crack:  # simulated: the crack window is known; real recordings: not shaded
        width = _meta_float(cracked, "gearcm.crack", "recovery_mesh_periods") * 360.0 / teeth
        start = _meta_float(cracked, "gearcm.crack", "angle_deg") % 360.0
        ax.axvspan(start, min(start + width, 360.0), color="orange", alpha=0.3, label="crack window")
    ax.set_xlim(0, 360)
    ax.set_xlabel("shaft angle in the revolution [deg]")
    ax.set_ylabel(f"{channel} [{cracked.signals[channel].unit}]")
    ax.set_title(f"{base}: one revolution, healthy vs cracked")
    ax.legend(loc="upper right", fontsize=8)
    return fig


def fig_spectrum(base, healthy, cracked, channel: str = "acceleration"):
    import matplotlib.pyplot as plt

    shaft, teeth = shaft_and_teeth(cracked, "the cracked recording")
    mesh = teeth * shaft
    fig, ax = plt.subplots(figsize=(9, 3.8))
    for rec, label, color in ((healthy, "healthy", "tab:blue"), (cracked, "cracked", "tab:red")):
        sig = rec.signals[channel]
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
                ax.axvline(
                    h * mesh + sign * k * shaft,
                    color="green",
                    ls=":",
                    lw=0.7,
                    label="±shaft-order sidebands" if (h, k, sign) == (1, 1, -1) else None,
                )
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("amplitude")
    ax.set_title(f"{base}: amplitude spectra (mesh {mesh:.0f} Hz = {teeth:g} x {shaft:.1f} Hz)")
    ax.legend(fontsize=8, loc="upper right")
    return fig


def _components(provenance, recordings):
    from dataclasses import replace

    section = _features_section(provenance)
    params = replace(section.params(), methods=("mrdmd", "wavelet"))
    out = []
    for rec in recordings:
        sig = rec.signals[report_channel(rec, provenance)]
        shaft, teeth = shaft_and_teeth(rec, "a report recording")
        calc = WindowFeatures(params, sig.sample_rate, shaft, teeth)
        window = np.asarray(sig.samples[: calc.length], dtype=float)
        _, comps = calc.compute(window, None)
        out.append((comps, sig.sample_rate, shaft))
    return out


def _saved_components(components_dir, base, recordings, channel: str = "acceleration"):
    """Window 0 of each method from ``components/<recording>.npz`` of both recordings, or None."""
    if components_dir is None:
        return None
    paths = [Path(components_dir) / f"{base}-{health}.npz" for health in ("healthy", "cracked")]
    if not all(p.is_file() for p in paths):
        return None
    out = []
    for path, rec in zip(paths, recordings, strict=True):
        with np.load(path) as data:
            comps = {m: np.asarray(data[m][0], dtype=float) for m in ("mrdmd", "wavelet") if m in data.files}
        if not comps:
            return None
        sig = rec.signals[channel]
        out.append((comps, sig.sample_rate, shaft_and_teeth(rec, "a report recording")[0]))
    return out


def fig_components(base, healthy, cracked, provenance, components_dir=None):
    import matplotlib.pyplot as plt

    channel = report_channel(cracked, provenance)
    pair = _saved_components(components_dir, base, [healthy, cracked], channel) or _components(
        provenance, [healthy, cracked]
    )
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


def fig_distributions(frame):
    import matplotlib.pyplot as plt

    top = _separating(frame)
    if not top:
        raise ValueError("no feature column with both classes")
    y = cracked_labels(frame)
    fig, axes = plt.subplots(1, len(top), figsize=(3.3 * len(top), 3), squeeze=False)
    for ax, (c, auc) in zip(axes[0], top, strict=True):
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


def _best_scores(result, summary):
    """The summary's best combination, its protocol, and its per-window scores."""
    best = summary["best"]
    if best is None:
        raise ValueError("no best detector")
    protocol = best.get("protocol", "grouped_cv")
    s = result.scores
    return best, protocol, s[(s["detector"] == best["detector"]) & (s["protocol"] == protocol)]


def fig_roc(result, summary):
    import matplotlib.pyplot as plt

    best, protocol, s = _best_scores(result, summary)
    sets = list(dict.fromkeys(s["feature_set"]))
    fig, axes = plt.subplots(
        1, 1 + len(sets), figsize=(4 + 2.4 * len(sets), 3.6), gridspec_kw={"width_ratios": [1.8] + [1] * len(sets)}
    )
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
    for ax, fs in zip(axes[1:], sets, strict=True):
        b = s[s["feature_set"] == fs]
        y, v = b["y"].to_numpy().astype(int), b["verdict"].to_numpy().astype(int)
        m = np.array(
            [
                [np.sum((y == 0) & (v == 0)), np.sum((y == 0) & (v == 1))],
                [np.sum((y == 1) & (v == 0)), np.sum((y == 1) & (v == 1))],
            ]
        )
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


def fig_by(result, summary, column: str, frame, xlabel: str):
    import matplotlib.pyplot as plt

    best, protocol, s = _best_scores(result, summary)
    table = metric_by(
        s,
        column,
        frame=frame.reset_index(drop=True),
        negatives="auto",
        params=BootstrapParams(n_boot=min(int(result.params.n_boot), 200), seed=int(result.params.seed)),
    )
    if table.empty:
        raise ValueError(f"no cracked rows with {column}")
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, metric, title in (
        (axes[0], "roc_auc", "AUC"),
        (axes[1], "recall", "detection rate (at the verdict threshold)"),
    ):
        t = table[table["metric"] == metric]
        for fs, b in t.groupby("feature_set", sort=False):
            x = np.array([float(v) for v in b["level"]])
            order = np.argsort(x)
            val = b["value"].to_numpy(dtype=float)[order]
            lo = b["ci_low"].to_numpy(dtype=float)[order]
            hi = b["ci_high"].to_numpy(dtype=float)[order]
            ax.errorbar(
                x[order], val, yerr=[np.nan_to_num(val - lo), np.nan_to_num(hi - val)], marker="o", capsize=3, label=fs
            )
        ax.set_xlabel(xlabel)
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"{title}, {best['detector']}, {protocol}", fontsize=9)
    axes[0].legend(fontsize=7)
    return fig


_REF = {"color": "grey", "ls": ":", "lw": 0.8}
_METRIC_LABELS = {"tpr_at_far": "TPR at {far:g} % FAR", "auc": "AUC", "auc_pooled": "AUC (pooled)"}
_METRIC_TITLES = {
    "tpr_at_far": "detection rate at {far:g} % false alarms",
    "auc": "AUC",
    "auc_pooled": "AUC of the pooled decision values",
}


def fig_detectability(det, metric: str = "tpr_at_far"):
    """Detection against crack severity per condition: small multiples (columns: the
    levels of the first condition, e.g. SNR; rows: those of the others, e.g. quality), a
    line per feature set (its best detector; colour) and protocol (line style).
    ``det``: :class:`gearcm.pipelines.report.tables.Detectability`; metric: a map column
    (tpr_at_far, auc)."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    m = det.map
    if m is None or m.empty:
        raise ValueError("no detectability map")
    conditions = list(det.conditions)
    col_levels = list(dict.fromkeys(m[conditions[0]])) if conditions else [None]
    row_keys = list(dict.fromkeys(zip(*(m[c] for c in conditions[1:]), strict=True))) if conditions[1:] else [()]
    feature_sets = list(dict.fromkeys(m["feature_set"]))
    protocols = list(dict.fromkeys(m["protocol"]))
    palette = plt.get_cmap("tab10" if len(feature_sets) <= 10 else "tab20")
    styles = ["-", "--", ":", "-."]
    severities = sorted({float(s) for s in m["severity_percent"]})
    fig, axes = plt.subplots(
        len(row_keys),
        len(col_levels),
        figsize=(1.0 + 2.4 * len(col_levels), 0.9 + 2.0 * len(row_keys)),
        sharex=True,
        sharey=True,
        squeeze=False,
    )
    level_of = {c: m[c].to_numpy(dtype=object) for c in conditions}
    for i, row_key in enumerate(row_keys):
        for j, col_level in enumerate(col_levels):
            ax = axes[i, j]
            mask = np.ones(len(m), dtype=bool)
            if conditions:
                mask &= level_of[conditions[0]] == col_level
            for c, level in zip(conditions[1:], row_key, strict=True):
                mask &= level_of[c] == level
            for (protocol, feature_set), b in m[mask].groupby(["protocol", "feature_set"], sort=False):
                ax.plot(
                    b["severity_percent"].to_numpy(dtype=float),
                    b[metric].to_numpy(dtype=float),
                    color=palette(feature_sets.index(feature_set) % palette.N),
                    ls=styles[protocols.index(protocol) % len(styles)],
                    marker="o",
                    ms=2.5,
                    lw=1.1,
                )
            ax.axhline(det.tpr if metric == "tpr_at_far" else 0.5, **_REF)
            ax.set_ylim(-0.03, 1.03)
            if severities and severities[0] > 0:
                ax.set_xscale("log")
                ax.minorticks_off()
            ax.set_xticks(severities, [f"{s:g}" for s in severities])
            ax.tick_params(labelsize=6)
            if i == 0 and conditions:
                ax.set_title(condition_header(conditions[0], col_level), fontsize=8)
            if j == 0:
                head = ", ".join(condition_header(c, v) for c, v in zip(conditions[1:], row_key, strict=True))
                label = _METRIC_LABELS.get(metric, metric).format(far=100 * det.far)
                ax.set_ylabel((head + "\n" if head else "") + label, fontsize=7)
            if i == len(row_keys) - 1:
                ax.set_xlabel("crack severity [%]", fontsize=7)
    handles = [Line2D([], [], color=palette(k % palette.N), lw=1.5, label=fs) for k, fs in enumerate(feature_sets)]
    handles += [Line2D([], [], color="k", ls=styles[k % len(styles)], lw=1.1, label=p) for k, p in enumerate(protocols)]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 6), fontsize=7, frameon=False)
    title = _METRIC_TITLES.get(metric, metric).format(far=100 * det.far)
    fig.suptitle(f"{title} against crack severity, best detector per feature set", fontsize=9)
    legend_rows = 1 + (len(handles) - 1) // 6
    fig.tight_layout(rect=(0.0, (0.1 + 0.2 * legend_rows) / fig.get_figheight(), 1.0, 1.0))
    return fig
