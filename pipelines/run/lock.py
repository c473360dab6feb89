"""The run directory's lock: ``gearcm.lock`` (what each stage was built from) and the
advisory lock that lets one run at a time own the directory.

``gearcm.lock`` (format :data:`LOCK_FORMAT`) records, per stage, its key (the SHA-256 of
its config sections, its upstream artifacts and the package version, :func:`stage_key`),
those sections and inputs, the SHA-256 of every output and when it completed. It is
rewritten atomically after every completed stage, so an interrupted run resumes from the
last completed one.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from gearcm import __version__
from gearcm.pipelines.common import section_hash, sha256_file, utc_now
from gearcm.pipelines.errors import DataError

__all__ = [
    "LOCK_FILE",
    "LOCK_FORMAT",
    "RUN_LOCK",
    "changed_fields",
    "check_run_directory",
    "outputs_problem",
    "read_lock",
    "remove_interrupted_writes",
    "remove_stale",
    "run_directory_lock",
    "stage_key",
]

LOCK_FILE = "gearcm.lock"
RUN_LOCK = ".gearcm.run.lock"
LOCK_FORMAT = "gearcm-lock/1"


def stage_key(stage: str, sections: dict, inputs: dict[str, str]) -> str:
    """The cache key of a stage: its sections, its upstream artifacts, the package version."""
    return section_hash({"stage": stage, "sections": sections, "inputs": inputs, "version": __version__})


def _flatten(values: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(values, dict):
        out: dict[str, Any] = {}
        for key, value in values.items():
            out.update(_flatten(value, f"{prefix}.{key}" if prefix else str(key)))
        return out
    return {prefix: values}


def _short(value: Any) -> str:
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= 40 else text[:37] + "..."


def changed_fields(before: dict, after: dict) -> list[str]:
    """``a.b: old -> new`` for every leaf that differs between two section mappings; for
    lists of names, the items added (+) and removed (-)."""
    old, new = _flatten(before), _flatten(after)
    lines = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key, "<unset>"), new.get(key, "<unset>")
        if a == b:
            continue
        if isinstance(a, list) and isinstance(b, list) and all(isinstance(x, str) for x in a + b) and set(a) != set(b):
            delta = [f"+{x}" for x in b if x not in a] + [f"-{x}" for x in a if x not in b]
            lines.append(f"{key}: {' '.join(delta)}")
        else:
            lines.append(f"{key}: {_short(a)} -> {_short(b)}")
    return lines


def outputs_problem(out: Path, recorded: dict[str, str]) -> str | None:
    """Why the recorded outputs cannot be trusted any more, or None."""
    for rel, sha in recorded.items():
        path = out / rel
        if not path.is_file():
            return f"output missing: {rel}"
        if sha256_file(path) != sha:
            return f"output modified since it was built: {rel}"
    return None


def read_lock(out: Path) -> dict:
    """The run directory's lock document ({} when there is none yet)."""
    path = Path(out) / LOCK_FILE
    if not path.exists():
        return {}
    try:
        lock = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise DataError(f"{path}: not a readable gearcm lock file ({error}); remove it to rebuild") from None
    if not isinstance(lock, dict) or lock.get("format") != LOCK_FORMAT:
        raise DataError(f"{path}: not a gearcm lock file (format {LOCK_FORMAT} expected); remove it to rebuild")
    return lock


@contextlib.contextmanager
def run_directory_lock(out: Path, *, wait: bool = False) -> Iterator[None]:
    """Hold ``OUT/.gearcm.run.lock`` (flock) for the run; the second run waits or stops."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / RUN_LOCK
    fh = open(path, "a+")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            raise DataError(
                f"{out}: another gearcm run is using this directory ({holder}); wait for it to finish, "
                "pass --wait, or choose another --out"
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} since {utc_now()}\n")
        fh.flush()
        yield
    finally:
        fh.close()  # closing releases the lock


def check_run_directory(out: Path, lock: dict) -> None:
    if lock or not out.exists():
        return
    other = [p.name for p in out.iterdir() if p.name != RUN_LOCK]
    if other:
        raise DataError(
            f"{out}: exists and is not a gearcm run directory (no {LOCK_FILE}; holds {', '.join(sorted(other)[:3])}"
            f"{', ...' if len(other) > 3 else ''}); choose another --out"
        )


def remove_stale(out: Path, before: dict[str, str], after: dict[str, str]) -> None:
    """Delete files an earlier build of the stage made that the new build did not."""
    for rel in set(before) - set(after):
        with contextlib.suppress(FileNotFoundError):
            (out / rel).unlink()


def remove_interrupted_writes(directory: Path) -> None:
    """Temp files of atomic writes that a killed run left behind (``.name.<hex>.tmp``);
    never trusted, never listed, safe to delete while the run lock is held."""
    if directory.is_dir():
        for path in directory.rglob(".*.tmp"):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
