"""Wavelet multiresolution analysis (MRA) of a vibration window, plain and time-delay embedded.

Plain MRA (:func:`wavelet_components`)
--------------------------------------
A window ``x`` (m samples) is decomposed with PyWavelets' multilevel DWT
(``pywt.wavedec(x, wavelet, mode, level=L)`` -> ``[cA_L, cD_L, ..., cD_1]``) and each
coefficient set is synthesised alone (``pywt.waverec`` with all other sets zeroed, output
cropped to m samples; Percival & Mofjeld 1997, sec. 2.2, as ``pywt.mra(transform="dwt")``).
Row ``l - 1`` (l = 1..L) is the detail of level l (band about fs/2^(l+1) .. fs/2^l), row L is
the level-L approximation (0 .. fs/2^(L+1)). Synthesis is linear and ``waverec`` inverts
``wavedec``, so the rows sum to the window (to rounding).

Time-delay-embedded MRA (:func:`embedded_wavelet_components`)
------------------------------------------------------------
"Apply it to the time-delay-embedded window, giving 8 per-level components" is defined as
follows. With delay d the embedding (Hankel) matrix of the window is H (d x n, n = m - d + 1),
``H[i, k] = x[i + k]``: column k is ``x[k : k + d]`` and row i is the n-sample sub-window
``x_i = x[i : i + n]``. Each row is decomposed by the plain MRA above (row length n, so the
level limit is ``pywt.dwt_max_level(n, filter_len)``) and each level is mapped back to the
window by anti-diagonal (Hankel) averaging::

    y_c[t] = (1 / N_t) * sum_{i + k = t} MRA_c(x_i)[k],
    N_t = min(t, d - 1) - max(0, t - n + 1) + 1                       (t = 0..m-1)

This is the MRA averaged over the d translates of an n-sample analysis window (a
translation-averaged, "cycle-spun" MRA, Coifman & Donoho 1995): every sample is seen at every
position it occupies in a row, so the decimation phase and the row-boundary treatment are
averaged out. Averaging is linear, so the components still sum to the window.

Fast exact algorithm. For one component c (level l, step s = 2^l) the row MRA is
``MRA_c(x_i) = sum_j r_j <a_j, x_i>`` over the coefficients j of that level, with analysis
functionals a_j and synthesis functions r_j (both n-vectors, found once by probing
PyWavelets' single-level ``dwt``/``idwt`` and chaining the sparse stage matrices, so every mode
and wavelet of PyWavelets is reproduced exactly). Substituting, the Hankel sum is::

    sum_i MRA_c(x_i)[t - i] = sum_j (r_j * c_j)[t],   c_j[i] = sum_q a_j[q] x[i + q], 0 <= i < d

(``*`` a linear convolution, c_j the cross-correlation of the window with a_j kept for the
d rows that exist). Away from the row ends a_j and r_j are one prototype shifted by s per
coefficient (a_{j0+k}[q] = a_{j0}[q - s k]); for these interior coefficients the sum
collapses to a single correlation and a single convolution::

    sum_k (r_{j0+k} * c_{j0+k})[t] = sum_v r_{j0}[t - v] z[v] N[v],
    z = x correlated with a_{j0},   N[v] = #{k : 0 <= v - s k < d}

i.e. exactly the undecimated (a trous / stationary, Nason & Silverman 1995; ``pywt.swt``)
coefficient sequence z of that level, weighted by how many rows hold each shift. The few
coefficients per level touched by the row-end extension (about filter_len per side) are
added one by one by FFT correlation and convolution. The result equals the explicit
reference (:func:`embedded_wavelet_components_reference`: build H, decompose every row,
Hankel-average) to rounding, at O((L + B) m log m) cost instead of O(d n L) (B: boundary
coefficients in all levels, about 2 filter_len per level).

Relation to the SWT MRA: the interior term alone, divided by N_t, is the SWT MRA of the window
(``pywt.mra(transform="swt")`` up to its periodic wrap at the window ends); the boundary terms
are what the per-row extension adds. On a Table 5 window (n = 15,001, 8 levels, db8, where
about 29 of the 73 level-8 coefficients of a row touch its ends) the two differ by under
0.3 % (relative L2, window interior) in levels 1-6 and by 2-3 % in levels 7-8
(bench/features_wavelet.py). The exact path costs about 10 plain MRAs per window and
needs no power-of-two length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pywt
import scipy.fft as sfft
import scipy.sparse as sp

from .hankel import antidiagonal_average, antidiagonal_counts, delay_embedding

__all__ = [
    "WaveletParams",
    "EmbeddedWaveletPlan",
    "component_labels",
    "max_levels",
    "wavelet_components",
    "embedded_wavelet_components",
    "embedded_wavelet_components_reference",
    "plan_embedded_wavelet",
]


@dataclass(frozen=True)
class WaveletParams:
    """Wavelet MRA settings.

    wavelet: a discrete PyWavelets wavelet name (default Daubechies 8, filter length 16).
    mode: PyWavelets signal-extension mode (``pywt.Modes.modes``), default "symmetric".
    levels: number of detail levels L; the MRA has L + 1 components (details 1..L and the
    level-L approximation).
    """

    wavelet: str = "db8"
    mode: str = "symmetric"
    levels: int = 8

    def __post_init__(self) -> None:
        if self.wavelet not in pywt.wavelist(kind="discrete"):
            raise ValueError(
                f"wavelet {self.wavelet!r} is not a discrete PyWavelets wavelet (see pywt.wavelist(kind='discrete'))"
            )
        if self.mode not in pywt.Modes.modes:
            raise ValueError(f"mode {self.mode!r} is not one of {pywt.Modes.modes}")
        if int(self.levels) != self.levels or self.levels < 1:
            raise ValueError(f"levels must be a positive integer, got {self.levels!r}")

    @property
    def filter_length(self) -> int:
        """Length of the decomposition filters (16 for db8)."""
        return pywt.Wavelet(self.wavelet).dec_len


def component_labels(params: WaveletParams) -> tuple[str, ...]:
    """Labels of the MRA rows: "1".."L" for the details, "approx" for the approximation."""
    return tuple(str(level) for level in range(1, params.levels + 1)) + ("approx",)


def max_levels(length: int, params: WaveletParams) -> int:
    """``pywt.dwt_max_level(length, filter_length)``: the deepest level whose coefficients
    are not all affected by the boundary extension."""
    return int(pywt.dwt_max_level(int(length), params.filter_length))


def _check_levels(length: int, params: WaveletParams, what: str) -> None:
    limit = max_levels(length, params)
    if params.levels > limit:
        raise ValueError(
            f"levels={params.levels} exceeds pywt.dwt_max_level={limit} for {what} "
            f"(wavelet {params.wavelet!r}, filter length {params.filter_length}); use at most "
            f"{limit} levels or a longer window"
        )


def _as_signal(signal: np.ndarray, name: str = "signal") -> np.ndarray:
    x = np.asarray(signal, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional (m,), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return x


def _mra_rows(rows: np.ndarray, params: WaveletParams) -> np.ndarray:
    """Plain MRA along the last axis: rows (..., m) -> (L + 1, ..., m)."""
    m = rows.shape[-1]
    L = params.levels
    coeffs = pywt.wavedec(rows, params.wavelet, mode=params.mode, level=L, axis=-1)
    # coeffs = [cA_L, cD_L, ..., cD_1]; component index c: detail level c + 1, c = L: approx.
    position = {c: L - c for c in range(L)}  # detail level c+1 sits at coeffs[L - c]
    position[L] = 0
    out = np.empty((L + 1,) + rows.shape, dtype=float)
    for c in range(L + 1):
        keep = position[c]
        alone = [a if i == keep else np.zeros_like(a) for i, a in enumerate(coeffs)]
        out[c] = pywt.waverec(alone, params.wavelet, mode=params.mode, axis=-1)[..., :m]
    return out


def wavelet_components(signal: np.ndarray, params: WaveletParams = WaveletParams()) -> np.ndarray:
    """Additive DWT multiresolution components of a window.

    signal: (m,) samples (any unit). Returns (L + 1, m) in the signal's unit: rows 0..L-1 are
    the details of levels 1..L, row L the level-L approximation; they sum to the signal.
    Raises ValueError if ``params.levels`` exceeds ``pywt.dwt_max_level(m, filter_length)``.
    """
    x = _as_signal(signal)
    _check_levels(x.size, params, f"window length {x.size}")
    return _mra_rows(x, params)


def _check_delay(m: int, delay: int) -> int:
    if int(delay) != delay or not 1 <= delay <= m:
        raise ValueError(f"delay must be an integer in 1..{m} (window length), got {delay!r}")
    return int(delay)


def embedded_wavelet_components_reference(
    window: np.ndarray, delay: int, params: WaveletParams = WaveletParams()
) -> np.ndarray:
    """Reference path of :func:`embedded_wavelet_components`, for small windows only.

    Builds the explicit embedding H (d x n), decomposes every row with the plain MRA and
    Hankel-averages each level: O(d n) memory per level. Returns (L + 1, m).
    """
    x = _as_signal(window, "window")
    d = _check_delay(x.size, delay)
    n = x.size - d + 1
    _check_levels(n, params, f"embedded row length n={n} (window length m={x.size}, delay d={d})")
    H = np.array(delay_embedding(x, d))
    return antidiagonal_average(_mra_rows(H, params))


# --------------------------------------------------------------------------------------
# Fast exact path: probing PyWavelets' stage operators, interior/boundary split.
# --------------------------------------------------------------------------------------


def _probe_linear(func, n_in: int, ratio: float, spacing: int) -> sp.csr_matrix:
    """Sparse matrix of a banded linear map ``func`` ((B, n_in) -> (B, n_out), row-wise).

    Columns within ``spacing`` of either end are probed one by one; the interior columns by
    ``spacing`` combs of impulses ``spacing`` apart. A comb response at output o is
    attributed to the comb impulse nearest to the input position that o reads (estimated
    from an interior impulse and the rate ``ratio`` = inputs per output), which is exact
    while each output reads fewer than spacing/2 inputs either side of that position. The
    assembled matrix is checked against ``func`` on random inputs.
    """
    S = int(spacing)
    edge = np.unique(np.r_[np.arange(min(S, n_in)), np.arange(max(n_in - S, 0), n_in)])
    interior_cols = np.arange(S, n_in - S) if n_in > 2 * S else np.zeros(0, dtype=int)
    rows_idx, cols_idx, vals = [], [], []

    probes = np.zeros((edge.size, n_in))
    probes[np.arange(edge.size), edge] = 1.0
    resp = func(probes)
    n_out = resp.shape[-1]
    r, o = np.nonzero(resp)
    rows_idx.append(o)
    cols_idx.append(edge[r])
    vals.append(resp[r, o])

    if interior_cols.size:
        q0 = interior_cols[interior_cols.size // 2]
        impulse = np.zeros((1, n_in))
        impulse[0, q0] = 1.0
        hit = np.nonzero(func(impulse)[0])[0]
        o_mid = 0.5 * (hit.min() + hit.max())
        combs = np.zeros((S, n_in))
        combs[interior_cols % S, interior_cols] = 1.0
        resp = func(combs)
        r, o = np.nonzero(resp)
        expected = q0 + (o - o_mid) * ratio
        # nearest comb member q = r (mod S) to the expected position, restricted to interior
        q = r + S * np.round((expected - r) / S).astype(int)
        q = np.clip(q, interior_cols[0], interior_cols[-1])
        q = r + S * np.round((q - r) / S).astype(int)
        ok = (q >= interior_cols[0]) & (q <= interior_cols[-1])
        rows_idx.append(o[ok])
        cols_idx.append(q[ok])
        vals.append(resp[r[ok], o[ok]])

    A = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows_idx), np.concatenate(cols_idx))),
        shape=(n_out, n_in),
    )
    A.sum_duplicates()
    rng = np.random.default_rng(12345)
    test = rng.standard_normal((2, n_in))
    expect = func(test)
    got = (A @ test.T).T
    scale = np.max(np.abs(expect)) + 1.0
    if np.max(np.abs(got - expect)) > 1e-9 * scale:
        raise RuntimeError("probing the PyWavelets stage operator failed (non-banded map?)")
    return A


def _stage_operators(n: int, params: WaveletParams):
    """Sparse analysis and synthesis matrices of every component for rows of length n.

    Returns (analysis, synthesis): lists over components c = 0..L (details 1..L, approx) of
    CSR matrices A_c (n_c x n) with cD/cA = A_c @ row, and R_c (n x n_c) with
    component_c = R_c @ coefficients, reproducing ``_mra_rows`` exactly.
    """
    w, mode, L = params.wavelet, params.mode, params.levels
    F = params.filter_length
    S = 2 * F + 4
    lengths = [n]
    H, G = [], []
    for _ in range(L):
        N = lengths[-1]
        H.append(_probe_linear(lambda X: pywt.dwt(X, w, mode=mode, axis=-1)[0], N, 2.0, S))
        G.append(_probe_linear(lambda X: pywt.dwt(X, w, mode=mode, axis=-1)[1], N, 2.0, S))
        lengths.append(H[-1].shape[0])
    # synthesis stages: idwt from level-s coefficients (length N_s) to length Ntilde_{s-1}
    SA, SD = [], []
    for s in range(1, L + 1):
        N = lengths[s]
        SA.append(_probe_linear(lambda C: pywt.idwt(C, None, w, mode=mode, axis=-1), N, 0.5, S))
        SD.append(_probe_linear(lambda C: pywt.idwt(None, C, w, mode=mode, axis=-1), N, 0.5, S))

    def trim(s: int) -> sp.csr_matrix:
        # waverec trims the running approximation (length Ntilde_s) to len(cD_s) = N_s
        out_len = SA[s].shape[0]  # Ntilde_s, output of the stage from level s + 1
        N = lengths[s]
        if out_len not in (N, N + 1):
            raise RuntimeError("unexpected PyWavelets coefficient lengths")
        return sp.eye(N, out_len, format="csr")

    analysis, synthesis = [], []
    chain = sp.eye(n, format="csr")  # H_{s} ... H_1
    chains = []
    for s in range(L):
        chains.append(chain)
        chain = (H[s] @ chain).tocsr()
    for level in range(1, L + 1):
        analysis.append((G[level - 1] @ chains[level - 1]).tocsr())
    analysis.append(chain)

    crop = sp.eye(n, SA[0].shape[0], format="csr")
    up = crop  # P * SA_1 T_1 * SA_2 T_2 ... (built incrementally)
    ups = []
    for s in range(1, L + 1):
        ups.append(up)
        if s < L:
            up = (up @ SA[s - 1] @ trim(s)).tocsr()
    for level in range(1, L + 1):
        synthesis.append((ups[level - 1] @ SD[level - 1]).tocsc())
    synthesis.append((ups[L - 1] @ SA[L - 1]).tocsc())
    return analysis, synthesis


def _row_support(A: sp.csr_matrix, j: int) -> tuple[int, np.ndarray]:
    """(start, dense values) of row j's support."""
    idx = A.indices[A.indptr[j] : A.indptr[j + 1]]
    val = A.data[A.indptr[j] : A.indptr[j + 1]]
    if idx.size == 0:
        return 0, np.zeros(1)
    lo = int(idx.min())
    dense = np.zeros(int(idx.max()) - lo + 1)
    dense[idx - lo] = val
    return lo, dense


