"""The history database of scheduled evaluations: its schema, opening it, appending runs
and reading them back.

``gearcm evaluate CONFIG --db DB`` appends one *run* per evaluation: a row of provenance
and one row per (detector, feature set, protocol, metric) of the pooled metrics (fold
"all" of :class:`detect.evaluation.EvaluationResult` ``.metrics``). DB is a file path
(SQLite, the embedded default, created with its parent directories) or a SQLAlchemy URL:
``sqlite:///PATH`` or ``postgresql+psycopg://user@host/dbname`` (``postgresql://`` is
taken as ``postgresql+psycopg://``) for a database a team shares.

Schema (SQLAlchemy Core, version :data:`SCHEMA_VERSION`; docs/history.md)::

    gearcm_schema(version, created_at)                     -- one row: a gearcm history
    gearcm_runs(run_id, timestamp, config_name, config_hash, dataset_hash, features_hash,
                code_version, git_commit, host, n_metrics, details)
    gearcm_metrics(run_id, detector, feature_set, protocol, metric,
                   value, ci_low, ci_high, n_test_windows, n_test_groups, reason)

``run_id`` increases with every append: it orders the runs (timestamps of concurrent runs
can tie). Metrics are stored long, one row per metric, so new metrics need no migration;
NaN is stored as NULL. ``details`` is a JSON object of further provenance.

Transactions: :func:`append_evaluation` writes a run and all its metric rows in one
transaction -- all rows or none. SQLite runs in WAL mode with a busy timeout and takes the
write lock at ``BEGIN IMMEDIATE``; PostgreSQL uses an ordinary transaction. A transaction
that fails on a lock (SQLite "database is locked") or a serialization failure / deadlock
(PostgreSQL) is retried from the start, with backoff. Schema creation on an empty
database runs in one transaction too (under an advisory lock on PostgreSQL), so
concurrent first runs are safe.

A metric's trend over the runs, its plot and the regression checks are in
:mod:`gearcm.pipelines.history.trends`; the ``gearcm history`` command is
:mod:`gearcm.pipelines.cli.history`.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import random
import socket
import subprocess
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from gearcm import __version__
from gearcm.pipelines.common import json_safe, utc_now
from gearcm.pipelines.errors import ConfigError, DataError

__all__ = [
    "SCHEMA_VERSION",
    "KEY",
    "History",
    "RunProvenance",
    "open_history",
    "metric_rows",
    "append_evaluation",
    "runs",
    "previous_run",
    "source_commit",
]

log = logging.getLogger("gearcm.history")

SCHEMA_VERSION = 1
POOLED_FOLD = "all"
#: The columns that identify a metric row within a run.
KEY = ("detector", "feature_set", "protocol", "metric")
SQLITE_BUSY_TIMEOUT_S = 30.0
WRITE_ATTEMPTS = 6
_WRITE = "gearcm_history_write"  # execution option: this transaction writes (BEGIN IMMEDIATE)
_PG_SCHEMA_LOCK = 0x6765_6172_636D  # pg_advisory_xact_lock key of schema creation ("gearcm")
_PG_RETRYABLE = {"40001", "40P01"}  # serialization_failure, deadlock_detected


# --------------------------------------------------------------------------- schema


class _Tables(NamedTuple):
    metadata: Any
    schema: Any
    runs: Any
    metrics: Any


@functools.cache
def _tables() -> _Tables:
    """The schema (built on first use, so that importing this module stays cheap)."""
    from sqlalchemy import Column, Float, ForeignKey, Index, Integer, MetaData, PrimaryKeyConstraint, Table, Text

    metadata = MetaData()
    schema = Table(
        "gearcm_schema",
        metadata,
        Column("version", Integer, primary_key=True, autoincrement=False),
        Column("created_at", Text, nullable=False),
    )
    runs_table = Table(
        "gearcm_runs",
        metadata,
        Column("run_id", Integer, primary_key=True, autoincrement=True),
        Column("timestamp", Text, nullable=False),
        Column("config_name", Text, nullable=False),
        Column("config_hash", Text, nullable=False),
        Column("dataset_hash", Text, nullable=False),
        Column("features_hash", Text, nullable=False),
        Column("code_version", Text, nullable=False),
        Column("git_commit", Text),
        Column("host", Text, nullable=False),
        Column("n_metrics", Integer, nullable=False),
        Column("details", Text, nullable=False),
        Index("gearcm_runs_by_config", "config_name", "run_id"),
        sqlite_autoincrement=True,  # never reuse a run_id
    )
    metrics = Table(
        "gearcm_metrics",
        metadata,
        Column("run_id", Integer, ForeignKey("gearcm_runs.run_id", ondelete="CASCADE"), nullable=False),
        Column("detector", Text, nullable=False),
        Column("feature_set", Text, nullable=False),
        Column("protocol", Text, nullable=False),
        Column("metric", Text, nullable=False),
        Column("value", Float),
        Column("ci_low", Float),
        Column("ci_high", Float),
        Column("n_test_windows", Integer),
        Column("n_test_groups", Integer),
        Column("reason", Text),
        PrimaryKeyConstraint("run_id", *KEY),
        Index("gearcm_metrics_by_key", "metric", "detector", "feature_set", "protocol", "run_id"),
    )
    return _Tables(metadata, schema, runs_table, metrics)


# --------------------------------------------------------------------------- opening


@dataclass
class History:
    """An open history database (:func:`open_history`). Close it, or use it as a context
    manager.

    Attributes
    ----------
    engine : sqlalchemy.engine.Engine
        The engine of the database.
    display : str
        The --db value, password hidden: error messages name the database by it.
    dialect : str
        ``"sqlite"`` or ``"postgresql"``.
    """

    engine: Any
    display: str
    dialect: str

    def close(self) -> None:
        """Release the database connections."""
        self.engine.dispose()

    def __enter__(self) -> History:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _url(db: str | os.PathLike) -> tuple[Any, str, Path | None]:
    """(SQLAlchemy URL, display string, SQLite file or None) of a --db value."""
    from sqlalchemy.engine import URL, make_url
    from sqlalchemy.exc import ArgumentError

    text = os.fspath(db)
    if not text.strip():
        raise ConfigError("--db: empty; give a file path or a SQLAlchemy URL")
    if "://" not in text:
        path = Path(text).expanduser().absolute()
        return URL.create("sqlite+pysqlite", database=str(path)), text, path
    try:
        url = make_url(text)
    except ArgumentError as error:
        raise ConfigError(f"--db {text!r}: not a valid database URL ({error})") from None
    shown = text if url.password is None else url.render_as_string(hide_password=True)
    backend = url.get_backend_name()
    if backend == "sqlite":
        if url.database in (None, "", ":memory:") or url.database.startswith("file::memory:"):
            raise ConfigError(f"--db {shown}: an in-memory SQLite database cannot keep a history; give a file")
        return url, shown, Path(url.database).expanduser().absolute()
    if backend == "postgresql":
        if url.drivername == "postgresql":
            url = url.set(drivername="postgresql+psycopg")
        return url, shown, None
    raise ConfigError(
        f"--db {shown}: unsupported database {backend!r}; give a file path, sqlite:///PATH "
        "or postgresql+psycopg://USER@HOST/DBNAME"
    )


def _sqlite_file(path: Path, shown: str, create: bool) -> None:
    if path.is_dir():
        raise DataError(f"--db {shown}: {path} is a directory, not a history database file")
    if path.exists():
        return
    if not create:
        raise DataError(f"--db {shown}: no history database at {path} (gearcm evaluate --db creates it)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise DataError(f"--db {shown}: cannot create the directory {path.parent} ({error.strerror})") from None


def _sqlite_transactions(engine) -> None:
    """Let SQLAlchemy, not the sqlite3 module, begin transactions: BEGIN IMMEDIATE (the
    write lock up front, waiting up to the busy timeout) for writes, BEGIN otherwise."""
    from sqlalchemy import event

    @event.listens_for(engine, "connect")
    def _connect(dbapi_connection, _record):
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute(f"PRAGMA busy_timeout = {int(SQLITE_BUSY_TIMEOUT_S * 1000)}")
        cursor.execute("PRAGMA foreign_keys = ON")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _begin(connection):
        mode = "IMMEDIATE" if connection.get_execution_options().get(_WRITE) else "DEFERRED"
        connection.exec_driver_sql(f"BEGIN {mode}")


def _engine(url, shown: str):
    from sqlalchemy import create_engine
    from sqlalchemy.exc import NoSuchModuleError

    sqlite = url.get_backend_name() == "sqlite"
    options: dict[str, Any] = {
        "connect_args": {"timeout": SQLITE_BUSY_TIMEOUT_S} if sqlite else {"connect_timeout": 10}
    }
    try:
        engine = create_engine(url, **options)
    except (NoSuchModuleError, ImportError) as error:
        hint = " (pip install 'gearcm[postgres]' for psycopg)" if not sqlite else ""
        raise ConfigError(f"--db {shown}: the database driver is not available: {error}{hint}") from None
    if sqlite:
        _sqlite_transactions(engine)
    return engine


def _retryable(error) -> bool:
    from sqlalchemy.exc import OperationalError

    sqlstate = getattr(error.orig, "sqlstate", None)
    if sqlstate in _PG_RETRYABLE:
        return True
    text = str(error.orig).lower()
    return isinstance(error, OperationalError) and ("database is locked" in text or "database is busy" in text)


def _database_error(history: History, error) -> DataError:
    reason = str(getattr(error, "orig", error)).strip().splitlines()
    return DataError(f"--db {history.display}: database error: {reason[0] if reason else type(error).__name__}")


def _transaction(history: History, work: Callable[[Any], Any], *, write: bool) -> Any:
    """``work(connection)`` in one transaction, committed when it returns, rolled back when
    it raises; retried from the start on lock / serialization errors (module docstring).
    Database errors become DataError naming --db."""
    from sqlalchemy.exc import DBAPIError

    for attempt in range(1, WRITE_ATTEMPTS + 1):
        try:
            with history.engine.connect() as connection:
                connection.execution_options(**{_WRITE: write})
                with connection.begin():
                    return work(connection)
        except DBAPIError as error:
            if attempt == WRITE_ATTEMPTS or not _retryable(error):
                raise _database_error(history, error) from error
            pause = min(2.0, 0.05 * 2**attempt) * (0.5 + random.random())
            log.warning(
                "%s: %s; retrying in %.2f s (attempt %d of %d)",
                history.display,
                str(error.orig).strip(),
                pause,
                attempt + 1,
                WRITE_ATTEMPTS,
            )
            time.sleep(pause)


def _enable_wal(history: History) -> None:
    """Put a SQLite history in WAL mode (persistent; readers then never block the writer).
    Run on the driver connection, outside any transaction: the mode cannot change in one."""
    import sqlite3

    for attempt in range(1, WRITE_ATTEMPTS + 1):
        try:
            with history.engine.connect() as connection:
                connection.connection.driver_connection.execute("PRAGMA journal_mode = WAL")
            return
        except sqlite3.OperationalError as error:
            if "locked" not in str(error) or attempt == WRITE_ATTEMPTS:
                raise DataError(f"--db {history.display}: cannot switch the database to WAL mode ({error})") from None
            time.sleep(0.05 * 2**attempt)
        except sqlite3.DatabaseError as error:
            raise DataError(f"--db {history.display}: not a SQLite database ({error})") from None


def _prepare_schema(history: History, create: bool) -> None:
    """Check that the database is a gearcm history of this schema version; create the
    schema in an empty database when ``create``."""
    from sqlalchemy import insert, inspect, select, text

    t = _tables()
    ours = {table.name for table in t.metadata.sorted_tables}

    def work(connection):
        if history.dialect == "postgresql" and create:
            connection.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": _PG_SCHEMA_LOCK})
        names = set(inspect(connection).get_table_names())
        if t.schema.name in names:
            versions = sorted(row[0] for row in connection.execute(select(t.schema.c.version)))
            if versions != [SCHEMA_VERSION]:
                raise DataError(
                    f"--db {history.display}: history schema version {versions}; this gearcm "
                    f"({__version__}) reads version {SCHEMA_VERSION}"
                )
            if not ours <= names:
                raise DataError(
                    f"--db {history.display}: damaged gearcm history: tables {sorted(ours - names)} are missing"
                )
            return
        if names:
            listing = ", ".join(sorted(names)[:8]) + (", ..." if len(names) > 8 else "")
            raise DataError(
                f"--db {history.display}: not a gearcm history (no {t.schema.name} table; it holds "
                f"{listing}); give an empty database or an existing history"
            )
        if not create:
            raise DataError(
                f"--db {history.display}: the database holds no gearcm history yet (gearcm evaluate --db creates it)"
            )
        t.metadata.create_all(connection)
        connection.execute(insert(t.schema).values(version=SCHEMA_VERSION, created_at=utc_now()))

    _transaction(history, work, write=create)


def open_history(db: str | os.PathLike, *, create: bool = True) -> History:
    """Open the history database ``db``, creating its schema when asked.

    Parameters
    ----------
    db : str or os.PathLike
        A file path (SQLite) or a SQLAlchemy URL (module docstring).
    create : bool
        Give a missing SQLite file (and its parent directories) or an empty database the
        schema; without, they are DataError.

    Returns
    -------
    History
        The open database; close it, or use it as a context manager.

    Raises
    ------
    ConfigError
        Exit 2: a bad URL, an unsupported database, a missing driver.
    DataError
        Exit 1: an unreachable server, a file that is not a SQLite database, a database
        that is not a gearcm history of this schema version.
    """
    url, shown, path = _url(db)
    if path is not None:
        _sqlite_file(path, shown, create)
    history = History(_engine(url, shown), shown, url.get_backend_name())
    try:
        if history.dialect == "sqlite" and create:
            _enable_wal(history)
        _prepare_schema(history, create)
    except BaseException:
        history.close()
        raise
    return history


# --------------------------------------------------------------------------- appending


def source_commit() -> str | None:
    """The git commit of the source tree gearcm runs from.

    Returns
    -------
    str or None
        The commit of HEAD when gearcm runs from a git checkout (an editable install);
        None otherwise.
    """
    root = Path(__file__).resolve().parents[2]  # pipelines/history/ -> the repository
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--show-toplevel", "--verify", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    lines = out.stdout.split()
    if out.returncode != 0 or len(lines) != 2 or Path(lines[0]).resolve() != root:
        return None
    return lines[1]


@dataclass(frozen=True)
class RunProvenance:
    """What a run was computed from: its row of gearcm_runs.

    Parameters
    ----------
    config_name : str
        The config's ``[run] name``; regressions compare runs of the same name.
    config_hash, dataset_hash, features_hash : str
        Hashes of the resolved config, of the dataset (its manifest) and of the features
        table / its config.
    code_version, git_commit, host, timestamp : str
        Default to this process: gearcm's version, :func:`source_commit` (may be None), the
        host name and :func:`utc_now`.
    details : Mapping
        Further JSON-able provenance (e.g. config path, n_boot, seed).

    Raises
    ------
    ValueError
        A string field other than git_commit is empty or not a string.
    """

    config_name: str
    config_hash: str
    dataset_hash: str
    features_hash: str
    code_version: str = __version__
    git_commit: str | None = field(default_factory=source_commit)
    host: str = field(default_factory=socket.gethostname)
    timestamp: str = field(default_factory=utc_now)
    details: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in (
            "config_name",
            "config_hash",
            "dataset_hash",
            "features_hash",
            "code_version",
            "host",
            "timestamp",
        ):
            value = getattr(self, name)
            if not isinstance(value, str) or not value:
                raise ValueError(f"provenance {name} must be a non-empty string, got {value!r}")

    @classmethod
    def of(cls, provenance: RunProvenance | Mapping[str, Any]) -> RunProvenance:
        """A RunProvenance from itself or from a mapping of its fields.

        Raises
        ------
        ValueError
            The mapping has a key that is not a field, or a field is invalid.
        """
        if isinstance(provenance, cls):
            return provenance
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(provenance) - known)
        if unknown:
            raise ValueError(f"provenance: unknown field(s) {unknown}; expected some of {sorted(known)}")
        return cls(**provenance)

    def row(self) -> dict[str, Any]:
        """The gearcm_runs columns (details as JSON)."""

        values = asdict(self)
        values["details"] = json.dumps(json_safe(dict(self.details)), sort_keys=True)
        return values


_METRIC_COLUMNS = ("detector", "feature_set", "protocol", "fold", "metric", "value", "ci_low", "ci_high")


def metric_rows(metrics) -> list[dict[str, Any]]:
    """The gearcm_metrics rows (without run_id) of an evaluation's metrics.

    Parameters
    ----------
    metrics : pandas.DataFrame
        ``EvaluationResult.metrics``; its pooled rows (fold "all") are stored.

    Returns
    -------
    list of dict
        One row per (detector, feature_set, protocol, metric); NaN becomes None.

    Raises
    ------
    ValueError
        Columns are missing, there is no pooled row, or a key repeats (e.g. the stacked
        tables of :func:`detect.evaluation.evaluate_by_frame`).
    """

    missing = [c for c in _METRIC_COLUMNS if c not in getattr(metrics, "columns", ())]
    if missing:
        raise ValueError(f"result_metrics: not EvaluationResult.metrics (missing columns {missing})")
    pooled = metrics[metrics["fold"] == POOLED_FOLD]
    if pooled.empty:
        raise ValueError(f"result_metrics: no pooled (fold {POOLED_FOLD!r}) rows to store")
    repeated = pooled[pooled.duplicated(list(KEY), keep=False)]
    if not repeated.empty:
        first = tuple(repeated.iloc[0][list(KEY)])
        raise ValueError(f"result_metrics: {len(repeated)} pooled rows share a {KEY} key, e.g. {first}")
    rows = []
    for record in pooled.to_dict("records"):
        clean = json_safe(record)
        row = {k: str(clean[k]) for k in KEY}
        row.update({k: clean[k] for k in ("value", "ci_low", "ci_high")})
        row.update({k: clean.get(k) for k in ("n_test_windows", "n_test_groups")})
        row["reason"] = clean.get("reason") or None
        rows.append(row)
    return rows


def append_evaluation(history: History, *, result_metrics, provenance: RunProvenance | Mapping[str, Any]) -> int:
    """Append one run: its provenance row and every pooled metric row, in one transaction
    -- all rows or none, safe under concurrent writers (module docstring).

    Parameters
    ----------
    history : History
        The open database.
    result_metrics : pandas.DataFrame
        ``EvaluationResult.metrics`` (:func:`metric_rows`).
    provenance : RunProvenance or Mapping
        What the run was computed from, or a mapping of its fields.

    Returns
    -------
    int
        The new run_id.

    Raises
    ------
    ValueError
        Invalid metrics or provenance.
    DataError
        A database error (after the retries).
    """
    from sqlalchemy import insert

    t = _tables()
    rows = metric_rows(result_metrics)
    run = {**RunProvenance.of(provenance).row(), "n_metrics": len(rows)}

    def work(connection) -> int:
        run_id = int(connection.execute(insert(t.runs).values(**run)).inserted_primary_key[0])
        connection.execute(insert(t.metrics), [{**row, "run_id": run_id} for row in rows])
        return run_id

    return _transaction(history, work, write=True)


# --------------------------------------------------------------------------- reading


def _read(history: History, statement):
    """The rows of a SELECT as a DataFrame (one read transaction)."""
    import pandas as pd

    def work(connection):
        result = connection.execute(statement)
        return pd.DataFrame(result.fetchall(), columns=list(result.keys()))

    return _transaction(history, work, write=False)


def runs(history: History, *, config_name: str | None = None, last: int | None = None):
    """The runs of the history, oldest first.

    Parameters
    ----------
    history : History
        The open database.
    config_name : str, optional
        Only the runs of this config name.
    last : int, optional
        Only the last ``last`` runs *of each config name*.

    Returns
    -------
    pandas.DataFrame
        The gearcm_runs columns, one row per run, ordered by run_id.
    """
    from sqlalchemy import select

    t = _tables()
    statement = select(t.runs).order_by(t.runs.c.run_id)
    if config_name is not None:
        statement = statement.where(t.runs.c.config_name == config_name)
    table = _read(history, statement)
    if last is not None:
        table = table.groupby("config_name", sort=False).tail(int(last)).sort_values("run_id")
    return table.reset_index(drop=True)


def _run(history: History, run_id: int) -> dict[str, Any]:
    from sqlalchemy import select

    t = _tables()
    found = _read(history, select(t.runs).where(t.runs.c.run_id == int(run_id)))
    if found.empty:
        raise DataError(f"--db {history.display}: no run {run_id}")
    return found.iloc[0].to_dict()


def previous_run(history: History, run_id: int) -> int | None:
    """The run before ``run_id`` with the same config name.

    Parameters
    ----------
    history : History
        The open database.
    run_id : int
        A run of the history.

    Returns
    -------
    int or None
        The run_id of the previous run, None for the first run of the config name.

    Raises
    ------
    DataError
        There is no run ``run_id``.
    """
    from sqlalchemy import func, select

    t = _tables()
    name = _run(history, run_id)["config_name"]
    statement = select(func.max(t.runs.c.run_id).label("previous")).where(
        t.runs.c.config_name == name, t.runs.c.run_id < int(run_id)
    )
    previous = _read(history, statement)["previous"].iloc[0]
    return None if previous is None or previous != previous else int(previous)
