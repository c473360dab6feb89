"""The --where filter language (detect/selection.py) and its plumbing in detect train / apply / evaluate."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from gearcm.detect.conditions import condition_values
from gearcm.detect.detectability import condition_level
from gearcm.detect.evaluation import protocol_folds
from gearcm.detect.groups import label_number
from gearcm.detect.selection import MAX_NESTING, parse_where, where_mask
from gearcm.pipelines.cli import app
from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.stages.detect import DetectSection, apply_model, load_model, train_model


@pytest.fixture()
def labels() -> pd.DataFrame:
    """Label columns as a features table stores them: text, with an empty and a missing cell."""
    return pd.DataFrame(
        {
            "label.load_percent": ["0", "5", "10", "10.0", "40", "", None, "abc"],
            "label.health": ["healthy", "cracked", "healthy", "cracked", "healthy", "cracked", "healthy", "x"],
            "feature.value": np.arange(8.0),  # not a label: never reachable by a filter
        }
    )


def mask(frame, expr):
    return where_mask(frame, expr).tolist()


# --------------------------------------------------------------------------- semantics


def test_numbers_compare_as_numbers_not_as_text(labels):
    # as text "10" < "5" and "40" < "5"; as numbers 5 < 10 < 40
    assert mask(labels, "load_percent < 10") == [True, True, False, False, False, False, False, False]
    assert mask(labels, "load_percent > 5") == [False, False, True, True, True, False, False, False]
    # "10" and "10.0" are one number, whether the literal is quoted or not
    assert mask(labels, "load_percent == 10") == mask(labels, 'load_percent == "10.0"')
    assert mask(labels, "load_percent == 1e1") == [False, False, True, True, False, False, False, False]
    assert mask(labels, "load_percent <= 40") == [True] * 5 + [False] * 3


def test_text_values_empty_cells_and_the_label_prefix(labels):
    assert mask(labels, 'health == "healthy"') == [v == "healthy" for v in labels["label.health"]]
    assert mask(labels, "health == 'healthy'") == mask(labels, 'label.health == "healthy"')
    # an empty and a missing cell are both "" -- and satisfy no ordering comparison
    assert mask(labels, 'load_percent == ""') == [False] * 5 + [True, True, False]
    assert mask(labels, 'load_percent == "abc"') == [False] * 7 + [True]
    assert not any(mask(labels, "load_percent >= -1e9")[5:])
    assert mask(labels, "load_percent != 0") == [False] + [True] * 7


def test_in_lists_and_negation(labels):
    assert mask(labels, "load_percent in (0, 40)") == [True, False, False, False, True, False, False, False]
    assert mask(labels, "load_percent in (10,)") == [False, False, True, True, False, False, False, False]
    assert mask(labels, "load_percent not in (0, 40)") == [not v for v in mask(labels, "load_percent in (0, 40)")]
    assert mask(labels, 'health in ("x", "cracked")') == [v in ("x", "cracked") for v in labels["label.health"]]


def test_precedence_matches_boolean_algebra():
    """not > and > or, parentheses override: checked against numpy on every row of a grid."""
    grid = pd.DataFrame(list(itertools.product("01", "01", "01")), columns=["label.a", "label.b", "label.c"])
    a, b, c = (grid[f"label.{n}"].to_numpy() == "1" for n in "abc")
    cases = {
        "a == 1 or b == 1 and c == 1": a | (b & c),
        "(a == 1 or b == 1) and c == 1": (a | b) & c,
        "not a == 1 and b == 1": ~a & b,
        "not (a == 1 and b == 1)": ~(a & b),
        "a == 1 and not b == 1 or not c == 1": (a & ~b) | ~c,
        "not not a == 1": a,
        "a == 1 AND b == 1 Or c == 1": (a & b) | c,
    }
    for expr, truth in cases.items():
        assert mask(grid, expr) == truth.tolist(), expr


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("expr", "position", "reason"),
    [
        ("load_percent <= ", 17, "expected a number or a quoted text value"),
        ("health == healthy", 11, 'quoted text value (e.g. "healthy")'),
        ("load_percent = 4", 14, "compare with '=='"),
        ("(load_percent == 4", 19, "expected ')'"),
        ("load_percent == 4 health", 19, "expected 'and', 'or'"),
        ('health < "abc"', 10, "'<' compares numbers"),
        ("load_percent in 4", 17, "expected '('"),
        ("", 1, "empty filter"),
        ("load_percent && 4", 14, "write 'and'"),
    ],
)
def test_syntax_errors_point_at_the_position(expr, position, reason):
    with pytest.raises(ValueError) as info:
        parse_where(expr)
    message = str(info.value)
    assert reason in message and f"at position {position}:" in message
    # the caret line sits under the offending character
    expression_line, caret_line = message.splitlines()[1:3]
    assert expression_line == f"    {expr}" and caret_line.index("^") == 4 + position - 1


@pytest.mark.parametrize("opening", ["(", "not ", "not ("])
def test_deep_nesting_is_a_positioned_syntax_error_not_a_recursion_error(opening):
    frame = pd.DataFrame({"label.a": ["1", "2"]})
    closing = ")" * opening.count("(")
    at_limit = (
        opening * (MAX_NESTING // len(opening.split())) + "a == 1" + closing * (MAX_NESTING // len(opening.split()))
    )
    assert len(mask(frame, at_limit)) == 2  # the deepest allowed filter parses and evaluates
    for depth in (MAX_NESTING + 1, 3000):
        expr = opening * depth + "a == 1" + closing * depth
        with pytest.raises(ValueError, match=f"deeper than {MAX_NESTING} levels at position") as info:
            parse_where(expr)
        caret = info.value.args[0].splitlines()[2].index("^") - 4
        # the caret points at the first parenthesis or "not" beyond the limit
        assert expr[caret] in "(n" and expr[:caret].count("(") + expr[:caret].count("not") == MAX_NESTING


#: label texts that Python's float() reads as numbers but are not plain numbers, and ordinary ones
LABEL_TEXTS = [
    "10",
    "10.0",
    " 40 ",
    "1e1",
    "-2.5",
    ".5",
    "5.",
    "+3",
    "1_000",
    "nan",
    "inf",
    "-inf",
    "1e999",
    "0x10",
    "\u0661\u0660",
    "ten",
    "",
]


@pytest.mark.parametrize("text", LABEL_TEXTS)
def test_where_conditions_protocols_and_detectability_read_label_numbers_alike(text):
    number = label_number(text)
    assert (number is None) == (
        text.strip() in ("1_000", "nan", "inf", "-inf", "1e999", "0x10", "\u0661\u0660", "ten", "")
    )
    one = pd.DataFrame({"label.v": [text]})
    # --where: an ordering comparison holds only for a number, and == compares it as one
    assert mask(one, "v >= -1e300") == [number is not None]
    if number is not None:
        assert mask(one, f"v == {number!r}") == [True]
    # --condition: the number, or a ValueError naming the cell
    if number is None:
        with pytest.raises(ValueError, match="must be a finite number"):
            condition_values(one, ["label.v"])
    else:
        assert condition_values(one, ["label.v"]).tolist() == [[number]]
    # protocols: with a second value "7", a numeric label splits forward, a text one is refused
    two = pd.DataFrame({"label.v": [text, "7"], "label.health": ["healthy", "healthy"]})
    if text == "":
        pass  # an empty label is a missing one for the protocols
    elif number is None:
        with pytest.raises(ValueError, match="mix numbers and text"):
            protocol_folds(two, "forward:v", y=[0, 0], groups=["a", "b"])
    else:
        (fold,) = protocol_folds(two, "forward:v", y=[0, 0], groups=["a", "b"])
        assert fold.train.tolist() == ([0] if number <= 7 else [1])
    # detectability: a number is one level whatever its spelling, a text is itself
    missing = text.strip() in ("", "nan")  # the detectability map's missing level
    assert condition_level(text) == ("none" if missing else text.strip() if number is None else f"{number:g}")


def test_an_unknown_label_is_named_with_the_labels_of_the_table(labels):
    with pytest.raises(ValueError, match=r"unknown label 'lod_percent'.*labels are: health, load_percent$"):
        where_mask(labels, "health == 'x' or lod_percent > 3")
    with pytest.raises(ValueError, match="unknown label 'feature.value'"):
        where_mask(labels, "feature.value > 3")  # only label columns can be selected on


def test_the_text_is_never_run_as_python(tmp_path, labels):
    marker = tmp_path / "ran"
    for expr in (
        f"__import__('pathlib').Path({str(marker)!r}).touch()",
        f"health == open({str(marker)!r}, 'w')",
        f'health == "x" or exec("open({str(marker)!r}, \'w\')")',
    ):
        with pytest.raises(ValueError):
            where_mask(labels, expr)
    assert not marker.exists()


def test_parse_where_lists_the_labels_used():
    assert parse_where('wind == "steady" and (load_percent < 3 or wind in ("a",))').labels == ("wind", "load_percent")


# --------------------------------------------------------------------------- detect train / apply / evaluate


@pytest.fixture()
def loaded_table(tmp_path, synthetic_frame, write_table):
    """The synthetic table with a load label: 0 % on steady wind, 40 % on turbulent."""
    frame = synthetic_frame()
    frame["label.load_percent"] = np.where(frame["label.wind"] == "steady", "0", "40")
    return write_table(tmp_path / "features.parquet", frame), frame


def test_train_on_the_filtered_rows_records_the_filter(tmp_path, loaded_table):
    path, frame = loaded_table
    model = tmp_path / "m.skops"
    summary = train_model(path, DetectSection(), model, detector="logistic", where="load_percent < 20")
    steady = frame["label.wind"] == "steady"
    selected = summary["training"]["selected"]
    assert selected == {
        "where": "load_percent < 20",
        "n_windows": int(steady.sum()),
        "of_windows": len(frame),
        "n_recordings": frame.loc[steady, "recording_id"].nunique(),
        "of_recordings": frame["recording_id"].nunique(),
    }
    assert summary["training"]["n_windows"] == steady.sum() < len(frame)
    assert load_model(model)["where"] == "load_percent < 20"
    # apply --where scores only the kept recordings
    out = apply_model(model, path, where='wind == "turbulent"')
    assert set(out["recording_id"]) == set(frame.loc[~steady, "recording_id"])


def test_filter_errors_are_config_and_data_errors(tmp_path, loaded_table):
    path, _ = loaded_table
    with pytest.raises(ConfigError, match=r"^--where: unknown label 'speed'"):
        train_model(path, DetectSection(), tmp_path / "m.skops", where="speed > 3")
    with pytest.raises(ConfigError, match=r"^--where: expected a number"):
        train_model(path, DetectSection(), tmp_path / "m.skops", where="load_percent >")
    with pytest.raises(DataError, match=r"--where 'load_percent > 100' keeps none of the 72 windows"):
        train_model(path, DetectSection(), tmp_path / "m.skops", where="load_percent > 100")
    assert not (tmp_path / "m.skops").exists()


def run(*args):
    result = CliRunner().invoke(app, [str(a) for a in args])
    return result, " ".join(result.output.split())


def test_cli_where_on_train_apply_and_evaluate(tmp_path, loaded_table):
    path, frame = loaded_table
    config = tmp_path / "run.toml"
    config.write_text('[detect]\ndetectors = ["logistic"]\nfeature_sets = ["wavelet"]\nn_boot = 0\n')
    model = tmp_path / "m.skops"
    result, out = run("detect", "train", path, "-c", config, "-o", model, "--where", "load_percent <= 0")
    assert result.exit_code == 0, out
    assert "--where 'load_percent <= 0' kept 36 of 72 windows, 18 of 36 recordings" in out
    result, out = run("detect", "apply", model, path, "--json", "--where", 'health == "cracked"')
    assert result.exit_code == 0, out
    rows = json.loads(result.stdout)
    assert len(rows) == 18 and {r["label.health"] for r in rows} == {"cracked"}
    result, out = run("detect", "train", path, "-c", config, "-o", model, "--where", "load_percent <= zero")
    assert result.exit_code == 2 and "--where: expected a number or a quoted text value" in out
    assert "Traceback" not in out
    result, out = run("detect", "apply", model, path, "--where", "wind == 'calm'")
    assert result.exit_code == 1 and "keeps none of the 72 windows" in out
    report = tmp_path / "report"
    result, out = run("detect", "evaluate", path, "-c", config, "-o", report, "--where", 'wind == "steady"')
    assert result.exit_code == 0, out
    doc = json.loads((report / "report.json").read_text())
    assert doc["provenance"]["detect.where"] == 'wind == "steady"'
    # one wind left: leave-one-wind-out cannot run on the filtered rows
    assert any(f["protocol"] == "leave_one_wind_out" and f["fold"] == "*" for f in doc["failures"])