def _shifted_copies(A: sp.csr_matrix, ref: int, step: int, tol: float) -> np.ndarray:
    """Boolean per row j: row j equals row ``ref`` shifted by step * (j - ref) columns."""
    start, proto = _row_support(A, ref)
    nnz = np.diff(A.indptr)
    rows = np.repeat(np.arange(A.shape[0]), nnz)
    u = A.indices - (start + step * (rows - ref))
    inside = (u >= 0) & (u < proto.size)
    ok = np.ones(A.shape[0], dtype=bool)
    ok[rows[~inside]] = False
    dense = np.zeros((A.shape[0], proto.size))
    dense[rows[inside], u[inside]] = A.data[inside]
    ok &= np.max(np.abs(dense - proto), axis=1) <= tol
    ok &= start + step * (np.arange(A.shape[0]) - ref) >= 0
    ok &= start + step * (np.arange(A.shape[0]) - ref) + proto.size <= A.shape[1]
    return ok


def _fft_length(n: int) -> int:
    """Smallest of 2^k, 3*2^k, 5*2^k that is >= n (faster in pocketfft than odd smooth sizes)."""
    sizes = []
    for c in (1, 3, 5):
        k = max(int(np.ceil(np.log2(max(n, 1) / c))), 0)
        while c * 2**k < n:
            k += 1
        sizes.append(c * 2**k)
    return int(min(sizes))


