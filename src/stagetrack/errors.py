"""The one exception type for bad input: its message names the file, the field and what was expected.

Also what constructors use to check their numeric parameters in one line each (:func:`check_ranges`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple


class DataError(ValueError):
    """Input that stagetrack cannot use; the message says where and why."""


class Range(NamedTuple):
    """What a parameter's value must satisfy, and the words that say so in an error."""

    holds: Callable[[Any], bool]
    words: str


def _number(value: Any) -> bool:
    """A finite real number (numpy's too), not a bool."""
    try:
        return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    except OverflowError:  # an int too large for a float
        return False


def _integer(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


POSITIVE = Range(lambda v: _number(v) and v > 0, "a number > 0")
NON_NEGATIVE = Range(lambda v: _number(v) and v >= 0, "a number >= 0")
FRACTION = Range(lambda v: _number(v) and 0 <= v <= 1, "a number in [0, 1]")
BELOW_ONE = Range(lambda v: _number(v) and 0 <= v < 1, "a number in [0, 1)")
PROBABILITY = Range(lambda v: _number(v) and 0 < v <= 1, "a number in (0, 1]")
COUNT = Range(lambda v: _integer(v) and v >= 1, "an integer >= 1")
COUNT_OR_ZERO = Range(lambda v: _integer(v) and v >= 0, "an integer >= 0")


def check_ranges(owner: str, params: Mapping[str, Any], ranges: Mapping[str, Range]) -> None:
    """A one-line DataError for the first of ``params`` whose value is outside its range in ``ranges``.

    Checked where the parameters are given, so that a bad one is not found by torch or numpy
    later, as a traceback from inside training. Parameters without a range, and ranges of
    parameters not given, are not checked.
    """
    for name, allowed in ranges.items():
        if name in params and not allowed.holds(params[name]):
            raise DataError(f"{owner}: parameter {name!r} must be {allowed.words}, got {params[name]!r}")
