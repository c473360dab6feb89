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
    :class:`FeatureParams`, :class:`WindowFeatures`, :class:`WindowSpec`,
    :func:`track_shaft_angle` (the shaft angle without a tachometer)
Detection on a features table (a pandas DataFrame)
    :func:`feature_sets`, :func:`select`, :func:`cracked_labels`, :func:`physical_groups`,
    :func:`where_mask`, :func:`condition_values`, :func:`make_detector`,
    :func:`aggregate_by_recording`, :func:`evaluate`
Model files (what ``gearcm detect train`` / ``apply`` call)
    :func:`train_model`, :func:`apply_model`
Errors
    :class:`GearcmError`, :class:`ConfigError`, :class:`DataError`

Examples
--------
A tiny run: three gear settings, one crack severity, steady wind, Fourier features.

>>> import tempfile, pathlib
>>> import gearcm
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> _ = (folder / "tiny.toml").write_text('''
... [run]
... name = "tiny"
... [simulate]
... revolutions = 24
... transient_revolutions = 1
... [simulate.scenarios]
... severities_percent = [16.0]
... wind = ["steady"]
... [simulate.sensor]
... sample_rate = 20000.0
... outputs = ["acceleration", "shaft_angle"]
... [features]
... methods = ["fourier"]
... [features.windows]
... delay_revolutions = 3
... extra_samples = 1000
... levels = 3
... [detect]
... detectors = ["logistic"]
... feature_sets = ["fourier"]
... protocols = ["grouped_cv"]
... n_boot = 0
... ''')
>>> config, _ = gearcm.load_config(folder / "tiny.toml", overrides=["detect.seed=1"])
>>> config.detect.seed, len(config.simulate.scenarios.internal_settings)
(1, 3)

One recording to arrays, and its features:

>>> job, record = gearcm.simulate_recording(config, "first-sev16-steady-r0-cracked")
>>> job.health, round(record.sample_rate, 6), sorted(record.channels)
('cracked', 20000.0, ['acceleration', 'shaft_angle'])
>>> calculator = gearcm.WindowFeatures(config.features.params(), record.sample_rate,
...                                    job.physical.shaft_frequency, job.physical.teeth_driving)
>>> table = calculator.table(record.channels["acceleration"])
>>> len(table) > 0 and "fourier.1.sideband_ratio" in table
True

The whole run, cached, with its evaluation in the history (``OUT/history.sqlite``):

>>> outcome = gearcm.run(folder / "tiny.toml", out=folder / "run")
>>> outcome.ran, outcome.history_run
(['simulate', 'features', 'evaluate'], 1)
>>> gearcm.run(folder / "tiny.toml", out=folder / "run").ran  # nothing changed
[]

Detectors on the features table:

>>> import pandas as pd
>>> frame = pd.read_parquet(outcome.out / "features" / "features.parquet")
>>> X, y = gearcm.select(frame, gearcm.feature_sets(frame)["fourier"]), gearcm.cracked_labels(frame)
>>> detector = gearcm.make_detector("logistic").fit(X, y)
>>> detector.predict(X).shape == y.shape
True
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import Any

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
    "track_shaft_angle": ("gearcm.features.order_tracking", "track_shaft_angle"),
    "feature_sets": ("gearcm.detect.features", "feature_sets"),
    "select": ("gearcm.detect.features", "select"),
    "cracked_labels": ("gearcm.detect.groups", "cracked_labels"),
    "physical_groups": ("gearcm.detect.groups", "physical_groups"),
    "where_mask": ("gearcm.detect.selection", "where_mask"),
    "condition_values": ("gearcm.detect.conditions", "condition_values"),
    "make_detector": ("gearcm.detect.detectors", "make_detector"),
    "aggregate_by_recording": ("gearcm.detect.detectors", "aggregate_by_recording"),
    "evaluate": ("gearcm.detect.evaluation", "evaluate"),
    "train_model": ("gearcm.pipelines.stages.detect", "train_model"),
    "apply_model": ("gearcm.pipelines.stages.detect", "apply_model"),
    "GearcmError": ("gearcm.pipelines.errors", "GearcmError"),
    "ConfigError": ("gearcm.pipelines.errors", "ConfigError"),
    "DataError": ("gearcm.pipelines.errors", "DataError"),
}

__all__ = ["__version__", *_API]


def __getattr__(name: str) -> Any:
    if name in _API:
        module, attribute = _API[name]
        value = getattr(importlib.import_module(module), attribute)
        globals()[name] = value  # later look-ups skip this hook
        return value
    raise AttributeError(f"module 'gearcm' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
