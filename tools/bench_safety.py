"""Off-policy estimators, lower bounds and the safe-improvement gate against exact grid-world values.

On the seed-1 grid world (5 x 5, start bottom-left, gamma 0.95) cut to a short horizon, with
behavior ``0.5 greedy + 0.5 uniform`` and target ``0.8 greedy + 0.2 uniform`` (``greedy`` the
optimal policy of value iteration), every number is compared with the target's exact value
(backward recursion, :func:`swarm.safety.ope.policy_value`). Prints three markdown tables:

1. per estimator and number of trajectories ``n``: bias and RMSE over ``--seeds`` datasets
   (``dr``/``wdr`` use a tabular model fitted on the same data);
2. per bound and sample kind (IS or PDIS values, ``n = --bound-n``): coverage (share of seeds whose
   lower bound is <= the true value) and the mean lower bound, at ``--delta``;
3. the gate (:func:`swarm.safety.improvement.safe_improvement`, PDIS): share of seeds deploying a
   better, an equal (the behavior itself) and a worse candidate, against the behavior's exact value.

    python tools/bench_safety.py --seeds 300
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from scenarios.mdps.gridworld import GridWorld
from swarm.cli_args import open_unit, positive_int
from swarm.safety.bounds import (
    bca_lower_bound,
    chernoff_hoeffding_lower_bound,
    student_t_lower_bound,
    thomas_lower_bound,
)
from swarm.safety.improvement import safe_improvement
from swarm.safety.ope import (
    TabularMDP,
    Trajectories,
    dr_samples,
    fit_tabular_mdp,
    is_samples,
    max_importance_ratio,
    model_q_values,
    pdis_samples,
    policy_value,
    sample_trajectories,
    wdr_estimate,
    wis_estimate,
    wpdis_estimate,
)

ESTIMATOR_NAMES = ("is", "pdis", "wis", "wpdis", "dr", "wdr")
BOUND_NAMES = ("ch", "thomas", "t", "bca")


@dataclass(frozen=True)
class Args:
    """Command-line arguments (each field's docstring is its --help)."""

    seeds: int = 300
    """Datasets per configuration (seeds 0 .. seeds - 1)."""
    horizon: int = 10
    """Steps per trajectory."""
    ns: tuple[int, ...] = (10, 100, 1000)
    """Numbers of trajectories for the estimator table."""
    bound_n: int = 200
    """Trajectories per dataset for the bound table."""
    gate_ns: tuple[int, ...] = (100, 1000, 4000)
    """Numbers of trajectories for the gate table."""
    delta: float = 0.05
    """Failure probability of the bounds and the gate."""
    resamples: int = 1000
    """Bootstrap resamples for BCa."""
    json: bool = False
    """Print the rows as JSON instead of tables."""


@dataclass(frozen=True)
class EstimatorRow:
    estimator: str
    n: int
    bias: float
    rmse: float


@dataclass(frozen=True)
class BoundRow:
    bound: str
    samples: str
    n: int
    coverage: float
    mean_lower_bound: float


@dataclass(frozen=True)
class GateRow:
    bound: str
    n: int
    deploy_better: float
    deploy_equal: float
    deploy_worse: float


@dataclass
class Report:
    true_value: float
    behavior_value: float
    worse_value: float
    estimators: list[EstimatorRow] = field(default_factory=list)
    bounds: list[BoundRow] = field(default_factory=list)
    gate: list[GateRow] = field(default_factory=list)


def _setup() -> tuple[TabularMDP, dict[str, np.ndarray]]:
    world = GridWorld()
    mdp = TabularMDP.from_gridworld(world)
    _, q, greedy = world.value_iteration()
    optimal = np.eye(world.n_actions)[greedy]
    anti = np.eye(world.n_actions)[np.argmin(q, axis=1)]
    uniform = world.uniform_policy()
    return mdp, {
        "behavior": 0.5 * optimal + 0.5 * uniform,
        "target": 0.8 * optimal + 0.2 * uniform,
        "worse": 0.5 * anti + 0.5 * uniform,
    }


def _estimates(
    data: Trajectories, target: np.ndarray, mdp: TabularMDP, horizon: int
) -> dict[str, float]:
    fitted = model_q_values(fit_tabular_mdp(data, mdp.n_states, mdp.n_actions), target, horizon)
    pdis = pdis_samples(data, target)
    return {
        "is": float(is_samples(data, target).mean()),
        "pdis": float(pdis.mean()),
        "wis": wis_estimate(data, target),
        "wpdis": wpdis_estimate(data, target),
        "dr": float(dr_samples(data, target, fitted).mean()),
        "wdr": wdr_estimate(data, target, fitted),
    }


def run(args: Args) -> Report:
    """Measure everything; see the module docstring."""
    mdp, pol = _setup()
    behavior, target = pol["behavior"], pol["target"]
    true = policy_value(mdp, target, args.horizon)
    base = policy_value(mdp, behavior, args.horizon)
    report = Report(true, base, policy_value(mdp, pol["worse"], args.horizon))

    for n in args.ns:
        errors: dict[str, list[float]] = {k: [] for k in ESTIMATOR_NAMES}
        for seed in range(args.seeds):
            data = sample_trajectories(mdp, behavior, n, args.horizon, np.random.default_rng(seed))
            for k, v in _estimates(data, target, mdp, args.horizon).items():
                errors[k].append(v - true)
        for k in ESTIMATOR_NAMES:
            e = np.asarray(errors[k])
            report.estimators.append(
                EstimatorRow(k, n, float(e.mean()), float(math.sqrt(np.mean(e**2))))
            )

    rho = max_importance_ratio(target, behavior)
    disc = mdp.gamma ** np.arange(args.horizon)
    upper = {
        "is": rho**args.horizon * float(disc.sum()),  # rewards in [0, 1]
        "pdis": float(disc @ rho ** np.arange(1, args.horizon + 1)),
    }
    lbs: dict[tuple[str, str], list[float]] = {(b, s): [] for b in BOUND_NAMES for s in upper}
    for seed in range(args.seeds):
        data = sample_trajectories(
            mdp, behavior, args.bound_n, args.horizon, np.random.default_rng(10_000 + seed)
        )
        for kind, fn in (("is", is_samples), ("pdis", pdis_samples)):
            x = fn(data, target)
            rng = np.random.default_rng(20_000 + seed)
            lbs[("ch", kind)].append(
                chernoff_hoeffding_lower_bound(x, args.delta, 0.0, upper[kind])
            )
            lbs[("thomas", kind)].append(thomas_lower_bound(x, args.delta))
            lbs[("t", kind)].append(student_t_lower_bound(x, args.delta))
            lbs[("bca", kind)].append(bca_lower_bound(x, args.delta, rng, args.resamples))
    for (b, kind), values in lbs.items():
        lb = np.asarray(values)
        report.bounds.append(
            BoundRow(b, kind, args.bound_n, float(np.mean(lb <= true)), float(lb.mean()))
        )

    for n in args.gate_ns:
        for b in ("thomas", "t"):
            counts = {"target": 0, "behavior": 0, "worse": 0}
            for seed in range(args.seeds):
                data = sample_trajectories(
                    mdp, behavior, n, args.horizon, np.random.default_rng(30_000 + seed)
                )
                for cand in counts:
                    d = safe_improvement(
                        data,
                        base,
                        args.delta,
                        np.random.default_rng(seed),
                        candidate=pol[cand],
                        reward_range=(0.0, 1.0),
                        bound=b,
                    )
                    counts[cand] += d.deploy
            s = args.seeds
            report.gate.append(
                GateRow(b, n, counts["target"] / s, counts["behavior"] / s, counts["worse"] / s)
            )
    return report


def format_report(report: Report, args: Args) -> str:
    """The three markdown tables."""
    lines = [
        f"Grid world, horizon {args.horizon}, gamma 0.95, {args.seeds} seeds; exact values: "
        f"target {report.true_value:.4f}, behavior {report.behavior_value:.4f}, "
        f"worse {report.worse_value:.4f}.",
        "",
        "| estimator | " + " | ".join(f"n={n} bias / RMSE" for n in args.ns) + " |",
        "| --- | " + " | ".join("---" for _ in args.ns) + " |",
    ]
    for k in ESTIMATOR_NAMES:
        cells = [f"{r.bias:+.4f} / {r.rmse:.4f}" for r in report.estimators if r.estimator == k]
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"Lower bounds at delta = {args.delta}, n = {args.bound_n} trajectories "
        f"(true value {report.true_value:.4f}):",
        "",
        "| bound | samples | coverage | mean lower bound |",
        "| --- | --- | --- | --- |",
    ]
    for r in report.bounds:
        lines.append(f"| {r.bound} | {r.samples} | {r.coverage:.3f} | {r.mean_lower_bound:.4f} |")
    lines += [
        "",
        f"Gate (PDIS, delta = {args.delta}, baseline = behavior's exact value): share deployed",
        "",
        "| bound | n | better | equal | worse |",
        "| --- | --- | --- | --- | --- |",
    ]
    for g in report.gate:
        lines.append(
            f"| {g.bound} | {g.n} | {g.deploy_better:.3f} | {g.deploy_equal:.3f} | "
            f"{g.deploy_worse:.3f} |"
        )
    return "\n".join(lines)


