"""Physics of the Kahraman-Singh integrator: closed-form limits, convergence, the crack."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from gearcm.simulate import (
    GearPairGroups,
    GearPairPhysical,
    TimeGrid,
    ToothCrack,
    crack_window_starts,
    integrate_gear_pair,
    mesh_stiffness,
    simulate_gear_pair,
    ste_force,
)

WORKFLOW_STEP = 0.015005


def _reference_grid(substeps: int = 2) -> TimeGrid:
    return TimeGrid.spanning(5 * GearPairGroups().revolution_period(), WORKFLOW_STEP, substeps)


def _kept(signal: np.ndarray) -> np.ndarray:
    # Workflow_code.m keeps ddx(spr:(n-1)*spr), 1-based, spr = 13,400.
    return signal[13400 - 1 : 4 * 13400]


def _rms(signal: np.ndarray) -> float:
    return float(np.sqrt(np.mean(signal**2)))


def test_reference_grid_matches_the_workflow():
    grid = _reference_grid()
    revolution = GearPairGroups().revolution_period()
    assert math.isclose(revolution, 16 * 2 * math.pi / 0.5)
    # tspan = dt:dt:5*T_rev -> 66,998 samples; spr = round(T_rev/dt) = 13,400.
    assert grid.n_samples == 66998
    assert round(revolution / WORKFLOW_STEP) == 13400
    assert _kept(grid.times).size == 40201


def test_reference_rms_matches_the_converged_published_figures():
    """gear-models.md: converged RMS over the kept 40,201 samples, healthy 0.08921, cracked 0.08808."""
    groups = GearPairGroups()
    grid = _reference_grid()
    healthy = simulate_gear_pair(groups, grid)
    cracked = simulate_gear_pair(groups, grid, ToothCrack(0.13, placement="workflow"))
    assert round(_rms(_kept(healthy.acceleration)), 5) == 0.08921
    assert round(_rms(_kept(cracked.acceleration)), 5) == 0.08808
    assert healthy.contact_switches > 0  # this case does lose contact: switching is exercised


def test_fourth_order_convergence_through_contact_loss():
    """Located switches keep RK4's order: halving the step cuts the error about 16 times.

    Without event location the dead-zone kink limits a fixed-step scheme to low order, so
    this test fails if the crossing of |x| = b is not handled.
    """
    groups = GearPairGroups()
    duration = 2 * groups.revolution_period()
    grid = TimeGrid.spanning(duration, 0.06)
    k = mesh_stiffness(groups, grid.times)
    f = groups.mean_load + ste_force(groups, grid.times)
    args = (grid.step, k, f, groups.damping_ratio, groups.half_backlash)
    ref = integrate_gear_pair(*args, 64, 0.0, 0.0)
    assert ref[3] > 20  # many contact losses and re-contacts in this window
    errors = [np.max(np.abs(integrate_gear_pair(*args, s, 0.0, 0.0)[0] - ref[0])) for s in (1, 2, 4)]
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    assert all(r > 10 for r in ratios), (errors, ratios)


def test_linear_limit_matches_the_closed_form_steady_state():
    """k_j = 0 and a large mean load: contact is never lost and the system is LTI,

    x'' + 2 zeta x' + (x - b) = F_m + sum_j e_j (j Omega)^2 cos(j Omega t + psi_j), with the
    steady state x = b + F_m + Re sum_j A_j exp(i (j Omega t + psi_j)),
    A_j = e_j (j Omega)^2 / (1 - (j Omega)^2 + 2 i zeta j Omega).

    The forcing is linearly interpolated between grid samples (as in the workflow), which
    is a convolution with a triangle of width 2 dt: it scales a harmonic at w by
    sinc^2 = (sin(w dt / 2) / (w dt / 2))^2, and leaves images far above resonance.
    """
    groups = GearPairGroups(
        mean_load=5.0,
        stiffness_harmonics=(0.0, 0.0, 0.0),
        ste_harmonics=(0.3, 0.2, 0.1),
        ste_phases=(0.2, -1.0, 2.5),
        mesh_frequency_ratio=0.7,
    )
    grid = TimeGrid.spanning(800.0, 0.003)
    response = simulate_gear_pair(groups, grid, initial_state=(groups.half_backlash + 5.0, 0.0))
    t = grid.times
    omega, zeta = groups.mesh_frequency_ratio, groups.damping_ratio
    x_ss = np.full_like(t, groups.half_backlash + groups.mean_load)
    v_ss = np.zeros_like(t)
    for j, (e, psi) in enumerate(zip(groups.ste_harmonics, groups.ste_phases, strict=True), 1):
        w = j * omega
        interpolation = (math.sin(w * grid.step / 2) / (w * grid.step / 2)) ** 2
        amplitude = interpolation * e * w**2 / (1 - w**2 + 2j * zeta * w)
        phasor = amplitude * np.exp(1j * (w * t + psi))
        x_ss += phasor.real
        v_ss += (1j * w * phasor).real
    # x'' at the grid points from the equation of motion, with the forcing as sampled there.
    a_ss = groups.mean_load + ste_force(groups, t) - 2 * zeta * v_ss - (x_ss - groups.half_backlash)
    assert response.displacement.min() > groups.half_backlash  # never loses contact
    assert response.contact_switches == 0
    late = t > 600  # transient e^{-zeta t} < 1e-13 by then
    assert np.max(np.abs(response.displacement[late] - x_ss[late])) < 2e-8
    assert np.max(np.abs(response.acceleration[late] - a_ss[late])) < 1e-7 * np.max(np.abs(a_ss))


@pytest.mark.parametrize("damping_ratio", [0.05, 0.0])
def test_free_flight_limit(damping_ratio):
    """Inside a gap wider than the travel, x'' + 2 zeta x' = F_m from rest at t_0:

    x = F (s / (2 zeta) - (1 - exp(-2 zeta s)) / (4 zeta^2)), s = t - t_0 (F s^2 / 2 for zeta = 0).
    """
    groups = GearPairGroups(
        half_backlash=1e9,
        damping_ratio=damping_ratio,
        stiffness_harmonics=(0.2, 0.1, 0.05),  # irrelevant out of contact
        ste_harmonics=(0.0, 0.0, 0.0),
        mean_load=0.1,
    )
    grid = TimeGrid.spanning(300.0, 0.05)
    response = simulate_gear_pair(groups, grid)
    s = grid.times - grid.times[0]
    force = groups.mean_load
    if damping_ratio == 0:
        expected = force * s**2 / 2
        accel = np.full_like(s, force)
    else:
        z2 = 2 * damping_ratio
        expected = force * (s / z2 - (1 - np.exp(-z2 * s)) / z2**2)
        accel = force * np.exp(-z2 * s)
    assert response.contact_switches == 0
    np.testing.assert_allclose(response.displacement, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(response.acceleration, accel, rtol=1e-9, atol=1e-12)


def test_physical_and_dimensionless_parameterisations_agree():
    groups = GearPairGroups()
    physical = GearPairPhysical.from_groups(groups)
    # Hand-derived from gear-models.md section 1: m_e = I / (2 r^2), w_n = sqrt(k_m / m_e).
    assert math.isclose(physical.equivalent_mass, 0.00115 / (2 * 0.05**2))
    assert math.isclose(physical.natural_frequency, math.sqrt(3.8e8 / 0.23))
    assert abs(physical.natural_frequency - 40647) < 1
    assert abs(physical.shaft_frequency - 202.2) < 0.1  # "the shaft turns at about 202 Hz"
    assert math.isclose(physical.mean_torque, 0.1 * 3.8e8 * 1e-4 * 0.05)  # F_m k_m b_c r1
    assert math.isclose(physical.backlash, 2e-4)
    back = physical.to_groups()
    for name in ("damping_ratio", "mesh_frequency_ratio", "mean_load", "half_backlash"):
        assert math.isclose(getattr(back, name), getattr(groups, name), rel_tol=1e-12), name
    np.testing.assert_allclose(back.ste_harmonics, groups.ste_harmonics, rtol=1e-12)
    grid = TimeGrid.spanning(300.0, WORKFLOW_STEP)
    a = simulate_gear_pair(groups, grid).acceleration
    b = simulate_gear_pair(back, grid).acceleration
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def test_physical_parameters_with_unequal_gears():
    p = GearPairPhysical(
        inertia_driving=0.002,
        inertia_driven=0.008,
        base_radius_driving=0.04,
        base_radius_driven=0.08,
        teeth_driving=20,
        teeth_driven=40,
        mean_mesh_stiffness=2e8,
        backlash=1e-4,
        damping_ratio=0.04,
        shaft_speed_rpm=3000,
        mean_torque=100.0,
    )
    m_e = 0.002 * 0.008 / (0.002 * 0.08**2 + 0.008 * 0.04**2)
    g = p.to_groups()
    assert math.isclose(p.equivalent_mass, m_e)
    assert math.isclose(g.mesh_frequency_ratio, 20 * 2 * math.pi * 50 / math.sqrt(2e8 / m_e))
    assert math.isclose(g.mean_load, (100 / 0.04) / (2e8 * 5e-5))
    assert g.half_backlash == 1.0
    assert math.isclose(g.revolution_period("driven"), 2 * g.revolution_period("driving"))
    again = GearPairPhysical.from_groups(
        g,
        inertia_driving=0.002,
        inertia_driven=0.008,
        base_radius_driving=0.04,
        base_radius_driven=0.08,
        mean_mesh_stiffness=2e8,
        length_scale=5e-5,
    )
    assert math.isclose(again.shaft_speed_rpm, 3000)
    assert math.isclose(again.mean_torque, 100.0)


def test_crack_changes_the_response_only_from_its_first_window_on():
    groups = GearPairGroups()
    grid = TimeGrid.spanning(3 * groups.revolution_period(), WORKFLOW_STEP)
    crack = ToothCrack(0.16, angle_deg=120.0)
    healthy = simulate_gear_pair(groups, grid)
    cracked = simulate_gear_pair(groups, grid, crack)
    first = crack_window_starts(groups, crack, grid)[0]
    assert first == round(120 / 360 * groups.revolution_period() / WORKFLOW_STEP)
    assert cracked.stiffness[first] < healthy.stiffness[first]
    np.testing.assert_array_equal(healthy.stiffness[:first], cracked.stiffness[:first])
    # Bit for bit the same response before the first cracked sample ...
    np.testing.assert_array_equal(healthy.displacement[:first], cracked.displacement[:first])
    np.testing.assert_array_equal(healthy.acceleration[:first], cracked.acceleration[:first])
    # ... and a different one inside the first crack window.
    width = round(crack.recovery_mesh_periods * groups.mesh_period / WORKFLOW_STEP)
    window = slice(first, first + width)
    assert np.max(np.abs(cracked.acceleration[window] - healthy.acceleration[window])) > 1e-3


def test_crack_shape_is_the_published_drop_and_linear_recovery():
    groups = GearPairGroups()
    grid = _reference_grid()
    crack = ToothCrack(0.13, placement="workflow")
    cracked = simulate_gear_pair(groups, grid, crack)
    healthy_k = mesh_stiffness(groups, grid)
    factor = cracked.stiffness / healthy_k
    starts = crack_window_starts(groups, crack, grid)
    # Workflow_code.m: windows at j*spr + ad (+1, 1-based), ad = round(67/360*spr), 1,666 samples.
    np.testing.assert_array_equal(starts, [j * 13400 + 2494 for j in range(5)])
    window = factor[starts[1] : starts[1] + 1666]
    np.testing.assert_allclose(window, 1 - 0.13 * np.linspace(1, 0, 1666), rtol=1e-12)
    assert factor[starts[1] - 1] == 1.0 and factor[starts[1] + 1666] == 1.0
    # One window per revolution, nothing else touched.
    assert np.count_nonzero(factor < 1) == 5 * 1665 - 1665 + np.count_nonzero(factor[starts[4] :] < 1)


def test_exact_placement_does_not_drift():
    groups = GearPairGroups()
    step = WORKFLOW_STEP  # T_rev / step = 13,399.66: the script rounds 0.34 samples a revolution
    grid = TimeGrid.spanning(60 * groups.revolution_period(), step)
    crack = ToothCrack(0.1, angle_deg=30.0)
    starts = crack_window_starts(groups, crack, grid)
    expected = (np.arange(starts.size) + 30 / 360) * groups.revolution_period() / step
    assert np.max(np.abs(starts - expected)) <= 0.5
    workflow = crack_window_starts(groups, replace(crack, placement="workflow"), grid)
    assert np.max(np.abs(workflow - expected)) > 5  # the script's rounding drifts


def test_crack_on_a_tooth_of_the_driven_gear():
    groups = GearPairGroups(teeth_driving=16, teeth_driven=24)
    grid = TimeGrid.spanning(4 * groups.revolution_period("driven"), 0.02)
    crack = ToothCrack(0.1, tooth=6, gear="driven")
    starts = crack_window_starts(groups, crack, grid)
    revolution = groups.revolution_period("driven")
    assert np.all(np.abs(np.diff(starts) * 0.02 - revolution) <= 0.02)
    assert abs(starts[0] * 0.02 - 6 / 24 * revolution) <= 0.01


def test_determinism():
    groups = GearPairGroups()
    grid = TimeGrid.spanning(400.0, WORKFLOW_STEP)
    a = simulate_gear_pair(groups, grid, ToothCrack(0.13))
    b = simulate_gear_pair(groups, grid, ToothCrack(0.13))
    np.testing.assert_array_equal(a.acceleration, b.acceleration)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"damping_ratio": -0.1}, "damping_ratio"),
        ({"mesh_frequency_ratio": 0.0}, "mesh_frequency_ratio"),
        ({"stiffness_harmonics": (0.6, 0.5, 0.0)}, "stiffness_harmonics"),
        ({"ste_harmonics": (0.1,), "ste_phases": (0.0, 0.0)}, "ste_harmonics"),
    ],
)
def test_bad_groups_are_rejected(kwargs, field):
    with pytest.raises(ValueError, match=field):
        GearPairGroups(**kwargs)


def test_bad_crack_is_rejected():
    with pytest.raises(ValueError, match="severity"):
        ToothCrack(-0.1)
    with pytest.raises(ValueError, match="placement"):
        ToothCrack(0.1, placement="nearest")


def test_fast_harmonic_sums_match_direct_cosines():
    groups = GearPairGroups(stiffness_phases=(0.3, -2.0, 1.0), ste_phases=(1.0, 0.5, -0.7))
    grid = TimeGrid.spanning(30000.0, 0.0149)  # 2 million samples: rotation error would accumulate
    t = grid.times
    omega = groups.mesh_frequency_ratio
    direct_k = 1 - sum(
        k * np.cos(j * omega * t + p)
        for j, (k, p) in enumerate(zip(groups.stiffness_harmonics, groups.stiffness_phases, strict=True), 1)
    )
    direct_f = sum(
        e * (j * omega) ** 2 * np.cos(j * omega * t + p)
        for j, (e, p) in enumerate(zip(groups.ste_harmonics, groups.ste_phases, strict=True), 1)
    )
    # At t ~ 3e4 the phase j*Omega*t itself carries ~1e-11 rad of round-off.
    assert np.max(np.abs(mesh_stiffness(groups, grid) - direct_k)) < 1e-10
    assert np.max(np.abs(ste_force(groups, grid) - direct_f)) < 1e-10
    assert np.max(np.abs(mesh_stiffness(groups, t) - direct_k)) == 0.0
    irregular = np.sort(np.random.default_rng(0).uniform(0, 100, 50))
    np.testing.assert_allclose(
        mesh_stiffness(groups, irregular),
        1
        - sum(
            k * np.cos(j * omega * irregular + p)
            for j, (k, p) in enumerate(zip(groups.stiffness_harmonics, groups.stiffness_phases, strict=True), 1)
        ),
        rtol=0,
        atol=1e-14,
    )
