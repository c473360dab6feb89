"""Decision thresholds from training scores: the conformal order statistic of healthy
calibration scores (novelty and threshold detectors) and the Youden point of a training ROC
(supervised detectors, ``threshold_rule="youden"``), and the size a calibration set needs."""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "CalibrationSizeError",
    "calibration_rows_needed",
    "check_calibration_rows",
    "conformal_threshold",
    "youden_threshold",
]


class CalibrationSizeError(ValueError):
    """Too few healthy calibration rows to reach the target false-alarm rate (see
    :func:`calibration_rows_needed`); ``needed`` and ``got`` are the two counts."""

    def __init__(self, message: str, needed: int = 0, got: int = 0):
        super().__init__(message)
        self.needed = needed
        self.got = got

    def __reduce__(self):  # keeps the counts through pickling (process pools)
        return type(self), (str(self), self.needed, self.got)


def calibration_rows_needed(false_alarm_rate: float) -> int:
    """The fewest healthy calibration scores n for which the conformal threshold reaches
    false-alarm rate alpha: k = ceil((n + 1)(1 - alpha)) <= n  <=>  n >= 1/alpha - 1, so
    n_min = ceil(1/alpha - 1) (19 for 5 %, 99 for 1 %)."""
    alpha = float(false_alarm_rate)
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"false_alarm_rate must be in (0, 1), got {false_alarm_rate!r}")
    return max(1, math.ceil(1.0 / alpha - 1.0 - 1e-9))


def check_calibration_rows(n: int, false_alarm_rate: float) -> None:
    """Raise :class:`CalibrationSizeError` when n healthy calibration rows cannot justify a
    threshold at ``false_alarm_rate`` (:func:`calibration_rows_needed`); the message says
    what it would need and what rate n rows support (1 / (n + 1))."""
    needed = calibration_rows_needed(false_alarm_rate)
    if n < needed:
        alpha = float(false_alarm_rate)
        reachable = f"; with {n} the lowest reachable rate is 1/(n+1) = {100.0 / (n + 1):.3g} %" if n > 0 else ""
        raise CalibrationSizeError(
            f"{100 * alpha:g} % false alarms need at least {needed} healthy calibration windows; got {n}"
            f"{reachable} (add healthy windows or raise false_alarm_rate)",
            needed,
            n,
        )


def conformal_threshold(healthy_scores, false_alarm_rate: float) -> float:
    """Threshold t on damage scores with false-alarm rate at most alpha on fresh healthy data.

    healthy_scores: (n,) calibration scores of healthy rows (NaN ignored). With s_(1) <= ...
    <= s_(n) sorted, t = s_(k), k = ceil((n + 1)(1 - alpha)); a row is flagged when its
    score is > t. For exchangeable, continuous scores P(fresh score > t) = (n + 1 - k) /
    (n + 1) <= alpha (the split-conformal guarantee). k <= n needs n >= 1/alpha - 1 finite
    scores; with fewer no order statistic guarantees alpha, and :class:`CalibrationSizeError`
    (a ValueError) says how many are needed instead of returning a threshold.
    """
    alpha = float(false_alarm_rate)
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"false_alarm_rate must be in (0, 1), got {false_alarm_rate!r}")
    s = np.sort(np.asarray(healthy_scores, dtype=float))
    s = s[np.isfinite(s)]
    if s.size == 0:
        raise ValueError("no finite healthy calibration scores to set a threshold")
    check_calibration_rows(s.size, alpha)
    k = max(math.ceil((s.size + 1) * (1.0 - alpha) - 1e-12), 1)
    return float(s[k - 1])


def youden_threshold(scores, y) -> float:
    """Threshold t (flag when score > t) maximising TPR - FPR on (scores, y), placed midway
    between adjacent distinct scores; among equally good cut points the middle one."""
    s = np.asarray(scores, dtype=float)
    y = np.asarray(y).astype(int)
    values = np.unique(s)
    cuts = np.concatenate([[values[0] - 1.0], (values[:-1] + values[1:]) / 2.0, [values[-1] + 1.0]])
    pos, neg = max(int(y.sum()), 1), max(int((1 - y).sum()), 1)
    flagged = s[None, :] > cuts[:, None]
    j = (flagged & (y == 1)).sum(axis=1) / pos - (flagged & (y == 0)).sum(axis=1) / neg
    best = np.flatnonzero(j >= j.max() - 1e-12)
    return float(cuts[best[len(best) // 2]])
