"""EMD features (package ``emd``)."""

from __future__ import annotations

import numpy as np
import pytest

from gearcm.features.emd import EMDParams, emd_components, emd_feature_names, emd_features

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
