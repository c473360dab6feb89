"""``gearcm run``: stage caching by content, the lock file, reasons, forcing, executors."""

from __future__ import annotations

import json
import multiprocessing
from pathlib import Path

import pytest
from typer.testing import CliRunner

from gearcm.pipelines.cli import app
from gearcm.pipelines.errors import DataError
from gearcm.pipelines.executors import ExecutorSpec
from gearcm.pipelines.run.lock import LOCK_FILE, read_lock, run_directory_lock
from gearcm.pipelines.run.pipeline import run_pipeline

runner = CliRunner()


@pytest.fixture(scope="module")
def built(tiny_run_config, tmp_path_factory):
    """The run the tests marked xdist_group("built") share: some change it and put it back, the
    others expect it as the file describes, so they run in file order on one pytest-xdist
    worker (`make test` distributes with --dist loadgroup)."""
    out = tmp_path_factory.mktemp("run") / "tiny"
    lines: list[str] = []
    outcome = run_pipeline(tiny_run_config, out, executor=ExecutorSpec(workers=2), log=lines.append)
    return out, outcome, lines


def _ran(outcome) -> list[str]:
    return [s.name for s in outcome.stages if s.ran]


@pytest.mark.slow
@pytest.mark.xdist_group("built")
def test_first_run_builds_every_stage_and_locks_every_artifact(built):
    out, outcome, lines = built
    assert _ran(outcome) == ["simulate", "features", "evaluate"]
    lock = read_lock(out)
    assert set(lock["stages"]) == {"simulate", "features", "evaluate"}
    manifest = json.loads((out / "dataset" / "manifest.json").read_text())
    outputs = lock["stages"]["simulate"]["outputs"]
    assert {f"dataset/{e['file']}" for e in manifest["recordings"]} <= set(outputs)
    assert len(manifest["recordings"]) == 2 * 2 * 2
    # each stage's key inputs are its upstream artifacts
    assert lock["stages"]["features"]["inputs"] == {"simulate artifact": lock["stages"]["simulate"]["artifact"]}
    assert lock["stages"]["evaluate"]["inputs"]["features artifact"] == lock["stages"]["features"]["artifact"]
    assert (out / "report" / "report.html").is_file()
    assert all("not built yet" in line for line in lines if line.endswith(LOCK_FILE + ")"))


@pytest.mark.slow
@pytest.mark.xdist_group("built")
def test_rerun_with_nothing_changed_does_nothing_and_says_why(built, tiny_run_config):
    out, _, _ = built
    before = (out / LOCK_FILE).read_bytes()
    lines: list[str] = []
    outcome = run_pipeline(tiny_run_config, out, log=lines.append)
    assert _ran(outcome) == []
    assert all("up to date" in line for line in lines) and len(lines) == 3
    after = read_lock(out)
    assert after["stages"] == json.loads(before)["stages"]


@pytest.mark.slow
@pytest.mark.xdist_group("built")
def test_one_parameter_reruns_only_what_depends_on_it(built, tiny_run_config, tmp_path):
    out, _, _ = built
    lines: list[str] = []
    outcome = run_pipeline(tiny_run_config, out, overrides=["detect.n_boot=5"], log=lines.append)
    assert _ran(outcome) == ["evaluate"]
    assert any("evaluate: running (detect.n_boot: 0 -> 5)" in line for line in lines)
    assert read_lock(out)["config"]["overrides"] == ["detect.n_boot=5"]
    # a features change reruns features and, its table being new, evaluate
    lines.clear()
    outcome = run_pipeline(
        tiny_run_config, out, overrides=["detect.n_boot=5", "features.windows.overlap=0.25"], log=lines.append
    )
    assert _ran(outcome) == ["features", "evaluate"]
    assert any("features.windows.overlap: 0.5 -> 0.25" in line for line in lines)
    assert any("evaluate: running (features artifact changed" in line for line in lines)


