"""The detect stage: features table in, trained models, per-recording verdicts and evaluations out.

- :func:`load_detect_section` reads the ``[detect]`` table of a run config (TOML) into a
  :class:`DetectSection` (unknown fields are errors that name the file and the field);
- :func:`train_model` fits one detector on the rows of a features table (all of them, or
  those a ``--where`` filter keeps: :func:`select_rows`) and saves it, atomically, as a model
  bundle (a skops file, :func:`save_model`) with the feature schema, the features config
  hash of the table, the package versions and a training summary;
- :func:`apply_model` scores a features table with a saved model, one row per recording
  (verdict, score, the features that drove it, whether its operating condition lies outside
  the trained range), refusing a table whose feature schema or features config hash differ
  from the model's;
- :func:`evaluate_features` runs :func:`detect.evaluation.evaluate` over the configured
  detectors x feature sets x protocols.

The bundle (a dict of plain Python values, ``format`` = "gearcm-model/2"): detector (fitted),
detector_name, detector_params, feature_set, columns (the detector's feature columns, in
order), conditions (label names the detector normalises for, :mod:`detect.conditions`;
their columns follow the features in the detector's X), condition_ranges ({label: [min, max]}
of the healthy training rows), where (the training rows' filter, or None), schema (every
feature column of the training table: list of [name, dtype]), features_config_hash,
provenance (the table's ``gearcm.*`` metadata), versions (gearcm, numpy, scikit-learn,
pandas, python, skops), training (rows, recordings, cracked/healthy windows, threshold,
in-sample flagged fractions, and how many rows and recordings the filter kept).

Model files are skops files (a zip of a JSON schema and numpy arrays): loading one
constructs only the types :func:`load_model` trusts -- the estimator classes of
``gearcm.detect`` and the few library types they hold -- and refuses any other, naming it,
without constructing anything. Pickle-based files (the joblib models of earlier gearcm
versions) are refused unread: unpickling one can run any code.
"""

from __future__ import annotations

import importlib
import platform
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from gearcm import __version__
from gearcm.detect.conditions import ConditionAwareDetector, condition_values
from gearcm.detect.detectors import DETECTORS, Detector, aggregate_by_recording, make_detector
from gearcm.detect.evaluation import (
    DetectorSpec,
    EvaluationParams,
    EvaluationResult,
    evaluate,
    evaluate_within,
    fold_extrapolation,
    outside_range_note,
    usable_protocols,
)
from gearcm.detect.features import feature_columns, resolve_feature_set, select
from gearcm.detect.groups import cracked_labels, physical_groups
from gearcm.detect.selection import where_mask
from gearcm.pipelines.common import atomic_output
from gearcm.pipelines.config import DetectSection, load_config
from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.formats.tables import read_table

MODEL_FORMAT = "gearcm-model/2"
#: the command that replaces a model file gearcm no longer loads
RETRAIN = "gearcm detect train FEATURES --config C --out MODEL.skops ..."
#: library types that skops does not trust by default and our detectors hold: the dtype of
#: their arrays, the fitted trees of the forests, and the neighbour search structures (and
#: their Euclidean metric) of the local outlier factor
LIBRARY_TYPES = frozenset(
    {
        "numpy.dtype",
        "sklearn.tree._tree.Tree",
        "sklearn.neighbors._kd_tree.KDTree",
        "sklearn.neighbors._ball_tree.BallTree",
        "sklearn.metrics._dist_metrics.EuclideanDistance64",
        "sklearn.metrics._dist_metrics.EuclideanDistance32",
    }
)
#: the packages whose classes a model file may name (resolved only when it names them)
_MODEL_PACKAGE = "gearcm.detect"
_DOTTED = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)+")


def load_detect_section(path: str | Path | None) -> DetectSection:
    """The ``[detect]`` section of the run config ``path`` (defaults when path is None)."""
    return DetectSection() if path is None else load_config(path)[0].detect


# --------------------------------------------------------------------------- helpers


def _schema(frame) -> list[list[str]]:
    return [[c, str(frame[c].dtype)] for c in feature_columns(frame)]


