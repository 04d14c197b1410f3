"""Seed 1, "On standard RL problems": APRIL vs PPL vs inverse RL on mountain car and cancer.

Problems (``--problem``): ``mountain_car`` (:mod:`scenarios.mdps.mountain_car`, gymnasium's
``MountainCar-v0``) and ``cancer`` (:mod:`scenarios.mdps.cancer`, Zhao, Kosorok & Zeng 2009).
For each seed ``s`` (the start state: gymnasium's reset seed ``s``, or the patient drawn with seed
``s``; one fixed start per seed):

* **expert demonstration** = the best (by hidden utility) of ``n_random`` policies with parameters
  drawn ``N(0, I)`` (the seed: "IRL is provided with the best trajectory out of 1,000");
* **IRL** = Abbeel & Ng's projection algorithm (:mod:`swarm.learners.irl`) on its descriptor, the
  RL step being CMA-ES over policy parameters maximizing ``w . phi`` (warm-started at the
  previous step's policy), from one more random policy; reported: the hidden utility of the
  policy whose descriptor is closest to the expert's;
* **APRIL** and **PPL** (:func:`swarm.learners.generic_april.run_april`) with a simulated teacher
  (default the oracle), ``queries`` queries each.

Prints, per query, the median (over seeds) hidden utility of APRIL's and PPL's best, the median
IRL and expert utilities, and the number of queries after which APRIL's median reaches IRL's;
writes ``results_<problem>.json`` and ``standard_rl_<problem>.png`` to ``out``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cma
import numpy as np

from scenarios.mdps.cancer import Cancer
from scenarios.mdps.mountain_car import MountainCar
from swarm.cli_args import nonnegative_float, positive_float, positive_int
from swarm.descriptors import smooth_occupancy
from swarm.learners.generic_april import run_april
from swarm.learners.irl import projection_irl
from teachers import parse_teacher_spec


@dataclass(frozen=True)
class Args:
    problem: str = "mountain_car"
    """mountain_car or cancer"""
    seeds: int = 5
    """seeds 0 .. seeds-1 (start state, random policies, CMA-ES, teacher)"""
    queries: int = 40
    """query budget of APRIL and PPL (after the initial comparison)"""
    teacher: str = "oracle"
    """teacher spec (teachers.parse_teacher_spec) on the utility range [0, 1]"""
    n_random: int = 1000
    """random policies whose best trajectory is the expert's demonstration"""
    irl_iters: int = 10
    """RL steps of the projection algorithm"""
    irl_popsize: int = 10
    """CMA-ES population of each IRL RL step"""
    irl_generations: int = 10
    """CMA-ES generations of each IRL RL step"""
    popsize: int = 8
    """CMA-ES population of APRIL's / PPL's self-training"""
    generations: int = 4
    """CMA-ES generations of APRIL's / PPL's self-training per query"""
    sigma0: float = 0.5
    """CMA-ES initial step size (all learners)"""
    out: str = "runs/standard_rl"
    """output directory for results_<problem>.json and the plot (the committed results are in
    docs/results/standard_rl, written with that --out)"""
    smooth: float = 0.0
    """blur every descriptor (the 6 x 6 state histogram) with a Gaussian kernel of this many
    cells (`swarm.descriptors.smooth_occupancy`), for every learner and IRL alike; 0: none"""
    plot: bool = True
    """write the PNG"""


PROBLEMS = {"mountain_car": MountainCar, "cancer": Cancer}


