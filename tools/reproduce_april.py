"""Reproduce seed 1's APRIL experiments: APRIL vs PPL vs expert-only vs novelty search.

For each scenario (maze, arena), teacher (an oracle, and a delta teacher that errs on about 20 %
of the queries it is asked) and learner, runs the synchronous harness over seeds and prints the
median (quartiles) of queries to goal and of the final true utility, with the teacher's measured
error rate. Runs that never reach the goal within their budget count as "budget + 1" in the
quartiles (censored) and the number of seeds that reached it is printed beside them. Writes
``results.json`` and learning-curve plots under ``--out``.

    python tools/reproduce_april.py --seeds 10 --jobs 2 --out runs/reproduce_april
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing as mp
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Args:
    scenarios: tuple[str, ...] = ("maze", "arena")
    """scenarios to run"""
    learners: tuple[str, ...] = ("april", "ppl", "expert-only", "novelty")
    """learners to compare (all run by the same harness); ``LEARNER@DESCRIPTOR`` runs that
    learner on another descriptor than ``descriptor``, as its own arm (e.g. ``ppl@parametric``,
    talk 1's PPL_D, beside ``ppl``)"""
    teachers: tuple[str, ...] = ("oracle", "delta=0.1")
    """teacher specs: an oracle, and a delta teacher (about 20 % measured errors on APRIL's queries)"""
    seeds: int = 10
    """number of seeds: first_seed .. first_seed + seeds - 1 for every (scenario, teacher, learner)"""
    first_seed: int = 0
    """first seed (0: the reproduction's seeds; tuning runs use seeds disjoint from 0-9)"""
    queries: int = 40
    """query budget of APRIL and PPL"""
    baseline_queries: int = 200
    """query budget of expert-only and novelty search (one cheap rollout per query or so)"""
    jobs: int = 2
    """worker processes"""
    stop_at_goal: bool = True
    """stop a run once its best policy meets the goal (final utility is then the utility at the
    goal); saves most of the compute, since queries to goal is the headline metric"""
    out: str = "runs/reproduce_april"
    """output directory for results.json and plots (the committed results under docs/results/
    were written with an explicit --out)"""
    descriptor: str = "sensorimotor"
    """descriptor of every arm that does not name its own (`PolicySearchProblem.descriptor`)"""
    codebook_size: int | None = None
    """number of sensori-motor states d (None: each scenario's default, 16)"""
    resume: bool = False
    """keep the runs already in OUT/runs.jsonl and run only the missing ones"""
    scenario_overrides: dict = dataclasses.field(default_factory=dict)
    """scenario fields for every scenario, e.g. ``{"horizon": 600}`` (recorded with each run)"""
    learner_params: dict = dataclasses.field(default_factory=dict)
    """hyperparameters per learner name, e.g. ``{"april": {"C": 100.0}}``"""
    occupancy_bins: tuple[int, int] | None = None
    """grid (x cells, y cells) of the occupancy descriptor (None: the harness default, 8 x 6)"""
    occupancy_smooth: float = 0.0
    """blur of the occupancy histogram [cells] (``PolicySearchProblem.occupancy_smooth``)"""
    queries_learners: tuple[str, ...] = ("april", "ppl")
    """learners (arms count by their learner) with the ``queries`` budget; every other one,
    IBPS included, gets ``baseline_queries`` (the list replaces the default: name april and
    ppl too to keep them)"""
    plugins: tuple[str, ...] = ()
    """modules to import first, registering learners and scenarios (`swarm.plugins`; the
    worker processes load them too)"""


def split_arm(arm: str, default_descriptor: str) -> tuple[str, str]:
    """``"ppl@parametric"`` -> ``("ppl", "parametric")``; ``"ppl"`` -> ``("ppl", default)``."""
    learner, sep, descriptor = arm.partition("@")
    return learner, (descriptor if sep else default_descriptor)


def _one(job: tuple) -> dict:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import scenarios
    from swarm.learners.harness import learn

    name, arm, teacher, seed, budget, stop, descriptor, d, overrides, params, bins, smooth = job
    learner, descriptor = split_arm(arm, descriptor)
    from swarm.learners.harness import LEARNERS
    from swarm.learners.problem import OCCUPANCY_DESCRIPTORS
    from swarm.plugins import load_plugins

    load_plugins()  # the parent's, through SWARM_TUTOR_PLUGINS
    if learner not in LEARNERS:  # checked in the parent: registered there, not here
        raise ValueError(
            f"learner {learner!r} is not registered in this worker process: register it in a "
            "plugin module (--plugin, docs/extending.md), or at the top level of the main "
            "script (the workers re-import it), or run with jobs=1"
        )
    kw = dict(overrides) if d is None else {**overrides, "codebook_size": d}
    scenario = scenarios.get(name, **kw)
    extra: dict = {} if bins is None else {"occupancy_bins": tuple(bins)}
    if smooth:
        extra["occupancy_smooth"] = float(smooth)
    t0 = time.perf_counter()
    r = learn(
        scenario,
        learner,
        teacher,
        budget,
        seed,
        stop_at_goal=stop,
        descriptor=descriptor,
        learner_params=params,
        **extra,
    )
    d = r.to_dict()
    d["learner"] = arm  # the arm's label: ppl and ppl@parametric are two rows
    d["scenario_overrides"] = dict(overrides)
    d["learner_params"] = dict(params)
    if bins is not None and descriptor in OCCUPANCY_DESCRIPTORS:
        d["occupancy_bins"] = list(bins)
    # occupancy_smooth: the run's own record (the blur only reaches occupancy descriptors)
    d["wall_seconds"] = time.perf_counter() - t0
    return d


def quartiles(values: list[float]) -> tuple[float, float, float]:
    q1, med, q3 = np.percentile(np.asarray(values, dtype=float), [25, 50, 75])
    return float(q1), float(med), float(q3)


def summarize(results: list[dict]) -> list[dict]:
    rows = []
    keys = sorted({(r["scenario"], r["teacher"], r["learner"]) for r in results})
    for sc, te, le in keys:
        rs = [r for r in results if (r["scenario"], r["teacher"], r["learner"]) == (sc, te, le)]
        budget = rs[0]["queries"]
        qtg = [r["queries_to_goal"] if r["queries_to_goal"] is not None else budget + 1 for r in rs]
        final = [r["true_utility"][-1] for r in rs]
        err = [r["teacher_error_rate"] for r in rs if r["teacher_error_rate"] is not None]
        n_err = sum(r["teacher_stats"].get("errors", 0) for r in rs)
        n_ans = sum(r["teacher_stats"].get("queries", 0) for r in rs)
        rows.append(
            {
                "scenario": sc,
                "teacher": te,
                "learner": le,
                "seeds": len(rs),
                "budget": budget,
                "reached": sum(r["queries_to_goal"] is not None for r in rs),
                "queries_to_goal_q1_med_q3": quartiles(qtg),
                "final_utility_q1_med_q3": quartiles(final),
                "teacher_error_rate_median": float(np.median(err)) if err else None,
                # wrong answers / answers over every run: the share of all queries answered
                # wrong (runs that stall ask more, so it weighs them more than the median does)
                "teacher_error_rate_pooled": n_err / n_ans if n_ans else None,
                "rollout_share": float(
                    np.sum([r["rollout_seconds"] for r in rs])
                    / max(np.sum([r["seconds"] for r in rs]), 1e-9)
                ),
            }
        )
    return rows


def bootstrap_median_ratios(
    num: np.ndarray, den: np.ndarray, rng: np.random.Generator, n_boot: int
) -> np.ndarray:
    """``n_boot`` paired bootstrap draws of ``median(num) / median(den)`` (seeds resampled)."""
    idx = rng.integers(0, num.size, size=(n_boot, num.size))
    return np.median(num[idx], axis=1) / np.median(den[idx], axis=1)


def median_ratio_ci(
    num: list[float],
    den: list[float],
    rng: np.random.Generator,
    n_boot: int = 10_000,
    level: float = 0.95,
) -> tuple[float, float, float]:
    """``median(num) / median(den)`` with a paired percentile-bootstrap interval over seeds.

    ``num[i]`` and ``den[i]`` come from the same seed (the same start pose and generator); a
    bootstrap draw resamples seeds with replacement and takes the ratio of the two medians of the
    drawn seeds, so the interval accounts for the seed-to-seed spread that dominates these
    reproductions. Censored runs enter as their censored value (budget + 1), which biases a
    ratio toward 1 when the slower learner is censored; the interval is approximate (percentile
    bootstrap of a ratio of medians of 10-30 values).

    Args:
        num, den: queries to goal per seed, same length n >= 2, positive.
        rng: the bootstrap's generator.
        n_boot: bootstrap draws.
        level: two-sided coverage of the interval, in (0, 1).

    Returns:
        (ratio, low, high).

    Raises:
        ValueError: lengths differ or < 2, a value not finite and positive, bad n_boot or level.
    """
    a = np.asarray(num, dtype=float)
    b = np.asarray(den, dtype=float)
    if a.ndim != 1 or a.shape != b.shape or a.size < 2:
        raise ValueError(
            f"num and den must be 1-D of the same length >= 2, got {a.shape} and {b.shape}"
        )
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and a.min() > 0 and b.min() > 0):
        raise ValueError("queries to goal must be finite and positive")
    if not isinstance(n_boot, int) or n_boot < 100:
        raise ValueError(f"n_boot must be an integer >= 100, got {n_boot!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    boot = bootstrap_median_ratios(a, b, rng, n_boot)
    lo, hi = np.quantile(boot, [(1 - level) / 2, (1 + level) / 2])
    return float(np.median(a) / np.median(b)), float(lo), float(hi)


def ratio_rows(results: list[dict], seed: int = 0) -> list[dict]:
    """The targets' ratios, each with a paired bootstrap interval over the seeds both runs share.

    For every scenario and teacher: expert-only's median queries to goal over APRIL's ("how many
    times fewer queries APRIL needs"); for every scenario and non-oracle teacher: APRIL's median
    under that teacher over its median under the oracle ("how much the errors cost"); for
    every ``LEARNER@DESCRIPTOR`` arm, its median over ``LEARNER``'s on the run's descriptor; and,
    last, IBPS's median over APRIL's under the same teacher (talk 1's noise-aware learner
    against APRIL; IBPS's runs censored at APRIL's budget + 1, so that both count on one
    budget). Only seeds run by both sides are paired; a comparison with fewer than 2 common
    seeds is left out.
    """
    rng = np.random.default_rng(seed)
    qtg: dict[tuple, dict[int, float]] = {}
    budget: dict[tuple, dict[int, int]] = {}
    for r in results:
        v = r["queries_to_goal"] if r["queries_to_goal"] is not None else r["queries"] + 1
        arm = (r["scenario"], r["teacher"], r["learner"])
        qtg.setdefault(arm, {})[r["seed"]] = float(v)
        budget.setdefault(arm, {})[r["seed"]] = int(r["queries"])
    pairs = []
    for sc, te in sorted({(k[0], k[1]) for k in qtg}):
        pairs.append((sc, te, ("expert-only", te), ("april", te), "expert-only / april"))
        if te != "oracle":
            pairs.append((sc, te, ("april", te), ("april", "oracle"), "april / april with oracle"))
        # an arm on its own descriptor against the same learner on the run's (ppl@parametric / ppl)
        for arm in sorted({k[2] for k in qtg if k[:2] == (sc, te) and "@" in k[2]}):
            base = arm.partition("@")[0]
            pairs.append((sc, te, (arm, te), (base, te), f"{arm} / {base}"))
    # after the others, so that their intervals stay those of runs without IBPS (one generator)
    for sc, te in sorted({(k[0], k[1]) for k in qtg}):
        pairs.append((sc, te, ("ibps", te), ("april", te), "ibps / april"))
    rows = []
    for sc, te, (ln, tn), (ld, td), what in pairs:
        n = qtg.get((sc, tn, ln), {})
        d = qtg.get((sc, td, ld), {})
        common = sorted(set(n) & set(d))
        if len(common) < 2:
            continue
        nums = [n[s] for s in common]
        if what == "ibps / april":  # on APRIL's budget: IBPS censored where APRIL's run is
            nums = [min(n[s], budget[(sc, td, ld)][s] + 1) for s in common]
        ratio, lo, hi = median_ratio_ci(nums, [d[s] for s in common], rng)
        rows.append(
            {
                "scenario": sc,
                "teacher": te,
                "ratio": what,
                "seeds": len(common),
                "value": ratio,
                "ci95": (lo, hi),
            }
        )
    return rows


def print_ratios(rows: list[dict]) -> None:
    if not rows:
        return
    print("ratios of median queries to goal, paired bootstrap over seeds (95 % interval):")
    for r in rows:
        lo, hi = r["ci95"]
        print(
            f"  {r['scenario']:8s} {r['teacher']:22s} {r['ratio']:27s} {r['value']:5.2f}  "
            f"[{lo:.2f}, {hi:.2f}]  ({r['seeds']} seeds)"
        )


def print_table(rows: list[dict]) -> None:
    w = max([12, *(len(r["learner"]) for r in rows)])  # arms such as ppl@parametric
    print(
        f"{'scenario':8s} {'teacher':11s} {'learner':{w}s} {'reached':>8s} "
        f"{'queries to goal q1/med/q3':>28s} {'final utility q1/med/q3':>26s} {'err':>5s} "
        f"{'pooled':>6s}"
    )
    for r in rows:
        q = r["queries_to_goal_q1_med_q3"]
        f = r["final_utility_q1_med_q3"]
        e = r["teacher_error_rate_median"]
        ep = r.get("teacher_error_rate_pooled")
        print(
            f"{r['scenario']:8s} {r['teacher']:11s} {r['learner']:{w}s} "
            f"{r['reached']:>3d}/{r['seeds']:<4d} "
            f"{q[0]:>8.1f} {q[1]:>8.1f} {q[2]:>8.1f}   {f[0]:>7.3f} {f[1]:>7.3f} {f[2]:>7.3f} "
            f"{(e if e is not None else float('nan')):>5.2f} "
            f"{(ep if ep is not None else float('nan')):>6.2f}"
        )


def plot(results: list[dict], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for sc in sorted({r["scenario"] for r in results}):
        teachers = sorted({r["teacher"] for r in results if r["scenario"] == sc})
        fig, axes = plt.subplots(
            1, len(teachers), figsize=(5.5 * len(teachers), 3.6), squeeze=False
        )
        for ax, te in zip(axes[0], teachers, strict=True):
            for le in sorted({r["learner"] for r in results}):
                rs = [
                    r
                    for r in results
                    if (r["scenario"], r["teacher"], r["learner"]) == (sc, te, le)
                ]
                if not rs:
                    continue
                # runs stopped at the goal hold their last value to the budget
                n = max(r["queries"] for r in rs)
                curves = np.array(
                    [
                        r["true_utility"] + [r["true_utility"][-1]] * (n - len(r["true_utility"]))
                        for r in rs
                    ]
                )
                x = np.arange(1, curves.shape[1] + 1)
                q1, med, q3 = np.percentile(curves, [25, 50, 75], axis=0)
                ax.plot(x, med, label=le)
                ax.fill_between(x, q1, q3, alpha=0.2)
            ax.set_xscale("log")
            ax.set_xlabel("queries")
            ax.set_ylabel("true utility of current best")
            ax.set_title(f"{sc}, teacher {te} (median, IQR over {len(rs)} seeds)")
            ax.legend(fontsize=8)
        fig.tight_layout()
        p = out / f"{sc}_learning_curves.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def check_args(args: Args) -> None:
    """Refuse unknown names and bad counts before any run (not in a worker, minutes later).

    Raises:
        ValueError: a plugin that fails to import, an unknown scenario, learner or teacher
            spec, a bad hyperparameter or scenario override, or a count < 1.
    """
    import scenarios
    from swarm.checks import check_count
    from swarm.learners.harness import make_learner, make_teacher
    from swarm.learners.problem import check_descriptor
    from swarm.plugins import load_plugins

    load_plugins(args.plugins)  # first: they may add the learners and scenarios named below

    for name in ("seeds", "queries", "baseline_queries", "jobs"):
        check_count(name, getattr(args, name), 1)
    check_count("first_seed", args.first_seed, 0)
    check_descriptor(args.descriptor, args.occupancy_smooth)
    resolved = [split_arm(arm, args.descriptor) for arm in args.learners]
    if len(set(resolved)) != len(resolved):  # ppl@sensorimotor is ppl when that is the default
        raise ValueError(
            f"learners must be distinct arms (learner, descriptor), got {list(args.learners)} "
            f"with the default descriptor {args.descriptor!r}"
        )
    for arm in args.learners:  # an unknown name or a bad hyperparameter is refused here
        learner, descriptor = split_arm(arm, args.descriptor)
        check_descriptor(descriptor, args.occupancy_smooth)
        make_learner(learner, **_params(args, arm))
    bases = {split_arm(arm, args.descriptor)[0] for arm in args.learners}
    for le in args.queries_learners:  # a name of the budget list, known even when not run
        make_learner(le)
    for le in sorted((bases - set(args.queries_learners)) & {"april", "ppl"}):
        print(f"note: {le} is not in queries_learners: it gets baseline_queries", flush=True)
    for le, params in args.learner_params.items():
        if le not in args.learners and le not in bases:
            make_learner(split_arm(le, args.descriptor)[0], **params)
            print(f"note: learner_params for {le!r}, which is not run, are unused", flush=True)
    for sc_name in args.scenarios:
        sc = scenarios.get(sc_name, **args.scenario_overrides)
        for te in args.teachers:
            make_teacher(te, sc, seed=0)


def _params(args: Args, arm: str) -> dict:
    """An arm's hyperparameters: its own entry, else its learner's (``ppl`` for
    ``ppl@parametric``)."""
    if arm in args.learner_params:
        return args.learner_params[arm]
    return args.learner_params.get(split_arm(arm, args.descriptor)[0], {})


def main(args: Args) -> list[dict]:
    check_args(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [
        (
            sc,
            le,
            te,
            seed,
            (
                args.queries
                if split_arm(le, args.descriptor)[0] in args.queries_learners
                else args.baseline_queries
            ),
            args.stop_at_goal,
            args.descriptor,
            args.codebook_size,
            args.scenario_overrides,
            _params(args, le),
            args.occupancy_bins,
            args.occupancy_smooth,
        )
        for sc in args.scenarios
        for te in args.teachers
        for le in args.learners
        for seed in range(args.first_seed, args.first_seed + args.seeds)
    ]
    # expensive jobs first, so the pool's tail is short
    jobs.sort(key=lambda j: split_arm(j[1], args.descriptor)[0] not in args.queries_learners)
    t0 = time.perf_counter()
    # every finished run is appended to runs.jsonl at once, so an interrupted reproduction keeps
    # what it has (and --resume skips it)
    log = out / "runs.jsonl"
    done: list[dict] = []
    if args.resume and log.exists():
        done = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
        have = {(r["scenario"], r["learner"], r["teacher"], r["seed"]) for r in done}
        jobs = [j for j in jobs if (j[0], j[1], j[2], j[3]) not in have]
    elif log.exists():
        log.unlink()
    results = list(done)
    with open(log, "a") as f:
        if args.jobs > 1:
            with mp.get_context("spawn").Pool(args.jobs) as pool:
                for r in pool.imap_unordered(_one, jobs, chunksize=1):
                    f.write(json.dumps(r) + "\n")
                    f.flush()
                    results.append(r)
        else:
            for j in jobs:
                r = _one(j)
                f.write(json.dumps(r) + "\n")
                f.flush()
                results.append(r)
    rows = summarize(results)
    print_table(rows)
    ratios = ratio_rows(results)
    print_ratios(ratios)
    (out / "results.json").write_text(
        json.dumps({"args": asdict(args), "summary": rows, "ratios": ratios, "runs": results})
    )
    for p in plot(results, out):
        print(f"wrote {p}")
    print(f"total {time.perf_counter() - t0:.0f} s with {args.jobs} jobs")
    return rows


_SETTINGS = (
    "queries",
    "descriptor",
    "descriptor_dim",
    "occupancy_bins",
    "occupancy_smooth",
    "scenario_overrides",
    "learner_params",
)
"""The run fields that must agree within a pooled arm (`pool`)."""


def pool(dirs: list[str | Path]) -> list[dict]:
    """Summarize the ``runs.jsonl`` of several reproductions as one table (nothing is run).

    For medians over more seeds than one run of the tool holds, e.g. seeds 0-9 from one
    directory and 30-49 from another. Each (scenario, learner, teacher, seed) must come from one
    directory only.

    Raises:
        ValueError: a directory without ``runs.jsonl``, a run present in two directories, or
            one arm (scenario, learner, teacher) whose runs differ in a setting (`_SETTINGS`:
            the budget, which sets the censoring, the descriptor, the scenario overrides, the
            learner's parameters): such runs are not one arm.
    """
    results: list[dict] = []
    where: dict[tuple, Path] = {}
    settings: dict[tuple, tuple[str, Path]] = {}
    for d in map(Path, dirs):
        log = d / "runs.jsonl"
        if not log.is_file():
            raise ValueError(f"expected {log} (a reproduction's output directory), found none")
        for line in log.read_text().splitlines():
            if not line.strip():
                continue
            r = json.loads(line)
            key = (r["scenario"], r["learner"], r["teacher"], r["seed"])
            if key in where:
                raise ValueError(f"run {key} is in both {where[key]} and {d}; pool distinct runs")
            where[key] = d
            arm = key[:3]
            got = json.dumps({k: r.get(k) for k in _SETTINGS}, sort_keys=True)
            seen = settings.setdefault(arm, (got, d))
            if seen[0] != got:
                raise ValueError(
                    f"arm {arm} has runs of different settings: {seen[0]} in {seen[1]}, "
                    f"{got} in {d}; pool runs of one configuration"
                )
            results.append(r)
    rows = summarize(results)
    print_table(rows)
    print_ratios(ratio_rows(results))
    return rows


if __name__ == "__main__":
    from swarm.cli_args import json_object
    from swarm.learners.problem import DESCRIPTORS

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    d = Args()
    p.add_argument("--scenarios", nargs="+", default=list(d.scenarios))
    p.add_argument("--learners", nargs="+", default=list(d.learners))
    p.add_argument("--teachers", nargs="+", default=list(d.teachers))
    p.add_argument("--seeds", type=int, default=d.seeds, help="number of seeds")
    p.add_argument("--first-seed", type=int, default=d.first_seed, help="first seed (default 0)")
    p.add_argument("--queries", type=int, default=d.queries)
    p.add_argument("--baseline-queries", type=int, default=d.baseline_queries)
    p.add_argument("--jobs", type=int, default=d.jobs)
    p.add_argument("--out", default=d.out)
    p.add_argument("--no-stop-at-goal", dest="stop_at_goal", action="store_false")
    p.add_argument("--resume", action="store_true")
    p.add_argument(
        "--pool",
        nargs="+",
        metavar="DIR",
        help="only summarize the runs.jsonl of these output directories as one table",
    )
    p.add_argument("--codebook-size", type=int, default=None)
    p.add_argument("--descriptor", default=d.descriptor, choices=DESCRIPTORS)
    p.add_argument(
        "--scenario-overrides", type=json_object, default={}, help="e.g. '{\"horizon\": 600}'"
    )
    p.add_argument(
        "--learner-params",
        type=json_object,
        default={},
        help='per learner, e.g. \'{"april": {"C": 100}, "ppl": {"C": 100}}\'',
    )
    p.add_argument(
        "--occupancy-bins",
        type=int,
        nargs=2,
        default=None,
        metavar=("NX", "NY"),
        help="grid of the occupancy descriptor (default: the harness's 8 x 6)",
    )
    p.add_argument(
        "--occupancy-smooth",
        type=float,
        default=0.0,
        help="Gaussian blur of the occupancy histogram [cells] (default 0: none)",
    )
    p.add_argument(
        "--queries-learners",
        nargs="+",
        default=list(d.queries_learners),
        help="learners with the --queries budget, replacing the default april ppl (the others "
        "get --baseline-queries)",
    )
    p.add_argument(
        "--plugin",
        action="append",
        default=[],
        metavar="MODULE",
        help="import MODULE first (it may register learners and scenarios; repeatable)",
    )
    a = p.parse_args()
    if a.pool:
        pool(a.pool)
        raise SystemExit(0)
    run_args = Args(
        scenarios=tuple(a.scenarios),
        learners=tuple(a.learners),
        teachers=tuple(a.teachers),
        seeds=a.seeds,
        first_seed=a.first_seed,
        queries=a.queries,
        baseline_queries=a.baseline_queries,
        jobs=a.jobs,
        stop_at_goal=a.stop_at_goal,
        out=a.out,
        resume=a.resume,
        descriptor=a.descriptor,
        codebook_size=a.codebook_size,
        scenario_overrides=a.scenario_overrides,
        learner_params=a.learner_params,
        occupancy_bins=None if a.occupancy_bins is None else tuple(a.occupancy_bins),
        occupancy_smooth=a.occupancy_smooth,
        plugins=tuple(a.plugin),
        queries_learners=tuple(a.queries_learners),
    )
    try:
        check_args(run_args)
    except ValueError as exc:
        p.error(str(exc))
    main(run_args)
    raise SystemExit(0)
