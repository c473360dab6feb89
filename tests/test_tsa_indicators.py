"""Time-synchronous averaging and gear condition indicators on closed-form signals."""

from __future__ import annotations

import numpy as np
import pytest

from gearcm.features.indicators import (
    crest_factor,
    energy_ratio,
    fm0,
    fm4,
    gear_condition_indicators,
    kurtosis,
    m6a,
    m8a,
    mesh_envelope,
    na4,
    nb4,
    rms,
    sideband_level,
)
from gearcm.features.tsa import (
    OrderFilter,
    TSAParams,
    angular_resample,
    order_amplitudes,
    regular_orders,
    shaft_angle_from_pulses,
    shaft_frequency_from_pulses,
    sideband_orders,
    tacho_pulse_times,
    time_synchronous_average,
    tsa_difference,
    tsa_regular,
    tsa_residual,
)
from gearcm.simulate.recording import tacho_pulses

FS = 20_000.0
Z = 16
FILT = OrderFilter(teeth=Z)


def steady_angle(seconds=2.0, f_shaft=29.3, phase=0.0):
    t = np.arange(int(seconds * FS)) / FS
    return 2 * np.pi * f_shaft * t + phase


def angle_grid(N=1024):
    return 2 * np.pi * np.arange(N) / N


def tach_from_angle(theta, pulses_per_rev):
    """0/5 V tachometer, rising edge at every pulse angle 2 pi p / ppr (from theta = 0)."""
    return np.where(np.mod(theta * pulses_per_rev / (2 * np.pi), 1.0) < 0.5, 5.0, 0.0)


# --- TSA -------------------------------------------------------------------------------


def test_pure_mesh_tone_closed_forms():
    A = 2.0
    theta = steady_angle()
    res = time_synchronous_average(A * np.sin(Z * theta), FS, shaft_angle=theta)
    assert res.average.size == 1024  # 682.6 samples per revolution -> next power of two
    assert res.n_revolutions == 58  # 2 s x 29.3 Hz = 58.6 revolutions from angle 0
    x = res.average
    assert rms(x) == pytest.approx(A / np.sqrt(2), rel=1e-6)
    assert kurtosis(x) == pytest.approx(1.5, rel=1e-6)
    assert crest_factor(x) == pytest.approx(np.sqrt(2), rel=1e-6)
    assert fm0(x, FILT) == pytest.approx(2.0, rel=1e-6)  # 2A / A
    # angle-locked: the TSA is the tone on the grid theta_j = 2 pi j / N
    np.testing.assert_allclose(x, A * np.sin(Z * res.angle), atol=1e-5)


def test_tsa_rejects_asynchronous_components():
    rng = np.random.default_rng(11)
    theta = steady_angle(seconds=8.0)  # 234.4 revolutions
    locked = 1.0 * np.sin(Z * theta) + 0.5 * np.cos(3 * theta + 0.4)
    half_order = 0.8 * np.sin(7.5 * theta)  # flips sign every revolution
    sigma = 1.0
    noise = sigma * rng.standard_normal(theta.size)
    res = time_synchronous_average(locked + half_order + noise, FS, shaft_angle=theta)
    R = res.n_revolutions
    assert R == 234
    truth = np.sin(Z * res.angle) + 0.5 * np.cos(3 * res.angle + 0.4)
    err = np.sqrt(np.mean((res.average - truth) ** 2))
    # noise averages down as sigma / sqrt(R) (cubic interpolation of white noise keeps
    # most of its variance); the half-order tone cancels over an even number of revolutions
    assert 0.4 * sigma / np.sqrt(R) < err < 1.2 * sigma / np.sqrt(R)
    only_half = time_synchronous_average(half_order, FS, shaft_angle=theta).average
    assert np.max(np.abs(only_half)) < 1e-6


def test_tsa_with_chirped_speed_from_tachometer():
    # shaft speed ramps 20 -> 40 Hz in 2 s: theta = 2 pi (f0 t + beta t^2 / 2)
    t = np.arange(int(2.0 * FS)) / FS
    theta = 2 * np.pi * (20.0 * t + 5.0 * t**2)
    x = np.sin(Z * theta) + 0.3 * np.sin(5 * theta)
    pulses = tacho_pulse_times(tach_from_angle(theta, 10), FS)
    # 60 revolutions x 10 pulses; the pulse at t = 0 starts high and is not a rising edge
    assert pulses.size == 599
    res = time_synchronous_average(x, FS, pulse_times=pulses, pulses_per_rev=10)
    assert res.n_revolutions == 59
    true_angle = res.angle + 2 * np.pi / 10  # angle 0 of the TSA is the first detected pulse
    truth = np.sin(Z * true_angle) + 0.3 * np.sin(5 * true_angle)
    assert np.sqrt(np.mean((res.average - truth) ** 2)) < 0.01
    assert order_amplitudes(res.average)[Z] == pytest.approx(1.0, rel=2e-3)
    # negative control: treating the record as constant speed smears the mesh tone
    steady = 2 * np.pi * 30.0 * t  # the mean speed
    smeared = time_synchronous_average(x, FS, shaft_angle=steady).average
    assert order_amplitudes(smeared)[Z] < 0.2


