"""Damage detectors with one contract: score, verdict, explanation.

Every detector is a scikit-learn binary classifier (parameters stored verbatim in
``__init__``, validated in ``fit``; ``clone`` and ``get_params`` work; ``classes_ = [0, 1]``;
scikit-learn's estimator checks run on each in tests/test_detector_estimator_checks.py) with

- ``fit(X, y=None, groups=None)``: X (n, p) array or DataFrame (column names are then the
  feature names), y (n,) with 1 = cracked, 0 = healthy, groups (n,) physical-recording keys
  (:func:`detect.groups.physical_groups`; used only to cross-fit thresholds);
- ``score_samples(X) -> (n,)``: the damage score, **higher = more damaged** for every
  detector;
- ``threshold_``: the decision threshold, chosen in ``fit`` on training data only;
- ``decision_function(X) = score_samples(X) - threshold_`` and
  ``predict(X) = (decision_function(X) > 0)`` as 0/1 (1 = damage);
- ``explain(X, top_k=5) -> DataFrame``: per row, the top-k features by contribution to the
  score (positive = pushes towards "damaged"), see each class.

Families and how the threshold is chosen:

- **supervised** (:class:`LogisticDetector`, :class:`RandomForestDetector`,
  :class:`SVMDetector`): fitted on healthy and cracked training rows (both classes
  required; ``class_weight="balanced"`` by default, since the protocols' training sets are
  unbalanced). Pipelines ``SimpleImputer(median) -> StandardScaler -> model`` (the forest
  has no scaler). ``threshold_rule="default"``: probability 0.5 (forest), log-odds 0
  (logistic) or margin 0 (SVM) -- the classifier's own decision; ``"youden"``: the training
  ROC's Youden point (max TPR - FPR, midway between adjacent training scores), which is
  optimistic for flexible models because the training scores are in-sample.
- **novelty** (:class:`IsolationForestDetector`, :class:`OneClassSVMDetector`,
  :class:`MahalanobisDetector`, :class:`LOFDetector`): fitted on the HEALTHY training rows
  only (y == 0; all rows when y is None); cracked training rows are ignored. The threshold
  is the conformal order statistic of healthy calibration scores for the target
  ``false_alarm_rate`` alpha (:func:`conformal_threshold`); with fewer than
  ``calibration_rows_needed(alpha)`` healthy rows (19 for 5 %) ``fit`` raises
  :class:`CalibrationSizeError` saying so. Calibration scores (``calibration``):
  cross-fit -- out-of-fold scores of the training healthy rows from models fitted on the
  other folds (``calibration_folds`` folds over ``groups`` when given, so that windows and
  identical twins of one recording are never scored by a model that saw them); the
  detector then scores with one model refitted on every healthy row (``"cross_fit"``) or
  with the fold models themselves (``"cross_fit_folds"``: the same models that scored the
  calibration rows); ``"in_sample"`` -- one model's scores of its own training rows
  (optimistic for flexible models: fresh healthy data then exceeds the threshold more often
  than alpha). In a simulation with 6 healthy recordings x 4 windows in 3 identical copies
  (the twins) and alpha = 5 %, the false-alarm rate on fresh healthy windows was, in-sample
  / cross-fit: p = 7: forest 4.5 / 2.1 %, LOF 7 / 6 %, Mahalanobis 21 / 1.4 %, one-class SVM
  65 / 2.3 %; p = 120: forest 11 / 0.4 %, LOF 17 / 2.5 %, Mahalanobis 100 / 0.1 %, one-class
  SVM 99 / 0.5 %. Which model scores is chosen per detector by measurement
  (docs/conditions.md): a refitted Ledoit-Wolf distance, fitted on more rows and so less
  shrunk, gives fresh rows larger distances than its fold models gave the held-out rows --
  with 200 features and 60 healthy windows (a 3-factor Gaussian model) 22 % false alarms
  at a 5 % target, 62 % with 500 features, against 3-4 % when the fold models score;
  the refitted one-class SVM raised 56 % at a 25 % target (two Gaussian blobs), 20 % with
  its fold models. So the Mahalanobis detector (median of the fold models' distances), the
  one-class SVM and the isolation forest (mean of the fold models' scores) default to
  ``"cross_fit_folds"``, LOF, calibrated both ways and better at ranking when refitted, to
  ``"cross_fit"``. Cross-fitting errs low (fold models see fewer rows): 2-6 % at 5 % in
  those simulations.
  Preprocessing, fitted with every model on its healthy rows: SimpleImputer(median) ->
  ``scaling`` ("standard": StandardScaler; "rank": :class:`HealthyNormalScores`, which
  bounds what one feature can add) -> PCA(``n_components``) when set (an int or a variance
  fraction; None by default, measured not to be needed for calibration once the fold models
  score, and to cost ranking on the paper grid). With
  :class:`detect.conditions.ConditionAwareDetector` a condition baseline comes first.
- **threshold** (:class:`ThresholdDetector`): one feature, robust z against the healthy
  training rows, threshold as for novelty detectors (in-sample: only a median and a MAD are
  fitted).

Registry: :func:`make_detector` with names ``DETECTORS``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from contextlib import contextmanager

import numpy as np
import pandas as pd
from scipy import sparse
from scipy.special import ndtri
from scipy.stats import rankdata
from sklearn.base import BaseEstimator, ClassifierMixin, TransformerMixin, clone
from sklearn.decomposition import PCA
from sklearn.ensemble import IsolationForest, RandomForestClassifier
from sklearn.exceptions import NotFittedError
from sklearn.impute import SimpleImputer
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import GroupKFold, KFold
from sklearn.neighbors import LocalOutlierFactor
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC, OneClassSVM
from sklearn.utils import Tags
from sklearn.utils.multiclass import type_of_target
from sklearn.utils.validation import column_or_1d

from .conditions import ConditionAwareDetector, _baseline_step
from .forests import fit_isolation_forest, fit_random_forest, predict_proba_random_forest, score_isolation_forest
from .thresholds import (
    CalibrationSizeError,
    calibration_rows_needed,
    check_calibration_rows,
    conformal_threshold,
    youden_threshold,
)

__all__ = [
    "Detector",
    "LogisticDetector",
    "RandomForestDetector",
    "SVMDetector",
    "IsolationForestDetector",
    "OneClassSVMDetector",
    "MahalanobisDetector",
    "LOFDetector",
    "ThresholdDetector",
    "DETECTORS",
    "make_detector",
    "conformal_threshold",
    "calibration_rows_needed",
    "check_calibration_rows",
    "CalibrationSizeError",
    "youden_threshold",
    "aggregate_by_recording",
]

_MAD_TO_SD = 1.482602218505602  # 1 / Phi^-1(3/4): MAD of a normal sample -> its sd
_MEAN_AD_TO_SD = math.sqrt(math.pi / 2)


@contextmanager
def _quiet():
    """Silence the imputer's note that it drops all-NaN columns (documented policy)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Skipping features without any observed values")
        yield