class Smoothed:
    """A problem whose descriptors are blurred over their square state grid (`Args.smooth`)."""

    def __init__(self, problem: MountainCar | Cancer, sigma: float) -> None:
        side = int(round(problem.descriptor_dim**0.5))
        if side * side != problem.descriptor_dim:
            raise ValueError(f"descriptor_dim {problem.descriptor_dim} is not a square grid")
        self._problem, self._bins, self._sigma = problem, (side, side), float(sigma)

    def __getattr__(self, name: str):
        return getattr(self._problem, name)

    def evaluate(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        D, U = self._problem.evaluate(params)
        return np.stack([smooth_occupancy(d, self._bins, self._sigma) for d in D]), U


def make_problem(name: str, seed: int, smooth: float = 0.0) -> MountainCar | Cancer | Smoothed:
    """The named problem with its start state drawn from ``seed`` (descriptors blurred by
    ``smooth`` cells when > 0)."""
    if name not in PROBLEMS:
        raise ValueError(f"problem must be one of {sorted(PROBLEMS)}, got {name!r}")
    problem = PROBLEMS[name](start_seed=seed)
    return Smoothed(problem, smooth) if smooth > 0 else problem


def _cma_maximize(
    f, x0: np.ndarray, sigma0: float, popsize: int, generations: int, seed: int
) -> tuple[np.ndarray, float]:
    es = cma.CMAEvolutionStrategy(x0, sigma0, {"popsize": popsize, "seed": seed, "verbose": -9})
    best_x, best_f = np.asarray(x0, dtype=np.float64), float(f(np.asarray(x0)[None])[0])
    for _ in range(generations):
        X = np.array(es.ask())
        v = f(X)
        es.tell(list(X), list(-v))
        k = int(np.argmax(v))
        if v[k] > best_f:
            best_x, best_f = X[k].copy(), float(v[k])
    return best_x, best_f


def run_irl_seed(args: Args, seed: int) -> dict:
    """Expert (best of n_random) and the projection-IRL result for one seed."""
    problem = make_problem(args.problem, seed, args.smooth)
    rng = np.random.default_rng([seed, 1])
    P = rng.standard_normal((args.n_random, problem.dim))
    D, U = problem.evaluate(P)
    e = int(np.argmax(U))
    mu_e = D[e]
    x0 = rng.standard_normal(problem.dim)  # IRL's initial policy, not one of the n_random
    d0 = problem.evaluate(x0[None])[0][0]
    state = {"x": x0}

    def optimize(w: np.ndarray):
        def f(X):
            return problem.evaluate(X)[0] @ w

        x, _ = _cma_maximize(
            f,
            state["x"],
            args.sigma0,
            args.irl_popsize,
            args.irl_generations,
            int(rng.integers(1, 2**31 - 1)),
        )
        state["x"] = x
        return x, problem.evaluate(x[None])[0][0]

    res = projection_irl(mu_e, (x0, d0), optimize, eps=1e-3, max_iter=args.irl_iters)
    d_best, u_best = problem.evaluate(np.asarray(res.best_policy)[None])
    problem.close()
    return {
        "seed": seed,
        "expert_utility": float(U[e]),
        "random_median_utility": float(np.median(U)),
        "random_success_rate": float(np.mean(U >= 0.5)),
        "irl_utility": float(u_best[0]),
        "irl_distance": float(np.linalg.norm(d_best[0] - mu_e)),
        "irl_margins": [float(m) for m in res.margins],
    }


def run_learner_seed(args: Args, seed: int, active: bool) -> list[float]:
    """Hidden utility of APRIL's (active) or PPL's best after each query, one seed."""
    problem = make_problem(args.problem, seed, args.smooth)
    teacher = parse_teacher_spec(args.teacher, problem.utility_range)
    res = run_april(
        problem,
        teacher,
        np.random.default_rng([seed, 2]),
        n_queries=args.queries,
        active=active,
        sigma0=args.sigma0,
        popsize=args.popsize,
        generations=args.generations,
    )
    problem.close()
    return [float(u) for u in res.best_utility]


def queries_to_reach(curve: np.ndarray, target: float) -> int | None:
    """First query index t with curve[t] >= target (index 0 = after the initial comparison)."""
    hit = np.flatnonzero(np.asarray(curve) >= target)
    return int(hit[0]) if hit.size else None


def main(args: Args) -> dict:
    """Run every seed, print the table, write results.json (and the plot); returns the summary."""
    make_problem(args.problem, 0).close()  # fail early on an unknown name
    t0 = time.perf_counter()
    seeds = list(range(args.seeds))
    irl = [run_irl_seed(args, s) for s in seeds]
    april = np.array([run_learner_seed(args, s, True) for s in seeds])
    ppl = np.array([run_learner_seed(args, s, False) for s in seeds])
    med_a, med_p = np.median(april, axis=0), np.median(ppl, axis=0)
    irl_med = float(np.median([r["irl_utility"] for r in irl]))
    expert_med = float(np.median([r["expert_utility"] for r in irl]))
    per_seed = [queries_to_reach(april[i], irl[i]["irl_utility"]) for i in range(len(seeds))]
    summary = {
        "args": asdict(args),
        "seeds": seeds,
        "april": april.tolist(),
        "ppl": ppl.tolist(),
        "april_median": med_a.tolist(),
        "ppl_median": med_p.tolist(),
        "irl": irl,
        "irl_median_utility": irl_med,
        "expert_median_utility": expert_med,
        "april_queries_to_irl_median_curve": queries_to_reach(med_a, irl_med),
        "april_queries_to_irl_per_seed": per_seed,
        "ppl_queries_to_irl_median_curve": queries_to_reach(med_p, irl_med),
        "seconds": time.perf_counter() - t0,
    }
    print(f"{args.problem}: seeds {seeds}, teacher {args.teacher}, {args.queries} queries")
    print("per seed: expert (best of n_random), IRL, APRIL final, PPL final, APRIL q. to IRL")
    for i, r in enumerate(irl):
        print(
            f"  seed {r['seed']}: {r['expert_utility']:.3f}  {r['irl_utility']:.3f}  "
            f"{april[i, -1]:.3f}  {ppl[i, -1]:.3f}  {per_seed[i]}"
        )
    print("query | APRIL median | PPL median")
    for t in sorted(
        {0, 1, 2, 5, 10, 15, 20, 30, 40, 60, 80, args.queries} & set(range(len(med_a)))
    ):
        print(f"{t:5d} | {med_a[t]:.3f} | {med_p[t]:.3f}")
    print(f"IRL median {irl_med:.3f}, expert median {expert_med:.3f}")
    print(
        "APRIL median reaches IRL median after "
        f"{summary['april_queries_to_irl_median_curve']} queries; "
        f"PPL after {summary['ppl_queries_to_irl_median_curve']}"
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"results_{args.problem}.json").write_text(json.dumps(summary, indent=1))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        q = np.arange(len(med_a))
        for name, arr, c in (("APRIL", april, "C0"), ("PPL", ppl, "C1")):
            lo, hi = np.percentile(arr, [25, 75], axis=0)
            ax.plot(q, np.median(arr, axis=0), color=c, label=f"{name} (median)")
            ax.fill_between(q, lo, hi, color=c, alpha=0.2)
        ax.axhline(irl_med, color="C2", ls="--", label="IRL (median)")
        ax.axhline(expert_med, color="k", ls=":", label="expert: best of random")
        ax.set_xlabel("queries")
        ax.set_ylabel("hidden utility of the best (normalized)")
        ax.set_title(f"{args.problem}, {len(seeds)} seeds, teacher {args.teacher}")
        ax.legend(loc="lower right", fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"standard_rl_{args.problem}.png", dpi=110)
        plt.close(fig)
    return summary


# parse-time checks (the other fields take the type of their default)
_TYPES = {
    "seeds": positive_int,
    "queries": positive_int,
    "n_random": positive_int,
    "irl_iters": positive_int,
    "irl_popsize": positive_int,
    "irl_generations": positive_int,
    "popsize": positive_int,
    "generations": positive_int,
    "sigma0": positive_float,
    "smooth": nonnegative_float,
}


def build_parser() -> argparse.ArgumentParser:
    """The command line: one flag per field of :class:`Args`."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    d = Args()
    for name, default in asdict(d).items():
        flag = "--" + name.replace("_", "-")
        if isinstance(default, bool):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=default)
        elif name == "problem":
            p.add_argument(flag, choices=sorted(PROBLEMS), default=default)
        else:
            p.add_argument(flag, type=_TYPES.get(name, type(default)), default=default)
    return p


def parse_args(argv: list[str] | None = None) -> Args:
    """Parse ``argv`` (default ``sys.argv[1:]``); bad arguments exit with status 2."""
    return Args(**vars(build_parser().parse_args(argv)))


if __name__ == "__main__":
    main(parse_args())
