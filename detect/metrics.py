"""Detection metrics with cluster-bootstrap confidence intervals.

Inputs are aligned arrays over the n test rows (windows): y (1 = cracked), a continuous
damage score (higher = more damaged), a 0/1 verdict, and the physical-recording group of
each row (:func:`detect.groups.physical_groups`). A window may appear more than once (one
row per fold that tested it); it stays in its group.

Metrics (``metric_names``):

- ``roc_auc``: P(score of a cracked row > score of a healthy row), ties counted 1/2 (the
  Mann-Whitney statistic, from rank counts), over the pairs *scored by the same model*
  (rows of the same fold, ``blocks``): the ranking quality of the fold models, unaffected
  by score scales that differ between folds. A curve statistic: no threshold involved.
- ``roc_auc_pooled``: the same over all pairs of the pooled scores (the AUC of the pooled
  out-of-fold ROC curve); it also penalises fold-to-fold shifts of the scores, so it is
  <= roc_auc when the folds' scales disagree. Equal to roc_auc with one fold.
- ``balanced_accuracy`` = (TPR + TNR) / 2, ``precision`` = TP / (TP + FP), ``recall`` =
  TPR = TP / (TP + FN), ``f1`` = 2 TP / (2 TP + FP + FN), ``false_alarm_rate`` = FP / (FP +
  TN): from the detector's *verdicts*, whose threshold was fixed on training data.
- ``tpr_at_far_<x>pct``: the detection rate at false-alarm rate x % read off the test ROC
  curve: max TPR over cut points whose FPR <= x % (the step ROC, no interpolation). It is a
  curve statistic: the cut point is the one an oracle would pick with the test healthy
  scores in hand, so it is *not* an achievable verdict rule (the verdict metrics above
  are). With few healthy windows, x % may round down to zero false alarms.

Confidence intervals: percentile intervals of a stratified cluster bootstrap. The
resampling unit is the physical group, never the window: each replicate draws, with
replacement, as many groups as there are, separately among all-healthy, all-cracked and
(rare) mixed groups, so every replicate keeps both classes. All replicates are computed
at once: per-group sufficient statistics (verdict counts; the cracked x healthy pair
counts C[g, h] of "score_g > score_h" and M[g, h] of pairs, from rank statistics; the
cracked and healthy rows of each group at or above each ROC cut point) are combined with
the (B, G) matrix of resampling counts. Every numerator and denominator is then a sum of
whole (or half) counts, exact in float64, so a replicate's metrics are exactly those of
its resampled rows (tests/test_detect_metrics.py recomputes them row by row). A metric
undefined in a replicate (e.g. precision with no flag) is left out of its interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = [
    "BootstrapParams",
    "metric_names",
    "roc_auc",
    "tpr_at_far",
    "metric_table",
    "cluster_bootstrap_counts",
]

_VERDICT_METRICS = ("balanced_accuracy", "precision", "recall", "f1", "false_alarm_rate")


@dataclass(frozen=True)
class BootstrapParams:
    """n_boot: replicates (0: no intervals); seed: of the resampling; ci_level: coverage of
    the percentile interval; far_levels: false-alarm rates for ``tpr_at_far_*``."""

    n_boot: int = 1000
    seed: int = 0
    ci_level: float = 0.95
    far_levels: tuple[float, ...] = (0.01, 0.05)

    def __post_init__(self) -> None:
        if int(self.n_boot) != self.n_boot or self.n_boot < 0:
            raise ValueError(f"n_boot must be a non-negative integer, got {self.n_boot!r}")
        if not 0.0 < self.ci_level < 1.0:
            raise ValueError(f"ci_level must be in (0, 1), got {self.ci_level!r}")
        if not all(0.0 < a < 1.0 for a in self.far_levels):
            raise ValueError(f"far_levels must lie in (0, 1), got {self.far_levels!r}")


def _far_name(level: float) -> str:
    return f"tpr_at_far_{100.0 * level:g}pct"


def metric_names(far_levels=(0.01, 0.05)) -> list[str]:
    """Names of the metrics of :func:`metric_table`, in its order."""
    return ["roc_auc", "roc_auc_pooled", *_VERDICT_METRICS, *(_far_name(a) for a in far_levels)]


def _codes(groups) -> tuple[np.ndarray, int]:
    _, codes = np.unique(np.asarray(groups, dtype=object).astype(str), return_inverse=True)
    return codes.ravel(), int(codes.max()) + 1 if codes.size else 0


def cluster_bootstrap_counts(strata: np.ndarray, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """(n_boot, G) resampling counts: entry [b, g] is how often group g is drawn in
    replicate b. strata (G,): stratum of each group; within each stratum, as many groups as
    it holds are drawn with replacement."""
    G = strata.size
    W = np.zeros(n_boot * G)
    offsets = (np.arange(n_boot) * G)[:, None]
    for s in np.unique(strata):
        members = np.flatnonzero(strata == s)
        draws = members[rng.integers(0, members.size, size=(n_boot, members.size))]
        W += np.bincount((offsets + draws).ravel(), minlength=n_boot * G)
    return W.reshape(n_boot, G)


def _pair_counts(y, s, codes, G, blocks) -> tuple[np.ndarray, np.ndarray]:
    """(C, M), both (G, G): M[g, h] = number of (cracked row of g, healthy row of h) pairs in
    the same block, C[g, h] = the sum over those pairs of [s_i > s_j] + 0.5 [s_i = s_j];
    by binary search in each (block, healthy group)'s sorted scores."""
    C = np.zeros((G, G))
    M = np.zeros((G, G))
    pos = y == 1
    for b in np.unique(blocks):
        in_b = blocks == b
        bp, bn = in_b & pos, in_b & ~pos
        if not bp.any() or not bn.any():
            continue
        s_pos, g_pos = s[bp], codes[bp]
        n_codes, s_neg = codes[bn], s[bn]
        for h in np.unique(n_codes):
            ref = np.sort(s_neg[n_codes == h])
            below = np.searchsorted(ref, s_pos, side="left")
            ties = np.searchsorted(ref, s_pos, side="right") - below
            C[:, h] += np.bincount(g_pos, weights=below + 0.5 * ties, minlength=G)
        M += np.outer(np.bincount(g_pos, minlength=G), np.bincount(n_codes, minlength=G))
    return C, M


