"""Checks shared by the value objects: each raises the caller's error class naming the field."""

from __future__ import annotations

import math


def finite_in_range(error, field: str, value, low: float, high: float, unit: str = "") -> float:
    """Return ``value`` as float if it is a finite number in ``[low, high]``, else raise ``error``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise error(f"{field}: expected a number in [{low:g}, {high:g}]{unit}, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(x) or not (low <= x <= high):
        raise error(f"{field}: {value!r} is outside the accepted range [{low:g}, {high:g}]{unit}")
    return x


def one_of(error, field: str, value, accepted: tuple) -> object:
    if value not in accepted:
        raise error(f"{field}: {value!r} is not one of {', '.join(map(repr, accepted))}")
    return value
