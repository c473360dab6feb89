"""Row selection by label values: the filter language of ``gearcm detect ... --where``.

A filter is a boolean expression over the ``label.*`` columns of a features table, each
written without its ``label.`` prefix (the prefix is accepted too)::

    expression  = disjunction
    disjunction = conjunction { "or" conjunction }
    conjunction = negation { "and" negation }
    negation    = "not" negation | primary
    primary     = "(" expression ")" | comparison
    comparison  = LABEL OPERATOR value
                | LABEL [ "not" ] "in" "(" value { "," value } [ "," ] ")"
    OPERATOR    = "==" | "!=" | "<" | "<=" | ">" | ">="
    value       = NUMBER | STRING        (STRING: "..." or '...', a backslash escapes)

``not`` binds tighter than ``and``, which binds tighter than ``or``; keywords are case
insensitive. Label values are strings in a features table, so the comparison rules are:

- when the row's value and the literal both parse as numbers
  (:func:`detect.groups.label_number`: plain decimal or scientific numbers, so not "1_000",
  "nan" or "inf") they are compared as numbers ("10" == 10.0, "5" < "10"), whether the
  literal is quoted or not;
- otherwise ``==`` / ``!=`` / ``in`` compare the text exactly (``health == "healthy"``);
- ``<``, ``<=``, ``>``, ``>=`` need a number on the right; a row whose value is not a
  number (or is empty) does not satisfy them;
- an empty cell has the value ``""``: ``quality == ""`` selects the rows without a quality.

The parser is a tokenizer and a recursive descent over the grammar above: nothing in the
text is ever evaluated as Python (a filter from a config or a command line runs no code).
A syntax error -- including parentheses and ``not``s nested deeper than
``MAX_NESTING`` (100) -- is a ValueError pointing at the position; a label the table lacks is a
ValueError naming it and listing the table's labels.

Examples
--------
>>> import pandas as pd
>>> frame = pd.DataFrame({"label.load_percent": ["0", "10", "40", "5"],
...                       "label.health": ["healthy", "cracked", "healthy", "cracked"]})
>>> where_mask(frame, "load_percent <= 10").tolist()
[True, True, False, True]
>>> where_mask(frame, 'health == "healthy" and not load_percent in (40, 50)').tolist()
[True, False, False, False]
>>> where_mask(frame, "load_percent == 10.0 or (load_percent > 20)").tolist()
[False, True, True, False]
"""

from __future__ import annotations

import operator
import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .groups import NUMBER_PATTERN, label_number

__all__ = ["Where", "parse_where", "where_mask"]

LABEL_PREFIX = "label."

#: token kinds and their patterns, tried in this order at each position
_TOKENS = (
    ("space", r"\s+"),
    ("number", NUMBER_PATTERN + r"(?![A-Za-z_\d.])"),
    ("string", r"\"(?:[^\"\\]|\\.)*\"|'(?:[^'\\]|\\.)*'"),
    ("name", r"[A-Za-z_][A-Za-z0-9_.]*"),
    ("operator", r"==|!=|<=|>=|<|>"),
    ("punct", r"[(),]"),
)
_TOKEN_RE = re.compile("|".join(f"(?P<{kind}>{pattern})" for kind, pattern in _TOKENS))
_KEYWORDS = ("and", "or", "not", "in")
_ORDERING: dict[str, Callable[[float, float], bool]] = {
    "<": operator.lt,
    "<=": operator.le,
    ">": operator.gt,
    ">=": operator.ge,
}


@dataclass(frozen=True)
class _Token:
    kind: str  # number, string, name, keyword, operator, punct, end
    text: str
    position: int  # 0-based character offset in the expression


@dataclass(frozen=True)
class _Literal:
    text: str
    number: float | None  # the value as a number, when it parses as one


@dataclass(frozen=True)
class _Comparison:
    label: str
    op: str  # one of the OPERATORs, or "in" / "not in"
    values: tuple[_Literal, ...]
    position: int


@dataclass(frozen=True)
class _Not:
    operand: _Node


@dataclass(frozen=True)
class _BoolOp:
    op: str  # "and" / "or"
    operands: tuple[_Node, ...]


_Node = _Comparison | _Not | _BoolOp


#: the deepest nesting of parentheses and "not"s a filter may have: the parser recurses once
#: per level, and a deeper filter would exhaust Python's stack (RecursionError) instead of
#: getting a syntax error; no real filter comes near it
MAX_NESTING = 100