def _versions() -> dict[str, str]:
    import pandas
    import sklearn
    import skops

    return {
        "gearcm": __version__,
        "numpy": np.__version__,
        "scikit-learn": sklearn.__version__,
        "pandas": pandas.__version__,
        "skops": skops.__version__,
        "python": platform.python_version(),
    }


def _plain(value):
    """``value`` with only the types a model file stores as data (an estimator or any other
    object as its repr)."""
    if value is None or isinstance(value, (str, bool, int, float)):
        return value
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return repr(value)


def detector_params(name: str, section: DetectSection, columns: list[str] | None = None) -> dict[str, Any]:
    """Parameters of detector ``name`` taken from the section: the false-alarm rate of the
    novelty and threshold detectors, and the threshold detector's feature (when it is one of
    ``columns``; otherwise the feature is chosen on the training data)."""

    valid = DETECTORS[name]().get_params()
    params: dict[str, Any] = {}
    if "false_alarm_rate" in valid:
        params["false_alarm_rate"] = float(section.false_alarm_rate)
    if name == "threshold" and section.threshold_feature and (columns is None or section.threshold_feature in columns):
        params["feature"] = section.threshold_feature
    return params


def _labels(frame, path, grouping: str = "recording"):

    try:
        y = cracked_labels(frame)
    except ValueError as error:
        raise DataError(f"{path}: cannot read the health labels ({error})") from None
    return y, physical_groups(frame, level=grouping)


def _columns(frame, feature_set: str, path) -> list[str]:

    try:
        columns = resolve_feature_set(frame, feature_set)
    except (ValueError, KeyError) as error:
        raise ConfigError(f"--feature-set {feature_set!r}: {error}") from None
    if not columns:
        raise DataError(f"{path}: feature set {feature_set!r} has no columns in this table")
    return columns


def _n_recordings(frame) -> int | None:
    return int(frame["recording_id"].nunique()) if "recording_id" in frame.columns else None


def select_rows(frame, where: str | None, path) -> tuple[Any, dict[str, Any] | None]:
    """The rows of ``frame`` that the ``--where`` filter keeps (:mod:`detect.selection`), and
    what it kept: {where, n_windows, of_windows, n_recordings, of_recordings} (None without a
    filter). ConfigError for a filter that does not parse or names a label the table lacks;
    DataError when it keeps no row."""
    if where is None:
        return frame, None
    try:
        mask = where_mask(frame, where)
    except ValueError as error:
        raise ConfigError(f"--where: {error}", field="--where") from None
    if not mask.any():
        raise DataError(f"{path}: --where {where!r} keeps none of the {len(frame)} windows", path=path)
    kept = frame.loc[mask]
    return kept, {
        "where": where,
        "n_windows": int(mask.sum()),
        "of_windows": int(len(frame)),
        "n_recordings": _n_recordings(kept),
        "of_recordings": _n_recordings(frame),
    }


def condition_columns(names, frame, path, source: str, *, of_model: bool = False) -> list[str]:
    """The ``label.*`` columns of the condition labels ``names`` (written with or without
    ``label.``). When the table lacks one: ConfigError naming ``source`` (the option or
    field) and the table's labels -- or, ``of_model``, DataError (the table does not fit the
    model file ``source``)."""
    columns = [f"label.{str(n).removeprefix('label.')}" for n in names]
    missing = [c.removeprefix("label.") for c in columns if c not in frame.columns]
    if missing:
        labels = sorted(str(c).removeprefix("label.") for c in frame.columns if str(c).startswith("label."))
        message = f"{path} has no label {missing[0]!r}; its labels are: {', '.join(labels) or '(none)'}"
        if of_model:
            raise DataError(f"{message} (the model {source} was trained with it as a condition)", path=path)
        raise ConfigError(f"{source}: {message}", field=source)
    return list(dict.fromkeys(columns))


def _condition_matrix(frame, conditions: list[str], path) -> np.ndarray:
    """The condition columns as numbers (n, q); DataError naming the row of a value that is
    not a number."""
    try:
        return condition_values(frame, conditions)
    except ValueError as error:
        raise DataError(f"{path}: {error}") from None


