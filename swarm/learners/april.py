"""APRIL (active preference-based reinforcement learning, seed 1) and PPL, its non-active variant.

Each iteration (``next_query``):

1. fit the Ranking-SVM preference model on the archive's descriptors and ordering constraints;
2. self-train: CMA-ES in controller space, started at the current best's weights, each candidate
   evaluated by rollout -> behavioral descriptor -> acquisition score:
   - APRIL: the approximate expected utility of selection, AEUS (``swarm.learners.aeus``), which
     rewards candidates that are good *and* split the version space;
   - PPL: the model's expected utility ``<w, phi>`` alone;
3. return (best candidate found, current best) as the next query.

The teacher's answer (``tell``) adds the challenger to the archive with the ordering constraint and
makes it the new best when it wins.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from swarm.checks import check_count, check_number
from swarm.learners.aeus import AEUS
from swarm.learners.base import PreferenceLearner
from swarm.learners.problem import Candidate
from swarm.learners.selftrain import self_train

__all__ = ["APRIL", "PPL"]


class APRIL(PreferenceLearner):
    """APRIL with CMA-ES self-training.

    Args:
        C: Ranking-SVM slack penalty.
        popsize: CMA-ES population per generation (evaluated as one batch of rollouts).
        generations: CMA-ES generations of self-training per query.
        sigma0: CMA-ES initial step size in weight space. 0.1 was chosen on maze seeds 12-18
            (disjoint from the reproduction's seeds 0-9): 0.5, the first default, makes
            candidates practically new random controllers in 90 dimensions (a step of norm about
            4.7 against weights of norm about 6), and reached the exit on 0 of 5 of those seeds
            within 40 queries, against 2 of 5 for 0.1 and 0.2.
        normalize: AEUS with normalized version-space probabilities (see ``AEUS``).
        active: True for APRIL (AEUS), False for PPL (expected utility only).
        min_change: smallest L1 distance between a challenger's descriptor and the best's. A
            challenger that behaves like the best (same histogram) makes a query that carries no
            information about the preference model, yet AEUS can rank it first (its two
            version-space halves are the whole space); such candidates are passed over unless
            no candidate differs.
    """

    name = "april"

    def __init__(
        self,
        C: float = 1.0,
        popsize: int = 12,
        generations: int = 6,
        sigma0: float = 0.1,
        normalize: bool = False,
        active: bool = True,
        min_change: float = 0.05,
    ) -> None:
        self.C = C
        self.popsize = popsize
        self.generations = generations
        self.sigma0 = sigma0
        self.normalize = normalize
        self.active = active
        self.min_change = min_change

    def _check_params(self) -> None:
        check_count("popsize", self.popsize, 2)
        check_count("generations", self.generations, 1)
        check_number("sigma0", self.sigma0)
        check_number("C", self.C)
        check_number("min_change", self.min_change, strict=False)
        for name in ("normalize", "active"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")

    def _start(self) -> None:
        self.model_: AEUS | None = None

    def _new_model(self) -> AEUS:
        """The preference model fitted on the archive as it is now (nothing stored)."""
        a = self.archive_
        return AEUS(C=self.C, normalize=self.normalize).fit(
            a.descriptors,
            a.constraints,
            self._best_index(),
            weights=a.weights,
            ties=a.ties if a.n_ties else None,
            tie_weights=a.tie_weights if a.n_ties else None,
        )

    def _fit_model(self) -> AEUS:
        t0 = time.perf_counter()
        model = self._new_model()
        self.model_seconds_ += time.perf_counter() - t0
        self.model_ = model
        return model

    def _score(self, model: AEUS, phis: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        s = model.score(phis) if self.active else model.expected_utility(phis)
        self.model_seconds_ += time.perf_counter() - t0
        return s

    def _challenger(self) -> Candidate:
        model = self._fit_model()
        return self._self_train(self.problem_, lambda phis: self._score(model, phis))

    def _self_train(
        self, problem: Any, acquisition: Callable[[np.ndarray], np.ndarray]
    ) -> Candidate:
        """CMA-ES self-training from the current best, maximizing ``acquisition`` over the
        descriptors of ``problem``'s rollouts (anything with ``evaluate(thetas)``)."""
        return self_train(
            problem,
            self._best(),
            acquisition,
            self.rng_,
            sigma0=self.sigma0,
            popsize=self.popsize,
            generations=self.generations,
            min_change=self.min_change,
        )

    def utility_weights(self) -> np.ndarray | None:
        """The Ranking-SVM weights ``w`` on every answer so far, or None before the first.

        ``model_`` (and so `estimated_utility`) is fitted in `next_query`, before the answer to
        its pair; this fits the same model on the archive as it is now, the latest answer
        included, without storing it or changing any state (the fit draws no random numbers):
        it is what the next `next_query` will fit. `swarm.safety.deploy` certifies under it.
        """
        self._check_started()
        if self.best_index_ is None or not (self.archive_.n_constraints or self.archive_.n_ties):
            return None
        return np.array(self._new_model().w_, dtype=np.float64)

    def estimated_utility(self, phi: np.ndarray) -> float:
        model: AEUS | None = getattr(self, "model_", None)
        if model is None:
            return float("nan")
        return float(model.expected_utility(np.asarray(phi)[None])[0])


class PPL(APRIL):
    """Preference-based policy learning: APRIL without the active term."""

    name = "ppl"

    def __init__(
        self,
        C: float = 1.0,
        popsize: int = 12,
        generations: int = 6,
        sigma0: float = 0.1,
        min_change: float = 0.05,
    ) -> None:
        super().__init__(
            C=C,
            popsize=popsize,
            generations=generations,
            sigma0=sigma0,
            active=False,
            min_change=min_change,
        )
