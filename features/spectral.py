"""Fourier baseline: window-corrected tone amplitudes at mesh harmonics and shaft sidebands.

The amplitude at a frequency f (Hz) of a window x (m samples at fs Hz) is read from the
windowed discrete-time Fourier transform evaluated at f itself (not at the nearest FFT bin)
and divided by the window's coherent gain::

    A(f) = 2 | sum_k w_k x_k exp(-2 pi i f k / fs) | / sum_k w_k

so a tone a cos(2 pi f k / fs + phi) reads a (the image term at -f adds at most the
window's side-lobe level at 2 f; with the periodic Hann window and a whole number of cycles
in the window, 2 f >= 2 fs/m and f <= fs/2 - fs/m, it is exactly zero). Frequencies at or
above Nyquist read NaN, f = 0 reads the mean's magnitude.

With shaft frequency f_s and Z teeth (mesh frequency Z f_s) the features are, for mesh
harmonic h = 1..harmonics, keys "fourier.<h>.<feature>" (the "<method>.<level>.<feature>"
scheme, level = mesh harmonic):

- mesh: A(h Z f_s)
- lsb<k>, usb<k>: A((h Z - k) f_s), A((h Z + k) f_s), k = 1..sidebands (lower / upper)
- sideband_sum: sum over k of lsb<k> + usb<k>
- sideband_ratio: sideband_sum / mesh
"""

from __future__ import annotations

import numpy as np
import scipy.signal

__all__ = ["ToneAmplitudes", "tone_amplitudes", "fourier_features", "fourier_feature_names", "fourier_frequencies"]


def _window(name: str, m: int) -> np.ndarray:
    if name in ("rect", "boxcar", "rectangular"):
        return np.ones(m)
    return scipy.signal.get_window(name, m, fftbins=True)


class ToneAmplitudes:
    """Window-corrected tone amplitudes (module docstring) at fixed frequencies, for signals
    of one length: the window and the DFT basis are built once and reused by every call.

    Parameters
    ----------
    n_samples : int
        Signal length m.
    sample_rate : float
        Hz.
    frequencies : array_like, shape (F,)
        Hz; those at or above Nyquist (or negative) read NaN.
    window : str
        Any scipy.signal.get_window name (periodic form), or "rect".

    Examples
    --------
    >>> import numpy as np
    >>> fs = 1000.0
    >>> x = 0.5 * np.cos(2 * np.pi * 50.0 * np.arange(1000) / fs)
    >>> ToneAmplitudes(1000, fs, [50.0, 120.0])(x).round(6)
    array([0.5, 0. ])
    """

    def __init__(self, n_samples: int, sample_rate: float, frequencies, *, window: str = "hann"):
        m = int(n_samples)
        f = np.atleast_1d(np.asarray(frequencies, dtype=float))
        self.n_samples, self.sample_rate, self.frequencies, self.window = m, float(sample_rate), f, window
        self._weights = _window(window, m)
        self._valid = (f >= 0) & (f < 0.5 * sample_rate)
        k = np.arange(m)
        # (F, m) complex: the costliest part of a call, so it is kept (a few MB at Table 5 sizes)
        self._basis_t = np.exp(-2j * np.pi * np.outer(np.where(self._valid, f, 0.0), k) / sample_rate).T
        self._scale = np.where(f == 0, 1.0, 2.0) / np.sum(self._weights)

    def __call__(self, signal: np.ndarray) -> np.ndarray:
        """Amplitudes of ``signal`` (..., m): (..., F), in the signal's unit."""
        x = np.asarray(signal, dtype=float)
        if x.shape[-1] != self.n_samples:
            raise ValueError(f"signal: expected {self.n_samples} samples on the last axis, got {x.shape[-1]}")
        amp = np.abs((x * self._weights) @ self._basis_t) * self._scale
        return np.where(self._valid, amp, np.nan)