def _design(frame, columns: list[str], conditions: list[str], path):
    """The detector's X: the feature columns, then the condition columns as numbers; and the
    conditions (n, q)."""
    import pandas as pd

    try:
        X = pd.DataFrame(select(frame, columns), columns=columns)
    except ValueError as error:
        raise DataError(f"{path}: {error}") from None
    C = _condition_matrix(frame, conditions, path)
    for j, column in enumerate(conditions):
        X[column] = C[:, j]
    return X, C


# --------------------------------------------------------------------------- model files


def save_model(bundle: dict[str, Any], out_path: str | Path) -> None:
    """Write ``bundle`` (plain Python values, numpy arrays and the fitted detector) to
    ``out_path`` as a skops file, atomically."""
    import skops.io

    out_path = Path(out_path)
    if out_path.parent and not out_path.parent.exists():
        out_path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(out_path) as fh:
        skops.io.dump(bundle, fh, compression=zipfile.ZIP_DEFLATED)


def trusted_model_type(name: str) -> bool:
    """Whether a model file may construct the type ``name`` (a dotted "module.Class" as
    skops.io.get_untrusted_types reports it): a class defined in ``gearcm.detect`` (the
    detectors and their parts: our own code) or one of :data:`LIBRARY_TYPES`. Nothing else
    -- in particular no function (builtins.eval, os.system, subprocess.*): skops calls some
    of the types it constructs."""
    if name in LIBRARY_TYPES:
        return True
    if not _DOTTED.fullmatch(name) or not name.startswith(_MODEL_PACKAGE + "."):
        return False
    module_name, _, attr = name.rpartition(".")
    try:  # our own package: importing one of its modules runs no code from the file
        obj = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError):
        return False
    return isinstance(obj, type) and obj.__module__ == module_name


def _file_kind(path: Path) -> str:
    """ "skops" (a zip), "pickle" (a pickle or a joblib file: a protocol 2-5 opcode, joblib's
    "ZF" header, or a zlib (RFC 1950 header), gzip, bz2, xz or lz4 stream, joblib's
    compressors) or "other", from the first bytes."""
    with path.open("rb") as fh:
        head = fh.read(8)
    if head.startswith(b"PK\x03\x04"):
        return "skops"
    pickle_head = len(head) >= 2 and head[0] == 0x80 and 2 <= head[1] <= 5
    zlib_head = len(head) >= 2 and head[0] & 0x0F == 8 and head[0] >> 4 <= 7 and (head[0] << 8 | head[1]) % 31 == 0
    compressed = head.startswith((b"ZF", b"\x1f\x8b", b"BZh", b"\xfd7zXZ", b"\x04\x22\x4d\x18"))
    return "pickle" if pickle_head or zlib_head or compressed else "other"


def load_model(model_path: str | Path) -> dict[str, Any]:
    """A model bundle written by :func:`train_model`; DataError when missing, unreadable,
    foreign, a pickle, or naming a type :func:`trusted_model_type` refuses (nothing of such a
    file is constructed)."""
    import skops.io

    path = Path(model_path)
    if not path.is_file():
        raise DataError(f"{path}: model file not found")
    kind = _file_kind(path)
    if kind == "pickle":
        raise DataError(
            f"{path}: is a joblib model file from an earlier gearcm; those are pickles and can run code, so gearcm "
            f"no longer loads them; retrain with `{RETRAIN}`",
            path=path,
        )
    if kind != "skops":
        raise DataError(f"{path}: not a gearcm model file (a .skops file written by `gearcm detect train`)", path=path)
    try:
        untrusted = skops.io.get_untrusted_types(file=path)
    except Exception as error:  # zipfile, json and skops raise many types for a corrupt file
        raise DataError(f"{path}: not a readable gearcm model file ({type(error).__name__}: {error})") from None
    refused = [t for t in untrusted if not trusted_model_type(t)]
    if refused:
        raise DataError(
            f"{path}: refused: the model file names the type(s) {', '.join(refused)}, which are not gearcm "
            "detectors or their parts; loading it could run code",
            path=path,
        )
    try:
        bundle = skops.io.load(path, trusted=untrusted)
    except Exception as error:  # a corrupt member, an array that does not load, ...
        raise DataError(f"{path}: not a readable gearcm model file ({type(error).__name__}: {error})") from None
    if not isinstance(bundle, dict) or bundle.get("format") != MODEL_FORMAT or "detector" not in bundle:
        raise DataError(f"{path}: not a gearcm model file (expected format {MODEL_FORMAT})")
    problem = _bundle_problem(bundle)
    if problem:
        raise DataError(f"{path}: not a usable gearcm model file ({MODEL_FORMAT}): {problem}", path=path)
    return bundle


