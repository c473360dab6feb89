"""Nonlinear-dynamics analysis of simulated responses: arrays in, arrays and small records out.

Used for the impact-meshing gear train of seed 001 (simulate.impact), but model-agnostic:

* stroboscopic Poincaré sections (once per forcing period after a transient),
* the period of a Poincaré set and a regime label (period-n, quasi-periodic, chaotic)
  from the set and the largest Lyapunov exponent,
* amplitude spectra with shaft and mesh orders, spectral peaks that are not mesh harmonics
  (the "modulation frequencies" of the seed), waterfall and bifurcation-diagram data,
* start-up statistics from an event log: impacts before the first meshing, impacts and
  time before stable meshing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Event kinds shared with simulate.impact_core (duplicated as plain integers so that this
# analysis module does not depend on the simulator).
IMPACT = 1
MESH = 2
SEPARATION = 3


def poincare_points(samples: np.ndarray, samples_per_period: int, transient_periods: int = 0) -> np.ndarray:
    """Stroboscopic section of a uniformly sampled response.

    ``samples`` (n, d) or (n,) holds the response at t_k = k dt, k = 1..n, and one forcing
    period is ``samples_per_period`` samples, so period m ends at 0-based index
    m * samples_per_period - 1. Returns the samples at the ends of periods
    transient_periods + 1, transient_periods + 2, ..., shape (n_kept, d) or (n_kept,).
    """
    if samples_per_period < 1:
        raise ValueError("samples_per_period must be >= 1")
    idx = np.arange((transient_periods + 1) * samples_per_period - 1, samples.shape[0], samples_per_period)
    return samples[idx]


def poincare_period(
    points: np.ndarray, scales: np.ndarray | float, *, max_period: int = 32, tolerance: float = 1e-4
) -> int | None:
    """Smallest n <= max_period with |P_{k+n} - P_k| / scale < tolerance for every k.

    ``points`` (m, d); ``scales`` (d,) or a scalar makes the coordinates comparable (e.g.
    half backlash for z, that times the highest natural frequency for z'). None when no
    period up to ``max_period`` fits (needs m > 2 max_period to be meaningful).
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim == 1:
        pts = pts[:, None]
    scaled = pts / np.asarray(scales, dtype=np.float64)
    m = scaled.shape[0]
    for n in range(1, min(max_period, m // 2) + 1):
        if np.max(np.abs(scaled[n:] - scaled[:-n])) < tolerance:
            return n
    return None


@dataclass(frozen=True)
class Regime:
    """Regime of a steady response: ``label`` is "period-n", "quasi-periodic", "chaotic" or
    "unresolved" (no period up to the limit yet a negative exponent: a long transient or a
    period above the limit); ``period`` is n for period-n."""

    label: str
    period: int | None
    exponent_per_period: float


def classify_regime(
    points: np.ndarray,
    scales: np.ndarray | float,
    exponent_per_period: float,
    *,
    max_period: int = 32,
    tolerance: float = 1e-4,
    chaos_threshold: float = 0.01,
) -> Regime:
    """Label from the Poincaré set and the largest Lyapunov exponent (per forcing period).

    period-n if the set repeats after n periods (:func:`poincare_period`); otherwise chaotic
    when the exponent exceeds ``chaos_threshold`` (sensitive dependence), quasi-periodic when
    it is within +-threshold of zero (neutral direction along an invariant torus), and
    "unresolved" when it is clearly negative (an attracting orbit not yet settled, or of a
    period above ``max_period``).
    """
    period = poincare_period(points, scales, max_period=max_period, tolerance=tolerance)
    if period is not None:
        return Regime(f"period-{period}", period, float(exponent_per_period))
    if not math.isfinite(exponent_per_period):
        return Regime("unresolved", None, float(exponent_per_period))
    if exponent_per_period > chaos_threshold:
        return Regime("chaotic", None, float(exponent_per_period))
    if exponent_per_period >= -chaos_threshold:
        return Regime("quasi-periodic", None, float(exponent_per_period))
    return Regime("unresolved", None, float(exponent_per_period))


def amplitude_spectrum(signal: np.ndarray, sample_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum with a Hann window (amplitude-corrected, mean removed).

    Returns frequencies (Hz) and amplitudes (units of the signal), each shape (n//2 + 1,);
    a sinusoid of amplitude A on a bin reads A.
    """
    x = np.asarray(signal, dtype=np.float64)
    x = x - x.mean()
    window = np.hanning(x.size)
    spectrum = np.fft.rfft(x * window)
    amplitude = 2.0 * np.abs(spectrum) / window.sum()
    return np.fft.rfftfreq(x.size, 1.0 / sample_rate), amplitude


def order_frequencies(shaft_frequency: float, teeth: int, max_frequency: float) -> dict[str, np.ndarray]:
    """Shaft orders k f_s and mesh orders k Z f_s (Hz) up to ``max_frequency``."""
    shaft = shaft_frequency * np.arange(1, int(max_frequency / shaft_frequency) + 1)
    mesh_hz = teeth * shaft_frequency
    mesh = mesh_hz * np.arange(1, int(max_frequency / mesh_hz) + 1)
    return {"shaft": shaft, "mesh": mesh}


def spectral_peaks(amplitudes: np.ndarray, *, floor_db: float = -40.0) -> np.ndarray:
    """Indices of local maxima above ``floor_db`` dB relative to the largest amplitude (DC excluded)."""
    a = np.asarray(amplitudes, dtype=np.float64)
    if a.size < 3:
        return np.zeros(0, dtype=np.int64)
    top = a[1:].max()
    if top <= 0:
        return np.zeros(0, dtype=np.int64)
    floor = top * 10 ** (floor_db / 20)
    inner = (a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]) & (a[1:-1] > floor)
    return np.flatnonzero(inner) + 1


def modulation_frequencies(
    frequencies: np.ndarray, amplitudes: np.ndarray, mesh_frequency: float, *, floor_db: float = -40.0, bins: int = 2
) -> np.ndarray:
    """Spectral peaks (Hz) above the floor that are not mesh harmonics (within ``bins`` bins).

    A response periodic at the mesh period has only mesh harmonics; sub-harmonics,
    shaft-rate sidebands, combination tones and broadband chaos all add peaks here.
    """
    idx = spectral_peaks(amplitudes, floor_db=floor_db)
    f = frequencies[idx]
    df = frequencies[1] - frequencies[0]
    order = np.round(f / mesh_frequency)
    on_mesh = (order >= 1) & (np.abs(f - order * mesh_frequency) <= bins * df)
    return f[~on_mesh]


def waterfall(frequencies: list[np.ndarray], amplitudes: list[np.ndarray], grid: np.ndarray) -> np.ndarray:
    """Spectra of a speed sweep on a common frequency grid (Hz): shape (n_speeds, grid.size)."""
    return np.vstack([np.interp(grid, f, a, right=0.0) for f, a in zip(frequencies, amplitudes, strict=True)])


def bifurcation_data(parameter: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flatten Poincaré values over a sweep: ``points`` (n_param, m) -> (x, y), each (n_param * m,)."""
    pts = np.asarray(points)
    return np.repeat(np.asarray(parameter, dtype=np.float64), pts.shape[1]), pts.reshape(-1)


@dataclass(frozen=True)
class StartUp:
    """Start-up statistics from an event log.

    ``impacts_before_first_mesh``: impacts before the first onset of meshing;
    ``time_to_stable`` (s): the last impact or separation, if the teeth then stay in mesh for
    at least the hold time to the end of the record, else None; ``impacts_before_stable``:
    all impacts up to then (None if never stable); ``disengagements``: separations before it.
    """

    impacts_before_first_mesh: int
    time_to_stable: float | None
    impacts_before_stable: int | None
    disengagements: int | None
    total_impacts: int


def start_up_statistics(
    event_times: np.ndarray, event_kinds: np.ndarray, record_end: float, hold_time: float
) -> StartUp:
    """Statistics of the start-up from the event log (times s, kinds IMPACT/MESH/SEPARATION)."""
    t = np.asarray(event_times, dtype=np.float64)
    kinds = np.asarray(event_kinds)
    impacts = t[kinds == IMPACT]
    meshes = t[kinds == MESH]
    first_mesh = meshes[0] if meshes.size else math.inf
    before_mesh = int(np.sum(impacts < first_mesh))
    losing = t[(kinds == IMPACT) | (kinds == SEPARATION)]
    last = float(losing.max()) if losing.size else 0.0
    stable = meshes.size > 0 and meshes.max() >= last and record_end - last >= hold_time
    if not stable:
        return StartUp(before_mesh, None, None, None, int(impacts.size))
    separations = int(np.sum(kinds == SEPARATION))
    return StartUp(before_mesh, last, int(impacts.size), separations, int(impacts.size))
