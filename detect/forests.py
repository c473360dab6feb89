"""scikit-learn's random and isolation forests, fitted and scored without the per-tree overhead.

On the hundred-odd rows of a features table, growing a tree takes less time than
scikit-learn's bookkeeping around it: each tree is cloned and given its seed through
``get_params``/``set_params`` (``inspect.signature`` every time), fitted through a joblib
call, re-validates its targets and weights and builds a new ``RandomState`` (0.1 ms)
for each draw; scoring calls joblib once per tree. A 100-tree
``RandomForestClassifier.fit`` on 120 rows x 125 features takes 100 ms, of which growing
the trees is 30 ms; a 34-tree ``IsolationForest.fit`` on 50 rows 26 ms, against 4 ms.
:func:`fit_random_forest` and :func:`fit_isolation_forest` return the forest that
``forest.fit`` returns, with the same fitted attributes and the same trees node for node:

1. scikit-learn itself fits the forest with one tree (``n_estimators`` is set back after),
   which sets every forest-level attribute (classes, class weights, bootstrap sizes, the
   validated base estimator) and grows tree 0;
2. tree 0 is grown again here -- the same seed drawn from ``random_state`` as scikit-learn
   draws it, the same bootstrap or subsample draw, the same criterion, splitter and
   builder from scikit-learn's tree module -- and compared with scikit-learn's tree 0;
3. when they agree, trees 1, 2, ... are grown the same way, each a copy of tree 0's
   fitted attributes with its own seed and tree structure; when they do not (another
   scikit-learn version, an unsupported parameter) the forest is fitted by ``forest.fit``.

The fast path covers the configurations the detectors use (an integer ``random_state``,
dense finite input, one output, no warm start, no out-of-bag score, no pruning, no
monotonic constraints, no leaf-count limit, no per-tree class weights); anything else goes
to ``forest.fit``. :func:`predict_proba_random_forest` and :func:`score_isolation_forest`
sum the trees' outputs in tree order, as scikit-learn does with one job, so their values
are scikit-learn's bit for bit. tests/test_detect_forests.py compares every fitted
attribute of every tree, and the predictions, with scikit-learn's.
"""

from __future__ import annotations

import numbers

import numpy as np
from sklearn.ensemble import IsolationForest, RandomForestClassifier

__all__ = ["fit_random_forest", "predict_proba_random_forest", "fit_isolation_forest", "score_isolation_forest"]

_MAX_INT = np.iinfo(np.int32).max


def _tree_module():
    """scikit-learn's tree internals, or None when they moved (then forests use ``fit``)."""
    try:
        from sklearn.tree._classes import CRITERIA_CLF, CRITERIA_REG, DENSE_SPLITTERS
        from sklearn.tree._tree import DepthFirstTreeBuilder, Tree
    except ImportError:  # pragma: no cover - a scikit-learn without these names
        return None
    return CRITERIA_CLF, CRITERIA_REG, DENSE_SPLITTERS, DepthFirstTreeBuilder, Tree


def _plain_tree(template) -> bool:
    """Whether a fitted tree's parameters are those the builder below reproduces."""
    return (
        isinstance(template.criterion, str)
        and isinstance(template.splitter, str)
        and isinstance(template.min_samples_leaf, numbers.Integral)
        and isinstance(template.min_samples_split, numbers.Integral)
        and template.max_leaf_nodes is None
        and template.monotonic_cst is None
        and float(template.ccp_alpha) == 0.0
        and getattr(template, "n_outputs_", 0) == 1
    )


def _grow(template, random_state, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray, classification: bool):
    """The ``tree_`` that ``template``'s parameters grow on (X float32, y (n, 1) float64,
    sample_weight float64), as ``BaseDecisionTree._fit`` with ``check_input=False`` builds
    it; random_state: a RandomState seeded with the tree's seed."""
    criteria_clf, criteria_reg, splitters, builder_cls, tree_cls = _tree_module()
    n_samples, n_features = X.shape
    max_depth = _MAX_INT if template.max_depth is None else template.max_depth
    min_samples_leaf = int(template.min_samples_leaf)
    min_samples_split = max(int(template.min_samples_split), 2 * min_samples_leaf)
    min_weight_leaf = template.min_weight_fraction_leaf * np.sum(sample_weight)
    if classification:
        n_classes = np.array([template.n_classes_], dtype=np.intp)
        criterion = criteria_clf[template.criterion](1, n_classes)
    else:
        n_classes = np.array([1], dtype=np.intp)
        criterion = criteria_reg[template.criterion](1, n_samples)
    splitter = splitters[template.splitter](
        criterion,
        template.max_features_,
        min_samples_leaf,
        min_weight_leaf,
        random_state,
        None,
    )
    tree = tree_cls(n_features, n_classes, 1)
    builder = builder_cls(
        splitter, min_samples_split, min_samples_leaf, min_weight_leaf, max_depth, template.min_impurity_decrease
    )
    builder.build(tree, X, y, sample_weight, None)
    return tree