def _syntax_error(expr: str, position: int, reason: str) -> ValueError:
    # the expression on a line of its own, so that the caret lines up whatever the prefix
    return ValueError(f"{reason} at position {position + 1}:\n    {expr}\n    {' ' * position}^")


def _tokens(expr: str) -> list[_Token]:
    out, position = [], 0
    while position < len(expr):
        match = _TOKEN_RE.match(expr, position)
        if match is None:
            char = expr[position]
            hint = {"=": " (compare with '==')", "&": " (write 'and')", "|": " (write 'or')", "!": " (write 'not')"}
            raise _syntax_error(expr, position, f"unexpected character {char!r}{hint.get(char, '')}")
        kind, text = match.lastgroup or "", match.group()
        if kind == "name" and text.lower() in _KEYWORDS:
            kind, text = "keyword", text.lower()
        if kind != "space":
            out.append(_Token(kind, text, position))
        position = match.end()
    out.append(_Token("end", "", len(expr)))
    return out


class _Parser:
    """Recursive descent over the module's grammar; one method per rule."""

    def __init__(self, expr: str):
        self.expr = expr
        self.tokens = _tokens(expr)
        self.index = 0
        self.depth = 0  # the open parentheses and "not"s around the current token

    @property
    def token(self) -> _Token:
        return self.tokens[self.index]

    def error(self, reason: str, token: _Token | None = None) -> ValueError:
        token = token or self.token
        found = "the end of the filter" if token.kind == "end" else repr(token.text)
        return _syntax_error(self.expr, token.position, f"{reason}, found {found}")

    def take(self, kind: str, text: str | None = None) -> _Token | None:
        token = self.token
        if token.kind == kind and (text is None or token.text == text):
            self.index += 1
            return token
        return None

    def parse(self) -> _Node:
        if self.token.kind == "end":
            raise self.error("empty filter: expected a comparison such as load_percent <= 40")
        node = self.disjunction()
        if self.token.kind != "end":
            raise self.error("expected 'and', 'or' or the end of the filter")
        return node

    def disjunction(self) -> _Node:
        operands = [self.conjunction()]
        while self.take("keyword", "or"):
            operands.append(self.conjunction())
        return operands[0] if len(operands) == 1 else _BoolOp("or", tuple(operands))

    def conjunction(self) -> _Node:
        operands = [self.negation()]
        while self.take("keyword", "and"):
            operands.append(self.negation())
        return operands[0] if len(operands) == 1 else _BoolOp("and", tuple(operands))

    def nest(self, token: _Token) -> None:
        """Enter one more level of nesting at ``token``; ValueError beyond MAX_NESTING."""
        self.depth += 1
        if self.depth > MAX_NESTING:
            raise _syntax_error(
                self.expr, token.position, f"the filter nests parentheses and 'not's deeper than {MAX_NESTING} levels"
            )

    def negation(self) -> _Node:
        token = self.take("keyword", "not")
        if token:
            self.nest(token)
            node: _Node = _Not(self.negation())
            self.depth -= 1
            return node
        return self.primary()

    def primary(self) -> _Node:
        token = self.take("punct", "(")
        if token:
            self.nest(token)
            node = self.disjunction()
            if not self.take("punct", ")"):
                raise self.error("expected ')'")
            self.depth -= 1
            return node
        return self.comparison()

    def comparison(self) -> _Comparison:
        name = self.take("name")
        if name is None:
            raise self.error("expected a label name")
        label = name.text.removeprefix(LABEL_PREFIX)
        if self.take("keyword", "not"):
            if self.token.kind != "keyword" or self.token.text != "in":
                raise self.error(f"expected 'in' after '{label} not'")
            self.index += 1
            return _Comparison(label, "not in", self.value_list(), name.position)
        if self.take("keyword", "in"):
            return _Comparison(label, "in", self.value_list(), name.position)
        op = self.take("operator")
        if op is None:
            raise self.error(f"expected a comparison (==, !=, <, <=, >, >=, in) after {label!r}")
        value_token = self.token
        value = self.value()
        if op.text in _ORDERING and value.number is None:
            raise _syntax_error(
                self.expr, value_token.position, f"{op.text!r} compares numbers; {value_token.text} is not a number"
            )
        return _Comparison(label, op.text, (value,), name.position)

    def value_list(self) -> tuple[_Literal, ...]:
        if not self.take("punct", "("):
            raise self.error("expected '(' to open the list of values after 'in'")
        values = [self.value()]
        while self.take("punct", ","):
            if self.token.kind == "punct" and self.token.text == ")":
                break
            values.append(self.value())
        if not self.take("punct", ")"):
            raise self.error("expected ',' or ')' in the list of values")
        return tuple(values)

    def value(self) -> _Literal:
        token = self.token
        if token.kind == "number":
            self.index += 1
            return _Literal(token.text, label_number(token.text))
        if token.kind == "string":
            self.index += 1
            text = re.sub(r"\\(.)", r"\1", token.text[1:-1])
            return _Literal(text, label_number(text))
        if token.kind == "name":
            raise self.error(f'expected a number or a quoted text value (e.g. "{token.text}")')
        raise self.error("expected a number or a quoted text value")


