"""Behavior policy gradient (BPG) against on-policy Monte Carlo on the grid world.

The seed-1 grid world (5 x 5, start bottom-left, gamma 0.95; ``--p-success 1`` makes it
deterministic) cut to ``--horizon`` steps, target ``pi_e = 0.8 greedy + 0.2 uniform``. For every
seed and estimator (IS, PDIS) BPG (:func:`swarm.safety.behavior_search.behavior_policy_gradient`)
starts on-policy and runs ``--iterations`` batches of ``--batch-size`` trajectories. Prints, at
each checkpoint ``i`` (batches done):

- ``exact MSE ratio``: the exact one-trajectory MSE of ``pi_theta_i``
  (:func:`~swarm.safety.behavior_search.exact_mse`) over that of on-policy Monte Carlo (IS and
  PDIS coincide on-policy): median, min and max over seeds;
- ``running MSE x n``: the squared error of Algorithm 1's estimate after ``i`` batches (the mean of
  all ``n = i k`` values collected so far) times ``n``, averaged over seeds, beside the same for
  Monte Carlo with ``n`` on-policy trajectories (seeded independently); both estimate a
  one-trajectory MSE, MC's exact value is in the header.

    python tools/bench_behavior_search.py --seeds 100
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, field

import numpy as np

from scenarios.mdps.gridworld import GridWorld, GridWorldConfig
from swarm.cli_args import nonnegative_int, positive_int, unit
from swarm.safety.behavior_search import behavior_policy_gradient, exact_mse
from swarm.safety.ope import TabularMDP, policy_value, sample_trajectories


@dataclass(frozen=True)
class Args:
    """Command-line arguments (each field's docstring is its --help)."""

    seeds: int = 100
    """Independent BPG runs per estimator (seeds 0 .. seeds - 1)."""
    horizon: int = 10
    """Steps per trajectory."""
    iterations: int = 200
    """BPG batches per run."""
    batch_size: int = 50
    """Trajectories per batch."""
    step_size: float = 0.3
    """BPG step size alpha."""
    checkpoints: tuple[int, ...] = (0, 10, 25, 50, 100, 200)
    """Batches done at which to report (0 = the initial, on-policy behavior)."""
    estimators: tuple[str, ...] = ("is", "pdis")
    """Estimators whose MSE BPG descends."""
    p_success: float = 0.8
    """Grid-world probability that a move happens as intended (1 = deterministic)."""
    json: bool = False
    """Print the rows as JSON instead of a table."""


@dataclass(frozen=True)
class Row:
    estimator: str
    iteration: int
    n_trajectories: int
    ratio_median: float
    ratio_min: float
    ratio_max: float
    running_mse_n: float
    mc_running_mse_n: float


@dataclass
class Report:
    true_value: float
    mc_mse: float
    rows: list[Row] = field(default_factory=list)


def _setup(p_success: float) -> tuple[TabularMDP, np.ndarray]:
    world = GridWorld(GridWorldConfig(p_success=p_success))
    _, _, greedy = world.value_iteration()
    target = 0.8 * np.eye(world.n_actions)[greedy] + 0.2 * world.uniform_policy()
    return TabularMDP.from_gridworld(world), target


def run(args: Args) -> Report:
    """Measure; see the module docstring."""
    if any(c < 0 or c > args.iterations for c in args.checkpoints):
        raise ValueError(
            f"checkpoints must be in [0, {args.iterations}], got {list(args.checkpoints)}"
        )
    mdp, target = _setup(args.p_success)
    value = policy_value(mdp, target, args.horizon)
    mc_mse = exact_mse(mdp, target, target, args.horizon)
    report = Report(value, mc_mse)
    k = args.batch_size
    mc_err = np.empty((args.seeds, len(args.checkpoints)))
    for seed in range(args.seeds):
        data = sample_trajectories(
            mdp, target, args.iterations * k, args.horizon, np.random.default_rng(10_000 + seed)
        )
        running = np.cumsum(data.returns()) / np.arange(1, args.iterations * k + 1)
        for j, c in enumerate(args.checkpoints):
            mc_err[seed, j] = (running[c * k - 1] - value) ** 2 * c * k if c > 0 else np.nan
    for est in args.estimators:
        ratios = np.empty((args.seeds, len(args.checkpoints)))
        errs = np.empty((args.seeds, len(args.checkpoints)))
        for seed in range(args.seeds):
            res = behavior_policy_gradient(
                mdp,
                target,
                args.horizon,
                np.random.default_rng(seed),
                step_size=args.step_size,
                iterations=args.iterations,
                batch_size=k,
                estimator=est,
                track_mse=True,
            )
            assert res.mse is not None  # track_mse=True fills it
            running = np.concatenate([[np.nan], res.running_estimates])
            for j, c in enumerate(args.checkpoints):
                ratios[seed, j] = res.mse[c] / mc_mse
                errs[seed, j] = (running[c] - value) ** 2 * c * k if c > 0 else np.nan
        for j, c in enumerate(args.checkpoints):
            report.rows.append(
                Row(
                    est,
                    c,
                    c * k,
                    float(np.median(ratios[:, j])),
                    float(ratios[:, j].min()),
                    float(ratios[:, j].max()),
                    float(errs[:, j].mean()) if c > 0 else float("nan"),
                    float(mc_err[:, j].mean()) if c > 0 else float("nan"),
                )
            )
    return report


def format_report(report: Report, args: Args) -> str:
    """One markdown table."""
    lines = [
        f"Grid world (p_success {args.p_success}), horizon {args.horizon}, target 0.8 greedy + "
        f"0.2 uniform: V = {report.true_value:.4f}, on-policy MC one-trajectory MSE "
        f"{report.mc_mse:.4f}; BPG alpha {args.step_size}, batch {args.batch_size}, "
        f"{args.seeds} seeds.",
        "",
        "| estimator | batches | trajectories | exact MSE ratio median [min, max] | "
        "running MSE x n: BPG | MC |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in report.rows:
        run_cells = (
            "- | -" if r.iteration == 0 else f"{r.running_mse_n:.4f} | {r.mc_running_mse_n:.4f}"
        )
        lines.append(
            f"| {r.estimator} | {r.iteration} | {r.n_trajectories} | {r.ratio_median:.3f} "
            f"[{r.ratio_min:.3f}, {r.ratio_max:.3f}] | {run_cells} |"
        )
    return "\n".join(lines)


def main(args: Args) -> Report:
    """Run, print (table or JSON), and return the report."""
    report = run(args)
    if args.json:
        print(json.dumps(asdict(report)))
    else:
        print(format_report(report, args))
    return report


def build_parser() -> argparse.ArgumentParser:
    """The command line (counts checked at parse time)."""
    d = Args()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=positive_int, default=d.seeds, help="BPG runs per estimator")
    p.add_argument("--horizon", type=positive_int, default=d.horizon, help="steps per trajectory")
    p.add_argument(
        "--iterations", type=positive_int, default=d.iterations, help="BPG batches per run"
    )
    p.add_argument(
        "--batch-size", type=positive_int, default=d.batch_size, help="trajectories per batch"
    )
    p.add_argument("--step-size", type=float, default=d.step_size, help="BPG step size alpha")
    p.add_argument(
        "--checkpoints",
        type=nonnegative_int,
        nargs="+",
        default=list(d.checkpoints),
        help="batches done",
    )
    p.add_argument(
        "--estimators",
        nargs="+",
        default=list(d.estimators),
        choices=["is", "pdis"],
        help="estimators whose MSE BPG descends",
    )
    p.add_argument("--p-success", type=unit, default=d.p_success, help="1 = deterministic")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    return p


def parse_args(argv: list[str] | None = None) -> Args:
    """Parse ``argv`` (default ``sys.argv[1:]``); bad arguments exit with status 2."""
    a = build_parser().parse_args(argv)
    return Args(
        seeds=a.seeds,
        horizon=a.horizon,
        iterations=a.iterations,
        batch_size=a.batch_size,
        step_size=a.step_size,
        checkpoints=tuple(a.checkpoints),
        estimators=tuple(a.estimators),
        p_success=a.p_success,
        json=a.json,
    )


if __name__ == "__main__":
    main(parse_args())
