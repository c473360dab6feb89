"""``gearcm import``: real recordings listed in an index CSV into a gearcm dataset."""

from gearcm.pipelines.cli.app import app, user_errors
from gearcm.pipelines.formats.recordings import import_command

app.command("import")(user_errors(import_command))
