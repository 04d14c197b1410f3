"""BIO-IRL's infoGap: the greedy-angle approximation against the ideal volume gap (seed 2).

On the tasks of ``tools/reproduce_bio_irl.py`` (its grids, seeds and teachers: ``--seeds`` random
6 x 6 feature grids from ``--seed0``, SCOT's first ``N`` demonstrations and ``N`` random optimal
ones, ``N`` in ``--demos``), for each demonstration set ``D`` and each candidate reward ``w`` of a
pool, compute

- the greedy-angle infoGap (:func:`swarm.safety.bio_irl.matching_gap` of the two facet sets, what
  :meth:`swarm.safety.bio_irl.TeachingModel.info_gap` returns), radians;
- the volume gap (:func:`swarm.safety.bio_volume.cone_volumes`, ``1 - vol(A ∩ B) / vol(A ∪ B)``
  of the demonstrations' and the teaching set's BEC cones under ``pi_w``), with its standard error.

The pool of ``w`` per ``D``: ``w*``, ``--prior`` draws from the L1 prior and the distinct policies
(up to ``--posterior``) of an i.i.d. BIRL chain on ``D`` (where BIO-IRL's chain spends its time).
Both gaps depend on ``w`` only through ``pi_w``, so the pool is deduplicated by policy.

Reported: Spearman's rank correlation (all pairs, per pool and within each ``D``), how often the
two gaps order two candidates ``w1``, ``w2`` of the same ``D`` the same way (the likelihood
``P_info ∝ exp(-lambda infoGap)`` only compares rewards for a fixed ``D``), the volumes (a plain
Monte Carlo draw's hit rate in a cone is its volume) and the importance sampler's standard error
against plain Monte Carlo's. With ``--bio-tasks T``: BIO-IRL with the volume gap
(:class:`swarm.safety.bio_volume.VolumeTeachingModel`, ``lambda = --lam-volume``) against BIO-IRL
with the greedy gap (``lambda = --lam``), same chains seeds as ``tools/reproduce_bio_irl.py``, on
the first ``T`` tasks: EVD and % incorrect actions of the MAP and posterior-mean policies, wins /
losses and the one-sided sign test.

    nice -n 15 python tools/compare_info_gap.py
    nice -n 15 python tools/compare_info_gap.py --bio-tasks 10
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from scenarios.mdps.feature_grid import FeatureGrid, FeatureGridConfig, sample_l1_sphere
from swarm.cli_args import nonnegative_float, nonnegative_int, positive_float, positive_int, seed
from swarm.safety.bio_irl import BIOIRL, TeachingModel, matching_gap
from swarm.safety.bio_volume import KINDS, MEASURES, VolumeTeachingModel, cone_volumes
from swarm.safety.birl import PolicyWalkBIRL, demo_pairs
from teachers.machine_teaching import scot

try:  # run as ``python tools/compare_info_gap.py`` the sibling is top-level; under pytest not
    from tools.reproduce_bio_irl import TEACHERS, policy_metrics, sign_test_p, teacher_demos
except ModuleNotFoundError:  # pragma: no cover - depends on how the script is started
    from reproduce_bio_irl import TEACHERS, policy_metrics, sign_test_p, teacher_demos  # type: ignore

SOURCES = ("star", "prior", "posterior")
METRICS = ("evd_map", "wrong_map", "evd_mean", "wrong_mean")
LARGE = 0.1
"""A gap difference that changes the likelihood by a factor of at least exp(0.2) at lambda 2."""


@dataclass(frozen=True)
class Args:
    """Command-line arguments (each field's docstring is its --help)."""

    seeds: int = 40
    """Random tasks (grid seeds seed0 .. seed0 + seeds - 1)."""
    seed0: int = 100
    """First task seed (100: the held-out tasks of docs/bio_irl.md)."""
    size: int = 6
    """Grid width and height."""
    features: int = 6
    """Number of colours k."""
    gamma: float = 0.9
    """Discount factor."""
    horizon: int = 3
    """Steps per demonstration (and per SCOT candidate)."""
    demos: tuple[int, ...] = (1, 2, 3)
    """Numbers N of demonstrations."""
    teachers: tuple[str, ...] = TEACHERS
    """Teachers: scot and/or random."""
    prior: int = 8
    """Candidate rewards per demonstration set drawn from the L1 prior."""
    posterior: int = 12
    """Distinct policies per demonstration set from an i.i.d. BIRL chain (at most)."""
    n_volume: int = 4000
    """Directions per volume estimate."""
    kind: str = "jaccard"
    """Volume gap: jaccard (1 - I / U) or dice (1 - 2 I / (A + B))."""
    measure: str = "sphere"
    """Measure of directions: sphere (uniform) or l1 (BIRL's prior)."""
    plain_check: int = 150
    """Sampled (D, w) pairs on which plain Monte Carlo is also run (same n), for its error."""
    c: float = 50.0
    """Demonstrator confidence of the likelihoods."""
    samples: int = 200
    """Posterior samples kept per chain."""
    burn: int = 100
    """Chain steps discarded."""
    thin: int = 2
    """Keep every thin-th step."""
    step: float = 0.3
    """Proposal step (lifted space)."""
    bio_tasks: int = 0
    """Tasks (the first ones) on which BIO-IRL runs with both gaps (0: none)."""
    lam: float = 2.0
    """lambda of BIO-IRL with the greedy gap (docs/bio_irl.md's)."""
    lam_volume: float = 2.0
    """lambda of BIO-IRL with the volume gap."""
    n_volume_chain: int = 2000
    """Directions per volume estimate inside a BIO-IRL chain."""
    out: str = "runs/compare_info_gap"
    """Directory for results.json and table.md."""
    json: bool = False
    """Print the report as JSON instead of tables."""


@dataclass(frozen=True)
class GapRecord:
    """Both gaps for one demonstration set and one candidate policy."""

    task: int
    teacher: str
    n: int
    source: str
    consistent: bool
    greedy: float
    volume: float
    se: float
    exact: bool
    demo: float
    teach: float
    inter: float
    union: float
    ess: float
    n_demo_facets: int
    n_teach_facets: int


@dataclass(frozen=True)
class BioRecord:
    """BIO-IRL with one gap on one task's demonstrations."""

    task: int
    teacher: str
    n: int
    gap: str
    evd_map: float
    wrong_map: float
    evd_mean: float
    wrong_mean: float
    seconds: float
    n_policies: int


@dataclass
class Report:
    gaps: list[GapRecord] = field(default_factory=list)
    bio: list[BioRecord] = field(default_factory=list)
    plain_ratio: list[float] = field(default_factory=list)
    summary: dict = field(default_factory=dict)


def candidate_policies(
    g: FeatureGrid, demos: list, args: Args, task: int, n: int, ti: int
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``(source, w, pi_w)`` for ``w*``, prior draws and a BIRL chain's distinct policies,
    deduplicated by policy (the first source that gives a policy keeps it)."""
    out: list[tuple[str, np.ndarray, np.ndarray]] = [("star", g.weights, g.policy_iteration()[2])]
    rng = np.random.default_rng([task, 4, n, ti])
    for w in sample_l1_sphere(g.n_features, rng, args.prior):
        out.append(("prior", w, g.policy_iteration(w)[2]))
    pairs = demo_pairs(np.concatenate([s for s, _ in demos]), np.concatenate([a for _, a in demos]))
    birl = PolicyWalkBIRL(args.c, args.samples, args.step, args.burn, args.thin).fit(
        g, pairs, np.random.default_rng([task, 3, n, ti])
    )
    first: dict[bytes, int] = {}
    for i, pol in enumerate(birl.policies_):
        first.setdefault(pol.tobytes(), i)
    idx = sorted(first.values())
    if len(idx) > args.posterior:
        idx = [idx[j] for j in np.linspace(0, len(idx) - 1, args.posterior).round().astype(int)]
    out += [("posterior", birl.samples_[i], birl.policies_[i]) for i in idx]
    seen: set[bytes] = set()
    unique = []
    for src, w, pol in out:
        if pol.tobytes() not in seen:
            seen.add(pol.tobytes())
            unique.append((src, w, pol))
    return unique


def consistent_with(g: FeatureGrid, w: np.ndarray, demos: list) -> bool:
    """Whether every shown action is optimal under ``w`` (to round-off)."""
    v, q, _ = g.policy_iteration(w)
    s = np.concatenate([st for st, _ in demos])
    a = np.concatenate([ac for _, ac in demos])
    return bool(np.all(q[s, a] >= v[s] - 1e-9 * max(1.0, float(np.abs(v).max()))))


def run(args: Args) -> Report:
    check_args(args)
    report = Report()
    n_s = args.size * args.size
    cfg = FeatureGridConfig(args.size, args.size, args.features, n_s, 1.0, args.gamma)
    plain_left = args.plain_check
    for task in range(args.seed0, args.seed0 + args.seeds):
        g = FeatureGrid.random(cfg, np.random.default_rng(task))
        taught = scot(g, args.horizon)
        tm = TeachingModel(g, args.horizon)
        for ti, teacher in enumerate(args.teachers):
            for n in args.demos:
                demos = teacher_demos(g, teacher, n, args.horizon, task, taught)
                if demos is None:
                    continue
                for j, (src, w, pol) in enumerate(candidate_policies(g, demos, args, task, n, ti)):
                    a = tm.demo_normals(pol, demos)
                    b = tm.teaching_normals(pol, n)
                    rng = np.random.default_rng([task, 5, n, ti, j])
                    vol = cone_volumes(
                        a, b, n_samples=args.n_volume, rng=rng, kind=args.kind, measure=args.measure
                    )
                    report.gaps.append(
                        GapRecord(
                            task,
                            teacher,
                            n,
                            src,
                            consistent_with(g, w, demos),
                            matching_gap(a, b),
                            vol.gap,
                            vol.se,
                            vol.method == "exact",
                            vol.demo,
                            vol.teach,
                            vol.inter,
                            vol.union,
                            vol.ess,
                            int(a.shape[0]),
                            int(b.shape[0]),
                        )
                    )
                    if vol.method != "exact" and plain_left > 0:
                        plain = cone_volumes(
                            a,
                            b,
                            n_samples=args.n_volume,
                            rng=np.random.default_rng([task, 6, n, ti, j]),
                            kind=args.kind,
                            measure=args.measure,
                            method="plain",
                        )
                        if plain.se > 0 and vol.se > 0:
                            report.plain_ratio.append(plain.se / vol.se)
                        plain_left -= 1
        if task - args.seed0 < args.bio_tasks:
            report.bio += bio_runs(g, taught, task, args)
    report.summary = summarize(report, args)
    return report


def bio_runs(g: FeatureGrid, taught, task: int, args: Args) -> list[BioRecord]:
    """BIO-IRL with the greedy gap and with the volume gap, same chain seeds as
    ``tools/reproduce_bio_irl.py`` (so the greedy records are that tool's BIO records)."""
    out: list[BioRecord] = []
    greedy = TeachingModel(g, args.horizon)
    volume = VolumeTeachingModel(
        g,
        args.horizon,
        n_samples=args.n_volume_chain,
        seed=task,
        kind=args.kind,
        measure=args.measure,
    )
    for ti, teacher in enumerate(args.teachers):
        for n in args.demos:
            demos = teacher_demos(g, teacher, n, args.horizon, task, taught)
            if demos is None:
                continue
            for name, model, lam in (
                ("greedy", greedy, args.lam),
                ("volume", volume, args.lam_volume),
            ):
                rng = np.random.default_rng([task, 2, n, ti])
                t0 = time.perf_counter()
                bio = BIOIRL(
                    lam, args.c, args.horizon, None, args.samples, args.step, args.burn, args.thin
                ).fit(g, demos, rng, teaching=model)
                seconds = time.perf_counter() - t0
                evd_map, wrong_map = policy_metrics(g, bio.map_weights_)
                evd_mean, wrong_mean = policy_metrics(g, bio.samples_.mean(axis=0))
                out.append(
                    BioRecord(
                        task,
                        teacher,
                        n,
                        name,
                        evd_map,
                        wrong_map,
                        evd_mean,
                        wrong_mean,
                        seconds,
                        bio.n_policies_,
                    )
                )
    return out


def pair_agreement(recs: list[GapRecord]) -> dict[str, int]:
    """Over the pairs of candidate policies of each demonstration set: same order, opposite
    order, the volume gap's difference within 2 combined standard errors (unresolved), exactly
    tied by the volume gap (both exact and equal: no overlap for both, or both 0) while the greedy
    gap orders them, and tied by the greedy gap; ``*_large``: the same and opposite pairs whose
    two differences are both at least :data:`LARGE`."""
    counts = {
        "same": 0,
        "opposite": 0,
        "unresolved": 0,
        "volume_tie": 0,
        "greedy_tie": 0,
        "same_large": 0,
        "opposite_large": 0,
    }
    by: dict[tuple, list[GapRecord]] = {}
    for r in recs:
        by.setdefault((r.task, r.teacher, r.n), []).append(r)
    for group in by.values():
        for i in range(len(group)):
            for j in range(i + 1, len(group)):
                x, y = group[i], group[j]
                dg, dv = x.greedy - y.greedy, x.volume - y.volume
                if abs(dg) <= 1e-12:
                    counts["greedy_tie"] += 1
                elif dv == 0.0 and x.exact and y.exact:
                    counts["volume_tie"] += 1
                elif abs(dv) <= 2 * math.hypot(x.se, y.se):
                    counts["unresolved"] += 1
                else:
                    same = "same" if (dg > 0) == (dv > 0) else "opposite"
                    counts[same] += 1
                    if min(abs(dg), abs(dv)) >= LARGE:
                        counts[same + "_large"] += 1
    return counts


def _spearman(x: list[float], y: list[float]) -> float:
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return math.nan
    return float(spearmanr(x, y).statistic)


def _within(recs: list[GapRecord]) -> tuple[float, int]:
    """Mean Spearman correlation within demonstration sets (where defined), and their number."""
    by: dict[tuple, list[GapRecord]] = {}
    for r in recs:
        by.setdefault((r.task, r.teacher, r.n), []).append(r)
    rhos = [_spearman([r.greedy for r in g], [r.volume for r in g]) for g in by.values()]
    rhos = [x for x in rhos if not math.isnan(x)]
    return (float(np.mean(rhos)) if rhos else math.nan), len(rhos)


def summarize(report: Report, args: Args) -> dict:
    recs = report.gaps
    s: dict = {"pairs": len(recs)}
    groups = {
        "all": recs,
        **{src: [r for r in recs if r.source == src] for src in SOURCES},
        "consistent": [r for r in recs if r.consistent],
        "inconsistent": [r for r in recs if not r.consistent],
        **{t: [r for r in recs if r.teacher == t] for t in args.teachers},
    }
    rows = {}
    for name, g in groups.items():
        if not g:
            continue
        within, n_sets = _within(g)
        agree = pair_agreement(g)
        resolved = agree["same"] + agree["opposite"]
        large = agree["same_large"] + agree["opposite_large"]
        rows[name] = {
            "pairs": len(g),
            "spearman": _spearman([r.greedy for r in g], [r.volume for r in g]),
            "spearman_within_mean": within,
            "sets_with_within": n_sets,
            "agreement": agree["same"] / resolved if resolved else math.nan,
            "agreement_large": agree["same_large"] / large if large else math.nan,
            **agree,
            "volume_exact_1": sum(r.exact and r.volume == 1.0 for r in g),
            "volume_exact_0": sum(r.exact and r.volume == 0.0 for r in g),
            "greedy_mean": float(np.mean([r.greedy for r in g])),
            "volume_mean": float(np.mean([r.volume for r in g])),
        }
    s["rows"] = rows
    sampled = [r for r in recs if not r.exact]
    if sampled:
        for name in ("demo", "teach", "inter", "union"):
            vals = np.array([getattr(r, name) for r in sampled])
            s[f"{name}_quantiles"] = [
                float(v) for v in np.quantile(vals, [0.1, 0.25, 0.5, 0.75, 0.9])
            ]
        inter = np.array([r.inter for r in sampled])
        s["share_inter_below_1e-3"] = float(np.mean(inter < 1e-3))
        s["se_quantiles"] = [
            float(v) for v in np.quantile([r.se for r in sampled], [0.5, 0.9, 1.0])
        ]
        s["ess_over_n_median"] = float(np.median([r.ess / args.n_volume for r in sampled]))
        s["sampled"] = len(sampled)
    if report.plain_ratio:
        s["plain_over_is_se_median"] = float(np.median(report.plain_ratio))
        s["plain_over_is_se_quartiles"] = [
            float(v) for v in np.quantile(report.plain_ratio, [0.25, 0.75])
        ]
    if report.bio:
        s["bio"] = bio_summary(report.bio, args)
    return s


def bio_summary(records: list[BioRecord], args: Args) -> list[dict]:
    rows = []
    for teacher in args.teachers:
        for n in args.demos:
            gr = sorted(
                (r for r in records if (r.teacher, r.n, r.gap) == (teacher, n, "greedy")),
                key=lambda r: r.task,
            )
            vo = sorted(
                (r for r in records if (r.teacher, r.n, r.gap) == (teacher, n, "volume")),
                key=lambda r: r.task,
            )
            if not gr:
                continue
            row: dict = {"teacher": teacher, "n": n, "tasks": len(gr)}
            for metric in METRICS:
                a = np.array([getattr(r, metric) for r in gr])
                b = np.array([getattr(r, metric) for r in vo])
                lower, higher = int(np.sum(b < a - 1e-12)), int(np.sum(b > a + 1e-12))
                row[metric] = {
                    "greedy_median": float(np.median(a)),
                    "volume_median": float(np.median(b)),
                    "volume_lower": lower,
                    "volume_higher": higher,
                    "p_lower": sign_test_p(lower, higher),
                    "p_higher": sign_test_p(higher, lower),
                }
            row["seconds_greedy"] = float(np.mean([r.seconds for r in gr]))
            row["seconds_volume"] = float(np.mean([r.seconds for r in vo]))
            rows.append(row)
    return rows


def table(report: Report, args: Args) -> str:
    s = report.summary
    lines = [
        f"Greedy-angle infoGap against the volume gap ({args.kind}, {args.measure}), "
        f"{s['pairs']} (D, pi_w) pairs",
        "",
        "| pairs of | n | Spearman | within-D Spearman (sets) | same / opposite order | "
        "agreement | agreement, both differences >= 0.1 (pairs) | unresolved | volume tie | "
        "greedy tie | volume = 1 exact | volume = 0 exact | mean greedy | mean volume |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in s["rows"].items():
        lines.append(
            f"| {name} | {r['pairs']} | {r['spearman']:.3f} | {r['spearman_within_mean']:.3f} "
            f"({r['sets_with_within']}) | {r['same']} / {r['opposite']} | {r['agreement']:.3f} | "
            f"{r['agreement_large']:.3f} ({r['same_large'] + r['opposite_large']}) | "
            f"{r['unresolved']} | {r['volume_tie']} | {r['greedy_tie']} | {r['volume_exact_1']} | "
            f"{r['volume_exact_0']} | {r['greedy_mean']:.3f} | {r['volume_mean']:.3f} |"
        )
    lines.append("")
    if "sampled" in s:
        q = lambda name: ", ".join(f"{v:.2g}" for v in s[f"{name}_quantiles"])  # noqa: E731
        lines += [
            f"Sampled estimates: {s['sampled']} of {s['pairs']} (the others exact: equal cones, "
            "or an intersection without interior)",
            f"Volumes = plain-MC hit rates, quantiles 10/25/50/75/90 %: demo cone {q('demo')}; "
            f"teaching cone {q('teach')}; intersection {q('inter')}; union {q('union')}; "
            f"intersection < 1e-3 in {100 * s['share_inter_below_1e-3']:.0f} %",
            f"Volume gap SE at n = {args.n_volume}: median {s['se_quantiles'][0]:.4f}, 90 % "
            f"{s['se_quantiles'][1]:.4f}, max {s['se_quantiles'][2]:.4f}; ESS / n median "
            f"{s['ess_over_n_median']:.3f}",
        ]
    if "plain_over_is_se_median" in s:
        lo, hi = s["plain_over_is_se_quartiles"]
        lines.append(
            f"Plain MC SE / importance-sampling SE at the same n ({len(report.plain_ratio)} pairs):"
            f" median {s['plain_over_is_se_median']:.2f} [{lo:.2f}, {hi:.2f}]"
        )
    if "bio" in s:
        lines += [
            "",
            f"BIO-IRL, volume gap (lambda {args.lam_volume}) against greedy gap (lambda "
            f"{args.lam}): medians, and tasks where the volume gap's value is lower / higher "
            "(p: one-sided sign test for lower, and for higher)",
            "",
            "| teacher | N | tasks | metric | greedy | volume | lower / higher | p lower | "
            "p higher |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for row in s["bio"]:
            for metric in METRICS:
                m = row[metric]
                lines.append(
                    f"| {row['teacher']} | {row['n']} | {row['tasks']} | {metric} | "
                    f"{m['greedy_median']:.4f} | {m['volume_median']:.4f} | {m['volume_lower']} "
                    f"/ {m['volume_higher']} | {m['p_lower']:.3f} | {m['p_higher']:.3f} |"
                )
        secs_g = np.mean([r["seconds_greedy"] for r in s["bio"]])
        secs_v = np.mean([r["seconds_volume"] for r in s["bio"]])
        lines.append(f"\nSeconds per chain: greedy {secs_g:.2f}, volume {secs_v:.2f}")
    if "total_seconds" in s:
        lines.append(f"Total {s['total_seconds']:.0f} s")
    return "\n".join(lines)


def main(args: Args) -> Report:
    """Run, write ``results.json`` and ``table.md`` under ``--out``, print, return the report."""
    t0 = time.perf_counter()
    report = run(args)
    report.summary["total_seconds"] = time.perf_counter() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data = {"args": asdict(args), **asdict(report)}
    (out / "results.json").write_text(json.dumps(data, indent=1))
    text = table(report, args)
    (out / "table.md").write_text(text + "\n")
    print(json.dumps(data["summary"]) if args.json else text)
    return report


def check_args(args: Args) -> None:
    """Refuse arguments that would fail after the work started.

    Raises:
        ValueError: an unknown teacher, kind or measure, no or too many demonstrations, or
            more BIO-IRL tasks than tasks.
    """
    bad = [t for t in args.teachers if t not in TEACHERS]
    if bad or not args.teachers:
        raise ValueError(f"--teachers must be some of {TEACHERS}, got {list(args.teachers)}")
    if args.kind not in KINDS:
        raise ValueError(f"--kind must be one of {KINDS}, got {args.kind!r}")
    if args.measure not in MEASURES:
        raise ValueError(f"--measure must be one of {MEASURES}, got {args.measure!r}")
    if not args.demos:
        raise ValueError("--demos needs at least one number of demonstrations, got none")
    too_many = [n for n in args.demos if n > args.size * args.size]
    if too_many:
        raise ValueError(
            f"--demos must be <= the number of states {args.size * args.size}, got {too_many}"
        )
    if args.bio_tasks > args.seeds:
        raise ValueError(f"--bio-tasks must be <= --seeds {args.seeds}, got {args.bio_tasks}")


def build_parser() -> argparse.ArgumentParser:
    """The command line (counts and seeds checked at parse time)."""
    d = Args()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=positive_int, default=d.seeds, help="random tasks")
    p.add_argument("--seed0", type=seed, default=d.seed0, help="first task seed")
    p.add_argument("--size", type=positive_int, default=d.size, help="grid width and height")
    p.add_argument("--features", type=positive_int, default=d.features, help="number of colours")
    p.add_argument("--gamma", type=nonnegative_float, default=d.gamma, help="discount factor")
    p.add_argument("--horizon", type=positive_int, default=d.horizon, help="demonstration steps")
    p.add_argument("--demos", type=positive_int, nargs="+", default=list(d.demos), help="N values")
    p.add_argument(
        "--teachers", nargs="+", default=list(d.teachers), help=f"some of {', '.join(TEACHERS)}"
    )
    p.add_argument("--prior", type=nonnegative_int, default=d.prior, help="prior draws per D")
    p.add_argument(
        "--posterior", type=nonnegative_int, default=d.posterior, help="BIRL policies per D"
    )
    p.add_argument(
        "--n-volume", type=positive_int, default=d.n_volume, help="directions per estimate"
    )
    p.add_argument("--kind", default=d.kind, help=f"one of {', '.join(KINDS)}")
    p.add_argument("--measure", default=d.measure, help=f"one of {', '.join(MEASURES)}")
    p.add_argument(
        "--plain-check", type=nonnegative_int, default=d.plain_check, help="plain-MC pairs"
    )
    p.add_argument("--c", type=positive_float, default=d.c, help="demonstrator confidence")
    p.add_argument("--samples", type=positive_int, default=d.samples, help="samples per chain")
    p.add_argument("--burn", type=nonnegative_int, default=d.burn, help="chain steps discarded")
    p.add_argument("--thin", type=positive_int, default=d.thin, help="keep every thin-th step")
    p.add_argument("--step", type=positive_float, default=d.step, help="proposal step")
    p.add_argument("--bio-tasks", type=nonnegative_int, default=d.bio_tasks, help="BIO-IRL tasks")
    p.add_argument("--lam", type=nonnegative_float, default=d.lam, help="greedy-gap lambda")
    p.add_argument(
        "--lam-volume", type=nonnegative_float, default=d.lam_volume, help="volume-gap lambda"
    )
    p.add_argument(
        "--n-volume-chain", type=positive_int, default=d.n_volume_chain, help="directions in chains"
    )
    p.add_argument("--out", default=d.out, help="output directory")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


def parse_args(argv: list[str] | None = None) -> Args:
    """Parse ``argv`` (default ``sys.argv[1:]``); bad arguments exit with status 2."""
    p = build_parser()
    a = p.parse_args(argv)
    args = Args(**{**vars(a), "demos": tuple(a.demos), "teachers": tuple(a.teachers)})
    if not args.gamma < 1.0:
        p.error(f"argument --gamma: expected a number in [0, 1), got {args.gamma}")
    if args.n_volume < 2 or args.n_volume_chain < 2:
        p.error("arguments --n-volume and --n-volume-chain: expected ints >= 2")
    try:
        check_args(args)
    except ValueError as e:
        p.error(str(e))
    return args


if __name__ == "__main__":
    main(parse_args())
