"""Stage caching of ``gearcm run``: a first build, a rerun with nothing changed, a
one-parameter change, against the peer of an uncached rebuild (``--force all``) in the
same run.

    python bench/pipeline.py                 # configs/paper.toml into runs/bench/pipeline
    python bench/pipeline.py --quick         # a 4-recording config, for a smoke run

Each case runs the real CLI in a subprocess (imports, hashing and the lock included).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GEARCM = [sys.executable, "-m", "gearcm.pipelines.cli"]

QUICK = """
extends = "{paper}"

[run]
name = "bench-quick"

[simulate]
revolutions = 40

[simulate.scenarios]
severities_percent = [16.0]

[simulate.scenarios.internal_settings]
first = [0.01, 0.004, 0.002]

[features.windows]
delay_revolutions = 5
extra_samples = 2000
levels = 4

[detect]
detectors = ["logistic", "threshold"]
n_boot = 100
"""


def _timed(args: list[str]) -> float:
    started = time.perf_counter()
    done = subprocess.run([*GEARCM, *args], cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"gearcm {' '.join(args)} failed:\n{done.stdout}\n{done.stderr}")
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small config instead of configs/paper.toml")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "bench" / "pipeline")
    args = parser.parse_args()
    config = ROOT / "configs" / "paper.toml"
    scratch = None
    if args.quick:
        scratch = Path(tempfile.mkdtemp())
        config = scratch / "quick.toml"
        config.write_text(QUICK.format(paper=(ROOT / "configs" / "paper.toml").as_posix()))
    shutil.rmtree(args.out, ignore_errors=True)
    run = ["run", str(config), "--out", str(args.out)]
    cases = [
        ("first build", run),
        ("rerun, nothing changed", run),
        ("one [detect] parameter (detect.seed=1)", [*run, "--set", "detect.seed=1"]),
        ("one [features] parameter (features.windows.overlap=0.25)", [*run, "--set", "features.windows.overlap=0.25"]),
        ("peer: uncached rebuild (--force all)", [*run, "--force", "all"]),
    ]
    times = {name: _timed(argv) for name, argv in cases}
    peer = times["peer: uncached rebuild (--force all)"]
    print(f"{'case':<58} {'seconds':>8} {'vs uncached':>12}")
    for name, seconds in times.items():
        print(f"{name:<58} {seconds:8.1f} {seconds / peer:11.3f}x")
    if scratch:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
