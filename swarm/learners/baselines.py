"""The published baselines, run by the same harness as APRIL.

- ``ExpertOnly``: evolution with the teacher as the only selection: a (1+1)-ES whose every
  offspring is shown to the teacher against the current best (no preference model). Step size by
  the 1/5th success rule.
- ``NoveltySearch``: novelty search in descriptor space (Lehman & Stanley): each iteration mutates
  members of the novelty archive, keeps the most novel offspring (mean distance to its k nearest
  archived descriptors) and shows it to the teacher against the best; the teacher's answers only
  decide which policy is the best so far, they do not steer the search.
- ``RandomQueries``: a fresh random controller against the best at every query.
"""

from __future__ import annotations

import math

import numpy as np

from swarm.checks import check_count, check_number
from swarm.learners.base import PreferenceLearner
from swarm.learners.problem import Candidate

__all__ = ["ExpertOnly", "NoveltySearch", "RandomQueries"]


class ExpertOnly(PreferenceLearner):
    """(1+1)-ES with teacher selection.

    Args:
        sigma0: initial mutation step in weight space.
        sigma_min: floor of the step size.
    """

    name = "expert-only"

    def __init__(self, sigma0: float = 0.5, sigma_min: float = 1e-3) -> None:
        self.sigma0 = sigma0
        self.sigma_min = sigma_min

    def _check_params(self) -> None:
        check_number("sigma0", self.sigma0)
        check_number("sigma_min", self.sigma_min)

    def _start(self) -> None:
        self.sigma_ = float(self.sigma0)

    def _challenger(self) -> Candidate:
        theta = self._best().theta + self.sigma_ * self.rng_.standard_normal(self.problem_.dim)
        return self.problem_.evaluate(theta[None])[0]

    def _told(self, verdict: str, challenger: Candidate) -> None:
        if self.n_queries_ <= 1:
            return
        # 1/5th success rule: the step size is stable at a 20 % success rate
        if verdict == "a":
            self.sigma_ *= math.exp(0.8 / 3)
        elif verdict == "b":
            self.sigma_ *= math.exp(-0.2 / 3)
        self.sigma_ = max(self.sigma_, self.sigma_min)


class NoveltySearch(PreferenceLearner):
    """Novelty search in descriptor space.

    Args:
        popsize: offspring evaluated per query.
        sigma: mutation step in weight space.
        k: neighbours in the novelty measure.
    """

    name = "novelty"

    def __init__(self, popsize: int = 12, sigma: float = 0.5, k: int = 10) -> None:
        self.popsize = popsize
        self.sigma = sigma
        self.k = k

    def _check_params(self) -> None:
        check_count("popsize", self.popsize, 1)
        check_number("sigma", self.sigma)
        check_count("k", self.k, 1)

    def _start(self) -> None:
        self.novel_thetas_: list[np.ndarray] = []
        self.novel_phis_: list[np.ndarray] = []

    def _novelty(self, phis: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Mean distance to the k nearest rows of ``ref``, which holds ``phis`` themselves: the
        zero distance to self is dropped."""
        d = np.linalg.norm(phis[:, None] - ref[None], axis=-1)
        k = min(self.k, ref.shape[0] - 1)
        return np.sort(d, axis=1)[:, 1 : k + 1].mean(axis=1)

    def _challenger(self) -> Candidate:
        if not self.novel_thetas_:
            best = self._best()
            self.novel_thetas_.append(best.theta)
            self.novel_phis_.append(best.phi)
        parents = self.rng_.integers(0, len(self.novel_thetas_), size=self.popsize)
        thetas = np.stack([self.novel_thetas_[p] for p in parents])
        thetas = thetas + self.sigma * self.rng_.standard_normal(thetas.shape)
        cands = self.problem_.evaluate(thetas)
        phis = np.stack([c.phi for c in cands])
        ref = np.vstack([np.stack(self.novel_phis_), phis])
        nov = self._novelty(phis, ref)
        i = int(np.argmax(nov))
        self.novel_thetas_.append(cands[i].theta)
        self.novel_phis_.append(cands[i].phi)
        return cands[i]


class RandomQueries(PreferenceLearner):
    """A new random controller against the best at every query."""

    name = "random"

    def _challenger(self) -> Candidate:
        return self.problem_.evaluate(self.problem_.random_thetas(self.rng_, 1))[0]
