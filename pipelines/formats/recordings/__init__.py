"""Real recordings (CSV, WAV, MATLAB .mat, ROS 2 MCAP) read as named channels.

Every source file is read into one or several 1-D float64 signals, an optional tacho pulse
train, and their sample rate by the reader of its format, each returning a
:class:`SourceSignal`; :func:`read_source` chooses the reader, names the channels (one
signal: ``acceleration``; several: after the CSV column, :func:`channel_name`, or
``channel_<N>``; the tacho: ``tacho``) and converts the signals to the stored unit, in a
:class:`SourceRecording`. The import stage
(:mod:`gearcm.pipelines.stages.importing`, ``gearcm import``) turns the recordings an
index CSV (:mod:`.index`) lists into a gearcm dataset.

Formats (chosen by extension, or forced with ``ImportOptions.file_format``), one module
each, whose docstring has the details:

- **csv** (:mod:`.csv_files`): a header row of column names; the value column(s)
  ``column`` and a ``tacho_column``; the rate from ``sample_rate`` or from the uniform
  times (s) of ``time_column``.
- **wav** (:mod:`.wav_files`): the rate from the header; integer PCM scaled to full scale
  1.0; ``channel`` (one or several) and ``tacho_channel`` of a multi-channel file.
- **mat** (:mod:`.mat_files`): MATLAB v4 to v7; the numeric ``variable``; ``channel`` (one
  or several) and ``tacho_channel`` of a matrix; the rate must be given.
- **mcap** (:mod:`.ros2_bags`): a ROS 2 bag; one signal from a ``sensor_msgs/msg/Imu``
  topic (``axis``) or a ``std_msgs/msg/Float64MultiArray`` topic (``element``, or the
  whole arrays); no tacho.

A sample rate given on the command line (or in the index column ``sample_rate_hz``, which
wins for its row) must agree to 0.1 % with a rate stored in the file (WAV header, CSV time
column); for an MCAP topic it replaces the stamps (:mod:`.sampling`).

Signal values are multiplied by ``scale`` and converted from ``units`` (``m/s^2``, ``g``,
``mm/s^2``, or ``1`` for an uncalibrated signal, kept as is) to the stored unit
(:mod:`.options`); the tacho is kept as read.

Errors: a bad command line or index *structure* is a :class:`ConfigError` (exit 2); a bad
source file or index *row* a :class:`DataError` (exit 1), whose message names the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.formats.recordings.csv_files import read_csv_signal
from gearcm.pipelines.formats.recordings.index import INDEX_COLUMNS, IndexRow, parse_index_row, read_index
from gearcm.pipelines.formats.recordings.mat_files import read_mat_signal
from gearcm.pipelines.formats.recordings.options import (
    AXES,
    FORMATS,
    OPTION_FLAGS,
    RESERVED_CHANNELS,
    SIGNAL_NAME,
    TACHO_NAME,
    UNITS,
    ImportOptions,
    SourceRecording,
    SourceSignal,
    channel_name,
    import_option_problems,
)
from gearcm.pipelines.formats.recordings.ros2_bags import read_mcap_signal
from gearcm.pipelines.formats.recordings.sampling import check_samples, rate_from_times
from gearcm.pipelines.formats.recordings.wav_files import read_wav_signal

__all__ = [
    "AXES",
    "FORMATS",
    "INDEX_COLUMNS",
    "OPTION_FLAGS",
    "RESERVED_CHANNELS",
    "SIGNAL_NAME",
    "TACHO_NAME",
    "UNITS",
    "ImportOptions",
    "IndexRow",
    "SourceRecording",
    "SourceSignal",
    "channel_name",
    "import_option_problems",
    "parse_index_row",
    "rate_from_times",
    "read_csv_signal",
    "read_index",
    "read_mat_signal",
    "read_mcap_signal",
    "read_source",
    "read_wav_signal",
    "signal_channel_names",
    "source_format",
]

_EXTENSIONS = {".csv": "csv", ".wav": "wav", ".mat": "mat", ".mcap": "mcap"}


def source_format(path: Path, options: ImportOptions) -> str:
    """The format of a source file.

    Parameters
    ----------
    path : Path
        The source file.
    options : ImportOptions
        ``options.file_format``, when set, wins over the extension.

    Returns
    -------
    str
        One of :data:`FORMATS`.

    Raises
    ------
    DataError
        When no format is forced and the extension is none of ``.csv``, ``.wav``,
        ``.mat``, ``.mcap`` (any case).
    """
    if options.file_format is not None:
        return options.file_format
    fmt = _EXTENSIONS.get(path.suffix.lower())
    if fmt is None:
        raise DataError(
            f"{path}: unknown file type {path.suffix or '(no extension)'!r}; expected "
            f"{', '.join(_EXTENSIONS)} or --format {'|'.join(FORMATS)}"
        )
    return fmt


def signal_channel_names(fmt: str, options: ImportOptions) -> tuple[str, ...]:
    """The channel names of the signals ``options`` chooses in a file of format ``fmt``:
    ``acceleration`` for one (or for an MCAP topic), else one per CSV column
    (:func:`channel_name`) or ``channel_<N>`` per WAV / MAT channel."""
    if fmt == "csv" and len(options.columns) > 1:
        return tuple(channel_name(c) for c in options.columns)
    if fmt in ("wav", "mat") and len(options.channels) > 1:
        return tuple(f"channel_{c}" for c in options.channels)
    return (SIGNAL_NAME,)


def read_source(path: Path, options: ImportOptions, sample_rate: float | None) -> SourceRecording:
    """One source file as checked, named channels, the signals in the stored unit.

    Parameters
    ----------
    path : Path
        The source file.
    options : ImportOptions
        The format and the choices of its reader; ``options.factor`` is applied to the
        signals, not to the tacho.
    sample_rate : float or None
        Hz, the row's rate (the index column ``sample_rate_hz``, else ``--sample-rate``).

    Returns
    -------
    SourceRecording
        The signal channels (:func:`signal_channel_names`), each (n,) in
        ``options.stored_unit``; the tacho (n,) as read, or None; the rate; and the facts
        of the reading with the format first.

    Raises
    ------
    ConfigError
        When the format needs an option that is not given (a CSV file without ``column``,
        or one the reader needs).
    DataError
        When the file is missing or its reader refuses it, or the samples of a signal
        (before or after scaling) or of the tacho are empty, not finite or constant.
    """
    fmt = source_format(path, options)
    if not path.exists():
        raise DataError(f"{path}: file not found")
    if fmt == "csv":
        if options.column is None:
            raise ConfigError(f"{path}: a CSV file needs --column NAME (the column of the signal)")
        signal = read_csv_signal(
            path,
            options.column,
            time_column=options.time_column,
            sample_rate=sample_rate,
            tacho_column=options.tacho_column,
        )
    elif fmt == "wav":
        signal = read_wav_signal(
            path, channel=options.channel, sample_rate=sample_rate, tacho_channel=options.tacho_channel
        )
    elif fmt == "mat":
        signal = read_mat_signal(
            path,
            variable=options.variable,
            channel=options.channel,
            sample_rate=sample_rate,
            tacho_channel=options.tacho_channel,
        )
    else:
        signal = read_mcap_signal(
            path, topic=options.topic, axis=options.axis, element=options.element, sample_rate=sample_rate
        )
    names = signal_channel_names(fmt, options)
    samples = np.asarray(signal.samples)
    columns = samples[:, None] if samples.ndim == 1 else samples  # (n, channels)
    signals = {}
    for name, samples in zip(names, columns.T, strict=True):
        what = "the signal" if len(names) == 1 else f"the signal {name!r}"
        check_samples(path, samples, what)
        signals[name] = check_samples(path, samples * options.factor, f"{what} after --scale/--units")
    tacho = None if signal.tacho is None else check_samples(path, signal.tacho, "the tacho signal")
    return SourceRecording(signals, tacho, signal.sample_rate, {"format": fmt, **signal.facts})
