"""``gearcm detect train``, ``apply`` and ``evaluate``."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer

from gearcm.pipelines.cli.app import app, print_verdict_table, user_errors
from gearcm.pipelines.errors import DataError

detect_app = typer.Typer(no_args_is_help=True, help="Train, apply and evaluate damage detectors on a features table.")
app.add_typer(detect_app, name="detect")

FeaturesArg = Annotated[Path, typer.Argument(metavar="FEATURES", help="A features table (features.parquet).")]
DetectConfigOption = Annotated[Path, typer.Option("--config", "-c", help="Run config whose [detect] table to use.")]
WhereOption = Annotated[
    str | None,
    typer.Option(
        "--where",
        metavar="EXPR",
        help="Keep the windows whose labels match EXPR, e.g. 'load_percent <= 20 and health == \"healthy\"' "
        "(labels without 'label.'; ==, !=, <, <=, >, >=, in (...), and, or, not; numbers compare as numbers).",
    ),
]
ConditionOption = Annotated[
    list[str] | None,
    typer.Option(
        "--condition",
        metavar="LABEL",
        help="A numeric label (e.g. load_percent) the detector learns the healthy baseline over; repeatable. "
        "Overrides [detect] condition.",
    ),
]


def _echo_selected(selected: dict | None) -> None:
    if selected:
        recordings = (
            f", {selected['n_recordings']} of {selected['of_recordings']} recordings"
            if selected["n_recordings"] is not None
            else ""
        )
        typer.echo(
            f"--where {selected['where']!r} kept {selected['n_windows']} of {selected['of_windows']} windows{recordings}"
        )


@detect_app.command("train")
@user_errors
def detect_train(
    features_table: FeaturesArg,
    config: DetectConfigOption,
    out: Annotated[Path, typer.Option("--out", "-o", help="Model file to write (.skops).")],
    detector: Annotated[str, typer.Option("--detector", help="Detector name, e.g. logistic, threshold.")] = "logistic",
    feature_set: Annotated[
        str, typer.Option("--feature-set", help="Feature set: mrdmd, wavelet, fourier, tsa, emd, all, a+b.")
    ] = "wavelet",
    where: WhereOption = None,
    condition: ConditionOption = None,
) -> None:
    """Fit one detector on the windows of FEATURES (those --where keeps) and save it as a model file."""
    from gearcm.pipelines.stages.detect import load_detect_section, train_model

    section = load_detect_section(config)
    summary = train_model(
        features_table, section, out, detector=detector, feature_set=feature_set, where=where, conditions=condition
    )
    t = summary["training"]
    _echo_selected(t["selected"])
    conditions = "".join(
        f", baseline over {name} (trained {lo:g}-{hi:g})" for name, (lo, hi) in summary["condition_ranges"].items()
    )
    typer.echo(
        f"wrote {out}: {detector} on {feature_set} ({len(summary['columns'])} features){conditions}, trained on "
        f"{t['n_windows']} windows of {t['n_recordings']} recordings "
        f"({t['n_cracked_windows']} cracked, {t['n_healthy_windows']} healthy)"
    )


@detect_app.command("apply")
@user_errors
def detect_apply(
    model: Annotated[Path, typer.Argument(help="A model file (.skops) from `gearcm detect train`.")],
    features_table: FeaturesArg,
    as_json: Annotated[bool, typer.Option("--json", help="Print the verdicts as JSON.")] = False,
    where: WhereOption = None,
) -> None:
    """Verdict per recording of FEATURES (of the windows --where keeps), with the features that drove it."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from gearcm.pipelines.common import json_safe
    from gearcm.pipelines.stages.detect import apply_model

    verdicts = apply_model(model, features_table, where=where)
    if as_json:
        rows = json_safe(verdicts.to_dict("records"))
        typer.echo(json.dumps(rows, indent=2, sort_keys=True))
        return
    table = Table(title=f"{features_table} with {model}" + (f" where {where}" if where else ""))
    columns = ["recording", "verdict", "flagged", "score", "drivers"]
    if "label.health" in verdicts.columns:
        columns.insert(1, "label")
    outside = verdicts["outside_training"].astype(bool).any()
    if outside:
        columns.append("outside training")
    for column in columns:
        table.add_column(column, overflow="fold", no_wrap=column in ("verdict", "flagged"))
    for r in verdicts.to_dict("records"):
        color = "red" if r["verdict"] == "cracked" else "green"
        cells = [
            escape(str(r["recording_id"])),
            f"[{color}]{r['verdict']}[/]",
            f"{r['flagged_fraction']:.0%} of {r['n_windows']}",
            f"{r['score']:+.3g}",
            escape(r["drivers"]),
        ]
        if "label.health" in verdicts.columns:
            cells.insert(1, escape(str(r["label.health"])))
        if outside:
            cells.append(f"[yellow]! {escape(r['outside_training'])}[/]" if r["outside_training"] else "")
        table.add_row(*cells)
    Console().print(table)
    if outside:
        n = int(verdicts["outside_training"].astype(bool).sum())
        typer.echo(
            f"! {n} recording(s) lie outside the conditions the model was trained on: their verdicts extrapolate"
        )


@detect_app.command("evaluate")
@user_errors
def detect_evaluate(
    features_table: FeaturesArg,
    config: DetectConfigOption,
    out: Annotated[Path, typer.Option("--out", "-o", help="Directory for report.json, report.md, report.html.")],
    dataset: Annotated[Path | None, typer.Option("--dataset", help="The MCAP dataset, for the signal figures.")] = None,
    jobs: Annotated[
        int | None,
        typer.Option(
            "--jobs",
            "-j",
            min=1,
            help="Worker processes for the evaluation tasks and the figures (default: all cores).",
        ),
    ] = None,
    where: WhereOption = None,
    condition: ConditionOption = None,
) -> None:
    """Evaluate detectors x feature sets x protocols (on the windows --where keeps) and write the reports."""
    from gearcm.pipelines.formats.tables import read_table
    from gearcm.pipelines.report import summarise, write_report
    from gearcm.pipelines.stages.detect import evaluate_features, load_detect_section, select_rows

    section = load_detect_section(config)
    if dataset is not None and not dataset.is_dir():
        raise DataError(f"{dataset}: --dataset is not a directory")
    frame, provenance = read_table(features_table)
    frame, selected = select_rows(frame, where, features_table)
    _echo_selected(selected)
    conditions = section.condition if condition is None else condition
    provenance = {
        **provenance,
        **({"detect.where": where} if where is not None else {}),
        **({"detect.condition": ", ".join(conditions)} if conditions else {}),
    }
    started = time.perf_counter()
    result = evaluate_features(features_table, section, frame=frame, n_jobs=jobs, conditions=condition)
    target = write_report(
        out,
        result,
        frame,
        provenance,
        dataset_dir=dataset,
        components_dir=features_table.parent / "components",
        jobs=jobs,
    )
    print_verdict_table(summarise(result), f"{time.perf_counter() - started:.1f} s")
    typer.echo(f"wrote {target} (and report.json, report.md in {out})")
