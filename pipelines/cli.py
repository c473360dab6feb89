"""The ``gearcm`` command line."""

from __future__ import annotations

import contextlib
import functools
import json
import sys
import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from . import __version__
from .errors import DataError, GearcmError
from .history import history_command
from .importers import import_command

app = typer.Typer(
    name="gearcm",
    no_args_is_help=True,
    rich_markup_mode="rich",
    help="Gearbox condition monitoring: simulate gear vibration, extract features, detect damage.",
    pretty_exceptions_enable=False,
)
config_app = typer.Typer(no_args_is_help=True, help="Check and show run configs.")
app.add_typer(config_app, name="config")

_state = {"debug": False}


def _stderr_console():
    # Created lazily so that test runners that swap sys.stderr see the output.
    from rich.console import Console

    return Console(stderr=True, highlight=False)


def _fail(message: str, code: int) -> None:
    _stderr_console().print(f"[bold red]error:[/] {message}", markup=True, soft_wrap=True)
    raise typer.Exit(code)


def user_errors(command):
    """Turn GearcmError (and dataset file errors) into one message and an exit code."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        from .mcap_io import DatasetFileError

        try:
            return command(*args, **kwargs)
        except (GearcmError, DatasetFileError) as error:
            if _state["debug"]:
                raise
            code = error.exit_code if isinstance(error, GearcmError) else DataError.exit_code
            _fail(str(error), code)
        except OSError as error:  # a file or directory the stages did not anticipate
            if _state["debug"]:
                raise
            where = error.filename if error.filename is not None else "input/output"
            _fail(f"{where}: {error.strerror or error}", DataError.exit_code)
        except KeyboardInterrupt:
            _fail("interrupted", 130)

    return wrapper


def _version(value: bool) -> None:
    if value:
        typer.echo(f"gearcm {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version and exit.")
    ] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show full tracebacks on errors.")] = False,
) -> None:
    _state["debug"] = debug


ConfigArg = Annotated[Path, typer.Argument(help="A run config (TOML), e.g. configs/paper.toml.")]


@contextlib.contextmanager
def _progress_bar(stage: str, console):
    """A Rich progress bar on stderr (off when stderr is not a terminal), and its callback."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn(stage),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.description}"),
        console=console,
        disable=not console.is_terminal,
    ) as bar:
        task = bar.add_task("", total=None)

        def progress(done: int, total: int, name: str) -> None:
            bar.update(task, completed=done, total=total, description=name)

        yield bar, progress


def _simulate_with_progress(cfg, raw: bytes, out: Path, *, jobs=None, force: bool = False) -> dict:
    from .simulate_stage import simulate_dataset

    with _progress_bar("simulate", _stderr_console()) as (bar, progress):
        return simulate_dataset(cfg, raw, out, jobs=jobs, force=force, progress=progress)


@app.command()
@user_errors
def simulate(
    config: ConfigArg,
    out: Annotated[Path, typer.Option("--out", "-o", help="Directory for the MCAP files and manifest.json.")],
    jobs: Annotated[Optional[int], typer.Option("--jobs", "-j", min=1, help="Worker processes (default: all cores).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace a dataset of another config in --out.")] = False,
) -> None:
    """Simulate every recording of CONFIG into an MCAP dataset with a manifest."""
    from .config import load_config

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
        Optional[Path], typer.Option("--config", "-c", help="Config whose [features] section to use (with a dataset).")
    ] = None,
    jobs: Annotated[Optional[int], typer.Option("--jobs", "-j", min=1, help="Worker processes (default: all cores).")] = None,
    keep_going: Annotated[
        bool, typer.Option("--keep-going", help="Go on past recordings that cannot be analysed; summarise them at the end.")
    ] = False,
) -> None:
    """Compute per-window features (mrDMD, wavelet, Fourier, TSA indicators, EMD) into Parquet.

    Given a config, its dataset is simulated into OUT/dataset first (or reused when it is
    already there for the same config).
    """
    from .config import Config, load_config
    from .features_stage import extract_features, read_features

    console = _stderr_console()
    started = time.perf_counter()
    if source.suffix.lower() == ".toml":
        cfg, raw = load_config(source)
        dataset = out / "dataset"
        _simulate_with_progress(cfg, raw, dataset, jobs=jobs)
    else:
        cfg = load_config(config)[0] if config is not None else Config()
        dataset = source
    with _progress_bar("features", console) as (bar, progress):
        target = extract_features(dataset, cfg.features, out, jobs=jobs, progress=progress, keep_going=keep_going)
    frame, _ = read_features(target)
    elapsed = time.perf_counter() - started
    n_features = sum(1 for c in frame.columns if "." in c and c.split(".")[0] not in ("label", "param"))
    typer.echo(f"wrote {target}: {len(frame)} windows x {n_features} features ({elapsed:.1f} s)")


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

    from .mcap_io import describe_recording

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
    from .export import export_channel

    n = export_channel(file, channel, out)
    typer.echo(f"wrote {n} samples of {channel} to {out}")


