"""The multi-teacher harness: teacher policies, records, determinism, and input errors."""

from __future__ import annotations

import re

import pytest

from swarm.learners.april import APRIL
from swarm.learners.ibps_learner import IBPSLearner
from swarm.learners.multi_teacher import learn_multi, teacher_ids

POOL = ["oracle", "random", "delta=0.2"]


def tiny() -> IBPSLearner:
    return IBPSLearner(n_particles=200, popsize=4, generations=1, n_rejuvenation_moves=1)


def test_teacher_ids_are_distinct_and_key_safe() -> None:
    assert teacher_ids(["novice", "novice", "delta=0.1"]) == [
        "t0_novice",
        "t1_novice",
        "t2_delta_0_1",
    ]


def test_round_robin_asks_in_turn_and_counts_per_teacher() -> None:
    r = learn_multi("maze", tiny(), POOL, 5, seed=0, selection="round-robin")
    ids = teacher_ids(POOL)
    assert r.asked == [ids[0], ids[1], ids[2], ids[0], ids[1]]
    assert [r.per_teacher[t]["queries"] for t in ids] == [2, 2, 1]
    assert r.per_teacher[ids[0]]["errors"] == 0  # the oracle never errs
    errors = sum(s["errors"] for s in r.per_teacher.values())
    assert r.teacher_error_rate == pytest.approx(errors / 5)
    assert len(r.true_utility) == len(r.verdicts) == len(r.competence) == 5
    # competence estimates exist for exactly the teachers asked so far
    assert set(r.competence[0]) == {ids[0]} and set(r.competence[-1]) == set(ids)
    d = r.to_dict()
    assert d["asked"] == r.asked and d["selection"] == "round-robin"


def test_fixed_asks_one_teacher_and_learner_selection_is_deterministic() -> None:
    r = learn_multi("maze", tiny(), POOL, 3, seed=1, selection="fixed", fixed_teacher=2)
    assert r.asked == ["t2_delta_0_2"] * 3
    a = learn_multi("maze", tiny(), POOL, 4, seed=2, selection="learner")
    b = learn_multi("maze", tiny(), POOL, 4, seed=2, selection="learner")
    assert a.asked == b.asked and a.verdicts == b.verdicts and a.true_utility == b.true_utility
    assert set(a.asked) <= set(teacher_ids(POOL))


def test_bad_arguments_are_rejected() -> None:
    with pytest.raises(ValueError, match=re.escape("teachers must hold at least one")):
        learn_multi("maze", tiny(), [], 2, seed=0)
    with pytest.raises(ValueError, match=re.escape("selection must be one of")):
        learn_multi("maze", tiny(), POOL, 2, seed=0, selection="best")
    with pytest.raises(ValueError, match=re.escape("fixed_teacher must be in [0, 3), got 3")):
        learn_multi("maze", tiny(), POOL, 2, seed=0, selection="fixed", fixed_teacher=3)
    # not an index: True used to ask teacher 1, 1.5 to fail later with a TypeError
    for bad in (True, 1.5):
        with pytest.raises(
            ValueError, match=re.escape(f"fixed_teacher must be in [0, 3), got {bad}")
        ):
            learn_multi("maze", tiny(), POOL, 2, seed=0, selection="fixed", fixed_teacher=bad)
    with pytest.raises(ValueError, match=re.escape("needs a learner with select_teacher()")):
        learn_multi("maze", APRIL(), POOL, 2, seed=0, selection="learner")
    with pytest.raises(ValueError, match=re.escape("queries must be an integer >= 1, got 0")):
        learn_multi("maze", tiny(), POOL, 0, seed=0)


def test_calibration_answers_count_against_the_budget() -> None:
    def learner() -> IBPSLearner:
        return IBPSLearner(
            n_particles=200, popsize=4, generations=1, n_rejuvenation_moves=1, calibration=0.5
        )

    lrn = learner()
    r = learn_multi("maze", lrn, POOL, 6, seed=3, selection="learner")
    # calibration=0.5: every second answer is a calibration answer
    assert r.calibration == [False, True, False, True, False, True]
    assert len(r.asked) == len(r.verdicts) == len(r.true_utility) == 6
    assert sum(s["queries"] for s in r.per_teacher.values()) == 6
    assert lrn.n_calibrations_ == 3 and lrn.n_queries_ == 3
    # the first calibration query asks another teacher about the only pair answered
    assert r.asked[1] != r.asked[0]
    # under round robin the harness sends no calibration queries
    rr = learn_multi("maze", learner(), POOL, 3, seed=3, selection="round-robin")
    assert rr.calibration == [False, False, False]


def test_records_what_each_answer_did_to_the_best_and_the_posterior() -> None:
    r = learn_multi("maze", tiny(), POOL, 5, seed=4, selection="round-robin")
    # incumbent="verdict": an "a" moves the best to the new challenger, nothing else moves it
    assert r.best_moved == [v == "a" for v in r.verdicts]
    assert len(r.mean_cos) == 5 and all(-1.0 <= c <= 1.0 for c in r.mean_cos)
    assert r.to_dict()["mean_cos"] == r.mean_cos
    # a learner without a posterior has no cosine
    a = learn_multi("maze", APRIL(), POOL, 2, seed=4, selection="round-robin")
    assert a.mean_cos == [None, None] and len(a.best_moved) == 2


def test_metrics_rows_name_the_teacher_asked_and_write_a_metrics_csv(tmp_path) -> None:
    from swarm.plots import read_metrics_csv, write_metrics_csv

    r = learn_multi("maze", tiny(), POOL, 5, seed=0, selection="round-robin")
    rows = r.metrics_rows()
    ids = teacher_ids(POOL)
    assert [row["teacher"] for row in rows] == r.asked == [ids[0], ids[1], ids[2], ids[0], ids[1]]
    assert [row["query"] for row in rows] == [1, 2, 3, 4, 5]
    # each row's error rate is its own teacher's so far: the oracle's is 0 every time, and the
    # last rate of each teacher is its final one
    assert rows[0]["teacher_error_rate"] == rows[3]["teacher_error_rate"] == 0.0
    last = {row["teacher"]: row["teacher_error_rate"] for row in rows}
    assert last == {t: r.per_teacher[t]["errors"] / r.per_teacher[t]["queries"] for t in ids}
    assert {k for k in rows[-1] if k.startswith("competence:")} == {f"competence:{t}" for t in ids}
    assert rows[-1][f"competence:{ids[2]}"] == r.competence[-1][ids[2]]
    back = read_metrics_csv(write_metrics_csv(rows, tmp_path / "metrics.csv"))
    assert [row["teacher"] for row in back] == r.asked
    assert back[-1][f"competence:{ids[0]}"] == r.competence[-1][ids[0]]
    assert "_asked_error" not in r.to_dict()
