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


# ------------------------------------------------------------------ bootstrap by definition


def _metrics_by_definition(y, s, v, blocks, far_levels) -> dict[str, float]:
    """Every metric of metric_names() from the rows themselves: the AUCs by counting pairs
    (exact, as fractions), the verdict metrics from the confusion counts, tpr_at_far by
    walking the step ROC curve's cut points."""
    from fractions import Fraction

    pos, neg = y == 1, y == 0
    n_pos, n_neg = int(pos.sum()), int(neg.sum())

    def auc(same_block: bool) -> float:
        wins, pairs = Fraction(0), 0
        for i in np.flatnonzero(pos):
            for j in np.flatnonzero(neg):
                if same_block and blocks[i] != blocks[j]:
                    continue
                pairs += 1
                wins += 1 if s[i] > s[j] else Fraction(1, 2) if s[i] == s[j] else 0
        return float(wins / pairs) if pairs else math.nan

    def ratio(a: int, b: int) -> float:
        return a / b if b > 0 else math.nan

    tp, fp = int((pos & (v == 1)).sum()), int((neg & (v == 1)).sum())
    fn, tn = n_pos - tp, n_neg - fp
    out = {"roc_auc": auc(True), "roc_auc_pooled": auc(False)}
    out["balanced_accuracy"] = (ratio(tp, n_pos) + ratio(tn, n_neg)) / 2.0
    out["precision"] = ratio(tp, tp + fp)
    out["recall"] = ratio(tp, n_pos)
    out["f1"] = ratio(2 * tp, 2 * tp + fp + fn)
    out["false_alarm_rate"] = ratio(fp, fp + tn)
    for a in far_levels:
        best = 0.0
        for cut in np.unique(s)[::-1]:  # flag score >= cut
            if ratio(int((neg & (s >= cut)).sum()), n_neg) <= a + 1e-12:
                best = max(best, ratio(int((pos & (s >= cut)).sum()), n_pos))
        out[f"tpr_at_far_{100.0 * a:g}pct"] = best if n_pos and n_neg else math.nan
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bootstrap_intervals_are_the_resampled_rows_metrics(seed):
    """metric_table's vectorised bootstrap (one weight row per replicate, group-level
    counts) gives, bit for bit, the metrics of the replicates' rows: the groups drawn (the
    documented stratified draw, with the table's seed) and each group's rows repeated as
    often as it was drawn."""
    rng = np.random.default_rng(seed)
    groups = np.repeat([f"g{i}" for i in range(9)], rng.integers(2, 5, size=9))
    y = np.isin(groups, ["g0", "g2", "g3", "g7"]).astype(int)
    y[np.flatnonzero(groups == "g8")[0]] = 1  # one mixed group
    s = np.round(rng.normal(size=y.size) + y, 1)  # ties
    v = (s > 0.4).astype(int)
    blocks = rng.choice(["f1", "f2", "f3"], size=y.size)
    params = BootstrapParams(n_boot=60, seed=11, far_levels=(0.05, 0.3))
    table = metric_table(y, s, v, groups, params, blocks=blocks).set_index("metric")

    names, codes = np.unique(groups, return_inverse=True)
    strata = np.array([1 if y[codes == g].all() else 0 if not y[codes == g].any() else 2 for g in range(names.size)])
    W = cluster_bootstrap_counts(strata, params.n_boot, np.random.default_rng(params.seed))
    point = _metrics_by_definition(y, s, v, blocks, params.far_levels)
    replicates = []
    for counts in W.astype(int):
        rows = np.concatenate([np.repeat(np.flatnonzero(codes == g), counts[g]) for g in range(names.size)])
        replicates.append(_metrics_by_definition(y[rows], s[rows], v[rows], blocks[rows], params.far_levels))
    assert list(table.index) == list(point)
    for name in point:
        assert table.loc[name, "value"] == point[name] or (
            math.isnan(point[name]) and math.isnan(table.loc[name, "value"])
        )
        boot = np.array([r[name] for r in replicates])
        valid = boot[np.isfinite(boot)]
        assert table.loc[name, "n_boot_valid"] == valid.size
        tail = 100.0 * (1.0 - params.ci_level) / 2.0  # 2.5 % each side, as metric_table computes it
        low, high = np.percentile(valid, [tail, 100.0 - tail])
        assert (table.loc[name, "ci_low"], table.loc[name, "ci_high"]) == (low, high), name


def test_cluster_bootstrap_counts_count_the_draws():
    strata = np.array([0, 2, 0, 1, 1, 0, 1])
    W = cluster_bootstrap_counts(strata, 40, np.random.default_rng(5))
    rng = np.random.default_rng(5)
    expected = np.zeros((40, strata.size))
    for stratum in np.unique(strata):
        members = np.flatnonzero(strata == stratum)
        draws = members[rng.integers(0, members.size, size=(40, members.size))]
        for b in range(40):
            for g in draws[b]:
                expected[b, g] += 1
    np.testing.assert_array_equal(W, expected)
