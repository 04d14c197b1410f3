"""A robot's deployed controller, changed only through the safe-switch gate.

The design's safety rule: "a robot switches its deployed controller only when the lower bound on
the candidate's utility beats the current one". A learner (APRIL, PPL, IBPS) searches with
deterministic controllers from one fixed start (its :class:`PolicySearchProblem`) and changes its
current best whenever the teacher prefers a challenger. What the robot *runs* is another matter:
:class:`SafeDeployment` keeps the deployed controller ``theta_dep``, run with Gaussian wheel noise
``sigma`` from random start poses, and moves it toward the learner's best only when
:func:`swarm.safety.robots.safe_step` certifies the move. After an answer whose best differs from
``theta_dep`` it:

1. collects ``episodes`` fresh episodes of ``theta_dep`` (:func:`collect_episodes`; on a real
   robot, the experience it gathered since the last decision);
2. reads the learner's utility ``w`` on its descriptor (:func:`utility_weights`: APRIL's and
   PPL's Ranking-SVM on every answer so far, IBPS's posterior mean);
3. runs HCPI on the segment from ``theta_dep`` to the best (:func:`safe_step`: half the episodes
   choose how far, the other half test the choice);
4. switches only when the test passes.

What is certified is the learner's *estimate* of the utility, ``w``, not the teacher's hidden
one: the gate protects against the estimator's noise (a move the episodes cannot tell from a
loss is not made), not against a wrong ``w``. With ``bound="thomas"`` and ``baseline`` ``"paired"``
or ``"upper"`` each decision deploys a controller no better than ``theta_dep`` under ``w`` with
probability at most ``delta``; over ``k`` decisions, at most ``k delta`` by the union bound (each
decision uses new episodes). Per-decision importance sampling certifies only small changes
(``docs/safety_robots.md``: at the maze's 400 steps, steps of norm about 0.05), so the deployed
controller trails the best; ``steps`` (shorter evaluation episodes) and ``sigma`` trade what is
certified against how far a decision can move.

Two kinds of noise make the deployed controller stochastic (``noise=``):

- ``"action"`` (default): Gaussian wheel noise ``sigma`` at every step, per-decision importance
  sampling. Only the sensori-motor descriptor: its utility ``w . phi`` is a sum of per-step
  rewards ``w[c(s_t)] / T``, which per-decision importance sampling needs (the occupancy
  histogram's blurred form is renormalized, a ratio of two sums).
- ``"parameter"``: the weights are drawn once per episode, ``N(theta_dep, sigma^2 I)``, and run
  without wheel noise (:func:`collect_param_episodes`). One importance ratio per episode,
  whatever the horizon, so steps of norm about ``sigma`` are testable where wheel noise allows
  about 0.05 at 400 steps; and any histogram descriptor (``sensorimotor``, ``occupancy``,
  blurred or not, ``both``), since the episode's value ``w . phi`` need not be a sum over steps.
  What is certified is ``E[w . phi]`` over the weight noise and the random starts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from protocol.demonstration import Demonstration
from swarm.checks import check_count, check_number
from swarm.controllers import Controller
from swarm.learners.base import PreferenceLearner
from swarm.learners.problem import PolicySearchProblem
from swarm.rollout import Rollouts
from swarm.safety._checks import check_delta, check_rng
from swarm.safety.robots import (
    CENTERS,
    DEFAULT_STEPS,
    PARAM_DESCRIPTORS,
    SWITCH_BASELINES,
    SWITCH_BOUNDS,
    ParamEpisodes,
    RobotEpisodes,
    StepDecision,
    _check_gradient_steps,
    _check_steps,
    _check_weight_sigma,
    collect_episodes,
    collect_param_episodes,
    safe_step,
)

__all__ = [
    "DEPLOY_PARAMS",
    "NOISES",
    "DeployRecord",
    "SafeDeployment",
    "check_deployable",
    "utility_weights",
]

_MIN_TEST = 10  # safe_switch's default min_episodes: fewer test episodes never deploy
NOISES = ("action", "parameter")
"""Where the deployed controller's noise is: on the wheels at every step, or on the weights
once per episode (module docstring)."""
MAX_SIGMA = 10.0
"""The largest noise taken: wheel commands are clipped to [-1, 1], so beyond a few units the
deployed controller is a coin whatever its weights (and ``1e308`` overflows the densities); on
the weights (``noise="parameter"``), 10 is several times the initial weights' scale."""
MAX_SAMPLES = 4_000_000
"""The most episode-steps (``episodes x steps``) one decision may collect: 10,000 episodes of
the maze's 400 steps, about 0.5 GB of observations for two robots."""


