"""Teacher selection: IBPS choosing whom to ask vs round robin vs asking only the best teacher.

A pool of 1 expert + 3 novices + 1 random teacher (``teachers.competence`` levels: delta = 5 % and
50 % of the utility range, and coin flips) teaches one robot (``swarm.learners.multi_teacher``).
Every arm is IBPS; "v2" is the competence estimation of this version (leave-one-out re-scoring,
``incumbent=--incumbent``, default ``"trusted"``), "v1" the previous defaults. Selection arms:

- ``select``: v2, the learner chooses the teacher (forced exploration: 2 answers per teacher,
  then Thompson sampling on expected information per query) and spends ``--calibration`` of the
  answers on calibration queries (an answered pair sent to another teacher);
- ``select-screen``: ``select`` with ``exclude_random=0.5`` (once a teacher is judged random,
  ``p_random >= 1/2`` after its forced exploration, it is no longer asked, neither for queries
  nor for calibration) and ``--screen-calibration`` of the answers on calibration;
- ``select-greedy``: ``select-screen`` with the posterior-mean model instead of Thompson draws;
- ``select-v1``: v1 (refresh without leave-one-out, the verdict moves the best), Thompson
  selection from the first query, no calibration: the previous version's ``select`` arm;
- ``round-robin``: v2, teachers in turn, no calibration;
- ``best-only``: v2, asks only the expert (an oracle on who is best; the upper reference);
- ``round-robin-naive``: IBPS without competence estimation, teachers in turn, the verdict moves
  the best: every answer, the random teacher's included, is taken under the ``M_A`` model (shows
  what the competence model protects against).

Derailing arms (the counterfactual for "a teacher judged random must not derail the learner"): the
expert (the pool's first teacher) and a random teacher answer in turn, ``2 x --expert-answers``
answers, against the expert alone with ``--expert-answers`` answers; same seeds, so the learner's
and the expert's random streams are the same and the first answer is identical:

- ``pair-rr`` / ``expert-alone``: v2 (competence-aware);
- ``pair-rr-naive`` / ``expert-alone-naive``: no competence model.

Every answer (calibration answers included) counts against the budget. Prints, per arm, the
median (quartiles) of answers to goal (censored runs count as budget + 1), of the final true
utility, the runs that reached the goal and lost it again by the end, the share of answers from
each kind of teacher, the measured error rate of the answers received, and for the competence
estimates the answer after which, for good (to the end of the run; budget + 1 if not at the end):
the whole ranking is correct (expert above every novice above the random teacher), the expert is
ranked first, the random teacher is ranked last; and the final ``p_random`` of each kind. Then,
per arm, the expert's answers to goal and the median true utility after ``k`` expert answers
(with the other teachers' answers in between), and what the random teacher's answers did: how
many came from a teacher already judged random (``p_random >= 1/2`` before the answer), how many
of those moved the current best, and how far they turned the posterior mean of ``w``
(``1 - cos``, median and max), next to the same for its answers before it was judged random and
for the expert's answers. Writes ``results.json`` and the printed tables as ``table.txt``.

    python tools/bench_teacher_selection.py --scenario arena --seeds 5 --queries 50 --jobs 1
"""

from __future__ import annotations

import argparse
import ast
import inspect
import json
import math
import multiprocessing as mp
import os
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from swarm.cli_args import positive_float, positive_int, seed

SELECTION_ARMS = (
    "select",
    "select-screen",
    "select-greedy",
    "select-v1",
    "round-robin",
    "best-only",
    "round-robin-naive",
)
DERAIL_ARMS = ("pair-rr", "pair-rr-naive", "expert-alone", "expert-alone-naive")
ARMS = SELECTION_ARMS + DERAIL_ARMS
NAIVE_ARMS = ("round-robin-naive", "pair-rr-naive", "expert-alone-naive")
# true utility is reported after these numbers of expert answers
CHECKPOINTS = (5, 10, 20, 30, 40, 50)


