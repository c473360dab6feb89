"""The shared scalar checks of gearcm.checks: values, type rules and messages."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from gearcm.checks import finite, in_interval, integer, non_negative, positive

REAL_CHECKS = [finite, positive, non_negative]


@pytest.mark.parametrize("check", REAL_CHECKS)
@pytest.mark.parametrize("value", [2, 2.5, np.float32(2.5), np.float64(2.5), np.int64(2), Fraction(5, 2)])
@pytest.mark.parametrize("strict", [False, True])
def test_a_real_number_comes_back_as_a_float(check, value, strict):
    out = check("x", value, strict=strict)
    assert type(out) is float
    assert out == float(value)


@pytest.mark.parametrize("check", REAL_CHECKS)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, np.float64("nan"), np.float32("inf")])
@pytest.mark.parametrize("strict", [False, True])
def test_nan_and_inf_are_refused_naming_the_field(check, value, strict):
    with pytest.raises(ValueError, match=r"^speed must be a .*finite number, got "):
        check("speed", value, strict=strict)


@pytest.mark.parametrize("check", REAL_CHECKS)
def test_strict_refuses_bool_and_strings(check):
    for value in (True, False, "1.5", None, np.array([1.0])):
        with pytest.raises(ValueError, match=r"^x must be a .*finite number, got "):
            check("x", value, strict=True)


@pytest.mark.parametrize("check", REAL_CHECKS)
def test_the_default_rule_takes_what_float_converts(check):
    assert check("x", True) == 1.0
    assert check("x", "1.5") == 1.5
    assert check("x", np.array(1.5)) == 1.5
    for value in ("fast", None, [1.0], np.array([1.0, 2.0])):
        with pytest.raises(ValueError, match=r"^x must be a .*finite number, got "):
            check("x", value)


def test_the_bounds_and_the_messages():
    assert finite("phase", -3) == -3.0
    assert non_negative("rms", 0) == 0.0
    assert non_negative("rms", -0.0) == 0.0
    with pytest.raises(ValueError, match=r"^frequency must be a positive finite number, got -1\.0$"):
        positive("frequency", -1.0)
    with pytest.raises(ValueError, match=r"^frequency must be a positive finite number, got 0$"):
        positive("frequency", 0)
    with pytest.raises(ValueError, match=r"^depth must be a non-negative finite number \(m\), got -0\.5$"):
        non_negative("depth", -0.5, strict=True, unit="m")
    with pytest.raises(ValueError, match=r"^gain must be a finite number, got 'x'$"):
        finite("gain", "x")


def test_integer():
    assert integer("seed", 0, 0) == 0
    out = integer("teeth", np.int64(16), 2)
    assert out == 16 and type(out) is int
    for value in (True, np.True_, 2.0, np.float64(3.0), "3", None, math.nan):
        with pytest.raises(ValueError, match=r"^teeth must be an integer >= 2, got "):
            integer("teeth", value, 2)
    with pytest.raises(ValueError, match=r"^teeth must be an integer >= 2, got 1$"):
        integer("teeth", 1, 2)
    with pytest.raises(ValueError, match=r"^seed must be an integer >= 0, got -1$"):
        integer("seed", -1, 0)


@pytest.mark.parametrize(
    ("closed", "inside", "outside"),
    [
        ("neither", [0.5], [0.0, 1.0]),
        ("low", [0.0, 0.5], [1.0]),
        ("high", [0.5, 1.0], [0.0]),
        ("both", [0.0, 0.5, 1.0], [-1e-12, 1.0 + 1e-12]),
    ],
)
def test_an_interval_keeps_its_ends_as_asked(closed, inside, outside):
    for value in inside:
        assert in_interval("fraction", value, 0.0, 1.0, closed=closed) == value
    for value in outside:
        with pytest.raises(ValueError, match=r"^fraction must be a finite number in [\[(]0, 1[\])], got "):
            in_interval("fraction", value, 0.0, 1.0, closed=closed)


def test_an_interval_open_above_reads_as_a_bound_and_keeps_the_type_rules():
    assert in_interval("frames", 2, 2.0, math.inf, closed="low") == 2.0
    with pytest.raises(ValueError, match=r"^frames must be a finite number >= 2, got 1.5$"):
        in_interval("frames", 1.5, 2.0, math.inf, closed="low")
    with pytest.raises(ValueError, match=r"^frames must be a finite number > 2, got nan$"):
        in_interval("frames", math.nan, 2.0, math.inf)
    with pytest.raises(ValueError, match="frames"):
        in_interval("frames", True, 0.0, math.inf, strict=True)
    with pytest.raises(ValueError, match="closed"):
        in_interval("frames", 3.0, 2.0, math.inf, closed="left")
