"""Reproduce seed 1's IBPS experiments, and compare IBPS with APRIL under noisy teachers.

Experiments (``--exp``):

- ``gridworld`` (seed experiment 2): the 5 x 5 grid world (``scenarios.mdps.gridworld``: 25
  states, 5 unreliable actions, the seed's reward table, H = 300, gamma = 0.95), deterministic
  tabular policies, descriptor = the discounted visitation histogram. Each iteration the robot
  samples ``candidates`` particles from its IBPS posterior, computes their optimal policies by
  value iteration (the seed's "iterative process"), and demonstrates the one with the largest
  EPU paired with its current best; the simulated expert answers with delta uniform on
  ``[0, M_E]`` per query (the seed's model with ``M = M_E``), the robot assumes ``[0, M_A]``.
  Grid over ``(M_E, M_A)`` with ``M_A >= M_E``; records the true return ``J`` of the demonstrated
  policy and whether the expert erred, per iteration.
- ``compare-grid``: queries to goal (the best policy's ``J >= goal_fraction * J*``) of IBPS and
  APRIL (Ranking-SVM + AEUS, ``swarm.learners.aeus``) on the grid world under delta teachers of
  increasing noise (fixed delta, as a fraction of the utility range).
- ``compare-maze``: the same on the ``maze`` scenario through the synchronous harness
  (``swarm.learners.harness.learn``) with ``APRIL`` and ``IBPSLearner``.
- ``docking`` (seed experiment 1): the ``docking`` scenario with a discretized camera, 16 states
  (the other robot in view: 5 bearing bins x 3 distance bins; or not in view) and 5 actions
  (:data:`DOCK_ACTIONS`); a tabular policy state -> action runs in ``swarm.env.SwarmEnv``
  directly (``copies`` evaluates a batch of policies in one simulation). Descriptor = the
  normalized histogram of visited camera states. Each iteration the robot mutates its current
  best (1 to 3 states get a new action) into ``candidates`` policies, rolls them out, and
  demonstrates the one with the largest EPU against its best; the teacher is a delta teacher
  judging by the scenario's hidden utility ``dock``.

Units on the grid world. The robot's utility is ``<w, phi>`` with ``|w| = 1`` (sphere prior); the
teacher judges by ``<r / |r|, phi>`` (the hidden reward direction on the same sphere, so both live
in the same units: ``J = Z |r| <r / |r|, phi>``). ``M_E``, ``M_A`` and teacher deltas are written as
fractions of ``R = max_s r_s / |r| - min_s r_s / |r|`` (0.755), the range of that utility over
one-state descriptors.

    python tools/reproduce_ibps.py --exp gridworld --runs 21 --out docs/results/ibps
    python tools/reproduce_ibps.py --exp compare-grid --runs 21
    python tools/reproduce_ibps.py --exp compare-maze --runs 5 --queries 40
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from swarm.cli_args import nonnegative_float, positive_float, positive_int

EXPERIMENTS = ("gridworld", "compare-grid", "compare-maze", "docking")


@dataclass(frozen=True)
class Args:
    exp: str = "gridworld"
    """experiment: gridworld, compare-grid or compare-maze"""
    runs: int = 21
    """runs (seeds 0 .. runs-1) per setting"""
    iterations: int = 30
    """queries per run (grid world)"""
    particles: int = 10_000
    """IBPS particles (grid world)"""
    candidates: int = 30
    """candidate policies per iteration (optimal policies of sampled w)"""
    m_e: tuple[float, ...] = (0.1, 0.5, 1.0)
    """expert noise levels M_E (fractions of R)"""
    m_a_factors: tuple[float, ...] = (1.0, 2.0, 4.0)
    """robot assumptions M_A = factor * M_E"""
    deltas: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.5)
    """teacher deltas for the comparisons (fractions of the utility range)"""
    m_a: float = 0.5
    """IBPS's M_A in the comparisons (fixed, not tuned to the teacher)"""
    goal_fraction: float = 0.95
    """grid-world goal: J(best) >= goal_fraction * J*"""
    queries: int = 40
    """query budget (comparisons)"""
    jobs: int = 2
    """worker processes"""
    out: str = "/tmp/reproduce_ibps"
    """output directory"""


