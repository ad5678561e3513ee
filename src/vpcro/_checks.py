"""Checks on numbers read from files and arguments, shared by every loader."""

from __future__ import annotations

import math


def is_finite_number(x: object) -> bool:
    """True for a finite int or float; False for bools, NaN, infinities, and integers too large
    for a float."""
    if not isinstance(x, (int, float)) or isinstance(x, bool):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def is_positive(x: object) -> bool:
    """True for a finite number greater than zero."""
    return is_finite_number(x) and x > 0  # type: ignore[operator]
