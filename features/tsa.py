"""Time-synchronous averaging (TSA) by angular resampling, and its order-domain filters.

Shaft angle
-----------
The angle theta(t) (rad, unwrapped, increasing) comes either from the caller or from a
tachometer pulse train with ``pulses_per_rev`` pulses per revolution: pulse p (p = 0, 1, ...)
is at angle 2 pi p / pulses_per_rev, so angle 0 is the first pulse; between pulses theta(t)
is interpolated by a shape-preserving cubic (PCHIP, default) or linearly (constant speed per
pulse interval), and extended linearly beyond the first and last pulse.

TSA
---
Revolution r spans theta in [theta_0 + 2 pi r, theta_0 + 2 pi (r + 1)) with theta_0 the first
multiple of 2 pi reached by the record (so the averaged angle grid is the same for every
record). Each whole revolution is resampled at N equal angle steps,
theta_j = 2 pi j / N (j = 0..N-1): the sample instants are found by inverting theta(t), the
signal is evaluated there by a cubic spline through the samples (or linearly), and the R
revolutions are averaged (MATLAB ``tsa``; McFadden 1987)::

    tsa[j] = (1/R) sum_{r=0}^{R-1} x(t_r,j),   theta(t_r,j) = theta_0 + 2 pi (r + j/N)

N defaults to the next power of two at or above the most samples any revolution spans, so
the resampling never decimates. Components locked to the shaft angle (whole shaft orders:
shaft and mesh harmonics, sidebands, once-per-revolution transients) are kept; asynchronous
components average out as 1/sqrt(R) (noise) or exactly (a half-order tone over an even R).

Order-domain filters (MATLAB ``tsaregular`` / ``tsadifference`` / ``tsaresidual``;
Lebold et al. 2000)
--------------------------------------------------------------------------------
The TSA holds exactly one revolution, so rfft bin k of the TSA is shaft order k. With Z teeth
(mesh order Z), :class:`OrderFilter` defines

- regular orders: shaft orders 1..shaft_harmonics and mesh harmonics h Z, h = 1..H
  (H = mesh_harmonics, default all up to the Nyquist order N/2);
- sideband orders: h Z +- k, k = 1..sidebands (first-order sidebands by default), h = 1..H.

regular = the regular orders only; residual = TSA - mean - regular; difference = residual
minus the sideband orders. All three have zero mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator

__all__ = [
    "tacho_pulse_times",
    "shaft_frequency_from_pulses",
    "shaft_angle_from_pulses",
    "TSAParams",
    "TSAResult",
    "angular_resample",
    "time_synchronous_average",
    "OrderFilter",
    "order_spectrum",
    "order_amplitudes",
    "regular_orders",
    "sideband_orders",
    "tsa_regular",
    "tsa_residual",
    "tsa_difference",
]

TWO_PI = 2.0 * np.pi
#: Fewest samples outside the percentile band that make a pulse level of their own
#: (:func:`tacho_pulse_times`): up to this many minus one glitch samples are ignored.
_MIN_SPARSE_PULSE_SAMPLES = 3


def tacho_pulse_times(
    tacho: np.ndarray,
    sample_rate: float,
    *,
    threshold: float | None = None,
    hysteresis: float = 0.1,
) -> np.ndarray:
    """Rising-edge times (s) of a tachometer pulse train.

    tacho: (n,) samples (V or any unit); sample_rate in Hz. An edge is a rise through
    ``threshold`` (default: midway between a low level L and a high level H) after the
    signal has been below threshold - h, counted when it reaches threshold + h (Schmitt
    trigger, h = hysteresis x (H - L)). L and H are the 1st and 99th percentiles p1, p99,
    which a few glitch samples cannot move. Pulses on fewer than about 1 % of the samples
    (the simulator's one-sample pulses) lie outside [p1, p99]; when three or more samples
    lie beyond p99 + (p99 - p1) / 2 and their median beyond p99 + (p99 - p1), that median is
    H (likewise below p1 for L): a level most of the outlying samples share, which one or two
    glitch samples do not set. The time is interpolated linearly between the two samples
    around the threshold crossing: t = (j + (thr - x_j) / (x_{j+1} - x_j)) / fs.
    """
    x = np.asarray(tacho, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise ValueError(f"tacho must be one-dimensional with >= 2 samples, got {x.shape}")
    lo_p, hi_p = (float(v) for v in np.percentile(x, [1.0, 99.0]))
    band = hi_p - lo_p
    # Sparse pulses: the percentiles see only the baseline. A level counts when several
    # samples sit well outside the band (a glitch is one sample; a train has many pulses).
    above = x[x > hi_p + 0.5 * band]
    if above.size >= _MIN_SPARSE_PULSE_SAMPLES and (level := float(np.median(above))) > hi_p + band:
        hi_p = level
    below = x[x < lo_p - 0.5 * band]
    if below.size >= _MIN_SPARSE_PULSE_SAMPLES and (level := float(np.median(below))) < lo_p - band:
        lo_p = level
    span = hi_p - lo_p
    if not span > 0:
        return np.zeros(0)
    thr = 0.5 * (lo_p + hi_p) if threshold is None else float(threshold)
    h = hysteresis * span
    n = x.size
    idx = np.arange(n)
    state = np.full(n, -1)
    state[x >= thr + h] = 1
    state[x <= thr - h] = 0
    last = np.where(state >= 0, idx, 0)
    np.maximum.accumulate(last, out=last)
    filled = state[last]
    rising = np.nonzero((filled[1:] == 1) & (filled[:-1] == 0))[0] + 1
    below = np.where(x < thr, idx, -1)
    np.maximum.accumulate(below, out=below)
    j = below[rising]
    j = j[j >= 0]
    frac = (thr - x[j]) / (x[j + 1] - x[j])
    return (j + frac) / sample_rate


def shaft_frequency_from_pulses(pulse_times: np.ndarray, pulses_per_rev: int) -> float:
    """Mean shaft frequency (Hz): least-squares slope of pulse number against pulse time
    (s), divided by ``pulses_per_rev``. Needs at least two pulses."""
    t = np.asarray(pulse_times, dtype=float)
    if t.size < 2:
        raise ValueError("need at least two pulses to measure a speed")
    p = np.arange(t.size, dtype=float)
    tc = t - t.mean()
    slope = np.dot(tc, p - p.mean()) / np.dot(tc, tc)
    return float(slope / pulses_per_rev)


def shaft_angle_from_pulses(
    pulse_times: np.ndarray,
    n_samples: int,
    sample_rate: float,
    pulses_per_rev: int,
    *,
    interpolation: str = "pchip",
) -> np.ndarray:
    """Unwrapped shaft angle (rad) at each of ``n_samples`` samples (t_k = k / fs).

    Pulse p is at angle 2 pi p / pulses_per_rev; "pchip" (default) or "linear" between
    pulses; linear extension with the end slopes outside the pulses. (n_samples,) float.
    """
    tp = np.asarray(pulse_times, dtype=float)
    if tp.size < 2 or np.any(np.diff(tp) <= 0):
        raise ValueError("need at least two strictly increasing pulse times")
    theta_p = TWO_PI * np.arange(tp.size) / pulses_per_rev
    t = np.arange(int(n_samples)) / sample_rate
    if interpolation == "pchip":
        theta = PchipInterpolator(tp, theta_p, extrapolate=False)(t)
    elif interpolation == "linear":
        theta = np.interp(t, tp, theta_p, left=np.nan, right=np.nan)
    else:
        raise ValueError(f"interpolation must be 'pchip' or 'linear', got {interpolation!r}")
    before, after = t < tp[0], t > tp[-1]
    theta[before] = theta_p[0] + (t[before] - tp[0]) * (theta_p[1] - theta_p[0]) / (tp[1] - tp[0])
    theta[after] = theta_p[-1] + (t[after] - tp[-1]) * (theta_p[-1] - theta_p[-2]) / (tp[-1] - tp[-2])
    return theta


@dataclass(frozen=True)
class TSAParams:
    """points_per_revolution: N angle samples per revolution (None: the next power of two at
    or above the most samples per revolution). interpolation of the signal at the resampled
    instants: "cubic" (cubic spline, default) or "linear"."""

    points_per_revolution: int | None = None
    interpolation: str = "cubic"

    def __post_init__(self) -> None:
        if self.points_per_revolution is not None and self.points_per_revolution < 4:
            raise ValueError("points_per_revolution must be >= 4")
        if self.interpolation not in ("cubic", "linear"):
            raise ValueError(f"interpolation must be 'cubic' or 'linear', got {self.interpolation!r}")


@dataclass(frozen=True)
class TSAResult:
    """average: (N,) TSA; revolutions: (R, N) angular-resampled revolutions;
    angle: (N,) angle grid 2 pi j / N (rad); samples_per_revolution: (R,) samples each
    revolution spanned (its duration times fs)."""

    average: np.ndarray
    revolutions: np.ndarray
    angle: np.ndarray
    samples_per_revolution: np.ndarray

    @property
    def n_revolutions(self) -> int:
        return int(self.revolutions.shape[0])


def _next_pow2(value: float) -> int:
    return int(2 ** int(np.ceil(np.log2(max(value, 4.0)))))


def _resample(x, sample_rate, theta, points, interpolation):
    if theta.shape != x.shape:
        raise ValueError(f"shaft_angle shape {theta.shape} differs from signal shape {x.shape}")
    if not np.all(np.diff(theta) > 0):
        raise ValueError("shaft_angle must be strictly increasing (unwrapped, forward rotation)")
    start = TWO_PI * np.ceil(theta[0] / TWO_PI - 1e-12)
    R = int(np.floor((theta[-1] - start) / TWO_PI + 1e-12))
    if R < 1:
        raise ValueError("the record holds no whole shaft revolution")
    t = np.arange(x.size, dtype=float)  # time in samples
    edges = np.interp(start + TWO_PI * np.arange(R + 1), theta, t)
    per_rev = np.diff(edges)
    N = points if points is not None else _next_pow2(np.max(per_rev))
    target = start + TWO_PI * (np.arange(R)[:, None] + np.arange(N)[None, :] / N)
    when = np.interp(target.ravel(), theta, t)
    if interpolation == "cubic":
        values = CubicSpline(t, x)(when)
    else:
        values = np.interp(when, t, x)
    return values.reshape(R, N), per_rev


def angular_resample(
    signal: np.ndarray,
    sample_rate: float,
    shaft_angle: np.ndarray,
    points_per_revolution: int | None = None,
    *,
    interpolation: str = "cubic",
) -> np.ndarray:
    """Whole revolutions of ``signal`` resampled at N equal angle steps: (R, N).

    signal, shaft_angle: (n,) with the angle in rad (unwrapped); sample_rate in Hz.
    """
    x = np.asarray(signal, dtype=float)
    theta = np.asarray(shaft_angle, dtype=float)
    return _resample(x, sample_rate, theta, points_per_revolution, interpolation)[0]


def time_synchronous_average(
    signal: np.ndarray,
    sample_rate: float,
    *,
    shaft_angle: np.ndarray | None = None,
    pulse_times: np.ndarray | None = None,
    pulses_per_rev: int = 1,
    params: TSAParams = TSAParams(),
) -> TSAResult:
    """TSA of ``signal`` (n,) sampled at ``sample_rate`` Hz (module docstring).

    Give either ``shaft_angle`` (n,) in rad, or ``pulse_times`` (s) of a tachometer with
    ``pulses_per_rev`` pulses per revolution (see :func:`tacho_pulse_times`).
    """
    x = np.asarray(signal, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"signal must be one-dimensional, got shape {x.shape}")
    if (shaft_angle is None) == (pulse_times is None):
        raise ValueError("give exactly one of shaft_angle and pulse_times")
    if pulse_times is not None:
        theta = shaft_angle_from_pulses(pulse_times, x.size, sample_rate, pulses_per_rev)
    else:
        theta = np.asarray(shaft_angle, dtype=float)
    revs, per_rev = _resample(x, sample_rate, theta, params.points_per_revolution, params.interpolation)
    N = revs.shape[1]
    return TSAResult(
        average=revs.mean(axis=0),
        revolutions=revs,
        angle=TWO_PI * np.arange(N) / N,
        samples_per_revolution=per_rev,
    )


@dataclass(frozen=True)
class OrderFilter:
    """Orders of the regular / difference / residual signals (module docstring).

    teeth: Z, teeth of the monitored gear on the averaged shaft (mesh order Z).
    shaft_harmonics: shaft orders 1..K kept in the regular signal.
    mesh_harmonics: mesh harmonics h = 1..H (None: all up to the Nyquist order).
    sidebands: sideband orders h Z +- 1..sidebands removed for the difference signal.
    """

    teeth: int
    shaft_harmonics: int = 2
    mesh_harmonics: int | None = None
    sidebands: int = 1

    def __post_init__(self) -> None:
        if int(self.teeth) != self.teeth or self.teeth < 1:
            raise ValueError(f"teeth must be a positive integer, got {self.teeth!r}")
        if self.shaft_harmonics < 0 or self.sidebands < 0:
            raise ValueError("shaft_harmonics and sidebands must be >= 0")
        if self.mesh_harmonics is not None and self.mesh_harmonics < 1:
            raise ValueError("mesh_harmonics must be >= 1 or None")


def order_spectrum(tsa: np.ndarray) -> np.ndarray:
    """rfft of a one-revolution TSA (N,): complex (N//2 + 1,), bin k = shaft order k."""
    return np.fft.rfft(np.asarray(tsa, dtype=float))


def order_amplitudes(tsa: np.ndarray) -> np.ndarray:
    """Amplitude of each shaft order in a TSA (N,): (N//2 + 1,) in the signal's unit.

    A_k = 2 |X_k| / N (a whole number of cycles per revolution, so a tone
    a cos(k theta + phi) reads a exactly); A_0 = |X_0| / N (the mean) and, for even N,
    A_{N/2} = |X_{N/2}| / N.
    """
    x = np.asarray(tsa, dtype=float)
    N = x.size
    amp = 2.0 * np.abs(np.fft.rfft(x)) / N
    amp[0] /= 2.0
    if N % 2 == 0:
        amp[-1] /= 2.0
    return amp


def _mesh_harmonics(N: int, filt: OrderFilter) -> np.ndarray:
    top = N // 2
    H = top // filt.teeth if filt.mesh_harmonics is None else filt.mesh_harmonics
    h = np.arange(1, H + 1) * filt.teeth
    return h[h <= top]


def regular_orders(N: int, filt: OrderFilter) -> np.ndarray:
    """Sorted shaft orders of the regular signal of an N-point TSA."""
    shaft = np.arange(1, filt.shaft_harmonics + 1)
    orders = np.union1d(shaft, _mesh_harmonics(N, filt))
    return orders[(orders >= 1) & (orders <= N // 2)].astype(int)


def sideband_orders(N: int, filt: OrderFilter) -> np.ndarray:
    """Sorted sideband orders h Z +- 1..sidebands (h as in the regular signal), excluding
    regular orders and orders outside 1..N/2."""
    mesh = _mesh_harmonics(N, filt)
    k = np.arange(1, filt.sidebands + 1)
    sb = np.union1d((mesh[:, None] - k[None, :]).ravel(), (mesh[:, None] + k[None, :]).ravel())
    sb = np.setdiff1d(sb, regular_orders(N, filt))
    return sb[(sb >= 1) & (sb <= N // 2)].astype(int)


def _keep(tsa: np.ndarray, orders: np.ndarray) -> np.ndarray:
    x = np.asarray(tsa, dtype=float)
    X = np.fft.rfft(x)
    Y = np.zeros_like(X)
    Y[orders] = X[orders]
    return np.fft.irfft(Y, x.size)


def tsa_regular(tsa: np.ndarray, filt: OrderFilter) -> np.ndarray:
    """Regular signal (N,): the TSA's shaft harmonics 1..K and mesh harmonics only."""
    x = np.asarray(tsa, dtype=float)
    return _keep(x, regular_orders(x.size, filt))


def tsa_residual(tsa: np.ndarray, filt: OrderFilter) -> np.ndarray:
    """Residual signal (N,): TSA minus its mean and its regular signal."""
    x = np.asarray(tsa, dtype=float)
    return x - x.mean() - tsa_regular(x, filt)


def tsa_difference(tsa: np.ndarray, filt: OrderFilter) -> np.ndarray:
    """Difference signal (N,): residual minus the sideband orders h Z +- 1..sidebands."""
    x = np.asarray(tsa, dtype=float)
    return tsa_residual(x, filt) - _keep(x, sideband_orders(x.size, filt))