# --------------------------------------------------------------------------------------------------
# Grid world machinery
# --------------------------------------------------------------------------------------------------


def optimal_policies(gw, rewards: np.ndarray, tol: float = 1e-8) -> np.ndarray:
    """Greedy optimal deterministic policies for ``(K, S)`` state rewards, ``(K, S)`` ints."""
    p, g = gw.transitions, gw.gamma
    v = np.zeros_like(rewards)
    for _ in range(5000):
        q = rewards[:, :, None] + g * np.einsum("sat,kt->ksa", p, v)
        v_new = q.max(axis=2)
        if np.max(np.abs(v_new - v)) < tol:
            break
        v = v_new
    return np.argmax(q, axis=2)


def descriptors(gw, policies: np.ndarray) -> np.ndarray:
    """Discounted visitation histograms ``(K, S)`` of ``(K, S)`` deterministic policies."""
    return np.stack([gw.visitation_descriptor(pol) for pol in policies])


def _grid_setup():
    from scenarios.mdps.gridworld import GridWorld

    gw = GridWorld()
    r_hat = gw.reward / np.linalg.norm(gw.reward)
    big_r = float(r_hat.max() - r_hat.min())
    _, _, pi_star = gw.value_iteration()
    return gw, r_hat, big_r, gw.expected_return(pi_star)


def _sample_verdict(z: float, model, rng: np.random.Generator) -> str:
    return "a" if rng.random() < float(model.prob(z)) else "b"


