"""WAV recordings, read with :func:`scipy.io.wavfile.read`.

The rate comes from the header (a given rate must agree with it). Integer PCM is scaled to
full scale 1.0 (uint8 ``(x - 128) / 128``, int16 ``x / 2**15``, int24/int32 ``x / 2**31``),
float samples are kept; ``channel`` picks one channel of a multi-channel file, or several,
and ``tacho_channel`` a tachometer pulse train.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gearcm.pipelines.errors import DataError
from gearcm.pipelines.formats.recordings.options import SourceSignal
from gearcm.pipelines.formats.recordings.sampling import check_given_rate, pick_channels

__all__ = ["read_wav_signal"]


def _pcm_full_scale(data: np.ndarray) -> np.ndarray:
    """WAV samples as float64 with full scale 1.0 (integer PCM scaled, float kept)."""
    if data.dtype == np.uint8:
        return (data.astype(np.float64) - 128.0) / 128.0
    if data.dtype.kind == "i":
        return data.astype(np.float64) / float(2 ** (8 * data.dtype.itemsize - 1))
    return data.astype(np.float64)


def read_wav_signal(
    path: str | Path,
    *,
    channel: int | Sequence[int] | None = None,
    sample_rate: float | None = None,
    tacho_channel: int | None = None,
) -> SourceSignal:
    """Read one channel, or several, of a WAV file at the rate of its header.

    Integer PCM is scaled to full scale 1.0 (24-bit files, read by scipy as left-justified
    int32, too).

    Parameters
    ----------
    path : str or Path
        The WAV file.
    channel : int or sequence of int, optional
        The channel, from 0 (needed when the file has several), or a sequence of channels.
    sample_rate : float, optional
        Hz; must agree with the header's rate.
    tacho_channel : int, optional
        The channel of a tachometer pulse train.

    Returns
    -------
    SourceSignal
        Samples (n,), or (n, k) for a sequence of k channels, at full scale 1.0; the tacho
        (n,) at full scale 1.0, or None; the header's rate; and the channel(s) and sample
        type as facts.

    Raises
    ------
    DataError
        When the file is missing or not a WAV file, a channel is missing or out of range,
        or the rates disagree.
    """
    from scipy.io import wavfile

    path = Path(path)
    try:
        rate, data = wavfile.read(path)
    except FileNotFoundError:
        raise DataError(f"{path}: file not found") from None
    except (ValueError, EOFError, OSError) as error:
        raise DataError(f"{path}: not a readable WAV file ({error})") from None
    values, tacho, chosen = pick_channels(path, np.asarray(data), channel, tacho_channel, "the WAV file")
    check_given_rate(path, float(rate), sample_rate, "the WAV header")
    facts = {**chosen, "wav_dtype": str(data.dtype), "sample_rate_source": "wav header"}
    return SourceSignal(_pcm_full_scale(values), float(rate), facts, None if tacho is None else _pcm_full_scale(tacho))
