"""The contract every preference learner follows, and the shared archive bookkeeping.

A learner alternates ``next_query()`` (self-train, then return the pair to show: a challenger and
the current best) and ``tell(verdict)`` (record the teacher's answer). Verdicts are about the pair
as returned: ``"a"`` prefers the challenger, ``"b"`` the incumbent, ``"tie"`` neither, ``"skip"``
no information.

scikit-learn's contract: ``__init__`` stores hyperparameters only; ``start`` creates the learned
state, in attributes ending with ``_``.
"""

from __future__ import annotations

import abc

import numpy as np

from swarm.learners.archive import Archive, _as_weight, _check_teacher
from swarm.learners.problem import Candidate, PolicySearchProblem

__all__ = ["PreferenceLearner", "VERDICTS", "check_descriptor_for"]

VERDICTS = ("a", "b", "tie", "skip")


class PreferenceLearner(abc.ABC):
    """Shared state: the archive of shown policies and constraints, the current best.

    Attributes (after ``start``):
        problem_: the policy-search problem.
        archive_: policies shown to the teacher, their descriptors, the ordering constraints.
        best_: the current best candidate pi_t.
        pending_: the (challenger, incumbent) pair awaiting an answer, or None.
        n_queries_: answers received.
        model_seconds_: wall time spent fitting and scoring the preference model.
    """

    name = "learner"
    #: descriptors whose phi is a histogram summing to 1, the only ones the learner's model
    #: holds for (None: any descriptor, the weights of ``parametric`` included)
    histogram_descriptors: tuple[str, ...] | None = None

    def start(self, problem: PolicySearchProblem, rng: np.random.Generator) -> PreferenceLearner:
        """Reset the learned state: the first query will compare two random policies.

        Raises:
            ValueError: a bad hyperparameter, or a descriptor the learner's model does not hold
                for (``histogram_descriptors``).
        """
        # problems other than PolicySearchProblem (tabular, standard RL) name no descriptor
        descriptor = getattr(problem, "descriptor", None)
        if descriptor is not None:
            check_descriptor_for(self, descriptor)
        self.check_params()  # before anything changes: a refused start keeps the previous state
        self.problem_ = problem
        self.rng_ = rng
        self.archive_ = Archive(theta_dim=problem.dim, descriptor_dim=problem.descriptor_dim)
        self.best_: Candidate | None = None
        self.best_index_: int | None = None
        self.pending_: tuple[Candidate, Candidate] | None = None
        self.n_queries_ = 0
        self.model_seconds_ = 0.0
        self._start()
        return self

    def check_params(self) -> PreferenceLearner:
        """Check the hyperparameters without doing any work (``start`` calls it too).

        Raises:
            ValueError: a hyperparameter of the wrong type or out of range, naming it.
        """
        self._check_params()
        return self

    def _check_params(self) -> None:  # noqa: B027  (an optional hook, empty by default)
        """Subclass hook: raise ValueError on a bad hyperparameter."""

    def _start(self) -> None:  # noqa: B027  (an optional hook, empty by default)
        """Subclass hook for extra state."""

    def next_query(self) -> tuple[Candidate, Candidate]:
        """The pair to show: (challenger, incumbent). The first is two random policies."""
        self._check_started()
        if self.pending_ is not None:
            return self.pending_
        if self.best_ is None:
            a, b = self.problem_.evaluate(self.problem_.random_thetas(self.rng_, 2))
            self.best_index_ = self.archive_.add_policy(b.theta, b.phi)
            self.best_ = b
            self.pending_ = (a, b)
        else:
            self.pending_ = (self._challenger(), self.best_)
        return self.pending_

    @abc.abstractmethod
    def _challenger(self) -> Candidate:
        """Self-train and return the candidate to compare with the current best."""

    def tell(self, verdict: str, teacher: str = "", weight: float = 1.0) -> PreferenceLearner:
        """Record the answer to the pending query."""
        self._check_started()
        if verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {verdict!r}")
        if self.pending_ is None:
            raise ValueError("tell() without a pending query: call next_query() first")
        # checked before anything changes: a refused answer leaves the query pending
        _check_teacher(teacher)
        _as_weight(weight, "weight")
        challenger, incumbent = self.pending_
        self.pending_ = None
        self.n_queries_ += 1
        ci = self.archive_.add_policy(challenger.theta, challenger.phi)
        bi = self._best_index()
        self.archive_.add_verdict(ci, bi, verdict, teacher=teacher, weight=weight)
        if verdict == "a":
            self.best_, self.best_index_ = challenger, ci
        self.archive_.set_best(self.best_index_)
        self._told(verdict, challenger)
        return self

    def _best(self) -> Candidate:
        """The current best pi_t, for the hooks that run once there is one (``_challenger``)."""
        if self.best_ is None:
            raise RuntimeError(
                f"{type(self).__name__} has no best policy yet: call next_query() first"
            )
        return self.best_

    def _best_index(self) -> int:
        """The archive index of the current best pi_t (see :meth:`_best`)."""
        if self.best_index_ is None:
            raise RuntimeError(
                f"{type(self).__name__} has no best policy yet: call next_query() first"
            )
        return self.best_index_

    def _told(self, verdict: str, challenger: Candidate) -> None:  # noqa: B027  (optional hook)
        """Subclass hook after an answer is recorded."""

    def estimated_utility(self, phi: np.ndarray) -> float:
        """The learner's own estimate of a descriptor's utility (nan if it has no model)."""
        return float("nan")

    def _check_started(self) -> None:
        if not hasattr(self, "archive_"):
            raise ValueError(
                f"{type(self).__name__} is not started: call start(problem, rng) first"
            )


def check_descriptor_for(learner: PreferenceLearner, descriptor: str) -> None:
    """Raise ValueError when ``learner``'s model does not hold for ``descriptor``."""
    allowed = learner.histogram_descriptors
    if allowed is not None and descriptor not in allowed:
        raise ValueError(
            f"learner {learner.name!r} models histogram descriptors {list(allowed)}, "
            f"got {descriptor!r}"
        )
