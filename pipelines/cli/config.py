"""``gearcm config validate`` and ``gearcm config show``."""

from __future__ import annotations

import json

import typer

from gearcm.pipelines.cli.app import ConfigArg, SetOption, app, user_errors

config_app = typer.Typer(no_args_is_help=True, help="Check and show run configs.")
app.add_typer(config_app, name="config")


@config_app.command("validate")
@user_errors
def config_validate(config: ConfigArg, overrides: SetOption = None) -> None:
    """Check a config; each problem is reported with its field."""
    from gearcm.pipelines.config import config_hash, load_config
    from gearcm.pipelines.stages.simulate import plan_recordings

    cfg, _ = load_config(config, overrides or ())
    if cfg.recordings is not None:
        typer.echo(
            f"{config}: valid (imports the recordings of {cfg.recordings.index}, config hash {config_hash(cfg)[:12]})"
        )
        return
    n = len(plan_recordings(cfg))
    typer.echo(f"{config}: valid ({n} recordings, config hash {config_hash(cfg)[:12]})")


@config_app.command("show")
@user_errors
def config_show(config: ConfigArg, overrides: SetOption = None) -> None:
    """Print the resolved config, defaults included, as JSON."""
    from gearcm.pipelines.config import load_config, resolved

    cfg, _ = load_config(config, overrides or ())
    typer.echo(json.dumps(resolved(cfg), indent=2, sort_keys=True))
