"""Bootstrap bounds with models (Hanna, Stone & Niekum 2017) against exact and model-free bounds.

The seed-2 comparison at small scale. On the grid world (5 x 5, start bottom-left, gamma 0.95)
with behavior ``0.5 greedy + 0.5 uniform`` and target ``0.8 greedy + 0.2 uniform`` (as
``tools/bench_safety.py``; ``rho in {1.4, 0.4}``), for each setting and number of trajectories
``n``, ``--seeds`` data sets are drawn and every ``(1 - delta)`` lower bound on the target's value
is computed; the table gives the median lower bound over the seeds and the error rate (share of
seeds whose bound is above the exact value; at most ``delta`` is what a valid bound promises).

Settings:

- ``grid``: horizon ``--horizon`` (20);
- ``long``: horizon ``--long-horizon`` (60), the long-horizon problem: per-decision weights reach
  ``1.4^L``, so importance-sampling bounds collapse while the model does not care about ``L``;
- ``aliased``: horizon ``--long-horizon``, a wrong model class. Each episode is in one of two
  hidden worlds with probability 1/2: world A is the grid world, in world B the goal throws the
  agent into an absorbing trap of reward 0. The data record the cell only (and the trap), so a
  tabular model of the cells is not Markov in them: it pools the two worlds, and since world A
  episodes stay at the goal for many steps while world B episodes leave it once, the pooled
  model says the goal is nearly safe. MB's estimate converges to a value above the truth (the
  seed's "biased models lead to biased estimators"); importance sampling does not need the
  dynamics to be Markov in the recorded state, only the policies, and stays consistent.

Bounds: ``ch`` (Chernoff-Hoeffding, range ``sum_t gamma^t rho_max^{t+1}``), ``thomas`` (Thomas et
al. 2015), ``t`` (Student-t) and ``bca`` (BCa of the mean) on the PDIS values; ``mb`` and
``mb-bca`` (MB-Bootstrap, percentile and BCa), ``wdr`` and ``wdr-bca`` (WDR-Bootstrap with the
model refitted on each resample), ``wdr-full`` (WDR-Bootstrap with one model fitted on all the
data, percentile).

Seeds. A setting's rows depend only on the setting, not on which other settings run or in what
order: the data set of seed ``seed`` with ``n`` trajectories is drawn from
``np.random.default_rng([i, n, seed, 0])`` and the bounds' resamples from ``[i, n, seed, 1]``,
with ``i`` the setting's fixed index in :data:`SETTINGS` (grid 0, long 1, aliased 2).

``--unseen`` runs, instead of the table, the check of why MB is conservative with few data: on
the same data sets and the same MB resamples as the table (settings ``grid`` and ``long``; the
recorded state must be the true state), the MB-Bootstrap percentile bound with the model's
gaps filled three ways (:data:`UNSEEN_FILLS`).

    python tools/bench_bootstrap.py
    python tools/bench_bootstrap.py --unseen --settings grid --ns 10 30
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from scenarios.mdps.gridworld import GridWorld
from swarm.safety.bounds import (
    bca_lower_bound,
    chernoff_hoeffding_lower_bound,
    student_t_lower_bound,
    thomas_lower_bound,
)
from swarm.safety.model_bootstrap import (
    mb_bootstrap,
    percentile_lower_bound,
    resample_counts,
    wdr_bootstrap,
)
from swarm.safety.ope import (
    TabularMDP,
    Trajectories,
    fit_tabular_mdp,
    max_importance_ratio,
    pdis_samples,
    policy_value,
    sample_trajectories,
)

SETTINGS = ("grid", "long", "aliased")
BOUND_NAMES = ("ch", "thomas", "t", "bca", "mb", "mb-bca", "wdr", "wdr-bca", "wdr-full")
EXACT = ("ch", "thomas")
"""Bounds whose (1 - delta) guarantee holds for every n; the others are approximate."""
UNSEEN_FILLS = ("zero", "true-reward", "true-model")
"""How ``--unseen`` fills the gaps of each resample's model: ``zero`` as MB does (a pair never
visited has reward 0 and stays; a pair without an observed successor stays); ``true-reward``: a
pair never visited gets the true reward (and still stays); ``true-model``: in addition, a pair
without an observed successor gets the true transition row."""


@dataclass(frozen=True)
class Args:
    """Command-line arguments (each field's docstring is its --help)."""

    seeds: int = 30
    """Data sets per setting and n (seeds 0 .. seeds - 1)."""
    ns: tuple[int, ...] = (10, 30, 100, 300)
    """Numbers of trajectories."""
    settings: tuple[str, ...] = SETTINGS
    """Which settings to run (grid, long, aliased)."""
    horizon: int = 20
    """Steps per trajectory in the grid setting."""
    long_horizon: int = 60
    """Steps per trajectory in the long and aliased settings."""
    delta: float = 0.05
    """Failure probability of every bound."""
    resamples: int = 500
    """Bootstrap resamples (BCa of the mean, MB, WDR)."""
    json: bool = False
    """Print the report as JSON instead of tables."""
    unseen: bool = False
    """Run the unseen-pairs check of MB (see the module docstring) instead of the table."""


@dataclass(frozen=True)
class Row:
    setting: str
    bound: str
    n: int
    median_lower_bound: float
    error_rate: float


@dataclass(frozen=True)
class SettingInfo:
    name: str
    horizon: int
    true_value: float
    behavior_value: float
    max_weight: float
    """``rho_max^L``, the largest cumulative importance weight."""


@dataclass(frozen=True)
class UnseenRow:
    setting: str
    fill: str
    """One of :data:`UNSEEN_FILLS`."""
    n: int
    median_lower_bound: float
    """MB-Bootstrap percentile bound, median over the seeds."""
    error_rate: float
    mean_estimate: float
    """MB's estimate on the whole data set (with the same fill), mean over the seeds."""


@dataclass
class Report:
    seeds: int
    delta: float
    resamples: int
    settings: list[SettingInfo] = field(default_factory=list)
    rows: list[Row] = field(default_factory=list)
    unseen: list[UnseenRow] = field(default_factory=list)
    seconds: float = 0.0


def _grid_policies(world: GridWorld) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    _, _, greedy = world.value_iteration()
    optimal = np.eye(world.n_actions)[greedy]
    uniform = world.uniform_policy()
    return 0.5 * optimal + 0.5 * uniform, 0.8 * optimal + 0.2 * uniform, greedy


@dataclass(frozen=True)
class Setting:
    """A world to sample from and the policies to compare.

    Attributes:
        name: the setting's name.
        mdp: the true MDP (over hidden states for ``aliased``).
        behavior: ``(S_obs, A)`` behavior policy over the recorded states.
        target: ``(S_obs, A)`` target policy over the recorded states.
        horizon: steps per trajectory.
        observe: ``(S,)`` recorded state of each true state (the identity unless aliased).
    """

    name: str
    mdp: TabularMDP
    behavior: np.ndarray
    target: np.ndarray
    horizon: int
    observe: np.ndarray

    def sample(self, n: int, rng: np.random.Generator) -> Trajectories:
        """``n`` trajectories under the behavior policy, with the recorded states."""
        raw = sample_trajectories(self.mdp, self.behavior[self.observe], n, self.horizon, rng)
        return Trajectories(
            self.observe[raw.states],
            raw.actions,
            raw.rewards,
            raw.behavior_probs,
            raw.gamma,
            behavior_policy=self.behavior,
        )

    def value(self, policy: np.ndarray) -> float:
        """Exact value of a policy over the recorded states."""
        return policy_value(self.mdp, policy[self.observe], self.horizon)


def make_setting(name: str, args: Args) -> Setting:
    """The setting called ``name`` (see the module docstring)."""
    if name not in SETTINGS:
        raise ValueError(f"unknown setting {name!r}; expected one of {SETTINGS}")
    world = GridWorld()
    behavior, target, _ = _grid_policies(world)
    mdp = TabularMDP.from_gridworld(world)
    ident = np.arange(mdp.n_states)
    if name == "grid":
        return Setting(name, mdp, behavior, target, args.horizon, ident)
    if name == "long":
        return Setting(name, mdp, behavior, target, args.long_horizon, ident)
    # aliased: hidden world A (states 0..S-1), world B (S..2S-1), the trap (2S); recorded: the
    # cell, or S for the trap
    n_s, n_a = mdp.n_states, mdp.n_actions
    goal = int(np.argmax(world.reward))
    trap = 2 * n_s
    p = np.zeros((trap + 1, n_a, trap + 1))
    p[:n_s, :, :n_s] = mdp.transitions
    p[n_s:trap, :, n_s:trap] = mdp.transitions
    p[n_s + goal] = 0.0
    p[n_s + goal, :, trap] = 1.0  # in world B the goal throws the agent into the trap
    p[trap, :, trap] = 1.0
    rewards = np.zeros((trap + 1, n_a))
    rewards[:trap] = np.vstack([mdp.rewards, mdp.rewards])
    start = np.zeros(trap + 1)
    start[world.start_state] = start[n_s + world.start_state] = 0.5
    observe = np.concatenate([ident, ident, [n_s]])
    uniform = np.full((1, n_a), 1.0 / n_a)  # in the trap nothing matters
    return Setting(
        name,
        TabularMDP(p, rewards, start, mdp.gamma),
        np.vstack([behavior, uniform]),
        np.vstack([target, uniform]),
        args.long_horizon,
        observe,
    )


def _bounds(
    data: Trajectories,
    target: np.ndarray,
    behavior: np.ndarray,
    args: Args,
    rng: np.random.Generator,
) -> dict[str, float]:
    x = pdis_samples(data, target)
    rho = max_importance_ratio(target, behavior)
    disc = data.discounts
    upper = float(disc @ rho ** np.arange(1, data.horizon + 1))  # rewards in [0, 1]
    out = {
        "ch": chernoff_hoeffding_lower_bound(x, args.delta, 0.0, upper),
        "thomas": thomas_lower_bound(x, args.delta),
        "t": student_t_lower_bound(x, args.delta),
        "bca": bca_lower_bound(x, args.delta, rng, args.resamples),
    }
    mb = mb_bootstrap(data, target, rng, args.resamples)
    out["mb"] = mb.lower_bound(args.delta)
    out["mb-bca"] = mb.lower_bound(args.delta, "bca")
    wdr = wdr_bootstrap(data, target, rng, args.resamples)
    out["wdr"] = wdr.lower_bound(args.delta)
    out["wdr-bca"] = wdr.lower_bound(args.delta, "bca")
    full = wdr_bootstrap(data, target, rng, args.resamples, model="full", jackknife=False)
    out["wdr-full"] = full.lower_bound(args.delta)
    return out


def _draw(setting: Setting, n: int, seed: int) -> tuple[Trajectories, np.random.Generator]:
    """The data set and the resampling generator of ``(setting, n, seed)``; the setting enters by
    its fixed index in :data:`SETTINGS`, so any subset of ``--settings`` gives the same rows."""
    i = SETTINGS.index(setting.name)
    data = setting.sample(n, np.random.default_rng([i, n, seed, 0]))
    return data, np.random.default_rng([i, n, seed, 1])


def _info(setting: Setting) -> SettingInfo:
    rho = max_importance_ratio(setting.target, setting.behavior)
    return SettingInfo(
        setting.name,
        setting.horizon,
        setting.value(setting.target),
        setting.value(setting.behavior),
        rho**setting.horizon,
    )


def run(args: Args) -> Report:
    """Measure every bound in every setting (or, with ``args.unseen``, run
    :func:`unseen_experiment`); see the module docstring."""
    start = time.perf_counter()
    report = Report(args.seeds, args.delta, args.resamples)
    for name in args.settings:
        setting = make_setting(name, args)
        if args.unseen and name == "aliased":
            continue  # the fills need the true state to be the recorded one
        info = _info(setting)
        report.settings.append(info)
        if args.unseen:
            report.unseen += unseen_experiment(setting, args)
            continue
        for n in args.ns:
            lbs: dict[str, list[float]] = {b: [] for b in BOUND_NAMES}
            for seed in range(args.seeds):
                data, rng = _draw(setting, n, seed)
                for b, v in _bounds(data, setting.target, setting.behavior, args, rng).items():
                    lbs[b].append(v)
            for b in BOUND_NAMES:
                lb = np.asarray(lbs[b])
                report.rows.append(
                    Row(name, b, n, float(np.median(lb)), float(np.mean(lb > info.true_value)))
                )
    report.seconds = time.perf_counter() - start
    return report


def filled_models(data: Trajectories, truth: TabularMDP) -> dict[str, TabularMDP]:
    """The tabular model of ``data`` with its gaps filled from ``truth``, per :data:`UNSEEN_FILLS`.

    ``zero`` is ``fit_tabular_mdp(data)`` itself (MB's model). The fills replace only what the
    data say nothing about: the reward of a pair never visited, the successor row of a pair
    never seen before a trajectory's last step.
    """
    n_s, n_a = truth.n_states, truth.n_actions
    fitted = fit_tabular_mdp(data, n_s, n_a)
    s, a = data.states, data.actions
    visits = np.zeros((n_s, n_a))
    np.add.at(visits, (s.ravel(), a.ravel()), 1.0)
    moves = np.zeros((n_s, n_a))
    np.add.at(moves, (s[:, :-1].ravel(), a[:, :-1].ravel()), 1.0)
    rewards = np.where(visits > 0, fitted.rewards, truth.rewards)
    transitions = np.where(moves[:, :, None] > 0, fitted.transitions, truth.transitions)
    return {
        "zero": fitted,
        "true-reward": TabularMDP(fitted.transitions, rewards, fitted.start, fitted.gamma),
        "true-model": TabularMDP(transitions, rewards, fitted.start, fitted.gamma),
    }


def unseen_experiment(setting: Setting, args: Args) -> list[UnseenRow]:
    """MB-Bootstrap with the model's gaps filled from the true MDP, on the table's draws.

    For every ``n`` and seed: the table's data set, the table's BCa-of-PDIS draws (so that the
    generator is where the table's MB bootstrap starts), then the same ``B`` resamples as the
    table's MB; each resample's model is filled per :data:`UNSEEN_FILLS` (by refitting on
    ``data.subset``) and the target's exact value in it is a bootstrap value. ``zero`` reproduces
    the table's ``mb`` row.
    """
    if not np.array_equal(setting.observe, np.arange(setting.mdp.n_states)):
        raise ValueError(
            f"the unseen check needs the true state recorded; {setting.name!r} hides it"
        )
    target, horizon = setting.target, setting.horizon
    true = setting.value(target)
    rows = []
    for n in args.ns:
        lbs: dict[str, list[float]] = {f: [] for f in UNSEEN_FILLS}
        ests: dict[str, list[float]] = {f: [] for f in UNSEEN_FILLS}
        for seed in range(args.seeds):
            data, rng = _draw(setting, n, seed)
            bca_lower_bound(pdis_samples(data, target), args.delta, rng, args.resamples)
            values: dict[str, list[float]] = {f: [] for f in UNSEEN_FILLS}
            for k in resample_counts(n, args.resamples, rng):
                sub = data.subset(np.repeat(np.arange(n), k))
                for f, model in filled_models(sub, setting.mdp).items():
                    values[f].append(policy_value(model, target, horizon))
            for f, model in filled_models(data, setting.mdp).items():
                lbs[f].append(percentile_lower_bound(np.asarray(values[f]), args.delta))
                ests[f].append(policy_value(model, target, horizon))
        for f in UNSEEN_FILLS:
            lb = np.asarray(lbs[f])
            rows.append(
                UnseenRow(
                    setting.name,
                    f,
                    n,
                    float(np.median(lb)),
                    float(np.mean(lb > true)),
                    float(np.mean(ests[f])),
                )
            )
    return rows


def _table(label: str, ns: tuple[int, ...], rows: dict[str, list[str]]) -> list[str]:
    """A markdown table: one column per n, one row per key of ``rows``."""
    return [
        f"| {label} | " + " | ".join(f"n={n}" for n in ns) + " |",
        "| --- | " + " | ".join("---" for _ in ns) + " |",
        *(f"| {key} | " + " | ".join(cells) + " |" for key, cells in rows.items()),
    ]


def format_report(report: Report, args: Args) -> str:
    """One markdown table per setting: median lower bound / error rate per bound and n."""
    if report.unseen:
        return _format_unseen(report, args)
    lines = [
        f"delta = {report.delta}, {report.seeds} seeds per cell, {report.resamples} bootstrap "
        f"resamples; cells: median lower bound / error rate (share of seeds with the bound above "
        f"the exact value). Exact bounds: {', '.join(EXACT)}; the others are approximate.",
    ]
    for info in report.settings:
        lines += [
            "",
            f"Setting {info.name}: horizon {info.horizon}, exact target value "
            f"{info.true_value:.4f} (behavior {info.behavior_value:.4f}), rho_max^L = "
            f"{info.max_weight:.3g}.",
            "",
            *_table(
                "bound",
                args.ns,
                {
                    b: [
                        f"{r.median_lower_bound:.4g} / {r.error_rate:.3f}"
                        for r in report.rows
                        if r.setting == info.name and r.bound == b
                    ]
                    for b in BOUND_NAMES
                },
            ),
        ]
    lines += ["", f"({report.seconds:.1f} s)"]
    return "\n".join(lines)


def _format_unseen(report: Report, args: Args) -> str:
    lines = [
        f"MB-Bootstrap (percentile) with the model's gaps filled; delta = {report.delta}, "
        f"{report.seeds} seeds per cell, {report.resamples} resamples; cells: median lower bound "
        f"/ error rate / mean MB estimate on the whole data set.",
    ]
    for info in report.settings:
        lines += [
            "",
            f"Setting {info.name}: horizon {info.horizon}, exact target value "
            f"{info.true_value:.4f}.",
            "",
            *_table(
                "fill",
                args.ns,
                {
                    f: [
                        f"{r.median_lower_bound:.4g} / {r.error_rate:.3f} / {r.mean_estimate:.4g}"
                        for r in report.unseen
                        if r.setting == info.name and r.fill == f
                    ]
                    for f in UNSEEN_FILLS
                },
            ),
        ]
    lines += ["", f"({report.seconds:.1f} s)"]
    return "\n".join(lines)


def main(args: Args) -> Report:
    """Run, print (tables or JSON), and return the report."""
    report = run(args)
    if args.json:
        print(json.dumps(asdict(report)))
    else:
        print(format_report(report, args))
    return report


if __name__ == "__main__":
    from swarm.cli_args import open_unit, positive_int

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    d = Args()
    p.add_argument(
        "--seeds", type=positive_int, default=d.seeds, help="data sets per setting and n"
    )
    p.add_argument(
        "--ns", type=positive_int, nargs="+", default=list(d.ns), help="numbers of trajectories"
    )
    p.add_argument(
        "--settings", nargs="+", choices=SETTINGS, default=list(d.settings), help="settings to run"
    )
    p.add_argument("--horizon", type=positive_int, default=d.horizon, help="horizon of grid")
    p.add_argument(
        "--long-horizon",
        type=positive_int,
        default=d.long_horizon,
        help="horizon of long and aliased",
    )
    p.add_argument("--delta", type=open_unit, default=d.delta, help="failure probability")
    p.add_argument(
        "--resamples", type=positive_int, default=d.resamples, help="bootstrap resamples"
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument("--unseen", action="store_true", help="run the unseen-pairs check of MB instead")
    a = p.parse_args()
    main(
        Args(
            seeds=a.seeds,
            ns=tuple(a.ns),
            settings=tuple(a.settings),
            horizon=a.horizon,
            long_horizon=a.long_horizon,
            delta=a.delta,
            resamples=a.resamples,
            json=a.json,
            unseen=a.unseen,
        )
    )
