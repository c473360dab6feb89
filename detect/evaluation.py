"""Leakage-free evaluation of detectors x feature sets x protocols.

Everything works at the window level with y = cracked (1) / healthy (0), and every split
is over *physical recordings* (:func:`detect.groups.physical_groups`): no physical group
ever has rows on both sides (:func:`check_no_leakage` is called on every fold).

Protocols (:func:`protocol_folds`; each fold is ``Fold(train, test, name)``, which
unpacks as ``(train_idx, test_idx, fold_name)``; ``fold_family(name)`` is the part
before "#"):

- ``grouped_cv``: ``StratifiedGroupKFold`` (``n_splits``, shuffled with ``seed``) over the
  physical groups; folds "grouped_cv#1", ... -- each window tested once.
- ``leave_one_wind_out``: test on one wind, train on the others (steady -> turbulent and
  turbulent -> steady); folds "test_wind=<w>".
- ``leave_one_setting_out``: test on one internal setting, train on the other two (three
  folds); folds "test_setting=<s>".
- ``train_one_severity``: train on the cracked windows of one severity plus healthy
  windows, test on the cracked windows of the other severities plus *other* healthy
  windows. The healthy windows of all severities are the same physical recordings, so
  they cannot simply go to both sides: the (setting, wind, realisation) units are dealt
  into ``n_healthy_splits`` parts (shuffled with ``seed`` within each wind, so each part
  mixes winds and settings); for part k the healthy recordings of part k and the cracked
  recordings of the other severities *of the same units* are tested, the healthy
  recordings of the other parts train. Folds "train_severity=<s>#<k>": within a severity
  each test window is tested once; over the three severities a healthy window is tested
  three times and a cracked one twice (the cluster bootstrap keeps all its rows together).
  Training rows sharing a group with the test rows (only possible with
  ``grouping="inputs"``) are dropped.
- ``leave_one_out:<label>`` (any label column, written without ``label.``): test on one
  value of the label, train on the others; folds "test_<label>=<value>", in the label's
  order (below).
- ``forward:<label>``: train on the lower values of an ordered label, test on the higher
  ones -- expanding folds, one per cut: with values v_1 < ... < v_m, fold j trains on the
  rows with value <= v_j and tests on those above (j = 1 .. m-1); folds
  "train_<label><=<v_j>". A row at the top value is tested m-1 times (as in
  train_one_severity, pooled metrics pair rows within a fold). ``forward:<label><=<v>``:
  the one fold of the cut v (train <= v, test > v).

  Order of a label's values: as numbers when every value is one
  (:func:`detect.groups.label_number`: plain decimal or scientific; "5" < "10";
  "10" and "10.0" are one value, named by its shortest form, "10"), else as text
  (``forward`` refuses a mix of numbers and text). Neither protocol divides a physical
  recording: a group with rows at two values of the label is refused with its name (e.g.
  ``scenario_severity_percent`` on the healthy twins, or any per-recording label with
  ``grouping="inputs"``), and every fold passes :func:`check_no_leakage`.

Scores pooled over folds: ``roc_auc`` compares cracked and healthy windows scored by the
same fold model only (pairs within a fold); ``roc_auc_pooled`` and ``tpr_at_far_*`` use
the pooled ROC curve of the *decision* values ``score - threshold_`` (> 0 = flagged; this
aligns the folds at their own training-data operating points, as raw score scales differ
between fold models); verdict metrics pool the verdicts.

Metrics and intervals: :mod:`detect.metrics` (cluster bootstrap over physical groups; the
bootstrap seed depends only on (seed, protocol, fold family), so all detectors and feature
sets of one protocol see the same resamples -- paired comparisons).

Healthy twins and counting: :func:`evaluate` does not deduplicate the identical healthy
copies (they stay in one group, so splits and intervals are unaffected; they weight the
healthy class in training three-fold -- use :func:`detect.groups.deduplicate_twins` on the
frame first to avoid it). ``n_test_groups`` counts physical recordings, i.e. each healthy
recording once. The per-scenario table compares a scenario's cracked windows with its
*own* healthy recording (the one labelled with that scenario; one copy, not the three), or
with the twin physical group when that recording is absent (e.g. after deduplication).
"""

from __future__ import annotations

import math
import re
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from sklearn.model_selection import StratifiedGroupKFold

from .conditions import condition_values
from .detectors import make_detector
from .features import resolve_feature_set, select
from .groups import check_no_leakage, cracked_labels, label_number, physical_groups, twin_groups
from .metrics import BootstrapParams, metric_table, roc_auc

__all__ = [
    "METRIC_COLUMNS",
    "PROTOCOLS",
    "LABEL_PROTOCOLS",
    "check_protocol",
    "Fold",
    "fold_family",
    "protocol_folds",
    "check_no_leakage",
    "physical_groups",
    "DetectorSpec",
    "EvaluationParams",
    "EvaluationResult",
    "evaluate",
    "evaluate_by_frame",
    "evaluate_within",
    "usable_protocols",
    "fold_extrapolation",
    "outside_range_note",
    "per_scenario_table",
    "metric_by",
]

PROTOCOLS = ("grouped_cv", "leave_one_wind_out", "leave_one_setting_out", "train_one_severity")
#: the protocols over a label of the caller's choice, written "<kind>:<label>" (module docstring)
LABEL_PROTOCOLS = ("leave_one_out", "forward")
_LABEL_PROTOCOL_RE = re.compile(r"(?P<kind>[a-z_]+):(?P<label>[A-Za-z_][A-Za-z0-9_.]*)(?:<=(?P<cut>.+))?")
#: the columns of :attr:`EvaluationResult.metrics`, in order
METRIC_COLUMNS = (
    "detector",
    "feature_set",
    "protocol",
    "fold",
    "metric",
    "value",
    "ci_low",
    "ci_high",
    "n_test_windows",
    "n_test_groups",
    "n_boot_valid",
    "reason",
)


class Fold(NamedTuple):
    """One split: row positions (into the frame) of training and test rows, and a name."""

    train: np.ndarray
    test: np.ndarray
    name: str


def fold_family(name: str) -> str:
    """The fold's family: "train_severity=10#2" -> "train_severity=10"."""
    return name.split("#", 1)[0]


def _labels_of(frame: pd.DataFrame, column: str, protocol: str) -> np.ndarray:
    if column not in frame.columns:
        raise ValueError(f"protocol {protocol!r} needs the column {column!r}")
    values = frame[column].to_numpy(dtype=object)
    missing = pd.isna(values) | (values.astype(str) == "")
    if missing.any():
        raise ValueError(f"protocol {protocol!r}: {int(missing.sum())} rows have no {column}")
    return values.astype(str)