def _strings(value) -> bool:
    return isinstance(value, list) and all(isinstance(item, str) for item in value)


def _bundle_problem(bundle: dict[str, Any]) -> str:
    """What makes a loaded bundle unusable by :func:`apply_model` ("" when nothing): a key of
    the module docstring's bundle that :func:`apply_model` reads is missing or of the wrong
    kind, or the detector is not a fitted gearcm detector matching the bundle's conditions."""
    required = ("detector", "columns", "conditions", "condition_ranges", "schema", "features_config_hash")
    missing = [key for key in required if key not in bundle]
    if missing:
        return f"it lacks the key(s) {', '.join(missing)}"
    detector, conditions, ranges = bundle["detector"], bundle["conditions"], bundle["condition_ranges"]
    if not isinstance(detector, (Detector, ConditionAwareDetector)):
        return f"its detector is of type {type(detector).__name__!r}, not a gearcm detector"
    if not hasattr(detector, "threshold_"):
        return f"its detector ({type(detector).__name__}) is not fitted"
    if not _strings(bundle["columns"]) or not bundle["columns"]:
        return "its columns are not a list of feature names"
    schema = bundle["schema"]
    if not isinstance(schema, list) or not all(
        isinstance(item, list) and _strings(item) and len(item) == 2 for item in schema
    ):
        return "its schema is not a list of [name, dtype] pairs"
    if not isinstance(bundle["features_config_hash"], str):
        return "its features_config_hash is not a text"
    if not _strings(conditions):
        return "its conditions are not a list of label names"
    if bool(conditions) != isinstance(detector, ConditionAwareDetector):
        return (
            f"its conditions {conditions} do not match its detector ({type(detector).__name__}, "
            f"{'not ' if conditions else ''}condition-aware)"
        )
    if not isinstance(ranges, dict) or not all(
        isinstance(ranges.get(c), list)
        and len(ranges[c]) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in ranges[c])
        for c in conditions
    ):
        return "its condition_ranges do not give [min, max] for every condition"
    return ""


# --------------------------------------------------------------------------- train / apply


def train_model(
    features_path: str | Path,
    section: DetectSection,
    out_path: str | Path,
    detector: str = "logistic",
    feature_set: str = "wavelet",
    *,
    where: str | None = None,
    conditions: list[str] | None = None,
) -> dict[str, Any]:
    """Fit ``detector`` on the rows of the features table that ``where`` keeps (all rows
    when None; :mod:`detect.selection`) and save the bundle to ``out_path`` atomically
    (module docstring). ``conditions``: label names the detector normalises for
    (:class:`detect.conditions.ConditionAwareDetector`); None takes ``section.condition``.
    Returns the bundle's summary (everything but the fitted detector)."""
    if detector not in DETECTORS:
        raise ConfigError(f"--detector: unknown detector {detector!r}; expected one of {sorted(DETECTORS)}")
    frame, provenance = read_table(features_path)
    source = "--condition" if conditions is not None else "detect.condition"
    cond_columns = condition_columns(
        section.condition if conditions is None else conditions, frame, features_path, source
    )
    columns = _columns(frame, feature_set, features_path)
    frame, kept = select_rows(frame, where, features_path)
    y, groups = _labels(frame, features_path)
    params = detector_params(detector, section, columns)
    model = make_detector(detector, conditions=tuple(cond_columns), **params)
    X, _ = _design(frame, columns, cond_columns, features_path)
    try:
        model.fit(X, y, groups=groups)
    except ValueError as error:
        raise DataError(f"{features_path}: cannot fit {detector} on feature set {feature_set!r}: {error}") from None
    verdict = model.predict(X)
    inner = model.detector_ if cond_columns else model
    ranges = getattr(model, "condition_range_", {})
    summary = {
        "format": MODEL_FORMAT,
        "detector_name": detector,
        "detector_params": _plain(inner.get_params()),
        "feature_set": feature_set,
        "columns": columns,
        "conditions": [c.removeprefix("label.") for c in cond_columns],
        "condition_ranges": {c.removeprefix("label."): [float(lo), float(hi)] for c, (lo, hi) in ranges.items()},
        "where": where,
        "schema": _schema(frame),
        "features_config_hash": provenance.get("gearcm.features_config_hash", ""),
        "provenance": _plain(provenance),
        "versions": _versions(),
        "training": {
            "features_path": str(features_path),
            "n_windows": int(len(frame)),
            "n_recordings": _n_recordings(frame),
            "selected": kept,
            "n_cracked_windows": int(y.sum()),
            "n_healthy_windows": int((1 - y).sum()),
            "threshold": float(model.threshold_),
            "in_sample_detection_rate": float(verdict[y == 1].mean()) if y.any() else None,
            "in_sample_false_alarm_rate": float(verdict[y == 0].mean()) if (1 - y).any() else None,
            "threshold_feature": getattr(inner, "feature_", None),
        },
    }
    save_model({**summary, "detector": model}, out_path)
    return summary


