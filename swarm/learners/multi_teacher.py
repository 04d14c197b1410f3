"""The synchronous multi-teacher harness: one robot, several simulated teachers, in-process.

``learn_multi(...)`` runs a learner against a pool of simulated teachers. Before each query is
answered, a *teacher policy* picks whom to ask:

- ``"learner"``: the learner decides (its ``select_teacher(teachers, challenger, incumbent)``,
  e.g. :meth:`swarm.learners.ibps_learner.IBPSLearner.select_teacher`: expected information per
  query with Thompson-sampling exploration);
- ``"round-robin"``: teachers in turn;
- ``"fixed"``: always the teacher at index ``fixed_teacher`` (the "ask only the best teacher"
  baseline, when the caller knows which one that is).

Calibration queries: under ``"learner"``, after each answer the harness asks the learner's
``calibration_query(teachers)`` (when it has one, e.g.
:meth:`swarm.learners.ibps_learner.IBPSLearner.calibration_query`) whether to send an already
answered pair to another teacher; that teacher's verdict goes to ``tell_calibration``. Every
answer, calibration answers included, counts against the budget ``queries`` and gets a record (so
``queries_to_goal`` counts teacher answers).

It records the same fields as :func:`swarm.learners.harness.learn` (true utility of the current
best after each answer, the learner's estimate, goal met, verdicts, queries to goal; here
``teacher_error_rate`` is the error rate over all answers) plus which teacher was asked, each
teacher's counters, after each answer the learner's competence estimates (``competence_``,
``p_random_`` when the learner has them), and what each answer did: whether it moved the current
best, and the cosine between the learner's posterior mean utility weights before and after it
(``posterior_.mean_`` when the learner has one: how far that answer turned the belief). Everything
is seeded: same arguments, same result.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

import scenarios
from scenarios.base import Scenario
from swarm.descriptors import Codebook
from swarm.learners.base import PreferenceLearner
from swarm.learners.harness import LearnResult, make_learner, make_teacher
from swarm.learners.problem import Candidate, PolicySearchProblem

__all__ = ["SELECTIONS", "MultiLearnResult", "learn_multi", "teacher_ids"]

SELECTIONS = ("learner", "round-robin", "fixed")


def teacher_ids(specs: Sequence[str]) -> list[str]:
    """Distinct ids for a list of teacher specs: ``t<i>_<spec>`` (``t2_novice``)."""
    out = []
    for i, spec in enumerate(specs):
        clean = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in spec)[:48]
        out.append(f"t{i}_{clean}")
    return out


def _nan_to_none(x: object) -> object:
    if isinstance(x, float) and math.isnan(x):
        return None
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_nan_to_none(v) for v in x]
    return x


@dataclass
class MultiLearnResult(LearnResult):
    """:class:`LearnResult` plus the multi-teacher records.

    Attributes:
        teacher_ids: the pool's ids, in the order of the specs.
        selection: the teacher policy used.
        asked: the id of the teacher asked at each query (each answer, calibration included).
        calibration: per answer, whether it answered a calibration query.
        per_teacher: id -> that teacher's counters (``SimulatedTeacher.stats()``).
        competence: after each answer, id -> the learner's competence estimate (empty dicts when
            the learner has none).
        p_random: after each answer, id -> the learner's probability that it answers at random.
        best_moved: per answer, whether it changed the learner's current best.
        mean_cos: per answer, the cosine between the posterior mean of ``w`` before and after it
            (None when the learner has no ``posterior_`` or a mean is zero).
    """

    teacher_ids: list[str] = field(default_factory=list)
    selection: str = "learner"
    asked: list[str] = field(default_factory=list)
    calibration: list[bool] = field(default_factory=list)
    per_teacher: dict = field(default_factory=dict)
    # one estimate per teacher after each answer, where LearnResult holds one float or None
    competence: list[dict] = field(default_factory=list)  # type: ignore[assignment]
    p_random: list[dict] = field(default_factory=list)
    best_moved: list[bool] = field(default_factory=list)
    mean_cos: list[float | None] = field(default_factory=list)

    def to_dict(self) -> dict:
        d = super().to_dict()
        d.pop("_asked_error", None)
        for key in ("per_teacher", "competence", "p_random", "mean_cos"):
            d[key] = _nan_to_none(asdict(self)[key])
        return d

    def metrics_rows(self) -> list[dict]:
        """One ``metrics.csv`` row per answer, as a swarm's robot writes them: ``teacher`` is the
        teacher asked, ``teacher_error_rate`` that teacher's measured rate so far, and one
        ``competence:<id>`` column per teacher the learner has an estimate of."""
        rows = []
        for q, tid in enumerate(self.asked):
            error = self._asked_error[q] if q < len(self._asked_error) else math.nan
            row = self._metrics_row(q, tid, error)
            comp = self.competence[q] if q < len(self.competence) else {}
            row.update({f"competence:{t}": float(c) for t, c in sorted(comp.items())})
            rows.append(row)
        return rows

    _asked_error: list[float] = field(default_factory=list, repr=False)


def _posterior_mean(lrn: PreferenceLearner) -> np.ndarray | None:
    post = getattr(lrn, "posterior_", None)
    if post is None or not hasattr(post, "mean_"):
        return None
    return np.array(post.mean_, dtype=np.float64)


def _cosine(a: np.ndarray | None, b: np.ndarray | None) -> float | None:
    if a is None or b is None:
        return None
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na == 0.0 or nb == 0.0:
        return None
    return float(np.clip(a @ b / (na * nb), -1.0, 1.0))


def learn_multi(
    scenario: str | Scenario,
    learner: str | PreferenceLearner,
    teachers: Sequence[str],
    queries: int,
    seed: int,
    selection: str = "learner",
    fixed_teacher: int = 0,
    codebook: Codebook | None = None,
    learner_params: dict | None = None,
    stop_at_goal: bool = False,
) -> MultiLearnResult:
    """Run ``queries`` rounds of a learner against a pool of simulated teachers.

    Args:
        scenario: scenario name or config.
        learner: learner name or an unstarted learner.
        teachers: teacher specs (``teachers.parse_teacher_spec``), at least one.
        queries: number of answers to collect (queries and calibration queries), >= 1.
        seed: seeds the start poses, the learner and each teacher (each its own stream).
        selection: ``"learner"``, ``"round-robin"`` or ``"fixed"`` (module docstring).
        fixed_teacher: index of the teacher asked under ``"fixed"``.
        codebook: descriptor codebook (default: the scenario's cached one).
        learner_params: hyperparameters when ``learner`` is a name.
        stop_at_goal: stop as soon as the best policy meets the goal.

    Raises:
        ValueError: on an empty pool, an unknown selection, a bad index, or ``"learner"`` with a
            learner that has no ``select_teacher``.
    """
    if not isinstance(queries, int) or isinstance(queries, bool) or queries < 1:
        raise ValueError(f"queries must be an integer >= 1, got {queries!r}")
    specs = list(teachers)
    if not specs:
        raise ValueError("teachers must hold at least one teacher spec, got none")
    if selection not in SELECTIONS:
        raise ValueError(f"selection must be one of {SELECTIONS}, got {selection!r}")
    if selection == "fixed" and (
        isinstance(fixed_teacher, bool)
        or not isinstance(fixed_teacher, int | np.integer)
        or not 0 <= fixed_teacher < len(specs)
    ):
        raise ValueError(f"fixed_teacher must be in [0, {len(specs)}), got {fixed_teacher!r}")
    sc = scenarios.get(scenario)
    lrn = make_learner(learner, **(learner_params or {})) if isinstance(learner, str) else learner
    if selection == "learner" and not callable(getattr(lrn, "select_teacher", None)):
        raise ValueError(
            f"selection='learner' needs a learner with select_teacher(); {lrn.name!r} has none"
        )
    ids = teacher_ids(specs)
    sims = {
        tid: make_teacher(
            spec,
            sc,
            seed=int(np.random.SeedSequence([seed, 2, i]).generate_state(1)[0]),
            teacher_id=tid,
        )
        for i, (tid, spec) in enumerate(zip(ids, specs, strict=True))
    }
    problem = PolicySearchProblem(sc, seed=seed, codebook=codebook)
    lrn.start(problem, np.random.default_rng([seed, 1]))
    res = MultiLearnResult(
        sc.name, lrn.name, ",".join(specs), seed, queries, teacher_ids=ids, selection=selection
    )
    res.descriptor_dim = problem.descriptor_dim
    t0 = time.perf_counter()
    calibrate = getattr(lrn, "calibration_query", None) if selection == "learner" else None

    def n_errors() -> int:
        return sum(sim.n_errors for sim in sims.values())

    def answer(
        tid: str,
        a: Candidate,
        b: Candidate,
        tell: Callable[[str, str], object],
        is_calibration: bool,
    ) -> bool:
        """Have teacher ``tid`` judge ``(a, b)``, ``tell`` the learner (verdict, teacher), and
        append the answer's records; True when the run should stop."""
        verdict = sims[tid].judge(a.demo, b.demo)
        best_before, mean_before = lrn.best_index_, _posterior_mean(lrn)
        tell(verdict, tid)
        q = len(res.asked) + 1
        res.best_moved.append(lrn.best_index_ != best_before)
        res.mean_cos.append(_cosine(mean_before, _posterior_mean(lrn)))
        best = lrn._best().demo
        res.asked.append(tid)
        res.calibration.append(is_calibration)
        res.verdicts.append(verdict)
        res.true_utility.append(float(sc.utility(best)))
        res.estimated_utility.append(lrn.estimated_utility(best.descriptor))
        met = bool(sc.goal_met(best))
        res.goal_met.append(met)
        res._running_error.append(n_errors() / q)
        res._asked_error.append(sims[tid].error_rate)  # it has just answered: not nan
        res.competence.append(dict(getattr(lrn, "competence_", {})))
        res.p_random.append(dict(getattr(lrn, "p_random_", {})))
        if met and res.queries_to_goal is None:
            res.queries_to_goal = q
        return (met and stop_at_goal) or q >= queries

    done = False
    while not done:
        challenger, incumbent = lrn.next_query()
        q = len(res.asked) + 1
        if selection == "learner":
            # checked callable above; not part of the PreferenceLearner contract
            tid = lrn.select_teacher(ids, challenger, incumbent)  # type: ignore[attr-defined]
            if tid not in sims:
                raise ValueError(f"select_teacher returned {tid!r}, not one of {ids}")
        elif selection == "round-robin":
            tid = ids[(q - 1) % len(ids)]
        else:
            tid = ids[fixed_teacher]
        done = answer(tid, challenger, incumbent, lambda v, t: lrn.tell(v, teacher=t), False)
        request = calibrate(ids) if calibrate is not None and not done else None
        if request is not None:
            tid, a, b = request
            if tid not in sims:
                raise ValueError(f"calibration_query returned {tid!r}, not one of {ids}")
            # a learner with calibration_query has tell_calibration (IBPSLearner)
            done = answer(tid, a, b, lrn.tell_calibration, True)  # type: ignore[attr-defined]
    res.seconds = time.perf_counter() - t0
    res.rollout_seconds = problem.rollout_seconds
    res.rollouts = problem.rollouts
    res.model_seconds = lrn.model_seconds_
    res.teacher_error_rate = n_errors() / len(res.asked)
    res.per_teacher = {tid: sim.stats() for tid, sim in sims.items()}
    res.teacher_stats = {
        "queries": len(res.asked),
        "errors": n_errors(),
        "error_rate": res.teacher_error_rate,
    }
    return res
