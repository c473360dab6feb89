"""Tests of features.hankel: every operation of HankelOperator against the explicit matrix.

The references are built here from first principles (H[t, k] = s[k + t] by explicit loops,
anti-diagonal means by explicit index sums), never from the operator under test.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import gearcm.features.hankel as hankel
from gearcm.features.hankel import HankelOperator, accumulate_exponential_sums, accumulate_exponential_sums_many

SETTINGS = settings(max_examples=60, deadline=None)


def dense_hankel(s: np.ndarray, d: int) -> np.ndarray:
    """H[t, k] = s[k + t] by an explicit double loop."""
    n = s.size - d + 1
    H = np.empty((d, n))
    for t in range(d):
        for k in range(n):
            H[t, k] = s[k + t]
    return H


def antidiagonal_mean(M: np.ndarray) -> np.ndarray:
    """Mean of M[t, k] over t + k = j, by explicit loops."""
    d, n = M.shape
    sums = np.zeros(d + n - 1, dtype=M.dtype)
    counts = np.zeros(d + n - 1)
    for t in range(d):
        for k in range(n):
            sums[t + k] += M[t, k]
            counts[t + k] += 1
    return sums / counts


@st.composite
def problems(draw, max_m=70):
    m = draw(st.integers(2, max_m))
    d = draw(st.integers(1, m))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    return rng.standard_normal(m), d, rng


# ----------------------------------------------------------------------------- products


@SETTINGS
@given(problems())
def test_matvec_rmatvec_match_dense(prob):
    s, d, rng = prob
    H, D = HankelOperator(s, d), dense_hankel(s, d)
    n = D.shape[1]
    assert H.shape == D.shape == (d, s.size - d + 1)
    v = rng.standard_normal(n)
    vc = rng.standard_normal((n, 3)) + 1j * rng.standard_normal((n, 3))
    u = rng.standard_normal(d)
    uc = rng.standard_normal((d, 2)) + 1j * rng.standard_normal((d, 2))
    scale = np.abs(s).max() * (1 + max(d, n))
    np.testing.assert_allclose(H.matvec(v), D @ v, atol=1e-12 * scale)
    np.testing.assert_allclose(H.matvec(vc), D @ vc, atol=1e-12 * scale)
    np.testing.assert_allclose(H.rmatvec(u), D.T @ u, atol=1e-12 * scale)
    np.testing.assert_allclose(H.rmatvec(uc), D.T @ uc, atol=1e-12 * scale)


@SETTINGS
@given(problems(), st.data())
def test_columns_and_column_products_match_dense(prob, data):
    s, d, rng = prob
    H, D = HankelOperator(s, d), dense_hankel(s, d)
    n = D.shape[1]
    idx = np.array(data.draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=12)))
    np.testing.assert_array_equal(H.columns(idx), D[:, idx])
    coeff = rng.standard_normal((idx.size, 2)) + 1j * rng.standard_normal((idx.size, 2))
    u = rng.standard_normal((d, 3)) + 1j * rng.standard_normal((d, 3))
    scale = np.abs(s).max() * (1 + max(d, idx.size))
    for limit in (hankel._EXPLICIT_LIMIT, 0):  # explicit blocks, then the FFT paths
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(hankel, "_EXPLICIT_LIMIT", limit)
            np.testing.assert_allclose(H.matvec_cols(idx, coeff), D[:, idx] @ coeff, atol=1e-12 * scale)
            np.testing.assert_allclose(H.matvec_cols(idx, coeff[:, 0]), D[:, idx] @ coeff[:, 0], atol=1e-12 * scale)
            np.testing.assert_allclose(H.rmatvec_cols(idx, u), D[:, idx].T @ u, atol=1e-12 * scale)
            ur = u[:, 0].real
            np.testing.assert_allclose(H.rmatvec_cols(idx, ur), D[:, idx].T @ ur, atol=1e-12 * scale)


# ----------------------------------------------------------------------------- gram


@SETTINGS
@given(problems(max_m=120), st.data())
def test_gram_progressions_match_dense(prob, data):
    s, d, _ = prob
    D = dense_hankel(s, d)
    H = HankelOperator(s, d)
    n = D.shape[1]
    stride = data.draw(st.integers(1, max(1, n)))
    a0 = data.draw(st.integers(0, n - 1))
    b0 = data.draw(st.integers(0, n - 1))
    a = np.arange(a0, n, stride)[: data.draw(st.integers(1, n))]
    b = np.arange(b0, n, stride)[: data.draw(st.integers(1, n))]
    scale = (s**2).sum() + 1
    np.testing.assert_allclose(H.gram(a, b), D[:, a].T @ D[:, b], atol=1e-12 * scale)
    G = H.gram(a)
    np.testing.assert_allclose(G, D[:, a].T @ D[:, a], atol=1e-12 * scale)
    np.testing.assert_array_equal(G, G.T)


@SETTINGS
@given(problems(), st.data())
def test_gram_arbitrary_index_sets_match_dense(prob, data):
    s, d, _ = prob
    D = dense_hankel(s, d)
    H = HankelOperator(s, d)
    n = D.shape[1]
    a = np.array(data.draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=10)))
    b = np.array(data.draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=10)))
    scale = (s**2).sum() + 1
    np.testing.assert_allclose(H.gram(a, b), D[:, a].T @ D[:, b], atol=1e-12 * scale)


def test_gram_long_sliding_diagonals_with_refresh():
    """Many sliding-window updates per diagonal (stride << d, > _GRAM_REFRESH entries)."""
    rng = np.random.default_rng(7)
    s = 3.0 + rng.standard_normal(2000)  # a mean offset makes the running sums large
    d = 300
    H, D = HankelOperator(s, d), dense_hankel(s, d)
    for stride in (1, 3, 149, 150, 400):
        a = np.arange(5, D.shape[1], stride)
        b = np.arange(11, D.shape[1], stride)
        ref = D[:, a].T @ D[:, b]
        np.testing.assert_allclose(H.gram(a, b), ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    assert max(hankel._GRAM_REFRESH, d // 2) < 1700  # the stride-1 case above did refresh


def test_gram_of_contiguous_block_is_lagged_autocorrelation():
    """Closed form: for a pure tone the lagged products have a closed-form sum."""
    d, m, w = 64, 300, 0.37
    s = np.cos(w * np.arange(m))
    G = HankelOperator(s, d).gram(np.arange(10), np.arange(20, 25))
    # sum_t cos(w(a+t)) cos(w(b+t)) = (d/2) cos(w(a-b)) + (1/2) sum_t cos(w(a+b+2t))
    i = np.arange(10)[:, None]
    j = np.arange(20, 25)[None, :]
    tail = 0.5 * np.sin(w * d) / np.sin(w) * np.cos(w * (i + j + d - 1))
    np.testing.assert_allclose(G, 0.5 * d * np.cos(w * (i - j)) + tail, atol=1e-11)


@SETTINGS
@given(problems(max_m=160), st.data())
def test_progression_grams_of_many_nodes_match_dense(prob, data):
    """Grams of several progressions at once (the nodes of one mrDMD level): each equals the
    explicit H[:, c]^T H[:, c] of its own columns, whether its sums were slid in from the
    previous progression (adjacent starts, equal steps) or started afresh."""
    s, d, _ = prob
    D = dense_hankel(s, d)
    n = D.shape[1]
    k = data.draw(st.integers(1, 6))
    starts = np.sort(np.array(data.draw(st.lists(st.integers(0, n - 1), min_size=k, max_size=k))))
    steps = np.array(data.draw(st.lists(st.sampled_from([1, 2, 3, 7]), min_size=k, max_size=k)))
    counts = np.array([data.draw(st.integers(0, (n - 1 - a) // st_ + 1)) for a, st_ in zip(starts, steps, strict=True)])
    G = HankelOperator(s, d).progression_grams(starts, steps, counts)
    assert G.shape == (k, max(counts.max(), 0), max(counts.max(), 0))
    scale = (s**2).sum() + 1
    for q in range(k):
        c = starts[q] + steps[q] * np.arange(counts[q])
        np.testing.assert_allclose(G[q, : counts[q], : counts[q]], D[:, c].T @ D[:, c], atol=1e-12 * scale)
        assert not G[q, counts[q] :].any() and not G[q, :, counts[q] :].any()


def test_progression_grams_slide_across_many_adjacent_nodes():
    """A level of 128 adjacent nodes (step 3, d >> step): the sums slide from node to node over
    thousands of updates and stay as accurate as fresh sums (refreshes bound the drift)."""
    rng = np.random.default_rng(3)
    s = 2.0 + rng.standard_normal(3000)  # an offset makes the running sums large
    d = 900
    n = s.size - d + 1
    starts = np.arange(0, n - 16, 16)
    steps = np.full(starts.size, 3)
    counts = np.full(starts.size, 6)
    G = HankelOperator(s, d).progression_grams(starts, steps, counts)
    D = dense_hankel(s, d)
    for q in range(starts.size):
        c = starts[q] + 3 * np.arange(6)
        ref = D[:, c].T @ D[:, c]
        np.testing.assert_allclose(G[q], ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


@SETTINGS
@given(problems(max_m=90), st.data())
def test_rmatvec_groups_match_dense(prob, data):
    """Each group's columns against its own vectors: H[:, cols_g]^T V_g^T, zeros beyond |V_g|."""
    s, d, rng = prob
    D = dense_hankel(s, d)
    n = D.shape[1]
    sizes = data.draw(st.lists(st.integers(0, 20), min_size=1, max_size=4))
    nvec = data.draw(st.lists(st.integers(0, 3), min_size=len(sizes), max_size=len(sizes)))
    cols = rng.integers(0, n, sum(sizes))
    col_ptr = np.concatenate([[0], np.cumsum(sizes)])
    vec_ptr = np.concatenate([[0], np.cumsum(nvec)])
    V = rng.standard_normal((vec_ptr[-1], d)) + 1j * rng.standard_normal((vec_ptr[-1], d))
    got = HankelOperator(s, d).rmatvec_groups(cols, col_ptr, V, vec_ptr)
    assert got.shape == (cols.size, max(nvec))
    scale = np.abs(s).max() * d * 4
    for g in range(len(sizes)):
        rows = slice(col_ptr[g], col_ptr[g + 1])
        ref = D[:, cols[rows]].T @ V[vec_ptr[g] : vec_ptr[g + 1]].T
        np.testing.assert_allclose(got[rows, : nvec[g]], ref, atol=1e-12 * scale)
        assert not got[rows, nvec[g] :].any()
    real = HankelOperator(s, d).rmatvec_groups(cols, col_ptr, V.real, vec_ptr)
    np.testing.assert_allclose(real, got.real, atol=1e-12 * scale)  # real vectors, real products


