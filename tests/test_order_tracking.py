"""Tacholess order tracking (features.order_tracking) on signals whose shaft angle is known.

The accuracy bounds are closed forms, not numbers the code produced:

- noise: a line of amplitude A in white noise of standard deviation sigma, demodulated and
  low-passed (Butterworth order 4 forward and backward: power response (1 + (f/f_c)^8)^-2,
  noise bandwidth B = f_c (7/8) (pi/8) / sin(pi/8)), has a phase noise of
  sigma_psi = 2 sigma sqrt(B / f_s) / A rad rms; the shaft angle's is sigma_psi / O (order
  O = h Z), and the speed's (the phase's derivative over 2 pi O)
  sigma_f = 2 sigma sqrt(c3 f_c^3 / f_s) / (A O), c3 = (5/8) (pi/8) / sin(3 pi/8);
- speed fluctuation (the STFT resolution): the Hann-frame ridge follows the frame-averaged
  mesh frequency, which for f_0 (1 + d cos 2 pi f_m t) lags the truth by at most
  O f_0 d (1 - W(f_m T)), W(u) = sinc(u) / (1 - u^2); while that plus half an FFT bin stays
  under the demodulation cutoff f_c the phase step recovers it and the angle error is the
  noise's.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gearcm.features.order_tracking import OrderTrackingParams, ShaftAngleEstimate, ridge_path, track_shaft_angle
from gearcm.features.tsa import TSAParams, time_synchronous_average

FS = 5_000.0
F0 = 25.0  # nominal shaft speed, Hz
Z = 20  # teeth: mesh order 20, 500 Hz at the nominal speed
SECONDS = 4.0
T = np.arange(int(SECONDS * FS)) / FS
NOISE = 0.3


def gear(angle: np.ndarray, *, noise: float = NOISE, seed: int = 0, harmonics=((1, 1.0),), am: float = 0.3):
    """Mesh harmonics h Z of amplitude a, amplitude-modulated at shaft orders 1 and 2 (a
    gear's run-out: sidebands at h Z +- 1, 2), plus white noise."""
    modulation = 1 + am * np.cos(angle + 0.3) + 0.5 * am * np.cos(2 * angle + 1.0)
    x = sum(a * modulation * np.cos(h * Z * angle + h) for h, a in harmonics)
    return x + noise * np.random.default_rng(seed).standard_normal(angle.size)


def fm_angle(deviation: float, modulation: float) -> np.ndarray:
    """theta(t) = 2 pi f_0 t + (d f_0 / f_m) sin(2 pi f_m t): speed f_0 (1 + d cos 2 pi f_m t)."""
    return 2 * np.pi * F0 * T + deviation * F0 / modulation * np.sin(2 * np.pi * modulation * T)


def cutoff(params: OrderTrackingParams = OrderTrackingParams(), harmonic: int = 1) -> float:
    band = min(params.search_band, 0.9 / (2 * harmonic + 1))
    return params.lowpass_fraction * F0 * (1 - band)


def angle_noise(sigma: float, amplitude: float, order: int, f_c: float) -> float:
    bandwidth = f_c * (7 / 8) * (math.pi / 8) / math.sin(math.pi / 8)
    return 2 * sigma * math.sqrt(bandwidth / FS) / amplitude / order


def speed_noise(sigma: float, amplitude: float, order: int, f_c: float) -> float:
    c3 = (5 / 8) * (math.pi / 8) / math.sin(3 * math.pi / 8)
    return 2 * sigma * math.sqrt(c3 * f_c**3 / FS) / amplitude / order


def hann_ridge_gain(u: float) -> float:
    """W(u): the Hann window's normalised transform at u = f_m T (frame-averaging of a tone)."""
    return float(np.sinc(u) / (1 - u * u))


def centred_rms(error: np.ndarray) -> float:
    """rms after removing the mean: the angle's constant offset is unobservable."""
    return float(np.sqrt(np.mean((error - error.mean()) ** 2)))


# --------------------------------------------------------------------------- closed-form limits


def test_constant_speed_gives_a_linear_angle_within_the_noise_bound():
    speed = 1.03 * F0  # off nominal, inside the band
    truth = 2 * np.pi * speed * T
    est = track_shaft_angle(gear(truth), FS, F0, Z)
    f_c = cutoff()
    assert est.mesh_harmonic == 1
    sigma_theta = angle_noise(NOISE, 1.0, Z, f_c)
    assert 0.6 * sigma_theta < centred_rms(est.shaft_angle - truth) < 1.5 * sigma_theta
    sigma_f = speed_noise(NOISE, 1.0, Z, f_c)
    assert 0.6 * sigma_f < np.sqrt(np.mean((est.shaft_frequency - speed) ** 2)) < 1.5 * sigma_f
    # the mean speed is the angle's end over the record: its error is the ends' angle noise
    assert abs(est.mean_shaft_frequency - speed) < 4 * sigma_theta / (2 * np.pi * SECONDS)
    # linear: a straight-line fit leaves only the noise
    slope, offset = np.polyfit(T, est.shaft_angle, 1)
    assert abs(slope / (2 * np.pi) - speed) < 4 * sigma_theta / (2 * np.pi * SECONDS)
    assert centred_rms(est.shaft_angle - slope * T - offset) < 1.5 * sigma_theta


def interior(x: np.ndarray, params: OrderTrackingParams = OrderTrackingParams()) -> np.ndarray:
    """x without a frame (frame_revolutions nominal revolutions) at each end of the record."""
    frame = int(params.frame_revolutions / F0 * FS)
    return x[frame:-frame]


def test_noise_free_constant_speed_is_exact():
    truth = 2 * np.pi * 0.95 * F0 * T
    est = track_shaft_angle(gear(truth, noise=0.0), FS, F0, Z)
    error = est.shaft_angle - truth
    error = error - error.mean()
    assert np.max(np.abs(interior(error))) < 1e-3 / Z  # 1 mrad of mesh phase
    assert np.sqrt(np.mean(error**2)) < 2e-3 / Z  # the ends included
    assert np.max(np.abs(interior(est.shaft_frequency) / (0.95 * F0) - 1)) < 1e-5


@pytest.mark.parametrize("deviation", [0.01, 0.05, 0.10])
def test_speed_fluctuation_is_tracked_to_the_noise_bound(deviation):
    modulation = 1.0  # Hz
    params = OrderTrackingParams()
    frame = params.frame_revolutions / F0
    # the derived condition: the ridge's frame-averaging lag plus half a bin stays under f_c
    nfft = 1 << math.ceil(math.log2(params.zero_padding * round(frame * FS)))
    lag = Z * F0 * deviation * (1 - hann_ridge_gain(modulation * frame)) + 0.5 * FS / nfft
    assert lag < cutoff(params)
    truth = fm_angle(deviation, modulation)
    est = track_shaft_angle(gear(truth), FS, F0, Z, params)
    sigma_theta = angle_noise(NOISE, 1.0, Z, cutoff(params))
    assert centred_rms(est.shaft_angle - truth) < 1.5 * sigma_theta
    speed = F0 * (1 + deviation * np.cos(2 * np.pi * modulation * T))
    assert np.sqrt(np.mean((est.shaft_frequency - speed) ** 2)) < 2.0 * speed_noise(NOISE, 1.0, Z, cutoff(params))


def test_tsa_by_the_estimate_is_the_true_angle_tsa_rotated():
    """A phase jitter of epsilon rad rms on order O moves the TSA by about O epsilon
    relative: the TSA by the estimated angle, rotated by the mean angle offset, is the
    true-angle TSA to within that."""
    truth = fm_angle(0.05, 1.0)
    x = gear(truth, harmonics=((1, 1.0), (2, 0.4)))
    est = track_shaft_angle(x, FS, F0, Z)
    params = TSAParams(points_per_revolution=512)
    true_tsa = time_synchronous_average(x, FS, shaft_angle=truth, params=params).average
    est_tsa = time_synchronous_average(x, FS, shaft_angle=est.shaft_angle, params=params).average
    offset = float(np.mean(est.shaft_angle - truth))  # est = truth + offset: the TSA turns by -offset
    k = np.arange(true_tsa.size // 2 + 1)
    rotated = np.fft.irfft(np.fft.rfft(est_tsa) * np.exp(-1j * k * offset), true_tsa.size)
    epsilon = centred_rms(est.shaft_angle - truth)
    relative = np.linalg.norm(rotated - true_tsa) / np.linalg.norm(true_tsa)
    assert relative < 3 * 2 * Z * epsilon


def test_a_speed_change_too_fast_for_the_frames_is_refused_not_tracked_wrong():
    """16-revolution frames at a 10 % fluctuation at 2 Hz: the ridge lags by far more than
    the cutoff (the bound above fails), so the demodulation loses the line."""
    params = OrderTrackingParams(frame_revolutions=16.0, max_harmonic=1)
    frame = params.frame_revolutions / F0
    assert Z * F0 * 0.10 * (1 - hann_ridge_gain(2.0 * frame)) > cutoff(params)
    with pytest.raises(ValueError, match="lost the line|harmonic|ridge"):
        track_shaft_angle(gear(fm_angle(0.10, 2.0)), FS, F0, Z, params)


# --------------------------------------------------------------------------- wrong lines


def test_a_strong_other_shaft_line_next_to_the_band_is_not_followed():
    """A line 20 dB above the mesh, 5 % above the band: the ridge stays on the mesh line
    and the interior is at the noise bound (within 1 / f_c of the ends such a line leaks
    into the demodulated phase: the filter's end extension cannot continue it)."""
    truth = 2 * np.pi * 1.05 * F0 * T
    other = 10.0 * np.cos(2 * np.pi * 1.2 * Z * F0 * T)
    est = track_shaft_angle(gear(truth) + other, FS, F0, Z)
    assert est.mesh_harmonic == 1
    error = est.shaft_angle - truth
    assert centred_rms(interior(error)) < 1.5 * angle_noise(NOISE, 1.0, Z, cutoff())


def test_a_stronger_line_inside_one_band_is_outvoted_by_the_other_harmonics():
    truth = fm_angle(0.05, 1.0)
    x = gear(truth, harmonics=((1, 1.0), (2, 1.0), (3, 1.0)))
    x = x + 3.0 * np.cos(2 * np.pi * 1.08 * Z * F0 * T)  # a constant line in harmonic 1's band
    est = track_shaft_angle(x, FS, F0, Z)
    assert est.mesh_harmonic in (2, 3)
    assert centred_rms(est.shaft_angle - truth) < 2 * angle_noise(NOISE, 1.0, Z * est.mesh_harmonic, cutoff())


def test_a_line_of_another_source_alone_is_refused_when_sidebands_are_required():
    truth = fm_angle(0.05, 1.0)
    x = gear(truth) + 3.0 * np.cos(2 * np.pi * 1.08 * Z * F0 * T)
    params = OrderTrackingParams(max_harmonic=1, require_sidebands=True)
    with pytest.raises(ValueError, match="sideband"):
        track_shaft_angle(x, FS, F0, Z, params)
    # the gear itself passes the same check: its run-out sidebands sit at whole orders
    est = track_shaft_angle(gear(truth), FS, F0, Z, params)
    assert centred_rms(est.shaft_angle - truth) < 1.5 * angle_noise(NOISE, 1.0, Z, cutoff())


def test_a_sideband_stronger_than_the_mesh_line_is_refused():
    truth = 2 * np.pi * F0 * T
    x = (
        np.cos(Z * truth)
        + 2.0 * np.cos((Z + 1) * truth)
        + 0.5 * np.cos((Z - 1) * truth)
        + 0.3 * np.cos((Z + 2) * truth)
    )
    x = x + NOISE * np.random.default_rng(1).standard_normal(T.size)
    with pytest.raises(ValueError, match=f"order {Z + 1}, not {Z}"):
        track_shaft_angle(x, FS, F0, Z, OrderTrackingParams(max_harmonic=1))


@pytest.mark.parametrize("teeth", [Z - 1, Z + 1])
def test_a_wrong_tooth_count_is_refused(teeth):
    x = gear(fm_angle(0.05, 1.0))
    with pytest.raises(ValueError, match=f"order {Z}, not {teeth}"):
        track_shaft_angle(x, FS, F0, teeth)


def test_noise_alone_has_no_clear_ridge():
    x = np.random.default_rng(3).standard_normal(T.size)
    with pytest.raises(ValueError, match="no clear mesh-harmonic ridge"):
        track_shaft_angle(x, FS, F0, Z)


def test_two_harmonics_that_disagree_equally_are_refused():
    """Harmonic 1 at 25 Hz shaft speed and a line as strong in harmonic 2's band that means
    27 Hz: no majority, no clear winner."""
    x = np.cos(2 * np.pi * Z * F0 * T) + np.cos(2 * np.pi * 2 * Z * 27.0 * T)
    x = x + NOISE * np.random.default_rng(4).standard_normal(T.size)
    with pytest.raises(ValueError, match="disagree"):
        track_shaft_angle(x, FS, F0, Z, OrderTrackingParams(max_harmonic=2))
    # told which harmonic to follow, it follows it
    est = track_shaft_angle(x, FS, F0, Z, OrderTrackingParams(mesh_harmonic=1))
    assert abs(est.mean_shaft_frequency - F0) < 1e-3


def test_a_speed_outside_the_band_is_refused():
    x = gear(2 * np.pi * 1.25 * F0 * T)  # 25 % fast: the line is outside the +-15 % band
    with pytest.raises(ValueError):
        track_shaft_angle(x, FS, F0, Z, OrderTrackingParams(max_harmonic=1))


# --------------------------------------------------------------------------- shapes, units, arguments


def test_shapes_units_and_conventions():
    truth = 2 * np.pi * 0.97 * F0 * T + 1.234  # the true angle's offset is not observable
    x = gear(truth)
    est = track_shaft_angle(x, FS, F0, Z)
    assert isinstance(est, ShaftAngleEstimate)
    assert est.shaft_angle.shape == est.shaft_frequency.shape == x.shape
    assert est.shaft_angle[0] == 0.0 and np.all(np.diff(est.shaft_angle) > 0)
    assert est.mean_shaft_frequency == pytest.approx(est.shaft_angle[-1] / (2 * np.pi * (x.size - 1) / FS))
    assert est.mean_shaft_frequency == pytest.approx(0.97 * F0, rel=1e-4)  # Hz, not rad/s
    assert isinstance(est.mesh_harmonic, int) and est.ridge_strength_db > 10.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        est.mesh_harmonic = 2  # type: ignore[misc]
    # the signal's unit does not matter
    scaled = track_shaft_angle(1e3 * x, FS, F0, Z)
    np.testing.assert_allclose(scaled.shaft_angle, est.shaft_angle, rtol=0, atol=1e-9)


def test_a_chosen_harmonic_is_tracked():
    truth = fm_angle(0.05, 1.0)
    x = gear(truth, harmonics=((1, 1.0), (2, 0.5)))
    est = track_shaft_angle(x, FS, F0, Z, OrderTrackingParams(mesh_harmonic=2))
    assert est.mesh_harmonic == 2
    assert centred_rms(est.shaft_angle - truth) < 1.5 * angle_noise(NOISE, 0.5, 2 * Z, cutoff(harmonic=2))


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.zeros((2, 100)), FS, F0, Z), "one-dimensional"),
        ((np.array([1.0]), FS, F0, Z), "one-dimensional"),
        ((np.r_[np.zeros(10_000), np.nan], FS, F0, Z), "NaN"),
        ((np.zeros(20_000), 0.0, F0, Z), "sample_rate"),
        ((np.zeros(20_000), FS, -1.0, Z), "nominal_shaft_frequency"),
        ((np.zeros(20_000), FS, float("nan"), Z), "nominal_shaft_frequency"),
        ((np.zeros(20_000), FS, F0, 0), "teeth"),
        ((np.zeros(20_000), FS, F0, 20.5), "teeth"),
        ((np.zeros(20_000), FS, F0, True), "teeth"),
        ((np.zeros(500), FS, F0, Z), "shorter than one frame"),
        ((np.zeros(20_000), FS, F0, 150), "Nyquist"),
    ],
)
def test_bad_arguments(args, match):
    with pytest.raises(ValueError, match=match):
        track_shaft_angle(*args)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("mesh_harmonic", 0),
        ("mesh_harmonic", 1.5),
        ("max_harmonic", 0),
        ("search_band", 0.0),
        ("search_band", 1.0),
        ("frame_revolutions", 1.0),
        ("min_ridge_strength_db", -1.0),
        ("hop_fraction", 0.0),
        ("hop_fraction", 1.5),
        ("zero_padding", 0),
        ("jump_penalty_db", float("nan")),
        ("lowpass_fraction", 1.0),
        ("demodulation_passes", 0),
        ("max_edge_fraction", -0.1),
        ("min_line_fraction", 1.0),
        ("order_check_db", -3.0),
        ("require_sidebands", "yes"),
    ],
)
def test_bad_params_name_their_field(field, value):
    with pytest.raises(ValueError, match=field):
        OrderTrackingParams(**{field: value})


