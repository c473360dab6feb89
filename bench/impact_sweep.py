"""Benchmark of the impact-meshing train (a benchmark, not a test: it asserts nothing).

1. gearcm: the bifurcation sweep of configs/impact-paper.toml, 200 speeds x 10,000 mesh
   periods (9,600 transient + 400 kept), compiled RK4 with located events, parallel over
   speeds (numba prange). Target: under 60 s on 2 cores.
2. Peer: scipy.integrate.solve_ivp (DOP853, event location) on the same model and the same
   event rules (impact with restitution, chatter tail replaced by its limit below the same
   threshold, meshing, separation; not the re-meshing of a residual overlap, so it is
   probed at speeds where the teeth settle in mesh), on a few speeds for a short run; its time is
   extrapolated to the sweep; accuracy: the z of both after the run against a tight
   gearcm reference (64 steps per natural period).

Usage: python bench/impact_sweep.py [--quick]   (--quick: 40 speeds x 2,000 periods)
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from gearcm.pipelines.config import load_config
from gearcm.simulate.impact import ImpactTrain, impact_grid, poincare_sweep, simulate_impact_train
from gearcm.simulate.impact_core import CHATTER_TAU
from gearcm.simulate.params import TimeGrid

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "impact-paper.toml"


def peer_run(train: ImpactTrain, periods: int, rtol: float = 1e-9) -> tuple[float, int]:
    """z at the end of ``periods`` mesh periods from rest, by solve_ivp with events; and impacts."""
    m1, m2, m3, m4 = train.masses
    k3, k4 = train.line_stiffness
    c3, c4, c = train.damping_coefficients
    b, e = train.half_backlash, train.restitution
    wm = 2 * math.pi * train.mesh_frequency
    wf = 2 * math.pi * train.shaft_frequency * train.fluctuation_order
    fin0, fout0 = train.drive_torque / train.base_radius_gear1, train.load_torque / train.base_radius_gear2
    fina, fouta = train.drive_fluctuation / train.base_radius_gear1, train.load_fluctuation / train.base_radius_gear2
    tau = train.packed()[CHATTER_TAU]

    def field(t, y, mode):
        u, vu, z, vz, w, vw = y
        s3, s4 = k3 * u + c3 * vu, k4 * w + c4 * vw
        fl = math.cos(wf * t)
        if mode == 0:
            p = 0.0
        elif abs(mode) == 1:
            p = (train.mesh_stiffness_mean + train.mesh_stiffness_amplitude * math.cos(wm * t)) * (
                z - mode * b
            ) + c * vz
        else:
            p = (m2 * s3 + m1 * s4) / (m1 + m2)
        a1, a2 = (s3 - p) / m1, (p - s4) / m2
        a3, a4 = (fin0 + fina * fl - s3) / m3, (s4 - fout0 - fouta * fl) / m4
        return [vu, a3 - a1, vz, a1 - a2, vw, a2 - a4]

    t, t_end = 0.0, periods * train.mesh_period
    y, mode, impacts = np.zeros(6), 0, 0
    stuck_end = 0.0  # end of a chatter sequence's limit (mode +-2)
    while t < t_end:
        if mode == 0:
            ev = [lambda t, y, m=mode: b - y[2], lambda t, y, m=mode: b + y[2]]
        elif abs(mode) == 1:
            s = mode
            ev = [
                lambda t, y, s=s: (
                    (train.mesh_stiffness_mean + train.mesh_stiffness_amplitude * math.cos(wm * t)) * (s * y[2] - b)
                    + c * s * y[3]
                )
            ]
        else:
            ev = [lambda t, y, te=stuck_end: te - t]
        for f in ev:
            f.terminal, f.direction = True, -1
        sol = solve_ivp(
            lambda t, y, mode=mode: field(t, y, mode),
            (t, t_end),
            y,
            method="DOP853",
            events=ev,
            rtol=rtol,
            atol=rtol * 1e-6,
            max_step=train.mesh_period / 4,
        )
        t, y = sol.t[-1], sol.y[:, -1].copy()
        if sol.status != 1:
            break
        hit = [i for i, te in enumerate(sol.t_events) if te.size]
        if mode == 0:
            s = 1 if hit[0] == 0 else -1
            y[2] = s * b
            approach = s * y[3]
            closing = s * field(t, y, 0)[3]
            impacts += 1
            acc = 2 * e * approach / (closing * (1 - e)) if closing > 0 else -1.0
            if 0 <= acc <= tau:
                y[1] += m2 / (m1 + m2) * y[3]
                y[5] += m1 / (m1 + m2) * y[3]
                y[3] = 0.0
                mode, stuck_end = 2 * s, t + acc
            else:
                y[1] += (1 + e) * m2 / (m1 + m2) * y[3]
                y[5] += (1 + e) * m1 / (m1 + m2) * y[3]
                y[3] *= -e
        elif abs(mode) == 1:
            mode = 0
        else:
            s = mode // 2
            mode = s if s * field(t, y, 0)[3] > 0 else 0
    return float(y[2]), impacts


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    cfg = load_config(CONFIG)[0]
    dyn = cfg.dynamics
    train = cfg.impact_train()
    n_speeds, periods = (40, 2000) if args.quick else (dyn.sweep_count, 10000)
    kept = min(400, periods // 5)
    speeds = np.linspace(dyn.sweep_min_rpm, dyn.sweep_max_rpm, n_speeds)
    poincare_sweep(train, speeds[:2], transient_periods=2, kept_periods=2)  # compile / load the cache
    warm = train.with_speed(speeds[0])
    simulate_impact_train(warm, TimeGrid(step=impact_grid(warm)[0], n_samples=4), store_start=4)  # same
    print(f"load average before the run: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
    started = time.perf_counter()
    points, modes, impacts = poincare_sweep(train, speeds, transient_periods=periods - kept, kept_periods=kept)
    ours = time.perf_counter() - started
    steps = sum(impact_grid(train.with_speed(s))[1] for s in speeds) * periods
    print(
        f"gearcm sweep: {n_speeds} speeds x {periods} mesh periods = {steps:.3g} RK4 steps in {ours:.2f} s "
        f"({ours / steps * 1e9 * (os.cpu_count() or 1):.0f} ns/step/core, {os.cpu_count()} cores)"
    )

    # Peer on a few speeds, short runs; the sweep's cost per mesh period is extrapolated.
    # The peer lacks the re-meshing of a residual overlap after a damped separation, which
    # matters only where the teeth keep separating: it is compared where they settle in mesh.
    probe = [dyn.sweep_min_rpm, 12000.0, 22000.0]
    probe_periods = 40 if args.quick else 100
    peer_time, ours_time, rows = 0.0, 0.0, []
    for rpm in probe:
        t = train.with_speed(rpm)
        step, n = impact_grid(t)
        t0 = time.perf_counter()
        z_peer, imp_peer = peer_run(t, probe_periods)
        peer_time += (time.perf_counter() - t0) / probe_periods
        t0 = time.perf_counter()
        r = simulate_impact_train(t, TimeGrid(step=step, n_samples=probe_periods * n), store_start=probe_periods * n)
        ours_time += (time.perf_counter() - t0) / probe_periods
        step_ref, n_ref = impact_grid(t, steps_per_natural_period=64)
        ref = simulate_impact_train(
            t, TimeGrid(step=step_ref, n_samples=probe_periods * n_ref), store_start=probe_periods * n_ref
        )
        b = t.half_backlash
        rows.append((rpm, abs(r.z[-1] - ref.z[-1]) / b, abs(z_peer - ref.z[-1]) / b, r.n_impacts, imp_peer))
    peer_sweep = peer_time / len(probe) * n_speeds * periods
    print(
        f"peer solve_ivp(DOP853, rtol 1e-9, events): {peer_time / len(probe) * 1e3:.1f} ms per mesh period "
        f"(one core) -> sweep extrapolated {peer_sweep:.0f} s on one core, {peer_sweep / (os.cpu_count() or 1):.0f} s "
        f"ideally parallel"
    )
    print(f"gearcm single-speed serial: {ours_time / len(probe) * 1e3:.3f} ms per mesh period")
    print(
        f"ratio (peer / gearcm), serial per mesh period: {peer_time / ours_time:.0f}x; "
        f"sweep wall time: {peer_sweep / (os.cpu_count() or 1) / ours:.0f}x"
    )
    print(f"accuracy after {probe_periods} mesh periods, |z - z_ref| / b (ref: gearcm at 64 steps per natural period):")
    for rpm, e_ours, e_peer, i_ours, i_peer in rows:
        print(f"  {rpm:8.0f} r/min  gearcm {e_ours:.2e}  peer {e_peer:.2e}  impacts gearcm {i_ours} peer {i_peer}")
    print("(chaotic speeds diverge after enough periods in any two solvers; compare the periodic ones)")


if __name__ == "__main__":
    main()
