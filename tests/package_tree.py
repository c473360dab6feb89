"""The package's modules, read from the source tree (a helper of the tests, not a test)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: source folder -> the import name setuptools maps it to (pyproject.toml)
FOLDERS = {
    "gearcm": "gearcm",
    "simulate": "gearcm.simulate",
    "features": "gearcm.features",
    "detect": "gearcm.detect",
    "pipelines": "gearcm.pipelines",
}


def source_modules() -> dict[str, Path]:
    """Every module of the package by import name, from the source tree."""
    modules = {}
    for folder, name in FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join([name, *parts])] = path
    return modules