def _divide(a, b):
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(b > 0, a / np.where(b > 0, b, 1.0), np.nan)


def _quadratic(W, C) -> np.ndarray:
    """w' C w (R,) for each row w of W (R, G). W holds counts and C counts or half-counts,
    so every product and partial sum is exact in float64 and the result does not depend
    on the order of the sums (matrix products instead of a three-operand einsum)."""
    return np.sum((W @ C) * W, axis=1)


def _all_metrics(W, y, s, v, codes, G, far_levels, blocks=None) -> dict[str, np.ndarray]:
    """Every metric for each weight row of W (R, G): dict name -> (R,). blocks (n,) int:
    roc_auc counts only pairs within a block (None: one block).

    Every numerator and denominator is a sum of counts (exact in float64), so each metric
    is the same quotient however the sums are arranged."""
    onehot = np.zeros((codes.size, G))
    onehot[np.arange(codes.size), codes] = 1.0
    stats = onehot.T @ np.column_stack([y * v, (1 - y) * v, y * (1 - v), (1 - y) * (1 - v), y, 1 - y])
    tp, fp, fn, tn, P, N = (W @ stats).T
    out: dict[str, np.ndarray] = {}
    if blocks is None:
        C, _ = _pair_counts(y, s, codes, G, np.zeros(codes.size, dtype=int))
        out["roc_auc"] = _divide(_quadratic(W, C), P * N)
        out["roc_auc_pooled"] = out["roc_auc"]
    else:
        C, M = _pair_counts(y, s, codes, G, blocks)
        out["roc_auc"] = _divide(_quadratic(W, C), _quadratic(W, M))
        C, _ = _pair_counts(y, s, codes, G, np.zeros(codes.size, dtype=int))
        out["roc_auc_pooled"] = _divide(_quadratic(W, C), P * N)
    tpr, tnr = _divide(tp, P), _divide(tn, N)
    out["balanced_accuracy"] = (tpr + tnr) / 2.0
    out["precision"] = _divide(tp, tp + fp)
    out["recall"] = tpr
    out["f1"] = _divide(2.0 * tp, 2.0 * tp + fp + fn)
    out["false_alarm_rate"] = _divide(fp, fp + tn)
    if far_levels:
        order = np.argsort(-s, kind="stable")
        s_sorted, y_sorted = s[order], y[order]
        ends = np.flatnonzero(np.r_[s_sorted[1:] != s_sorted[:-1], True])  # last row of each tie block
        # (E, G): cracked / healthy rows of each group scored at or above each cut point; a
        # replicate's ROC counts at cut point e are its weights times row e (exact sums)
        ranked = onehot[order]
        pos_above = np.cumsum(ranked * y_sorted[:, None], axis=0)[ends]
        neg_above = np.cumsum(ranked * (1 - y_sorted)[:, None], axis=0)[ends]
        valid = (P > 0) & (N > 0)
        P_safe, N_safe = np.where(P > 0, P, 1.0), np.where(N > 0, N, 1.0)
        for a in far_levels:
            # The FPR and TPR of a replicate never decrease along the cut points (counts
            # with weights >= 0, divided by a fixed total: rounding keeps the order), so the
            # cut points with FPR <= a are a prefix and the best TPR is at its end: its
            # length k per replicate by bisection, without the whole (R, E) curve.
            limit = a + 1e-12
            lo, hi = np.zeros(W.shape[0], dtype=int), np.full(W.shape[0], ends.size)
            while np.any(active := lo < hi):
                mid = (lo + hi) // 2
                fp = np.einsum("rg,rg->r", W, neg_above[np.minimum(mid, ends.size - 1)])
                ok = (N > 0) & (fp / N_safe <= limit)
                lo = np.where(active & ok, mid + 1, lo)
                hi = np.where(active & ~ok, mid, hi)
            tp = np.einsum("rg,rg->r", W, pos_above[np.maximum(lo - 1, 0)])
            out[_far_name(a)] = np.where(valid, np.where(lo > 0, tp / P_safe, 0.0), np.nan)
    return out


