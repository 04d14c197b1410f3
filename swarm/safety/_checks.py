"""Argument checks shared by the safety modules; each error says what was expected and what came."""

from __future__ import annotations

import numpy as np


def check_int(name: str, value: object, minimum: int) -> int:
    """``value`` as an int (numpy integers accepted, bools not), ``>= minimum``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def check_delta(delta: object) -> float:
    """A failure probability in ``(0, 1)``: a real number (numpy ones accepted; strings and
    bools refused, as every other number here)."""
    if isinstance(delta, bool) or not isinstance(delta, int | float | np.integer | np.floating):
        raise ValueError(f"delta must be a number in (0, 1), got {delta!r}")
    d = float(delta)
    if not (0.0 < d < 1.0):
        raise ValueError(f"delta must be in (0, 1), got {delta!r}")
    return d


def check_rng(rng: object, name: str = "rng") -> np.random.Generator:
    """The one explicit generator: a ``numpy.random.Generator`` (seeds and ``None`` refused, so
    that a run's randomness is never drawn from a hidden or global source)."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError(
            f"{name} must be a numpy.random.Generator (e.g. np.random.default_rng(0)), "
            f"got {type(rng).__name__}"
        )
    return rng
