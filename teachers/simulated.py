"""Simulated teachers: a hidden utility plus an error model, with their own random stream.

A `SimulatedTeacher` computes the true utilities J(a), J(b) of the two demonstrations with the
scenario's hidden utility and answers through its `ErrorModel`, drawing from its own seeded
``np.random.Generator``: the same seed and the same queries give the same answers. It keeps the
ground truth a learner never sees: how many answers contradicted the true strict order.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable

import numpy as np

from protocol.demonstration import Demonstration
from teachers.base import Teacher, Verdict
from teachers.error_models import ErrorModel

__all__ = ["SimulatedTeacher"]

_FORBIDDEN_ID_CHARS = frozenset("/*$?# \t\n")


class SimulatedTeacher(Teacher):
    """A teacher that judges by a hidden utility through an error model.

    Args:
        teacher_id: the teacher's name, non-empty, without ``/ * $ ? #`` or whitespace (it is
            one chunk of a Zenoh key expression).
        utility: the hidden utility J(demonstration), utility units, finite.
        model: the error model answers are drawn from.
        seed: seed of the teacher's own generator, an int >= 0.
        step_utility: optional per-step utilities of a demonstration, an ``(H,)`` array summing
            to its J; given to the model as ``steps`` (only myopic `BPref` uses them).

    Attributes:
        teacher_id, utility, model, seed, step_utility: as given.
        n_queries: queries answered so far; also the ``t`` passed to the model for the next one.
        n_errors: answers ``a`` when J(b) > J(a), or ``b`` when J(a) > J(b).
        n_ties: ``tie`` answers (on any pair).
        n_skips: ``skip`` answers (on any pair).
        n_strict: queries whose two utilities differed.
    """

    utility: Callable[[Demonstration], float]
    model: ErrorModel
    seed: int
    step_utility: Callable[[Demonstration], np.ndarray] | None
    n_queries: int
    n_errors: int
    n_ties: int
    n_skips: int
    n_strict: int
    _rng: np.random.Generator

    def __init__(
        self,
        teacher_id: str,
        utility: Callable[[Demonstration], float],
        model: ErrorModel,
        seed: int,
        *,
        step_utility: Callable[[Demonstration], np.ndarray] | None = None,
    ) -> None:
        if not isinstance(teacher_id, str) or not teacher_id:
            raise ValueError(f"teacher_id must be a non-empty string, got {teacher_id!r}")
        if set(teacher_id) & _FORBIDDEN_ID_CHARS:
            raise ValueError(
                f"teacher_id must not contain any of '/*$?#' or whitespace, got {teacher_id!r}"
            )
        if not isinstance(model, ErrorModel):
            raise ValueError(f"model must be an ErrorModel, got {type(model).__name__}")
        if not callable(utility):
            raise ValueError(f"utility must be callable, got {type(utility).__name__}")
        if step_utility is not None and not callable(step_utility):
            raise ValueError(f"step_utility must be callable, got {type(step_utility).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise ValueError(f"seed must be an int >= 0, got {seed!r}")
        self.teacher_id = teacher_id
        self.utility = utility
        self.model = model
        self.seed = int(seed)
        self.step_utility = step_utility
        self._rng = np.random.default_rng(self.seed)
        self.n_queries = 0
        self.n_errors = 0
        self.n_ties = 0
        self.n_skips = 0
        self.n_strict = 0

    def _utility(self, demo: Demonstration) -> float:
        value = float(self.utility(demo))
        if not math.isfinite(value):
            raise ValueError(
                f"utility of demonstration {demo.policy!r} must be finite, got {value!r}"
            )
        return value

    def judge(self, a: Demonstration, b: Demonstration) -> Verdict:
        """Answer one query: J(a) and J(b) by the hidden utility, then one draw of the model."""
        ja, jb = self._utility(a), self._utility(b)
        steps = None
        if self.step_utility is not None:
            steps = (np.asarray(self.step_utility(a)), np.asarray(self.step_utility(b)))
        verdict = self.model.sample(ja, jb, self._rng, t=self.n_queries, steps=steps)
        self.n_queries += 1
        if ja != jb:
            self.n_strict += 1
        if (verdict == "a" and jb > ja) or (verdict == "b" and ja > jb):
            self.n_errors += 1
        elif verdict == "tie":
            self.n_ties += 1
        elif verdict == "skip":
            self.n_skips += 1
        return verdict

    @property
    def error_rate(self) -> float:
        """``n_errors / n_queries`` (what `expected_error_rate` predicts); nan before any query."""
        return self.n_errors / self.n_queries if self.n_queries else math.nan

    def stats(self) -> dict[str, str | int | float]:
        """The teacher's counters: ``teacher_id``, ``queries``, ``errors``, ``ties``, ``skips``,
        ``strict`` and ``error_rate`` (nan before any query)."""
        return {
            "teacher_id": self.teacher_id,
            "queries": self.n_queries,
            "errors": self.n_errors,
            "ties": self.n_ties,
            "skips": self.n_skips,
            "strict": self.n_strict,
            "error_rate": self.error_rate,
        }

    def __repr__(self) -> str:
        return (
            f"SimulatedTeacher(teacher_id={self.teacher_id!r}, model={self.model!r}, "
            f"seed={self.seed}, queries={self.n_queries})"
        )