def tone_amplitudes(
    signal: np.ndarray, sample_rate: float, frequencies: np.ndarray, *, window: str = "hann"
) -> np.ndarray:
    """Window-corrected amplitudes (module docstring) of ``signal`` (..., m) at
    ``frequencies`` (F,) Hz: (..., F) in the signal's unit. ``window`` is any
    scipy.signal.get_window name (periodic form) or "rect". For many signals of one length
    build a :class:`ToneAmplitudes` once instead."""
    x = np.asarray(signal, dtype=float)
    return ToneAmplitudes(x.shape[-1], sample_rate, frequencies, window=window)(x)


def fourier_feature_names(harmonics: int = 3, sidebands: int = 3) -> list[str]:
    """Keys returned by :func:`fourier_features`, in order."""
    names = []
    for h in range(1, harmonics + 1):
        names.append(f"fourier.{h}.mesh")
        names += [f"fourier.{h}.lsb{k}" for k in range(1, sidebands + 1)]
        names += [f"fourier.{h}.usb{k}" for k in range(1, sidebands + 1)]
        names += [f"fourier.{h}.sideband_sum", f"fourier.{h}.sideband_ratio"]
    return names


def fourier_frequencies(shaft_frequency: float, teeth: int, *, harmonics: int = 3, sidebands: int = 3) -> np.ndarray:
    """Frequencies (Hz) read by :func:`fourier_features`, in its order: per mesh harmonic h,
    h Z f_s, then (h Z - k) f_s and (h Z + k) f_s for k = 1..sidebands."""
    orders = []
    for h in range(1, harmonics + 1):
        orders.append(h * teeth)
        orders += [h * teeth - k for k in range(1, sidebands + 1)]
        orders += [h * teeth + k for k in range(1, sidebands + 1)]
    return np.asarray(orders) * shaft_frequency


def fourier_features(
    signal: np.ndarray,
    sample_rate: float,
    shaft_frequency: float,
    teeth: int,
    *,
    harmonics: int = 3,
    sidebands: int = 3,
    window: str = "hann",
    tones: ToneAmplitudes | None = None,
) -> dict[str, float]:
    """Amplitude features at mesh harmonics 1..harmonics and their shaft sidebands
    +-1..sidebands (module docstring). signal (m,), sample_rate and shaft_frequency in Hz,
    teeth: Z of the gear on that shaft. ``tones``: a :class:`ToneAmplitudes` of
    :func:`fourier_frequencies` for this signal length, to reuse across windows."""
    x = np.asarray(signal, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"signal must be one-dimensional, got shape {x.shape}")
    frequencies = fourier_frequencies(shaft_frequency, teeth, harmonics=harmonics, sidebands=sidebands)
    if tones is None:
        tones = ToneAmplitudes(x.size, sample_rate, frequencies, window=window)
    elif not (
        tones.n_samples == x.size
        and tones.sample_rate == sample_rate
        and tones.window == window
        and np.array_equal(tones.frequencies, frequencies)
    ):
        raise ValueError("tones: built for another signal length, sample rate, window or frequencies")
    amp = tones(x)
    out: dict[str, float] = {}
    per = 1 + 2 * sidebands
    for i, h in enumerate(range(1, harmonics + 1)):
        block = amp[i * per : (i + 1) * per]
        mesh, lower, upper = block[0], block[1 : 1 + sidebands], block[1 + sidebands :]
        out[f"fourier.{h}.mesh"] = float(mesh)
        for k in range(sidebands):
            out[f"fourier.{h}.lsb{k + 1}"] = float(lower[k])
        for k in range(sidebands):
            out[f"fourier.{h}.usb{k + 1}"] = float(upper[k])
        total = float(np.sum(lower) + np.sum(upper))
        out[f"fourier.{h}.sideband_sum"] = total
        out[f"fourier.{h}.sideband_ratio"] = total / float(mesh) if mesh > 0 else float("nan")
    return out
