"""``gearcm import``: real recordings listed in an index CSV into a gearcm dataset."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from gearcm.pipelines.cli.app import app, user_errors

__all__ = ["import_command"]


def import_command(
    index: Annotated[
        Path,
        typer.Argument(
            help="Index CSV: one row per recording (file, health, shaft_speed_rpm, teeth_driving, labels...)."
        ),
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Directory for the MCAP files and manifest.json.")],
    file_format: Annotated[
        str | None, typer.Option("--format", help="csv, wav, mat or mcap (default: by extension).")
    ] = None,
    column: Annotated[
        list[str] | None,
        typer.Option("--column", help="CSV: a signal column; repeat for one channel per column."),
    ] = None,
    time_column: Annotated[
        str | None, typer.Option("--time-column", help="CSV: a time column (s) giving the sample rate.")
    ] = None,
    sample_rate: Annotated[
        float | None, typer.Option("--sample-rate", help="Sample rate, Hz (index column sample_rate_hz overrides).")
    ] = None,
    channel: Annotated[
        list[int] | None,
        typer.Option("--channel", help="WAV channel or MAT matrix column, from 0; repeat for one channel each."),
    ] = None,
    variable: Annotated[
        str | None, typer.Option("--variable", help="MAT: the variable (default: the only numeric one).")
    ] = None,
    topic: Annotated[
        str | None, typer.Option("--topic", help="MCAP: the topic (default: the only Imu/Float64MultiArray one).")
    ] = None,
    axis: Annotated[str | None, typer.Option("--axis", help="MCAP Imu: linear_acceleration axis x, y or z.")] = None,
    element: Annotated[
        int | None,
        typer.Option(
            "--index",
            help="MCAP Float64MultiArray: take data[N] of each message (default: the whole array as consecutive samples).",
        ),
    ] = None,
    units: Annotated[
        str, typer.Option("--units", help="Unit of the values after --scale: m/s^2, g, mm/s^2, or 1 (uncalibrated).")
    ] = "m/s^2",
    scale: Annotated[
        float, typer.Option("--scale", help="Factor applied to the values first (e.g. a sensitivity).")
    ] = 1.0,
    tacho_column: Annotated[
        str | None, typer.Option("--tacho-column", help="CSV: a tacho pulse column, written as the channel tacho.")
    ] = None,
    tacho_channel: Annotated[
        int | None, typer.Option("--tacho-channel", help="WAV / MAT: a tacho pulse channel, from 0.")
    ] = None,
    pulses_per_revolution: Annotated[
        int,
        typer.Option(
            "--pulses-per-revolution",
            help="Tacho pulses per shaft revolution (index column tacho_pulses_per_revolution overrides).",
        ),
    ] = 1,
    force: Annotated[bool, typer.Option("--force", help="Replace a different dataset in --out.")] = False,
    keep_going: Annotated[
        bool, typer.Option("--keep-going", help="Import the other rows when one fails; list the failures at the end.")
    ] = False,
) -> None:
    """Import real recordings listed in an index CSV into an MCAP dataset with a manifest."""
    from gearcm.pipelines.formats.recordings import ImportOptions
    from gearcm.pipelines.stages.importing import import_dataset

    options = ImportOptions(
        file_format=file_format,
        column=column,
        time_column=time_column,
        sample_rate=sample_rate,
        channel=channel,
        variable=variable,
        topic=topic,
        axis=axis,
        element=element,
        units=units,
        scale=scale,
        tacho_column=tacho_column,
        tacho_channel=tacho_channel,
        pulses_per_revolution=pulses_per_revolution,
    )
    manifest = import_dataset(index, out, options, force=force, keep_going=keep_going)
    _echo_summary(manifest, out)


def _echo_summary(manifest: dict, out: Path) -> None:
    """Print the recordings written: counts by health, then each one's samples, channels and duration."""
    recordings = manifest["recordings"]
    cracked = sum(1 for r in recordings if r["labels"]["health"] == "cracked")
    typer.echo(f"wrote {out}: {len(recordings)} recordings ({len(recordings) - cracked} healthy, {cracked} cracked)")
    for r in recordings:
        seconds = r["n_samples"] / r["sample_rate"]
        channels = r.get("channels", [])  # listed only when there are several
        shape = f" x {len(channels)} channels ({', '.join(channels)})" if channels else ""
        typer.echo(
            f"  {r['labels']['recording_id']}: {r['labels']['health']}, {r['n_samples']} samples{shape} "
            f"at {r['sample_rate']:g} Hz ({seconds:.3g} s)" + "".join(f"; {note}" for note in r.get("notes", []))
        )


app.command("import")(user_errors(import_command))