def test_a_harmonic_above_nyquist_is_refused_by_name():
    with pytest.raises(ValueError, match="mesh harmonic 5 .* Nyquist"):
        track_shaft_angle(np.zeros(20_000), FS, F0, Z, OrderTrackingParams(mesh_harmonic=5))


# --------------------------------------------------------------------------- the ridge tracker


def _best_path_value(score: np.ndarray, penalty: float) -> float:
    """max over paths of sum score - penalty sum jumps^2, by the O(bins^2) recursion."""
    acc = score[0].copy()
    jumps = (np.arange(score.shape[1])[:, None] - np.arange(score.shape[1])[None, :]) ** 2
    for row in score[1:]:
        acc = np.max(acc[None, :] - penalty * jumps, axis=1) + row
    return float(acc.max())


@pytest.mark.parametrize("penalty", [0.0, 0.05, 1.0, 20.0])
def test_ridge_path_is_the_optimal_path(penalty):
    rng = np.random.default_rng(int(penalty * 100))
    for _ in range(20):
        score = 10 * rng.standard_normal((rng.integers(1, 25), rng.integers(1, 30)))
        path = ridge_path(score, penalty)
        value = score[np.arange(path.size), path].sum() - penalty * np.sum(np.diff(path) ** 2)
        assert value == pytest.approx(_best_path_value(score, penalty), abs=1e-9)


