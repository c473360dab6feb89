"""Physics of the four-inertia impact-meshing train (simulate.impact, seed 001)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gearcm.features.dynamics import classify_regime
from gearcm.pipelines.config import load_config
from gearcm.simulate import ToothCrack
from gearcm.simulate.impact import (
    ImpactTrain,
    impact_grid,
    impact_sensor_record,
    impact_velocity_jump,
    largest_lyapunov_exponent,
    poincare_sweep,
    simulate_impact_train,
    static_state,
)
from gearcm.simulate.impact_core import EV_IMPACT, EV_MESH, EV_SEPARATION
from gearcm.simulate.params import TimeGrid

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "impact-paper.toml"


@pytest.fixture(scope="module")
def paper() -> ImpactTrain:
    return load_config(CONFIG)[0].impact_train()


def test_impact_law_conserves_momentum_and_loses_one_minus_e_squared():
    rng = np.random.default_rng(1)
    m1, m2, m3, m4 = 0.6, 1.7, 15.0, 40.0
    e = 0.56
    for _ in range(20):
        v1, v2, v3, v4 = rng.normal(size=4)
        before = np.array([v3 - v1, v1 - v2, v2 - v4])
        after = impact_velocity_jump(before, (m1, m2), e)
        # The impact acts on the gears only: drive and load velocities are unchanged.
        w1 = v3 - after[0]
        w2 = v4 + after[2]
        assert math.isclose(m1 * w1 + m2 * w2, m1 * v1 + m2 * v2, rel_tol=1e-12, abs_tol=1e-12)
        assert math.isclose(w1 - w2, -e * (v1 - v2), rel_tol=1e-12, abs_tol=1e-12)

        def kinetic(a, b, v3=v3, v4=v4):
            return 0.5 * (m1 * a**2 + m2 * b**2 + m3 * v3**2 + m4 * v4**2)

        lost = kinetic(v1, v2) - kinetic(w1, w2)
        mu = m1 * m2 / (m1 + m2)
        assert math.isclose(lost, 0.5 * mu * (1 - e**2) * (v1 - v2) ** 2, rel_tol=1e-9, abs_tol=1e-13 * kinetic(v1, v2))


def _free_pair(**overrides) -> ImpactTrain:
    """Two gears on (almost) massless-free shafts: the gear pair alone, no loads."""
    fields = dict(
        inertia_drive=1.0,
        inertia_gear1=4e-4,
        inertia_gear2=6e-4,
        inertia_load=1.0,
        base_radius_gear1=0.025,
        base_radius_gear2=0.03,
        teeth_gear1=18,
        teeth_gear2=22,
        mesh_stiffness_mean=1e9,
        mesh_stiffness_amplitude=0.0,
        shaft_stiffness_drive=1e-3,
        shaft_stiffness_load=1e-3,
        damping_ratio_mesh=0.0,
        damping_ratio_drive_shaft=0.0,
        damping_ratio_load_shaft=0.0,
        backlash=100e-6,
        shaft_speed_rpm=3000.0,
        drive_torque=0.0,
        load_torque=0.0,
        restitution=0.56,
    )
    fields.update(overrides)
    return ImpactTrain(**fields)


@pytest.mark.slow  # 6-7 s, most of it compiling the impact kernels on a fresh clone
def test_simulated_impact_reverses_the_relative_velocity_and_keeps_gear_momentum():
    train = _free_pair()
    m1, m2, _, _ = train.masses
    v0 = 0.2  # m/s towards the drive flank from the backlash centre
    y0 = np.array([0.0, -v0 * m2 / (m1 + m2), 0.0, v0, 0.0, -v0 * m1 / (m1 + m2)])  # x1' = +v0 m2/M, x2' = -v0 m1/M
    step = 1e-6
    t_hit = train.half_backlash / v0
    grid = TimeGrid(step=step, n_samples=int(1.5 * t_hit / step))
    r = simulate_impact_train(train, grid, initial_state=y0)
    impacts = r.events(EV_IMPACT)
    assert impacts.size == 1
    assert abs(impacts[0] - t_hit) < 1e-9 * t_hit / 1e-3  # located to round-off of the RK4 map
    after = r.states[-1]
    approach = r.event_values[r.event_kinds == EV_IMPACT][0]
    assert math.isclose(approach, v0, rel_tol=1e-6)
    assert math.isclose(after[3], -train.restitution * approach, rel_tol=1e-6)
    # Total gear momentum m1 x1' + m2 x2' (x3', x4' do not change: u' - (-x1'), ...).
    x1 = -after[1]  # x3' = 0 throughout (no shaft force): u' = -x1'
    x2 = after[5]  # x4' = 0: w' = x2'
    assert abs(m1 * x1 + m2 * x2) < 1e-6 * (m1 + m2) * v0


def test_chatter_accumulates_at_the_analytic_time_under_a_constant_closing_force():
    """A constant force F on gear 1 (preloaded soft shaft, drive in equilibrium), gear 2 free:
    first impact at t0 = sqrt(2 b / a) with z'0 = a t0, a = F / m1; the impacts shrink by e and
    accumulate at t0 + 2 e z'0 / (a (1 - e)), where meshing begins."""
    force = 200.0
    train = _free_pair(chatter_tolerance=1e-4)
    k3, _ = train.line_stiffness
    train = replace(train, drive_torque=force * train.base_radius_gear1)
    m1, _, _, _ = train.masses
    a = force / m1
    y0 = np.array([force / k3, 0.0, 0.0, 0.0, 0.0, 0.0])
    t0 = math.sqrt(2 * train.half_backlash / a)
    v0 = a * t0
    expected = t0 + 2 * train.restitution * v0 / (a * (1 - train.restitution))
    step = 2e-7
    r = simulate_impact_train(train, TimeGrid(step=step, n_samples=int(1.3 * expected / step)), initial_state=y0)
    speeds = r.event_values[r.event_kinds == EV_IMPACT]
    assert speeds.size > 10  # the explicit part of the sequence
    assert math.isclose(r.events(EV_IMPACT)[0], t0, rel_tol=1e-6)
    np.testing.assert_allclose(speeds[1:] / speeds[:-1], train.restitution, rtol=1e-5)
    onset = r.events(EV_MESH)[0]
    assert math.isclose(onset, expected, rel_tol=1e-5), (onset, expected)
    assert r.events(EV_SEPARATION).size == 0  # the closing force keeps the teeth in mesh