def test_tacho_pulse_times_and_speed():
    f = 31.7
    theta = steady_angle(seconds=1.0, f_shaft=f, phase=0.0)
    rng = np.random.default_rng(2)
    tach = tach_from_angle(theta, 4) + 0.3 * rng.standard_normal(theta.size)  # noisy edges
    pulses = tacho_pulse_times(tach, FS)
    true_times = np.arange(1, pulses.size + 1) / (4 * f)  # pulse 0 at t = 0 is not a rise
    np.testing.assert_allclose(pulses, true_times, atol=1.0 / FS)
    assert shaft_frequency_from_pulses(pulses, 4) == pytest.approx(f, rel=1e-5)
    angle = shaft_angle_from_pulses(pulses, theta.size, FS, 4)
    # angle 0 at the first pulse
    np.testing.assert_allclose(angle - angle[0], theta - theta[0], atol=0.02)


def test_angular_resample_shapes_and_errors():
    theta = steady_angle(seconds=0.5)
    revs = angular_resample(np.cos(3 * theta), FS, theta, 256)
    assert revs.shape == (14, 256)  # 14.6 revolutions
    np.testing.assert_allclose(revs, np.cos(3 * angle_grid(256))[None, :].repeat(14, 0), atol=1e-6)
    with pytest.raises(ValueError, match="increasing"):
        angular_resample(np.zeros(10), FS, -np.arange(10.0), 8)
    with pytest.raises(ValueError, match="exactly one"):
        time_synchronous_average(np.zeros(10), FS)
    with pytest.raises(ValueError, match="no whole"):
        angular_resample(np.zeros(10), FS, np.linspace(0.1, 1.0, 10), 8)
    assert time_synchronous_average(
        np.cos(3 * theta), FS, shaft_angle=theta, params=TSAParams(64, "linear")
    ).average.shape == (64,)


# --- order filters ---------------------------------------------------------------------


def test_order_sets():
    assert regular_orders(1024, FILT).tolist() == [1, 2] + [16 * h for h in range(1, 33)]
    assert sideband_orders(64, FILT).tolist() == [15, 17, 31]  # 33 > Nyquist 32
    f3 = OrderFilter(teeth=16, shaft_harmonics=0, mesh_harmonics=2, sidebands=2)
    assert regular_orders(1024, f3).tolist() == [16, 32]
    assert sideband_orders(1024, f3).tolist() == [14, 15, 17, 18, 30, 31, 33, 34]


def test_regular_difference_residual_split():
    th = angle_grid()
    parts = {
        "shaft": 0.7 * np.cos(th + 0.2),
        "mesh": 2.0 * np.sin(Z * th) + 0.5 * np.cos(2 * Z * th),
        "sideband": 0.4 * np.sin((Z + 1) * th) + 0.3 * np.cos((2 * Z - 1) * th),
        "other": 0.25 * np.sin(5 * th) + 0.1 * np.cos(40 * th),
    }
    x = 1.3 + sum(parts.values())
    np.testing.assert_allclose(tsa_regular(x, FILT), parts["shaft"] + parts["mesh"], atol=1e-12)
    np.testing.assert_allclose(tsa_residual(x, FILT), parts["sideband"] + parts["other"], atol=1e-12)
    np.testing.assert_allclose(tsa_difference(x, FILT), parts["other"], atol=1e-12)


# --- indicators ------------------------------------------------------------------------


def test_difference_single_sinusoid_moments_and_energy_ratio():
    th = angle_grid()
    A, B = 2.0, 0.5
    x = A * np.sin(Z * th) + B * np.sin(5 * th)  # order 5: neither regular nor sideband
    d = tsa_difference(x, FILT)
    assert fm4(d) == pytest.approx(1.5, rel=1e-12)
    assert m6a(d) == pytest.approx(2.5, rel=1e-12)
    assert m8a(d) == pytest.approx(35 / 8, rel=1e-12)
    assert energy_ratio(d, tsa_regular(x, FILT)) == pytest.approx(B / A, rel=1e-12)


def test_moment_indicators_of_known_distributions():
    # samples spread evenly over a distribution (mid-point quantiles): the normalised moments
    # tend to those of the distribution, uniform on [-1, 1]: 9/5, 27/7, 9 (error O(1/N^2))
    # and Gaussian: 3, 15, 105 (approached from below as the tails fill in)
    N = 8192
    u = -1 + (2 * np.arange(N) + 1) / N
    assert fm4(u) == pytest.approx(9 / 5, abs=1e-6)
    assert m6a(u) == pytest.approx(27 / 7, abs=1e-6)
    assert m8a(u) == pytest.approx(9.0, abs=1e-5)
    from scipy.stats import norm

    g = norm.ppf((np.arange(N) + 0.5) / N)
    assert 2.99 < fm4(g) < 3.0
    assert 14.8 < m6a(g) < 15.0
    assert 100.0 < m8a(g) < 105.0


