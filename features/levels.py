"""Per-level features shared by every multiresolution method (wavelet MRA, mrDMD, ...).

Input: components (L, m), one row per level of a decomposition of an m-sample window sampled
at fs (Hz), plus the shaft frequency f_s (Hz) and the tooth count Z of the gear on that shaft.
Keys are ``f"{method}.{level}.{feature}"`` with level = 1..L, except that the last row is
labelled ``last_label`` when given (e.g. "approx" for the wavelet approximation, "residual"
for an mrDMD remainder).

Features of one level c (c_k, k = 0..m-1; unit u of the signal):

- energy       = sum_k c_k^2 / fs                                            [u^2 s]
- energy_share = energy / sum over all rows of energy (the rows need not be orthogonal, so
  this is a share of the components' total, not of the window's energy)
- rms          = sqrt(mean c^2)                                              [u]
- kurtosis     = m4 / m2^2 about the mean (Pearson; sinusoid 1.5, Gaussian 3); NaN if c is constant
- crest_factor = max|c| / rms
- sv1..svK     = sigma_i(H_c) / sqrt(d n): leading singular values of the level's time-delay
  embedding H_c (d x n, n = m - d + 1, H[i, k] = c[i + k]), normalised so that a tone of
  amplitude a spanning many periods gives sv1 = sv2 = a/2 and sv3 = 0 (summed over all i,
  sv_i^2 is the mean square of H's entries). Computed by randomized block Lanczos on the Gram operator
  H^T H applied implicitly by FFT correlation (block K + 3 from a fixed seed, depth 4), so
  no d x n matrix is formed; deterministic; exact for a few tones; for a flat (white-noise)
  spectrum, whose leading values are tightly clustered, sv1 is about 1 % and sv3 up to
  about 6 % low (:func:`hankel_singular_values`).
- dominant_frequency = peak of the Hann-windowed amplitude spectrum (DC bin excluded),
  refined by a parabola through the log-magnitudes of the peak bin and its neighbours  [Hz]
- dominant_order = dominant_frequency / f_s                                  [shaft orders]
- mesh_amplitude = sum_{h=1..H} A(h Z f_s)
- sideband_amplitude = sum_{h=1..H} sum_{k=1..K_sb} A((h Z - k) f_s) + A((h Z + k) f_s)
  with A the window-corrected tone amplitude of :func:`gearcm.features.spectral.tone_amplitudes`,
  H = mesh_harmonics (3), K_sb = sideband_orders (2); terms at or above Nyquist are left out
  (NaN if none is left)                                                      [u]
- damage_index = "the change in a level's content once per revolution": with the shaft
  angle phi_k = 2 pi f_s k / fs (mod 2 pi) split into B equal bins (angle_bins, 64),
  e_b = mean of c_k^2 over the samples in bin b (the revolution-synchronous mean power at
  that angle), and::

      damage_index = max_b e_b / ((1/B) sum_b e_b)

  1 for a level whose power does not depend on shaft angle (exactly 1 for |c| constant;
  for noise, 1 plus the sampling scatter of the bin means), B when all of the level's
  power falls in one angle bin (an isolated once-per-revolution transient). NaN for an
  all-zero level.
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from .spectral import ToneAmplitudes

__all__ = [
    "LevelFeatures",
    "HankelSingularValues",
    "level_features",
    "level_feature_names",
    "hankel_singular_values",
    "damage_index",
]

_FEATURES_BEFORE_SV = ("energy", "energy_share", "rms", "kurtosis", "crest_factor")
_FEATURES_AFTER_SV = (
    "dominant_frequency",
    "dominant_order",
    "mesh_amplitude",
    "sideband_amplitude",
    "damage_index",
)


def _labels(L: int, last_label: str | None) -> list[str]:
    labels = [str(i) for i in range(1, L + 1)]
    if last_label is not None:
        labels[-1] = last_label
    return labels


def level_feature_names(
    n_components: int, method: str, *, singular_values: int = 3, last_label: str | None = None
) -> list[str]:
    """Keys of :func:`level_features` in order."""
    feats = list(_FEATURES_BEFORE_SV) + [f"sv{i}" for i in range(1, singular_values + 1)] + list(_FEATURES_AFTER_SV)
    return [f"{method}.{lab}.{f}" for lab in _labels(n_components, last_label) for f in feats]


def _fft_len(n: int) -> int:
    """Smallest of 2^k, 3 * 2^k, 5 * 2^k >= n (faster in pocketfft than most 5-smooth sizes)."""
    return min(c * 2 ** max(int(np.ceil(np.log2(max(n, 1) / c))), 0) for c in (1, 3, 5))


def _orthonormal_rows(Y: np.ndarray, passes: int = 2) -> np.ndarray:
    """Orthonormal basis (as rows) of the row space of Y (r, L): eigen-decomposition of the
    r x r Gram matrix, directions below 1e-10 of the largest dropped (rank-deficient blocks
    are common: a level holding one tone has rank 2)."""
    Q = Y
    for _ in range(passes):
        lam, V = np.linalg.eigh(Q @ Q.T)
        if lam.size == 0 or not lam[-1] > 0:
            return Q[:0]
        keep = lam > 1e-10 * lam[-1]
        Q = (V[:, keep] / np.sqrt(lam[keep])).T @ Q
    return Q


class HankelSingularValues:
    """:func:`hankel_singular_values` for signals of one length and delay: the FFT size, the
    starting block and its spectrum are set up once and reused by every call (the numbers
    are those of the function, bit for bit).

    Parameters
    ----------
    n_samples : int
        Signal length m.
    delay : int
        d, 1 <= d <= m; H is d x (m - d + 1).
    k, block, krylov_depth, seed
        As :func:`hankel_singular_values`.
    """

    def __init__(
        self, n_samples: int, delay: int, k: int = 3, *, block: int | None = None, krylov_depth: int = 4, seed: int = 0
    ):
        m, d = int(n_samples), int(delay)
        if not 1 <= d <= m:
            raise ValueError(f"delay must be in 1..{m}, got {delay!r}")
        self.n_samples, self.delay, self.k, self.krylov_depth = m, d, int(k), int(krylov_depth)
        n = m - d + 1
        self._small, self._big = min(d, n), max(d, n)
        b = min(k + 3 if block is None else int(block), self._small)
        self._fft_size = _fft_len(m)
        omega = np.random.default_rng(seed).standard_normal((b, self._small))
        self._start = _orthonormal_rows(omega)
        self._start_spectrum = sfft.rfft(self._start, self._fft_size, axis=-1)  # the same for every signal

    def __call__(self, signals: np.ndarray) -> np.ndarray:
        """sigma_1..sigma_k of the Hankel matrix of each row of ``signals`` (..., m): (..., k)."""
        x = np.atleast_2d(np.asarray(signals, dtype=float))
        lead = np.asarray(signals).shape[:-1]
        if x.shape[-1] != self.n_samples:
            raise ValueError(f"signals: expected {self.n_samples} samples on the last axis, got {x.shape[-1]}")
        N, small, big = self._fft_size, self._small, self._big
        out = np.zeros((x.shape[0], self.k))
        for row, sig in enumerate(x):
            conj_spectrum = np.conj(sfft.rfft(sig, N))

            # (H v)[i] = sum_j x[i + j] v[j] and (H^T u)[j] = sum_i x[i + j] u[i] are the same
            # cross-correlation of x with the vector, read over the first d or n lags
            def corr(spectrum_of_v, length, conj_x=conj_spectrum):
                product = np.multiply(conj_x, spectrum_of_v, out=spectrum_of_v)
                return sfft.irfft(np.conj(product, out=product), N, axis=-1)[:, :length]

            basis = [self._start]
            images = []
            for step in range(self.krylov_depth):
                spectrum = self._start_spectrum.copy() if step == 0 else sfft.rfft(basis[-1], N, axis=-1)
                W = corr(sfft.rfft(corr(spectrum, big), N, axis=-1), small)  # G V
                images.append(W)
                if step == self.krylov_depth - 1:
                    break
                allv = np.concatenate(basis, axis=0)
                for _ in range(2):  # full reorthogonalisation
                    W = W - (W @ allv.T) @ allv
                nxt = _orthonormal_rows(W)
                if nxt.shape[0] == 0:
                    break
                basis.append(nxt)
            V = np.concatenate(basis[: len(images)], axis=0)
            T = V @ np.concatenate(images, axis=0).T
            lam = np.linalg.eigvalsh(0.5 * (T + T.T))[::-1]
            s = np.sqrt(np.maximum(lam, 0.0))
            out[row, : min(self.k, s.size)] = s[: self.k]
        return out.reshape(lead + (self.k,))


def hankel_singular_values(
    signals: np.ndarray,
    delay: int,
    k: int = 3,
    *,
    block: int | None = None,
    krylov_depth: int = 4,
    seed: int = 0,
) -> np.ndarray:
    """Leading singular values sigma_1..sigma_k of the Hankel matrix H (d x n,
    H[i, j] = x[i + j], n = m - d + 1) of each row of ``signals`` (..., m): (..., k).

    Randomized block Lanczos (Golub & Underwood 1977; Musco & Musco 2015) on the Gram
    operator G = H^T H (or H H^T, whichever side is shorter), with full
    reorthogonalisation: a Gaussian block Omega (b = k + 3 vectors, fixed seed), the Krylov
    space span{Omega, G Omega, ..., G^(q-1) Omega} (q = krylov_depth), and the Ritz values
    of G on it (sigma_i^2). G v is two FFT cross-correlations of the signal, O(m log m) per
    vector, q b vectors in all; no d x n matrix is formed. Exact to rounding when H has rank
    < b (a few tones). Ritz values never exceed the true ones; for a flat (white-noise)
    spectrum sigma_1 comes out about 1 % and sigma_3 up to about 6 % low at depth 4. Not normalised (the
    per-level feature divides by sqrt(d n)). For many signals of one size, build a
    :class:`HankelSingularValues` once.
    """
    x = np.asarray(signals, dtype=float)
    plan = HankelSingularValues(x.shape[-1], delay, k, block=block, krylov_depth=krylov_depth, seed=seed)
    return plan(x)


def damage_index(component: np.ndarray, sample_rate: float, shaft_frequency: float, bins: int = 64) -> np.ndarray:
    """Peak-to-mean ratio of the angle-binned mean power (module docstring) of each row of
    ``component`` (..., m): (...). Bins that no sample falls in are ignored."""
    c = np.atleast_2d(np.asarray(component, dtype=float))
    lead = np.asarray(component).shape[:-1]
    m = c.shape[-1]
    phase = (shaft_frequency / sample_rate) * np.arange(m)
    b = np.floor((phase - np.floor(phase)) * bins).astype(int)
    b = np.minimum(b, bins - 1)
    counts = np.bincount(b, minlength=bins).astype(float)
    used = counts > 0
    power = np.stack([np.bincount(b, weights=row * row, minlength=bins) for row in c])
    means = power[:, used] / counts[used]
    avg = means.mean(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(avg > 0, means.max(axis=1) / avg, np.nan)
    return out.reshape(lead)


def _dominant_frequency(c: np.ndarray, sample_rate: float) -> np.ndarray:
    m = c.shape[-1]
    w = np.hanning(m + 1)[:-1] if m > 1 else np.ones(1)
    spec = np.abs(np.fft.rfft(c * w, axis=-1))
    spec[:, 0] = 0.0
    k = np.argmax(spec, axis=1)
    out = np.full(c.shape[0], np.nan)
    for row, kk in enumerate(k):
        if spec[row, kk] <= 0:
            continue
        delta = 0.0
        if 1 <= kk < spec.shape[1] - 1 and spec[row, kk - 1] > 0 and spec[row, kk + 1] > 0:
            a, b0, g = np.log(spec[row, kk - 1 : kk + 2])
            denom = a - 2 * b0 + g
            if denom < 0:
                delta = 0.5 * (a - g) / denom
        out[row] = (kk + delta) * sample_rate / m
    return out


class LevelFeatures:
    """Per-level features (module docstring) of (L, m) decompositions of one window size.

    The per-size work (the tone-amplitude basis, the Hankel singular values' FFT size and
    starting block) is done once, so that every window of a record reuses it; the numbers
    are those of :func:`level_features`.

    Parameters
    ----------
    n_samples : int
        Window length m, samples.
    sample_rate, shaft_frequency : float
        Hz.
    teeth : int
        Z of the gear on the monitored shaft.
    method : str
        Key prefix ("wavelet", "mrdmd", ...).
    singular_values : int
        K, leading singular values kept (sv1..svK).
    delay : int, optional
        d of the per-level embedding (the Table 5 delay); None: (m + 1) // 2.
    last_label : str, optional
        Label of the last row ("approx", "residual"); None: its level number.
    mesh_harmonics, sideband_orders, angle_bins : int
        H, K_sb and B of the module docstring.
    """

    def __init__(
        self,
        n_samples: int,
        sample_rate: float,
        shaft_frequency: float,
        teeth: int,
        *,
        method: str,
        singular_values: int = 3,
        delay: int | None = None,
        last_label: str | None = None,
        mesh_harmonics: int = 3,
        sideband_orders: int = 2,
        angle_bins: int = 64,
    ):
        m = int(n_samples)
        self.n_samples, self.sample_rate, self.shaft_frequency = m, float(sample_rate), float(shaft_frequency)
        self.method, self.singular_values, self.last_label = method, int(singular_values), last_label
        self.delay = (m + 1) // 2 if delay is None else int(delay)
        self.angle_bins = int(angle_bins)
        mesh_f = np.arange(1, mesh_harmonics + 1) * teeth * shaft_frequency
        ks = np.arange(1, sideband_orders + 1) * shaft_frequency
        sb_f = np.r_[(mesh_f[:, None] - ks).ravel(), (mesh_f[:, None] + ks).ravel()]
        self._n_mesh = mesh_f.size
        self._tones = ToneAmplitudes(m, sample_rate, np.r_[mesh_f, sb_f])
        self._hankel = HankelSingularValues(m, self.delay, self.singular_values)

    def __call__(self, components: np.ndarray) -> dict[str, float]:
        """Feature dict of ``components`` (L, m), keys in :func:`level_feature_names` order."""
        c = np.asarray(components, dtype=float)
        if c.ndim != 2 or c.shape[1] != self.n_samples:
            raise ValueError(f"components must be (levels, {self.n_samples}), got shape {c.shape}")
        L, m = c.shape
        d = self.delay
        sample_rate, shaft_frequency = self.sample_rate, self.shaft_frequency
        labels = _labels(L, self.last_label)

        sq = c * c
        energy = sq.sum(axis=1) / sample_rate
        total = energy.sum()
        share = energy / total if total > 0 else np.full(L, np.nan)
        ms = sq.mean(axis=1)
        rms = np.sqrt(ms)
        centred = c - c.mean(axis=1, keepdims=True)
        m2 = np.mean(centred**2, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            kurt = np.where(m2 > 0, np.mean(centred**4, axis=1) / m2**2, np.nan)
            crest = np.where(rms > 0, np.max(np.abs(c), axis=1) / rms, np.nan)
        # k = 0 (``[features] singular_values = 0``) leaves out the costliest feature: the
        # Lanczos iterations are about two thirds of a window's time
        sv = self._hankel(c) / np.sqrt(d * (m - d + 1)) if self.singular_values else np.zeros((L, 0))
        dom = _dominant_frequency(c, sample_rate)

        amps = self._tones(c)
        mesh_amp = amps[:, : self._n_mesh]
        sb_amp = amps[:, self._n_mesh :]

        def _nansum(a):
            ok = np.isfinite(a)
            return np.where(ok.any(axis=1), np.where(ok, a, 0.0).sum(axis=1), np.nan)

        mesh_sum, sb_sum = _nansum(mesh_amp), _nansum(sb_amp)
        dmg = damage_index(c, sample_rate, shaft_frequency, self.angle_bins)

        out: dict[str, float] = {}
        for i, lab in enumerate(labels):
            p = f"{self.method}.{lab}."
            out[p + "energy"] = float(energy[i])
            out[p + "energy_share"] = float(share[i])
            out[p + "rms"] = float(rms[i])
            out[p + "kurtosis"] = float(kurt[i])
            out[p + "crest_factor"] = float(crest[i])
            for j in range(self.singular_values):
                out[p + f"sv{j + 1}"] = float(sv[i, j])
            out[p + "dominant_frequency"] = float(dom[i])
            out[p + "dominant_order"] = float(dom[i] / shaft_frequency)
            out[p + "mesh_amplitude"] = float(mesh_sum[i])
            out[p + "sideband_amplitude"] = float(sb_sum[i])
            out[p + "damage_index"] = float(dmg[i])
        return out


def level_features(
    components: np.ndarray,
    sample_rate: float,
    shaft_frequency: float,
    teeth: int,
    *,
    method: str,
    singular_values: int = 3,
    delay: int | None = None,
    last_label: str | None = None,
    mesh_harmonics: int = 3,
    sideband_orders: int = 2,
    angle_bins: int = 64,
) -> dict[str, float]:
    """Per-level feature dict of a (L, m) decomposition (module docstring).

    sample_rate, shaft_frequency in Hz; teeth Z; method: key prefix ("wavelet", "mrdmd",
    ...); delay: d of the per-level embedding (Table 5 delay; None: (m + 1) // 2). For many
    windows of one size, build a :class:`LevelFeatures` once.
    """
    c = np.asarray(components, dtype=float)
    if c.ndim != 2:
        raise ValueError(f"components must be (levels, m), got shape {c.shape}")
    return LevelFeatures(
        c.shape[1],
        sample_rate,
        shaft_frequency,
        teeth,
        method=method,
        singular_values=singular_values,
        delay=delay,
        last_label=last_label,
        mesh_harmonics=mesh_harmonics,
        sideband_orders=sideband_orders,
        angle_bins=angle_bins,
    )(c)
