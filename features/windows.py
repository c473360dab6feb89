"""Analysis windows of seed 000, Appendix B, Table 5 (delay = 15 shaft revolutions).

For each operating condition the time-delay embedding uses a delay d of
``delay_revolutions`` input-shaft revolutions and an analysed signal of d plus a fixed number
of extra samples (15,000 in Table 5)::

    d = round(delay_revolutions * fs / f_shaft)        (round half up)
    length = d + extra,  extra = extra_samples  or  round(extra_seconds * fs)

with fs the sample rate (Hz) and f_shaft the input-shaft frequency (Hz).

Which shaft frequency reproduces Table 5
----------------------------------------
At fs = 66,666.67 Hz the table lists d = 33,333 / 28,572 / 24,999 / 22,221 / 19,998 for the
nominal speeds 30 / 35 / 40 / 45 / 50 Hz. The nominal speeds give 33,333 / 28,571 / 25,000 /
22,222 / 20,000. No simple rule on the nominal speeds reproduces all five rows. Tried
systematically (11 rules x 4 sample rates x 4 roundings = 176 variants), with fs in
{66,666.67, 200,000/3, 66,666, 66,667} and R one of {half up, floor, ceil, floor - 1}:
R(15 fs/f); 15 R(fs/f) (whole samples per revolution); 150 R(fs/(10 f)) (whole samples per
tachometer pulse, 10 pulses/rev); R(15 x samples per revolution rounded to 0.1 or 0.01);
R(150 x samples per pulse rounded to 0.1 or 0.01); 3 R(5 fs/f); 5 R(3 fs/f);
R(R(15/f to 0.1 ms) fs); the sum of 150 pulse periods rounded to whole samples. The best,
3 R(5 fs/f), matches four rows (all five delays are multiples of 3, which this rule
explains, but half-up rounding misses the 50 Hz row and floor misses the 35 Hz row). At 40
and 50 Hz, 15 fs/f = 25,000.00 and 20,000.00 are whole numbers, so no rounding of 15 fs/f
gives the table's 24,999 and 19,998; and the 35 Hz row lies above its nominal value while the
40, 45 and 50 Hz rows lie below it, so no common speed offset explains the table either.

The rows are instead the rule above applied to the rigs' effective speeds, 15 fs / d:
30.0003, 34.9993, 40.0016, 45.0025 and 50.0050 Hz (+10, -20, +40, +55, +100 ppm from the
nominal speeds), as a speed measured from the tachometer (10 pulses/rev in the PHM 2009
data) would give. Use :func:`window_size` with the measured speed, e.g. from
``features.tsa.shaft_frequency_from_pulses``; :func:`implied_shaft_frequency` inverts the
rule. The tests reproduce all five rows (samples and seconds) from speeds measured on
synthetic tachometer signals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "WindowSpec",
    "window_size",
    "window_seconds",
    "implied_shaft_frequency",
    "tile_windows",
    "window_views",
]


@dataclass(frozen=True)
class WindowSpec:
    """Window of the delay embedding (seed 000, Table 5).

    delay_revolutions: delay d in input-shaft revolutions (15).
    extra_samples / extra_seconds: samples added to d to form the analysed length; give
    exactly one (set ``extra_samples=None`` to use ``extra_seconds``, in s).
    levels: decomposition levels used with these windows (8 in Table 5).
    overlap: fraction of a window shared with the next one when tiling a record, 0 <= . < 1.
    """

    delay_revolutions: float = 15.0
    extra_samples: int | None = 15000
    extra_seconds: float | None = None
    levels: int = 8
    overlap: float = 0.5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.delay_revolutions) and self.delay_revolutions > 0):
            raise ValueError(f"delay_revolutions must be > 0, got {self.delay_revolutions!r}")
        if (self.extra_samples is None) == (self.extra_seconds is None):
            raise ValueError(
                "give exactly one of extra_samples and extra_seconds (set extra_samples=None to use extra_seconds)"
            )
        if self.extra_samples is not None and (int(self.extra_samples) != self.extra_samples or self.extra_samples < 0):
            raise ValueError(f"extra_samples must be an integer >= 0, got {self.extra_samples!r}")
        if self.extra_seconds is not None and not (math.isfinite(self.extra_seconds) and self.extra_seconds >= 0):
            raise ValueError(f"extra_seconds must be >= 0, got {self.extra_seconds!r}")
        if int(self.levels) != self.levels or self.levels < 1:
            raise ValueError(f"levels must be a positive integer, got {self.levels!r}")
        if not 0.0 <= self.overlap < 1.0:
            raise ValueError(f"overlap must be in [0, 1), got {self.overlap!r}")


def _round_half_up(value: float) -> int:
    return int(math.floor(value + 0.5))


def _check_rate(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive number (Hz), got {value!r}")


def window_size(spec: WindowSpec, sample_rate: float, shaft_frequency: float) -> tuple[int, int]:
    """(delay_samples, length_samples) of a Table 5 window.

    delay = round(delay_revolutions * sample_rate / shaft_frequency) (half up);
    length = delay + extra_samples, or delay + round(extra_seconds * sample_rate).
    sample_rate and shaft_frequency in Hz; pass the measured (effective) shaft frequency to
    reproduce Table 5 (module docstring).
    """
    _check_rate("sample_rate", sample_rate)
    _check_rate("shaft_frequency", shaft_frequency)
    delay = _round_half_up(spec.delay_revolutions * sample_rate / shaft_frequency)
    if spec.extra_samples is not None:
        extra = int(spec.extra_samples)
    else:
        assert spec.extra_seconds is not None  # WindowSpec sets exactly one of the two
        extra = _round_half_up(spec.extra_seconds * sample_rate)
    return delay, delay + extra


def window_seconds(samples: int, sample_rate: float) -> float:
    """Duration (s) of ``samples`` samples at ``sample_rate`` Hz (Table 5 prints 4 decimals)."""
    _check_rate("sample_rate", sample_rate)
    return samples / sample_rate


def implied_shaft_frequency(delay_samples: int, sample_rate: float, delay_revolutions: float = 15.0) -> float:
    """Shaft frequency (Hz) for which a delay of ``delay_revolutions`` revolutions lasts
    ``delay_samples`` samples: delay_revolutions * sample_rate / delay_samples."""
    _check_rate("sample_rate", sample_rate)
    if delay_samples <= 0:
        raise ValueError(f"delay_samples must be > 0, got {delay_samples!r}")
    return delay_revolutions * sample_rate / delay_samples


def tile_windows(n_samples: int, length: int, overlap: float) -> np.ndarray:
    """Start indices (int64) of windows of ``length`` samples tiling a record.

    Windows start at sample 0 and follow each other by hop = max(1, round(length * (1 -
    overlap))) samples; every window lies fully inside [0, n_samples). The remainder at the
    end of the record, fewer than ``hop`` samples beyond the last window, is not analysed.
    A record shorter than one window gives no window (empty array).
    """
    if int(n_samples) != n_samples or n_samples < 0:
        raise ValueError(f"n_samples must be an integer >= 0, got {n_samples!r}")
    if int(length) != length or length < 1:
        raise ValueError(f"length must be a positive integer, got {length!r}")
    if not 0.0 <= overlap < 1.0:
        raise ValueError(f"overlap must be in [0, 1), got {overlap!r}")
    hop = max(1, _round_half_up(length * (1.0 - overlap)))
    if n_samples < length:
        return np.zeros(0, dtype=np.int64)
    return np.arange(0, int(n_samples) - int(length) + 1, hop, dtype=np.int64)


def window_views(signal: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """(n_windows, length) array of the windows of ``signal`` at ``starts`` (a copy)."""
    x = np.asarray(signal)
    if x.ndim != 1:
        raise ValueError(f"signal must be one-dimensional, got shape {x.shape}")
    starts = np.asarray(starts, dtype=np.int64)
    if starts.size and (starts.min() < 0 or starts.max() + length > x.size):
        raise ValueError("a window reaches outside the signal")
    return np.lib.stride_tricks.sliding_window_view(x, int(length))[starts]
