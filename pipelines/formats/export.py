"""Export one channel of a recording to .npy, .csv or .parquet."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from gearcm.pipelines.common import atomic_output, atomic_write_text
from gearcm.pipelines.errors import ConfigError
from gearcm.pipelines.formats.mcap import read_recording

FORMATS = (".npy", ".csv", ".parquet")


def export_channel(recording_path: str | Path, channel: str, out: str | Path) -> int:
    """Write ``channel`` of a recording to ``out``; the format follows the suffix.

    .npy holds the samples only (shape (n,)); .csv and .parquet hold two columns,
    ``time`` (s) and the channel, named ``<channel> [<unit>]`` in CSV. Returns the number
    of samples written.
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ConfigError(f"--out {out}: unknown format {suffix or '(none)'}; use one of {', '.join(FORMATS)}")
    signal = read_recording(recording_path, [channel]).signals[channel]
    samples = np.asarray(signal.samples)
    time = signal.start_time + np.arange(samples.size) / signal.sample_rate
    if suffix == ".npy":
        with atomic_output(out) as fh:
            np.save(fh, samples)
    elif suffix == ".csv":
        buffer = io.StringIO()
        buffer.write(f"time,{channel} [{signal.unit}]\n")
        np.savetxt(buffer, np.column_stack([time, samples]), delimiter=",", fmt="%.17g")
        atomic_write_text(out, buffer.getvalue())
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({"time": time, channel: samples})
        table = table.replace_schema_metadata(
            {"unit": signal.unit, "sample_rate": repr(signal.sample_rate), "source": str(recording_path)}
        )
        with atomic_output(out) as fh:
            pq.write_table(table, fh)
    return int(samples.size)
