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

The mode vectors are not returned (255 nodes x r x d complex numbers would be ~1 GB at
Table 5 size), only their eigenvalues and amplitudes.

Batched evaluation
------------------
The nodes of one level are independent given their ancestors, so when every node takes the
method-of-snapshots route (solver="snapshots", the default) `mrdmd` evaluates the formulas
above for a whole level at once, levels in order (`_BatchedTree`); solver="svd" and trees
with covariance-route nodes are evaluated node by node, depth first (`_mrdmd_per_node`,
which holds one ancestor path of modes at a time). Per level, with the same arithmetic per
node up to rounding:

- H_c^T H_c of all nodes by one sliding kernel (`HankelOperator.progression_grams`: the
  window sums of one lag are slid from each node into the next instead of restarted);
- A, T_c, L* L gathered from the ancestors' records and G assembled by stacked products;
  eigh / eig on stacks grouped by snapshot count and rank; the amplitudes by a batched
  Householder QR with column pivoting (LAPACK zgeqp3's pivoting, the basic solution of
  `_lstsq_qr`);
- the slow modes' explicit vectors formed a few at a time (`_form_modes`), summed into the
  level's component by the exponential recurrences (four modes in lockstep) and correlated
  with the sampled columns of all their descendants while still in cache: by direct dot
  products (`HankelOperator.rmatvec_groups`, O(columns x d)) where that is cheaper than
  the FFT correlation over the node's columns (`rmatvec_cols`), i.e. below the top levels.
  Only the correlations at the columns the descendants sample are needed.

