"""Fourier baseline: window-corrected amplitudes at mesh harmonics and sidebands."""

from __future__ import annotations

import re

import numpy as np
import pytest

from gearcm.features.spectral import fourier_feature_names, fourier_features, tone_amplitudes

FS = 10_000.0
M = 10_000  # 1 Hz bins
T = np.arange(M) / FS


def tone(freq, amp, phase=0.3):
    return amp * np.cos(2 * np.pi * freq * T + phase)


@pytest.mark.parametrize("window", ["hann", "rect", "blackman"])
def test_pure_tone_reads_its_amplitude_on_bin(window):
    # whole number of cycles: the image term at -f vanishes for these windows
    for freq, amp in ((250.0, 1.0), (1234.0, 0.37), (4321.0, 5.0)):
        assert tone_amplitudes(tone(freq, amp), FS, [freq], window=window)[0] == pytest.approx(amp, rel=1e-12)


def test_pure_tone_reads_its_amplitude_between_bins():
    # evaluated at the tone's own frequency: no scalloping loss, only the image leakage of
    # the Hann window at 2 f (side lobes fall as 1/f^3)
    for freq in (250.5, 1000.25, 3333.7):
        assert tone_amplitudes(tone(freq, 2.0, 1.1), FS, [freq])[0] == pytest.approx(2.0, rel=1e-6)


def test_mean_nyquist_and_batch():
    x = 0.5 + tone(100.0, 1.0)
    amp = tone_amplitudes(np.stack([x, 2 * x]), FS, [0.0, 100.0, 5000.0, 6000.0])
    np.testing.assert_allclose(amp[:, :2], [[0.5, 1.0], [1.0, 2.0]], rtol=1e-12)
    assert np.all(np.isnan(amp[:, 2:]))


def test_fourier_features_mesh_and_sidebands():
    f_shaft, teeth = 25.0, 20  # mesh 500 Hz; sidebands 25 bins apart
    amps = {
        ("mesh", 1): 3.0,
        ("lsb1", 1): 0.4,
        ("usb1", 1): 0.5,
        ("usb3", 1): 0.1,
        ("mesh", 2): 1.2,
        ("lsb2", 2): 0.25,
        ("mesh", 3): 0.6,
    }
    order = {"mesh": 0, "lsb1": -1, "lsb2": -2, "lsb3": -3, "usb1": 1, "usb2": 2, "usb3": 3}
    x = sum(tone((h * teeth + order[name]) * f_shaft, a, 0.1 * h) for (name, h), a in amps.items())
    x = x + tone(137.0, 2.0)  # an unrelated tone, 13 bins from any feature frequency
    f = fourier_features(x, FS, f_shaft, teeth)
    assert list(f) == fourier_feature_names()
    assert all(re.fullmatch(r"fourier\.[123]\.[a-z_0-9]+", k) for k in f)
    for h in (1, 2, 3):
        for name in order:
            assert f[f"fourier.{h}.{name}"] == pytest.approx(amps.get((name, h), 0.0), abs=1e-11)
    assert f["fourier.1.sideband_sum"] == pytest.approx(1.0, rel=1e-10)
    assert f["fourier.1.sideband_ratio"] == pytest.approx(1.0 / 3.0, rel=1e-10)
    assert f["fourier.2.sideband_ratio"] == pytest.approx(0.25 / 1.2, rel=1e-10)
    assert f["fourier.3.sideband_sum"] == pytest.approx(0.0, abs=1e-11)


def test_harmonics_above_nyquist_read_nan():
    f = fourier_features(tone(500.0, 1.0), FS, 25.0, 80, harmonics=3, sidebands=1)  # 2000, 4000, 6000 Hz
    assert np.isfinite(f["fourier.2.mesh"])
    assert np.isnan(f["fourier.3.mesh"]) and np.isnan(f["fourier.3.sideband_sum"])


def test_tone_amplitudes_reused_basis():
    """A ToneAmplitudes built once reads every signal of its length as tone_amplitudes does,
    and fourier_features refuses one built for other frequencies."""
    from gearcm.features.spectral import ToneAmplitudes, fourier_frequencies

    freqs = np.array([50.0, 120.0, 6000.0])
    tones = ToneAmplitudes(M, FS, freqs)
    for amp in (1.0, 0.25):
        x = tone(120.0, amp) + tone(50.0, 2 * amp)
        np.testing.assert_array_equal(tones(x), tone_amplitudes(x, FS, freqs))
        assert tones(x)[:2] == pytest.approx([2 * amp, amp], rel=1e-9) and np.isnan(tones(x)[2])
    with pytest.raises(ValueError, match="expected 10000 samples"):
        tones(np.zeros(M - 1))
    x = tone(200.0, 1.0) + tone(210.0, 0.1)
    right = ToneAmplitudes(M, FS, fourier_frequencies(10.0, 20))
    assert fourier_features(x, FS, 10.0, 20, tones=right) == fourier_features(x, FS, 10.0, 20)
    with pytest.raises(ValueError, match="tones: built for another"):
        fourier_features(x, FS, 10.0, 20, tones=tones)