def test_ridge_path_arguments():
    with pytest.raises(ValueError, match="frames, bins"):
        ridge_path(np.zeros(5), 1.0)
    with pytest.raises(ValueError, match="finite"):
        ridge_path(np.array([[0.0, np.inf]]), 1.0)
    with pytest.raises(ValueError, match="jump_penalty"):
        ridge_path(np.zeros((3, 3)), -1.0)


def test_a_harmonic_whose_line_fades_gives_way_to_another_harmonic_of_the_same_shaft():
    """Harmonic 2 is the strongest but vanishes for 0.2 s (as a line does at a structural
    anti-resonance): tracked on its own it is refused; left to choose, the tracker falls back to
    harmonic 1, which agrees in speed, and meets that harmonic's noise bound."""
    truth = fm_angle(0.05, 1.0)
    fade = np.where((T > 1.9) & (T < 2.1), 0.0, 1.0)
    x = gear(truth) + fade * gear(truth, noise=0.0, harmonics=((2, 3.0),))
    with pytest.raises(ValueError, match="drops to"):
        track_shaft_angle(x, FS, F0, Z, OrderTrackingParams(mesh_harmonic=2))
    est = track_shaft_angle(x, FS, F0, Z)
    assert est.mesh_harmonic == 1
    assert centred_rms(interior(est.shaft_angle - truth)) < 1.5 * angle_noise(NOISE, 1.0, Z, cutoff())