def _severity_values(frame: pd.DataFrame, y: np.ndarray) -> np.ndarray:
    """Severity (float) of cracked rows, NaN for healthy rows."""
    out = np.full(len(frame), np.nan)
    for column in ("label.severity_percent", "label.scenario_severity_percent"):
        if column in frame.columns:
            values = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=float)
            take = (y == 1) & np.isnan(out) & np.isfinite(values) & (values > 0)
            out[take] = values[take]
    if np.isnan(out[y == 1]).any():
        raise ValueError("protocol 'train_one_severity': some cracked rows have no severity label")
    return out


def _leave_one_out(values: np.ndarray, groups: np.ndarray, prefix: str, levels: Sequence[str] = ()) -> list[Fold]:
    """One fold per value of ``values`` (in the order of ``levels``; default: sorted as text),
    testing on the rows of that value."""
    levels = list(levels) or sorted(set(values))
    if len(levels) < 2:
        raise ValueError(f"{prefix}: needs at least two distinct values, got {levels}")
    folds = []
    for level in levels:
        test = np.flatnonzero(values == level)
        train = np.flatnonzero(values != level)
        folds.append(Fold(train, test, f"{prefix}={level}"))
    return folds


def check_protocol(name: str) -> tuple[str, str | None, str | None]:
    """``name`` as (kind, label, cut): a name of :data:`PROTOCOLS` -> (name, None, None);
    "leave_one_out:<label>", "forward:<label>" -> (kind, label, None); "forward:<label><=<v>"
    -> ("forward", label, v). ValueError naming the accepted forms for anything else."""
    if name in PROTOCOLS:
        return name, None, None
    match = _LABEL_PROTOCOL_RE.fullmatch(name.strip()) if isinstance(name, str) else None
    if match is None or match["kind"] not in LABEL_PROTOCOLS or (match["cut"] and match["kind"] != "forward"):
        raise ValueError(
            f"unknown protocol {name!r}; expected one of {list(PROTOCOLS)}, 'leave_one_out:<label>', "
            "'forward:<label>' or 'forward:<label><=<value>' (a label without 'label.', e.g. 'forward:load_percent')"
        )
    cut = match["cut"].strip() if match["cut"] else None
    return match["kind"], match["label"].removeprefix("label."), cut


def _number_text(value: float) -> str:
    """The shortest text of a number that reads back as it: 10.0 -> "10", 0.1 -> "0.1"."""
    return f"{value:.15g}" if float(f"{value:.15g}") == value else repr(value)


def _ordered_levels(values: np.ndarray, protocol: str, label: str) -> tuple[np.ndarray, list[str], list]:
    """The value of every row as its level name, the level names in order, and their sort
    keys: numbers (named by :func:`_number_text`) when every value is a number
    (:func:`detect.groups.label_number`, as for ``--where`` and the condition columns), else
    the texts themselves (sorted as text)."""
    texts = sorted(set(values))
    numbers = {text: number for text in texts if (number := label_number(text)) is not None}
    if len(numbers) == len(texts):
        names = {text: _number_text(numbers[text]) for text in texts}
        keys = sorted({numbers[t] for t in texts})
        return np.array([names[v] for v in values], dtype=object), [_number_text(k) for k in keys], keys
    if protocol.startswith("forward") and numbers:
        shown = [t for t in texts if t in numbers][:3] + [t for t in texts if t not in numbers][:3]
        raise ValueError(
            f"protocol {protocol!r}: the values of {label} mix numbers and text ({', '.join(map(repr, shown))}); "
            "a forward split needs an ordered label"
        )
    return values.astype(object), texts, texts


def _one_value_per_group(levels: np.ndarray, groups: np.ndarray, protocol: str, label: str) -> None:
    """ValueError naming a physical group with rows at two values of the label: a split by
    the label would divide that recording."""
    per_group = pd.Series(levels).groupby(pd.Series(groups, dtype=object), sort=True).unique()
    mixed = per_group[per_group.map(len) > 1]
    if len(mixed):
        group, seen = mixed.index[0], sorted(map(str, mixed.iloc[0]))
        raise ValueError(
            f"protocol {protocol!r}: physical recording {group!r} has rows at {len(seen)} values of {label} "
            f"({', '.join(seen[:4])}); a split by {label} would divide it "
            f"({len(mixed)} such recording(s); the label must be constant within a physical recording)"
        )


def _label_protocol_folds(frame: pd.DataFrame, protocol: str, groups: np.ndarray) -> list[Fold]:
    """The folds of "leave_one_out:<label>" and "forward:<label>[<=<v>]" (module docstring)."""
    kind, label, cut = check_protocol(protocol)
    assert label is not None
    column = f"label.{label}"
    if column not in frame.columns:
        labels = sorted(str(c).removeprefix("label.") for c in frame.columns if str(c).startswith("label."))
        raise ValueError(f"protocol {protocol!r}: the table has no label {label!r}; its labels are {labels}")
    values, levels, keys = _ordered_levels(_labels_of(frame, column, protocol), protocol, label)
    if len(levels) < 2:
        raise ValueError(f"protocol {protocol!r}: needs at least two values of {label}, the table has only {levels}")
    _one_value_per_group(values, groups, protocol, label)
    if kind == "leave_one_out":
        return _leave_one_out(values, groups, f"test_{label}", levels)
    rank = pd.Index(levels).get_indexer(pd.Index(values))  # position of each row's value in the order
    if cut is None:
        cuts = [(j, levels[j]) for j in range(len(levels) - 1)]
    else:
        numeric = isinstance(keys[0], float)
        cut_key = label_number(cut) if numeric else cut
        if cut_key is None:
            raise ValueError(f"protocol {protocol!r}: the cut {cut!r} is not a number; {label} is numeric")
        below = sum(k <= cut_key for k in keys)  # keys are sorted: the values at or below the cut
        if below in (0, len(keys)):
            side = "at or below" if below == 0 else "above"
            raise ValueError(
                f"protocol {protocol!r}: no rows {side} {cut} (the values of {label} run from {levels[0]} to {levels[-1]})"
            )
        cuts = [(below - 1, _number_text(float(cut_key)) if numeric else cut)]
    return [Fold(np.flatnonzero(rank <= j), np.flatnonzero(rank > j), f"train_{label}<={name}") for j, name in cuts]


