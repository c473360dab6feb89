"""detect.evaluation: protocols test what they claim, no physical recording on both sides,
evaluate() on data with a known answer, the per-scenario and per-level tables."""

from __future__ import annotations

import ast
import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from sklearn.metrics import roc_auc_score
from sklearn.model_selection import GroupKFold

import gearcm.detect as detect
from gearcm.detect.evaluation import (
    PROTOCOLS,
    DetectorSpec,
    EvaluationParams,
    evaluate,
    evaluate_by_frame,
    fold_family,
    metric_by,
    per_scenario_table,
    protocol_folds,
)
from gearcm.detect.features import feature_columns, resolve_feature_set, select
from gearcm.detect.groups import check_no_leakage, cracked_labels, deduplicate_twins, physical_groups, twin_groups
from gearcm.detect.metrics import metric_table
from gearcm.detect.synthetic import SyntheticParams, synthetic_features

METHODS = ("mrdmd", "wavelet", "fourier", "gcm", "emd")
ALL = [
    "logistic",
    DetectorSpec.of("random_forest", label="random_forest", n_estimators=25),
    "svm",
    DetectorSpec.of("isolation_forest", label="isolation_forest", n_estimators=30),
    "one_class_svm",
    "mahalanobis",
    "lof",
    "threshold",
]


@pytest.fixture(scope="module")
def paper() -> pd.DataFrame:
    """The paper's grid: 3 settings x 3 severities x 2 winds, healthy and cracked, 4
    windows each (144 rows); identical healthy twins."""
    return synthetic_features(SyntheticParams())


def _rows_of(frame, idx):
    return {tuple(r) for r in np.round(frame.iloc[idx][feature_columns(frame)].to_numpy(), 12)}


# ------------------------------------------------------------------------ protocols


def test_grouped_cv_tests_every_window_once_with_both_classes(paper):
    folds = protocol_folds(paper, "grouped_cv", n_splits=5)
    assert len(folds) == 5 and all(fold_family(f.name) == "grouped_cv" for f in folds)
    tested = np.concatenate([f.test for f in folds])
    assert np.array_equal(np.sort(tested), np.arange(len(paper)))
    y = (paper["label.health"] == "cracked").to_numpy()
    for f in folds:
        assert y[f.test].any() and (~y[f.test]).any()
        assert np.intersect1d(f.train, f.test).size == 0 and f.train.size + f.test.size == len(paper)


def test_leave_one_wind_out_trains_on_one_wind_and_tests_on_the_other(paper):
    folds = {f.name: f for f in protocol_folds(paper, "leave_one_wind_out")}
    assert set(folds) == {"test_wind=steady", "test_wind=turbulent"}
    wind = paper["label.wind"].to_numpy()
    f = folds["test_wind=turbulent"]
    assert set(wind[f.test]) == {"turbulent"} and set(wind[f.train]) == {"steady"}
    assert f.test.size == (wind == "turbulent").sum() and f.train.size == (wind == "steady").sum()
    g = folds["test_wind=steady"]
    assert set(wind[g.test]) == {"steady"} and set(wind[g.train]) == {"turbulent"}


def test_leave_one_setting_out_has_three_folds_each_testing_one_setting(paper):
    folds = protocol_folds(paper, "leave_one_setting_out")
    setting = paper["label.internal_setting"].to_numpy()
    assert [f.name for f in folds] == ["test_setting=first", "test_setting=second", "test_setting=third"]
    for f, s in zip(folds, ("first", "second", "third"), strict=True):
        assert set(setting[f.test]) == {s} and f.test.size == (setting == s).sum()
        assert set(setting[f.train]) == {"first", "second", "third"} - {s}
        assert f.train.size + f.test.size == len(paper)