@pytest.mark.slow
@pytest.mark.xdist_group("built")
def test_forced_stage_with_the_same_bytes_leaves_downstream_up_to_date(built, tiny_run_config):
    out, _, _ = built
    run_pipeline(tiny_run_config, out)  # back to the file's values
    lines: list[str] = []
    outcome = run_pipeline(tiny_run_config, out, force=["features"], log=lines.append)
    assert _ran(outcome) == ["features"]
    assert any("features: running (--force features)" in line for line in lines)
    assert any("same bytes as before" in line for line in lines)


@pytest.mark.slow
@pytest.mark.xdist_group("built")
def test_modified_or_missing_output_is_rebuilt(built, tiny_run_config):
    out, _, _ = built
    parquet = out / "features" / "features.parquet"
    parquet.write_bytes(parquet.read_bytes()[:-10])
    lines: list[str] = []
    outcome = run_pipeline(tiny_run_config, out, log=lines.append)
    assert _ran(outcome) == ["features"]
    assert any("output modified since it was built: features/features.parquet" in line for line in lines)
    first = sorted((out / "dataset").glob("*.mcap"))[0]
    first.unlink()
    outcome = run_pipeline(tiny_run_config, out, log=lines.append)
    assert _ran(outcome) == ["simulate"] and first.is_file()


@pytest.mark.slow
@pytest.mark.xdist_group("built")
def test_a_smaller_grid_removes_the_recordings_it_no_longer_has(built, tiny_run_config):
    out, _, _ = built
    outcome = run_pipeline(tiny_run_config, out, overrides=["simulate.scenarios.wind=['steady']"])
    assert _ran(outcome) == ["simulate", "features", "evaluate"]
    files = sorted(p.name for p in (out / "dataset").glob("*.mcap"))
    assert len(files) == 4 and all("steady" in f for f in files)
    run_pipeline(tiny_run_config, out)
    assert len(list((out / "dataset").glob("*.mcap"))) == 8


@pytest.mark.dask
@pytest.mark.xdist_group("built")
def test_dask_local_cluster_builds_byte_identical_artifacts(built, tiny_run_config, tmp_path):
    out, _, _ = built
    run_pipeline(tiny_run_config, out)
    other = tmp_path / "dask"
    run_pipeline(tiny_run_config, other, executor=ExecutorSpec(kind="dask-local", workers=2))
    ours, theirs = read_lock(out)["stages"], read_lock(other)["stages"]
    for stage in ("simulate", "features"):
        assert theirs[stage]["outputs"] == ours[stage]["outputs"]
        assert theirs[stage]["artifact"] == ours[stage]["artifact"]


def _malloc_mmap_threshold() -> str | None:
    import os

    return os.environ.get("MALLOC_MMAP_THRESHOLD_")


@pytest.mark.dask
def test_dask_local_workers_keep_feature_arrays_on_the_heap():
    # Dask's nanny pins glibc's mmap threshold (MALLOC_TRIM_THRESHOLD_); gearcm's workers
    # get a 64 MiB one back, without which the features stage ran 1.7x slower (bench/fleet.py)
    from gearcm.pipelines.executors import WORKER_ENVIRON, open_pool

    with open_pool(ExecutorSpec(kind="dask-local", workers=1)) as pool:
        seen = pool.run(_malloc_mmap_threshold, [()], names=["environ"])
    assert seen == [str(next(iter(WORKER_ENVIRON.values())))] == [str(1 << 26)]


@pytest.mark.dask
@pytest.mark.xdist_group("built")
def test_a_running_dask_scheduler_by_address_builds_the_same_bytes(built, tiny_run_config, tmp_path):
    from distributed import LocalCluster

    out, _, _ = built
    run_pipeline(tiny_run_config, out)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        other = tmp_path / "remote"
        run_pipeline(tiny_run_config, other, executor=ExecutorSpec(kind="dask", address=cluster.scheduler_address))
    ours, theirs = read_lock(out)["stages"], read_lock(other)["stages"]
    assert theirs["features"]["artifact"] == ours["features"]["artifact"]
    assert theirs["simulate"]["outputs"] == ours["simulate"]["outputs"]