def _imputer() -> SimpleImputer:
    return SimpleImputer(strategy="median", keep_empty_features=False)


def _kept_mask(imputer: SimpleImputer) -> np.ndarray:
    return ~np.isnan(np.asarray(imputer.statistics_, dtype=float))


class HealthyNormalScores(TransformerMixin, BaseEstimator):
    """Each feature replaced by the normal score of its mid-rank among the fitting (healthy) rows.

    With h_(1) <= ... <= h_(n) a feature's fitting values, z(x) = Phi^-1(u), u = (#{h < x} +
    #{h <= x} + 1) / (2 (n + 1)): the healthy rows become about N(0, 1) whatever their
    distribution, ties (a point mass) get their mid-rank (a feature constant on the healthy
    rows maps to 0 there), and a value beyond the healthy range saturates at
    |z| = Phi^-1(1 - 1/(2(n + 1))) (2.6 for n = 100). So no single feature can carry an
    unbounded score: a feature that is (nearly) constant on healthy rows -- an argmax
    frequency that jumps one bin, a mode count that is 0 in every healthy window -- adds at
    most that much, as a standardised value would add (x - mean) / sd with sd near 0.
    (A Gaussian-copula view of the features: the detector then models their dependence.)
    fit(H (n, p) without NaN); transform(A (m, p)) -> (m, p).
    """

    def fit(self, H, y=None):
        self.sorted_ = np.sort(np.asarray(H, dtype=float), axis=0)
        return self

    def transform(self, A):
        A = np.asarray(A, dtype=float)
        S = self.sorted_
        n = S.shape[0]
        u = np.empty(A.shape)
        for j in range(A.shape[1]):  # one binary search per feature, vectorised over rows
            below = np.searchsorted(S[:, j], A[:, j], side="left")
            at_or_below = np.searchsorted(S[:, j], A[:, j], side="right")
            u[:, j] = (below + at_or_below + 1) / (2.0 * (n + 1))
        return ndtri(u)


def _reducer(n_components, n_rows: int, n_features: int) -> PCA:
    """PCA of the (scaled) healthy rows keeping ``n_components`` components: an int (capped at
    min(n_rows - 1, n_features)) or a fraction in (0, 1) of the healthy variance."""
    if isinstance(n_components, (int, np.integer)) and not isinstance(n_components, bool):
        if n_components < 1:
            raise ValueError(f"n_components must be >= 1 or a fraction in (0, 1), got {n_components!r}")
        return PCA(n_components=int(min(n_components, max(n_rows - 1, 1), n_features)), svd_solver="full")
    if isinstance(n_components, float) and 0.0 < n_components < 1.0:
        return PCA(n_components=float(n_components), svd_solver="full")
    raise ValueError(f"n_components must be None, an int >= 1 or a fraction in (0, 1), got {n_components!r}")


def _target_kind(y: np.ndarray) -> str:
    """What a rejected y holds, for the error message ("a continuous target", "the labels [1, 2]")."""
    try:
        with np.errstate(invalid="ignore"):
            kind = type_of_target(y, input_name="y")
    except ValueError as error:  # NaN or infinite labels, or an unrecognised type
        return str(error).rstrip(".")
    if kind == "binary":
        return f"the labels {sorted(np.unique(y).tolist())}"
    return f"a {kind} target"


# --------------------------------------------------------------------------- base class