@dataclass(frozen=True)
class Args:
    scenario: str = "arena"
    """scenario to learn"""
    teachers: tuple[str, ...] = ("expert", "novice", "novice", "novice", "random")
    """teacher pool (the first is the best: the best-only arm asks it)"""
    arms: tuple[str, ...] = ARMS
    """arms to run"""
    seeds: int = 5
    """number of seeds per arm"""
    first_seed: int = 0
    """seeds first_seed .. first_seed + seeds - 1"""
    queries: int = 50
    """answer budget per run of the selection arms"""
    expert_answers: int = 40
    """derailing arms: expert answers per run (the pair arms get twice as many answers)"""
    particles: int = 2000
    """particles of the IBPS posterior"""
    M: float = 0.5
    """M_A as a fraction of the learner's utility range (the prior on every teacher's delta)"""
    popsize: int = 12
    """CMA-ES population per generation of self-training"""
    generations: int = 6
    """CMA-ES generations of self-training per query"""
    calibration: float = 0.2
    """share of the answers spent on calibration queries in the select arm"""
    screen_calibration: float = 0.1
    """share of the answers spent on calibration queries in the select-screen/-greedy arms"""
    incumbent: str = "trusted"
    """IBPSLearner.incumbent of the v2 arms"""
    jobs: int = 1
    """worker processes"""
    out: str = "/tmp/bench_teacher_selection"
    """output directory for results.json and table.txt"""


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


def expert_curve(asked: list[str], values: list, expert: str, k_max: int) -> list:
    """``values`` after the k-th answer of ``expert`` and the other answers before its next one.

    Args:
        asked: the teacher of each answer.
        values: one value per answer (e.g. the true utility of the current best after it).
        expert: the teacher whose answers are counted.
        k_max: the largest ``k``.

    Returns:
        ``k_max`` values for ``k = 1 .. k_max`` (None where the expert answered fewer times).
    """
    if len(asked) != len(values):
        raise ValueError(
            f"asked and values must have equal lengths, got {len(asked)}, {len(values)}"
        )
    out: list = [None] * k_max
    k = 0
    for t, v in zip(asked, values, strict=True):
        k += t == expert
        if 1 <= k <= k_max:
            out[k - 1] = v
    return out


def expert_answers_to_goal(asked: list[str], goal_met: list[bool], expert: str) -> int | None:
    """How many answers ``expert`` had given when the goal was first met (None: never)."""
    k = 0
    for t, met in zip(asked, goal_met, strict=True):
        k += t == expert
        if met:
            return k
    return None


class AnswerEffects(TypedDict):
    """What a set of answers did (one cell of :func:`answer_effects`)."""

    n: int
    moved_best: int
    shift: list[float]


def answer_effects(
    asked: list[str],
    p_random: list[dict],
    best_moved: list[bool],
    mean_cos: list,
    teacher: str,
    threshold: float = 0.5,
) -> dict[str, AnswerEffects]:
    """What ``teacher``'s answers did, split by whether it was judged random before each one.

    "Judged random" at answer ``i``: the learner's ``p_random`` of that teacher after answer
    ``i - 1`` is ``>= threshold`` (an unseen teacher, or a learner without estimates, is not).

    Returns:
        ``{"judged": {...}, "unjudged": {...}}``, each with ``n`` (answers), ``moved_best``
        (answers that changed the current best) and ``shift`` (``1 - cos`` of the posterior mean
        before/after each answer, the answers that have one).
    """
    out: dict[str, AnswerEffects] = {
        k: {"n": 0, "moved_best": 0, "shift": []} for k in ("judged", "unjudged")
    }
    for i, t in enumerate(asked):
        if t != teacher:
            continue
        pr = p_random[i - 1].get(t) if i > 0 else None
        cell = out["judged" if pr is not None and pr >= threshold else "unjudged"]
        cell["n"] += 1
        cell["moved_best"] += bool(best_moved[i])
        if mean_cos[i] is not None:
            cell["shift"].append(1.0 - float(mean_cos[i]))
    return out


