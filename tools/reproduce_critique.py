"""Active reward learning from critiques (seed 2; Cui & Niekum, ICRA 2018): info-gain critiques vs
random critiques vs demonstrations at the ActiveVaR state.

On ``--seeds`` random feature grids (seeds ``--first-seed ..``; every cell a start state), each
learner starts from the same ``--init`` optimal ``(s, a)`` pairs (an ``--init``-step optimal
rollout from a random cell, as the authors' ActiveVaR experiment starts) and runs ``--rounds``
rounds of :class:`swarm.safety.critique.ActiveCritiqueIRL`; a simulated critic labels each new
pair of the shown trajectory good iff it is optimal under the true reward (each label flipped
with probability ``--flip``). After every round the MAP reward's optimal policy is scored by its
true policy loss (EVD from the start distribution, i.e. averaged over all cells) and by the share
of cells where its action is not optimal. Every strategy of a seed starts from the same chain
(common random numbers). Tables: median (quartiles) over seeds per round, the mean number of
labelled pairs, and per seed the mean over rounds 1 .. R compared between info_gain and each
other strategy by a one-sided sign test (ties dropped). Writes ``results.json`` under ``--out``.
``--label-noise EPS`` gives the learner a label model with flips (`ActiveCritiqueIRL`
``label_noise``); ``--compare BASE OTHER`` compares two output directories seed by seed.

    nice -n 15 python tools/reproduce_critique.py
    nice -n 15 python tools/reproduce_critique.py --seeds 40 --rounds 15 --out runs/critique40
    nice -n 15 python tools/reproduce_critique.py --flip 0.1 --label-noise 0.1 --out runs/crit_eps
    python tools/reproduce_critique.py --compare runs/crit_flip runs/crit_eps
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.stats import binom

from scenarios.mdps.feature_grid import FeatureGrid, FeatureGridConfig
from swarm.safety.birl import demo_pairs, expected_value_difference
from swarm.safety.critique import CRITIQUE_STRATEGIES, ActiveCritiqueIRL, SimulatedCritic


@dataclass(frozen=True)
class Args:
    """Command-line arguments (each field's docstring is its --help)."""

    seeds: int = 20
    """Random tasks (grid seeds first_seed .. first_seed + seeds - 1)."""
    first_seed: int = 0
    """First task seed."""
    rounds: int = 10
    """Query rounds R per run."""
    strategies: tuple[str, ...] = CRITIQUE_STRATEGIES
    """Strategies to compare (info_gain first: the others are compared with it)."""
    size: int = 7
    """Grid width and height."""
    features: int = 6
    """Number of colours k."""
    gamma: float = 0.9
    """Discount factor."""
    horizon: int = 5
    """Steps of each shown trajectory (and of each demonstration)."""
    candidates: int = 8
    """Candidate trajectories per round."""
    init: int = 2
    """Steps of the initial optimal rollout (its distinct pairs are the initial demonstrations)."""
    alpha: float = 50.0
    """Confidence of the critique label model."""
    c: float = 50.0
    """Confidence of the demonstration likelihood."""
    trajectory_gain: str = "predicted"
    """How a trajectory's pairs are combined: predicted (the authors') or joint."""
    flip: float = 0.0
    """Probability that the critic flips a label."""
    label_noise: float = 0.0
    """The flip rate the learner assumes of the critic (`ActiveCritiqueIRL` ``label_noise``; 0:
    the seed's label model, which has none)."""
    budgets: tuple[int, ...] = (5, 10, 15, 20)
    """Label budgets of the equal-labels table (strategies label different numbers per round)."""
    samples: int = 200
    """Posterior samples kept per chain."""
    burn: int = 200
    """Chain steps discarded."""
    thin: int = 2
    """Keep every thin-th step."""
    step: float = 0.3
    """Proposal step (lifted space)."""
    out: str = "runs/reproduce_critique"
    """Directory for results.json."""
    json: bool = False
    """Print the report as JSON instead of tables."""


@dataclass(frozen=True)
class CurveRow:
    strategy: str
    round: int
    evd_q1: float
    evd_median: float
    evd_q3: float
    wrong_q1: float
    wrong_median: float
    wrong_q3: float
    mean_labels: float


@dataclass(frozen=True)
class Comparison:
    metric: str
    other: str
    info_gain_lower: int
    ties: int
    info_gain_higher: int
    p_value: float
    """One-sided sign test that info_gain is lower (ties dropped)."""


@dataclass(frozen=True)
class BudgetRow:
    strategy: str
    budget: int
    evd_median: float
    wrong_median: float
    reached: int
    """Seeds whose run labelled at least ``budget`` pairs."""


@dataclass
class Report:
    args: dict = field(default_factory=dict)
    curves: list[CurveRow] = field(default_factory=list)
    comparisons: list[Comparison] = field(default_factory=list)
    budgets: list[BudgetRow] = field(default_factory=list)
    evd: dict[str, list[list[float]]] = field(default_factory=dict)
    """Per strategy, per seed, the true EVD after rounds 0 .. R."""
    wrong: dict[str, list[list[float]]] = field(default_factory=dict)
    """Per strategy, per seed, the % of cells whose action is not optimal."""
    labels: dict[str, list[list[int]]] = field(default_factory=dict)
    """Per strategy, per seed, the pairs labelled or demonstrated after rounds 0 .. R."""
    final_policies: dict[str, list[list[int]]] = field(default_factory=dict)
    """Per strategy, per seed, the MAP policy after the last round."""


def sign_test_p(wins: int, losses: int) -> float:
    """One-sided sign test: ``P(X >= wins)``, ``X ~ Binomial(wins + losses, 1/2)``; 1.0 when
    every pair ties."""
    n = wins + losses
    return float(binom.sf(wins - 1, n, 0.5)) if n else 1.0


def task(args: Args, seed: int) -> tuple[FeatureGrid, np.ndarray]:
    """The seed's grid and its initial demonstration pairs."""
    n_s = args.size * args.size
    cfg = FeatureGridConfig(args.size, args.size, args.features, n_s, 1.0, args.gamma)
    g = FeatureGrid.random(cfg, np.random.default_rng(seed))
    pi = g.policy_iteration()[2]
    s0 = int(np.random.default_rng([seed, 1_000]).integers(n_s))
    st, ac = g.rollout(pi, s0, args.init)
    return g, demo_pairs(st, ac)


def make_learner(args: Args, strategy: str) -> ActiveCritiqueIRL:
    """The learner of one strategy with the run's settings."""
    return ActiveCritiqueIRL(
        strategy,
        args.rounds,
        args.horizon,
        args.candidates,
        args.alpha,
        args.c,
        trajectory_gain=args.trajectory_gain,
        label_noise=args.label_noise,
        n_samples=args.samples,
        step=args.step,
        burn=args.burn,
        thin=args.thin,
    )


def run(args: Args) -> Report:
    for s in args.strategies:
        if s not in CRITIQUE_STRATEGIES:
            raise ValueError(f"strategies must be among {CRITIQUE_STRATEGIES}, got {s!r}")
    report = Report(args=asdict(args))
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    for strategy in args.strategies:
        for key in ("evd", "wrong", "labels", "final_policies"):
            getattr(report, key)[strategy] = []
    for seed in seeds:
        g, init = task(args, seed)
        for strategy in args.strategies:
            critic = SimulatedCritic(g, args.flip, np.random.default_rng([seed, 2_000]))
            learner = make_learner(args, strategy)
            # common random numbers: every strategy's round 0 is the same chain
            learner.fit(g, critic, np.random.default_rng([seed, 0]), init_demos=init)
            pols = learner.policies_
            report.evd[strategy].append([expected_value_difference(g, p) for p in pols])
            report.wrong[strategy].append([100.0 * critic.error_rate(p) for p in pols])
            report.labels[strategy].append(learner.n_labels_.tolist())
            report.final_policies[strategy].append(pols[-1].tolist())
    summarize(report, args)
    return report


def _pad(rows: Sequence[Sequence[float]], n: int) -> np.ndarray:
    """Runs that ended early (the demo baseline ran out of states) keep their last value."""
    return np.array([[*r, *[r[-1]] * (n - len(r))] for r in rows], dtype=float)


def at_budget(values: list[float], labels: list[int], budget: int) -> float:
    """The value after the last round whose cumulative labels are ``<= budget`` (round 0 has
    none): what the learner had with at most ``budget`` labelled pairs."""
    r = max(i for i, n in enumerate(labels) if n <= budget)
    return float(values[r])


def summarize(report: Report, args: Args) -> None:
    n = args.rounds + 1
    for strategy in args.strategies:
        for b in args.budgets:
            evd, wrong = [
                [
                    at_budget(v, lab, b)
                    for v, lab in zip(
                        getattr(report, k)[strategy], report.labels[strategy], strict=True
                    )
                ]
                for k in ("evd", "wrong")
            ]
            reached = sum(lab[-1] >= b for lab in report.labels[strategy])
            report.budgets.append(
                BudgetRow(strategy, b, float(np.median(evd)), float(np.median(wrong)), reached)
            )
    for strategy in args.strategies:
        evd_runs = _pad(report.evd[strategy], n)
        wrong_runs = _pad(report.wrong[strategy], n)
        labels = _pad(report.labels[strategy], n)
        for r in range(n):
            e1, e2, e3 = (float(x) for x in np.percentile(evd_runs[:, r], [25, 50, 75]))
            w1, w2, w3 = (float(x) for x in np.percentile(wrong_runs[:, r], [25, 50, 75]))
            report.curves.append(
                CurveRow(strategy, r, e1, e2, e3, w1, w2, w3, float(labels[:, r].mean()))
            )
    if "info_gain" not in args.strategies or args.rounds == 0:
        return
    for metric in ("evd", "wrong"):
        data = getattr(report, metric)
        ref = _pad(data["info_gain"], n)[:, 1:].mean(axis=1)
        for other in args.strategies:
            if other == "info_gain":
                continue
            oth = _pad(data[other], n)[:, 1:].mean(axis=1)
            lower = int(np.sum(ref < oth - 1e-12))
            higher = int(np.sum(ref > oth + 1e-12))
            report.comparisons.append(
                Comparison(
                    metric,
                    other,
                    lower,
                    len(ref) - lower - higher,
                    higher,
                    sign_test_p(lower, higher),
                )
            )


def _print(report: Report, args: Args) -> None:
    by = {(r.strategy, r.round): r for r in report.curves}
    strategies = list(args.strategies)
    for title, key in (
        ("true EVD of the MAP policy", "evd"),
        ("% of cells where the MAP policy's action is not optimal", "wrong"),
    ):
        print(f"median (q1 - q3) over {args.seeds} seeds, {title}:\n")
        print("| round | " + " | ".join(strategies) + " |")
        print("| --- |" + " --- |" * len(strategies))
        for r in range(args.rounds + 1):
            cells = []
            for s in strategies:
                row = by[(s, r)]
                q1, med, q3 = (getattr(row, f"{key}_{p}") for p in ("q1", "median", "q3"))
                cells.append(f"{med:.3f} ({q1:.3f} - {q3:.3f})")
            print(f"| {r} | " + " | ".join(cells) + " |")
        print()
    print("mean labelled (or demonstrated) pairs after each round:\n")
    print("| round | " + " | ".join(strategies) + " |")
    print("| --- |" + " --- |" * len(strategies))
    for r in range(args.rounds + 1):
        print(f"| {r} | " + " | ".join(f"{by[(s, r)].mean_labels:.1f}" for s in strategies) + " |")
    print()
    if report.budgets:
        print("at equal labels: median over seeds after the last round with <= L labelled pairs")
        print(
            "(EVD / % not optimal; in brackets the seeds that labelled >= L pairs in R rounds):\n"
        )
        print("| L | " + " | ".join(strategies) + " |")
        print("| --- |" + " --- |" * len(strategies))
        rows = {(b.strategy, b.budget): b for b in report.budgets}
        for bud in args.budgets:
            cells = [
                f"{rows[(s, bud)].evd_median:.3f} / {rows[(s, bud)].wrong_median:.1f} "
                f"({rows[(s, bud)].reached})"
                for s in strategies
            ]
            print(f"| {bud} | " + " | ".join(cells) + " |")
        print()
    if report.comparisons:
        print("per seed, mean over rounds 1 .. R: info_gain vs each strategy\n")
        print("| metric | other | info_gain lower | tie | info_gain higher | sign test p |")
        print("| --- | --- | --- | --- | --- | --- |")
        for c in report.comparisons:
            print(
                f"| {c.metric} | {c.other} | {c.info_gain_lower} | {c.ties} | "
                f"{c.info_gain_higher} | {c.p_value:.2g} |"
            )
        print()


def compare(base: str | Path, other: str | Path) -> list[dict]:
    """Per strategy run in both, seed by seed: is ``other``'s mean over rounds 1 .. R lower than
    ``base``'s (true EVD, % not optimal)? Two runs of this tool on the same seeds and rounds,
    e.g. with and without ``--label-noise``. Prints a table and returns its rows.

    Raises:
        ValueError: a directory without ``results.json``, or runs of different seeds or rounds.
    """
    runs = []
    for d in (Path(base), Path(other)):
        f = d / "results.json"
        if not f.is_file():
            raise ValueError(f"expected {f} (this tool's output), found none")
        runs.append(json.loads(f.read_text()))
    keys = ("seeds", "first_seed", "rounds")
    a_args, b_args = ({k: r["args"][k] for k in keys} for r in runs)
    if a_args != b_args:
        raise ValueError(f"compare runs of the same seeds and rounds, got {a_args} and {b_args}")
    n = a_args["rounds"] + 1
    rows = []
    for strategy in [s for s in runs[0]["evd"] if s in runs[1]["evd"]]:
        for metric in ("evd", "wrong"):
            a, b = (_pad(r[metric][strategy], n)[:, 1:].mean(axis=1) for r in runs)
            lower, higher = int(np.sum(b < a - 1e-12)), int(np.sum(b > a + 1e-12))
            rows.append(
                {
                    "strategy": strategy,
                    "metric": metric,
                    "other_lower": lower,
                    "ties": len(a) - lower - higher,
                    "other_higher": higher,
                    # two-sided: either run may be the better one
                    "p_value": min(
                        1.0, 2 * min(sign_test_p(lower, higher), sign_test_p(higher, lower))
                    ),
                    "median_base": float(np.median(a)),
                    "median_other": float(np.median(b)),
                }
            )
    print(f"per seed, mean over rounds 1 .. R: {other} against {base}\n")
    print(
        "| strategy | metric | median base / other | other lower | tie | other higher | sign test p (two-sided) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['strategy']} | {r['metric']} | {r['median_base']:.4g} / {r['median_other']:.4g} | "
            f"{r['other_lower']} | {r['ties']} | {r['other_higher']} | {r['p_value']:.2g} |"
        )
    return rows


def main(args: Args) -> Report:
    """Run, write ``results.json`` under ``args.out``, print (tables or JSON), return the report."""
    report = run(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(asdict(report))
    (out / "results.json").write_text(text)
    if args.json:
        print(text)
    else:
        _print(report, args)
        print(f"wrote {out / 'results.json'}")
    return report


if __name__ == "__main__":
    from swarm.cli_args import (
        nonnegative_float,
        nonnegative_int,
        positive_float,
        positive_int,
        unit,
    )
    from swarm.cli_args import seed as seed_type

    d = Args()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=positive_int, default=d.seeds, help="random tasks")
    p.add_argument("--first-seed", type=seed_type, default=d.first_seed, help="first task seed")
    p.add_argument("--rounds", type=positive_int, default=d.rounds, help="query rounds")
    p.add_argument(
        "--strategies",
        nargs="+",
        choices=CRITIQUE_STRATEGIES,
        default=list(d.strategies),
        help="strategies (info_gain first)",
    )
    p.add_argument("--size", type=positive_int, default=d.size, help="grid width and height")
    p.add_argument("--features", type=positive_int, default=d.features, help="colours k")
    p.add_argument("--gamma", type=unit, default=d.gamma, help="discount factor")
    p.add_argument("--horizon", type=positive_int, default=d.horizon, help="trajectory steps")
    p.add_argument("--candidates", type=positive_int, default=d.candidates, help="per round")
    p.add_argument("--init", type=positive_int, default=d.init, help="initial optimal steps")
    p.add_argument("--alpha", type=positive_float, default=d.alpha, help="critique confidence")
    p.add_argument("--c", type=positive_float, default=d.c, help="demonstration confidence")
    p.add_argument(
        "--trajectory-gain",
        choices=("predicted", "joint"),
        default=d.trajectory_gain,
        help="predicted (the authors') or joint",
    )
    p.add_argument("--flip", type=nonnegative_float, default=d.flip, help="label flip prob.")

    def label_noise(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a number in [0, 0.5), got {text!r}"
            ) from None
        if not 0.0 <= v < 0.5:
            raise argparse.ArgumentTypeError(f"expected a number in [0, 0.5), got {v}")
        return v

    p.add_argument(
        "--label-noise",
        type=label_noise,
        default=d.label_noise,
        help="the flip rate the learner assumes, in [0, 0.5)",
    )
    p.add_argument(
        "--compare",
        nargs=2,
        metavar=("BASE", "OTHER"),
        default=None,
        help="compare two output directories seed by seed instead of running",
    )
    p.add_argument(
        "--budgets", type=positive_int, nargs="+", default=list(d.budgets), help="label budgets"
    )
    p.add_argument("--samples", type=positive_int, default=d.samples, help="posterior samples")
    p.add_argument("--burn", type=nonnegative_int, default=d.burn, help="chain steps discarded")
    p.add_argument("--thin", type=positive_int, default=d.thin, help="keep every thin-th step")
    p.add_argument("--step", type=positive_float, default=d.step, help="proposal step")
    p.add_argument("--out", default=d.out, help="directory for results.json")
    p.add_argument("--json", action="store_true", help="print JSON")
    a = p.parse_args()
    if a.compare is not None:
        compare(*a.compare)
    else:
        fields = {k: v for k, v in vars(a).items() if k != "compare"}
        main(Args(**{**fields, "strategies": tuple(a.strategies), "budgets": tuple(a.budgets)}))
