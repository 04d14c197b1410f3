from __future__ import annotations

import json
import re

import numpy as np
import pytest

from tools import reproduce_standard_rl as rs


def test_queries_to_reach_by_hand():
    assert rs.queries_to_reach(np.array([0.1, 0.3, 0.5, 0.5]), 0.5) == 2
    assert rs.queries_to_reach(np.array([0.1, 0.3]), 0.5) is None
    assert rs.queries_to_reach(np.array([0.6]), 0.5) == 0


@pytest.mark.parametrize("problem", ["mountain_car", "cancer"])
def test_smoke_tiny_budgets(tmp_path, capsys, problem):
    args = rs.Args(
        problem=problem,
        seeds=2,
        queries=2,
        n_random=20,
        irl_iters=1,
        irl_popsize=4,
        irl_generations=1,
        popsize=4,
        generations=1,
        out=str(tmp_path),
    )
    s = rs.main(args)
    assert np.array(s["april"]).shape == (2, 3) and np.array(s["ppl"]).shape == (2, 3)
    for r in s["irl"]:
        assert 0 <= r["irl_utility"] <= 1
        # one RL step: margins [t_1, final], or [0] if the start already matches the expert
        m = r["irl_margins"]
        assert (len(m) == 2 and m[1] <= m[0] + 1e-12) or m == [0.0]
    assert s["expert_median_utility"] == np.median([r["expert_utility"] for r in s["irl"]])
    # an oracle teacher: APRIL's best never gets worse
    assert np.all(np.diff(np.array(s["april"]), axis=1) >= 0)
    on_disk = json.loads((tmp_path / f"results_{problem}.json").read_text())
    assert on_disk["april_median"] == s["april_median"]
    assert (tmp_path / f"standard_rl_{problem}.png").stat().st_size > 0
    assert "APRIL median reaches IRL median after" in capsys.readouterr().out


def test_default_out_is_a_scratch_directory_not_the_committed_results():
    assert rs.Args().out == "runs/standard_rl"
    assert rs.parse_args([]).out == "runs/standard_rl"


def test_unknown_problem():
    with pytest.raises(
        ValueError, match=re.escape("problem must be one of ['cancer', 'mountain_car'], got 'x'")
    ):
        rs.main(rs.Args(problem="x"))


def test_smoothed_problem_blurs_every_descriptor_and_keeps_the_utility():
    from swarm.descriptors import smooth_occupancy

    params = np.random.default_rng(0).standard_normal((2, 4))
    raw = rs.make_problem("cancer", 0)
    blurred = rs.make_problem("cancer", 0, smooth=1.0)
    (d0, u0), (d1, u1) = raw.evaluate(params), blurred.evaluate(params)
    np.testing.assert_array_equal(u0, u1)
    for a, b in zip(d0, d1, strict=True):
        np.testing.assert_allclose(b, smooth_occupancy(a, (6, 6), 1.0))
    assert blurred.descriptor_dim == raw.descriptor_dim == 36
    raw.close()
    blurred.close()


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["--seeds", "0"], "--seeds"),
        (["--n-random", "-5"], "--n-random"),
        (["--irl-iters", "0"], "--irl-iters"),
        (["--smooth", "-0.5"], "--smooth"),
        (["--sigma0", "0"], "--sigma0"),
    ],
)
def test_bad_arguments_exit_2_naming_the_flag(argv, flag, capsys):
    with pytest.raises(SystemExit) as e:
        rs.parse_args(argv)
    assert e.value.code == 2
    assert f"argument {flag}" in capsys.readouterr().err
    assert rs.parse_args([]) == rs.Args()
