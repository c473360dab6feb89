"""From the gear mesh acceleration to what a sensor on the housing records.

An accelerometer on a gearbox housing does not see the gear mesh acceleration directly: it
sees it through a linear transmission path (shaft, bearings, casing), plus other sources
(the mesh of another gear stage, bearing noise, the sensor's own noise). This module models

* the path: a sum of structural modes and a direct feed-through term
  (:class:`StructuralMode`, :class:`TransmissionPath`), or a sampled impulse response,
  applied by :func:`apply_path` (exact impulse-invariant IIR sections, O(n)), with its
  impulse response :func:`path_impulse_response` and frequency response
  :func:`path_frequency_response`;
* the other sources: :func:`stage_mesh_signal`, :func:`bearing_noise`, grouped by
  :class:`OtherSources` and summed by :func:`other_sources`, and :func:`sensor_noise`
  (the one definition of the measurement noise at a given SNR).

The continuous path
-------------------
Input a(t) and output y(t) are accelerations (m/s^2); the path is dimensionless:

    H(s) = d + sum_i g_i w_i^2 / (s^2 + 2 zeta_i w_i s + w_i^2),   w_i = 2 pi f_i

Mode i is a single-degree-of-freedom housing mode coupled to the excitation point through
its stiffness (stiffness-coupled base excitation, m x'' + c x' + k x = k u, damping to the
frame): x/u = w^2 / (s^2 + 2 zeta w s + w^2), and since the system is linear with constant
coefficients the ratio of the accelerations x''/u'' is the same. The gain g_i is therefore
the **static (low-frequency) gain** of the mode: |H_i(0)| = g_i; at resonance
|H_i(j w_i)| = g_i / (2 zeta_i) with phase -90 deg; far above it H_i ~ -g_i (w_i / w)^2.
A negative g_i is a mode shape of opposite sign at the sensor. The impulse response is

    h(t) = d delta(t) + sum_i g_i w_i^2 / w_di exp(-zeta_i w_i t) sin(w_di t),  t >= 0,
    w_di = w_i sqrt(1 - zeta_i^2)

Discretisation
--------------
Impulse invariance at the sample rate fs (T = 1/fs): h[k] = T h(kT), and the direct term
gives h[0] = d. With r = exp(-zeta w T) and theta = w_d T, mode i is the exact second-order
section

    H_i(z) = (T g w^2 / w_d) r sin(theta) z^-1 / (1 - 2 r cos(theta) z^-1 + r^2 z^-2)

whose impulse response equals T h_i(kT) for every k. Since h_i(0) = 0 no half-sample
correction is needed. The discrete frequency response is the aliased sum
H_d(e^{j w T}) = sum_k H_i(j (w + k 2 pi fs)); its error relative to H(j w) is about
(pi^2 / 3) (f_i / fs)^2 |H_i(0)| for frequencies well below fs, so a mode at fs/20 is
within 0.8 % of its static gain. Modes must lie below the Nyquist frequency fs/2.

Typical values (indicative)
---------------------------
Housing and casing modes of industrial, automotive and wind-turbine gearboxes lie at about
1-10 kHz (a finite-element study of a truck transmission casing finds 1.2-3.6 kHz; the
housing of a high-speed train gearbox is excited at its 2.5 kHz mesh frequency), with modal
damping ratios of about 0.01-0.05 (a common FE reference table gives 0.02-0.04 for
continuous metal structures and 0.03-0.07 with joints). These are indicative, not measured
for a particular gearbox; ``docs/path.md`` gives the sources and what each supports.

Pure library: numpy/scipy only, no file I/O, no global mutable state.

References
----------
* P.D. McFadden, J.D. Smith, "Effect of transmission path on measured gear vibration",
  J. Vib. Acoust. Stress Reliab. Des. 108(3), 377-382, 1986 (the path from the tooth contact
  through shaft, bearings and casing shapes the measured spectrum).
* R.B. Randall, "A history of cepstrum analysis and its application to mechanical
  problems", Mech. Syst. Signal Process. 97, 3-19, 2017 (the measured response as a source
  convolved with a structural transfer function).
* W.A. Smith, R.B. Randall, C. Hu, Z. Peng, "Cepstral removal of resonance effects to
  improve the use of traditional gear diagnostic indicators at different speeds", WCCM 2017
  (mesh components passing through structural resonances as the speed changes).

Examples
--------
A single housing mode at 3 kHz with 2 % damping and unit static gain amplifies 25 times at
resonance:

>>> import numpy as np
>>> path = TransmissionPath(modes=(StructuralMode(frequency=3000.0, damping_ratio=0.02, gain=1.0),))
>>> h = path_frequency_response(path, [0.0, 3000.0])
>>> [round(float(abs(v)), 6) for v in h]
[1.0, 25.0]
>>> round(float(np.degrees(np.angle(h[1]))), 3)
-90.0
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, freqz, lfilter, oaconvolve, sosfiltfilt

from gearcm.checks import finite, non_negative, positive

__all__ = [
    "StructuralMode",
    "TransmissionPath",
    "path_impulse_response",
    "apply_path",
    "path_frequency_response",
    "stage_mesh_signal",
    "bearing_noise",
    "sensor_noise",
    "OtherSources",
    "other_sources",
]

#: A mode's impulse response is kept until its envelope falls below this fraction of its peak.
DECAY_FRACTION = 1e-9

#: Butterworth order of the bearing-noise band-pass (applied forward and backward).
BEARING_FILTER_ORDER = 4


def _signal(name: str, values: object) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array of shape (n,), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array


def _generator(name: str, rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"{name} must be a seeded numpy.random.Generator, got {type(rng).__name__}")
    return rng


def _band(name: str, band: object) -> tuple[float, float]:
    if not isinstance(band, Sequence | np.ndarray) or isinstance(band, str) or len(band) != 2:
        raise ValueError(f"{name} must be a pair (f_lo, f_hi) in Hz, got {band!r}")
    lo_hz = positive(f"{name}[0]", band[0])
    hi_hz = finite(f"{name}[1]", band[1])
    if hi_hz <= lo_hz:
        raise ValueError(f"{name} must satisfy 0 < f_lo < f_hi, got {band!r}")
    return lo_hz, hi_hz


@dataclass(frozen=True)
class StructuralMode:
    """One structural mode of the transmission path.

    H_i(s) = gain * w^2 / (s^2 + 2 zeta w s + w^2), w = 2 pi ``frequency``.

    Parameters
    ----------
    frequency : float
        Undamped natural frequency f_i (Hz), > 0. Housing modes: about 1-10 kHz.
    damping_ratio : float
        Viscous damping ratio zeta_i, 0 < zeta < 1. Housings: about 0.01-0.05.
    gain : float
        Static (low-frequency) gain g_i, dimensionless: |H_i(0)| = g_i and
        |H_i(j w_i)| = g_i / (2 zeta_i) at resonance. Negative for a mode shape of opposite
        sign at the sensor.
    """

    frequency: float
    damping_ratio: float
    gain: float = 1.0

    def __post_init__(self) -> None:
        positive("frequency", self.frequency)
        zeta = finite("damping_ratio", self.damping_ratio)
        if not 0.0 < zeta < 1.0:
            raise ValueError(f"damping_ratio must satisfy 0 < damping_ratio < 1, got {self.damping_ratio!r}")
        finite("gain", self.gain)

    @property
    def angular_frequency(self) -> float:
        """w_i = 2 pi f_i (rad/s)."""
        return 2.0 * math.pi * self.frequency

    @property
    def damped_angular_frequency(self) -> float:
        """w_di = w_i sqrt(1 - zeta_i^2) (rad/s)."""
        return self.angular_frequency * math.sqrt(1.0 - self.damping_ratio**2)

    def decay_time(self, fraction: float = DECAY_FRACTION) -> float:
        """Time (s) after which the envelope of h_i is below ``fraction`` of the peak |h_i|.

        The envelope is A exp(-zeta w t), A = g w^2 / w_d; the peak of |h_i| is at the first
        maximum, tan(w_d t_p) = sqrt(1 - zeta^2) / zeta, where it equals
        A sqrt(1 - zeta^2) exp(-zeta w t_p). Returns (ln(1/fraction) + ln(A / peak)) / (zeta w).
        """
        zeta = self.damping_ratio
        root = math.sqrt(1.0 - zeta**2)
        log_envelope_over_peak = -math.log(root) + zeta / root * math.atan2(root, zeta)
        return (math.log(1.0 / fraction) + log_envelope_over_peak) / (zeta * self.angular_frequency)


@dataclass(frozen=True)
class TransmissionPath:
    """A linear acceleration-to-acceleration path from the gear mesh to the sensor.

    H(s) = ``direct_gain`` + sum over ``modes`` of g_i w_i^2 / (s^2 + 2 zeta_i w_i s + w_i^2),
    or, instead of modes, a sampled ``impulse_response`` h[k] plus the direct gain at k = 0.
    An empty path (no modes, no impulse response, direct gain 0) outputs zeros; the identity
    is ``TransmissionPath(direct_gain=1.0)``.

    Parameters
    ----------
    modes : tuple of StructuralMode
        The structural modes (any number, possibly none).
    impulse_response : tuple of float, optional
        The discrete impulse response h[k], k = 0..m-1 (dimensionless: the output to a
        unit-sample input, at the sample rate the path is applied at). A continuous h(t)
        (1/s) sampled at T is h[k] = T h(kT). An alternative to ``modes``: not both.
    direct_gain : float
        Direct feed-through d (dimensionless), y = d a + ...
    """

    modes: tuple[StructuralMode, ...] = ()
    impulse_response: tuple[float, ...] | None = None
    direct_gain: float = 0.0

    def __post_init__(self) -> None:
        modes = tuple(self.modes)
        for i, mode in enumerate(modes):
            if not isinstance(mode, StructuralMode):
                raise ValueError(f"modes[{i}] must be a StructuralMode, got {type(mode).__name__}")
        object.__setattr__(self, "modes", modes)
        if self.impulse_response is not None:
            h = np.asarray(self.impulse_response, dtype=np.float64)
            if h.ndim != 1 or h.size == 0:
                raise ValueError(f"impulse_response must be a non-empty 1-D sequence, got shape {h.shape}")
            if not np.all(np.isfinite(h)):
                raise ValueError("impulse_response must be finite")
            if modes:
                raise ValueError("impulse_response is an alternative to modes: give one or the other, not both")
            object.__setattr__(self, "impulse_response", tuple(float(v) for v in h))
        object.__setattr__(self, "direct_gain", finite("direct_gain", self.direct_gain))

    def check_sample_rate(self, sample_rate: float) -> float:
        """``sample_rate`` (Hz) as a float, checked to be > 0 and above twice every mode's frequency."""
        fs = positive("sample_rate", sample_rate)
        for i, mode in enumerate(self.modes):
            if mode.frequency >= fs / 2:
                raise ValueError(
                    f"modes[{i}].frequency = {mode.frequency:g} Hz must lie below the Nyquist frequency "
                    f"{fs / 2:g} Hz of sample_rate = {fs:g} Hz"
                )
        return fs


