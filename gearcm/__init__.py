"""gearcm: gearbox condition monitoring, from physics-based simulation to damage detection.

The stages are sub-packages: :mod:`gearcm.simulate`, :mod:`gearcm.features` and
:mod:`gearcm.detect` are pure libraries (arrays in, arrays and tables out);
:mod:`gearcm.pipelines` owns configs, files, runs, the history and the ``gearcm`` CLI.

This module is the notebook API: the few functions a session needs, each the one the CLI
itself calls (docs/api.md walks through a session). Its names load on first use, so that
``import gearcm`` stays cheap.

Configs and runs
    :func:`load_config`, :func:`run`, :func:`simulate_recording`
Features
    :class:`FeatureParams`, :class:`WindowFeatures`, :class:`WindowSpec`
Detection on a features table (a pandas DataFrame)
    :func:`feature_sets`, :func:`select`, :func:`cracked_labels`, :func:`physical_groups`,
    :func:`make_detector`, :func:`aggregate_by_recording`, :func:`evaluate`
Errors
    :class:`GearcmError`, :class:`ConfigError`, :class:`DataError`

Examples
--------
>>> import gearcm
>>> gearcm.FeatureParams().methods
('mrdmd', 'wavelet', 'fourier', 'tsa', 'emd')
>>> detector = gearcm.make_detector("threshold")
>>> type(detector).__name__
'ThresholdDetector'
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

try:
    __version__ = version("gearcm")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0+unknown"

#: public name -> (module, attribute)
_API = {
    "load_config": ("gearcm.pipelines.config", "load_config"),
    "run": ("gearcm.pipelines.run.pipeline", "run_pipeline"),
    "RunOutcome": ("gearcm.pipelines.run.pipeline", "RunOutcome"),
    "simulate_recording": ("gearcm.pipelines.stages.simulate", "simulate_recording"),
    "FeatureParams": ("gearcm.features.methods", "FeatureParams"),
    "WindowFeatures": ("gearcm.features.methods", "WindowFeatures"),
    "WindowSpec": ("gearcm.features.windows", "WindowSpec"),
    "feature_sets": ("gearcm.detect.features", "feature_sets"),
    "select": ("gearcm.detect.features", "select"),
    "cracked_labels": ("gearcm.detect.groups", "cracked_labels"),
    "physical_groups": ("gearcm.detect.groups", "physical_groups"),
    "make_detector": ("gearcm.detect.detectors", "make_detector"),
    "aggregate_by_recording": ("gearcm.detect.detectors", "aggregate_by_recording"),
    "evaluate": ("gearcm.detect.evaluation", "evaluate"),
    "GearcmError": ("gearcm.pipelines.errors", "GearcmError"),
    "ConfigError": ("gearcm.pipelines.errors", "ConfigError"),
    "DataError": ("gearcm.pipelines.errors", "DataError"),
}

__all__ = [  # the names of _API (tests/test_api.py checks that the two agree)
    "ConfigError",
    "DataError",
    "FeatureParams",
    "GearcmError",
    "RunOutcome",
    "WindowFeatures",
    "WindowSpec",
    "__version__",
    "aggregate_by_recording",
    "cracked_labels",
    "evaluate",
    "feature_sets",
    "load_config",
    "make_detector",
    "physical_groups",
    "run",
    "select",
    "simulate_recording",
]

if TYPE_CHECKING:
    from gearcm.detect.detectors import aggregate_by_recording, make_detector
    from gearcm.detect.evaluation import evaluate
    from gearcm.detect.features import feature_sets, select
    from gearcm.detect.groups import cracked_labels, physical_groups
    from gearcm.features.methods import FeatureParams, WindowFeatures
    from gearcm.features.windows import WindowSpec
    from gearcm.pipelines.config import load_config
    from gearcm.pipelines.errors import ConfigError, DataError, GearcmError
    from gearcm.pipelines.run.pipeline import RunOutcome
    from gearcm.pipelines.run.pipeline import run_pipeline as run
    from gearcm.pipelines.stages.simulate import simulate_recording


def __getattr__(name: str) -> Any:
    if name in _API:
        module, attribute = _API[name]
        value = getattr(importlib.import_module(module), attribute)
        globals()[name] = value  # later look-ups skip this hook
        return value
    raise AttributeError(f"module 'gearcm' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