def _check_fractions(fractions: object) -> tuple[float, ...]:
    """`safe_step`'s ``steps`` check, its error naming this parameter, ``fractions``."""
    return tuple(float(s) for s in _check_steps(fractions, "fractions"))


def _check_gradient(gradient: object) -> tuple[float, ...]:
    """`safe_step`'s ``gradient`` check (none: ``()``)."""
    return tuple(float(s) for s in _check_gradient_steps(gradient))


def _require_descriptor(noise: str, descriptor: object) -> None:
    if noise == "parameter":
        if descriptor not in PARAM_DESCRIPTORS:
            raise ValueError(
                f"safe deployment with noise=parameter needs a histogram descriptor "
                f"{PARAM_DESCRIPTORS}, got {descriptor!r}"
            )
    elif descriptor != "sensorimotor":
        raise ValueError(
            "safe deployment with wheel noise (noise=action) needs the sensorimotor descriptor, "
            f"whose utility w . phi is a sum of per-step rewards w[c(s_t)] / T; got "
            f"{descriptor!r} (noise=parameter takes any histogram descriptor)"
        )


def check_deployable(
    learner: PreferenceLearner,
    deployment: object,
    *,
    descriptor: str | None = None,
    horizon: int | None = None,
) -> None:
    """Refuse, before any work, a deployment the learner cannot drive.

    Args:
        learner: the learner (started or not).
        deployment: the deployment to check.
        descriptor: the learner's descriptor (default: its started problem's, if any).
        horizon: the scenario's horizon, the episodes' length when ``deployment.steps`` is
            None (default: its started problem's scenario's, if any).

    Raises:
        ValueError: ``deployment`` is not a :class:`SafeDeployment` (or has a bad parameter),
            the learner has no utility model (``estimated_utility`` is the contract's
            ``nan``: expert-only, novelty search, random queries), a descriptor the noise
            cannot take (``noise="action"``: only ``sensorimotor``; ``"parameter"``: the
            histogram descriptors), or a decision would collect more than `MAX_SAMPLES` steps.
    """
    if not isinstance(deployment, SafeDeployment):
        raise ValueError(f"deployment must be a SafeDeployment, got {type(deployment).__name__}")
    deployment.check_params()
    if type(learner).estimated_utility is PreferenceLearner.estimated_utility:
        raise ValueError(
            f"learner {learner.name!r} has no utility model to certify a switch with; safe "
            "deployment needs one (april, ppl, ibps)"
        )
    problem = getattr(learner, "problem_", None)
    if isinstance(problem, PolicySearchProblem):
        descriptor = problem.descriptor if descriptor is None else descriptor
        horizon = problem.scenario.horizon if horizon is None else horizon
    _require_descriptor(deployment.noise, "sensorimotor" if descriptor is None else descriptor)
    if horizon is not None:
        deployment._check_samples(deployment.steps if deployment.steps is not None else horizon)


def utility_weights(learner: PreferenceLearner) -> np.ndarray | None:
    """The learner's utility as weights ``w (d,)`` on its descriptor, or None.

    A learner with a ``utility_weights()`` method gives its own (APRIL and PPL: the
    Ranking-SVM fitted on every answer so far, the latest included; their ``estimated_utility``
    is the model fitted before it). Otherwise ``w`` is probed from ``learner.estimated_utility``
    at the unit vectors ``e_i`` (``w_i = u(e_i)``; IBPS: its posterior mean, updated at each
    answer). A histogram descriptor sums to 1, so an affine ``u`` (a constant added) gives the
    same comparisons as ``w . phi``; the probe is checked at the learner's current best
    (``|u(phi) - w . phi|`` within 1e-9 of the scale). None when the learner has no model yet
    (``nan``), when its utility is not affine in ``phi``, or when ``w`` is constant (every
    controller equal: nothing to certify; e.g. after only ties and skips).
    """
    problem = getattr(learner, "problem_", None)
    if problem is None:
        return None
    own = getattr(learner, "utility_weights", None)
    if callable(own):
        got = own()
        if got is None:
            return None
        w = np.asarray(got, dtype=np.float64)
        if w.shape != (int(problem.descriptor_dim),):
            raise ValueError(
                f"{type(learner).__name__}.utility_weights() must give "
                f"{problem.descriptor_dim} weights, got shape {w.shape}"
            )
    else:
        d = int(problem.descriptor_dim)
        eye = np.eye(d)
        w = np.array([learner.estimated_utility(eye[i]) for i in range(d)], dtype=np.float64)
        best = getattr(learner, "best_", None)
        if np.all(np.isfinite(w)) and best is not None:
            phi = np.asarray(best.phi, dtype=np.float64)
            u = float(learner.estimated_utility(phi))
            scale = 1e-9 * (1.0 + float(np.abs(w).max()))
            if not math.isfinite(u) or abs(u - float(phi @ w)) > scale:
                return None
    if not np.all(np.isfinite(w)) or float(np.ptp(w)) == 0.0:
        return None
    return w


