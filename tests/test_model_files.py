"""Model files: skops bundles that round-trip every detector, and the refusal of files that could run code."""

from __future__ import annotations

import io
import json
import pickle
import zipfile
from fractions import Fraction
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from gearcm.detect.detectors import DETECTORS, make_detector
from gearcm.detect.features import resolve_feature_set, select
from gearcm.detect.groups import cracked_labels, physical_groups
from gearcm.pipelines.cli import app
from gearcm.pipelines.errors import DataError
from gearcm.pipelines.stages.detect import (
    MODEL_FORMAT,
    DetectSection,
    load_model,
    save_model,
    train_model,
    trusted_model_type,
)


@pytest.fixture(scope="module")
def training(synthetic_frame):
    # 144 windows of 14 features: enough rows for the local outlier factor to build a k-d tree
    frame = synthetic_frame(effect=3.0, windows=4)
    frame["label.load_percent"] = np.where(frame["label.wind"] == "steady", "0", "20")
    columns = resolve_feature_set(frame, "all")
    X = pd.DataFrame(select(frame, columns), columns=columns)
    return frame, X, cracked_labels(frame), physical_groups(frame)


def bundle_of(model) -> dict:
    """A bundle with every key :func:`load_model` requires (the detector's own conditions)."""
    ranges = {c.removeprefix("label."): [lo, hi] for c, (lo, hi) in getattr(model, "condition_range_", {}).items()}
    return {
        "format": MODEL_FORMAT,
        "detector": model,
        "columns": ["a"],
        "schema": [["a", "float64"]],
        "features_config_hash": "",
        "conditions": list(ranges),
        "condition_ranges": ranges,
        "where": None,
    }


def plain(value) -> bool:
    """Whether ``value`` holds only JSON-like Python values (no pandas, no arbitrary objects)."""
    if isinstance(value, dict):
        return all(isinstance(k, str) and plain(v) for k, v in value.items())
    if isinstance(value, list):
        return all(plain(v) for v in value)
    return value is None or isinstance(value, (str, bool, int, float))


# --------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("name", sorted(DETECTORS))
def test_every_detector_round_trips_with_the_same_decisions(tmp_path, training, name):
    _, X, y, groups = training
    model = make_detector(name).fit(X, y, groups=groups)
    path = tmp_path / f"{name}.skops"
    save_model(bundle_of(model), path)
    if name == "lof":  # the neighbour search structure is in the file, and trusted
        import skops.io

        assert "sklearn.neighbors._kd_tree.KDTree" in skops.io.get_untrusted_types(file=path)
    loaded = load_model(path)["detector"]
    assert type(loaded) is type(model) and loaded is not model
    assert np.array_equal(loaded.decision_function(X), model.decision_function(X))
    assert loaded.threshold_ == model.threshold_
    assert loaded.explain(X, top_k=2).equals(model.explain(X, top_k=2))


def test_a_condition_aware_detector_round_trips_with_its_ranges(tmp_path, training):
    frame, X, y, groups = training
    Xc = X.assign(**{"label.load_percent": frame["label.load_percent"].astype(float).to_numpy()})
    model = make_detector("mahalanobis", conditions=("label.load_percent",)).fit(Xc, y, groups=groups)
    save_model(bundle_of(model), tmp_path / "c.skops")
    loaded = load_model(tmp_path / "c.skops")["detector"]
    assert loaded.condition_range_ == model.condition_range_ == {"label.load_percent": (0.0, 20.0)}
    assert np.array_equal(loaded.decision_function(Xc), model.decision_function(Xc))
    shifted = Xc.assign(**{"label.load_percent": 40.0})
    assert loaded.outside_range(shifted).all() and not loaded.outside_range(Xc).any()


