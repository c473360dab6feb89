"""Tests of features.mrdmd: closed forms, the dense SVD reference, invariants, and PyDMD.

- closed forms: pure tones give exact DMD eigenvalues exp(+-2 pi i f dt_sub) and land at the
  level predicted by the dyadic cut-off;
- the matrix-free `mrdmd` against `mrdmd_dense` (explicit Hankel matrix, SVD-based exact
  DMD, explicit anti-diagonal means) on small problems, for every code path;
- components + residual = signal, and the residual equals the anti-diagonal mean of the
  explicit final residual matrix;
- PyDMD's MrDMD (test-only dependency) in the configuration where the algorithms coincide.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

import gearcm.features.hankel as hankel
import gearcm.features.mrdmd as mrdmd_module
from gearcm.features.mrdmd import (
    SIGMA_RTOL,
    MrDMDParams,
    dyadic_ranges,
    mrdmd,
    mrdmd_dense,
    node_step,
    truncation_rank,
)


def hankel_matrix(s, d):
    n = s.size - d + 1
    return np.stack([s[k : k + d] for k in range(n)], axis=1)


def antidiagonal_mean(M):
    d, n = M.shape
    out = np.zeros(d + n - 1, dtype=M.dtype)
    cnt = np.zeros(d + n - 1)
    for t in range(d):
        out[t : t + n] += M[t]
        cnt[t : t + n] += 1
    return out / cnt


def matched_max_error(a, b):
    """Largest |a_i - b_pi(i)| under the best one-to-one matching (a, b same size)."""
    assert a.size == b.size
    if a.size == 0:
        return 0.0
    cost = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(cost)
    return float(cost[i, j].max())


def tones(t, spec):
    return sum(a * np.cos(2 * np.pi * f * t + ph) for a, f, ph in spec)


# ----------------------------------------------------------------------------- parameters, schedule


def test_params_validation():
    MrDMDParams()
    MrDMDParams(levels=1, max_cycles=0.5, rank=3, nyquist_factor=None, exact=False, min_snapshots=2)
    for bad in [
        dict(levels=0),
        dict(levels=2.0),
        dict(max_cycles=0),
        dict(max_cycles=float("inf")),
        dict(rank=0),
        dict(rank=True),
        dict(nyquist_factor=0.5),
        dict(nyquist_factor=float("nan")),
        dict(exact="yes"),
        dict(min_snapshots=1),
        dict(solver="qr"),
    ]:
        with pytest.raises(ValueError):
            MrDMDParams(**bad)
    with pytest.raises(dataclasses.FrozenInstanceError):
        MrDMDParams().levels = 3  # frozen


def test_dyadic_ranges_form_a_nested_binary_partition():
    n, L = 15_001, 8
    ranges = dyadic_ranges(n, L)
    assert [len(r) for r in ranges] == [2 ** (level - 1) for level in range(1, L + 1)]
    for lv in ranges:
        assert lv[0][0] == 0 and lv[-1][1] == n
        assert all(lv[i][1] == lv[i + 1][0] for i in range(len(lv) - 1))
    for parent, children in zip(ranges[:-1], ranges[1:], strict=True):
        for i, (a, b) in enumerate(parent):
            assert children[2 * i] == (a, a + (b - a) // 2) and children[2 * i + 1] == (a + (b - a) // 2, b)
    # equals np.array_split (PyDMD's split) when 2**(L-1) divides n
    for lv, parts in enumerate(dyadic_ranges(512, 6)):
        split = np.array_split(np.arange(512), 2**lv)
        assert parts == [(int(p[0]), int(p[-1]) + 1) for p in split]


def test_node_step_table5_root():
    """Table 5: 15,001 snapshots, defaults: step floor(15001 / 8) = 1875 -> 9 snapshots."""
    p = MrDMDParams()
    assert node_step(15_001, p) == 1875
    assert np.arange(0, 15_001, 1875).size == 9
    assert node_step(15_001, MrDMDParams(nyquist_factor=None)) == 1


@settings(max_examples=200, deadline=None)
@given(
    st.integers(2, 100_000),
    st.sampled_from([1, 2, 4, 6.5]),
    st.sampled_from([0.5, 1, 2, 3]),
    st.integers(2, 20),
)
def test_node_step_gives_the_required_snapshot_rate(n_cols, nf, mc, min_snap):
    p = MrDMDParams(nyquist_factor=nf, max_cycles=mc, min_snapshots=min_snap)
    s = node_step(n_cols, p)
    count = np.arange(0, n_cols, s).size
    assert s >= 1
    # sampling rate 1/(s dt) >= nf * 2 rho = 2 nf mc / (n_cols dt)
    assert s == 1 or s <= n_cols / (2 * nf * mc)
    assert count >= min(min_snap, n_cols)
    # and it is the largest such step (sub-sampling is not wasted)
    s1 = s + 1
    assert s1 > n_cols / (2 * nf * mc) or np.arange(0, n_cols, s1).size < min_snap or s1 > n_cols - 1


def test_truncation_rank_rules():
    sigma = np.array([10.0, 5.0, 1.0, 1e-3, 1e-9])
    assert truncation_rank(sigma, 100, 5, 3) == 3
    assert truncation_rank(sigma, 100, 5, 10) == 4  # numerical floor SIGMA_RTOL
    assert 1e-9 < SIGMA_RTOL * 10 and 1e-3 > SIGMA_RTOL * 10
    # Gavish-Donoho: tau = omega(beta) median(sigma), beta = 5/100
    beta = 0.05
    tau = (0.56 * beta**3 - 0.95 * beta**2 + 1.82 * beta + 1.43) * 1.0
    assert truncation_rank(sigma, 100, 5, None) == int(np.sum(sigma > tau)) == 2
    assert truncation_rank(np.zeros(4), 10, 4, None) == 0
    assert truncation_rank(np.ones(4), 10, 4, None) == 1  # nothing above tau: rank 1 (as PyDMD)


def test_invalid_mrdmd_inputs():
    s = np.random.default_rng(0).standard_normal(100)
    with pytest.raises(ValueError, match="delay"):
        mrdmd(s, 100, 1e-3)
    with pytest.raises(ValueError, match="dt"):
        mrdmd(s, 10, 0.0)
    with pytest.raises(ValueError, match="1-D"):
        mrdmd(s.reshape(10, 10), 3, 1e-3)
    with pytest.raises(ValueError, match="above the limit"):
        mrdmd_dense(np.zeros(5000), 2500, 1.0)


# ----------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("nyquist_factor", [None, 4])
def test_single_node_exact_dmd_recovers_tone_frequencies(nyquist_factor):
    """d > 2 x tones: the Hankel matrix has rank 2K and the DMD eigenvalues are exp(+-2 pi i f dt_sub)."""
    fs = 1000.0
    dt = 1 / fs
    if nyquist_factor is None:
        m, d, spec = 2000, 64, [(1.0, 13.7, 0.3), (0.6, 61.3, 1.1), (0.3, 177.9, 2.0)]
        params = MrDMDParams(levels=1, rank=6, nyquist_factor=None, max_cycles=1000)
    else:
        # 800 columns, step 100 (8 snapshots, dt_sub = 0.1 s, Nyquist 5 Hz): tones below it
        m, d, spec = 1199, 400, [(1.0, 1.3, 0.4), (0.5, 3.1, 2.2), (0.3, 4.2, 1.0)]
        params = MrDMDParams(levels=1, rank=6, nyquist_factor=4, max_cycles=1)
    s = tones(np.arange(m) * dt, spec)
    res = mrdmd(s, d, dt, params)
    node = res.node(1, 0)
    f = np.array(sorted(x[1] for x in spec))
    if nyquist_factor is not None:
        assert node.step == 100 and node.n_snapshots == 8
    assert node.rank == 2 * len(spec)
    got = np.sort(node.frequencies[node.frequencies > 0])
    np.testing.assert_allclose(got, f, rtol=1e-8)
    np.testing.assert_allclose(np.sort(node.frequencies[node.frequencies < 0]), -f[::-1], rtol=1e-8)
    assert np.all(np.abs(node.growth_rates) < 1e-8 * 2 * np.pi * f.min())
    np.testing.assert_allclose(np.abs(node.eigenvalues), 1.0, atol=1e-10)
    # the eigenvalues are exactly exp(i 2 pi f dt_sub)
    lam_ref = np.exp(2j * np.pi * np.concatenate([f, -f]) * node.dt_sub)
    assert matched_max_error(node.eigenvalues, lam_ref) < 1e-9
    if nyquist_factor is None:
        # max_cycles = 1000: every mode is slow, the one level reconstructs the whole signal
        assert node.slow.all()
        np.testing.assert_allclose(res.levels[0].component, s, atol=1e-9)
        assert np.abs(res.residual).max() < 1e-9


def test_ill_conditioned_node_svd_solver_keeps_dense_accuracy():
    """Tones far slower than the delay window (0.3, 0.71 Hz seen through 64 ms windows) make
    the snapshot matrix ill-conditioned (cond ~1e4): the Gram route squares it, the explicit
    SVD route does not. Both are exact DMD of the same pairs."""
    dt = 1e-3
    m, d, f = 4000, 64, np.array([0.3, 0.71])
    s = tones(np.arange(m) * dt, [(1.0, 0.3, 0.4), (0.5, 0.71, 2.2)])
    X = hankel_matrix(s, d)[:, np.arange(0, m - d + 1, 492)]
    cond = np.linalg.svd(X[:, :-1], compute_uv=False)
    assert cond[0] / cond[3] > 1e3
    for solver, rtol in (("svd", 1e-10), ("snapshots", 1e-5)):
        node = mrdmd(s, d, dt, MrDMDParams(levels=1, rank=4, solver=solver)).node(1, 0)
        assert node.step == 492 and node.rank == 4
        np.testing.assert_allclose(np.sort(node.frequencies[node.frequencies > 0]), f, rtol=rtol)
    with pytest.raises(ValueError, match="solver='svd'"):
        import gearcm.features.mrdmd as mr

        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(mr, "_SVD_SOLVER_LIMIT", 10)
            mrdmd(s, d, dt, MrDMDParams(levels=1, solver="svd"))


def test_tones_land_at_the_level_of_the_dyadic_cutoff():
    """rho_l = max_cycles 2**(l-1) / T_1: a 0.4 rho_1 tone is slow at level 1, a 3.3 rho_1 tone first at level 3.

    With the default sub-sampling (8 snapshots per node) both tones stay below the
    sub-sampled Nyquist rate 4 rho_l at every level, so nothing aliases.
    """
    dt = 1e-3
    d, n = 64, 1024
    m = n + d - 1
    t = np.arange(m) * dt
    rho1 = 1 / (n * dt)
    slow_tone = np.cos(2 * np.pi * 0.4 * rho1 * t + 0.4)
    fast_tone = 0.7 * np.cos(2 * np.pi * 3.3 * rho1 * t + 1.3)
    s = slow_tone + fast_tone
    res = mrdmd(s, d, dt, MrDMDParams(levels=5, rank=4))

    lv1, lv2, lv3 = res.levels[:3]
    np.testing.assert_allclose(np.sort(np.abs(lv1.frequency)), [0.4 * rho1] * 2, rtol=1e-7)
    assert lv2.frequency.size == 0
    np.testing.assert_allclose(np.abs(lv3.frequency), 3.3 * rho1, rtol=1e-6)
    assert lv3.frequency.size == 2 * 4  # a conjugate pair in each of the 4 nodes
    for lv in res.levels:
        for node in lv.nodes:
            assert np.all(np.abs(node.omega[node.slow]) <= 2 * np.pi * node.rho)
            assert node.rho == pytest.approx(2 ** (lv.level - 1) * rho1, rel=1e-2)
    np.testing.assert_allclose(lv1.component, slow_tone, atol=1e-8)
    np.testing.assert_allclose(lv3.component, fast_tone, atol=1e-8)
    for lv in (lv2, *res.levels[3:]):
        assert np.abs(lv.component).max() < 1e-8
    assert np.abs(res.residual).max() < 1e-8
    np.testing.assert_allclose(res.components.sum(axis=0) + res.residual, s, atol=1e-12)


# ----------------------------------------------------------------------------- dense reference


def noisy_signal(m, dt, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(m) * dt
    s = tones(t, [(1.0, 3.0, 0.0), (0.5, 40.0, 1.0), (0.3, 170.0, 2.0), (0.2, 333.0, 0.5)])
    return s + 0.1 * rng.standard_normal(m)


CASES = {
    # name: (m, d, params); comments give the code path of the nodes
    "subsampled-snapshots": (1200, 60, MrDMDParams(levels=5)),
    "subsampled-fixed-rank-long-delay": (1300, 400, MrDMDParams(levels=6, rank=6)),
    "subsampled-projected-nf2": (1500, 100, MrDMDParams(levels=5, nyquist_factor=2, exact=False, max_cycles=2)),
    "full-covariance-route": (700, 40, MrDMDParams(levels=5, rank=8, nyquist_factor=None)),
    "full-snapshot-route": (500, 300, MrDMDParams(levels=4, rank=8, nyquist_factor=None)),
    "full-svht-projected": (800, 50, MrDMDParams(levels=4, nyquist_factor=None, exact=False)),
    "svd-solver-subsampled": (1200, 60, MrDMDParams(levels=5, solver="svd")),
    "svd-solver-full-projected": (
        600,
        40,
        MrDMDParams(levels=4, rank=8, nyquist_factor=None, exact=False, solver="svd"),
    ),
}
SLOW_CASES = ("full-snapshot-route", "full-svht-projected")  # several seconds each: make test, not test-fast


def compare(a, b, scale):
    assert len(a.levels) == len(b.levels)
    for la, lb in zip(a.levels, b.levels, strict=True):
        assert len(la.nodes) == len(lb.nodes) == 2 ** (la.level - 1)
        for na, nb in zip(la.nodes, lb.nodes, strict=True):
            assert (na.col_start, na.col_stop, na.step, na.n_snapshots) == (
                nb.col_start,
                nb.col_stop,
                nb.step,
                nb.n_snapshots,
            )
            assert na.rank == nb.rank, (la.level, na.index)
            assert na.n_slow == nb.n_slow, (la.level, na.index)
            assert matched_max_error(na.eigenvalues, nb.eigenvalues) < 1e-8
            assert matched_max_error(na.omega[na.slow], nb.omega[nb.slow]) < 1e-8 * (1 + np.abs(nb.omega).max())
        np.testing.assert_allclose(np.sort(la.frequency), np.sort(lb.frequency), rtol=1e-7, atol=1e-8)
        np.testing.assert_allclose(la.component, lb.component, atol=1e-9 * scale)
        assert la.component_max_imag < 1e-10 * scale
    np.testing.assert_allclose(a.residual, b.residual, atol=1e-9 * scale)


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_CASES else n for n in CASES])
def test_matrix_free_mrdmd_matches_dense_reference(name):
    m, d, params = CASES[name]
    dt = 1e-3
    s = noisy_signal(m, dt, seed=len(name))
    ours = mrdmd(s, d, dt, params)
    ref, recons, final = mrdmd_dense(s, d, dt, params, return_matrices=True)
    scale = np.abs(s).max()
    # the test is not vacuous: several levels take modes
    assert sum(lv.frequency.size > 0 for lv in ref.levels) >= 2
    # no eigenvalue sits on a cut-off (a rounding flip would make the comparison ill-posed)
    for lv in ref.levels:
        for node in lv.nodes:
            if node.rank:
                margin = np.abs(np.abs(node.omega) / (2 * np.pi * node.rho) - 1)
                assert margin.min() > 1e-6
    compare(ours, ref, scale)
    # the dense reference itself: H = sum of level reconstructions + final residual matrix,
    # and its components are the anti-diagonal means of its reconstructions
    H = hankel_matrix(s, d)
    np.testing.assert_allclose(recons.sum(axis=0) + final, H, atol=1e-12 * scale)
    for lv, R in zip(ref.levels, recons, strict=True):
        np.testing.assert_allclose(lv.component, antidiagonal_mean(R).real, atol=1e-12 * scale)
    np.testing.assert_allclose(ref.residual, antidiagonal_mean(final).real, atol=1e-12 * scale)
    # invariant: components + residual = signal (both implementations)
    for r in (ours, ref):
        np.testing.assert_allclose(r.components.sum(axis=0) + r.residual, s, atol=1e-12 * scale)


def test_fft_paths_of_the_operator_give_the_same_decomposition(monkeypatch):
    """Force the FFT correlation paths of HankelOperator (no explicit column blocks)."""
    m, d, params = CASES["full-covariance-route"]
    s = noisy_signal(m, 1e-3, seed=5)
    ref = mrdmd_dense(s, d, 1e-3, params)
    monkeypatch.setattr(hankel, "_EXPLICIT_LIMIT", 0)
    compare(mrdmd(s, d, 1e-3, params), ref, np.abs(s).max())
    m, d, params = CASES["subsampled-fixed-rank-long-delay"]
    s = noisy_signal(m, 1e-3, seed=6)
    compare(mrdmd(s, d, 1e-3, params), mrdmd_dense(s, d, 1e-3, params), np.abs(s).max())


def test_result_structure_and_reporting():
    dt = 1 / 66_666.67
    s = noisy_signal(3000, 1e-3, seed=11)
    res = mrdmd(s, 200, dt, MrDMDParams(levels=4))
    assert res.delay == 200 and res.n_snapshots == 2801 and res.components.shape == (4, 3000)
    for lv in res.levels:
        k = lv.frequency.size
        assert lv.growth_rate.shape == lv.amplitude.shape == lv.node_index.shape == (k,)
        assert np.all(lv.amplitude >= 0)
        # every reported mode is a slow mode of the node it names
        for f, g, i in zip(lv.frequency, lv.growth_rate, lv.node_index, strict=True):
            node = lv.nodes[i]
            assert node.index == i
            assert np.any(np.isclose(node.frequencies[node.slow], f) & np.isclose(node.growth_rates[node.slow], g))
            assert np.hypot(f * 2 * np.pi, g) <= 2 * np.pi * node.rho * (1 + 1e-12)
        for node in lv.nodes:
            assert node.rho == pytest.approx(1.0 / ((node.col_stop - node.col_start) * dt))
            assert node.dt_sub == pytest.approx(node.step * dt)
    assert not res.residual.flags.writeable
    assert res.max_imag < 1e-10


# ----------------------------------------------------------------------------- batched evaluation

BATCHED_CASES = {
    # name: (m, d, params, module constants to override, (which records keep explicit vectors,
    # which correlation methods run)); every node on the snapshot route
    "defaults-long-delay": (1500, 700, MrDMDParams(levels=6), {}, ({True}, {"direct"})),
    "fixed-rank-projected-nf2": (
        1500,
        300,
        MrDMDParams(levels=6, rank=5, exact=False, nyquist_factor=2),
        {},
        ({True}, {"direct"}),
    ),
    "max-cycles-3": (1700, 250, MrDMDParams(levels=5, max_cycles=3), {}, ({True}, {"direct"})),
    # no explicit vectors kept: every mode formed from Hankel columns, one node per chunk
    "nothing-stored-small-chunks": (
        1500,
        700,
        MrDMDParams(levels=6),
        {"_STORED_BYTES": 0, "_CHUNK_BYTES": 0},
        ({False}, {"direct"}),
    ),
    # explicit vectors for the first levels only (room for 5), the deeper ones substituted
    "stored-prefix": (1500, 700, MrDMDParams(levels=6), {"_STORED_BYTES": 16 * 700 * 5}, ({True, False}, {"direct"})),
    # every correlation with the descendants by FFT instead of direct dot products
    "fft-correlations": (1500, 700, MrDMDParams(levels=6), {"hankel._EXPLICIT_LIMIT": 0}, ({True}, {"fft"})),
}


def _override(monkeypatch, constants):
    for name, value in constants.items():
        module, attr = (hankel, name.split(".")[1]) if name.startswith("hankel.") else (mrdmd_module, name)
        monkeypatch.setattr(module, attr, value)


def _forbid_per_node(monkeypatch):
    def per_node(*args, **kwargs):
        raise AssertionError("the node-by-node path was used")

    monkeypatch.setattr(mrdmd_module, "_mrdmd_per_node", per_node)


def _spy(monkeypatch):
    """Which records keep explicit vectors, and which correlation methods run."""
    seen: dict[str, set] = {"stored": set(), "corr": set()}
    push, direct = mrdmd_module._BatchedTree._push_record, mrdmd_module._column_correlations
    fft = hankel.HankelOperator.rmatvec_cols

    def spy_push(self, lv, j0, j1, fit, corr, stored, store_first):
        seen["stored"].add(bool(stored))
        return push(self, lv, j0, j1, fit, corr, stored, store_first)

    def spy_direct(*args):
        seen["corr"].add("direct")
        return direct(*args)

    def spy_fft(self, *args):
        seen["corr"].add("fft")
        return fft(self, *args)

    monkeypatch.setattr(mrdmd_module._BatchedTree, "_push_record", spy_push)
    monkeypatch.setattr(mrdmd_module, "_column_correlations", spy_direct)
    monkeypatch.setattr(hankel.HankelOperator, "rmatvec_cols", spy_fft)
    return seen


@pytest.mark.parametrize("name", list(BATCHED_CASES))
def test_batched_levels_match_dense_reference(name, monkeypatch):
    """The level-batched evaluation (module doc) against the explicit-matrix SVD reference,
    with its storage, chunking and correlation choices forced each way."""
    m, d, params, constants, (stored, methods) = BATCHED_CASES[name]
    dt = 1e-3
    s = noisy_signal(m, dt, seed=len(name))
    ref = mrdmd_dense(s, d, dt, params)
    assert sum(lv.frequency.size > 0 for lv in ref.levels) >= 2
    for lv in ref.levels:  # no eigenvalue on a cut-off (the comparison must be well posed)
        for node in lv.nodes:
            if node.rank:
                assert np.abs(np.abs(node.omega) / (2 * np.pi * node.rho) - 1).min() > 1e-6
    _override(monkeypatch, constants)
    _forbid_per_node(monkeypatch)
    seen = _spy(monkeypatch)
    ours = mrdmd(s, d, dt, params)
    assert seen == {"stored": stored, "corr": methods}  # the case exercises what it names
    scale = np.abs(s).max()
    compare(ours, ref, scale)
    np.testing.assert_allclose(ours.components.sum(axis=0) + ours.residual, s, atol=1e-12 * scale)


def test_batched_levels_match_the_node_by_node_path_on_a_full_tree():
    """255 nodes, gear-like signal, defaults: too large for the dense reference, so against the
    depth-first node-by-node evaluation (itself checked against the dense one above): the same
    nodes, ranks and slow modes, and the same components."""
    fs = 10_000.0
    m, d = 6_000, 1_500
    t = np.arange(m) / fs
    rng = np.random.default_rng(4)
    shaft = 2 * np.pi * 25 * t
    s = (1 + 0.3 * np.cos(shaft)) * np.cos(20 * shaft + 0.2 * np.sin(shaft)) + 0.2 * np.cos(shaft)
    s += 0.4 * np.exp(-(t % 0.04) * 300) * np.sin(2 * np.pi * 1_300 * t) + 0.1 * rng.standard_normal(m)
    params = MrDMDParams(levels=8)
    with pytest.MonkeyPatch.context() as mp:
        seen = _spy(mp)
        ours = mrdmd(s, d, 1 / fs, params)
    # explicit vectors kept for all levels with descendants (79 KB each); FFT correlations
    # for the wide top nodes, direct dot products below
    assert seen == {"stored": {True}, "corr": {"direct", "fft"}}
    theirs = mrdmd_module._mrdmd_per_node(hankel.HankelOperator(s, d), 1 / fs, params)
    scale = np.abs(s).max()
    compare(ours, theirs, scale)
    assert sum(node.n_slow > 0 for lv in ours.levels for node in lv.nodes) >= 50  # many nodes take modes
    np.testing.assert_allclose(ours.residual, theirs.residual, atol=1e-10 * scale)


def test_node_by_node_path_serves_the_routes_the_batches_do_not():
    """solver="svd" and trees with covariance-route nodes go node by node; the snapshot route is batched."""
    s = noisy_signal(700, 1e-3, seed=3)
    calls = []
    original = mrdmd_module._mrdmd_per_node

    def per_node(*args):
        calls.append(args[2])
        return original(*args)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(mrdmd_module, "_mrdmd_per_node", per_node)
        mrdmd(s, 100, 1e-3, MrDMDParams(levels=4))
        assert calls == []
        mrdmd(s, 100, 1e-3, MrDMDParams(levels=4, solver="svd"))
        mrdmd(s, 40, 1e-3, MrDMDParams(levels=4, rank=8, nyquist_factor=None))  # root: p = 660 > d
        assert [c.solver for c in calls] == ["svd", "snapshots"]


def test_batched_pivoted_least_squares_matches_the_per_node_solver():
    """The batched pivoted-QR kernel gives `_lstsq_qr`'s basic solution: the least-squares
    solution for full rank, and for rank-deficient systems a minimal-residual solution that is
    zero on the columns pivoted out."""
    rng = np.random.default_rng(8)
    for trial in range(300):
        k, r = int(rng.integers(1, 10)), int(rng.integers(1, 9))
        A = rng.standard_normal((k, r)) + 1j * rng.standard_normal((k, r))
        if trial % 3 == 0 and r > 2:
            A[:, -1] = (0.3 - 2j) * A[:, 0] + 0.5 * A[:, 1]  # exactly dependent column
        if trial % 5 == 0:
            A *= np.logspace(0, -9, r)[None, :]
        x = rng.standard_normal(k) + 1j * rng.standard_normal(k)
        got = np.zeros((1, r), dtype=complex)
        mrdmd_module._lstsq_pivoted(A[None].copy(), x[None].copy(), got)
        ref = mrdmd_module._lstsq_qr(A, x)
        np.testing.assert_allclose(got[0], ref, atol=1e-10 * (1 + np.abs(ref).max()))
        best = np.linalg.lstsq(A, x, rcond=None)[0]
        res_best = np.linalg.norm(A @ best - x)
        assert np.linalg.norm(A @ got[0] - x) <= res_best + 1e-10 * (1 + np.linalg.norm(x))


# ----------------------------------------------------------------------------- PyDMD


PYDMD_CASES = {
    # d < n: our covariance route; d > n: our snapshot route
    "short-delay": (24, 512, 5, 10, 1),
    "long-delay": (300, 256, 4, 8, 2),
}


@pytest.mark.parametrize(
    "name", [pytest.param(n, marks=pytest.mark.slow) if n == "long-delay" else n for n in PYDMD_CASES]
)
def test_agrees_with_pydmd_mrdmd_without_subsampling(name):
    """PyDMD MrDMD(DMD(svd_rank=r, exact=True), max_level=L-1, max_cycles) on the explicit
    Hankel matrix = ours with nyquist_factor=None, rank=r, levels=L, dt = 1 sample.

    Coincide: array_split bins (n divisible by 2**(L-1)), |log lambda| < 2 pi max_cycles / n_bin,
    amplitudes fitted to each bin's first snapshot. Differ only by PyDMD's casting of each
    level's reconstruction to real (rounding for conjugate-closed slow sets).
    """
    pydmd = pytest.importorskip("pydmd")
    d, n, L, r, mc = PYDMD_CASES[name]
    m = n + d - 1
    k = np.arange(m)
    rng = np.random.default_rng(42)
    s = (
        np.cos(2 * np.pi * 0.4 / n * k + 0.2)
        + 0.8 * np.cos(2 * np.pi * 3.1 / n * k + 1.0)
        + 0.6 * np.cos(2 * np.pi * 12.3 / n * k + 2.0)
        + 0.4 * np.cos(2 * np.pi * 41.0 / n * k)
        + 0.05 * rng.standard_normal(m)
    )
    X = hankel_matrix(s, d)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # condition-number and ComplexWarning
        peer = pydmd.MrDMD(pydmd.DMD(svd_rank=r, exact=True), max_level=L - 1, max_cycles=mc).fit(X)
    params = MrDMDParams(levels=L, rank=r, nyquist_factor=None, max_cycles=mc)
    ours = mrdmd(s, d, 1.0, params)
    _, recons, _ = mrdmd_dense(s, d, 1.0, params, return_matrices=True)
    taken = 0
    for lev in range(L):
        for leaf in range(2**lev):
            theirs = np.asarray(peer.dmd_tree[lev, leaf].eigs)
            node = ours.node(lev + 1, leaf)
            mine = node.eigenvalues[node.slow]
            assert mine.size == theirs.size, (lev, leaf)
            assert matched_max_error(mine, theirs) < 1e-9
            taken += mine.size
        rec = np.asarray(peer.partial_reconstructed_data(lev))
        np.testing.assert_allclose(recons[lev], rec, atol=1e-9)
        np.testing.assert_allclose(ours.levels[lev].component, antidiagonal_mean(rec).real, atol=1e-9)
    assert taken >= 2 * L - 2  # most levels take a conjugate pair or more: a real comparison


@pytest.mark.slow
def test_table5_size_runs_matrix_free():
    """Seed 000 Table 5 (30 Hz): m = 48,333, d = 33,333, 8 levels. The Hankel matrix alone would
    be 4 GB; the traced numpy allocations stay far below one d x n copy."""
    import tracemalloc

    fs = 200e3 / 3
    m, d = 48_333, 33_333
    t = np.arange(m) / fs
    rng = np.random.default_rng(0)
    s = np.cos(2 * np.pi * 960 * t) * (1 + 0.3 * np.cos(2 * np.pi * 30 * t)) + 0.2 * np.cos(2 * np.pi * 30 * t)
    s += 0.1 * rng.standard_normal(m)
    tracemalloc.start()
    try:
        res = mrdmd(s, d, 1 / fs)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 0.1 * d * (m - d + 1) * 8  # < 400 MB
    assert res.n_snapshots == 15_001
    assert [len(lv.nodes) for lv in res.levels] == [1, 2, 4, 8, 16, 32, 64, 128]
    root = res.node(1, 0)
    assert (root.step, root.n_snapshots) == (1875, 9)
    assert root.rho == pytest.approx(fs / 15_001)
    np.testing.assert_allclose(res.components.sum(axis=0) + res.residual, s, atol=1e-12)
    assert res.max_imag < 1e-10
    for lv in res.levels:
        for node in lv.nodes:
            assert np.all(np.abs(node.omega[node.slow]) <= 2 * np.pi * node.rho)
