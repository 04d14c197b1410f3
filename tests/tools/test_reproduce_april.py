from __future__ import annotations

import json

from tools import reproduce_april as ra


def test_quartiles_by_hand():
    assert ra.quartiles([1, 2, 3, 4, 5]) == (2.0, 3.0, 4.0)


def _args(tmp_path, **kw) -> ra.Args:
    """A tiny maze reproduction: APRIL and random queries, the oracle, no stop at the goal."""
    base = dict(
        scenarios=("maze",),
        learners=("april", "random"),
        teachers=("oracle",),
        seeds=2,
        queries=2,
        baseline_queries=3,
        jobs=1,
        out=str(tmp_path),
        stop_at_goal=False,
    )
    return ra.Args(**{**base, **kw})


def test_reproduce_april_smoke_and_resume(tmp_path, capsys):
    args = _args(tmp_path)
    rows = ra.main(args)
    by = {r["learner"]: r for r in rows}
    assert by["april"]["budget"] == 2 and by["random"]["budget"] == 3
    assert all(r["seeds"] == 2 for r in rows)
    # unreached goals are censored at budget + 1
    for r in rows:
        if r["reached"] == 0:
            assert r["queries_to_goal_q1_med_q3"] == (r["budget"] + 1.0,) * 3
    runs = [json.loads(x) for x in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert len(runs) == 4
    assert (tmp_path / "maze_learning_curves.png").stat().st_size > 1000
    # resuming with everything done reruns nothing and gives the same table
    again = ra.main(ra.Args(**{**args.__dict__, "resume": True}))
    assert again == rows
    assert len((tmp_path / "runs.jsonl").read_text().splitlines()) == 4
    assert "queries to goal" in capsys.readouterr().out


def test_overrides_and_learner_params_reach_the_runs(tmp_path):
    import pytest

    args = _args(
        tmp_path,
        seeds=1,
        baseline_queries=2,
        scenario_overrides={"horizon": 40},
        learner_params={"april": {"C": 5.0, "popsize": 4, "generations": 1}},
    )
    ra.main(args)
    runs = {
        r["learner"]: r
        for r in (json.loads(x) for x in (tmp_path / "runs.jsonl").read_text().splitlines())
    }
    assert runs["april"]["learner_params"] == {"C": 5.0, "popsize": 4, "generations": 1}
    assert runs["random"]["learner_params"] == {}
    assert runs["april"]["scenario_overrides"] == {"horizon": 40}
    # 1 random pair + 1 self-training query of popsize 4 x 1 generation: 6 rollouts
    assert runs["april"]["rollouts"] == 6
    bad = ra.Args(
        **{**args.__dict__, "out": str(tmp_path / "b"), "learner_params": {"april": {"bogus": 1}}}
    )
    with pytest.raises(ValueError, match="bad hyperparameters"):
        ra.main(bad)
    bad = ra.Args(
        **{**args.__dict__, "out": str(tmp_path / "c"), "scenario_overrides": {"horizon": -1}}
    )
    with pytest.raises(ValueError, match="horizon"):
        ra.main(bad)


def test_first_seed_and_the_occupancy_options_reach_the_runs(tmp_path):
    args = _args(
        tmp_path,
        learners=("april",),
        seeds=2,
        first_seed=12,
        queries=1,
        descriptor="occupancy",
        occupancy_bins=(4, 3),
        occupancy_smooth=1.0,
        scenario_overrides={"horizon": 30},
        learner_params={"april": {"popsize": 4, "generations": 1}},
    )
    ra.main(args)
    runs = [json.loads(x) for x in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert sorted(r["seed"] for r in runs) == [12, 13]
    assert all(r["occupancy_bins"] == [4, 3] and r["occupancy_smooth"] == 1.0 for r in runs)


def test_summarize_pools_the_error_rate_over_every_answer():
    # two runs of one arm: 1 wrong of 4 and 6 wrong of 10. Per-run rates 0.25 and 0.6 (median
    # 0.425); pooled 7 / 14 = 0.5, the share of all the teacher's answers that were wrong
    def run(seed, errors, queries, reached):
        return {
            "scenario": "maze",
            "teacher": "delta=0.1",
            "learner": "april",
            "seed": seed,
            "queries": 40,
            "queries_to_goal": reached,
            "true_utility": [0.0, 1.0],
            "teacher_error_rate": errors / queries,
            "teacher_stats": {"errors": errors, "queries": queries},
            "rollout_seconds": 1.0,
            "seconds": 2.0,
        }

    (row,) = ra.summarize([run(0, 1, 4, 4), run(1, 6, 10, None)])
    assert row["teacher_error_rate_median"] == 0.425
    assert row["teacher_error_rate_pooled"] == 0.5
    assert row["reached"] == 1 and row["queries_to_goal_q1_med_q3"][1] == (4 + 41) / 2


def test_pool_summarizes_several_directories_as_one_table(tmp_path, capsys):
    import pytest

    one, two = tmp_path / "one", tmp_path / "two"
    ra.main(_args(one, seeds=1, first_seed=0, learners=("random",), baseline_queries=2))
    ra.main(_args(two, seeds=2, first_seed=1, learners=("random",), baseline_queries=2))
    (row,) = ra.pool([one, two])
    assert row["seeds"] == 3 and row["learner"] == "random"
    runs = [json.loads(x) for d in (one, two) for x in (d / "runs.jsonl").read_text().splitlines()]
    assert sorted(r["seed"] for r in runs) == [0, 1, 2]
    assert row == ra.summarize(runs)[0]
    assert "random" in capsys.readouterr().out
    with pytest.raises(ValueError, match="is in both"):
        ra.pool([one, one])
    with pytest.raises(ValueError, match="a reproduction's output directory"):
        ra.pool([tmp_path / "none"])
    # an arm run with another budget (it sets the censoring) is not the same arm
    three = tmp_path / "three"
    ra.main(_args(three, seeds=1, first_seed=5, learners=("random",), baseline_queries=3))
    with pytest.raises(ValueError, match=r"has runs of different settings: .*\"queries\": 2"):
        ra.pool([one, three])


def test_bootstrap_median_ratios_match_the_exact_bootstrap_distribution():
    """n = 3 seeds: all 27 resamples are equally likely; each ratio's frequency matches."""
    import itertools

    import numpy as np

    a = np.array([4.0, 10.0, 30.0])
    b = np.array([2.0, 8.0, 41.0])
    exact: dict[float, float] = {}
    for idx in itertools.product(range(3), repeat=3):
        i = list(idx)
        r = float(np.median(a[i]) / np.median(b[i]))
        exact[r] = exact.get(r, 0.0) + 1 / 27
    n = 40_000
    draws = ra.bootstrap_median_ratios(a, b, np.random.default_rng(1), n)
    values, counts = np.unique(draws, return_counts=True)
    assert set(np.round(values, 12)) <= set(np.round(list(exact), 12))
    for v, p in exact.items():
        freq = np.count_nonzero(np.isclose(draws, v)) / n
        assert abs(freq - p) <= 5 * np.sqrt(p * (1 - p) / n), (v, freq, p)


def test_median_ratio_ci_point_value_and_interval():
    import numpy as np
    import pytest

    rng = np.random.default_rng(0)
    # medians 10 and 4 by hand
    ratio, lo, hi = ra.median_ratio_ci([2, 10, 30, 9, 11], [4, 1, 4, 6, 3], rng)
    assert ratio == 2.5
    assert lo <= ratio <= hi
    # a constant ratio per seed: every resample has the same ratio of medians
    ratio, lo, hi = ra.median_ratio_ci([3, 6, 9, 12], [1, 2, 3, 4], rng)
    assert (ratio, lo, hi) == (3.0, 3.0, 3.0)
    with pytest.raises(ValueError, match="same length"):
        ra.median_ratio_ci([1, 2, 3], [1, 2], rng)
    with pytest.raises(ValueError, match="finite and positive"):
        ra.median_ratio_ci([1, 0], [1, 2], rng)
    with pytest.raises(ValueError, match="level"):
        ra.median_ratio_ci([1, 2], [1, 2], rng, level=1.0)
    with pytest.raises(ValueError, match="n_boot"):
        ra.median_ratio_ci([1, 2], [1, 2], rng, n_boot=10)


def test_ratio_rows_pair_common_seeds_and_censor_at_budget_plus_one():
    def run(learner, teacher, seed, qtg, budget):
        return {
            "scenario": "maze",
            "learner": learner,
            "teacher": teacher,
            "seed": seed,
            "queries": budget,
            "queries_to_goal": qtg,
        }

    results = [
        run("april", "oracle", 0, 2, 40),
        run("april", "oracle", 1, 4, 40),
        run("april", "oracle", 2, None, 40),  # censored: 41
        run("expert-only", "oracle", 0, 10, 200),
        run("expert-only", "oracle", 1, 20, 200),
        run("expert-only", "oracle", 2, 82, 200),
        run("expert-only", "oracle", 3, 5, 200),  # no APRIL run on seed 3: not paired
        run("april", "delta=0.1", 0, 3, 40),
        run("april", "delta=0.1", 1, 12, 40),
        run("april@parametric", "oracle", 0, 30, 40),
        run("april@parametric", "oracle", 1, None, 40),  # censored: 41
    ]
    rows = {(r["teacher"], r["ratio"]): r for r in ra.ratio_rows(results)}
    par = rows[("oracle", "april@parametric / april")]  # seeds 0, 1: medians 35.5 and 3
    assert par["seeds"] == 2 and par["value"] == 35.5 / 3
    eo = rows[("oracle", "expert-only / april")]
    assert eo["seeds"] == 3 and eo["value"] == 20 / 4
    noisy = rows[("delta=0.1", "april / april with oracle")]
    assert noisy["seeds"] == 2 and noisy["value"] == 7.5 / 3
    # no expert-only run under delta=0.1: that comparison is left out
    assert ("delta=0.1", "expert-only / april") not in rows
    assert ("oracle", "ibps / april") not in rows  # no IBPS run
    # IBPS against APRIL on APRIL's budget: IBPS's 60 (within its own 200) counts as 41
    with_ibps = [
        *results,
        run("ibps", "oracle", 0, 1, 200),
        run("ibps", "oracle", 1, 60, 200),
        run("ibps", "oracle", 2, 8, 200),
    ]
    again = {(r["teacher"], r["ratio"]): r for r in ra.ratio_rows(with_ibps)}
    ib = again[("oracle", "ibps / april")]  # medians of (1, 41, 8) and (2, 4, 41)
    assert ib["seeds"] == 3 and ib["value"] == 8 / 4
    # appended last: the other rows' bootstrap intervals are those of the runs without IBPS
    assert [again[k] for k in rows] == list(rows.values())


def test_unknown_names_and_bad_counts_are_refused_before_any_run(tmp_path):
    import subprocess
    import sys

    import pytest

    for kw, message in [
        ({"scenarios": ("maze", "nosuch")}, "unknown scenario"),
        ({"learners": ("april", "nope")}, "unknown learner 'nope'"),
        ({"teachers": ("oracle", "delta=abc")}, "delta"),
        ({"seeds": 0}, "seeds must be an integer >= 1, got 0"),
        ({"jobs": 0}, "jobs must be an integer >= 1, got 0"),
        ({"first_seed": -1}, "first_seed must be an integer >= 0"),
    ]:
        out = tmp_path / "r"
        with pytest.raises(ValueError, match=message):
            ra.main(_args(tmp_path, out=str(out), **kw))
        assert not out.exists()  # refused before anything was written
    # from the command line: an argparse error naming the problem, no traceback
    from pathlib import Path

    tool = Path(__file__).resolve().parents[2] / "tools" / "reproduce_april.py"
    cmd = [
        sys.executable,
        str(tool),
        "--scenarios",
        "maze",
        "nosuch",
        "--out",
        str(tmp_path / "c"),
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "unknown scenario" in done.stderr
    assert "Traceback" not in done.stderr
    cmd = [sys.executable, str(tool), "--queries-learners", "april", "nope", "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "unknown learner 'nope'" in done.stderr
    assert not out.exists()


def test_an_arm_may_name_its_descriptor(tmp_path):
    """``ppl@parametric`` (talk 1's PPL_D) runs beside ``ppl`` as its own row, on the weights."""
    import pytest

    args = _args(
        tmp_path,
        learners=("ppl", "ppl@parametric", "random@parametric"),
        seeds=1,
        queries=2,
        baseline_queries=3,
        scenario_overrides={"horizon": 30},
        learner_params={"ppl": {"popsize": 4, "generations": 1}},
        occupancy_smooth=1.0,
    )
    rows = ra.main(args)
    by = {r["learner"]: r for r in rows}
    assert set(by) == {"ppl", "ppl@parametric", "random@parametric"}
    assert by["ppl@parametric"]["budget"] == 2 and by["random@parametric"]["budget"] == 3
    # another learner may take the --queries budget (a plugin's APRIL variant, say)
    out = tmp_path / "q"
    rows = ra.main(
        _args(tmp_path, out=str(out), learners=("random",), seeds=1, queries_learners=("random",))
    )
    assert rows[0]["budget"] == 2
    with pytest.raises(ValueError, match="unknown learner 'nope'"):
        ra.main(_args(tmp_path, out=str(tmp_path / "n"), queries_learners=("nope",)))
    runs = {
        r["learner"]: r
        for r in (json.loads(x) for x in (tmp_path / "runs.jsonl").read_text().splitlines())
    }
    assert runs["ppl"]["descriptor"] == "sensorimotor" and runs["ppl"]["descriptor_dim"] == 16
    assert runs["ppl@parametric"]["descriptor"] == "parametric"
    assert runs["ppl@parametric"]["descriptor_dim"] == 90  # the MLP's weights on 8 IR rays
    assert runs["ppl@parametric"]["learner_params"] == {"popsize": 4, "generations": 1}
    assert runs["ppl@parametric"]["occupancy_smooth"] == 0.0  # no blur reaches the weights
    # 1 random pair + 1 query of popsize 4 x 1 generation, as for ppl
    assert runs["ppl@parametric"]["rollouts"] == runs["ppl"]["rollouts"] == 6
    for learners, message in [
        (("ppl@grid",), "descriptor must be one of"),
        (("nope@parametric",), "unknown learner 'nope'"),
        (("ppl", "ppl"), "learners must be distinct arms"),
        (("ppl", "ppl@sensorimotor"), "learners must be distinct arms"),
    ]:
        out = tmp_path / "bad"
        with pytest.raises(ValueError, match=message):
            ra.main(_args(tmp_path, out=str(out), learners=learners))
        assert not out.exists()


def test_a_worker_names_a_learner_it_cannot_see():
    import pytest

    job = ("maze", "mine@parametric", "oracle", 0, 2, False, "sensorimotor", None, {}, {}, None, 0)
    with pytest.raises(ValueError, match="learner 'mine' is not registered in this worker"):
        ra._one(job)


def test_queries_learners_from_the_command_line_take_the_queries_budget(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    tool = Path(__file__).resolve().parents[2] / "tools" / "reproduce_april.py"
    out = tmp_path / "cli"
    cmd = [sys.executable, str(tool), "--scenarios", "maze", "--learners", "random"]
    cmd += ["--teachers", "oracle", "--seeds", "1", "--queries", "2", "--baseline-queries", "3"]
    cmd += ["--queries-learners", "random", "--jobs", "1", "--out", str(out)]
    cmd += ["--scenario-overrides", '{"horizon": 30}']
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    (run,) = [json.loads(x) for x in (out / "runs.jsonl").read_text().splitlines()]
    assert run["learner"] == "random" and len(run["true_utility"]) == 2  # not the baseline's 3
