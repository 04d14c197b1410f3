from __future__ import annotations

import statistics

import pytest

from swarm.nodes.run import RunConfig
from tools import bench_processes as tool


@pytest.mark.timeout(180)
def test_bench_runs_both_arms_alternated_to_the_end_and_reports_their_ratio():
    config = RunConfig(
        scenario="arena",
        robots=2,
        teachers=["oracle"],
        learner_params={"popsize": 4, "generations": 1},
        scenario_overrides={"horizon": 30},
        queries=2,
        deadline_s=5.0,
    )
    res = tool.bench_processes(config, processes=2, rounds=2)
    assert res["all_done"]
    assert len(res["wall_s_one_process"]) == len(res["wall_s_processes"]) == 2
    assert res["median_s_one_process"] == statistics.median(res["wall_s_one_process"])
    assert res["ratio_one_over_processes"] == pytest.approx(
        res["median_s_one_process"] / res["median_s_processes"]
    )


def test_the_default_swarm_is_make_runs():
    from pathlib import Path

    make = " ".join(
        (Path(__file__).parents[2] / "Makefile").read_text().replace("\\\n", " ").split()
    )
    assert "RUN_ARGS ?= maze --robots 4 --teachers expert,competent,novice" in make
    assert "--descriptor occupancy --occupancy-smooth 2 --set horizon=600" in make
    assert "--learner-params C=100,sigma0=0.3" in make
    c = tool.make_run_config()
    assert (c.scenario, c.robots, c.descriptor, c.occupancy_smooth) == ("maze", 4, "occupancy", 2.0)
    assert c.scenario_overrides == {"horizon": 600} and c.learner_params == {
        "C": 100,
        "sigma0": 0.3,
    }
    assert c.teachers == ["expert", "competent", "novice"]


def test_a_comparison_that_cannot_be_made_is_refused_before_any_run():
    config = tool.make_run_config(robots=2)
    with pytest.raises(ValueError, match="processes must be an integer >= 2 .* got 1"):
        tool.bench_processes(config, processes=1)
    with pytest.raises(ValueError, match="at most the run's 2 robots"):
        tool.bench_processes(config, processes=3)