def check_compatible(bundle: dict[str, Any], frame, provenance: dict[str, str], features_path, model_path) -> None:
    """Raise DataError unless the table's feature schema and config hash match the model's."""
    expected = [tuple(item) for item in bundle["schema"]]
    actual = [tuple(item) for item in _schema(frame)]
    problems = []
    if expected != actual:
        exp_names, act_names = [n for n, _ in expected], [n for n, _ in actual]
        missing = [n for n in exp_names if n not in act_names]
        extra = [n for n in act_names if n not in exp_names]
        exp_types, act_types = dict(expected), dict(actual)
        retyped = [
            f"{n} ({exp_types[n]} -> {act_types[n]})"
            for n in exp_names
            if n in act_types and exp_types[n] != act_types[n]
        ]

        def listing(items):
            return ", ".join(items[:10]) + (f", ... ({len(items)} in all)" if len(items) > 10 else "")

        if missing:
            problems.append(f"missing columns: {listing(missing)}")
        if extra:
            problems.append(f"extra columns: {listing(extra)}")
        if retyped:
            problems.append(f"columns of another type: {listing(retyped)}")
        if not (missing or extra or retyped):
            problems.append("the feature columns are in another order")
    table_hash = provenance.get("gearcm.features_config_hash", "")
    if table_hash != bundle["features_config_hash"]:
        problems.append(
            f"features config hash {table_hash[:12] or '(none)'} differs from the model's "
            f"{bundle['features_config_hash'][:12] or '(none)'} (the features were computed with another [features] config)"
        )
    if problems:
        raise DataError(
            f"{features_path}: does not match the features the model {model_path} was trained on: "
            + "; ".join(problems)
        )


