"""A ``gearcm run`` killed with SIGKILL at random points resumes to the same bytes."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gearcm.pipelines.run.lock import LOCK_FILE

GEARCM = [sys.executable, "-m", "gearcm.pipelines.cli"]


def _run(cwd: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*GEARCM, "run", "config.toml", "--out", "run", "--jobs", "2", *extra],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def _files(run: Path) -> dict[str, bytes]:
    """Every file of the run directory but the lock's timings and the run lock."""
    out = {}
    for path in sorted(run.rglob("*")):
        # history.sqlite logs each evaluation with its time: a record of runs, not an artifact
        if path.is_file() and path.name != ".gearcm.run.lock" and not path.name.startswith("history.sqlite"):
            out[path.relative_to(run).as_posix()] = path.read_bytes()
    lock = json.loads(out.pop(LOCK_FILE))
    for stage in lock["stages"].values():
        stage.pop("seconds"), stage.pop("completed")
    out[LOCK_FILE] = json.dumps(lock, sort_keys=True).encode()
    return out


def _workdir(tmp_path: Path, name: str, config: str) -> Path:
    cwd = tmp_path / name
    cwd.mkdir()
    (cwd / "config.toml").write_text(config)
    return cwd


def _kill_and_resume(tmp_path: Path, config: str, points: int, seed: int):
    """Build ``config`` (TOML text; the tests use the caching tests' tiny run) once, then build it
    ``points`` times killed at random moments and resumed; the number of resumes that match."""
    reference = _workdir(tmp_path, "reference", config)
    started = time.perf_counter()
    done = _run(reference)
    assert done.wait(300) == 0, done.stdout.read().decode()
    duration = time.perf_counter() - started
    expected = _files(reference / "run")
    rng = random.Random(seed)
    survived = 0
    for i in range(points):
        cwd = _workdir(tmp_path, f"killed{i}", config)
        # kill once or twice per build, anywhere from start-up to the end of the build
        for _ in range(rng.choice((1, 2))):
            proc = _run(cwd)
            time.sleep(rng.uniform(0.5, duration))
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(60)
        resumed = _run(cwd)
        output = resumed.communicate(timeout=300)[0].decode()
        assert resumed.returncode == 0, output
        got = _files(cwd / "run")
        assert not [name for name in got if name.endswith(".tmp")]
        assert got.keys() == expected.keys()
        assert [k for k in got if got[k] != expected[k]] == []
        survived += 1
    return survived


@pytest.mark.resume
@pytest.mark.cli
def test_killed_builds_resume_to_the_uninterrupted_bytes(tmp_path, tiny_run_toml):
    assert _kill_and_resume(tmp_path, tiny_run_toml, points=3, seed=20261213) == 3


@pytest.mark.resume
@pytest.mark.cli
def test_many_kill_points(tmp_path, tiny_run_toml):
    assert _kill_and_resume(tmp_path, tiny_run_toml, points=12, seed=7) == 12
