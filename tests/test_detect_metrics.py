"""detect.metrics: metric definitions against scikit-learn, the cluster bootstrap, and
the coverage of its intervals in a simulation with known truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import norm
from sklearn.metrics import (
    balanced_accuracy_score,
    f1_score,
    precision_score,
    recall_score,
    roc_auc_score,
    roc_curve,
)

from gearcm.detect.metrics import (
    BootstrapParams,
    cluster_bootstrap_counts,
    metric_names,
    metric_table,
    roc_auc,
    tpr_at_far,
)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 1), st.integers(-5, 5)), min_size=2, max_size=80).filter(
        lambda rows: len({r[0] for r in rows}) == 2
    )
)
def test_auc_and_tpr_at_far_match_sklearn_with_ties(rows):
    y = np.array([r[0] for r in rows])
    s = np.array([r[1] for r in rows], dtype=float)  # many ties
    assert roc_auc(y, s) == pytest.approx(roc_auc_score(y, s), abs=1e-12)
    fpr, tpr, _ = roc_curve(y, s, drop_intermediate=False)
    for far in (0.01, 0.05, 0.3):
        assert tpr_at_far(y, s, far) == pytest.approx(tpr[fpr <= far + 1e-12].max(), abs=1e-12)


def test_point_estimates_match_sklearn():
    rng = np.random.default_rng(0)
    groups = np.repeat(np.arange(30), 5)
    y = (groups % 3 == 0).astype(int)
    s = rng.normal(size=y.size) + y
    v = (s > 0.6).astype(int)
    t = metric_table(y, s, v, groups, BootstrapParams(n_boot=50)).set_index("metric")
    assert list(t.index) == metric_names()
    assert t.loc["roc_auc", "value"] == pytest.approx(roc_auc_score(y, s))
    assert t.loc["balanced_accuracy", "value"] == pytest.approx(balanced_accuracy_score(y, v))
    assert t.loc["precision", "value"] == pytest.approx(precision_score(y, v))
    assert t.loc["recall", "value"] == pytest.approx(recall_score(y, v))
    assert t.loc["f1", "value"] == pytest.approx(f1_score(y, v))
    assert t.loc["false_alarm_rate", "value"] == pytest.approx(v[y == 0].mean())
    assert (t["n_test_windows"] == y.size).all() and (t["n_test_groups"] == 30).all()
    assert (t["ci_low"] <= t["value"]).all() and (t["value"] <= t["ci_high"]).all()


def test_single_class_test_set_gives_nan_with_a_reason():
    y = np.ones(8, dtype=int)
    t = metric_table(y, np.arange(8.0), np.ones(8, dtype=int), np.repeat(["a", "b"], 4), BootstrapParams(n_boot=20))
    t = t.set_index("metric")
    for name in ("roc_auc", "balanced_accuracy", "false_alarm_rate", "tpr_at_far_5pct"):
        assert math.isnan(t.loc[name, "value"]) and "single class" in t.loc[name, "reason"]
    assert t.loc["recall", "value"] == 1.0 and t.loc["recall", "reason"] == ""
    empty = metric_table([], np.array([]), np.array([]), [])
    assert empty["value"].isna().all() and (empty["reason"] == "empty test set").all()


def test_within_fold_auc_ignores_scale_shifts_between_folds():
    # two folds, each perfectly separated, but fold 2's scores are shifted up by 10
    s = np.r_[[0.0, 1.0, 2.0, 3.0], [10.0, 11.0, 12.0, 13.0]]
    y = np.array([0, 0, 1, 1, 0, 0, 1, 1])
    fold = np.repeat(["f1", "f2"], 4)
    groups = np.array(["h1", "h1", "c1", "c1", "h2", "h2", "c2", "c2"])
    t = metric_table(y, s, (s > 1.5).astype(int), groups, BootstrapParams(n_boot=50), blocks=fold).set_index("metric")
    assert t.loc["roc_auc", "value"] == 1.0
    assert t.loc["roc_auc_pooled", "value"] == pytest.approx(roc_auc_score(y, s)) and roc_auc_score(y, s) < 1.0
    assert roc_auc(y, s, blocks=fold) == 1.0


def test_bootstrap_resamples_groups_not_windows():
    """Copying every window ten times inside its group adds no information: the estimate
    and the interval are unchanged (a window bootstrap would shrink the interval ~3x)."""
    rng = np.random.default_rng(1)
    groups = np.repeat(np.arange(16), 3)
    y = (groups >= 8).astype(int)
    s = rng.normal(size=y.size) + 0.8 * y + np.repeat(rng.normal(size=16), 3)
    v = (s > 0.5).astype(int)
    p = BootstrapParams(n_boot=300, seed=7)
    base = metric_table(y, s, v, groups, p)
    copies = metric_table(np.tile(y, 10), np.tile(s, 10), np.tile(v, 10), np.tile(groups, 10), p)
    for column in ("value", "ci_low", "ci_high"):
        np.testing.assert_allclose(copies[column].to_numpy(), base[column].to_numpy(), equal_nan=True)
    assert (copies["n_test_windows"] == 10 * y.size).all() and (copies["n_test_groups"] == 16).all()


def test_cluster_bootstrap_counts_keep_each_stratum_size():
    strata = np.array([0, 0, 0, 1, 1, 2])
    W = cluster_bootstrap_counts(strata, 500, np.random.default_rng(2))
    assert W.shape == (500, 6)
    np.testing.assert_array_equal(W[:, strata == 0].sum(axis=1), 3)
    np.testing.assert_array_equal(W[:, strata == 1].sum(axis=1), 2)
    np.testing.assert_array_equal(W[:, 5], 1)  # a stratum of one group is always drawn once
    assert W[:, 0].mean() == pytest.approx(1.0, abs=0.15)


def test_cluster_bootstrap_intervals_cover_the_truth():
    """Clustered scores: window score = mu * cracked + u_group + e_window with u ~ N(0,
    su^2), e ~ N(0, se^2). Pairs always come from different groups, so the true AUC is
    Phi(mu / sqrt(2 (su^2 + se^2))); with verdict "score > t" the true recall is
    Phi((mu - t) / s) and the true false-alarm rate Phi(-t / s), s = sqrt(su^2 + se^2).
    Nominal 95 % intervals must cover each truth in 88-99 % of 200 simulated studies."""
    mu, su, se, t = 1.0, 0.7, 1.0, 1.0
    sd = math.sqrt(su**2 + se**2)
    truth = {
        "roc_auc": norm.cdf(mu / math.sqrt(2) / sd),
        "recall": norm.cdf((mu - t) / sd),
        "false_alarm_rate": norm.cdf(-t / sd),
    }
    rng = np.random.default_rng(3)
    n_groups, windows = 20, 4
    groups = np.repeat(np.arange(2 * n_groups), windows)
    y = (groups >= n_groups).astype(int)
    hits = {name: 0 for name in truth}
    reps = 200
    for rep in range(reps):
        s = mu * y + np.repeat(rng.normal(0, su, 2 * n_groups), windows) + rng.normal(0, se, y.size)
        table = metric_table(y, s, (s > t).astype(int), groups, BootstrapParams(n_boot=400, seed=rep)).set_index(
            "metric"
        )
        for name, value in truth.items():
            hits[name] += table.loc[name, "ci_low"] <= value <= table.loc[name, "ci_high"]
    for name, count in hits.items():
        assert 0.88 <= count / reps <= 0.99, (name, count / reps)
