"""Two arms of the gossip benchmark (`tools/bench_protocol.py gossip`) compared seed by seed.

Each arm is one or more of the bench's JSON outputs (e.g. seeds 0-4 from one run and 5-19 from
another), read from ``--arm`` ``with_gossip`` or ``without_gossip``. The robots of one swarm
share their gossip, so the seed, not the robot, is the independent unit: for each seed both arms
ran, the mean of its robots' queries to the goal (a robot never at the goal counts as the budget
+ 1, as the bench records it). Prints, per arm, the median and mean of those per-seed means, the
robots never at the goal and the answers per teacher; then how many seeds the second arm did
better and worse on, with the Wilcoxon signed-rank p (exact: every sign pattern of the ranked
differences, ties given mid-ranks, up to :data:`MAX_EXACT` differences; scipy's approximation
beyond) and the two-sided sign-test p.

    python tools/compare_gossip.py BASE.json [BASE2.json ...] --against OTHER.json [...]
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import binomtest, rankdata, wilcoxon

__all__ = ["MAX_EXACT", "compare", "load_arm", "main", "signed_rank_p"]

ARMS = ("with_gossip", "without_gossip")
MAX_EXACT = 22
"""Most nonzero differences whose 2^n sign patterns `signed_rank_p` enumerates."""


def signed_rank_p(diffs: list[float]) -> float:
    """Two-sided p of the Wilcoxon signed-rank test of the nonzero ``diffs``: the share of the
    ``2^n`` sign patterns of their mid-ranked absolute values whose ``W+`` lies at least as far
    from ``n(n + 1)/4`` as the observed one (exact with ties; scipy's normal approximation
    above :data:`MAX_EXACT`)."""
    d = np.asarray([x for x in diffs if x != 0], dtype=float)
    n = d.size
    if n == 0:
        return 1.0
    if n > MAX_EXACT:
        return float(wilcoxon(d).pvalue)
    ranks = rankdata(np.abs(d))  # mid-ranks for ties
    w = float(ranks[d > 0].sum())
    mu = n * (n + 1) / 4
    signs = (np.arange(2**n)[:, None] >> np.arange(n)[None, :]) & 1  # every sign pattern
    stats = signs @ ranks
    return float(np.mean(np.abs(stats - mu) >= abs(w - mu) - 1e-9))


def load_arm(paths: list[str | Path], arm: str = "with_gossip") -> dict[str, Any]:
    """Per-seed mean queries to goal, robots never out and answers per teacher of ``arm`` in
    the bench outputs ``paths``.

    Raises:
        ValueError: a file that is not a gossip bench output, without ``arm``, of another
            budget or robot count than the first, or a seed in two files.
    """
    if arm not in ARMS:
        raise ValueError(f"arm must be one of {ARMS}, got {arm!r}")
    per_seed: dict[int, float] = {}
    never: dict[int, int] = {}
    answers: dict[int, dict[str, int]] = {}
    shape: tuple[Any, ...] | None = None
    for p in map(Path, paths):
        try:
            d = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"{p}: expected a gossip bench output (JSON), got: {err}") from None
        try:
            if d["measurement"] != "gossip":
                raise KeyError("measurement")
            n, budget, seeds = int(d["robots"]), int(d["queries"]), list(d["seeds"])
            q, per_teacher = d[arm]["queries_to_goal"], d[arm]["answers_per_teacher_per_seed"]
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(
                f"{p}: expected a gossip bench output with {arm!r}, lacking {err}"
            ) from None
        if len(q) != n * len(seeds) or len(per_teacher) != len(seeds):
            raise ValueError(
                f"{p}: expected {n} robots x {len(seeds)} seeds = {n * len(seeds)} queries to "
                f"goal and {len(seeds)} per-seed answer counts, got {len(q)} and {len(per_teacher)}"
            )
        if shape is not None and (n, budget) != shape:
            raise ValueError(
                f"{p}: {n} robots x {budget} queries, the other files {shape[0]} x {shape[1]}"
            )
        shape = (n, budget)
        for i, seed in enumerate(seeds):
            if seed in per_seed:
                raise ValueError(f"seed {seed} is in two files ({p} among them)")
            runs = q[i * n : (i + 1) * n]
            per_seed[seed] = statistics.fmean(runs)
            never[seed] = sum(v > budget for v in runs)  # never out: recorded as budget + 1
            answers[seed] = dict(per_teacher[i])
    assert shape is not None  # argparse gives at least one path
    return {
        "per_seed": per_seed,
        "never": never,
        "answers": answers,
        "robots": shape[0],
        "queries": shape[1],
    }


def compare(base: dict[str, Any], other: dict[str, Any]) -> dict[str, Any]:
    """``other`` against ``base`` on the seeds both ran (lower queries to goal: better); the
    robots never out and the answers per teacher are those of these seeds.

    Raises:
        ValueError: fewer than 2 shared seeds, or arms of other robot counts or budgets (their
            "never out" values differ).
    """
    if (base["robots"], base["queries"]) != (other["robots"], other["queries"]):
        raise ValueError(
            f"the arms must have the same robots and budget, got {base['robots']} x "
            f"{base['queries']} and {other['robots']} x {other['queries']}"
        )
    seeds = sorted(set(base["per_seed"]) & set(other["per_seed"]))
    if len(seeds) < 2:
        raise ValueError(f"the arms share {len(seeds)} seeds; a comparison needs >= 2")
    a = [base["per_seed"][s] for s in seeds]
    b = [other["per_seed"][s] for s in seeds]
    better = sum(y < x for x, y in zip(a, b, strict=True))
    worse = sum(y > x for x, y in zip(a, b, strict=True))
    diffs = [y - x for x, y in zip(a, b, strict=True) if y != x]

    def pooled(arm: dict[str, Any]) -> dict[str, int]:
        total: Counter[str] = Counter()
        for s in seeds:
            total.update(arm["answers"][s])
        return dict(sorted(total.items()))

    return {
        "seeds": seeds,
        "median_base": statistics.median(a),
        "mean_base": statistics.fmean(a),
        "median_other": statistics.median(b),
        "mean_other": statistics.fmean(b),
        "better": better,
        "worse": worse,
        "equal": len(seeds) - better - worse,
        "wilcoxon_p": signed_rank_p(diffs),
        "sign_p": float(binomtest(better, better + worse).pvalue) if better + worse else 1.0,
        "never_base": sum(base["never"][s] for s in seeds),
        "never_other": sum(other["never"][s] for s in seeds),
        "answers_base": pooled(base),
        "answers_other": pooled(other),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("base", nargs="+", help="the first arm's bench outputs")
    p.add_argument("--against", nargs="+", required=True, help="the second arm's outputs")
    p.add_argument("--arm", choices=ARMS, default="with_gossip", help="which arm of each file")
    p.add_argument("--json", action="store_true", help="one JSON object")
    a = p.parse_args(argv)
    base, other = load_arm(a.base, a.arm), load_arm(a.against, a.arm)
    res = compare(base, other)
    if a.json:
        print(json.dumps(res))
        return res
    n = len(res["seeds"])
    for name, key in (("base", "base"), ("other", "other")):
        print(
            f"{name}: per-seed mean queries to goal median {res['median_' + key]:.2f} (mean "
            f"{res['mean_' + key]:.2f}), robots never out {res['never_' + key]}, answers "
            + ", ".join(f"{t} {k}" for t, k in res["answers_" + key].items())
        )
    print(
        f"other against base on {n} seeds: better {res['better']}, worse {res['worse']}, equal "
        f"{res['equal']}; Wilcoxon p = {res['wilcoxon_p']:.2g}, sign test p = {res['sign_p']:.2g}"
    )
    return res


if __name__ == "__main__":
    main()
