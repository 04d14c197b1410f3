"""Safe imitation (seed 2): 0.95-VaR EVD bounds vs the Hoeffding-style bound, and SCOT vs random.

Table 1 of the seed (Brown & Niekum 2018), scaled down: on ``--tasks`` random feature grids (seeds
``--seed0 ..``), for each number ``m`` of demonstrations (optimal trajectories from the first ``m``
start states), the evaluation policy is Abbeel & Ng's projection algorithm
(:func:`swarm.learners.irl.projection_irl`, exact RL steps) on the demonstrations' empirical
feature counts; the table gives the mean ``(1 - delta)`` upper bound on the 0.95- and 0.99-VaR of
its EVD over BIRL posterior samples, the share of tasks where that bound is ``>=`` the true EVD
("accuracy"), the Syed & Schapire bound (eq. 28) and the mean true EVD. Then the number of
demonstrations eq. 27 needs to match the 1-demonstration VaR bound.

Second table: demonstrations needed by SCOT (greedy set cover of the BEC) and by random
demonstrations (until their half-spaces imply the BEC), per task, with every state a candidate start.

    nice -n 15 python tools/reproduce_safe_irl.py --tasks 20
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, field

import numpy as np

from scenarios.mdps.feature_grid import FeatureGrid, FeatureGridConfig
from swarm.cli_args import nonnegative_int, open_unit, positive_float, positive_int, seed, unit
from swarm.learners.irl import projection_irl
from swarm.safety.birl import (
    PolicyWalkBIRL,
    demo_pairs,
    expected_value_difference,
    syed_schapire_bound,
    syed_schapire_demos_needed,
    var_order_index,
    var_upper_bound,
)
from teachers.machine_teaching import bec_constraints, random_teaching, scot


@dataclass(frozen=True)
class Args:
    """Command-line arguments (each field's docstring is its --help)."""

    tasks: int = 20
    """Random tasks (grid seeds seed0 .. seed0 + tasks - 1)."""
    seed0: int = 0
    """First task seed."""
    size: int = 7
    """Grid width and height."""
    features: int = 4
    """Number of colours k."""
    starts: int = 9
    """Start states (demonstrations come from the first m of them)."""
    demos: tuple[int, ...] = (1, 5, 9)
    """Numbers of demonstrations m."""
    p_success: float = 0.9
    """Probability of the intended move (the rest slips to the 3 other moves)."""
    gamma: float = 0.9
    """Discount factor."""
    horizon: int = 50
    """Steps per demonstration."""
    c: float = 50.0
    """BIRL demonstrator confidence."""
    samples: int = 500
    """Posterior samples kept per chain."""
    burn: int = 200
    """Chain steps discarded."""
    thin: int = 4
    """Keep every thin-th step."""
    step: float = 0.3
    """Proposal step (lifted space)."""
    delta: float = 0.05
    """1 - confidence of the VaR and Hoeffding bounds."""
    teach_tasks: int = 10
    """Tasks for the SCOT vs random table (0: skip it)."""
    teach_size: int = 6
    """Grid size for the teaching table (deterministic moves)."""
    random_draws: int = 5
    """Random-teacher orders per task."""
    json: bool = False
    """Print the rows as JSON instead of tables."""


@dataclass(frozen=True)
class BoundRow:
    m: int
    var95: float
    var99: float
    accuracy95: float
    accuracy99: float
    hoeffding: float
    true_evd: float


@dataclass(frozen=True)
class TeachRow:
    task: int
    bec_rows: int
    nonredundant: int
    scot: int
    random_mean: float
    random_min: int


@dataclass
class Report:
    bounds: list[BoundRow] = field(default_factory=list)
    hoeffding_m_to_match: int = 0
    teaching: list[TeachRow] = field(default_factory=list)


def projection_policy(grid: FeatureGrid, trajectories: list[np.ndarray]) -> np.ndarray:
    """Abbeel & Ng's projection algorithm on the trajectories' mean discounted feature counts."""
    mu_e = np.mean([grid.trajectory_feature_counts(s) for s in trajectories], axis=0)

    def optimize(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pi = grid.policy_iteration(w)[2]
        return pi, grid.feature_expectations(pi)

    pi0 = np.zeros(grid.n_states, dtype=np.int64)
    result = projection_irl(mu_e, (pi0, grid.feature_expectations(pi0)), optimize, eps=1e-3)
    return np.asarray(result.best_policy)


def run(args: Args) -> Report:
    check_args(args)
    report = Report()
    cfg = FeatureGridConfig(
        args.size, args.size, args.features, args.starts, args.p_success, args.gamma
    )
    per_m: dict[int, list[tuple[float, float, float]]] = {m: [] for m in args.demos}
    for t in range(args.tasks):
        rng = np.random.default_rng(args.seed0 + t)
        g = FeatureGrid.random(cfg, rng)
        _, _, pi = g.policy_iteration()
        runs = [g.rollout(pi, int(s), args.horizon, rng) for s in g.start_states]
        for m in args.demos:
            states = np.stack([r[0] for r in runs[:m]])
            actions = np.stack([r[1] for r in runs[:m]])
            pi_eval = projection_policy(g, list(states))
            birl = PolicyWalkBIRL(args.c, args.samples, args.step, args.burn, args.thin)
            birl.fit(g, demo_pairs(states, actions), rng)
            z = birl.evd_samples(g, pi_eval)
            per_m[m].append(
                (
                    var_upper_bound(z, 0.95, args.delta),
                    var_upper_bound(z, 0.99, args.delta),
                    expected_value_difference(g, pi_eval),
                )
            )
    for m in args.demos:
        arr = np.array(per_m[m])
        report.bounds.append(
            BoundRow(
                m,
                float(arr[:, 0].mean()),
                float(arr[:, 1].mean()),
                float(np.mean(arr[:, 0] >= arr[:, 2] - 1e-9)),
                float(np.mean(arr[:, 1] >= arr[:, 2] - 1e-9)),
                syed_schapire_bound(m, args.gamma, args.features, args.delta),
                float(arr[:, 2].mean()),
            )
        )
    first = report.bounds[0].var95 if report.bounds else 0.0
    if first > 0:
        report.hoeffding_m_to_match = syed_schapire_demos_needed(
            first, args.gamma, args.features, args.delta
        )
    tcfg = FeatureGridConfig(args.teach_size, args.teach_size, args.features, 1, 1.0, args.gamma)
    for t in range(args.teach_tasks):
        rng = np.random.default_rng(10_000 + args.seed0 + t)
        g = FeatureGrid.random(tcfg, rng)
        s = scot(g, args.horizon)
        rand = [random_teaching(g, args.horizon, rng).n_demos for _ in range(args.random_draws)]
        report.teaching.append(
            TeachRow(
                10_000 + args.seed0 + t,
                bec_constraints(g).shape[0],
                s.bec.shape[0],
                s.n_demos,
                float(np.mean(rand)),
                int(min(rand)),
            )
        )
    return report


def _print(report: Report, args: Args) -> None:
    print(
        f"| m | 0.95-VaR bound | acc. | 0.99-VaR bound | acc. | Hoeffding (eq. 28, delta "
        f"{args.delta}) | true EVD |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in report.bounds:
        print(
            f"| {r.m} | {r.var95:.4f} | {r.accuracy95:.2f} | {r.var99:.4f} | {r.accuracy99:.2f} "
            f"| {r.hoeffding:.2f} | {r.true_evd:.4f} |"
        )
    print(
        f"\nHoeffding needs m = {report.hoeffding_m_to_match} to match the m = "
        f"{args.demos[0] if args.demos else '-'} 0.95-VaR bound\n"
    )
    if report.teaching:
        print(
            "| task seed | BEC rows | non-redundant | SCOT demos | random demos (mean) | "
            "random (min) |"
        )
        print("| --- | --- | --- | --- | --- | --- |")
        for t in report.teaching:
            print(
                f"| {t.task} | {t.bec_rows} | {t.nonredundant} | {t.scot} | "
                f"{t.random_mean:.1f} | {t.random_min} |"
            )
        scot_mean = np.mean([t.scot for t in report.teaching])
        rand_mean = np.mean([t.random_mean for t in report.teaching])
        print(f"| mean | | | {scot_mean:.2f} | {rand_mean:.2f} | |")


def main(args: Args) -> Report:
    """Run, print (tables or JSON), and return the report."""
    report = run(args)
    if args.json:
        print(json.dumps(asdict(report)))
    else:
        _print(report, args)
    return report


def check_args(args: Args) -> None:
    """Refuse arguments that would mislabel a row or fail after the chains ran.

    Raises:
        ValueError: when a number ``m`` of ``--demos`` exceeds ``--starts`` (the demonstrations
            come from the first ``m`` start states, one each), or ``--samples`` is too few for the
            ``(1 - delta)`` bound on the 0.99-VaR.
    """
    too_many = [m for m in args.demos if m > args.starts]
    if too_many:
        raise ValueError(
            f"--demos must be <= --starts ({args.starts}: one demonstration per start state), "
            f"got {too_many}"
        )
    for alpha in (0.95, 0.99):
        try:
            var_order_index(args.samples, alpha, args.delta)
        except ValueError as e:
            raise ValueError(f"--samples {args.samples} with --delta {args.delta}: {e}") from None


def build_parser() -> argparse.ArgumentParser:
    """The command line (counts and seeds checked at parse time)."""
    d = Args()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", type=positive_int, default=d.tasks, help="random tasks")
    p.add_argument("--seed0", type=seed, default=d.seed0, help="first task seed")
    p.add_argument("--size", type=positive_int, default=d.size, help="grid width and height")
    p.add_argument("--features", type=positive_int, default=d.features, help="number of colours k")
    p.add_argument("--starts", type=positive_int, default=d.starts, help="start states")
    p.add_argument("--demos", type=positive_int, nargs="+", default=list(d.demos), help="numbers m")
    p.add_argument("--p-success", type=unit, default=d.p_success, help="intended-move prob.")
    p.add_argument("--gamma", type=unit, default=d.gamma, help="discount factor")
    p.add_argument(
        "--horizon", type=positive_int, default=d.horizon, help="steps per demonstration"
    )
    p.add_argument("--c", type=float, default=d.c, help="BIRL demonstrator confidence")
    p.add_argument("--samples", type=positive_int, default=d.samples, help="posterior samples kept")
    p.add_argument("--burn", type=nonnegative_int, default=d.burn, help="chain steps discarded")
    p.add_argument("--thin", type=positive_int, default=d.thin, help="keep every thin-th step")
    p.add_argument("--step", type=positive_float, default=d.step, help="proposal step")
    p.add_argument("--delta", type=open_unit, default=d.delta, help="1 - confidence")
    p.add_argument(
        "--teach-tasks", type=nonnegative_int, default=d.teach_tasks, help="teaching tasks"
    )
    p.add_argument(
        "--teach-size", type=positive_int, default=d.teach_size, help="teaching grid size"
    )
    p.add_argument(
        "--random-draws", type=positive_int, default=d.random_draws, help="random orders"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    return p


def parse_args(argv: list[str] | None = None) -> Args:
    """Parse ``argv`` (default ``sys.argv[1:]``); bad arguments exit with status 2."""
    p = build_parser()
    a = p.parse_args(argv)
    args = Args(**{**vars(a), "demos": tuple(a.demos)})
    try:
        check_args(args)
    except ValueError as e:
        p.error(str(e))
    return args


if __name__ == "__main__":
    main(parse_args())
