"""Checks of scalar arguments, shared by the pure packages: one set of messages and type rules.

Used by :mod:`gearcm.simulate` (wind, drivetrain, path, manufacturing, tooth stiffness) and
:mod:`gearcm.features` (order tracking). It lives beside the notebook API, not in either
package, so that importing it loads neither.

Each check takes the name of the field or argument and its value, and returns the value as a
Python ``float`` (or ``int``), or raises ``ValueError`` with a message that starts with the
name and says what was expected and what was given, e.g.
``frequency must be a positive finite number, got -1.0``.

The real-number checks have two type rules:

* default (``strict=False``): whatever ``float()`` converts -- Python and numpy numbers,
  0-d arrays, ``bool`` and numeric strings -- the rule of ``simulate.wind``,
  ``simulate.drivetrain`` and ``simulate.path``;
* ``strict=True``: only real numbers (:class:`numbers.Real`: ``int``, ``float``, numpy
  integers and floats, ``fractions.Fraction``), never ``bool`` or a string -- the rule of
  ``simulate.manufacturing``, ``simulate.tooth_stiffness`` and ``features.order_tracking``.

Pure: no I/O, no state. Python functions: numba-compiled code does not call them (the
callers check their arguments before entering a kernel).
"""

from __future__ import annotations

import math
import numbers
import operator
from collections.abc import Callable

__all__ = ["finite", "in_interval", "integer", "non_negative", "positive"]


def _message(name: str, expected: str, value: object, unit: str) -> str:
    units = f" ({unit})" if unit else ""
    return f"{name} must be {expected}{units}, got {value!r}"


def _real(name: str, value: object, expected: str, strict: bool, unit: str, accept: Callable[[float], bool]) -> float:
    """``value`` as a float if it is finite and ``accept`` takes it, else ValueError saying ``expected``."""
    if strict:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(_message(name, expected, value, unit))
        number = float(value)
    else:
        try:
            number = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ValueError(_message(name, expected, value, unit)) from None
    if not (math.isfinite(number) and accept(number)):
        raise ValueError(_message(name, expected, value, unit))
    return number


def finite(name: str, value: object, *, strict: bool = False, unit: str = "") -> float:
    """Check that ``value`` is a finite real number.

    Parameters
    ----------
    name : str
        The field or argument, the first word of the message.
    value : object
        The value given.
    strict : bool, optional
        Accept only :class:`numbers.Real` values other than ``bool``; default False:
        anything ``float()`` converts (see the module docstring).
    unit : str, optional
        Unit named in the message, e.g. ``"m"``; default none.

    Returns
    -------
    float
        ``float(value)``.

    Raises
    ------
    ValueError
        ``"<name> must be a finite number, got <value>"`` if ``value`` is not a number (of
        the type rule), or is NaN or infinite.

    Examples
    --------
    >>> finite("gain", -2)
    -2.0
    >>> finite("gain", float("nan"))
    Traceback (most recent call last):
    ...
    ValueError: gain must be a finite number, got nan
    """
    return _real(name, value, "a finite number", strict, unit, lambda number: True)


def positive(name: str, value: object, *, strict: bool = False, unit: str = "") -> float:
    """Check that ``value`` is a finite real number > 0.

    The arguments, type rules and result are those of :func:`finite`; the message of the
    ``ValueError`` is ``"<name> must be a positive finite number, got <value>"``.

    Examples
    --------
    >>> positive("frequency", "2.5")
    2.5
    >>> positive("frequency", -1.0)
    Traceback (most recent call last):
    ...
    ValueError: frequency must be a positive finite number, got -1.0
    """
    return _real(name, value, "a positive finite number", strict, unit, lambda number: number > 0.0)


def non_negative(name: str, value: object, *, strict: bool = False, unit: str = "") -> float:
    """Check that ``value`` is a finite real number >= 0.

    As :func:`positive`, with 0 accepted; the message says "a non-negative finite number".

    Examples
    --------
    >>> non_negative("depth", -0.5, strict=True, unit="m")
    Traceback (most recent call last):
    ...
    ValueError: depth must be a non-negative finite number (m), got -0.5
    """
    return _real(name, value, "a non-negative finite number", strict, unit, lambda number: number >= 0.0)


def integer(name: str, value: object, minimum: int) -> int:
    """Check that ``value`` is an integer >= ``minimum``.

    Parameters
    ----------
    name : str
        The field or argument, the first word of the message.
    value : object
        The value given: a Python or numpy integer (anything with ``__index__``), not
        ``bool``; a float, even a whole one, is refused.
    minimum : int
        The smallest value accepted.

    Returns
    -------
    int
        ``operator.index(value)``.

    Raises
    ------
    ValueError
        ``"<name> must be an integer >= <minimum>, got <value>"``.

    Examples
    --------
    >>> integer("teeth", 16, 2)
    16
    >>> integer("teeth", 1, 2)
    Traceback (most recent call last):
    ...
    ValueError: teeth must be an integer >= 2, got 1
    """
    expected = f"an integer >= {minimum}"
    if isinstance(value, bool):
        raise ValueError(_message(name, expected, value, ""))
    try:
        number = operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise ValueError(_message(name, expected, value, "")) from None
    if number < minimum:
        raise ValueError(_message(name, expected, value, ""))
    return number


def in_interval(
    name: str,
    value: object,
    low: float,
    high: float,
    *,
    closed: str = "neither",
    strict: bool = False,
    unit: str = "",
) -> float:
    """Check that ``value`` is a finite real number in an interval from ``low`` to ``high``.

    ``closed`` says which ends belong to it: "neither" (low, high), "low" [low, high),
    "high" (low, high] or "both" [low, high]; ``high`` may be ``math.inf`` (then "low" reads
    ">= low"). The type rules and the result are those of :func:`finite`.

    Examples
    --------
    >>> in_interval("search_band", 0.15, 0.0, 1.0)
    0.15
    >>> in_interval("hop_fraction", 1.5, 0.0, 1.0, closed="high")
    Traceback (most recent call last):
    ...
    ValueError: hop_fraction must be a finite number in (0, 1], got 1.5
    >>> in_interval("frame_revolutions", 1.0, 2.0, math.inf, closed="low")
    Traceback (most recent call last):
    ...
    ValueError: frame_revolutions must be a finite number >= 2, got 1.0
    """
    if closed not in ("neither", "low", "high", "both"):
        raise ValueError(f"closed must be 'neither', 'low', 'high' or 'both', got {closed!r}")
    low_in, high_in = closed in ("low", "both"), closed in ("high", "both")
    if math.isinf(high):
        expected = f"a finite number {'>=' if low_in else '>'} {low:g}"
    else:
        expected = f"a finite number in {'[' if low_in else '('}{low:g}, {high:g}{']' if high_in else ')'}"

    def accept(number: float) -> bool:
        return (number >= low if low_in else number > low) and (number <= high if high_in else number < high)

    return _real(name, value, expected, strict, unit, accept)