def grid_run(
    seed: int,
    m_e: float,
    m_a: float,
    iterations: int,
    particles: int,
    candidates: int,
    learner: str = "ibps",
    teacher_delta: float | None = None,
    goal_fraction: float = 0.95,
) -> dict:
    """One grid-world run; returns per-iteration true returns and teacher errors.

    Args:
        seed: run seed (learner and teacher streams derive from it).
        m_e: expert noise ``M_E`` (delta uniform on [0, M_E R] per query), used when
            ``teacher_delta`` is None.
        m_a: the robot's ``M_A`` (fraction of R).
        iterations: queries.
        particles: IBPS particles.
        candidates: candidate policies per iteration.
        learner: ``"ibps"`` or ``"april"``.
        teacher_delta: a fixed-delta teacher instead (fraction of R).
        goal_fraction: goal threshold on ``J(best) / J*``.
    """
    from swarm.learners.aeus import AEUS
    from swarm.learners.ibps import IBPS, DeltaMixtureModel, ResponseModel, UniformDeltaModel

    gw, r_hat, big_r, j_star = _grid_setup()
    rng = np.random.default_rng([seed, 1])
    trng = np.random.default_rng([seed, 2])
    teacher: ResponseModel
    if teacher_delta is None:
        teacher = UniformDeltaModel(m_e * big_r)
    else:
        teacher = DeltaMixtureModel([teacher_delta * big_r], [1.0])
    d = gw.n_states
    post = None
    if learner == "ibps":
        post = IBPS(
            n_particles=particles, M=m_a * big_r, prior="sphere", random_state=seed
        ).initialize(d=d)
    pols = rng.integers(0, gw.n_actions, size=(2, d))
    phis = descriptors(gw, pols)
    archive_pol = [pols[1]]
    archive_phi = [phis[1]]
    constraints: list[tuple[int, int]] = []
    best = 0
    shown_j, best_j, errors = [], [], []
    chal_pol, chal_phi = pols[0], phis[0]
    to_goal = None
    for it in range(iterations):
        z = float(r_hat @ (chal_phi - archive_phi[best]))
        verdict = _sample_verdict(z, teacher, trng)
        errors.append(bool((verdict == "a" and z < 0) or (verdict == "b" and z > 0)))
        shown_j.append(gw.expected_return(chal_pol))
        archive_pol.append(chal_pol)
        archive_phi.append(chal_phi)
        ci = len(archive_phi) - 1
        if post is not None:
            post.update_answer(chal_phi, archive_phi[best], verdict)
        constraints.append((ci, best) if verdict == "a" else (best, ci))
        if verdict == "a":
            best = ci
        bj = gw.expected_return(archive_pol[best])
        best_j.append(bj)
        if to_goal is None and bj >= goal_fraction * j_star:
            to_goal = it + 1
        # next challenger
        arch = np.stack(archive_phi)
        if post is not None:
            idx = rng.choice(post.particles_.shape[0], size=candidates, p=post.weights_)
            ws = np.concatenate([post.particles_[idx], post.mean_[None]])
        else:
            model = AEUS(C=1.0).fit(arch, np.asarray(constraints), best)
            g = rng.standard_normal((candidates, d))
            ws = np.concatenate([g / np.linalg.norm(g, axis=1, keepdims=True), model.w_[None]])
        cand_pol = optimal_policies(gw, ws)
        cand_phi = descriptors(gw, cand_pol)
        if post is not None:
            scores = post.epu(cand_phi, arch[best], candidates_for_max=arch)
        else:
            scores = model.score(cand_phi)
        # never re-show the incumbent itself
        same = np.all(cand_pol == archive_pol[best][None], axis=1)
        scores = np.where(same, -np.inf, scores)
        k = int(np.argmax(scores)) if np.isfinite(scores).any() else 0
        chal_pol, chal_phi = cand_pol[k], cand_phi[k]
    return {
        "seed": seed,
        "learner": learner,
        "m_e": m_e,
        "m_a": m_a,
        "teacher_delta": teacher_delta,
        "shown_j": shown_j,
        "best_j": best_j,
        "errors": errors,
        "j_star": j_star,
        "queries_to_goal": to_goal,
    }


# --------------------------------------------------------------------------------------------------
# Docking with a tabular camera controller
# --------------------------------------------------------------------------------------------------

DOCK_ACTIONS = np.array([[1.0, 1.0], [-0.5, 0.5], [0.5, -0.5], [0.3, 1.0], [1.0, 0.3]])
"""(left, right) wheel speeds: forward, turn left, turn right, arc left, arc right."""
DOCK_STATES = 16


def camera_state(obs: np.ndarray, ir_rays: int = 8) -> np.ndarray:
    """Discretized camera state of each robot, ``(n,)`` ints in ``[0, 16)``.

    ``obs[:, R]`` is "visible", ``obs[:, R + 1]`` the bearing / (fov / 2) in [-1, 1] and
    ``obs[:, R + 2]`` the distance / range in [0, 1] of the nearest robot. Not visible -> 15;
    visible -> ``5 * distance_bin + bearing_bin`` with 5 equal bearing bins and distance bins
    ``[0, 1/3), [1/3, 2/3), [2/3, 1]``.
    """
    vis = obs[:, ir_rays] > 0.5
    bearing = np.clip(((obs[:, ir_rays + 1] + 1.0) / 2.0 * 5).astype(int), 0, 4)
    dist = np.clip((obs[:, ir_rays + 2] * 3).astype(int), 0, 2)
    return np.where(vis, 5 * dist + bearing, DOCK_STATES - 1)


