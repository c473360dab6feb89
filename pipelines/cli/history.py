"""``gearcm history``: the runs of a history database, a metric's trend and regressions."""

from gearcm.pipelines.cli.app import app, user_errors
from gearcm.pipelines.history.database import history_command

app.command("history")(user_errors(history_command))
