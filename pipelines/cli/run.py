"""``gearcm run`` and ``gearcm evaluate``: the whole chain, cached, with the history."""

from __future__ import annotations

import contextlib
import json
import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from gearcm.pipelines.cli.app import ConfigArg, SetOption, app, print_verdict_table, progress_bar, stderr_console, user_errors


ExecutorOption = Annotated[
    str, typer.Option("--executor", help="Where simulate and features tasks run: local, dask or dask-local.")
]
AddressOption = Annotated[
    Optional[str], typer.Option("--address", help="Dask scheduler for --executor dask, e.g. tcp://10.0.0.5:8786.")
]
RunJobsOption = Annotated[
    Optional[int], typer.Option("--jobs", "-j", min=1, help="Worker processes (default: all cores).")
]


def _run_with_log(config: Path, out, overrides, force, executor, address, jobs, wait):
    from gearcm.pipelines.run.pipeline import run_pipeline
    from gearcm.pipelines.executors import ExecutorSpec

    console = stderr_console()

    @contextlib.contextmanager
    def progress(stage: str):
        with progress_bar(stage, console) as (bar, callback):
            yield callback

    spec = ExecutorSpec(kind=executor, workers=jobs, address=address)  # type: ignore[arg-type]
    return run_pipeline(config, out, overrides=overrides or (), force=force or (), executor=spec, wait=wait,
                        log=lambda line: console.print(line, markup=False, highlight=False, soft_wrap=True),
                        progress=progress)


def _record_history(history, config: Path, overrides, outcome, report: dict) -> int:
    """Append the run's pooled metrics (its report.json document) to the history; the run id."""
    import pandas as pd

    from gearcm.pipelines.config import resolved
    from gearcm.pipelines.common import section_hash
    from gearcm.pipelines.history import RunProvenance, append_evaluation

    cfg = outcome.config
    metrics = pd.DataFrame(report["metrics"]).astype({"value": float, "ci_low": float, "ci_high": float})
    provenance = report["provenance"]
    run_id = append_evaluation(history, result_metrics=metrics, provenance=RunProvenance(
        config_name=cfg.run.name,
        config_hash=section_hash(resolved(cfg)),
        dataset_hash=provenance.get("gearcm.dataset_manifest_sha256", ""),
        features_hash=provenance.get("gearcm.features_config_hash", ""),
        details={"config_path": str(config), "overrides": list(overrides or ()), "run_dir": str(outcome.out),
                 "stages_run": [s.name for s in outcome.stages if s.ran]},
    ))
    stderr_console().print(f"history: run {run_id} appended to {history.display}", markup=False, highlight=False, soft_wrap=True)
    return run_id


@app.command()
@user_errors
def run(
    config: ConfigArg,
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Run directory (default: runs/<run.name>).")] = None,
    overrides: SetOption = None,
    force: Annotated[
        Optional[list[str]], typer.Option("--force", help="Rerun a stage regardless: simulate, features, evaluate or all.")
    ] = None,
    executor: ExecutorOption = "local",
    address: AddressOption = None,
    jobs: RunJobsOption = None,
    wait: Annotated[bool, typer.Option("--wait", help="Wait for another run holding --out instead of stopping.")] = False,
    db: Annotated[
        Optional[str],
        typer.Option("--db", help="History database for a new evaluation (default: OUT/history.sqlite); see `gearcm history`."),
    ] = None,
) -> None:
    """Run simulate, features, evaluate and the report, each stage cached by content.

    A stage reruns only when what it depends on changed (its config sections, its upstream
    artifacts, the gearcm version); OUT/gearcm.lock records every artifact's hash."""
    from gearcm.pipelines.history import open_history

    started = time.perf_counter()
    with contextlib.ExitStack() as stack:
        history = stack.enter_context(open_history(db)) if db else None  # a bad --db fails first
        outcome = _run_with_log(config, out, overrides, force, executor, address, jobs, wait)
        report = json.loads((outcome.out / "report" / "report.json").read_text())
        ran = [s.name for s in outcome.stages if s.ran]
        if "evaluate" in ran:  # a new evaluation joins the history (embedded default: SQLite)
            history = history or stack.enter_context(open_history(outcome.out / "history.sqlite"))
            _record_history(history, config, overrides, outcome, report)
    print_verdict_table(report["summary"], f"{time.perf_counter() - started:.1f} s; "
                         + (f"ran {', '.join(ran)}" if ran else "nothing to rerun"))
    typer.echo(report["verdict"])
    typer.echo(f"report: {outcome.report}")


@app.command()
@user_errors
def evaluate(
    config: ConfigArg,
    db: Annotated[str, typer.Option("--db", help="History database: an SQLite path or a SQLAlchemy URL (PostgreSQL).")],
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Run directory (default: runs/<run.name>).")] = None,
    fail_on_regression: Annotated[
        Optional[float],
        typer.Option("--fail-on-regression", min=0.0, metavar="DELTA",
                     help="Exit 3 when a metric falls by more than DELTA against the previous run of the same key."),
    ] = None,
    overrides: SetOption = None,
    executor: ExecutorOption = "local",
    address: AddressOption = None,
    jobs: RunJobsOption = None,
    wait: Annotated[bool, typer.Option("--wait", help="Wait for another run holding --out instead of stopping.")] = True,
) -> None:
    """Run CONFIG (as `gearcm run`) and append its metrics to a history database.

    One row per detector x feature set x protocol x metric, with the dataset hash, the code
    version and a timestamp. Headless: no TTY needed, progress bars off, logs to stderr."""
    from gearcm.pipelines.history import check_regressions, open_history

    with open_history(db) as history:  # a bad --db fails before the run, not after it
        outcome = _run_with_log(config, out, overrides, None, executor, address, jobs, wait)
        report = json.loads((outcome.out / "report" / "report.json").read_text())
        run_id = _record_history(history, config, overrides, outcome, report)
        print_verdict_table(report["summary"], f"history run {run_id}")
        if fail_on_regression is not None:
            check_regressions(history, run_id, fail_on_regression)
            stderr_console().print(f"no metric fell by more than {fail_on_regression:g} against the previous run",
                                    markup=False, highlight=False, soft_wrap=True)
