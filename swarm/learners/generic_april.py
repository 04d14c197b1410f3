"""A small generic APRIL / PPL loop over an abstract policy-search problem (seed 1, "APRIL").

The problem is anything with ``dim`` (D, the number of policy parameters) and
``evaluate(params (K, D)) -> (descriptors (K, d), utilities (K,))``; the utilities are the hidden
ones and are read only by the simulated teacher and for reporting, never by the learner.

Loop (:func:`run_april`):

1. two policies drawn ``N(0, init_scale^2 I)``; the teacher compares them; the winner is the best
   ``pi_t`` (a tie or skip keeps the first);
2. each query: fit :class:`~swarm.learners.aeus.AEUS` on the archive's descriptors and
   constraints; self-train by CMA-ES (the ``cma`` package) started at ``pi_t``'s parameters,
   ``generations`` generations of ``popsize`` candidates, each scored by AEUS (APRIL) or by
   ``<w, phi>`` with the base Ranking-SVM solution (PPL, ``active=False``); the best-scoring
   candidate over all generations whose descriptor differs from ``pi_t``'s by more than
   ``min_change`` (L1) is the challenger (if none differs, the best-scoring one);
3. the teacher (an :class:`~teachers.error_models.ErrorModel`) sees the two hidden utilities and
   answers ``a`` (challenger better), ``b``, ``tie`` or ``skip``; the challenger joins the archive
   with the constraint (winner, loser), or a tie pair; on ``a`` it becomes ``pi_t``.

The result records the hidden utility of ``pi_t`` after the initial comparison and after every
query (``n_queries + 1`` values).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import cma
import numpy as np
from numpy.typing import NDArray

from swarm.learners.aeus import AEUS
from teachers.error_models import ErrorModel

__all__ = ["AprilResult", "PreferenceProblem", "run_april"]


class PreferenceProblem(Protocol):
    """What :func:`run_april` needs of a problem."""

    dim: int

    def evaluate(
        self, params: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Descriptors (K, d) and hidden utilities (K,) of params (K, D)."""
        ...


@dataclass(frozen=True)
class AprilResult:
    """One run.

    Attributes:
        best_utility: (n_queries + 1,) hidden utility of the best after the initial comparison and
            after each query.
        best_params: (D,) parameters of the final best.
        errors: number of answers contradicting the hidden utilities (ties/skips not counted).
        verdicts: the teacher's answers, in order (the initial comparison first).
    """

    best_utility: NDArray[np.float64]
    best_params: NDArray[np.float64]
    errors: int
    verdicts: tuple[str, ...]


def run_april(
    problem: PreferenceProblem,
    teacher: ErrorModel,
    rng: np.random.Generator,
    *,
    n_queries: int,
    active: bool = True,
    C: float = 1.0,
    sigma0: float = 0.5,
    popsize: int = 8,
    generations: int = 4,
    init_scale: float = 1.0,
    min_change: float = 1e-9,
) -> AprilResult:
    """Run APRIL (``active=True``) or PPL (``active=False``) for ``n_queries`` queries.

    Args:
        problem: the policy-search problem (module docstring).
        teacher: the simulated teacher's error model, on the problem's utility scale.
        rng: the run's only source of randomness (initial policies, CMA-ES seeds, teacher).
        n_queries: queries after the initial comparison, >= 0.
        active: AEUS acquisition (APRIL) or the expected utility ``<w, phi>`` (PPL).
        C: Ranking-SVM slack penalty.
        sigma0: CMA-ES initial step size in parameter space.
        popsize: CMA-ES candidates per generation, >= 2.
        generations: CMA-ES generations per query, >= 1.
        init_scale: standard deviation of the two initial policies' parameters.
        min_change: smallest L1 distance of a challenger's descriptor to the best's.

    Returns:
        The :class:`AprilResult`.
    """
    if int(n_queries) != n_queries or n_queries < 0:
        raise ValueError(f"n_queries must be an integer >= 0, got {n_queries!r}")
    if popsize < 2 or generations < 1:
        raise ValueError(f"need popsize >= 2 and generations >= 1, got {popsize}, {generations}")
    D = int(problem.dim)
    params = [p for p in init_scale * rng.standard_normal((2, D))]
    d0, u0 = problem.evaluate(np.array(params))
    descs = [d0[0], d0[1]]
    utils = [float(u0[0]), float(u0[1])]
    constraints: list[tuple[int, int]] = []
    ties: list[tuple[int, int]] = []
    verdicts: list[str] = []
    errors = 0

    def ask(i: int, j: int) -> str:
        nonlocal errors
        v = teacher.sample(utils[i], utils[j], rng)
        verdicts.append(v)
        if v == "a":
            constraints.append((i, j))
            errors += utils[i] < utils[j]
        elif v == "b":
            constraints.append((j, i))
            errors += utils[j] < utils[i]
        elif v == "tie":
            ties.append((i, j))
        return v

    best = 1 if ask(1, 0) == "a" else 0
    history = [utils[best]]
    aeus = AEUS(C=C)
    for _ in range(int(n_queries)):
        aeus.fit(
            np.array(descs),
            np.array(constraints, dtype=np.int64).reshape(-1, 2),
            best,
            ties=np.array(ties, dtype=np.int64).reshape(-1, 2) if ties else None,
        )
        acq = aeus.score if active else aeus.expected_utility
        es = cma.CMAEvolutionStrategy(
            params[best],
            sigma0,
            {"popsize": popsize, "seed": int(rng.integers(1, 2**31 - 1)), "verbose": -9},
        )
        pick: tuple[float, NDArray[np.float64], NDArray[np.float64], float] | None = None
        fallback = pick
        for _g in range(int(generations)):
            X = np.array(es.ask())
            dX, uX = problem.evaluate(X)
            s = acq(dX)
            es.tell(list(X), list(-s))
            far = np.abs(dX - descs[best]).sum(axis=1) > min_change
            for k in np.argsort(-s):
                item = (float(s[k]), X[k], dX[k], float(uX[k]))
                if fallback is None or item[0] > fallback[0]:
                    fallback = item
                if far[k]:
                    if pick is None or item[0] > pick[0]:
                        pick = item
                    break
        chosen = pick if pick is not None else fallback
        assert chosen is not None  # generations >= 1 and popsize >= 2: fallback was set
        _, x, dx, ux = chosen
        params.append(np.asarray(x, dtype=np.float64))
        descs.append(dx)
        utils.append(ux)
        new = len(params) - 1
        if ask(new, best) == "a":
            best = new
        history.append(utils[best])
    return AprilResult(np.array(history), params[best].copy(), int(errors), tuple(verdicts))