def arm_setup(args: Args, arm: str) -> tuple[tuple[str, ...], int, str]:
    """``(teacher pool, answer budget, harness selection)`` of an arm."""
    if arm in ("pair-rr", "pair-rr-naive"):
        return (args.teachers[0], "random"), 2 * args.expert_answers, "round-robin"
    if arm in ("expert-alone", "expert-alone-naive"):
        return (args.teachers[0],), args.expert_answers, "fixed"
    selection = "fixed" if arm == "best-only" else "round-robin"
    if arm.startswith("select"):
        selection = "learner"
    return tuple(args.teachers), args.queries, selection


def learner_params(args: Args, arm: str) -> dict:
    """IBPSLearner hyperparameters of an arm (module docstring)."""
    base = {
        "n_particles": args.particles,
        "M": args.M,
        "popsize": args.popsize,
        "generations": args.generations,
    }
    if arm in NAIVE_ARMS:
        return {**base, "competence": False}
    if arm == "select-v1":
        return base
    v2 = {**base, "leave_one_out": True, "incumbent": args.incumbent}
    if arm == "select":
        return {**v2, "min_answers": 2, "calibration": args.calibration}
    if arm in ("select-screen", "select-greedy"):
        screen: dict[str, object] = {
            "min_answers": 2,
            "calibration": args.screen_calibration,
            "exclude_random": 0.5,
        }
        if arm == "select-greedy":
            screen["teacher_selection"] = "greedy"
        return {**v2, **screen}
    return v2


def _one(job: tuple[Args, str, int]) -> dict:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from swarm.learners.ibps_learner import IBPSLearner
    from swarm.learners.multi_teacher import learn_multi

    args, arm, seed = job
    pool, budget, selection = arm_setup(args, arm)
    learner = IBPSLearner(**learner_params(args, arm))
    t0 = time.perf_counter()
    r = learn_multi(args.scenario, learner, pool, budget, seed, selection=selection)
    d = r.to_dict()
    d["arm"] = arm
    d["pool"] = list(pool)
    d["wall_seconds"] = time.perf_counter() - t0
    order = true_order(pool)
    aware = arm not in NAIVE_ARMS and len(pool) > 1
    ids = r.teacher_ids
    d["rank_settled"] = rank_settled(r.competence, ids, order) if aware else None
    d["expert_top_settled"] = (
        settled([first_ranked(c, ids, order, True) for c in r.competence]) if aware else None
    )
    d["random_last_settled"] = (
        settled([first_ranked(c, ids, order, False) for c in r.competence]) if aware else None
    )
    d["goal_lost"] = r.queries_to_goal is not None and not r.goal_met[-1]
    expert = ids[0]
    d["expert_answers_to_goal"] = expert_answers_to_goal(r.asked, r.goal_met, expert)
    d["expert_curve"] = expert_curve(r.asked, r.true_utility, expert, max(CHECKPOINTS))
    d["effects"] = {
        spec: answer_effects(r.asked, r.p_random, r.best_moved, r.mean_cos, tid)
        for tid, spec in zip(ids, pool, strict=True)
        if spec in ("random", pool[0])
    }
    print(
        f"{arm} seed {seed}: to goal {r.queries_to_goal}, final {r.true_utility[-1]:.3g}, "
        f"{d['wall_seconds']:.0f} s",
        flush=True,
    )
    return d


def _quart(values: list[float]) -> str:
    q1, m, q3 = np.percentile(np.asarray(values, dtype=float), [25, 50, 75])
    return f"{m:.3g} ({q1:.3g}-{q3:.3g})"


def _effects_summary(rs: list[dict], spec: str) -> dict | None:
    cells = [r["effects"][spec] for r in rs if spec in r["effects"]]
    if not cells:
        return None
    out = {}
    for key in ("judged", "unjudged"):
        shift = [x for c in cells for x in c[key]["shift"]]
        out[key] = {
            "n": sum(c[key]["n"] for c in cells),
            "moved_best": sum(c[key]["moved_best"] for c in cells),
            "shift_median": float(np.median(shift)) if shift else None,
            "shift_max": float(np.max(shift)) if shift else None,
        }
    return out


