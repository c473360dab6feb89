"""``gearcm run``: the whole chain, simulate -> features -> evaluate (with its report),
each stage cached by content.

A run directory holds::

    OUT/gearcm.lock            # the artifacts' hashes and what each stage was built from
    OUT/dataset/               # simulate: one MCAP per recording + manifest.json
    OUT/features/              # features: features.parquet (+ components/ when saved)
    OUT/report/                # evaluate: report.json, report.md, report.html, figures/

A stage's **key** is the SHA-256 of its config sections (resolved, defaults included), the
hashes of its upstream artifacts and the package version. A stage reruns when its key
differs from the one in ``gearcm.lock``, when one of its outputs is missing or no longer has
the recorded hash, or when forced; otherwise it is skipped. Every decision is reported
with its reason -- the changed fields (``simulate.sensor.snr_db: 30.0 -> 20.0``), the
upstream artifact that changed, the version -- as ``dvc repro`` does. A forced stage that
rebuilds the same bytes leaves its downstream stages up to date.

The lock is rewritten atomically after every completed stage, so a run interrupted at any
point resumes from the last completed stage. One run at a time owns a run directory (an
advisory lock on ``OUT/.gearcm.run.lock``); a second one waits (``wait=True``) or stops
with a message naming the directory and the holder.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gearcm import __version__
from gearcm.pipelines.config import Config, load_config, resolved
from gearcm.pipelines.common import section_hash
from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.executors import ExecutorSpec, TaskPool, open_pool
from gearcm.pipelines.formats.manifest import read_manifest
from gearcm.pipelines.common import utc_now
from gearcm.pipelines.common import atomic_write_json, sha256_file

__all__ = ["STAGES", "LOCK_FILE", "StageOutcome", "RunOutcome", "run_pipeline", "read_lock", "stage_sections"]

STAGES = ("simulate", "features", "evaluate")  # with [recordings]: "import" in place of "simulate"
LOCK_FILE = "gearcm.lock"
RUN_LOCK = ".gearcm.run.lock"
LOCK_FORMAT = "gearcm-lock/1"
DATASET_DIR, FEATURES_DIR, REPORT_DIR = "dataset", "features", "report"

# The config sections each stage is built from.
_SECTIONS = {"simulate": ("run", "simulate"), "import": ("run", "recordings"), "features": ("features",),
             "evaluate": ("detect",)}


def run_stages(config: Config) -> tuple[str, str, str]:
    """The stages of a run: the dataset (simulated, or imported with ``[recordings]``),
    then features and evaluate."""
    return ("import" if config.recordings is not None else "simulate", "features", "evaluate")


def _upstream(stages: tuple[str, ...], stage: str) -> tuple[str, ...]:
    return stages[: stages.index(stage)]


@dataclass
class StageOutcome:
    """What one stage did: ran (with reasons) or skipped (up to date), and its artifact."""

    name: str
    ran: bool
    reasons: list[str]
    artifact: str  # SHA-256 of the stage's main output (the manifest, the parquet, report.json)
    seconds: float = 0.0


@dataclass
class RunOutcome:
    out: Path
    config: Config
    stages: list[StageOutcome] = field(default_factory=list)

    @property
    def report(self) -> Path:
        return self.out / REPORT_DIR / "report.html"


def stage_sections(config: Config, stage: str) -> dict[str, Any]:
    """The resolved config sections ``stage`` depends on."""
    values = resolved(config)
    return {name: values[name] for name in _SECTIONS[stage]}


def recordings_index(config: Config, config_path: Path) -> Path:
    """The ``[recordings]`` index CSV, relative to the config file."""
    return (config_path.parent / config.recordings.index) if config.recordings else Path()


def _external_inputs(config: Config, config_path: Path) -> dict[str, str]:
    """Files a config points at, by content: a torque file; the index CSV and every
    recording it lists."""
    if config.recordings is not None:
        from gearcm.pipelines.formats.recordings import read_index

        index = recordings_index(config, config_path)
        rows, raw = read_index(index)
        inputs = {f"index {index.name}": hashlib.sha256(raw).hexdigest()}
        for _, cells in rows:
            source = index.parent / cells["file"]
            inputs[f"recording {cells['file']}"] = sha256_file(source) if source.is_file() else "missing"
        return inputs
    wind = config.simulate.wind
    if getattr(wind, "path", None):
        path = Path(wind.path)
        if not path.is_file():
            raise ConfigError(f"simulate.wind.path: {path} not found")
        return {f"torque file {path}": sha256_file(path)}
    return {}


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


def _output_hashes(out: Path, stage: str) -> dict[str, str]:
    """The files a completed stage produced, relative to ``out``, by SHA-256."""
    if stage in ("simulate", "import"):
        manifest, manifest_sha = read_manifest(out / DATASET_DIR)
        files = {f"{DATASET_DIR}/{e['file']}": e["sha256"] for e in manifest["recordings"]}
        files[f"{DATASET_DIR}/manifest.json"] = manifest_sha
        return files
    base = out / (FEATURES_DIR if stage == "features" else REPORT_DIR)
    return {
        path.relative_to(out).as_posix(): sha256_file(path)
        for path in sorted(base.rglob("*"))
        if path.is_file() and not path.name.startswith(".")
    }


def _main_output(stage: str) -> str:
    return {
        "simulate": f"{DATASET_DIR}/manifest.json",
        "import": f"{DATASET_DIR}/manifest.json",
        "features": f"{FEATURES_DIR}/features.parquet",
        "evaluate": f"{REPORT_DIR}/report.json",
    }[stage]


def _outputs_problem(out: Path, recorded: dict[str, str]) -> str | None:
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


def _check_run_directory(out: Path, lock: dict) -> None:
    if lock or not out.exists():
        return
    other = [p.name for p in out.iterdir() if p.name != RUN_LOCK]
    if other:
        raise DataError(
            f"{out}: exists and is not a gearcm run directory (no {LOCK_FILE}; holds {', '.join(sorted(other)[:3])}"
            f"{', ...' if len(other) > 3 else ''}); choose another --out"
        )


def _remove_stale(out: Path, before: dict[str, str], after: dict[str, str]) -> None:
    """Delete files an earlier build of the stage made that the new build did not."""
    for rel in set(before) - set(after):
        with contextlib.suppress(FileNotFoundError):
            (out / rel).unlink()


def _remove_interrupted_writes(directory: Path) -> None:
    """Temp files of atomic writes that a killed run left behind (``.name.<hex>.tmp``);
    never trusted, never listed, safe to delete while the run lock is held."""
    if directory.is_dir():
        for path in directory.rglob(".*.tmp"):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()


def run_pipeline(
    config_path: str | Path,
    out: str | Path | None = None,
    *,
    overrides: Sequence[str] = (),
    force: Sequence[str] = (),
    executor: ExecutorSpec = ExecutorSpec(),
    wait: bool = False,
    log: Callable[[str], None] = lambda message: None,
    progress: Callable[[str], Any] | None = None,
) -> RunOutcome:
    """Bring the run directory up to date with the config (module docstring).

    force: stage names to rerun regardless ("all" for every stage); log: receives one line
    per decision; progress: ``progress(stage)`` returns a context manager yielding a
    ``(done, total, name)`` callback, or None for no progress display."""
    unknown = [s for s in force if s not in (*STAGES, "import", "all")]
    if unknown:
        raise ConfigError(f"--force: unknown stage {unknown[0]!r}; expected one of {', '.join(STAGES)}, import or all")
    config_path = Path(config_path)
    config, raw = load_config(config_path, overrides)
    stages = run_stages(config)
    # "simulate" and "import" both name the dataset stage
    forced = set(stages) if "all" in force else {stages[0] if s in ("simulate", "import") else s for s in force}
    out = Path(out) if out is not None else Path("runs") / config.run.name
    outcome = RunOutcome(out, config)
    with run_directory_lock(out, wait=wait):
        lock = read_lock(out)
        _check_run_directory(out, lock)
        lock = {
            "format": LOCK_FORMAT,
            "package_version": __version__,
            "config": {"path": str(config_path), "sha256": hashlib.sha256(raw).hexdigest(), "overrides": list(overrides)},
            "stages": dict(lock.get("stages", {})),
        }
        atomic_write_json(out / LOCK_FILE, lock)
        artifacts: dict[str, str] = {}
        with open_pool(executor) as pool:
            for stage in stages:
                sections = stage_sections(config, stage)
                inputs = {f"{up} artifact": artifacts[up] for up in _upstream(stages, stage)}
                if stage == stages[0]:
                    inputs.update(_external_inputs(config, config_path))
                key = stage_key(stage, sections, inputs)
                previous = lock["stages"].get(stage)
                reasons = _reasons(out, stage, previous, key, sections, inputs, forced)
                if not reasons:
                    artifacts[stage] = previous["artifact"]
                    log(f"{stage}: up to date (its config sections, inputs and gearcm {__version__} are unchanged)")
                    outcome.stages.append(StageOutcome(stage, False, [], previous["artifact"]))
                    continue
                log(f"{stage}: running ({'; '.join(reasons)})")
                _remove_interrupted_writes(out / _main_output(stage).split("/")[0])
                started = time.perf_counter()
                _build_stage(stage, config, raw, out, pool, progress, executor, config_path)
                seconds = time.perf_counter() - started
                outputs = _output_hashes(out, stage)
                _remove_stale(out, (previous or {}).get("outputs", {}), outputs)
                artifacts[stage] = outputs[_main_output(stage)]
                lock["stages"][stage] = {
                    "key": key,
                    "sections": sections,
                    "inputs": inputs,
                    "artifact": artifacts[stage],
                    "outputs": outputs,
                    "seconds": round(seconds, 3),
                    "completed": utc_now(),
                }
                atomic_write_json(out / LOCK_FILE, lock)
                unchanged = previous is not None and previous.get("artifact") == artifacts[stage]
                log(f"{stage}: done in {seconds:.1f} s" + (" (same bytes as before)" if unchanged else ""))
                outcome.stages.append(StageOutcome(stage, True, reasons, artifacts[stage], seconds))
    return outcome


def _reasons(out, stage, previous, key, sections, inputs, forced) -> list[str]:
    reasons = []
    if stage in forced:
        reasons.append(f"--force {stage}")
    if previous is None:
        return reasons + [f"not built yet, no entry in {LOCK_FILE}"]
    if previous.get("key") != key:
        reasons += changed_fields(previous.get("sections", {}), sections)
        for name in sorted(set(inputs) | set(previous.get("inputs", {}))):
            before, after = previous.get("inputs", {}).get(name), inputs.get(name)
            if before != after:
                reasons.append(f"{name} changed ({(before or 'none')[:12]} -> {(after or 'none')[:12]})")
        if not reasons:
            reasons.append(f"gearcm version changed (built with another version than {__version__})")
    problem = _outputs_problem(out, previous.get("outputs", {}))
    if problem:
        reasons.append(problem)
    return reasons


def _stage_progress(progress, stage):
    return progress(stage) if progress is not None else contextlib.nullcontext(None)


def _build_stage(stage: str, config: Config, raw: bytes, out: Path, pool: TaskPool, progress, executor,
                 config_path: Path) -> None:
    if stage == "import":
        from gearcm.pipelines.formats.recordings import ImportOptions, import_dataset

        options = ImportOptions(**config.recordings.model_dump(exclude={"index"}))
        with _stage_progress(progress, stage) as callback:
            import_dataset(recordings_index(config, config_path), out / DATASET_DIR, options, force=True,
                           progress=callback)
    elif stage == "simulate":
        from gearcm.pipelines.stages.simulate import simulate_dataset

        with _stage_progress(progress, stage) as callback:
            # The run owns OUT/dataset: a changed config replaces the earlier dataset.
            simulate_dataset(config, raw, out / DATASET_DIR, force=True, progress=callback, pool=pool)
    elif stage == "features":
        from gearcm.pipelines.stages.features import extract_features

        with _stage_progress(progress, stage) as callback:
            extract_features(out / DATASET_DIR, config.features, out / FEATURES_DIR, progress=callback, pool=pool)
    else:
        from gearcm.pipelines.stages.detect import evaluate_features
        from gearcm.pipelines.formats.tables import read_table
        from gearcm.pipelines.report import write_report

        features_path = out / FEATURES_DIR / "features.parquet"
        frame, provenance = read_table(features_path)
        workers = executor.workers if executor.kind == "local" else None
        result = evaluate_features(features_path, config.detect, frame=frame, n_jobs=workers or os.cpu_count() or 1)
        write_report(out / REPORT_DIR, result, frame, provenance, dataset_dir=out / DATASET_DIR,
                     components_dir=out / FEATURES_DIR / "components")