@pytest.mark.dask
def test_an_unreachable_scheduler_is_a_clear_error(tiny_run_config, tmp_path):
    result = runner.invoke(
        app,
        [
            "run",
            str(tiny_run_config),
            "--out",
            str(tmp_path / "x"),
            "--executor",
            "dask",
            "--address",
            "tcp://127.0.0.1:9",
        ],
    )
    assert result.exit_code == 1 and "cannot reach a Dask scheduler" in result.output, result.output


def _hold_lock(out: str, ready, release) -> None:
    with run_directory_lock(Path(out)):
        ready.set()
        release.wait(30)


@pytest.mark.slow
def test_second_run_on_the_same_directory_refuses_with_a_message(tiny_run_config, tmp_path):
    out = tmp_path / "busy"
    ctx = multiprocessing.get_context("spawn")
    ready, release = ctx.Event(), ctx.Event()
    holder = ctx.Process(target=_hold_lock, args=(str(out), ready, release))
    holder.start()
    try:
        assert ready.wait(30)
        with pytest.raises(DataError, match="another gearcm run is using this directory"):
            run_pipeline(tiny_run_config, out)
        result = runner.invoke(app, ["run", str(tiny_run_config), "--out", str(out)])
        assert result.exit_code == 1 and "another gearcm run" in result.output
    finally:
        release.set()
        holder.join(30)


