"""detect.detectors: score direction, thresholds and false-alarm rates, explanations,
the estimator contract, aggregation to recordings."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from sklearn.base import clone
from sklearn.metrics import roc_auc_score

from gearcm.detect.detectors import (
    DETECTORS,
    ThresholdDetector,
    aggregate_by_recording,
    conformal_threshold,
    make_detector,
    youden_threshold,
)

# small ensembles keep the tests fast; every other parameter is the default
FAST = {"random_forest": {"n_estimators": 30}, "isolation_forest": {"n_estimators": 40}}
NOVELTY = ("isolation_forest", "one_class_svm", "mahalanobis", "lof")


def _detector(name, **params):
    return make_detector(name, **{**FAST.get(name, {}), **params})


def _clustered(rng, n_healthy_groups, n_cracked_groups, windows=4, p=6, shift=0.0, informative=None, group_sd=0.3):
    """Windows of recordings: X (n, p), y (n,), groups (n,). Cracked rows are shifted by
    ``shift`` in the ``informative`` columns (all columns when None)."""
    cols = np.arange(p) if informative is None else np.asarray(informative)
    X, y, g = [], [], []
    for k in range(n_healthy_groups + n_cracked_groups):
        cracked = k >= n_healthy_groups
        block = rng.normal(0.0, group_sd, p) + rng.normal(size=(windows, p))
        if cracked:
            block[:, cols] += shift
        X.append(block)
        y += [int(cracked)] * windows
        g += [f"{'c' if cracked else 'h'}{k}"] * windows
    return np.vstack(X), np.array(y), np.array(g, dtype=object)


@pytest.mark.parametrize("name", sorted(DETECTORS))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_every_detector_scores_damage_higher(name, sign):
    rng = np.random.default_rng(1)
    X, y, g = _clustered(rng, 10, 10, shift=6.0 * sign)
    Xt, yt, _ = _clustered(rng, 10, 10, shift=6.0 * sign)
    params = {"direction": "auto"} if name == "threshold" else {}
    d = _detector(name, **params).fit(X, y, groups=g)
    s = d.score_samples(Xt)
    assert s.shape == (len(yt),) and np.all(np.isfinite(s))
    # separable fresh data: AUC 1 (sklearn as the reference), higher = more damaged
    assert roc_auc_score(yt, s) >= 0.99
    assert s[yt == 1].mean() > s[yt == 0].mean()
    np.testing.assert_allclose(d.decision_function(Xt), s - d.threshold_)
    v = d.predict(Xt)
    assert set(np.unique(v)) <= {0, 1}
    np.testing.assert_array_equal(v, (s > d.threshold_).astype(int))
    assert v[yt == 1].mean() >= 0.9  # a 6-sigma shift is flagged
    if name == "threshold":
        assert d.direction_ == ("greater" if sign > 0 else "less")


@pytest.mark.parametrize("name", NOVELTY + ("threshold",))
def test_novelty_detectors_learn_from_healthy_rows_only(name):
    rng = np.random.default_rng(2)
    X, y, g = _clustered(rng, 8, 8, shift=3.0)
    params = {"feature": "x1"} if name == "threshold" else {}
    with_cracked = _detector(name, **params).fit(X, y, groups=g)
    healthy_only = _detector(name, **params).fit(X[y == 0], groups=g[y == 0])
    np.testing.assert_allclose(with_cracked.score_samples(X), healthy_only.score_samples(X))
    assert with_cracked.threshold_ == healthy_only.threshold_


def test_conformal_threshold_is_the_conformal_order_statistic():
    s = np.random.default_rng(3).permutation(np.arange(1.0, 100.0))  # 1..99
    # k = ceil((n + 1)(1 - alpha)) = ceil(100 * 0.95) = 95 -> the 95th smallest
    assert conformal_threshold(s, 0.05) == 95.0
    assert conformal_threshold(s, 0.01) == 99.0
    assert conformal_threshold(np.arange(1.0, 20.0), 0.05) == 19.0  # k = 19 = n
    # k = ceil(5 * 0.95) = 5 > n = 4: no order statistic guarantees 5 %, so it refuses
    with pytest.raises(ValueError, match="need at least 19 healthy calibration windows; got 4"):
        conformal_threshold(np.arange(1.0, 5.0), 0.05)
    assert conformal_threshold([np.nan, 1.0, 2.0], 0.5) == 2.0
    with pytest.raises(ValueError):
        conformal_threshold(s, 0.0)


@pytest.mark.parametrize("alpha, n_train", [(0.05, 59), (0.01, 199)])
def test_threshold_detector_false_alarm_rate_on_fresh_healthy_data(alpha, n_train):
    """Over repeated training sets, the rate of alarms on fresh healthy windows from the
    same (here skewed) distribution equals the conformal rate (n + 1 - k) / (n + 1)."""
    rng = np.random.default_rng(4)
    reps, m = 400, 200
    k = math.ceil((n_train + 1) * (1 - alpha))
    expected = (n_train + 1 - k) / (n_train + 1)
    assert expected == pytest.approx(alpha)  # n chosen so that the rate is exactly alpha
    rates = []
    for _ in range(reps):
        train = rng.lognormal(size=(n_train, 1))
        fresh = rng.lognormal(size=(m, 1))
        d = ThresholdDetector(feature="x0", false_alarm_rate=alpha).fit(train)
        rates.append(d.predict(fresh).mean())
    # the per-training-set rate is Beta(n + 1 - k, k); the mean over reps has variance
    # (Var p + E p(1 - p) / m) / reps
    a, b = n_train + 1 - k, k
    var_p = a * b / ((a + b) ** 2 * (a + b + 1))
    sd = math.sqrt((var_p + expected * (1 - expected) / m) / reps)
    assert abs(np.mean(rates) - expected) < 4 * sd


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "lof" else n for n in NOVELTY])
def test_cross_fitted_novelty_thresholds_keep_the_false_alarm_rate(name):
    """Healthy training data like the paper's: 6 recordings x 4 windows, each in 3
    identical copies (the healthy twins). Fresh healthy windows must not raise alarms
    more often than the 5 % target (cross-fitting errs low, never high)."""
    rng = np.random.default_rng(5)
    rates = []
    for _ in range(15):
        X, _, g = _clustered(rng, 6, 0, p=20, group_sd=0.0)
        X, g = np.vstack([X] * 3), np.concatenate([g] * 3)
        fresh, _, _ = _clustered(rng, 25, 0, p=20, group_sd=0.0)
        d = _detector(name).fit(X, np.zeros(len(X), dtype=int), groups=g)
        assert d.calibration_used_ == d.calibration  # "cross_fit" or "cross_fit_folds", the detector's default
        rates.append(d.predict(fresh).mean())
    # 15 x 100 fresh windows; binomial sd of the mean at 5 % is 0.0056 (plus the
    # training-set spread), so 0.05 + 0.025 is about 4 sd above the target
    assert np.mean(rates) <= 0.075


def test_in_sample_calibration_is_why_mahalanobis_cross_fits():
    rng = np.random.default_rng(6)
    X, _, g = _clustered(rng, 6, 0, p=20, group_sd=0.0)
    X, g = np.vstack([X] * 3), np.concatenate([g] * 3)
    fresh, _, _ = _clustered(rng, 50, 0, p=20, group_sd=0.0)
    d = make_detector("mahalanobis", calibration="in_sample").fit(X, groups=g)
    assert d.predict(fresh).mean() > 0.2  # far above 5 %: in-sample distances are too small


def test_explanations_are_exact_additive_decompositions():
    rng = np.random.default_rng(7)
    X, y, g = _clustered(rng, 10, 10, shift=1.5, p=5)
    cols = [f"f{j}" for j in range(5)]
    frame = pd.DataFrame(X, columns=cols)
    for name in ("logistic", "random_forest", "mahalanobis", "threshold"):
        d = _detector(name).fit(frame, y, groups=g)
        e = d.explain(frame, top_k=5)
        assert list(e.columns) == ["row", "rank", "feature", "contribution", "value", "score"]
        total = e.groupby("row")["contribution"].sum().to_numpy()
        s = d.score_samples(frame)
        if name == "logistic":
            np.testing.assert_allclose(total + d.model_[-1].intercept_[0], s, atol=1e-10)
        elif name == "random_forest":
            root = np.mean([t.tree_.value[0, 0, 1] / t.tree_.value[0, 0].sum() for t in d.model_[-1].estimators_])
            np.testing.assert_allclose(total + root, s, atol=1e-10)
        elif name == "mahalanobis":
            np.testing.assert_allclose(total, s, rtol=1e-8)
        else:
            assert e["feature"].unique().tolist() == [d.feature_]
            np.testing.assert_allclose(total, s)
        # ranks are ordered by contribution and values are the raw inputs
        first = e[e["row"] == 0]
        assert first["rank"].tolist() == list(range(1, len(first) + 1))
        assert first["contribution"].is_monotonic_decreasing
        assert np.allclose(first["value"], frame.loc[0, first["feature"]].to_numpy())


@pytest.mark.parametrize(
    "name", ["logistic", "random_forest", "svm", "one_class_svm", "mahalanobis", "lof", "threshold"]
)
def test_explanations_name_the_feature_that_carries_the_damage(name):
    rng = np.random.default_rng(8)
    X, y, g = _clustered(rng, 10, 10, p=6, shift=8.0, informative=[2])
    frame = pd.DataFrame(X, columns=[f"wavelet.{j}.energy" for j in range(6)])
    d = _detector(name).fit(frame, y, groups=g)
    top = d.explain(frame[y == 1], top_k=1)
    assert (top["feature"] == "wavelet.2.energy").mean() >= 0.9


@pytest.mark.parametrize("name", sorted(DETECTORS))
def test_missing_values_and_empty_columns(name):
    rng = np.random.default_rng(9)
    X, y, g = _clustered(rng, 8, 8, shift=4.0)
    X[rng.random(X.shape) < 0.1] = np.nan
    X[:, 4] = np.nan  # no value at all: dropped by the imputer
    frame = pd.DataFrame(X, columns=list("abcdef"))
    params = {"feature": "a"} if name == "threshold" else {}
    d = _detector(name, **params).fit(frame, y, groups=g)
    s = d.score_samples(frame)
    assert np.all(np.isfinite(s))
    assert roc_auc_score(y, s) > 0.9
    assert "e" not in set(d.explain(frame, top_k=6)["feature"])
    # columns are matched by name at prediction time
    np.testing.assert_allclose(d.score_samples(frame[list("fedcba")]), s)


@pytest.mark.parametrize("name", NOVELTY)
def test_n_components_counts_the_columns_the_imputer_keeps(name):
    # 6 columns, one without any value: the imputer keeps 5, so n_components=6 keeps 5 components
    # (a PCA of 6 components on 5 columns cannot be fitted)
    rng = np.random.default_rng(10)
    X, y, g = _clustered(rng, 8, 8, shift=4.0)
    X[:, 4] = np.nan
    d = _detector(name, n_components=6).fit(X, y, groups=g)
    pipelines = [m["prep"] if isinstance(m, dict) else m for m in d._models()]
    assert all(pl.named_steps["reduce"].n_components_ == 5 for pl in pipelines)
    assert roc_auc_score(y, d.score_samples(X)) > 0.9


def test_estimator_contract_and_registry():
    for name, cls in DETECTORS.items():
        d = make_detector(name)
        assert isinstance(d, cls)
        c = clone(d)
        assert c.get_params() == d.get_params()
        with pytest.raises(ValueError, match="not fitted"):
            d.score_samples(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="unknown detector"):
        make_detector("deep_net")
    with pytest.raises(ValueError, match="unknown parameter"):
        make_detector("logistic", n_estimators=3)
    # parameters are stored verbatim and validated in fit
    d = ThresholdDetector(direction="sideways")
    assert d.direction == "sideways"
    X = np.random.default_rng(0).normal(size=(10, 1))
    with pytest.raises(ValueError, match="direction"):
        d.fit(X)
    with pytest.raises(ValueError, match="both classes"):
        make_detector("logistic").fit(X, np.zeros(10, dtype=int))
    with pytest.raises(ValueError, match="both classes"):
        make_detector("threshold").fit(np.zeros((10, 2)), np.zeros(10, dtype=int))
    with pytest.raises(ValueError, match="0/1"):
        make_detector("svm").fit(X, np.arange(10))
    with pytest.raises(ValueError, match="5 % false alarms need at least 19 healthy calibration windows; got 10"):
        make_detector("mahalanobis").fit(X)
    fitted = make_detector("mahalanobis", false_alarm_rate=0.1).fit(X)  # 10 rows reach 1/11 < 10 %
    with pytest.raises(ValueError, match="features"):
        fitted.score_samples(np.zeros((2, 2)))


def test_youden_thresholds_split_separable_training_data():
    s = np.array([0.1, 0.2, 0.3, 0.7, 0.8, 0.9])
    y = np.array([0, 0, 0, 1, 1, 1])
    assert youden_threshold(s, y) == pytest.approx(0.5)
    rng = np.random.default_rng(10)
    X, y, g = _clustered(rng, 8, 8, shift=5.0)
    for name in ("logistic", "random_forest", "svm"):
        d = _detector(name, threshold_rule="youden").fit(X, y)
        assert (d.predict(X) == y).all()
    # the default rule is the classifier's own decision
    assert make_detector("random_forest").fit(X, y).threshold_ == 0.5
    assert make_detector("logistic").fit(X, y).threshold_ == 0.0


def test_feature_choice_of_the_threshold_detector_uses_training_data_only():
    rng = np.random.default_rng(11)
    X, y, g = _clustered(rng, 10, 10, p=8, shift=3.0, informative=[5])
    d = ThresholdDetector().fit(X, y)
    assert d.feature_ == "x5" and d.selection_auc_ > 0.9
    # robust z against the healthy rows: median 0 and MAD-scale 1 on the healthy training data
    z = d.score_samples(X[y == 0])
    assert abs(np.median(z)) < 1e-12
    assert np.median(np.abs(z)) * 1.482602218505602 == pytest.approx(1.0)


def test_aggregate_by_recording_majority_and_any():
    frame = pd.DataFrame({"recording_id": list("aaaabbbbcccc"), "label.health": ["healthy"] * 4 + ["cracked"] * 8})
    verdicts = np.array([0, 0, 0, 0, 1, 1, 0, 0, 1, 1, 1, 0])
    scores = np.arange(12, dtype=float)
    out = aggregate_by_recording(frame, scores, verdicts).set_index("recording_id")
    assert out.loc["a", "verdict_any"] == 0 and out.loc["a", "verdict_majority"] == 0
    assert out.loc["b", "verdict_any"] == 1 and out.loc["b", "verdict_majority"] == 0  # 2 of 4 is no majority
    assert out.loc["c", "verdict_majority"] == 1 and out.loc["c", "flagged_fraction"] == 0.75
    assert out.loc["b", "mean_score"] == pytest.approx(5.5) and out.loc["c", "max_score"] == 11.0
    assert out.loc["b", "label.health"] == "cracked" and out["n_windows"].tolist() == [4, 4, 4]
    with pytest.raises(ValueError):
        aggregate_by_recording(frame, scores[:3], verdicts)