def protocol_folds(
    frame: pd.DataFrame,
    protocol: str,
    *,
    y=None,
    groups=None,
    n_splits: int = 5,
    n_healthy_splits: int = 2,
    seed: int = 0,
) -> list[Fold]:
    """The folds of one protocol (module docstring) over the rows of ``frame``.

    y (n,): 1 = cracked (default :func:`detect.groups.cracked_labels`); groups (n,):
    physical groups (default :func:`physical_groups`). Every fold is checked with
    :func:`check_no_leakage`. Raises ValueError when the labels a protocol needs are
    missing or there are too few groups.
    """
    y = cracked_labels(frame) if y is None else np.asarray(y).astype(int)
    groups = physical_groups(frame) if groups is None else np.asarray(groups, dtype=object)
    n = len(frame)
    if y.shape != (n,) or groups.shape != (n,):
        raise ValueError(f"y and groups must have shape ({n},)")
    if protocol == "grouped_cv":
        per_class = [np.unique(groups[y == c]).size for c in (0, 1)]
        k = min(int(n_splits), *per_class)
        if k < 2:
            raise ValueError(
                f"grouped_cv: needs >= 2 physical groups of each class, got {per_class} (healthy, cracked)"
            )
        splitter = StratifiedGroupKFold(n_splits=k, shuffle=True, random_state=seed)
        folds = [
            Fold(np.sort(tr), np.sort(te), f"grouped_cv#{i}")
            for i, (tr, te) in enumerate(splitter.split(np.zeros(n), y, groups), 1)
        ]
    elif protocol == "leave_one_wind_out":
        folds = _leave_one_out(_labels_of(frame, "label.wind", protocol), groups, "test_wind")
    elif protocol == "leave_one_setting_out":
        folds = _leave_one_out(_labels_of(frame, "label.internal_setting", protocol), groups, "test_setting")
    elif protocol == "train_one_severity":
        folds = _train_one_severity(frame, y, groups, int(n_healthy_splits), seed)
    else:
        folds = _label_protocol_folds(frame, protocol, groups)
    for fold in folds:
        check_no_leakage(groups[fold.train], groups[fold.test])
    return folds


def _train_one_severity(frame, y, groups, n_healthy_splits: int, seed: int) -> list[Fold]:
    severity = _severity_values(frame, y)
    units = twin_groups(frame)
    if any(u is None for u in units):
        raise ValueError("protocol 'train_one_severity' needs internal_setting, wind and realisation labels")
    wind = _labels_of(frame, "label.wind", "train_one_severity")
    healthy_units = sorted(set(units[y == 0]))
    k = min(n_healthy_splits, len(healthy_units))
    if k < 2:
        raise ValueError(f"train_one_severity: needs >= 2 healthy physical recordings, got {len(healthy_units)}")
    # deal units into k parts, within each wind after a seeded shuffle
    rng = np.random.default_rng(seed)
    wind_of = {u: wind[np.flatnonzero(units == u)[0]] for u in healthy_units}
    part, position = {}, 0
    for w in sorted(set(wind_of.values())):
        members = [u for u in healthy_units if wind_of[u] == w]
        for u in (members[i] for i in rng.permutation(len(members))):
            part[u] = position % k
            position += 1
    unit_part = np.array([part.get(u, -1) for u in units])
    severities = sorted(set(severity[y == 1]))
    if len(severities) < 2:
        raise ValueError(f"train_one_severity: needs >= 2 severities, got {severities}")
    folds = []
    for s in severities:
        for p in range(k):
            test = np.flatnonzero((unit_part == p) & ((y == 0) | ((y == 1) & (severity != s))))
            train = np.flatnonzero(((y == 0) & (unit_part != p) & (unit_part >= 0)) | ((y == 1) & (severity == s)))
            train = train[~np.isin(groups[train], groups[test])]
            folds.append(Fold(train, test, f"train_severity={s:g}#{p + 1}"))
    return folds


# --------------------------------------------------------------------------- evaluate


@dataclass(frozen=True)
class DetectorSpec:
    """A detector by registry name with parameters, the condition columns it normalises
    for (:class:`detect.conditions.ConditionAwareDetector`; e.g. ``("label.load_percent",)``:
    :func:`evaluate` then appends those columns, parsed as numbers, to each fold's X), and
    the label it is reported under (default: the name, with the parameters when there are
    any and ``@`` the conditions without their ``label.`` prefix)."""

    name: str
    params: tuple[tuple[str, object], ...] = ()
    label: str | None = None
    conditions: tuple[str, ...] = ()

    @classmethod
    def of(cls, name: str, label: str | None = None, conditions: Sequence[str] = (), **params) -> DetectorSpec:
        return cls(name, tuple(sorted(params.items())), label, tuple(conditions))

    @property
    def key(self) -> str:
        if self.label:
            return self.label
        key = self.name
        if self.params:
            key += "(" + ",".join(f"{k}={v}" for k, v in self.params) + ")"
        if self.conditions:
            key += "@" + ",".join(c.removeprefix("label.") for c in self.conditions)
        return key

    def build(self):
        params: dict[str, Any] = dict(self.params)
        return make_detector(self.name, conditions=self.conditions, **params)


@dataclass(frozen=True)
class EvaluationParams:
    """n_boot, seed, ci_level, far_levels: see :class:`detect.metrics.BootstrapParams`;
    seed also shuffles grouped_cv and the healthy parts of train_one_severity. n_splits:
    grouped_cv folds; n_healthy_splits: healthy parts of train_one_severity; grouping:
    "recording" or "inputs" (:func:`physical_groups`); n_jobs: processes for the (feature
    set, detector, protocol) tasks (1: in-process; None or -1: one per core; the results
    do not depend on it); blas_threads: native threads (BLAS, OpenMP) of each task (None:
    no limit)."""

    n_boot: int = 1000
    seed: int = 0
    ci_level: float = 0.95
    far_levels: tuple[float, ...] = (0.01, 0.05)
    n_splits: int = 5
    n_healthy_splits: int = 2
    grouping: str = "recording"
    n_jobs: int | None = 1
    blas_threads: int | None = 1

    def folds(self, frame: pd.DataFrame, protocol: str, y, groups) -> list[Fold]:
        """:func:`protocol_folds` of ``frame`` with these parameters' splits and seed."""
        return protocol_folds(
            frame,
            protocol,
            y=y,
            groups=groups,
            n_splits=self.n_splits,
            n_healthy_splits=self.n_healthy_splits,
            seed=self.seed,
        )

    def bootstrap(self, protocol: str, family: str) -> BootstrapParams:
        seed = int(
            np.random.SeedSequence([self.seed, zlib.crc32(f"{protocol}/{family}".encode())]).generate_state(1)[0]
        )
        return BootstrapParams(n_boot=self.n_boot, seed=seed, ci_level=self.ci_level, far_levels=self.far_levels)