def _absolute_rhs(train: ImpactTrain):
    """The four absolute equations of gear-models.md sect. 4, teeth in contact, b = 0."""
    m1, m2, m3, m4 = train.masses
    k3, k4 = train.line_stiffness
    c3, c4, c = train.damping_coefficients
    wm = 2 * math.pi * train.mesh_frequency
    wf = 2 * math.pi * train.shaft_frequency * train.fluctuation_order
    r1, r2 = train.base_radius_gear1, train.base_radius_gear2

    def rhs(t, s):
        x1, x2, x3, x4, v1, v2, v3, v4 = s
        k = train.mesh_stiffness_mean + train.mesh_stiffness_amplitude * math.cos(wm * t)
        p = k * (x1 - x2) + c * (v1 - v2)
        fin = (train.drive_torque + train.drive_fluctuation * math.cos(wf * t)) / r1
        fout = (train.load_torque + train.load_fluctuation * math.cos(wf * t)) / r2
        s3 = k3 * (x3 - x1) + c3 * (v3 - v1)
        s4 = k4 * (x2 - x4) + c4 * (v2 - v4)
        return [v1, v2, v3, v4, (s3 - p) / m1, (p - s4) / m2, (fin - s3) / m3, (s4 - fout) / m4]

    return rhs


@pytest.mark.slow  # 6-7 s, most of it compiling the impact kernels on a fresh clone
def test_without_contact_loss_the_model_is_the_smooth_linear_train(paper):
    train = replace(
        paper,
        backlash=0.0,
        shaft_speed_rpm=6000.0,
        mesh_stiffness_amplitude=0.05 * paper.mesh_stiffness_mean,
        drive_fluctuation=20.0,
        load_fluctuation=10.0,
        load_torque=380.0,
    )
    y0 = static_state(train)
    y0[3] += 0.02  # a kick: the transient is part of the comparison
    step, n = impact_grid(train, steps_per_natural_period=64)
    periods = 30
    r = simulate_impact_train(train, TimeGrid(step=step, n_samples=periods * n), initial_state=y0)
    assert r.n_events == 0 and np.all(r.modes == 1)
    x1, x2 = 0.0, -y0[2]  # absolute positions with x1 = 0 at t = 0
    v1, v2 = 0.0, -y0[3]
    s0 = [x1, x2, x1 + y0[0], x2 - y0[4], v1, v2, v1 + y0[1], v2 - y0[5]]
    ref = solve_ivp(_absolute_rhs(train), (0, r.times[-1]), s0, method="DOP853", t_eval=r.times, rtol=1e-11, atol=1e-15)
    z_ref = ref.y[0] - ref.y[1]
    amplitude = np.ptp(z_ref)
    assert np.max(np.abs(r.z - z_ref)) < 1e-5 * amplitude
    u_ref = ref.y[2] - ref.y[0]
    assert np.max(np.abs(r.states[:, 0] - u_ref)) < 1e-5 * np.ptp(u_ref) + 1e-12