def dock_rollouts(policies: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Roll ``(K, 16)`` tabular policies out from one common start.

    Returns:
        descriptors ``(K, 16)`` (visited-state histograms) and hidden utilities ``(K,)``.
    """
    import scenarios
    from protocol.demonstration import Demonstration
    from swarm.env import SwarmEnv

    sc = scenarios.get("docking")
    k = len(policies)
    env = SwarmEnv(sc, copies=k)
    obs = env.reset_arrays(seed=seed, common_start=True)
    per = env.n // k  # robots per copy (the static target is not a robot of the env)
    own = np.arange(k) * per
    hist = np.zeros((k, DOCK_STATES))
    tracks = np.zeros((k, sc.horizon + 1, 3))
    tracks[:, 0] = env.poses[own]
    actions = np.zeros((env.n, 2))
    for t in range(sc.horizon):
        st = camera_state(obs)[own]
        hist[np.arange(k), st] += 1.0
        actions[own] = DOCK_ACTIONS[policies[np.arange(k), st]]
        obs, _, _, _ = env.step_arrays(actions)
        tracks[:, t + 1] = env.poses[own]
    env.close()
    util = np.array(
        [
            sc.utility(
                Demonstration("docking", f"p{i}", tracks[i][None], hist[i] / hist[i].sum(), 0.1)
            )
            for i in range(k)
        ]
    )
    return hist / hist.sum(axis=1, keepdims=True), util


def dock_run(
    seed: int, iterations: int, particles: int, candidates: int, m_a: float, teacher_delta: float
) -> dict:
    """One docking run: IBPS over tabular camera policies; true utility per iteration."""
    from swarm.learners.ibps import IBPS, DeltaMixtureModel
    from swarm.learners.ibps_learner import utility_range

    rng = np.random.default_rng([seed, 1])
    trng = np.random.default_rng([seed, 2])
    teacher = DeltaMixtureModel([teacher_delta * 2.0], [1.0])  # dock utility range is 2
    probe = IBPS(n_particles=particles, prior="sphere", random_state=seed)
    spread = utility_range(probe.initialize(d=DOCK_STATES).particles_)
    post = IBPS(
        n_particles=particles, M=m_a * spread, prior="sphere", random_state=seed
    ).initialize(d=DOCK_STATES)
    pols = rng.integers(0, len(DOCK_ACTIONS), size=(2, DOCK_STATES))
    phis, utils = dock_rollouts(pols, seed)
    arch_phi, arch_u, arch_pol = [phis[1]], [utils[1]], [pols[1]]
    best = 0
    chal = (pols[0], phis[0], utils[0])
    shown_u, best_u, errors = [], [], []
    for _ in range(iterations):
        z = float(chal[2] - arch_u[best])
        verdict = _sample_verdict(z, teacher, trng)
        errors.append(bool((verdict == "a" and z < 0) or (verdict == "b" and z > 0)))
        shown_u.append(float(chal[2]))
        post.update_answer(chal[1], arch_phi[best], verdict)
        arch_pol.append(chal[0])
        arch_phi.append(chal[1])
        arch_u.append(chal[2])
        if verdict == "a":
            best = len(arch_phi) - 1
        best_u.append(float(arch_u[best]))
        cand = np.repeat(arch_pol[best][None], candidates, axis=0)
        for c in range(candidates):
            n_mut = int(rng.integers(1, 4))
            states = rng.choice(DOCK_STATES, size=n_mut, replace=False)
            cand[c, states] = rng.integers(0, len(DOCK_ACTIONS), size=n_mut)
        cphi, cu = dock_rollouts(cand, seed)
        scores = post.epu(cphi, arch_phi[best], candidates_for_max=np.stack(arch_phi))
        j = int(np.argmax(scores))
        chal = (cand[j], cphi[j], cu[j])
    w_mean = post.mean_
    return {
        "seed": seed,
        "shown_utility": shown_u,
        "best_utility": best_u,
        "errors": errors,
        "state_weights": w_mean.tolist(),
    }


def _dock_job(job: tuple) -> dict:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    return dock_run(*job)


def _grid_job(job: tuple) -> dict:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    return grid_run(*job)


def _maze_job(job: tuple) -> dict:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from swarm.learners.april import APRIL
    from swarm.learners.harness import learn
    from swarm.learners.ibps_learner import IBPSLearner

    learner, delta, seed, queries, m_a = job
    teacher = "oracle" if delta == 0 else f"delta={delta}"
    lrn = APRIL() if learner == "april" else IBPSLearner(n_particles=2000, M=m_a)
    t0 = time.perf_counter()
    r = learn("maze", lrn, teacher, queries, seed, stop_at_goal=True)
    return {
        "learner": learner,
        "teacher_delta": delta,
        "seed": seed,
        "queries_to_goal": r.queries_to_goal,
        "final_utility": r.true_utility[-1],
        "error_rate": r.teacher_error_rate,
        "queries": len(r.verdicts),
        "wall_seconds": time.perf_counter() - t0,
    }


def _pool(fn, jobs: list, n: int) -> list[dict]:
    if n > 1:
        with mp.get_context("spawn").Pool(n) as pool:
            return pool.map(fn, jobs, chunksize=1)
    return [fn(j) for j in jobs]


def _median_censored(values: list[int | None], budget: int) -> float:
    return float(np.median([v if v is not None else budget + 1 for v in values]))


def summarize_gridworld(runs: list[dict]) -> list[dict]:
    rows = []
    for key in sorted({(r["m_e"], r["m_a"]) for r in runs}):
        rs = [r for r in runs if (r["m_e"], r["m_a"]) == key]
        shown = np.array([r["shown_j"] for r in rs])
        err = np.array([r["errors"] for r in rs], dtype=float)
        n_it = shown.shape[1]
        marks = sorted({0, 4, 9, 19, n_it - 1} & set(range(n_it)))
        rows.append(
            {
                "M_E": key[0],
                "M_A": key[1],
                "runs": len(rs),
                "J_shown_median": {str(i + 1): float(np.median(shown[:, i])) for i in marks},
                "J_best_final_median": float(np.median([r["best_j"][-1] for r in rs])),
                "error_rate_by_iteration": {
                    f"{a + 1}-{b}": float(err[:, a:b].mean())
                    for a, b in ((0, 10), (10, 20), (20, n_it))
                    if a < n_it
                },
                "error_rate": float(err.mean()),
                "J_star": rs[0]["j_star"],
            }
        )
    return rows


def summarize_compare(runs: list[dict], budget: int) -> list[dict]:
    rows = []
    for delta in sorted({r["teacher_delta"] for r in runs}):
        row: dict = {"teacher_delta": delta}
        for learner in ("april", "ibps"):
            rs = [r for r in runs if r["teacher_delta"] == delta and r["learner"] == learner]
            if not rs:
                continue
            err = [float(np.mean(r["errors"])) if "errors" in r else r["error_rate"] for r in rs]
            row[learner] = {
                "queries_to_goal_median": _median_censored(
                    [r["queries_to_goal"] for r in rs], budget
                ),
                "reached": sum(r["queries_to_goal"] is not None for r in rs),
                "runs": len(rs),
                "error_rate_median": float(np.median(err)),
            }
        if "april" in row and "ibps" in row:
            row["ratio_ibps_over_april"] = (
                row["ibps"]["queries_to_goal_median"] / row["april"]["queries_to_goal_median"]
            )
        rows.append(row)
    return rows


def main(args: Args) -> list[dict]:
    if args.exp not in EXPERIMENTS:
        raise ValueError(f"exp must be one of {EXPERIMENTS}, got {args.exp!r}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jobs: list[tuple]  # one experiment's job arguments (a different tuple per experiment)
    if args.exp == "gridworld":
        jobs = [
            (seed, m_e, f * m_e, args.iterations, args.particles, args.candidates)
            for m_e in args.m_e
            for f in args.m_a_factors
            for seed in range(args.runs)
        ]
        runs = _pool(_grid_job, jobs, args.jobs)
        rows = summarize_gridworld(runs)
    elif args.exp == "compare-grid":
        jobs = [
            (
                seed,
                0.0,
                args.m_a,
                args.queries,
                args.particles,
                args.candidates,
                learner,
                delta,
                args.goal_fraction,
            )
            for delta in args.deltas
            for learner in ("april", "ibps")
            for seed in range(args.runs)
        ]
        runs = _pool(_grid_job, jobs, args.jobs)
        rows = summarize_compare(runs, args.queries)
    elif args.exp == "docking":
        jobs = [
            (seed, args.iterations, args.particles, args.candidates, args.m_a, args.deltas[0])
            for seed in range(args.runs)
        ]
        runs = _pool(_dock_job, jobs, args.jobs)
        shown = np.array([r["shown_utility"] for r in runs])
        bests = np.array([r["best_utility"] for r in runs])
        marks = sorted({0, 4, 9, 19, shown.shape[1] - 1} & set(range(shown.shape[1])))
        rows = [
            {
                "runs": len(runs),
                "teacher_delta": args.deltas[0],
                "utility_shown_mean": {str(i + 1): float(shown[:, i].mean()) for i in marks},
                "utility_best_median": {str(i + 1): float(np.median(bests[:, i])) for i in marks},
                "docked_runs_final": int(np.sum(bests[:, -1] > 1.0)),
                "error_rate": float(np.mean([np.mean(r["errors"]) for r in runs])),
            }
        ]
    else:
        jobs = [
            (learner, delta, seed, args.queries, args.m_a)
            for delta in args.deltas
            for learner in ("april", "ibps")
            for seed in range(args.runs)
        ]
        runs = _pool(_maze_job, jobs, args.jobs)
        rows = summarize_compare(runs, args.queries)
    for row in rows:
        print(json.dumps(row))
    path = out / f"{args.exp}.json"
    path.write_text(json.dumps({"args": asdict(args), "summary": rows, "runs": runs}))
    print(f"wrote {path}; total {time.perf_counter() - t0:.0f} s with {args.jobs} jobs")
    return rows


def _goal_fraction(text: str) -> float:
    """A fraction in ``(0, 1]`` of the optimal return."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}") from None
    if not 0 < v <= 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {v}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The command line (counts, noise levels and the goal fraction checked at parse time)."""
    d = Args()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--exp", default=d.exp, choices=EXPERIMENTS)
    p.add_argument("--runs", type=positive_int, default=d.runs)
    p.add_argument("--iterations", type=positive_int, default=d.iterations)
    p.add_argument("--particles", type=positive_int, default=d.particles)
    p.add_argument("--candidates", type=positive_int, default=d.candidates)
    p.add_argument("--m-e", type=positive_float, nargs="+", default=list(d.m_e))
    p.add_argument("--m-a-factors", type=positive_float, nargs="+", default=list(d.m_a_factors))
    p.add_argument("--deltas", type=nonnegative_float, nargs="+", default=list(d.deltas))
    p.add_argument("--m-a", type=positive_float, default=d.m_a)
    p.add_argument("--goal-fraction", type=_goal_fraction, default=d.goal_fraction)
    p.add_argument("--queries", type=positive_int, default=d.queries)
    p.add_argument("--jobs", type=positive_int, default=d.jobs)
    p.add_argument("--out", default=d.out)
    return p


def parse_args(argv: list[str] | None = None) -> Args:
    """Parse ``argv`` (default ``sys.argv[1:]``); bad arguments exit with status 2."""
    a = build_parser().parse_args(argv)
    return Args(
        a.exp,
        a.runs,
        a.iterations,
        a.particles,
        a.candidates,
        tuple(a.m_e),
        tuple(a.m_a_factors),
        tuple(a.deltas),
        a.m_a,
        a.goal_fraction,
        a.queries,
        a.jobs,
        a.out,
    )


if __name__ == "__main__":
    main(parse_args())
