"""Multi-resolution dynamic mode decomposition (mrDMD) of a scalar signal on time-delay snapshots.

Method of seed 000 (Climaco, Garcke & Iza-Teran 2023): mrDMD (Kutz, Fu & Brunton, SIAM J.
Appl. Dyn. Syst. 15(2), 2016) applied to the Hankel matrix H (d x n, H[t, k] = s[k + t],
see `features.hankel`) of a signal s (m,) sampled every dt seconds.

Algorithm (levels l = 1 .. L; level l has 2**(l-1) nodes)
------------------------------------------------------------
Level 1 is the single node of all n snapshot columns. A node with columns [a, b) is split
into [a, a + (b - a) // 2) and [a + (b - a) // 2, b) (first half the shorter, as in Kutz's
reference code). At a node of w = b - a columns:

1. data: the residual R = H - (slow reconstructions of the node's ancestors), restricted
   to [a, b). Each ancestor reconstruction is a low-rank term Phi diag(b) exp(omega t) on
   the ancestor's column range; R is never formed (see "Implicit residual").
2. window and cut-off: T = w dt seconds, rho = max_cycles / T Hz.
3. sub-sampling: columns c_j = a + j s, j = 0 .. p (p + 1 = ceil(w / s) snapshots), with

       s = max(1, min(floor(w / (2 nyquist_factor max_cycles)), floor((w - 1) / (min_snapshots - 1))))

   i.e. a sampling rate of at least nyquist_factor x the Nyquist rate 2 rho of the cut-off
   (about 2 nyquist_factor max_cycles snapshots) and at least min_snapshots snapshots.
   nyquist_factor=None means s = 1 (every column; PyDMD's behaviour). dt_sub = s dt.
4. exact DMD of the pairs X = [R c_0 .. R c_{p-1}], X' = [R c_1 .. R c_p] (d x p):
   X = U S V* (rank r), A~ = U* X' V S^-1, A~ W = W Lambda,
   exact modes Phi = X' V S^-1 W (or projected modes Phi = U W if exact=False),
   continuous-time eigenvalues omega = log(lambda) / dt_sub (principal branch, 1/s).
5. amplitudes: b = argmin ||Phi b - R c_0||_2 (all r modes, least squares on the node's
   first snapshot; Kutz/PyDMD's standard choice).
6. slow modes: |omega| <= 2 pi rho (Kutz's criterion on the complex modulus, which bounds
   the frequency |Im omega| / 2 pi <= rho and also the growth rate |Re omega| <= 2 pi rho).
7. slow reconstruction over the node's full-resolution span, k = a .. b-1:
   Phi_slow diag(b_slow) exp(omega_slow (k - a) dt); it is subtracted from the data of the
   node's descendants.

Rank r: `rank=int` truncates to min(rank, numerical rank); `rank=None` applies the optimal
hard threshold of Gavish & Donoho (2014) for unknown noise, tau = omega(beta) median(sigma),
omega(beta) = 0.56 beta^3 - 0.95 beta^2 + 1.82 beta + 1.43, beta = min(d, p) / max(d, p)
(rank 1 if nothing exceeds tau; the same rule as PyDMD's svd_rank=0). In both cases singular
values below SIGMA_RTOL * sigma_1 are discarded (numerical rank): the method of snapshots
obtains sigma_i^2 as eigenvalues of a Gram matrix, whose rounding errors ~eps sigma_1^2 make
sigma_i below ~1e-7 sigma_1 unreliable (SIGMA_RTOL = 1e-6 keeps a margin). The dense
reference applies the same floor.

Method of snapshots (sub-sampled nodes, p <= d)
-----------------------------------------------
With G = X* X = V S^2 V* (eigendecomposition, p x p) and U = X V S^-1:

    A~ = U* X' V S^-1 = S^-1 V* (X* X') V S^-1,     Phi = X' (V S^-1 W)

so only the (p+1) x (p+1) Gram matrix of the node's snapshots is needed; for Hankel data it
holds lagged inner products of the signal (`HankelOperator.gram`). When p > d and s = 1 (no
sub-sampling, short delays) the d x d matrices C = X X* = U S^2 U* and C' = X' X* are used
instead: A~ = U* C' U S^-2, Phi = C' U S^-2 W; for the Hankel part these are again lagged
inner products (the transpose of a block of contiguous Hankel columns is a Hankel matrix).

Implicit residual
-----------------
On a node the residual columns are R_c = H_c - L T_c with L = [Phi_1 .. Phi_q] (d x K, the
slow modes of all ancestors) and T_c[k, j] = b_k exp(omega_k (c_j - a_k) dt) (a_k: start
column of mode k's node). Hence

    G = R_c* R_c = H_c^T H_c - A T_c - (A T_c)* + T_c* (L* L) T_c,     A = H_c^T L,

with H_c^T H_c from `gram`. A is read from correlations g = H[:, a:b]^T Phi that are
computed once per pushed mode over its own node's columns (FFT correlation,
`HankelOperator.rmatvec_cols`), and L* L is extended from small matrices: for the new modes
Phi = R_c' M (M = V S^-1 W), L* Phi = A'* M - (L* L) T_c' M and Phi* Phi = M* G' M (primes:
the X' columns). The amplitudes are the least-squares fit in the (p+1)-dimensional
coefficient space: with G = F* F, ||R_c z|| = ||F z||, so b = argmin ||F' M b - F e_0||.
Explicit d-vectors are formed only for the slow modes (Phi_slow = H_c' M - L (T_c' M)), to
build their signal-domain component and their correlations. Memory per node is
O(d (K + r) + n_node r + p^2), never d x n. The subtraction is exact; the price of the
implicit Gram is cancellation: its absolute error is ~eps ||H_c||^2, so
~log10(||H_c||^2 / ||R_c||^2) digits are lost at nodes whose residual is much smaller than
the data (irrelevant for noisy measurements), and like every method of snapshots it loses
~2 log10 cond(X) digits on ill-conditioned nodes. `solver="svd"` forms the node's residual
columns explicitly (d x (p+1) complex; cheap after sub-sampling) and takes their thin SVD,
which keeps the accuracy of the dense reference; the covariance route (p > d) always
forms its d x d matrices and explicit modes.

Signal-domain components
------------------------
Level l's reconstruction (the slow reconstructions of its nodes side by side, d x n) is
mapped back to the signal by anti-diagonal averaging (`HankelOperator.hankel_average`,
divisor = number of entries of the full d x n matrix on each anti-diagonal). It is computed
in complex arithmetic; for real data the slow set is closed under conjugation (|omega| is)
and the imaginary part is rounding only; the component is its real part and the largest
|imaginary part| is reported (`component_max_imag`). The residual component is
signal - sum of the level components, i.e. the anti-diagonal average of the final residual
matrix H - sum of all slow reconstructions (linearity of the average).

The nodes are visited depth first, so only one ancestor path of modes (<= L r d complex
numbers) is held at a time; the mode vectors are not returned (255 nodes x r x d complex
numbers would be ~1 GB at Table 5 size), only their eigenvalues and amplitudes.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from .hankel import HankelOperator, accumulate_exponential_sums, antidiagonal_average

# Singular values below SIGMA_RTOL * sigma_1 are not used (numerical rank, see module doc).
SIGMA_RTOL = 1e-6
# solver="svd" forms at most this many residual entries per node (2**26 complex = 1 GiB).
_SVD_SOLVER_LIMIT = 1 << 26


# ----------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class MrDMDParams:
    """Parameters of `mrdmd` / `mrdmd_dense`.

    levels : number of levels L >= 1 (level l has 2**(l-1) nodes).
    max_cycles : cycles per window that define the slow cut-off rho = max_cycles / T_window
        (Hz, T_window = node columns * dt seconds); > 0.
    rank : truncation rank per node (int >= 1), or None for the Gavish-Donoho optimal hard
        threshold (module doc). Always capped by the numerical rank.
    nyquist_factor : sub-sample each node to >= nyquist_factor x the Nyquist rate (2 rho)
        of its cut-off, i.e. ~2 nyquist_factor max_cycles snapshots; >= 1. None: no
        sub-sampling (every column, as PyDMD).
    exact : exact DMD modes X' V S^-1 W (True) or projected modes U W (False).
    min_snapshots : lower bound on the snapshots of a sub-sampled node (>= 2).
    solver : "snapshots" (default): method of snapshots on Gram matrices of lagged inner
        products (module doc); "svd": thin SVD of the node's explicit residual columns
        (d x (p+1) complex per node, refused above _SVD_SOLVER_LIMIT entries). Same
        algorithm; "svd" keeps the accuracy of the dense reference on ill-conditioned nodes,
        where the Gram route loses ~2 log10(cond X) digits.
    """

    levels: int = 8
    max_cycles: float = 1
    rank: int | None = None
    nyquist_factor: float | None = 4
    exact: bool = True
    min_snapshots: int = 8
    solver: str = "snapshots"

    def __post_init__(self) -> None:
        if isinstance(self.levels, bool) or not isinstance(self.levels, (int, np.integer)) or self.levels < 1:
            raise ValueError(f"levels must be an integer >= 1, got {self.levels!r}")
        if not (
            isinstance(self.max_cycles, (int, float, np.number))
            and math.isfinite(self.max_cycles)
            and self.max_cycles > 0
        ):
            raise ValueError(f"max_cycles must be a finite number > 0, got {self.max_cycles!r}")
        if self.rank is not None and (
            isinstance(self.rank, bool) or not isinstance(self.rank, (int, np.integer)) or self.rank < 1
        ):
            raise ValueError(f"rank must be None or an integer >= 1, got {self.rank!r}")
        if self.nyquist_factor is not None and not (
            isinstance(self.nyquist_factor, (int, float, np.number))
            and math.isfinite(self.nyquist_factor)
            and self.nyquist_factor >= 1
        ):
            raise ValueError(f"nyquist_factor must be None or a finite number >= 1, got {self.nyquist_factor!r}")
        if not isinstance(self.exact, (bool, np.bool_)):
            raise ValueError(f"exact must be a bool, got {self.exact!r}")
        if (
            isinstance(self.min_snapshots, bool)
            or not isinstance(self.min_snapshots, (int, np.integer))
            or self.min_snapshots < 2
        ):
            raise ValueError(f"min_snapshots must be an integer >= 2, got {self.min_snapshots!r}")
        if self.solver not in ("snapshots", "svd"):
            raise ValueError(f"solver must be 'snapshots' or 'svd', got {self.solver!r}")


# ----------------------------------------------------------------------------- results


def _frozen(a) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class MrDMDNode:
    """One node (window) of the mrDMD tree and its DMD.

    level (1-based), index (0 .. 2**(level-1) - 1), snapshot columns [col_start, col_stop),
    step s (sub-sampling), n_snapshots (p + 1 sub-sampled columns), dt_sub = s dt (s),
    rho (slow cut-off, Hz), rank r of the DMD. Per DMD mode (r,): `eigenvalues` lambda
    (discrete, per dt_sub), `omega` = log(lambda) / dt_sub (1/s), `amplitudes` b (complex),
    `slow` (|omega| <= 2 pi rho: the modes this node takes).
    """

    level: int
    index: int
    col_start: int
    col_stop: int
    step: int
    n_snapshots: int
    dt_sub: float
    rho: float
    rank: int
    eigenvalues: np.ndarray
    omega: np.ndarray
    amplitudes: np.ndarray
    slow: np.ndarray

    @property
    def frequencies(self) -> np.ndarray:
        """(r,) Im(omega) / (2 pi), Hz."""
        return self.omega.imag / (2 * np.pi)

    @property
    def growth_rates(self) -> np.ndarray:
        """(r,) Re(omega), 1/s."""
        return self.omega.real

    @property
    def n_slow(self) -> int:
        return int(np.count_nonzero(self.slow))


@dataclass(frozen=True)
class MrDMDLevel:
    """Level l of the decomposition: its nodes, its slow modes and its signal-domain component.

    Slow modes of all nodes, concatenated (k,): frequency (Hz), growth_rate (1/s),
    amplitude |b|, node_index (index of the node in `nodes`, equal to node.index).
    component (m,): real part of the anti-diagonal average of the level's slow
    reconstructions; component_max_imag: max |imaginary part| of that average.
    """

    level: int
    nodes: tuple[MrDMDNode, ...]
    frequency: np.ndarray
    growth_rate: np.ndarray
    amplitude: np.ndarray
    node_index: np.ndarray
    component: np.ndarray
    component_max_imag: float


@dataclass(frozen=True)
class MrDMDResult:
    """Output of `mrdmd`: per-level results and the residual component.

    sum(level.component for level in levels) + residual == signal (to rounding).
    """

    params: MrDMDParams
    delay: int
    dt: float
    n_snapshots: int
    levels: tuple[MrDMDLevel, ...]
    residual: np.ndarray
    signal: np.ndarray = field(repr=False)

    @property
    def components(self) -> np.ndarray:
        """(L, m) level components."""
        return np.stack([lv.component for lv in self.levels])

    @property
    def max_imag(self) -> float:
        """Largest |imaginary part| of any level component (a check; ~rounding for real data)."""
        return max(lv.component_max_imag for lv in self.levels)

    def node(self, level: int, index: int) -> MrDMDNode:
        return self.levels[level - 1].nodes[index]


# ----------------------------------------------------------------------------- schedule


def dyadic_ranges(n_cols: int, levels: int) -> list[list[tuple[int, int]]]:
    """Column ranges of the nodes, per level: level l (list index l-1) has 2**(l-1) ranges.

    [a, b) splits into [a, a + (b-a)//2) and [a + (b-a)//2, b). Equals np.array_split of
    range(n_cols) into 2**(l-1) parts whenever 2**(l-1) divides n_cols.
    """
    out = [[(0, int(n_cols))]]
    for _ in range(levels - 1):
        nxt = []
        for a, b in out[-1]:
            mid = a + (b - a) // 2
            nxt += [(a, mid), (mid, b)]
        out.append(nxt)
    return out


def node_step(n_cols: int, params: MrDMDParams) -> int:
    """Sub-sampling step s of a node of n_cols columns (module doc, step 3)."""
    if params.nyquist_factor is None or n_cols < 2:
        return 1
    step = math.floor(n_cols / (2.0 * params.nyquist_factor * params.max_cycles))
    step = min(step, (n_cols - 1) // (params.min_snapshots - 1))
    return max(1, int(step))


def _svht_rank(sigma: np.ndarray, rows: int, cols: int) -> int:
    beta = min(rows, cols) / max(rows, cols)
    omega = 0.56 * beta**3 - 0.95 * beta**2 + 1.82 * beta + 1.43
    tau = np.median(sigma) * omega
    return max(int(np.count_nonzero(sigma > tau)), 1)


def truncation_rank(sigma: np.ndarray, rows: int, cols: int, rank: int | None) -> int:
    """Rank used for singular values sigma (descending, min(rows, cols) of them) of a rows x cols X."""
    if sigma.size == 0 or not sigma[0] > 0:
        return 0
    numerical = int(np.count_nonzero(sigma > sigma[0] * SIGMA_RTOL))
    wanted = _svht_rank(sigma, rows, cols) if rank is None else int(rank)
    return min(wanted, numerical)


def _check_inputs(signal, delay, dt):
    s = np.asarray(signal)
    if s.ndim != 1:
        raise ValueError(f"signal must be 1-D, got shape {s.shape}")
    d = operator.index(delay)
    if not 1 <= d <= s.size - 1:
        raise ValueError(f"delay must satisfy 1 <= delay <= len(signal) - 1 = {s.size - 1} (>= 2 snapshots), got {d}")
    if not (isinstance(dt, (int, float, np.number)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0 (seconds), got {dt!r}")
    return float(dt)


# ----------------------------------------------------------------------------- implicit path


class _AncestorPath:
    """Slow modes of the ancestors of the current node.

    L (d x K, explicit mode vectors), their amplitudes b, omega, start columns a_k, the
    Gram matrix L* L (K x K), and per ancestor block the correlations g = H[:, a:b]^T Phi
    over the ancestor's own columns (b - a x r), from which H_c^T L is read for any
    descendant's columns c without touching d-length vectors.
    """

    def __init__(self, d: int) -> None:
        self.L = np.zeros((d, 16), dtype=np.complex128, order="F")
        self.K = 0
        self.coef = np.zeros(0, dtype=np.complex128)
        self.omega = np.zeros(0, dtype=np.complex128)
        self.start = np.zeros(0, dtype=np.int64)
        self.B = np.zeros((0, 0), dtype=np.complex128)
        self._blocks: list[tuple[int, np.ndarray]] = []

    @property
    def modes(self) -> np.ndarray:
        return self.L[:, : self.K]

    def push(self, phi, coef, omega, start, corr, cross=None, selfgram=None) -> None:
        r = phi.shape[1]
        K = self.K
        if K + r > self.L.shape[1]:
            grown = np.zeros((self.L.shape[0], 2 * (K + r)), dtype=np.complex128, order="F")
            grown[:, :K] = self.L[:, :K]
            self.L = grown
        if cross is None:
            cross = self.L[:, :K].conj().T @ phi
        if selfgram is None:
            selfgram = phi.conj().T @ phi
        B = np.empty((K + r, K + r), dtype=np.complex128)
        B[:K, :K] = self.B
        B[:K, K:] = cross
        B[K:, :K] = cross.conj().T
        B[K:, K:] = 0.5 * (selfgram + selfgram.conj().T)
        self.B = B
        self.L[:, K : K + r] = phi
        self.coef = np.concatenate([self.coef, coef])
        self.omega = np.concatenate([self.omega, omega])
        self.start = np.concatenate([self.start, np.full(r, start, dtype=np.int64)])
        self.K = K + r
        self._blocks.append((int(start), corr))

    def pop(self) -> None:
        _, corr = self._blocks.pop()
        self.K -= corr.shape[1]
        K = self.K
        self.B = self.B[:K, :K]
        self.coef, self.omega, self.start = self.coef[:K], self.omega[:K], self.start[:K]

    def dynamics(self, cols: np.ndarray, dt: float) -> np.ndarray:
        """T (K x len(cols)): T[k, j] = b_k exp(omega_k (cols_j - start_k) dt)."""
        t = (cols[None, :] - self.start[:, None]) * dt
        return self.coef[:, None] * np.exp(self.omega[:, None] * t)

    def correlations(self, cols: np.ndarray) -> np.ndarray:
        """H_c^T L (len(cols) x K), read from the stored per-block correlations."""
        return np.concatenate([corr[cols - start] for start, corr in self._blocks], axis=1)


def _eig_desc(G: np.ndarray):
    mu, vec = np.linalg.eigh(G)
    mu, vec = mu[::-1], vec[:, ::-1]
    return np.sqrt(np.clip(mu, 0.0, None)), vec


def _lstsq_qr(phi: np.ndarray, x: np.ndarray) -> np.ndarray:
    """argmin_b ||phi b - x||_2 by column-pivoted economic QR, phi (k, r), x (k,).

    phi P = Q R; columns whose |R_ii| < max(k, r) eps |R_00| are dropped (basic solution,
    as LAPACK gelsy), the rest solve R_11 y = Q_1* x.
    """
    Q, R, perm = sla.qr(phi, mode="economic", pivoting=True, check_finite=False)
    diag = np.abs(np.diag(R))
    k = int(np.count_nonzero(diag > max(phi.shape) * np.finfo(float).eps * (diag[0] if diag.size else 0.0)))
    y = np.zeros(phi.shape[1], dtype=np.result_type(phi, x, np.complex128))
    if k:
        y[:k] = sla.solve_triangular(R[:k, :k], Q[:, :k].conj().T @ x, check_finite=False)
    out = np.empty_like(y)
    out[perm] = y
    return out


@dataclass
class _Fit:
    """DMD of one node: eigenvalues and amplitudes of all r modes, and how to get slow modes.

    modes(mask) -> (d, r_s) explicit mode vectors; grams(mask) -> (L* Phi_s, Phi_s* Phi_s)
    from small matrices, or None (then they are formed from the explicit vectors).
    """

    lam: np.ndarray
    amp: np.ndarray
    modes: Callable[[np.ndarray], np.ndarray]
    grams: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray] | None]


def _explicit_fit(lam, phi, x1) -> _Fit:
    phi = np.ascontiguousarray(phi, dtype=np.complex128)
    amp = _lstsq_qr(phi, x1)
    return _Fit(lam.astype(np.complex128), amp, lambda mask: np.ascontiguousarray(phi[:, mask]), lambda mask: None)


def _fit_implicit(
    H: HankelOperator, cols: np.ndarray, params: MrDMDParams, path: _AncestorPath, dt: float
) -> _Fit | None:
    """DMD of the implicit residual on the sub-sampled columns `cols` (module doc); a _Fit or None."""
    d = H.delay
    p = cols.size - 1
    L = path.modes
    # the ancestors' dynamics on these columns; None when there are no ancestor modes (K = 0),
    # and every ancestor correction below is skipped
    T = path.dynamics(cols, dt) if path.K else None
    if params.solver == "svd":
        if cols.size * d > _SVD_SOLVER_LIMIT:
            raise ValueError(
                f"solver='svd': a node with {cols.size} snapshots of length {d} needs a "
                f"{d} x {cols.size} residual block, above {_SVD_SOLVER_LIMIT:,} entries; use solver='snapshots'"
            )
        Y = H.columns(cols).astype(np.complex128)
        if T is not None:
            Y -= L @ T
        U, sigma, Vh = np.linalg.svd(Y[:, :-1], full_matrices=False)
        r = truncation_rank(sigma, d, p, params.rank)
        if r == 0:
            return None
        Ur, Vr = U[:, :r], Vh[:r].conj().T
        YV = Y[:, 1:] @ (Vr / sigma[:r][None, :])
        lam, W = np.linalg.eig(Ur.conj().T @ YV)
        return _explicit_fit(lam, YV @ W if params.exact else Ur @ W, Y[:, 0])
    if cols.size > 1 and cols[1] - cols[0] == 1 and p > d:
        # covariance route: C = X X*, C' = X' X* (d x d); Hankel part via the transposed operator
        a = int(cols[0])
        HT = HankelOperator(H.signal[a : a + p + d], p)
        C = HT.gram(np.arange(d))
        C1 = HT.gram(np.arange(1, d + 1), np.arange(d))
        if T is not None:
            Tx, Ty = T[:, :-1], T[:, 1:]
            TxH = Tx.conj().T
            P = H.matvec_cols(cols[:-1], TxH)
            P1 = H.matvec_cols(cols[1:], TxH)
            P2 = H.matvec_cols(cols[:-1], Ty.conj().T)
            LH = L.conj().T
            C = C - P @ LH - L @ P.conj().T + L @ ((Tx @ TxH) @ LH)
            C1 = C1 - P1 @ LH - L @ P2.conj().T + L @ ((Ty @ TxH) @ LH)
            C = 0.5 * (C + C.conj().T)
        sigma, U = _eig_desc(C)
        r = truncation_rank(sigma[: min(p, d)], d, p, params.rank)
        if r == 0:
            return None
        Ur = U[:, :r]
        s2inv = 1.0 / sigma[:r] ** 2
        atilde = (Ur.conj().T @ (C1 @ Ur)) * s2inv[None, :]
        lam, W = np.linalg.eig(atilde)
        phi = C1 @ ((Ur * s2inv[None, :]) @ W) if params.exact else Ur @ W
        x1 = H.columns(cols[:1])[:, 0].astype(np.complex128)
        if T is not None:
            x1 = x1 - L @ T[:, 0]
        return _explicit_fit(lam, phi, x1)
    # method of snapshots: G = R_c* R_c ((p+1) x (p+1)), R_c = H_c - L T
    G = H.gram(cols)
    A = None
    if T is not None:
        A = path.correlations(cols)
        AT = A @ T
        G = G - AT - AT.conj().T + T.conj().T @ (path.B @ T)
        G = 0.5 * (G + G.conj().T)
    sigma, V = _eig_desc(G[:p, :p])
    r = truncation_rank(sigma[: min(p, d)], d, p, params.rank)
    if r == 0:
        return None
    M0 = V[:, :r] / sigma[:r][None, :]
    lam, W = np.linalg.eig(M0.conj().T @ (G[:p, 1:] @ M0))
    M = M0 @ W
    src = slice(1, p + 1) if params.exact else slice(0, p)
    # amplitudes argmin ||R_c[:, src] M b - R_c[:, 0]||: ||R_c z|| = ||F z|| with F* F = G
    mu, Ug = np.linalg.eigh(G)
    F = np.sqrt(np.clip(mu, 0.0, None))[:, None] * Ug.conj().T
    amp = _lstsq_qr(F[:, src] @ M, F[:, 0])

    def modes(mask):
        Ms = M[:, mask]
        phi = H.matvec_cols(cols[src], Ms)
        if T is not None:
            phi = phi - L @ (T[:, src] @ Ms)
        return np.ascontiguousarray(phi, dtype=np.complex128)

    def grams(mask):
        Ms = M[:, mask]
        selfgram = Ms.conj().T @ (G[src, src] @ Ms)
        if A is not None and T is not None:
            cross = A[src].conj().T @ Ms - path.B @ (T[:, src] @ Ms)
        else:
            cross = np.zeros((0, Ms.shape[1]), dtype=np.complex128)
        return cross, selfgram

    return _Fit(lam.astype(np.complex128), amp, modes, grams)


def _finish_node(level, index, a, b, step, n_snap, dt, params, lam, amp):
    """Node record with omega and the slow selection (lam, amp None: no DMD at this node)."""
    w = b - a
    dt_sub = step * dt
    rho = params.max_cycles / (w * dt) if w > 0 else math.inf
    if lam is None:
        lam = amp = np.zeros(0, dtype=np.complex128)
    with np.errstate(divide="ignore", invalid="ignore"):
        omega = np.log(lam) / dt_sub
    slow = np.abs(omega) <= 2 * np.pi * rho
    node = MrDMDNode(
        level,
        index,
        a,
        b,
        step,
        n_snap,
        dt_sub,
        rho,
        lam.size,
        _frozen(lam),
        _frozen(omega),
        _frozen(amp),
        _frozen(slow),
    )
    return node


def _assemble(signal, delay, dt, params, n, nodes_per_level, sums, counts) -> MrDMDResult:
    levels = []
    total = np.zeros(signal.size)
    for lv, (nodes, acc) in enumerate(zip(nodes_per_level, sums, strict=True), start=1):
        comp = acc / counts
        freq, grow, amp, idx = [], [], [], []
        for nd in nodes:
            sl = nd.slow
            freq.append(nd.frequencies[sl])
            grow.append(nd.growth_rates[sl])
            amp.append(np.abs(nd.amplitudes[sl]))
            idx.append(np.full(np.count_nonzero(sl), nd.index, dtype=np.int64))
        real = comp.real.copy()
        total += real
        levels.append(
            MrDMDLevel(
                level=lv,
                nodes=tuple(nodes),
                frequency=_frozen(np.concatenate(freq)),
                growth_rate=_frozen(np.concatenate(grow)),
                amplitude=_frozen(np.concatenate(amp)),
                node_index=_frozen(np.concatenate(idx)),
                component=_frozen(real),
                component_max_imag=float(np.max(np.abs(comp.imag))) if comp.size else 0.0,
            )
        )
    return MrDMDResult(params, int(delay), float(dt), int(n), tuple(levels), _frozen(signal - total), _frozen(signal))


def mrdmd(signal, delay: int, dt: float, params: MrDMDParams = MrDMDParams()) -> MrDMDResult:
    """Multi-resolution DMD of `signal` on its time-delay snapshots (module doc).

    signal : (m,) real samples; delay : d (1 <= d <= m - 1), giving n = m - d + 1 snapshot
    columns; dt : sampling interval (s); params : `MrDMDParams`.
    Returns an `MrDMDResult`: per level the slow modes (Hz, 1/s, |b|, node), the nodes'
    DMDs, the signal-domain component (m,); and the residual (m,).

    Matrix-free: the d x n Hankel matrix and the residual matrices are never formed (memory
    O(m + L r d + p^2) with p the largest number of snapshots of a node).
    """
    dt = _check_inputs(signal, delay, dt)
    H = HankelOperator(signal, delay)
    d, n = H.shape
    m = H.n_samples
    L = params.levels
    sums = np.zeros((L, m), dtype=np.complex128)
    nodes_per_level: list[list[MrDMDNode]] = [[] for _ in range(L)]
    path = _AncestorPath(d)

    def visit(level: int, index: int, a: int, b: int) -> None:
        w = b - a
        step = node_step(w, params)
        cols = np.arange(a, b, step, dtype=np.int64)
        fit = _fit_implicit(H, cols, params, path, dt) if cols.size >= 2 else None
        node = _finish_node(
            level,
            index,
            a,
            b,
            step,
            cols.size,
            dt,
            params,
            None if fit is None else fit.lam,
            None if fit is None else fit.amp,
        )
        nodes_per_level[level - 1].append(node)
        pushed = False
        if fit is not None and node.n_slow:  # a node without a DMD has no slow modes
            slow = np.asarray(node.slow)
            phi = fit.modes(slow)
            amp, omega = np.asarray(node.amplitudes)[slow], np.asarray(node.omega)[slow]
            accumulate_exponential_sums(sums[level - 1], phi, amp, np.exp(omega * dt), w, a)
            if level < L:
                corr = H.rmatvec_cols(np.arange(a, b), phi)
                grams = fit.grams(slow) or (None, None)
                path.push(phi, amp, omega, a, corr, *grams)
                pushed = True
        if level < L:
            mid = a + w // 2
            visit(level + 1, 2 * index, a, mid)
            visit(level + 1, 2 * index + 1, mid, b)
        if pushed:
            path.pop()

    visit(1, 0, 0, n)
    return _assemble(H.signal, d, dt, params, n, nodes_per_level, sums, H.anti_diagonal_counts())


# ----------------------------------------------------------------------------- dense reference


def mrdmd_dense(
    signal,
    delay: int,
    dt: float,
    params: MrDMDParams = MrDMDParams(),
    *,
    max_elements: int = 1 << 22,
    return_matrices: bool = False,
):
    """Reference mrDMD on the explicit Hankel matrix, with SVD-based exact DMD (small problems).

    Same tree, sub-sampling, rank rule, slow criterion and amplitudes as `mrdmd`, but level
    by level on the explicit complex residual matrix X (d x n): at each node
    U S V* = svd(X_c), A~ = U* X_c' V S^-1, Phi = X_c' V S^-1 W (or U W), b = lstsq(Phi, X[:, a]),
    X[:, a:b] -= Phi_slow diag(b_slow) exp(omega_slow (k - a) dt) after the level.
    Components are explicit anti-diagonal means. Refuses d * n > max_elements.

    Returns the `MrDMDResult`; with return_matrices=True also (level reconstructions (L, d, n)
    complex, final residual matrix (d, n) complex).
    """
    dt = _check_inputs(signal, delay, dt)
    H = HankelOperator(signal, delay)
    d, n = H.shape
    X = H.to_dense(max_elements=max_elements).astype(np.complex128)
    L = params.levels
    recons = []
    nodes_per_level = []
    sums = []
    for lv, ranges in enumerate(dyadic_ranges(n, L), start=1):
        recon = np.zeros_like(X)
        nodes = []
        for index, (a, b) in enumerate(ranges):
            w = b - a
            step = node_step(w, params)
            cols = np.arange(a, b, step)
            lam = amp = phi = None
            if cols.size >= 2:
                Xc, Yc = X[:, cols[:-1]], X[:, cols[1:]]
                U, s, Vh = np.linalg.svd(Xc, full_matrices=False)
                r = truncation_rank(s, d, cols.size - 1, params.rank)
                if r:
                    Ur, sr, Vr = U[:, :r], s[:r], Vh[:r].conj().T
                    atilde = Ur.conj().T @ Yc @ Vr / sr[None, :]
                    lam, W = np.linalg.eig(atilde)
                    phi = (Yc @ Vr / sr[None, :]) @ W if params.exact else Ur @ W
                    lam = lam.astype(np.complex128)
                    amp = np.linalg.lstsq(phi, X[:, a], rcond=None)[0]
            node = _finish_node(lv, index, a, b, step, cols.size, dt, params, lam, amp)
            nodes.append(node)
            if phi is not None and amp is not None and node.n_slow:  # slow modes need a DMD
                sl = np.asarray(node.slow)
                t = np.arange(w) * dt
                recon[:, a:b] = phi[:, sl] @ (amp[sl, None] * np.exp(node.omega[sl, None] * t[None, :]))
        X -= recon
        recons.append(recon)
        nodes_per_level.append(nodes)
        sums.append(antidiagonal_average(recon))
    # _assemble divides by counts; pass averages with unit counts
    result = _assemble(H.signal, d, dt, params, n, nodes_per_level, sums, np.ones(H.n_samples))
    residual = antidiagonal_average(X).real
    result = MrDMDResult(
        result.params, result.delay, result.dt, result.n_snapshots, result.levels, _frozen(residual), result.signal
    )
    if return_matrices:
        return result, np.stack(recons), X
    return result
