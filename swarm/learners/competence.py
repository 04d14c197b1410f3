"""Per-teacher competence: a posterior over each teacher's delta, and teacher selection.

Seed 1, "Identifying the expert's error model": delta is "estimated in each iteration, with uniform
prior on [0, M]". Here each teacher gets a posterior on a grid of deltas in ``[0, M_max]`` plus one
extra hypothesis, "random": a teacher whose answers do not depend on the utilities at all
(``P = 1/2`` whatever ``z``), with prior mass ``p_random_prior``.

The evidence is computed from the learner's belief about utilities at the time of the answer: for
the pair ``(a, b)`` every particle ``w_i`` of an :class:`~swarm.learners.ibps.IBPS` posterior gives
a gap ``z_i = <w_i, phi_a - phi_b>``, and

    P(verdict a | delta) = sum_i weight_i P_N(z_i | delta)

(the seed's piecewise-linear model). This is computed exactly for every grid delta at once by
sorting the ``z_i`` and reading cumulative sums, ``O(N log N + G log N)``. A ``b`` verdict has
probability ``1 - P(a | delta)``; a ``tie`` is half a vote each way,
``sqrt(P(a | delta) P(b | delta))`` (the same convention as IBPS); a ``skip`` is no evidence. The
log-likelihoods are accumulated per teacher, with an optional exponential forgetting ``decay`` (the
seed's second option: the teacher's delta may drift).

Call :meth:`CompetenceEstimator.refresh` once per iteration to re-evaluate all of a teacher's past
answers under the current belief (early answers, judged against a vague belief, otherwise keep
looking noisy). With ``leave_one_out=True`` each answer is judged by the belief with that answer
divided out (its cavity), so no answer explains itself; on a pair several teachers answered this
scores each teacher by its agreement with the others (Dawid-Skene-like, with the belief as the
prior on the latent truth). :meth:`CompetenceEstimator.competence_information` is the expected
information an answer gives about a teacher's error model: it picks calibration queries. Deltas are in the belief's utility units (see "Scale" in
:mod:`swarm.learners.ibps`): a sphere prior keeps them comparable.

Call :meth:`CompetenceEstimator.observe` with the belief *before* the answer is added to it:
otherwise the answer explains itself and every teacher looks competent.

The estimate feeds back into learning and querying: :meth:`CompetenceEstimator.response_model`
returns a :class:`~swarm.learners.ibps.DeltaMixtureModel` (this teacher's delta posterior and its
probability of answering at random) to pass to :meth:`IBPS.update`, and
:meth:`CompetenceEstimator.expected_information` is the mutual information between the teacher's
answer and ``w`` (BALD), used to route a query to the most useful teacher.

Known failure mode (measured, see the tests): when the belief goes wrong early, a competent
teacher's correct answers look like errors, it is judged random, its answers stop counting and
the belief stays wrong: the seed's "cumulative disadvantage". It happened in 1 of 8 seeds of a
stream alternating an expert and a random teacher.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterable
from typing import Any, Generic, TypeVar

import numpy as np

from swarm.learners.ibps import IBPS, DeltaMixtureModel, _vector

__all__ = [
    "CompetenceEstimator",
    "expected_piecewise_likelihood",
    "response_model_from_competence",
]

_VERDICTS = ("a", "b", "tie", "skip")
_FLOOR = 1e-12
#: a teacher id: any hashable (one estimator uses one kind, e.g. ``str``)
TeacherT = TypeVar("TeacherT", bound=Hashable)


def expected_piecewise_likelihood(z: Any, weights: Any, deltas: Any) -> np.ndarray:
    """``sum_i weights[i] P_N(z[i] | delta)`` for every delta of a grid, exactly.

    Args:
        z: ``(N,)`` utility gaps ``<w_i, phi_a - phi_b>``, finite.
        weights: ``(N,)`` non-negative weights summing to 1.
        deltas: ``(G,)`` deltas ``>= 0`` (``delta = 0`` is the noiseless step, 1/2 at ``z = 0``).

    Returns:
        ``(G,)`` probabilities that the first policy is preferred, in ``[0, 1]``.
    """
    z = np.asarray(z, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    g = np.asarray(deltas, dtype=np.float64)
    if z.ndim != 1 or w.shape != z.shape:
        raise ValueError(f"z and weights must have equal shapes (N,), got {z.shape} and {w.shape}")
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(w))):
        raise ValueError("z and weights must be finite")
    if g.ndim != 1 or not (np.all(np.isfinite(g)) and np.all(g >= 0.0)):
        raise ValueError(f"deltas must be a (G,) array of finite values >= 0, got shape {g.shape}")
    order = np.argsort(z)
    zs, ws = z[order], w[order]
    cw = np.concatenate([[0.0], np.cumsum(ws)])
    cwz = np.concatenate([[0.0], np.cumsum(ws * zs)])
    total = cw[-1]
    lo = np.searchsorted(zs, -g, side="left")  # first index with z >= -delta
    hi = np.searchsorted(zs, g, side="right")  # first index with z > delta
    above = total - cw[hi]
    mid_w = cw[hi] - cw[lo]
    mid_wz = cwz[hi] - cwz[lo]
    safe = np.where(g > 0.0, g, 1.0)
    linear = np.where(g > 0.0, mid_wz / (2.0 * safe), 0.0)
    return np.clip(above + 0.5 * mid_w + linear, 0.0, 1.0)


def response_model_from_competence(competence: float, M_max: float) -> DeltaMixtureModel:
    """A response model whose :meth:`CompetenceEstimator.competence` is ``competence``.

    For a constraint received by gossip with only the sender's scalar estimate (the protocol's
    ``Gossip.competence``): ``c >= 3/4`` maps to a single delta ``4 M_max (1 - c)``; below, delta is
    ``M_max`` mixed with the random hypothesis at ``p_random = 3 - 4 c`` (1 for ``c <= 1/2``).

    Args:
        competence: accuracy on a gap uniform on ``[0, M_max]``, in ``[0, 1]``.
        M_max: the estimator's ``M_max``, finite and ``> 0``.
    """
    c = float(competence)
    m = float(M_max)
    if not (0.0 <= c <= 1.0):
        raise ValueError(f"competence must be in [0, 1], got {competence!r}")
    if not (math.isfinite(m) and m > 0.0):
        raise ValueError(f"M_max must be a finite positive number, got {M_max!r}")
    if c >= 0.75:
        return DeltaMixtureModel([4.0 * m * (1.0 - c)], [1.0])
    return DeltaMixtureModel([m], [1.0], p_random=min(1.0, 3.0 - 4.0 * c))


def _check_belief(belief: Any) -> None:
    if not isinstance(belief, IBPS):
        raise ValueError(f"belief must be an IBPS posterior, got {type(belief).__name__}")


def _binary_entropy(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-300, 1.0)
    q = np.clip(1.0 - p, 1e-300, 1.0)
    return -(p * np.log(p) + q * np.log(q))


def _cavity_weights(log_w: np.ndarray, p_a: np.ndarray, verdict: str, floor: float) -> np.ndarray:
    """Particle weights with one answer's likelihood divided out (normalized).

    Args:
        log_w: ``(N,)`` log weights of the belief holding the answer.
        p_a: ``(N,)`` ``P(a | z_i)`` under the model the answer is held under.
        verdict: ``a``, ``b`` or ``tie`` (half a vote each way, as in IBPS).
        floor: the belief's likelihood floor.
    """
    if verdict == "a":
        ll = np.log(np.maximum(p_a, floor))
    elif verdict == "b":
        ll = np.log(np.maximum(1.0 - p_a, floor))
    else:
        ll = 0.5 * (np.log(np.maximum(p_a, floor)) + np.log(np.maximum(1.0 - p_a, floor)))
    lw = log_w - ll
    lw = lw - np.max(lw)
    w = np.exp(lw)
    return w / w.sum()


class CompetenceEstimator(Generic[TeacherT]):
    """Posterior over each teacher's delta (on a grid) and over "this teacher answers at random".

    Generic in the type ``TeacherT`` of the teacher ids (any hashable; ``IBPSLearner`` uses ``str``).

    Hyperparameters (stored as given; validated on first use):

    Args:
        M_max: upper end of the uniform prior on delta, utility units.
        grid: optional ``(G,)`` increasing deltas in ``[0, M_max]``; default
            ``linspace(0, M_max, 51)``.
        p_random_prior: prior probability of the random hypothesis, in ``[0, 1)``.
        decay: forgetting factor in ``(0, 1]`` applied to past evidence at each answer (1: none).

    Attributes:
        loglik_: ``dict teacher -> (G + 1,)`` accumulated log-likelihood of each hypothesis
            (the grid deltas, then "random").
        n_answers_: ``dict teacher -> int``, answers observed (skips excluded).
        n_skips_: ``dict teacher -> int``.
    """

    def __init__(
        self,
        M_max: float = 1.0,
        grid: Any = None,
        p_random_prior: float = 0.1,
        decay: float = 1.0,
    ) -> None:
        self.M_max = M_max
        self.grid = grid
        self.p_random_prior = p_random_prior
        self.decay = decay

    # ---------------------------------------------------------------- state

    def _setup(self) -> None:
        if hasattr(self, "grid_"):
            return
        try:
            m = float(self.M_max)
        except (TypeError, ValueError):
            raise ValueError(
                f"M_max must be a finite positive number, got {self.M_max!r}"
            ) from None
        if not (math.isfinite(m) and m > 0.0):
            raise ValueError(f"M_max must be a finite positive number, got {self.M_max!r}")
        if self.grid is None:
            grid = np.linspace(0.0, m, 51)
        else:
            grid = np.asarray(self.grid, dtype=np.float64)
            if grid.ndim != 1 or grid.size < 1:
                raise ValueError(f"grid must have shape (G,) with G >= 1, got {grid.shape}")
            if not (np.all(np.isfinite(grid)) and grid.min() >= 0.0 and grid.max() <= m):
                raise ValueError(f"grid values must be finite and in [0, {m}]")
            if grid.size > 1 and not np.all(np.diff(grid) > 0.0):
                raise ValueError("grid must be strictly increasing")
        pr = float(self.p_random_prior)
        if not (0.0 <= pr < 1.0):
            raise ValueError(f"p_random_prior must be in [0, 1), got {self.p_random_prior!r}")
        dc = float(self.decay)
        if not (0.0 < dc <= 1.0):
            raise ValueError(f"decay must be in (0, 1], got {self.decay!r}")
        g = grid.size
        with np.errstate(divide="ignore"):
            self.log_prior_ = np.log(np.concatenate([np.full(g, (1.0 - pr) / g), [pr]]))
        self.grid_ = grid
        self.loglik_: dict[TeacherT, np.ndarray] = {}
        self.n_answers_: dict[TeacherT, int] = {}
        self.n_skips_: dict[TeacherT, int] = {}
        # Per teacher, in order: (diff (d,), verdict) for pairs, or (None, ll (G + 1,)) for evidence
        # given as utility samples, which cannot be re-evaluated under a new belief.
        self.history_: dict[TeacherT, list[tuple[np.ndarray | None, Any]]] = {}

    @property
    def teachers_(self) -> list[TeacherT]:
        """Teachers seen so far, in order of first observation."""
        self._setup()
        return list(self.loglik_)

    def _entry(self, teacher: TeacherT) -> np.ndarray:
        if teacher not in self.loglik_:
            self.loglik_[teacher] = np.zeros(self.grid_.size + 1)
            self.n_answers_[teacher] = 0
            self.n_skips_[teacher] = 0
            self.history_[teacher] = []
        return self.loglik_[teacher]

    # ---------------------------------------------------------------- evidence

    def observe(
        self, teacher: TeacherT, belief: IBPS, phi_a: Any, phi_b: Any, verdict: str
    ) -> CompetenceEstimator[TeacherT]:
        """Record ``teacher``'s verdict on the pair ``(a, b)`` given the learner's current belief.

        Args:
            teacher: any hashable teacher id.
            belief: a fitted :class:`IBPS` posterior *not yet updated* with this answer.
            phi_a: ``(d,)`` descriptor of the first policy of the query.
            phi_b: ``(d,)`` descriptor of the second.
            verdict: ``a``, ``b``, ``tie`` or ``skip``.

        Returns:
            self.
        """
        self._setup()
        if verdict not in _VERDICTS:
            raise ValueError(f"verdict must be one of {_VERDICTS}, got {verdict!r}")
        _check_belief(belief)
        belief._require_state()
        d = belief.n_features_in_
        # one pair of (d,) vectors: a (1, d) row would be stored as a (1, d) difference, which
        # refresh() cannot re-evaluate
        a = _vector(phi_a, "phi_a", d)
        b = _vector(phi_b, "phi_b", d)
        ua, ub = belief._pair_utilities(a, b)
        ll = self._verdict_loglik((ua - ub)[:, 0], belief.weights_, verdict)
        return self._record(teacher, ll, (a - b, verdict))

    def observe_utilities(
        self, teacher: TeacherT, z: Any, weights: Any, verdict: str
    ) -> CompetenceEstimator[TeacherT]:
        """Like :meth:`observe`, from weighted samples ``z_i`` of the utility gap ``J(a) - J(b)``.

        Args:
            teacher: any hashable teacher id.
            z: ``(N,)`` samples of the gap (e.g. a known gap: ``N = 1``, weight 1).
            weights: ``(N,)`` non-negative weights (normalized here).
            verdict: ``a``, ``b``, ``tie`` or ``skip``.

        Returns:
            self.
        """
        self._setup()
        if verdict not in _VERDICTS:
            raise ValueError(f"verdict must be one of {_VERDICTS}, got {verdict!r}")
        ll = self._verdict_loglik(z, weights, verdict)
        return self._record(teacher, ll, (None, ll))

    def _verdict_loglik(self, z: Any, weights: Any, verdict: str) -> np.ndarray | None:
        """``(G + 1,)`` log-likelihood of a verdict under each hypothesis (None for a skip)."""
        w = np.asarray(weights, dtype=np.float64)
        if w.ndim != 1 or not (np.all(np.isfinite(w)) and np.all(w >= 0.0) and w.sum() > 0.0):
            raise ValueError("weights must be a (N,) array, finite, >= 0, with a positive sum")
        p_a = expected_piecewise_likelihood(z, w / w.sum(), self.grid_)
        if verdict == "skip":
            return None
        if verdict == "a":
            ll = np.log(np.maximum(p_a, _FLOOR))
        elif verdict == "b":
            ll = np.log(np.maximum(1.0 - p_a, _FLOOR))
        else:
            ll = 0.5 * (np.log(np.maximum(p_a, _FLOOR)) + np.log(np.maximum(1.0 - p_a, _FLOOR)))
        return np.concatenate([ll, [math.log(0.5)]])

    def _record(
        self, teacher: TeacherT, ll: np.ndarray | None, record: tuple[np.ndarray | None, Any]
    ) -> CompetenceEstimator[TeacherT]:
        entry = self._entry(teacher)
        if ll is None:
            self.n_skips_[teacher] += 1
            return self
        self.loglik_[teacher] = float(self.decay) * entry + ll
        self.n_answers_[teacher] += 1
        self.history_[teacher].append(record)
        return self

    def refresh(self, belief: IBPS, leave_one_out: bool = False) -> CompetenceEstimator[TeacherT]:
        """Re-evaluate every recorded pair under the learner's *current* belief.

        Incremental evidence is computed with the belief at the time of each answer, and early
        answers, judged against a vague belief, look noisy whatever the teacher. The seed estimates
        delta "in each iteration": calling this once per iteration (after the belief update) does
        that, for ``O(answers * N log N)``. Evidence given by :meth:`observe_utilities` is kept
        as it was.

        The current belief already contains these answers. With ``leave_one_out=False`` each
        answer is judged by a belief that it helped form, which makes every teacher look more
        consistent than it is, and a coin-flipping teacher of a young belief look competent (its
        answers explain themselves). With ``leave_one_out=True`` each answer is judged by the
        *cavity* belief, the current particles with that answer's own likelihood divided out
        (importance weights ``w_i / P(verdict | z_i)`` under the teacher's current response
        model, the one the belief holds it under): the answer is scored by how well the *other*
        answers, this teacher's and the other teachers', predict it. On a pair several teachers
        answered this is a Dawid-Skene-style agreement score: each teacher is judged against the
        other teachers' answers on the same pair (weighed by their competence) and against the
        belief formed by everything else.

        The cavity is exact when the belief holds each teacher's answers under that teacher's
        current :meth:`response_model` (``IBPSLearner`` re-weights its particles to these models
        before calling this); otherwise the division leaves part of the answer in.

        Args:
            belief: the learner's posterior, holding every recorded pair answer (for
                ``leave_one_out``).
            leave_one_out: judge each answer by the belief without it (see above).

        Returns:
            self.
        """
        self._setup()
        _check_belief(belief)
        weights = belief.weights_
        log_w = np.log(np.maximum(weights, 1e-300))
        models = {t: self.response_model(t) for t in self.history_} if leave_one_out else {}
        floor = float(belief.likelihood_floor)
        for teacher, records in self.history_.items():
            total = np.zeros(self.grid_.size + 1)
            for diff, payload in records:
                if diff is None:
                    ll = payload
                else:
                    z = belief.particles_ @ diff
                    w = weights
                    if leave_one_out:
                        p_a = np.asarray(models[teacher].prob(z))  # z is (N,): an array back
                        w = _cavity_weights(log_w, p_a, payload, floor)
                    ll = self._verdict_loglik(z, w, payload)
                total = float(self.decay) * total + ll
            self.loglik_[teacher] = total
        return self

    # ---------------------------------------------------------------- posterior summaries

    def hypothesis_posterior(self, teacher: TeacherT) -> np.ndarray:
        """``(G + 1,)`` posterior over the grid deltas and, last, the random hypothesis.

        An unseen teacher gets the prior.
        """
        self._setup()
        ll = self.loglik_.get(teacher)
        lp = self.log_prior_ if ll is None else self.log_prior_ + ll
        lp = lp - np.max(lp)
        p = np.exp(lp)
        return p / p.sum()

    def posterior(self, teacher: TeacherT) -> tuple[np.ndarray, np.ndarray]:
        """The delta posterior given that the teacher is not random.

        Returns:
            ``(grid (G,), probs (G,))``, ``probs`` summing to 1.
        """
        p = self.hypothesis_posterior(teacher)[:-1]
        total = p.sum()
        probs = p / total if total > 0.0 else np.full(p.size, 1.0 / p.size)
        return self.grid_.copy(), probs

    def mean_delta(self, teacher: TeacherT) -> float:
        """Posterior mean of delta given that the teacher is not random."""
        grid, probs = self.posterior(teacher)
        return float(probs @ grid)

    def std_delta(self, teacher: TeacherT) -> float:
        """Posterior standard deviation of delta given that the teacher is not random."""
        grid, probs = self.posterior(teacher)
        mean = probs @ grid
        return float(math.sqrt(max(float(probs @ (grid - mean) ** 2), 0.0)))

    def p_random(self, teacher: TeacherT) -> float:
        """Posterior probability that the teacher answers independently of the utilities."""
        return float(self.hypothesis_posterior(teacher)[-1])

    def competence(self, teacher: TeacherT) -> float:
        """Expected accuracy on a pair whose utility gap is uniform on ``[0, M_max]``.

        Under the piecewise model that accuracy is ``1 - delta / (4 M_max)`` (so in ``[3/4, 1]`` for
        ``delta in [0, M_max]``) and 1/2 for a random teacher; averaged over the posterior:
        ``p_random / 2 + (1 - p_random) (1 - E[delta] / (4 M_max))``.
        """
        pr = self.p_random(teacher)
        return 0.5 * pr + (1.0 - pr) * (1.0 - self.mean_delta(teacher) / (4.0 * float(self.M_max)))

    def rank(self, teachers: Iterable[TeacherT] | None = None) -> list[TeacherT]:
        """Teachers sorted by :meth:`competence`, most competent first (stable for equal scores).

        Args:
            teachers: ids to rank; default all teachers seen.
        """
        ids = self.teachers_ if teachers is None else list(teachers)
        return sorted(ids, key=lambda t: -self.competence(t))

    # ---------------------------------------------------------------- use of the estimate

    def response_model(self, teacher: TeacherT) -> DeltaMixtureModel:
        """This teacher's answer model for :meth:`IBPS.update` (delta posterior + random mass)."""
        grid, probs = self.posterior(teacher)
        return DeltaMixtureModel(grid, probs, p_random=self.p_random(teacher))

    def expected_information(
        self, teacher: TeacherT, belief: IBPS, phi_a: Any, phi_b: Any
    ) -> np.ndarray:
        """Expected information gain about ``w`` from asking ``teacher`` about each pair, in nats.

        The mutual information between the (binary) answer and ``w`` under the teacher's response
        model: ``I = H(E_w[F(z_w)]) - E_w[H(F(z_w))]`` with ``F`` from :meth:`response_model`
        and ``H`` the binary entropy. A random teacher, or a pair all particles agree on, gives 0;
        the maximum is ``ln 2``.

        Args:
            teacher: teacher id (an unseen teacher is judged by the prior).
            belief: the learner's :class:`IBPS` posterior.
            phi_a: ``(k, d)`` or ``(d,)``.
            phi_b: ``(k, d)`` or ``(d,)``.

        Returns:
            ``(k,)`` information gains, ``>= 0``.
        """
        _check_belief(belief)
        ua, ub = belief._pair_utilities(phi_a, phi_b)
        f = np.asarray(self.response_model(teacher).prob(ua - ub))  # (N, k)
        w = belief.weights_
        gain = _binary_entropy(w @ f) - w @ _binary_entropy(f)
        return np.maximum(gain, 0.0)

    def competence_information(
        self, teacher: TeacherT, belief: IBPS, phi_a: Any, phi_b: Any
    ) -> np.ndarray:
        """Expected information about ``teacher``'s error model from its answer, in nats.

        The mutual information between the teacher's (binary) answer and its hypothesis ``h``
        (a grid delta or "random"): ``I = H(sum_h p(h) P(a | h)) - sum_h p(h) H(P(a | h))`` with
        ``P(a | h) = E_w[P_N(z_w | h)]`` under the belief (exactly, as in :meth:`observe`). It is
        large on pairs whose outcome the belief (holding the other teachers' answers) predicts
        well while the hypotheses of this teacher predict it differently: the calibration queries
        worth asking. 0 for a pair the belief has no opinion on, or for a teacher whose posterior
        is a single hypothesis.

        Args:
            teacher: teacher id (an unseen teacher is judged by the prior).
            belief: the learner's :class:`IBPS` posterior.
            phi_a: ``(k, d)`` or ``(d,)``.
            phi_b: ``(k, d)`` or ``(d,)``.

        Returns:
            ``(k,)`` information gains, ``>= 0``.
        """
        self._setup()
        _check_belief(belief)
        ua, ub = belief._pair_utilities(phi_a, phi_b)
        z = ua - ub  # (N, k)
        post = self.hypothesis_posterior(teacher)
        w = belief.weights_
        out = np.empty(z.shape[1])
        for j in range(z.shape[1]):
            p_a = np.append(expected_piecewise_likelihood(z[:, j], w, self.grid_), 0.5)
            gain = _binary_entropy(np.array([post @ p_a]))[0] - post @ _binary_entropy(p_a)
            out[j] = max(float(gain), 0.0)
        return out

    def select_teacher(
        self, belief: IBPS, phi_a: Any, phi_b: Any, teachers: Iterable[TeacherT] | None = None
    ) -> TeacherT:
        """The teacher with the largest :meth:`expected_information` for one pair.

        Args:
            belief: the learner's posterior.
            phi_a: ``(d,)``.
            phi_b: ``(d,)``.
            teachers: candidates; default all teachers seen.

        Raises:
            ValueError: when there is no candidate.
        """
        ids = self.teachers_ if teachers is None else list(teachers)
        if not ids:
            raise ValueError("select_teacher needs at least one teacher")
        gains = [float(self.expected_information(t, belief, phi_a, phi_b)[0]) for t in ids]
        return ids[int(np.argmax(gains))]
