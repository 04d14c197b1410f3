from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from tools import compare_gossip as tool


def _bench(path, seeds, queries_to_goal, answers_per_seed, robots=2, queries=12):
    path.write_text(
        json.dumps(
            {
                "measurement": "gossip",
                "robots": robots,
                "queries": queries,
                "seeds": seeds,
                "with_gossip": {
                    "queries_to_goal": queries_to_goal,
                    "answers_per_teacher_per_seed": answers_per_seed,
                },
            }
        )
    )
    return path


def test_seed_means_pair_across_files_and_the_tests_are_exact(tmp_path, capsys):
    # base: seeds 0-1 in one file, 2-3 in another; robots (2 per seed) never out count as 13
    a1 = _bench(tmp_path / "a1.json", [0, 1], [2, 4, 13, 13], [{"t0": 3}, {"t1": 1}])
    a2 = _bench(tmp_path / "a2.json", [2, 3], [6, 8, 5, 5], [{"t0": 2}, {}])
    b = _bench(
        tmp_path / "b.json", [0, 1, 2, 3, 9], [1, 1, 13, 11, 10, 10, 1, 1, 13, 13],
        [{"t1": 2}, {"t1": 2}, {"t1": 2}, {"t1": 2}, {"t0": 7}],
    )  # fmt: skip
    base = tool.load_arm([a1, a2])
    assert base["per_seed"] == {0: 3.0, 1: 13.0, 2: 7.0, 3: 5.0}
    assert base["never"] == {0: 0, 1: 2, 2: 0, 3: 0}
    res = tool.main([str(a1), str(a2), "--against", str(b)])
    # other's per-seed means 1, 12, 10, 1 (seed 9 is not paired): better on 0, 1, 3, worse on 2
    assert res["seeds"] == [0, 1, 2, 3]
    assert (res["better"], res["worse"], res["equal"]) == (3, 1, 0)
    assert res["median_base"] == 6.0 and res["median_other"] == 5.5
    # differences -2, -1, +3, -4 have ranks 2, 1, 3, 4, so W+ = 3; of the 16 sign patterns 10
    # lie as far from the mean 5 (W+ <= 3 or >= 7): p = 10/16; the sign test 2 P(X >= 3) too
    assert res["wilcoxon_p"] == pytest.approx(10 / 16)
    assert res["sign_p"] == pytest.approx(10 / 16)
    # never out and answers over the shared seeds only (seed 9's 2 robots and 7 answers left out)
    assert (res["never_base"], res["never_other"]) == (2, 1)
    assert res["answers_base"] == {"t0": 5, "t1": 1} and res["answers_other"] == {"t1": 8}
    out = capsys.readouterr().out
    assert "other against base on 4 seeds: better 3, worse 1, equal 0" in out


def test_the_signed_rank_p_enumerates_sign_patterns_with_tied_ranks():
    # ties: |d| = 1, 2, 2, 3 -> mid-ranks 1, 2.5, 2.5, 4; W+ of (+1, -2, +2, +3) = 7.5
    d = [1.0, -2.0, 2.0, 3.0]
    ranks = np.array([1, 2.5, 2.5, 4])
    w = [float(ranks @ np.array(s)) for s in itertools.product((0, 1), repeat=4)]
    brute = np.mean([abs(x - 5) >= abs(7.5 - 5) for x in w])
    assert tool.signed_rank_p(d) == pytest.approx(brute)
    assert tool.signed_rank_p([0.0, 0.0]) == 1.0  # no nonzero difference: no evidence


def test_bad_inputs_are_named(tmp_path):
    a = _bench(tmp_path / "a.json", [0, 1], [1, 2, 3, 4], [{}, {}])
    other_budget = _bench(tmp_path / "q.json", [2, 3], [1, 2, 3, 4], [{}, {}], queries=20)
    with pytest.raises(ValueError, match="2 robots x 20 queries, the other files 2 x 12"):
        tool.load_arm([a, other_budget])
    with pytest.raises(ValueError, match="the arms must have the same robots and budget"):
        tool.compare(tool.load_arm([a]), tool.load_arm([other_budget]))
    with pytest.raises(ValueError, match="seed 0 is in two files"):
        tool.load_arm([a, a])
    short = _bench(tmp_path / "s.json", [0, 1], [1, 2, 3], [{}, {}])
    with pytest.raises(
        ValueError, match="expected 2 robots x 2 seeds = 4 queries to goal .* got 3"
    ):
        tool.load_arm([short])
    (tmp_path / "x.json").write_text('{"measurement": "gossip"}')
    with pytest.raises(ValueError, match="with 'with_gossip', lacking 'robots'"):
        tool.load_arm([tmp_path / "x.json"])
    with pytest.raises(ValueError, match="expected a gossip bench output"):
        tool.load_arm([tmp_path / "missing.json"])
    with pytest.raises(ValueError, match="arm must be one of"):
        tool.load_arm([a], "both")
    lone = _bench(tmp_path / "l.json", [7], [1, 2], [{}])
    with pytest.raises(ValueError, match="share 0 seeds"):
        tool.compare(tool.load_arm([a]), tool.load_arm([lone]))
