"""What every part of pipelines shares: atomic writes, content hashes, JSON cleaning, the clock.

Writes are atomic (a temporary file in the destination directory, fsync, ``os.replace``,
fsync of the directory), so an interrupted run never leaves a half-written file behind.
Hashes are SHA-256: of a file's bytes (:func:`sha256_file`), or of the canonical JSON of
resolved config values (:func:`section_hash`), the cache keys of the stages.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

import numpy as np

from gearcm.pipelines.errors import DatasetFileError

PathLike = str | os.PathLike

__all__ = [
    "atomic_output",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "json_safe",
    "section_hash",
    "sha256_file",
    "utc_now",
]


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return  # e.g. Windows: directories cannot be opened
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_output(path: PathLike) -> Iterator[IO[bytes]]:
    """Yield a binary file that replaces ``path`` atomically on clean exit.

    The temporary file lives in the destination directory (so ``os.replace``
    is atomic), is fsync'ed before the rename, and the directory is fsync'ed
    after it.  On any exception the temporary file is removed and ``path`` is
    left untouched.  A destination that cannot be created (no such directory,
    permissions) raises :class:`DatasetFileError` naming ``path``.
    """
    dest = Path(path)
    directory = dest.parent if str(dest.parent) else Path(".")
    while True:
        tmp = directory / f".{dest.name}.{secrets.token_hex(6)}.tmp"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
            break
        except FileExistsError:
            continue
        except OSError as exc:  # no such directory, not a directory, read-only, permissions
            reason = exc.strerror or type(exc).__name__
            raise DatasetFileError(dest, f"cannot write the file: {reason} (in directory {directory})") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, dest)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(directory)


def atomic_write_bytes(path: PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file, fsync, os.replace, fsync dir)."""
    with atomic_output(path) as fh:
        fh.write(data)


def atomic_write_text(path: PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically; no newline translation."""
    atomic_write_bytes(path, text.encode(encoding))


def atomic_write_json(path: PathLike, obj: Any, *, allow_nan: bool = False) -> None:
    """Write ``obj`` as JSON (sorted keys, indent 2, trailing newline) atomically.

    NaN/Infinity are rejected unless ``allow_nan`` (they are not valid JSON).
    """
    text = json.dumps(obj, sort_keys=True, indent=2, ensure_ascii=False, allow_nan=allow_nan)
    atomic_write_text(path, text + "\n")


def sha256_file(path: PathLike) -> str:
    """SHA-256 hex digest of the file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def section_hash(values: dict) -> str:
    """SHA-256 of the canonical JSON of a resolved config, or of one section of it."""
    text = json.dumps(values, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def json_safe(value):
    """JSON-ready copy: NaN/inf -> None, numpy scalars and arrays -> Python values."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return [json_safe(v) for v in value.tolist()]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if value is None:
        return None
    try:
        import pandas as pd

        if pd.isna(value):
            return None
    except (TypeError, ValueError):
        pass
    return value if isinstance(value, str) else str(value)


def utc_now() -> str:
    """The current UTC time, ISO 8601 to the second: "2026-05-09T07:35:25+00:00"."""
    return datetime.now(UTC).isoformat(timespec="seconds")
