"""Wall time of a swarm run over Zenoh with its robots in one process against several.

`swarm run --processes K` (`swarm.nodes.run.run_swarm`) hosts the first of the run's robots in
its own process and each other run of robots in a ``swarm robots`` process, so their learners
(self-training: CMA-ES over rollouts, the run's hot work) use more cores. This bench runs the
same swarm (default: ``make run``'s maze variant, 4 APRIL robots, three simulated teachers)
with ``processes = 1`` and with ``--processes K``, alternated ``--rounds`` times so both see the
same machine load, each in a fresh run directory, and prints the wall time of each and the
ratio ``one process / K processes`` (> 1: the K-process run is faster). The runs' robots are
the same robots (`learner_stream`), but a swarm over Zenoh does not replay exactly (which
teacher answers, and when gossip arrives, depend on timing), so the two do not do identical
work: the median over rounds is what to read.

    python tools/bench_processes.py [--processes 2] [--rounds 3] [--queries 6] [--json]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from swarm.cli_args import positive_int  # noqa: E402
from swarm.cli_args import seed as seed_type  # noqa: E402
from swarm.nodes.run import RunConfig, check_processes, run_swarm  # noqa: E402

__all__ = ["bench_processes", "main"]


def make_run_config(robots: int = 4, queries: int = 6, seed: int = 0) -> RunConfig:
    """``make run``'s swarm (README) with ``queries`` answers per robot."""
    return RunConfig(
        scenario="maze",
        robots=robots,
        teachers=["expert", "competent", "novice"],
        queries=queries,
        seed=seed,
        descriptor="occupancy",
        occupancy_smooth=2.0,
        scenario_overrides={"horizon": 600},
        learner_params={"C": 100, "sigma0": 0.3},
    )


def bench_processes(
    config: RunConfig, processes: int = 2, rounds: int = 3, timeout_s: float = 600.0
) -> dict[str, Any]:
    """Alternated runs of ``config`` with 1 and ``processes`` robot processes (module doc).

    Raises:
        ValueError: ``processes`` below 2 (nothing to compare) or above the robots, before any
            run.
    """
    if isinstance(processes, bool) or not isinstance(processes, int) or processes < 2:
        raise ValueError(
            f"processes must be an integer >= 2 (1 is the baseline), got {processes!r}"
        )
    check_processes(processes, config)
    walls: dict[int, list[float]] = {1: [], processes: []}
    done: dict[int, list[bool]] = {1: [], processes: []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            # the first slot alternates, so neither arm always runs on a warmer machine
            order = (1, processes) if r % 2 == 0 else (processes, 1)
            for k in order:
                t0 = time.perf_counter()
                s = run_swarm(
                    config,
                    Path(tmp) / f"r{r}-p{k}",
                    progress=None,
                    processes=k,
                    timeout_s=timeout_s,
                )
                walls[k].append(time.perf_counter() - t0)
                done[k].append(s.done)
    one, many = statistics.median(walls[1]), statistics.median(walls[processes])
    return {
        "measurement": "processes",
        "robots": config.robots,
        "queries": config.queries,
        "processes": processes,
        "wall_s_one_process": walls[1],
        "wall_s_processes": walls[processes],
        "all_done": all(done[1]) and all(done[processes]),
        "median_s_one_process": one,
        "median_s_processes": many,
        "ratio_one_over_processes": one / many,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--processes", type=positive_int, default=2, help="robot processes K")
    p.add_argument("--rounds", type=positive_int, default=3, help="alternated rounds")
    p.add_argument("--robots", type=positive_int, default=4, help="robots")
    p.add_argument("--queries", type=positive_int, default=6, help="answers per robot")
    p.add_argument("--seed", type=seed_type, default=0, help="the run's seed")
    p.add_argument("--json", action="store_true", help="one JSON object")
    a = p.parse_args(argv)
    config = make_run_config(a.robots, a.queries, a.seed)
    res = bench_processes(config, a.processes, a.rounds)
    if a.json:
        print(json.dumps(res))
    else:
        print(
            f"{a.robots} robots x {a.queries} answers, maze variant: one process "
            f"{res['median_s_one_process']:.1f} s (runs {', '.join(f'{w:.1f}' for w in res['wall_s_one_process'])}), "
            f"{a.processes} processes {res['median_s_processes']:.1f} s (runs "
            f"{', '.join(f'{w:.1f}' for w in res['wall_s_processes'])}): ratio "
            f"{res['ratio_one_over_processes']:.2f}"
            + ("" if res["all_done"] else " (a run did not finish)")
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