def test_train_one_severity_keeps_healthy_twins_on_one_side(paper):
    folds = protocol_folds(paper, "train_one_severity", n_healthy_splits=2)
    y = (paper["label.health"] == "cracked").to_numpy()
    sev = paper["label.severity_percent"].astype(float).to_numpy()
    groups = physical_groups(paper)
    twins = twin_groups(paper)
    families = sorted({fold_family(f.name) for f in folds})
    assert families == ["train_severity=10", "train_severity=13", "train_severity=16"]
    for family in families:
        s = float(family.split("=")[1])
        parts = [f for f in folds if fold_family(f.name) == family]
        assert len(parts) == 2
        tested = np.concatenate([f.test for f in parts])
        # over the parts: every healthy window and every cracked window of the other
        # severities is tested exactly once, none of severity s
        expected = np.flatnonzero(~y | (y & (sev != s)))
        assert np.array_equal(np.sort(tested), expected)
        for f in parts:
            assert set(sev[f.train][y[f.train]]) == {s}  # trains on one severity's cracked rows
            assert set(sev[f.test][y[f.test]]) == {10.0, 13.0, 16.0} - {s}
            # the healthy recordings of training and test are different physical recordings
            assert set(groups[f.train][~y[f.train]]).isdisjoint(groups[f.test][~y[f.test]])
            assert (~y[f.train]).sum() > 0 and (~y[f.test]).sum() > 0
            # each tested cracked recording is tested together with its healthy twin
            assert set(twins[f.test][y[f.test]]) <= set(groups[f.test][~y[f.test]])
            # the parts mix winds
            assert set(paper["label.wind"].to_numpy()[f.test][~y[f.test]]) == {"steady", "turbulent"}


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_no_physical_recording_on_both_sides(paper, protocol):
    """The leakage test: the healthy twins are identical here, so a split that put two
    copies of one physical recording on both sides would show identical feature rows in
    training and test."""
    groups = physical_groups(paper)
    ids = paper["recording_id"].to_numpy()
    for fold in protocol_folds(paper, protocol):
        assert _rows_of(paper, fold.train).isdisjoint(_rows_of(paper, fold.test)), fold.name
        assert set(ids[fold.train]).isdisjoint(ids[fold.test])
        assert set(groups[fold.train]).isdisjoint(groups[fold.test])


def test_grouping_by_recording_id_would_leak_and_is_caught(paper):
    """The trap is real: splitting by recording_id puts identical healthy twins on both
    sides, and check_no_leakage refuses it."""
    groups = physical_groups(paper)
    leaked = False
    for train, test in GroupKFold(n_splits=5).split(paper, groups=paper["recording_id"]):
        if not _rows_of(paper, train).isdisjoint(_rows_of(paper, test)):
            leaked = True
            with pytest.raises(ValueError, match="leakage"):
                check_no_leakage(groups[train], groups[test])
    assert leaked


def test_protocols_need_their_labels(paper):
    with pytest.raises(ValueError, match="label.wind"):
        protocol_folds(paper.drop(columns=["label.wind"]), "leave_one_wind_out")
    with pytest.raises(ValueError, match="unknown protocol"):
        protocol_folds(paper, "leave_one_out")
    with pytest.raises(ValueError, match="two distinct"):
        protocol_folds(paper[paper["label.wind"] == "steady"], "leave_one_wind_out")


# ------------------------------------------------------------------------ evaluate


@pytest.fixture(scope="module")
def separable() -> pd.DataFrame:
    informative = tuple(f"{m}.{lv}.signal" for m in METHODS for lv in ("1", "2"))
    noise = tuple((m, 2) for m in ("mrdmd", "wavelet", "fourier", "tsa", "emd"))
    return synthetic_features(
        SyntheticParams(effect=10.0, informative=informative, noise_features=noise, recording_sd=0.3)
    )


@pytest.mark.slow
def test_separable_data_gives_auc_one_for_every_detector_and_protocol(separable):
    detectors = [d for d in ALL if d != ALL[3]]  # the isolation forest: next test
    r = evaluate(separable, detectors, ["wavelet"], PROTOCOLS, n_boot=100, seed=1)
    auc = r.metrics[(r.metrics["metric"] == "roc_auc") & (r.metrics["fold"] == "all")]
    assert len(auc) == 7 * 4
    assert (auc["value"] == 1.0).all(), auc[auc["value"] < 1.0]
    assert r.failures.empty
    # the smallest severity is 10 sigma away: verdicts detect every cracked window
    recall = r.metrics[(r.metrics["metric"] == "recall") & (r.metrics["fold"] == "all")]
    assert (recall["value"] >= 0.95).all()
    # pooled scores are what the metrics say (sklearn as the reference)
    s = r.scores
    for (det, proto), block in s.groupby(["detector", "protocol"]):
        row = r.metrics[(r.metrics.detector == det) & (r.metrics.protocol == proto) & (r.metrics.fold == "all")]
        row = row.set_index("metric")["value"]
        assert row["roc_auc_pooled"] == pytest.approx(roc_auc_score(block["y"], block["decision"]))
        assert row["recall"] == pytest.approx(block.loc[block.y == 1, "verdict"].mean())


