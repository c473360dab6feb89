"""Per-level feature schema shared by the wavelet and mrDMD components."""

from __future__ import annotations

import numpy as np
import pytest

from gearcm.features.levels import damage_index, hankel_singular_values, level_feature_names, level_features

FS = 8192.0
M = 8192
T = np.arange(M) / FS
F_SHAFT = 32.0  # 256 samples per revolution, 32 revolutions in the window
Z = 16  # mesh at 512 Hz


def tone(freq, amp=1.0, phase=0.0):
    return amp * np.cos(2 * np.pi * freq * T + phase)


def features(components, **kw):
    kw.setdefault("method", "wavelet")
    kw.setdefault("delay", 3000)
    return level_features(np.atleast_2d(components), FS, F_SHAFT, Z, **kw)


def test_key_schema():
    comps = np.stack([tone(512), tone(100), tone(20)])
    f = features(comps, last_label="approx", singular_values=2)
    names = level_feature_names(3, "wavelet", singular_values=2, last_label="approx")
    assert list(f) == names
    assert "wavelet.1.sv2" in f and "wavelet.approx.damage_index" in f and "wavelet.3.rms" not in f
    g = level_features(comps, FS, F_SHAFT, Z, method="mrdmd", delay=3000, last_label="residual")
    assert {k.split(".", 2)[2] for k in g} == {k.split(".", 2)[2] for k in features(comps)}
    assert "mrdmd.residual.energy" in g and "mrdmd.2.energy" in g


def test_tone_closed_forms():
    a = 1.7
    f = features(tone(512, a))  # 512 whole cycles in the window, peak at sample 0
    assert f["wavelet.1.energy"] == pytest.approx(a**2 / 2 * M / FS, rel=1e-12)  # u^2 s
    assert f["wavelet.1.energy_share"] == 1.0
    assert f["wavelet.1.rms"] == pytest.approx(a / np.sqrt(2), rel=1e-12)
    assert f["wavelet.1.kurtosis"] == pytest.approx(1.5, rel=1e-9)
    assert f["wavelet.1.crest_factor"] == pytest.approx(np.sqrt(2), rel=1e-12)
    assert f["wavelet.1.dominant_frequency"] == pytest.approx(512.0, abs=1e-9)
    assert f["wavelet.1.dominant_order"] == pytest.approx(16.0, abs=1e-10)
    assert f["wavelet.1.mesh_amplitude"] == pytest.approx(a, rel=1e-12)
    assert f["wavelet.1.sideband_amplitude"] == pytest.approx(0.0, abs=1e-12)
    # Hankel embedding of a tone: rank 2, sigma_1 = sigma_2 = a/2 sqrt(d n)
    assert f["wavelet.1.sv1"] == pytest.approx(a / 2, rel=2e-3)
    assert f["wavelet.1.sv2"] == pytest.approx(a / 2, rel=2e-3)
    assert f["wavelet.1.sv1"] ** 2 + f["wavelet.1.sv2"] ** 2 == pytest.approx(a**2 / 2, rel=1e-3)
    assert f["wavelet.1.sv3"] < 1e-6 * a


def test_energy_shares_sum_to_one():
    rng = np.random.default_rng(1)
    comps = rng.standard_normal((5, M)) * np.array([[1.0], [2.0], [0.5], [0.0], [3.0]])
    f = features(comps, last_label="approx")
    shares = [f[f"wavelet.{lab}.energy_share"] for lab in ("1", "2", "3", "4", "approx")]
    assert sum(shares) == pytest.approx(1.0, rel=1e-12)
    assert shares[3] == 0.0
    assert np.isnan(f["wavelet.4.kurtosis"]) and np.isnan(f["wavelet.4.damage_index"])


def test_mesh_and_sideband_amplitudes():
    x = tone(512, 2.0) + tone(544, 0.3, 1.0) + tone(480, 0.2) + tone(1024 - 64, 0.1) + tone(1536, 0.7)
    f = features(x)
    assert f["wavelet.1.mesh_amplitude"] == pytest.approx(2.0 + 0.7, rel=1e-10)
    assert f["wavelet.1.sideband_amplitude"] == pytest.approx(0.3 + 0.2 + 0.1, rel=1e-9)
    assert f["wavelet.1.dominant_frequency"] == pytest.approx(512.0, abs=1e-9)


def test_terms_above_nyquist_are_left_out():
    # Z = 200 at 32 Hz: mesh 6400 Hz > 4096 Hz Nyquist for every harmonic -> NaN
    f = level_features(tone(100)[None], FS, F_SHAFT, 200, method="w", delay=1000)
    assert np.isnan(f["w.1.mesh_amplitude"]) and np.isnan(f["w.1.sideband_amplitude"])