@dataclass(frozen=True)
class EvaluationResult:
    """Output of :func:`evaluate`.

    metrics: tidy rows (detector, feature_set, protocol, fold, metric, value, ci_low,
    ci_high, n_test_windows, n_test_groups, n_boot_valid, reason); fold "all" pools the
    protocol's folds, and for protocols with several fold families each family has its own
    rows too (e.g. "test_wind=turbulent"). n_test_windows counts scored (window, fold) rows.
    scores: pooled out-of-fold rows (detector, feature_set, protocol, fold, row [position
    in the frame], index [frame index label], recording_id, group, y, score, decision
    [score - fold threshold], verdict, calibration [the novelty threshold's calibration
    actually used: "cross_fit" or "cross_fit_folds", or "in_sample" when the fold had too few healthy groups;
    "" for supervised detectors], and the frame's label.* columns).
    per_scenario: :func:`per_scenario_table` of ``scores``.
    folds: one row per (protocol, fold) with train/test sizes and classes.
    failures: (detector, feature_set, protocol, fold, reason) of fits that raised.
    condition_scores: optional; rows like ``scores`` from detectors trained and tested
    within each operating condition (:func:`evaluate_within`), for the detectability map.
    """

    metrics: pd.DataFrame
    scores: pd.DataFrame
    per_scenario: pd.DataFrame
    folds: pd.DataFrame
    failures: pd.DataFrame
    params: EvaluationParams = field(default_factory=EvaluationParams)
    condition_scores: pd.DataFrame | None = None

    def by_recording(self, majority: float = 0.5) -> pd.DataFrame:
        """Scores aggregated per (detector, feature_set, protocol, fold family, recording):
        see :func:`detect.detectors.aggregate_by_recording` (mean/max decision, flagged
        fraction, majority and any verdicts)."""
        s = self.scores.assign(family=self.scores["fold"].map(fold_family))
        keys = ["detector", "feature_set", "protocol", "family", "recording_id"]
        out = s.groupby(keys, sort=False).agg(
            group=("group", "first"),
            y=("y", "first"),
            n_windows=("decision", "size"),
            mean_decision=("decision", "mean"),
            max_decision=("decision", "max"),
            flagged_fraction=("verdict", "mean"),
        )
        out["verdict_majority"] = (out["flagged_fraction"] > majority).astype(int)
        out["verdict_any"] = (out["flagged_fraction"] > 0).astype(int)
        return out.reset_index()


def _spec(item) -> DetectorSpec:
    if isinstance(item, DetectorSpec):
        return item
    if isinstance(item, str):
        return DetectorSpec(item)
    raise TypeError(f"detectors must be names or DetectorSpec, got {item!r}")


def _limit_threads(blas_threads: int | None):
    """Limit the native thread pools (BLAS, OpenMP) of this process to ``blas_threads``
    (None: no limit); returns the threadpoolctl limiter (or None)."""
    if blas_threads is None:
        return None
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=int(blas_threads))


def _healthy_rows_suffice(detector) -> bool:
    """Whether the fit of ``detector`` is a deterministic function of its healthy training
    rows alone (a novelty detector with a fixed or no random_state): two folds with the
    same healthy training rows then get the same model, which is fitted once (under
    train_one_severity the healthy training rows of a part are the same for every
    severity)."""
    if detector.kind != "novelty":
        return False
    inner = getattr(detector, "detector", detector)  # a ConditionAwareDetector: its wrapped detector
    random_state = inner.get_params().get("random_state", 0)
    return isinstance(random_state, (int, np.integer)) and not isinstance(random_state, bool)


def _run_task(
    X: pd.DataFrame,
    y,
    groups,
    folds: list[Fold],
    spec: DetectorSpec,
    feature_set: str,
    protocol: str,
    params: EvaluationParams,
    scenarios: _Scenarios | None,
):
    """Fit/score one (feature set, detector) on every fold of one protocol: (score parts,
    (metric table, its keys) parts, failures, per-scenario rows)."""
    score_parts, metric_parts, failures, scenario_rows = [], [], [], []
    pooled = []
    fitted: dict[bytes, Any] = {}  # healthy training rows -> detector, when those determine the fit
    for fold in folds:
        try:
            detector = spec.build()
            healthy = fold.train[y[fold.train] == 0].tobytes() if _healthy_rows_suffice(detector) else None
            if healthy is not None and healthy in fitted:
                detector = fitted[healthy]
            else:
                detector.fit(X.iloc[fold.train], y[fold.train], groups=groups[fold.train])
                if healthy is not None:
                    fitted[healthy] = detector
            score = detector.score_samples(X.iloc[fold.test])
            threshold = float(detector.threshold_)
            calibration = getattr(detector, "calibration_used_", "")
        except (ValueError, np.linalg.LinAlgError) as error:
            failures.append((spec.key, feature_set, protocol, fold.name, str(error)))
            continue
        if not np.all(np.isfinite(score)):
            failures.append((spec.key, feature_set, protocol, fold.name, "non-finite scores"))
            continue
        decision = score - threshold
        pooled.append((fold.name, fold.test, score, decision, (decision > 0).astype(int), calibration))
    head = {"detector": spec.key, "feature_set": feature_set, "protocol": protocol}
    families = list(dict.fromkeys(fold_family(f.name) for f in folds))
    wanted = ["all"] + (families if len(families) > 1 else [])
    if pooled:
        names = np.concatenate([np.full(p[1].size, p[0], dtype=object) for p in pooled])
        rows = np.concatenate([p[1] for p in pooled])
        score = np.concatenate([p[2] for p in pooled])
        decision = np.concatenate([p[3] for p in pooled])
        verdict = np.concatenate([p[4] for p in pooled])
        calibration = np.concatenate([np.full(p[1].size, p[5], dtype=object) for p in pooled])
        score_parts.append(
            pd.DataFrame(
                {
                    **head,
                    "fold": names,
                    "row": rows,
                    "score": score,
                    "decision": decision,
                    "verdict": verdict,
                    "calibration": calibration,
                }
            )
        )
        family_of = np.array([fold_family(n) for n in names], dtype=object)
        if scenarios is not None:
            key = (spec.key, feature_set, protocol)
            scenario_rows = _scenario_rows(scenarios, key, rows, y[rows], decision, verdict, names)
    for family in wanted:
        mask = None if not pooled else (np.ones(rows.size, dtype=bool) if family == "all" else family_of == family)
        if mask is None or not mask.any():
            failed = {f[4] for f in failures if f[2] == protocol and (family == "all" or fold_family(f[3]) == family)}
            table = metric_table([], np.array([]), np.array([]), [], params.bootstrap(protocol, family))
            table["reason"] = "no fold could be fitted: " + ("; ".join(sorted(failed))[:300] or "no folds")
        else:
            table = metric_table(
                y[rows[mask]],
                decision[mask],
                verdict[mask],
                groups[rows[mask]],
                params.bootstrap(protocol, family),
                blocks=names[mask],
            )
        metric_parts.append((table, {**head, "fold": family}))
    return score_parts, metric_parts, failures, scenario_rows