def test_isolation_forest_separates_a_shift_in_all_its_features():
    # (the forest cannot see a shift confined to one feature among irrelevant ones: its
    # scores saturate at the edge of the training data; see its docstring)
    f = synthetic_features(
        SyntheticParams(
            effect=10.0, informative=("gcm.tsa.a", "gcm.tsa.b", "gcm.tsa.c"), noise_features=(), recording_sd=0.3
        )
    )
    r = evaluate(f, [ALL[3]], ["tsa"], PROTOCOLS, n_boot=50)
    auc = r.metrics[(r.metrics["metric"] == "roc_auc") & (r.metrics["fold"] == "all")]
    assert (auc["value"] >= 0.98).all(), auc


@pytest.mark.slow
def test_noise_features_give_auc_intervals_around_one_half():
    f = synthetic_features(SyntheticParams(effect=0.0, realisations=2, seed=3))
    r = evaluate(f, ALL, ["wavelet", "tsa"], ["grouped_cv", "leave_one_setting_out"], n_boot=200, seed=2)
    auc = r.metrics[(r.metrics["metric"] == "roc_auc") & (r.metrics["fold"] == "all")]
    assert len(auc) == 8 * 2 * 2
    covered = (auc["ci_low"] <= 0.5) & (0.5 <= auc["ci_high"])
    # nominal 95 % each; the 32 intervals are correlated, so demand 80 %
    assert covered.mean() >= 0.8, auc
    assert abs(auc["value"].mean() - 0.5) < 0.07


def test_single_class_test_sets_and_untrainable_folds_are_reported(paper):
    # no healthy turbulent windows: testing on turbulent has one class, and training on
    # turbulent has no healthy rows
    f = paper[~((paper["label.wind"] == "turbulent") & (paper["label.health"] == "healthy"))]
    r = evaluate(f, ["logistic", "mahalanobis"], ["tsa"], ["leave_one_wind_out"], n_boot=50)
    m = r.metrics.set_index(["detector", "fold", "metric"])
    for det in ("logistic", "mahalanobis"):
        row = m.loc[(det, "test_wind=turbulent", "roc_auc")]
        assert np.isnan(row["value"]) and "single class" in row["reason"]
        assert m.loc[(det, "test_wind=turbulent", "recall"), "reason"] == ""
    assert set(r.failures["fold"]) == {"test_wind=steady"}  # both detectors lack training rows
    assert set(r.failures["detector"]) == {"logistic", "mahalanobis"}
    assert (r.scores["fold"] == "test_wind=turbulent").all()


def test_per_scenario_table_compares_each_crack_with_its_healthy_twin(separable):
    r = evaluate(separable, ["logistic", "threshold"], ["tsa"], ["grouped_cv", "train_one_severity"], n_boot=20)
    t = r.per_scenario
    assert len(t) == 2 * 2 * 18
    assert set(zip(t.internal_setting, t.severity_percent, t.wind, strict=True)) == {
        (s, v, w) for s in ("first", "second", "third") for v in (10.0, 13.0, 16.0) for w in ("steady", "turbulent")
    }
    cv = t[t.protocol == "grouped_cv"]
    assert (cv.n_cracked_windows == 4).all() and (cv.n_healthy_windows == 4).all()  # one copy, not three
    assert (cv.healthy_source == "own").all() and (cv.twin_shared_by == 3).all()
    assert (cv.detection_rate == 1.0).all() and (cv.auc == 1.0).all() and (cv.false_alarm_rate < 0.5).all()
    sev = t[t.protocol == "train_one_severity"]
    # a scenario is tested by the two models not trained on its severity, each time with
    # its twin in the same fold
    assert (sev.n_cracked_windows == 8).all() and (sev.n_healthy_windows == 8).all() and sev.same_fold.all()
    # after deduplication the twin is found through its physical group
    d = evaluate(deduplicate_twins(separable), ["logistic"], ["tsa"], ["grouped_cv"], n_boot=20).per_scenario
    assert len(d) == 18 and (d.n_healthy_windows == 4).all()
    assert set(d.healthy_source) == {"own", "twin_group"} and (d.healthy_source == "own").sum() == 6


