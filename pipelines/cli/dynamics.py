"""``gearcm dynamics``: the impact-meshing train's nonlinear dynamics."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from gearcm.pipelines.cli.app import app, progress_bar, stderr_console, user_errors


@app.command()
@user_errors
def dynamics(
    config: Annotated[Path, typer.Argument(help="An impact-model config (TOML), e.g. configs/impact-paper.toml.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Directory for the figures and dynamics.json.")],
) -> None:
    """Nonlinear dynamics of the impact-meshing train: regimes, Lyapunov exponents, sweeps, figures.

    Writes PNG figures and dynamics.json: time histories with the impacts marked, phase
    portraits, Poincare sections, spectra, a waterfall and a bifurcation diagram over speed.
    """
    from gearcm.pipelines.config import load_config
    from gearcm.pipelines.stages.dynamics import SUMMARY, run_dynamics

    cfg, _ = load_config(config)
    started = time.perf_counter()
    with progress_bar("dynamics", stderr_console()) as (_, progress):
        summary = run_dynamics(cfg, out, progress=progress)
    for row in summary["regimes"]:
        lam = row["lyapunov_per_mesh_period"]
        typer.echo(
            f"{row['speed_rpm']:>8.0f} r/min  {row['regime']:<15} "
            f"lambda T_mesh = {lam if lam is None else f'{lam:+.4f}'}  impacts {row['total_impacts']}"
        )
    typer.echo(f"wrote {out / SUMMARY} and {len(summary['figures'])} figures ({time.perf_counter() - started:.1f} s)")
