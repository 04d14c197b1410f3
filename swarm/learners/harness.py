"""The synchronous harness: one robot, one teacher, in-process, deterministic.

``learn(...)`` runs a learner against a simulated teacher for a number of queries and records,
after each answer, the hidden utility of the robot's current best (which the learner never sees),
its own estimate, and whether the scenario's goal is met. The same function runs every learner, so
baselines are compared on equal terms.
"""

from __future__ import annotations

import inspect
import math
import re
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

import scenarios
from scenarios.base import Scenario
from swarm.checks import check_count
from swarm.descriptors import Codebook
from swarm.learners.april import APRIL, PPL
from swarm.learners.base import PreferenceLearner
from swarm.learners.baselines import ExpertOnly, NoveltySearch, RandomQueries
from swarm.learners.ibps_learner import IBPSLearner
from swarm.learners.problem import PolicySearchProblem
from teachers import SimulatedTeacher, parse_teacher_spec

if TYPE_CHECKING:
    from swarm.safety.deploy import SafeDeployment

__all__ = ["LEARNERS", "LearnResult", "learn", "make_learner", "make_teacher", "register_learner"]

#: learner name -> constructor taking hyperparameters as keywords
LEARNERS: dict[str, Callable[..., PreferenceLearner]] = {
    "april": APRIL,
    "ppl": PPL,
    "expert-only": ExpertOnly,
    "novelty": NoveltySearch,
    "random": RandomQueries,
    "ibps": IBPSLearner,
}
_BUILT_IN = frozenset(LEARNERS)


def register_learner(
    name: str, factory: Callable[..., PreferenceLearner], *, replace: bool = False
) -> Callable[..., PreferenceLearner]:
    """Add a learner under ``name``, so that `make_learner`, `learn`, `swarm learn`, `swarm run`
    and the tools find it (in another process, through a plugin: `swarm.plugins`).

    Args:
        name: lowercase words of letters and digits joined by single ``-``, starting with a
            letter (``@`` separates a descriptor in the tools' arms, so it may not appear).
        factory: called with the learner's hyperparameters as keywords; returns an unstarted
            `PreferenceLearner` (usually the class itself, or a `functools.partial` of one
            with other defaults; `make_learner` names the learner ``name`` either way).
        replace: take the name even when another factory has it (a cell run again in a
            notebook); never for a built-in learner.

    Returns:
        ``factory``.

    Raises:
        ValueError: a bad name, a factory that is not callable, or a name already taken by
            another factory.
    """
    if not isinstance(name, str) or not re.fullmatch(r"[a-z][a-z0-9]*(-[a-z0-9]+)*", name):
        raise ValueError(
            "a learner name is lowercase words of letters and digits joined by '-', starting "
            f"with a letter (e.g. 'diff-climber'), got {name!r}"
        )
    if not callable(factory):
        raise ValueError(f"factory must be callable, got {type(factory).__name__}")
    if name in LEARNERS and LEARNERS[name] is not factory:
        if not replace or name in _BUILT_IN:
            raise ValueError(f"learner {name!r} is already registered by {LEARNERS[name]}")
    LEARNERS[name] = factory
    return factory