@pytest.mark.slow  # 6-7 s, most of it compiling the impact kernels on a fresh clone
def test_parallel_sweep_reproduces_each_speed_run_alone(paper):
    # The sweep deals speeds round-robin to the threads and advances event-free steps on a
    # fast path; each speed must still get its own trajectory, the one the recorder
    # (simulate_impact_train) integrates, impacts included. The two accumulate the grid
    # times differently (round-off), so non-chaotic speeds are compared, to 1e-9.
    speeds = [17550.0, 7200.0, 18700.0]  # period-6 impacting orbit, settled mesh, impacting window (lambda < 0)
    periods, kept = 300, 20
    pts, modes, impacts = poincare_sweep(paper, speeds, transient_periods=periods - kept, kept_periods=kept)
    for i, rpm in enumerate(speeds):
        train = paper.with_speed(rpm)
        step, n = impact_grid(train)
        r = simulate_impact_train(
            train, TimeGrid(step=step, n_samples=periods * n), store_start=(periods - kept + 1) * n, store_stride=n
        )
        scale = train.half_backlash * np.array([1.0, train.natural_frequencies()[-1]])
        assert np.max(np.abs(r.states[:, 2:4] - pts[i]) / scale) < 1e-9
        assert np.array_equal(r.modes, modes[i]) and r.n_impacts == impacts[i]
    assert impacts[0] > 10 * impacts[1]  # the band impacts all along; the settled mesh only at start-up


def _regime(train: ImpactTrain, transient: int, kept: int = 200, lyapunov_periods: int = 4000):
    # The exponent is averaged over 4,000 mesh periods (as configs/impact-paper.toml): the
    # chaos at 19,000 r/min is weak (about +0.013 per period), 400-period estimates scatter by +-0.005.
    pts, _, _ = poincare_sweep(train, [train.shaft_speed_rpm], transient_periods=transient, kept_periods=kept)
    lam, _ = largest_lyapunov_exponent(train, transient_periods=transient, periods=lyapunov_periods)
    b = train.half_backlash
    scales = np.array([b, b * train.natural_frequencies()[-1]])
    return classify_regime(pts[0], scales, lam * train.mesh_period)


@pytest.mark.slow  # 6-7 s, most of it compiling the impact kernels on a fresh clone
def test_shipped_config_is_period_one_at_1000_rpm_with_a_negative_exponent(paper):
    regime = _regime(paper.with_speed(1000), transient=1500, lyapunov_periods=200)
    assert regime.label == "period-1"
    assert regime.exponent_per_period < -0.01


def test_shipped_config_is_multi_period_at_17550_rpm(paper):
    regime = _regime(paper.with_speed(17550), transient=10000)
    assert regime.period is not None and regime.period > 1, regime


def test_shipped_config_is_chaotic_at_19000_rpm(paper):
    regime = _regime(paper.with_speed(19000), transient=10000)
    assert regime.label == "chaotic", regime


def test_lyapunov_exponent_is_positive_in_the_impacting_resonance(paper):
    train = paper.with_speed(30000)
    lam, renorms = largest_lyapunov_exponent(train, transient_periods=2000, periods=300)
    assert renorms > 100
    assert lam * train.mesh_period > 0.03