def _run_tasks(tasks: list[tuple], params: EvaluationParams) -> list:
    """``_run_task(*task)`` for every task, in task order: in-process when ``n_jobs`` is
    1, else in a pool of ``n_jobs`` processes (None or -1: one per core). Each task is a
    pure function of its arguments, so the results depend neither on the number of
    workers nor on which finishes first.

    The pool forks (0.02 s to start its workers, against 1-1.5 s for workers that import
    the library again) on Linux when that is safe: the workers limit their native thread
    pools to one thread (``blas_threads=1``, the default; a forked child must not use an
    OpenMP thread pool its parent started, and with one thread it does not), and this
    process runs no other Python thread (one could hold a lock the child then waits
    for). Otherwise the workers start from a fork server, or as the platform does."""
    n_jobs = params.n_jobs
    if n_jobs is not None and int(n_jobs) < 1 and int(n_jobs) != -1:
        raise ValueError(f"n_jobs must be >= 1, -1 or None (one process per core), got {n_jobs!r}")
    workers = None if n_jobs is None or int(n_jobs) == -1 else int(n_jobs)
    if workers == 1 or len(tasks) < 2:
        limiter = _limit_threads(params.blas_threads)
        try:
            return [_run_task(*task) for task in tasks]
        finally:
            if limiter is not None:
                limiter.restore_original_limits()
    import multiprocessing
    import sys
    import threading
    from concurrent.futures import ProcessPoolExecutor

    context = None
    if sys.platform.startswith("linux"):
        safe = params.blas_threads == 1 and threading.active_count() == 1
        context = multiprocessing.get_context("fork" if safe else "forkserver")
    # the workers are this call's own processes: each limits its thread pools once
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=_limit_threads, initargs=(params.blas_threads,)
    ) as pool:
        return list(pool.map(_run_task, *zip(*tasks, strict=True)))


def evaluate(
    frame: pd.DataFrame,
    detectors: Sequence[str | DetectorSpec],
    feature_sets: Sequence[str],
    protocols: Sequence[str] = PROTOCOLS,
    n_boot: int | None = None,
    seed: int | None = None,
    *,
    y=None,
    params: EvaluationParams | None = None,
) -> EvaluationResult:
    """Evaluate every (detector, feature set, protocol) on a features table.

    frame: features table, one row per window (n rows). detectors: registry names
    (:data:`detect.detectors.DETECTORS`) or :class:`DetectorSpec`. feature_sets: names
    accepted by :func:`detect.features.resolve_feature_set` ("wavelet", "tsa", "all",
    "wavelet+tsa", ...). protocols: subset of :data:`PROTOCOLS`. y: window labels (n,),
    1 = cracked (default from ``label.cracked`` / ``label.health``). n_boot, seed override
    ``params``. A fit that raises ValueError (e.g. a supervised detector without cracked
    training rows) is recorded in ``failures`` and its fold left out; a protocol with no
    fitted fold gets NaN metrics with the reason. See the module docstring for pooling,
    twins and intervals; returns an :class:`EvaluationResult`.

    Each (feature set, detector, protocol) is one task (``params.n_jobs`` processes run
    them; the tables do not depend on how many): every fold is fitted once and its
    scores serve all the metric tables of the protocol (the pooled one and each fold
    family's) and its per-scenario rows; a novelty detector is fitted once per distinct
    set of healthy training rows (train_one_severity's severities share theirs), as it
    ignores the cracked ones.
    """
    params = params or EvaluationParams()
    if n_boot is not None:
        params = replace(params, n_boot=int(n_boot))
    if seed is not None:
        params = replace(params, seed=int(seed))
    original_index = frame.index.to_numpy()
    frame = frame.reset_index(drop=True)
    yv = cracked_labels(frame) if y is None else np.asarray(y)
    if yv.shape != (len(frame),) or not np.all(np.isin(yv, (0, 1))):
        raise ValueError(f"y must be 0/1 with shape ({len(frame)},)")
    yv = yv.astype(int)
    groups = physical_groups(frame, level=params.grouping)
    folds = {p: params.folds(frame, p, yv, groups) for p in dict.fromkeys(protocols)}
    specs = [_spec(d) for d in detectors]
    if len({s.key for s in specs}) != len(specs):
        raise ValueError("detector labels must be unique (give DetectorSpec labels)")
    matrices = {}
    for fs in dict.fromkeys(feature_sets):
        columns = resolve_feature_set(frame, fs)
        if columns:
            matrices[fs] = pd.DataFrame(select(frame, columns), columns=columns)
    # condition columns (label strings parsed as numbers) appended to X for the specs that use them
    condition_frames = {
        spec.conditions: pd.DataFrame(condition_values(frame, spec.conditions), columns=list(spec.conditions))
        for spec in specs
        if spec.conditions
    }

    def design(fs: str, spec: DetectorSpec) -> pd.DataFrame:
        if not spec.conditions:
            return matrices[fs]
        return pd.concat([matrices[fs], condition_frames[spec.conditions]], axis=1)

    tasks = [(fs, spec) for fs in dict.fromkeys(feature_sets) for spec in specs]
    scenarios = _scenarios(frame)
    outputs = _run_tasks(
        [
            (design(fs, spec), yv, groups, fold_list, spec, fs, protocol, params, scenarios)
            for fs, spec in tasks
            if fs in matrices
            for protocol, fold_list in folds.items()
        ],
        params,
    )
    score_parts = [part for out in outputs for part in out[0]]
    metric_parts = [part for out in outputs for part in out[1]]
    failures = [f for out in outputs for f in out[2]]
    for fs, spec in tasks:
        if fs not in matrices:
            for protocol in folds:
                table = metric_table([], np.array([]), np.array([]), [], params.bootstrap(protocol, "all"))
                table["reason"] = f"feature set {fs!r} has no columns in this table"
                head = {"detector": spec.key, "feature_set": fs, "protocol": protocol, "fold": "all"}
                metric_parts.append((table, head))
    metrics = _metrics_table(metric_parts)
    scores = _scores_table(frame, original_index, score_parts, yv, groups)
    fold_rows = []
    for protocol, fold_list in folds.items():
        for fold in fold_list:
            fold_rows.append(
                {
                    "protocol": protocol,
                    "fold": fold.name,
                    "n_train": fold.train.size,
                    "n_test": fold.test.size,
                    "n_train_cracked": int(yv[fold.train].sum()),
                    "n_test_cracked": int(yv[fold.test].sum()),
                    "n_train_groups": np.unique(groups[fold.train]).size,
                    "n_test_groups": np.unique(groups[fold.test]).size,
                }
            )
    return EvaluationResult(
        metrics=metrics,
        scores=scores,
        per_scenario=(
            pd.DataFrame([r for out in outputs for r in out[3]], columns=list(PER_SCENARIO_COLUMNS))
            if scenarios is not None and len(scores)
            else pd.DataFrame(columns=list(PER_SCENARIO_COLUMNS))
        ),
        folds=pd.DataFrame(fold_rows),
        failures=pd.DataFrame(failures, columns=["detector", "feature_set", "protocol", "fold", "reason"]),
        params=params,
    )