def _keywords(factory: Callable[..., object]) -> set[str] | None:
    """The keyword arguments ``factory`` takes (None: any, or its signature is unknown)."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return None
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values()):
        return None
    return {n for n, p in sig.parameters.items() if p.kind in kinds}


def make_learner(name: str, **params: object) -> PreferenceLearner:
    """A learner by name, its hyperparameters checked; an unknown name is a ValueError listing
    the valid ones, a bad hyperparameter a ValueError naming it. The learner's ``name`` (what
    results record) is the registered one, also for a factory registered under another name."""
    if name not in LEARNERS:
        raise ValueError(f"unknown learner {name!r}; expected one of {sorted(LEARNERS)}")
    factory = LEARNERS[name]
    accepted = _keywords(factory)
    unknown = sorted(set(params) - accepted) if accepted is not None else []
    if unknown:
        takes = ", ".join(sorted(accepted)) if accepted else "none"
        raise ValueError(
            f"bad hyperparameters for learner {name!r}: unknown {', '.join(unknown)}; "
            f"it takes {takes}"
        )
    try:
        learner = factory(**params)
    except TypeError as exc:
        raise ValueError(f"bad hyperparameters for learner {name!r}: {exc}") from None
    if learner.name != name:  # e.g. a registered variant of a class: results say which
        learner.name = name
    try:
        return learner.check_params()
    except ValueError as exc:
        raise ValueError(f"bad hyperparameters for learner {name!r}: {exc}") from None


def make_teacher(
    spec: str, scenario: Scenario, seed: int, teacher_id: str | None = None
) -> SimulatedTeacher:
    """A simulated teacher judging by the scenario's hidden utility, with the error model ``spec``
    (competence level, B-Pref name or parameterized form; see ``teachers.competence``)."""
    lo, hi = scenario.utility_range()
    model = parse_teacher_spec(spec, utility_range=hi - lo)
    tid = teacher_id or "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in spec)[:64]
    return SimulatedTeacher(tid, scenario.utility, model, seed)


@dataclass
class LearnResult:
    """What one run of the harness measured (the ``--json`` object)."""

    scenario: str
    learner: str
    teacher: str
    seed: int
    queries: int
    true_utility: list[float] = field(default_factory=list)
    estimated_utility: list[float] = field(default_factory=list)
    goal_met: list[bool] = field(default_factory=list)
    verdicts: list[str] = field(default_factory=list)
    queries_to_goal: int | None = None
    teacher_error_rate: float = math.nan
    teacher_stats: dict = field(default_factory=dict)
    seconds: float = 0.0
    rollout_seconds: float = 0.0
    model_seconds: float = 0.0
    rollouts: int = 0
    teacher_id: str = ""
    competence: list[float | None] = field(default_factory=list)
    """the learner's competence estimate of the teacher after each query (learners that model
    their teacher, e.g. IBPS: the probability that its strict verdicts are right); None otherwise"""
    descriptor: str = "sensorimotor"
    """the learner's descriptor (``PolicySearchProblem.descriptor``)"""
    descriptor_dim: int = 0
    """its dimension d (the controller's D weights for ``parametric``)"""
    occupancy_smooth: float = 0.0
    """the occupancy histogram's blur [cells] (``PolicySearchProblem.occupancy_smooth``)"""
    deployed_true_utility: list[float] = field(default_factory=list)
    """with a safe deployment (``learn(deployment=)``): the hidden utility of the deployed
    controller after each query, measured as ``true_utility`` is (from the fixed start, without
    wheel noise); empty without one"""
    deployed_goal_met: list[bool] = field(default_factory=list)
    """whether the deployed controller meets the goal after each query (as ``goal_met``)"""
    deploy_switches: int = 0
    """times the deployed controller changed"""
    deploy_records: list[dict] = field(default_factory=list)
    """one `swarm.safety.deploy.DeployRecord` per query, as a dict"""
    deploy_params: dict | None = None
    """the deployment's parameters (None: no safe deployment)"""

    def to_dict(self) -> dict:
        d = asdict(self)
        d["deploy_records"] = [  # JSON has no nan or inf (a collapsed bound is -inf)
            {
                k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in r.items()
            }
            for r in d["deploy_records"]
        ]
        d["teacher_error_rate_per_query"] = [
            None if math.isnan(v) else v for v in d.pop("_running_error")
        ]
        # JSON has no nan: report an undefined rate as null
        if isinstance(d["teacher_error_rate"], float) and math.isnan(d["teacher_error_rate"]):
            d["teacher_error_rate"] = None
        d["teacher_stats"] = {
            k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in d["teacher_stats"].items()
        }
        d["estimated_utility"] = [None if math.isnan(v) else v for v in d["estimated_utility"]]
        return d

    def metrics_rows(self) -> list[dict]:
        """One row per query in the long format of ``metrics.csv`` (with a
        ``competence:<teacher id>`` column when the learner estimates its teacher)."""
        rows = []
        for q in range(len(self.true_utility)):
            error = self._running_error[q] if q < len(self._running_error) else math.nan
            row = self._metrics_row(q, self.teacher, error)
            if any(c is not None for c in self.competence):
                c = self.competence[q] if q < len(self.competence) else None
                row[f"competence:{self.teacher_id}"] = math.nan if c is None else c
            rows.append(row)
        return rows

    def _metrics_row(self, q: int, teacher: str, error_rate: float) -> dict:
        """The fixed ``metrics.csv`` columns of the ``q``-th answer (0-based), by ``teacher``."""
        return {
            "scenario": self.scenario,
            "learner": self.learner,
            "teacher": teacher,
            "seed": self.seed,
            "robot": "robot_0",
            "query": q + 1,
            "true_utility": self.true_utility[q],
            "estimated_utility": self.estimated_utility[q],
            "goal_met": int(self.goal_met[q]),
            "teacher_error_rate": error_rate,
            **(
                {"deployed_true_utility": self.deployed_true_utility[q]}
                if self.deploy_params is not None
                else {}
            ),
        }

    _running_error: list[float] = field(default_factory=list, repr=False)