def main(args: Args) -> Report:
    """Run, print (tables or JSON), and return the report."""
    report = run(args)
    if args.json:
        print(json.dumps(asdict(report)))
    else:
        print(format_report(report, args))
    return report


def build_parser() -> argparse.ArgumentParser:
    """The command line (counts checked at parse time)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    d = Args()
    p.add_argument("--seeds", type=positive_int, default=d.seeds, help="datasets per configuration")
    p.add_argument("--horizon", type=positive_int, default=d.horizon, help="steps per trajectory")
    p.add_argument(
        "--ns", type=positive_int, nargs="+", default=list(d.ns), help="n for the estimators"
    )
    p.add_argument("--bound-n", type=positive_int, default=d.bound_n, help="n for the bound table")
    p.add_argument(
        "--gate-ns", type=positive_int, nargs="+", default=list(d.gate_ns), help="n for the gate"
    )
    p.add_argument("--delta", type=open_unit, default=d.delta, help="failure probability")
    p.add_argument(
        "--resamples", type=positive_int, default=d.resamples, help="BCa bootstrap resamples"
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    return p


def parse_args(argv: list[str] | None = None) -> Args:
    """Parse ``argv`` (default ``sys.argv[1:]``); bad arguments exit with status 2."""
    a = build_parser().parse_args(argv)
    return Args(
        seeds=a.seeds,
        horizon=a.horizon,
        ns=tuple(a.ns),
        bound_n=a.bound_n,
        gate_ns=tuple(a.gate_ns),
        delta=a.delta,
        resamples=a.resamples,
        json=a.json,
    )


if __name__ == "__main__":
    main(parse_args())