def apply_model(model_path: str | Path, features_path: str | Path, *, top_k: int = 3, where: str | None = None):
    """Verdicts per recording of the features table (the rows ``where`` keeps, all when
    None) from the saved model.

    Returns a DataFrame, one row per recording_id (order of first appearance): n_windows,
    verdict ("cracked" / "healthy", the majority of window verdicts), flagged_fraction,
    score (mean window decision value, score - threshold: > 0 leans to "cracked"),
    max_score, drivers (the ``top_k`` features with the largest mean contribution over the
    recording's windows, "name (contribution)" joined by "; "), driver_features (list of
    names), outside_training ("" or how the recording's operating condition leaves the
    range the model was trained on, e.g. "load_percent 40 above the trained 0-20"; always
    "" for a model without conditions), and label.health / label.scenario when the table
    has them.
    """
    import pandas as pd

    bundle = load_model(model_path)
    frame, provenance = read_table(features_path)
    check_compatible(bundle, frame, provenance, features_path, model_path)
    if "recording_id" not in frame.columns:
        raise DataError(f"{features_path}: the features table has no recording_id column")
    conditions = condition_columns(bundle.get("conditions", []), frame, features_path, str(model_path), of_model=True)
    frame, _ = select_rows(frame, where, features_path)
    model = bundle["detector"]
    columns = bundle["columns"]
    X, C = _design(frame, columns, conditions, features_path)
    try:
        decision = model.decision_function(X)
        verdict = (decision > 0).astype(int)
        explained = model.explain(X, top_k=max(int(top_k), 1) * 3)
        outside = model.outside_range(X) if conditions else np.zeros(len(frame), dtype=bool)
    except ValueError as error:
        raise DataError(f"{features_path}: cannot score with the model {model_path}: {error}") from None
    out = aggregate_by_recording(frame, decision, verdict)
    recordings = frame["recording_id"].to_numpy()
    explained["recording_id"] = recordings[explained["row"].to_numpy()]
    drivers = {}
    for rec, block in explained.groupby("recording_id", sort=False):
        n_rows = block["row"].nunique()
        mean = (block.groupby("feature")["contribution"].sum() / n_rows).sort_values(ascending=False)
        top = mean.head(int(top_k))
        drivers[rec] = [(name, float(value)) for name, value in top.items()]
    ranges = bundle.get("condition_ranges", {})
    notes = {}
    for rec in np.unique(recordings[outside]):
        rows = outside & (recordings == rec)
        parts = [
            outside_range_note(c.removeprefix("label."), C[rows, j], *ranges[c.removeprefix("label.")])
            for j, c in enumerate(conditions)
        ]
        notes[rec] = "; ".join(n for n in parts if n)
    result = pd.DataFrame(
        {
            "recording_id": out["recording_id"],
            "n_windows": out["n_windows"].astype(int),
            "verdict": np.where(out["verdict_majority"] == 1, "cracked", "healthy"),
            "flagged_fraction": out["flagged_fraction"].astype(float),
            "score": out["mean_score"].astype(float),
            "max_score": out["max_score"].astype(float),
        }
    )
    result["drivers"] = ["; ".join(f"{n} ({v:+.3g})" for n, v in drivers.get(r, [])) for r in result["recording_id"]]
    result["driver_features"] = [[n for n, _ in drivers.get(r, [])] for r in result["recording_id"]]
    result["outside_training"] = [notes.get(r, "") for r in result["recording_id"]]
    for column in ("label.health", "label.scenario"):
        if column in out.columns:
            result[column] = out[column].to_numpy()
    return result


# --------------------------------------------------------------------------- evaluate


