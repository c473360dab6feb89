"""Features throughput, old against new in one run (issue 13, goals 1, 2, 3 and 5).

    python bench/features_throughput.py --paper runs/bench/paper   # everything (~5 min)
    python bench/features_throughput.py --quick                    # 10 s recording, no paper run

The old code is the commit before the throughput work, from the git history
(bench/baseline.py); every measurement runs in its own process, old then new, so that peak
RSS is separate and both see the same machine state. Goals:

1. ``gearcm features`` on the simulated paper dataset (144 windows, all methods), 2 workers;
2. one Table 5 window (30 Hz shaft at 66,666.67 Hz: 48,333 samples, delay 33,333), all
   methods, one core, warm (second call), and the process's peak RSS;
3. the real-time factor on one core: a 60 s gear-like recording at 25.6 kHz with a 30 Hz
   shaft (32 teeth), the default ``[features]`` (windows of 27,800 samples, 50 % overlap),
   and the same without the Hankel singular values (``singular_values = 0``);
5. the same numbers: every feature column of goals 1 and 3, old against new, as the largest
   relative difference |a - b| / max(|a|, |b|) (NaN where both are NaN counts as equal).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
TABLE5 = dict(sample_rate=200e3 / 3, shaft_frequency=30.0, teeth=32)
REALTIME = dict(sample_rate=25_600.0, shaft_frequency=30.0, teeth=32)
FEATURE_PREFIXES = ("mrdmd", "wavelet", "fourier", "gcm", "emd")
GOALS = {
    "paper": ("1. paper features, 144 windows, 2 workers", "s", 10.0),
    "window": ("2. one Table 5 window, 1 core", "s", 0.15),
    "window_rss": ("2. peak RSS of that process", "MB", 500.0),
    "realtime": ("3. real-time factor, 60 s at 25.6 kHz, 1 core", "x", 5.0),
    "realtime_nosv": ("3. the same with singular_values = 0", "x", 5.0),
}


def _signal(seconds: float, sample_rate: float, shaft_frequency: float, teeth: int):
    sys.path.insert(0, str(HERE))  # run with python -P: only bench/, never the tree's gearcm
    from features_mrdmd import gear_signal

    m = int(round(seconds * sample_rate))
    x = gear_signal(m, sample_rate=sample_rate, shaft_frequency=shaft_frequency, teeth=teeth)
    return x, 2 * np.pi * shaft_frequency * np.arange(m) / sample_rate


def child_window() -> dict:
    from threadpoolctl import threadpool_limits

    from gearcm.features import FeatureParams, WindowFeatures

    calc = WindowFeatures(FeatureParams(), TABLE5["sample_rate"], TABLE5["shaft_frequency"], TABLE5["teeth"])
    x, angle = _signal(calc.length / TABLE5["sample_rate"], **TABLE5)
    x, angle = x[: calc.length], angle[: calc.length]
    with threadpool_limits(limits=1):
        started = time.perf_counter()
        calc.compute(x, angle)  # first call: numba kernels loaded, per-size plans built
        first = time.perf_counter() - started
        times = []
        for _ in range(3):
            started = time.perf_counter()
            calc.compute(x, angle)
            times.append(time.perf_counter() - started)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"window": min(times), "window_first": first, "window_rss": rss, "length": calc.length}


def child_realtime(seconds: float, table_path: str, singular_values: int = 3) -> dict:
    from threadpoolctl import threadpool_limits

    from gearcm.features import FeatureParams, WindowFeatures

    x, angle = _signal(seconds, **REALTIME)
    with threadpool_limits(limits=1):
        started = time.perf_counter()
        params = FeatureParams(singular_values=singular_values)
        calc = WindowFeatures(params, REALTIME["sample_rate"], REALTIME["shaft_frequency"], REALTIME["teeth"])
        table = calc.table(x, angle)
        elapsed = time.perf_counter() - started
    table.to_parquet(table_path)
    key = "realtime" if singular_values == 3 else "realtime_nosv"
    return {key: seconds / elapsed, "windows": len(table)}


def _python(argv: list[str], old: bool, what: str) -> str:
    """stdout of ``python -P argv`` with the old or the new gearcm; exits on failure."""
    from baseline import run_old

    if old:
        done = run_old(argv, capture_output=True, text=True, cwd=ROOT)
    else:
        done = subprocess.run([sys.executable, "-P", *argv], capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        raise SystemExit(f"bench: {what} ({'old' if old else 'new'}) failed:\n{done.stderr}")
    return done.stdout


def _child(kind: str, old: bool, *args: str) -> dict:
    out = _python([str(HERE / "features_throughput.py"), "--child", kind, *args], old, f"child {kind}")
    return json.loads(out.strip().splitlines()[-1])


def _paper(dataset: Path, old: bool, out: Path) -> float:
    argv = ["-m", "gearcm.pipelines.cli", "features", str(dataset), "--config", "configs/paper.toml"]
    started = time.perf_counter()
    _python([*argv, "--out", str(out), "--jobs", "2"], old, "gearcm features")
    return time.perf_counter() - started


def largest_difference(old_path: Path, new_path: Path) -> tuple[float, str, int]:
    """Largest relative difference over the feature columns, its column, and the number of
    feature columns compared (the two tables must have the same columns and rows)."""
    import pandas as pd

    old, new = pd.read_parquet(old_path), pd.read_parquet(new_path)
    if list(old.columns) != list(new.columns) or len(old) != len(new):
        raise SystemExit(f"{old_path} and {new_path} differ in their columns or rows")
    worst, where, count = 0.0, "", 0
    for column in old.columns:
        if column.split(".")[0] not in FEATURE_PREFIXES:
            continue
        a, b = old[column].to_numpy(float), new[column].to_numpy(float)
        both_nan = np.isnan(a) & np.isnan(b)
        if np.any(np.isnan(a) != np.isnan(b)):
            return float("inf"), column, count
        scale = np.maximum(np.abs(a), np.abs(b))
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.where(both_nan | (scale == 0), 0.0, np.abs(a - b) / scale)
        count += 1
        if rel.max(initial=0.0) > worst:
            worst, where = float(rel.max()), column
    return worst, where, count


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paper", type=Path, help="a simulated paper dataset (gearcm simulate configs/paper.toml)")
    parser.add_argument("--quick", action="store_true", help="a 10 s recording for goal 3")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("child_args", nargs="*", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child == "window":
        print(json.dumps(child_window()))
        return 0
    if args.child == "realtime":
        seconds, path, singular_values = args.child_args
        print(json.dumps(child_realtime(float(seconds), path, int(singular_values))))
        return 0

    seconds = 10.0 if args.quick else 60.0
    results: dict[str, dict[str, float]] = {"old": {}, "new": {}}
    agreement = []
    with tempfile.TemporaryDirectory() as tmp:
        for version in ("old", "new"):
            old = version == "old"
            print(f"[{version}] one Table 5 window ...", flush=True)
            results[version].update(_child("window", old))
            print(f"[{version}] {seconds:g} s recording at 25.6 kHz ...", flush=True)
            for k in (3, 0):
                results[version].update(
                    _child("realtime", old, str(seconds), f"{tmp}/realtime{k}-{version}.parquet", str(k))
                )
            if args.paper:
                print(f"[{version}] gearcm features on {args.paper} ...", flush=True)
                results[version]["paper"] = _paper(args.paper, old, Path(tmp) / f"paper-{version}")
        for k in (3, 0):
            pair = [Path(tmp, f"realtime{k}-{v}.parquet") for v in ("old", "new")]
            agreement.append((f"3. recording, k={k}", *largest_difference(*pair)))
        if args.paper:
            tables = [Path(tmp, f"paper-{v}", "features.parquet") for v in ("old", "new")]
            agreement.append(("1. paper dataset", *largest_difference(*tables)))

    print(f"\nfeatures throughput, old ({_baseline_name()}) against new, in one run")
    print(f"{'goal':<48} {'old':>9} {'new':>9} {'ratio':>7} {'target':>8}")
    for key, (label, unit, target) in GOALS.items():
        if key not in results["new"]:
            continue
        old_value, new_value = results["old"][key], results["new"][key]
        ratio = new_value / old_value if unit == "x" else old_value / new_value
        met = new_value >= target if unit == "x" else new_value <= target
        print(
            f"{label:<48} {old_value:>8.3g}{unit:<1} {new_value:>8.3g}{unit:<1} {ratio:>6.2f}x "
            f"{'<=' if unit != 'x' else '>='}{target:g}{unit} {'met' if met else 'NOT met'}"
        )
    print(
        f"  (first call of the window, plans built: old {results['old']['window_first']:.2f} s, "
        f"new {results['new']['window_first']:.2f} s; {results['new']['windows']} windows in goal 3)"
    )
    print("5. the same numbers (largest relative difference of any feature, old against new):")
    for label, worst, column, count in agreement:
        print(
            f"  {label:<20} {worst:.2e} in {column or '-'} ({count} feature columns)  {'met' if worst <= 1e-9 else 'NOT met'}"
        )
    return 0


def _baseline_name() -> str:
    from baseline import BASELINE_COMMIT

    return BASELINE_COMMIT


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    sys.exit(main())