@dataclass(frozen=True)
class Where:
    """A parsed filter: ``text`` as written and ``labels``, the label names it uses (without
    the ``label.`` prefix, in order of first use). ``mask(frame)``: :func:`where_mask`."""

    text: str
    labels: tuple[str, ...]
    _root: _Node

    def mask(self, frame: pd.DataFrame) -> np.ndarray:
        """Boolean mask (n,) of the rows of ``frame`` the filter keeps."""
        known = sorted(c.removeprefix(LABEL_PREFIX) for c in frame.columns if str(c).startswith(LABEL_PREFIX))
        missing = [name for name in self.labels if f"{LABEL_PREFIX}{name}" not in frame.columns]
        if missing:
            listing = ", ".join(known) if known else "(none)"
            raise ValueError(f"unknown label {missing[0]!r} in {self.text!r}; the table's labels are: {listing}")
        return _evaluate(self._root, frame)


def parse_where(expr: str) -> Where:
    """Parse the filter ``expr`` (module docstring); ValueError pointing at the position of
    a syntax error."""
    if not isinstance(expr, str):
        raise TypeError(f"a filter is a string, got {type(expr).__name__}")
    root = _Parser(expr).parse()
    labels: dict[str, None] = {}

    def collect(node: _Node) -> None:
        if isinstance(node, _Comparison):
            labels.setdefault(node.label)
        elif isinstance(node, _Not):
            collect(node.operand)
        else:
            for operand in node.operands:
                collect(operand)

    collect(root)
    return Where(expr, tuple(labels), root)


def where_mask(frame: pd.DataFrame, expr: str | Where) -> np.ndarray:
    """The rows of ``frame`` that the filter ``expr`` keeps: bool array (n,).

    ``expr``: a filter string (module docstring) or a :class:`Where`. Raises ValueError for
    a syntax error (with its position) or a label the table does not have (naming it and
    listing the table's labels).
    """
    where = expr if isinstance(expr, Where) else parse_where(expr)
    return where.mask(frame)


def _evaluate(node: _Node, frame: pd.DataFrame) -> np.ndarray:
    if isinstance(node, _Comparison):
        return _compare(node, frame[f"{LABEL_PREFIX}{node.label}"])
    if isinstance(node, _Not):
        return ~_evaluate(node.operand, frame)
    parts = [_evaluate(operand, frame) for operand in node.operands]
    reduce = np.logical_and if node.op == "and" else np.logical_or
    return reduce.reduce(parts, axis=0) if parts else np.ones(len(frame), dtype=bool)


def _compare(node: _Comparison, column: pd.Series) -> np.ndarray:
    """The comparison on every row of ``column``, decided once per distinct value."""
    codes, uniques = pd.factorize(column, use_na_sentinel=True)
    # code -1 (a missing cell) is decided as the empty text, at position len(uniques)
    cells = [("" if value is None else str(value)) for value in uniques] + [""]
    decided = np.array([_decide(node, text) for text in cells], dtype=bool)
    return decided[np.where(codes < 0, len(uniques), codes)]


def _decide(node: _Comparison, text: str) -> bool:
    """Whether a cell holding ``text`` satisfies the comparison (module docstring rules)."""
    number = label_number(text)

    def equal(literal: _Literal) -> bool:
        if number is not None and literal.number is not None:
            return number == literal.number
        return text == literal.text

    if node.op in ("in", "not in"):
        found = any(equal(v) for v in node.values)
        return found if node.op == "in" else not found
    literal = node.values[0]
    if node.op == "==":
        return equal(literal)
    if node.op == "!=":
        return not equal(literal)
    if number is None or literal.number is None:
        return False
    return _ORDERING[node.op](number, literal.number)
