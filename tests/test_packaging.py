"""The installed package: one import name, in an editable install and in the wheel.

setuptools maps the root folders to ``gearcm.*`` (pyproject.toml). A sub-package missing
from the explicit ``packages`` list still imports in an editable install, but silently
drops out of the wheel; these tests build the wheel and look inside.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from package_tree import FOLDERS, ROOT

OLD_NAMES = ("simulate", "features", "detect", "pipelines")

# one worker builds the wheel once for the tests that read it
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("wheel")]


def _python(code: str, cwd: Path, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=300, env={**os.environ, **env}
    )


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    # Built from a copy of the sources: setuptools writes build/ and gearcm.egg-info/ next to
    # pyproject.toml, and a build/ left in the repository would be shared with other builds.
    source = tmp_path_factory.mktemp("source")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, source / name)
    for folder in FOLDERS:
        shutil.copytree(ROOT / folder, source / folder, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    out = tmp_path_factory.mktemp("wheel")
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(source)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert built.returncode == 0, built.stderr
    (path,) = out.glob("gearcm-*.whl")
    return path


def test_the_wheel_holds_every_package_under_gearcm_and_nothing_else(wheel: Path):
    names = zipfile.ZipFile(wheel).namelist()
    assert all(n.startswith(("gearcm/", "gearcm-")) for n in names), [n for n in names if not n.startswith("gearcm")]
    expected = {
        f"{name.replace('.', '/')}/{p.relative_to(ROOT / folder).as_posix()}"
        for folder, name in FOLDERS.items()
        for p in (ROOT / folder).rglob("*.py")
    }
    missing = sorted(expected - set(names))
    assert not missing, f"not in the wheel (add the sub-package to [tool.setuptools] packages): {missing}"
    assert "gearcm/py.typed" in names


def test_the_wheel_imports_from_outside_the_repository(wheel: Path, tmp_path: Path):
    target = tmp_path / "site"
    installed = subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(wheel)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert installed.returncode == 0, installed.stderr
    away = tmp_path / "elsewhere"
    away.mkdir()
    done = _python(
        "import gearcm, gearcm.simulate, gearcm.pipelines.cli; print(gearcm.simulate.__file__)",
        away,
        PYTHONPATH=str(target),
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().startswith(str(target)), done.stdout
    for name in OLD_NAMES:
        # the editable install's finder is on the path too; it must not serve the old names either
        failed = _python(f"import {name}", away, PYTHONPATH=str(target))
        assert failed.returncode != 0 and "ModuleNotFoundError" in failed.stderr, (name, failed.stderr)


def test_the_editable_install_imports_from_outside_the_repository(tmp_path: Path):
    done = _python("import gearcm, gearcm.simulate; print(gearcm.simulate.__file__)", tmp_path)
    assert done.returncode == 0, done.stderr
    for name in OLD_NAMES:
        failed = _python(f"import {name}", tmp_path)
        assert failed.returncode != 0 and "ModuleNotFoundError" in failed.stderr, (name, failed.stderr)
