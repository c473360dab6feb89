"""Protocols over any label: leave_one_out:<label> and forward:<label>[<=<v>] (detect/evaluation.py)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gearcm.detect.evaluation import (
    EvaluationParams,
    check_protocol,
    evaluate,
    fold_extrapolation,
    protocol_folds,
    usable_protocols,
)
from gearcm.detect.groups import cracked_labels, physical_groups
from gearcm.pipelines.config.schema import DetectSection
from gearcm.pipelines.errors import ConfigError
from gearcm.pipelines.stages.detect import evaluate_features

#: a load per (internal setting, wind): constant within each physical recording (the healthy
#: twins share setting and wind); "10" and "10.0" are one value; as text "40" < "5"
LOADS = {
    ("first", "steady"): "0",
    ("first", "turbulent"): "5",
    ("second", "steady"): "10",
    ("second", "turbulent"): "10.0",
    ("third", "steady"): "40",
    ("third", "turbulent"): "5",
}


@pytest.fixture()
def frame(synthetic_frame) -> pd.DataFrame:
    out = synthetic_frame()
    out["label.load_percent"] = [LOADS[k] for k in zip(out["label.internal_setting"], out["label.wind"], strict=True)]
    return out


def loads(frame, rows) -> set[float]:
    return set(frame["label.load_percent"].astype(float).to_numpy()[rows])


def assert_no_recording_split(frame, folds):
    groups = physical_groups(frame)
    for fold in folds:
        assert not set(groups[fold.train]) & set(groups[fold.test]), fold.name


# --------------------------------------------------------------------------- leave_one_out


def test_leave_one_out_over_a_label_is_leave_one_wind_out_for_the_wind(frame):
    generic = protocol_folds(frame, "leave_one_out:wind")
    named = protocol_folds(frame, "leave_one_wind_out")
    assert [f.name for f in generic] == [f.name for f in named] == ["test_wind=steady", "test_wind=turbulent"]
    for a, b in zip(generic, named, strict=True):
        assert np.array_equal(a.train, b.train) and np.array_equal(a.test, b.test)


def test_leave_one_out_folds_in_numeric_order_one_per_number(frame):
    folds = protocol_folds(frame, "leave_one_out:load_percent")
    # numeric order (as text: "0" < "10" < "10.0" < "40" < "5"); "10" and "10.0" one fold
    assert [f.name for f in folds] == [f"test_load_percent={v}" for v in ("0", "5", "10", "40")]
    value = frame["label.load_percent"].astype(float).to_numpy()
    for fold, level in zip(folds, (0.0, 5.0, 10.0, 40.0), strict=True):
        assert np.array_equal(fold.test, np.flatnonzero(value == level))
        assert np.array_equal(fold.train, np.flatnonzero(value != level))
    # each row tested exactly once
    assert np.array_equal(np.sort(np.concatenate([f.test for f in folds])), np.arange(len(frame)))
    assert_no_recording_split(frame, folds)


# --------------------------------------------------------------------------- forward


def test_forward_folds_expand_over_the_numeric_order(frame):
    folds = protocol_folds(frame, "forward:load_percent")
    assert [f.name for f in folds] == ["train_load_percent<=0", "train_load_percent<=5", "train_load_percent<=10"]
    levels = [0.0, 5.0, 10.0, 40.0]
    for j, fold in enumerate(folds):
        assert loads(frame, fold.train) == set(levels[: j + 1])  # everything up to the cut ...
        assert loads(frame, fold.test) == set(levels[j + 1 :])  # ... tested on everything above
        assert np.array_equal(np.sort(np.concatenate([fold.train, fold.test])), np.arange(len(frame)))
    sizes = [f.train.size for f in folds]
    assert sizes == sorted(sizes) and len(set(sizes)) == 3  # expanding
    assert_no_recording_split(frame, folds)


def test_forward_with_one_cut(frame):
    (fold,) = protocol_folds(frame, "forward:load_percent<=7.5")  # a cut between two values
    assert fold.name == "train_load_percent<=7.5"
    assert loads(frame, fold.train) == {0.0, 5.0} and loads(frame, fold.test) == {10.0, 40.0}
    (same,) = protocol_folds(frame, "forward:load_percent<=5.0")
    assert same.name == "train_load_percent<=5" and np.array_equal(same.test, fold.test)
    with pytest.raises(ValueError, match=r"no rows above 40 \(the values of load_percent run from 0 to 40\)"):
        protocol_folds(frame, "forward:load_percent<=40")
    with pytest.raises(ValueError, match="no rows at or below -1"):
        protocol_folds(frame, "forward:load_percent<=-1")
    with pytest.raises(ValueError, match="the cut 'low' is not a number"):
        protocol_folds(frame, "forward:load_percent<=low")


def test_forward_over_text_orders_as_text_and_refuses_a_mix(frame):
    folds = protocol_folds(frame, "forward:internal_setting")
    assert [f.name for f in folds] == ["train_internal_setting<=first", "train_internal_setting<=second"]
    for text in ("full", "(none)"):  # a text that sorts after the numbers, and one before
        mixed = frame.assign(**{"label.load_percent": frame["label.load_percent"].replace("40", text)})
        with pytest.raises(ValueError, match="mix numbers and text"):
            protocol_folds(mixed, "forward:load_percent")
    # leave-one-out needs no order: text values, sorted as text
    names = [f.name for f in protocol_folds(mixed, "leave_one_out:load_percent")]
    assert names == [f"test_load_percent={v}" for v in ("(none)", "0", "10", "10.0", "5")]


# --------------------------------------------------------------------------- refusals


@pytest.mark.parametrize("protocol", ["leave_one_out:scenario_severity_percent", "forward:scenario_severity_percent"])
def test_a_label_that_divides_a_physical_recording_is_refused(frame, protocol):
    # the healthy twins of the three severities are one physical recording with three values
    with pytest.raises(ValueError, match=r"physical recording '.*\|healthy' has rows at 3 values"):
        protocol_folds(frame, protocol)


def test_a_per_recording_label_is_refused_when_the_twins_are_one_group(frame):
    inputs = physical_groups(frame, level="inputs")  # a cracked recording and its twin: one group
    health_loads = frame.assign(**{"label.load_percent": np.where(cracked_labels(frame) == 1, "40", "0")})
    assert len(protocol_folds(health_loads, "forward:load_percent")) == 1  # by physical recording: fine
    with pytest.raises(ValueError, match="would divide it"):
        protocol_folds(health_loads, "forward:load_percent", groups=inputs)


def test_usable_protocols_says_why_a_label_protocol_cannot_run(frame):
    y, groups = cracked_labels(frame), physical_groups(frame)
    one_value = frame.assign(**{"label.load_percent": "20"})
    usable, skipped = usable_protocols(
        one_value, ["grouped_cv", "leave_one_out:speed", "forward:load_percent"], y, groups
    )
    assert usable == ["grouped_cv"]
    reasons = {row["protocol"]: row["reason"] for row in skipped}
    assert "the table has no label 'speed'; its labels are [" in reasons["leave_one_out:speed"]
    assert "needs at least two values of load_percent, the table has only ['20']" in reasons["forward:load_percent"]


@pytest.mark.parametrize(
    "name", ["leave_one_out:load_percent", "forward:load_percent", "forward:load_percent<=20", "forward:label.wind"]
)
def test_the_config_accepts_label_protocols(name):
    assert DetectSection(protocols=["grouped_cv", name]).protocols == ["grouped_cv", name]
    assert check_protocol(name)[1] in ("load_percent", "wind")


@pytest.mark.parametrize("name", ["forward", "leave_one_out:", "backward:load", "leave_one_out:load<=3", "forward:3x"])
def test_the_config_refuses_malformed_protocols(tmp_path, name):
    from gearcm.pipelines.config import load_config

    path = tmp_path / "run.toml"
    path.write_text(f'[detect]\nprotocols = ["{name}"]\n')
    with pytest.raises(ConfigError, match=r"detect\.protocols: .*'leave_one_out:<label>', 'forward:<label>'"):
        load_config(path)


# --------------------------------------------------------------------------- evaluation


def test_evaluate_reports_each_fold_of_a_label_protocol(frame):
    params = EvaluationParams(n_boot=0)
    result = evaluate(frame, ["logistic"], ["wavelet"], ["forward:load_percent"], params=params)
    auc = result.metrics[result.metrics["metric"] == "roc_auc"]
    assert list(auc["fold"]) == ["all", "train_load_percent<=0", "train_load_percent<=5", "train_load_percent<=10"]
    # the synthetic damage is a large shift: every fold separates the classes
    assert (auc["value"] > 0.9).all()
    assert list(result.folds["fold"]) == list(auc["fold"])[1:]


def test_fold_extrapolation_counts_test_rows_outside_the_healthy_training_range(frame):
    y = cracked_labels(frame)
    folds = protocol_folds(frame, "forward:load_percent")
    values = frame["label.load_percent"].astype(float).to_numpy()[:, None]
    out = fold_extrapolation(values, ["load_percent"], y, folds)
    # a forward fold tests only above its cut: every test row lies outside
    assert [n for n, _ in out] == [f.test.size for f in folds]
    assert [note for _, note in out] == [
        "load_percent 5-40 above the trained 0",
        "load_percent 10-40 above the trained 0-5",
        "load_percent 40 above the trained 0-10",
    ]
    inside = fold_extrapolation(values, ["load_percent"], y, protocol_folds(frame, "leave_one_out:internal_setting"))
    # leaving out the "first" setting (loads 0, 5) trains on 5-40: its load-0 rows lie below
    assert inside[0] == (
        int((values[protocol_folds(frame, "leave_one_out:internal_setting")[0].test] == 0).sum()),
        "load_percent 0 below the trained 5-40",
    )
    # leaving out the "second" setting (loads 10) leaves loads 0-40 for training: inside
    assert inside[1] == (0, "")


def test_evaluate_features_flags_the_folds_that_extrapolate(tmp_path, frame, write_table):
    path = write_table(tmp_path / "f.parquet", frame)
    section = DetectSection(
        detectors=["mahalanobis"], feature_sets=["wavelet"], n_boot=0, protocols=["grouped_cv", "forward:load_percent"]
    )
    result = evaluate_features(path, section, conditions=["load_percent"])
    forward = result.folds[result.folds["protocol"] == "forward:load_percent"]
    assert (forward["n_test_outside"] == forward["n_test"]).all()
    assert forward["outside_training"].str.contains("above the trained").all()
    assert set(result.metrics["detector"]) == {"mahalanobis"}