def learn(
    scenario: str | Scenario,
    learner: str | PreferenceLearner,
    teacher: str | SimulatedTeacher,
    queries: int,
    seed: int,
    codebook: Codebook | None = None,
    learner_params: dict | None = None,
    stop_at_goal: bool = False,
    progress: Callable[[int, LearnResult], None] | None = None,
    descriptor: str = "sensorimotor",
    occupancy_bins: tuple[int, int] = (8, 6),
    occupancy_smooth: float = 0.0,
    deployment: SafeDeployment | None = None,
) -> LearnResult:
    """Run ``queries`` query/answer rounds of a learner against a simulated teacher.

    Args:
        scenario: scenario name or config.
        learner: learner name (``LEARNERS``) or an unstarted learner.
        teacher: teacher spec (``teachers.parse_teacher_spec``), or a `SimulatedTeacher` of
            your own (e.g. with your own error model), fresh (no answers yet), which keeps its own
            generator and is recorded by its ``teacher_id``.
        queries: number of queries to ask.
        seed: seeds the start poses, the learner and a teacher given by spec (each its own
            stream).
        codebook: descriptor codebook (default: the scenario's cached one).
        learner_params: hyperparameters when ``learner`` is a name.
        stop_at_goal: stop as soon as the best policy meets the goal.
        progress: called after each answer with (query count, partial result).
        descriptor: the behavioral descriptor (``PolicySearchProblem.descriptor``).
        occupancy_bins: grid of the occupancy histogram (``PolicySearchProblem.occupancy_bins``).
        occupancy_smooth: its blur [cells] (``PolicySearchProblem.occupancy_smooth``).
        deployment: an unstarted `swarm.safety.deploy.SafeDeployment`: the robot also keeps a
            deployed controller, started at the learner's first incumbent and moved toward its
            best only through the safe-switch gate (its own generator, so the learner's run is
            the same with or without it); ``deployed_true_utility`` and ``deploy_records``
            report it.
    """
    check_count("queries", queries, 1)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed < 2**63:
        raise ValueError(f"seed must be an integer in [0, 2**63), got {seed!r}")
    bins = tuple(occupancy_bins)
    if len(bins) != 2 or not all(isinstance(b, int | np.integer) and b >= 1 for b in bins):
        raise ValueError(f"occupancy_bins must be two integers >= 1 (x, y cells), got {bins!r}")
    sc = scenarios.get(scenario)
    lrn = make_learner(learner, **(learner_params or {})) if isinstance(learner, str) else learner
    if deployment is not None:  # refused before any rollout
        from swarm.safety.deploy import check_deployable

        check_deployable(lrn, deployment, descriptor=descriptor, horizon=sc.horizon)
    if isinstance(teacher, SimulatedTeacher):
        own = getattr(teacher.utility, "__self__", None)
        if isinstance(own, Scenario) and own != sc:
            raise ValueError(
                f"teacher {teacher.teacher_id!r} judges by the utility of {own.key}, but the "
                f"run is on {sc.key}"
            )
        if teacher.n_queries:
            raise ValueError(
                f"teacher {teacher.teacher_id!r} has answered {teacher.n_queries} queries; "
                "learn() needs a fresh one (its error rate is this run's)"
            )
        sim, label = teacher, teacher.teacher_id
    elif isinstance(teacher, str):
        sim = make_teacher(
            teacher, sc, seed=int(np.random.SeedSequence([seed, 2]).generate_state(1)[0])
        )
        label = teacher
    else:
        raise ValueError(
            f"teacher must be a spec string or a SimulatedTeacher, got {type(teacher).__name__}"
        )
    problem = PolicySearchProblem(
        sc,
        seed=seed,
        codebook=codebook,
        descriptor=descriptor,
        occupancy_bins=occupancy_bins,
        occupancy_smooth=occupancy_smooth,
    )
    lrn.start(problem, np.random.default_rng([seed, 1]))
    res = LearnResult(sc.name, lrn.name, label, seed, queries)
    res.teacher_id = sim.teacher_id
    res.descriptor, res.descriptor_dim = problem.descriptor, problem.descriptor_dim
    res.occupancy_smooth = problem.occupancy_smooth  # 0 where the blur does not act
    if deployment is not None:
        res.deploy_params = deployment.params()
    deployed_truth: tuple[float, bool] | None = None
    t0 = time.perf_counter()
    for q in range(1, queries + 1):
        challenger, incumbent = lrn.next_query()
        if deployment is not None and q == 1:
            deployment.start(problem, incumbent.theta, np.random.default_rng([seed, 3]))
        verdict = sim.judge(challenger.demo, incumbent.demo)
        lrn.tell(verdict, teacher=sim.teacher_id)
        best = lrn._best().demo
        if deployment is not None:
            rec = deployment.after_answer(lrn, q)
            res.deploy_records.append(asdict(rec))
            if rec.deployed or deployed_truth is None:
                demo = deployment.deployed_demo()
                deployed_truth = (float(sc.utility(demo)), bool(sc.goal_met(demo)))
            res.deployed_true_utility.append(deployed_truth[0])
            res.deployed_goal_met.append(deployed_truth[1])
            res.deploy_switches = deployment.n_switches_
        res.verdicts.append(verdict)
        res.true_utility.append(float(sc.utility(best)))
        res.estimated_utility.append(lrn.estimated_utility(best.descriptor))
        met = bool(sc.goal_met(best))
        res.goal_met.append(met)
        res._running_error.append(sim.error_rate)
        comp = getattr(lrn, "competence_", None)
        res.competence.append(
            float(comp[sim.teacher_id])
            if isinstance(comp, dict) and sim.teacher_id in comp
            else None
        )
        if met and res.queries_to_goal is None:
            res.queries_to_goal = q
        if progress is not None:
            progress(q, res)
        if met and stop_at_goal:
            break
    res.seconds = time.perf_counter() - t0
    res.rollout_seconds = problem.rollout_seconds
    res.rollouts = problem.rollouts
    res.model_seconds = lrn.model_seconds_
    res.teacher_error_rate = sim.error_rate
    res.teacher_stats = sim.stats()
    return res