@dataclass(frozen=True)
class DeployRecord:
    """One answer's outcome for the deployed controller.

    Attributes:
        query: the answer count (1-based) after which it was decided.
        considered: whether the gate ran (False: the best equals the deployed controller, the
            learner has no utility model yet, or it was not an ``every``-th answer).
        deployed: whether the deployed controller changed.
        step: the size of the candidate that was tested (nan if not considered): a fraction
            of the way to the best, or a multiple of ``sigma`` along the utility's gradient.
        lower_bound: the safety test's lower bound (``StepDecision.switch.lower_bound``).
        baseline: what it had to beat.
        ess: the test's effective sample size of the last step's weights.
        reason: one line.
        direction: ``"target"`` (toward the best) or ``"gradient"``.
    """

    query: int
    considered: bool
    deployed: bool
    step: float
    lower_bound: float
    baseline: float
    ess: float
    reason: str
    direction: str = "target"


@dataclass(eq=False)
class SafeDeployment:
    """The controller a robot runs, moved toward its learner's best only by certified steps.

    Args:
        sigma: noise standard deviation of the deployed controller (> 0: importance sampling
            needs a stochastic behavior policy): of its wheel commands (``noise="action"``) or
            of its weights (``"parameter"``).
        episodes: episodes collected per decision (half choose the step, half test it).
        steps: ``T``, steps per episode (None: the scenario's horizon).
        delta: failure probability of each decision, in ``(0, 1)``.
        bound: the safety test's bound, ``"thomas"`` (exact) or ``"t"`` (approximate).
        baseline: ``"paired"`` (default, exact with ``thomas``, tight for small steps),
            ``"upper"`` or ``"estimate"`` (:func:`safe_switch`).
        fractions: the fractions of the way to the best that are tried.
        select_fraction: share of the episodes that choose the fraction.
        every: decide after every ``every``-th answer only (1: after each).
        noise: ``"action"`` (wheel noise at every step, per-decision importance sampling; the
            sensori-motor descriptor only) or ``"parameter"`` (weights drawn once per episode;
            any histogram descriptor; module docstring).
        center: ``"min"`` or ``"selection"`` (``bound="t"`` with ``baseline="paired"`` only: the
            paired differences centred on the deployed controller's mean on the selection
            episodes, a control variate; :func:`~swarm.safety.robots.safe_step`).
        gradient: with ``noise="parameter"`` only: more candidates, steps of these multiples of
            ``sigma`` along the PGPE estimate of the learner's utility's gradient at the
            deployed controller (:func:`~swarm.safety.robots.weight_gradient`, from the
            selection episodes); they compete with the fractions of the way to the best
            (default: none).

    Attributes (after :meth:`start`):
        deployed_: ``(D,)`` the deployed controller's weights.
        n_switches_: times it changed.
        n_decisions_: times the gate ran.
        records_: one :class:`DeployRecord` per answer (:meth:`after_answer`).
        last_: the last :class:`StepDecision`, or None.
    """

    sigma: float = 0.5
    episodes: int = 200
    steps: int | None = None
    delta: float = 0.05
    bound: str = "thomas"
    baseline: str = "paired"
    fractions: tuple[float, ...] = DEFAULT_STEPS
    select_fraction: float = 0.5
    every: int = 1
    noise: str = "action"
    center: str = "min"
    gradient: tuple[float, ...] = ()
    deployed_: np.ndarray = field(init=False, repr=False)
    n_switches_: int = field(init=False, default=0)
    n_decisions_: int = field(init=False, default=0)
    records_: list[DeployRecord] = field(init=False, default_factory=list, repr=False)
    last_: StepDecision | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        self.check_params()

    def check_params(self) -> SafeDeployment:
        """Check every parameter (the constructor does); a ValueError names a bad one."""
        self.sigma = check_number("sigma", self.sigma)
        if self.sigma > MAX_SIGMA:
            raise ValueError(f"sigma must be <= {MAX_SIGMA:g}, got {self.sigma!r}")
        self.episodes = check_count("episodes", self.episodes, 2)
        if self.episodes > MAX_SAMPLES:
            raise ValueError(f"episodes must be <= {MAX_SAMPLES}, got {self.episodes}")
        if self.steps is not None:
            self.steps = check_count("steps", self.steps, 1)
            self._check_samples(self.steps)
        self.delta = check_delta(self.delta)
        if self.bound not in SWITCH_BOUNDS:
            raise ValueError(f"bound must be one of {SWITCH_BOUNDS}, got {self.bound!r}")
        if self.baseline not in SWITCH_BASELINES:
            raise ValueError(f"baseline must be one of {SWITCH_BASELINES}, got {self.baseline!r}")
        self.fractions = _check_fractions(self.fractions)
        self.select_fraction = check_number("select_fraction", self.select_fraction)
        if not self.select_fraction < 1.0:
            raise ValueError(f"select_fraction must be in (0, 1), got {self.select_fraction!r}")
        self.every = check_count("every", self.every, 1)
        if self.noise not in NOISES:
            raise ValueError(f"noise must be one of {NOISES}, got {self.noise!r}")
        self.gradient = _check_gradient(self.gradient)
        if self.gradient and self.noise != "parameter":
            raise ValueError(
                "gradient steps need noise=parameter (the gradient is estimated from the weight "
                f"noise), got noise={self.noise}"
            )
        if self.center not in CENTERS:
            raise ValueError(f"center must be one of {CENTERS}, got {self.center!r}")
        if self.center == "selection" and (self.bound, self.baseline) != ("t", "paired"):
            raise ValueError(
                "center=selection needs bound=t and baseline=paired (the centred differences "
                f"are unbounded below, which Thomas's bound needs); got bound={self.bound}, "
                f"baseline={self.baseline}"
            )
        n_sel = int(round(self.select_fraction * self.episodes))
        need = 4 if self.bound == "thomas" else 2  # safe_step's least to choose
        if n_sel < need or self.episodes - n_sel < _MIN_TEST:
            raise ValueError(
                f"episodes={self.episodes} split at select_fraction={self.select_fraction:g} "
                f"gives {n_sel} to choose and {self.episodes - n_sel} to test; need >= {need} "
                f"and >= {_MIN_TEST}"
            )
        return self

    def _check_samples(self, steps: int) -> None:
        if self.episodes * steps > MAX_SAMPLES:
            raise ValueError(
                f"episodes x steps must be <= {MAX_SAMPLES} per decision, got {self.episodes} x "
                f"{steps} = {self.episodes * steps}"
            )

    @classmethod
    def from_params(cls, params: dict[str, object]) -> SafeDeployment:
        """A deployment from ``{name: value}`` (``--deploy-params``); an unknown name is a
        ValueError listing the valid ones (`DEPLOY_PARAMS`, ``fractions`` and ``gradient``), a
        bad value one naming it."""
        known = (*DEPLOY_PARAMS, *_LIST_PARAMS)
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ValueError(
                f"unknown deployment parameter(s) {unknown}; expected some of {sorted(known)}"
            )
        kw = dict(params)
        if "fractions" in kw:
            kw["fractions"] = _check_fractions(kw["fractions"])
        if "gradient" in kw:
            kw["gradient"] = _check_gradient(kw["gradient"])
        return cls(**kw)  # type: ignore[arg-type]

    def params(self) -> dict[str, object]:
        """The parameters, JSON-ready (``fractions`` and ``gradient`` as lists)."""
        out: dict[str, object] = {f.name: getattr(self, f.name) for f in fields(self) if f.init}
        out["fractions"] = list(self.fractions)
        out["gradient"] = list(self.gradient)
        return out

    @property
    def started(self) -> bool:
        """Whether :meth:`start` has deployed a first controller."""
        return hasattr(self, "deployed_")

    def start(
        self, problem: PolicySearchProblem, theta: np.ndarray, rng: np.random.Generator
    ) -> SafeDeployment:
        """Deploy ``theta`` (the learner's first incumbent) on ``problem``'s robot.

        Args:
            problem: the learner's problem (scenario, controller architecture, codebook).
            theta: ``(D,)`` the first deployed controller.
            rng: the deployment's own generator (episodes' start poses and wheel noise; not
                the learner's, so that the learner's run is the same with or without it).

        Raises:
            ValueError: a descriptor the noise cannot take (:func:`check_deployable`), a wrong
                ``theta`` shape or non-finite weights, or ``rng`` not a Generator.
        """
        if not isinstance(problem, PolicySearchProblem):
            raise ValueError(f"problem must be a PolicySearchProblem, got {type(problem).__name__}")
        _require_descriptor(self.noise, problem.descriptor)
        self._check_samples(self.steps if self.steps is not None else problem.scenario.horizon)
        arr = np.asarray(theta, dtype=np.float64)
        if arr.shape != (problem.dim,) or not np.all(np.isfinite(arr)):
            raise ValueError(
                f"theta must be {problem.dim} finite controller weights, got shape {arr.shape}"
            )
        if self.noise == "parameter":  # float64 must carry the noise around these weights
            _check_weight_sigma(self.sigma, arr)
        self.rng_ = check_rng(rng)
        self.problem_ = problem
        base = problem.controller  # deterministic: the learner's, also weight noise's episodes
        self._truth_runner = Rollouts(problem.scenario, base, problem.codebook, record_logs=False)
        wheels = self.sigma if self.noise == "action" else 0.0
        self.controller_ = Controller(base.n_inputs, hidden=base.hidden, sigma=wheels)
        self.deployed_ = arr.copy()
        self.n_switches_ = 0
        self._switch_queries: list[int] = []  # the answers after which restored switches came
        self.n_decisions_ = 0
        self.records_ = []
        self.last_ = None
        return self

    def _record(
        self,
        query: int,
        considered: bool,
        deployed: bool,
        reason: str,
        d: StepDecision | None = None,
    ) -> None:
        sw = None if d is None else d.switch
        self.records_.append(
            DeployRecord(
                query,
                considered,
                deployed,
                math.nan if d is None else d.step,
                math.nan if sw is None else sw.lower_bound,
                math.nan if sw is None else sw.baseline,
                math.nan if sw is None else sw.ess,
                reason,
                "target" if d is None else d.direction,
            )
        )

    def after_answer(self, learner: PreferenceLearner, query: int) -> DeployRecord:
        """Decide, after the robot's ``query``-th answer, whether the deployed controller
        moves toward the learner's current best; returns (and keeps) the record.

        Raises:
            ValueError: not started. Should the episodes or the gate raise, nothing is
                recorded or counted and the deployed controller is unchanged (the generator
                has moved on).
        """
        if not self.started:
            raise ValueError("SafeDeployment is not started: call start(problem, theta, rng)")
        best = learner.best_
        if best is None or np.array_equal(best.theta, self.deployed_):
            self._record(query, False, False, "the best is the deployed controller")
        elif query % self.every:
            self._record(query, False, False, f"decisions every {self.every} answers")
        elif (w := utility_weights(learner)) is None:
            self._record(query, False, False, "the learner has no linear utility model yet")
        else:
            eps = self._collect()
            d = safe_step(
                eps,
                best.theta,
                w,
                self.delta,
                steps=self.fractions,
                select_fraction=self.select_fraction,
                bound=self.bound,
                baseline=self.baseline,
                center=self.center,
                gradient=self.gradient,
            )
            # counted only now: a decision that raised changed nothing but the generator
            self.n_decisions_ += 1
            self.last_ = d
            if d.deploy:
                self.deployed_ = np.array(d.theta, dtype=np.float64)
                self.n_switches_ += 1
            if d.direction == "gradient":
                reason = f"{d.step:g} sigma along the utility's gradient: {d.switch.reason}"
            else:
                reason = f"step {d.step:g} of the way to the best: {d.switch.reason}"
            self._record(query, True, d.deploy, reason, d)
        return self.records_[-1]

    def _collect(self) -> RobotEpisodes | ParamEpisodes:
        """Fresh episodes of the deployed controller, with this deployment's noise."""
        if self.noise == "parameter":
            return collect_param_episodes(
                self.problem_,
                self.deployed_,
                self.sigma,
                self.episodes,
                self.rng_,
                steps=self.steps,
                runner=self._truth_runner,
            )
        book = self.problem_.codebook
        assert book is not None  # the sensorimotor descriptor's, checked at start
        return collect_episodes(
            self.problem_.scenario,
            self.controller_,
            self.deployed_,
            book,
            self.episodes,
            self.rng_,
            steps=self.steps,
        )

    def restore_switches(self, switches: Sequence[tuple[int, int, np.ndarray]]) -> None:
        """Continue from stored switches ``(n, query, theta)`` (`ArchiveStore.deployments`, in
        order; none: nothing changes): the last one's controller is deployed.

        Raises:
            ValueError: not started, switches not numbered 1, 2, ..., or a last controller of
                the wrong size or not finite.
        """
        if not self.started:
            raise ValueError("SafeDeployment is not started: call start(problem, theta, rng)")
        if not switches:
            return
        numbers = [n for n, _, _ in switches]
        n, _query, theta = switches[-1]
        arr = np.asarray(theta, dtype=np.float64)
        finite = bool(np.all(np.isfinite(arr)))
        if arr.shape != self.deployed_.shape or not finite:
            raise ValueError(
                f"stored deployment {n} must be {self.deployed_.size} finite weights (the "
                f"robot's controller), got {arr.size} weights{'' if finite else ', not all finite'}"
            )
        if numbers != list(range(1, len(switches) + 1)):
            raise ValueError(f"stored deployments must be numbered 1, 2, ..., got {numbers[:10]}")
        self.deployed_ = arr.copy()
        self.n_switches_ = len(switches)
        self._switch_queries = [int(q) for _, q, _ in switches]

    def restore_records(self, records: Sequence[Mapping[str, Any]]) -> None:
        """Continue from stored decisions (`ArchiveStore.deploy_decisions`: dicts of the
        `DeployRecord` fields, in query order; none: nothing changes): they become
        ``records_``, and ``n_decisions_`` counts the considered ones. Call after
        :meth:`restore_switches`.

        Raises:
            ValueError: not started, a record without a `DeployRecord` field, queries not
                increasing, a deployed record not considered, or a number of deployed records
                other than that of the switches restored since the first record's answer (the
                switches and decisions are stored together; an archive from before the
                decisions were stored has older switches without decisions).
        """
        if not self.started:
            raise ValueError("SafeDeployment is not started: call start(problem, theta, rng)")
        if not records:
            return
        names = [f.name for f in fields(DeployRecord)]
        restored = []
        for r in records:
            missing = [k for k in names if k not in r]
            if missing:
                raise ValueError(f"stored deploy decision {dict(r)!r} lacks {missing}")
            restored.append(DeployRecord(**{k: r[k] for k in names}))
        queries = [r.query for r in restored]
        if any(b <= a for a, b in zip(queries, queries[1:], strict=False)):
            raise ValueError(
                f"stored deploy decisions must have increasing queries, got {queries[:10]}"
            )
        odd = [r.query for r in restored if r.deployed and not r.considered]
        if odd:
            raise ValueError(
                f"stored deploy decisions {odd[:10]} deployed without being considered"
            )
        # an archive written before decisions were stored has older switches without any:
        # the switches made since the first stored decision must be its deployed records
        switched = sorted(r.query for r in restored if r.deployed)
        since = sorted(q for q in self._switch_queries if q >= restored[0].query)
        if switched != since:
            older = self.n_switches_ - len(since)
            raise ValueError(
                f"the stored deploy decisions (from answer {restored[0].query} on) record "
                f"{len(switched)} switches after answers {switched[:10]}, the stored deployments "
                f"{len(since)} since then, after answers {since[:10]}"
                + (f" ({older} older ones without decisions)" if older else "")
            )
        self.records_ = restored
        self.n_decisions_ = sum(r.considered for r in restored)

    def record_failure(self, query: int, reason: str) -> DeployRecord:
        """Record that the decision after answer ``query`` could not be made (a robot node
        keeps running when its gate raises: `swarm.nodes.robot.RobotNode`)."""
        self._record(query, False, False, f"no decision: {reason}")
        return self.records_[-1]

    def deployed_demo(self) -> Demonstration:
        """The deployed controller's demonstration from the problem's fixed start, without
        wheel noise: the same measurement the harness reports for the learner's best (for the
        hidden utility of simulated runs; the learner never sees it)."""
        return self._truth_runner.run(self.deployed_[None], seed=self.problem_.seed)[0]


_LIST_PARAMS = ("fractions", "gradient")
DEPLOY_PARAMS = tuple(
    f.name for f in fields(SafeDeployment) if f.init and f.name not in _LIST_PARAMS
)
"""The scalar parameters of :class:`SafeDeployment` (``--deploy-params`` also takes
``fractions`` and ``gradient``, lists)."""
