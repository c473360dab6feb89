"""A metric of the history across runs: its trend, the trend as a table and as a plot, and
the regressions of a run against the previous runs.

:func:`trend` follows one metric over the last runs of each config name (the runs and
metric rows of :mod:`gearcm.pipelines.history.database`); :func:`trend_table` sets it out
with one column per run and :func:`history_plot` draws it (matplotlib, imported when
called).

Regressions (:func:`regressions`): each key (detector, feature_set, protocol, metric) of a
run is compared with the latest earlier run *of the same config name* that has a value
for the key (the dataset may have changed in between; its hash is in both runs). A metric
regresses when it falls by more than DELTA -- rises, for ``false_alarm_rate``, where lower
is better -- or has no value any more. :func:`check_regressions` raises
:class:`RegressionError` (exit code 3) listing them.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from gearcm.pipelines.common import atomic_write_bytes
from gearcm.pipelines.errors import ConfigError, RegressionError
from gearcm.pipelines.history.database import KEY, History, _read, _run, _tables, runs

__all__ = [
    "REGRESSION_EXIT_CODE",
    "LOWER_IS_BETTER",
    "TREND_COLUMNS",
    "Regression",
    "trend",
    "trend_table",
    "stored_metrics",
    "regressions",
    "check_regressions",
    "history_plot",
]

REGRESSION_EXIT_CODE = RegressionError.exit_code  # 3
#: Metrics where a rise, not a fall, is a regression.
LOWER_IS_BETTER = frozenset({"false_alarm_rate"})
_TOLERANCE = 1e-12  # a change of exactly DELTA is not a regression despite rounding
#: The columns of a :func:`trend` table.
TREND_COLUMNS = [
    "run_id",
    "timestamp",
    "config_name",
    "dataset_hash",
    "code_version",
    "git_commit",
    "detector",
    "feature_set",
    "protocol",
    "metric",
    "value",
    "ci_low",
    "ci_high",
]


# --------------------------------------------------------------------------- trend


def trend(
    history: History,
    metric: str = "roc_auc",
    *,
    config_name: str | None = None,
    last: int | None = 10,
    detector: str | None = None,
    feature_set: str | None = None,
    protocol: str | None = None,
    chosen=None,
):
    """One metric over the last runs of each config name.

    Parameters
    ----------
    history : History
        The open database.
    metric : str
        The metric to follow, e.g. ``"roc_auc"``.
    config_name : str, optional
        Only the runs of this config name.
    last : int, optional
        The last ``last`` runs of each config name; None: all runs.
    detector, feature_set, protocol : str, optional
        Only the rows of this detector / feature set / protocol.
    chosen : pandas.DataFrame, optional
        The :func:`runs` table of the runs to follow, when the caller has already read it;
        ``config_name`` and ``last`` are then not used.

    Returns
    -------
    pandas.DataFrame
        The :data:`TREND_COLUMNS`, one row per run and key, ordered by config name,
        detector, feature set, protocol, run; empty when nothing matches.
    """
    from sqlalchemy import select

    t = _tables()
    if chosen is None:
        chosen = runs(history, config_name=config_name, last=last)
    if chosen.empty:
        import pandas as pd

        return pd.DataFrame(columns=TREND_COLUMNS)
    r, m = t.runs, t.metrics
    statement = (
        select(
            r.c.run_id,
            r.c.timestamp,
            r.c.config_name,
            r.c.dataset_hash,
            r.c.code_version,
            r.c.git_commit,
            m.c.detector,
            m.c.feature_set,
            m.c.protocol,
            m.c.metric,
            m.c.value,
            m.c.ci_low,
            m.c.ci_high,
        )
        .join(m, m.c.run_id == r.c.run_id)
        .where(m.c.metric == metric, r.c.run_id.in_([int(i) for i in chosen["run_id"]]))
    )
    for column, value in (("detector", detector), ("feature_set", feature_set), ("protocol", protocol)):
        if value is not None:
            statement = statement.where(m.c[column] == value)
    table = _read(history, statement)
    for column in ("value", "ci_low", "ci_high"):
        table[column] = table[column].astype(float)
    order = ["config_name", "detector", "feature_set", "protocol", "run_id"]
    return table[TREND_COLUMNS].sort_values(order, kind="stable").reset_index(drop=True)


def stored_metrics(history: History) -> list[str]:
    """The metric names present in the history.

    Parameters
    ----------
    history : History
        The open database.

    Returns
    -------
    list of str
        The distinct metric names of gearcm_metrics, sorted.
    """
    from sqlalchemy import select

    t = _tables()
    return sorted(_read(history, select(t.metrics.c.metric).distinct())["metric"])


def _last_change(values) -> float:
    """The last value minus the one before it (NaN values skipped; NaN without two)."""
    known = [v for v in values if v == v]
    return known[-1] - known[-2] if len(known) >= 2 else math.nan


def trend_table(trend_df):
    """A :func:`trend` table set out wide, one column per run.

    Parameters
    ----------
    trend_df : pandas.DataFrame
        A :func:`trend` table.

    Returns
    -------
    pandas.DataFrame
        One row per (config_name, detector, feature_set, protocol), one column per run
        (``"#<run_id>"``, oldest first; NaN where the run has no value) and ``change``,
        the latest value minus the one before it (NaN values skipped; NaN without two).
    """
    import pandas as pd

    keys = ["config_name", "detector", "feature_set", "protocol"]
    if trend_df.empty:
        return pd.DataFrame(columns=[*keys, "change"])
    wide = trend_df.pivot_table(index=keys, columns="run_id", values="value", aggfunc="first", dropna=False, sort=True)
    wide = wide.reindex(columns=sorted(trend_df["run_id"].unique()))
    wide = wide.dropna(how="all")
    wide["change"] = [_last_change(row) for row in wide.to_numpy()]
    wide.columns = [f"#{c}" if c != "change" else c for c in wide.columns]
    return wide.reset_index()


# --------------------------------------------------------------------------- regressions


@dataclass(frozen=True)
class Regression:
    """A key of run ``run_id`` whose metric regressed against run ``previous_run_id``.

    Attributes
    ----------
    detector, feature_set, protocol, metric : str
        The key.
    value : float or None
        The metric in run ``run_id``; None: it has no value any more.
    previous_value : float
        The metric in run ``previous_run_id``.
    run_id, previous_run_id : int
        The run checked and the run it was compared with.
    """

    detector: str
    feature_set: str
    protocol: str
    metric: str
    value: float | None
    previous_value: float
    run_id: int
    previous_run_id: int

    @property
    def change(self) -> float | None:
        """``value - previous_value``; None when there is no value any more."""
        return None if self.value is None else self.value - self.previous_value

    def describe(self) -> str:
        """One line for a person: the key, both values, the change and both runs."""
        now = "no value" if self.value is None else f"{self.value:.4f} ({self.change:+.4f})"
        return (
            f"{self.detector} / {self.feature_set} / {self.protocol} {self.metric}: "
            f"{self.previous_value:.4f} in run {self.previous_run_id} -> {now} in run {self.run_id}"
        )


def _is_regression(metric: str, value: float | None, previous: float, delta: float) -> bool:
    if value is None:
        return True
    change = value - previous
    return change > delta + _TOLERANCE if metric in LOWER_IS_BETTER else change < -delta - _TOLERANCE


def _check_delta(delta: float) -> float:
    if isinstance(delta, bool) or not isinstance(delta, (int, float)) or not math.isfinite(delta) or delta < 0:
        raise ConfigError(f"--fail-on-regression {delta!r}: give a non-negative number, e.g. 0.02")
    return float(delta)


def regressions(history: History, run_id: int, delta: float, metrics: Sequence[str] | None = None) -> list[Regression]:
    """The keys of a run that regressed against the previous runs (module docstring).

    Parameters
    ----------
    history : History
        The open database.
    run_id : int
        The run to check.
    delta : float
        The allowed change (non-negative); a change of exactly ``delta`` is allowed.
    metrics : sequence of str, optional
        Check only these metrics; default: every stored metric.

    Returns
    -------
    list of Regression
        The keys (detector, feature_set, protocol, metric) of run ``run_id`` that regressed
        by more than ``delta`` against the latest earlier run of the same config name with
        a value for the key, ordered by key. Keys new in this run, or absent from it, are
        not regressions.

    Raises
    ------
    ConfigError
        ``delta`` is negative or not a finite number.
    DataError
        There is no run ``run_id``.
    """
    from sqlalchemy import and_, func, select

    delta = _check_delta(delta)
    t = _tables()
    r, m = t.runs, t.metrics
    name = _run(history, run_id)["config_name"]
    wanted = [m.c.metric.in_(list(metrics))] if metrics is not None else []
    current = _read(history, select(*(m.c[k] for k in KEY), m.c.value).where(m.c.run_id == int(run_id), *wanted))
    latest = (
        select(*(m.c[k] for k in KEY), func.max(m.c.run_id).label("previous_run_id"))
        .join(r, r.c.run_id == m.c.run_id)
        .where(r.c.config_name == name, m.c.run_id < int(run_id), m.c.value.is_not(None), *wanted)
        .group_by(*(m.c[k] for k in KEY))
        .subquery()
    )
    previous = _read(
        history,
        select(*(latest.c[k] for k in KEY), latest.c.previous_run_id, m.c.value.label("previous_value")).join(
            m, and_(m.c.run_id == latest.c.previous_run_id, *(m.c[k] == latest.c[k] for k in KEY))
        ),
    )
    if current.empty or previous.empty:
        return []
    pairs = current.merge(previous, on=list(KEY), how="inner").sort_values(list(KEY), kind="stable")
    found = []
    for row in pairs.to_dict("records"):
        value = None if row["value"] is None or row["value"] != row["value"] else float(row["value"])
        if _is_regression(row["metric"], value, float(row["previous_value"]), delta):
            found.append(
                Regression(
                    row["detector"],
                    row["feature_set"],
                    row["protocol"],
                    row["metric"],
                    value,
                    float(row["previous_value"]),
                    int(run_id),
                    int(row["previous_run_id"]),
                )
            )
    return found


def check_regressions(
    history: History, run_id: int, delta: float, *, metrics: Sequence[str] | None = None, max_listed: int = 20
) -> list[Regression]:
    """``gearcm evaluate --fail-on-regression DELTA``: fail when run ``run_id`` regressed.

    Parameters
    ----------
    history : History
        The open database.
    run_id : int
        The run to check.
    delta : float
        The allowed change (:func:`regressions`).
    metrics : sequence of str, optional
        Check only these metrics; default: every stored metric.
    max_listed : int
        List at most this many regressions in the message (and how many more there are).

    Returns
    -------
    list of Regression
        An empty list: there are no regressions.

    Raises
    ------
    RegressionError
        Exit code 3: the regressions of the run (:func:`regressions`), listed in the
        message and held in ``.regressions``.
    ConfigError, DataError
        As :func:`regressions`.
    """
    found = regressions(history, run_id, delta, metrics)
    if not found:
        return found
    name = _run(history, run_id)["config_name"]
    lines = [f"  {item.describe()}" for item in found[:max_listed]]
    if len(found) > max_listed:
        lines.append(f"  ... and {len(found) - max_listed} more")
    raise RegressionError(
        f"run {run_id} of config {name!r}: {len(found)} metric(s) regressed by more than {delta:g} "
        "against the previous run of the same key:\n" + "\n".join(lines),
        found,
    )


# --------------------------------------------------------------------------- plot


def _run_labels(trend_df) -> dict[int, str]:
    firsts = trend_df.drop_duplicates("run_id").set_index("run_id")["timestamp"]
    return {int(run): f"#{run}\n{str(stamp)[:10]}" for run, stamp in sorted(firsts.items())}


def history_plot(trend_df, path: str | os.PathLike, *, max_bands: int = 6, max_legend: int = 20) -> Path:
    """A PNG of a :func:`trend` table: one panel per protocol, one line per (detector,
    feature set[, config]) over the runs. Drawn with the Agg canvas, without pyplot: no
    display needed.

    Parameters
    ----------
    trend_df : pandas.DataFrame
        A :func:`trend` table (one metric).
    path : str or os.PathLike
        The PNG, written atomically; its parent directories are created.
    max_bands : int
        Draw the confidence bands of a panel that has at most this many lines.
    max_legend : int
        Show the legend of a panel that has at most this many lines.

    Returns
    -------
    Path
        ``path``, as a Path.

    Raises
    ------
    ValueError
        The table is empty.
    """
    from matplotlib.figure import Figure

    if trend_df.empty:
        raise ValueError("history_plot: the trend table is empty")
    labels = _run_labels(trend_df)
    position = {run: i for i, run in enumerate(labels)}
    protocols = sorted(trend_df["protocol"].unique())
    several_configs = trend_df["config_name"].nunique() > 1
    fig = Figure(figsize=(10, 0.8 + 2.8 * len(protocols)), layout="constrained")
    axes = fig.subplots(len(protocols), 1, sharex=True, squeeze=False)[:, 0]
    for ax, protocol in zip(axes, protocols, strict=True):
        lines = list(
            trend_df[trend_df["protocol"] == protocol].groupby(["config_name", "detector", "feature_set"], sort=True)
        )
        for (config_name, detector, feature_set), block in lines:
            block = block.sort_values("run_id")
            x = [position[int(run)] for run in block["run_id"]]
            label = f"{detector} / {feature_set}" + (f" [{config_name}]" if several_configs else "")
            (line,) = ax.plot(x, block["value"], marker="o", markersize=3, linewidth=1.2, label=label)
            if len(lines) <= max_bands:
                ax.fill_between(x, block["ci_low"], block["ci_high"], color=line.get_color(), alpha=0.15, linewidth=0)
        ax.set_title(protocol, fontsize=10)
        ax.set_ylabel(str(trend_df["metric"].iloc[0]))
        ax.grid(alpha=0.3)
        if len(lines) <= max_legend:
            ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    axes[-1].set_xticks(list(position.values()), list(labels.values()), fontsize=7)
    axes[-1].set_xlabel("run")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(target, buffer.getvalue())
    return target