def test_kurtosis_of_two_tone_residual_and_na4_history():
    th = angle_grid()
    a = b = 1.0
    x = 3.0 * np.sin(Z * th) + a * np.sin((Z + 1) * th) + b * np.cos(5 * th)
    r = tsa_residual(x, FILT)
    # E(X + Y)^4 = 3/8 (a^4 + b^4) + 6 (a^2/2)(b^2/2), variance (a^2 + b^2)/2 -> 2.25
    assert na4(r) == pytest.approx(2.25, rel=1e-12)
    # history of two earlier records with half the amplitude: variance v/4 each
    hist = np.stack([0.5 * r, 0.5 * r])
    v = np.mean(r**2)
    expected = np.mean(r**4) / ((v + 2 * v / 4) / 3) ** 2
    assert na4(r, hist) == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ValueError, match="points"):
        na4(r, np.zeros((2, 10)))


def test_nb4_of_amplitude_modulated_mesh():
    th = angle_grid()
    A, mu = 2.0, 0.4
    x = A * (1 + mu * np.cos(th)) * np.sin(Z * th) + 0.8 * np.sin(3 * Z * th)  # 3Z outside band
    env = mesh_envelope(x, FILT)
    np.testing.assert_allclose(env, A * (1 + mu * np.cos(th)), atol=1e-12)
    assert nb4(env) == pytest.approx(1.5, rel=1e-12)  # kurtosis of the cosine envelope


def test_sideband_level_and_factor():
    th = angle_grid()
    A, s = 2.0, 0.3
    x = A * np.sin(Z * th) + s * np.sin((Z - 1) * th) + s * np.cos((Z + 1) * th)
    assert sideband_level(x, FILT) == pytest.approx(2 * s, rel=1e-12)
    ind = gear_condition_indicators(x, FILT)
    assert ind["gcm.tsa.sideband_level_factor"] == pytest.approx(2 * s / np.sqrt((A**2 + 2 * s**2) / 2), rel=1e-12)


def test_indicator_dict_keys_and_values():
    th = angle_grid()
    x = 2.0 * np.sin(Z * th) + 0.5 * np.sin(5 * th)
    ind = gear_condition_indicators(x, FILT)
    assert set(ind) == {
        "gcm.tsa.rms",
        "gcm.tsa.kurtosis",
        "gcm.tsa.crest_factor",
        "gcm.tsa.fm0",
        "gcm.tsa.sideband_level",
        "gcm.tsa.sideband_level_factor",
        "gcm.difference.fm4",
        "gcm.difference.m6a",
        "gcm.difference.m8a",
        "gcm.difference.er",
        "gcm.residual.na4",
        "gcm.envelope.nb4",
    }
    assert ind["gcm.tsa.rms"] == pytest.approx(np.sqrt((4.0 + 0.25) / 2), rel=1e-12)
    assert ind["gcm.difference.fm4"] == pytest.approx(1.5, rel=1e-12)
    assert ind["gcm.difference.er"] == pytest.approx(0.25, rel=1e-12)
    assert ind["gcm.residual.na4"] == pytest.approx(1.5, rel=1e-12)


@pytest.mark.parametrize("glitches", [(), (3.0,), (-2.5,), (3.0, 3.0)])
@pytest.mark.parametrize("train", ["wide", "one-sample", "one-sample, noisy"])
def test_glitch_samples_leave_every_pulse_detected(train, glitches):
    """A 0/1 V train of 20 pulses (half-revolution pulses, or the simulator's one-sample
    pulses on 0.1 % of the samples) with one or two samples far outside it: +3 V on a pulse,
    or -2.5 V on the baseline. None can add or hide a rising edge, so every true edge is
    found, within one sample."""
    f = 20.0
    theta = steady_angle(seconds=1.0, f_shaft=f, phase=-np.pi)  # low at t = 0: marks at (k + 1/2) / f
    true_edges = (np.arange(20) + 0.5) / f
    if train == "wide":
        tach = tach_from_angle(theta, 1) / 5.0
    else:
        tach = tacho_pulses(theta, 1)
        if train.endswith("noisy"):
            tach = tach + 0.05 * np.random.default_rng(4).standard_normal(tach.size)
    pulse_samples, baseline = np.flatnonzero(tach > 0.5), np.flatnonzero(tach < 0.5)
    for i, glitch in enumerate(glitches):
        on = pulse_samples if glitch > 0 else baseline
        tach[on[len(on) // 2 + i]] = glitch
    pulses = tacho_pulse_times(tach, FS)
    assert pulses.size == 20
    np.testing.assert_allclose(pulses, true_edges, atol=1.0 / FS)
