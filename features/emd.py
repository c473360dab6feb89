"""Empirical mode decomposition (EMD) features: the sift of the ``emd`` package (Quinn et al.,
JOSS 6(59) 2021; ``emd.sift.sift`` 0.8.1: Huang et al. 1998 sift with Cauchy-type (sd) IMF
stopping and energy / extrema stopping of the whole sift), re-implemented in numba kernels.

Package choice: ``emd``'s sift, with the options of :class:`EMDParams`, was chosen over
``EMD-signal`` (PyEMD): about 0.3 s against 2.7 s for PyEMD's ``EMD.emd`` on one Table 5
window (48,333 samples), deterministic, with a published reference and a configurable
sift. Two thirds of emd's time went to scipy's FITPACK ``splrep`` / ``splev`` for the
envelopes and most of the rest to Python overhead, so this module no longer calls ``emd``:
it runs the same algorithm, operation for operation, in numba (about 10x faster: ~30 ms for
that window on one core). The IMFs and the residual are emd's bit for bit, and so are the
energies and energy shares; the kurtosis takes c^4 as (c^2)^2 rather than numpy's c**4
(which alone cost 20 ms), a difference of at most 2 ulp per value (measured: at most 6e-16
relative in the kurtosis). ``tests/test_emd.py`` compares with ``emd.sift.sift`` itself
when ``emd`` is installed. The sift reproduces emd's rules, edge cases included:

- extrema: strict local maxima / minima of the interior samples (``scipy.signal.
  argrelextrema``, order 1: a flat top of two or more equal samples is no extremum); the
  sift of an IMF stops when fewer than 2 maxima or 2 minima are left;
- envelope padding: emd's port of Rilling's ``boundary_conditions_emd.m`` with 2 extrema
  mirrored at each end, including its slicing quirk at the right end: when the signal ends
  beyond the last extremum (above the last maximum after a final minimum, or below the last
  minimum after a final maximum) *all* maxima (minima) are mirrored about the last sample;
- envelopes: FITPACK's interpolating cubic spline through the padded extrema (``curfit``,
  s = 0: knots at the data points but the second and the second-to-last, i.e. the not-a-knot
  spline, solved by Givens rotations as ``fpcurf`` does), evaluated as ``splev`` does (the
  de Boor-Cox recurrence of ``fpbspl``) at every sample;
- IMF stopping: local mean (upper + lower) / 2, h <- h - mean until
  sum((h_new - h)^2) / sum(h_new^2) < imf_sd_thresh (numpy's pairwise sums); more than
  1001 iterations is an error (emd's max_iters 1000);
- sift stopping, after each IMF: max_imfs IMFs, fewer than 2 maxima or 2 minima in the
  residual r, sum |r| < sift_thresh, or 20 log10(sum x^2) - 20 log10(sum r^2) >
  energy_thresh (emd's "dB" of sums of squares); a signal that cannot give one IMF is
  where emd 0.8.1 fails with UnboundLocalError: here it is all residual.

:func:`emd_components` returns a fixed number of rows, max_imfs + 1: IMFs 1..K (IMF 1 the
fastest oscillation) and the residual last. When the sift stops before max_imfs IMFs (its
stopping rules, or too few extrema), the missing IMF rows are zeros, so every window yields
the same feature schema; their energy and energy share are 0 and their kurtosis NaN. A signal
with fewer than 2 maxima or 2 minima (a constant, a monotone ramp) is all residual. The
residual row is x minus the IMF rows; should the sift's residual be exactly zero, emd leaves
its column out and the last IMF becomes the residual row, as before.

Features, keys "emd.<imf>.<feature>" with <imf> = 1..max_imfs and "residual":
energy = sum c^2 / fs [u^2 s]; energy_share = energy / sum of all rows' energies;
kurtosis = m4 / m2^2 about the mean (NaN for an all-zero row).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = ["EMDParams", "emd_components", "emd_features", "emd_feature_names"]

# emd's get_next_imf: the sift of one IMF fails after this many iterations (max_iters)
_MAX_ITERS = 1000
# emd's interp_envelope: extrema padded at each end (extrema_opts pad_width)
_PAD_WIDTH = 2


@dataclass(frozen=True)
class EMDParams:
    """Options of the sift (``emd.sift.sift``'s names and, but for max_imfs, defaults).

    Parameters
    ----------
    max_imfs : int
        Fixed number of IMF rows (emd's max_imfs).
    sift_thresh, energy_thresh : float
        Whole-sift stopping rules: sum |residual| below sift_thresh, or the energy ratio of
        signal to residual above energy_thresh (dB).
    imf_sd_thresh : float
        Per-IMF sd stopping threshold (emd's ``imf_opts={'sd_thresh': ...}``, default 0.1).
    """

    max_imfs: int = 8
    sift_thresh: float = 1e-8
    energy_thresh: float = 50.0
    imf_sd_thresh: float = 0.1

    def __post_init__(self) -> None:
        if int(self.max_imfs) != self.max_imfs or self.max_imfs < 1:
            raise ValueError(f"max_imfs must be a positive integer, got {self.max_imfs!r}")


# ----------------------------------------------------------------------------- kernels


@njit(cache=True)
def _pairwise_block(a, lo, n, stride):  # pragma: no cover - numba
    """numpy's pairwise_sum of the n <= 128 elements a[lo + stride * i]: sequential from -0.0
    below 8 elements, else 8 accumulators combined as a tree, then the rest."""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[lo + stride * i]
        return res
    r0 = a[lo]
    r1 = a[lo + stride]
    r2 = a[lo + 2 * stride]
    r3 = a[lo + 3 * stride]
    r4 = a[lo + 4 * stride]
    r5 = a[lo + 5 * stride]
    r6 = a[lo + 6 * stride]
    r7 = a[lo + 7 * stride]
    i = 8
    stop = n - n % 8
    while i < stop:
        k = lo + stride * i
        r0 += a[k]
        r1 += a[k + stride]
        r2 += a[k + 2 * stride]
        r3 += a[k + 3 * stride]
        r4 += a[k + 4 * stride]
        r5 += a[k + 5 * stride]
        r6 += a[k + 6 * stride]
        r7 += a[k + 7 * stride]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + stride * i]
        i += 1
    return res


@njit(cache=True)
def _pairwise_sum(a):  # pragma: no cover - numba
    """np.sum(a) in numpy's order (pairwise_sum: halves rounded to multiples of 8 down to
    blocks of <= 128), so that the stopping metrics are the very numbers emd compares with
    its thresholds. numpy recurses; this walks the same tree with an explicit stack, because
    numba's cache cannot reload a recursive function (it segfaults)."""
    n = a.size
    if n <= 128:
        return _pairwise_block(a, 0, n, 1)
    los = np.empty(64, np.int64)
    ns = np.empty(64, np.int64)
    right = np.zeros(64, np.bool_)  # the node's left half is summed, its right half is next
    left = np.empty(64)
    depth = 0
    los[0] = 0
    ns[0] = n
    right[0] = False
    while True:
        if ns[depth] > 128:  # descend into the left half
            half = ns[depth] // 2
            half -= half % 8
            los[depth + 1] = los[depth]
            ns[depth + 1] = half
            right[depth + 1] = False
            depth += 1
            continue
        value = _pairwise_block(a, los[depth], ns[depth], 1)
        depth -= 1
        while depth >= 0 and right[depth]:  # both halves done: left + right, up one level
            value = left[depth] + value
            depth -= 1
        if depth < 0:
            return value
        # the left half of node `depth` is done: keep it, go to its right half
        left[depth] = value
        right[depth] = True
        half = ns[depth] // 2
        half -= half % 8
        los[depth + 1] = los[depth] + half
        ns[depth + 1] = ns[depth] - half
        right[depth + 1] = False
        depth += 1


@njit(cache=True)
def _extrema(x, imax, imin):  # pragma: no cover - numba
    """Strict local maxima and minima of x[1:-1] (argrelextrema order 1) into imax / imin
    (each of length >= x.size); returns their counts. Branch-free: an extremum of a noisy
    signal is a coin toss for the branch predictor."""
    nmax = 0
    nmin = 0
    for i in range(1, x.size - 1):
        a = x[i - 1]
        b = x[i]
        c = x[i + 1]
        imax[nmax] = i
        nmax += (b > a) & (b > c)
        imin[nmin] = i
        nmin += (b < a) & (b < c)
    return nmax, nmin


@njit(cache=True)
def _pad_extrema(indmin, indmax, x):  # pragma: no cover - numba
    """emd's ``_pad_extrema_rilling(indmin, indmax, x, pad_width=2)``, line by line (the same
    slices, so the same extrema at the ends): padded minima and maxima locations (int64,
    increasing, the first < 0 and the last >= x.size) and values."""
    pw = _PAD_WIDTH
    last = x.size - 1
    # start
    if indmax[0] < indmin[0]:
        if x[0] > x[indmin[0]]:
            lmax = indmax[1 : pw + 1][::-1].copy()
            lmin = indmin[:pw][::-1].copy()
            lsym = indmax[0]
        else:
            lmax = indmax[:pw][::-1].copy()
            lmin = np.concatenate((indmin[: pw - 1][::-1].copy(), np.zeros(1, np.int64)))
            lsym = 0
    else:
        if x[0] > x[indmax[0]]:
            lmax = indmax[:pw][::-1].copy()
            lmin = indmin[1 : pw + 1][::-1].copy()
            lsym = indmin[0]
        else:
            lmin = indmin[:pw][::-1].copy()
            lmax = np.concatenate((indmax[: pw - 1][::-1].copy(), np.zeros(1, np.int64)))
            lsym = 0
    # stop; emd writes indmax[-(pad_width - 2):], which for pad_width 2 is indmax[0:], every
    # maximum (or minimum), not the last 0: kept, it is what emd's envelopes are made of
    if indmax[-1] < indmin[-1]:
        if x[last] < x[indmax[-1]]:
            rmax = indmax[-pw:][::-1].copy()
            rmin = indmin[-pw - 1 : -1][::-1].copy()
            rsym = indmin[-1]
        else:
            rmax = np.concatenate((np.full(1, last, np.int64), indmax[-(pw - 2) :][::-1].copy()))
            rmin = indmin[-(pw - 1) :][::-1].copy()
            rsym = last
    else:
        if x[last] > x[indmin[-1]]:
            rmax = indmax[-pw - 1 : -1][::-1].copy()
            rmin = indmin[-pw:][::-1].copy()
            rsym = indmax[-1]
        else:
            rmax = indmax[-(pw - 1) :][::-1].copy()
            rmin = np.concatenate((np.full(1, last, np.int64), indmin[-(pw - 2) :][::-1].copy()))
            rsym = last
    tlmin = 2 * lsym - lmin
    tlmax = 2 * lsym - lmax
    trmin = 2 * rsym - rmin
    trmax = 2 * rsym - rmax
    # the mirrored extrema must reach beyond both ends, else mirror about the end samples
    if tlmin[0] >= 0 or tlmax[0] >= 0:
        if lsym == indmax[0]:
            lmax = indmax[:pw][::-1].copy()
        else:
            lmin = indmin[:pw][::-1].copy()
        lsym = 0
        tlmin = 2 * lsym - lmin
        tlmax = 2 * lsym - lmax
        if tlmin[0] >= 0:
            raise ValueError("Left min not padded enough.")
        if tlmax[0] >= 0:
            raise ValueError("Left max not padded enough.")
    if trmin[-1] <= last or trmax[-1] <= last:
        if rsym == indmax[-1]:
            rmax = indmax[-pw - 1 : -1][::-1].copy()
        else:
            rmin = indmin[-pw - 1 : -1][::-1].copy()
        rsym = x.size
        trmin = 2 * rsym - rmin
        trmax = 2 * rsym - rmax
        if trmin[-1] <= last:
            raise ValueError("Right min not padded enough.")
        if trmax[-1] <= last:
            raise ValueError("Right max not padded enough.")
    tmin = np.concatenate((tlmin, indmin, trmin))
    tmax = np.concatenate((tlmax, indmax, trmax))
    vmin = np.concatenate((x[lmin], x[indmin], x[rmin]))
    vmax = np.concatenate((x[lmax], x[indmax], x[rmax]))
    return tmin, vmin, tmax, vmax


@njit(cache=True, error_model="numpy")
def _bsplines(tm2, tm1, t0, t1, t2, t3, x):  # pragma: no cover - numba
    """FITPACK ``fpbspl`` for k = 3: the 4 cubic B-splines that are non-zero at x in the knot
    interval [t0, t1) (knots t(l-2) .. t(l+3)), the same operations in the same order. Its
    test for equal knots is left out: every difference here spans [t0, t1), so it is > 0
    whenever that interval is not empty, and only non-empty intervals are evaluated."""
    f = 1.0 / (t1 - t0)
    b1 = 0.0 + f * (t1 - x)
    b2 = f * (x - t0)
    f = b1 / (t1 - tm1)
    g1 = 0.0 + f * (t1 - x)
    g2 = f * (x - tm1)
    f = b2 / (t2 - t0)
    g2 = g2 + f * (t2 - x)
    g3 = f * (x - t0)
    f = g1 / (t1 - tm2)
    h1 = 0.0 + f * (t1 - x)
    h2 = f * (x - tm2)
    f = g2 / (t2 - tm1)
    h2 = h2 + f * (t2 - x)
    h3 = f * (x - tm1)
    f = g3 / (t3 - t0)
    h3 = h3 + f * (t3 - x)
    h4 = f * (x - t0)
    return h1, h2, h3, h4


@njit(cache=True, error_model="numpy")
def _givens(piv, ww):  # pragma: no cover - numba
    """FITPACK ``fpgivs``: (cos, sin, new ww) of the rotation that zeroes piv against ww."""
    store = abs(piv)
    if store >= ww:
        q = ww / piv
        dd = store * np.sqrt(1.0 + q * q)
    else:
        q = piv / ww
        dd = ww * np.sqrt(1.0 + q * q)
    return ww / dd, piv / dd, dd


@njit(cache=True, error_model="numpy")
def _spline_setup(xd, t, a, z):  # pragma: no cover - numba
    """``fpcurf``'s knots for interpolation (k = 3): x(1) four times, x(3) .. x(m-2), x(m)
    four times; and the zeroed band matrix a (m, 4) and right-hand side z."""
    m = xd.size
    for i in range(m - 4):
        t[4 + i] = xd[2 + i]
    for j in range(4):
        t[j] = xd[0]
        t[m + 3 - j] = xd[m - 1]
    for i in range(m):
        z[i] = 0.0
        for j in range(4):
            a[i, j] = 0.0


@njit(cache=True, error_model="numpy")
def _spline_row(xi, yi, ell, t, a, z, m, h):  # pragma: no cover - numba
    """One data point (xi, yi) of ``fpcurf``: find its knot interval t(ell) <= xi < t(ell+1)
    (1-based ell, from the previous point's; t(ell+1) is t[ell]), evaluate its row of the
    collocation matrix into ``h`` (4,) and rotate it into the triangle a, z (Givens,
    ``fprota``). Returns ell."""
    while not (xi < t[ell] or ell == m):
        ell += 1
    h[0], h[1], h[2], h[3] = _bsplines(t[ell - 3], t[ell - 2], t[ell - 1], t[ell], t[ell + 1], t[ell + 2], xi)
    r = ell - 4  # rows ell-3 .. ell (1-based) take columns 1 .. 4 of the band
    for j in range(4):  # fpcurf's rotation of the new row into the band, column by column
        if h[j] != 0.0:
            co, si, dd = _givens(h[j], a[r, 0])
            a[r, 0] = dd
            s = z[r]
            z[r] = co * s + si * yi
            yi = co * yi - si * s
            for i in range(1, 4 - j):
                s = a[r, i]
                a[r, i] = co * s + si * h[j + i]
                h[j + i] = co * h[j + i] - si * s
        r += 1
    return ell


@njit(cache=True, error_model="numpy")
def _back_substitution(i, a, z, c, m):  # pragma: no cover - numba
    """Row i (0-based) of FITPACK ``fpback``: c[i] from c[i+1 .. i+3] in the band a."""
    store = z[i]
    for k in range(1, min(3, m - 1 - i) + 1):
        store = store - c[i + k] * a[i, k]
    c[i] = store / a[i, 0]


@njit(cache=True, error_model="numpy")
def _interpolating_spline(xd, yd):  # pragma: no cover - numba
    """FITPACK ``curfit`` for s = 0, k = 3, unit weights (``scipy.interpolate.splrep(xd, yd)``):
    knots t (m + 4) and B-spline coefficients c (m) of the not-a-knot interpolating spline.

    ``fpcurf``'s interpolation branch operation for operation: each point's row of the
    collocation matrix is rotated into an upper triangular band (``fpbspl``, ``fpgivs``,
    ``fprota``), then ``fpback``.
    """
    m = xd.size
    t = np.empty(m + 4)
    c = np.empty(m)
    a = np.empty((m, 4))
    z = np.empty(m)
    _spline_setup(xd, t, a, z)
    h = np.empty(4)  # one row of the collocation matrix, reused point after point
    ell = 4
    for it in range(m):
        ell = _spline_row(xd[it], yd[it], ell, t, a, z, m, h)
    c[m - 1] = z[m - 1] / a[m - 1, 0]
    for i in range(m - 2, -1, -1):
        _back_substitution(i, a, z, c, m)
    return t, c


@njit(cache=True, error_model="numpy")
def _spline_values(t, c, out):  # pragma: no cover - numba
    """out[p] = the spline (t, c) of :func:`_interpolating_spline` at p = 0 .. out.size-1,
    as ``splev`` computes it (``fpbspl``, then sum c * B left to right).

    Knot interval by knot interval: within one, the knots are loop invariants and the points
    are independent, so the loop is vectorised (IEEE division and products round the same
    in any lane).
    """
    m = c.size
    hi = out.size
    for ell in range(4, m + 1):  # [t(ell), t(ell+1)) with t(ell) = t[ell-1]
        t0 = t[ell - 1]
        t1 = t[ell]
        if not t0 < t1:
            continue
        p0 = max(0, int(np.ceil(t0)))
        p1 = min(hi, int(np.ceil(t1)))
        if ell == m:  # splev's last interval takes every point beyond it
            p1 = hi
        tm2 = t[ell - 3]
        tm1 = t[ell - 2]
        t2 = t[ell + 1]
        t3 = t[ell + 2]
        c0 = c[ell - 4]
        c1 = c[ell - 3]
        c2 = c[ell - 2]
        c3 = c[ell - 1]
        for p in range(p0, p1):
            h1, h2, h3, h4 = _bsplines(tm2, tm1, t0, t1, t2, t3, float(p))
            sp = 0.0 + c0 * h1
            sp = sp + c1 * h2
            sp = sp + c2 * h3
            sp = sp + c3 * h4
            out[p] = sp


@njit(cache=True, error_model="numpy")
def _next_imf(x, sd_thresh, max_iters):  # pragma: no cover - numba
    """emd's ``get_next_imf`` (env_step_size 1, stop_method 'sd'): the next IMF of x and the
    number of iterations, or -1 when it did not converge in max_iters + 1 iterations."""
    n = x.size
    proto = x.copy()
    nxt = np.empty(n)
    upper = np.empty(n)
    lower = np.empty(n)
    sq = np.empty(n)
    imax = np.empty(n, np.int64)
    imin = np.empty(n, np.int64)
    niters = 0
    while True:
        if niters > max_iters:
            return proto, -1
        niters += 1
        nmax, nmin = _extrema(proto, imax, imin)
        if nmax < 2 or nmin < 2:  # no envelope: proto is the IMF
            return proto, niters
        tmin, vmin, tmax, vmax = _pad_extrema(imin[:nmin], imax[:nmax], proto)
        # emd's interp_envelope: splrep through the padded extrema, splev at every sample
        t, c = _interpolating_spline(tmax.astype(np.float64), vmax)
        _spline_values(t, c, upper)
        t, c = _interpolating_spline(tmin.astype(np.float64), vmin)
        _spline_values(t, c, lower)
        for i in range(n):
            nxt[i] = proto[i] - (upper[i] + lower[i]) / 2.0
        for i in range(n):
            d = nxt[i] - proto[i]
            sq[i] = d * d
        num = _pairwise_sum(sq)
        for i in range(n):
            sq[i] = nxt[i] * nxt[i]
        den = _pairwise_sum(sq)
        proto, nxt = nxt, proto
        # 0/0 and x/0 as numpy has them (NaN, inf: no stop), hence error_model="numpy"
        if num / den < sd_thresh:
            return proto, niters


@njit(cache=True)
def _extrema_counts(x):  # pragma: no cover - numba
    """Numbers of strict local maxima and minima of x (:func:`_extrema`)."""
    n = x.size
    return _extrema(x, np.empty(n, np.int64), np.empty(n, np.int64))


@njit(cache=True)
def _minus_sums(x, rows, count, out):  # pragma: no cover - numba
    """out = x - rows[:count].sum(axis=0) with the sum of each column in numpy's order for a
    row of emd's (m, count) IMF array (pairwise over the row, count <= 128), which is how
    numpy computes emd's ``X - imf.sum(axis=1)`` and, on the transposed output,
    ``x - modes.sum(axis=0)``."""
    if count > 128:
        raise ValueError("more than 128 IMFs")
    m = x.size
    flat = rows.reshape(-1)
    for i in range(m):
        if count == 0:
            out[i] = x[i] - 0.0
        else:
            out[i] = x[i] - _pairwise_block(flat, i, count, m)


@njit(cache=True)
def _row_moments(rows):  # pragma: no cover - numba
    """Per row r of rows (k, m): sum r^2, and the central moments m2 = mean(c^2) and
    m4 = mean((c^2)^2) with c = r - mean(r), the numbers numpy gives for
    (rows * rows).sum(axis=1) and np.mean(c2, axis=1) etc. (pairwise sums, then / m), in
    one buffer instead of six temporary (k, m) arrays."""
    k, m = rows.shape
    sumsq = np.empty(k)
    m2 = np.empty(k)
    m4 = np.empty(k)
    buf = np.empty(m)
    for j in range(k):
        r = rows[j]
        for i in range(m):
            buf[i] = r[i] * r[i]
        sumsq[j] = _pairwise_sum(buf)
        mean = _pairwise_sum(r) / m
        for i in range(m):
            c = r[i] - mean
            buf[i] = c * c
        m2[j] = _pairwise_sum(buf) / m
        for i in range(m):
            buf[i] = buf[i] * buf[i]
        m4[j] = _pairwise_sum(buf) / m
    return sumsq, m2, m4


# ----------------------------------------------------------------------------- the sift


def _continue_sift(
    sumsq_x: float,
    residual: np.ndarray,
    layer: int,
    params: EMDParams,
    sift_thresh: float | None,
    energy_thresh: float | None,
) -> bool:
    """emd's ``check_sift_continue`` (no Rilling test) after ``layer`` IMFs; sumsq_x is
    np.sum(x**2). The sums are numpy's, on the same numbers, so the same decisions."""
    if layer == params.max_imfs:
        return False
    npeaks, ntroughs = _extrema_counts(residual)
    if npeaks < 2 or ntroughs < 2:
        return False
    if sift_thresh is not None and np.abs(residual).sum() < sift_thresh:
        return False
    if energy_thresh is not None:
        # emd's _energy_difference: 20 log10(sum x^2) - 20 log10(sum r^2). Its log10 has
        # where=sum > 0 without out=, undefined for a zero sum; a residual with extrema has
        # sum r^2 > 0 unless it underflows, and then sum |r| < sift_thresh has stopped the
        # sift already (with sift_thresh 0 this stops it: ratio inf)
        with np.errstate(divide="ignore"):
            ratio = 20 * np.log10(sumsq_x) - 20 * np.log10(np.sum(residual**2))
        if ratio > energy_thresh:
            return False
    return True


def _sift(x: np.ndarray, params: EMDParams) -> tuple[np.ndarray, int]:
    """emd's ``sift`` of x (m,): rows (max_imfs + 1, m) and ncols, emd's output being
    rows[:ncols].T (the IMFs, then the residual unless it is exactly zero); ncols = 0 where
    emd 0.8.1 raises UnboundLocalError (not even one IMF sifted)."""
    K = int(params.max_imfs)
    rows = np.zeros((K + 1, x.size))
    if not _continue_sift(0.0, x, 0, params, None, None):
        return rows, 0
    sumsq_x = np.sum(x**2)
    proto = x
    layer = 0
    while True:
        imf, niters = _next_imf(proto, float(params.imf_sd_thresh), _MAX_ITERS)
        if niters < 0:
            raise RuntimeError(f"EMD sift failed: IMF {layer + 1} did not converge in {_MAX_ITERS + 1} iterations")
        rows[layer] = imf
        layer += 1
        proto = np.empty(x.size)
        _minus_sums(x, rows, layer, proto)  # emd: X - imf.sum(axis=1)
        if not _continue_sift(sumsq_x, proto, layer, params, params.sift_thresh, params.energy_thresh):
            break
    if np.sum(np.abs(proto)) != 0:
        rows[layer] = proto
        return rows, layer + 1
    return rows, layer


def emd_components(signal: np.ndarray, params: EMDParams = EMDParams()) -> np.ndarray:
    """IMFs and residual of a signal.

    Parameters
    ----------
    signal : ndarray, shape (m,)
        Finite samples, m >= 4.
    params : EMDParams
        Sift options.

    Returns
    -------
    ndarray, shape (max_imfs + 1, m)
        IMF rows 1..max_imfs (zeros after the last sifted IMF) and the residual last; the
        rows sum to the signal (module docstring).

    Raises
    ------
    ValueError
        If the signal is not one-dimensional with >= 4 finite samples.
    RuntimeError
        If the sift of one IMF does not converge in 1001 iterations (emd raises its
        ``EMDSiftCovergeError`` there).
    """
    x = np.asarray(signal, dtype=float)
    if x.ndim != 1 or x.size < 4:
        raise ValueError(f"signal must be one-dimensional with >= 4 samples, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("signal contains NaN or infinite values")
    K = int(params.max_imfs)
    out, ncols = _sift(np.ascontiguousarray(x), params)
    if ncols == 0:  # not even one IMF (too few extrema): the whole signal is residual
        out[K] = x
        return out
    # the residual is emd's last column unless it is exactly zero (which needs IMFs
    # reproducing the signal to the last bit; emd then leaves it out): the IMF rows are the
    # columns before it, and the residual row is recomputed from them
    modes = ncols - 1
    out[modes:K] = 0.0
    _minus_sums(x, out, modes, out[K])  # x - modes.sum(axis=0)
    return out


def emd_feature_names(max_imfs: int = 8) -> list[str]:
    """Keys of :func:`emd_features` in order."""
    labels = [str(i) for i in range(1, max_imfs + 1)] + ["residual"]
    return [f"emd.{lab}.{f}" for lab in labels for f in ("energy", "energy_share", "kurtosis")]


def emd_features(signal: np.ndarray, sample_rate: float, params: EMDParams = EMDParams()) -> dict[str, float]:
    """Energy (u^2 s), energy share and kurtosis of each IMF and the residual.

    Parameters
    ----------
    signal : ndarray, shape (m,)
        The window (see :func:`emd_components`).
    sample_rate : float
        Samples per second.
    params : EMDParams
        Sift options.

    Returns
    -------
    dict of str to float
        Keys :func:`emd_feature_names` (params.max_imfs), module docstring.
    """
    rows = emd_components(signal, params)
    sumsq, m2, m4 = _row_moments(rows)
    energy = sumsq / sample_rate
    total = energy.sum()
    share = energy / total if total > 0 else np.full(rows.shape[0], np.nan)
    # m4 from (c^2)^2, not c**4: numpy's float power costs ~50 ns a value (20 ms for a
    # 48,333-sample window, as much as the sift); the two differ by <= 2 ulp per value
    with np.errstate(invalid="ignore", divide="ignore"):
        kurt = np.where(m2 > 0, m4 / np.where(m2 > 0, m2, 1.0) ** 2, np.nan)
    labels = [str(i) for i in range(1, params.max_imfs + 1)] + ["residual"]
    out: dict[str, float] = {}
    for i, lab in enumerate(labels):
        out[f"emd.{lab}.energy"] = float(energy[i])
        out[f"emd.{lab}.energy_share"] = float(share[i])
        out[f"emd.{lab}.kurtosis"] = float(kurt[i])
    return out
