"""Benchmark of gearcm's gear-pair integrator (a benchmark, not a test: it asserts nothing).

Run by ``make bench`` as ``.venv/bin/python bench/simulate.py [--quick]``. The machines are
noisy, so every figure that is compared is measured in this same run and reported as a ratio.

1. The reference case (configs/reference-workflow.toml: 5 revolutions from rest, healthy and
   13 % cracked): best-of-N wall time of the compiled integrator and the kept-signal
   acceleration RMS against the converged figures.
2. gearcm against ``scipy.integrate.solve_ivp(method="RK45")`` on the same model (the same
   grid-sampled, linearly interpolated forcing, the same dead zone, the same initial state,
   output on the grid) at equal accuracy. The reference solution is gearcm with many substeps,
   checked against DOP853; each solver's error is the largest |deviation| of the kept
   acceleration from it; the RK45 tolerance scan finds the loosest rtol that is as accurate
   as gearcm at substeps 1 and 2, and the wall-time ratio there.
3. ``gearcm simulate configs/paper.toml`` end to end as a subprocess, twice.

Options: ``--quick`` skips the slowest RK45 tolerances (rtol < 1e-9) and the DOP853 checks of
the reference; ``--cap`` is the wall-time cap of one peer run (s).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import numpy as np  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from gearcm.pipelines.config import load_config  # noqa: E402
from gearcm.pipelines.stages.simulate import plan_recordings  # noqa: E402
from gearcm.simulate import integrate_gear_pair, sensor_grid, simulate_gear_pair  # noqa: E402
from gearcm.simulate.params import TimeGrid  # noqa: E402

REFERENCE_CONFIG = ROOT / "configs" / "reference-workflow.toml"
PAPER_CONFIG = ROOT / "configs" / "paper.toml"

# Converged figures of the reference case (configs/reference-workflow.toml, seed 000).
CONVERGED_RMS = {"healthy": 0.08921, "cracked": 0.08808}
EXPECTED_KEEP = (13399, 40201)  # 0-based first kept sample, number of kept samples

REFERENCE_SUBSTEPS = 32  # gearcm substeps of the converged reference solution
GEARCM_SUBSTEPS = (1, 2, 4, 8, 16)  # gearcm rows of the accuracy table
RK45_RTOLS = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11)
RK45_RTOLS_QUICK = (1e-6, 1e-7, 1e-8, 1e-9)
RK45_EXTENSION = (1e-12, 1e-13)  # tried (full mode) only while gearcm's accuracy is unmet
ATOL_FACTOR = 1e-3  # atol = rtol * ATOL_FACTOR
PAPER_TARGET_S = 30.0
REFERENCE_TARGET_S = 0.050
RATIO_TARGET = 100.0

console = Console(width=None if sys.stdout.isatty() else 132, highlight=False)


def say(message: str) -> None:
    console.print(message, soft_wrap=True)


# --------------------------------------------------------------------------- the model
@dataclass
class Case:
    """One signal of the reference case: forcing on the grid and where the record is kept."""

    health: str
    grid: TimeGrid
    stiffness: np.ndarray
    force: np.ndarray
    damping_ratio: float
    half_backlash: float
    keep: slice
    x0: float = 0.0
    v0: float = 0.0
    meta: dict = field(default_factory=dict)

    def integrate(self, substeps: int):
        return integrate_gear_pair(
            self.grid.step,
            self.stiffness,
            self.force,
            self.damping_ratio,
            self.half_backlash,
            int(substeps),
            self.x0,
            self.v0,
        )

    def acceleration(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """x'' from the equation of motion on the grid, as gearcm (and the workflow) report it."""
        b = self.half_backlash
        fx = np.where(x > b, x - b, np.where(x < -b, x + b, 0.0))
        return self.force - 2.0 * self.damping_ratio * v - self.stiffness * fx


def reference_cases() -> dict[str, Case]:
    """The healthy and cracked runs of configs/reference-workflow.toml, via the pipeline."""
    cfg, _ = load_config(REFERENCE_CONFIG)
    sim = cfg.simulate
    cases = {}
    first_call = None
    for job in plan_recordings(cfg):
        grid, decimation = sensor_grid(
            job.physical,
            sim.revolutions,
            sample_rate=sim.sensor.sample_rate,
            max_step=sim.max_step,
            substeps=sim.substeps,
        )
        if decimation != 1:
            raise SystemExit("bench: the reference case is expected to record on the grid (decimation 1)")
        groups = job.physical.to_groups()
        t0 = time.perf_counter()
        response = simulate_gear_pair(groups, grid, job.crack, None)
        if first_call is None:  # the process's first integration: numba compile or cache load
            first_call = time.perf_counter() - t0
        # The kept record, as simulate.recording.sensor_record selects it.
        first = int(round(sim.transient_revolutions * groups.revolution_period() / grid.step)) - 1
        n_keep = sim.record_samples if sim.record_samples is not None else grid.n_samples - first
        cases[job.health] = Case(
            health=job.health,
            grid=grid,
            stiffness=np.ascontiguousarray(response.stiffness),
            force=np.ascontiguousarray(response.force),
            damping_ratio=float(groups.damping_ratio),
            half_backlash=float(groups.half_backlash),
            keep=slice(first, first + n_keep),
            meta={
                "revolution": groups.revolution_period(),
                "config_substeps": sim.substeps,
                "groups": groups,
                "crack": job.crack,
                "first_call": first_call,
            },
        )
    return cases


# --------------------------------------------------------------------------- timing helpers
def best_of(fn, repeats: int) -> tuple[float, object]:
    best, out = math.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


class OverBudget(Exception):
    """A peer run went over its wall-time cap."""


def _on_alarm(signum, frame):
    raise OverBudget()


def run_capped(fn, cap: float):
    """Run fn(); raise OverBudget if it takes longer than cap seconds (SIGALRM, POSIX only)."""
    if not hasattr(signal, "setitimer"):
        return fn()
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    signal.setitimer(signal.ITIMER_REAL, cap)
    try:
        return fn()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


# --------------------------------------------------------------------------- the peer
def make_rhs(case: Case):
    """The same model as gearcm's for solve_ivp, scalar and cheap.

    k(t) and F(t) are linearly interpolated between grid samples by index arithmetic on the
    uniform grid (equal to np.interp, without its search); f(x) is the dead zone switching at
    |x| = b. Returns a plain tuple of Python floats.
    """
    k_list = case.stiffness.tolist()
    f_list = case.force.tolist()
    dk_list = np.diff(case.stiffness).tolist()
    df_list = np.diff(case.force).tolist()
    t0 = float(case.grid.times[0])
    inv_step = 1.0 / case.grid.step
    last = len(k_list) - 2
    zeta2 = 2.0 * case.damping_ratio
    b = case.half_backlash

    def rhs(t, y):
        x, v = y.tolist()
        u = (t - t0) * inv_step
        k = int(u)
        if k > last:
            k = last
        elif k < 0:
            k = 0
        frac = u - k
        if x > b:
            fx = x - b
        elif x < -b:
            fx = x + b
        else:
            fx = 0.0
        return (v, f_list[k] + frac * df_list[k] - zeta2 * v - (k_list[k] + frac * dk_list[k]) * fx)

    return rhs


def solve_peer(case: Case, rhs, method: str, rtol: float, atol: float):
    """solve_ivp over the whole record with output on the grid; returns (acceleration, nfev)."""
    times = case.grid.times
    sol = solve_ivp(rhs, (times[0], times[-1]), [case.x0, case.v0], method=method, t_eval=times, rtol=rtol, atol=atol)
    if sol.status != 0 or sol.y.shape[1] != times.size:
        raise RuntimeError(f"solve_ivp {method} rtol={rtol:g}: {sol.message}")
    return case.acceleration(sol.y[0], sol.y[1]), int(sol.nfev)


def solve_segmented_dop853(case: Case, rtol: float, atol: float):
    """An independent check of the reference: DOP853 restarted at every grid point.

    Inside one grid interval the forcing is linear, so the only non-smoothness left is the
    dead zone; it is handled by terminal events at x = +-b, after which the integration
    restarts in the new contact domain. Slow (one solve_ivp per interval), but its error
    is set by its tolerance rather than by the 66,997 kinks of the interpolated forcing.
    """
    step = case.grid.step
    b = case.half_backlash
    zeta2 = 2.0 * case.damping_ratio
    k_list = case.stiffness.tolist()
    f_list = case.force.tolist()

    def leaving(domain):
        def upper(s, y):
            return y[0] - b

        def lower(s, y):
            return y[0] + b

        upper.terminal = lower.terminal = True
        if domain == 1:
            upper.direction = -1
            return [upper], [1]
        if domain == -1:
            lower.direction = 1
            return [lower], [-1]
        upper.direction, lower.direction = 1, -1
        return [upper, lower], [1, -1]

    events = {d: leaving(d) for d in (-1, 0, 1)}
    n = len(k_list)
    xs = np.empty(n)
    vs = np.empty(n)
    x, v = case.x0, case.v0
    xs[0], vs[0] = x, v
    domain = 1 if x > b else (-1 if x < -b else 0)
    nfev = 0
    for k in range(n - 1):
        k0, f0 = k_list[k], f_list[k]
        dk, df = (k_list[k + 1] - k0) / step, (f_list[k + 1] - f0) / step
        s = 0.0
        while True:

            def rhs(s_, y, d=domain, k0=k0, f0=f0, dk=dk, df=df):
                xx, vv = y.tolist()
                fx = xx - b if d == 1 else (xx + b if d == -1 else 0.0)
                return (vv, f0 + df * s_ - zeta2 * vv - (k0 + dk * s_) * fx)

            evs, signs = events[domain]
            sol = solve_ivp(rhs, (s, step), [x, v], method="DOP853", rtol=rtol, atol=atol, events=evs)
            nfev += sol.nfev
            if sol.status != 1:
                x, v = float(sol.y[0, -1]), float(sol.y[1, -1])
                break
            i = next(i for i, te in enumerate(sol.t_events) if len(te))
            s = float(sol.t_events[i][0])
            x, v = signs[i] * b, float(sol.y_events[i][0][1])
            accel = f0 + df * s - zeta2 * v
            direction = v if v != 0.0 else accel
            if signs[i] > 0:
                domain = 1 if direction > 0 else 0
            else:
                domain = -1 if direction < 0 else 0
            if step - s <= 1e-15 * step:
                break
        xs[k + 1], vs[k + 1] = x, v
    return case.acceleration(xs, vs), nfev


# --------------------------------------------------------------------------- formatting
def fmt_s(seconds: float) -> str:
    if seconds < 1.0:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds:.2f} s"


def fmt_e(value: float) -> str:
    return f"{value:.2e}"


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a**2)))


@dataclass
class Row:
    solver: str
    setting: str
    wall: float | None  # s; None: not finished
    repeats: int
    deviation: float | None
    rms: float | None
    nfev: int | None = None
    note: str = ""
    rtol: float | None = None


# --------------------------------------------------------------------------- part 1
def part_reference(cases: dict[str, Case], repeats: int) -> None:
    say("\n[bold]1. Reference case[/] (configs/reference-workflow.toml)")
    h = cases["healthy"]
    c = cases["cracked"]
    crack = c.meta["crack"]
    say(
        f"   {h.grid.n_samples * h.grid.step / h.meta['revolution']:.3f} revolutions from rest (T_rev = {h.meta['revolution']:.2f}), grid step {h.grid.step:g}, "
        f"{h.grid.n_samples:,} grid samples; crack {crack.severity * 100:g} % at {crack.angle_deg:g} deg "
        f"(placement={crack.placement!r}); kept 0-based samples [{h.keep.start}, {h.keep.stop}) "
        f"= {h.keep.stop - h.keep.start:,} samples"
    )
    if (h.keep.start, h.keep.stop - h.keep.start) != EXPECTED_KEEP:
        say(f"   [yellow]note: kept window differs from the expected {EXPECTED_KEEP}[/]")

    say(
        f"   first simulate_gear_pair call of the process (numba compile or cache load included): "
        f"{fmt_s(h.meta['first_call'])}; timings below: best of {repeats} after a warm-up call"
    )

    table = Table(title="reference case, gearcm integrate_gear_pair (compiled)", title_justify="left")
    for col in (
        "substeps",
        "signal",
        "integrator",
        "incl. forcing",
        "switches",
        "RMS kept accel",
        "converged",
        "|diff|",
        "same 5 d.p.",
    ):
        table.add_column(col, justify="right", no_wrap=True)
    substeps_list = sorted({1, int(h.meta["config_substeps"])})
    for substeps in substeps_list:
        total = 0.0
        for health in ("healthy", "cracked"):
            case = cases[health]
            case.integrate(substeps)  # warm
            wall, (_, _, acc, switches) = best_of(
                lambda case=case, substeps=substeps: case.integrate(substeps), repeats
            )
            groups, crack_ = case.meta["groups"], case.meta["crack"]
            grid = TimeGrid(case.grid.step, case.grid.n_samples, substeps)
            wall_full, _ = best_of(
                lambda groups=groups, grid=grid, crack_=crack_: simulate_gear_pair(groups, grid, crack_, None),
                max(3, repeats // 4),
            )
            total += wall
            value = rms(acc[case.keep])
            table.add_row(
                str(substeps),
                health,
                fmt_s(wall),
                fmt_s(wall_full),
                str(switches),
                f"{value:.7f}",
                f"{CONVERGED_RMS[health]:.5f}",
                f"{abs(value - CONVERGED_RMS[health]):.1e}",
                "yes" if round(value, 5) == CONVERGED_RMS[health] else "NO",
            )
        verdict = "meets" if total < REFERENCE_TARGET_S else "MISSES"
        table.add_row(
            str(substeps),
            "[bold]both[/]",
            f"[bold]{fmt_s(total)}[/]",
            "",
            "",
            "",
            "",
            "",
            f"{verdict} < {REFERENCE_TARGET_S * 1e3:.0f} ms",
        )
    console.print(table)
    say(
        "   'integrator': integrate_gear_pair on the precomputed grid forcing; 'incl. forcing': "
        "simulate_gear_pair (forcing + crack + integration). 'converged' is quoted to 5 digits."
    )


# --------------------------------------------------------------------------- part 2
def part_peer(cases: dict[str, Case], args) -> None:
    case = cases["healthy"]
    keep = case.keep
    say("\n[bold]2. gearcm vs scipy solve_ivp(RK45), same model, equal accuracy[/] (healthy signal)")
    say(
        "   peer: solve_ivp over the whole record from rest, t_eval = the grid, scalar Python rhs with the "
        "grid forcing interpolated linearly by index arithmetic, dead zone at |x| = b, atol = rtol*"
        f"{ATOL_FACTOR:g}; acceleration from the equation of motion at the grid points (as gearcm). "
        "error = max |a - a_ref| over the kept record."
    )

    # Converged reference and its checks.
    _, _, a_ref_full, _ = case.integrate(REFERENCE_SUBSTEPS)
    a_ref = a_ref_full[keep]
    say(f"\n   reference: gearcm substeps={REFERENCE_SUBSTEPS}, kept RMS {rms(a_ref):.10f}")
    rows: list[Row] = []
    gearcm_dev: dict[int, float] = {}
    gearcm_wall: dict[int, float] = {}
    for substeps in GEARCM_SUBSTEPS:
        case.integrate(substeps)
        wall, (_, _, acc, _) = best_of(lambda substeps=substeps: case.integrate(substeps), args.repeats)
        dev = float(np.max(np.abs(acc[keep] - a_ref)))
        gearcm_dev[substeps], gearcm_wall[substeps] = dev, wall
        rows.append(Row("gearcm RK4", f"substeps={substeps}", wall, args.repeats, dev, rms(acc[keep])))

    checks = Table(title="reference checks (max |a - a_ref| over the kept record)", title_justify="left")
    for col in ("solution", "wall", "nfev", "max |dev|", "RMS"):
        checks.add_column(col, justify="right", no_wrap=True)
    check_dev: dict[str, float] = {}
    checks.add_row("gearcm substeps=16", fmt_s(gearcm_wall[16]), "", fmt_e(gearcm_dev[16]), f"{rows[-1].rms:.10f}")
    if args.quick:
        checks.add_row("solve_ivp DOP853 rtol=1e-12 atol=1e-14", "skipped (--quick)", "", "", "")
        checks.add_row(
            "DOP853 per grid interval + switch events, rtol=1e-13 atol=1e-15", "skipped (--quick)", "", "", ""
        )
    else:
        rhs = make_rhs(case)
        say("   running solve_ivp DOP853 rtol=1e-12 atol=1e-14 over the whole record (minutes) ...")
        try:
            t0 = time.perf_counter()
            acc, nfev = run_capped(lambda: solve_peer(case, rhs, "DOP853", 1e-12, 1e-14), args.reference_cap)
            wall = time.perf_counter() - t0
            dev = float(np.max(np.abs(acc[keep] - a_ref)))
            check_dev["plain"] = dev
            checks.add_row(
                "solve_ivp DOP853 rtol=1e-12 atol=1e-14", fmt_s(wall), f"{nfev:,}", fmt_e(dev), f"{rms(acc[keep]):.10f}"
            )
            rows.append(Row("scipy DOP853", "rtol=1e-12 atol=1e-14", wall, 1, dev, rms(acc[keep]), nfev))
        except OverBudget:
            checks.add_row(
                "solve_ivp DOP853 rtol=1e-12 atol=1e-14", f"> {args.reference_cap:.0f} s (stopped)", "", "", ""
            )
        say("   running DOP853 restarted at every grid point with switch events, rtol=1e-13 (about a minute) ...")
        try:
            t0 = time.perf_counter()
            acc, nfev = run_capped(lambda: solve_segmented_dop853(case, 1e-13, 1e-15), args.reference_cap)
            wall = time.perf_counter() - t0
            dev = float(np.max(np.abs(acc[keep] - a_ref)))
            check_dev["segmented"] = dev
            checks.add_row(
                "DOP853 per grid interval + switch events, rtol=1e-13 atol=1e-15",
                fmt_s(wall),
                f"{nfev:,}",
                fmt_e(dev),
                f"{rms(acc[keep]):.10f}",
            )
        except OverBudget:
            checks.add_row(
                "DOP853 per grid interval + switch events, rtol=1e-13 atol=1e-15",
                f"> {args.reference_cap:.0f} s (stopped)",
                "",
                "",
                "",
            )
    console.print(checks)
    if "segmented" in check_dev and check_dev["segmented"] < 1e-12:
        say(
            f"   the per-interval DOP853 (independent of gearcm) agrees with the reference to "
            f"{fmt_e(check_dev['segmented'])}: the reference is converged to round-off."
        )
        if check_dev.get("plain", 0.0) > 100 * check_dev["segmented"]:
            say(
                f"   plain DOP853 over the whole record is off by {fmt_e(check_dev['plain'])} despite rtol=1e-12: "
                "its steps cross the kinks of the interpolated forcing at the grid points, where its error "
                "estimate no longer controls the error."
            )

    # Convergence order of gearcm against the reference.
    order = Table(title=f"gearcm convergence (error vs substeps={REFERENCE_SUBSTEPS})", title_justify="left")
    for col in ("substeps", "max |dev|", "ratio to next", "observed order"):
        order.add_column(col, justify="right")
    floor = gearcm_dev[16]
    for i, substeps in enumerate(GEARCM_SUBSTEPS):
        e = gearcm_dev[substeps]
        if i + 1 < len(GEARCM_SUBSTEPS):
            e_next = gearcm_dev[GEARCM_SUBSTEPS[i + 1]]
            ratio = e / e_next
            p = math.log2(ratio)
            limited = " (round-off floor)" if e_next < 10 * floor else ""
            order.add_row(str(substeps), fmt_e(e), f"{ratio:.1f}", f"{p:.2f}{limited}")
        else:
            order.add_row(str(substeps), fmt_e(e), "", "round-off floor")
    console.print(order)

    # RK45 scan.
    rtols = list(RK45_RTOLS_QUICK if args.quick else RK45_RTOLS)
    targets = {1: gearcm_dev[1], 2: gearcm_dev[2]}
    say(
        f"\n   RK45 scan: rtol {', '.join(f'{r:g}' for r in rtols)}"
        + (
            " (--quick: tighter ones skipped)"
            if args.quick
            else f"; then {', '.join(f'{r:g}' for r in RK45_EXTENSION)} while gearcm's accuracy is unmet"
        )
        + f"; a run is stopped after {args.cap:.0f} s and ends the scan"
    )
    rhs = make_rhs(case)
    scan: list[Row] = []
    stopped = None
    queue = rtols + ([] if args.quick else list(RK45_EXTENSION))
    for rtol in queue:
        if rtol in RK45_EXTENSION and any(r.deviation is not None and r.deviation <= targets[2] for r in scan):
            break
        atol = rtol * ATOL_FACTOR
        say(f"   running RK45 rtol={rtol:g} atol={atol:g} ...")
        try:
            t0 = time.perf_counter()
            acc, nfev = run_capped(lambda rtol=rtol, atol=atol: solve_peer(case, rhs, "RK45", rtol, atol), args.cap)
            wall = time.perf_counter() - t0
            n = 1
            if wall < 3.0:
                for _ in range(2):
                    t0 = time.perf_counter()
                    solve_peer(case, rhs, "RK45", rtol, atol)
                    wall = min(wall, time.perf_counter() - t0)
                    n += 1
        except OverBudget:
            stopped = rtol
            scan.append(
                Row(
                    "scipy RK45",
                    f"rtol={rtol:g} atol={atol:g}",
                    None,
                    1,
                    None,
                    None,
                    None,
                    f"stopped at {args.cap:.0f} s",
                    rtol,
                )
            )
            break
        dev = float(np.max(np.abs(acc[keep] - a_ref)))
        scan.append(Row("scipy RK45", f"rtol={rtol:g} atol={atol:g}", wall, n, dev, rms(acc[keep]), nfev, rtol=rtol))
        if dev <= targets[2]:
            break

    table = Table(title="accuracy and wall time, healthy signal (one solve each)", title_justify="left")
    for col in ("solver", "setting", "wall", "best of", "nfev", "max |dev|", "RMS kept accel", "vs gearcm s=1"):
        table.add_column(col, justify="right", no_wrap=True)
    for row in rows + scan:
        table.add_row(
            row.solver,
            row.setting,
            fmt_s(row.wall) if row.wall is not None else row.note,
            str(row.repeats),
            f"{row.nfev:,}" if row.nfev else "",
            fmt_e(row.deviation) if row.deviation is not None else "",
            f"{row.rms:.10f}" if row.rms is not None else "",
            f"{row.wall / gearcm_wall[1]:,.0f}x" if row.wall is not None else "",
        )
    console.print(table)

    # Equal accuracy.
    summary = Table(title="equal accuracy: loosest RK45 rtol as accurate as gearcm", title_justify="left")
    for col in (
        "gearcm",
        "its max |dev|",
        "its wall",
        "RK45 setting",
        "RK45 wall",
        "RK45 max |dev|",
        "ratio",
        f">= {RATIO_TARGET:.0f}x ?",
    ):
        summary.add_column(col, justify="right", no_wrap=True)
    finished = [r for r in scan if r.wall is not None]
    for substeps, target in targets.items():
        match = next((r for r in finished if r.deviation <= target), None)
        g_wall = gearcm_wall[substeps]
        if match is not None:
            ratio = match.wall / g_wall
            summary.add_row(
                f"substeps={substeps}",
                fmt_e(target),
                fmt_s(g_wall),
                match.setting,
                fmt_s(match.wall),
                fmt_e(match.deviation),
                f"{ratio:,.0f}x",
                "meets" if ratio >= RATIO_TARGET else "MISSES",
            )
        else:
            # Not reached: RK45 needs a tighter rtol than any that finished; its run takes at
            # least as long as the slowest one tried (or the cap, if a run was stopped).
            bound = args.cap if stopped is not None else max((r.wall for r in finished), default=0.0)
            if stopped is not None:
                where = f"none; rtol={stopped:g} > cap"
            elif finished:
                where = f"none; needs rtol < {finished[-1].rtol:g}"
            else:
                where = "none finished"
            best = min((r.deviation for r in finished), default=math.nan)
            ratio = bound / g_wall
            summary.add_row(
                f"substeps={substeps}",
                fmt_e(target),
                fmt_s(g_wall),
                where,
                f"> {fmt_s(bound)}",
                f"best {fmt_e(best)}",
                f"> {ratio:,.0f}x",
                "meets (bound)" if ratio >= RATIO_TARGET else "unknown",
            )
    console.print(summary)
    say(
        "   A lower bound '> N x' means RK45 did not reach gearcm's error within the scan; the RK45 "
        "run it would need is at least as slow as the slowest run tried (or the cap)."
    )


# --------------------------------------------------------------------------- part 3
def gearcm_command() -> list[str]:
    script = Path(sys.executable).with_name("gearcm")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-c", "from gearcm.pipelines.cli import main; main()"]


def wind_available() -> tuple[bool, str]:
    if not (ROOT / "simulate" / "wind.py").exists():
        return False, "simulate/wind.py is missing"
    try:
        module = importlib.import_module("gearcm.simulate.wind")
        if not hasattr(module, "turbulent_hss_torque"):
            raise AttributeError("no turbulent_hss_torque")
    except Exception as error:  # any failure means the turbulent runs cannot go
        return False, f"simulate.wind does not import: {type(error).__name__}: {error}"
    return True, ""


def steady_only_copy(directory: Path) -> Path:
    text = PAPER_CONFIG.read_text()
    new, count = re.subn(r"(?m)^(\s*wind\s*=\s*)\[[^\]]*\]", r'\1["steady"]', text)
    if count != 1:
        raise RuntimeError("could not find the scenarios' wind list in configs/paper.toml")
    path = directory / "paper-steady-only.toml"
    path.write_text(new)
    return path


def run_paper_once(config: Path, out: Path) -> tuple[float, subprocess.CompletedProcess]:
    env = dict(os.environ)
    env.setdefault("COLUMNS", "120")
    t0 = time.perf_counter()
    proc = subprocess.run(
        gearcm_command() + ["simulate", str(config), "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
    )
    return time.perf_counter() - t0, proc


def part_paper() -> None:
    say("\n[bold]3. gearcm simulate configs/paper.toml --out <tmpdir>[/] (subprocess, end to end)")
    say(f"   command: {' '.join(gearcm_command())} simulate configs/paper.toml --out <tmpdir>; {os.cpu_count()} cores")
    ok, why = wind_available()
    if not ok:
        say(f"   [yellow]{why}: the turbulent-wind half of the paper grid cannot run[/]")
    table = Table(title="paper grid, end to end", title_justify="left")
    for col in ("config", "run", "wall", "recordings", "exit", f"target < {PAPER_TARGET_S:.0f} s"):
        table.add_column(col, justify="right")
    with tempfile.TemporaryDirectory(prefix="gearcm-bench-") as tmp:
        tmp = Path(tmp)
        plans = [("configs/paper.toml", PAPER_CONFIG)]
        fallback_note = ""
        first_subprocess = True
        for attempt, (label, config) in enumerate(plans):
            failed = False
            for run in (1, 2):
                out = tmp / f"{config.stem}-{run}"
                say(f"   running {label}, run {run} ...")
                wall, proc = run_paper_once(config, out)
                manifest_n = len(list(out.glob("*.mcap"))) if out.exists() else 0
                if proc.returncode != 0:
                    verdict = "failed"
                elif attempt > 0:
                    verdict = "n/a (subset)"
                else:
                    verdict = "meets" if wall < PAPER_TARGET_S else "MISSES"
                run_label = f"{run} (first: cache warm-up)" if first_subprocess else str(run)
                first_subprocess = False
                table.add_row(label, run_label, f"{wall:.2f} s", str(manifest_n), str(proc.returncode), verdict)
                shutil.rmtree(out, ignore_errors=True)
                if proc.returncode != 0:
                    tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-6:])
                    say(f"   [red]{label} failed (exit {proc.returncode}):[/]\n{tail}")
                    failed = True
                    break
            if failed and attempt == 0:
                # The real paper config could not run (most likely the wind module): still
                # report a figure for the steady-only half of the grid.
                steady = steady_only_copy(tmp)
                plans.append(("paper.toml, wind=['steady'] only", steady))
                fallback_note = "   the steady-only row is a fallback: 18 of the 36 recordings, not the paper grid."
    console.print(table)
    if fallback_note:
        say(fallback_note)


# --------------------------------------------------------------------------- main
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="skip the slowest RK45 tolerances and the DOP853 reference checks"
    )
    parser.add_argument("--cap", type=float, default=120.0, help="wall-time cap of one RK45 run, s (default 120)")
    parser.add_argument(
        "--reference-cap", type=float, default=600.0, help="wall-time cap of one DOP853 reference check, s"
    )
    parser.add_argument("--repeats", type=int, default=30, help="best-of-N repeats of the gearcm timings")
    args = parser.parse_args()

    import numba
    import scipy

    say(
        f"[bold]gearcm simulator benchmark[/] {'(--quick)' if args.quick else ''}  python {sys.version.split()[0]}, "
        f"numpy {np.__version__}, scipy {scipy.__version__}, numba {numba.__version__}, {os.cpu_count()} cores"
    )
    started = time.perf_counter()
    cases = reference_cases()
    part_reference(cases, args.repeats)
    part_peer(cases, args)
    part_paper()
    say(f"\nbenchmark wall time {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
