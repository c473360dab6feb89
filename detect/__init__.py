"""Damage detection on features tables: feature sets, detectors, leakage-free evaluation.

A pure library: pandas DataFrames / numpy arrays and frozen-dataclass parameters in,
arrays / DataFrames / dataclasses out; no file I/O, no global state.

- :mod:`detect.features`: feature sets of a table and the design matrix (NaN policy);
- :mod:`detect.groups`: labels, physical-recording groups (the CV unit), twin handling;
- :mod:`detect.conditions`: condition-aware detection (a healthy baseline over load/speed);
- :mod:`detect.thresholds`: conformal and Youden thresholds, calibration-set sizes;
- :mod:`detect.detectors`: supervised, novelty and threshold detectors with one contract
  (score higher = more damaged, verdicts at training-chosen thresholds, explanations);
- :mod:`detect.forests`: scikit-learn's random and isolation forests fitted and scored
  without the per-tree overhead (the same trees, the same scores);
- :mod:`detect.metrics`: metrics with cluster-bootstrap intervals;
- :mod:`detect.evaluation`: protocols, ``evaluate``, per-scenario and per-level tables;
- :mod:`detect.synthetic`: synthetic tables with the paper grid's twin structure.
"""

from .conditions import ConditionAwareDetector, condition_values
from .detectability import best_detector_per_feature_set, detectability_map, minimum_detectable_severity
from .detectors import DETECTORS, CalibrationSizeError, ThresholdDetector, aggregate_by_recording, make_detector
from .evaluation import (
    PROTOCOLS,
    DetectorSpec,
    EvaluationParams,
    EvaluationResult,
    evaluate,
    evaluate_by_frame,
    metric_by,
    protocol_folds,
)
from .features import feature_sets, resolve_feature_set, select
from .groups import check_no_leakage, cracked_labels, deduplicate_twins, physical_groups

__all__ = [
    "DETECTORS",
    "PROTOCOLS",
    "DetectorSpec",
    "EvaluationParams",
    "EvaluationResult",
    "ThresholdDetector",
    "CalibrationSizeError",
    "ConditionAwareDetector",
    "condition_values",
    "aggregate_by_recording",
    "best_detector_per_feature_set",
    "check_no_leakage",
    "cracked_labels",
    "deduplicate_twins",
    "detectability_map",
    "evaluate",
    "evaluate_by_frame",
    "feature_sets",
    "make_detector",
    "metric_by",
    "minimum_detectable_severity",
    "physical_groups",
    "protocol_folds",
    "resolve_feature_set",
    "select",
]
