"""Calibration of the novelty thresholds: how many healthy windows a target false-alarm rate
needs (and the refusal when there are fewer), and the false-alarm rate on fresh healthy data
when the features outnumber the healthy training windows (p > n), where the truth is known."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pandas as pd
import pytest
from threadpoolctl import threadpool_limits

from gearcm.detect.detectors import (
    CalibrationSizeError,
    calibration_rows_needed,
    conformal_threshold,
    make_detector,
)
from gearcm.detect.evaluation import evaluate

NOVELTY = ("isolation_forest", "one_class_svm", "mahalanobis", "lof")
FAST = {"isolation_forest": {"n_estimators": 40}}


@pytest.fixture(autouse=True)
def _one_thread():
    with threadpool_limits(limits=1):
        yield


@pytest.mark.parametrize("alpha, needed", [(0.05, 19), (0.01, 99), (0.1, 9), (0.3, 3), (0.5, 1)])
def test_rows_needed_is_the_smallest_n_whose_order_statistic_exists(alpha, needed):
    # k = ceil((n + 1)(1 - alpha)) <= n  <=>  n >= 1/alpha - 1
    assert calibration_rows_needed(alpha) == needed
    k = math.ceil((needed + 1) * (1 - alpha) - 1e-12)
    assert k <= needed
    if needed > 1:
        assert math.ceil(needed * (1 - alpha) - 1e-12) > needed - 1  # one row fewer: k > n
    s = np.arange(1.0, needed + 1)
    assert conformal_threshold(s, alpha) == s[k - 1]
    if needed > 1:
        with pytest.raises(CalibrationSizeError):
            conformal_threshold(s[:-1], alpha)


def test_too_few_healthy_windows_say_what_they_would_need():
    with pytest.raises(ValueError, match=r"5 % false alarms need at least 19 healthy calibration windows; got 12"):
        conformal_threshold(np.arange(12.0), 0.05)
    rng = np.random.default_rng(0)
    for name in NOVELTY + ("threshold",):
        X = rng.normal(size=(30, 4))
        y = np.r_[np.zeros(12, dtype=int), np.ones(18, dtype=int)]  # 12 healthy rows
        with pytest.raises(CalibrationSizeError, match="need at least 19 healthy calibration windows; got 12") as info:
            make_detector(name, **FAST.get(name, {})).fit(X, y)
        assert (info.value.needed, info.value.got) == (19, 12)
        # a 10 % target needs 9: the same rows then suffice
        make_detector(name, false_alarm_rate=0.1, **FAST.get(name, {})).fit(X, y)
    # the counts survive pickling (process pools carry the error back)
    error = pickle.loads(pickle.dumps(CalibrationSizeError("m", 19, 12)))
    assert (str(error), error.needed, error.got) == ("m", 19, 12)


def test_evaluate_turns_a_fold_with_too_few_healthy_windows_into_a_failure_row():
    rng = np.random.default_rng(1)
    rows = []
    for r in range(6):  # 6 recordings x 4 windows; in each grouped_cv fold 16-20 training windows
        for health in ("healthy", "cracked"):
            for _ in range(4):
                rows.append({"recording_id": f"{health}{r}", "label.health": health, "fourier.1.mesh": rng.normal()})
    frame = pd.DataFrame(rows)
    frame.loc[frame["label.health"] == "cracked", "fourier.1.mesh"] += 5
    result = evaluate(frame, ["mahalanobis"], ["fourier"], protocols=["grouped_cv"], n_boot=10)
    assert len(result.failures) > 0
    assert result.failures["reason"].str.contains("need at least 19 healthy calibration windows; got").all()


def _factor_model(rng, p, groups, per, tau=0.5, loadings=None):
    """Healthy windows of ``groups`` recordings: 3 latent factors + unit noise + a recording offset
    of sd ``tau`` (windows of one recording are dependent, as in real data)."""
    L = rng.normal(size=(3, p)) if loadings is None else loadings
    offsets = np.repeat(tau * rng.normal(size=(groups, p)), per, axis=0)
    X = rng.normal(size=(groups * per, 3)) @ L + rng.normal(size=(groups * per, p)) + offsets
    return X, np.repeat(np.arange(groups), per), L


def _fresh_false_alarm_rates(name, p, sets, calibration=None):
    rng = np.random.default_rng(p)
    params = dict(FAST.get(name, {}))
    if calibration:
        params["calibration"] = calibration
    rates = []
    for _ in range(sets):
        X, g, L = _factor_model(rng, p, groups=12, per=5)
        fresh, _, _ = _factor_model(rng, p, groups=50, per=10, loadings=L)
        d = make_detector(name, **params).fit(X, np.zeros(len(X), dtype=int), groups=g)
        rates.append(d.predict(fresh).mean())
    return np.array(rates)


def _binomial_bound(n, alpha, m, sets, z=3.0):
    """alpha + z sd of the mean false-alarm rate over ``sets`` training sets of n exchangeable
    healthy windows, each judged on m fresh windows: the per-set rate of the conformal
    threshold is Beta(n + 1 - k, k), k = ceil((n + 1)(1 - alpha)), with mean (n + 1 - k)/(n + 1);
    the m fresh verdicts add binomial variance p(1 - p)/m."""
    k = math.ceil((n + 1) * (1 - alpha) - 1e-12)
    a, b = n + 1 - k, k
    mean = a / (a + b)
    var_p = a * b / ((a + b) ** 2 * (a + b + 1))
    return mean + z * math.sqrt((var_p + mean * (1 - mean) / m) / sets)


@pytest.mark.parametrize("name", NOVELTY)
def test_p_much_larger_than_n_keeps_the_false_alarm_rate(name):
    """p = 200 features, 60 healthy windows from 12 recordings: the rate on fresh healthy
    recordings stays within the binomial bound of the 5 % target. Cross-fitting errs low
    (calibration by models fitted on 2/3 of the rows), never high; it must still raise alarms."""
    sets = 12
    rates = _fresh_false_alarm_rates(name, 200, sets)
    bound = _binomial_bound(60, 0.05, 500, sets)  # 0.070 for 12 sets
    assert rates.mean() <= bound
    assert rates.mean() >= 0.01


def test_a_refitted_ledoit_wolf_distance_is_why_mahalanobis_scores_with_its_fold_models():
    """The same data, the Mahalanobis threshold cross-fitted but the score taken from one
    model refitted on all 60 rows: its less shrunk covariance gives fresh rows larger
    distances than the fold models gave the held-out rows -- far above the bound."""
    sets = 12
    rates = _fresh_false_alarm_rates("mahalanobis", 200, sets, calibration="cross_fit")
    assert rates.mean() > 2 * _binomial_bound(60, 0.05, 500, sets)
