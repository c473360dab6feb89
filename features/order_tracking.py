"""Tacholess order tracking: the shaft angle from a gear mesh harmonic (no tachometer).

The two-step method of Urbanek, Barszcz & Antoni (2013, "A two-step procedure for
estimation of instantaneous rotational speed with large fluctuations", MSSP 38) with a
penalised ridge tracker as MATLAB's ``rpmtrack`` / ``tfridge``. With nominal shaft speed
f_0 (Hz), Z teeth on the shaft and mesh harmonic h, the mesh line sits at shaft order
O = h Z, at the frequency O f(t) for the instantaneous shaft speed f(t):

1. **Ridge.** Short-time Fourier transform with Hann frames of T = K / f_0 seconds
   (K = ``frame_revolutions``), hop ``hop_fraction`` T, FFT length ``zero_padding`` times
   the frame (next power of two); the record is padded with half a frame of zeros at each
   end so that the frames reach its ends, and a frame's time is the centroid of its squared
   window over the samples it holds. In the band O f_0 (1 +- b_h) the power in dB P[m, k]
   (frame m, bin k) is searched for the path k_m that maximises (Viterbi, dynamic
   programming; :func:`ridge_path`)::

       sum_m P[m, k_m] - lambda sum_m ((k_m - k_{m-1}) df T)^2

   with df the bin width (Hz) and lambda = ``jump_penalty_db``: a jump of one frequency
   resolution 1 / T between consecutive frames costs lambda dB. The ridge frequency is
   refined by a parabola through the dB values of the bin and its neighbours, interpolated
   linearly between the frame times (a least-squares line beyond the first and last) and
   low-passed at f_c / 2 (below). The band half-width b_h = min(b, 0.9 / (2 h + 1))
   (b = ``search_band``) keeps the neighbouring mesh harmonics (h +- 1) Z f out of the band
   for any speed inside it.
2. **Phase.** With the ridge phase phi_r(t) = 2 pi int_0^t f_r dt', the signal is
   demodulated, z(t) = x(t) exp(-i phi_r(t)), and low-passed (Butterworth, order 4,
   forward and backward: zero phase) at f_c = ``lowpass_fraction`` f_0 (1 - b_h), below the
   first shaft-order sideband of the mesh line (so a gear's shaft-rate transmission error
   is not part of the estimate). The mesh phase is phi(t) = phi_r(t) + unwrap(arg z_lp(t));
   ``demodulation_passes`` > 1 repeats the step with phi in place of phi_r (the second pass
   recovers what the filter's edge took from a large first-pass residual).
3. **Angle and speed.** theta(t) = (phi(t) - phi(0)) / O, f(t) = phi'(t) / (2 pi O)
   (central differences). :func:`gearcm.features.tsa.time_synchronous_average` takes the
   angle (``shaft_angle=``) and resamples to uniform angle.

The angle is exact up to the constant phi(0) / O, which is unobservable: angle 0 at
sample 0 is the convention (a constant shift only rotates the TSA).

Guards (a ``ValueError`` says what was found):

- **clear ridge**: the ridge strength, the median over frames of P[m, k_m] minus the band's
  median power in that frame (dB), must reach ``min_ridge_strength_db`` (10 dB: the
  Viterbi path through white noise alone reaches 6-7 dB);
- **inside the band**: the mean tracked speed must lie inside f_0 (1 +- b_h) and the ridge
  must not sit within one resolution 1 / T of the band's edges in more than
  ``max_edge_fraction`` of the frames (the speed leaves the band, or a stronger line outside
  it leaks in);
- **consistent harmonics** (``mesh_harmonic`` None): two clear ridges agree when their
  shaft speeds f_r,h / (h Z) differ by at most two frequency resolutions
  2 / (T Z min(h, h')) (median over frames; a line one shaft order away is K resolutions
  away). The strongest ridge of the largest agreeing group is tracked; when a disagreeing
  group is as large and within ``min_ridge_strength_db`` of it in strength, the estimate
  is refused (two sources, no majority);
- **line kept**: the demodulated line's amplitude |z_lp| must stay above
  ``min_line_fraction`` of its median everywhere (a drop is where the ridge lost the line:
  a cycle slip of the phase);
- **shaft orders 1..3** (``order_check_db``): the mesh line's baseband (demodulated by phi,
  low-passed at 3.5 shaft orders) is resampled to the estimated angle; its lines at
  k = +-1..3 shaft orders from the tracked line (sidebands) sit at whole orders if the
  tracked line is order O. Had the tracker followed the line of order O + j (a sideband, a
  neighbour, or a wrong ``teeth``), the gear's lines would sit at k O / (O + j) instead. A
  line "stands out" when its power is ``order_check_db`` above the largest power within
  +-0.5 order outside its main lobe (so a smeared component or a comb does not); if, for
  some j = +-1..3, at least two lines and more than at the whole orders stand out at
  k O / (O + j), the estimate is refused. Without sidebands (a pure tone) the check cannot
  decide and passes, unless ``require_sidebands``. The offsets must be resolvable:
  |k j / (O + j)| >= 2.5 / R orders for R revolutions.

Validity (the STFT resolution): the Hann-frame ridge follows the frame-averaged mesh
frequency; for a speed fluctuation f_0 (1 + d cos 2 pi f_m t) its lag is at most
O f_0 d (1 - W(f_m T)), W(u) = sinc(u) / (1 - u^2) the Hann window's transform, and the
demodulation recovers it while that lag plus half an FFT bin stays below f_c. Speed
components faster than f_c are low-passed away. The accuracy is then set by the noise: a
line of amplitude A in white noise of standard deviation sigma gives an angle error of
2 sigma sqrt(B / f_s) / (A O) rad rms, B = 0.898 f_c the filter's noise bandwidth. Within
about 1 / f_c of the record's ends a line much stronger than the mesh line a few shaft
orders from it leaks into the phase (the filter's end extension continues the mesh line,
not it). What the method cannot remove is physics: the vibration's phase at the mesh
harmonic is O theta plus the phase of the gear pair's dynamics and of the transmission
path at that frequency, which changes with the speed. See docs/order-tracking.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal
from numba import njit
from numpy.lib.stride_tricks import sliding_window_view

from gearcm.checks import in_interval, integer, non_negative, positive

__all__ = ["OrderTrackingParams", "ShaftAngleEstimate", "track_shaft_angle", "ridge_path"]

TWO_PI = 2.0 * np.pi
#: Sideband offsets (shaft orders) of the order-consistency check.
_CHECK_ORDERS = (1, 2, 3)
#: STFT frames are transformed in blocks of at most this many FFT points (64 MiB complex).
_STFT_BLOCK = 1 << 22
#: Two harmonics' ridges agree when their shaft speeds differ by at most this many frequency
#: resolutions 1 / (T Z h) (median over frames); a line one shaft order away is K of them.
_AGREE = 2.0
#: The STFT power is floored this far below its maximum over the bands searched (a
#: spectrogram's dynamic range): float round-off and far Hann side lobes of a noiseless
#: record must not make an empty band's ridge "clear".
_DYNAMIC_RANGE_DB = 120.0
#: Whole revolutions of the check's angle resampling: the main lobe of a Hann window over R
#: revolutions is +-2 / R orders; predicted lines closer than this to a whole order are left out.
_RESOLVE = 2.5


@dataclass(frozen=True)
class OrderTrackingParams:
    """Settings of :func:`track_shaft_angle` (module docstring for the method).

    Parameters
    ----------
    mesh_harmonic : int or None
        Mesh harmonic h tracked (shaft order h Z); None: the strongest ridge of
        h = 1..max_harmonic below the Nyquist frequency.
    max_harmonic : int
        Harmonics searched when ``mesh_harmonic`` is None.
    search_band : float
        b: +- fraction of the nominal speed searched (the band of harmonic h is
        h Z f_0 (1 +- b_h), b_h = min(b, 0.9 / (2 h + 1))).
    frame_revolutions : float
        K: STFT frame length in nominal shaft revolutions (>= 2, so that the Hann main lobe,
        +- 2 / T, does not reach the first sideband at f_0).
    min_ridge_strength_db : float
        Least ridge strength (dB above the band's median) accepted.
    hop_fraction : float
        STFT hop as a fraction of the frame, in (0, 1].
    zero_padding : int
        FFT length over frame length (rounded up to a power of two), >= 1.
    jump_penalty_db : float
        lambda: cost in dB of a ridge jump of one frequency resolution (1 / T) between
        frames, growing with the jump squared; 0 is a per-frame maximum.
    lowpass_fraction : float
        f_c / (f_0 (1 - b_h)): the demodulation low-pass, in (0, 1).
    demodulation_passes : int
        Phase demodulations, >= 1 (the second with the first's phase as reference).
    max_edge_fraction : float
        Largest fraction of frames whose ridge may sit within 1 / T of the band's edges.
    min_line_fraction : float
        Least amplitude of the demodulated, low-passed mesh line over its median, anywhere
        in the record (below it the tracker lost the line there: a cycle slip).
    order_check_db : float or None
        Margin (dB) of the shaft-order check; None skips it.
    require_sidebands : bool
        Also refuse when the check cannot confirm the estimate: no sidebands at whole orders
        +-1..3 stand ``order_check_db`` above the floor (a line of another source, say), or
        the record is too short to check. Off by default: an ideal healthy gear's mesh has
        no sidebands.
    """

    mesh_harmonic: int | None = None
    max_harmonic: int = 3
    search_band: float = 0.15
    frame_revolutions: float = 4.0
    min_ridge_strength_db: float = 10.0
    hop_fraction: float = 0.125
    zero_padding: int = 2
    jump_penalty_db: float = 0.25
    lowpass_fraction: float = 0.5
    demodulation_passes: int = 2
    max_edge_fraction: float = 0.1
    min_line_fraction: float = 0.2
    order_check_db: float | None = 6.0
    require_sidebands: bool = False

    def __post_init__(self) -> None:
        if self.mesh_harmonic is not None:
            integer("mesh_harmonic", self.mesh_harmonic, 1)
        for name in ("max_harmonic", "zero_padding", "demodulation_passes"):
            integer(name, getattr(self, name), 1)
        in_interval("search_band", self.search_band, 0.0, 1.0, strict=True)
        in_interval("hop_fraction", self.hop_fraction, 0.0, 1.0, closed="high", strict=True)
        in_interval("lowpass_fraction", self.lowpass_fraction, 0.0, 1.0, strict=True)
        in_interval("max_edge_fraction", self.max_edge_fraction, 0.0, 1.0, closed="both", strict=True)
        in_interval("min_line_fraction", self.min_line_fraction, 0.0, 1.0, closed="low", strict=True)
        in_interval("frame_revolutions", self.frame_revolutions, 2.0, math.inf, closed="low", strict=True)
        for name in ("min_ridge_strength_db", "jump_penalty_db"):
            non_negative(name, getattr(self, name), strict=True)
        if not isinstance(self.require_sidebands, (bool, np.bool_)):
            raise ValueError(f"require_sidebands must be True or False, got {self.require_sidebands!r}")
        if self.order_check_db is not None:
            non_negative("order_check_db", self.order_check_db, strict=True)


@dataclass(frozen=True)
class ShaftAngleEstimate:
    """The tracked shaft angle and speed.

    Attributes
    ----------
    shaft_angle : ndarray, shape (n,)
        theta(t), rad, unwrapped, strictly increasing, 0 at sample 0.
    shaft_frequency : ndarray, shape (n,)
        f(t), Hz, instantaneous shaft speed.
    mesh_harmonic : int
        h tracked; the shaft order tracked is h * teeth.
    ridge_strength_db : float
        Median over frames of the ridge's power above the band's median, dB.
    mean_shaft_frequency : float
        theta(end) / (2 pi (n - 1) / f_s), Hz.
    """

    shaft_angle: np.ndarray
    shaft_frequency: np.ndarray
    mesh_harmonic: int
    ridge_strength_db: float
    mean_shaft_frequency: float


# ----------------------------------------------------------------------------- ridge


@njit(cache=True)
def _viterbi(score, penalty):  # pragma: no cover - numba
    """Path k_m maximising sum score[m, k_m] - penalty sum (k_m - k_{m-1})^2.

    The step max_c (acc[c] - penalty (b - c)^2) for every b is the distance transform of
    Felzenszwalb & Huttenlocher (2012, "Distance transforms of sampled functions"): the
    upper envelope of the parabolas acc[c] - penalty (b - c)^2, built in one sweep, so each
    frame costs O(bins) instead of O(bins^2). penalty = 0 is the running maximum.
    """
    frames, bins = score.shape
    back = np.zeros((frames, bins), dtype=np.int64)
    acc = score[0].copy()
    new = np.empty(bins)
    v = np.empty(bins, dtype=np.int64)  # apexes of the parabolas on the envelope
    z = np.empty(bins + 1)  # where each takes over
    for m in range(1, frames):
        if penalty == 0.0:
            c = np.argmax(acc)
            for b in range(bins):
                new[b] = acc[c] + score[m, b]
                back[m, b] = c
        else:
            k = 0
            v[0] = 0
            z[0] = -np.inf
            z[1] = np.inf
            for q in range(1, bins):
                # where q's parabola overtakes the envelope's last one; drop those it hides
                # (z[0] = -inf stops the loop at the first)
                r = v[k]
                s = ((acc[q] - penalty * q * q) - (acc[r] - penalty * r * r)) / (2.0 * penalty * (r - q))
                while s <= z[k]:
                    k -= 1
                    r = v[k]
                    s = ((acc[q] - penalty * q * q) - (acc[r] - penalty * r * r)) / (2.0 * penalty * (r - q))
                k += 1
                v[k] = q
                z[k] = s
                z[k + 1] = np.inf
            k = 0
            for b in range(bins):
                while z[k + 1] < b:
                    k += 1
                c = v[k]
                new[b] = acc[c] - penalty * (b - c) * (b - c) + score[m, b]
                back[m, b] = c
        acc[:] = new
    path = np.empty(frames, dtype=np.int64)
    path[frames - 1] = np.argmax(acc)
    for m in range(frames - 1, 0, -1):
        path[m - 1] = back[m, path[m]]
    return path


def ridge_path(score: np.ndarray, jump_penalty: float) -> np.ndarray:
    """The ridge of a time-frequency map by dynamic programming (Viterbi).

    Parameters
    ----------
    score : ndarray, shape (frames, bins)
        Score of each bin in each frame (e.g. power in dB); finite.
    jump_penalty : float
        lambda >= 0: cost of a jump of d bins between consecutive frames is lambda d^2.

    Returns
    -------
    ndarray of int, shape (frames,)
        k_m maximising sum_m score[m, k_m] - lambda sum_m (k_m - k_{m-1})^2 (lambda = 0:
        the per-frame argmax).

    Examples
    --------
    A straight ridge in bin 2 with one louder outlier far away: the per-frame argmax jumps,
    the penalised path does not.

    >>> import numpy as np
    >>> score = np.zeros((5, 8)); score[:, 2] = 10.0; score[2, 7] = 15.0
    >>> ridge_path(score, 0.0).tolist(), ridge_path(score, 1.0).tolist()
    ([2, 2, 7, 2, 2], [2, 2, 2, 2, 2])
    """
    s = np.asarray(score, dtype=np.float64)
    if s.ndim != 2 or s.shape[0] < 1 or s.shape[1] < 1:
        raise ValueError(f"score must be a (frames, bins) array, got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError("score must be finite")
    penalty = non_negative("jump_penalty", jump_penalty, strict=True)
    return _viterbi(np.ascontiguousarray(s), penalty)


@dataclass(frozen=True)
class _Band:
    harmonic: int
    half_width: float  # b_h
    lo_bin: int
    hi_bin: int


@dataclass(frozen=True)
class _Ridge:
    band: _Band
    frequency: np.ndarray  # (frames,) Hz at the frame times
    strength_db: float
    edge_fraction: float


def _stft_power_db(x, nperseg, hop, nfft, bands, sample_rate):
    """Hann-window STFT power (dB) of the bins of each band, and the time of each frame.

    The record is padded with nperseg / 2 zeros at each end so that the frames' centres run
    from the first to the last sample. A frame's time is the centroid of its squared window
    over the samples it holds (its centre, except in the half-empty frames at the ends):
    to first order the ridge of a windowed chirp is its frequency there.

    Returns
    -------
    times : ndarray, shape (frames,)
        s.
    power : list of ndarray, shape (frames, bins of the band)
        dB, floored _DYNAMIC_RANGE_DB below the largest value.
    """
    window = scipy.signal.get_window("hann", nperseg)
    half = nperseg // 2
    padded = np.concatenate([np.zeros(half), x, np.zeros(nperseg - half)])
    frames = 1 + (padded.size - nperseg) // hop
    view = sliding_window_view(padded, nperseg)[::hop][:frames]
    # the centroid of w^2 over the frame's samples inside the record: prefix sums over the window
    starts = np.arange(frames) * hop - half  # record index of each frame's first sample
    first = np.clip(-starts, 0, nperseg)
    last = np.clip(x.size - starts, 0, nperseg)
    w2 = np.concatenate([[0.0], np.cumsum(window**2)])
    jw2 = np.concatenate([[0.0], np.cumsum(np.arange(nperseg) * window**2)])
    weight = w2[last] - w2[first]
    times = (starts + (jw2[last] - jw2[first]) / np.where(weight > 0, weight, 1.0)) / sample_rate
    block = max(1, _STFT_BLOCK // nfft)
    out = [np.empty((frames, b.hi_bin - b.lo_bin + 1)) for b in bands]
    lo = min(b.lo_bin for b in bands)
    hi = max(b.hi_bin for b in bands)
    for start in range(0, frames, block):
        spectrum = np.fft.rfft(view[start : start + block] * window, n=nfft)[:, lo : hi + 1]
        power = spectrum.real**2 + spectrum.imag**2
        for b, o in zip(bands, out, strict=True):
            o[start : start + block] = power[:, b.lo_bin - lo : b.hi_bin - lo + 1]
    floor = max(float(o.max()) for o in out) * 10.0 ** (-_DYNAMIC_RANGE_DB / 10.0) + np.finfo(float).tiny
    keep = weight > 0
    return times[keep], [10.0 * np.log10(np.maximum(o[keep], floor)) for o in out]


def _track_band(power_db, band, bin_hz, resolution_bins, penalty_per_bin2) -> _Ridge:
    path = ridge_path(power_db, penalty_per_bin2)
    frames, bins = power_db.shape
    m = np.arange(frames)
    centre = power_db[m, path]
    # parabolic refinement of the peak in dB; at the band's ends the bin itself
    left = power_db[m, np.maximum(path - 1, 0)]
    right = power_db[m, np.minimum(path + 1, bins - 1)]
    curvature = left - 2.0 * centre + right
    inside = (path > 0) & (path < bins - 1) & (curvature < 0)
    delta = np.zeros(frames)
    delta[inside] = 0.5 * (left[inside] - right[inside]) / curvature[inside]
    frequency = (band.lo_bin + path + np.clip(delta, -0.5, 0.5)) * bin_hz
    strength = float(np.median(centre - np.median(power_db, axis=1)))
    near_edge = (path < resolution_bins) | (path > bins - 1 - resolution_bins)
    return _Ridge(band, frequency, strength, float(np.mean(near_edge)))


# ----------------------------------------------------------------------------- phase


def _butter(cutoff, sample_rate):
    return scipy.signal.butter(4, cutoff, fs=sample_rate, output="sos")


def _edge_fit(z, m):
    """The carrier at the first sample of z, c_0 = A exp(i psi_0), and its phase step omega
    per sample, from a linear phase fit over the first m samples.

    Hann-weighted means of the two halves give omega (unambiguous for a residual frequency
    below f_s / m); the Hann-weighted mean of z exp(-i omega k) over the span is c_0. The
    Hann weights (side lobes falling 18 dB per octave) average out what the low-pass is there
    to remove: the image at -2 f of the demodulated real signal, the sidebands, other lines.
    """
    half = max(1, m // 2)
    window = scipy.signal.get_window("hann", half, fftbins=False) if half > 2 else np.ones(half)
    first, second = np.sum(window * z[:half]), np.sum(window * z[half : 2 * half])
    step = float(np.angle(second * np.conj(first)) / half)
    span = scipy.signal.get_window("hann", 2 * half, fftbins=False) if half > 1 else np.ones(2 * half)
    carrier = np.sum(span * z[: 2 * half] * np.exp(-1j * step * np.arange(2 * half))) / np.sum(span)
    return carrier, step


def _lowpass(z, cutoff, sample_rate):
    """Zero-phase Butterworth low-pass (order 4, forward and backward) of a complex baseband.

    The record is extended at each end by three time constants 3 f_s / f_c of the filter, so
    that the filter's start-up falls outside. The extension is the reflection z(-k) = z(k),
    which keeps every component continuous at the end, corrected so that the carrier's phase
    continues its slope instead of turning back (a reflected phase ramp is a kink, which the
    filter turns into a bias at the ends): with the carrier c_0 exp(i omega k) fitted at the
    end (:func:`_edge_fit`), z(-k) = z(k) - 2 i c_0 sin(omega k), which is
    c_0 exp(-i omega k) for the carrier itself. scipy's odd extension, 2 z(0) - z(k), would
    put the noise of the single end sample into the whole extension.
    """
    n = z.size
    pad = min(n - 1, int(3.0 * sample_rate / cutoff))
    m = max(2, min(n, int(2.0 * sample_rate / cutoff)))  # two time constants
    k = np.arange(pad, 0, -1)
    head_carrier, head_step = _edge_fit(z, m)
    tail_carrier, tail_step = _edge_fit(z[::-1], m)
    head = z[pad:0:-1] - 2j * head_carrier * np.sin(head_step * k)
    tail = z[n - 2 : n - 2 - pad : -1] - 2j * tail_carrier * np.sin(tail_step * k[::-1])
    filtered = scipy.signal.sosfiltfilt(_butter(cutoff, sample_rate), np.concatenate([head, z, tail]), padtype=None)
    return filtered[pad : pad + n]


def _mesh_phase(x, sample_rate, reference, cutoff, passes):
    """phi = reference + unwrap(arg lowpass(x exp(-i reference))), ``passes`` times; and the
    last pass's |lowpass| (the line's amplitude, over 2)."""
    phase = reference
    for _ in range(passes):
        baseband = _lowpass(x * np.exp(-1j * phase), cutoff, sample_rate)
        residual = np.unwrap(np.angle(baseband))
        phase = phase + residual - residual[0]
    return phase, np.abs(baseband)


def _ridge_phase(ridge_frequency, frame_times, n, sample_rate, cutoff, hop_fraction):
    """phi_r = 2 pi int f_r dt (trapezoid), phi_r(0) = 0, from the ridge at the frame times.

    f_r is interpolated linearly between the frame times, extended by a least-squares line
    over the first and last half frame lengths, and low-passed at cutoff / 2: the frame-to-frame
    jitter of the ridge would otherwise sit in the residual phase above the demodulation's
    cutoff, where the low-pass takes it away at every pass.
    """
    t = np.arange(n) / sample_rate
    f = np.interp(t, frame_times, ridge_frequency)
    span = min(max(2, int(round(0.5 / hop_fraction)) + 1), frame_times.size)
    if span >= 2:
        for ends, outside in ((slice(0, span), t < frame_times[0]), (slice(-span, None), t > frame_times[-1])):
            slope, offset = np.polyfit(frame_times[ends], ridge_frequency[ends], 1)
            f[outside] = offset + slope * t[outside]
    smooth = min(0.5 * cutoff, 0.45 * sample_rate)
    pad = min(n - 1, int(3.0 * sample_rate / smooth))
    f = scipy.signal.sosfiltfilt(_butter(smooth, sample_rate), f, padtype="odd", padlen=pad)
    phase = np.empty(n)
    phase[0] = 0.0
    np.cumsum(0.5 * (f[1:] + f[:-1]) * (TWO_PI / sample_rate), out=phase[1:])
    return phase


# ----------------------------------------------------------------------------- checks


def _order_check(x, sample_rate, phase, order, shaft_lo, shaft_hi, margin_db, require_sidebands):
    """The shaft-order consistency check (module docstring); returns None or a message."""
    reach = max(_CHECK_ORDERS) + 0.5
    cutoff = reach * shaft_hi
    unchecked = "the record is too short, or the order too low, for the shaft-order check (require_sidebands)"
    if cutoff >= 0.5 * sample_rate or order <= 2 * reach:
        return unchecked if require_sidebands else None
    baseband = _lowpass(x * np.exp(-1j * phase), cutoff, sample_rate)
    step = max(1, int(sample_rate / (4.0 * cutoff)))
    baseband, angle = baseband[::step], phase[::step] / order
    revolutions = int(np.floor((angle[-1] - angle[0]) / TWO_PI))
    points = 16  # per revolution: orders up to 8 > reach (1 + b) / (1 - b) for b < 0.39
    if revolutions < 4 or shaft_hi / shaft_lo * reach >= points / 2:
        return unchecked if require_sidebands else None
    grid = angle[0] + TWO_PI * np.arange(revolutions * points) / points
    resampled = np.interp(grid, angle, baseband.real) + 1j * np.interp(grid, angle, baseband.imag)
    size = 2 * resampled.size  # zero padding: 2 bins per 1 / R order
    spectrum = np.fft.fft(resampled * scipy.signal.get_window("hann", resampled.size), n=size)
    power = spectrum.real**2 + spectrum.imag**2
    per_order = size / points  # bins per shaft order

    lobe = 4  # bins: the Hann main lobe is +-2 / R orders, 2 R bins per order

    def line(offset: float) -> tuple[float, float]:
        """Power of the line at ``offset`` orders (largest of 3 bins) and the largest power
        within +-0.5 order outside its main lobe: a line stands out of its neighbourhood; a
        component smeared over orders, or a comb of lines (a periodic speed fluctuation seen
        through a wrong angle), does not."""
        k = int(round(offset * per_order))
        near = np.arange(k - int(per_order / 2), k + int(per_order / 2) + 1)
        near = near[np.abs(near - k) > lobe] % size
        return float(np.max(power[np.arange(k - 1, k + 2) % size])), float(np.max(power[near]))

    ratio = 10.0 ** (margin_db / 10.0)

    def standing_out(offsets) -> int:
        """How many of the lines at ``offsets`` stand ``margin_db`` out of their neighbourhood."""
        return sum(peak > ratio * floor for peak, floor in (line(o) for o in offsets))

    whole_offsets = [s * k for k in _CHECK_ORDERS for s in (1, -1)]
    whole = standing_out(whole_offsets)
    if require_sidebands and whole == 0:
        return (
            f"no shaft-order sideband stands {margin_db:g} dB out of its neighbourhood at +-"
            f"{', '.join(map(str, _CHECK_ORDERS))} orders around the tracked line of order {order}: nothing "
            f"confirms it is this shaft's mesh"
        )
    best = None
    for j in (-3, -2, -1, 1, 2, 3):
        offsets = [o * order / (order + j) for o in whole_offsets]
        offsets = [o for o in offsets if abs(o - round(o)) >= _RESOLVE / revolutions]
        shifted = standing_out(offsets) if offsets else 0
        if shifted >= 2 and shifted > whole and (best is None or shifted > best[1]):
            best = (j, shifted)
    if best is None:
        return None
    j, shifted = best
    return (
        f"the lines around the tracked one sit at whole shaft orders if it is order {order + j}, not {order}: "
        f"{shifted} sidebands stand out where order {order + j} puts them, {whole} at the orders of {order} "
        f"(the ridge followed a sideband or another line, or teeth is wrong)"
    )


# ----------------------------------------------------------------------------- estimator


def _bands(params, sample_rate, shaft, teeth, bin_hz):
    if params.mesh_harmonic is not None:
        harmonics = [params.mesh_harmonic]
    else:
        harmonics = list(range(1, params.max_harmonic + 1))
    bands = []
    for h in harmonics:
        b = min(params.search_band, 0.9 / (2 * h + 1))
        hi = h * teeth * shaft * (1 + b)
        if hi >= 0.5 * sample_rate:
            continue
        lo_bin = math.ceil(h * teeth * shaft * (1 - b) / bin_hz)
        hi_bin = math.floor(hi / bin_hz)
        bands.append(_Band(h, b, lo_bin, hi_bin))
    if not bands:
        h = harmonics[0]
        raise ValueError(
            f"mesh harmonic {h} of {teeth} teeth at {shaft:g} Hz ({h * teeth * shaft:g} Hz, band "
            f"+-{100 * min(params.search_band, 0.9 / (2 * h + 1)):g} %) is not below the Nyquist "
            f"frequency {0.5 * sample_rate:g} Hz"
        )
    return bands


def _choose(ridges, params, shaft, teeth, frame_seconds):
    """The ridges to track, in order: of the clear ridges, the strongest of the largest group
    that agree (module docstring), then the others of its group; refuses when two groups of
    one size are within ``min_ridge_strength_db`` of each other in strength."""
    clear = [r for r in ridges if r.strength_db >= params.min_ridge_strength_db]
    if not clear:
        found = ", ".join(
            f"harmonic {r.band.harmonic} ({r.band.harmonic * teeth * shaft:g} Hz): {r.strength_db:.1f} dB"
            for r in ridges
        )
        raise ValueError(
            f"no clear mesh-harmonic ridge: strength above the band's median {found}; "
            f"expected >= {params.min_ridge_strength_db:g} dB"
        )
    speed = [r.frequency / (r.band.harmonic * teeth) for r in clear]
    harmonic = [r.band.harmonic for r in clear]
    agree = np.array(
        [
            [
                np.median(np.abs(si - sj)) <= _AGREE / (frame_seconds * teeth * min(hi, hj))
                for sj, hj in zip(speed, harmonic, strict=True)
            ]
            for si, hi in zip(speed, harmonic, strict=True)
        ]
    )
    size = agree.sum(axis=1)
    rank = sorted(range(len(clear)), key=lambda i: (size[i], clear[i].strength_db), reverse=True)
    best = rank[0]
    rivals = [i for i in rank if not agree[best, i]]
    if rivals and size[rivals[0]] == size[best]:
        rival = rivals[0]
        if clear[best].strength_db - clear[rival].strength_db < params.min_ridge_strength_db:
            raise ValueError(
                f"the mesh harmonics disagree: harmonic {harmonic[best]} gives a shaft speed of "
                f"{np.mean(speed[best]):.4g} Hz ({clear[best].strength_db:.1f} dB), harmonic {harmonic[rival]} "
                f"{np.mean(speed[rival]):.4g} Hz ({clear[rival].strength_db:.1f} dB); one of them follows another "
                f"source: set mesh_harmonic"
            )
    # the best first, then the other harmonics that agree with it, strongest first: a harmonic
    # whose line fades somewhere (a structural anti-resonance, a beat with a nearby line) can
    # then give way to another harmonic of the same shaft
    agreeing = sorted(
        (i for i in range(len(clear)) if i != best and agree[best, i]), key=lambda i: -clear[i].strength_db
    )
    return [clear[best], *(clear[i] for i in agreeing)]


def _check_signal(signal, sample_rate, nominal_shaft_frequency, teeth):
    x = np.asarray(signal, dtype=np.float64)
    if x.ndim != 1 or x.size < 2:
        raise ValueError(f"signal must be one-dimensional with >= 2 samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("signal holds NaN or infinite values")
    positive("sample_rate", sample_rate, strict=True, unit="Hz")
    positive("nominal_shaft_frequency", nominal_shaft_frequency, strict=True, unit="Hz")
    integer("teeth", teeth, 1)
    return x


def track_shaft_angle(
    signal: np.ndarray,
    sample_rate: float,
    nominal_shaft_frequency: float,
    teeth: int,
    params: OrderTrackingParams = OrderTrackingParams(),
) -> ShaftAngleEstimate:
    """Shaft angle and speed from a mesh harmonic of a gear vibration signal, without a tachometer.

    Parameters
    ----------
    signal : ndarray, shape (n,)
        Vibration (any unit), uniformly sampled.
    sample_rate : float
        f_s, Hz.
    nominal_shaft_frequency : float
        f_0, Hz: the speed the search band is centred on.
    teeth : int
        Z, teeth of the gear on the tracked shaft (mesh order Z).
    params : OrderTrackingParams
        Settings; module docstring for the method.

    Returns
    -------
    ShaftAngleEstimate
        Angle (rad, 0 at sample 0) and speed (Hz), shape (n,), the harmonic tracked and
        the ridge strength. Feed the angle to
        :func:`gearcm.features.tsa.time_synchronous_average` (``shaft_angle=``).

    Raises
    ------
    ValueError
        For bad arguments, a record shorter than one frame, and when a guard refuses (no
        clear ridge, a ridge at the band's edge or out of it, harmonics that disagree,
        lines off the shaft orders); the message says what was found.

    Examples
    --------
    A 20-tooth mesh tone with shaft-rate amplitude modulation, the speed 3 % above nominal:

    >>> import numpy as np
    >>> fs, f0, Z = 5000.0, 25.0, 20
    >>> t = np.arange(int(4 * fs)) / fs
    >>> theta = 2 * np.pi * 1.03 * f0 * t
    >>> x = (1 + 0.3 * np.cos(theta)) * np.cos(Z * theta)
    >>> est = track_shaft_angle(x, fs, f0, Z)
    >>> est.mesh_harmonic, round(est.mean_shaft_frequency, 3)
    (1, 25.75)
    >>> bool(np.max(np.abs(est.shaft_angle - theta)) < 1e-3)
    True
    """
    x = _check_signal(signal, sample_rate, nominal_shaft_frequency, teeth)
    fs, shaft = float(sample_rate), float(nominal_shaft_frequency)
    nperseg = int(round(params.frame_revolutions * fs / shaft))
    if nperseg > x.size or nperseg < 8:
        raise ValueError(
            f"the record of {x.size} samples ({x.size / fs * shaft:.3g} nominal revolutions) is shorter "
            f"than one frame of frame_revolutions = {params.frame_revolutions:g} revolutions ({nperseg} samples)"
        )
    frame_seconds = nperseg / fs
    hop = max(1, int(round(params.hop_fraction * nperseg)))
    nfft = 1 << int(math.ceil(math.log2(params.zero_padding * nperseg)))
    bin_hz = fs / nfft
    bands = _bands(params, fs, shaft, teeth, bin_hz)
    times, power = _stft_power_db(x, nperseg, hop, nfft, bands, fs)
    resolution_bins = nfft / nperseg  # bins per 1 / T
    penalty = params.jump_penalty_db / resolution_bins**2
    ridges = [
        _track_band(p, b, bin_hz, int(round(resolution_bins)), penalty) for p, b in zip(power, bands, strict=True)
    ]
    candidates = _choose(ridges, params, shaft, teeth, frame_seconds)
    errors = []
    for ridge in candidates:
        try:
            return _estimate(x, fs, shaft, teeth, ridge, times, params)
        except ValueError as error:
            errors.append(str(error))
    if len(errors) == 1:
        raise ValueError(errors[0])
    raise ValueError(f"no mesh harmonic gives a usable angle: {'; '.join(errors)}")


def _estimate(x, fs, shaft, teeth, ridge, times, params) -> ShaftAngleEstimate:
    """The angle from one tracked ridge, after the guards (ValueError when one refuses)."""
    h, b = ridge.band.harmonic, ridge.band.half_width
    order = h * teeth
    if ridge.edge_fraction > params.max_edge_fraction:
        raise ValueError(
            f"the ridge of mesh harmonic {h} sits at the edge of its band "
            f"({order * shaft * (1 - b):g}..{order * shaft * (1 + b):g} Hz) in {100 * ridge.edge_fraction:.0f} % of "
            f"the frames (at most {100 * params.max_edge_fraction:g} %): the speed leaves the search band "
            f"or a line outside it leaks in"
        )
    cutoff = params.lowpass_fraction * shaft * (1 - b)
    reference = _ridge_phase(ridge.frequency, times, x.size, fs, cutoff, params.hop_fraction)
    phase, amplitude = _mesh_phase(x, fs, reference, cutoff, params.demodulation_passes)
    typical = float(np.median(amplitude))
    weakest = int(np.argmin(amplitude))
    if not amplitude[weakest] >= params.min_line_fraction * typical:
        raise ValueError(
            f"the demodulated line of mesh harmonic {h} drops to {100 * amplitude[weakest] / typical:.0f} % of its "
            f"median amplitude at t = {weakest / fs:.3g} s (at least {100 * params.min_line_fraction:g} %): the ridge "
            f"lost the line there (the speed changes faster than frames of {params.frame_revolutions:g} revolutions "
            f"follow, or the line fades into the noise)"
        )
    angle = (phase - phase[0]) / order
    steps = np.diff(angle)
    if not np.all(steps > 0):
        raise ValueError(
            f"the demodulated phase of mesh harmonic {h} runs backwards at {int(np.sum(steps <= 0))} of "
            f"{steps.size} samples: the line is too weak against the noise (ridge {ridge.strength_db:.1f} dB)"
        )
    mean_speed = float(angle[-1] / (TWO_PI * (x.size - 1) / fs))
    if not shaft * (1 - b) <= mean_speed <= shaft * (1 + b):
        raise ValueError(
            f"the tracked mean speed {mean_speed:.4g} Hz is outside the search band "
            f"{shaft * (1 - b):.4g}..{shaft * (1 + b):.4g} Hz"
        )
    if params.order_check_db is not None:
        message = _order_check(
            x, fs, phase, order, shaft * (1 - b), shaft * (1 + b), params.order_check_db, params.require_sidebands
        )
        if message is not None:
            raise ValueError(message)
    frequency = np.gradient(phase) * (fs / (TWO_PI * order))
    return ShaftAngleEstimate(
        shaft_angle=angle,
        shaft_frequency=frequency,
        mesh_harmonic=h,
        ridge_strength_db=ridge.strength_db,
        mean_shaft_frequency=mean_speed,
    )