@dataclass(frozen=True)
class _BoundaryGroup:
    """Coefficients of one row end whose functionals are not shifted prototypes.

    a (B, W): analysis functionals on row columns q_lo..q_hi; r (B, Wr): synthesis functions
    on row samples p_lo..; kernel: rfft (fft_length) of sum_j r_j * flip(a_j) in row
    coordinates; a_hat, r_hat: their rfft of length ``tail_fft``.
    """

    q_lo: int
    q_hi: int
    p_lo: int
    kernel: np.ndarray
    a_hat: np.ndarray
    r_hat: np.ndarray
    tail_fft: int

    @property
    def width(self) -> int:
        return self.q_hi - self.q_lo + 1


@dataclass(frozen=True)
class _ComponentPlan:
    step: int  # 2^level: shift of the functionals between neighbouring coefficients
    n_interior: int
    n_boundary: int
    interior_analysis: np.ndarray  # rfft of the first interior a_j in row coordinates
    interior_synthesis: np.ndarray  # rfft of the first interior r_j in row coordinates
    groups: tuple[_BoundaryGroup, ...]


@dataclass(frozen=True)
class EmbeddedWaveletPlan:
    """Precomputed operators of :func:`embedded_wavelet_components` for one window length m,
    delay d and :class:`WaveletParams`; reuse it for every window of that size.
    """

    window_length: int
    delay: int
    params: WaveletParams
    fft_length: int
    counts: np.ndarray
    components: tuple[_ComponentPlan, ...]

    @property
    def row_length(self) -> int:
        return self.window_length - self.delay + 1

    @property
    def n_boundary(self) -> tuple[int, ...]:
        """Coefficients per component whose functionals touch a row end (handled one by one)."""
        return tuple(c.n_boundary for c in self.components)

    @property
    def n_interior(self) -> tuple[int, ...]:
        """Coefficients per component handled by the shift-invariant (SWT-like) term."""
        return tuple(c.n_interior for c in self.components)

    @property
    def nbytes(self) -> int:
        """Memory held by the plan's arrays (bytes)."""
        total = self.counts.nbytes
        for c in self.components:
            total += c.interior_analysis.nbytes + c.interior_synthesis.nbytes
            for g in c.groups:
                total += g.kernel.nbytes + g.a_hat.nbytes + g.r_hat.nbytes
        return total


