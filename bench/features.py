"""Feature-stage benchmarks on one Table 5 window (30 Hz, high load: 48,333 samples, d = 33,333).

Runs, in one session, each in its own process so that peak RSS is separate:
- bench/features_mrdmd.py: gearcm's mrDMD (8 levels) against PyDMD's MrDMD, at a size PyDMD
  can do and at Table 5 size (where it runs out of memory);
- bench/features_wavelet.py: the embedded 8-level wavelet path against the plain pywt MRA;
- bench/features_throughput.py: the throughput goals of issue 13, old code (git history)
  against new in one run: one Table 5 window, a 60 s recording's real-time factor, the
  same numbers, and (--paper DATASET) `gearcm features` on a whole simulated paper dataset.

This file only dispatches: it is named like the `features` package, so it imports nothing
of it (run as a script, its own directory comes first on sys.path).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def run(script: str, *args: str) -> int:
    print(f"\n=== {script} {' '.join(args)}".rstrip(), flush=True)
    return subprocess.call([sys.executable, str(HERE / script), *args], cwd=HERE.parent)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paper", type=Path, help="a simulated paper dataset to time `gearcm features` on")
    parser.add_argument("--quick", action="store_true", help="skip the slowest peer runs")
    args = parser.parse_args()
    codes = [run("features_mrdmd.py", *(["--quick"] if args.quick else [])), run("features_wavelet.py")]
    throughput = (["--paper", str(args.paper)] if args.paper else []) + (["--quick"] if args.quick else [])
    codes.append(run("features_throughput.py", *throughput))
    return max(codes)


if __name__ == "__main__":
    sys.exit(main())