def evaluate_features(
    features_path: str | Path,
    section: DetectSection,
    *,
    frame=None,
    n_jobs: int | None = 1,
    conditions: list[str] | None = None,
):
    """:func:`detect.evaluation.evaluate` of the configured detectors x feature sets x
    protocols on the features table (or on ``frame``, e.g. the rows of a ``--where``
    filter: :func:`select_rows`), in ``n_jobs`` processes (None: one per core; the
    results do not depend on it). A protocol the table cannot support (e.g. one wind
    only) is left out and listed in ``failures`` with the reason. The threshold detector
    uses ``section.threshold_feature`` on the feature sets that contain it and is evaluated
    on those only (on every set, choosing its feature on the training rows, when no set has
    it). ``conditions`` (label names; None: ``section.condition``): every detector learns
    the healthy baseline over them (:mod:`detect.conditions`), and the folds table gets
    ``n_test_outside`` and ``outside_training`` (:func:`detect.evaluation.fold_extrapolation`:
    test rows outside the fold's healthy training range)."""
    import pandas as pd

    if frame is None:
        frame, _ = read_table(features_path)
    source = "--condition" if conditions is not None else "detect.condition"
    cond_columns = condition_columns(
        section.condition if conditions is None else conditions, frame, features_path, source
    )
    y, groups = _labels(frame, features_path, section.grouping)
    if y.sum() == 0 or y.sum() == len(y):
        raise DataError(f"{features_path}: evaluation needs healthy and cracked windows")
    protocols, skipped = usable_protocols(frame, section.protocols, y, groups)
    if not protocols:
        reasons = "; ".join(f"{s['protocol']}: {s['reason']}" for s in skipped)
        raise DataError(f"{features_path}: no evaluation protocol can run on this table ({reasons})")
    params = EvaluationParams(n_boot=section.n_boot, seed=section.seed, n_jobs=n_jobs, grouping=section.grouping)
    sets_columns = {}
    for fs in section.feature_sets:
        try:
            sets_columns[fs] = resolve_feature_set(frame, fs)
        except (ValueError, KeyError):
            sets_columns[fs] = []
    runs = []
    conds = tuple(cond_columns)
    others = [
        DetectorSpec.of(d, label=d, conditions=conds, **detector_params(d, section))
        for d in section.detectors
        if d != "threshold"
    ]
    if others:
        runs.append((others, list(section.feature_sets)))
    if "threshold" in section.detectors:
        feature = section.threshold_feature
        with_feature = [fs for fs, cols in sets_columns.items() if feature and feature in cols]
        threshold_params = detector_params("threshold", section) if with_feature else {}
        threshold_params["false_alarm_rate"] = float(section.false_alarm_rate)
        spec = DetectorSpec.of("threshold", label="threshold", conditions=conds, **threshold_params)
        runs.append(([spec], with_feature or list(section.feature_sets)))
    try:
        results = [
            evaluate(frame, detectors=specs, feature_sets=sets, protocols=protocols, y=y, params=params)
            for specs, sets in runs
        ]
    except ValueError as error:
        raise DataError(f"{features_path}: cannot evaluate this table: {error}") from None
    metrics = pd.concat([r.metrics for r in results], ignore_index=True)
    scores = pd.concat([r.scores for r in results], ignore_index=True)
    failures = pd.concat(
        [r.failures for r in results] + [pd.DataFrame(skipped, columns=results[0].failures.columns)], ignore_index=True
    )
    per_scenario = pd.concat([r.per_scenario for r in results], ignore_index=True)
    condition_scores = None
    if section.train_within:
        condition_scores, within_failures = _evaluate_within(frame, features_path, section, runs, protocols, y, params)
        failures = pd.concat([failures, within_failures], ignore_index=True)
    folds = results[0].folds
    if cond_columns:
        folds = _fold_extrapolation(frame, features_path, folds, protocols, cond_columns, y, groups, params)
    return EvaluationResult(
        metrics=metrics,
        scores=scores,
        per_scenario=per_scenario,
        folds=folds,
        failures=failures,
        params=params,
        condition_scores=condition_scores,
    )


def _fold_extrapolation(frame, features_path, folds, protocols, conditions, y, groups, params):
    """The folds table with n_test_outside and outside_training
    (:func:`detect.evaluation.fold_extrapolation`) of each (protocol, fold)."""
    C, names = _condition_matrix(frame, conditions, features_path), [c.removeprefix("label.") for c in conditions]
    notes = {}
    reset = frame.reset_index(drop=True)  # the positions evaluate() splits
    for protocol in protocols:
        fold_list = params.folds(reset, protocol, y, groups)
        for fold, note in zip(fold_list, fold_extrapolation(C, names, y, fold_list), strict=True):
            notes[(protocol, fold.name)] = note
    keys = list(zip(folds["protocol"], folds["fold"], strict=True))
    return folds.assign(
        n_test_outside=[notes.get(k, (0, ""))[0] for k in keys],
        outside_training=[notes.get(k, (0, ""))[1] for k in keys],
    )


def _evaluate_within(frame, features_path, section: DetectSection, runs, protocols, y, params):
    """The detectability map's evaluation: each run of :func:`evaluate_features` again within
    each combination of ``section.train_within``'s labels, under the map's protocols."""
    import pandas as pd

    from gearcm.detect.detectability import MAP_PROTOCOLS

    columns = [f"label.{name}" for name in section.train_within]
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise DataError(
            f"{features_path}: detect.train_within: the table has no {', '.join(missing)} column; "
            f"its labels are {sorted(c.removeprefix('label.') for c in frame.columns if c.startswith('label.'))}"
        )
    map_protocols = [p for p in protocols if p in MAP_PROTOCOLS]
    parts = [
        evaluate_within(frame, columns, detectors=specs, feature_sets=sets, protocols=map_protocols, y=y, params=params)
        for specs, sets in runs
    ]
    return pd.concat([s for s, _ in parts], ignore_index=True), pd.concat([f for _, f in parts], ignore_index=True)