def _boundary_group(a_items, r_items, N: int) -> _BoundaryGroup:
    q_lo = min(s for s, _ in a_items)
    q_hi = max(s + v.size - 1 for s, v in a_items)
    p_lo = min(s for s, _ in r_items)
    p_hi = max(s + v.size - 1 for s, v in r_items)
    W, Wr = q_hi - q_lo + 1, p_hi - p_lo + 1
    B = len(a_items)
    a = np.zeros((B, W))
    r = np.zeros((B, Wr))
    for j, ((sa, va), (sr, vr)) in enumerate(zip(a_items, r_items, strict=True)):
        a[j, sa - q_lo : sa - q_lo + va.size] = va
        r[j, sr - p_lo : sr - p_lo + vr.size] = vr
    P = _fft_length(2 * W + Wr)
    a_hat = np.conj(sfft.rfft(a, P, axis=-1))
    r_hat = sfft.rfft(r, P, axis=-1)
    # kernel k[delta] = sum_j sum_q r_j[delta + q] a_j[q] (row coordinates), so that the
    # Hankel sum over all lags is the window convolved with k; lags -(W-1)..Wr-1 of the local
    # cross-correlation sit at delta = lag + p_lo - q_lo.
    lags = np.arange(-(W - 1), Wr)
    local = sfft.irfft(np.sum(r_hat * a_hat, axis=0), P)[lags % P]
    k = np.zeros(N)
    np.add.at(k, (lags + p_lo - q_lo) % N, local)
    kernel = sfft.rfft(k)
    return _BoundaryGroup(
        q_lo=q_lo,
        q_hi=q_hi,
        p_lo=p_lo,
        kernel=kernel,
        a_hat=a_hat,
        r_hat=r_hat,
        tail_fft=P,
    )


