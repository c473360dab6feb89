"""The history database: round trips on SQLite and on a real PostgreSQL server started here,
atomic and concurrent appends, regressions against the previous run of a key, trend table,
plot, the history command, and the errors for bad --db values."""

from __future__ import annotations

import multiprocessing
import os
import pwd
import shutil
import socket
import sqlite3
import subprocess
import tempfile
import uuid
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from gearcm.detect.evaluation import evaluate
from gearcm.detect.synthetic import SyntheticParams, synthetic_features
from gearcm.pipelines.cli.app import user_errors
from gearcm.pipelines.cli.history import history_command
from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.history import (
    KEY,
    REGRESSION_EXIT_CODE,
    RegressionError,
    RunProvenance,
    append_evaluation,
    check_regressions,
    history_plot,
    open_history,
    previous_run,
    regressions,
    runs,
    trend,
    trend_table,
)

DETECTORS = ["logistic", "threshold"]
FEATURE_SETS = ["wavelet", "tsa"]
PROTOCOLS = ["grouped_cv", "leave_one_wind_out"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def metrics():
    """``EvaluationResult.metrics`` of a real small evaluation on synthetic features."""
    frame = synthetic_features(
        SyntheticParams(
            windows=6,
            effect=1.5,
            noise_features=(("wavelet", 3), ("tsa", 3)),
            informative=("wavelet.3.kurtosis", "gcm.difference.fm4"),
        )
    )
    return evaluate(frame, DETECTORS, FEATURE_SETS, PROTOCOLS, n_boot=20).metrics


def pooled(metrics):
    return metrics[metrics["fold"] == "all"]


def provenance(config_name="nightly", **fields) -> dict:
    return {
        "config_name": config_name,
        "config_hash": "c" * 64,
        "dataset_hash": "d" * 64,
        "features_hash": "f" * 64,
        **fields,
    }


def changed(metrics, detector, feature_set, protocol, metric, value):
    """A copy of metrics with the pooled value of one key replaced."""
    out = metrics.copy()
    where = (
        (out["detector"] == detector)
        & (out["feature_set"] == feature_set)
        & (out["protocol"] == protocol)
        & (out["metric"] == metric)
        & (out["fold"] == "all")
    )
    assert where.sum() == 1
    out.loc[where, "value"] = value
    return out


def pooled_value(metrics, detector, feature_set, protocol, metric) -> float:
    row = pooled(metrics).set_index(list(KEY)).loc[(detector, feature_set, protocol, metric)]
    return float(row["value"])


def metric_table(history):
    """Every stored metric row, read straight from the database."""
    import pandas as pd

    return pd.read_sql("SELECT * FROM gearcm_metrics", history.engine)


def stored(history, run_id):
    """The stored metric rows of one run."""
    table = metric_table(history)
    return table[table["run_id"] == run_id]


# --------------------------------------------------------------------------- PostgreSQL server


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _postgres_bin() -> Path | None:
    initdb = shutil.which("initdb")
    if initdb:
        return Path(initdb).resolve().parent
    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"))
    return found[-1].parent if found else None


def _as_server_user() -> tuple[list[str], str | None]:
    """The command prefix that runs the server binaries as a non-root user (initdb refuses
    root), and that user; ([], None) when we are not root."""
    if os.geteuid() != 0:
        return [], None
    for name in ("postgres", "nobody"):
        try:
            pwd.getpwnam(name)
        except KeyError:
            continue
        if shutil.which("runuser"):
            return ["runuser", "-u", name, "--"], name
        pytest.skip("running as root, and runuser is not available to start PostgreSQL as another user")
    pytest.skip("running as root, and there is no non-root user (postgres, nobody) to run PostgreSQL")


@pytest.fixture(scope="session")
def postgres_server():
    """A throwaway PostgreSQL cluster: initdb (trust auth, superuser "gearcm"), postgres on
    a free port listening on a unix socket only, stopped and deleted at teardown. The
    cluster lives in a fresh temporary directory rather than pytest's tmp_path, whose
    parents are private to root and so unreachable for the server user when we are root."""
    bin_dir = _postgres_bin()
    if bin_dir is None:
        pytest.skip("PostgreSQL server binaries (initdb, pg_ctl) not found")
    pytest.importorskip("psycopg", reason="psycopg is not installed (pip install 'gearcm[postgres]')")
    prefix, user = _as_server_user()
    base = Path(tempfile.mkdtemp(prefix="gearcm-pg-"))
    data, sockets, port = base / "data", base / "socket", _free_port()
    sockets.mkdir()
    if user is not None:
        for path in (base, sockets):
            shutil.chown(path, user=user)

    def run(*args):
        return subprocess.run([*prefix, str(bin_dir / args[0]), *args[1:]], capture_output=True, text=True, timeout=120)

    started = False
    try:
        done = run("initdb", "-D", str(data), "-U", "gearcm", "-A", "trust", "-E", "UTF8", "--no-sync")
        if done.returncode != 0:
            pytest.skip(f"initdb failed: {done.stderr.strip()[-400:]}")
        options = f"-k {sockets} -p {port} -c listen_addresses='' -c fsync=off"
        done = run("pg_ctl", "-D", str(data), "-l", str(base / "server.log"), "-w", "-t", "60", "-o", options, "start")
        if done.returncode != 0:
            log = (base / "server.log").read_text() if (base / "server.log").exists() else ""
            pytest.skip(f"PostgreSQL did not start: {(done.stderr + log).strip()[-400:]}")
        started = True
        yield {"host": str(sockets), "port": port, "user": "gearcm"}
    finally:
        if started:
            run("pg_ctl", "-D", str(data), "-m", "fast", "-w", "stop")
        shutil.rmtree(base, ignore_errors=True)


def _new_database(server) -> str:
    """A fresh empty database on the server; its SQLAlchemy URL."""
    import psycopg

    name = f"history_{uuid.uuid4().hex[:12]}"
    with psycopg.connect(
        host=server["host"], port=server["port"], user=server["user"], dbname="postgres", autocommit=True
    ) as connection:
        connection.execute(f'CREATE DATABASE "{name}"')
    return f"postgresql+psycopg://{server['user']}@/{name}?host={server['host']}&port={server['port']}"


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def db(request, tmp_path) -> str:
    """A --db value of a database that does not hold a history yet: a SQLite file in a
    directory that does not exist yet, or an empty database on the PostgreSQL server."""
    if request.param == "sqlite":
        return str(tmp_path / "state" / "history.sqlite")
    return _new_database(request.getfixturevalue("postgres_server"))


@pytest.fixture()
def sqlite_db(tmp_path) -> str:
    return str(tmp_path / "history.sqlite")


# --------------------------------------------------------------------------- round trip


def test_round_trip_stores_one_row_per_detector_feature_set_protocol_metric(db, metrics):
    with open_history(db) as history:
        run_id = append_evaluation(
            history,
            result_metrics=metrics,
            provenance=provenance(details={"n_boot": 20, "config_path": "configs/x.toml"}),
        )
    with open_history(db, create=False) as history:
        rows = stored(history, run_id)
        listed = runs(history)
    expected = pooled(metrics)
    assert (
        len(rows) == len(expected) == len(DETECTORS) * len(FEATURE_SETS) * len(PROTOCOLS) * expected["metric"].nunique()
    )
    assert not rows.duplicated(list(KEY)).any()
    both = expected.merge(rows, on=list(KEY), suffixes=("_in", "_out"), validate="one_to_one")
    for column in ("value", "ci_low", "ci_high"):
        np.testing.assert_allclose(
            both[f"{column}_out"].astype(float), both[f"{column}_in"].astype(float), equal_nan=True
        )
    assert (both["n_test_groups_out"] == both["n_test_groups_in"]).all()
    run = listed.set_index("run_id").loc[run_id]
    assert (run["config_name"], run["dataset_hash"], run["n_metrics"]) == ("nightly", "d" * 64, len(expected))
    assert run["code_version"] and run["host"]
    assert run["git_commit"] is None or len(run["git_commit"]) == 40
    assert datetime.fromisoformat(run["timestamp"]).utcoffset() == UTC.utcoffset(None)
    assert '"n_boot": 20' in run["details"]


def test_a_failure_mid_append_leaves_nothing(db, metrics):
    from sqlalchemy import event

    with open_history(db) as history:
        first = append_evaluation(history, result_metrics=metrics, provenance=provenance())

        def fail_on_metric_rows(conn, cursor, statement, parameters, context, executemany):
            if statement.lstrip().upper().startswith("INSERT INTO GEARCM_METRICS"):
                raise RuntimeError("disk pulled out after the run row was written")

        event.listen(history.engine, "before_cursor_execute", fail_on_metric_rows)
        with pytest.raises(RuntimeError, match="disk pulled out"):
            append_evaluation(history, result_metrics=metrics, provenance=provenance(config_hash="x" * 64))
        event.remove(history.engine, "before_cursor_execute", fail_on_metric_rows)
    with open_history(db, create=False) as history:
        assert list(runs(history)["run_id"]) == [first]
        assert set(metric_table(history)["run_id"]) == {first}


# --------------------------------------------------------------------------- concurrency


def _append_runs(db, writer, n_runs, metrics, start, results):
    """Worker: wait for the others, open the (maybe not yet created) history, append
    n_runs runs whose rows carry the writer's tag in ``reason``."""
    try:
        start.wait(timeout=60)
        with open_history(db) as history:
            for i in range(n_runs):
                tag = f"writer{writer}-run{i}"
                append_evaluation(
                    history, result_metrics=metrics.assign(reason=tag), provenance=provenance(config_hash=tag)
                )
        results.put((writer, "ok"))
    except BaseException as error:  # reported to the parent, which fails the test
        results.put((writer, f"{type(error).__name__}: {error}"))


def test_concurrent_appends_all_land_without_interleaving(db, metrics):
    writers, n_runs = 4, 3
    context = multiprocessing.get_context("fork")
    start, results = context.Barrier(writers), context.Queue()
    processes = [
        context.Process(target=_append_runs, args=(db, w, n_runs, metrics, start, results)) for w in range(writers)
    ]
    for process in processes:
        process.start()
    outcomes = dict(results.get(timeout=180) for _ in processes)
    for process in processes:
        process.join(timeout=60)
    assert outcomes == {w: "ok" for w in range(writers)}
    with open_history(db, create=False) as history:
        listed = runs(history)
        rows = metric_table(history)
    tags = {f"writer{w}-run{i}" for w in range(writers) for i in range(n_runs)}
    assert sorted(listed["config_hash"]) == sorted(tags)
    assert listed["run_id"].is_unique
    expected_keys = set(map(tuple, pooled(metrics)[list(KEY)].to_numpy()))
    for run in listed.to_dict("records"):
        own = rows[rows["run_id"] == run["run_id"]]
        assert set(own["reason"]) == {run["config_hash"]}  # every row of the run is its own
        assert set(map(tuple, own[list(KEY)].to_numpy())) == expected_keys
        assert len(own) == run["n_metrics"] == len(expected_keys)
    assert len(rows) == len(tags) * len(expected_keys)


# --------------------------------------------------------------------------- regressions


def _key(metrics, metric, lowest=0.2, highest=0.8):
    """A pooled (detector, feature_set, protocol) whose ``metric`` lies in [lowest, highest]."""
    rows = pooled(metrics)
    rows = rows[(rows["metric"] == metric) & rows["value"].between(lowest, highest)]
    assert not rows.empty, f"no {metric} in [{lowest}, {highest}] to build the test on"
    return tuple(rows.iloc[0][["detector", "feature_set", "protocol"]])


def test_regressions_find_the_constructed_drops_only(sqlite_db, metrics):
    auc_key, far_key, recall_key = (
        _key(metrics, "roc_auc", 0.2, 1.0),
        _key(metrics, "false_alarm_rate", 0.0, 0.8),
        _key(metrics, "recall", 0.2, 1.0),
    )
    auc = pooled_value(metrics, *auc_key, "roc_auc")
    far = pooled_value(metrics, *far_key, "false_alarm_rate")
    recall = pooled_value(metrics, *recall_key, "recall")
    worse = changed(metrics, *auc_key, "roc_auc", auc - 0.1)
    worse = changed(worse, *far_key, "false_alarm_rate", far + 0.1)  # lower is better: a rise regresses
    worse = changed(worse, *recall_key, "recall", recall - 0.02)  # exactly delta: tolerated
    with open_history(sqlite_db) as history:
        first = append_evaluation(history, result_metrics=metrics, provenance=provenance())
        same = append_evaluation(history, result_metrics=metrics, provenance=provenance())
        assert regressions(history, same, 0.02) == []
        assert check_regressions(history, same, 0.02) == []
        dropped = append_evaluation(history, result_metrics=worse, provenance=provenance())
        found = regressions(history, dropped, 0.02)
        assert [(r.detector, r.feature_set, r.protocol, r.metric) for r in found] == sorted(
            [(*auc_key, "roc_auc"), (*far_key, "false_alarm_rate")]
        )
        by_metric = {r.metric: r for r in found}
        assert by_metric["roc_auc"].value == pytest.approx(auc - 0.1)
        assert by_metric["roc_auc"].previous_value == pytest.approx(auc)
        assert by_metric["roc_auc"].previous_run_id == same and by_metric["roc_auc"].run_id == dropped
        assert by_metric["false_alarm_rate"].change == pytest.approx(0.1)
        assert [r.metric for r in regressions(history, dropped, 0.02, metrics=["roc_auc"])] == ["roc_auc"]
        assert regressions(history, dropped, 0.2) == []
        assert regressions(history, first, 0.0) == []  # no earlier run
        with pytest.raises(RegressionError) as raised:
            check_regressions(history, dropped, 0.02)
        assert raised.value.exit_code == REGRESSION_EXIT_CODE == 3
        assert len(raised.value.regressions) == 2
        assert f"{auc_key[0]} / {auc_key[1]} / {auc_key[2]} roc_auc" in str(raised.value)
        with pytest.raises(ConfigError, match="--fail-on-regression"):
            regressions(history, dropped, -0.1)


def test_regressions_compare_with_the_previous_run_of_the_same_config_and_key(sqlite_db, metrics):
    key = _key(metrics, "roc_auc", 0.3, 1.0)
    auc = pooled_value(metrics, *key, "roc_auc")
    without_key = metrics[
        ~(
            (metrics["detector"] == key[0])
            & (metrics["feature_set"] == key[1])
            & (metrics["protocol"] == key[2])
            & (metrics["metric"] == "roc_auc")
        )
    ]
    with open_history(sqlite_db) as history:
        first = append_evaluation(history, result_metrics=metrics, provenance=provenance())
        append_evaluation(
            history, result_metrics=changed(metrics, *key, "roc_auc", 0.0), provenance=provenance("other")
        )
        gap = append_evaluation(history, result_metrics=without_key, provenance=provenance())
        lower = append_evaluation(
            history, result_metrics=changed(metrics, *key, "roc_auc", auc - 0.2), provenance=provenance()
        )
        assert previous_run(history, lower) == gap and previous_run(history, first) is None
        assert regressions(history, gap, 0.02) == []  # a key that is gone is not a regression
        found = regressions(history, lower, 0.02)
        # against run `first`: the "other" config's 0.0 and the key-less run `gap` are skipped
        assert [(r.metric, r.previous_run_id, r.previous_value) for r in found] == [
            ("roc_auc", first, pytest.approx(auc))
        ]
        undefined = append_evaluation(
            history, result_metrics=changed(metrics, *key, "roc_auc", np.nan), provenance=provenance()
        )
        found = regressions(history, undefined, 0.02)
        assert [(r.metric, r.value, r.previous_run_id) for r in found] == [("roc_auc", None, lower)]


# --------------------------------------------------------------------------- trend, plot, command


def _three_runs(db, metrics, key):
    auc = pooled_value(metrics, *key, "roc_auc")
    with open_history(db) as history:
        ids = [
            append_evaluation(
                history, result_metrics=changed(metrics, *key, "roc_auc", auc - step), provenance=provenance()
            )
            for step in (0.0, 0.05, 0.1)
        ]
        append_evaluation(history, result_metrics=metrics, provenance=provenance("other"))
    return ids, auc


def test_trend_and_trend_table(sqlite_db, metrics):
    key = _key(metrics, "roc_auc", 0.3, 1.0)
    ids, auc = _three_runs(sqlite_db, metrics, key)
    n_keys = len(DETECTORS) * len(FEATURE_SETS) * len(PROTOCOLS)
    with open_history(sqlite_db, create=False) as history:
        data = trend(history, "roc_auc", config_name="nightly")
        assert len(data) == len(ids) * n_keys and set(data["metric"]) == {"roc_auc"}
        mine = data[(data["detector"] == key[0]) & (data["feature_set"] == key[1]) & (data["protocol"] == key[2])]
        assert list(mine["run_id"]) == ids
        np.testing.assert_allclose(mine["value"], [auc, auc - 0.05, auc - 0.1])
        assert set(trend(history, "roc_auc", config_name="nightly", last=2)["run_id"]) == set(ids[1:])
        assert set(trend(history, "roc_auc", last=1)["config_name"]) == {"nightly", "other"}
        only = trend(history, "f1", detector="threshold", protocol="grouped_cv")
        assert set(only["detector"]) == {"threshold"} and set(only["protocol"]) == {"grouped_cv"}
        table = trend_table(data)
    assert len(table) == n_keys
    assert [c for c in table.columns if c.startswith("#")] == [f"#{i}" for i in ids]
    row = table.set_index(["detector", "feature_set", "protocol"]).loc[key]
    assert row["change"] == pytest.approx(-0.05)
    assert row[f"#{ids[0]}"] == pytest.approx(auc)


def test_history_plot_is_a_png(sqlite_db, metrics, tmp_path):
    import matplotlib.image

    _three_runs(sqlite_db, metrics, _key(metrics, "roc_auc", 0.3, 1.0))
    with open_history(sqlite_db, create=False) as history:
        data = trend(history, "roc_auc")
    target = history_plot(data, tmp_path / "plots" / "auc.png")
    assert target.read_bytes().startswith(PNG_MAGIC)
    image = matplotlib.image.imread(target)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert sorted(p.name for p in target.parent.iterdir()) == ["auc.png"]  # no temporary file left
    with pytest.raises(ValueError, match="empty"):
        history_plot(data.iloc[:0], tmp_path / "empty.png")


def _cli():
    app = typer.Typer()
    app.command("history")(user_errors(history_command))
    app.command("noop")(lambda: None)  # two commands, so "history" is a subcommand as in gearcm
    return app


def test_history_command_prints_the_trend_and_writes_the_plot(sqlite_db, metrics, tmp_path):
    key = _key(metrics, "roc_auc", 0.3, 1.0)
    ids, _ = _three_runs(sqlite_db, metrics, key)
    plot = tmp_path / "out" / "trend.png"
    result = CliRunner().invoke(_cli(), ["history", "--db", sqlite_db, "--config-name", "nightly", "--plot", str(plot)])
    assert result.exit_code == 0, result.output
    assert all(f"#{i}" in result.output for i in ids)
    line = next(row for row in result.output.splitlines() if row.split()[1:4] == list(key))
    assert line.split()[-1] == "-0.050"
    assert plot.read_bytes().startswith(PNG_MAGIC)
    result = CliRunner().invoke(_cli(), ["history", "--db", sqlite_db, "--metric", "nonsense", "--no-plot"])
    assert result.exit_code == ConfigError.exit_code and "stored metrics" in result.output
    result = CliRunner().invoke(_cli(), ["history", "--db", str(tmp_path / "missing.sqlite"), "--no-plot"])
    assert result.exit_code == DataError.exit_code and "no history database" in result.output
    assert not (tmp_path / "missing.sqlite").exists()


# --------------------------------------------------------------------------- bad --db values


@pytest.mark.parametrize(
    "value, message",
    [
        ("mysql://user@host/db", "unsupported database"),
        ("postgresql+nosuchdriver://user@host/db", "driver is not available"),
        ("sqlite://", "in-memory"),
        ("not a url://x", "not a valid database URL"),
        ("", "empty"),
    ],
)
def test_bad_db_values_are_config_errors_naming_the_value(value, message):
    with pytest.raises(ConfigError, match=message) as raised:
        open_history(value)
    assert value in str(raised.value)


def test_sqlite_url_creates_parent_directories(tmp_path, metrics):
    path = tmp_path / "a" / "b" / "history.sqlite"
    with open_history(f"sqlite:///{path}") as history:
        append_evaluation(history, result_metrics=metrics, provenance=provenance())
    with sqlite3.connect(path) as connection:
        assert connection.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert connection.execute("SELECT version FROM gearcm_schema").fetchall() == [(1,)]


def test_databases_that_are_not_gearcm_histories_are_data_errors(tmp_path):
    garbage = tmp_path / "garbage.sqlite"
    garbage.write_bytes(b"this is not a database" * 100)
    with pytest.raises(DataError, match="not a SQLite database|file is not a database"):
        open_history(str(garbage))
    foreign = tmp_path / "foreign.sqlite"
    with sqlite3.connect(foreign) as connection:
        connection.execute("CREATE TABLE customers (id INTEGER)")
    with pytest.raises(DataError, match="not a gearcm history.*customers"):
        open_history(str(foreign))
    future = tmp_path / "future.sqlite"
    open_history(str(future)).close()
    with sqlite3.connect(future) as connection:
        connection.execute("UPDATE gearcm_schema SET version = 99")
    with pytest.raises(DataError, match="schema version"):
        open_history(str(future))


def test_an_unreachable_server_is_a_data_error():
    pytest.importorskip("psycopg")
    url = f"postgresql+psycopg://gearcm:secret@127.0.0.1:{_free_port()}/history"
    with pytest.raises(DataError) as raised:
        open_history(url)
    assert "127.0.0.1" in str(raised.value) and "secret" not in str(raised.value)


def test_provenance_refuses_unknown_or_empty_fields():
    with pytest.raises(ValueError, match="unknown field"):
        RunProvenance.of({**provenance(), "colour": "blue"})
    with pytest.raises(ValueError, match="config_name"):
        RunProvenance.of(provenance(config_name=""))