def _metrics_table(parts: list[tuple[pd.DataFrame, dict[str, str]]]) -> pd.DataFrame:
    """The metric tables of the tasks, stacked, with the (detector, feature_set, protocol,
    fold) of each; columns :data:`METRIC_COLUMNS`."""
    if not parts:
        return pd.DataFrame(columns=list(METRIC_COLUMNS))
    metrics = pd.concat([table for table, _ in parts], ignore_index=True)
    lengths = [len(table) for table, _ in parts]
    for column in ("fold", "detector", "feature_set", "protocol"):
        metrics[column] = np.repeat(np.array([head[column] for _, head in parts], dtype=object), lengths)
    return metrics[list(METRIC_COLUMNS)]


def _scores_table(frame, original_index, parts, y, groups) -> pd.DataFrame:
    head = [
        "detector",
        "feature_set",
        "protocol",
        "fold",
        "row",
        "index",
        "recording_id",
        "group",
        "y",
        "score",
        "decision",
        "verdict",
        "calibration",
    ]
    labels = [c for c in frame.columns if isinstance(c, str) and c.startswith("label.")]
    if not parts:
        return pd.DataFrame(columns=head + labels)
    scores = pd.concat(parts, ignore_index=True)
    rows = scores["row"].to_numpy()
    scores["index"] = original_index[rows]
    ids = frame["recording_id"].to_numpy(dtype=object) if "recording_id" in frame.columns else np.full(len(frame), None)
    scores["recording_id"] = ids[rows]
    scores["group"] = groups[rows]
    scores["y"] = y[rows]
    for c in labels:
        scores[c] = frame[c].to_numpy(dtype=object)[rows]
    return scores[head + labels]


# --------------------------------------------------------------------------- tables


#: the columns of :func:`per_scenario_table`
PER_SCENARIO_COLUMNS = (
    "detector",
    "feature_set",
    "protocol",
    "internal_setting",
    "severity_percent",
    "wind",
    "scenario",
    "n_cracked_windows",
    "n_healthy_windows",
    "n_cracked_recordings",
    "detection_rate",
    "false_alarm_rate",
    "auc",
    "same_fold",
    "healthy_source",
    "twin_group",
    "twin_shared_by",
)


@dataclass(frozen=True)
class _Scenarios:
    """What :func:`per_scenario_table` needs of the frame, per frame row: the scenario
    label and its code, the code of the (setting, severity, wind) scenario of cracked rows
    (-1 for healthy rows) with its values and sort rank, the twin group's code and values,
    the recording's code, and how many severities share each twin group."""

    scenario: np.ndarray
    label_codes: np.ndarray
    scen_codes: np.ndarray
    scen_values: list
    scen_rank: np.ndarray
    twin_codes: np.ndarray
    twin_values: list
    rec_codes: np.ndarray
    shared: dict


def _scenarios(frame: pd.DataFrame) -> _Scenarios | None:
    """The scenario labels of ``frame`` (index reset), or None when it lacks them."""
    if any(c not in frame.columns for c in ("label.internal_setting", "label.wind")):
        return None
    try:
        twins = twin_groups(frame)
    except ValueError:
        return None
    if "label.cracked" not in frame.columns and "label.health" not in frame.columns:
        return None
    y_all = cracked_labels(frame)
    try:
        severity = _severity_values(frame, y_all)
    except ValueError:
        return None
    scenario = (
        frame["label.scenario"].astype(str).to_numpy() if "label.scenario" in frame.columns else np.full(len(frame), "")
    )
    setting = frame["label.internal_setting"].astype(str).to_numpy()
    wind = frame["label.wind"].astype(str).to_numpy()
    shared = pd.Series(severity[y_all == 1]).groupby(twins[y_all == 1]).nunique().to_dict()
    scen_codes, scen_values = pd.factorize(pd.MultiIndex.from_arrays([setting, severity, wind]))
    scen_order = sorted(
        range(len(scen_values)), key=lambda i: (scen_values[i][0], scen_values[i][1], scen_values[i][2])
    )
    scen_rank = np.empty(len(scen_values), dtype=int)
    scen_rank[scen_order] = np.arange(len(scen_values))
    twin_codes, twin_values = pd.factorize(pd.Series(twins, dtype=object))
    ids = frame["recording_id"].to_numpy(dtype=object) if "recording_id" in frame.columns else np.full(len(frame), None)
    return _Scenarios(
        scenario=scenario,
        label_codes=pd.factorize(pd.Series(scenario))[0],
        scen_codes=np.where(y_all == 1, scen_codes, -1),
        scen_values=list(scen_values),
        scen_rank=scen_rank,
        twin_codes=np.asarray(twin_codes),
        twin_values=list(twin_values),
        rec_codes=pd.factorize(pd.Series(ids, dtype=object))[0],
        shared=shared,
    )


def _scenario_rows(sc: _Scenarios, key: tuple, rows, y, decision, verdict, folds) -> list[dict]:
    """The :func:`per_scenario_table` rows of one (detector, feature_set, protocol) ``key``
    from its out-of-fold rows: frame positions ``rows``, labels, decision values, verdicts
    and fold names (aligned)."""
    detector, feature_set, protocol = key
    fold_codes = pd.factorize(pd.Series(folds, dtype=object))[0]
    scen_codes = sc.scen_codes[rows]
    label_codes = sc.label_codes[rows]
    twin_codes = sc.twin_codes[rows]
    rec_codes = sc.rec_codes[rows]
    healthy = np.flatnonzero(y == 0)
    cracked = np.flatnonzero(y == 1)
    present = np.unique(scen_codes[cracked])
    out = []
    for c in sorted(present[present >= 0], key=lambda i: sc.scen_rank[i]):
        cb = cracked[scen_codes[cracked] == c]
        own = healthy[np.isin(label_codes[healthy], label_codes[cb])]
        source = "own"
        if own.size == 0:
            own = healthy[np.isin(twin_codes[healthy], twin_codes[cb])]
            source = "twin_group"
        hb = own[np.isin(fold_codes[own], fold_codes[cb])]
        same_fold = hb.size > 0
        if not same_fold:
            hb = own  # the twin was tested by other fold models (grouped_cv)
        auc = math.nan
        if hb.size:
            auc = roc_auc(
                np.concatenate([np.ones(cb.size, dtype=int), np.zeros(hb.size, dtype=int)]),
                np.concatenate([decision[cb], decision[hb]]),
                blocks=np.concatenate([fold_codes[cb], fold_codes[hb]]) if same_fold else None,
            )
        twin = sorted({sc.twin_values[i] for i in np.unique(twin_codes[cb]) if i >= 0})
        st, sev, w = sc.scen_values[c]
        out.append(
            {
                "detector": detector,
                "feature_set": feature_set,
                "protocol": protocol,
                "internal_setting": st,
                "severity_percent": float(sev),
                "wind": w,
                "scenario": ",".join(sorted({sc.scenario[r] for r in rows[cb]})),
                "n_cracked_windows": int(cb.size),
                "n_healthy_windows": int(hb.size),
                "n_cracked_recordings": int(np.unique(rec_codes[cb]).size),
                "detection_rate": float(verdict[cb].mean()),
                "false_alarm_rate": float(verdict[hb].mean()) if hb.size else math.nan,
                "auc": auc,
                "same_fold": bool(same_fold),
                "healthy_source": source if hb.size else "none",
                "twin_group": ",".join(twin),
                "twin_shared_by": int(max((sc.shared.get(t, 1) for t in twin), default=1)),
            }
        )
    return out


