"""tools/bench_teacher_selection.py: the derailing and ranking metrics, the arms, a tiny run."""

from __future__ import annotations

import json
import re
from dataclasses import fields

import pytest

from tools import bench_teacher_selection as bench

E, R = "t0_expert", "t1_random"


def test_expert_curve_reads_the_value_after_each_expert_block() -> None:
    asked = [E, R, E, R, R, E]
    values = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    # after the 1st expert answer and the random one that follows: 2.0; after the 2nd and the
    # two random ones: 5.0; after the 3rd: 6.0; a 4th never came
    assert bench.expert_curve(asked, values, E, 4) == [2.0, 5.0, 6.0, None]
    assert bench.expert_curve([R, E], [7.0, 8.0], E, 1) == [8.0]  # answers before it: no k
    with pytest.raises(ValueError, match=re.escape("equal lengths, got 2, 1")):
        bench.expert_curve([E, R], [1.0], E, 1)


def test_expert_answers_to_goal_counts_only_the_experts_answers() -> None:
    assert bench.expert_answers_to_goal([E, R, E, R], [False, False, False, True], E) == 2
    assert bench.expert_answers_to_goal([R, E], [True, True], E) == 0
    assert bench.expert_answers_to_goal([E, R], [False, False], E) is None


def test_answer_effects_split_by_the_estimate_before_each_answer() -> None:
    asked = [R, E, R, R]
    # p_random after each answer: the 3rd answer comes after 0.4 (not judged), the 4th after 0.7
    p_random = [{R: 0.3}, {R: 0.4, E: 0.01}, {R: 0.7, E: 0.01}, {R: 0.8, E: 0.01}]
    moved = [True, False, False, True]
    cos = [None, 0.5, 0.9, 0.99]
    out = bench.answer_effects(asked, p_random, moved, cos, R)
    assert out["unjudged"]["n"] == 2 and out["unjudged"]["moved_best"] == 1
    assert out["unjudged"]["shift"] == [pytest.approx(0.1)]  # the first answer has no cosine
    assert out["judged"] == {"n": 1, "moved_best": 1, "shift": [pytest.approx(0.01)]}
    expert = bench.answer_effects(asked, p_random, moved, cos, E)
    assert expert["judged"]["n"] == 0 and expert["unjudged"]["shift"] == [0.5]


def test_ranking_helpers() -> None:
    ids = ["e", "n", "r"]
    order = bench.true_order(("expert", "novice", "random"))
    assert bench.ranking_correct({"e": 0.9, "n": 0.8, "r": 0.5}, ids, order)
    assert not bench.ranking_correct({"e": 0.9, "n": 0.9, "r": 0.5}, ids, order)
    assert bench.first_ranked({"e": 0.9, "n": 0.9, "r": 0.5}, ids, order, best=False)
    assert bench.settled([True, False, True, True]) == 3
    assert bench.settled([True, False]) is None


def test_arms_pools_budgets_and_learner_parameters() -> None:
    args = bench.Args(queries=50, expert_answers=40)
    assert bench.arm_setup(args, "pair-rr") == (("expert", "random"), 80, "round-robin")
    assert bench.arm_setup(args, "expert-alone-naive") == (("expert",), 40, "fixed")
    assert bench.arm_setup(args, "select-greedy") == (args.teachers, 50, "learner")
    assert bench.arm_setup(args, "best-only")[2] == "fixed"
    assert bench.learner_params(args, "pair-rr-naive")["competence"] is False
    greedy = bench.learner_params(args, "select-greedy")
    assert greedy["teacher_selection"] == "greedy" and greedy["exclude_random"] == 0.5
    assert bench.learner_params(args, "pair-rr")["incumbent"] == "trusted"
    with pytest.raises(ValueError, match=re.escape("arms must be among")):
        bench.main(bench.Args(arms=("nope",)))


def test_tiny_run_writes_results_and_table(tmp_path) -> None:
    args = bench.Args(
        scenario="maze",
        arms=("pair-rr", "expert-alone-naive"),
        seeds=1,
        queries=3,
        expert_answers=2,
        particles=100,
        popsize=2,
        generations=1,
        out=str(tmp_path),
    )
    rows = bench.main(args)
    assert [r["arm"] for r in rows] == ["pair-rr", "expert-alone-naive"]
    pair, alone = rows
    assert pair["budget"] == 4 and pair["expert_answers"] == 2 and alone["budget"] == 2
    # round robin from the expert: answers 1 and 3 are the expert's, 2 and 4 the random one's
    eff = pair["random_effects"]
    assert eff["judged"]["n"] + eff["unjudged"]["n"] == 2
    assert alone["random_effects"] is None
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["summary"][0]["arm"] == "pair-rr" and len(saved["runs"]) == 2
    table = (tmp_path / "table.txt").read_text()
    assert "| pair-rr |" in table and "| expert-alone-naive |" in table
    # 2 expert answers reach no checkpoint: the second table has no utility column and every
    # line of it (header, separator, rows) has the same 7 cells
    second = table.split("\n\n")[1].splitlines()
    assert [line.count(" | ") for line in second] == [6] * 4
    assert "|  |" not in table and "utility @" not in second[0]


@pytest.mark.parametrize(
    ("argv", "flag"), [(["--first-seed", "-1"], "--first-seed"), (["--jobs", "0"], "--jobs")]
)
def test_bad_arguments_exit_2_naming_the_flag(argv, flag, capsys) -> None:
    with pytest.raises(SystemExit) as e:
        bench._parse(argv)
    assert e.value.code == 2
    assert f"argument {flag}" in capsys.readouterr().err
    assert bench._parse([]) == bench.Args()


def test_help_is_each_fields_docstring_and_arms_are_checked(capsys) -> None:
    docs = bench._field_docs()
    assert list(docs) == [f.name for f in fields(bench.Args)]
    assert docs["queries"] == "answer budget per run of the selection arms"
    assert docs["out"] == "output directory for results.json and table.txt"
    parsed = bench._parse(["--arms", "pair-rr", "best-only", "--teachers", "expert", "random"])
    assert parsed.arms == ("pair-rr", "best-only")
    assert parsed.teachers == ("expert", "random")
    with pytest.raises(SystemExit) as e:
        bench._parse(["--arms", "no-such-arm"])
    assert e.value.code == 2
    assert "argument --arms: invalid choice: 'no-such-arm'" in capsys.readouterr().err