def plan_embedded_wavelet(
    window_length: int, delay: int, params: WaveletParams = WaveletParams()
) -> EmbeddedWaveletPlan:
    """Precompute the embedded-MRA operators for windows of ``window_length`` samples.

    Raises ValueError if ``params.levels`` exceeds ``pywt.dwt_max_level`` for the embedded
    row length n = window_length - delay + 1.
    """
    m = int(window_length)
    d = _check_delay(m, delay)
    n = m - d + 1
    _check_levels(n, params, f"embedded row length n={n} (window length m={m}, delay d={d})")
    N = _fft_length(m)
    analysis, synthesis = _stage_operators(n, params)
    comps = []
    for c, (A, R) in enumerate(zip(analysis, synthesis, strict=True)):
        level = c + 1 if c < params.levels else params.levels
        step = 2**level
        Rt = R.T.tocsr()
        A.sort_indices()
        Rt.sort_indices()
        nc = A.shape[0]
        tol = 1e-12 * max(np.max(np.abs(A.data)), np.max(np.abs(Rt.data)))
        ref = nc // 2
        interior = _shifted_copies(A, ref, step, tol) & _shifted_copies(Rt, ref, step, tol)
        lo = hi = ref
        if interior[ref]:
            while lo > 0 and interior[lo - 1]:
                lo -= 1
            while hi < nc - 1 and interior[hi + 1]:
                hi += 1
            n_int = hi - lo + 1
        else:
            lo, hi, n_int = 0, -1, 0
        left = [j for j in range(0, lo)] if n_int else list(range(nc))
        right = [j for j in range(hi + 1, nc)] if n_int else []
        groups = []
        for side in (left, right):
            if side:
                groups.append(
                    _boundary_group([_row_support(A, j) for j in side], [_row_support(Rt, j) for j in side], N)
                )
        if n_int:
            a0 = np.zeros(N)
            s0, v0 = _row_support(A, lo)
            a0[s0 : s0 + v0.size] = v0
            r0 = np.zeros(N)
            s1, v1 = _row_support(Rt, lo)
            r0[s1 : s1 + v1.size] = v1
            ia, ir = sfft.rfft(a0), sfft.rfft(r0)
        else:
            ia = ir = np.zeros(N // 2 + 1, dtype=complex)
        comps.append(
            _ComponentPlan(
                step=step,
                n_interior=n_int,
                n_boundary=nc - n_int,
                interior_analysis=ia,
                interior_synthesis=ir,
                groups=tuple(groups),
            )
        )
    return EmbeddedWaveletPlan(
        window_length=m,
        delay=d,
        params=params,
        fft_length=N,
        counts=antidiagonal_counts(m, d).astype(float),
        components=tuple(comps),
    )


def _tail(group: _BoundaryGroup, segment: np.ndarray) -> np.ndarray:
    """sum_j r_j * c_j over a tail: c_j = correlation of ``segment`` with a_j (all lags
    -(W-1)..W-2 in circular layout, caller picks), returned as the (B, P) correlations."""
    P = group.tail_fft
    return sfft.irfft(sfft.rfft(segment, P)[None, :] * group.a_hat, P, axis=-1)


def embedded_wavelet_components(
    window: np.ndarray,
    delay: int,
    params: WaveletParams = WaveletParams(),
    *,
    plan: EmbeddedWaveletPlan | None = None,
) -> np.ndarray:
    """Translation-averaged MRA of the time-delay-embedded window (module docstring).

    window: (m,) samples; delay: d (samples, 1 <= d <= m; Table 5 uses 15 shaft revolutions).
    Returns (L + 1, m): Hankel-averaged row MRAs, rows = details 1..L then the approximation;
    they sum to the window. ``plan`` (from :func:`plan_embedded_wavelet` with the same m, d,
    params) skips the set-up. Raises ValueError if ``params.levels`` exceeds
    ``pywt.dwt_max_level`` of the row length n = m - d + 1.
    """
    x = _as_signal(window, "window")
    if plan is None:
        plan = plan_embedded_wavelet(x.size, delay, params)
    elif (plan.window_length, plan.delay, plan.params) != (x.size, delay, params):
        raise ValueError(
            f"plan is for m={plan.window_length}, d={plan.delay}, {plan.params}; got m={x.size}, d={delay}, {params}"
        )
    m, d, N = plan.window_length, plan.delay, plan.fft_length
    X = sfft.rfft(x, N)
    v = np.arange(N)
    out = np.empty((len(plan.components), m))
    for c, comp in enumerate(plan.components):
        total = np.zeros(N // 2 + 1, dtype=complex)
        if comp.n_interior:
            z = sfft.irfft(X * np.conj(comp.interior_analysis), N)
            s, K = comp.step, comp.n_interior
            hi = np.minimum(v // s, K - 1)
            lo = np.maximum(-((d - 1 - v) // s), 0)  # ceil((v - d + 1) / s)
            weight = np.maximum(hi - lo + 1, 0)
            total += sfft.rfft(z * weight) * comp.interior_synthesis
        corrections = []
        for g in comp.groups:
            # rows i in 0..d-1 read window samples q_lo .. d-1+q_hi only
            masked = np.zeros(N)
            masked[g.q_lo : d + g.q_hi] = x[g.q_lo : d + g.q_hi]
            total += sfft.rfft(masked) * g.kernel
            W, P = g.width, g.tail_fft
            # the masked correlation is also non-zero for the rows i = -(W-1)..-1 and
            # d..d+W-2 that do not exist: subtract their contributions
            left = _tail(g, x[g.q_lo : g.q_hi])[:, P - (W - 1) :]
            right = _tail(g, x[d + g.q_lo : d + g.q_hi])[:, : W - 1]
            for rows, first in ((left, -(W - 1)), (right, d)):
                conv = sfft.irfft(np.sum(sfft.rfft(rows, P, axis=-1) * g.r_hat, axis=0), P)
                corrections.append((first + g.p_lo, conv))
        y = sfft.irfft(total, N)
        for first, conv in corrections:
            pos = (first + np.arange(conv.size)) % N
            np.subtract.at(y, pos, conv)
        out[c] = y[:m]
    return out / plan.counts