def _mode_section(mode: StructuralMode, sample_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """The impulse-invariant second-order section (b, a) of one mode (module docstring)."""
    step = 1.0 / sample_rate
    w = mode.angular_frequency
    wd = mode.damped_angular_frequency
    r = math.exp(-mode.damping_ratio * w * step)
    theta = wd * step
    b = np.array([0.0, step * mode.gain * w**2 / wd * r * math.sin(theta)])
    a = np.array([1.0, -2.0 * r * math.cos(theta), r * r])
    return b, a


def path_impulse_response(path: TransmissionPath, sample_rate: float, duration: float | None = None) -> np.ndarray:
    """The discrete impulse response h[k] of the path at ``sample_rate``.

    For modes, impulse invariance: h[k] = T h(kT) = T sum_i g_i w_i^2 / w_di
    exp(-zeta_i w_i k T) sin(w_di k T), T = 1 / ``sample_rate``, plus the direct gain d at
    k = 0; this is exactly the impulse response of the sections :func:`apply_path` runs.

    Parameters
    ----------
    path : TransmissionPath
    sample_rate : float
        Sample rate fs (Hz); every mode must lie below fs/2.
    duration : float, optional
        Length (s): round(duration * fs) samples (at least 1), t = 0 .. duration - T. By
        default, modes are kept until every mode's envelope is below 1e-9 of its peak
        (:meth:`StructuralMode.decay_time`; the last sample is the first at or after the
        longest decay time), a sampled impulse response is returned whole, and a path with
        only a direct gain gives one sample. A sampled response shorter than ``duration`` is
        padded with zeros.

    Returns
    -------
    numpy.ndarray
        Shape (m,), dimensionless (output per unit-sample input).
    """
    fs = path.check_sample_rate(sample_rate)
    if duration is not None:
        n = max(1, int(round(positive("duration", duration) * fs)))
    elif path.impulse_response is not None:
        n = len(path.impulse_response)
    elif path.modes:
        n = int(math.ceil(max(mode.decay_time() for mode in path.modes) * fs)) + 1
    else:
        n = 1
    h = np.zeros(n)
    if path.impulse_response is not None:
        sampled = np.asarray(path.impulse_response, dtype=np.float64)[:n]
        h[: sampled.size] = sampled
    t = np.arange(n) / fs
    for mode in path.modes:
        w = mode.angular_frequency
        wd = mode.damped_angular_frequency
        h += mode.gain * w**2 / wd * np.exp(-mode.damping_ratio * w * t) * np.sin(wd * t) / fs
    h[0] += path.direct_gain
    return h


def apply_path(path: TransmissionPath, signal: np.ndarray, sample_rate: float) -> np.ndarray:
    """Filter an acceleration through the path: causal, zero initial state, same length.

    y = d a + sum_i (section_i * a) [+ (h * a) truncated to n], where each mode's section
    is its exact impulse-invariant second-order IIR filter (``scipy.signal.lfilter``, O(n),
    no truncation of the modal decay) and a sampled impulse response is convolved by
    ``scipy.signal.oaconvolve`` and truncated to the first n samples.

    Parameters
    ----------
    path : TransmissionPath
    signal : numpy.ndarray
        Input acceleration a[k] (m/s^2), shape (n,), sampled at ``sample_rate``.
    sample_rate : float
        Sample rate fs (Hz); every mode must lie below fs/2.

    Returns
    -------
    numpy.ndarray
        Output acceleration y[k] (m/s^2) at the sensor, shape (n,).
    """
    fs = path.check_sample_rate(sample_rate)
    a = _signal("signal", signal)
    y = path.direct_gain * a
    if a.size == 0:
        return y
    for mode in path.modes:
        b, den = _mode_section(mode, fs)
        y += lfilter(b, den, a)
    if path.impulse_response is not None:
        y += oaconvolve(a, np.asarray(path.impulse_response, dtype=np.float64))[: a.size]
    return y


def path_frequency_response(
    path: TransmissionPath, frequencies: Sequence[float] | np.ndarray, sample_rate: float | None = None
) -> np.ndarray:
    """The complex frequency response of the path at ``frequencies`` (Hz).

    Without ``sample_rate``: the continuous H(j 2 pi f) = d + sum_i g_i w_i^2 /
    (w_i^2 - (2 pi f)^2 + 2 j zeta_i w_i 2 pi f). With it: the response of the discrete
    filter :func:`apply_path` runs, d + sum_i H_i(e^{j 2 pi f / fs}) of the sections (by
    ``scipy.signal.freqz``), or the DTFT of the sampled impulse response plus d.

    Parameters
    ----------
    path : TransmissionPath
    frequencies : array_like
        Frequencies f (Hz), shape (m,) (a scalar is taken as shape (1,)).
    sample_rate : float, optional
        Sample rate fs (Hz) of the discrete filter. A path given by a sampled impulse
        response has no continuous response and needs it.

    Returns
    -------
    numpy.ndarray
        Complex, dimensionless, shape (m,).
    """
    f = np.atleast_1d(np.asarray(frequencies, dtype=np.float64))
    if f.ndim != 1:
        raise ValueError(f"frequencies must be a 1-D array of shape (m,), got shape {f.shape}")
    if not np.all(np.isfinite(f)):
        raise ValueError("frequencies must be finite")
    response = np.full(f.shape, path.direct_gain, dtype=np.complex128)
    if sample_rate is None:
        if path.impulse_response is not None:
            raise ValueError("impulse_response: a sampled path has no continuous response; pass sample_rate")
        s = 2j * math.pi * f
        for mode in path.modes:
            w = mode.angular_frequency
            response += mode.gain * w**2 / (s**2 + 2.0 * mode.damping_ratio * w * s + w**2)
        return response
    fs = path.check_sample_rate(sample_rate)
    if f.size == 0:
        return response
    for mode in path.modes:
        b, a = _mode_section(mode, fs)
        response += freqz(b, a, worN=f, fs=fs)[1]
    if path.impulse_response is not None:
        response += freqz(np.asarray(path.impulse_response, dtype=np.float64), [1.0], worN=f, fs=fs)[1]
    return response


def stage_mesh_signal(
    shaft_angle: np.ndarray,
    mesh_order: float,
    amplitude: float,
    harmonics: Sequence[float] = (1.0, 0.5, 0.25),
    phase: float = 0.0,
) -> np.ndarray:
    """The mesh tone of another gear stage, locked to the measured shaft's angle.

    y[k] = sum_h amplitude * harmonics[h-1] * cos(h * mesh_order * angle[k] + phase)

    Following the angle (not time) keeps the tone at ``mesh_order`` times the shaft
    frequency when the speed changes: at a constant shaft frequency f_s the lines are at
    h * mesh_order * f_s Hz.

    Parameters
    ----------
    shaft_angle : numpy.ndarray
        Angle of the measured (driving) shaft (rad), shape (n,).
    mesh_order : float
        The stage's mesh frequency in orders of the measured shaft, > 0 (e.g. Z3 Z1 / Z2
        for the second stage of a two-stage train whose first stage has Z1 and Z2 teeth and
        whose second-stage pinion, with Z3 teeth, sits on the intermediate shaft).
    amplitude : float
        Amplitude of the first harmonic (m/s^2), >= 0.
    harmonics : sequence of float
        Relative amplitude of harmonic h (1-based), dimensionless.
    phase : float
        Phase (rad) added to every harmonic.

    Returns
    -------
    numpy.ndarray
        Acceleration (m/s^2), shape (n,).
    """
    angle = _signal("shaft_angle", shaft_angle)
    order = positive("mesh_order", mesh_order)
    amp = non_negative("amplitude", amplitude)
    weights = [finite(f"harmonics[{i}]", value) for i, value in enumerate(harmonics)]
    offset = finite("phase", phase)
    y = np.zeros_like(angle)
    for h, weight in enumerate(weights, start=1):
        y += amp * weight * np.cos(h * order * angle + offset)
    return y


def bearing_noise(
    n: int, sample_rate: float, rms: float, band: tuple[float, float], rng: np.random.Generator
) -> np.ndarray:
    """Broadband bearing noise: band-passed Gaussian white noise of an exact rms.

    n standard normal samples are filtered forward and backward (``sosfiltfilt``, zero
    phase: amplitude response |H|^2, -6 dB at the band edges) by an order-4 Butterworth
    band-pass over ``band`` and scaled so that sqrt(mean(y^2)) = ``rms`` exactly.

    Parameters
    ----------
    n : int
        Number of samples, >= 0.
    sample_rate : float
        Sample rate fs (Hz), > 0.
    rms : float
        Root mean square (m/s^2), >= 0; 0 returns zeros without drawing from ``rng``.
    band : tuple of float
        (f_lo, f_hi) Hz, 0 < f_lo < f_hi < fs/2.
    rng : numpy.random.Generator
        The seeded generator the white noise is drawn from.

    Returns
    -------
    numpy.ndarray
        Acceleration (m/s^2), shape (n,).
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise ValueError(f"n must be an integer >= 0, got {n!r}")
    fs = positive("sample_rate", sample_rate)
    level = non_negative("rms", rms)
    lo, hi = _band("band", band)
    if hi >= fs / 2:
        raise ValueError(f"band = ({lo:g}, {hi:g}) Hz must lie below the Nyquist frequency {fs / 2:g} Hz")
    generator = _generator("rng", rng)
    if n == 0 or level == 0.0:
        return np.zeros(int(n))
    sos = butter(BEARING_FILTER_ORDER, (lo, hi), btype="bandpass", fs=fs, output="sos")
    white = generator.standard_normal(int(n))
    padlen = min(3 * (2 * sos.shape[0] + 1), int(n) - 1)
    y = sosfiltfilt(sos, white, padlen=padlen)
    return y * (level / math.sqrt(float(np.mean(y**2))))


def sensor_noise(signal: np.ndarray, snr_db: float, rng: np.random.Generator) -> np.ndarray:
    """The signal plus white Gaussian sensor noise at a given SNR.

    The noise has power P_signal / 10^(snr_db / 10), P_signal = mean(signal^2): it is
    ``rng.normal(0.0, noise_rms, n)`` with noise_rms = sqrt(mean(signal^2) / 10^(snr_db/10)),
    so that a recording's noise is the same draw for the same seed.

    Parameters
    ----------
    signal : numpy.ndarray
        The clean acceleration (m/s^2), shape (n,).
    snr_db : float
        Signal-to-noise ratio (dB), finite.
    rng : numpy.random.Generator
        The seeded generator the noise is drawn from.

    Returns
    -------
    numpy.ndarray
        The noisy acceleration (m/s^2), shape (n,); the input is not modified.

    Examples
    --------
    >>> import numpy as np
    >>> clean = np.sin(np.linspace(0.0, 200.0 * np.pi, 100_000))
    >>> noisy = sensor_noise(clean, 20.0, np.random.default_rng(0))
    >>> snr = 10 * np.log10(np.mean(clean**2) / np.mean((noisy - clean) ** 2))
    >>> bool(abs(snr - 20.0) < 0.1)
    True
    """
    if not isinstance(signal, np.ndarray):
        signal = np.asarray(signal, dtype=np.float64)
    if signal.ndim != 1:
        raise ValueError(f"signal must be a 1-D array of shape (n,), got shape {signal.shape}")
    snr = finite("snr_db", snr_db)
    generator = _generator("rng", rng)
    noise_rms = math.sqrt(float(np.mean(signal**2)) / 10 ** (snr / 10))
    return signal + generator.normal(0.0, noise_rms, signal.size)


@dataclass(frozen=True)
class OtherSources:
    """The sources the sensor sees besides the path's output; the defaults turn all off.

    Parameters
    ----------
    stage_mesh_order : float, optional
        Mesh order of another gear stage in orders of the measured shaft (> 0), or None
        for none (:func:`stage_mesh_signal`, default harmonics 1, 0.5, 0.25).
    stage_mesh_amplitude : float
        Amplitude of its first harmonic (m/s^2), >= 0.
    bearing_noise_rms : float
        Rms of the bearing noise (m/s^2), >= 0; 0 for none (:func:`bearing_noise`).
    bearing_noise_band : tuple of float
        Its band (f_lo, f_hi) Hz, 0 < f_lo < f_hi (below fs/2 when used).
    """

    stage_mesh_order: float | None = None
    stage_mesh_amplitude: float = 0.0
    bearing_noise_rms: float = 0.0
    bearing_noise_band: tuple[float, float] = (2000.0, 10000.0)

    def __post_init__(self) -> None:
        if self.stage_mesh_order is not None:
            object.__setattr__(self, "stage_mesh_order", positive("stage_mesh_order", self.stage_mesh_order))
        object.__setattr__(
            self, "stage_mesh_amplitude", non_negative("stage_mesh_amplitude", self.stage_mesh_amplitude)
        )
        object.__setattr__(self, "bearing_noise_rms", non_negative("bearing_noise_rms", self.bearing_noise_rms))
        object.__setattr__(self, "bearing_noise_band", _band("bearing_noise_band", self.bearing_noise_band))

    @property
    def stage_mesh_on(self) -> bool:
        return self.stage_mesh_order is not None and self.stage_mesh_amplitude > 0.0

    @property
    def bearing_noise_on(self) -> bool:
        return self.bearing_noise_rms > 0.0


def other_sources(
    sources: OtherSources, shaft_angle: np.ndarray, sample_rate: float, rng: np.random.Generator | None
) -> np.ndarray:
    """The sum of the other sources at the sensor: stage mesh tone plus bearing noise.

    Parameters
    ----------
    sources : OtherSources
    shaft_angle : numpy.ndarray
        Angle of the measured shaft (rad), shape (n,), sampled at ``sample_rate``.
    sample_rate : float
        Sample rate fs (Hz), > 0.
    rng : numpy.random.Generator or None
        Seeded generator of the bearing noise; may be None when that is off (it is not drawn
        from then).

    Returns
    -------
    numpy.ndarray
        Acceleration (m/s^2), shape (n,); zeros when every source is off.
    """
    angle = _signal("shaft_angle", shaft_angle)
    fs = positive("sample_rate", sample_rate)
    y = np.zeros_like(angle)
    order = sources.stage_mesh_order
    if order is not None and sources.stage_mesh_amplitude > 0.0:
        y += stage_mesh_signal(angle, order, sources.stage_mesh_amplitude)
    if sources.bearing_noise_on:
        if rng is None:
            raise ValueError("rng: bearing_noise_rms > 0 needs a seeded numpy.random.Generator")
        y += bearing_noise(angle.size, fs, sources.bearing_noise_rms, sources.bearing_noise_band, rng)
    return y