@SETTINGS
@given(problems(max_m=50), st.data())
def test_exponential_sums_of_many_modes_match_dense(prob, data):
    """Modes with their own widths and offsets (decaying ones four at a time, growing ones alone,
    several at one offset): the sums equal the explicit anti-diagonal sums of each block."""
    s, d, rng = prob
    n = s.size - d + 1
    k = data.draw(st.integers(1, 9))
    off = np.array([data.draw(st.integers(0, n - 1)) for _ in range(k)])
    if data.draw(st.booleans()):
        off[:] = off[0]  # the modes of one node share its offset
    w = np.array([data.draw(st.integers(0, n - o)) for o in off])
    mod = np.exp(rng.uniform(-0.2, 0.2 if data.draw(st.booleans()) else 0.0, k))
    z = mod * np.exp(1j * rng.uniform(-np.pi, np.pi, k))
    c = rng.standard_normal(k) + 1j * rng.standard_normal(k)
    phi = rng.standard_normal((k, d)) + 1j * rng.standard_normal((k, d))
    M = np.zeros((d, n), dtype=complex)
    for r in range(k):
        M[:, off[r] : off[r] + w[r]] += np.outer(phi[r], c[r] * z[r] ** np.arange(w[r]))
    ref = antidiagonal_mean(M) * HankelOperator(s, d).anti_diagonal_counts()
    out_re, out_im = np.zeros(s.size), np.zeros(s.size)
    accumulate_exponential_sums_many(
        out_re, out_im, np.ascontiguousarray(phi.real), np.ascontiguousarray(phi.imag), c, z, w, off
    )
    np.testing.assert_allclose(out_re + 1j * out_im, ref, atol=1e-11 * (1 + np.abs(M).max()) * k * min(d, n))