def test_dominant_frequency_between_bins():
    for f0 in (300.25, 300.5, 1234.9):
        f = features(tone(f0, 0.8, 0.3))
        assert f["wavelet.1.dominant_frequency"] == pytest.approx(f0, abs=0.03 * FS / M)


@pytest.mark.slow
def test_hankel_singular_values_match_dense_svd():
    rng = np.random.default_rng(7)
    k = np.arange(900)
    x = 3 * np.sin(0.2 * k) + 1.5 * np.cos(0.5 * k + 1) + 0.3 * rng.standard_normal(900)
    d = 350
    dense = np.linalg.svd(np.lib.stride_tricks.sliding_window_view(x, 900 - d + 1)[:d], compute_uv=False)
    approx = hankel_singular_values(x, d, 4)
    np.testing.assert_allclose(approx, dense[:4], rtol=1e-6)  # well-separated leading values
    white = rng.standard_normal(1500)
    dense = np.linalg.svd(np.lib.stride_tricks.sliding_window_view(white, 901)[:600], compute_uv=False)
    ritz = hankel_singular_values(white, 600, 3)
    # flat spectrum, tightly clustered values (64.08, 64.00, 63.96): documented accuracy
    assert ritz[0] == pytest.approx(dense[0], rel=0.015)
    np.testing.assert_allclose(ritz, dense[:3], rtol=0.08)
    assert np.all(ritz <= dense[:3] * (1 + 1e-9))  # Ritz values never exceed the true ones


def test_damage_index_closed_forms():
    rng = np.random.default_rng(3)
    binary = np.where(rng.random(M) < 0.5, -1.5, 1.5)  # |c| constant: power independent of angle
    assert damage_index(binary, FS, F_SHAFT, 64) == pytest.approx(1.0, abs=1e-12)
    # all power in one of the 64 angle bins (4 samples per bin, 256 per revolution)
    burst = np.zeros(M)
    burst[(np.arange(M) % 256) // 4 == 10] = 2.0
    assert damage_index(burst, FS, F_SHAFT, 64) == pytest.approx(64.0, rel=1e-12)


def test_damage_index_rises_with_a_once_per_revolution_transient():
    rng = np.random.default_rng(4)
    noise = rng.standard_normal(M)
    k = np.arange(M)
    transient = 4.0 * np.exp(-0.5 * (((k % 256) - 100) / 2.0) ** 2) * np.sin(2 * np.pi * 0.25 * k)
    base = damage_index(noise, FS, F_SHAFT)
    hit = damage_index(noise + transient, FS, F_SHAFT)
    assert base < 1.6  # 32 revolutions x 4 samples per bin: sampling scatter only
    assert hit > 2 * base
    # an asynchronous burst train (period 250 samples, not a revolution) does not
    async_ = 4.0 * np.exp(-0.5 * (((k % 250) - 100) / 2.0) ** 2) * np.sin(2 * np.pi * 0.25 * k)
    assert damage_index(noise + async_, FS, F_SHAFT) < 0.6 * hit


def test_level_features_reused_for_many_windows():
    """One LevelFeatures for many stacks of a size gives each stack's own features: nothing
    of one call (the Lanczos start, the tone basis) leaks into the next."""
    from gearcm.features.levels import LevelFeatures

    rng = np.random.default_rng(3)
    stacks = [np.stack([tone(512, 1 + i), tone(100), rng.standard_normal(M)]) for i in range(3)]
    calc = LevelFeatures(M, FS, F_SHAFT, Z, method="wavelet", delay=3000, last_label="approx")
    for stack in stacks[::-1] + stacks:
        assert calc(stack) == features(stack, last_label="approx")
    # the mesh tone of amplitude a reads a (window-corrected amplitude) and sv1 = a / 2
    assert calc(stacks[2])["wavelet.1.mesh_amplitude"] == pytest.approx(3.0, rel=1e-9)
    assert calc(stacks[2])["wavelet.1.sv1"] == pytest.approx(1.5, rel=1e-3)
    with pytest.raises(ValueError, match=f"components must be \\(levels, {M}\\)"):
        calc(stacks[0][:, :-1])


def test_no_singular_values_leaves_out_only_them():
    comps = np.stack([tone(512), tone(100, 0.5)])
    full = features(comps, singular_values=3)
    none = features(comps, singular_values=0)
    assert set(none) == {k for k in full if ".sv" not in k}
    assert all(none[k] == full[k] for k in none)
