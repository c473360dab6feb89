"""The checks every reader of real recordings shares: sample rates, samples and channels.

A sample rate given on the command line (or in the index column ``sample_rate_hz``, which
wins for its row) must agree to 0.1 % (:data:`RATE_TOLERANCE`) with a rate stored in the
file (WAV header, CSV time column); for an MCAP topic it replaces the stamps. A rate found
from time stamps needs them uniform to :data:`STAMP_TOLERANCE` sample periods.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gearcm.pipelines.errors import DataError
from gearcm.pipelines.formats.torque import first_non_increasing

__all__ = [
    "RATE_TOLERANCE",
    "STAMP_TOLERANCE",
    "check_given_rate",
    "check_samples",
    "pick_channel",
    "pick_channels",
    "rate_from_times",
]

RATE_TOLERANCE = 1e-3  # relative: a given rate vs the file's own
STAMP_TOLERANCE = 0.1  # sample periods: how far a time stamp may lie off the uniform grid


def check_given_rate(path: Path, stored: float, given: float | None, what: str) -> None:
    """Check that a given sample rate agrees with the file's own.

    Parameters
    ----------
    path : Path
        The source file, for the message.
    stored : float
        The rate the file gives, Hz.
    given : float or None
        The rate given by the user, Hz; None passes.
    what : str
        Where ``stored`` comes from, e.g. ``"the WAV header"``.

    Raises
    ------
    DataError
        When ``given`` differs from ``stored`` by more than :data:`RATE_TOLERANCE` of it.
    """
    if given is not None and abs(given - stored) > RATE_TOLERANCE * stored:
        raise DataError(
            f"{path}: inconsistent sample rates: {what} gives {stored:g} Hz, but {given:g} Hz was given "
            "(--sample-rate or the index column sample_rate_hz)"
        )


def rate_from_times(times: np.ndarray, where: str) -> float:
    """The sample rate of uniformly spaced time stamps.

    Parameters
    ----------
    times : ndarray, shape (n,)
        Time stamps, s; n >= 2.
    where : str
        What the stamps are, for the message (it starts with the file).

    Returns
    -------
    float
        ``(n - 1) / (t[-1] - t[0])``, Hz.

    Raises
    ------
    DataError
        Naming ``where`` and the first offending sample, unless the times are finite,
        increase strictly and each lie within :data:`STAMP_TOLERANCE` sample periods of the
        grid ``t[0] + i / rate``.
    """
    t = np.asarray(times, dtype=np.float64)
    if t.size < 2:
        raise DataError(f"{where}: {t.size} time stamp(s); need at least 2 to find the sample rate")
    if not np.all(np.isfinite(t)):
        raise DataError(f"{where}: time stamps hold NaN or infinite values")
    i = first_non_increasing(t)
    if i is not None:
        raise DataError(
            f"{where}: time stamps must increase strictly, but sample {i} is at {t[i]!r} s after "
            f"{t[i - 1]!r} s; give the sample rate with --sample-rate instead"
        )
    rate = (t.size - 1) / (t[-1] - t[0])
    offset = np.abs(t - (t[0] + np.arange(t.size) / rate)) * rate
    worst = int(np.argmax(offset))
    if offset[worst] > STAMP_TOLERANCE:
        raise DataError(
            f"{where}: inconsistent sample rates: the time stamps are not uniform (sample {worst} lies "
            f"{offset[worst]:.2f} sample periods off the uniform grid of {rate:g} Hz; dropped or "
            "repeated samples?); give the sample rate with --sample-rate instead"
        )
    return float(rate)


def check_samples(path: Path, samples: np.ndarray, what: str) -> np.ndarray:
    """The samples of a signal, checked for analysis.

    Parameters
    ----------
    path : Path
        The source file, for the message.
    samples : array_like
        The signal; flattened.
    what : str
        What the samples are, for the message, e.g. ``"the signal"``.

    Returns
    -------
    ndarray, shape (n,)
        The samples as float64.

    Raises
    ------
    DataError
        When there are no samples, one is not finite, or all are equal.
    """
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    if x.size == 0:
        raise DataError(f"{path}: {what} holds no samples")
    finite = np.isfinite(x)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise DataError(f"{path}: {what}: sample {i} is {float(x[i])!r}; expected finite numbers only")
    if x.size < 2 or np.ptp(x) == 0:
        raise DataError(f"{path}: {what} is constant ({x.size} samples, all {float(x[0])!r}); nothing to analyse")
    return x


def pick_channel(path: Path, data: np.ndarray, channel: int | None, what: str, option: str) -> tuple[np.ndarray, str]:
    """One channel of a one- or multi-channel signal.

    Parameters
    ----------
    path : Path
        The source file, for the message.
    data : ndarray, shape (n,) or (n, c)
        The signal, time along the first axis.
    channel : int or None
        The channel, from 0; None for the only one.
    what : str
        What ``data`` is, for the message.
    option : str
        The flag that chooses the channel, for the message.

    Returns
    -------
    samples : ndarray, shape (n,)
    chosen : str
        The channel taken, for the recording's metadata.

    Raises
    ------
    DataError
        When ``data`` has several channels and none is chosen, or ``channel`` is out of range.
    """
    if data.ndim == 1:
        if channel not in (None, 0):
            raise DataError(f"{path}: {what} has one channel; {option} {channel} is out of range (only 0)")
        return data, "0"
    count = data.shape[1]
    if channel is None:
        if count == 1:
            return data[:, 0], "0"
        raise DataError(f"{path}: {what} has {count} channels; choose one with {option} 0..{count - 1}")
    if channel >= count:
        raise DataError(f"{path}: {what} has {count} channels; {option} {channel} is out of range (0..{count - 1})")
    return data[:, channel], str(channel)


def pick_channels(
    path: Path,
    data: np.ndarray,
    channel: int | Sequence[int] | None,
    tacho_channel: int | None,
    what: str,
) -> tuple[np.ndarray, np.ndarray | None, dict[str, str]]:
    """The signal channel(s) and the tacho channel of a one- or multi-channel signal.

    Parameters
    ----------
    path : Path
        The source file, for the message.
    data : ndarray, shape (n,) or (n, c)
        The signal, time along the first axis.
    channel : int, sequence of int, or None
        The signal channel (None: the only one), or several.
    tacho_channel : int or None
        The channel of a tacho pulse train, or None.
    what : str
        What ``data`` is, for the message.

    Returns
    -------
    samples : ndarray, shape (n,) or (n, k)
        One column per channel of a sequence ``channel``; 1-D otherwise.
    tacho : ndarray, shape (n,), or None
    facts : dict of str to str
        ``channel`` (the one taken) or ``channels`` (a JSON list), and ``tacho_channel``.

    Raises
    ------
    DataError
        As :func:`pick_channel` (naming ``--channel`` or ``--tacho-channel``), or when the
        tacho channel is the signal channel taken by default.
    """
    if channel is None or isinstance(channel, (int, np.integer)):
        samples, chosen = pick_channel(path, data, channel, what, "--channel")
        facts = {"channel": chosen}
        taken = {int(chosen)}
    else:
        picked = [pick_channel(path, data, c, what, "--channel") for c in channel]
        samples = np.column_stack([values for values, _chosen in picked])
        chosen_list = [int(chosen) for _values, chosen in picked]
        facts, taken = {"channels": json.dumps(chosen_list)}, set(chosen_list)
    if tacho_channel is None:
        return samples, None, facts
    tacho, chosen = pick_channel(path, data, tacho_channel, what, "--tacho-channel")
    if int(chosen) in taken:
        raise DataError(
            f"{path}: {what}: --tacho-channel {tacho_channel} is the signal channel too; choose the signal with --channel"
        )
    return samples, tacho, {**facts, "tacho_channel": chosen}
