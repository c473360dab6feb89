"""The history database of scheduled evaluations, and ``gearcm history``.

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

Regressions (:func:`regressions`): each key (detector, feature_set, protocol, metric) of a
run is compared with the latest earlier run *of the same config name* that has a value
for the key (the dataset may have changed in between; its hash is in both runs). A metric
regresses when it falls by more than DELTA -- rises, for ``false_alarm_rate``, where lower
is better -- or has no value any more. :func:`check_regressions` raises
:class:`RegressionError` (exit code 3) listing them.
"""

from __future__ import annotations

import functools
import io
import json
import logging
import math
import os
import random
import socket
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Any, Callable, Mapping, NamedTuple, Optional, Sequence

import typer

from gearcm import __version__
from gearcm.pipelines.common import utc_now
from gearcm.pipelines.errors import ConfigError, DataError, GearcmError

__all__ = [
    "SCHEMA_VERSION",
    "REGRESSION_EXIT_CODE",
    "LOWER_IS_BETTER",
    "History",
    "RunProvenance",
    "Regression",
    "RegressionError",
    "open_history",
    "metric_rows",
    "append_evaluation",
    "runs",
    "previous_run",
    "trend",
    "trend_table",
    "regressions",
    "check_regressions",
    "history_plot",
    "history_command",
    "source_commit",
    "stored_metrics",
    "KEY",
    "TREND_COLUMNS",
]

log = logging.getLogger("gearcm.history")

SCHEMA_VERSION = 1
REGRESSION_EXIT_CODE = 3
POOLED_FOLD = "all"
KEY = ("detector", "feature_set", "protocol", "metric")
#: Metrics where a rise, not a fall, is a regression.
LOWER_IS_BETTER = frozenset({"false_alarm_rate"})
SQLITE_BUSY_TIMEOUT_S = 30.0
WRITE_ATTEMPTS = 6
_WRITE = "gearcm_history_write"  # execution option: this transaction writes (BEGIN IMMEDIATE)
_PG_SCHEMA_LOCK = 0x6765_6172_636D  # pg_advisory_xact_lock key of schema creation ("gearcm")
_PG_RETRYABLE = {"40001", "40P01"}  # serialization_failure, deadlock_detected
_TOLERANCE = 1e-12  # a change of exactly DELTA is not a regression despite rounding


class RegressionError(GearcmError):
    """Metrics of a run fell by more than the allowed delta against the previous run of
    the same key; ``regressions`` holds them. Exit code 3."""

    exit_code = REGRESSION_EXIT_CODE

    def __init__(self, message: str, found: Sequence["Regression"]):
        super().__init__(message)
        self.regressions = list(found)


# --------------------------------------------------------------------------- schema


class _Tables(NamedTuple):
    metadata: Any
    schema: Any
    runs: Any
    metrics: Any