def roc_auc(y, score, blocks=None) -> float:
    """Mann-Whitney ROC-AUC of score for y (1 positive), over the (positive, negative)
    pairs within each block of ``blocks`` (n,) (None: all pairs); NaN without pairs."""
    y = np.asarray(y).astype(int)
    s = np.asarray(score, dtype=float)
    codes = np.zeros(y.size, dtype=int)
    if blocks is None:
        block_codes = codes
    elif np.asarray(blocks).dtype.kind in "iu":  # only which rows share a block matters
        block_codes = np.unique(np.asarray(blocks), return_inverse=True)[1].ravel()
    else:
        block_codes = _codes(blocks)[0]
    # the point estimate of _all_metrics' roc_auc (one group): pair counts C / M; with one
    # block M is the product of the class sizes
    C, M = _pair_counts(y, s, codes, 1, block_codes)
    return float(_divide(C[0, 0], M[0, 0]))


def tpr_at_far(y, score, far: float) -> float:
    """Max TPR over the step ROC curve's cut points with FPR <= far; NaN with one class."""
    y = np.asarray(y).astype(int)
    s = np.asarray(score, dtype=float)
    codes = np.zeros(y.size, dtype=int)
    return float(_all_metrics(np.ones((1, 1)), y, s, np.zeros_like(y), codes, 1, (far,))[_far_name(far)][0])


