"""The history database of evaluations: one run per evaluation and its pooled metrics
(:mod:`.database`), a metric's trend and the regression checks across runs (:mod:`.trends`);
docs/history.md. The ``gearcm history`` command is :mod:`gearcm.pipelines.cli.history`."""

from gearcm.pipelines.errors import RegressionError
from gearcm.pipelines.history.database import (
    KEY,
    SCHEMA_VERSION,
    History,
    RunProvenance,
    append_evaluation,
    metric_rows,
    open_history,
    previous_run,
    runs,
    source_commit,
)
from gearcm.pipelines.history.trends import (
    LOWER_IS_BETTER,
    REGRESSION_EXIT_CODE,
    TREND_COLUMNS,
    Regression,
    check_regressions,
    history_plot,
    regressions,
    stored_metrics,
    trend,
    trend_table,
)

__all__ = [
    "KEY",
    "LOWER_IS_BETTER",
    "REGRESSION_EXIT_CODE",
    "SCHEMA_VERSION",
    "TREND_COLUMNS",
    "History",
    "Regression",
    "RegressionError",
    "RunProvenance",
    "append_evaluation",
    "check_regressions",
    "history_plot",
    "metric_rows",
    "open_history",
    "previous_run",
    "regressions",
    "runs",
    "source_commit",
    "stored_metrics",
    "trend",
    "trend_table",
]
