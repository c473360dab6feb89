"""detect.conditions: a detector that learns from healthy rows how the features move with an
operating condition (load) and scores the deviation from that baseline -- no alarm for a
feature that only follows the load, alarms for damage, extrapolation flagged."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from sklearn.base import clone
from threadpoolctl import threadpool_limits

from gearcm.detect.conditions import ConditionAwareDetector, ConditionBaseline, ConditionResiduals, condition_values
from gearcm.detect.detectors import make_detector
from gearcm.detect.evaluation import DetectorSpec, evaluate

NOVELTY = ("isolation_forest", "one_class_svm", "mahalanobis", "lof")
FAST = {"isolation_forest": {"n_estimators": 40}, "random_forest": {"n_estimators": 30}}
LOADS = (0, 10, 20, 30, 40)  # trained on 0-20 %, applied at 30 and 40 %


@pytest.fixture(autouse=True)
def _one_thread():
    with threadpool_limits(limits=1):
        yield


def _gearbox(rng, windows=20, slope=0.4, shift=6.0, p=6, offset_sd=0.05, per_load=2):
    """``per_load`` healthy and cracked recordings per load: feature f0 rises by ``slope`` per
    load percent (16 window-sd over 0-40 %), f1 and f2 carry the crack (+``shift`` sd), the
    rest is noise; each recording has its own offset of sd ``offset_sd`` in every feature.
    Labels are strings, as in a features table."""
    rows = []
    for load in LOADS:
        for health in ("healthy", "cracked"):
            for r in range(per_load):
                offset = rng.normal(0.0, offset_sd, p)
                for w in range(windows):
                    x = rng.normal(size=p) + offset
                    x[0] += slope * load
                    if health == "cracked":
                        x[1:3] += shift
                    row = {"recording_id": f"{health}{load}-{r}", "window": w, "label.health": health}
                    row["label.load_percent"] = str(load)
                    row.update({f"fourier.1.f{j}": x[j] for j in range(p)})
                    rows.append(row)
    return pd.DataFrame(rows)


def _design(frame, condition: bool):
    X = frame[[c for c in frame.columns if c.startswith("fourier.")]].copy()
    if condition:
        X["label.load_percent"] = condition_values(frame, ["label.load_percent"])[:, 0]
    return X


def test_condition_values_parse_label_strings_and_name_the_bad_cell():
    frame = pd.DataFrame({"label.load_percent": ["0", "10", "40.5"], "label.health": ["healthy"] * 3})
    np.testing.assert_array_equal(condition_values(frame, ["label.load_percent"]), [[0.0], [10.0], [40.5]])
    bad = frame.assign(**{"label.load_percent": ["0", "high", "40"]}).set_axis([7, 8, 9])
    with pytest.raises(ValueError, match=r"condition 'label.load_percent' .* row 8 has 'high'"):
        condition_values(bad, ["label.load_percent"])
    with pytest.raises(ValueError, match=r"\['label.speed'\] not in the table; its label columns are"):
        condition_values(frame, ["label.speed"])


def test_baseline_recovers_a_linear_law_and_its_leverage():
    rng = np.random.default_rng(0)
    C = rng.choice([0.0, 10.0, 20.0], size=(90, 1))
    F = np.column_stack([3.0 + 0.5 * C[:, 0], -2.0 * C[:, 0], np.full(90, 7.0)])
    F[::7, 2] = np.nan  # missing values are skipped, feature by feature
    base = ConditionBaseline(degree=1).fit(F, C)
    grid = np.array([[0.0], [30.0], [40.0]])
    np.testing.assert_allclose(base.predict(grid), [[3.0, 0.0, 7.0], [18.0, -60.0, 7.0], [23.0, -80.0, 7.0]], atol=1e-9)
    # leverage of a line over k distinct points: 1/k + (c - mean)^2 / sum (c_i - mean)^2
    expected = 1 / 3 + (grid[:, 0] - 10.0) ** 2 / 200.0
    np.testing.assert_allclose(base.leverage(grid), expected)
    # one training condition: no slope can be learnt, the baseline is the mean
    flat = ConditionBaseline(degree=2).fit(F[:5], np.full((5, 1), 10.0))
    assert flat.degrees_.tolist() == [0]


@pytest.mark.parametrize("name", NOVELTY)
def test_a_feature_that_follows_the_load_raises_no_alarm_under_the_baseline(name):
    """Trained on the healthy windows at 0-20 % load (two recordings per load), applied at 30
    and 40 %: without the condition the load trend of f0 alone looks like damage; with it the
    healthy windows stay within a binomial bound of the 5 % target, and the crack is found."""
    frame = _gearbox(np.random.default_rng(1))
    load = condition_values(frame, ["label.load_percent"])[:, 0]
    y = (frame["label.health"] == "cracked").to_numpy().astype(int)
    groups = frame["recording_id"].to_numpy()
    train, test = load <= 20, load > 20
    flagged = {}
    for condition in (False, True):
        X = _design(frame, condition)
        d = make_detector(name, conditions=("label.load_percent",) if condition else (), **FAST.get(name, {}))
        d.fit(X[train], y[train], groups=groups[train])
        v = d.predict(X[test])
        flagged[condition] = (v[y[test] == 0].mean(), v[y[test] == 1].mean())
    # 80 fresh healthy windows (4 recordings): 5 % + 3 binomial sd; the extrapolated baseline
    # adds a little spread the calibration saw less of, so the bound is taken at 4 sd
    assert flagged[True][0] <= 0.05 + 4 * np.sqrt(0.05 * 0.95 / 80)
    # the isolation forest sees a shift confined to 2 of 6 features poorly (its documented limitation)
    assert flagged[True][1] >= (0.3 if name == "isolation_forest" else 0.9)
    if name != "isolation_forest":  # it saturates beyond the training range: the load is no alarm for it
        assert flagged[False][0] >= 0.3  # the same detector without the baseline: the load is an alarm


def test_extrapolation_is_allowed_and_flagged():
    frame = _gearbox(np.random.default_rng(2), windows=8)
    load = condition_values(frame, ["label.load_percent"])[:, 0]
    y = (frame["label.health"] == "cracked").to_numpy().astype(int)
    X = _design(frame, True)
    train = load <= 20
    d = make_detector("mahalanobis", conditions=("label.load_percent",), false_alarm_rate=0.1)
    d.fit(X[train], y[train], groups=frame["recording_id"][train])
    assert d.condition_range_ == {"label.load_percent": (0.0, 20.0)}
    np.testing.assert_array_equal(d.outside_range(X), load > 20)
    assert np.isfinite(d.score_samples(X[~train])).all()  # scored, not refused
    # the baseline is fitted on healthy rows only: the cracked rows' f1 shift does not move it
    expected = d.expected(X)
    assert abs(expected["fourier.1.f1"].mean()) < 0.5
    # f0's law (0.4 per %) extrapolated from 0-20 % to 40 %
    np.testing.assert_allclose(expected["fourier.1.f0"], 0.4 * load, atol=0.6)


def test_explain_names_the_damaged_feature_with_its_expected_value():
    frame = _gearbox(np.random.default_rng(3), windows=10)
    y = (frame["label.health"] == "cracked").to_numpy().astype(int)
    X = _design(frame, True)
    d = make_detector("mahalanobis", conditions=("label.load_percent",)).fit(X, y, groups=frame["recording_id"])
    cracked = np.flatnonzero(y == 1)[:5]
    table = d.explain(X.iloc[cracked], top_k=2)
    top = table[table["rank"] == 1]
    assert (top["feature"] == "fourier.1.f1").all()
    assert "label.load_percent" not in set(table["feature"])  # the condition is not a feature
    np.testing.assert_allclose(top["value"], X["fourier.1.f1"].to_numpy()[cracked])
    np.testing.assert_allclose(top["expected"], d.expected(X.iloc[cracked])["fourier.1.f1"])
    # value - expected is the deviation scored: the crack's +6 sd (f1 does not follow the load,
    # so its healthy baseline is about 0; 4 sd of window noise either way)
    assert (np.abs(top["value"] - top["expected"] - 6.0) < 4.0).all()
    assert abs(top["expected"]).max() < 1.0


def _load_follower(rng, windows=12, shift=6.0, p=5):
    """Healthy recordings (3 per load of LOADS) whose f0 rises 0.4 per load percent (16 sd over
    0-40 %) and f1..f4 are noise, and 8 cracked windows at 40 % load with f0 raised by ``shift``
    sd: the damaged feature is the one that also follows the load."""
    rows, y = [], []
    for load in LOADS:
        for _ in range(3 * windows):
            rows.append([*rng.normal(size=p), load])
            rows[-1][0] += 0.4 * load
            y.append(0)
    for _ in range(8):
        rows.append([*rng.normal(size=p), 40.0])
        rows[-1][0] += 0.4 * 40 + shift
        y.append(1)
    columns = [f"f{j}" for j in range(p)] + ["label.load_percent"]
    return pd.DataFrame(rows, columns=columns), np.asarray(y)


@pytest.mark.parametrize("name", ["lof", "one_class_svm"])
def test_occlusion_drivers_occlude_to_the_baseline_at_the_rows_condition(name):
    # the model scores residuals from the baseline at the row's load: occluding f0 to its pooled
    # healthy median (about 0.4 x 20 = 8) instead of its baseline at 40 % (16) would put it 8 sd
    # *below* its baseline -- more anomalous than the +6 sd crack -- and credit f0 negatively
    X, y = _load_follower(np.random.default_rng(11))
    d = make_detector(name, conditions=("label.load_percent",)).fit(X, y)
    cracked = np.flatnonzero(y == 1)
    assert (d.predict(X.iloc[cracked]) == 1).all()
    table = d.explain(X.iloc[cracked], top_k=5)
    top = table[table["rank"] == 1]
    assert (top["feature"] == "f0").all()
    f0 = table[table["feature"] == "f0"]
    assert (f0["contribution"] > 0).all()
    np.testing.assert_allclose(f0["expected"], 16.0, atol=1.0)  # the baseline at 40 %
    # occluding f0 to its baseline removes its deviation: the score falls to about a healthy row's
    occluded = X.iloc[cracked].assign(f0=f0["expected"].to_numpy())
    np.testing.assert_allclose(
        f0["contribution"].to_numpy(), d.score_samples(X.iloc[cracked]) - d.score_samples(occluded), rtol=1e-9
    )
    assert (d.predict(occluded) == 0).mean() >= 0.75


@pytest.mark.parametrize("name", ["lof", "mahalanobis"])
def test_n_components_counts_the_features_not_the_conditions(name):
    # 2 features + the load: the baseline step leaves 2 columns, so n_components=3 keeps 2,
    # as the same detector does on the 2 residual columns (PCA keeps at most the columns it has)
    X, y = _load_follower(np.random.default_rng(12), p=2)
    d = make_detector(name, conditions=("label.load_percent",), n_components=3).fit(X, y)
    models = d.detector_._models()
    pipelines = [m["prep"] if isinstance(m, dict) else m for m in models]
    assert all(pl.named_steps["reduce"].n_components_ == 2 for pl in pipelines)
    two = make_detector(name, conditions=("label.load_percent",), n_components=2).fit(X, y)
    np.testing.assert_allclose(d.score_samples(X), two.score_samples(X))


@pytest.mark.parametrize("name", ["logistic", "random_forest", "svm", "threshold"])
def test_supervised_and_threshold_detectors_take_the_condition_too(name):
    frame = _gearbox(np.random.default_rng(4), windows=10)
    load = condition_values(frame, ["label.load_percent"])[:, 0]
    y = (frame["label.health"] == "cracked").to_numpy().astype(int)
    X = _design(frame, True)
    train = load <= 20
    params = {"feature": "fourier.1.f1"} if name == "threshold" else FAST.get(name, {})
    d = make_detector(name, conditions=("label.load_percent",), **params).fit(X[train], y[train])
    assert d.kind == ("threshold" if name == "threshold" else "supervised")
    assert (d.predict(X[~train]) == y[~train]).mean() >= 0.9


def test_the_supervised_baseline_ignores_cracked_rows():
    rng = np.random.default_rng(5)
    C = rng.uniform(0, 40, size=(80, 1))
    F = np.column_stack([2.0 * C[:, 0] + rng.normal(size=80), rng.normal(size=80)])
    y = (np.arange(80) % 2).astype(int)
    F[y == 1, 0] += 50.0 + C[y == 1, 0]  # cracked rows: a different law
    step = ConditionResiduals(columns=(2,)).fit(np.column_stack([F, C]), y)
    healthy_only = ConditionBaseline().fit(F[y == 0], C[y == 0])
    np.testing.assert_allclose(step.baseline_.coef_, healthy_only.coef_)


def test_estimator_contract_and_errors():
    d = make_detector("lof", conditions="label.load_percent", n_neighbors=5)
    assert isinstance(d, ConditionAwareDetector)
    assert d.get_params()["detector__n_neighbors"] == 5
    assert clone(d).get_params()["conditions"] == ("label.load_percent",)
    frame = _gearbox(np.random.default_rng(6), windows=6)
    X = _design(frame, True)
    with pytest.raises(ValueError, match="not fitted"):
        d.predict(X)
    with pytest.raises(ValueError, match="not columns of X"):
        make_detector("lof", conditions=("label.speed",)).fit(X)
    with pytest.raises(ValueError, match="detector must be a detector"):
        ConditionAwareDetector(conditions=("label.load_percent",)).fit(X)
    # arrays: conditions are column positions
    A = X.to_numpy()
    fitted = make_detector("mahalanobis", conditions=(A.shape[1] - 1,)).fit(A)
    assert fitted.condition_names_ == [f"x{A.shape[1] - 1}"]
    assert fitted.predict(A).shape == (len(A),)


def test_evaluate_appends_the_condition_columns_to_each_fold():
    frame = _gearbox(np.random.default_rng(7), windows=12)
    specs = [DetectorSpec.of("mahalanobis"), DetectorSpec.of("mahalanobis", conditions=("label.load_percent",))]
    assert specs[1].key == "mahalanobis@load_percent"
    result = evaluate(frame, specs, ["fourier"], protocols=["grouped_cv"], n_boot=20, params=None)
    assert result.failures.empty
    far = result.metrics.query("metric == 'false_alarm_rate' and fold == 'all'").set_index("detector")["value"]
    assert far["mahalanobis@load_percent"] < far["mahalanobis"]
    bad = frame.assign(**{"label.load_percent": "high"})
    with pytest.raises(ValueError, match="label.load_percent"):
        evaluate(bad, specs[1:], ["fourier"], protocols=["grouped_cv"], n_boot=5)
