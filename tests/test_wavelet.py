"""Wavelet MRA: plain DWT components and the time-delay-embedded (Hankel-averaged) MRA."""

from __future__ import annotations

import numpy as np
import pytest
import pywt

from gearcm.features.hankel import antidiagonal_average as hankel_average
from gearcm.features.hankel import delay_embedding
from gearcm.features.wavelet import (
    WaveletParams,
    component_labels,
    embedded_wavelet_components,
    embedded_wavelet_components_reference,
    plan_embedded_wavelet,
    wavelet_components,
)

RNG = np.random.default_rng(20240611)


def gear_like(m, seed=0):
    """Mesh tone with sidebands, a shaft tone, a once-per-period transient and noise."""
    k = np.arange(m)
    rng = np.random.default_rng(seed)
    x = np.sin(2 * np.pi * 0.11 * k) * (1 + 0.3 * np.cos(2 * np.pi * k / 97))
    x += 0.4 * np.sin(2 * np.pi * k / 97 + 0.3)
    x += 2.0 * np.exp(-0.5 * ((k % 97) - 40) ** 2 / 2.0)
    return x + 0.2 * rng.standard_normal(m)


def test_plain_components_sum_to_signal_and_match_pywt_mra():
    x = gear_like(1000)
    p = WaveletParams("db8", "symmetric", 5)
    comps = wavelet_components(x, p)
    assert comps.shape == (6, 1000)
    np.testing.assert_allclose(comps.sum(axis=0), x, atol=1e-10)
    # pywt.mra(transform="dwt") returns [approx_L, detail_L, ..., detail_1]
    peer = pywt.mra(x, "db8", level=5, transform="dwt", mode="symmetric")
    np.testing.assert_allclose(comps[:5], np.array(peer[1:][::-1])[:, :1000], atol=1e-12)
    np.testing.assert_allclose(comps[5], peer[0][:1000], atol=1e-12)
    assert component_labels(p) == ("1", "2", "3", "4", "5", "approx")


def test_plain_levels_are_dyadic_bands():
    # A tone at 0.375 cycles/sample lies in level 1 (0.25..0.5), 0.09 in level 3 (1/16..1/8)
    k = np.arange(4096)
    for freq, level in ((0.375, 1), (0.09, 3), (0.0045, None)):
        comps = wavelet_components(np.sin(2 * np.pi * freq * k), WaveletParams("db8", levels=6))
        energy = np.sum(comps[:, 200:-200] ** 2, axis=1)
        row = 6 if level is None else level - 1  # 0.0045 < 1/128: approximation
        assert energy[row] / energy.sum() > 0.9


def test_levels_beyond_dwt_max_level_are_refused():
    p = WaveletParams("db8", levels=5)
    assert pywt.dwt_max_level(300, 16) == 4
    with pytest.raises(ValueError, match=r"levels=5 exceeds pywt.dwt_max_level=4 .*window length 300"):
        wavelet_components(np.zeros(300), p)
    with pytest.raises(ValueError, match=r"levels=5 .*row length n=201 .*window length m=600, delay d=400"):
        embedded_wavelet_components(np.zeros(600), 400, p)
    with pytest.raises(ValueError, match=r"row length n=201"):
        embedded_wavelet_components_reference(np.zeros(600), 400, p)


def test_delay_embedding_and_hankel_average():
    x = RNG.standard_normal(50)
    H = delay_embedding(x, 20)
    assert H.shape == (20, 31)
    np.testing.assert_array_equal(H[:, 7], x[7:27])  # column k = window[k : k + d]
    np.testing.assert_array_equal(H[3], x[3:34])  # row i = window[i : i + n]
    np.testing.assert_allclose(hankel_average(H), x, atol=1e-15)
    # anti-diagonal mean of a non-Hankel matrix: t = 0 sees one entry, t = 1 two
    M = np.arange(6.0).reshape(2, 3)
    np.testing.assert_allclose(hankel_average(M), [0.0, 2.0, 3.0, 5.0])