def test_detection_grows_with_crack_severity():
    f = synthetic_features(SyntheticParams(effect=1.5, realisations=3, seed=4))
    r = evaluate(f, ["threshold"], ["tsa"], ["grouped_cv"], n_boot=100)
    by = metric_by(r.scores, "label.severity_percent", params=detect.metrics.BootstrapParams(n_boot=100))
    assert set(by["negatives"]) == {"all"}  # healthy rows are all severity 0
    recall = by[by.metric == "recall"].set_index("level")["value"]
    assert list(recall.index) == ["10.0", "13.0", "16.0"]
    # the shift grows with severity and the threshold is fixed: recall must grow
    assert recall["16.0"] > recall["10.0"]
    matched = metric_by(r.scores, "label.scenario_severity_percent", params=detect.metrics.BootstrapParams(n_boot=50))
    assert set(matched["negatives"]) == {"matched"}  # against each severity's healthy twins
    n = matched[matched.metric == "roc_auc"].set_index("level")["n_test_windows"]
    assert (n == 3 * 2 * 3 * 4 * 2).all()  # cracked + twin windows of one severity


def test_detection_against_sensor_snr():
    clean = synthetic_features(SyntheticParams(effect=4.0, seed=5))
    noisy = synthetic_features(SyntheticParams(effect=0.3, seed=6))
    clean["label.snr_db"], noisy["label.snr_db"] = "30", "0"
    both = pd.concat([clean, noisy], ignore_index=True)
    # the two SNR versions of a recording are one physical recording
    g = physical_groups(both)
    assert np.array_equal(g[: len(clean)], g[len(clean) :])
    r = evaluate(both, ["threshold", "logistic"], ["tsa"], ["grouped_cv"], n_boot=100)
    by = metric_by(r.scores, "label.snr_db").set_index(["detector", "level", "metric"])
    assert set(by.index.get_level_values("level")) == {"30", "0"}
    for det in ("threshold", "logistic"):
        assert by.loc[(det, "30", "roc_auc"), "value"] > by.loc[(det, "0", "roc_auc"), "ci_high"] - 1e-9
    # or one frame per SNR
    each = evaluate_by_frame(
        {30: clean, 0: noisy},
        key="label.snr_db",
        detectors=["threshold"],
        feature_sets=["tsa"],
        protocols=["grouped_cv"],
        n_boot=20,
    )
    assert set(each.metrics["label.snr_db"]) == {30, 0} and set(each.per_scenario["label.snr_db"]) == {30, 0}


def test_result_tables_are_tidy_and_aggregate_to_recordings(paper):
    r = evaluate(paper, ["threshold", "logistic"], ["tsa", "emd"], ["leave_one_wind_out"], n_boot=20)
    m = r.metrics
    assert list(m.columns) == [
        "detector",
        "feature_set",
        "protocol",
        "fold",
        "metric",
        "value",
        "ci_low",
        "ci_high",
        "n_test_windows",
        "n_test_groups",
        "n_boot_valid",
        "reason",
    ]
    assert set(m.fold) == {"all", "test_wind=steady", "test_wind=turbulent"}
    all_rows = m[(m.fold == "all") & (m.metric == "roc_auc")]
    assert (all_rows.n_test_windows == 144).all() and (all_rows.n_test_groups == 24).all()
    assert set(r.folds.columns) >= {"protocol", "fold", "n_train", "n_test", "n_train_groups", "n_test_groups"}
    rec = r.by_recording()
    assert len(rec) == 2 * 2 * 36 and (rec.n_windows == 4).all()
    assert set(rec.columns) >= {"verdict_majority", "verdict_any", "mean_decision", "flagged_fraction"}
    # the index column maps back to the caller's frame
    shifted = paper.set_index(paper.index + 1000)
    r2 = evaluate(shifted, ["threshold"], ["tsa"], ["leave_one_wind_out"], n_boot=0)
    assert set(r2.scores["index"]) == set(shifted.index)
    with pytest.raises(ValueError, match="unknown feature set"):
        evaluate(paper, ["threshold"], ["spectrogram"], ["grouped_cv"], n_boot=0)


TABLES = ("metrics", "scores", "per_scenario", "folds", "failures")
FEW = [
    "logistic",
    DetectorSpec.of("isolation_forest", label="isolation_forest", n_estimators=20),
    "mahalanobis",
    "lof",
    "threshold",
]


