"""detect.detectors under scikit-learn's estimator checks: every registered detector, built
by make_detector, is a binary classifier that clones, pickles, validates its input, raises
NotFittedError and declares its tags -- except where its 0/1 labels cannot be anything else."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from sklearn.base import clone, is_classifier
from sklearn.metrics import roc_auc_score
from sklearn.model_selection import StratifiedKFold, cross_val_score
from sklearn.utils.estimator_checks import parametrize_with_checks
from threadpoolctl import threadpool_limits

from gearcm.detect.detectors import DETECTORS, make_detector

# small ensembles keep the checks fast. The checks fit a few dozen rows, some with 10 healthy ones:
# fewer than the 19 a 5 % conformal threshold needs, which the detectors refuse (CalibrationSizeError),
# so the calibrated detectors get a 25 % target (3 rows). Every other parameter is the default.
_SMALL = {"false_alarm_rate": 0.25}
FAST = {
    "random_forest": {"n_estimators": 10},
    "isolation_forest": {"n_estimators": 10, **_SMALL},
    "one_class_svm": _SMALL,
    "mahalanobis": _SMALL,
    "lof": _SMALL,
    "threshold": _SMALL,
}

# A detector's labels mean 0 = healthy and 1 = cracked, so it refuses other label values
# rather than guess which one is damage. These checks fit with other labels (scikit-learn
# binarises its test targets to 1/2 when their smallest value is 1); what the last three
# test is checked with 0/1 labels in test_input_types_and_dtypes_give_the_same_verdicts.
LABEL_CHECKS = {
    "check_classifiers_classes": "fits with labels 'one'/'two' and -1/1; detector labels are 0 = healthy, 1 = cracked",
    "check_estimators_dtypes": "fits with labels 1/2, which a detector refuses (dtypes are tested below with 0/1)",
    "check_classifier_data_not_an_array": "fits with labels 1/2, which a detector refuses (lists, pandas: below)",
    "check_fit2d_1feature": "fits with labels 1/2, which a detector refuses (one feature: below)",
}


def _detector(name, **params):
    return make_detector(name, **{**FAST.get(name, {}), **params})


@pytest.fixture(autouse=True)
def _one_thread():
    # the checks fit a few dozen rows, where waking OpenMP threads costs 50 times the work
    with threadpool_limits(limits=1):
        yield


@parametrize_with_checks(
    [_detector(name) for name in sorted(DETECTORS)],
    expected_failed_checks=lambda detector: LABEL_CHECKS,
    xfail_strict=True,  # a documented failure that starts passing must leave the list
)
def test_scikit_learn_estimator_checks(estimator, check):
    check(estimator)


class _ArrayLike:
    """Exposes only ``__array__``, as array wrappers that are not ndarrays do."""

    def __init__(self, values):
        self._values = values

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self._values, dtype=dtype)


def _healthy_and_cracked(rng, n=40, p=4):
    """Integer-valued X (n, p), exact in every dtype below, with cracked rows shifted."""
    y = np.tile([0, 1], n // 2)
    X = np.round(3 * rng.uniform(size=(n, p))) + 2 * y[:, None]
    return X, y


@pytest.mark.parametrize("name", sorted(DETECTORS))
def test_input_types_and_dtypes_give_the_same_verdicts(name):
    X, y = _healthy_and_cracked(np.random.default_rng(4))
    expected = _detector(name).fit(X, y).decision_function(X)
    variants = [
        (X.astype(np.float32), y),
        (X.astype(np.int64), y),
        (X.astype(np.int32), y),
        (X.tolist(), y.tolist()),
        (_ArrayLike(X), _ArrayLike(y)),
        (pd.DataFrame(X, columns=[f"f{j}" for j in range(X.shape[1])]), pd.Series(y)),
    ]
    for X_in, y_in in variants:
        d = _detector(name).fit(X_in, y_in)
        np.testing.assert_array_equal(d.decision_function(X_in), expected, err_msg=type(X_in).__name__)
        np.testing.assert_array_equal(d.predict(X_in), (expected > 0).astype(int))
    one = _detector(name).fit(X[:, :1], y)
    assert one.n_features_in_ == 1 and one.predict(X[:, :1]).shape == (X.shape[0],)


@pytest.mark.parametrize("name", sorted(DETECTORS))
def test_labels_other_than_healthy_and_cracked_are_refused(name):
    X, y = _healthy_and_cracked(np.random.default_rng(5))
    for labels in (y + 1, 2 * y - 1, np.where(y == 1, "cracked", "healthy"), y + 0.5):
        with pytest.raises(ValueError, match="0/1"):
            _detector(name).fit(X, labels)
    # booleans and 0.0/1.0 are the same labels
    expected = _detector(name).fit(X, y).decision_function(X)
    np.testing.assert_array_equal(_detector(name).fit(X, y == 1).decision_function(X), expected)
    np.testing.assert_array_equal(_detector(name).fit(X, y.astype(float)).decision_function(X), expected)


def test_scikit_learn_scorers_read_the_damage_score():
    X, y = _healthy_and_cracked(np.random.default_rng(6), n=60)
    X = X + np.random.default_rng(7).normal(size=X.shape)  # overlapping classes: AUC below 1
    folds = list(StratifiedKFold(n_splits=3).split(X, y))
    for name in ("logistic", "mahalanobis", "threshold"):
        d = _detector(name)
        assert is_classifier(d)
        # "roc_auc" scores decision_function, a shift of score_samples: the same AUC
        scores = cross_val_score(d, X, y, scoring="roc_auc", cv=folds)
        direct = [
            roc_auc_score(y[test], clone(d).fit(X[train], y[train]).score_samples(X[test])) for train, test in folds
        ]
        assert 0.5 < np.mean(direct) < 1.0
        np.testing.assert_allclose(scores, direct, rtol=0, atol=1e-12)
