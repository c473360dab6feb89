"""Fleet throughput: the features stage on Dask at 1 and 2 workers (docs/scaling.md).

    python bench/fleet.py                   # 8 recordings of 10 s at 25.6 kHz (~3 min)
    python bench/fleet.py --recordings 4    # a smoke run

The recordings are what one turbine sensor yields every 10 minutes in docs/scaling.md's
fleet: 10 s of gear-like vibration at 25.6 kHz, 30 Hz shaft, 32 teeth (the goal-3 signal of
bench/features_throughput.py), written as WAV files and brought in with ``gearcm import``,
as a user's recordings would be. The features stage (default ``[features]``: windows of
27,800 samples at 50 % overlap, every method) then runs on a Dask LocalCluster of 1 and of 2
single-threaded workers (``--executor dask-local``), and on the local process pool as the
peer, all in this run. Printed: wall time, recording-seconds processed per wall-second
(the throughput), the speed-up of 2 workers over 1, and the tables' equality.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SAMPLE_RATE = 25_600
SHAFT_HZ = 30.0
TEETH = 32
SECONDS = 10.0


def write_fleet(folder: Path, count: int) -> Path:
    """``count`` WAV recordings (half healthy, half with a stronger once-per-revolution
    burst) and their index CSV; returns the index."""
    from scipy.io import wavfile

    sys.path.insert(0, str(HERE))
    from features_mrdmd import gear_signal

    rows = ["file,health,shaft_speed_rpm,teeth_driving,turbine"]
    for i in range(count):
        x = gear_signal(
            int(SECONDS * SAMPLE_RATE), seed=i, sample_rate=SAMPLE_RATE, shaft_frequency=SHAFT_HZ, teeth=TEETH
        )
        health = "healthy" if i % 2 == 0 else "cracked"
        if health == "cracked":
            t = np.arange(x.size) / SAMPLE_RATE
            since = t % (1 / SHAFT_HZ)
            x += 1.5 * np.exp(-since * 600.0) * np.sin(2 * np.pi * 4100.0 * since)
        wavfile.write(folder / f"t{i:03d}.wav", SAMPLE_RATE, x.astype(np.float32))
        rows.append(f"t{i:03d}.wav,{health},{SHAFT_HZ * 60:g},{TEETH},{i // 2}")
    index = folder / "index.csv"
    index.write_text("\n".join(rows) + "\n")
    return index


def features_seconds(dataset: Path, out: Path, executor: str, workers: int) -> float:
    """Wall seconds of the features stage on ``dataset`` with this executor, in a fresh
    process (the cluster's start-up included, as a user sees it)."""
    code = (
        "import sys; from gearcm.pipelines.config import FeaturesSection;"
        "from gearcm.pipelines.executors import ExecutorSpec, open_pool;"
        "from gearcm.pipelines.stages.features import extract_features;"
        f"spec = ExecutorSpec(kind={executor!r}, workers={workers});"
        "pool = open_pool(spec); p = pool.__enter__();"
        f"extract_features({str(dataset)!r}, FeaturesSection(), {str(out)!r}, pool=p, jobs={workers});"
        "pool.__exit__(None, None, None)"
    )
    started = time.perf_counter()
    subprocess.run([sys.executable, "-P", "-c", code], check=True, cwd=ROOT)
    return time.perf_counter() - started


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recordings", type=int, default=8)
    args = parser.parse_args()
    import pandas as pd

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        index = write_fleet(folder, args.recordings)
        gearcm = Path(sys.executable).with_name("gearcm")
        subprocess.run(
            [str(gearcm), "import", str(index), "--out", str(folder / "dataset")],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        signal_seconds = args.recordings * SECONDS
        cases = [("dask-local", 1), ("dask-local", 2), ("local", 2)]
        rows = []
        for executor, workers in cases:
            out = folder / f"features-{executor}-{workers}"
            print(f"features: {executor}, {workers} worker(s) ...", flush=True)
            wall = features_seconds(folder / "dataset", out, executor, workers)
            rows.append((executor, workers, wall, signal_seconds / wall, out / "features.parquet"))
        tables = [pd.read_parquet(path) for *_, path in rows]
        same = all(t.equals(tables[0]) for t in tables[1:])

    windows = len(tables[0])
    print(
        f"\nfleet throughput: {args.recordings} recordings x {SECONDS:g} s at {SAMPLE_RATE / 1000:g} kHz, "
        f"{windows} windows, default [features]"
    )
    print(f"{'executor':<12} {'workers':>7} {'wall s':>8} {'signal s / wall s':>18} {'per worker':>11}")
    for executor, workers, wall, rate, _ in rows:
        print(f"{executor:<12} {workers:>7} {wall:>8.1f} {rate:>18.2f} {rate / workers:>11.2f}")
    one, two = rows[0][2], rows[1][2]
    print(f"speed-up of 2 Dask workers over 1: {one / two:.2f}x (ideal 2.00x on this 2-core machine)")
    print(f"Dask (2) against the local process pool (2): {rows[2][2] / two:.2f}x")
    print(f"feature tables identical across executors and worker counts: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