def test_a_trained_bundle_holds_plain_data_and_no_pickle(tmp_path, training, write_table):
    frame = training[0]
    table = write_table(tmp_path / "f.parquet", frame)
    model = tmp_path / "m.skops"
    train_model(table, DetectSection(), model, detector="isolation_forest", conditions=["load_percent"])
    bundle = load_model(model)
    assert bundle["conditions"] == ["load_percent"] and bundle["condition_ranges"] == {"load_percent": [0.0, 20.0]}
    assert plain({k: v for k, v in bundle.items() if k != "detector"})
    with zipfile.ZipFile(model) as archive:
        arrays = [n for n in archive.namelist() if n.endswith(".npy")]
        assert arrays and set(archive.namelist()) == {"schema.json", *arrays}
        for name in arrays:  # every array loads without unpickling anything
            np.load(io.BytesIO(archive.read(name)), allow_pickle=False)


# --------------------------------------------------------------------------- refusals


@pytest.fixture()
def good_file(tmp_path, training) -> Path:
    _, X, y, groups = training
    path = tmp_path / "good.skops"
    save_model(bundle_of(make_detector("threshold").fit(X, y, groups=groups)), path)
    return path


def craft(src: Path, dst: Path, module: str, name: str, argument: str) -> Path:
    """``src`` with its where replaced by the call ``module.name(argument)``: skops
    constructs such a node by calling the type it names with the arguments."""
    with zipfile.ZipFile(src) as archive:
        members = {n: archive.read(n) for n in archive.namelist()}
    schema = json.loads(members["schema.json"])
    text = {"__class__": "str", "__module__": "builtins", "__loader__": "JsonNode", "is_json": True, "__id__": 3}
    schema["content"]["where"] = {
        "__class__": name,
        "__module__": module,
        "__loader__": "ConstructorFromReduceNode",
        "__id__": 1,
        "content": {
            "__class__": "tuple",
            "__module__": "builtins",
            "__loader__": "TupleNode",
            "__id__": 2,
            "content": [{**text, "content": json.dumps(argument)}],
        },
    }
    members["schema.json"] = json.dumps(schema).encode()
    with zipfile.ZipFile(dst, "w") as archive:
        for member, data in members.items():
            archive.writestr(member, data)
    return dst


@pytest.mark.parametrize(
    ("module", "name", "payload"),
    [
        ("builtins", "eval", lambda marker: f"open({str(marker)!r}, 'w').close()"),
        ("os", "system", lambda marker: f"touch '{marker}'"),
    ],
)
def test_a_skops_file_with_a_payload_is_refused_and_the_payload_does_not_run(
    tmp_path, good_file, module, name, payload
):
    import skops.io

    # the payload is real: skops runs it when told to trust its type
    proof = tmp_path / "proof"
    armed = craft(good_file, tmp_path / "proof.skops", module, name, payload(proof))
    skops.io.load(armed, trusted=skops.io.get_untrusted_types(file=armed))
    assert proof.exists()
    marker = tmp_path / "ran"
    evil = craft(good_file, tmp_path / "evil.skops", module, name, payload(marker))
    with pytest.raises(DataError) as info:
        load_model(evil)
    message = str(info.value)
    assert f"{module}.{name}" in message and "loading it could run code" in message and "refused" in message
    assert not marker.exists()


def test_a_skops_file_of_a_foreign_class_is_refused(tmp_path):
    import skops.io

    path = tmp_path / "foreign.skops"
    skops.io.dump({"format": MODEL_FORMAT, "detector": Fraction(1, 3)}, path)
    assert skops.io.get_untrusted_types(file=path) == ["fractions.Fraction"]
    with pytest.raises(DataError, match=r"names the type\(s\) fractions.Fraction"):
        load_model(path)