class Detector(ClassifierMixin, BaseEstimator):
    """Common base: input validation, decision_function, predict, explain (module docstring).

    A binary classifier for scikit-learn (``classes_ = [0, 1]``, ``score`` is the accuracy
    of ``predict``; scorers such as "roc_auc" use ``decision_function``). Labels keep their
    meaning, 0 = healthy and 1 = cracked: other label values are refused, not mapped.

    Subclasses implement ``_fit(X, y, groups)`` (arrays; sets ``threshold_``),
    ``_score(X)`` and ``_contributions(X) -> (n, p)``.
    """

    kind: str = "base"

    # set by fit
    n_features_in_: int
    feature_names_in_: np.ndarray
    feature_names_: list[str]
    classes_: np.ndarray
    threshold_: float

    def __sklearn_tags__(self) -> Tags:
        tags = super().__sklearn_tags__()
        tags.classifier_tags.multi_class = False
        tags.input_tags.allow_nan = True  # NaN and inf are missing values (each class says how it fills them)
        tags.target_tags.required = self.kind == "supervised"  # the others fit on healthy rows
        return tags

    # -- input handling
    def _matrix(self, X, *, fitting: bool) -> np.ndarray:
        names = None
        if sparse.issparse(X):
            raise TypeError(f"{type(self).__name__} does not accept sparse input; pass a dense array (X.toarray())")
        if isinstance(X, pd.DataFrame):
            if any(dtype.kind == "c" for dtype in X.dtypes):
                raise ValueError("Complex data not supported: X has complex columns")
            names = [str(c) for c in X.columns]
            if not fitting and hasattr(self, "feature_names_in_") and names != list(self.feature_names_in_):
                if set(names) >= set(self.feature_names_in_):
                    X = X[list(self.feature_names_in_)]
                else:
                    raise ValueError("X has different feature names from the training data")
            A = X.to_numpy(dtype=np.float64, na_value=np.nan)
        else:
            if np.iscomplexobj(X):  # the float64 cast would drop the imaginary part
                raise ValueError("Complex data not supported: X is complex")
            A = np.asarray(X, dtype=np.float64)
        if A.ndim != 2:
            raise ValueError(
                f"X must be two-dimensional (n, p), got shape {A.shape}. Reshape your data: "
                "X.reshape(-1, 1) for one feature or X.reshape(1, -1) for one row"
            )
        A = A.copy()
        A[~np.isfinite(A)] = np.nan
        if fitting:
            # no detector can fit one row: each needs two healthy rows, or one of each class
            if A.shape[0] < 2:
                raise ValueError(
                    f"X has {A.shape[0]} sample(s) (shape={A.shape}) while a minimum of 2 is required to fit"
                )
            if A.shape[1] == 0:
                raise ValueError(f"X has 0 feature(s) (shape={A.shape}) while a minimum of 1 is required.")
            self.n_features_in_ = A.shape[1]
            if names is not None:
                self.feature_names_in_ = np.asarray(names, dtype=object)
            elif hasattr(self, "feature_names_in_"):
                del self.feature_names_in_  # refitted on an array: no names to match
            self.feature_names_ = names if names is not None else [f"x{j}" for j in range(A.shape[1])]
        else:
            if not hasattr(self, "threshold_"):
                raise NotFittedError(f"{type(self).__name__} is not fitted yet; call fit first")
            if A.shape[1] != self.n_features_in_:
                raise ValueError(
                    f"X has {A.shape[1]} features, but {type(self).__name__} is expecting "
                    f"{self.n_features_in_} features as input"
                )
        return A

    @staticmethod
    def _labels(y, n: int) -> np.ndarray | None:
        if y is None:
            return None
        y = np.asarray(y)
        if y.shape == (n, 1):
            y = column_or_1d(y, warn=True)  # a one-column table of labels, with a warning
        if y.shape != (n,):
            raise ValueError(f"y must have shape ({n},), got {y.shape}")
        if y.dtype == bool:
            y = y.astype(int)
        try:
            with np.errstate(invalid="ignore"):  # NaN labels: refused below, no cast warning first
                yi = y.astype(int)
            valid = bool(np.all((yi == 0) | (yi == 1))) and np.array_equal(yi, y.astype(float))
        except (TypeError, ValueError):
            valid = False
        if not valid:
            raise ValueError(
                f"Only binary classification is supported: y must be 0/1 (1 = cracked), got {_target_kind(y)}"
            )
        return yi

    @staticmethod
    def _groups(groups, n: int) -> np.ndarray | None:
        if groups is None:
            return None
        g = np.asarray(groups, dtype=object)
        if g.shape != (n,):
            raise ValueError(f"groups must have shape ({n},), got {g.shape}")
        return g

    # -- the contract
    def fit(self, X, y=None, groups=None):
        """Fit on X (n, p) with labels y (n,) (1 = cracked) and optional groups (n,)."""
        A = self._matrix(X, fitting=True)
        with _quiet():
            self._fit(A, self._labels(y, A.shape[0]), self._groups(groups, A.shape[0]))
        self.classes_ = np.array([0, 1])
        return self

    def score_samples(self, X) -> np.ndarray:
        """Damage score (n,), higher = more damaged."""
        A = self._matrix(X, fitting=False)
        with _quiet():
            return np.asarray(self._score(A), dtype=float)

    def decision_function(self, X) -> np.ndarray:
        """score_samples(X) - threshold_ (n,): > 0 is a damage verdict."""
        return self.score_samples(X) - self.threshold_

    def predict(self, X) -> np.ndarray:
        """Verdict (n,) int: 1 = damage (score > threshold_), 0 = healthy."""
        return (self.decision_function(X) > 0).astype(int)

    def explain(self, X, top_k: int = 5) -> pd.DataFrame:
        """The features that drove each row's score: top_k per row by contribution.

        Returns a long DataFrame with columns row (position in X), rank (1 = largest
        contribution), feature, contribution (in score units; > 0 pushes towards damage),
        value (the raw input value) and score. Features the detector does not use (dropped
        all-NaN columns; all but one for the threshold detector) are left out.
        """
        if int(top_k) < 1:
            raise ValueError(f"top_k must be >= 1, got {top_k!r}")
        A = self._matrix(X, fitting=False)
        with _quiet():
            C = np.asarray(self._contributions(A), dtype=float)
            score = np.asarray(self._score(A), dtype=float)
        used = np.flatnonzero(self._used_mask())
        C = C[:, used]
        k = min(int(top_k), used.size)
        order = np.argsort(-C, axis=1, kind="stable")[:, :k]
        rows = np.repeat(np.arange(A.shape[0]), k)
        cols = used[order.ravel()]
        names = np.asarray(self.feature_names_, dtype=object)
        return pd.DataFrame(
            {
                "row": rows,
                "rank": np.tile(np.arange(1, k + 1), A.shape[0]),
                "feature": names[cols],
                "contribution": np.take_along_axis(C, order, axis=1).ravel(),
                "value": A[rows, cols],
                "score": score[rows],
            }
        )

    # -- shared helpers
    #: set by :class:`detect.conditions.ConditionAwareDetector` on its own clone of a detector: a
    #: :class:`detect.conditions.ConditionResiduals` step that then starts every pipeline of this
    #: detector (refitted with each model, on that model's healthy rows); None: no condition
    _condition_step = None

    def _head(self) -> list:
        """The pipeline steps before imputation: the condition baseline, when there is one."""
        return [] if self._condition_step is None else [("baseline", clone(self._condition_step))]

    def _feature_positions(self) -> np.ndarray:
        """Positions in X of the columns the pipelines impute (every column but the conditions)."""
        columns = np.arange(self.n_features_in_)
        if self._condition_step is None:
            return columns
        return np.setdiff1d(columns, np.asarray(self._condition_step.columns, dtype=int))

    def _models(self) -> list:
        """The fitted models: one, or the cross-fit fold models whose mean score is the score."""
        return self.model_ if isinstance(self.model_, list) else [self.model_]

    @staticmethod
    def _imputer_of(model) -> SimpleImputer:
        return model.named_steps["impute"]

    def _used_mask(self) -> np.ndarray:
        """(n_features_in_,) bool: the columns some model uses (not the conditions, nor the
        columns every imputer dropped as all-NaN)."""
        kept = np.any([_kept_mask(self._imputer_of(m)) for m in self._models()], axis=0)
        mask = np.zeros(self.n_features_in_, dtype=bool)
        mask[self._feature_positions()[kept]] = True
        return mask

    def _occlusion_reference(self, A: np.ndarray) -> np.ndarray:
        """(n, p): the value that stands in for each cell of A when it is occluded -- the feature's
        healthy training median (``reference_``); with a condition baseline, the baseline at the
        row's condition (the mean of the models' baselines, as
        :meth:`detect.conditions.ConditionAwareDetector.expected` reports it), i.e. a residual of
        0, since the models score the residuals: the pooled median is a deviation at every other
        condition, and occluding to it credited a feature that follows the condition with the
        deviation of the median from its baseline instead of the row's own."""
        reference = np.tile(self.reference_, (A.shape[0], 1))
        if self._condition_step is not None:
            expected = np.mean([_baseline_step(model).expected(A) for model in self._models()], axis=0)
            reference[:, self._feature_positions()] = expected
        return reference

    def _occlusion(self, A: np.ndarray, max_cells: int = 2_000_000) -> np.ndarray:
        """contribution_ij = score(x_i) - score(x_i with feature j set to its reference r_ij)
        (:meth:`_occlusion_reference`)."""
        n, p = A.shape
        base = self._score(A)
        reference = self._occlusion_reference(A)
        C = np.zeros((n, p))
        rows_per_chunk = max(1, max_cells // max(p * p, 1))
        for start in range(0, n, rows_per_chunk):
            block = A[start : start + rows_per_chunk]
            m = block.shape[0]
            tiled = np.repeat(block, p, axis=0)  # (m p, p), row i*p + j occludes feature j
            j = np.tile(np.arange(p), m)
            tiled[np.arange(m * p), j] = reference[start : start + m].ravel()
            C[start : start + m] = base[start : start + m, None] - self._score(tiled).reshape(m, p)
        return C


# --------------------------------------------------------------------------- supervised


class _SupervisedDetector(Detector):
    kind = "supervised"
    _default_threshold = 0.0

    def _fit(self, A, y, groups) -> None:
        if self.threshold_rule not in ("default", "youden"):
            raise ValueError(f"threshold_rule must be 'default' or 'youden', got {self.threshold_rule!r}")
        if y is None:
            raise ValueError(
                f"{type(self).__name__} requires y to be passed, but the target y is None "
                "(it needs healthy and cracked training rows)"
            )
        if np.unique(y).size < 2:
            raise ValueError(f"{type(self).__name__} needs healthy and cracked training rows (y with both classes)")
        self.model_ = self._pipeline()
        self._fit_pipeline(self.model_, A, y)
        self.reference_ = np.nanmedian(np.where(np.isnan(A[y == 0]).all(axis=0), 0.0, A[y == 0]), axis=0)
        self.threshold_ = (
            youden_threshold(self._score(A), y) if self.threshold_rule == "youden" else self._default_threshold
        )

    @staticmethod
    def _fit_pipeline(model: Pipeline, A, y) -> None:
        model.fit(A, y)


class LogisticDetector(_SupervisedDetector):
    """L2 logistic regression: score = log-odds of "cracked" (n,).

    Pipeline SimpleImputer(median) -> StandardScaler -> LogisticRegression(C,
    class_weight). Default threshold: log-odds 0 (probability 0.5). explain: coefficient x
    standardised value, which with the intercept sums to the log-odds exactly.
    ``n_iter_``: the solver's iterations (``max_iter`` of them: it did not converge).
    """

    def __init__(self, C: float = 1.0, class_weight="balanced", max_iter: int = 2000, threshold_rule: str = "default"):
        self.C = C
        self.class_weight = class_weight
        self.max_iter = max_iter
        self.threshold_rule = threshold_rule

    def _pipeline(self) -> Pipeline:
        return Pipeline(
            [
                *self._head(),
                ("impute", _imputer()),
                ("scale", StandardScaler()),
                ("model", LogisticRegression(C=self.C, class_weight=self.class_weight, max_iter=self.max_iter)),
            ]
        )

    def _fit(self, A, y, groups) -> None:
        super()._fit(A, y, groups)
        self.n_iter_ = int(np.max(self.model_[-1].n_iter_))

    def _score(self, A):
        return self.model_.decision_function(A)

    def _contributions(self, A):
        Z = self.model_[:-1].transform(A)
        C = np.zeros(A.shape)
        C[:, self._used_mask()] = Z * self.model_[-1].coef_[0]
        return C


class RandomForestDetector(_SupervisedDetector):
    """Random forest: score = P(cracked) (n,), the mean of the trees' leaf class fractions.

    Pipeline SimpleImputer(median) -> RandomForestClassifier (no scaling: trees are
    invariant to it). Default threshold 0.5. ``feature_importances_``: the forest's
    impurity importances (global). explain: the exact per-row decomposition of P(cracked)
    along each tree's decision path (Saabas: every split's change of the class-1 fraction
    is credited to the split feature), averaged over trees; it sums with the root fraction
    to the score.
    """

    _default_threshold = 0.5

    def __init__(
        self,
        n_estimators: int = 100,
        max_depth=None,
        min_samples_leaf: int = 1,
        max_features="sqrt",
        class_weight="balanced",
        random_state=0,
        n_jobs=None,
        threshold_rule: str = "default",
    ):
        self.n_estimators = n_estimators
        self.max_depth = max_depth
        self.min_samples_leaf = min_samples_leaf
        self.max_features = max_features
        self.class_weight = class_weight
        self.random_state = random_state
        self.n_jobs = n_jobs
        self.threshold_rule = threshold_rule

    def _pipeline(self) -> Pipeline:
        forest = RandomForestClassifier(
            n_estimators=self.n_estimators,
            max_depth=self.max_depth,
            min_samples_leaf=self.min_samples_leaf,
            max_features=self.max_features,
            class_weight=self.class_weight,
            random_state=self.random_state,
            n_jobs=self.n_jobs,
        )
        return Pipeline([*self._head(), ("impute", _imputer()), ("model", forest)])

    @staticmethod
    def _fit_pipeline(model: Pipeline, A, y) -> None:
        # model.fit(A, y), with the forest grown by fit_random_forest (the same trees, faster)
        fit_random_forest(model[-1], model[:-1].fit_transform(A, y), y)

    def _score(self, A):
        # self.model_.predict_proba(A)[:, 1], by predict_proba_random_forest (the same values, faster)
        return predict_proba_random_forest(self.model_[-1], self.model_[:-1].transform(A))[:, 1]

    @property
    def feature_importances_(self) -> np.ndarray:
        """Impurity importances (n_features_in_,), 0 for dropped columns."""
        out = np.zeros(self.n_features_in_)
        out[self._used_mask()] = self.model_[-1].feature_importances_
        return out

    def _contributions(self, A):
        Z = self.model_[:-1].transform(A)
        forest = self.model_[-1]
        C = np.zeros((Z.shape[0], Z.shape[1]))
        for tree in forest.estimators_:
            t = tree.tree_
            value = t.value[:, 0, :]
            frac = value[:, 1] / value.sum(axis=1)
            parent = np.full(t.node_count, -1)
            internal = np.flatnonzero(t.children_left >= 0)
            parent[t.children_left[internal]] = internal
            parent[t.children_right[internal]] = internal
            child = np.flatnonzero(parent >= 0)
            delta = frac[child] - frac[parent[child]]
            D = sparse.csr_matrix((delta, (child, t.feature[parent[child]])), shape=(t.node_count, Z.shape[1]))
            C += (tree.decision_path(Z.astype(np.float32)) @ D).toarray()
        C /= len(forest.estimators_)
        out = np.zeros(A.shape)
        out[:, self._used_mask()] = C
        return out


class SVMDetector(_SupervisedDetector):
    """Support vector classifier: score = signed margin (decision_function) (n,).

    Pipeline SimpleImputer(median) -> StandardScaler -> SVC(kernel, C, gamma,
    class_weight). Default threshold: margin 0 (the SVC's own decision; no Platt scaling,
    which would need an internal, ungrouped cross-validation). explain: for a linear kernel
    coefficient x standardised value; otherwise occlusion -- score minus the score with the
    feature set to its healthy training median (with a condition baseline: to the baseline
    at the row's condition).
    """

    def __init__(
        self,
        C: float = 1.0,
        kernel: str = "rbf",
        gamma="scale",
        class_weight="balanced",
        threshold_rule: str = "default",
    ):
        self.C = C
        self.kernel = kernel
        self.gamma = gamma
        self.class_weight = class_weight
        self.threshold_rule = threshold_rule

    def _pipeline(self) -> Pipeline:
        svc = SVC(C=self.C, kernel=self.kernel, gamma=self.gamma, class_weight=self.class_weight)
        return Pipeline([*self._head(), ("impute", _imputer()), ("scale", StandardScaler()), ("model", svc)])

    def _score(self, A):
        return self.model_.decision_function(A)

    def _contributions(self, A):
        if self.kernel == "linear":
            Z = self.model_[:-1].transform(A)
            C = np.zeros(A.shape)
            C[:, self._used_mask()] = Z * np.asarray(self.model_[-1].coef_).ravel()
            return C
        return self._occlusion(A)


# --------------------------------------------------------------------------- novelty


class _NoveltyDetector(Detector):
    kind = "novelty"
    _min_rows = 2

    def _fit(self, A, y, groups) -> None:
        if self.calibration not in ("cross_fit", "cross_fit_folds", "in_sample"):
            raise ValueError(
                f"calibration must be 'cross_fit', 'cross_fit_folds' or 'in_sample', got {self.calibration!r}"
            )
        if not 0.0 < float(self.false_alarm_rate) < 1.0:
            raise ValueError(f"false_alarm_rate must be in (0, 1), got {self.false_alarm_rate!r}")
        if int(self.calibration_folds) < 2:
            raise ValueError(f"calibration_folds must be >= 2, got {self.calibration_folds!r}")
        if self.scaling not in ("standard", "rank"):
            raise ValueError(f"scaling must be 'standard' or 'rank', got {self.scaling!r}")
        if self.n_components is not None:
            _reducer(self.n_components, A.shape[0], A.shape[1])  # validates
        healthy = np.ones(A.shape[0], dtype=bool) if y is None else (y == 0)
        H = A[healthy]
        gh = None if groups is None else groups[healthy]
        if H.shape[0] < self._min_rows:
            raise ValueError(
                f"{type(self).__name__} needs >= {self._min_rows} healthy (class 0) training rows, got {H.shape[0]}"
            )
        check_calibration_rows(H.shape[0], self.false_alarm_rate)  # before any model is fitted
        self.reference_ = np.nanmedian(np.where(np.isnan(H).all(axis=0), 0.0, H), axis=0)
        splits = self._calibration_splits(H, gh) if self.calibration != "in_sample" else []
        self.calibration_used_ = self.calibration if splits else "in_sample"
        self.model_, calibration = self._fit_and_calibrate(H, splits)
        self.calibration_scores_ = calibration
        self.threshold_ = conformal_threshold(calibration, self.false_alarm_rate)

    def _calibration_splits(self, H, groups) -> list:
        """Folds of the healthy rows for cross-fitting (over groups when given); [] when
        there are too few rows or groups (then in-sample calibration is used)."""
        k = int(self.calibration_folds)
        if groups is not None:
            n_groups = np.unique(groups).size
            if n_groups < 2:
                return []
            splits = list(GroupKFold(n_splits=min(k, n_groups)).split(H, groups=groups))
        else:
            if H.shape[0] < 2 * self._min_rows:
                return []
            splits = list(KFold(n_splits=min(k, H.shape[0] // self._min_rows)).split(H))
        return splits if all(len(tr) >= self._min_rows for tr, _ in splits) else []

    def _fit_and_calibrate(self, H, splits):
        """(model, calibration scores). Cross-fit (``splits`` given): one model per fold,
        fitted on the other folds' healthy rows; a healthy training row's calibration score
        is the score of the fold model that did not see it. The detector then scores with
        one model refitted on every healthy row (``"cross_fit"``) or with the fold models
        themselves (``"cross_fit_folds"``: their scores combined by ``_fold_aggregate``, the
        median for the Mahalanobis distance, the mean for the others) -- so that calibration and scoring use the same models, fitted on as many
        rows: a refitted model can score fresh data on another scale than the fold models
        scored the held-out rows (docs/conditions.md). In-sample (``splits`` empty): one
        model on all rows, its own scores of them."""
        if not splits:
            model = self._fit_model(H)
            return model, self._in_sample(model, H)
        out = np.empty(H.shape[0])
        models = []
        for i, (train, test) in enumerate(splits):
            model = self._fit_fold(H[train], i, len(splits))
            out[test] = self._raw(model, H[test])
            models.append(model)
        if self.calibration == "cross_fit":
            return self._fit_model(H), out
        return models, out

    def _fit_fold(self, H, fold: int, n_folds: int):
        """The model of one cross-fit fold (H: its healthy training rows)."""
        return self._fit_model(H)

    #: how the fold models' scores of a row combine under ``calibration="cross_fit_folds"``
    _fold_aggregate = "median"

    def _fold_scores(self, A) -> np.ndarray:
        """(K, n): every model's raw score of the rows of A."""
        return np.array([self._raw(model, A) for model in self._models()])

    def _in_sample(self, model, H) -> np.ndarray:
        return self._raw(model, H)

    #: whether the model needs standardised inputs (False: the isolation forest, scale-free)
    _needs_scale = True

    def _prep_steps(self, H) -> list:
        """The preprocessing every model of this detector fits on its healthy rows H:
        [condition baseline ->] SimpleImputer(median) -> scaling (StandardScaler, or :class:`HealthyNormalScores`
        for ``scaling="rank"``) -> PCA(n_components) when n_components is set."""
        steps: list = [*self._head(), ("impute", _imputer())]
        if self.scaling == "rank":
            steps.append(("scale", HealthyNormalScores()))
        elif self._needs_scale or self.n_components is not None:
            steps.append(("scale", StandardScaler()))
        if self.n_components is not None:
            # the PCA sees what the imputer leaves: the feature columns (not the conditions, which
            # the baseline step consumes) that have a value in some healthy row
            n_features = int(np.isfinite(H[:, self._feature_positions()]).any(axis=0).sum())
            steps.append(("reduce", _reducer(self.n_components, H.shape[0], n_features)))
        return steps

    def _score(self, A):
        S = self._fold_scores(A)
        return np.mean(S, axis=0) if self._fold_aggregate == "mean" else np.median(S, axis=0)

    def _contributions(self, A):
        return self._occlusion(A)


class IsolationForestDetector(_NoveltyDetector):
    """Isolation forest on healthy rows: score = -IsolationForest.score_samples, i.e. the
    anomaly score 2^(-E h(x) / c(psi)) in (0, 1] (Liu et al. 2008; h the path length).

    Pipeline SimpleImputer(median) -> IsolationForest (scale-free: no scaler unless
    ``scaling="rank"`` or ``n_components`` asks for one).
    ``calibration="cross_fit_folds"`` (default) costs no extra trees: K fold forests of
    ceil(n_estimators / K) trees are fitted, each on the other folds' healthy rows; a
    training row's calibration score comes from the forest that did not see it, and
    ``score_samples`` is the mean over the K forests (averaging makes fresh scores a
    little less spread than the calibration scores, so the false-alarm rate errs low).
    ``"cross_fit"``: the fold forests calibrate, one forest of n_estimators trees on every
    healthy row scores. ``"in_sample"``: one forest, its own training scores (optimistic
    when p is large).
    explain: occlusion against the healthy training median (with a condition baseline: the
    baseline at the row's condition).

    Limitation: a value beyond the healthy training range lands in the same leaf as the
    most extreme training row, so the score saturates and does not grow with the size of a
    shift; a shift confined to one feature among irrelevant ones is nearly invisible
    (synthetic test: 1 shifted feature of 5, 8 sigma: AUC 0.5-0.6, against 1.0 for the
    other detectors; a shift in all features: AUC 1).
    """

    def __sklearn_tags__(self) -> Tags:
        tags = super().__sklearn_tags__()
        # the saturation above: in scikit-learn's two-blob check it flags 27 % of the second blob
        tags.classifier_tags.poor_score = True
        return tags

    def __init__(
        self,
        n_estimators: int = 100,
        max_samples="auto",
        max_features: float = 1.0,
        random_state=0,
        false_alarm_rate: float = 0.05,
        calibration: str = "cross_fit_folds",
        calibration_folds: int = 3,
        scaling: str = "standard",
        n_components=None,
    ):
        self.n_estimators = n_estimators
        self.max_samples = max_samples
        self.max_features = max_features
        self.random_state = random_state
        self.false_alarm_rate = false_alarm_rate
        self.calibration = calibration
        self.calibration_folds = calibration_folds
        self.scaling = scaling
        self.n_components = n_components

    def _fit_model(self, H, n_estimators: int | None = None, seed_offset: int = 0) -> Pipeline:
        seed = (
            self.random_state + seed_offset if isinstance(self.random_state, (int, np.integer)) else self.random_state
        )
        forest = IsolationForest(
            n_estimators=int(n_estimators or self.n_estimators),
            max_samples=self.max_samples,
            max_features=self.max_features,
            random_state=seed,
        )
        model = Pipeline([*self._prep_steps(H), ("model", forest)])
        # model.fit(H), with the forest grown by fit_isolation_forest (the same trees, faster)
        fit_isolation_forest(forest, model[:-1].fit_transform(H))
        return model

    _fold_aggregate = "mean"  # the K fold forests are one forest of n_estimators trees

    def _fit_fold(self, H, fold: int, n_folds: int):
        # the K fold forests share the n_estimators trees: cross-fitting costs no extra trees
        return self._fit_model(H, max(1, math.ceil(int(self.n_estimators) / n_folds)), seed_offset=fold)

    _needs_scale = False

    @staticmethod
    def _raw(model, A):
        # -model.score_samples(A), by score_isolation_forest (the same values, faster)
        return -score_isolation_forest(model[-1], model[:-1].transform(A))


class OneClassSVMDetector(_NoveltyDetector):
    """One-class SVM on standardised healthy rows: score = -sum_i a_i K(x_i, x) / sum_i a_i,
    minus the normalised kernel mean over the support vectors (in [-1, 0]; normalised so
    that models fitted on different numbers of rows, as in cross-fitting, share a scale).

    Pipeline SimpleImputer(median) -> StandardScaler -> OneClassSVM(nu, kernel, gamma).
    Threshold cross-fitted, the fold models' mean score scoring (``"cross_fit_folds"``, the
    default; module docstring); explain: occlusion.
    """

    def __init__(
        self,
        nu: float = 0.1,
        kernel: str = "rbf",
        gamma="scale",
        false_alarm_rate: float = 0.05,
        calibration: str = "cross_fit_folds",
        calibration_folds: int = 3,
        scaling: str = "standard",
        n_components=None,
    ):
        self.nu = nu
        self.kernel = kernel
        self.gamma = gamma
        self.false_alarm_rate = false_alarm_rate
        self.calibration = calibration
        self.calibration_folds = calibration_folds
        self.scaling = scaling
        self.n_components = n_components

    _fold_aggregate = "mean"  # measured: the median ranks worse on the paper grid, the mean as the refit model

    def _fit_model(self, H) -> Pipeline:
        svm = OneClassSVM(nu=self.nu, kernel=self.kernel, gamma=self.gamma)
        return Pipeline([*self._prep_steps(H), ("model", svm)]).fit(H)

    @staticmethod
    def _raw(model, A):
        total = float(np.sum(model[-1].dual_coef_))
        return -model.score_samples(A) / (total if total > 0 else 1.0)


class MahalanobisDetector(_NoveltyDetector):
    """Squared Mahalanobis distance to the healthy rows: score = v' S^-1 v (n,), v the
    standardised row minus the healthy mean, S the healthy covariance.

    Pipeline SimpleImputer(median) -> StandardScaler (both fitted on healthy rows) -> this
    distance. covariance: "ledoit_wolf" (default; shrinkage towards a scaled identity,
    well-conditioned also when p > n, computed in the n-dimensional dual by the Woodbury
    identity), "empirical" (pseudo-inverse of the sample covariance) or "mcd" (MinCovDet;
    needs n > p). Threshold cross-fitted by default (in-sample distances are far too small
    when p is comparable with n), and the score is the median of the fold models' distances
    (``"cross_fit_folds"``; module docstring). explain: the exact additive decomposition
    d^2 = sum_j v_j (S^-1 v)_j of the median model's distance -- each feature's share, in
    standardised (robust-z-like) units, which may be negative for correlated features
    (with ``n_components``: the shares of the scaled features, d^2 = u . (P S^-1 v)).
    """

    def __init__(
        self,
        covariance: str = "ledoit_wolf",
        false_alarm_rate: float = 0.05,
        calibration: str = "cross_fit_folds",
        calibration_folds: int = 3,
        scaling: str = "standard",
        n_components=None,
    ):
        self.covariance = covariance
        self.false_alarm_rate = false_alarm_rate
        self.calibration = calibration
        self.calibration_folds = calibration_folds
        self.scaling = scaling
        self.n_components = n_components

    def _fit_model(self, H) -> dict:
        if self.covariance not in ("ledoit_wolf", "empirical", "mcd"):
            raise ValueError(f"covariance must be 'ledoit_wolf', 'empirical' or 'mcd', got {self.covariance!r}")
        prep = Pipeline(self._prep_steps(H)).fit(H)
        Z = prep.transform(H)
        n, p = Z.shape
        model = {"prep": prep}
        if self.covariance == "mcd":
            from sklearn.covariance import MinCovDet

            if n <= p + 1:
                raise ValueError(f"covariance='mcd' needs more healthy rows than features ({n} rows, {p} features)")
            mcd = MinCovDet(random_state=0).fit(Z)
            model.update(kind="dense", mean=mcd.location_, precision=mcd.get_precision())
            return model
        mean = Z.mean(axis=0)
        Zc = Z - mean
        if self.covariance == "empirical":
            from scipy.linalg import pinvh

            model.update(kind="dense", mean=mean, precision=pinvh(Zc.T @ Zc / n))
            return model
        from sklearn.covariance import ledoit_wolf_shrinkage

        shrinkage = float(ledoit_wolf_shrinkage(Zc, assume_centered=True)) if n > 1 else 1.0
        mu = float(np.sum(Zc**2) / (n * p))
        a = shrinkage * mu  # Sigma = a I + b Zc' Zc
        b = (1.0 - shrinkage) / n
        if a <= 1e-12 * max(mu, 1e-300):
            from scipy.linalg import pinvh

            model.update(kind="dense", mean=mean, precision=pinvh(b * (Zc.T @ Zc) + a * np.eye(p)))
            return model
        lam, Q = np.linalg.eigh(Zc @ Zc.T)
        model.update(kind="dual", mean=mean, Zc=Zc, Q=Q, w=1.0 / (a + b * np.clip(lam, 0.0, None)), a=a, b=b)
        return model

    @staticmethod
    def _whitened(model, A):
        """(v, S^-1 v) for rows of A."""
        V = model["prep"].transform(A) - model["mean"]
        if model["kind"] == "dense":
            return V, V @ model["precision"]
        U = V @ model["Zc"].T @ model["Q"]
        W = (V - model["b"] * ((U * model["w"]) @ model["Q"].T) @ model["Zc"]) / model["a"]
        return V, W

    @classmethod
    def _raw(cls, model, A):
        V, W = cls._whitened(model, A)
        return np.einsum("ij,ij->i", V, W)

    @staticmethod
    def _imputer_of(model) -> SimpleImputer:
        return model["prep"].named_steps["impute"]

    def _contributions(self, A):
        models = self._models()
        per_model = np.zeros((len(models), *A.shape))
        for k, model in enumerate(models):
            V, W = self._whitened(model, A)
            prep = model["prep"]
            if "reduce" in prep.named_steps:
                # v = P' u (u the scaled row minus the PCA mean; the model mean is 0 on the PCA's own
                # rows), so d^2 = v . W = u . (P W): the shares of the scaled features
                pca = prep.named_steps["reduce"]
                V, W = prep[:-1].transform(A) - pca.mean_, W @ pca.components_
            kept = np.zeros(self.n_features_in_, dtype=bool)
            kept[self._feature_positions()[_kept_mask(self._imputer_of(model))]] = True
            per_model[k][:, kept] = V * W
        if len(models) == 1:
            return per_model[0]
        # the score is the median of the fold models' distances: per row, the decomposition of
        # the median model (the mean of the middle two when K is even), which sums to the score
        order = np.argsort(per_model.sum(axis=2), axis=0, kind="stable")
        K = len(models)
        middle = order[[(K - 1) // 2, K // 2]]
        rows = np.arange(A.shape[0])
        return 0.5 * (per_model[middle[0], rows] + per_model[middle[1], rows])


class LOFDetector(_NoveltyDetector):
    """Local outlier factor (novelty mode) on standardised healthy rows: score = LOF(x)
    (about 1 for inliers, larger for outliers) (n,).

    Pipeline SimpleImputer(median) -> StandardScaler -> LocalOutlierFactor(novelty=True,
    n_neighbors = min(n_neighbors, n_healthy - 1)). Threshold cross-fitted by default, one
    model refitted on every healthy row scoring (``"cross_fit"``);
    ``"in_sample"`` uses the training rows' leave-one-out LOF (``negative_outlier_factor_``),
    which identical twins (a row's copies are its nearest neighbours) make optimistic.
    explain: occlusion.
    """

    def __init__(
        self,
        n_neighbors: int = 20,
        false_alarm_rate: float = 0.05,
        calibration: str = "cross_fit",
        calibration_folds: int = 3,
        scaling: str = "standard",
        n_components=None,
    ):
        self.n_neighbors = n_neighbors
        self.false_alarm_rate = false_alarm_rate
        self.calibration = calibration
        self.calibration_folds = calibration_folds
        self.scaling = scaling
        self.n_components = n_components

    _min_rows = 3

    def _fit_model(self, H) -> Pipeline:
        if int(self.n_neighbors) < 1:
            raise ValueError(f"n_neighbors must be >= 1, got {self.n_neighbors!r}")
        lof = LocalOutlierFactor(n_neighbors=min(int(self.n_neighbors), H.shape[0] - 1), novelty=True)
        return Pipeline([*self._prep_steps(H), ("model", lof)]).fit(H)

    @staticmethod
    def _raw(model, A):
        return -model.score_samples(A)

    def _in_sample(self, model, H):
        return -model[-1].negative_outlier_factor_


# --------------------------------------------------------------------------- threshold


class ThresholdDetector(Detector):
    """A transparent damage index: one feature's robust z against the healthy baseline.

    z = (x - median_h) / scale_h, with median_h and scale_h = 1.4826 MAD_h of the feature
    over the healthy training rows (scale falls back to 1.2533 x mean absolute deviation,
    then to 1, when the MAD is 0). score = z ("greater": damage raises the feature), -z
    ("less") or |z| ("two-sided"); "auto" takes the sign of the training shift of the
    cracked median. A missing value scores 0 (no evidence). threshold_: the conformal
    order statistic (:func:`conformal_threshold`) of the healthy training scores for
    ``false_alarm_rate``.

    feature: the column name (X must then be a DataFrame with that column, or have one
    column). None: the feature is chosen on the training data -- the one whose training
    AUC (cracked vs healthy, in the chosen direction; max(AUC, 1 - AUC) for "two-sided" and
    "auto") is highest, ties broken by the robust effect size; this needs both classes in
    the training rows. ``feature_`` holds the choice.
    """

    kind = "threshold"

    def __sklearn_tags__(self) -> Tags:
        tags = super().__sklearn_tags__()
        # one feature in one direction: a class that differs in another feature, or lies below
        # the healthy rows when direction="greater", is not seen (as in scikit-learn's blob check)
        tags.classifier_tags.poor_score = True
        return tags

    def __init__(self, feature: str | None = None, direction: str = "greater", false_alarm_rate: float = 0.05):
        self.feature = feature
        self.direction = direction
        self.false_alarm_rate = false_alarm_rate

    @staticmethod
    def _location_scale(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Column-wise nan-median and robust scale of (n, p) values."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns
            med = np.nanmedian(values, axis=0)
            dev = np.abs(values - med)
            scale = _MAD_TO_SD * np.nanmedian(dev, axis=0)
            fallback = _MEAN_AD_TO_SD * np.nanmean(dev, axis=0)
        scale = np.where(scale > 0, scale, np.where(fallback > 0, fallback, 1.0))
        return med, np.where(np.isfinite(scale), scale, 1.0)

    def _fit(self, A, y, groups) -> None:
        if self.direction not in ("greater", "less", "two-sided", "auto"):
            raise ValueError(f"direction must be 'greater', 'less', 'two-sided' or 'auto', got {self.direction!r}")
        if not 0.0 < float(self.false_alarm_rate) < 1.0:
            raise ValueError(f"false_alarm_rate must be in (0, 1), got {self.false_alarm_rate!r}")
        healthy = np.ones(A.shape[0], dtype=bool) if y is None else (y == 0)
        cracked = np.zeros(A.shape[0], dtype=bool) if y is None else (y == 1)
        if self.feature is not None:
            if self.feature not in self.feature_names_:
                if A.shape[1] != 1:
                    raise ValueError(f"feature {self.feature!r} is not a column of X")
                j = 0
            else:
                j = self.feature_names_.index(self.feature)
        elif A.shape[1] == 1:
            j = 0
        else:
            if not cracked.any() or not healthy.any():
                raise ValueError(
                    "ThresholdDetector(feature=None) chooses its feature on training data with both classes"
                )
            j = self._choose(A, healthy, cracked)
        x = A[:, j]
        h = x[healthy & np.isfinite(x)]
        if h.size < 2:
            raise ValueError(
                f"ThresholdDetector needs >= 2 finite healthy training values of its feature, got {h.size}"
            )
        med, scale = self._location_scale(h[:, None])
        self.feature_index_ = j
        self.feature_ = self.feature_names_[j]
        self.median_, self.scale_ = float(med[0]), float(scale[0])
        direction = self.direction
        if direction == "auto":
            c = x[cracked & np.isfinite(x)]
            if c.size == 0:
                raise ValueError("direction='auto' needs cracked training rows with a finite value")
            direction = "less" if np.median(c) < self.median_ else "greater"
        self.direction_ = direction
        self.calibration_used_ = "in_sample"
        self.threshold_ = conformal_threshold(self._from_z((h - self.median_) / self.scale_), self.false_alarm_rate)

    def _choose(self, A, healthy, cracked) -> int:
        med, scale = self._location_scale(A[healthy])
        med = np.where(np.isfinite(med), med, 0.0)
        filled = np.where(np.isnan(A), med, A)[healthy | cracked]
        pos = cracked[healthy | cracked]
        n1, n0 = int(pos.sum()), int((~pos).sum())
        ranks = rankdata(filled, axis=0)
        auc = (ranks[pos].sum(axis=0) - n1 * (n1 + 1) / 2.0) / (n1 * n0)
        effect = (np.median(filled[pos], axis=0) - med) / scale
        if self.direction == "greater":
            key1, key2 = auc, effect
        elif self.direction == "less":
            key1, key2 = 1.0 - auc, -effect
        else:
            key1, key2 = np.maximum(auc, 1.0 - auc), np.abs(effect)
        order = np.lexsort((-np.arange(A.shape[1]), key2, key1))  # last = best; ties -> first column
        self.selection_auc_ = float(key1[order[-1]])
        return int(order[-1])

    def _from_z(self, z):
        direction = getattr(self, "direction_", self.direction)
        if direction == "less":
            return -z
        if direction == "two-sided":
            return np.abs(z)
        return z

    def _z(self, A):
        z = (A[:, self.feature_index_] - self.median_) / self.scale_
        return np.where(np.isnan(z), 0.0, z)

    def _score(self, A):
        return self._from_z(self._z(A))

    def _used_mask(self) -> np.ndarray:
        mask = np.zeros(self.n_features_in_, dtype=bool)
        mask[self.feature_index_] = True
        return mask

    def _contributions(self, A):
        C = np.zeros(A.shape)
        C[:, self.feature_index_] = self._score(A)
        return C


# --------------------------------------------------------------------------- registry

DETECTORS: dict[str, type[Detector]] = {
    "logistic": LogisticDetector,
    "random_forest": RandomForestDetector,
    "svm": SVMDetector,
    "isolation_forest": IsolationForestDetector,
    "one_class_svm": OneClassSVMDetector,
    "mahalanobis": MahalanobisDetector,
    "lof": LOFDetector,
    "threshold": ThresholdDetector,
}


def make_detector(name: str, conditions: Sequence = (), degree: int = 1, extrapolation: str = "none", **params):
    """A new, unfitted detector by registry name (``DETECTORS``) with its parameters.

    conditions: condition columns of X (e.g. ``("label.load_percent",)``); when given, the
    detector is wrapped in a :class:`detect.conditions.ConditionAwareDetector` (baseline
    polynomial ``degree``, ``extrapolation`` "none" or "scale"), which scores the deviations
    from the healthy baseline at each row's condition.
    """
    if name not in DETECTORS:
        raise ValueError(f"unknown detector {name!r}; expected one of {sorted(DETECTORS)}")
    cls = DETECTORS[name]
    valid = set(cls().get_params())
    unknown = sorted(set(params) - valid)
    if unknown:
        raise ValueError(f"{name}: unknown parameter(s) {unknown}; valid: {sorted(valid)}")
    detector = cls(**params)
    if isinstance(conditions, str):
        conditions = (conditions,)
    if len(conditions):
        return ConditionAwareDetector(
            detector, conditions=tuple(conditions), degree=degree, extrapolation=extrapolation
        )
    return detector


# --------------------------------------------------------------------------- aggregation


def aggregate_by_recording(frame: pd.DataFrame, scores, verdicts, *, majority: float = 0.5) -> pd.DataFrame:
    """Window scores and verdicts aggregated to one row per recording.

    frame: the n windows (needs ``recording_id``); scores, verdicts: (n,) aligned with its
    rows (a window listed twice counts twice). Returns one row per recording_id (in order
    of first appearance) with n_windows, mean_score, max_score, flagged_fraction (share of
    windows with verdict 1), verdict_majority (1 when flagged_fraction > ``majority``,
    strictly: 2 of 4 windows is not a majority), verdict_any (1 when any window is
    flagged: more sensitive, but with per-window false-alarm rate a the recording-level
    rate grows to about 1 - (1 - a)^n_windows), and the label.health / label.scenario /
    label.cracked columns when present (first value per recording).
    """
    if "recording_id" not in frame.columns:
        raise ValueError("frame has no recording_id column")
    scores = np.asarray(scores, dtype=float)
    verdicts = np.asarray(verdicts).astype(int)
    if scores.shape != (len(frame),) or verdicts.shape != (len(frame),):
        raise ValueError(f"scores and verdicts must have shape ({len(frame)},)")
    work = pd.DataFrame({"recording_id": frame["recording_id"].to_numpy(), "score": scores, "verdict": verdicts})
    grouped = work.groupby("recording_id", sort=False)
    out = grouped.agg(
        n_windows=("score", "size"),
        mean_score=("score", "mean"),
        max_score=("score", "max"),
        flagged_fraction=("verdict", "mean"),
    )
    out["verdict_majority"] = (out["flagged_fraction"] > majority).astype(int)
    out["verdict_any"] = (out["flagged_fraction"] > 0).astype(int)
    for column in ("label.health", "label.cracked", "label.scenario"):
        if column in frame.columns:
            out[column] = pd.Series(frame[column].to_numpy()).groupby(work["recording_id"], sort=False).first()
    return out.reset_index()