def per_scenario_table(scores: pd.DataFrame, frame: pd.DataFrame) -> pd.DataFrame:
    """Per (detector, feature_set, protocol) and scenario (internal_setting x severity x
    wind; realisations pooled): the cracked recording(s) against the healthy twin.

    For each scenario the cracked windows' out-of-fold rows are compared with the rows of
    its own healthy recording (``label.scenario`` equal -- one copy, not the three
    identical twins; else, e.g. after :func:`detect.groups.deduplicate_twins`, the rows of
    the twin physical group): those tested in the same folds as the cracked rows when
    there are any (leave-one-wind/setting-out, train_one_severity), else every out-of-fold
    row of the twin (grouped_cv, which splits over physical recordings, usually tests the
    twin in another fold). Columns: detector, feature_set, protocol, internal_setting,
    severity_percent, wind, scenario, n_cracked_windows, n_healthy_windows,
    n_cracked_recordings, detection_rate (fraction of cracked rows flagged),
    false_alarm_rate (fraction of the twin's rows flagged), auc (cracked vs twin: pairs
    within a fold when same_fold, else on the pooled decision values; NaN without twin
    rows), same_fold, healthy_source ("own" / "twin_group"), twin_group, twin_shared_by
    (how many scenarios share that healthy physical recording, e.g. 3 -- their healthy
    halves are not independent). Empty without scenario labels.
    """
    sc = None if scores.empty else _scenarios(frame.reset_index(drop=True))
    if sc is None:
        return pd.DataFrame(columns=list(PER_SCENARIO_COLUMNS))
    rows = scores["row"].to_numpy()
    y = scores["y"].to_numpy().astype(int)
    decision = scores["decision"].to_numpy(dtype=float)
    verdict = scores["verdict"].to_numpy().astype(int)
    folds = scores["fold"].to_numpy(dtype=object)
    key_codes, key_values = pd.factorize(
        pd.MultiIndex.from_arrays([scores["detector"], scores["feature_set"], scores["protocol"]])
    )
    order = np.argsort(key_codes, kind="stable")
    bounds = np.flatnonzero(np.r_[True, np.diff(key_codes[order]) != 0, True])
    out = []
    for b in range(bounds.size - 1):
        idx = order[bounds[b] : bounds[b + 1]]
        key = key_values[key_codes[idx[0]]]
        out += _scenario_rows(sc, key, rows[idx], y[idx], decision[idx], verdict[idx], folds[idx])
    return pd.DataFrame(out, columns=list(PER_SCENARIO_COLUMNS))


def _sort_key(value):
    """Numbers (as :func:`detect.groups.label_number` reads them) ascending, then text."""
    number = value if isinstance(value, int | float) and math.isfinite(value) else label_number(str(value))
    return (1, 0.0, str(value)) if number is None else (0, float(number), "")


def metric_by(
    scores: pd.DataFrame,
    column: str,
    *,
    frame: pd.DataFrame | None = None,
    negatives: str = "auto",
    by: Sequence[str] = ("detector", "feature_set", "protocol"),
    params: BootstrapParams = BootstrapParams(),
) -> pd.DataFrame:
    """Metrics per value ("level") of ``column``, e.g. crack severity or sensor SNR.

    scores: pooled out-of-fold rows (``EvaluationResult.scores``: needs y, decision,
    verdict, group); the column is taken from ``scores`` or, when absent there, from
    ``frame`` (by the ``row`` positions). For every level taken by cracked rows, the
    cracked rows at that level are scored against healthy rows: ``negatives="matched"``
    those at the same level (e.g. ``label.scenario_severity_percent``: the healthy twins;
    ``label.snr_db``: the same SNR), ``"all"`` every healthy row (e.g.
    ``label.severity_percent``, which is 0 for every healthy row), ``"auto"`` matched when
    there are healthy rows at that level, else all. Levels taken only by healthy rows are
    not reported. Returns tidy rows: by..., column, level, negatives (the rule used),
    metric, value, ci_low, ci_high, n_test_windows, n_test_groups, n_boot_valid, reason.
    """
    if negatives not in ("auto", "matched", "all"):
        raise ValueError(f"negatives must be 'auto', 'matched' or 'all', got {negatives!r}")
    scores = scores.reset_index(drop=True)
    if column not in scores.columns:
        if frame is None or column not in frame.columns:
            raise ValueError(f"column {column!r} is neither in scores nor in frame")
        scores = scores.assign(**{column: frame[column].to_numpy(dtype=object)[scores["row"].to_numpy()]})
    values = scores[column].to_numpy(dtype=object)
    known = ~pd.isna(scores[column]).to_numpy()
    level_keys = [_sort_key(v) if k else None for v, k in zip(values, known, strict=True)]
    key_codes, key_uniques = pd.factorize(pd.Series(level_keys, dtype=object))
    y = scores["y"].to_numpy().astype(int)
    decision = scores["decision"].to_numpy(dtype=float)
    verdict = scores["verdict"].to_numpy().astype(int)
    group = scores["group"].to_numpy(dtype=object)
    fold = scores["fold"].to_numpy(dtype=object) if "fold" in scores.columns else None
    parts = []
    for group_key, block in scores.groupby(list(by), sort=False):
        # one value per column of `by`, of whatever type the column holds
        keys: tuple[Any, ...] = group_key if isinstance(group_key, tuple) else (group_key,)
        idx = scores.index.get_indexer(block.index)
        codes = key_codes[idx]
        pos_codes = sorted({c for c in codes[(y[idx] == 1) & (codes >= 0)]}, key=lambda c: key_uniques[c])
        neg_idx = idx[y[idx] == 0]
        for code in pos_codes:
            pos = idx[(codes == code) & (y[idx] == 1)]
            matched = idx[(codes == code) & (y[idx] == 0)]
            rule = negatives if negatives != "auto" else ("matched" if matched.size else "all")
            take = np.concatenate([pos, matched if rule == "matched" else neg_idx])
            table = metric_table(
                y[take], decision[take], verdict[take], group[take], params, blocks=None if fold is None else fold[take]
            )
            table.insert(0, "negatives", rule)
            table.insert(0, "level", values[pos[0]])
            table.insert(0, "column", column)
            for name, value in reversed(list(zip(by, keys, strict=True))):
                table.insert(0, name, value)
            parts.append(table)
    if not parts:
        return pd.DataFrame(columns=[*by, "column", "level", "negatives", "metric", "value", "ci_low", "ci_high"])
    return pd.concat(parts, ignore_index=True)


