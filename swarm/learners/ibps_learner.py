"""The noise-aware Bayesian learner (IBPS, seed 1) as a :class:`PreferenceLearner`.

Each iteration (``next_query``) self-trains exactly as APRIL does (CMA-ES in controller space,
started at the current best's weights, each candidate evaluated by rollout -> descriptor), but the
acquisition is the seed's expected posterior utility of the pair (candidate, current best) under
the noisy teacher model, estimated by importance sampling over the particles of an
:class:`~swarm.learners.ibps.IBPS` posterior (:meth:`IBPS.epu`, with the archive's descriptors in
the max of ``EU*``). The response model in EPU is the most competent teacher's current model
(before any answer: delta uniform on ``[0, M_A]``).

Each answer (``tell``):

1. updates the per-teacher competence estimate (:class:`CompetenceEstimator.observe`) with the
   belief *before* the answer;
2. adds the answer to the particle posterior under that teacher's current response model (its
   delta posterior mixed with the "answers at random" hypothesis); ties count as half a vote each
   way, skips change nothing;
3. re-evaluates every teacher's past answers under the new belief (``refresh``) and re-weights the
   particles under the teachers' updated response models (an importance correction: the particles
   were drawn under the old models), resampling and rejuvenating when the effective sample size
   falls below the threshold. A teacher judged random thus stops moving the posterior,
   retroactively.

A neighbour robot's gossiped answer (:meth:`IBPSLearner.add_gossip`) goes through steps 1 and 2
on its descriptors; step 3 waits for the robot's next own answer.

With ``competence=False`` every answer is taken under the seed's closed form, delta uniform on
``[0, M_A]`` (:class:`~swarm.learners.ibps.UniformDeltaModel`), and nothing is estimated.

Scale of ``w`` and of ``M``. Descriptors are histograms summing to 1, so ``<w, phi>`` is an average
of the entries of ``w``; the scale of ``w`` and the teacher's noise are confounded (only
``z / delta`` enters the likelihood). The learner fixes the scale with a sphere prior (``|w| = 1``)
and expresses ``M`` (the robot's assumption ``M_A`` about the teacher) as a *fraction of its own
utility range*: ``range_ = E_prior[max_k w_k - min_k w_k]``, the expected gap between the best and
the worst one-bin descriptor under the prior (about ``2 sqrt(2 ln d) / sqrt(d)`` for large
``d``; 0.90 at ``d = 16``; estimated from the prior particles). ``M = 0.2`` means "the teacher
confuses policies whose utilities differ by up to 20 % of the range", the same convention as the
teacher specs (``delta=0.1`` is 10 % of the scenario's hidden-utility range), so ``M_A`` and
``M_E`` are comparable numbers. The competence estimator's prior on each teacher's delta is
uniform on ``[0, M_A]`` (the seed's "uniform prior on [0, M]") plus a random hypothesis of prior
mass ``p_random_prior``.

Teacher selection (:meth:`IBPSLearner.select_teacher`): Thompson sampling over the competence
posteriors. For each candidate teacher a hypothesis (a delta of the grid, or "random") is drawn
from its posterior, and the pair's expected information about ``w`` under that hypothesis
(mutual information between answer and ``w``, in nats) is computed; the teacher with the largest
sampled information is asked. Unseen or uncertain teachers are thus explored, a teacher judged
random is asked only while it could still be competent, and among competent teachers the one most
informative *for this pair* is chosen. ``teacher_selection="greedy"`` uses the posterior-mean
model instead (each teacher's delta posterior and random mass mixed: the expected information of
its answer with its competence integrated out; no exploration). ``teacher_selection="accuracy"``
weighs competence itself instead of information: with a Thompson draw of each teacher's
hypothesis as above, it asks the teacher whose drawn model is most likely to answer this pair as
the particles' utilities order it, ``sum_i w_i P(verdict agrees with sign z_i)`` (a coin: 1/2).
``teacher_selection="uniform"`` is the baseline that does not route: a teacher drawn uniformly
from the candidates (the competence estimates still weigh the answers). With ``min_answers = k``
every teacher is first asked ``k`` times (forced exploration). With ``exclude_random = p``, after
that a teacher whose ``p_random >= p`` is no longer a candidate (Thompson sampling alone keeps
asking a teacher judged random whenever its draw lands on a delta); calibration queries may still
go to it, so a teacher misjudged random can be judged again by its agreement with the others.

Calibration (``calibration > 0``, :meth:`IBPSLearner.calibration_query` /
:meth:`IBPSLearner.tell_calibration`): a share of the answers is spent on sending an already
answered pair to another teacher, the (pair, teacher) of largest expected information about that
teacher's error model. With ``leave_one_out=True`` the competence re-scoring judges each answer
by the belief without it, so on such a pair each teacher is judged by its agreement with the
others. ``incumbent="gated"`` moves the current best only when the posterior (not the last
verdict) says the other policy of the answered pair is better. The harness
(:func:`swarm.learners.multi_teacher.learn_multi`) and the robot node
(:mod:`swarm.nodes.robot`) drive calibration.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from swarm.checks import check_count, check_number
from swarm.learners.archive import _check_teacher
from swarm.learners.base import VERDICTS, PreferenceLearner
from swarm.learners.competence import CompetenceEstimator
from swarm.learners.ibps import IBPS, DeltaMixtureModel, ResponseModel
from swarm.learners.problem import Candidate
from swarm.learners.selftrain import self_train

__all__ = ["IBPSLearner", "utility_range"]

_SELECTIONS = ("thompson", "greedy", "accuracy", "uniform")
_ACQUISITIONS = ("epu", "eus")
_INCUMBENTS = ("verdict", "trusted", "gated", "posterior")
# Calibration candidates: the most recent answered pairs (bounds the cost of a calibration choice).
_CALIBRATION_WINDOW = 60


def _pair_accuracy(z: np.ndarray, w: np.ndarray, f: np.ndarray) -> float:
    """``sum_i w_i P(verdict agrees with sign z_i)``: a teacher model answering "a" with
    probability ``f_i`` on particle ``i``'s gap ``z_i`` (``N``,), weights ``w`` summing to 1; a
    tie (``z_i = 0``) counts 1/2."""
    return float(w @ np.where(z > 0, f, np.where(z < 0, 1.0 - f, 0.5)))


def _binary_entropy(p: np.ndarray) -> np.ndarray:
    """Entropy of Bernoulli(p) in nats, elementwise."""
    p = np.clip(p, 1e-300, 1.0)
    q = np.clip(1.0 - p, 1e-300, 1.0)
    return -(p * np.log(p) + q * np.log(q))


def utility_range(particles: np.ndarray) -> float:
    """Mean over particles of ``max_k w_k - min_k w_k``: the learner's utility range.

    Args:
        particles: ``(N, d)`` utility weights.

    Returns:
        The mean gap between the best and the worst one-bin descriptor, utility units.
    """
    w = np.asarray(particles, dtype=np.float64)
    if w.ndim != 2 or w.shape[1] < 2:
        raise ValueError(f"particles must have shape (N, d) with d >= 2, got {w.shape}")
    return float(np.mean(w.max(axis=1) - w.min(axis=1)))


class IBPSLearner(PreferenceLearner):
    """IBPS with CMA-ES self-training, per-teacher competence and teacher selection.

    Args:
        n_particles: particles of the posterior over ``w``.
        M: the robot's assumption ``M_A`` on the teacher's noise, as a fraction of the learner's
            utility range (module docstring): delta uniform on ``[0, M * range_]``.
        popsize: CMA-ES population per generation.
        generations: CMA-ES generations of self-training per query.
        sigma0: CMA-ES initial step size in weight space.
        ess_threshold: resample below this fraction of ``n_particles`` effective samples.
        n_rejuvenation_moves: Metropolis-Hastings moves after each resampling.
        competence: estimate each teacher's competence and weigh its answers by it.
        p_random_prior: prior probability that a teacher answers at random.
        teacher_selection: ``"thompson"``, ``"greedy"``, ``"accuracy"`` or ``"uniform"`` (see
            :meth:`select_teacher`).
        acquisition: ``"epu"`` (noisy expected posterior utility) or ``"eus"`` (noiseless
            expected utility of selection, the seed's approximation).
        refresh: after each answer, re-score every past answer under the new belief (True) or
            keep the prequential evidence, each answer scored against the belief before it
            (False; the belief then never judges answers it was fitted on).
        leave_one_out: with ``refresh``, score each answer against the belief with that answer
            divided out (:meth:`CompetenceEstimator.refresh`), so no answer explains itself.
        incumbent: ``"verdict"``: the challenger becomes the current best when a teacher prefers
            it (APRIL's rule, the base class's); ``"trusted"``: the same, unless the answering
            teacher is judged random (``p_random >= 1/2`` after its answer), whose "a" then
            leaves the best in place; ``"gated"``: after an answer about a pair holding
            the current best, the other policy becomes the best iff its posterior mean utility
            (after the update) is larger, so an answer moves the best only as far as it moves
            the posterior (one from a teacher judged random, against the other answers, cannot);
            ``"posterior"``: after every own answer the best is the shown policy of largest
            posterior mean utility (a gossiped answer moves it at the next own answer).
        min_answers: forced exploration: :meth:`select_teacher` first asks every candidate
            teacher this many times (the least asked first), then selects.
        calibration: fraction of all answers spent on calibration queries
            (:meth:`calibration_query`: an already answered pair sent to another teacher); 0
            disables them.
        exclude_random: None (off) or a threshold in ``(0, 1]``: once every candidate has
            ``min_answers`` answers, :meth:`select_teacher` does not ask a teacher whose
            ``p_random`` is at least this (unless every candidate is; then the least likely
            random). Calibration queries are not restricted.

    Attributes (after ``start``):
        posterior_: the :class:`IBPS` particle posterior.
        range_: the learner's utility range (module docstring), utility units.
        competence_estimator_: the :class:`CompetenceEstimator` (None if ``competence=False``).
        competence_: dict teacher -> expected accuracy on a gap uniform on ``[0, M_A]``.
        p_random_: dict teacher -> posterior probability of answering at random.
        delta_: dict teacher -> posterior mean delta given not random, as a fraction of ``range_``.
        answers_: dict teacher -> answers received (skips included; calibration answers included;
            gossiped answers not).
        n_gossip_: neighbours' answers taken in by :meth:`add_gossip`.
        n_calibrations_: calibration answers received.
        calibration_pending_: the ``(teacher, a, b)`` calibration query awaiting its answer, or
            None.
    """

    name = "ibps"
    # the utility range and M are read on histograms (module docstring); not on weights
    histogram_descriptors = ("sensorimotor", "occupancy", "both")

    def __init__(
        self,
        n_particles: int = 10_000,
        M: float = 0.2,
        popsize: int = 12,
        generations: int = 6,
        sigma0: float = 0.5,
        ess_threshold: float = 0.5,
        n_rejuvenation_moves: int = 5,
        competence: bool = True,
        p_random_prior: float = 0.1,
        teacher_selection: str = "thompson",
        acquisition: str = "epu",
        refresh: bool = True,
        leave_one_out: bool = False,
        incumbent: str = "verdict",
        min_answers: int = 0,
        calibration: float = 0.0,
        exclude_random: float | None = None,
    ) -> None:
        self.n_particles = n_particles
        self.M = M
        self.popsize = popsize
        self.generations = generations
        self.sigma0 = sigma0
        self.ess_threshold = ess_threshold
        self.n_rejuvenation_moves = n_rejuvenation_moves
        self.competence = competence
        self.p_random_prior = p_random_prior
        self.teacher_selection = teacher_selection
        self.acquisition = acquisition
        self.refresh = refresh
        self.leave_one_out = leave_one_out
        self.incumbent = incumbent
        self.min_answers = min_answers
        self.calibration = calibration
        self.exclude_random = exclude_random

    # ---------------------------------------------------------------- state

    def _check_params(self) -> None:
        # numpy integers and floats accepted, booleans refused (as APRIL's checks do)
        check_count("popsize", self.popsize, 2)
        check_count("generations", self.generations, 1)
        check_number("sigma0", self.sigma0)
        check_number("M", self.M)
        if self.teacher_selection not in _SELECTIONS:
            raise ValueError(
                f"teacher_selection must be one of {_SELECTIONS}, got {self.teacher_selection!r}"
            )
        if self.acquisition not in _ACQUISITIONS:
            raise ValueError(
                f"acquisition must be one of {_ACQUISITIONS}, got {self.acquisition!r}"
            )
        if self.incumbent not in _INCUMBENTS:
            raise ValueError(f"incumbent must be one of {_INCUMBENTS}, got {self.incumbent!r}")
        check_count("min_answers", self.min_answers, 0)
        real = int | float | np.integer | np.floating
        c = self.calibration
        if isinstance(c, bool) or not isinstance(c, real) or not (0.0 <= c < 1.0):
            raise ValueError(f"calibration must be a number in [0, 1), got {c!r}")
        x = self.exclude_random
        if x is not None and (
            isinstance(x, bool) or not isinstance(x, real) or not (0.0 < x <= 1.0)
        ):
            raise ValueError(f"exclude_random must be None or a number in (0, 1], got {x!r}")
        # the posterior's own settings, checked now: `_start` builds it after the reset, so a
        # refused setting found there would have wiped the previous run
        IBPS(
            n_particles=self.n_particles,
            ess_threshold=self.ess_threshold,
            n_rejuvenation_moves=self.n_rejuvenation_moves,
        )._check_params()

    def _start(self) -> None:
        d = self.problem_.descriptor_dim
        seed = int(self.rng_.integers(0, 2**63 - 1))
        probe = IBPS(n_particles=self.n_particles, prior="sphere", random_state=seed)
        probe.initialize(d=d)  # validates n_particles; its particles are the prior sample
        self.range_ = utility_range(probe.particles_)
        self.posterior_ = IBPS(
            n_particles=self.n_particles,
            M=float(self.M) * self.range_,
            ess_threshold=self.ess_threshold,
            n_rejuvenation_moves=self.n_rejuvenation_moves,
            prior="sphere",
            prior_scale=1.0,
            random_state=seed,
        ).initialize(d=d)
        self.competence_estimator_: CompetenceEstimator[str] | None = (
            CompetenceEstimator(
                M_max=float(self.M) * self.range_, p_random_prior=self.p_random_prior
            )
            if self.competence
            else None
        )
        self.competence_: dict[str, float] = {}
        self.p_random_: dict[str, float] = {}
        self.delta_: dict[str, float] = {}
        self.answers_: dict[str, int] = {}
        self.n_gossip_ = 0
        self.n_calibrations_ = 0
        self.calibration_pending_: tuple[str, Candidate, Candidate] | None = None
        self._calibration_item = -1
        # teacher of each constraint held by the posterior, in order
        self._constraint_teachers: list[str] = []
        # archive index -> the shown candidate (policies with a controller)
        self._shown: dict[int, Candidate] = {}
        # answered pairs: (archive index of a, of b) and the teachers that answered each
        self._items: list[tuple[int, int]] = []
        self._item_teachers: list[set[str]] = []

    # ---------------------------------------------------------------- querying

    def _acquire(self, phis: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        best = self._best().phi
        if self.acquisition == "eus":
            s = self.posterior_.eus(phis, best)
        else:
            s = self.posterior_.epu(
                phis,
                best,
                candidates_for_max=self.archive_.descriptors,
                response_model=self._query_model(),
            )
        self.model_seconds_ += time.perf_counter() - t0
        return s

    def _query_model(self) -> ResponseModel | None:
        """The response model EPU assumes: the most competent teacher's, else ``M_A``'s."""
        est = self.competence_estimator_
        if est is None or not est.teachers_:
            return None
        return est.response_model(est.rank()[0])

    def _challenger(self) -> Candidate:
        return self_train(
            self.problem_,
            self._best(),
            self._acquire,
            self.rng_,
            sigma0=self.sigma0,
            popsize=self.popsize,
            generations=self.generations,
        )

    def select_teacher(
        self, teachers: Sequence[str], challenger: Candidate, incumbent: Candidate
    ) -> str:
        """The teacher to ask about ``(challenger, incumbent)`` by ``teacher_selection``: Thompson
        sampling by default, ``greedy``, ``accuracy``, or a uniform draw (module docstring).

        Args:
            teachers: candidate teacher ids, non-empty.
            challenger: the first policy of the query.
            incumbent: the second.

        Returns:
            One of ``teachers``. Without competence estimation, or while some teacher has fewer
            than ``min_answers`` answers, the least asked one (the first of equals: round robin).
            With ``exclude_random``, never a teacher judged random after that (unless all are).
        """
        self._check_started()
        ids = list(teachers)
        if not ids:
            raise ValueError("select_teacher needs at least one teacher, got none")
        counts = [self.answers_.get(t, 0) for t in ids]
        if self.competence_estimator_ is None or min(counts) < self.min_answers:
            return ids[int(np.argmin(counts))]
        est = self.competence_estimator_
        if self.exclude_random is not None:
            keep = [t for t in ids if est.p_random(t) < float(self.exclude_random)]
            ids = keep or [min(ids, key=est.p_random)]
        if self.teacher_selection == "uniform":
            return ids[int(self.rng_.integers(len(ids)))]
        ua, ub = self.posterior_._pair_utilities(challenger.phi, incumbent.phi)
        z = (ua - ub)[:, 0]
        w = self.posterior_.weights_
        gains = np.empty(len(ids))
        for k, t in enumerate(ids):
            if self.teacher_selection == "greedy":
                model: ResponseModel = est.response_model(t)
            else:
                post = est.hypothesis_posterior(t)
                h = int(self.rng_.choice(post.size, p=post))
                if h == post.size - 1:  # the random hypothesis: no information, a coin's accuracy
                    gains[k] = 0.5 if self.teacher_selection == "accuracy" else 0.0
                    continue
                model = DeltaMixtureModel([est.grid_[h]], [1.0])
            f = np.asarray(model.prob(z))  # (N,): z is an array, so prob returns one
            if self.teacher_selection == "accuracy":
                gains[k] = _pair_accuracy(z, w, f)
            else:
                gains[k] = float(_binary_entropy(np.array([w @ f]))[0] - w @ _binary_entropy(f))
        top = np.flatnonzero(gains >= gains.max() - 1e-12)
        return ids[int(top[0] if top.size == 1 else self.rng_.choice(top))]

    # ---------------------------------------------------------------- learning

    def tell(self, verdict: str, teacher: str = "", weight: float = 1.0) -> IBPSLearner:
        """Record the answer: competence evidence, then the posterior update (module docstring).

        ``weight`` is stored in the archive (for learners that use it); the particle posterior
        weighs answers by the teacher's estimated competence instead.
        """
        self._check_started()
        pair = self.pending_
        before = self.best_index_
        super().tell(verdict, teacher, weight)  # validates the verdict and the pending query
        # super().tell() raised unless a query was pending, and a pending query has a best
        assert pair is not None and before is not None
        challenger, incumbent = pair
        ci = len(self.archive_) - 1  # the base class just added the challenger
        self._shown[ci] = challenger
        self._shown[before] = incumbent
        self._items.append((ci, before))
        self._item_teachers.append({str(teacher)})
        tid = str(teacher)
        self._learn((ci, before), verdict, tid)
        est = self.competence_estimator_
        if (
            self.incumbent == "trusted"
            and self.best_index_ != before
            and est is not None
            and est.p_random(tid) >= 0.5
        ):
            self.best_, self.best_index_ = incumbent, before
            self.archive_.set_best(before)
        return self

    def add_gossip(
        self,
        phi_a: np.ndarray,
        phi_b: np.ndarray,
        verdict: str,
        teacher: str,
        weight: float = 1.0,
    ) -> IBPSLearner:
        """A neighbour robot's answer: teacher ``teacher`` said ``verdict`` about two of the
        neighbour's policies, known by their descriptors only (the robot node's gossip).

        It is evidence about the teacher and about ``w`` like an own answer: the teacher's
        competence estimate observes it, and the posterior takes it under that teacher's
        current response model, so a swarm pools what its robots learn about each teacher. The
        re-scoring of every past answer and the re-weighting (``refresh``, steps 3 of the
        module docstring), whose cost grows with the number of answers, wait for the robot's
        next own answer, which does them for everything received since. The sender's ``weight``
        (its competence estimate) is not used: the learner weighs every answer by its own
        estimate. The two policies join the archive without controller weights (in EPU's max,
        never the best), and the pair is never re-asked for calibration. With
        ``incumbent="posterior"`` the best is re-chosen at the next own answer.

        Args:
            phi_a: ``(d,)`` descriptor of the first policy.
            phi_b: ``(d,)`` descriptor of the second.
            verdict: ``a`` (the first is better), ``b`` or ``tie``.
            teacher: the teacher's id.
            weight: the sender's weight, recorded in the archive only.

        Returns:
            self.

        Raises:
            ValueError: not started, a verdict other than ``a``/``b``/``tie``, descriptors not
                finite ``(d,)`` vectors of the learner's ``d``, or a weight not in ``(0, 1]``;
                nothing is changed then.
        """
        self._check_started()
        if verdict not in ("a", "b", "tie"):
            raise ValueError(f"a gossiped verdict must be 'a', 'b' or 'tie', got {verdict!r}")
        d = self.problem_.descriptor_dim
        pa, pb = (np.asarray(p, dtype=np.float64) for p in (phi_a, phi_b))
        for name, p in (("phi_a", pa), ("phi_b", pb)):
            if p.shape != (d,) or not np.all(np.isfinite(p)):
                raise ValueError(f"{name} must be a finite ({d},) descriptor, got shape {p.shape}")
        w = check_number("weight", weight)
        if w > 1.0:
            raise ValueError(f"weight must be in (0, 1], got {weight!r}")
        _check_teacher(str(teacher))  # what the archive would refuse, before anything changes
        ia = self.archive_.add_policy(None, pa)
        ib = self.archive_.add_policy(None, pb)
        self.archive_.add_verdict(
            ia, ib, verdict, teacher=str(teacher), weight=w, update_best=False
        )
        self._update(pa, pb, verdict, str(teacher), None)
        self.n_gossip_ += 1
        return self

    def _learn(self, pair: tuple[int, int], verdict: str, tid: str) -> None:
        """Competence evidence, posterior update, re-scoring and re-weighting for one answer.

        Args:
            pair: archive indices ``(a, b)`` of the pair answered (``a`` is the first policy).
            verdict: the answer.
            tid: the teacher's id.
        """
        phi_a, phi_b = self._shown[pair[0]].phi, self._shown[pair[1]].phi
        self._update(phi_a, phi_b, verdict, tid, pair)

    def _update(
        self,
        phi_a: np.ndarray,
        phi_b: np.ndarray,
        verdict: str,
        tid: str,
        pair: tuple[int, int] | None,
    ) -> None:
        """`_learn` on descriptors; ``pair`` (archive indices of shown policies) moves the
        incumbent, None (a gossiped pair) never does."""
        t0 = time.perf_counter()
        if pair is not None:  # answers_ counts the robot's own (forced exploration, calibration)
            self.answers_[tid] = self.answers_.get(tid, 0) + 1
        est = self.competence_estimator_
        if est is not None:
            est.observe(tid, self.posterior_, phi_a, phi_b, verdict)
            model = est.response_model(tid) if tid in est.loglik_ else None
        else:
            model = None
        if verdict != "skip":
            self.posterior_.update_answer(phi_a, phi_b, verdict, model)
            self._constraint_teachers.append(tid)
        if est is not None and est.teachers_:
            # re-scoring and re-weighting cost O(answers); after a gossiped answer they wait for
            # the next own answer, which does them for everything received since
            if pair is not None:
                if self.refresh:
                    if self.leave_one_out:
                        # the cavity divides each answer out under the model the belief holds
                        # it under: bring every constraint to the teachers' current models first
                        self._reweight()
                    est.refresh(self.posterior_, leave_one_out=self.leave_one_out)
                self._reweight()
            for t in est.teachers_:
                self.competence_[t] = est.competence(t)
                self.p_random_[t] = est.p_random(t)
                self.delta_[t] = est.mean_delta(t) / self.range_
        if self.incumbent in ("gated", "posterior") and pair is not None:
            self._update_incumbent(pair)
        self.model_seconds_ += time.perf_counter() - t0

    def _update_incumbent(self, pair: tuple[int, int]) -> None:
        """Move the current best after an answer about ``pair`` (see ``incumbent``)."""
        if self.incumbent == "gated":
            if self.best_index_ not in pair:
                return
            idx = np.asarray(pair, dtype=np.int64)
        else:
            idx = np.fromiter(self._shown, dtype=np.int64)
        eu = self.posterior_.expected_utility(self.archive_.descriptors[idx])
        best = int(idx[int(np.argmax(eu))])
        self.best_, self.best_index_ = self._shown[best], best
        self.archive_.set_best(best)

    # ---------------------------------------------------------------- calibration

    def calibration_query(self, teachers: Sequence[str]) -> tuple[str, Candidate, Candidate] | None:
        """A calibration query: an already answered pair and another teacher to ask about it.

        Asked when calibration answers are fewer than ``calibration`` of all answers (counting
        this one). Among the most recent answered pairs and the candidate teachers that have not
        answered them, the one with the largest expected information about that teacher's error
        model (:meth:`CompetenceEstimator.competence_information`: the belief holds the first
        teachers' answers, so this is information from *agreement*). Record the answer with
        :meth:`tell_calibration`; a pending calibration query is returned again until then.

        Args:
            teachers: candidate teacher ids.

        Returns:
            ``(teacher, a, b)`` or None (calibration off, not due, no candidate, or nothing to
            learn: every information is 0).
        """
        self._check_started()
        if self.calibration_pending_ is not None:
            return self.calibration_pending_
        est = self.competence_estimator_
        ids = list(dict.fromkeys(str(t) for t in teachers))
        total = sum(self.answers_.values())
        due = (self.n_calibrations_ + 1) <= float(self.calibration) * (total + 1)
        if est is None or not ids or not self._items or not due:
            return None
        start = max(0, len(self._items) - _CALIBRATION_WINDOW)
        window = range(start, len(self._items))
        desc = self.archive_.descriptors
        best_gain, choice = 0.0, None
        for t in ids:
            ks = [k for k in window if t not in self._item_teachers[k]]
            if not ks:
                continue
            a = desc[[self._items[k][0] for k in ks]]
            b = desc[[self._items[k][1] for k in ks]]
            gains = est.competence_information(t, self.posterior_, a, b)
            j = int(np.argmax(gains))
            if gains[j] > best_gain + 1e-12:
                best_gain, choice = float(gains[j]), (t, ks[j])
        if choice is None:
            return None
        t, k = choice
        ia, ib = self._items[k]
        self.calibration_pending_ = (t, self._shown[ia], self._shown[ib])
        self._calibration_item = k
        return self.calibration_pending_

    def tell_calibration(self, verdict: str, teacher: str) -> IBPSLearner:
        """Record the answer to the pending calibration query (``a`` prefers its first policy).

        Like :meth:`tell`, but about an already shown pair: the constraint joins the archive and
        the posterior; the current best moves only under ``incumbent="posterior"``, and under
        ``incumbent="gated"`` when the pair holds the current best (as after any answer).

        Raises:
            ValueError: on a bad verdict, no pending calibration query, or another teacher than
                the one it was sent to.
        """
        self._check_started()
        if verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {verdict!r}")
        pending = self.calibration_pending_
        if pending is None:
            raise ValueError("tell_calibration() without a pending calibration query")
        tid, a, b = pending
        if str(teacher) != tid:
            raise ValueError(
                f"the calibration query was sent to {tid!r}, got an answer of {teacher!r}"
            )
        _check_teacher(tid)  # what the archive would refuse, before anything changes
        self.calibration_pending_ = None
        k = self._calibration_item
        ia, ib = self._items[k]
        self._item_teachers[k].add(tid)
        self.archive_.add_verdict(ia, ib, verdict, teacher=tid, update_best=False)
        self.n_calibrations_ += 1
        self._learn((ia, ib), verdict, tid)
        return self

    def restore_calibration(
        self, teacher: str, phi_a: np.ndarray, phi_b: np.ndarray
    ) -> IBPSLearner:
        """Make a stored calibration query pending again (resuming from an archive).

        The pair is the most recent answered pair whose descriptors are ``(phi_a, phi_b)`` in
        that order and that ``teacher`` has not answered; answer it with
        :meth:`tell_calibration` as when it was first asked.

        Raises:
            ValueError: no such pair (the archive does not match this learner's history).
        """
        self._check_started()
        a = np.asarray(phi_a, dtype=np.float64)
        b = np.asarray(phi_b, dtype=np.float64)
        tid = str(teacher)
        for k in range(len(self._items) - 1, -1, -1):
            ia, ib = self._items[k]
            if tid in self._item_teachers[k]:
                continue
            if np.array_equal(self._shown[ia].phi, a) and np.array_equal(self._shown[ib].phi, b):
                self.calibration_pending_ = (tid, self._shown[ia], self._shown[ib])
                self._calibration_item = k
                return self
        raise ValueError(
            f"no answered pair with these descriptors left for {tid!r} to calibrate on "
            f"({len(self._items)} pairs answered)"
        )

    def cancel_calibration(self) -> IBPSLearner:
        """Drop the pending calibration query (e.g. its teacher left); nothing is recorded."""
        self._check_started()
        self.calibration_pending_ = None
        return self

    def _reweight(self) -> None:
        """Importance-correct the particles for the teachers' updated response models."""
        post = self.posterior_
        est = self.competence_estimator_
        if est is None or not self._constraint_teachers:
            return
        models = {t: est.response_model(t) for t in set(self._constraint_teachers)}
        post.response_models_ = [models[t] for t in self._constraint_teachers]
        new_ll = post.constraint_loglik(post.particles_)
        lw = post.log_weights_ + new_ll - post.loglik_
        m = float(np.max(lw))
        lw = lw - (m + math.log(float(np.sum(np.exp(lw - m)))))
        post.log_weights_ = lw
        post.loglik_ = new_ll
        post.ess_ = post._ess()
        if post.ess_ < float(post.ess_threshold) * post.particles_.shape[0]:
            post.resample()

    def estimated_utility(self, phi: np.ndarray) -> float:
        if not hasattr(self, "posterior_"):
            return float("nan")
        return float(self.posterior_.expected_utility(np.asarray(phi))[0])