@pytest.mark.parametrize(
    ("change", "said"),
    [
        ({"detector": 1}, "its detector is of type 'int', not a gearcm detector"),
        ({"detector": make_detector("threshold")}, "its detector (ThresholdDetector) is not fitted"),
        ({"schema": None}, "its schema is not a list of [name, dtype] pairs"),
        ({"columns": "a"}, "its columns are not a list of feature names"),
        ({"features_config_hash": 3}, "its features_config_hash is not a text"),
        (
            {"conditions": ["load_percent"]},
            "its conditions ['load_percent'] do not match its detector (ThresholdDetector, not condition-aware)",
        ),
        ({"conditions": None}, "its conditions are not a list of label names"),
    ],
)
def test_a_bundle_missing_or_misfilling_a_key_is_refused_naming_the_file(tmp_path, good_file, change, said):
    import skops.io

    bundle = {**load_model(good_file), **change}
    path = tmp_path / "odd.skops"
    skops.io.dump(bundle, path)
    with pytest.raises(DataError) as info:
        load_model(path)
    assert str(info.value) == f"{path}: not a usable gearcm model file ({MODEL_FORMAT}): {said}"
    assert info.value.path == str(path)


def test_cli_apply_of_a_bundle_without_its_keys_is_exit_1_without_traceback(tmp_path, training, write_table):
    import skops.io

    table = write_table(tmp_path / "f.parquet", training[0])
    model = tmp_path / "model.skops"
    skops.io.dump({"format": MODEL_FORMAT, "detector": 1}, model)  # it used to die with KeyError 'schema'
    result = CliRunner().invoke(app, ["detect", "apply", str(model), str(table)])
    out = " ".join(result.output.split())
    assert result.exit_code == 1 and "Traceback" not in out
    assert f"{model}: not a usable gearcm model file ({MODEL_FORMAT}): it lacks the key(s) columns, conditions" in out


class _Payload:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):  # unpickling calls Path.touch(marker)
        return (Path.touch, (self.marker,))


@pytest.mark.parametrize("writer", ["pickle", "joblib", "joblib-compressed"])
def test_a_pickle_or_joblib_file_is_refused_unread(tmp_path, writer):
    import joblib

    proof = tmp_path / "proof"
    pickle.loads(pickle.dumps(_Payload(proof)))
    assert proof.exists()  # the payload is real
    marker = tmp_path / "ran"
    path = tmp_path / "old.joblib"
    if writer == "pickle":
        path.write_bytes(pickle.dumps({"format": "gearcm-model/1", "detector": _Payload(marker)}))
    else:
        joblib.dump({"detector": _Payload(marker)}, path, compress=3 if writer == "joblib-compressed" else 0)
    with pytest.raises(DataError) as info:
        load_model(path)
    message = str(info.value)
    assert message.startswith(f"{path}: is a joblib model file from an earlier gearcm; those are pickles")
    assert "retrain with `gearcm detect train FEATURES --config C --out MODEL.skops ...`" in message
    assert not marker.exists()


def test_the_trusted_types():
    assert trusted_model_type("gearcm.detect.detectors.LogisticDetector")
    assert trusted_model_type("gearcm.detect.conditions.ConditionAwareDetector")
    assert trusted_model_type("numpy.dtype") and trusted_model_type("sklearn.tree._tree.Tree")
    for name in (
        "gearcm.detect.detectors.make_detector",  # a function of ours: skops would call it
        "gearcm.detect.detectors.np",  # a module imported there
        "gearcm.detect.nowhere.Detector",
        "gearcm.pipelines.stages.detect.Path",
        "os.system",
        "builtins.eval",
        "subprocess.Popen",
        "numpy.load",
        "gearcm.detect.detectors.LogisticDetector; import os",
    ):
        assert not trusted_model_type(name), name


def test_cli_apply_of_an_old_model_says_retrain(tmp_path, training, write_table):
    table = write_table(tmp_path / "f.parquet", training[0])
    model = tmp_path / "model.joblib"
    model.write_bytes(pickle.dumps({"format": "gearcm-model/1"}))
    result = CliRunner().invoke(app, ["detect", "apply", str(model), str(table)])
    out = " ".join(result.output.split())
    assert result.exit_code == 1 and "Traceback" not in out
    assert "is a joblib model file from an earlier gearcm" in out and "MODEL.skops" in out
