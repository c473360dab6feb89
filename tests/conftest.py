"""Shared fixtures of the test suite and the marker rule.

Markers (registered in pyproject.toml): ``slow`` for every long test, and the kinds
``cli`` (a real ``gearcm`` process), ``resume`` (SIGKILL and resume), ``dask``, ``postgres``
and ``chromium``; a test of one of those kinds is ``slow`` too (the hook below), so
``pytest -m "not slow"`` (``make test-fast``) leaves them all out. Under pytest-xdist the
resume tests, minutes each, are collected first (see the hook).

Fixtures:

* ``tiny_run_toml`` / ``tiny_run_config``: the tiny ``gearcm run`` (8 recordings, fourier and
  tsa features, logistic on grouped CV) of test_build.py and test_resume.py, as text and as a file;
* ``synthetic_frame`` / ``write_table`` / ``informative_columns``: a synthetic features
  table of the paper's grid and its Parquet file with the features stage's provenance, for
  test_detect_stage.py and test_report.py.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    import pandas as pd

# The gearcm and data-library imports are inside the helpers: a conftest that fails to import
# stops every test, so it imports only what the marker rule needs.

# --------------------------------------------------------------------------- markers

#: kinds of test that are slow by nature: each of these markers implies ``slow``
SLOW_KINDS = ("cli", "resume", "dask", "postgres", "chromium")


@pytest.hookimpl(tryfirst=True)  # before -m deselects: `-m "not slow"` sees the added marks
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.get_closest_marker("slow") is None and any(item.get_closest_marker(kind) for kind in SLOW_KINDS):
            item.add_marker(pytest.mark.slow)
    if hasattr(config, "workerinput"):
        # A pytest-xdist worker. The resume tests take minutes (most of `make test`): put them
        # first, so that with --dist loadgroup --no-loadscope-reorder (the Makefile) each worker
        # starts with one of them and the other tests fill in around them. Stable: the rest
        # keep their order (the xdist_group("built") tests of test_build.py depend on it).
        items.sort(key=lambda item: item.get_closest_marker("resume") is None)


# --------------------------------------------------------------------------- the tiny run

TINY_RUN = """
[run]
name = "tiny"
seed = 5

[simulate]
revolutions = 24
transient_revolutions = 1

[simulate.wind]
duration = 60.0
time_step = 0.1

[simulate.scenarios]
severities_percent = [16.0]
wind = ["steady", "turbulent"]

[simulate.scenarios.internal_settings]
first = [0.01, 0.004, 0.002]
second = [0.02, 0.001, 0.009]

[simulate.sensor]
sample_rate = 20000.0
outputs = ["acceleration", "shaft_angle"]

[features]
methods = ["fourier", "tsa"]

[features.windows]
delay_revolutions = 3
extra_samples = 1000
levels = 3

[detect]
detectors = ["logistic"]
feature_sets = ["fourier"]
protocols = ["grouped_cv"]
n_boot = 0
"""


@pytest.fixture(scope="session")
def tiny_run_toml() -> str:
    """The tiny run config as TOML text: 2 settings x 1 severity x 2 winds, healthy and cracked."""
    return TINY_RUN


@pytest.fixture(scope="module")
def tiny_run_config(tmp_path_factory: pytest.TempPathFactory, tiny_run_toml: str) -> Path:
    """The tiny run config written to a file of its own (one per test module)."""
    path = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    path.write_text(tiny_run_toml)
    return path


# --------------------------------------------------------------------------- synthetic features tables

#: the feature columns of ``synthetic_frame`` that carry the damage, first in the table
INFORMATIVE = ("wavelet.3.damage_index", "mrdmd.2.damage_index", "fourier.1.sideband_sum")


def _synthetic_frame(effect: float = 8.0, windows: int = 2, seed: int = 0, **kw) -> pd.DataFrame:
    from gearcm.detect.synthetic import SyntheticParams, synthetic_features

    params = SyntheticParams(
        windows=windows,
        informative=INFORMATIVE,
        noise_features=(("mrdmd", 4), ("wavelet", 4), ("fourier", 3)),
        effect=effect,
        seed=seed,
        **kw,
    )
    return synthetic_features(params)


def _write_table(
    path: Path, frame: pd.DataFrame, config_hash: str = "a" * 64, features_config: dict | None = None
) -> Path:
    from gearcm.pipelines.formats.tables import write_features_table

    provenance = {
        "gearcm.version": "test",
        "gearcm.dataset_manifest_sha256": "0" * 64,
        "gearcm.dataset_config_hash": "1" * 64,
        "gearcm.features_config_hash": config_hash,
        "gearcm.features_config": json.dumps(features_config or {}, sort_keys=True),
    }
    return write_features_table(frame, provenance, path)


@pytest.fixture(scope="session")
def informative_columns() -> tuple[str, ...]:
    """The informative feature columns of ``synthetic_frame``, in table order."""
    return INFORMATIVE


@pytest.fixture(scope="session")
def synthetic_frame() -> Callable[..., pd.DataFrame]:
    """``synthetic_frame(effect=8.0, windows=2, seed=0, **SyntheticParams fields)``: a features
    table of the paper's grid (36 recordings) whose ``informative_columns`` carry the damage,
    with 4 mrdmd, 4 wavelet and 3 fourier noise columns."""
    return _synthetic_frame


@pytest.fixture(scope="session")
def write_table() -> Callable[..., Path]:
    """``write_table(path, frame, config_hash="a" * 64, features_config=None)``: ``frame`` as a
    Parquet features table with the features stage's provenance metadata; returns ``path``."""
    return _write_table