def _average_path_length(n_samples_leaf) -> np.ndarray:
    """sklearn.ensemble._iforest._average_path_length of an integer array, without its
    input validation (0.3 ms a call, once per tree): the average path length of an
    unsuccessful search in a binary search tree of n_samples_leaf nodes."""
    n = np.asarray(n_samples_leaf)
    shape = n.shape
    n = n.reshape((1, -1))
    out = np.zeros(n.shape)
    mask_1 = n <= 1
    mask_2 = n == 2
    not_mask = ~np.logical_or(mask_1, mask_2)
    out[mask_1] = 0.0
    out[mask_2] = 1.0
    out[not_mask] = 2.0 * (np.log(n[not_mask] - 1.0) + np.euler_gamma) - 2.0 * (n[not_mask] - 1.0) / n[not_mask]
    return out.reshape(shape)


def _same_tree(a, b) -> bool:
    sa, sb = a.__getstate__(), b.__getstate__()
    if sa["node_count"] != sb["node_count"] or sa["max_depth"] != sb["max_depth"]:
        return False
    if not np.array_equal(sa["values"], sb["values"]):
        return False
    na, nb = sa["nodes"], sb["nodes"]
    return na.dtype == nb.dtype and all(np.array_equal(na[f], nb[f]) for f in na.dtype.names)


def _seeded(state: np.random.RandomState, seed) -> np.random.RandomState:
    """``state`` reseeded: the stream of ``RandomState(seed)``, without building one (which
    costs 0.1 ms, more than growing an isolation tree)."""
    state.seed(seed)
    return state


def _copy_of(template, seed: int, tree):
    """A fitted tree with ``template``'s attributes (arrays copied), its own seed and tree."""
    new = object.__new__(type(template))
    for key, value in template.__dict__.items():
        setattr(new, key, value.copy() if isinstance(value, np.ndarray) else value)
    new.random_state = seed
    new.tree_ = tree
    return new


def _fit_one_tree(forest, X, y):
    """``forest.fit(X, y)`` with a single tree (n_estimators restored afterwards)."""
    n_estimators = forest.n_estimators
    forest.n_estimators = 1
    try:
        return forest.fit(X, y)
    finally:
        forest.n_estimators = n_estimators


def _dense_finite(X) -> np.ndarray | None:
    if not isinstance(X, np.ndarray) or X.ndim != 2:
        return None
    X32 = np.asarray(X, dtype=np.float32)
    return X32 if np.isfinite(X32).all() else None


def fit_random_forest(forest: RandomForestClassifier, X, y) -> RandomForestClassifier:
    """``forest.fit(X, y)`` for a dense array X (n, p) and labels y (n,): the same fitted
    forest, grown without scikit-learn's per-tree overhead (module docstring).

    Returns ``forest``, fitted.
    """
    X32 = _dense_finite(X)
    y = np.asarray(y)
    if (
        _tree_module() is None
        or X32 is None
        or y.ndim != 1
        or type(forest) is not RandomForestClassifier
        or not isinstance(forest.random_state, numbers.Integral)
        or isinstance(forest.random_state, bool)
        or forest.n_estimators < 2
        or forest.warm_start
        or forest.oob_score
        or not forest.bootstrap
        or forest.class_weight == "balanced_subsample"
    ):
        return forest.fit(X, y)
    _fit_one_tree(forest, X, y)
    first = forest.estimators_[0]
    state = np.random.RandomState()
    _seeded(state, forest.random_state)
    seeds = [state.randint(_MAX_INT) for _ in range(forest.n_estimators)]  # as _set_random_states
    y_encoded = np.ascontiguousarray(np.unique(y, return_inverse=True)[1].reshape(-1, 1), dtype=np.float64)
    n, n_draws, weights = X32.shape[0], forest._n_samples_bootstrap, forest._sample_weight
    # The bootstrap draw of sklearn.ensemble._forest._generate_sample_indices: uniform
    # (randint) without weights, else RandomState.choice(n, n_draws, p=weights / sum):
    # whose draw is the inverse CDF of random_sample (NumPy's legacy stream, which does
    # not change), computed here once instead of once per tree with its checks.
    if weights is not None:
        cdf = (weights / np.sum(weights)).cumsum()
        cdf /= cdf[-1]

    def grow(seed):
        # the tree's seed draws its bootstrap sample, then seeds its splitter (as _parallel_build_trees)
        if weights is None:
            indices = _seeded(state, seed).randint(0, n, n_draws)
        else:
            indices = cdf.searchsorted(_seeded(state, seed).random_sample(n_draws), side="right")
        weight = np.bincount(indices, minlength=n).astype(np.float64)
        return _grow(first, _seeded(state, seed), X32, y_encoded, weight, classification=True)

    try:
        usable = _plain_tree(first) and first.random_state == seeds[0] and _same_tree(grow(seeds[0]), first.tree_)
    except (TypeError, ValueError, AttributeError, KeyError):  # internals of another scikit-learn version
        usable = False
    if not usable:
        return forest.fit(X, y)
    forest.estimators_.extend(_copy_of(first, seed, grow(seed)) for seed in seeds[1:])
    return forest