def test_results_do_not_depend_on_the_number_of_workers(paper):
    """In-process and in 2 worker processes (forked, or from a fork server while another
    thread runs): the same tables, bit for bit, dtypes included."""
    one = evaluate(paper, FEW, ["tsa", "emd"], PROTOCOLS, params=EvaluationParams(n_boot=50))
    two = evaluate(paper, FEW, ["tsa", "emd"], PROTOCOLS, params=EvaluationParams(n_boot=50, n_jobs=2))
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        served = evaluate(paper, FEW, ["emd"], ["grouped_cv"], params=EvaluationParams(n_boot=50, n_jobs=2))
    finally:
        stop.set()
        thread.join()
    for name in TABLES:
        pd.testing.assert_frame_equal(getattr(one, name), getattr(two, name), check_exact=True)
    alone = evaluate(paper, FEW, ["emd"], ["grouped_cv"], params=EvaluationParams(n_boot=50))
    for name in TABLES:
        pd.testing.assert_frame_equal(getattr(alone, name), getattr(served, name), check_exact=True)
    with pytest.raises(ValueError, match="n_jobs"):
        evaluate(paper, ["threshold"], ["tsa"], ["grouped_cv"], params=EvaluationParams(n_boot=0, n_jobs=0))


def test_scores_and_metrics_are_those_of_one_fresh_model_per_fold(paper):
    """evaluate() against its definition: every fold fitted by a fresh detector (none
    reused, although the novelty detectors of train_one_severity share their healthy
    training rows between severities), its scores pooled, and every metric table computed
    from the pooled scores of its fold family with the family's bootstrap seed."""
    protocols = ["train_one_severity", "leave_one_wind_out", "grouped_cv"]
    params = EvaluationParams(n_boot=40)
    r = evaluate(paper, FEW, ["tsa"], protocols, params=params)
    frame = paper.reset_index(drop=True)
    y, groups = cracked_labels(frame), physical_groups(frame)
    columns = resolve_feature_set(frame, "tsa")
    X = pd.DataFrame(select(frame, columns), columns=columns)
    for spec in FEW:
        spec = spec if isinstance(spec, DetectorSpec) else DetectorSpec(spec)
        for protocol in protocols:
            names, rows, decisions = [], [], []
            for fold in protocol_folds(frame, protocol, y=y, groups=groups):
                detector = spec.build().fit(X.iloc[fold.train], y[fold.train], groups=groups[fold.train])
                decisions.append(detector.score_samples(X.iloc[fold.test]) - detector.threshold_)
                rows.append(fold.test)
                names += [fold.name] * fold.test.size
            names, rows, decision = np.array(names, dtype=object), np.concatenate(rows), np.concatenate(decisions)
            block = r.scores[(r.scores.detector == spec.key) & (r.scores.protocol == protocol)]
            np.testing.assert_array_equal(block["row"], rows)
            np.testing.assert_array_equal(block["decision"], decision)
            family = np.array([fold_family(n) for n in names])
            for level in ["all", *sorted(set(family))] if len(set(family)) > 1 else ["all"]:
                take = np.ones(rows.size, dtype=bool) if level == "all" else family == level
                expected = metric_table(
                    y[rows[take]],
                    decision[take],
                    (decision[take] > 0).astype(int),
                    groups[rows[take]],
                    params.bootstrap(protocol, level),
                    blocks=names[take],
                )
                m = r.metrics
                got = m[(m.detector == spec.key) & (m.protocol == protocol) & (m.fold == level)]
                for column in ("value", "ci_low", "ci_high", "n_boot_valid", "n_test_windows", "n_test_groups"):
                    np.testing.assert_array_equal(got[column], expected[column], err_msg=f"{spec.key} {level}")
    # the per-scenario rows computed with each task are the table of the pooled scores
    pd.testing.assert_frame_equal(r.per_scenario, per_scenario_table(r.scores, paper), check_exact=True)


def test_detect_is_a_pure_library():
    """No pipelines import, no file I/O, no plotting in detect/."""
    for path in Path(detect.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = {a.name.removeprefix("gearcm.").split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                names = {(node.module or "").removeprefix("gearcm.").split(".")[0]} if node.level == 0 else set()
            else:
                names = set()
            assert not names & {"pipelines", "matplotlib", "pathlib", "os", "io"}, (path.name, names)
            if isinstance(node, ast.Call) and isinstance(node.func, (ast.Name, ast.Attribute)):
                name = node.func.id if isinstance(node.func, ast.Name) else node.func.attr
                assert name not in {"open", "to_parquet", "to_csv", "read_csv", "read_parquet", "savez", "save"}, (
                    path.name,
                    name,
                )
