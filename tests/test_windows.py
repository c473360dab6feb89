"""Table 5 windows (seed 000, Appendix B) and record tiling."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gearcm.features.tsa import shaft_frequency_from_pulses, tacho_pulse_times
from gearcm.features.windows import (
    WindowSpec,
    implied_shaft_frequency,
    tile_windows,
    window_seconds,
    window_size,
    window_views,
)

FS = 66_666.67  # PHM 2009 gearbox data, samples/s

# seed 000, Table 5: nominal speed (Hz), delay (samples, s), length (samples, s), levels
TABLE5 = [
    (30, 33_333, "0.5000", 48_333, "0.7250", 8),
    (35, 28_572, "0.4286", 43_572, "0.6536", 8),
    (40, 24_999, "0.3750", 39_999, "0.6000", 8),
    (45, 22_221, "0.3333", 37_221, "0.5583", 8),
    (50, 19_998, "0.3000", 34_998, "0.5250", 8),
]


def synthetic_tacho(shaft_frequency, seconds, pulses_per_rev=10, *, phase=0.37, noise=0.05, seed=0):
    """TTL-like tachometer (0 / 5 V, half duty, edges within one sample) plus noise."""
    n = int(round(seconds * FS))
    t = np.arange(n) / FS
    cycles = pulses_per_rev * shaft_frequency * t + phase
    volts = np.where(np.mod(cycles, 1.0) < 0.5, 5.0, 0.0)
    return volts + noise * np.random.default_rng(seed).standard_normal(n)


@pytest.mark.parametrize("nominal, delay, delay_s, length, length_s, levels", TABLE5)
def test_table5_rows_from_tachometer_speed(nominal, delay, delay_s, length, length_s, levels):
    # The rig runs at its effective speed 15 fs / d (module docstring of features.windows);
    # measure it from a 2 s tachometer record and apply the window rule.
    effective = implied_shaft_frequency(delay, FS, 15.0)
    assert abs(effective / nominal - 1) < 2e-4  # within 200 ppm of the nominal speed
    tacho = synthetic_tacho(effective, 2.0)
    pulses = tacho_pulse_times(tacho, FS)
    assert abs(pulses.size - 10 * effective * 2.0) <= 1
    measured = shaft_frequency_from_pulses(pulses, pulses_per_rev=10)
    spec = WindowSpec()
    got_delay, got_length = window_size(spec, FS, measured)
    assert (got_delay, got_length) == (delay, length)
    assert f"{window_seconds(got_delay, FS):.4f}" == delay_s
    assert f"{window_seconds(got_length, FS):.4f}" == length_s
    assert spec.levels == levels


def test_nominal_speeds_do_not_reproduce_table5():
    # The brief's closed-form check: round(15 fs / f) at the nominal speeds.
    spec = WindowSpec()
    delays = [window_size(spec, FS, row[0])[0] for row in TABLE5]
    assert delays == [33_333, 28_571, 25_000, 22_222, 20_000]
    assert sum(d == row[1] for d, row in zip(delays, TABLE5, strict=True)) == 1


def test_extra_seconds_and_rounding():
    spec = WindowSpec(extra_samples=None, extra_seconds=0.225)  # 0.225 s = 15,000 samples
    assert window_size(spec, FS, 30.0003) == (33_333, 48_333)
    # half-up rounding: 15 * 1000 / 40 = 375 exactly, 15 * 1000 / 7 = 2142.857 -> 2143
    assert window_size(WindowSpec(extra_samples=0), 1000.0, 40.0) == (375, 375)
    assert window_size(WindowSpec(extra_samples=0), 1000.0, 7.0) == (2143, 2143)
    assert window_size(WindowSpec(delay_revolutions=0.5, extra_samples=0), 3.0, 1.0) == (2, 2)


def test_window_spec_validation():
    with pytest.raises(ValueError, match="exactly one"):
        WindowSpec(extra_seconds=0.1)
    with pytest.raises(ValueError, match="exactly one"):
        WindowSpec(extra_samples=None)
    with pytest.raises(ValueError, match="overlap"):
        WindowSpec(overlap=1.0)
    with pytest.raises(ValueError):
        window_size(WindowSpec(), FS, 0.0)


def test_tile_windows_example():
    starts = tile_windows(100, 30, 0.5)  # hop 15; the last 10 samples are not analysed
    assert starts.tolist() == [0, 15, 30, 45, 60]
    assert tile_windows(29, 30, 0.5).size == 0
    assert tile_windows(30, 30, 0.0).tolist() == [0]
    assert tile_windows(10, 4, 0.9).tolist() == list(range(7))  # hop floors at one sample
    views = window_views(np.arange(100.0), starts, 30)
    assert views.shape == (5, 30)
    assert np.array_equal(views[:, 0], starts) and np.array_equal(views[:, -1], starts + 29)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 5000),
    length=st.integers(1, 800),
    overlap=st.floats(0.0, 0.95),
)
def test_tile_windows_properties(n, length, overlap):
    starts = tile_windows(n, length, overlap)
    hop = max(1, int(np.floor(length * (1 - overlap) + 0.5)))
    if n < length:
        assert starts.size == 0
        return
    assert starts[0] == 0
    assert np.all(starts + length <= n)  # fully inside
    assert np.all(np.diff(starts) == hop)  # stated overlap: consecutive windows share length - hop
    assert n - (starts[-1] + length) < hop  # remainder shorter than one hop