Explicit vectors are kept for the descendants only for the first levels, while they fit in
_STORED_BYTES (8 MiB; Table 5: levels 1-3). Deeper modes are kept as coefficients: with
Phi_k = sum_l H_{src,l} B_{k,l} - sum_{s stored} Phi_s Gamma_{k,s} for every ancestor k
(H_{src,l}: the X' columns of the path node at level l), a mode Phi = H_c' M - sum_k Phi_k
y_k (y = T_c' M) is again of that form, B_l = -sum_k B_{k,l} y_k (B = M at its own level)
and Gamma_s = y_s - sum_k Gamma_{k,s} y_k, and is formed from the (cached) signal and at
most _STORED_BYTES of stored vectors. Memory: O(m L + _STORED_BYTES + levels x nodes x
(columns + p) r), never d x n and no path of d-vectors per level; writing (and re-reading)
tens of MB of fresh vectors would cost more than forming them from the signal.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from numba import njit

from .hankel import (
    HankelOperator,
    _column_correlations,
    _direct_is_cheaper,
    accumulate_exponential_sums,
    accumulate_exponential_sums_many,
    antidiagonal_average,
)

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


def _mrdmd_per_node(H: HankelOperator, dt: float, params: MrDMDParams) -> MrDMDResult:
    """mrDMD node by node, depth first (module doc): every solver and route.

    The reference for `_BatchedTree`, which `mrdmd` uses whenever every node takes the
    method-of-snapshots route; this one also covers solver="svd" and the covariance route.
    """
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


def mrdmd(signal, delay: int, dt: float, params: MrDMDParams = MrDMDParams()) -> MrDMDResult:
    """Multi-resolution DMD of `signal` on its time-delay snapshots (module doc).

    signal : (m,) real samples; delay : d (1 <= d <= m - 1), giving n = m - d + 1 snapshot
    columns; dt : sampling interval (s); params : `MrDMDParams`.
    Returns an `MrDMDResult`: per level the slow modes (Hz, 1/s, |b|, node), the nodes'
    DMDs, the signal-domain component (m,); and the residual (m,).

    Matrix-free: the d x n Hankel matrix and the residual matrices are never formed (memory
    O(m + K d + p^2), K <= _STORED_BYTES / 16 d slow-mode vectors kept for descendants,
    p the largest number of snapshots of a node). The nodes of a level are fitted together
    (module doc, "Batched evaluation") when all of them take the method-of-snapshots route;
    solver="svd" and the covariance route run node by node.
    """
    dt = _check_inputs(signal, delay, dt)
    H = HankelOperator(signal, delay)
    d, n = H.shape
    schedule = _Schedule(n, params)
    if params.solver == "snapshots" and not schedule.has_covariance_nodes(d):
        return _BatchedTree(H, dt, params, schedule).run()
    return _mrdmd_per_node(H, dt, params)


# ----------------------------------------------------------------------------- batched path

# Explicit vectors of slow modes are kept for the descendants only for the first levels, while
# they fit in this many bytes (Table 5: levels 1-3, 9 modes); deeper modes are represented by
# coefficients on Hankel columns (module doc, "Batched evaluation"): writing, and later
# re-reading, tens of MB of fresh vectors costs more than forming them from the signal.
_STORED_BYTES = 1 << 23
# Slow modes formed, summed and correlated together (bytes of their explicit vectors): a few
# MiB, so that they are still in cache for the sums and the correlations.
_CHUNK_BYTES = 1 << 21
# Vector samples per pass of `_form_modes` (re + im: 8 KiB, stays in L1 across the sources).
_FORM_BLOCK = 512


# Explicit mode vectors are sums of scaled vectors: fusing the multiply-adds changes rounding only.
_AXPY_MATH = {"contract"}


@njit(cache=True, fastmath=_AXPY_MATH)
def _add_real4(o_re, o_im, x0, x1, x2, x3, c0, c1, c2, c3):  # pragma: no cover - numba
    """o += x0 c0 + x1 c1 + x2 c2 + x3 c3 (real x, complex c; o as real and imaginary parts)."""
    c0r, c0i, c1r, c1i = c0.real, c0.imag, c1.real, c1.imag
    c2r, c2i, c3r, c3i = c2.real, c2.imag, c3.real, c3.imag
    for t in range(o_re.size):
        o_re[t] += x0[t] * c0r + x1[t] * c1r + x2[t] * c2r + x3[t] * c3r
        o_im[t] += x0[t] * c0i + x1[t] * c1i + x2[t] * c2i + x3[t] * c3i


@njit(cache=True, fastmath=_AXPY_MATH)
def _add_real8(o_re, o_im, x, b, st, c, j):  # pragma: no cover - numba
    """o += sum_{i < 8} x[b + i st : b + i st + len(o)] c[j + i] (eight Hankel columns per pass)."""
    n = o_re.size
    x0, x1, x2, x3 = (
        x[b : b + n],
        x[b + st : b + st + n],
        x[b + 2 * st : b + 2 * st + n],
        x[b + 3 * st : b + 3 * st + n],
    )
    x4, x5 = x[b + 4 * st : b + 4 * st + n], x[b + 5 * st : b + 5 * st + n]
    x6, x7 = x[b + 6 * st : b + 6 * st + n], x[b + 7 * st : b + 7 * st + n]
    c0r, c0i, c1r, c1i = c[j].real, c[j].imag, c[j + 1].real, c[j + 1].imag
    c2r, c2i, c3r, c3i = c[j + 2].real, c[j + 2].imag, c[j + 3].real, c[j + 3].imag
    c4r, c4i, c5r, c5i = c[j + 4].real, c[j + 4].imag, c[j + 5].real, c[j + 5].imag
    c6r, c6i, c7r, c7i = c[j + 6].real, c[j + 6].imag, c[j + 7].real, c[j + 7].imag
    for t in range(n):
        o_re[t] += (x0[t] * c0r + x1[t] * c1r + x2[t] * c2r + x3[t] * c3r) + (
            x4[t] * c4r + x5[t] * c5r + x6[t] * c6r + x7[t] * c7r
        )
        o_im[t] += (x0[t] * c0i + x1[t] * c1i + x2[t] * c2i + x3[t] * c3i) + (
            x4[t] * c4i + x5[t] * c5i + x6[t] * c6i + x7[t] * c7i
        )


@njit(cache=True, fastmath=_AXPY_MATH)
def _add_real1(o_re, o_im, x0, c0):  # pragma: no cover - numba
    c0r, c0i = c0.real, c0.imag
    for t in range(o_re.size):
        o_re[t] += x0[t] * c0r
        o_im[t] += x0[t] * c0i


@njit(cache=True, fastmath=_AXPY_MATH)
def _sub_complex2(o_re, o_im, a0, b0, y0, a1, b1, y1):  # pragma: no cover - numba
    """o -= (a0 + i b0) y0 + (a1 + i b1) y1."""
    y0r, y0i, y1r, y1i = y0.real, y0.imag, y1.real, y1.imag
    for t in range(o_re.size):
        o_re[t] -= (a0[t] * y0r - b0[t] * y0i) + (a1[t] * y1r - b1[t] * y1i)
        o_im[t] -= (a0[t] * y0i + b0[t] * y0r) + (a1[t] * y1i + b1[t] * y1r)


@njit(cache=True, fastmath=_AXPY_MATH)
def _sub_complex1(o_re, o_im, a0, b0, y0):  # pragma: no cover - numba
    y0r, y0i = y0.real, y0.imag
    for t in range(o_re.size):
        o_re[t] -= a0[t] * y0r - b0[t] * y0i
        o_im[t] -= a0[t] * y0i + b0[t] * y0r


@njit(cache=True)
def _form_modes(
    s, d, prog_start, prog_step, prog_count, prog_coef, anc_rows, anc_coef, store_re, store_im, out_re, out_im
):  # pragma: no cover
    """Explicit mode vectors Phi = sum_g H_{progression g} B_g - sum_k Phi_k gamma_k (module doc).

    Row q (t < d): out[q, t] = sum_g sum_{j < prog_count[q, g]} prog_coef[q, g, j]
    s[prog_start[q, g] + j prog_step[q, g] + t] - sum_k anc_coef[q, k] store[anc_rows[q, k], t]
    (rows < 0 are padding). Blocks of _FORM_BLOCK samples are done for all rows before the next
    block, so that the block of the result stays in L1 while eight (or four) Hankel columns,
    or two stored vectors, are added per pass, and vectors shared by the rows are read from cache.
    """
    K = anc_rows.shape[1]
    for t0 in range(0, d, _FORM_BLOCK):
        t1 = min(d, t0 + _FORM_BLOCK)
        n = t1 - t0
        for q in range(out_re.shape[0]):
            o_re = out_re[q][t0:t1]
            o_im = out_im[q][t0:t1]
            o_re[:] = 0.0
            o_im[:] = 0.0
            for g in range(prog_start.shape[1]):
                st = prog_step[q, g]
                count = prog_count[q, g]
                j = 0
                while j < count:
                    b = prog_start[q, g] + j * st + t0
                    if j + 8 <= count:
                        _add_real8(o_re, o_im, s, b, st, prog_coef[q, g], j)
                        j += 8
                    elif j + 4 <= count:
                        _add_real4(
                            o_re,
                            o_im,
                            s[b : b + n],
                            s[b + st : b + st + n],
                            s[b + 2 * st : b + 2 * st + n],
                            s[b + 3 * st : b + 3 * st + n],
                            prog_coef[q, g, j],
                            prog_coef[q, g, j + 1],
                            prog_coef[q, g, j + 2],
                            prog_coef[q, g, j + 3],
                        )
                        j += 4
                    else:
                        _add_real1(o_re, o_im, s[b : b + n], prog_coef[q, g, j])
                        j += 1
            pending = -1
            for k in range(K):
                row = anc_rows[q, k]
                if row < 0:
                    continue
                if pending < 0:
                    pending = k
                    continue
                r0 = anc_rows[q, pending]
                _sub_complex2(
                    o_re,
                    o_im,
                    store_re[r0][t0:t1],
                    store_im[r0][t0:t1],
                    anc_coef[q, pending],
                    store_re[row][t0:t1],
                    store_im[row][t0:t1],
                    anc_coef[q, k],
                )
                pending = -1
            if pending >= 0:
                r0 = anc_rows[q, pending]
                _sub_complex1(o_re, o_im, store_re[r0][t0:t1], store_im[r0][t0:t1], anc_coef[q, pending])


@njit(cache=True)
def _lstsq_pivoted(A, x, out):  # pragma: no cover - numba
    """`_lstsq_qr` for a stack of systems: out[b] = argmin ||A[b] y - x[b]||, A (N, k, r) complex.

    Householder QR with column pivoting, LAPACK's zgeqp3 (unblocked, zlaqp2: the pivot is
    the first column of largest remaining norm, norms downdated and recomputed when
    cancellation makes the update unreliable), reflectors as zlarfg; then the columns with
    |R_ii| <= max(k, r) eps |R_00| are dropped and R_11 y = (Q* x)_1 is solved (basic
    solution, as `_lstsq_qr`).
    """
    n_sys, m, n = A.shape
    eps = 2.220446049250313e-16
    tol3z = math.sqrt(eps)
    kmin = min(m, n)
    for s_ in range(n_sys):
        a = A[s_].copy()
        rhs = x[s_].copy()
        perm = np.arange(n)
        vn1 = np.empty(n)
        for j in range(n):
            acc = 0.0
            for i in range(m):
                acc += a[i, j].real ** 2 + a[i, j].imag ** 2
            vn1[j] = math.sqrt(acc)
        vn2 = vn1.copy()
        tau = np.zeros(kmin, dtype=np.complex128)
        for i in range(kmin):
            pvt = i
            for j in range(i + 1, n):
                if vn1[j] > vn1[pvt]:
                    pvt = j
            if pvt != i:
                for r in range(m):
                    tmp = a[r, pvt]
                    a[r, pvt] = a[r, i]
                    a[r, i] = tmp
                tp = perm[pvt]
                perm[pvt] = perm[i]
                perm[i] = tp
                vn1[pvt] = vn1[i]
                vn2[pvt] = vn2[i]
            alpha = a[i, i]
            xn = 0.0
            for r in range(i + 1, m):
                xn += a[r, i].real ** 2 + a[r, i].imag ** 2
            xn = math.sqrt(xn)
            t = 0.0j
            if xn != 0.0 or alpha.imag != 0.0:
                big = max(abs(alpha.real), abs(alpha.imag), xn)
                beta = big * math.sqrt((alpha.real / big) ** 2 + (alpha.imag / big) ** 2 + (xn / big) ** 2)
                beta = -math.copysign(beta, alpha.real)
                t = complex((beta - alpha.real) / beta, -alpha.imag / beta)
                scal = 1.0 / (alpha - beta)
                for r in range(i + 1, m):
                    a[r, i] *= scal
                a[i, i] = beta
            tau[i] = t
            if t != 0.0:
                tc = t.conjugate()
                for j in range(i + 1, n):
                    w = a[i, j]
                    for r in range(i + 1, m):
                        w += a[r, i].conjugate() * a[r, j]
                    w *= tc
                    a[i, j] -= w
                    for r in range(i + 1, m):
                        a[r, j] -= w * a[r, i]
            for j in range(i + 1, n):
                if vn1[j] != 0.0:
                    temp = max(1.0 - (abs(a[i, j]) / vn1[j]) ** 2, 0.0)
                    if temp * (vn1[j] / vn2[j]) ** 2 <= tol3z:
                        acc = 0.0
                        for r in range(i + 1, m):
                            acc += a[r, j].real ** 2 + a[r, j].imag ** 2
                        vn1[j] = math.sqrt(acc)
                        vn2[j] = vn1[j]
                    else:
                        vn1[j] *= math.sqrt(temp)
        k = 0
        if kmin > 0:
            thr = max(m, n) * eps * abs(a[0, 0])
            for i in range(kmin):
                if abs(a[i, i]) > thr:
                    k += 1
        for i in range(k):
            if tau[i] != 0.0:
                w = rhs[i]
                for r in range(i + 1, m):
                    w += a[r, i].conjugate() * rhs[r]
                w *= tau[i].conjugate()
                rhs[i] -= w
                for r in range(i + 1, m):
                    rhs[r] -= w * a[r, i]
        y = np.zeros(n, dtype=np.complex128)
        for i in range(k - 1, -1, -1):
            acc_c = rhs[i]
            for j in range(i + 1, k):
                acc_c -= a[i, j] * y[j]
            y[i] = acc_c / a[i, i]
        for i in range(n):
            out[s_, perm[i]] = y[i]


class _Schedule:
    """Columns of every node of the tree; level l is list index l - 1 (all fixed by n and params).

    start, stop, step, count: (2**(l-1),) int64 (count = ceil((stop - start) / step) sampled
    columns, 0 for an empty node); ptr (2**(l-1) + 1,): offsets into cols, the sampled
    columns of the level's nodes one after the other. Same split and steps as
    `dyadic_ranges` and `node_step`.
    """

    def __init__(self, n_cols: int, params: MrDMDParams) -> None:
        self.start: list[np.ndarray] = []
        self.stop: list[np.ndarray] = []
        self.step: list[np.ndarray] = []
        self.count: list[np.ndarray] = []
        self.ptr: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        a = np.zeros(1, dtype=np.int64)
        b = np.full(1, n_cols, dtype=np.int64)
        for level in range(params.levels):
            if level:
                mid = a + (b - a) // 2
                a, b = np.stack([a, mid], axis=1).ravel(), np.stack([mid, b], axis=1).ravel()
            w = b - a
            widths, inverse = np.unique(w, return_inverse=True)
            step = np.array([node_step(int(x), params) for x in widths], dtype=np.int64)[inverse.ravel()]
            count = (w + step - 1) // step
            ptr = np.zeros(w.size + 1, dtype=np.int64)
            np.cumsum(count, out=ptr[1:])
            within = np.arange(ptr[-1]) - np.repeat(ptr[:-1], count)
            self.start.append(a)
            self.stop.append(b)
            self.step.append(step)
            self.count.append(count)
            self.ptr.append(ptr)
            self.cols.append(np.repeat(a, count) + np.repeat(step, count) * within)

    def has_covariance_nodes(self, delay: int) -> bool:
        """Whether a node takes the covariance route (every column, p = count - 1 > d)."""
        return any(
            bool(np.any((step == 1) & (count - 1 > delay))) for step, count in zip(self.step, self.count, strict=True)
        )


@dataclass
class _Record:
    """The slow modes of one block of nodes (consecutive nodes of one level), for its descendants.

    Per node (n,) and slot (R, zero-padded: coefficient 0, so padded slots contribute
    nothing): coef b, omega, start column; cross L_anc* Phi (n, offset, R) against the slots
    of the records below it (offset = their number), selfgram Phi* Phi (n, R, R, Hermitian
    part); corr: H[:, e]^T Phi at the sampled columns e of all the node's descendants, node
    i's rows from corr_first[i, 0], those of level level + 1 + k from corr_first[i, k].
    The vectors themselves: stored -> rows of the `_ModeStore` (-1: padding); otherwise
    Phi = sum_l H_{src of the path node at level l} hank[l] - sum_k Phi_k gamma[k] over the
    stored slots k (hank: per level, (n, p, R) or None for a level without such a term).
    """

    level: int
    first: int
    slots: int
    offset: int
    coef: np.ndarray
    omega: np.ndarray
    start: np.ndarray
    cross: np.ndarray
    selfgram: np.ndarray
    corr: np.ndarray
    corr_first: np.ndarray
    stored: bool
    rows: np.ndarray
    hank: list[np.ndarray | None]
    gamma: np.ndarray


@dataclass
class _BlockFit:
    """DMDs of a block of nodes (local index i), zero-padded to rmax modes / R slow modes.

    rank (N,), lam/omega/amp (N, rmax), slow (N, rmax) (False beyond the rank); n_slow (N,);
    for the slow modes in order (slot < n_slow): coef b, om omega (N, R), M (N, pmax, R)
    coefficients on the node's src columns, y = T_src M (N, K, R), cross = A_src* M - B y
    (N, K, R), selfgram = M* G_src M (N, R, R); the vectors as hank (per level <= the block's,
    (N, p_l, R) or None) on the Hankel columns of the path and gamma (N, K_stored, R) on the
    stored vectors (rows (N, K_stored)).
    """

    rank: np.ndarray
    lam: np.ndarray
    omega: np.ndarray
    amp: np.ndarray
    slow: np.ndarray
    n_slow: np.ndarray
    coef: np.ndarray
    om: np.ndarray
    M: np.ndarray
    y: np.ndarray
    cross: np.ndarray
    selfgram: np.ndarray
    hank: list[np.ndarray | None]
    gamma: np.ndarray
    rows: np.ndarray


def _ranks(sigma: np.ndarray, d: int, p: int, rank: int | None) -> np.ndarray:
    """`truncation_rank` of every row of sigma ((N, p) descending), vectorised."""
    sig = sigma[:, : min(p, d)]
    if sig.shape[1] == 0:
        return np.zeros(sig.shape[0], dtype=np.int64)
    numerical = np.count_nonzero(sig > sig[:, :1] * SIGMA_RTOL, axis=1)
    if rank is None:
        beta = min(d, p) / max(d, p)
        omega = 0.56 * beta**3 - 0.95 * beta**2 + 1.82 * beta + 1.43
        tau = np.median(sig, axis=1) * omega
        wanted = np.maximum(np.count_nonzero(sig > tau[:, None], axis=1), 1)
    else:
        wanted = np.full(sig.shape[0], int(rank))
    return np.where(sig[:, 0] > 0, np.minimum(wanted, numerical), 0).astype(np.int64)


def _herm(a: np.ndarray) -> np.ndarray:
    return np.conj(np.swapaxes(a, -1, -2))


class _ModeStore:
    """Explicit vectors of the stored slow modes (first levels): (d,) rows, real and imaginary.

    Its capacity is _STORED_BYTES (a level is stored only if it fits): np.empty, so pages
    are mapped only as rows are written.
    """

    def __init__(self, d: int) -> None:
        cap = _STORED_BYTES // (16 * d)
        self.re = np.empty((cap, d))
        self.im = np.empty((cap, d))
        self.top = 0

    def fits(self, k: int) -> bool:
        return self.top + k <= self.re.shape[0]

    def push(self, k: int) -> int:
        """Reserve k rows; the index of the first."""
        first = self.top
        self.top += k
        return first


class _BatchedTree:
    """mrDMD with the nodes of each level fitted together (module doc, "Batched evaluation").

    The same algorithm and the same per-node formulas as `_mrdmd_per_node` (snapshot route),
    evaluated for a level at once: all Hankel Grams by one sliding kernel, the ancestor
    corrections by stacked matrix products, eigh/eig on stacks, amplitudes by a batched
    pivoted QR; explicit slow modes, their components and their correlations with the
    descendants' columns by numba kernels (or by FFT where that is cheaper), a few modes at a
    time. Levels are visited in order; a level's record (slow modes, correlations) is kept
    for all deeper levels.
    """

    def __init__(self, H: HankelOperator, dt: float, params: MrDMDParams, schedule: _Schedule) -> None:
        self.H = H
        self.s = H.signal
        self.d = H.delay
        self.dt = dt
        self.params = params
        self.sch = schedule
        self.L = params.levels
        m = H.n_samples
        self.sums_re = np.zeros((self.L, m))
        self.sums_im = np.zeros((self.L, m))
        # per level, per block: frequency, growth rate, |b| and node index of the slow modes
        self.levels: list[list[tuple[np.ndarray, ...]]] = [[] for _ in range(self.L)]
        self.nodes: list[list[MrDMDNode]] = [[] for _ in range(self.L)]
        self.stack: list[_Record] = []
        self.store = _ModeStore(self.d)
        # reused by every chunk (a fresh buffer would cost page faults each time): the explicit
        # vectors of modes that are not kept in the store
        self.per_chunk = max(4, _CHUNK_BYTES // (16 * self.d))
        self.chunk_re = np.empty((self.per_chunk, self.d))
        self.chunk_im = np.empty((self.per_chunk, self.d))
        # exact modes X' M (columns 1..p), projected U W = X M (columns 0..p-1)
        self.src_shift = 1 if params.exact else 0

    def run(self) -> MrDMDResult:
        for lv in range(self.L):
            self._level(lv, 0, 1 << lv)
        return self._assemble()

    # -- one level ----------------------------------------------------------------------
    def _level(self, lv: int, j0: int, j1: int) -> None:
        """Fit nodes j0..j1-1 of level lv (0-based) and take their slow modes (component, record)."""
        fit = self._fit(lv, j0, j1)
        self._record_nodes(lv, j0, j1, fit)
        n_slow = fit.n_slow
        k = int(n_slow.sum())
        R = int(n_slow.max()) if n_slow.size else 0
        inner = lv < self.L - 1
        # explicit vectors are kept while they fit, for a prefix of the levels only (so that a
        # substituted representation never refers to a vector that is not there)
        stored = inner and k > 0 and all(rec.stored for rec in self.stack) and self.store.fits(k)
        first_row = self.store.push(k) if stored else -1
        corr = self._descendant_columns(lv, j0, j1 - j0, R) if inner and R else None
        mode_first = np.cumsum(n_slow) - n_slow
        c0 = 0
        while k and c0 < j1 - j0:
            # nodes c0..c1-1: at least one node, at most per_chunk modes where possible
            c1 = c0 + max(1, int(np.searchsorted(np.cumsum(n_slow[c0:]), self.per_chunk, side="right")))
            self._chunk(lv, j0, c0, c1, fit, mode_first, first_row, corr)
            c0 = c1
        if corr is not None:
            self._push_record(lv, j0, j1, fit, corr, stored, first_row + mode_first)

    def _ancestors(self, lv: int, nodes: np.ndarray, cols: np.ndarray):
        """A = H_c^T L (N, c, K), T (N, K, c) and B = L* L (N, K, K) for nodes of level lv."""
        dt = self.dt
        sch = self.sch
        A, T = [], []
        K = sum(rec.slots for rec in self.stack)
        B = np.zeros((nodes.size, K, K), dtype=np.complex128)
        c = cols.shape[1]
        for rec in self.stack:
            shift = lv - rec.level
            anc = (nodes >> shift) - rec.first
            t = (cols[:, None, :] - rec.start[anc][:, None, None]) * dt
            T.append(rec.coef[anc][:, :, None] * np.exp(rec.omega[anc][:, :, None] * t))
            first = sch.ptr[lv][(anc + rec.first) << shift]
            row0 = rec.corr_first[anc, shift - 1] + sch.ptr[lv][nodes] - first
            A.append(rec.corr[row0[:, None] + np.arange(c)[None, :]])
            o, R = rec.offset, rec.slots
            B[:, o : o + R, o : o + R] = rec.selfgram[anc]
            if o:
                cross = rec.cross[anc]
                B[:, :o, o : o + R] = cross
                B[:, o : o + R, :o] = _herm(cross)
        return np.concatenate(A, axis=2), np.concatenate(T, axis=1), B

    def _fit(self, lv: int, j0: int, j1: int) -> _BlockFit:
        """The DMDs of nodes j0..j1-1 of level lv: grouped by snapshot count, then by rank."""
        sch, d, params = self.sch, self.d, self.params
        N = j1 - j0
        count = sch.count[lv][j0:j1]
        step = sch.step[lv][j0:j1]
        K = sum(rec.slots for rec in self.stack)
        pmax = max(int(count.max()) - 1, 0)
        lam = np.zeros((N, pmax), dtype=np.complex128)  # rank <= p
        amp = np.zeros((N, pmax), dtype=np.complex128)
        rank = np.zeros(N, dtype=np.int64)
        # per (count, rank): nodes, G, M, p, and A, T, B of the count group (None without ancestors)
        groups: list[
            tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray | None, np.ndarray | None, np.ndarray | None]
        ] = []
        fitted = np.flatnonzero(count >= 2)
        if fitted.size:
            grams = self.H.progression_grams(sch.start[lv][j0:j1][fitted], step[fitted], count[fitted])
            where = np.empty(N, dtype=np.int64)
            where[fitted] = np.arange(fitted.size)
        src = slice(self.src_shift, None)
        for c in np.unique(count[fitted]):
            c = int(c)
            loc = fitted[count[fitted] == c]
            G = grams[where[loc], :c, :c].astype(np.complex128)
            A: np.ndarray | None = None
            T: np.ndarray | None = None
            B: np.ndarray | None = None
            if K:
                nodes = j0 + loc
                cols = sch.cols[lv][sch.ptr[lv][nodes][:, None] + np.arange(c)[None, :]]
                A, T, B = self._ancestors(lv, nodes, cols)
                AT = A @ T
                G = G - AT - _herm(AT) + _herm(T) @ (B @ T)
                G = 0.5 * (G + _herm(G))
            p = c - 1
            mu, V = np.linalg.eigh(G[:, :p, :p])
            sigma = np.sqrt(np.clip(mu[:, ::-1], 0.0, None))
            V = V[:, :, ::-1]
            r_loc = _ranks(sigma, d, p, params.rank)
            rank[loc] = r_loc
            has = r_loc > 0
            if not has.any():
                continue
            mu2, Ug = np.linalg.eigh(G[has])
            F = np.sqrt(np.clip(mu2, 0.0, None))[:, :, None] * _herm(Ug)
            pos = np.cumsum(has) - 1
            for r in np.unique(r_loc[has]):
                r = int(r)
                sub = np.flatnonzero(r_loc == r)
                M0 = V[sub][:, :, :r] / sigma[sub][:, None, :r]
                lam_s, W = np.linalg.eig(_herm(M0) @ (G[sub][:, :p, 1:] @ M0))
                M = M0 @ W
                Fs = F[pos[sub]]
                amp_s = np.zeros((sub.size, r), dtype=np.complex128)
                rhs = np.ascontiguousarray(Fs[:, :, 0])
                _lstsq_pivoted(np.ascontiguousarray(Fs[:, :, src][:, :, :p] @ M), rhs, amp_s)
                lam[loc[sub], :r] = lam_s
                amp[loc[sub], :r] = amp_s
                if A is None or T is None or B is None:
                    groups.append((loc[sub], G[sub], M, p, None, None, None))
                else:
                    groups.append((loc[sub], G[sub], M, p, A[sub], T[sub], B[sub]))
        # omega and the slow selection, as _finish_node
        w = (sch.stop[lv][j0:j1] - sch.start[lv][j0:j1]).astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            rho = np.where(w > 0, params.max_cycles / (w * self.dt), math.inf)
            omega = np.log(lam) / (step * self.dt)[:, None]
        slow = (np.arange(pmax)[None, :] < rank[:, None]) & (np.abs(omega) <= 2 * np.pi * rho[:, None])
        n_slow = slow.sum(axis=1)
        R = int(n_slow.max()) if N else 0
        order = np.argsort(~slow, axis=1, kind="stable")[:, :R]  # slow modes first, in order
        filled = np.arange(R)[None, :] < n_slow[:, None]
        coef = np.where(filled, np.take_along_axis(amp, order, axis=1), 0)
        om = np.where(filled, np.take_along_axis(omega, order, axis=1), 0)
        Ms = np.zeros((N, pmax, R), dtype=np.complex128)
        y = np.zeros((N, K, R), dtype=np.complex128)
        cross = np.zeros((N, K, R), dtype=np.complex128)
        selfgram = np.zeros((N, R, R), dtype=np.complex128)
        if R:
            for loc, G, M, p, A, T, B in groups:
                k = min(M.shape[2], R)
                Mp = np.zeros((loc.size, p, R), dtype=np.complex128)
                Mp[:, :, :k] = np.take_along_axis(M, order[loc][:, None, :k], axis=2) * filled[loc][:, None, :k]
                Ms[loc, :p] = Mp
                s0, s1 = self.src_shift, self.src_shift + p
                selfgram[loc] = _herm(Mp) @ (G[:, s0:s1, s0:s1] @ Mp)
                if A is not None and T is not None and B is not None:
                    y_loc = T[:, :, s0:s1] @ Mp
                    y[loc] = y_loc
                    cross[loc] = _herm(A[:, s0:s1, :]) @ Mp - B @ y_loc
        hank, gamma, rows = self._representation(lv, j0, N, Ms, y)
        return _BlockFit(rank, lam, omega, amp, slow, n_slow, coef, om, Ms, y, cross, selfgram, hank, gamma, rows)

    def _representation(self, lv: int, j0: int, N: int, Ms: np.ndarray, y: np.ndarray):
        """The slow modes Phi = H_src M - L y of the block in terms of Hankel columns and stored vectors.

        Each ancestor slot k either is a stored vector (row of the store: gamma gets y_k) or
        has itself such a representation, which is substituted: Phi = sum_l H_l hank[l] -
        sum_stored Phi_s gamma_s, with hank[l] on the src columns of the path node at level l
        (hank[lv] = M, the node's own) and gamma over the stored slots.
        """
        R = Ms.shape[2]
        KS = sum(rec.slots for rec in self.stack if rec.stored)
        rows = np.full((N, KS), -1, dtype=np.int64)
        gamma = np.zeros((N, KS, R), dtype=np.complex128)
        hank: list[np.ndarray | None] = [None] * (lv + 1)
        hank[lv] = Ms
        nodes = j0 + np.arange(N)
        o = 0
        for rec in self.stack:  # stored records first (a prefix of the stack)
            anc = (nodes >> (lv - rec.level)) - rec.first
            yk = y[:, rec.offset : rec.offset + rec.slots, :]
            if rec.stored:
                rows[:, o : o + rec.slots] = rec.rows[anc]
                gamma[:, o : o + rec.slots] = yk
                o += rec.slots
                continue
            gamma -= rec.gamma[anc] @ yk
            for level, h in enumerate(rec.hank):
                if h is not None:
                    term = h[anc] @ yk
                    prev = hank[level]
                    hank[level] = -term if prev is None else prev - term
        return hank, gamma, rows

    def _record_nodes(self, lv: int, j0: int, j1: int, fit: _BlockFit) -> None:
        sch, dt = self.sch, self.dt
        lam, omega, amp, slow = (_frozen(x) for x in (fit.lam, fit.omega, fit.amp, fit.slow))
        self.levels[lv].append(
            (
                (omega.imag / (2 * np.pi))[slow],
                omega.real[slow],
                np.abs(amp[slow]),
                np.repeat(np.arange(j0, j1), fit.n_slow),
            )
        )
        for i in range(j1 - j0):
            j = j0 + i
            a, b, step, r = int(sch.start[lv][j]), int(sch.stop[lv][j]), int(sch.step[lv][j]), int(fit.rank[i])
            w = b - a
            self.nodes[lv].append(
                MrDMDNode(
                    lv + 1,
                    j,
                    a,
                    b,
                    step,
                    int(sch.count[lv][j]),
                    step * dt,
                    self.params.max_cycles / (w * dt) if w > 0 else math.inf,
                    r,
                    lam[i, :r],
                    omega[i, :r],
                    amp[i, :r],
                    slow[i, :r],
                )
            )

    # -- slow modes ---------------------------------------------------------------------
    def _descendant_columns(self, lv: int, first: int, n: int, R: int):
        """Rows for the correlations of nodes first..first+n-1 (level lv) with their descendants.

        Returns (cols, node_start, node_stop, corr_first, corr_re, corr_im): node i owns rows
        node_start[i]..node_stop[i]-1 of cols (the sampled columns of all its descendants),
        those of level lv + 1 + k from corr_first[i, k] (a node's descendants at one level are
        consecutive nodes, one slice of that level's columns); corr (rows, R) zeros.
        """
        sch = self.sch
        nodes = first + np.arange(n + 1)
        deeper = list(range(lv + 1, self.L))
        offs = [sch.ptr[k][nodes << (k - lv)] for k in deeper]
        sizes = np.stack([o[1:] - o[:-1] for o in offs], axis=1)  # (n, levels)
        corr_first = (np.cumsum(sizes.ravel()) - sizes.ravel()).reshape(sizes.shape)
        cols = np.concatenate(
            [sch.cols[k][o[i] : o[i + 1]] for i in range(n) for k, o in zip(deeper, offs, strict=True)]
        )
        node_start = corr_first[:, 0].copy()
        node_stop = node_start + sizes.sum(axis=1)
        return cols, node_start, node_stop, corr_first, np.zeros((cols.size, R)), np.zeros((cols.size, R))

    def _chunk(self, lv, j0, c0, c1, fit: _BlockFit, mode_first, first_row, corr) -> None:
        """Form, sum and (inner levels) correlate the slow modes of nodes j0+c0 .. j0+c1-1."""
        sch, d = self.sch, self.d
        n_slow = fit.n_slow[c0:c1]
        loc = np.repeat(np.arange(c0, c1), n_slow)  # block-local node of each mode
        k = loc.size
        if k == 0:
            return
        slot = np.arange(k) - np.repeat(np.cumsum(n_slow) - n_slow, n_slow)
        m0 = int(mode_first[c0])
        if first_row >= 0:  # stored: straight into the store
            vec_re, vec_im, base = self.store.re, self.store.im, first_row + m0
        else:
            if k > self.chunk_re.shape[0]:  # one node with more modes than a chunk
                self.chunk_re, self.chunk_im = np.empty((k, d)), np.empty((k, d))
            vec_re, vec_im, base = self.chunk_re, self.chunk_im, 0
        nodes = j0 + loc
        # the Hankel progressions of the representation: own src columns, and those of the
        # path nodes of the levels that contribute
        terms = [(level, h) for level, h in enumerate(fit.hank) if h is not None]
        width = max(h.shape[1] for _, h in terms)
        prog_start = np.zeros((k, len(terms)), dtype=np.int64)
        prog_step = np.ones((k, len(terms)), dtype=np.int64)
        prog_count = np.zeros((k, len(terms)), dtype=np.int64)
        prog_coef = np.zeros((k, len(terms), width), dtype=np.complex128)
        for g, (level, h) in enumerate(terms):
            anc = nodes >> (lv - level)
            st = sch.step[level][anc]
            prog_start[:, g] = sch.start[level][anc] + self.src_shift * st
            prog_step[:, g] = st
            prog_count[:, g] = sch.count[level][anc] - 1
            prog_coef[:, g, : h.shape[1]] = h[loc, :, slot]
        _form_modes(
            self.s,
            d,
            prog_start,
            prog_step,
            prog_count,
            prog_coef,
            np.ascontiguousarray(fit.rows[loc]),
            np.ascontiguousarray(fit.gamma[loc, :, slot]),
            self.store.re,
            self.store.im,
            vec_re[base : base + k],
            vec_im[base : base + k],
        )
        a = sch.start[lv][nodes]
        accumulate_exponential_sums_many(
            self.sums_re[lv],
            self.sums_im[lv],
            vec_re[base : base + k],
            vec_im[base : base + k],
            fit.coef[loc, slot],
            np.exp(fit.om[loc, slot] * self.dt),
            sch.stop[lv][nodes] - a,
            a,
        )
        if corr is None:
            return
        cols, node_start, node_stop, _, corr_re, corr_im = corr
        part = np.arange(c0, c1)[n_slow > 0]
        r = fit.n_slow[part]
        vec_first = base + mode_first[part] - m0
        a, b = sch.start[lv][j0 + part], sch.stop[lv][j0 + part]
        n_cols = node_stop[part] - node_start[part]
        direct = np.array(
            [_direct_is_cheaper(int(n_cols[i]), int(r[i]), d, int(b[i] - a[i])) for i in range(part.size)]
        )
        for i in np.flatnonzero(~direct):
            vec = slice(vec_first[i], vec_first[i] + r[i])
            full = self.H.rmatvec_cols(np.arange(a[i], b[i]), (vec_re[vec] + 1j * vec_im[vec]).T)
            rows = slice(node_start[part[i]], node_stop[part[i]])
            got = full[cols[rows] - a[i]]
            corr_re[rows, : r[i]] = got.real
            corr_im[rows, : r[i]] = got.imag
        if direct.any():
            _column_correlations(
                self.s,
                d,
                cols,
                node_start[part[direct]],
                node_stop[part[direct]],
                vec_first[direct],
                r[direct],
                vec_re,
                vec_im,
                corr_re,
                corr_im,
            )

    def _push_record(self, lv, j0, j1, fit: _BlockFit, corr, stored, store_first) -> None:
        """Push the record of the block (it has slow modes)."""
        _, _, _, corr_first, corr_re, corr_im = corr
        R = corr_re.shape[1]
        slots = np.arange(R)[None, :]
        self.stack.append(
            _Record(
                level=lv,
                first=j0,
                slots=R,
                offset=fit.y.shape[1],
                coef=fit.coef,
                omega=fit.om,
                start=self.sch.start[lv][j0:j1],
                cross=fit.cross,
                selfgram=0.5 * (fit.selfgram + _herm(fit.selfgram)),
                corr=corr_re + 1j * corr_im,
                corr_first=corr_first,
                stored=stored,
                rows=np.where(slots < fit.n_slow[:, None], store_first[:, None] + slots, -1)
                if stored
                else np.zeros((j1 - j0, 0), dtype=np.int64),
                hank=[] if stored else fit.hank,
                gamma=fit.gamma,
            )
        )

    # -- results ----------------------------------------------------------------------
    def _assemble(self) -> MrDMDResult:
        H, params = self.H, self.params
        counts = H.anti_diagonal_counts()
        signal = H.signal
        total = np.zeros(signal.size)
        levels = []
        for lv in range(self.L):
            freq, grow, amp, index = (np.concatenate(parts) for parts in zip(*self.levels[lv], strict=True))
            real = self.sums_re[lv] / counts
            imag = self.sums_im[lv] / counts
            total += real
            levels.append(
                MrDMDLevel(
                    level=lv + 1,
                    nodes=tuple(self.nodes[lv]),
                    frequency=_frozen(freq),
                    growth_rate=_frozen(grow),
                    amplitude=_frozen(amp),
                    node_index=_frozen(index.astype(np.int64)),
                    component=_frozen(real),
                    component_max_imag=float(np.max(np.abs(imag))) if imag.size else 0.0,
                )
            )
        d, n = H.shape
        return MrDMDResult(
            params, int(d), float(self.dt), int(n), tuple(levels), _frozen(signal - total), _frozen(signal)
        )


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
