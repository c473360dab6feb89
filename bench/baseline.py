"""The code before the throughput work (issue 13), from the git history, importable as ``gearcm``.

``python -m bench.baseline`` prints the directory; :func:`baseline_tree` extracts the
baseline commit once (``git archive``) into ``runs/bench/baseline-<commit>/`` and lays it out
as the installed package is (pyproject.toml's package-dir: ``gearcm/`` with ``simulate/``,
``features/``, ``detect/`` and ``pipelines/`` inside it). A child process with
``PYTHONPATH=<tree>`` then imports the old ``gearcm``: the editable install's finder comes
after the path entries on ``sys.meta_path``, so the tree wins (checked by :func:`run_old`).

The benchmarks run old and new in the same session, each in its own process, and print
ratios (the machines are noisy).
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
import tarfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Last commit before the throughput work: gearcm namespace and WindowFeatures API in place,
#: features and evaluation as issue 13 measured them.
BASELINE_COMMIT = "c8f990d"
PACKAGE_DIRS = {
    "gearcm": "gearcm",
    "simulate": "gearcm/simulate",
    "features": "gearcm/features",
    "detect": "gearcm/detect",
    "pipelines": "gearcm/pipelines",
}


def baseline_tree(commit: str = BASELINE_COMMIT, cache: Path = ROOT / "runs" / "bench") -> Path:
    """Directory holding the ``gearcm`` package of ``commit`` (extracted on first use)."""
    sha = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short=12", f"{commit}^{{commit}}"],
        capture_output=True,
        text=True,
    )
    if sha.returncode != 0:
        raise SystemExit(
            f"bench: baseline commit {commit} is not in this clone's history ({sha.stderr.strip()}); "
            "the old-against-new benchmarks need a full clone (git fetch --unshallow)"
        )
    target = cache / f"baseline-{sha.stdout.strip()}"
    if (target / "gearcm" / "__init__.py").exists():
        return target
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", sha.stdout.strip(), *PACKAGE_DIRS],
        capture_output=True,
        check=True,
    ).stdout
    partial = target.with_name(target.name + ".partial")
    subprocess.run(["rm", "-rf", str(partial)], check=True)
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        for member in tar.getmembers():
            top, _, rest = member.name.partition("/")
            if top not in PACKAGE_DIRS or not member.isfile():
                continue
            path = partial / PACKAGE_DIRS[top] / rest
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(tar.extractfile(member).read())  # type: ignore[union-attr]
    partial.rename(target)  # whole or absent: an interrupted extraction is redone
    return target


def old_env(commit: str = BASELINE_COMMIT) -> dict[str, str]:
    """Environment for a child process that imports the baseline ``gearcm``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(baseline_tree(commit))
    env["NUMBA_CACHE_DIR"] = str(baseline_tree(commit) / ".numba-cache")  # old kernels apart
    return env


def run_old(args: list[str], commit: str = BASELINE_COMMIT, **kwargs) -> subprocess.CompletedProcess:
    """``python -P *args`` (no script or working directory on sys.path) with the baseline ``gearcm``; fails loudly if the new one is imported."""
    tree = baseline_tree(commit)
    check = subprocess.run(
        [sys.executable, "-P", "-c", "import gearcm, sys; print(gearcm.__file__)"],
        env=old_env(commit),
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    if not Path(check).is_relative_to(tree):
        raise SystemExit(f"bench: the baseline tree {tree} is shadowed by {check}")
    return subprocess.run([sys.executable, "-P", *args], env=old_env(commit), **kwargs)


if __name__ == "__main__":
    print(baseline_tree(*sys.argv[1:2]))
