"""EMD features: the sift of the ``emd`` package, re-implemented in numba (features/emd.py)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from gearcm.features.emd import (
    EMDParams,
    _interpolating_spline,
    _spline_values,
    emd_components,
    emd_feature_names,
    emd_features,
)

FS = 10_000.0
T = np.arange(20_000) / FS
FAST = 1.0 * np.sin(2 * np.pi * 500.0 * T)
SLOW = 2.0 * np.sin(2 * np.pi * 20.0 * T + 0.4)


def test_first_imf_carries_the_fast_tone():
    rows = emd_components(FAST + SLOW)
    assert rows.shape == (9, T.size)  # 8 IMF rows + residual
    np.testing.assert_allclose(rows.sum(axis=0), FAST + SLOW, atol=1e-10)
    core = slice(500, -500)  # away from the end effects of the spline envelopes
    assert np.corrcoef(rows[0, core], FAST[core])[0, 1] > 0.999
    assert np.sqrt(np.mean((rows[0, core] - FAST[core]) ** 2)) < 0.02
    # the slow tone is in the rows after IMF 1
    assert np.corrcoef(rows[1:, core].sum(axis=0), SLOW[core])[0, 1] > 0.999
    f = emd_features(FAST + SLOW, FS)
    # energy of IMF 1: a^2/2 * duration = 0.5 * 2 s (u^2 s); share about 1 / (1 + 4): the
    # IMFs are not exactly orthogonal (end effects put a little energy in later IMFs)
    assert f["emd.1.energy"] == pytest.approx(1.0, rel=0.02)
    energies = np.sum(rows**2, axis=1) / FS
    assert f["emd.1.energy_share"] == pytest.approx(energies[0] / energies.sum(), rel=1e-12)
    assert f["emd.1.energy_share"] == pytest.approx(0.2, rel=0.05)
    assert f["emd.1.kurtosis"] == pytest.approx(1.5, rel=0.01)  # a sinusoid


def test_fixed_schema_padding_and_determinism():
    p = EMDParams(max_imfs=6)
    f = emd_features(FAST + SLOW, FS, p)
    assert list(f) == emd_feature_names(6)
    assert list(f)[-3:] == ["emd.residual.energy", "emd.residual.energy_share", "emd.residual.kurtosis"]
    # a two-tone signal needs fewer than 6 IMFs: the missing rows are zero
    rows = emd_components(FAST + SLOW, p)
    empty = [i for i in range(6) if not np.any(rows[i])]
    assert empty and empty == list(range(empty[0], 6))
    for i in empty:
        assert f[f"emd.{i + 1}.energy"] == 0.0 and np.isnan(f[f"emd.{i + 1}.kurtosis"])
    assert sum(f[f"emd.{lab}.energy_share"] for lab in [*map(str, range(1, 7)), "residual"]) == pytest.approx(1.0)
    again = emd_features(FAST + SLOW, FS, p)
    assert again.keys() == f.keys()
    assert all(np.array_equal(again[k], f[k], equal_nan=True) for k in f)


def test_signal_without_oscillation_is_all_residual():
    ramp = np.linspace(-1.0, 3.0, 500)
    rows = emd_components(ramp, EMDParams(max_imfs=3))
    assert not np.any(rows[:3])
    np.testing.assert_array_equal(rows[3], ramp)
    with pytest.raises(ValueError):
        emd_components(np.array([1.0, np.nan, 2.0, 3.0, 4.0]))


def _emd_package_rows(x: np.ndarray, params: EMDParams) -> np.ndarray:
    """The rows of emd_components computed by the ``emd`` package itself (emd.sift.sift with
    the options of EMDParams; its output columns laid out as the module docstring says)."""
    emd = pytest.importorskip("emd")
    K = params.max_imfs
    rows = np.zeros((K + 1, x.size))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # emd 0.8.1: log10 with where= but no out=
        try:
            imf = emd.sift.sift(
                x,
                sift_thresh=params.sift_thresh,
                energy_thresh=params.energy_thresh,
                max_imfs=K,
                imf_opts={"env_step_size": 1, "sd_thresh": params.imf_sd_thresh},
                verbose="CRITICAL",
            )
        except UnboundLocalError:  # emd 0.8.1 when no IMF can be sifted
            rows[K] = x
            return rows
    cols = np.asarray(imf, dtype=float).reshape(x.size, -1).T
    modes = cols[:-1][:K]  # the last column is the residual
    rows[: modes.shape[0]] = modes
    rows[K] = x - modes.sum(axis=0)
    return rows


def _reference_signals() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    fs = 66_666.0
    t = np.arange(6_000) / fs
    shaft = 2 * np.pi * 30.0 * t
    am = 1 + 0.3 * np.cos(shaft + 0.2)
    gear = am * np.cos(32 * shaft + 0.2 * np.sin(shaft)) + 0.45 * am * np.cos(64 * shaft + 1.0)
    gear += 0.15 * np.cos(shaft) + 0.1 * rng.standard_normal(t.size)
    u = np.arange(3_000) / 3_000
    return {
        "gear-like": gear,
        "white noise": rng.standard_normal(2_000),
        "two tones": FAST[:4_000] + SLOW[:4_000],
        "chirp": np.sin(2 * np.pi * (5 * u + 400 * u**2)),
        "short noise": rng.standard_normal(12),
        "one and a half periods": np.sin(3 * np.pi * u),
        "constant": np.full(50, 2.5),
    }


@pytest.mark.parametrize("name", list(_reference_signals()))
def test_sift_reproduces_the_emd_package(name):
    # the numba sift against emd.sift.sift (scipy's FITPACK envelopes): the same numbers
    x = _reference_signals()[name]
    for params in (EMDParams(), EMDParams(max_imfs=3, energy_thresh=30.0, imf_sd_thresh=0.2)):
        ref = _emd_package_rows(x, params)
        rows = emd_components(x, params)
        np.testing.assert_allclose(rows, ref, rtol=0, atol=1e-9 * np.max(np.abs(x)))
        # features from emd's rows with the textbook formulas (numpy's c**4 for m4)
        f = emd_features(x, FS, params)
        energy = np.sum(ref**2, axis=1) / FS
        c = ref - ref.mean(axis=1, keepdims=True)
        m2 = np.mean(c**2, axis=1)
        for i, lab in enumerate([*map(str, range(1, params.max_imfs + 1)), "residual"]):
            assert f[f"emd.{lab}.energy"] == pytest.approx(energy[i], rel=1e-9, abs=1e-300)
            assert f[f"emd.{lab}.energy_share"] == pytest.approx(energy[i] / energy.sum(), rel=1e-9, abs=1e-300)
            if m2[i] > 0:
                assert f[f"emd.{lab}.kurtosis"] == pytest.approx(np.mean(c[i] ** 4) / m2[i] ** 2, rel=1e-9)
            else:
                assert np.isnan(f[f"emd.{lab}.kurtosis"])


def test_envelope_spline_is_the_not_a_knot_cubic_interpolant():
    # splrep's s=0 spline (knots at the data but the 2nd and 2nd-to-last) is the not-a-knot
    # interpolating cubic: compare with scipy's CubicSpline, an independent algorithm
    from scipy.interpolate import CubicSpline

    rng = np.random.default_rng(3)
    locs = np.cumsum(rng.integers(1, 9, size=60)) - 17
    values = rng.standard_normal(60)
    t, c = _interpolating_spline(locs.astype(float), values)
    out = np.empty(int(locs[-1]))  # the samples 0 .. locs[-1] - 1
    _spline_values(t, c, out)
    samples = np.arange(out.size)
    np.testing.assert_allclose(out, CubicSpline(locs, values, bc_type="not-a-knot")(samples), rtol=0, atol=1e-12)
    inside = (locs >= 0) & (locs < out.size)
    np.testing.assert_allclose(out[locs[inside]], values[inside], rtol=0, atol=1e-13)
    # and a cubic polynomial is reproduced
    cubic = 0.3 - 0.02 * locs + 1e-3 * locs**2 - 2e-6 * locs**3
    t, c = _interpolating_spline(locs.astype(float), cubic.astype(float))
    _spline_values(t, c, out)
    expected = 0.3 - 0.02 * samples + 1e-3 * samples**2 - 2e-6 * samples**3
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-10 * np.max(np.abs(expected)))


def test_imfs_sum_to_the_signal_and_oscillate_about_zero():
    rng = np.random.default_rng(11)
    x = rng.standard_normal(5_000)
    rows = emd_components(x)
    np.testing.assert_allclose(rows.sum(axis=0), x, rtol=0, atol=1e-12 * np.max(np.abs(x)))
    sifted = [r for r in rows[:-1] if np.any(r)]
    assert len(sifted) >= 5
    for r in sifted:
        core = r[200:-200]
        # an IMF: as many extrema as zero crossings (within one), and its mean is near zero
        extrema = np.sum((core[1:-1] - core[:-2]) * (core[2:] - core[1:-1]) < 0)
        crossings = np.sum(np.signbit(core[1:]) != np.signbit(core[:-1]))
        assert abs(int(extrema) - int(crossings)) <= 0.1 * extrema + 2
        assert abs(core.mean()) < 0.1 * core.std()
    # later IMFs oscillate slower: fewer zero crossings each
    counts = [int(np.sum(np.signbit(r[1:]) != np.signbit(r[:-1]))) for r in sifted]
    assert counts == sorted(counts, reverse=True)
