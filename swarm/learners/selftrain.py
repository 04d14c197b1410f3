"""Self-training: CMA-ES in controller space, maximizing an acquisition over demonstrations.

APRIL, PPL and IBPS all find their next challenger this way: CMA-ES (the ``cma`` package) is
started at the current best's weights, each generation's ``popsize`` candidates are rolled out as
one batch, scored by the learner's acquisition on their descriptors, and the best-scoring
candidate seen over all generations is returned. Candidates whose descriptor is within
``min_change`` (L1) of the best's are passed over unless no candidate differs: a query comparing
two identical histograms says nothing about the preference model, yet an acquisition can rank
it first.
"""

from __future__ import annotations

from collections.abc import Callable

import cma
import numpy as np

from swarm.learners.problem import Candidate, PolicySearchProblem

__all__ = ["self_train"]


def self_train(
    problem: PolicySearchProblem,
    incumbent: Candidate,
    acquisition: Callable[[np.ndarray], np.ndarray],
    rng: np.random.Generator,
    *,
    sigma0: float,
    popsize: int,
    generations: int,
    min_change: float = 0.0,
) -> Candidate:
    """The candidate with the highest ``acquisition`` found by CMA-ES around ``incumbent``.

    Args:
        problem: evaluates controller weights into candidates.
        incumbent: the current best (CMA-ES's start, and the reference of ``min_change``).
        acquisition: scores descriptors ``(k, d) -> (k,)``, higher is better.
        rng: seeds CMA-ES.
        sigma0: CMA-ES initial step size in weight space.
        popsize: candidates per generation (one batch of rollouts).
        generations: CMA-ES generations.
        min_change: smallest L1 distance of an informative candidate's descriptor to the best's.
    """
    es = cma.CMAEvolutionStrategy(
        incumbent.theta,
        sigma0,
        {
            "popsize": popsize,
            "seed": int(rng.integers(1, 2**31 - 1)),
            "verbose": -9,
            "maxiter": generations,
            "tolfun": 0.0,
            "tolx": 0.0,
            "tolflatfitness": 10**9,
        },
    )
    best: Candidate | None = None
    best_key = (False, -np.inf)
    for _ in range(generations):
        xs = es.ask()
        cands = problem.evaluate(np.asarray(xs))
        phis = np.stack([c.phi for c in cands])
        scores = np.asarray(acquisition(phis), dtype=np.float64)
        differs = np.abs(phis - incumbent.phi).sum(axis=1) >= min_change
        # CMA-ES climbs the acquisition among informative candidates: a duplicate of the best
        # ranks below every candidate that differs
        floor = (
            np.nanmin(scores) - 1.0 - np.nanmax(np.abs(scores))
            if np.isfinite(scores).any()
            else -1.0
        )
        fitness = np.where(differs & np.isfinite(scores), scores, floor)
        es.tell(xs, list(-fitness))
        # the best-scoring informative candidate, else (none differs) the best-scoring one
        scorable = np.isfinite(scores)
        pool = np.flatnonzero(differs & scorable)
        if pool.size == 0:
            pool = np.flatnonzero(scorable)
        if pool.size == 0:
            continue
        i = int(pool[np.argmax(scores[pool])])
        key = (bool(differs[i]), float(scores[i]))
        if key > best_key:
            best, best_key = cands[i], key
    if best is None:
        raise RuntimeError("self-training produced no scorable candidate (every score was nan)")
    return best
