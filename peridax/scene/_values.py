"""The building blocks of the scene schema: a key, a table, and the checkers of values (each returns ``None`` or what is allowed)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ..model import INFLUENCES, polyline_problem

REQUIRED = object()
OPTIONAL = None  # a key without a default: absent from the filled scene when not given


@dataclass(frozen=True)
class Key:
    """One leaf: ``check(value)`` returns ``None`` when the value is allowed, else what is allowed."""

    check: Callable[[Any], str | None]
    doc: str
    default: Any = REQUIRED


@dataclass(frozen=True)
class Table:
    keys: dict[str, Any]
    doc: str
    required: bool = False
    array: bool = False  # an array of tables ([[name]])
    one_of: tuple[str, ...] = field(default=())  # exactly one of these sub-tables (material / calibration)


# -- leaf checks: each returns the allowed-values text when the value is wrong ------------------------


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def number(low: float = -math.inf, high: float = math.inf, *, open_low: bool = False, open_high: bool = False):
    lo, hi = ("(" if open_low else "["), (")" if open_high else "]")
    text = f"a finite number in {lo}{low:g}, {high:g}{hi}"

    def check(v):
        if not is_number(v) or not math.isfinite(v):
            return text
        if v < low or v > high or (open_low and v == low) or (open_high and v == high):
            return text
        return None

    return check


def positive(v):
    return number(0.0, open_low=True)(v) and "a finite number > 0"


def bound_or_off(v):
    """A health limit: a finite number > 0, or ``inf`` (off)."""
    return None if is_number(v) and v == math.inf else positive(v) and "a finite number > 0, or inf (off)"


def integer(low: int, high: int | None = None):
    text = f"an integer >= {low}" + (f" and <= {high}" if high is not None else "")
    return lambda v: None if isinstance(v, int) and not isinstance(v, bool) and v >= low and (high is None or v <= high) else text


def choice(*allowed: str):
    return lambda v: None if v in allowed else "one of " + ", ".join(map(repr, allowed))


def string(v):
    return None if isinstance(v, str) else "a string"


def boolean(v):
    return None if isinstance(v, bool) else "true or false"


def pair(item: Callable[[Any], str | None], what: str):
    return lambda v: (
        None if isinstance(v, list) and len(v) == 2 and all(item(x) is None for x in v) else f"a pair [a, b] of {what}"
    )


def choices_list(*allowed: str):
    text = "a list of names from " + ", ".join(map(repr, allowed))
    return lambda v: None if isinstance(v, list) and all(x in allowed for x in v) and len(set(v)) == len(v) else text


def numbers_list(v):
    return None if isinstance(v, list) and all(is_number(x) and math.isfinite(x) for x in v) else "a list of finite numbers"


def polyline(v):
    """A polyline as :func:`peridax.model._segments.polyline_problem` says (the one parser of notches and pre-cracks)."""
    if isinstance(v, list) and any(isinstance(p, list) and any(isinstance(c, bool) for c in p) for p in v):
        return polyline_problem([])  # true / false are no coordinates
    return polyline_problem(v)


def list_of(item: Callable[[Any], str | None], what: str):
    def check(v):
        if not isinstance(v, list):
            return f"a list of {what}"
        wrong = next(((i, w) for i, w in enumerate(map(item, v)) if w), None)
        return None if wrong is None else f"a list of {what} (item {wrong[0]} must be {wrong[1]})"

    return check


def rectangle(v):
    ok = isinstance(v, list) and len(v) == 4 and all(is_number(c) and math.isfinite(c) for c in v)
    return None if ok and v[0] < v[2] and v[1] < v[3] else "[x0, y0, x1, y1] (m) with x0 < x1, y0 < y1"


def disk(v):
    ok = isinstance(v, list) and len(v) == 3 and all(is_number(c) and math.isfinite(c) for c in v)
    return None if ok and v[2] > 0 else "[cx, cy, r] (m) with r > 0"


def polygon(v):
    wrong = polyline(v)
    return wrong if wrong else (None if len(v) >= 3 else "at least 3 vertices [x, y] (m)")


polylines = list_of(polyline, "polylines [[x, y], ...] (m)")


def npy_path(v):
    return None if isinstance(v, str) and v.endswith(".npy") else "a path to a .npy file (relative to the scene file)"


def influence(v):
    """A name of :data:`peridax.model.INFLUENCES`, or polynomial coefficients of ``J(q)``."""
    if (isinstance(v, str) and v in INFLUENCES) or (v and numbers_list(v) is None):
        return None
    return ", ".join(map(repr, INFLUENCES)) + " or a list of polynomial coefficients [c0, c1, ...] of J(q)"