def usable_protocols(
    frame: pd.DataFrame, protocols: Sequence[str], y, groups, params: EvaluationParams = EvaluationParams()
) -> tuple[list[str], list[dict]]:
    """The protocols whose folds the table supports, and a failures row (detector and
    feature set "*", the reason) for each one it does not (e.g. leave_one_wind_out on one
    wind)."""
    usable, skipped = [], []
    for protocol in protocols:
        try:
            params.folds(frame, protocol, y, groups)
        except ValueError as error:
            skipped.append(
                {"detector": "*", "feature_set": "*", "protocol": protocol, "fold": "*", "reason": str(error)}
            )
        else:
            usable.append(protocol)
    return usable, skipped


def _range_text(low: float, high: float) -> str:
    return f"{low:g}" if low == high else f"{low:g}-{high:g}"


def outside_range_note(name: str, values, low: float, high: float) -> str:
    """How ``values`` of the condition ``name`` leave the trained range [low, high]: "" when
    none does, else e.g. "load_percent 40 above the trained 0-20" (the span of the values
    above, "30-40", when they differ; "... below ..." likewise, both joined by "; ").

    Examples
    --------
    >>> outside_range_note("load_percent", [30.0, 40.0, 10.0], 0.0, 20.0)
    'load_percent 30-40 above the trained 0-20'
    >>> outside_range_note("load_percent", [10.0], 0.0, 20.0)
    ''
    """
    values = np.asarray(values, dtype=float)
    parts = []
    for side, outside in (("above", values[values > high]), ("below", values[values < low])):
        if outside.size:
            parts.append(
                f"{name} {_range_text(outside.min(), outside.max())} {side} the trained {_range_text(low, high)}"
            )
    return "; ".join(parts)


def fold_extrapolation(conditions: np.ndarray, names: Sequence[str], y, folds: Sequence[Fold]) -> list[tuple[int, str]]:
    """Per fold, how many test rows lie outside the range of a condition over the fold's
    *healthy* training rows (the range a condition-aware detector is trained on,
    :attr:`detect.conditions.ConditionAwareDetector.condition_range_`), and the
    :func:`outside_range_note` of each such condition joined by "; " ((0, "") for a fold
    without healthy training rows). conditions: (n, q) numbers of the frame's rows;
    names: the q condition names."""
    values = np.asarray(conditions, dtype=float).reshape(len(y), -1)
    y = np.asarray(y).astype(int)
    out = []
    for fold in folds:
        healthy = fold.train[y[fold.train] == 0]
        if not healthy.size or not fold.test.size:
            out.append((0, ""))
            continue
        low, high = values[healthy].min(axis=0), values[healthy].max(axis=0)
        test = values[fold.test]
        n_outside = int(np.any((test < low) | (test > high), axis=1).sum())
        notes = [outside_range_note(name, test[:, m], low[m], high[m]) for m, name in enumerate(names)]
        out.append((n_outside, "; ".join(n for n in notes if n)))
    return out


def evaluate_within(
    frame: pd.DataFrame, conditions: Sequence[str], *, y=None, **kwargs
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """:func:`evaluate` separately on the rows of each combination of the ``conditions``
    columns (e.g. ``["label.quality", "label.snr_db"]``): detectors trained and tested
    within one operating condition, as a fleet of one gear quality and one sensor set-up
    would be. Returns (scores, failures): the pooled out-of-fold rows of every condition
    (``row`` is the position in ``frame``; the condition columns are among the label
    columns) and the failures, with a protocol a condition's rows cannot support (one wind
    only, say) listed there with the reason. kwargs go to :func:`evaluate`."""
    missing = [c for c in conditions if c not in frame.columns]
    if missing:
        raise ValueError(f"conditions {missing} are not columns of the table")
    frame = frame.reset_index(drop=True)
    yv = cracked_labels(frame) if y is None else np.asarray(y)
    protocols = list(kwargs.pop("protocols", PROTOCOLS))
    params = kwargs.get("params") or EvaluationParams()
    scores, failures, skipped = [], [], []
    labels = frame[list(conditions)].astype(str) if conditions else pd.DataFrame(index=frame.index)
    keys = labels.agg("|".join, axis=1) if conditions else pd.Series("", index=frame.index)
    for key in sorted(set(keys), key=_sort_key):
        rows = np.flatnonzero((keys == key).to_numpy())
        part, part_y = frame.iloc[rows].reset_index(drop=True), yv[rows]
        if part_y.min() == part_y.max():
            reason = "the condition's windows are all " + ("cracked" if part_y.min() else "healthy")
            skipped += [
                {"detector": "*", "feature_set": "*", "protocol": p, "fold": key, "reason": reason} for p in protocols
            ]
            continue
        usable, unusable = usable_protocols(
            part, protocols, part_y, physical_groups(part, level=params.grouping), params
        )
        skipped += [{**row, "fold": key} for row in unusable]
        if not usable:
            continue
        result = evaluate(part, protocols=usable, y=part_y, **kwargs)
        part_scores = result.scores.copy()
        part_scores["row"] = rows[part_scores["row"].to_numpy(dtype=int)]
        scores.append(part_scores)
        failures.append(result.failures)
    failures.append(pd.DataFrame(skipped, columns=["detector", "feature_set", "protocol", "fold", "reason"]))
    return (pd.concat(scores, ignore_index=True) if scores else pd.DataFrame()), pd.concat(failures, ignore_index=True)


def evaluate_by_frame(frames: Mapping[object, pd.DataFrame], key: str = "label.snr_db", **kwargs) -> EvaluationResult:
    """:func:`evaluate` on each frame of ``frames`` (e.g. {snr_db: table}) separately, the
    results stacked with a first column ``key`` holding the mapping's key. kwargs go to
    :func:`evaluate` (detectors, feature_sets, protocols, n_boot, seed, params)."""
    results = {k: evaluate(f, **kwargs) for k, f in frames.items()}
    if not results:
        raise ValueError("frames is empty")

    def stack(name):
        parts = []
        for k, r in results.items():
            table = getattr(r, name).copy()
            if key in table.columns:
                table = table.drop(columns=[key])
            table.insert(0, key, k)
            parts.append(table)
        return pd.concat(parts, ignore_index=True)

    first = next(iter(results.values()))
    return EvaluationResult(
        metrics=stack("metrics"),
        scores=stack("scores"),
        per_scenario=stack("per_scenario"),
        folds=stack("folds"),
        failures=stack("failures"),
        params=first.params,
    )
