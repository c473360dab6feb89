"""``gearcm run`` and ``gearcm evaluate``: the whole chain, cached, with the history."""

from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import Annotated

import typer

from gearcm.pipelines.cli.app import (
    ConfigArg,
    SetOption,
    app,
    print_verdict_table,
    progress_bar,
    stderr_console,
    user_errors,
)

ExecutorOption = Annotated[
    str, typer.Option("--executor", help="Where simulate and features tasks run: local, dask or dask-local.")
]
AddressOption = Annotated[
    str | None, typer.Option("--address", help="Dask scheduler for --executor dask, e.g. tcp://10.0.0.5:8786.")
]
RunJobsOption = Annotated[
    int | None, typer.Option("--jobs", "-j", min=1, help="Worker processes (default: all cores).")
]


def _run_with_log(config: Path, out, overrides, force, executor, address, jobs, wait, db, record):
    from gearcm.pipelines.executors import ExecutorSpec
    from gearcm.pipelines.run.pipeline import run_pipeline

    console = stderr_console()

    @contextlib.contextmanager
    def progress(stage: str):
        with progress_bar(stage, console) as (bar, callback):
            yield callback

    spec = ExecutorSpec(kind=executor, workers=jobs, address=address)  # type: ignore[arg-type]
    return run_pipeline(
        config,
        out,
        overrides=overrides or (),
        force=force or (),
        executor=spec,
        wait=wait,
        log=lambda line: console.print(line, markup=False, highlight=False, soft_wrap=True),
        progress=progress,
        db=db,
        record=record,
    )


@app.command()
@user_errors
def run(
    config: ConfigArg,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Run directory (default: runs/<run.name>).")] = None,
    overrides: SetOption = None,
    force: Annotated[
        list[str] | None, typer.Option("--force", help="Rerun a stage regardless: simulate, features, evaluate or all.")
    ] = None,
    executor: ExecutorOption = "local",
    address: AddressOption = None,
    jobs: RunJobsOption = None,
    wait: Annotated[
        bool, typer.Option("--wait", help="Wait for another run holding --out instead of stopping.")
    ] = False,
    db: Annotated[
        str | None,
        typer.Option(
            "--db", help="History database for a new evaluation (default: OUT/history.sqlite); see `gearcm history`."
        ),
    ] = None,
) -> None:
    """Run simulate, features, evaluate and the report, each stage cached by content.

    A stage reruns only when what it depends on changed (its config sections, its upstream
    artifacts, the gearcm version); OUT/gearcm.lock records every artifact's hash."""
    started = time.perf_counter()
    outcome = _run_with_log(config, out, overrides, force, executor, address, jobs, wait, db, "new")
    report = outcome.report_document
    print_verdict_table(
        report["summary"],
        f"{time.perf_counter() - started:.1f} s; "
        + (f"ran {', '.join(outcome.ran)}" if outcome.ran else "nothing to rerun"),
    )
    typer.echo(report["verdict"])
    typer.echo(f"report: {outcome.report}")


@app.command()
@user_errors
def evaluate(
    config: ConfigArg,
    db: Annotated[str, typer.Option("--db", help="History database: an SQLite path or a SQLAlchemy URL (PostgreSQL).")],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Run directory (default: runs/<run.name>).")] = None,
    fail_on_regression: Annotated[
        float | None,
        typer.Option(
            "--fail-on-regression",
            min=0.0,
            metavar="DELTA",
            help="Exit 3 when a metric falls by more than DELTA against the previous run of the same key.",
        ),
    ] = None,
    overrides: SetOption = None,
    executor: ExecutorOption = "local",
    address: AddressOption = None,
    jobs: RunJobsOption = None,
    wait: Annotated[
        bool, typer.Option("--wait", help="Wait for another run holding --out instead of stopping.")
    ] = True,
) -> None:
    """Run CONFIG (as `gearcm run`) and append its metrics to a history database.

    One row per detector x feature set x protocol x metric, with the dataset hash, the code
    version and a timestamp. Headless: no TTY needed, progress bars off, logs to stderr."""
    from gearcm.pipelines.history import check_regressions, open_history

    outcome = _run_with_log(config, out, overrides, None, executor, address, jobs, wait, db, "always")
    print_verdict_table(outcome.report_document["summary"], f"history run {outcome.history_run}")
    if fail_on_regression is not None:
        with open_history(db) as history:
            check_regressions(history, outcome.history_run, fail_on_regression)
        stderr_console().print(
            f"no metric fell by more than {fail_on_regression:g} against the previous run",
            markup=False,
            highlight=False,
            soft_wrap=True,
        )