def fit_isolation_forest(forest: IsolationForest, X) -> IsolationForest:
    """``forest.fit(X)`` for a dense array X (n, p): the same fitted forest, grown without
    scikit-learn's per-tree overhead (module docstring).

    Returns ``forest``, fitted.
    """
    X32 = _dense_finite(X)
    if (
        _tree_module() is None
        or X32 is None
        or type(forest) is not IsolationForest
        or not isinstance(forest.random_state, numbers.Integral)
        or isinstance(forest.random_state, bool)
        or forest.n_estimators < 2
        or forest.warm_start
        or forest.contamination != "auto"
    ):
        return forest.fit(X)
    from sklearn.ensemble._bagging import _generate_bagging_indices

    _fit_one_tree(forest, X, None)
    first = forest.estimators_[0]
    n, p = X32.shape
    state = np.random.RandomState()
    seeds = _seeded(state, forest.random_state).randint(_MAX_INT, size=forest.n_estimators)  # as BaseBagging
    target = np.asarray(_seeded(state, forest.random_state).uniform(size=n)).reshape(-1, 1)  # IsolationForest's dummy y
    subset_features = forest.bootstrap_features or forest._max_features != p

    def grow(seed):
        # as _parallel_build_estimators: the estimator's seed gives the tree its own seed
        # (_set_random_states) and draws the features and rows; the tree's seed seeds its splitter
        tree_seed = _seeded(state, seed).randint(_MAX_INT)
        features, indices = _generate_bagging_indices(
            _seeded(state, seed),
            forest.bootstrap_features,
            forest.bootstrap,
            p,
            n,
            forest._max_features,
            forest._max_samples,
            None,
        )
        weight = np.bincount(indices, minlength=n).astype(np.float64)
        Xs = X32[:, features] if subset_features else X32
        return tree_seed, features, _grow(first, _seeded(state, tree_seed), Xs, target, weight, classification=False)

    try:
        seed0, features0, tree0 = grow(seeds[0])
        usable = (
            _plain_tree(first)
            and forest._sample_weight is None
            and first.random_state == seed0
            and np.array_equal(features0, forest.estimators_features_[0])
            and _same_tree(tree0, first.tree_)
        )
    except (TypeError, ValueError, AttributeError, KeyError):  # internals of another scikit-learn version
        usable = False
    if not usable:
        return forest.fit(X)
    for seed in seeds[1:]:
        tree_seed, features, tree = grow(seed)
        forest.estimators_.append(_copy_of(first, tree_seed, tree))
        forest.estimators_features_.append(features)
    forest._seeds = seeds
    forest._average_path_length_per_tree, forest._decision_path_lengths = zip(
        *[
            (_average_path_length(tree.tree_.n_node_samples), tree.tree_.compute_node_depths())
            for tree in forest.estimators_
        ],
        strict=True,
    )
    return forest


def score_isolation_forest(forest: IsolationForest, X) -> np.ndarray:
    """``forest.score_samples(X)`` (n,) for a dense array X (n, p) of a fitted forest, the
    same values, without a joblib call per tree."""
    if not isinstance(X, np.ndarray) or X.ndim != 2 or X.shape[1] != getattr(forest, "n_features_in_", -1):
        return forest.score_samples(X)
    X32 = np.asarray(X, dtype=np.float32)
    subsample_features = forest._max_features != X32.shape[1]
    # IsolationForest._compute_score_samples, sequentially in tree order
    depths = np.zeros(X32.shape[0], order="F")
    for tree, features, path_lengths, average_lengths in zip(
        forest.estimators_,
        forest.estimators_features_,
        forest._decision_path_lengths,
        forest._average_path_length_per_tree,
        strict=True,
    ):
        leaves = tree.tree_.apply(X32[:, features] if subsample_features else X32)
        depths += path_lengths[leaves] + average_lengths[leaves] - 1.0
    denominator = len(forest.estimators_) * _average_path_length(np.array([forest._max_samples]))
    scores = 2 ** (-np.divide(depths, denominator, out=np.ones_like(depths), where=denominator != 0))
    return -scores


def predict_proba_random_forest(forest: RandomForestClassifier, X) -> np.ndarray:
    """``forest.predict_proba(X)`` (n, n_classes) of a fitted one-output forest, the same
    values: the trees' probabilities summed in tree order, as scikit-learn sums them
    with one job, without a joblib call per tree."""
    if getattr(forest, "n_outputs_", 0) != 1 or forest.n_jobs not in (None, 1):
        return forest.predict_proba(X)
    X = forest._validate_X_predict(X)
    proba = np.zeros((X.shape[0], forest.n_classes_), dtype=np.float64)
    for tree in forest.estimators_:
        proba += tree.predict_proba(X, check_input=False)
    proba /= len(forest.estimators_)
    return proba
