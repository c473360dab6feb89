"""detect.forests: the random and isolation forests grown without scikit-learn's per-tree
overhead are scikit-learn's forests, attribute for attribute and node for node, and their
predictions are scikit-learn's to the last bit."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.ensemble import IsolationForest, RandomForestClassifier
from sklearn.impute import SimpleImputer
from sklearn.pipeline import Pipeline

from gearcm.detect import forests
from gearcm.detect.detectors import IsolationForestDetector, RandomForestDetector


def assert_same(a, b, path="forest"):
    """a and b are equal in type and in every attribute, recursively (trees by their
    node arrays, arrays by dtype, shape and value, attributes in the same order)."""
    assert type(a) is type(b), f"{path}: {type(a)} != {type(b)}"
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, path
        if a.dtype.names:
            for name in a.dtype.names:
                np.testing.assert_array_equal(a[name], b[name], err_msg=f"{path}.{name}")
        else:
            np.testing.assert_array_equal(a, b, err_msg=path)
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, dict):
        assert list(a) == list(b), f"{path}: {list(a)} != {list(b)}"
        for key in a:
            assert_same(a[key], b[key], f"{path}.{key}")
    elif type(a).__module__.startswith("sklearn"):
        assert_same(a.__getstate__(), b.__getstate__(), path)
    else:
        assert a == b or (a != a and b != b), f"{path}: {a!r} != {b!r}"  # NaN equals NaN


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(90, 12))
    y = (rng.random(90) < 0.35).astype(int)
    X[y == 1, :4] += 1.0
    X[:, 5] = np.round(X[:, 5])  # ties
    return X, y, rng.normal(size=(40, 12)) * 1.5


RF_PARAMS = [
    {},
    {"class_weight": "balanced"},
    {"class_weight": "balanced", "max_depth": 3, "min_samples_leaf": 2},
    {"max_features": None, "criterion": "entropy", "random_state": 7},
    {"max_features": 0.5, "min_samples_split": 5, "max_samples": 0.7},
]


@pytest.mark.parametrize("params", RF_PARAMS)
def test_random_forest_is_scikit_learns(data, params):
    X, y, T = data
    params = {"n_estimators": 25, "random_state": 0, **params}
    expected = RandomForestClassifier(**params).fit(X, y)
    forest = forests.fit_random_forest(RandomForestClassifier(**params), X, y)
    assert_same(expected.__dict__, forest.__dict__)
    assert forest.get_params() == expected.get_params()  # n_estimators restored
    np.testing.assert_array_equal(forests.predict_proba_random_forest(forest, T), expected.predict_proba(T))
    np.testing.assert_array_equal(forest.predict_proba(T), expected.predict_proba(T))
    np.testing.assert_array_equal(forest.feature_importances_, expected.feature_importances_)


IF_PARAMS = [{}, {"max_samples": 40}, {"max_features": 0.5, "random_state": 3}, {"bootstrap": True}]


@pytest.mark.parametrize("params", IF_PARAMS)
def test_isolation_forest_is_scikit_learns(data, params):
    X, _, T = data
    params = {"n_estimators": 20, "random_state": 0, **params}
    expected = IsolationForest(**params).fit(X)
    forest = forests.fit_isolation_forest(IsolationForest(**params), X)
    assert_same(expected.__dict__, forest.__dict__)
    assert forest.get_params() == expected.get_params()
    T = T.copy()
    T[0, 2] = np.nan  # a missing value takes the trees' default branch in both
    np.testing.assert_array_equal(forests.score_isolation_forest(forest, T), expected.score_samples(T))


@pytest.mark.filterwarnings("ignore:Some inputs do not have OOB scores")
def test_other_configurations_are_fitted_by_scikit_learn(data):
    X, y, _ = data
    for forest in (
        RandomForestClassifier(n_estimators=5, random_state=None),
        RandomForestClassifier(n_estimators=5, random_state=0, bootstrap=False),
        RandomForestClassifier(n_estimators=5, random_state=0, oob_score=True),
    ):
        fitted = forests.fit_random_forest(forest, X, y)
        assert len(fitted.estimators_) == 5
    same = RandomForestClassifier(n_estimators=5, random_state=0, bootstrap=False)
    assert_same(same.fit(X, y).__dict__, forests.fit_random_forest(same.__class__(**same.get_params()), X, y).__dict__)
    with_nan = X.copy()
    with_nan[3, 1] = np.nan  # the trees route missing values: scikit-learn's own fit
    expected = RandomForestClassifier(n_estimators=5, random_state=0).fit(with_nan, y)
    assert_same(
        expected.__dict__,
        forests.fit_random_forest(RandomForestClassifier(n_estimators=5, random_state=0), with_nan, y).__dict__,
    )
    fitted = forests.fit_isolation_forest(IsolationForest(n_estimators=5, contamination=0.1, random_state=0), X)
    assert_same(IsolationForest(n_estimators=5, contamination=0.1, random_state=0).fit(X).__dict__, fitted.__dict__)


def test_the_detectors_hold_scikit_learns_pipelines(data):
    X, y, T = data
    rf = RandomForestDetector(n_estimators=30).fit(X, y)
    expected = Pipeline(
        [
            ("impute", SimpleImputer(strategy="median", keep_empty_features=False)),
            ("model", RandomForestClassifier(n_estimators=30, class_weight="balanced", random_state=0)),
        ]
    ).fit(X, y)
    assert_same(expected[0].__dict__, rf.model_[0].__dict__)
    assert_same(expected[-1].__dict__, rf.model_[-1].__dict__)
    np.testing.assert_array_equal(rf.score_samples(T), expected.predict_proba(T)[:, 1])
    iso = IsolationForestDetector(n_estimators=30, calibration="in_sample").fit(X, y)
    expected = Pipeline(
        [
            ("impute", SimpleImputer(strategy="median", keep_empty_features=False)),
            ("model", IsolationForest(n_estimators=30, random_state=0)),
        ]
    ).fit(X[y == 0])
    assert_same(expected[-1].__dict__, iso.model_[-1].__dict__)
    np.testing.assert_array_equal(iso.score_samples(T), -expected.score_samples(T))