def _reason(n_pos: int, n_neg: int, n_flag: int) -> str:
    """Why a metric is undefined (called only for a NaN value)."""
    if n_pos == 0 or n_neg == 0:
        return "test set has a single class (" + ("no cracked" if n_pos == 0 else "no healthy") + " windows)"
    if n_flag == 0:
        return "no window flagged"
    return "no fold has both classes"


def metric_table(y, score, verdict, groups, params: BootstrapParams = BootstrapParams(), blocks=None) -> pd.DataFrame:
    """Every metric with its cluster-bootstrap interval.

    y, score, verdict, groups: (n,) aligned test rows (module docstring); blocks (n,):
    the fold of each row, for ``roc_auc`` (None: one fold). Returns one row
    per metric (``metric_names(params.far_levels)``) with columns metric, value, ci_low,
    ci_high, n_boot_valid (replicates where the metric was defined), reason (why value is
    NaN, else ""), n_test_windows (n) and n_test_groups.
    """
    y = np.asarray(y).astype(int)
    s = np.asarray(score, dtype=float)
    v = np.asarray(verdict).astype(int)
    n = y.size
    if not (s.shape == v.shape == (n,)) or len(groups) != n:
        raise ValueError("y, score, verdict and groups must have the same length")
    if not np.all(np.isfinite(s)):
        raise ValueError("scores must be finite")
    names = metric_names(params.far_levels)
    if n == 0:
        return pd.DataFrame(
            {
                "metric": names,
                "value": np.nan,
                "ci_low": np.nan,
                "ci_high": np.nan,
                "n_boot_valid": 0,
                "reason": "empty test set",
                "n_test_windows": 0,
                "n_test_groups": 0,
            }
        )
    codes, G = _codes(groups)
    pos_in = np.bincount(codes, weights=y, minlength=G)
    cnt = np.bincount(codes, minlength=G)
    strata = np.where(pos_in == cnt, 1, np.where(pos_in == 0, 0, 2))
    rng = np.random.default_rng(params.seed)
    W = np.vstack([np.ones((1, G)), cluster_bootstrap_counts(strata, int(params.n_boot), rng)])
    block_codes = None if blocks is None else _codes(blocks)[0]
    if block_codes is not None and block_codes.size != n:
        raise ValueError("blocks must have the same length as y")
    values = _all_metrics(W, y, s, v, codes, G, tuple(params.far_levels), block_codes)
    tail = 100.0 * (1.0 - params.ci_level) / 2.0
    n_pos, n_neg, n_flag = int(y.sum()), int((1 - y).sum()), int(v.sum())
    points = np.array([values[name][0] for name in names])
    boots = np.array([values[name][1:] for name in names]).reshape(len(names), -1)
    n_valid = np.isfinite(boots).sum(axis=1)
    bounds = np.full((len(names), 2), np.nan)
    # the percentiles of every metric defined in all replicates at once (row by row the same)
    full = np.flatnonzero(np.isfinite(points) & (n_valid == boots.shape[1]) & (n_valid > 0))
    if full.size:
        bounds[full] = np.percentile(boots[full], [tail, 100.0 - tail], axis=1).T
    for i in np.flatnonzero(np.isfinite(points) & (n_valid > 0) & (n_valid < boots.shape[1])):
        bounds[i] = np.percentile(boots[i][np.isfinite(boots[i])], [tail, 100.0 - tail])
    return pd.DataFrame(
        {
            "metric": names,
            "value": points,
            "ci_low": bounds[:, 0],
            "ci_high": bounds[:, 1],
            "n_boot_valid": n_valid.astype(np.int64),
            "reason": ["" if math.isfinite(p) else _reason(n_pos, n_neg, n_flag) for p in points],
            "n_test_windows": np.full(len(names), n, dtype=np.int64),
            "n_test_groups": np.full(len(names), G, dtype=np.int64),
        }
    )