@pytest.mark.parametrize(
    "m, d, wavelet, mode, levels",
    [
        (700, 300, "db8", "symmetric", 4),
        (640, 129, "db4", "symmetric", 5),
        (901, 400, "db2", "periodization", 5),
        (500, 250, "bior2.2", "reflect", 3),
        (650, 300, "sym5", "zero", 3),
        (512, 200, "haar", "periodic", 6),
        (650, 300, "coif2", "smooth", 3),
    ],
)
def test_fast_embedded_path_equals_explicit_reference(m, d, wavelet, mode, levels):
    x = gear_like(m, seed=m)
    p = WaveletParams(wavelet, mode, levels)
    ref = embedded_wavelet_components_reference(x, d, p)
    fast = embedded_wavelet_components(x, d, p)
    assert fast.shape == (levels + 1, m)
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-11 * np.max(np.abs(x)))
    np.testing.assert_allclose(fast.sum(axis=0), x, atol=1e-10)


def test_embedding_with_delay_one_is_the_plain_mra():
    # d = 1: H is the window itself (1 x m), so nothing is averaged
    x = gear_like(800)
    p = WaveletParams("db8", levels=5)
    np.testing.assert_allclose(embedded_wavelet_components(x, 1, p), wavelet_components(x, p), atol=1e-12)


def test_embedded_mra_is_the_average_over_row_positions():
    # Direct statement of the definition: sample t of component c averages MRA_c(x_i)[t - i]
    # over the rows i that contain it. Check a few samples by brute force.
    m, d = 300, 120
    n = m - d + 1
    x = gear_like(m, seed=3)
    p = WaveletParams("db4", levels=3)
    fast = embedded_wavelet_components(x, d, p)
    rows = np.stack([wavelet_components(x[i : i + n], p) for i in range(d)])  # (d, L+1, n)
    for t in (0, 5, 119, 150, 180, 299):
        i = np.arange(max(0, t - n + 1), min(d - 1, t) + 1)
        np.testing.assert_allclose(fast[:, t], rows[i, :, t - i].mean(axis=0), atol=1e-12)


def test_translation_averaging_reduces_shift_variance():
    # The decimated MRA of a shifted window differs from the shifted MRA (shift variance);
    # averaging over the d row positions removes most of it in the window's interior.
    m, d, s = 1200, 600, 3
    x = gear_like(m + s, seed=5)
    p = WaveletParams("db4", levels=4)
    a, b = x[s:], x[:-s]  # b shifted by s samples relative to a

    def variance(f):
        ca, cb = f(a), f(b)
        core = slice(200, m - 200 - s)
        return np.sum((ca[:, core] - cb[:, s:][:, core]) ** 2) / np.sum(ca[:, core] ** 2)

    plain = variance(lambda y: wavelet_components(y, p))
    embedded = variance(lambda y: embedded_wavelet_components(y, d, p))
    assert embedded < 0.2 * plain


def test_plan_reuse_and_mismatch():
    x = gear_like(640)
    p = WaveletParams("db4", levels=4)
    plan = plan_embedded_wavelet(640, 200, p)
    assert plan.row_length == 441
    assert len(plan.n_boundary) == 5 and all(b > 0 for b in plan.n_boundary)
    np.testing.assert_allclose(
        embedded_wavelet_components(x, 200, p, plan=plan), embedded_wavelet_components(x, 200, p)
    )
    with pytest.raises(ValueError, match="plan is for"):
        embedded_wavelet_components(x, 201, p, plan=plan)


def test_params_validation():
    with pytest.raises(ValueError, match="discrete"):
        WaveletParams("morl")
    with pytest.raises(ValueError, match="mode"):
        WaveletParams(mode="mirror")
    with pytest.raises(ValueError, match="delay"):
        embedded_wavelet_components(np.zeros(100), 0, WaveletParams(levels=1))
