"""The numbers and figures of docs/real-data.md: the SpectraQuest recordings, end to end.

    python bench/real_data.py periodicity [--data DIR]       # sample rate and tooth counts from the signals
    python bench/real_data.py table FEATURES [--train EXPR]  # train on some conditions, apply at the others
    python bench/real_data.py table runs/paper/features/features.parquet --train 'wind == "steady"'

``periodicity`` reads the ten CSV files of ``DIR`` (default ``../shared/data/spectraquest-30hz``
beside the project), measures each file's revolution period in samples from the mesh
harmonics, prints the table and the sample rate each period implies at 30 Hz, and writes
``docs/figures/real-data-spectrum.png``.

``table`` fits every detector on every feature set of a features table, with and without the
condition (``--condition``, default ``load_percent``; ``--no-condition`` for a table without
one, such as the paper grid), on the rows that ``--train`` selects (a ``--where`` expression;
default ``load_percent <= 20``), and applies it to the other rows. Novelty detectors see only
the healthy training rows; supervised ones see both classes. Per cell: the share of healthy
and of cracked test windows flagged, the window AUC, and how many test recordings get the
right verdict (majority of windows flagged). The peer of the condition-aware detector is the
same detector without the condition: the last columns give the ratio of their healthy-window
false alarms. ``--figure PATH`` draws the per-recording flagged fractions of one detector and
feature set (``--show DETECTOR/SET``, or ``DETECTOR/SET@condition`` for its condition-aware twin).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT.parent / "shared" / "data" / "spectraquest-30hz"
FIGURES = ROOT / "docs" / "figures"
NOVELTY = ("isolation_forest", "one_class_svm", "mahalanobis", "lof")
SUPERVISED = ("logistic", "random_forest", "svm")
SETS = ("mrdmd", "wavelet", "fourier", "tsa", "emd", "all")
#: revolution period (samples) read off the autocorrelation first; the mesh orders refine it
FIRST_GUESS_PERIOD = 430.2
MESH_TEETH = 32


def _read(path: Path) -> np.ndarray:
    import pandas as pd

    return pd.read_csv(path).dropna(how="all").to_numpy(dtype=float)


def _peak(amplitude: np.ndarray, frequency: np.ndarray, centre: float, width: float) -> float:
    band = np.flatnonzero(np.abs(frequency - centre) < width)
    return float(frequency[band[np.argmax(amplitude[band])]])


def periodicity(data: Path) -> None:
    """Revolution period of the shaft that carries the 32-tooth mesh, in samples, per file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = []
    spectra = {}
    for kind in ("h", "b"):
        for load in (0, 10, 20, 30, 40):
            name = f"{kind}30hz{load}"
            x = _read(data / f"{name}.csv")[:, 0]
            x = x - x.mean()
            n_fft = 1 << 22
            amplitude = np.abs(np.fft.rfft(x * np.hanning(x.size), n_fft)) * 2 / (0.5 * x.size)
            frequency = np.arange(amplitude.size) / n_fft  # cycles per sample
            # the h-th mesh harmonic is shaft order 32 h: its frequency gives 32 h / period
            periods = [
                MESH_TEETH * h / _peak(amplitude, frequency, MESH_TEETH * h / FIRST_GUESS_PERIOD, 0.005 * h)
                for h in (1, 2, 3, 4)
            ]
            lags = np.fft.irfft(np.abs(np.fft.rfft(x, 2 * x.size)) ** 2)[:3000]
            hunting = 2000 + int(np.argmax(lags[2000:2300]))
            rows.append((name, x.size, *periods, hunting, lags[hunting] / lags[0]))
            if load == 0:
                spectra[name] = (frequency, amplitude, x)
    print("| file | samples | period from mesh h=1 | h=2 | h=3 | h=4 | autocorrelation peak (lag, r) | fs at 30 Hz |")
    print("|---|---|---|---|---|---|---|---|")
    periods_all = []
    for name, n, p1, p2, p3, p4, hunting, r in rows:
        period = float(np.median([p1, p2, p3, p4]))
        periods_all.append(period)
        print(
            f"| {name} | {n} | {p1:.2f} | {p2:.2f} | {p3:.2f} | {p4:.2f} | {hunting} ({r:.2f}) | {30 * period:.0f} Hz |"
        )
    periods_all = np.array(periods_all)
    print(
        f"period {periods_all.min():.2f}-{periods_all.max():.2f} samples; at 0 % load "
        f"{periods_all[[0, 5]].mean():.2f} -> fs = {30 * periods_all[[0, 5]].mean():.0f} Hz if that shaft turns at 30 Hz"
    )
    from scipy.signal import welch

    figure, axes = plt.subplots(2, 1, figsize=(9, 6), constrained_layout=True)
    period = float(periods_all[[0, 5]].mean())
    for name, (frequency, amplitude, x) in spectra.items():
        # top: Welch-averaged (frames of 16 revolutions), the mesh harmonics; bottom: the
        # whole record's line spectrum at low orders, where the two shafts' orders separate
        f_welch, power = welch(x, fs=1.0, nperseg=int(16 * period))
        axes[0].semilogy(f_welch * period, np.sqrt(power), lw=0.7, label=name)
        low = frequency * period < 4.2
        axes[1].semilogy(frequency[low] * period, amplitude[low], lw=0.7, label=name)
    for h in (1, 2, 3, 4):
        axes[0].axvline(MESH_TEETH * h, color="k", lw=0.5, ls=":")
    for k in np.arange(0.4, 4.2, 0.4):
        axes[1].axvline(k, color="0.75", lw=0.5, ls="--", zorder=0)
    axes[0].set(
        xlabel=f"shaft order (1 = {period:.1f} samples; dotted: mesh harmonics 32, 64, 96, 128)",
        ylabel="amplitude spectral density",
        title="sensor 1 at 0 % load",
        xlim=(0, period / 2),
    )
    axes[1].set(xlabel="shaft order (dashed: multiples of 0.4 = 32/80, the 80-tooth gear's shaft)", ylabel="amplitude")
    axes[0].legend(loc="upper right")
    target = FIGURES / "real-data-spectrum.png"
    figure.savefig(target, dpi=110)
    print(f"wrote {target}")


