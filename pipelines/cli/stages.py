"""``gearcm simulate``, ``features``, ``inspect`` and ``export``: one stage at a time."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer

from gearcm.pipelines.cli.app import ConfigArg, app, progress_bar, stderr_console, user_errors


def _simulate_with_progress(cfg, raw: bytes, out: Path, *, jobs=None, force: bool = False) -> dict:
    from gearcm.pipelines.stages.simulate import simulate_dataset

    with progress_bar("simulate", stderr_console()) as (bar, progress):
        return simulate_dataset(cfg, raw, out, jobs=jobs, force=force, progress=progress)


@app.command()
@user_errors
def simulate(
    config: ConfigArg,
    out: Annotated[Path, typer.Option("--out", "-o", help="Directory for the MCAP files and manifest.json.")],
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", min=1, help="Worker processes (default: all cores).")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace a dataset of another config in --out.")] = False,
) -> None:
    """Simulate every recording of CONFIG into an MCAP dataset with a manifest."""
    from gearcm.pipelines.config import load_config

    cfg, raw = load_config(config)
    started = time.perf_counter()
    manifest = _simulate_with_progress(cfg, raw, out, jobs=jobs, force=force)
    elapsed = time.perf_counter() - started
    _print_dataset_summary(manifest, out, elapsed)


@app.command()
@user_errors
def features(
    source: Annotated[Path, typer.Argument(help="A dataset directory (with manifest.json) or a run config (TOML).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Directory for features.parquet.")],
    config: Annotated[
        Path | None, typer.Option("--config", "-c", help="Config whose [features] section to use (with a dataset).")
    ] = None,
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", min=1, help="Worker processes (default: all cores).")
    ] = None,
    keep_going: Annotated[
        bool,
        typer.Option("--keep-going", help="Go on past recordings that cannot be analysed; summarise them at the end."),
    ] = False,
) -> None:
    """Compute per-window features (mrDMD, wavelet, Fourier, TSA indicators, EMD) into Parquet.

    Given a config, its dataset is simulated into OUT/dataset first (or reused when it is
    already there for the same config).
    """
    from gearcm.detect.features import feature_columns
    from gearcm.pipelines.config import Config, load_config
    from gearcm.pipelines.formats.tables import read_features
    from gearcm.pipelines.stages.features import extract_features

    console = stderr_console()
    started = time.perf_counter()
    if source.suffix.lower() == ".toml":
        cfg, raw = load_config(source)
        dataset = out / "dataset"
        _simulate_with_progress(cfg, raw, dataset, jobs=jobs)
    else:
        cfg = load_config(config)[0] if config is not None else Config()
        dataset = source
    with progress_bar("features", console) as (bar, progress):
        target = extract_features(dataset, cfg.features, out, jobs=jobs, progress=progress, keep_going=keep_going)
    frame, _ = read_features(target)
    elapsed = time.perf_counter() - started
    typer.echo(f"wrote {target}: {len(frame)} windows x {len(feature_columns(frame))} features ({elapsed:.1f} s)")


def _print_dataset_summary(manifest: dict, out: Path, elapsed: float) -> None:
    from rich.console import Console
    from rich.table import Table

    recordings = manifest["recordings"]
    table = Table(title=f"{len(recordings)} recordings in {out} ({elapsed:.1f} s)")
    for column in ("recording", "health", "wind", "samples", "rate [Hz]"):
        table.add_column(column)
    for entry in recordings:
        labels = entry["labels"]
        table.add_row(
            labels["recording_id"],
            labels["health"],
            labels["wind"],
            str(entry["n_samples"]),
            f"{entry['sample_rate']:.6g}",
        )
    Console().print(table)


@app.command()
@user_errors
def inspect(
    file: Annotated[Path, typer.Argument(help="A recording (.mcap).")],
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Show a recording's channels, rates, durations and labels."""
    from rich.console import Console
    from rich.table import Table

    from gearcm.pipelines.formats.mcap import describe_recording

    summary = describe_recording(file)
    if as_json:
        typer.echo(json.dumps(summary.to_dict(), indent=2, sort_keys=True))
        return
    console = Console()
    table = Table(title=str(file))
    for column in ("channel", "unit", "rate [Hz]", "samples", "duration [s]", "blocks"):
        table.add_column(column)
    for name, ch in summary.channels.items():
        table.add_row(name, ch.unit, f"{ch.sample_rate:.6g}", str(ch.n_samples), f"{ch.duration:.6g}", str(ch.n_blocks))
    console.print(table)
    labels = summary.metadata.get("gearcm.labels", {})
    if labels:
        console.print("labels: " + ", ".join(f"{k}={v}" for k, v in sorted(labels.items())))
    if summary.attachments:
        console.print("attachments: " + ", ".join(summary.attachments))


@app.command()
@user_errors
def export(
    file: Annotated[Path, typer.Argument(help="A recording (.mcap).")],
    channel: Annotated[str, typer.Option("--channel", "-c", help="Channel name, e.g. acceleration.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output file: .npy, .csv or .parquet.")],
) -> None:
    """Write one channel of a recording to .npy, .csv or .parquet."""
    from gearcm.pipelines.formats.export import export_channel

    n = export_channel(file, channel, out)
    typer.echo(f"wrote {n} samples of {channel} to {out}")
