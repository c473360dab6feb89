"""The one error hierarchy of gearcm: errors that reach the user as one clear message and an
exit code, never a traceback.

::

    GearcmError                      exit 1 (data), 2 (usage, config) or 3 (regression)
    +-- ConfigError                  a config file or value; .field is the dotted field
    +-- DataError                    a dataset, recording or input file; .path names it
    |   +-- DatasetFileError         a gearcm dataset file (MCAP, manifest): .path, .reason
    |   +-- TorqueFileError          a torque series file (OpenFAST .out, CSV)
    |   +-- BatchFailures            items of a --keep-going batch that failed
    +-- RegressionError              exit 3: metrics of a history run regressed against the
                                     previous run (gearcm.pipelines.history); .regressions

The CLI turns any of them into ``error: <message>`` and ``exit_code``; library callers
catch :class:`GearcmError` or one of its kinds. Every one of them pickles with its message
and attributes, so an error raised in a worker process (a local pool or Dask) reaches the
caller as it was raised.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

__all__ = [
    "BatchFailures",
    "ConfigError",
    "DataError",
    "DatasetFileError",
    "GearcmError",
    "RegressionError",
    "TorqueFileError",
]


class GearcmError(Exception):
    """A failure the user can act on. ``exit_code`` 1: bad data; 2: bad usage or config;
    3: a regression.

    ``path`` and ``field``, when known, name the file and the (dotted) config field or
    option that the message is about, for callers that act on them rather than print."""

    exit_code = 1

    def __init__(self, message: str, *, path: str | os.PathLike | None = None, field: str | None = None):
        super().__init__(message)
        self.path = None if path is None else os.fspath(path)
        self.field = field

    def __reduce__(self):
        # Exceptions pickle as cls(*args), which the subclasses' own signatures do not take.
        return (_rebuild, (type(self), self.args, self.__dict__))


def _rebuild(cls: type[GearcmError], args: tuple, state: dict) -> GearcmError:
    error = cls.__new__(cls)
    Exception.__init__(error, *args)
    error.__dict__.update(state)
    return error


class ConfigError(GearcmError):
    """An invalid config file or value; the message names the file and the field."""

    exit_code = 2


class DataError(GearcmError):
    """A dataset, recording or input file that cannot be used; the message names the file."""

    exit_code = 1


class DatasetFileError(DataError):
    """A dataset file is missing, unreadable, corrupt or not what was expected.

    ``str(err)`` is ``"<path>: <reason>"``; ``err.path`` and ``err.reason`` hold the parts.
    """

    def __init__(self, path: str | os.PathLike, reason: str):
        self.reason = reason
        super().__init__(f"{os.fspath(path)}: {reason}", path=path)


class TorqueFileError(DataError):
    """A torque file is missing, malformed, or lacks the requested data."""


class BatchFailures(DataError):
    """Items of a batch that failed under ``--keep-going``, after the others were done.

    ``failures`` is a list of (item, message); the message is the summary a user reads."""

    def __init__(
        self,
        source: object,
        failures: list[tuple[object, str]],
        total: int,
        done_note: str,
        action: str = "failed",
    ):
        self.failures = failures
        head = f"{source}: {len(failures)} of {total} recordings {action} ({done_note})"
        super().__init__(head + ":\n" + "\n".join(f"  - {message}" for _item, message in failures))


class RegressionError(GearcmError):
    """Metrics of a run fell by more than the allowed delta against the previous run of
    the same key (:func:`gearcm.pipelines.history.check_regressions`); ``regressions``
    holds them (:class:`gearcm.pipelines.history.Regression`). Exit code 3.

    The run is recorded before the check, so the message is an alarm, not a failure to
    store."""

    exit_code = 3

    def __init__(self, message: str, found: Sequence[object]):
        super().__init__(message)
        self.regressions = list(found)