def summarize(args: Args, runs: list[dict]) -> list[dict]:
    rows = []
    for arm in args.arms:
        rs = [r for r in runs if r["arm"] == arm]
        if not rs:
            continue
        pool = rs[0]["pool"]
        budget = rs[0]["queries"]
        kinds = sorted(set(pool))
        qtg = [r["queries_to_goal"] or budget + 1 for r in rs]
        share = {}
        for k in kinds:
            ids = [t for t, s in zip(rs[0]["teacher_ids"], pool, strict=True) if s == k]
            share[k] = float(np.mean([np.mean([a in ids for a in r["asked"]]) for r in rs]))
        aware = arm not in NAIVE_ARMS and len(pool) > 1

        def when(key: str, rs: list[dict] = rs, aware: bool = aware, budget: int = budget):
            if not aware:
                return None
            v = [r[key] for r in rs]
            med = float(np.median([x if x is not None else budget + 1 for x in v]))
            return {"median": med, "per_seed": v}

        p_final = {}
        for k in kinds:
            ids = [t for t, s in zip(rs[0]["teacher_ids"], pool, strict=True) if s == k]
            vals = [r["p_random"][-1].get(t) for r in rs for t in ids] if aware else []
            vals = [v for v in vals if v is not None]
            p_final[k] = float(np.median(vals)) if vals else None
        n_expert = [sum(a == r["teacher_ids"][0] for a in r["asked"]) for r in rs]
        curve = {}
        for k in CHECKPOINTS:
            vals = [r["expert_curve"][k - 1] for r in rs if r["expert_curve"][k - 1] is not None]
            if len(vals) == len(rs):
                curve[k] = float(np.median(vals))
        eatg = [r["expert_answers_to_goal"] for r in rs]
        rows.append(
            {
                "arm": arm,
                "pool": pool,
                "budget": budget,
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
                "expert_answers": float(np.median(n_expert)),
                "expert_answers_to_goal": {
                    "median": float(np.median([x or max(n_expert) + 1 for x in eatg])),
                    "per_seed": eatg,
                },
                "utility_at_expert_answers": curve,
                "random_effects": _effects_summary(rs, "random"),
                "expert_effects": _effects_summary(rs, pool[0]),
                "seeds": [r["seed"] for r in rs],
                "runs": len(rs),
            }
        )
    return rows


def _seeds(v: list) -> str:
    return ", ".join("-" if x is None else str(x) for x in v)


def _fmt(x: float | None, spec: str = ".3g") -> str:
    return "-" if x is None else format(x, spec)


