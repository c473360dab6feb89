"""Benchmark of features.mrdmd at seed 000 Table 5 size, and of PyDMD's MrDMD for comparison.

    python bench/features_mrdmd.py            # everything (~5-10 min, PyDMD dominates)
    python bench/features_mrdmd.py --quick    # ours at Table 5 only

Every measurement runs in its own subprocess (`--child ...`), so each peak RSS
(resource.getrusage ru_maxrss, whole process: interpreter, numpy, numba, scipy included; the
RSS after imports is reported as the baseline) is separate. Measurements:

1. ours, Table 5 (30 Hz, high load): m = 48,333 samples, d = 33,333 -> 15,001 snapshots,
   8 levels, default MrDMDParams (sub-sampling nyquist_factor=4, rank by SVHT), with
   OpenBLAS on 1 and on 2 threads;
2. PyDMD MrDMD(DMD(svd_rank=0, exact=True), max_level=7, max_cycles=1) on the explicit
   Hankel matrix of a reduced problem (d = 1,000, m = 40,201 -> 39,202 snapshots; smaller
   fallbacks if that exceeds the timeout), and ours on the same signal and delay;
3. the configuration where the two algorithms coincide (ours nyquist_factor=None, fixed
   rank; PyDMD svd_rank fixed) on a small problem: agreement and time ratio;
4. PyDMD at Table 5 size: a memory estimate, and a guarded attempt in a subprocess whose
   address space is capped (RLIMIT_AS), reporting how it fails.

The test signal is gear-mesh-like: fs = 66,666.67 Hz (PHM 2009 rate), shaft 30 Hz, 32 teeth
(mesh 960 Hz) with 3 mesh harmonics, amplitude and phase modulation at shaft orders 1 and 2
(sidebands), a once-per-revolution decaying 3.2 kHz resonance burst, and white noise.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FS = 200e3 / 3  # 66,666.67 samples/s
SHAFT_HZ = 30.0
TEETH = 32
TABLE5 = dict(m=48_333, d=33_333, levels=8)
REDUCED = [dict(m=40_201, d=1_000), dict(m=20_601, d=600), dict(m=10_301, d=300)]
COINCIDE = dict(m=4_096 + 199, d=200, levels=6, rank=12)
PYDMD_TIMEOUT = 180.0
PYDMD_TABLE5_LIMIT_GB = 8.0


def gear_signal(
    m: int, seed: int = 0, *, sample_rate: float = FS, shaft_frequency: float = SHAFT_HZ, teeth: int = TEETH
) -> np.ndarray:
    """(m,) gear-mesh-like acceleration (arbitrary units); the module's rate, shaft and teeth
    unless given (Hz, Hz, count), with the 3.2 kHz burst and its 400 /s decay at any rate."""
    rng = np.random.default_rng(seed)
    t = np.arange(m) / sample_rate
    ws = 2 * np.pi * shaft_frequency
    wm = teeth * ws
    am = 1 + 0.3 * np.cos(ws * t + 0.2) + 0.1 * np.cos(2 * ws * t + 0.7)
    pm = 0.2 * np.sin(ws * t) + 0.05 * np.sin(2 * ws * t + 1.0)
    s = sum(a * am * np.cos(h * (wm * t + pm) + h) for h, a in ((1, 1.0), (2, 0.45), (3, 0.2)))
    s += 0.15 * np.cos(ws * t + 0.4) + 0.05 * np.cos(2 * ws * t)
    since_rev = t % (1 / shaft_frequency)
    s += 0.6 * np.exp(-since_rev * 400.0) * np.sin(2 * np.pi * 3200.0 * since_rev)
    return s + 0.1 * rng.standard_normal(m)


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


# ----------------------------------------------------------------------------- children


def child_ours(args) -> dict:
    from gearcm.features.mrdmd import MrDMDParams, mrdmd

    s = gear_signal(args.m)
    nf = None if args.nf == "none" else float(args.nf)
    params = MrDMDParams(levels=args.levels, nyquist_factor=nf, rank=args.rank)
    # compile/load the numba kernels on a tiny problem so the timing is the algorithm's
    t0 = time.perf_counter()
    mrdmd(gear_signal(600), 100, 1 / FS, MrDMDParams(levels=2))
    warmup = time.perf_counter() - t0
    base = _rss_mb()
    t0 = time.perf_counter()
    res = mrdmd(s, args.d, 1 / FS, params)
    wall = time.perf_counter() - t0
    out = dict(
        wall_s=wall,
        warmup_s=warmup,
        peak_rss_mb=_rss_mb(),
        baseline_rss_mb=base,
        modes_per_level=[int(lv.frequency.size) for lv in res.levels],
        invariant_err=float(np.abs(res.components.sum(axis=0) + res.residual - s).max()),
        max_imag=res.max_imag,
        residual_rms=float(np.sqrt(np.mean(res.residual**2))),
        signal_rms=float(np.sqrt(np.mean(s**2))),
    )
    if args.dump:
        np.save(
            args.dump, np.concatenate([np.concatenate([n.eigenvalues[n.slow] for n in lv.nodes]) for lv in res.levels])
        )
    return out


def child_pydmd(args) -> dict:
    import warnings

    if args.mem_limit_gb:
        lim = int(args.mem_limit_gb * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
    stage = "import"
    try:
        from numpy.lib.stride_tricks import sliding_window_view
        from pydmd import DMD, MrDMD

        s = gear_signal(args.m)
        n = args.m - args.d + 1
        base = _rss_mb()
        t0 = time.perf_counter()
        stage = f"dense Hankel matrix {args.d} x {n} ({args.d * n * 8 / 2**30:.2f} GiB)"
        X = np.ascontiguousarray(sliding_window_view(s, args.d)[:n].T)
        stage = "MrDMD.fit (condition-number SVD, copies, per-bin SVDs, complex reconstructions)"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rank = 0 if args.rank is None else args.rank
            mr = MrDMD(DMD(svd_rank=rank, exact=True), max_level=args.levels - 1, max_cycles=1).fit(X)
        wall = time.perf_counter() - t0
        out = dict(
            wall_s=wall,
            peak_rss_mb=_rss_mb(),
            baseline_rss_mb=base,
            modes_per_level=[int(sum(mr.dmd_tree[lv, b].eigs.size for b in range(2**lv))) for lv in range(args.levels)],
        )
        if args.dump:
            np.save(
                args.dump,
                np.concatenate(
                    [np.asarray(mr.dmd_tree[lv, b].eigs) for lv in range(args.levels) for b in range(2**lv)]
                ),
            )
        return out
    except MemoryError as exc:
        import traceback

        frames = traceback.extract_tb(exc.__traceback__)
        where = " <- ".join(f"{Path(f.filename).name}:{f.name}" for f in reversed(frames[-4:]))
        return dict(error="MemoryError", stage=stage, detail=f"{where}: {str(exc)[:160]}", peak_rss_mb=_rss_mb())


# ----------------------------------------------------------------------------- parent


def run_child(
    kind: str,
    *,
    m: int,
    d: int,
    levels: int = 8,
    nf: str = "4",
    rank=None,
    threads: int | None = None,
    timeout: float = 600.0,
    mem_limit_gb: float = 0.0,
    dump: str = "",
) -> dict:
    cmd = [
        sys.executable,
        __file__,
        "--child",
        kind,
        "--m",
        str(m),
        "--d",
        str(d),
        "--levels",
        str(levels),
        "--nf",
        nf,
        "--mem-limit-gb",
        str(mem_limit_gb),
    ]
    if rank is not None:
        cmd += ["--rank", str(rank)]
    if dump:
        cmd += ["--dump", dump]
    env = dict(os.environ)
    if threads is not None:
        env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = str(threads)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return dict(error=f"timeout after {timeout:.0f} s (killed)", elapsed_s=time.perf_counter() - t0)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        return dict(error=f"exit code {proc.returncode}", detail=" | ".join(tail)[:300])
    return json.loads(proc.stdout.strip().splitlines()[-1])


def fmt(r: dict) -> str:
    if "error" in r:
        return (
            f"FAILED: {r['error']}"
            + (f" at {r['stage']}" if "stage" in r else "")
            + (f" ({r['detail']})" if r.get("detail") else "")
        )
    return f"{r['wall_s']:8.2f} s  peak RSS {r['peak_rss_mb']:7.0f} MB (after imports {r['baseline_rss_mb']:.0f} MB)"


def pydmd_table5_estimate(m: int, d: int) -> str:
    n = m - d + 1
    g = d * n * 8 / 2**30
    lines = [
        f"PyDMD MrDMD at d = {d:,}, n = {n:,}: one float64 copy of the snapshot matrix = {g:.2f} GiB",
        f"  input X {g:.1f} + MrDMD.fit's X.copy() {g:.1f} + level-0 np.linalg.cond / svd workspace copy {g:.1f}",
        f"  + U of the SVD ({d:,} x {n - 1:,}) {g:.1f} + V^T {(n - 1) ** 2 * 8 / 2**30:.1f} GiB",
        f"  level-0 reconstruction: complex modes @ dynamics {2 * g:.1f} + np.hstack copy {2 * g:.1f} + astype(real) {g:.1f}",
        f"  => peak ~ {g * (1 + 1 + 2 + 2 + 1):.0f} GiB at the first level's reconstruction (24 GB machine),",
        f"  and ~{4 * d * n * n / 1e12:.0f} Tflop per full SVD (cond + svd at level 0 alone: two of them).",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--child", choices=["ours", "pydmd"])
    ap.add_argument("--m", type=int)
    ap.add_argument("--d", type=int)
    ap.add_argument("--levels", type=int, default=8)
    ap.add_argument("--nf", default="4")
    ap.add_argument("--rank", type=int, default=None)
    ap.add_argument("--mem-limit-gb", type=float, default=0.0)
    ap.add_argument("--dump", default="")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    if args.child:
        out = child_ours(args) if args.child == "ours" else child_pydmd(args)
        print(json.dumps(out))
        return 0

    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} (other jobs share the cores)")
    print(f"signal: gear mesh {TEETH} teeth x {SHAFT_HZ:.0f} Hz, fs = {FS:.2f} Hz\n")
    m5, d5 = TABLE5["m"], TABLE5["d"]
    print(f"[1] ours at Table 5: m = {m5:,}, d = {d5:,}, n = {m5 - d5 + 1:,}, 8 levels, default params")
    ours5 = {}
    for th in (1, 2):
        r = run_child("ours", m=m5, d=d5, threads=th)
        ours5[th] = r
        print(f"    OpenBLAS {th} thread(s): {fmt(r)}")
        if "error" not in r:
            print(
                f"      modes per level {r['modes_per_level']}, |components + residual - signal| = "
                f"{r['invariant_err']:.1e}, max |imag| = {r['max_imag']:.1e}, "
                f"residual rms {r['residual_rms']:.3f} of signal rms {r['signal_rms']:.3f}"
            )
    if args.quick:
        return 0

    print("\n[2] PyDMD MrDMD (dense snapshots, svd_rank=0, exact=True, max_level=7) vs ours, same signal and delay")
    for size in REDUCED:
        m, d = size["m"], size["d"]
        print(f"    m = {m:,}, d = {d:,}, n = {m - d + 1:,}:")
        peer = run_child("pydmd", m=m, d=d, timeout=PYDMD_TIMEOUT)
        print(f"      PyDMD:              {fmt(peer)}")
        mine = run_child("ours", m=m, d=d, threads=1)
        print(f"      ours (defaults):    {fmt(mine)}")
        full = run_child("ours", m=m, d=d, nf="none", threads=1, timeout=PYDMD_TIMEOUT)
        print(f"      ours (no sub-sampling, same algorithm as PyDMD): {fmt(full)}")
        if "error" not in peer:
            for name, r in (("defaults", mine), ("no sub-sampling", full)):
                if "error" not in r:
                    print(
                        f"      ratio PyDMD / ours ({name}): time {peer['wall_s'] / r['wall_s']:.1f}x, "
                        f"peak RSS {peer['peak_rss_mb'] / r['peak_rss_mb']:.1f}x"
                    )
            break

    c = COINCIDE
    print(
        f"\n[3] identical algorithms (ours nyquist_factor=None, rank={c['rank']}; PyDMD svd_rank={c['rank']}), "
        f"m = {c['m']:,}, d = {c['d']}, {c['levels']} levels"
    )
    tmp = Path(os.environ.get("TMPDIR", "/tmp"))
    fa, fb = tmp / "mrdmd_bench_ours.npy", tmp / "mrdmd_bench_pydmd.npy"
    mine = run_child("ours", m=c["m"], d=c["d"], levels=c["levels"], nf="none", rank=c["rank"], threads=1, dump=str(fa))
    peer = run_child(
        "pydmd", m=c["m"], d=c["d"], levels=c["levels"], rank=c["rank"], threads=1, dump=str(fb), timeout=PYDMD_TIMEOUT
    )
    print(f"    ours:  {fmt(mine)}\n    PyDMD: {fmt(peer)}")
    if "error" not in mine and "error" not in peer:
        from scipy.optimize import linear_sum_assignment

        ea, eb = np.load(fa), np.load(fb)
        if ea.size == eb.size and ea.size:
            cost = np.abs(ea[:, None] - eb[None, :])
            i, j = linear_sum_assignment(cost)
            print(f"    slow eigenvalues: {ea.size} in both, max matched |difference| {cost[i, j].max():.1e}")
        else:
            print(f"    slow eigenvalue counts differ: ours {ea.size}, PyDMD {eb.size}")
        print(
            f"    ratio PyDMD / ours: time {peer['wall_s'] / mine['wall_s']:.1f}x, "
            f"peak RSS {peer['peak_rss_mb'] / mine['peak_rss_mb']:.1f}x"
        )
    for f in (fa, fb):
        f.unlink(missing_ok=True)

    print("\n[4] PyDMD at Table 5 size")
    print("    " + pydmd_table5_estimate(m5, d5).replace("\n", "\n    "))
    avail = 0.0
    try:
        for line in open("/proc/meminfo"):
            if line.startswith("MemAvailable"):
                avail = int(line.split()[1]) / 2**20
    except OSError:
        pass
    if avail > PYDMD_TABLE5_LIMIT_GB + 2:
        r = run_child("pydmd", m=m5, d=d5, mem_limit_gb=PYDMD_TABLE5_LIMIT_GB, timeout=PYDMD_TIMEOUT)
        print(f"    guarded attempt (RLIMIT_AS = {PYDMD_TABLE5_LIMIT_GB:.0f} GiB): {fmt(r)}")
    else:
        print(f"    guarded attempt skipped: only {avail:.1f} GiB available")
    if "error" not in ours5.get(1, {"error": 1}):
        print(f"    ours at the same size: {ours5[1]['wall_s']:.2f} s, {ours5[1]['peak_rss_mb']:.0f} MB peak RSS")
    return 0


if __name__ == "__main__":
    sys.exit(main())
