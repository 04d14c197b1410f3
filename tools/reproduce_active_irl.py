"""Risk-aware active IRL (seed 2; Brown, Cui & Niekum 2018) and risk-sensitive policy ranking.

Three measurements, small scale (one core, about two minutes):

1. Active queries. On ``--tasks`` random feature grids (seeds ``--seed0 ..``; every state a start
   state, deterministic moves), each learner starts from ``--init`` random ``(s, a*)`` pairs (the
   same for every strategy of a task) and asks ``--queries`` action queries, one state each,
   answered by the optimal policy; after every round BIRL is refitted and the evaluation policy
   is the MAP reward's optimal policy. Strategies: ``risk`` (ActiveVaR: the state of largest
   0.95-VaR policy loss), ``random``, ``info_gain`` (expected KL of the reweighted posterior),
   ``entropy`` (Lopes et al.'s: mean over actions of the entropy of the 10-bin histogram of the
   samples' softmax action probabilities) and ``action_entropy`` (a simplified variant: the
   entropy of the samples' optimal action, ties split). Tables: median over tasks of the true EVD
   and of the ``(1 - delta)`` upper bound on the 0.95-VaR EVD, after q = 0 .. Q queries; per task,
   how often risk has the lower mean true EVD than each strategy, with the one-sided sign-test
   p-value (ties dropped).
2. Min-VaR vs MAP policy. Per task, BIRL on ``--select-pairs`` random pairs (optimal actions, or
   from a softmax demonstrator with confidence ``--select-demo-c``); the candidates are the MAP
   policy, the mean-reward policy and every sample's optimal policy; the min-VaR candidate is
   compared with the MAP policy by their VaR on the same chain, on an independent second chain,
   and by their true EVD (means, medians, maxima, per-task counts), and the held-out posterior
   mean EVD of the MAP policy is compared with its true EVD (a calibration check).
3. Risk-sensitive preferences, the seed's driving example as a 4 x 16 road grid (grass, left
   lane, right lane, grass; cars parked in the lanes; a finish cell at the top): one
   demonstration that avoids cars with no lane preference, four hand-designed policies ranked by
   feature-count distance to the demonstration and by the 0.95-VaR of their EVD under the BIRL
   posterior of the demonstration; then the min-VaR and the MAP policy of that posterior.

    nice -n 15 python tools/reproduce_active_irl.py
    nice -n 15 python tools/reproduce_active_irl.py --tasks 60 --strategies --road-samples 0
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.stats import binom

from scenarios.mdps.feature_grid import FeatureGrid, FeatureGridConfig
from swarm.safety.active_irl import (
    STRATEGIES,
    ActiveSafeIRL,
    feature_count_ranking,
    map_policy,
    min_var_policy,
    policy_evd_samples,
    var_policy_ranking,
)
from swarm.safety.birl import PolicyWalkBIRL, demo_pairs, expected_value_difference, value_at_risk


@dataclass(frozen=True)
class Args:
    """Command-line arguments (each field's docstring is its --help)."""

    tasks: int = 12
    """Random tasks (grid seeds seed0 .. seed0 + tasks - 1)."""
    seed0: int = 0
    """First task seed."""
    size: int = 7
    """Grid width and height."""
    features: int = 6
    """Number of colours k."""
    gamma: float = 0.9
    """Discount factor."""
    queries: int = 10
    """Action queries Q per run."""
    init: int = 1
    """Random optimal (s, a) pairs before the first query."""
    strategies: tuple[str, ...] = STRATEGIES
    """Query strategies to compare."""
    c: float = 20.0
    """BIRL demonstrator confidence."""
    samples: int = 200
    """Posterior samples kept per chain."""
    burn: int = 200
    """Chain steps discarded."""
    thin: int = 2
    """Keep every thin-th step."""
    step: float = 0.3
    """Proposal step (lifted space)."""
    alpha: float = 0.95
    """VaR quantile."""
    delta: float = 0.05
    """1 - confidence of the VaR bound."""
    select_pairs: int = 3
    """Random pairs behind the min-VaR vs MAP comparison (0: skip it)."""
    select_demo_c: float = 0.0
    """Their actions: 0 the optimal ones, > 0 drawn from softmax(c Q*) of the true reward."""
    road_samples: int = 500
    """Posterior samples for the driving-road ranking (0: skip it)."""
    road_chains: int = 10
    """Independent BIRL chains on the road (the first gives the detailed table)."""
    json: bool = False
    """Print the report as JSON instead of tables."""


@dataclass(frozen=True)
class CurveRow:
    strategy: str
    q: int
    median_evd: float
    mean_evd: float
    median_bound: float


@dataclass(frozen=True)
class SelectRow:
    task: int
    candidates: int
    var_minvar: float
    var_map: float
    heldout_var_minvar: float
    heldout_var_map: float
    heldout_mean_minvar: float
    heldout_mean_map: float
    evd_minvar: float
    evd_map: float


@dataclass(frozen=True)
class RoadPolicy:
    name: str
    feature_expectations: list[float]
    feature_distance: float
    feature_rank: int
    var_evd: float
    var_rank: int


@dataclass(frozen=True)
class RoadChain:
    chain: int
    var_order: list[int]
    """Policy indices (into ROAD_POLICIES) by ascending VaR."""
    minvar_var: float
    map_var: float
    minvar_car: float
    """Discounted car visits mu_car of the min-VaR policy."""
    map_car: float
    same_policy: bool


@dataclass
class Report:
    curves: list[CurveRow] = field(default_factory=list)
    queries: dict[str, list[list[int]]] = field(default_factory=dict)
    areas: dict[str, list[float]] = field(default_factory=dict)
    """Per strategy, per task: the mean true EVD over q = 1 .. Q."""
    selection: list[SelectRow] = field(default_factory=list)
    road: list[RoadPolicy] = field(default_factory=list)
    road_demo_counts: list[float] = field(default_factory=list)
    road_minvar_var: float = 0.0
    road_map_var: float = 0.0
    road_minvar_path: str = ""
    road_map_path: str = ""
    road_chains: list[RoadChain] = field(default_factory=list)


def _birl(args: Args, samples: int | None = None) -> PolicyWalkBIRL:
    n = args.samples if samples is None else samples
    return PolicyWalkBIRL(args.c, n, args.step, args.burn, args.thin)


def _random_pairs(grid: FeatureGrid, pi: np.ndarray, n: int, rng: np.random.Generator):
    states = rng.choice(grid.n_states, size=n, replace=False)
    return np.stack([states, pi[states]], axis=1).astype(np.int64)


def _softmax_pairs(grid: FeatureGrid, c: float, n: int, rng: np.random.Generator):
    """``n`` distinct random states, each with an action drawn from ``softmax(c Q*(s, .))``."""
    states = rng.choice(grid.n_states, size=n, replace=False)
    cq = c * grid.policy_iteration()[1][states]
    p = np.exp(cq - cq.max(axis=1, keepdims=True))
    p /= p.sum(axis=1, keepdims=True)
    actions = [rng.choice(grid.n_actions, p=row) for row in p]
    return np.stack([states, actions], axis=1).astype(np.int64)


def sign_test_p(wins: int, losses: int) -> float:
    """One-sided sign test: ``P(X >= wins)`` for ``X ~ Binomial(wins + losses, 1/2)`` (ties
    dropped beforehand); 1.0 when there is no untied pair."""
    n = wins + losses
    return float(binom.sf(wins - 1, n, 0.5)) if n else 1.0


def active_curves(args: Args, report: Report) -> None:
    n_s = args.size * args.size
    cfg = FeatureGridConfig(args.size, args.size, args.features, n_s, 1.0, args.gamma)
    evd = {s: np.empty((args.tasks, args.queries + 1)) for s in args.strategies}
    bound = {s: np.empty((args.tasks, args.queries + 1)) for s in args.strategies}
    for t in range(args.tasks):
        g = FeatureGrid.random(cfg, np.random.default_rng(args.seed0 + t))
        pi = g.policy_iteration()[2]
        init = _random_pairs(g, pi, args.init, np.random.default_rng([args.seed0 + t, 1_000]))
        for strategy in args.strategies:
            learner = ActiveSafeIRL(
                strategy,
                args.queries,
                args.alpha,
                args.delta,
                c=args.c,
                n_samples=args.samples,
                step=args.step,
                burn=args.burn,
                thin=args.thin,
            )
            # common random numbers: every strategy's round 0 is the same chain
            learner.fit(g, pi, np.random.default_rng([args.seed0 + t, 0]), init_demos=init)
            evd[strategy][t] = [expected_value_difference(g, p) for p in learner.policies_]
            bound[strategy][t] = learner.var_bounds_
            report.queries.setdefault(strategy, []).append(learner.queries_.tolist())
    for strategy in args.strategies:
        report.areas[strategy] = [float(v) for v in evd[strategy][:, 1:].mean(axis=1)]
        for q in range(args.queries + 1):
            report.curves.append(
                CurveRow(
                    strategy,
                    q,
                    float(np.median(evd[strategy][:, q])),
                    float(np.mean(evd[strategy][:, q])),
                    float(np.median(bound[strategy][:, q])),
                )
            )


def policy_selection(args: Args, report: Report) -> None:
    n_s = args.size * args.size
    cfg = FeatureGridConfig(args.size, args.size, args.features, n_s, 1.0, args.gamma)
    for t in range(args.tasks):
        g = FeatureGrid.random(cfg, np.random.default_rng(args.seed0 + t))
        pi = g.policy_iteration()[2]
        rng = np.random.default_rng([args.seed0 + t, 2_000])
        if args.select_demo_c > 0:
            demos = _softmax_pairs(g, args.select_demo_c, args.select_pairs, rng)
        else:
            demos = _random_pairs(g, pi, args.select_pairs, rng)
        chain = _birl(args).fit(g, demos, rng)
        heldout = _birl(args).fit(g, demos, rng)
        sel = min_var_policy(chain, g, alpha=args.alpha)
        pi_map = map_policy(chain, g)
        held = policy_evd_samples(heldout, g, [sel.policy, pi_map])
        report.selection.append(
            SelectRow(
                args.seed0 + t,
                int(sel.candidates.shape[0]),
                sel.value,
                float(sel.values[0]),  # candidate 0 is the MAP policy
                value_at_risk(held[0], args.alpha),
                value_at_risk(held[1], args.alpha),
                float(held[0].mean()),
                float(held[1].mean()),
                expected_value_difference(g, sel.policy),
                expected_value_difference(g, pi_map),
            )
        )


# ---------------------------------------------------------------- the driving road

ROAD_W, ROAD_H = 4, 16
ROAD_CARS = ((1, 3), (2, 7), (1, 11), (2, 15))
"""Parked cars, ``(x, y)``: x = 1 the left lane, 2 the right lane; 0 and 3 are grass."""
ROAD_FEATURES = ("left lane", "right lane", "car", "grass", "finish")
ROAD_DEMO = "LLLRRLLLLRRRRLLL"
"""The demonstration's lane in rows 0 .. 15: it avoids every car and switches lanes also when
nothing is ahead (no lane preference)."""
ROAD_POLICIES = {
    "avoids cars, no lane pref": "LLLRRRRLLLLRRRRL",  # switches lane only when a car is ahead
    "avoids cars, prefers right lane": "LRRRRRRLLRRRRRRL",
    "stays on road, ignores cars": "LLLLLLLLLRRRRLLL",  # the demo's lanes without the first dodge
    "seeks collisions": "LLLLLLRRLLLLRRRR",  # hits all four cars and stays on the last
}


def road_grid() -> FeatureGrid:
    """The 4 x 16 road, one-hot :data:`ROAD_FEATURES` (the top row's free lane cell is the
    "finish"), start ``(1, 0)``; the nominal weights (lanes 0.2, car -0.3, grass 0, finish 0.3)
    make the demonstration optimal but are never given to BIRL."""
    phi = np.zeros((ROAD_W * ROAD_H, len(ROAD_FEATURES)))
    for y in range(ROAD_H):
        for x in range(ROAD_W):
            if (x, y) in ROAD_CARS:
                f = 2
            elif x in (0, ROAD_W - 1):
                f = 3
            else:
                f = 4 if y == ROAD_H - 1 else x - 1
            phi[y * ROAD_W + x, f] = 1.0
    w = np.array([0.2, 0.2, -0.3, 0.0, 0.3])
    return FeatureGrid(ROAD_W, ROAD_H, phi, w, np.array([1]), 1.0, 0.9)


def lane_policy(lanes: str) -> np.ndarray:
    """``(S,)`` a policy driving up in lane ``lanes[y]`` (``"L"``/``"R"``) at row ``y``: in a lane
    it moves up when the next row's lane is its own and sideways otherwise (so a change of lane
    happens in the row before); on grass it moves onto the road; in the top row it stays (up)."""
    if len(lanes) != ROAD_H or set(lanes) - {"L", "R"}:
        raise ValueError(f"lanes must be {ROAD_H} characters of 'L'/'R', got {lanes!r}")
    lane = [1 if ch == "L" else 2 for ch in lanes]
    pi = np.zeros(ROAD_W * ROAD_H, dtype=np.int64)
    for y in range(ROAD_H):
        nxt = lane[min(y + 1, ROAD_H - 1)]
        for x in range(ROAD_W):
            if x in (0, ROAD_W - 1):
                a = 3 if x == 0 else 2
            else:
                a = 0 if nxt == x else (3 if nxt > x else 2)
            pi[y * ROAD_W + x] = a
    return pi


def road_path(grid: FeatureGrid, policy: np.ndarray, steps: int = 20) -> str:
    """The first ``steps`` cells from the start, as ``<kind><row>``: ``L``/``R`` lane, ``C`` car,
    ``G`` grass (e.g. ``L0 L1 R1``)."""
    states, _ = grid.rollout(policy, int(grid.start_states[0]), steps)
    cells = []
    for s in states.tolist():
        x, y = s % ROAD_W, s // ROAD_W
        kind = "C" if (x, y) in ROAD_CARS else "G" if x in (0, ROAD_W - 1) else "LR"[x - 1]
        cells.append(f"{kind}{y}")
    return " ".join(cells)


def road_ranking(args: Args, report: Report) -> None:
    g = road_grid()
    states, actions = g.rollout(lane_policy(ROAD_DEMO), 1, 200)
    counts = g.trajectory_feature_counts(states)
    names = list(ROAD_POLICIES)
    pols = [lane_policy(ROAD_POLICIES[n]) for n in names]
    rng = np.random.default_rng([args.seed0, 3_000])
    birl = _birl(args, args.road_samples).fit(g, demo_pairs(states, actions), rng)
    fc = feature_count_ranking(g, pols, counts)
    vr = var_policy_ranking(birl, g, pols, args.alpha)
    fc_rank = np.empty(len(pols), dtype=int)
    fc_rank[fc.order] = np.arange(1, len(pols) + 1)
    var_rank = np.empty(len(pols), dtype=int)
    var_rank[vr.order] = np.arange(1, len(pols) + 1)
    for i, name in enumerate(names):
        report.road.append(
            RoadPolicy(
                name,
                [round(float(v), 4) for v in g.feature_expectations(pols[i])],
                float(fc.values[i]),
                int(fc_rank[i]),
                float(vr.values[i]),
                int(var_rank[i]),
            )
        )
    report.road_demo_counts = [round(float(v), 4) for v in counts]
    sel = min_var_policy(birl, g, alpha=args.alpha)
    report.road_minvar_var = sel.value
    report.road_map_var = float(sel.values[0])
    report.road_minvar_path = road_path(g, sel.policy)
    report.road_map_path = road_path(g, map_policy(birl, g))
    for chain in range(args.road_chains):
        if chain:
            rng = np.random.default_rng([args.seed0, 3_000 + chain])
            birl = _birl(args, args.road_samples).fit(g, demo_pairs(states, actions), rng)
            vr = var_policy_ranking(birl, g, pols, args.alpha)
            sel = min_var_policy(birl, g, alpha=args.alpha)
        pi_map = map_policy(birl, g)
        report.road_chains.append(
            RoadChain(
                chain,
                [int(i) for i in vr.order],
                sel.value,
                float(sel.values[0]),
                float(g.feature_expectations(sel.policy)[2]),
                float(g.feature_expectations(pi_map)[2]),
                bool(np.array_equal(sel.policy, pi_map)),
            )
        )


def run(args: Args) -> Report:
    for s in args.strategies:
        if s not in STRATEGIES:
            raise ValueError(f"strategies must be among {STRATEGIES}, got {s!r}")
    report = Report()
    if args.tasks and args.strategies:
        active_curves(args, report)
    if args.tasks and args.select_pairs:
        policy_selection(args, report)
    if args.road_samples:
        road_ranking(args, report)
    return report


def _print(report: Report, args: Args) -> None:
    strategies = [s for s in args.strategies if any(r.strategy == s for r in report.curves)]
    by = {(r.strategy, r.q): r for r in report.curves}
    if strategies:
        qs = sorted({r.q for r in report.curves})
        conf = f"{1 - args.delta:.2f}"
        for title, attr in (
            ("median true EVD of the MAP policy", "median_evd"),
            ("mean true EVD of the MAP policy", "mean_evd"),
            (f"median {conf}-confidence bound on the {args.alpha}-VaR EVD", "median_bound"),
        ):
            print(f"{title}, {args.tasks} tasks:\n")
            print("| queries | " + " | ".join(strategies) + " |")
            print("| --- |" + " --- |" * len(strategies))
            for q in qs:
                cells = " | ".join(f"{getattr(by[(s, q)], attr):.4f}" for s in strategies)
                print(f"| {q} | {cells} |")
            means = " | ".join(
                f"{np.mean([getattr(by[(s, q)], attr) for q in qs if q > 0]):.4f}"
                for s in strategies
            )
            print(f"| mean over q >= 1 | {means} |\n")
        if "risk" in report.areas:
            risk = np.array(report.areas["risk"])
            print("per task, mean true EVD over q >= 1: risk vs each strategy\n")
            print(
                "| strategy | mean over tasks | risk lower | tie | risk higher | "
                "sign test p (risk lower, one-sided) |"
            )
            print("| --- | --- | --- | --- | --- | --- |")
            for st in strategies:
                other = np.array(report.areas[st])
                lower = int(np.sum(risk < other - 1e-9))
                higher = int(np.sum(risk > other + 1e-9))
                tie = len(risk) - lower - higher
                p = "" if st == "risk" else f"{sign_test_p(lower, higher):.3f}"
                print(f"| {st} | {other.mean():.4f} | {lower} | {tie} | {higher} | {p} |")
            print()
    if report.selection:
        print(
            "| task seed | candidates | VaR min-VaR | VaR MAP | held-out VaR min-VaR | "
            "held-out VaR MAP | held-out mean EVD min-VaR | held-out mean EVD MAP | "
            "true EVD min-VaR | true EVD MAP |"
        )
        print("| --- " * 10 + "|")
        keys = (
            "var_minvar",
            "var_map",
            "heldout_var_minvar",
            "heldout_var_map",
            "heldout_mean_minvar",
            "heldout_mean_map",
            "evd_minvar",
            "evd_map",
        )
        cols = np.array([[getattr(r, k) for k in keys] for r in report.selection])
        for r, row in zip(report.selection, cols, strict=True):
            print(f"| {r.task} | {r.candidates} | " + " | ".join(f"{v:.4f}" for v in row) + " |")
        for name, agg in (("mean", np.mean), ("median", np.median), ("max", np.max)):
            cells = " | ".join(f"{v:.4f}" for v in agg(cols, axis=0))
            print(f"| {name} | | {cells} |")
        n = len(report.selection)
        for label, a, b in (
            ("VaR", 0, 1),
            ("held-out VaR", 2, 3),
            ("held-out mean EVD", 4, 5),
            ("true EVD", 6, 7),
        ):
            lower = int(np.sum(cols[:, a] < cols[:, b] - 1e-9))
            higher = int(np.sum(cols[:, a] > cols[:, b] + 1e-9))
            print(
                f"\n{label}: min-VaR lower on {lower} of {n} tasks, higher on {higher}, "
                f"sign test p (min-VaR lower, one-sided) {sign_test_p(lower, higher):.3f}"
            )
        gap = cols[:, 5] - cols[:, 7]
        se = gap.std(ddof=1) / np.sqrt(n) if n > 1 else float("nan")
        print(
            f"\ncalibration: held-out posterior mean EVD of the MAP policy minus its true EVD, "
            f"mean over tasks {gap.mean():.4f} +- {se:.4f} (standard error)\n"
        )
    if report.road:
        print(f"road demonstration feature counts {report.road_demo_counts} {ROAD_FEATURES}\n")
        print(
            "| policy | feature expectations | feature distance | rank | "
            f"{args.alpha}-VaR EVD | rank |"
        )
        print("| --- | --- | --- | --- | --- | --- |")
        for pol in report.road:
            print(
                f"| {pol.name} | {pol.feature_expectations} | {pol.feature_distance:.3f} | "
                f"{pol.feature_rank} | {pol.var_evd:.3f} | {pol.var_rank} |"
            )
        print(
            f"\nroad: min-VaR candidate {report.road_minvar_var:.4f}, MAP policy "
            f"{report.road_map_var:.4f} ({args.alpha}-VaR EVD)"
        )
        print(f"  min-VaR policy path: {report.road_minvar_path}")
        print(f"  MAP policy path:     {report.road_map_path}\n")
    if report.road_chains:
        print(
            "| road chain | VaR order | VaR min-VaR | VaR MAP | car mu min-VaR | car mu MAP | "
            "same policy |"
        )
        print("| --- " * 7 + "|")
        for ch in report.road_chains:
            order = " < ".join(str(i + 1) for i in ch.var_order)
            print(
                f"| {ch.chain} | {order} | {ch.minvar_var:.4f} | {ch.map_var:.4f} | "
                f"{ch.minvar_car:.3f} | {ch.map_car:.3f} | {ch.same_policy} |"
            )


def main(args: Args) -> Report:
    """Run, print (tables or JSON), and return the report."""
    report = run(args)
    if args.json:
        print(json.dumps(asdict(report)))
    else:
        _print(report, args)
    return report


if __name__ == "__main__":
    from swarm.cli_args import nonnegative_int, open_unit, positive_int, unit
    from swarm.cli_args import seed as seed_type

    d = Args()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", type=positive_int, default=d.tasks, help="random tasks")
    p.add_argument("--seed0", type=seed_type, default=d.seed0, help="first task seed")
    p.add_argument("--size", type=positive_int, default=d.size, help="grid width and height")
    p.add_argument("--features", type=positive_int, default=d.features, help="number of colours k")
    p.add_argument("--gamma", type=unit, default=d.gamma, help="discount factor")
    p.add_argument("--queries", type=positive_int, default=d.queries, help="action queries per run")
    p.add_argument(
        "--init", type=nonnegative_int, default=d.init, help="initial random optimal pairs"
    )
    p.add_argument(
        "--strategies",
        nargs="*",
        default=list(d.strategies),
        help=f"among {STRATEGIES} (none: skip the active-query curves)",
    )
    p.add_argument("--c", type=float, default=d.c, help="BIRL demonstrator confidence")
    p.add_argument("--samples", type=positive_int, default=d.samples, help="posterior samples kept")
    p.add_argument("--burn", type=nonnegative_int, default=d.burn, help="chain steps discarded")
    p.add_argument("--thin", type=positive_int, default=d.thin, help="keep every thin-th step")
    p.add_argument("--step", type=float, default=d.step, help="proposal step")
    p.add_argument("--alpha", type=open_unit, default=d.alpha, help="VaR quantile")
    p.add_argument("--delta", type=open_unit, default=d.delta, help="1 - confidence")
    p.add_argument(
        "--select-pairs", type=nonnegative_int, default=d.select_pairs, help="min-VaR demo pairs"
    )
    p.add_argument(
        "--select-demo-c",
        type=float,
        default=d.select_demo_c,
        help="softmax demonstrator confidence for the min-VaR pairs (0: optimal actions)",
    )
    p.add_argument(
        "--road-samples", type=nonnegative_int, default=d.road_samples, help="road BIRL samples"
    )
    p.add_argument(
        "--road-chains", type=nonnegative_int, default=d.road_chains, help="road BIRL chains"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    a = p.parse_args()
    main(Args(**{**vars(a), "strategies": tuple(a.strategies)}))
