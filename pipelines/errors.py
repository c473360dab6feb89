"""Errors that reach the user as one clear message and an exit code, never a traceback."""

from __future__ import annotations


class GearcmError(Exception):
    """A failure the user can act on. ``exit_code`` 1: bad data; 2: bad usage or config."""

    exit_code = 1


class ConfigError(GearcmError):
    """An invalid config file or value; the message names the file and the field."""

    exit_code = 2


class DataError(GearcmError):
    """A dataset, recording or input file that cannot be used; the message names the file."""

    exit_code = 1


class BatchFailures(DataError):
    """Items of a batch that failed under ``--keep-going``, after the others were done.

    ``failures`` is a list of (item, message); the message is the summary a user reads."""

    def __init__(self, source: object, failures: list[tuple[object, str]], total: int, done_note: str,
                 action: str = "failed"):
        self.failures = failures
        head = f"{source}: {len(failures)} of {total} recordings {action} ({done_note})"
        super().__init__(head + ":\n" + "\n".join(f"  - {message}" for _item, message in failures))