def format_tables(rows: list[dict]) -> str:
    """The summary as two markdown tables: selection, and derailing."""
    lines = [
        "| arm | answers to goal, median [per seed] | reached / lost again | final true utility"
        " (IQR) | errors on answers | share expert / novices / random | calibration share |"
        " ranking correct for good at [per seed] | expert first for good at | random last for"
        " good at | final p_random: expert / novices / random |",
        "| --- | --- | --- | --- | ---: | --- | ---: | --- | --- | --- | --- |",
    ]
    for r in rows:
        sh = r["share"]
        pr = r["p_random_final"]

        def when(key: str, r: dict = r) -> str:
            w = r[key]
            return "-" if w is None else f"{w['median']:.3g} [{_seeds(w['per_seed'])}]"

        lines.append(
            f"| {r['arm']} | {r['queries_to_goal'].split(' ')[0]} [{_seeds(r['per_seed'])}] | "
            f"{r['reached']} / {r['goal_lost']} | {r['final_utility']} | "
            f"{r['error_rate'].split(' ')[0]} | "
            + " / ".join(f"{100 * sh.get(k, 0.0):.0f}" for k in ("expert", "novice", "random"))
            + f" % | {100 * r['calibration_share']:.0f} % | {when('rank_settled')} | "
            f"{when('expert_top_settled')} | {when('random_last_settled')} | "
            + " / ".join(_fmt(pr.get(k), ".2f") for k in ("expert", "novice", "random"))
            + " |"
        )
    cps = [
        k
        for k in CHECKPOINTS
        if any(k in {int(c) for c in r["utility_at_expert_answers"]} for r in rows)
    ]
    # cells joined by " | ": with no checkpoint reached the utility columns are left out
    head = [
        "arm",
        "expert answers (of all)",
        "expert answers to goal, median [per seed]",
        "reached / lost again",
        *(f"utility @{k} expert" for k in cps),
        "random's answers judged random: n / moved best / 1-cos median, max",
        "random's answers not (yet) judged random: n / moved best / 1-cos median",
        "expert's answers: 1-cos median",
    ]
    sep = ["---"] * 4 + ["---:"] * len(cps) + ["---"] * 3
    lines += ["", "| " + " | ".join(head) + " |", "| " + " | ".join(sep) + " |"]
    for r in rows:
        curve = {int(k): v for k, v in r["utility_at_expert_answers"].items()}
        e = r["expert_answers_to_goal"]
        re_ = r["random_effects"]
        ee = r["expert_effects"]
        if re_ is None:
            rj = ru = "-"
        else:
            j, u = re_["judged"], re_["unjudged"]
            rj = (
                f"{j['n']} / {j['moved_best']} / {_fmt(j['shift_median'], '.2g')}, "
                f"{_fmt(j['shift_max'], '.2g')}"
            )
            ru = f"{u['n']} / {u['moved_best']} / {_fmt(u['shift_median'], '.2g')}"
        es = "-" if ee is None else _fmt(ee["unjudged"]["shift_median"], ".2g")
        cells = [
            r["arm"],
            f"{r['expert_answers']:.0f} ({r['budget']})",
            f"{e['median']:.3g} [{_seeds(e['per_seed'])}]",
            f"{r['reached']} / {r['goal_lost']}",
            *(_fmt(curve.get(k)) for k in cps),
            rj,
            ru,
            es,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(args: Args) -> list[dict]:
    unknown = [a for a in args.arms if a not in ARMS]
    if unknown:
        raise ValueError(f"arms must be among {ARMS}, got {unknown}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    jobs = [(args, arm, seed) for arm in args.arms for seed in seeds]
    t0 = time.perf_counter()
    if args.jobs > 1:
        with mp.get_context("spawn").Pool(args.jobs) as pool:
            runs = pool.map(_one, jobs, chunksize=1)
    else:
        runs = [_one(j) for j in jobs]
    rows = summarize(args, runs)
    table = format_tables(rows)
    print(table)
    (out / "results.json").write_text(
        json.dumps({"args": asdict(args), "summary": rows, "runs": runs})
    )
    (out / "table.txt").write_text(table + "\n")
    print(f"total {time.perf_counter() - t0:.0f} s with {args.jobs} jobs")
    return rows


def _field_docs() -> dict[str, str]:
    """The docstring under each field of :class:`Args` (the ``--help`` text)."""
    cls = ast.parse(inspect.getsource(Args)).body[0]
    assert isinstance(cls, ast.ClassDef)  # the source of a class is its class statement
    out = {}
    for node, nxt in zip(cls.body, cls.body[1:], strict=False):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
        ):
            out[node.target.id] = str(nxt.value.value)
    return out


# parse-time checks of the counts and seeds (the other fields take the type of their default)
_TYPES = {
    "seeds": positive_int,
    "first_seed": seed,
    "queries": positive_int,
    "expert_answers": positive_int,
    "particles": positive_int,
    "M": positive_float,
    "popsize": positive_int,
    "generations": positive_int,
    "jobs": positive_int,
}


def build_parser() -> argparse.ArgumentParser:
    """The command line: one flag per field of :class:`Args`."""
    d = Args()
    docs = _field_docs()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in fields(Args):
        flag = "--" + f.name.replace("_", "-")
        default = getattr(d, f.name)
        if isinstance(default, tuple):
            choices = ARMS if f.name == "arms" else None
            p.add_argument(
                flag, nargs="+", default=list(default), help=docs[f.name], choices=choices
            )
        else:
            kind = _TYPES.get(f.name, type(default))
            p.add_argument(flag, type=kind, default=default, help=docs[f.name])
    return p


def _parse(argv: list[str] | None = None) -> Args:
    a = vars(build_parser().parse_args(argv))
    kwargs: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in a.items()}
    return Args(**kwargs)


if __name__ == "__main__":
    main(_parse())
