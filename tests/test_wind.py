"""Physics checks of simulate.wind: IEC NTM / Kaimal turbulence, Cp surface, NREL 5-MW rotor.

Reference values are computed here from the standards' formulas and the turbine data sheet,
not taken from the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import welch

from gearcm.simulate.wind import (
    NREL5MW,
    TorqueSeries,
    kaimal_length_scale,
    kaimal_spectrum,
    kaimal_wind_speed,
    power_coefficient,
    rotor_torque,
    steady_operating_point,
    turbulence_sigma,
    turbulent_hss_torque,
)

RPM = math.pi / 30.0
TURBINE = NREL5MW()
RATED_ROTOR_SPEED = 12.1 * RPM  # rad/s (NREL 5-MW data sheet)
RATED_HSS_TORQUE = 43_093.55  # N m
RATED_ELECTRICAL_POWER = 5.0e6  # W
RATED_MECHANICAL_POWER = RATED_HSS_TORQUE * 1173.7 * RPM  # W, 5.297 MW
GEARBOX_RATIO = 97.0
EFFICIENCY = 0.944
KAIMAL_L_90M = 8.1 * 0.7 * 60.0  # m, hub above 60 m


def kaimal_reference(f, mean_speed, sigma, length=KAIMAL_L_90M):
    """IEC 61400-1 Annex B Kaimal spectrum, written out independently of the module."""
    return 4.0 * sigma**2 * (length / mean_speed) / (1.0 + 6.0 * f * length / mean_speed) ** (5 / 3)


# ------------------------------------------------------------------------------ turbulence


@pytest.mark.parametrize(
    ("speed", "klass", "expected"),
    [
        (10.0, "A", 0.16 * (7.5 + 5.6)),  # 2.096 m/s
        (10.0, "a", 2.096),
        (15.0, "B", 0.14 * (11.25 + 5.6)),
        (5.0, "C", 0.12 * (3.75 + 5.6)),
        (10.0, "A+", 0.18 * (7.5 + 5.6)),
    ],
)
def test_ntm_sigma_at_known_points(speed, klass, expected):
    assert turbulence_sigma(speed, klass) == pytest.approx(expected, rel=1e-12)


def test_ntm_sigma_grows_with_speed_and_class():
    speeds = np.linspace(3.0, 25.0, 12)
    for klass in ("A", "B", "C"):
        s = [turbulence_sigma(v, klass) for v in speeds]
        assert np.all(np.diff(s) > 0)
    assert turbulence_sigma(12, "A") > turbulence_sigma(12, "B") > turbulence_sigma(12, "C")


@pytest.mark.parametrize("bad", ["D", "", "AA", None])
def test_ntm_rejects_unknown_class(bad):
    with pytest.raises(ValueError, match="turbulence_class"):
        turbulence_sigma(10.0, bad)


@pytest.mark.parametrize("bad", [0.0, -3.0, float("nan"), float("inf")])
def test_ntm_rejects_nonpositive_speed(bad):
    with pytest.raises(ValueError, match="mean_speed"):
        turbulence_sigma(bad, "A")


def test_kaimal_length_scale_follows_iec_lambda1():
    assert kaimal_length_scale(90.0) == pytest.approx(KAIMAL_L_90M)
    assert kaimal_length_scale(60.0) == pytest.approx(KAIMAL_L_90M)
    assert kaimal_length_scale(30.0) == pytest.approx(8.1 * 0.7 * 30.0)


def test_kaimal_spectrum_integrates_to_sigma_squared():
    sigma, v = 2.0, 10.0
    # substitution u = ln f keeps the quadrature accurate over many decades
    f = np.geomspace(1e-7, 1e4, 200_001)
    integral = np.trapezoid(kaimal_spectrum(f, v, sigma) * f, np.log(f))
    assert integral == pytest.approx(sigma**2, rel=2e-3)
    np.testing.assert_allclose(kaimal_spectrum(f[::1000], v, sigma), kaimal_reference(f[::1000], v, sigma))


@pytest.mark.parametrize(("duration", "dt", "n"), [(600.0, 0.05, 12001), (10.0, 0.3, 34), (1.0, 1.0, 2)])
def test_wind_series_length_and_start(duration, dt, n):
    u = kaimal_wind_speed(10.0, "B", duration, dt, seed=1)
    assert u.shape == (n,)
    assert np.all(np.isfinite(u)) and np.all(u > 0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_long_record_mean_and_std(seed):
    v, dt, duration = 10.0, 0.1, 3600.0
    sigma = 0.16 * (0.75 * v + 5.6)
    u = kaimal_wind_speed(v, "A", duration, dt, seed)
    assert u.mean() == pytest.approx(v, rel=0.01)
    assert u.std() == pytest.approx(sigma, rel=0.03)


@pytest.mark.parametrize(("v", "duration", "dt"), [(10.0, 3600.0, 0.1), (10.0, 600.0, 0.05), (20.0, 600.0, 0.2)])
def test_variance_is_the_resolved_part_of_the_kaimal_integral(v, duration, dt):
    """Sample variance = integral of S over the resolved band (df/2 .. f_last + df/2), not sigma^2."""
    sigma = turbulence_sigma(v, "B")
    u = kaimal_wind_speed(v, "B", duration, dt, seed=7)
    n = u.size
    df = 1.0 / (n * dt)
    last_line = (n - 1) // 2  # highest non-Nyquist line
    t_scale = KAIMAL_L_90M / v
    # closed form: int_a^b S df = sigma^2 [(1 + 6 a T)^(-2/3) - (1 + 6 b T)^(-2/3)]
    lo, hi = 0.5 * df, (last_line + 0.5) * df
    expected = sigma**2 * ((1 + 6 * lo * t_scale) ** (-2 / 3) - (1 + 6 * hi * t_scale) ** (-2 / 3))
    assert u.var() == pytest.approx(expected, rel=0.02)
    if duration <= 600:
        assert u.std() < 0.98 * sigma  # a 10-min record misses the lowest frequencies


def test_welch_psd_follows_kaimal_shape():
    v, dt = 12.0, 0.1
    sigma = turbulence_sigma(v, "A")
    u = kaimal_wind_speed(v, "A", 3600.0, dt, seed=11)
    f, psd = welch(u, fs=1 / dt, nperseg=4096)
    reference = kaimal_reference(f, v, sigma)
    edges = np.geomspace(0.01, 2.0, 9)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        band = (f >= lo) & (f < hi)
        ratio = psd[band].mean() / reference[band].mean()
        assert 0.8 < ratio < 1.25, f"band {lo:.3f}-{hi:.3f} Hz: PSD / Kaimal = {ratio:.3f}"
    inertial = (f >= 0.5) & (f <= 4.0)
    slope = np.polyfit(np.log(f[inertial]), np.log(psd[inertial]), 1)[0]
    assert slope == pytest.approx(-5 / 3, abs=0.08)  # Kolmogorov inertial subrange


def test_wind_is_deterministic_by_seed_and_seeds_differ():
    a = kaimal_wind_speed(9.0, "B", 120.0, 0.1, seed=42)
    b = kaimal_wind_speed(9.0, "B", 120.0, 0.1, seed=42)
    c = kaimal_wind_speed(9.0, "B", 120.0, 0.1, seed=43)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.1
    assert abs(np.corrcoef(a, c)[0, 1]) < 0.5


def test_wind_fluctuation_scales_with_class_intensity():
    a = kaimal_wind_speed(8.0, "A", 600.0, 0.1, seed=5)
    c = kaimal_wind_speed(8.0, "C", 600.0, 0.1, seed=5)
    assert a.std() / c.std() == pytest.approx(0.16 / 0.12, rel=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(mean_speed=0.0), "mean_speed"),
        (dict(duration=-1.0), "duration"),
        (dict(time_step=0.0), "time_step"),
        (dict(duration=0.01, time_step=0.1), "duration"),
        (dict(hub_height=0.0), "hub_height"),
        (dict(turbulence_class="Z"), "turbulence_class"),
    ],
)
def test_wind_rejects_bad_arguments(kwargs, name):
    args = dict(mean_speed=10.0, turbulence_class="A", duration=60.0, time_step=0.1, seed=0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        kaimal_wind_speed(**args)


# ------------------------------------------------------------------------- power coefficient


def test_cp_maximum_in_documented_range():
    lam = np.linspace(1.0, 16.0, 3001)
    cp = power_coefficient(lam, 0.0)
    assert 0.45 <= cp.max() <= 0.50
    assert 7.5 <= lam[cp.argmax()] <= 8.0


def test_cp_is_physical_and_non_increasing_in_pitch():
    lam, beta = np.meshgrid(np.linspace(0.5, 18.0, 176), np.linspace(0.0, 90.0, 361), indexing="ij")
    cp = power_coefficient(lam, beta)
    assert cp.shape == lam.shape
    assert np.all(cp >= 0.0)
    assert np.all(cp < 16.0 / 27.0)  # Betz limit
    assert np.all(np.diff(cp, axis=1) <= 1e-12)
    operating = (lam[:, 0] > 3.0) & (lam[:, 0] < 12.0)
    assert np.all(cp[operating, 0] > cp[operating, 40])  # 10 deg of pitch costs power


def test_cp_edge_cases_and_broadcasting():
    assert power_coefficient(0.0, 0.0) == 0.0
    assert power_coefficient(-2.0, 5.0) == 0.0
    assert power_coefficient(np.ones((3, 1)) * 7.5, np.array([0.0, 5.0])).shape == (3, 2)


# -------------------------------------------------------------------------- steady operation


def test_turbine_data_sheet():
    t = TURBINE
    assert t.rated_mechanical_power == pytest.approx(RATED_MECHANICAL_POWER)
    assert t.rated_electrical_power == pytest.approx(RATED_ELECTRICAL_POWER, rel=1e-3)
    assert t.rated_generator_speed_rpm / t.gearbox_ratio == pytest.approx(12.1, rel=1e-3)
    assert t.drivetrain_inertia == pytest.approx(3.868e7 + 97.0**2 * 534.116)


def test_constant_wind_starts_at_equilibrium_without_transient():
    for v in (6.0, 9.0, 11.0, 16.0, 24.0):
        s = rotor_torque(np.full(1200, v), 0.05)
        assert np.ptp(s.rotor_speed) <= 1e-9 * s.rotor_speed[0]
        assert np.ptp(s.hss_torque) <= 1e-6 * abs(s.hss_torque[0])
        # equilibrium: all aerodynamic torque reaches the gearbox
        np.testing.assert_allclose(s.hss_torque * GEARBOX_RATIO, s.aero_torque, rtol=1e-8)


def test_below_rated_torque_grows_with_wind_and_tracks_region2_law():
    winds = np.arange(4.0, 11.01, 0.5)
    torques = [rotor_torque(np.full(200, v), 0.05).hss_torque[-1] for v in winds]
    assert np.all(np.diff(torques) > 0)
    assert torques[-1] < RATED_HSS_TORQUE
    for v in (8.0, 9.0, 10.0):  # region 2: T = K n_gen^2 and near-optimal tip-speed ratio
        s = rotor_torque(np.full(200, v), 0.05)
        n_gen_rpm = s.rotor_speed[-1] * GEARBOX_RATIO / RPM
        assert s.hss_torque[-1] == pytest.approx(0.0255764 * n_gen_rpm**2, rel=0.01)
        assert 7.0 <= s.rotor_speed[-1] * 63.0 / v <= 8.2
        assert s.pitch[-1] == 0.0


@pytest.mark.parametrize("v", [15.0, 18.0, 22.0])
@pytest.mark.parametrize("start", [0.85, 1.10])
def test_above_rated_settles_to_rated_power_and_speed(v, start):
    """Started off-speed, the torque law + PI pitch control bring the rotor back to rated."""
    dt = 0.05
    s = rotor_torque(np.full(int(150 / dt) + 1, v), dt, initial_rotor_speed=start * RATED_ROTOR_SPEED)
    tail = s.time >= 120.0
    omega, hss, aero = s.rotor_speed[tail], s.hss_torque[tail], s.aero_torque[tail]
    np.testing.assert_allclose(omega, RATED_ROTOR_SPEED, rtol=0.02)
    np.testing.assert_allclose(hss, RATED_HSS_TORQUE, rtol=0.03)
    np.testing.assert_allclose(aero * omega, RATED_MECHANICAL_POWER, rtol=0.03)
    electrical = EFFICIENCY * hss * GEARBOX_RATIO * omega
    np.testing.assert_allclose(electrical, RATED_ELECTRICAL_POWER, rtol=0.03)
    assert np.all(s.pitch[tail] > 1.0)
    # pitch to feather with rising wind
    assert s.pitch[-1] > steady_operating_point(v - 3.0).pitch


def test_wind_step_is_absorbed_by_pitch_control():
    dt = 0.05
    wind = np.where(np.arange(int(150 / dt) + 1) * dt < 20.0, 14.0, 20.0)
    s = rotor_torque(wind, dt)
    assert s.rotor_speed.max() > 1.02 * RATED_ROTOR_SPEED  # the gust does accelerate the rotor
    assert s.rotor_speed.max() < 1.25 * RATED_ROTOR_SPEED
    tail = s.time >= 110.0
    np.testing.assert_allclose(s.rotor_speed[tail], RATED_ROTOR_SPEED, rtol=0.01)
    np.testing.assert_allclose(s.hss_torque[tail], RATED_HSS_TORQUE, rtol=0.02)


# ------------------------------------------------------------------------- turbulent torque


@pytest.fixture(scope="module")
def turbulent_18():
    return turbulent_hss_torque(18.0, "A", 600.0, 0.05, seed=3)


def test_turbulent_torque_fluctuates_and_stays_physical(turbulent_18):
    s = turbulent_18
    assert isinstance(s, TorqueSeries)
    n = 12001
    for name in ("time", "wind_speed", "rotor_speed", "pitch", "aero_torque", "hss_torque"):
        arr = getattr(s, name)
        assert arr.shape == (n,) and np.all(np.isfinite(arr))
    np.testing.assert_allclose(np.diff(s.time), 0.05)
    assert s.time[0] == 0.0
    assert s.hss_torque.std() > 0.02 * RATED_HSS_TORQUE
    assert s.hss_torque.mean() == pytest.approx(RATED_HSS_TORQUE, rel=0.05)
    assert np.all(np.abs(s.rotor_speed / RATED_ROTOR_SPEED - 1.0) < 0.2)
    assert np.all((s.pitch >= 0.0) & (s.pitch <= 90.0))
    assert np.abs(np.diff(s.pitch)).max() <= 8.0 * 0.05 + 1e-9  # actuator rate limit
    assert s.pitch.std() > 1.0  # the pitch controller is working


def test_series_obeys_its_own_equations(turbulent_18):
    """aero torque = 0.5 rho pi R^2 V^3 Cp / Omega and T_hss = (T_aero - J_r dOmega/dt) / N."""
    s = turbulent_18
    lam = s.rotor_speed * 63.0 / s.wind_speed
    expected = 0.5 * 1.225 * math.pi * 63.0**2 * s.wind_speed**3 * power_coefficient(lam, s.pitch) / s.rotor_speed
    np.testing.assert_allclose(s.aero_torque, expected, rtol=1e-10)
    d_omega = np.diff(s.rotor_speed) / 0.05
    hss = (s.aero_torque[:-1] - 3.868e7 * d_omega) / GEARBOX_RATIO
    np.testing.assert_allclose(s.hss_torque[:-1], hss, rtol=1e-6, atol=1e-6 * RATED_HSS_TORQUE)


def test_region3_generator_holds_constant_power(turbulent_18):
    """Generator torque recovered from J dOmega/dt = T_aero - N T_gen obeys the region-3 law."""
    s = turbulent_18
    inertia = 3.868e7 + GEARBOX_RATIO**2 * 534.116
    t_gen = (s.aero_torque[:-1] - inertia * np.diff(s.rotor_speed) / 0.05) / GEARBOX_RATIO
    max_torque = 47_402.91  # NREL 5-MW baseline controller limit
    assert t_gen.max() <= max_torque * (1 + 1e-9)
    region3 = (s.pitch[:-1] >= 1.0) & (t_gen < 0.999 * max_torque)
    assert region3.mean() > 0.5
    electrical = EFFICIENCY * t_gen[region3] * GEARBOX_RATIO * s.rotor_speed[:-1][region3]
    np.testing.assert_allclose(electrical, RATED_ELECTRICAL_POWER, rtol=0.005)


def test_turbulent_torque_below_rated_follows_the_wind():
    a = turbulent_hss_torque(8.0, "A", 600.0, 0.05, seed=9)
    c = turbulent_hss_torque(8.0, "C", 600.0, 0.05, seed=9)
    assert a.hss_torque.std() > c.hss_torque.std() > 0.0
    # wind gusts drive the rotor up: speed follows a low-passed copy of the wind
    assert np.corrcoef(a.wind_speed[:-200], a.rotor_speed[200:])[0, 1] > 0.5
    steady = rotor_torque(np.full(10, 8.0), 0.05).hss_torque[0]
    assert a.hss_torque.mean() == pytest.approx(steady, rel=0.25)


def test_turbulent_torque_is_deterministic_by_seed():
    a = turbulent_hss_torque(12.0, "B", 60.0, 0.05, seed=1)
    b = turbulent_hss_torque(12.0, "B", 60.0, 0.05, seed=1)
    np.testing.assert_array_equal(a.hss_torque, b.hss_torque)


def test_torque_series_is_immutable(turbulent_18):
    with pytest.raises(ValueError):
        turbulent_18.hss_torque[0] = 0.0
    with pytest.raises(AttributeError):
        turbulent_18.hss_torque = np.zeros(3)


def test_rotor_torque_rejects_bad_input():
    with pytest.raises(ValueError, match="wind_speed"):
        rotor_torque(np.ones((2, 3)), 0.05)
    with pytest.raises(ValueError, match="wind_speed"):
        rotor_torque(np.array([5.0, -1.0]), 0.05)
    with pytest.raises(ValueError, match="time_step"):
        rotor_torque(np.full(5, 8.0), 0.0)
    with pytest.raises(ValueError, match="initial_rotor_speed"):
        rotor_torque(np.full(5, 8.0), 0.05, initial_rotor_speed=-1.0)
    with pytest.raises(ValueError, match="mean_speed"):
        turbulent_hss_torque(30.0, "A", 60.0, 0.05, seed=0)
