"""Condition-aware detection: score a window against the healthy baseline *at its operating condition*.

A gearbox's vibration features move with the operating condition (load, speed, power bin):
a detector trained on healthy windows at 0-20 % load sees a healthy window at 40 % load as
novel. :class:`ConditionAwareDetector` learns, from the healthy training rows only, how
every feature moves with the condition columns (a least-squares polynomial per feature,
the "normal behaviour model" of wind-turbine condition monitoring, which keeps alarm limits
valid across power bins), and hands the deviations from that baseline -- the residuals --
to an ordinary detector of :mod:`detect.detectors`.

For a feature x_j and conditions c (n, q), standardised by the healthy training mean and
standard deviation to z, the baseline is

    x_j(c) = b_j0 + sum_{m=1..q} sum_{d=1..D_m} b_jmd z_m^d,

fitted on the finite healthy values of x_j (D_m = min(degree, distinct training values of
c_m - 1): a condition seen at two values gets a straight line, one seen at a single value
none). The wrapped detector sees r_j = x_j - x_j(c). The threshold of a novelty detector
is cross-fitted *with the baseline inside the folds*: each calibration fold fits its own
baseline and its own model on the other folds' healthy rows and scores the held-out ones,
so that a held-out condition is extrapolated to, as a new condition will be (a baseline
fitted on every training row would already have seen the held-out condition and
understate its residuals).

Extrapolation beyond the trained range of a condition is allowed -- the polynomial is
evaluated there -- and reported by :meth:`ConditionAwareDetector.outside_range`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, ClassifierMixin, TransformerMixin, clone
from sklearn.exceptions import NotFittedError

from .groups import label_number

__all__ = ["ConditionAwareDetector", "ConditionBaseline", "ConditionResiduals", "condition_values"]


def condition_values(frame: pd.DataFrame, conditions: Sequence[str]) -> np.ndarray:
    """The condition columns of ``frame`` as numbers, shape (n, q) float64.

    Label values are stored as strings in a features table ("0", "10", "40"); they are
    parsed as numbers by :func:`detect.groups.label_number` (as ``--where`` and the
    protocols read them: plain decimal or scientific, so "1_000", "nan" and "inf" are not
    numbers); a numeric column is taken as it is. Raises ValueError naming the column when it is missing, and the
    column, row (index label) and value when a value is missing or not a finite number.
    """
    conditions = list(conditions)
    missing = [c for c in conditions if c not in frame.columns]
    if missing:
        labels = [c for c in frame.columns if isinstance(c, str) and c.startswith("label.")]
        raise ValueError(f"condition column(s) {missing} not in the table; its label columns are {labels}")
    out = np.empty((len(frame), len(conditions)))
    for j, column in enumerate(conditions):
        raw = frame[column]
        if pd.api.types.is_numeric_dtype(raw) and not pd.api.types.is_bool_dtype(raw):
            values = raw.to_numpy(dtype=float, na_value=np.nan)
        else:  # label strings (or objects): parsed once per distinct value
            codes, uniques = pd.factorize(raw, use_na_sentinel=True)
            parsed = np.array([label_number(v) for v in uniques] + [None], dtype=float)  # None -> NaN
            values = parsed[np.where(codes < 0, len(uniques), codes)]
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            i = int(bad[0])
            label = frame.index[i]
            label = label.item() if isinstance(label, np.generic) else label
            raise ValueError(
                f"condition {column!r} must be a finite number in every row; row {label!r} has "
                f"{raw.iloc[i]!r} ({bad.size} such row(s))"
            )
        out[:, j] = values
    return out


class ConditionBaseline:
    """How each feature moves with the conditions on healthy rows (module docstring).

    ``fit(F, C)``: F (n, p) features (NaN allowed, ignored per feature), C (n, q)
    conditions (finite). ``predict(C) -> (m, p)`` the baseline; ``residuals(F, C) = F -
    predict(C)`` (NaN where F is NaN). ``coef_`` (terms, p), ``degrees_`` (q,) the
    polynomial degree used per condition.
    """

    def __init__(self, degree: int = 1):
        self.degree = degree

    def _terms(self, C: np.ndarray) -> np.ndarray:
        Z = (C - self.mean_) / self.scale_
        columns = [np.ones(C.shape[0])]
        for m, degree in enumerate(self.degrees_):
            columns += [Z[:, m] ** d for d in range(1, degree + 1)]
        return np.column_stack(columns)

    def fit(self, F: np.ndarray, C: np.ndarray) -> ConditionBaseline:
        if int(self.degree) < 0:
            raise ValueError(f"degree must be >= 0, got {self.degree!r}")
        self.mean_ = C.mean(axis=0)
        sd = C.std(axis=0)
        self.scale_ = np.where(sd > 0, sd, 1.0)
        distinct = np.array([np.unique(C[:, m]).size for m in range(C.shape[1])])
        self.degrees_ = np.minimum(int(self.degree), distinct - 1)
        T = self._terms(C)
        finite = np.isfinite(F)
        coef = np.zeros((T.shape[1], F.shape[1]))
        complete = finite.all(axis=0)
        if complete.any():
            coef[:, complete] = np.linalg.lstsq(T, F[:, complete], rcond=None)[0]
        for j in np.flatnonzero(~complete):  # features with missing values: their finite rows only
            rows = finite[:, j]
            if rows.sum() > T.shape[1]:
                coef[:, j] = np.linalg.lstsq(T[rows], F[rows, j], rcond=None)[0]
            elif rows.any():
                coef[0, j] = F[rows, j].mean()  # too few values to follow the condition: their mean
        self.coef_ = coef
        # the design over the distinct training conditions (one row per operating point, since
        # the windows of one point share its deviation from the line): its leverage below
        from scipy.linalg import pinvh

        U = self._terms(np.unique(C, axis=0))
        self.design_inverse_ = pinvh(U.T @ U)
        return self

    def predict(self, C: np.ndarray) -> np.ndarray:
        return self._terms(C) @ self.coef_

    def leverage(self, C: np.ndarray) -> np.ndarray:
        """h(c) = t(c)' (U'U)^+ t(c) (m,): the leverage of condition c against the distinct
        training conditions U -- the variance of the fitted line at c in units of the
        variance of one operating point's deviation (1/k at the centre of k points, growing
        quadratically with the distance when extrapolating)."""
        T = self._terms(C)
        return np.einsum("ij,jk,ik->i", T, self.design_inverse_, T)

    def residuals(self, F: np.ndarray, C: np.ndarray) -> np.ndarray:
        return F - self.predict(C)


class ConditionResiduals(TransformerMixin, BaseEstimator):
    """Pipeline step: the feature columns of X minus their healthy baseline at the row's
    condition (:class:`ConditionBaseline`).

    columns: positions of the condition columns in X (n, p); the other p - q columns are the
    features. ``fit(X, y=None)`` fits the baseline on the rows with y == 0 (all rows when y
    is None: a novelty detector's pipeline is fitted on healthy rows only), so that in a
    supervised pipeline the cracked rows do not shape the baseline. ``transform(X)`` ->
    (n, p - q) residuals. Condition values must be finite.
    """

    def __init__(self, columns: Sequence[int] = (), degree: int = 1, extrapolation: str = "none"):
        self.columns = columns
        self.degree = degree
        self.extrapolation = extrapolation

    def _parts(self, X) -> tuple[np.ndarray, np.ndarray]:
        X = np.asarray(X, dtype=float)
        columns = np.asarray(self.columns, dtype=int)
        features = np.setdiff1d(np.arange(X.shape[1]), columns)
        C = X[:, columns]
        if not np.all(np.isfinite(C)):
            i, m = np.argwhere(~np.isfinite(C))[0]
            raise ValueError(f"condition column {int(columns[m])} has no finite value in row {int(i)}")
        return X[:, features], C

    def fit(self, X, y=None):
        if self.extrapolation not in ("none", "scale"):
            raise ValueError(f"extrapolation must be 'none' or 'scale', got {self.extrapolation!r}")
        F, C = self._parts(X)
        rows = np.ones(F.shape[0], dtype=bool) if y is None else (np.asarray(y) == 0)
        self.baseline_ = ConditionBaseline(self.degree).fit(F[rows], C[rows])
        self._train_conditions = C[rows]
        return self

    def transform(self, X):
        F, C = self._parts(X)
        R = self.baseline_.residuals(F, C)
        if self.extrapolation == "scale":
            # the deviation in units of its prediction-interval width sqrt(1 + h(c)) relative to
            # the width at the training conditions: an extrapolated baseline is less certain
            h = self.baseline_.leverage(C)
            h0 = float(np.mean(self.baseline_.leverage(np.unique(self._train_conditions, axis=0))))
            R = R * np.sqrt((1.0 + h0) / (1.0 + h))[:, None]
        return R

    def expected(self, X) -> np.ndarray:
        """The baseline (n, p - q) at each row's condition."""
        _, C = self._parts(X)
        return self.baseline_.predict(C)


class ConditionAwareDetector(ClassifierMixin, BaseEstimator):
    """A detector of :mod:`detect.detectors` that scores the deviations from a healthy,
    condition-dependent baseline (module docstring).

    Parameters
    ----------
    detector : Detector
        The detector to wrap (cloned in ``fit``; required -- ``make_detector(name,
        conditions=...)`` builds both).
    conditions : sequence of str or int
        The condition columns of X: names when X is a DataFrame (e.g.
        ``("label.load_percent",)``; numbers or numeric strings, see
        :func:`condition_values`), or positions when X is an array. Every other column is a
        feature.
    degree : int
        Polynomial degree of the baseline in each condition (1: linear).

    The baseline is a :class:`ConditionResiduals` step at the head of every pipeline of the
    wrapped detector, so that it is refitted with each of its models: a novelty detector's
    cross-fit fold models each fit their own baseline on their own healthy rows (the
    held-out rows are then scored against an extrapolated baseline, as new conditions will
    be), and a supervised pipeline fits it on its healthy training rows. The threshold
    detector, which has no pipeline, gets the residuals of one baseline fitted on all
    healthy training rows (its threshold is in-sample anyway).

    Attributes (after ``fit``)
    --------------------------
    detector_ : the fitted wrapped detector (its X: the features and the conditions, numeric).
    threshold_ : float, the decision threshold on ``score_samples`` (the wrapped detector's).
    condition_range_ : dict column -> (min, max) of the condition over the healthy training rows.
    calibration_used_ : the wrapped detector's ("cross_fit", "in_sample"; "" when supervised).
    condition_names_, feature_names_ : the condition and feature columns.
    """

    def __init__(self, detector=None, conditions: Sequence = (), degree: int = 1, extrapolation: str = "none"):
        self.detector = detector
        self.conditions = conditions
        self.degree = degree
        self.extrapolation = extrapolation

    @property
    def kind(self) -> str:
        """The wrapped detector's family ("novelty", "supervised", "threshold")."""
        return getattr(self.detector, "kind", "base")

    # -- input
    def _numeric(self, X, *, fitting: bool) -> pd.DataFrame:
        """X as a DataFrame with the condition columns parsed as numbers, columns in training order."""
        conditions = list(self.conditions)
        if isinstance(X, pd.DataFrame):
            frame = X.set_axis([str(c) for c in X.columns], axis=1)
            names = [str(c) for c in conditions]
            missing = [c for c in names if c not in frame.columns]
            if missing:
                raise ValueError(f"condition column(s) {missing} are not columns of X")
        else:
            A = np.asarray(X, dtype=float)
            if A.ndim != 2:
                raise ValueError(f"X must be two-dimensional (n, p), got shape {A.shape}")
            if not all(isinstance(c, (int, np.integer)) and not isinstance(c, bool) for c in conditions):
                raise ValueError("with an array X, conditions must be column positions (ints)")
            if any(not -A.shape[1] <= int(c) < A.shape[1] for c in conditions):
                raise ValueError(f"condition positions {list(conditions)} out of range for {A.shape[1]} columns")
            frame = pd.DataFrame(A, columns=[f"x{j}" for j in range(A.shape[1])])
            names = [f"x{int(c) % A.shape[1]}" for c in conditions]
        if fitting:
            if not names:
                raise ValueError("conditions must name at least one column (else use the detector itself)")
            if len(set(names)) != len(names):
                raise ValueError(f"conditions must be distinct, got {names}")
            self.condition_names_ = names
            self.feature_names_ = [c for c in frame.columns if c not in names]
            if not self.feature_names_:
                raise ValueError("X has no feature columns besides the conditions")
        else:
            missing = [c for c in self.feature_names_ if c not in frame.columns]
            if missing:
                raise ValueError(f"X lacks the training feature columns {missing[:5]}")
        values = condition_values(frame, self.condition_names_)
        frame = frame[self.feature_names_ + self.condition_names_].copy()
        frame[self.condition_names_] = values
        return frame

    # -- fit
    def fit(self, X, y=None, groups=None):
        """Fit the wrapped detector with the baseline at the head of its pipelines: X (n, p)
        features and conditions, y (n,) 1 = cracked (the baseline uses the rows with y == 0;
        all rows when y is None), groups (n,) physical recordings (cross-fitting)."""
        if self.detector is None or not hasattr(self.detector, "_condition_step"):
            raise ValueError(
                "detector must be a detector of gearcm.detect.detectors (e.g. make_detector('mahalanobis')), "
                f"got {self.detector!r}"
            )
        frame = self._numeric(X, fitting=True)
        inner = clone(self.detector)
        q = len(self.condition_names_)
        p = len(self.feature_names_)
        step = ConditionResiduals(columns=tuple(range(p, p + q)), degree=self.degree, extrapolation=self.extrapolation)
        if inner.kind == "threshold":  # no pipeline: residuals of one baseline on the healthy rows
            yv = inner._labels(y, len(frame))
            self.baseline_ = clone(step).fit(frame.to_numpy(dtype=float), yv)
            inner.fit(self._residuals(frame), yv, groups=groups)
        else:
            inner._condition_step = step
            inner.fit(frame, y, groups=groups)
        yv = inner._labels(y, len(frame))
        healthy = np.ones(len(frame), dtype=bool) if yv is None else (yv == 0)
        C = frame[self.condition_names_].to_numpy()[healthy]
        self.condition_range_ = {
            name: (float(C[:, m].min()), float(C[:, m].max())) for m, name in enumerate(self.condition_names_)
        }
        self.detector_ = inner
        self.threshold_ = float(inner.threshold_)
        self.calibration_used_ = getattr(inner, "calibration_used_", "")
        self.classes_ = np.array([0, 1])
        self.n_features_in_ = p + q
        return self

    def _residuals(self, frame: pd.DataFrame) -> pd.DataFrame:
        return pd.DataFrame(self.baseline_.transform(frame.to_numpy(dtype=float)), columns=self.feature_names_)

    def _inner_input(self, X) -> pd.DataFrame:
        if not hasattr(self, "detector_"):
            raise NotFittedError(f"{type(self).__name__} is not fitted yet; call fit first")
        frame = self._numeric(X, fitting=False)
        return self._residuals(frame) if hasattr(self, "baseline_") else frame

    # -- the contract
    def score_samples(self, X) -> np.ndarray:
        """Damage score (n,) of the deviations from the baseline, higher = more damaged."""
        inner_input = self._inner_input(X)  # checks fitted first
        return self.detector_.score_samples(inner_input)

    def decision_function(self, X) -> np.ndarray:
        """score_samples(X) - threshold_ (n,): > 0 is a damage verdict."""
        return self.score_samples(X) - self.threshold_

    def predict(self, X) -> np.ndarray:
        """Verdict (n,) int: 1 = damage, 0 = healthy."""
        return (self.decision_function(X) > 0).astype(int)

    def expected(self, X) -> pd.DataFrame:
        """The healthy baseline (n, features) at each row's condition: the mean of the baselines
        of the wrapped detector's models (one per cross-fit fold, or one)."""
        if not hasattr(self, "detector_"):
            raise NotFittedError(f"{type(self).__name__} is not fitted yet; call fit first")
        A = self._numeric(X, fitting=False).to_numpy(dtype=float)
        if hasattr(self, "baseline_"):
            values = self.baseline_.expected(A)
        else:
            steps = [_baseline_step(m) for m in self.detector_._models()]
            values = np.mean([step.expected(A) for step in steps], axis=0)
        return pd.DataFrame(values, columns=self.feature_names_)

    def outside_range(self, X) -> np.ndarray:
        """(n,) bool: True where any condition of the row lies outside its healthy training range."""
        if not hasattr(self, "detector_"):
            raise NotFittedError(f"{type(self).__name__} is not fitted yet; call fit first")
        C = self._numeric(X, fitting=False)[self.condition_names_].to_numpy()
        low = np.array([self.condition_range_[c][0] for c in self.condition_names_])
        high = np.array([self.condition_range_[c][1] for c in self.condition_names_])
        return np.any((C < low) | (C > high), axis=1)

    def explain(self, X, top_k: int = 5) -> pd.DataFrame:
        """The wrapped detector's explanation (columns row, rank, feature, contribution,
        value, score) over the feature columns, with ``expected``: the baseline at the row's
        condition (value - expected is the deviation that was scored)."""
        inner_input = self._inner_input(X)
        table = self.detector_.explain(inner_input, top_k=top_k)
        frame = self._numeric(X, fitting=False)
        column = pd.Index(self.feature_names_).get_indexer(table["feature"])
        rows = table["row"].to_numpy()
        table["value"] = frame[self.feature_names_].to_numpy(dtype=float)[rows, column]
        table["expected"] = self.expected(X).to_numpy()[rows, column]
        return table


def _baseline_step(model) -> ConditionResiduals:
    """The fitted ConditionResiduals step of one model of a wrapped detector (a Pipeline, or
    the Mahalanobis detector's dict with its "prep" Pipeline)."""
    pipeline = model["prep"] if isinstance(model, dict) else model
    return pipeline.named_steps["baseline"]
