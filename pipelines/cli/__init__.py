"""The ``gearcm`` command line: thin commands over the library.

:mod:`.app` holds the Typer application and the error handling every command shares;
each module of :data:`COMMAND_MODULES` adds the commands of one concept to it, in the
order ``gearcm --help`` lists them.
"""

import importlib

from gearcm.pipelines.cli.app import app, main

COMMAND_MODULES = ("stages", "config", "detect", "run", "dynamics", "history", "importing")
for _module in COMMAND_MODULES:
    importlib.import_module(f"{__name__}.{_module}")

__all__ = ["COMMAND_MODULES", "app", "main"]