# ----------------------------------------------------------------------------- averaging


@SETTINGS
@given(problems(max_m=50), st.data())
def test_hankel_average_matches_dense_antidiagonal_mean(prob, data):
    s, d, rng = prob
    H = HankelOperator(s, d)
    n = s.size - d + 1
    r = data.draw(st.integers(1, 4))
    off = data.draw(st.integers(0, n - 1))
    w = data.draw(st.integers(1, n - off))
    cplx = data.draw(st.booleans())
    Lf = rng.standard_normal((d, r)) + (1j * rng.standard_normal((d, r)) if cplx else 0)
    Rf = rng.standard_normal((r, w))
    M = np.zeros((d, n), dtype=Lf.dtype)
    M[:, off : off + w] = Lf @ Rf
    got = H.hankel_average(Lf, Rf, col_offset=off)
    np.testing.assert_allclose(got, antidiagonal_mean(M), atol=1e-12 * (1 + np.abs(M).max()) * r)
    assert np.iscomplexobj(got) == cplx


@SETTINGS
@given(problems(max_m=50), st.data())
def test_hankel_average_exponential_matches_dense(prob, data):
    s, d, rng = prob
    H = HankelOperator(s, d)
    n = s.size - d + 1
    r = data.draw(st.integers(1, 4))
    off = data.draw(st.integers(0, n - 1))
    w = data.draw(st.integers(1, n - off))
    # ratios inside and outside the unit circle (forward and backward recurrences)
    mod = np.exp(rng.uniform(-0.2, 0.2, r))
    z = mod * np.exp(1j * rng.uniform(-np.pi, np.pi, r))
    c = rng.standard_normal(r) + 1j * rng.standard_normal(r)
    phi = rng.standard_normal((d, r)) + 1j * rng.standard_normal((d, r))
    dyn = c[:, None] * z[:, None] ** np.arange(w)[None, :]
    M = np.zeros((d, n), dtype=complex)
    M[:, off : off + w] = phi @ dyn
    tol = 1e-11 * (1 + np.abs(M).max()) * r
    np.testing.assert_allclose(H.hankel_average_exponential(phi, c, z, w, off), antidiagonal_mean(M), atol=tol)
    raw = np.zeros(s.size, dtype=complex)
    accumulate_exponential_sums(raw, phi, c, z, w, off)
    np.testing.assert_allclose(raw / H.anti_diagonal_counts(), antidiagonal_mean(M), atol=tol)