def table(
    features: Path,
    train_where: str,
    condition: str | None,
    detectors: list[str],
    feature_sets: list[str],
    figure: Path | None,
    show: str,
) -> None:
    """The train-on-some-conditions, apply-at-the-others table (module docstring)."""
    import pandas as pd
    from sklearn.metrics import roc_auc_score

    from gearcm.detect.conditions import condition_values
    from gearcm.detect.detectors import aggregate_by_recording, make_detector
    from gearcm.detect.features import resolve_feature_set, select
    from gearcm.detect.groups import cracked_labels, physical_groups
    from gearcm.detect.selection import where_mask

    frame = pd.read_parquet(features).reset_index(drop=True)
    y = cracked_labels(frame)
    groups = physical_groups(frame)
    train = where_mask(frame, train_where)
    test = ~train
    condition_column = f"label.{condition}" if condition else None
    conditions = condition_values(frame, [condition_column])[:, 0] if condition_column else None
    print(
        f"{features}: train on {train_where!r} ({int(train.sum())} windows, {int((train & (y == 0)).sum())} healthy), "
        f"apply to the other {int(test.sum())} windows of {frame.loc[test, 'recording_id'].nunique()} recordings"
    )
    rows, shown = [], None
    for feature_set in feature_sets:
        try:
            columns = resolve_feature_set(frame, feature_set)
        except (KeyError, ValueError):
            continue
        if not columns:
            continue
        X = pd.DataFrame(select(frame, columns), columns=columns)
        for name in detectors:
            for with_condition in (False, True) if condition_column else (False,):
                started = time.perf_counter()
                A = X.assign(**{condition_column: conditions}) if with_condition else X
                model = make_detector(name, conditions=(condition_column,) if with_condition else ())
                cell = {"detector": name, "feature_set": feature_set, "condition": with_condition}
                try:
                    model.fit(A[train], y[train], groups=groups[train])
                except ValueError as error:
                    rows.append({**cell, "error": str(error)})
                    continue
                scores, verdicts = model.decision_function(A[test]), model.predict(A[test])
                truth = y[test]
                per_recording = aggregate_by_recording(frame[test], scores, verdicts)
                right = (
                    per_recording["verdict_majority"].to_numpy()
                    == (per_recording["label.health"] == "cracked").to_numpy()
                )
                healthy, cracked = 100 * verdicts[truth == 0].mean(), 100 * verdicts[truth == 1].mean()
                rows.append(
                    {
                        **cell,
                        "healthy_flagged": healthy,
                        "cracked_flagged": cracked,
                        "auc": roc_auc_score(truth, scores),
                        "right": int(right.sum()),
                        "recordings": len(per_recording),
                        "meets": bool(right.all() and healthy <= 5 and cracked >= 90),
                        "seconds": time.perf_counter() - started,
                    }
                )
                if show == f"{name}/{feature_set}" + ("@condition" if with_condition else ""):
                    shown = (
                        per_recording,
                        f"{name} on {feature_set}" + (f", condition {condition}" if with_condition else ""),
                    )
                print(rows[-1], file=sys.stderr, flush=True)
    results = pd.DataFrame(rows)
    _print_table(results, bool(condition_column))
    if figure is not None and shown is not None:
        _figure(*shown, figure)


