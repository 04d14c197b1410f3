"""Teacher selection: IBPS choosing whom to ask vs round robin vs asking only the best teacher.

A pool of 1 expert + 3 novices + 1 random teacher (``teachers.competence`` levels: delta = 5 % and
50 % of the utility range, and coin flips) teaches one robot (``swarm.learners.multi_teacher``).
Every arm is IBPS; "v2" is the competence estimation of this version (leave-one-out re-scoring,
``incumbent=--incumbent``, default ``"trusted"``), "v1" the previous defaults. Arms:

- ``select``: v2, the learner chooses the teacher (forced exploration: 2 answers per teacher,
  then Thompson sampling on expected information per query) and spends ``--calibration`` of the
  answers on calibration queries (an answered pair sent to another teacher);
- ``select-v1``: v1 (refresh without leave-one-out, the verdict moves the best), Thompson
  selection from the first query, no calibration: the previous version's ``select`` arm;
- ``round-robin``: v2, teachers in turn, no calibration;
- ``best-only``: v2, asks only the expert (an oracle on who is best; the upper reference);
- ``round-robin-naive``: IBPS without competence estimation, teachers in turn, the verdict moves
  the best: every answer, the random teacher's included, is taken under the ``M_A`` model (shows
  what the competence model protects against).

Every answer (calibration answers included) counts against ``--queries``. Prints, per arm, the
median (quartiles) of answers to goal (censored runs count as budget + 1), of the final true
utility, the runs that reached the goal and lost it again by the end, the share of answers from
each kind of teacher, the measured error rate of the answers received, and for the competence
estimates the answer after which, for good (to the end of the run; budget + 1 if not at the end):
the whole ranking is correct (expert above every novice above the random teacher), the expert is
ranked first, the random teacher is ranked last; and the final ``p_random`` of each kind.

    python tools/bench_teacher_selection.py --scenario arena --seeds 5 --queries 50 --jobs 1
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

ARMS = ("select", "select-v1", "round-robin", "best-only", "round-robin-naive")


@dataclass(frozen=True)
class Args:
    scenario: str = "maze"
    """scenario to learn"""
    teachers: tuple[str, ...] = ("expert", "novice", "novice", "novice", "random")
    """teacher pool (the first is the best: the best-only arm asks it)"""
    arms: tuple[str, ...] = ARMS
    """arms to run"""
    seeds: int = 5
    """seeds 0 .. seeds-1 per arm"""
    queries: int = 40
    """query budget per run"""
    particles: int = 2000
    """particles of the IBPS posterior"""
    M: float = 0.5
    """M_A as a fraction of the learner's utility range (the prior on every teacher's delta)"""
    calibration: float = 0.2
    """share of the answers spent on calibration queries in the select arm"""
    incumbent: str = "trusted"
    """IBPSLearner.incumbent of the v2 arms"""
    jobs: int = 2
    """worker processes"""
    out: str = "/tmp/bench_teacher_selection"
    """output directory for results.json"""


_LEVEL = {"oracle": 0.0, "expert": 0.05, "competent": 0.2, "novice": 0.5, "random": math.inf}


def true_order(specs: tuple[str, ...]) -> list[float]:
    """Each teacher's true delta fraction (lower is better), for level names."""
    return [_LEVEL[s] for s in specs]


def ranking_correct(competence: dict, ids: list[str], order: list[float]) -> bool:
    """Whether every pair of teachers of different true levels is ordered right."""
    if any(t not in competence for t in ids):
        return False
    for i, ti in enumerate(ids):
        for j, tj in enumerate(ids):
            if order[i] < order[j] and not competence[ti] > competence[tj]:
                return False
    return True


def first_ranked(competence: dict, ids: list[str], order: list[float], best: bool) -> bool:
    """Whether the truly best (``best``) or worst teacher has the strictly largest (smallest)
    competence estimate."""
    if any(t not in competence for t in ids):
        return False
    key = min(order) if best else max(order)
    sign = 1.0 if best else -1.0
    return all(
        sign * (competence[ti] - competence[tj]) > 0
        for ti, oi in zip(ids, order, strict=True)
        if oi == key
        for tj, oj in zip(ids, order, strict=True)
        if oj != key
    )


def settled(ok: list[bool]) -> int | None:
    """First answer (1-based) after which ``ok`` stays True to the end (None if False at the end)."""
    if not ok or not ok[-1]:
        return None
    q = len(ok)
    while q > 0 and ok[q - 1]:
        q -= 1
    return q + 1


def rank_settled(competence: list[dict], ids: list[str], order: list[float]) -> int | None:
    """First answer after which the ranking stays correct to the end (None if wrong at the end)."""
    return settled([ranking_correct(c, ids, order) for c in competence])


def learner_params(args: Args, arm: str) -> dict:
    """IBPSLearner hyperparameters of an arm (module docstring)."""
    base = {"n_particles": args.particles, "M": args.M}
    if arm == "round-robin-naive":
        return {**base, "competence": False}
    if arm == "select-v1":
        return base
    v2 = {"leave_one_out": True, "incumbent": args.incumbent}
    if arm == "select":
        return {**base, **v2, "min_answers": 2, "calibration": args.calibration}
    return {**base, **v2}