@SETTINGS
@given(problems())
def test_hankel_average_of_the_embedding_returns_the_signal(prob):
    s, d, _ = prob
    H = HankelOperator(s, d)
    n = s.size - d + 1
    np.testing.assert_allclose(H.hankel_average(dense_hankel(s, d), np.eye(n)), s, atol=1e-12 * (1 + np.abs(s).max()))


def test_hankel_average_of_low_rank_factors_of_tones_returns_the_signal():
    """A sum of K tones has a rank-2K Hankel matrix: its truncated SVD factors average back to s."""
    m, d = 900, 120
    k = np.arange(m)
    s = np.cos(0.05 * k + 0.3) + 0.5 * np.cos(0.31 * k + 1.0) + 0.2 * np.sin(1.7 * k)
    U, sv, Vt = np.linalg.svd(dense_hankel(s, d), full_matrices=False)
    assert sv[6] < 1e-10 * sv[0]  # rank 6 exactly
    got = HankelOperator(s, d).hankel_average(U[:, :6] * sv[:6], Vt[:6])
    np.testing.assert_allclose(got, s, atol=1e-11)


def test_anti_diagonal_counts():
    for m, d in [(10, 1), (10, 10), (10, 4), (10, 7), (11, 6)]:
        H = HankelOperator(np.zeros(m), d)
        n = m - d + 1
        j = (np.arange(d)[:, None] + np.arange(n)[None, :]).ravel()
        np.testing.assert_array_equal(H.anti_diagonal_counts(), np.bincount(j))
        assert H.anti_diagonal_counts().sum() == d * n


# ----------------------------------------------------------------------------- errors


def test_to_dense_refuses_large_matrices_with_a_clear_error():
    H = HankelOperator(np.zeros(48_333), 33_333)
    assert H.shape == (33_333, 15_001)
    with pytest.raises(ValueError, match=r"33333 x 15001 .* above the limit"):
        H.to_dense()
    small = HankelOperator(np.arange(6.0), 3)
    np.testing.assert_array_equal(small.to_dense(), [[0, 1, 2, 3], [1, 2, 3, 4], [2, 3, 4, 5]])
    with pytest.raises(ValueError, match="above the limit"):
        small.to_dense(max_elements=11)


def test_invalid_inputs():
    with pytest.raises(ValueError, match="1-D"):
        HankelOperator(np.zeros((3, 3)), 2)
    with pytest.raises(TypeError, match="real"):
        HankelOperator(np.zeros(5, dtype=complex), 2)
    with pytest.raises(ValueError, match="finite"):
        HankelOperator(np.array([0.0, np.nan, 1.0]), 2)
    with pytest.raises(ValueError, match="delay"):
        HankelOperator(np.zeros(5), 6)
    with pytest.raises(ValueError, match="delay"):
        HankelOperator(np.zeros(5), 0)
    H = HankelOperator(np.arange(10.0), 4)
    with pytest.raises(IndexError):
        H.columns([7])
    with pytest.raises(IndexError):
        H.progression_grams([5], [1], [3])  # columns 5..7, n = 7
    with pytest.raises(ValueError, match="steps"):
        H.progression_grams([0], [0], [2])
    with pytest.raises(ValueError, match="offsets"):
        H.rmatvec_groups([0, 1], [0, 1], np.ones((1, 4)), [0, 1])
    with pytest.raises(ValueError, match="outside"):
        accumulate_exponential_sums_many(
            np.zeros(10), np.zeros(10), np.ones((1, 4)), np.ones((1, 4)), [1], [0.5], [5], [3]
        )
    with pytest.raises(IndexError):
        H.gram([-1, 2])
    with pytest.raises(TypeError):
        H.columns([1.5])
    with pytest.raises(ValueError):
        H.matvec(np.zeros(6))
    with pytest.raises(ValueError):
        H.hankel_average(np.zeros((4, 1)), np.zeros((1, 3)), col_offset=5)
    # the operator keeps its own read-only copy of the signal
    s = np.arange(10.0)
    H = HankelOperator(s, 4)
    s[0] = 99.0
    assert H.signal[0] == 0.0 and not H.signal.flags.writeable