def _print_table(results, with_condition: bool) -> None:
    def cell(row) -> str:
        if isinstance(row.get("error"), str):
            return "refused"
        mark = " **ok**" if row["meets"] else ""
        return (
            f"{row['healthy_flagged']:.0f} / {row['cracked_flagged']:.0f} / {row['auc']:.2f} / "
            f"{row['right']} of {row['recordings']}{mark}"
        )

    sets = list(dict.fromkeys(results["feature_set"]))
    print("\ncells: healthy windows flagged % / cracked windows flagged % / window AUC / recordings right")
    print("| detector | " + " | ".join(sets) + " |")
    print("|---|" + "---|" * len(sets))
    for (name, condition), block in results.groupby(["detector", "condition"], sort=False):
        by_set = {row["feature_set"]: row for row in block.to_dict("records")}
        label = f"{name}, condition" if condition else name
        print(f"| {label} | " + " | ".join(cell(by_set[s]) if s in by_set else "-" for s in sets) + " |")
    if with_condition and "healthy_flagged" in results:
        ok = results.dropna(subset=["healthy_flagged"])
        pivot = ok.pivot_table(index=["detector", "feature_set"], columns="condition", values="healthy_flagged")
        if {False, True} <= set(pivot.columns):
            mean_without, mean_with = pivot[False].mean(), pivot[True].mean()
            print(
                f"\nhealthy windows flagged, mean over cells: {mean_without:.1f} % without the condition, "
                f"{mean_with:.1f} % with it (ratio {mean_with / max(mean_without, 1e-9):.2f})"
            )


def _figure(per_recording, title: str, target: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(7, 3.2), constrained_layout=True)
    colours = ["tab:red" if h == "cracked" else "tab:green" for h in per_recording["label.health"]]
    axis.bar(per_recording["recording_id"], 100 * per_recording["flagged_fraction"], color=colours)
    axis.axhline(50, color="k", lw=0.8, ls="--")
    axis.set(ylabel="windows flagged, %", ylim=(0, 100), title=title)
    axis.set_xlabel("test recordings (red: broken tooth, green: healthy; dashed: the verdict line)")
    figure.savefig(target, dpi=110)
    print(f"wrote {target}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    p = commands.add_parser("periodicity")
    p.add_argument("--data", type=Path, default=DATA)
    t = commands.add_parser("table")
    t.add_argument("features", type=Path)
    t.add_argument("--train", default="load_percent <= 20")
    t.add_argument("--condition", default="load_percent")
    t.add_argument("--no-condition", action="store_true")
    t.add_argument("--detectors", default=",".join(NOVELTY + SUPERVISED))
    t.add_argument("--feature-sets", nargs="+", default=list(SETS), help="feature sets, space-separated")
    t.add_argument("--figure", type=Path)
    t.add_argument("--show", default="mahalanobis/mrdmd")
    args = parser.parse_args()
    if args.command == "periodicity":
        periodicity(args.data)
    else:
        table(
            args.features,
            args.train,
            None if args.no_condition else args.condition,
            args.detectors.split(","),
            args.feature_sets,
            args.figure,
            args.show,
        )


if __name__ == "__main__":
    main()
