"""The ``gearcm`` command line."""

from __future__ import annotations

import contextlib
import functools
import sys
from pathlib import Path
from typing import Annotated

import typer

from gearcm import __version__
from gearcm.pipelines.errors import DataError, GearcmError

app = typer.Typer(
    name="gearcm",
    no_args_is_help=True,
    rich_markup_mode=None,  # help texts are plain: "[detect]" names a config table, not markup
    help="Gearbox condition monitoring: simulate gear vibration, extract features, detect damage.",
    pretty_exceptions_enable=False,
)

_state = {"debug": False}


def stderr_console():
    # Created lazily so that test runners that swap sys.stderr see the output.
    from rich.console import Console

    return Console(stderr=True, highlight=False)


def _fail(message: str, code: int) -> None:
    from rich.markup import escape  # a message may hold "[features]": text, not a style

    stderr_console().print(f"[bold red]error:[/] {escape(message)}", markup=True, soft_wrap=True)
    raise typer.Exit(code)


def user_errors(command):
    """Turn a GearcmError into one message and its exit code (and an unforeseen OSError into
    one naming the file)."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except GearcmError as error:
            if _state["debug"]:
                raise
            _fail(str(error), error.exit_code)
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
SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set", help="Override a config value: section.key=value (repeatable), e.g. simulate.revolutions=20."
    ),
]


@contextlib.contextmanager
def progress_bar(stage: str, console):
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


def print_verdict_table(summary: dict, note: str) -> None:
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


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except BrokenPipeError:  # e.g. `gearcm config show x | head`
        sys.stderr.close()
        sys.exit(1)


if __name__ == "__main__":
    main()