def _one(job: tuple[Args, str, int]) -> dict:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from swarm.learners.ibps_learner import IBPSLearner
    from swarm.learners.multi_teacher import learn_multi

    args, arm, seed = job
    learner = IBPSLearner(**learner_params(args, arm))
    selection = {"select": "learner", "select-v1": "learner", "best-only": "fixed"}.get(
        arm, "round-robin"
    )
    t0 = time.perf_counter()
    r = learn_multi(args.scenario, learner, args.teachers, args.queries, seed, selection=selection)
    d = r.to_dict()
    d["arm"] = arm
    d["wall_seconds"] = time.perf_counter() - t0
    order = true_order(args.teachers)
    aware = arm != "round-robin-naive"
    ids = r.teacher_ids
    d["rank_settled"] = rank_settled(r.competence, ids, order) if aware else None
    d["expert_top_settled"] = (
        settled([first_ranked(c, ids, order, True) for c in r.competence]) if aware else None
    )
    d["random_last_settled"] = (
        settled([first_ranked(c, ids, order, False) for c in r.competence]) if aware else None
    )
    d["goal_lost"] = r.queries_to_goal is not None and not r.goal_met[-1]
    print(
        f"{arm} seed {seed}: to goal {r.queries_to_goal}, final {r.true_utility[-1]:.3g}, "
        f"{d['wall_seconds']:.0f} s",
        flush=True,
    )
    return d


def _quart(values: list[float]) -> str:
    q1, m, q3 = np.percentile(np.asarray(values, dtype=float), [25, 50, 75])
    return f"{m:.3g} ({q1:.3g}-{q3:.3g})"


def summarize(args: Args, runs: list[dict]) -> list[dict]:
    rows = []
    kinds = sorted(set(args.teachers))
    for arm in args.arms:
        rs = [r for r in runs if r["arm"] == arm]
        if not rs:
            continue
        qtg = [r["queries_to_goal"] or args.queries + 1 for r in rs]
        share = {}
        for k in kinds:
            ids = [t for t, s in zip(rs[0]["teacher_ids"], args.teachers, strict=True) if s == k]
            share[k] = float(np.mean([np.mean([a in ids for a in r["asked"]]) for r in rs]))
        aware = arm != "round-robin-naive"

        def when(key: str, rs: list[dict] = rs, aware: bool = aware) -> dict | None:
            if not aware:
                return None
            v = [r[key] for r in rs]
            med = float(np.median([x if x is not None else args.queries + 1 for x in v]))
            return {"median": med, "per_seed": v}

        p_final = {}
        for k in kinds:
            ids = [t for t, s in zip(rs[0]["teacher_ids"], args.teachers, strict=True) if s == k]
            vals = [r["p_random"][-1].get(t) for r in rs for t in ids] if aware else []
            vals = [v for v in vals if v is not None]
            p_final[k] = float(np.median(vals)) if vals else None
        rows.append(
            {
                "arm": arm,
                "queries_to_goal": _quart(qtg),
                "per_seed": [r["queries_to_goal"] for r in rs],
                "reached": sum(r["queries_to_goal"] is not None for r in rs),
                "goal_lost": sum(r["goal_lost"] for r in rs),
                "final_utility": _quart([r["true_utility"][-1] for r in rs]),
                "error_rate": _quart([r["teacher_error_rate"] for r in rs]),
                "share": share,
                "calibration_share": float(np.mean([np.mean(r["calibration"]) for r in rs])),
                "rank_settled": when("rank_settled"),
                "expert_top_settled": when("expert_top_settled"),
                "random_last_settled": when("random_last_settled"),
                "p_random_final": p_final,
                "runs": len(rs),
            }
        )
    return rows


def main(args: Args) -> list[dict]:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(args, arm, seed) for arm in args.arms for seed in range(args.seeds)]
    t0 = time.perf_counter()
    if args.jobs > 1:
        with mp.get_context("spawn").Pool(args.jobs) as pool:
            runs = pool.map(_one, jobs, chunksize=1)
    else:
        runs = [_one(j) for j in jobs]
    rows = summarize(args, runs)
    for row in rows:
        print(json.dumps(row))
    (out / "results.json").write_text(
        json.dumps({"args": asdict(args), "summary": rows, "runs": runs})
    )
    print(f"total {time.perf_counter() - t0:.0f} s with {args.jobs} jobs")
    return rows


if __name__ == "__main__":
    d = Args()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=d.scenario)
    p.add_argument("--teachers", nargs="+", default=list(d.teachers))
    p.add_argument("--arms", nargs="+", default=list(d.arms), choices=ARMS)
    p.add_argument("--seeds", type=int, default=d.seeds)
    p.add_argument("--queries", type=int, default=d.queries)
    p.add_argument("--particles", type=int, default=d.particles)
    p.add_argument("--M", type=float, default=d.M)
    p.add_argument("--calibration", type=float, default=d.calibration)
    p.add_argument("--incumbent", default=d.incumbent, choices=("trusted", "gated", "posterior"))
    p.add_argument("--jobs", type=int, default=d.jobs)
    p.add_argument("--out", default=d.out)
    a = p.parse_args()
    main(
        Args(
            a.scenario,
            tuple(a.teachers),
            tuple(a.arms),
            a.seeds,
            a.queries,
            a.particles,
            a.M,
            a.calibration,
            a.incumbent,
            a.jobs,
            a.out,
        )
    )