SetOption = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Override a config value: section.key=value (repeatable), e.g. simulate.revolutions=20."),
]


@config_app.command("validate")
@user_errors
def config_validate(config: ConfigArg, overrides: SetOption = None) -> None:
    """Check a config; each problem is reported with its field."""
    from .config import config_hash, load_config
    from .simulate_stage import plan_recordings

    cfg, _ = load_config(config, overrides or ())
    if cfg.recordings is not None:
        typer.echo(f"{config}: valid (imports the recordings of {cfg.recordings.index}, config hash "
                   f"{config_hash(cfg)[:12]})")
        return
    n = len(plan_recordings(cfg))
    typer.echo(f"{config}: valid ({n} recordings, config hash {config_hash(cfg)[:12]})")


@config_app.command("show")
@user_errors
def config_show(config: ConfigArg, overrides: SetOption = None) -> None:
    """Print the resolved config, defaults included, as JSON."""
    from .config import load_config, resolved

    cfg, _ = load_config(config, overrides or ())
    typer.echo(json.dumps(resolved(cfg), indent=2, sort_keys=True))


# --------------------------------------------------------------------------- detect

detect_app = typer.Typer(no_args_is_help=True, help="Train, apply and evaluate damage detectors on a features table.")
app.add_typer(detect_app, name="detect")

FeaturesArg = Annotated[Path, typer.Argument(metavar="FEATURES", help="A features table (features.parquet).")]


@detect_app.command("train")
@user_errors
def detect_train(
    features_table: FeaturesArg,
    config: Annotated[Path, typer.Option("--config", "-c", help="Run config whose [detect] table to use.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Model file to write (joblib).")],
    detector: Annotated[str, typer.Option("--detector", help="Detector name, e.g. logistic, threshold.")] = "logistic",
    feature_set: Annotated[str, typer.Option("--feature-set", help="Feature set: mrdmd, wavelet, fourier, tsa, emd, all, a+b.")] = "wavelet",
) -> None:
    """Fit one detector on every window of FEATURES and save it as a model file."""
    from .detect_stage import load_detect_section, train_model

    section = load_detect_section(config)
    summary = train_model(features_table, section, out, detector=detector, feature_set=feature_set)
    t = summary["training"]
    typer.echo(
        f"wrote {out}: {detector} on {feature_set} ({len(summary['columns'])} features), trained on "
        f"{t['n_windows']} windows of {t['n_recordings']} recordings "
        f"({t['n_cracked_windows']} cracked, {t['n_healthy_windows']} healthy)"
    )


@detect_app.command("apply")
@user_errors
def detect_apply(
    model: Annotated[Path, typer.Argument(help="A model file from `gearcm detect train`.")],
    features_table: FeaturesArg,
    as_json: Annotated[bool, typer.Option("--json", help="Print the verdicts as JSON.")] = False,
) -> None:
    """Verdict per recording of FEATURES, with the features that drove it."""
    from rich.console import Console
    from rich.table import Table

    from .detect_stage import apply_model
    from .report import json_safe

    verdicts = apply_model(model, features_table)
    if as_json:
        rows = json_safe(verdicts.to_dict("records"))
        typer.echo(json.dumps(rows, indent=2, sort_keys=True))
        return
    table = Table(title=f"{features_table} with {model}")
    columns = ["recording", "verdict", "flagged", "score", "drivers"]
    if "label.health" in verdicts.columns:
        columns.insert(1, "label")
    for column in columns:
        table.add_column(column, overflow="fold", no_wrap=column in ("verdict", "flagged"))
    for r in verdicts.to_dict("records"):
        color = "red" if r["verdict"] == "cracked" else "green"
        cells = [r["recording_id"], f"[{color}]{r['verdict']}[/]", f"{r['flagged_fraction']:.0%} of {r['n_windows']}",
                 f"{r['score']:+.3g}", r["drivers"]]
        if "label.health" in verdicts.columns:
            cells.insert(1, str(r["label.health"]))
        table.add_row(*cells)
    Console().print(table)