def test_sensor_record_is_finite_deterministic_and_the_crack_acts_only_after_its_window(paper):
    train = paper.with_speed(6000)
    kwargs = dict(
        revolutions=3,
        transient_revolutions=0.0,
        sample_rate=200_000.0,
        outputs=("acceleration", "torque", "mesh_stiffness", "shaft_angle", "tacho"),
    )
    healthy = impact_sensor_record(train, **kwargs)
    again = impact_sensor_record(train, **kwargs)
    crack = ToothCrack(0.13, angle_deg=90.0)
    cracked = impact_sensor_record(train, crack=crack, **kwargs)
    duration = 3 * train.teeth_gear1 * train.mesh_period
    n = int(round(duration * healthy.sample_rate))
    for name, values in healthy.channels.items():
        assert values.shape == cracked.channels[name].shape
        assert abs(values.size - n) <= 2
        assert np.all(np.isfinite(values)), name
        np.testing.assert_array_equal(values, again.channels[name])
    assert set(healthy.units) == set(kwargs["outputs"]) and healthy.units["acceleration"] == "m/s^2"
    k_h, k_c = healthy.channels["mesh_stiffness"], cracked.channels["mesh_stiffness"]
    first = int(np.argmax(k_c < k_h - 1e-6 * k_h))
    t_first = healthy.start_time + first / healthy.sample_rate
    assert abs(t_first - 0.25 * train.teeth_gear1 * train.mesh_period) < 3 / healthy.sample_rate
    # The response is causal: identical before the crack window opens (the decimation
    # filter reaches a few dozen samples back), different after it.
    margin = 40
    acc_h, acc_c = healthy.channels["acceleration"], cracked.channels["acceleration"]
    np.testing.assert_array_equal(acc_h[: first - margin], acc_c[: first - margin])
    assert np.max(np.abs(acc_h[first:] - acc_c[first:])) > 1e-3 * np.max(np.abs(acc_h))


def test_turbulent_torque_series_enters_the_drive_torque(paper):
    train = paper.with_speed(6000)
    t = np.linspace(0.0, 10.0, 201)
    torque = 40_000 + 4_000 * np.sin(2 * np.pi * 0.3 * t)
    rec = impact_sensor_record(
        train,
        revolutions=2,
        transient_revolutions=0.0,
        torque_time=t,
        torque=torque,
        timing="workflow",
        outputs=("torque", "acceleration"),
    )
    drive = rec.channels["torque"]
    # Stretched over the run, the series' relative fluctuation (+-10 %) is applied to F1.
    assert abs(drive.max() - 1.1 * train.drive_torque) < 0.01 * train.drive_torque
    assert abs(drive.min() - 0.9 * train.drive_torque) < 0.01 * train.drive_torque
    assert np.all(np.isfinite(rec.channels["acceleration"]))


def test_a_run_continued_inside_a_chatter_tail_finishes_the_tail(paper):
    # A response that ends during a chatter tail (mode +-2) carries the tail's end time; a
    # continuation must hold the constrained motion until then, as the uninterrupted run does.
    # A long tail (tolerance 0.2 of the shortest period, several steps) makes such an end likely.
    train = replace(paper.with_speed(17550.0), chatter_tolerance=0.2)
    step, n = impact_grid(train)
    total = 60 * n
    whole = simulate_impact_train(train, TimeGrid(step=step, n_samples=total))
    in_tail = np.flatnonzero(np.abs(whole.modes[: total - 2 * n]) == 2)
    assert in_tail.size > 0, "no grid point inside a chatter tail"
    split = int(in_tail[0]) + 1  # samples k = 1..split, the last one inside the tail
    first = simulate_impact_train(train, TimeGrid(step=step, n_samples=split))
    assert abs(first.final_mode) == 2 and first.final_stuck_end > first.times[-1]
    rest = simulate_impact_train(train, TimeGrid(step=step, n_samples=total - split), continue_from=first)
    scale = train.half_backlash * np.array([1.0, train.natural_frequencies()[-1]])
    assert np.array_equal(rest.modes[:n], whole.modes[split : split + n])
    assert np.max(np.abs(rest.states[:n, 2:4] - whole.states[split : split + n, 2:4]) / scale) < 1e-9
