from __future__ import annotations

import json

import pytest

from tools import compare_gossip as tool


def _bench(path, seeds, queries_to_goal, never, answers, robots=2, queries=12):
    path.write_text(
        json.dumps(
            {
                "measurement": "gossip",
                "robots": robots,
                "queries": queries,
                "seeds": seeds,
                "with_gossip": {
                    "queries_to_goal": queries_to_goal,
                    "robots_never_reaching_goal": never,
                    "answers_per_teacher": answers,
                },
            }
        )
    )
    return path


def test_seed_means_pair_across_files_and_the_tests_are_exact(tmp_path, capsys):
    # base: seeds 0-1 in one file, 2-3 in another; robots (2 per seed) never out count as 13
    a1 = _bench(tmp_path / "a1.json", [0, 1], [2, 4, 13, 13], 2, {"t0": 3, "t1": 1})
    a2 = _bench(tmp_path / "a2.json", [2, 3], [6, 8, 5, 5], 0, {"t0": 2})
    b = _bench(tmp_path / "b.json", [0, 1, 2, 3], [1, 1, 13, 11, 10, 10, 1, 1], 1, {"t1": 8})
    base = tool.load_arm([a1, a2])
    assert base["per_seed"] == {0: 3.0, 1: 13.0, 2: 7.0, 3: 5.0}
    assert base["never"] == 2 and base["answers"] == {"t0": 5, "t1": 1}
    res = tool.main([str(a1), str(a2), "--against", str(b)])
    # other's per-seed means 1, 12, 10, 1: better on seeds 0, 1, 3 and worse on 2
    assert (res["better"], res["worse"], res["equal"]) == (3, 1, 0)
    assert res["median_base"] == 6.0 and res["median_other"] == 5.5
    # differences -2, -1, +3, -4 have ranks 2, 1, 3, 4, so W+ = 3; of the 16 sign patterns 5
    # give W+ <= 3 ({}, {1}, {2}, {3}, {1, 2}): exact two-sided p = 2 * 5/16; the sign test
    # is 2 * P(X >= 3), X ~ Bin(4, 1/2) = 2 * 5/16 too
    assert res["wilcoxon_p"] == pytest.approx(10 / 16)
    assert res["sign_p"] == pytest.approx(10 / 16)
    out = capsys.readouterr().out
    assert "other against base on 4 seeds: better 3, worse 1, equal 0" in out


def test_bad_inputs_are_named(tmp_path):
    a = _bench(tmp_path / "a.json", [0, 1], [1, 2, 3, 4], 0, {})
    other_budget = _bench(tmp_path / "q.json", [2, 3], [1, 2, 3, 4], 0, {}, queries=20)
    with pytest.raises(ValueError, match="2 robots x 20 queries, the other files 2 x 12"):
        tool.load_arm([a, other_budget])
    with pytest.raises(ValueError, match="seed 0 is in two files"):
        tool.load_arm([a, a])
    (tmp_path / "x.json").write_text("{}")
    with pytest.raises(ValueError, match="expected a gossip bench output with 'with_gossip'"):
        tool.load_arm([tmp_path / "x.json"])
    with pytest.raises(ValueError, match="expected a gossip bench output"):
        tool.load_arm([tmp_path / "missing.json"])
    with pytest.raises(ValueError, match="arm must be one of"):
        tool.load_arm([a], "both")
    lone = _bench(tmp_path / "l.json", [7], [1, 2], 0, {})
    with pytest.raises(ValueError, match="share 0 seeds"):
        tool.compare(tool.load_arm([a]), tool.load_arm([lone]))