@detect_app.command("evaluate")
@user_errors
def detect_evaluate(
    features_table: FeaturesArg,
    config: Annotated[Path, typer.Option("--config", "-c", help="Run config whose [detect] table to use.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Directory for report.json, report.md, report.html.")],
    dataset: Annotated[
        Optional[Path], typer.Option("--dataset", help="The MCAP dataset, for the signal figures.")
    ] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="Parallel (feature set, detector) tasks.")] = 1,
) -> None:
    """Evaluate detectors x feature sets x protocols and write the reports."""
    from .detect_stage import read_table, evaluate_features, load_detect_section
    from .report import summarise, write_report

    section = load_detect_section(config)
    if dataset is not None and not dataset.is_dir():
        raise DataError(f"{dataset}: --dataset is not a directory")
    frame, provenance = read_table(features_table)
    started = time.perf_counter()
    result = evaluate_features(features_table, section, frame=frame, n_jobs=jobs)
    target = write_report(out, result, frame, provenance, dataset_dir=dataset,
                          components_dir=features_table.parent / "components")
    _print_verdict_table(summarise(result), f"{time.perf_counter() - started:.1f} s")
    typer.echo(f"wrote {target} (and report.json, report.md in {out})")


def _print_verdict_table(summary: dict, note: str) -> None:
    """The best (detector, feature set) per protocol, and the best of each family."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"AUC of the best pair per protocol ({note})")
    for column in ("protocol", "detector", "feature set", "AUC", "95 % CI"):
        table.add_column(column)
    best = summary["best"]
    if best is not None:
        for protocol, numbers in summary["protocols"].items():
            if numbers is None:
                continue
            ci = "n/a" if numbers["ci_low"] is None else f"{numbers['ci_low']:.2f}-{numbers['ci_high']:.2f}"
            auc = "n/a" if numbers["auc"] is None else f"{numbers['auc']:.2f}"
            table.add_row(protocol, best["detector"], best["feature_set"], auc, ci)
    Console().print(table)


# --------------------------------------------------------------------------- run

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
    from .build import run_pipeline
    from .executors import ExecutorSpec

    console = _stderr_console()

    @contextlib.contextmanager
    def progress(stage: str):
        with _progress_bar(stage, console) as (bar, callback):
            yield callback

    spec = ExecutorSpec(kind=executor, workers=jobs, address=address)  # type: ignore[arg-type]
    return run_pipeline(config, out, overrides=overrides or (), force=force or (), executor=spec, wait=wait,
                        log=lambda line: console.print(line, markup=False, highlight=False, soft_wrap=True),
                        progress=progress)


def _record_history(history, config: Path, overrides, outcome, report: dict) -> int:
    """Append the run's pooled metrics (its report.json document) to the history; the run id."""
    import pandas as pd

    from .config import resolved, section_hash
    from .history import RunProvenance, append_evaluation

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
    _stderr_console().print(f"history: run {run_id} appended to {history.display}", markup=False, highlight=False, soft_wrap=True)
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
    from .history import open_history

    started = time.perf_counter()
    with contextlib.ExitStack() as stack:
        history = stack.enter_context(open_history(db)) if db else None  # a bad --db fails first
        outcome = _run_with_log(config, out, overrides, force, executor, address, jobs, wait)
        report = json.loads((outcome.out / "report" / "report.json").read_text())
        ran = [s.name for s in outcome.stages if s.ran]
        if "evaluate" in ran:  # a new evaluation joins the history (embedded default: SQLite)
            history = history or stack.enter_context(open_history(outcome.out / "history.sqlite"))
            _record_history(history, config, overrides, outcome, report)
    _print_verdict_table(report["summary"], f"{time.perf_counter() - started:.1f} s; "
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
    from .history import check_regressions, open_history

    with open_history(db) as history:  # a bad --db fails before the run, not after it
        outcome = _run_with_log(config, out, overrides, None, executor, address, jobs, wait)
        report = json.loads((outcome.out / "report" / "report.json").read_text())
        run_id = _record_history(history, config, overrides, outcome, report)
        _print_verdict_table(report["summary"], f"history run {run_id}")
        if fail_on_regression is not None:
            check_regressions(history, run_id, fail_on_regression)
            _stderr_console().print(f"no metric fell by more than {fail_on_regression:g} against the previous run",
                                    markup=False, highlight=False, soft_wrap=True)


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
    from .config import load_config
    from .dynamics_stage import SUMMARY, run_dynamics

    cfg, _ = load_config(config)
    started = time.perf_counter()
    with _progress_bar("dynamics", _stderr_console()) as (_, progress):
        summary = run_dynamics(cfg, out, progress=progress)
    for row in summary["regimes"]:
        lam = row["lyapunov_per_mesh_period"]
        typer.echo(f"{row['speed_rpm']:>8.0f} r/min  {row['regime']:<15} "
                   f"lambda T_mesh = {lam if lam is None else f'{lam:+.4f}'}  impacts {row['total_impacts']}")
    typer.echo(f"wrote {out / SUMMARY} and {len(summary['figures'])} figures ({time.perf_counter() - started:.1f} s)")


app.command("history")(user_errors(history_command))
app.command("import")(user_errors(import_command))


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except BrokenPipeError:  # e.g. `gearcm config show x | head`
        sys.stderr.close()
        sys.exit(1)


if __name__ == "__main__":
    main()