@functools.lru_cache(maxsize=None)
def _tables() -> _Tables:
    """The schema (built on first use, so that importing this module stays cheap)."""
    from sqlalchemy import Column, Float, ForeignKey, Index, Integer, MetaData, PrimaryKeyConstraint, Table, Text

    metadata = MetaData()
    schema = Table(
        "gearcm_schema", metadata,
        Column("version", Integer, primary_key=True, autoincrement=False),
        Column("created_at", Text, nullable=False),
    )
    runs_table = Table(
        "gearcm_runs", metadata,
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
        "gearcm_metrics", metadata,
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
    """An open history database. ``display`` is the --db value (password hidden),
    ``dialect`` "sqlite" or "postgresql". Close it (or use it as a context manager)."""

    engine: Any
    display: str
    dialect: str

    def close(self) -> None:
        """Release the database connections."""
        self.engine.dispose()

    def __enter__(self) -> "History":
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
    options: dict[str, Any] = {"connect_args": {"timeout": SQLITE_BUSY_TIMEOUT_S} if sqlite else {"connect_timeout": 10}}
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
            log.warning("%s: %s; retrying in %.2f s (attempt %d of %d)", history.display,
                        str(error.orig).strip(), pause, attempt + 1, WRITE_ATTEMPTS)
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
                raise DataError(f"--db {history.display}: history schema version {versions}; this gearcm "
                                f"({__version__}) reads version {SCHEMA_VERSION}")
            if not ours <= names:
                raise DataError(f"--db {history.display}: damaged gearcm history: tables "
                                f"{sorted(ours - names)} are missing")
            return
        if names:
            listing = ", ".join(sorted(names)[:8]) + (", ..." if len(names) > 8 else "")
            raise DataError(f"--db {history.display}: not a gearcm history (no {t.schema.name} table; it holds "
                            f"{listing}); give an empty database or an existing history")
        if not create:
            raise DataError(f"--db {history.display}: the database holds no gearcm history yet "
                            "(gearcm evaluate --db creates it)")
        t.metadata.create_all(connection)
        connection.execute(insert(t.schema).values(version=SCHEMA_VERSION, created_at=utc_now()))

    _transaction(history, work, write=create)


def open_history(db: str | os.PathLike, *, create: bool = True) -> History:
    """Open the history database ``db`` (a file path or a SQLAlchemy URL, module
    docstring). With ``create``, a missing SQLite file (and its parent directories) or an
    empty database gets the schema; without, they are DataError.

    ConfigError (exit 2): a bad URL, an unsupported database, a missing driver. DataError
    (exit 1): an unreachable server, a file that is not a SQLite database, a database that
    is not a gearcm history of this schema version.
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
    """The git commit of the source tree gearcm runs from, when it is a git checkout (an
    editable install); None otherwise."""
    root = Path(__file__).resolve().parents[2]  # pipelines/history/ -> the repository
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--show-toplevel", "--verify", "HEAD"],
            capture_output=True, text=True, timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    lines = out.stdout.split()
    if out.returncode != 0 or len(lines) != 2 or Path(lines[0]).resolve() != root:
        return None
    return lines[1]


@dataclass(frozen=True)
class RunProvenance:
    """What a run was computed from. config_name: the config's ``[run] name`` (regressions
    compare runs of the same name); config_hash, dataset_hash, features_hash: hashes of the
    resolved config, of the dataset (its manifest) and of the features table / its config.
    The rest defaults to this process: code_version (gearcm's), git_commit
    (:func:`source_commit`), host, timestamp (:func:`utc_now`). details: further
    JSON-able provenance (e.g. config path, n_boot, seed)."""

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
        for name in ("config_name", "config_hash", "dataset_hash", "features_hash", "code_version", "host", "timestamp"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value:
                raise ValueError(f"provenance {name} must be a non-empty string, got {value!r}")

    @classmethod
    def of(cls, provenance: "RunProvenance | Mapping[str, Any]") -> "RunProvenance":
        """A RunProvenance from itself or from a mapping of its fields."""
        if isinstance(provenance, cls):
            return provenance
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(provenance) - known)
        if unknown:
            raise ValueError(f"provenance: unknown field(s) {unknown}; expected some of {sorted(known)}")
        return cls(**provenance)

    def row(self) -> dict[str, Any]:
        """The gearcm_runs columns (details as JSON)."""
        from gearcm.pipelines.common import json_safe

        values = asdict(self)
        values["details"] = json.dumps(json_safe(dict(self.details)), sort_keys=True)
        return values


_METRIC_COLUMNS = ("detector", "feature_set", "protocol", "fold", "metric", "value", "ci_low", "ci_high")


def metric_rows(metrics) -> list[dict[str, Any]]:
    """The gearcm_metrics rows (without run_id) of ``EvaluationResult.metrics``: its pooled
    rows (fold "all"), one per (detector, feature_set, protocol, metric); NaN -> None.
    ValueError when columns are missing, there is no pooled row, or a key repeats (e.g.
    the stacked tables of :func:`detect.evaluation.evaluate_by_frame`)."""
    from gearcm.pipelines.common import json_safe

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
    """Append one run: the provenance row and every pooled metric row of
    ``result_metrics`` (``EvaluationResult.metrics``), in one transaction -- all rows or
    none, safe under concurrent writers (module docstring). Returns the new run_id."""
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
    """The runs (gearcm_runs columns), oldest first: all of them, or those of
    ``config_name``; with ``last``, the last ``last`` runs *of each config name*."""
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
    """The run before ``run_id`` with the same config name (None for the first one)."""
    from sqlalchemy import func, select

    t = _tables()
    name = _run(history, run_id)["config_name"]
    statement = select(func.max(t.runs.c.run_id).label("previous")).where(
        t.runs.c.config_name == name, t.runs.c.run_id < int(run_id)
    )
    previous = _read(history, statement)["previous"].iloc[0]
    return None if previous is None or previous != previous else int(previous)


TREND_COLUMNS = ["run_id", "timestamp", "config_name", "dataset_hash", "code_version", "git_commit",
                 "detector", "feature_set", "protocol", "metric", "value", "ci_low", "ci_high"]


def trend(
    history: History,
    metric: str = "roc_auc",
    *,
    config_name: str | None = None,
    last: int | None = 10,
    detector: str | None = None,
    feature_set: str | None = None,
    protocol: str | None = None,
    chosen=None,
):
    """One metric over the last ``last`` runs of each config name (or of ``config_name``),
    optionally for one detector / feature set / protocol: a DataFrame with
    :data:`TREND_COLUMNS`, ordered by config name, detector, feature set, protocol, run.
    ``chosen``: the :func:`runs` table of those runs when the caller has already read it."""
    from sqlalchemy import select

    t = _tables()
    if chosen is None:
        chosen = runs(history, config_name=config_name, last=last)
    if chosen.empty:
        import pandas as pd

        return pd.DataFrame(columns=TREND_COLUMNS)
    r, m = t.runs, t.metrics
    statement = (
        select(r.c.run_id, r.c.timestamp, r.c.config_name, r.c.dataset_hash, r.c.code_version, r.c.git_commit,
               m.c.detector, m.c.feature_set, m.c.protocol, m.c.metric, m.c.value, m.c.ci_low, m.c.ci_high)
        .join(m, m.c.run_id == r.c.run_id)
        .where(m.c.metric == metric, r.c.run_id.in_([int(i) for i in chosen["run_id"]]))
    )
    for column, value in (("detector", detector), ("feature_set", feature_set), ("protocol", protocol)):
        if value is not None:
            statement = statement.where(m.c[column] == value)
    table = _read(history, statement)
    for column in ("value", "ci_low", "ci_high"):
        table[column] = table[column].astype(float)
    order = ["config_name", "detector", "feature_set", "protocol", "run_id"]
    return table[TREND_COLUMNS].sort_values(order, kind="stable").reset_index(drop=True)


def stored_metrics(history: History) -> list[str]:
    """The metric names present in the history, sorted."""
    from sqlalchemy import select

    t = _tables()
    return sorted(_read(history, select(t.metrics.c.metric).distinct())["metric"])


def _last_change(values) -> float:
    """The last value minus the one before it (NaN values skipped; NaN without two)."""
    known = [v for v in values if v == v]
    return known[-1] - known[-2] if len(known) >= 2 else math.nan


def trend_table(trend_df):
    """The trend as a wide table: one row per (config_name, detector, feature_set,
    protocol), one column per run ("#<run_id>", oldest first; NaN where the run has no
    value) and ``change``, the latest value minus the one before it."""
    import pandas as pd

    keys = ["config_name", "detector", "feature_set", "protocol"]
    if trend_df.empty:
        return pd.DataFrame(columns=[*keys, "change"])
    wide = trend_df.pivot_table(index=keys, columns="run_id", values="value", aggfunc="first", dropna=False, sort=True)
    wide = wide.reindex(columns=sorted(trend_df["run_id"].unique()))
    wide = wide.dropna(how="all")
    wide["change"] = [_last_change(row) for row in wide.to_numpy()]
    wide.columns = [f"#{c}" if c != "change" else c for c in wide.columns]
    return wide.reset_index()


# --------------------------------------------------------------------------- regressions


@dataclass(frozen=True)
class Regression:
    """A key of run ``run_id`` whose metric fell (value None: it has no value any more)
    against ``previous_value`` of run ``previous_run_id``."""

    detector: str
    feature_set: str
    protocol: str
    metric: str
    value: float | None
    previous_value: float
    run_id: int
    previous_run_id: int

    @property
    def change(self) -> float | None:
        return None if self.value is None else self.value - self.previous_value

    def describe(self) -> str:
        now = "no value" if self.value is None else f"{self.value:.4f} ({self.change:+.4f})"
        return (f"{self.detector} / {self.feature_set} / {self.protocol} {self.metric}: "
                f"{self.previous_value:.4f} in run {self.previous_run_id} -> {now} in run {self.run_id}")


def _is_regression(metric: str, value: float | None, previous: float, delta: float) -> bool:
    if value is None:
        return True
    change = value - previous
    return change > delta + _TOLERANCE if metric in LOWER_IS_BETTER else change < -delta - _TOLERANCE


def _check_delta(delta: float) -> float:
    if isinstance(delta, bool) or not isinstance(delta, (int, float)) or not math.isfinite(delta) or delta < 0:
        raise ConfigError(f"--fail-on-regression {delta!r}: give a non-negative number, e.g. 0.02")
    return float(delta)


def regressions(history: History, run_id: int, delta: float, metrics: Sequence[str] | None = None) -> list[Regression]:
    """The keys (detector, feature_set, protocol, metric) of run ``run_id`` -- of
    ``metrics`` only, when given -- that regressed by more than ``delta`` against the latest
    earlier run of the same config name with a value for the key (module docstring).
    Keys new in this run, or absent from it, are not regressions."""
    from sqlalchemy import and_, func, select

    delta = _check_delta(delta)
    t = _tables()
    r, m = t.runs, t.metrics
    name = _run(history, run_id)["config_name"]
    wanted = [m.c.metric.in_(list(metrics))] if metrics is not None else []
    current = _read(history, select(*(m.c[k] for k in KEY), m.c.value).where(m.c.run_id == int(run_id), *wanted))
    latest = (
        select(*(m.c[k] for k in KEY), func.max(m.c.run_id).label("previous_run_id"))
        .join(r, r.c.run_id == m.c.run_id)
        .where(r.c.config_name == name, m.c.run_id < int(run_id), m.c.value.is_not(None), *wanted)
        .group_by(*(m.c[k] for k in KEY))
        .subquery()
    )
    previous = _read(history, select(*(latest.c[k] for k in KEY), latest.c.previous_run_id,
                                     m.c.value.label("previous_value")).join(
        m, and_(m.c.run_id == latest.c.previous_run_id, *(m.c[k] == latest.c[k] for k in KEY))))
    if current.empty or previous.empty:
        return []
    pairs = current.merge(previous, on=list(KEY), how="inner").sort_values(list(KEY), kind="stable")
    found = []
    for row in pairs.to_dict("records"):
        value = None if row["value"] is None or row["value"] != row["value"] else float(row["value"])
        if _is_regression(row["metric"], value, float(row["previous_value"]), delta):
            found.append(Regression(row["detector"], row["feature_set"], row["protocol"], row["metric"], value,
                                    float(row["previous_value"]), int(run_id), int(row["previous_run_id"])))
    return found


def check_regressions(history: History, run_id: int, delta: float, *, metrics: Sequence[str] | None = None,
                      max_listed: int = 20) -> list[Regression]:
    """``gearcm evaluate --fail-on-regression DELTA``: raise :class:`RegressionError`
    (exit code 3) listing the regressions of run ``run_id`` (:func:`regressions`); returns
    an empty list when there are none."""
    found = regressions(history, run_id, delta, metrics)
    if not found:
        return found
    name = _run(history, run_id)["config_name"]
    lines = [f"  {item.describe()}" for item in found[:max_listed]]
    if len(found) > max_listed:
        lines.append(f"  ... and {len(found) - max_listed} more")
    raise RegressionError(
        f"run {run_id} of config {name!r}: {len(found)} metric(s) regressed by more than {delta:g} "
        "against the previous run of the same key:\n" + "\n".join(lines),
        found,
    )


# --------------------------------------------------------------------------- plot


def _run_labels(trend_df) -> dict[int, str]:
    firsts = trend_df.drop_duplicates("run_id").set_index("run_id")["timestamp"]
    return {int(run): f"#{run}\n{str(stamp)[:10]}" for run, stamp in sorted(firsts.items())}


def history_plot(trend_df, path: str | os.PathLike, *, max_bands: int = 6, max_legend: int = 20) -> Path:
    """A PNG of a :func:`trend` table, written atomically to ``path`` (parents created):
    one panel per protocol, one line per (detector, feature set[, config]) over the runs,
    with its confidence band when a panel has at most ``max_bands`` lines. Drawn with the
    Agg canvas, without pyplot: no display needed. ValueError for an empty table."""
    from matplotlib.figure import Figure

    from gearcm.pipelines.common import atomic_write_bytes

    if trend_df.empty:
        raise ValueError("history_plot: the trend table is empty")
    labels = _run_labels(trend_df)
    position = {run: i for i, run in enumerate(labels)}
    protocols = sorted(trend_df["protocol"].unique())
    several_configs = trend_df["config_name"].nunique() > 1
    fig = Figure(figsize=(10, 0.8 + 2.8 * len(protocols)), layout="constrained")
    axes = fig.subplots(len(protocols), 1, sharex=True, squeeze=False)[:, 0]
    for ax, protocol in zip(axes, protocols):
        lines = list(trend_df[trend_df["protocol"] == protocol].groupby(["config_name", "detector", "feature_set"], sort=True))
        for (config_name, detector, feature_set), block in lines:
            block = block.sort_values("run_id")
            x = [position[int(run)] for run in block["run_id"]]
            label = f"{detector} / {feature_set}" + (f" [{config_name}]" if several_configs else "")
            (line,) = ax.plot(x, block["value"], marker="o", markersize=3, linewidth=1.2, label=label)
            if len(lines) <= max_bands:
                ax.fill_between(x, block["ci_low"], block["ci_high"], color=line.get_color(), alpha=0.15, linewidth=0)
        ax.set_title(protocol, fontsize=10)
        ax.set_ylabel(str(trend_df["metric"].iloc[0]))
        ax.grid(alpha=0.3)
        if len(lines) <= max_legend:
            ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    axes[-1].set_xticks(list(position.values()), list(labels.values()), fontsize=7)
    axes[-1].set_xlabel("run")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(target, buffer.getvalue())
    return target


# --------------------------------------------------------------------------- command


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
    for raw, row in zip(table["change"], shown.itertuples(index=False)):
        cells = [str(c) for c in row]
        if raw == raw and raw != 0:
            cells[-1] = f"[{'red' if raw * worse > 0 else 'green'}]{cells[-1]}[/]"
        rich_table.add_row(*cells)
    console.print(rich_table)


def history_command(
    db: Annotated[str, typer.Option("--db", help="History database: a SQLite file, or a SQLAlchemy URL (postgresql+psycopg://USER@HOST/DBNAME).")],
    metric: Annotated[str, typer.Option("--metric", "-m", help="Metric to follow, e.g. roc_auc, f1, tpr_at_far_5pct.")] = "roc_auc",
    last: Annotated[int, typer.Option("--last", "-n", min=1, help="Runs of each config to show.")] = 10,
    plot: Annotated[Optional[Path], typer.Option("--plot", help="PNG to write (default: history-METRIC.png in the current directory).")] = None,
    no_plot: Annotated[bool, typer.Option("--no-plot", help="Print the table only.")] = False,
    config_name: Annotated[Optional[str], typer.Option("--config-name", help="Only runs of this config (its run.name).")] = None,
    detector: Annotated[Optional[str], typer.Option("--detector", help="Only this detector.")] = None,
    feature_set: Annotated[Optional[str], typer.Option("--feature-set", help="Only this feature set.")] = None,
    protocol: Annotated[Optional[str], typer.Option("--protocol", help="Only this protocol.")] = None,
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
            raise DataError(f"--db {history.display}: no {metric} rows match the --detector/--feature-set/--protocol filters")
    _print_trend(trend_table(data), chosen[chosen["run_id"].isin(data["run_id"])], metric)
    if not no_plot:
        target = history_plot(data, plot if plot is not None else Path(f"history-{metric}.png"))
        typer.echo(f"wrote {target}", err=True)
