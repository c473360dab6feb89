"""``gearcm history``: the runs of a history database, a metric's trend and its plot.

A thin command over :mod:`gearcm.pipelines.history`: it reads the runs and the trend,
prints them (a Rich table on a terminal, plain text otherwise) and writes the plot.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from gearcm.pipelines.cli.app import app, user_errors
from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.history import (
    LOWER_IS_BETTER,
    history_plot,
    open_history,
    runs,
    stored_metrics,
    trend,
    trend_table,
)

__all__ = ["history_command"]


def _cell(value: float) -> str:
    return "-" if value != value else f"{value:.3f}"


def _print_trend(table, runs_table, metric: str) -> None:
    """The runs and the trend table on stdout: a Rich table on a terminal, plain aligned
    text otherwise (cron, pipes)."""
    from rich.console import Console

    console = Console()
    run_lines = [
        f"#{r['run_id']}  {r['timestamp']}  {r['config_name']}  dataset {str(r['dataset_hash'])[:12]}  "
        f"gearcm {r['code_version']}" + (f"  commit {str(r['git_commit'])[:10]}" if r["git_commit"] else "")
        for r in runs_table.to_dict("records")
    ]
    shown = table.copy()
    value_columns = [c for c in shown.columns if c.startswith("#") or c == "change"]
    for column in value_columns:
        shown[column] = [(f"{v:+.3f}" if v == v else "-") if column == "change" else _cell(v) for v in shown[column]]
    shown = shown.rename(columns={"config_name": "config", "feature_set": "feature set"})
    if not console.is_terminal:
        typer.echo("runs:\n" + "\n".join(f"  {line}" for line in run_lines))
        typer.echo(f"{metric} per run:")
        typer.echo(shown.to_string(index=False))
        return
    from rich.table import Table

    console.print("runs:\n" + "\n".join(f"  {line}" for line in run_lines), highlight=False, markup=False)
    rich_table = Table(title=f"{metric} per run")
    for column in shown.columns:
        rich_table.add_column(str(column), justify="right" if column in value_columns else "left")
    worse = -1.0 if metric not in LOWER_IS_BETTER else 1.0
    for raw, row in zip(table["change"], shown.itertuples(index=False), strict=True):
        cells = [str(c) for c in row]
        if raw == raw and raw != 0:
            cells[-1] = f"[{'red' if raw * worse > 0 else 'green'}]{cells[-1]}[/]"
        rich_table.add_row(*cells)
    console.print(rich_table)


def history_command(
    db: Annotated[
        str,
        typer.Option(
            "--db", help="History database: a SQLite file, or a SQLAlchemy URL (postgresql+psycopg://USER@HOST/DBNAME)."
        ),
    ],
    metric: Annotated[
        str, typer.Option("--metric", "-m", help="Metric to follow, e.g. roc_auc, f1, tpr_at_far_5pct.")
    ] = "roc_auc",
    last: Annotated[int, typer.Option("--last", "-n", min=1, help="Runs of each config to show.")] = 10,
    plot: Annotated[
        Path | None, typer.Option("--plot", help="PNG to write (default: history-METRIC.png in the current directory).")
    ] = None,
    no_plot: Annotated[bool, typer.Option("--no-plot", help="Print the table only.")] = False,
    config_name: Annotated[
        str | None, typer.Option("--config-name", help="Only runs of this config (its run.name).")
    ] = None,
    detector: Annotated[str | None, typer.Option("--detector", help="Only this detector.")] = None,
    feature_set: Annotated[str | None, typer.Option("--feature-set", help="Only this feature set.")] = None,
    protocol: Annotated[str | None, typer.Option("--protocol", help="Only this protocol.")] = None,
) -> None:
    """Print the trend of a metric over the last runs in the history database and plot it."""
    with open_history(db, create=False) as history:
        chosen = runs(history, config_name=config_name, last=last)
        if chosen.empty:
            typer.echo(f"{db}: no runs" + (f" of config {config_name!r}" if config_name else ""), err=True)
            return
        data = trend(history, metric, detector=detector, feature_set=feature_set, protocol=protocol, chosen=chosen)
        if data.empty:
            available = stored_metrics(history)
            if metric not in available:
                raise ConfigError(f"--metric {metric!r}: not in the history; stored metrics: {', '.join(available)}")
            raise DataError(
                f"--db {history.display}: no {metric} rows match the --detector/--feature-set/--protocol filters"
            )
    _print_trend(trend_table(data), chosen[chosen["run_id"].isin(data["run_id"])], metric)
    if not no_plot:
        target = history_plot(data, plot if plot is not None else Path(f"history-{metric}.png"))
        typer.echo(f"wrote {target}", err=True)


app.command("history")(user_errors(history_command))
