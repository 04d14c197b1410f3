"""Two arms of the gossip benchmark (`tools/bench_protocol.py gossip`) compared seed by seed.

Each arm is one or more of the bench's JSON outputs (e.g. seeds 0-4 from one run and 5-19 from
another), read from ``--arm`` ``with_gossip`` or ``without_gossip``. The robots of one swarm
share their gossip, so the seed, not the robot, is the independent unit: for each seed both arms
ran, the mean of its robots' queries to the goal (a robot never at the goal counts as the budget
+ 1, as the bench records it). Prints, per arm, the median and mean of those per-seed means, the
robots never at the goal and the answers per teacher; then how many seeds the second arm did
better and worse on, with the exact Wilcoxon signed-rank p and the two-sided sign-test p.

    python tools/compare_gossip.py BASE.json [BASE2.json ...] --against OTHER.json [...]
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import Counter
from pathlib import Path
from typing import Any

from scipy.stats import binomtest, wilcoxon

__all__ = ["compare", "load_arm", "main"]

ARMS = ("with_gossip", "without_gossip")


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
    never, answers = 0, Counter[str]()
    shape: tuple[Any, ...] | None = None
    for p in map(Path, paths):
        try:
            d = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"{p}: expected a gossip bench output (JSON), got: {err}") from None
        if not isinstance(d, dict) or d.get("measurement") != "gossip" or arm not in d:
            raise ValueError(f"{p}: expected a gossip bench output with {arm!r}")
        here = (d["robots"], d["queries"])
        if shape is not None and here != shape:
            raise ValueError(
                f"{p}: {here[0]} robots x {here[1]} queries, the other files {shape[0]} x {shape[1]}"
            )
        shape = here
        q, n = d[arm]["queries_to_goal"], d["robots"]
        for i, seed in enumerate(d["seeds"]):
            if seed in per_seed:
                raise ValueError(f"seed {seed} is in two files ({p} among them)")
            per_seed[seed] = statistics.fmean(q[i * n : (i + 1) * n])
        never += int(d[arm]["robots_never_reaching_goal"])
        answers.update(d[arm]["answers_per_teacher"])
    return {"per_seed": per_seed, "never": never, "answers": dict(sorted(answers.items()))}


def compare(base: dict[str, Any], other: dict[str, Any]) -> dict[str, Any]:
    """``other`` against ``base`` on the seeds both ran (lower queries to goal: better)."""
    seeds = sorted(set(base["per_seed"]) & set(other["per_seed"]))
    if len(seeds) < 2:
        raise ValueError(f"the arms share {len(seeds)} seeds; a comparison needs >= 2")
    a = [base["per_seed"][s] for s in seeds]
    b = [other["per_seed"][s] for s in seeds]
    better = sum(y < x for x, y in zip(a, b, strict=True))
    worse = sum(y > x for x, y in zip(a, b, strict=True))
    diffs = [y - x for x, y in zip(a, b, strict=True) if y != x]
    return {
        "seeds": seeds,
        "median_base": statistics.median(a),
        "mean_base": statistics.fmean(a),
        "median_other": statistics.median(b),
        "mean_other": statistics.fmean(b),
        "better": better,
        "worse": worse,
        "equal": len(seeds) - better - worse,
        "wilcoxon_p": float(wilcoxon(diffs).pvalue) if diffs else 1.0,
        "sign_p": float(binomtest(better, better + worse).pvalue) if better + worse else 1.0,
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
    res["never_base"], res["never_other"] = base["never"], other["never"]
    res["answers_base"], res["answers_other"] = base["answers"], other["answers"]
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
