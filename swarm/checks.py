"""Argument checks shared across ``swarm`` (learners, safety): each error names the argument,
says what was expected and what came."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["check_count", "check_number"]


def check_number(name: str, value: object, *, low: float = 0.0, strict: bool = True) -> float:
    """``value`` as a finite real number ``> low`` (``>= low`` when not ``strict``); numpy
    numbers accepted.

    Raises:
        ValueError: not a number (booleans and strings included), not finite, or out of range.
    """
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float | np.integer | np.floating)
        or not math.isfinite(value)
        or not (value > low if strict else value >= low)
    ):
        raise ValueError(
            f"{name} must be a finite number {'>' if strict else '>='} {low:g}, got {value!r}"
        )
    return float(value)


def check_count(name: str, value: object, low: int) -> int:
    """``value`` as an ``int`` ``>= low`` (numpy integers accepted, booleans refused).

    Raises:
        ValueError: not an integer, or below ``low``.
    """
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)