def test_run_refuses_a_directory_that_is_not_a_run(tiny_run_config, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(DataError, match="not a gearcm run directory"):
        run_pipeline(tiny_run_config, out)
    assert (out / "thesis.tex").read_text() == "precious"


@pytest.mark.parametrize(
    "args, message",
    [
        (["--force", "report"], "--force: unknown stage 'report'"),
        (["--executor", "spark"], "--executor: expected one of local, dask, dask-local"),
        (["--executor", "dask"], "--executor dask needs --address"),
        (["--set", "simulate.revolutions"], "expected section.key=value"),
    ],
)
def test_bad_run_options_name_the_option(tiny_run_config, tmp_path, args, message):
    result = runner.invoke(app, ["run", str(tiny_run_config), "--out", str(tmp_path / "x"), *args])
    assert result.exit_code == 2, result.output
    assert message in result.output and "Traceback" not in result.output


@pytest.mark.slow
@pytest.mark.xdist_group("built")
def test_cli_run_prints_the_report_path_and_a_verdict_table(built, tiny_run_config):
    out, _, _ = built
    result = runner.invoke(app, ["run", str(tiny_run_config), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert f"report: {out / 'report' / 'report.html'}" in result.output
    assert "AUC of the best pair per protocol" in result.output and "grouped_cv" in result.output


@pytest.mark.slow
def test_cli_run_records_each_new_evaluation_in_the_run_history(tiny_run_config, tmp_path):
    from gearcm.pipelines.history import open_history, runs

    out = tmp_path / "run"
    for args in ([], [], ["--set", "detect.n_boot=3"]):
        result = runner.invoke(app, ["run", str(tiny_run_config), "--out", str(out), *args])
        assert result.exit_code == 0, result.output
    with open_history(out / "history.sqlite") as history:
        assert len(runs(history)) == 2  # the rerun with nothing changed adds no row
    shared = tmp_path / "team.sqlite"
    result = runner.invoke(
        app, ["run", str(tiny_run_config), "--out", str(out), "--force", "evaluate", "--db", str(shared)]
    )
    assert result.exit_code == 0 and f"appended to {shared}" in result.output


@pytest.mark.slow
@pytest.mark.xdist_group("built")
def test_evaluate_appends_history_and_fails_on_a_real_regression(built, tiny_run_config, tmp_path):
    """Burying the signal in sensor noise (SNR -20 dB) must register as a regression."""
    out, _, _ = built
    db = tmp_path / "history.sqlite"
    first = runner.invoke(
        app, ["evaluate", str(tiny_run_config), "--out", str(out), "--db", str(db), "--fail-on-regression", "0.05"]
    )
    assert first.exit_code == 0, first.output
    assert "history: run 1 appended" in first.output
    again = runner.invoke(
        app, ["evaluate", str(tiny_run_config), "--out", str(out), "--db", str(db), "--fail-on-regression", "0.05"]
    )
    assert again.exit_code == 0, again.output  # same metrics: no regression
    noisy = runner.invoke(
        app,
        [
            "evaluate",
            str(tiny_run_config),
            "--out",
            str(out),
            "--db",
            str(db),
            "--set",
            "simulate.sensor.snr_db=-20.0",
            "--fail-on-regression",
            "0.05",
        ],
    )
    assert noisy.exit_code == 3, noisy.output
    assert "roc_auc" in noisy.output and "Traceback" not in noisy.output
    history = runner.invoke(app, ["history", "--db", str(db), "--plot", str(tmp_path / "trend.png")])
    assert history.exit_code == 0, history.output
    assert "#1" in history.output and "#3" in history.output
    assert (tmp_path / "trend.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    run_pipeline(tiny_run_config, out)  # leave the shared run as the file describes it


def test_evaluate_with_a_bad_database_fails_before_running(tiny_run_config, tmp_path):
    result = runner.invoke(
        app, ["evaluate", str(tiny_run_config), "--out", str(tmp_path / "r"), "--db", "mysql+nothing://x/y"]
    )
    assert result.exit_code == 2 and "--db" in result.output
    assert not (tmp_path / "r").exists()


def test_changed_fields_names_leaves_and_list_items():
    from gearcm.pipelines.run.lock import changed_fields

    before = {"detect": {"n_boot": 10, "feature_sets": ["mrdmd", "wavelet"], "seed": 0}}
    after = {"detect": {"n_boot": 20, "feature_sets": ["mrdmd", "fourier"], "seed": 0}}
    assert changed_fields(before, after) == ["detect.feature_sets: +fourier -wavelet", "detect.n_boot: 10 -> 20"]
    assert changed_fields(before, before) == []


IMPACT = """
extends = "{base}"

[run]
name = "impact-tiny"

[simulate]
revolutions = 30
transient_revolutions = 2

[simulate.impact]
shaft_speed_rpm = 3000

[simulate.wind]
duration = 60.0
time_step = 0.1

[simulate.scenarios]
severities_percent = [16.0]

[simulate.sensor]
sample_rate = 20000.0

[features]
methods = ["wavelet", "fourier"]

[features.windows]
delay_revolutions = 3
extra_samples = 1000
levels = 4

[detect]
detectors = ["logistic"]
feature_sets = ["wavelet", "fourier"]
protocols = ["grouped_cv", "leave_one_wind_out"]
n_boot = 0
"""


@pytest.mark.slow
def test_impact_model_recordings_flow_through_the_same_pipeline(tmp_path):
    from gearcm.pipelines.formats.mcap import read_recording

    root = Path(__file__).resolve().parents[1]
    config = tmp_path / "impact.toml"
    config.write_text(IMPACT.format(base=(root / "configs" / "impact-paper.toml").as_posix()))
    outcome = run_pipeline(config, tmp_path / "run")
    assert _ran(outcome) == ["simulate", "features", "evaluate"]
    manifest = json.loads((tmp_path / "run" / "dataset" / "manifest.json").read_text())
    assert {e["labels"]["model"] for e in manifest["recordings"]} == {"impact"}
    assert {e["labels"]["wind"] for e in manifest["recordings"]} == {"steady", "turbulent"}
    cracked = read_recording(tmp_path / "run" / "dataset" / "impact-sev16-steady-r0-cracked.mcap")
    assert float(cracked.metadata["gearcm.parameters.derived"]["shaft_frequency_hz"]) == 50.0
    assert int(cracked.metadata["gearcm.simulation"]["impact_events"]) > 0
    report = json.loads((tmp_path / "run" / "report" / "report.json").read_text())
    assert {m["protocol"] for m in report["metrics"]} == {"grouped_cv", "leave_one_wind_out"}
