from __future__ import annotations

import math
import re

import numpy as np
import pytest
from matplotlib.image import imread

from swarm.plots import REQUIRED_COLUMNS, curves, plot_runs, read_metrics_csv, write_metrics_csv


def _row(seed, query, true_utility, robot="robot_0", learner="april", teacher="oracle", **extra):
    return {
        "scenario": "maze",
        "learner": learner,
        "teacher": teacher,
        "seed": seed,
        "robot": robot,
        "query": query,
        "true_utility": true_utility,
        "estimated_utility": 0.5 * true_utility,
        "goal_met": true_utility > 1.0,
        "teacher_error_rate": 0.1 * seed,
        **extra,
    }


# Four seeds, queries 1 and 2. At query 1 the seeds' values are 1, 2, 3, 4: linear percentiles
# (numpy's default) put the 25% point at 1 + 0.75 * (2 - 1) = 1.75, the median at 2.5 and the 75%
# point at 3 + 0.25 * (4 - 3) = 3.25. At query 2 they are 0, 0, 1, 10: 0, 0.5 and 3.25.
VALUES = {1: [1.0, 2.0, 3.0, 4.0], 2: [0.0, 0.0, 1.0, 10.0]}
EXPECTED = {1: (1.75, 2.5, 3.25), 2: (0.0, 0.5, 3.25)}


def _rows():
    return [_row(s, q, VALUES[q][s]) for q in VALUES for s in range(4)]


def test_quartiles_over_seeds_are_hand_computed_and_match_numpy():
    c = curves(_rows(), "true_utility")[("maze", "april", "oracle")]
    np.testing.assert_array_equal(c.query, [1, 2])
    for i, q in enumerate((1, 2)):
        assert (c.q25[i], c.median[i], c.q75[i]) == pytest.approx(EXPECTED[q], abs=1e-12)
        assert (c.q25[i], c.median[i], c.q75[i]) == pytest.approx(
            tuple(np.percentile(VALUES[q], [25, 50, 75])), abs=1e-12
        )
    np.testing.assert_array_equal(c.n_seeds, [4, 4])


def test_robots_are_averaged_within_a_seed_before_quartiles_and_nan_is_left_out():
    # seed 0: robots 1 and 3 -> 2; seed 1: robots 4 and nan -> 4; seed 2: only nan -> no value
    rows = [
        _row(0, 1, 1.0, robot="robot_0"),
        _row(0, 1, 3.0, robot="robot_1"),
        _row(1, 1, 4.0, robot="robot_0"),
        _row(1, 1, math.nan, robot="robot_1"),
        _row(2, 1, math.nan, robot="robot_0"),
    ]
    c = curves(rows, "true_utility")[("maze", "april", "oracle")]
    # two seed means, 2 and 4: 25% = 2.5, median 3, 75% = 3.5
    assert (c.q25[0], c.median[0], c.q75[0]) == pytest.approx((2.5, 3.0, 3.5))
    assert c.n_seeds[0] == 2


def test_groups_are_separate_per_learner_and_teacher():
    rows = [_row(0, 1, 1.0), _row(0, 1, 5.0, learner="ibps"), _row(0, 1, 7.0, teacher="novice")]
    cs = curves(rows, "true_utility")
    assert sorted(cs) == [
        ("maze", "april", "novice"),
        ("maze", "april", "oracle"),
        ("maze", "ibps", "oracle"),
    ]
    assert cs[("maze", "ibps", "oracle")].median[0] == 5.0
    assert cs[("maze", "april", "novice")].median[0] == 7.0


def test_write_then_read_round_trips_values_exactly(tmp_path):
    rows = _rows()
    rows[0]["estimated_utility"] = math.nan
    rows[1]["competence:alice"] = 0.1234567890123
    path = write_metrics_csv(rows, tmp_path / "run" / "metrics.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header == [*REQUIRED_COLUMNS, "competence:alice"]
    back = read_metrics_csv(path)
    assert len(back) == len(rows)
    assert math.isnan(back[0]["estimated_utility"])
    assert back[1]["competence:alice"] == 0.1234567890123
    assert math.isnan(back[2]["competence:alice"])  # the row without it has an empty cell
    for a, b in zip(rows[2:], back[2:], strict=True):
        assert b["true_utility"] == a["true_utility"]
        assert b["seed"] == a["seed"] and b["query"] == a["query"]
        assert b["goal_met"] is bool(a["goal_met"])
        assert b["robot"] == "robot_0"


def test_reads_the_harness_format_with_nan_strings(tmp_path):
    # what csv.DictWriter writes for the learn harness's rows (nan floats, 0/1 goal_met)
    p = tmp_path / "metrics.csv"
    p.write_text(
        ",".join(REQUIRED_COLUMNS) + "\n" + "maze,april,oracle,0,robot_0,1,0.25,nan,0,nan\n"
    )
    (row,) = read_metrics_csv(p)
    assert row["true_utility"] == 0.25 and row["goal_met"] is False
    assert math.isnan(row["estimated_utility"]) and math.isnan(row["teacher_error_rate"])


def test_curves_take_integral_numbers_and_name_the_row_of_a_bad_value():
    # a query of 2.0 (e.g. from JSON) is query 2; values as text are read like the csv's cells
    rows = [_row(0, 2.0, 1.0), dict(_row(1, 2, 3.0), true_utility="3.0")]
    c = curves(rows, "true_utility")[("maze", "april", "oracle")]
    assert c.query.tolist() == [2]
    assert c.median.tolist() == [2.0]
    with pytest.raises(ValueError, match=re.escape("row 1: column 'query' must be an integer")):
        curves([_row(0, 1, 1.0), _row(1, 1.5, 1.0)], "true_utility")
    with pytest.raises(ValueError, match=re.escape("row 0: column 'true_utility' must be a num")):
        curves([dict(_row(0, 1, 1.0), true_utility="high")], "true_utility")


def test_missing_columns_are_named(tmp_path):
    p = tmp_path / "metrics.csv"
    cols = [c for c in REQUIRED_COLUMNS if c not in ("seed", "goal_met")]
    p.write_text(",".join(cols) + "\n")
    with pytest.raises(ValueError, match=re.escape("missing column(s) ['seed', 'goal_met']")):
        read_metrics_csv(p)
    with pytest.raises(ValueError, match=re.escape("row 0: missing column(s) ['query']")):
        write_metrics_csv([{k: v for k, v in _row(0, 1, 1.0).items() if k != "query"}], p)


def test_unknown_columns_and_bad_values_are_rejected(tmp_path):
    p = tmp_path / "metrics.csv"
    with pytest.raises(ValueError, match=re.escape("unknown column(s) ['reward']")):
        write_metrics_csv([_row(0, 1, 1.0, reward=3.0)], p)
    p.write_text(",".join(REQUIRED_COLUMNS) + "\nmaze,april,oracle,zero,robot_0,1,0.2,0.1,0,0\n")
    with pytest.raises(ValueError, match=re.escape("line 2: column 'seed' must be an integer")):
        read_metrics_csv(p)
    p.write_text(",".join(REQUIRED_COLUMNS) + "\nmaze,april,oracle,0,robot_0,1,high,0.1,0,0\n")
    with pytest.raises(ValueError, match=re.escape("column 'true_utility' must be a number")):
        read_metrics_csv(p)


def test_a_short_row_is_named_as_one_and_not_as_a_bad_value(tmp_path):
    p = tmp_path / "metrics.csv"
    # a row of 7 cells: estimated_utility would read as NaN and goal_met as None
    p.write_text(",".join(REQUIRED_COLUMNS) + "\nmaze,april,oracle,0,robot_0,1,0.2,0.1,0,0\n")
    assert len(read_metrics_csv(p)) == 1
    p.write_text(",".join(REQUIRED_COLUMNS) + "\nmaze,april,oracle,0,robot_0,1,0.2\n")
    with pytest.raises(
        ValueError, match=re.escape("line 2: fewer cells than columns, expected 10")
    ):
        read_metrics_csv(p)


def test_a_byte_order_mark_before_the_header_is_not_part_of_a_column_name(tmp_path):
    p = tmp_path / "metrics.csv"
    write_metrics_csv(_rows(), p)
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())  # as a spreadsheet saves UTF-8 CSV
    rows = read_metrics_csv(p)
    assert [r["scenario"] for r in rows] == ["maze"] * 8
    assert [r["true_utility"] for r in rows] == [v for q in VALUES for v in VALUES[q]]


def test_plot_runs_writes_pngs_of_the_expected_size(tmp_path):
    a, b = tmp_path / "run_a", tmp_path / "run_b"
    rows = _rows()
    write_metrics_csv(rows[:4], a / "metrics.csv")  # query 1 of the four seeds
    write_metrics_csv([dict(r, **{"competence:oracle": 0.9}) for r in rows[4:]], b / "metrics.csv")
    written = plot_runs([a, b], tmp_path / "plots")
    assert [p.name for p in written] == [
        "learning_curve.png",
        "teacher_error_rate.png",
        "competence.png",
    ]
    for p in written:
        assert p.stat().st_size > 1000
        img = imread(p)
        assert img.shape[:2] == (400, 640)  # one scenario panel: 6.4 x 4.0 in at 100 dpi
        # not a blank canvas: the curves and axes put dark pixels on it
        assert (img[..., :3] < 0.5).any()


def test_plot_runs_without_competence_and_with_two_scenarios(tmp_path):
    rows = _rows() + [dict(r, scenario="arena") for r in _rows()]
    write_metrics_csv(rows, tmp_path / "run" / "metrics.csv")
    written = plot_runs([tmp_path / "run"], tmp_path / "out")
    assert [p.name for p in written] == ["learning_curve.png", "teacher_error_rate.png"]
    assert imread(written[0]).shape[:2] == (400, 1280)  # two panels side by side


def test_plot_runs_needs_metrics(tmp_path):
    with pytest.raises(ValueError, match=re.escape(f"no metrics.csv in {tmp_path}")):
        plot_runs([tmp_path], tmp_path / "out")
    with pytest.raises(ValueError, match="at least one run directory"):
        plot_runs([], tmp_path / "out")


def test_the_deployed_utility_column_round_trips_after_the_required_ones(tmp_path):
    rows = _rows()
    for i, r in enumerate(rows):
        r["deployed_true_utility"] = 0.25 * i
    rows[0]["competence:alice"] = 0.5
    rows[1]["deployed_true_utility"] = math.nan
    path = write_metrics_csv(rows, tmp_path / "metrics.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header == [*REQUIRED_COLUMNS, "deployed_true_utility", "competence:alice"]
    back = read_metrics_csv(path)
    assert back[2]["deployed_true_utility"] == 0.5 and math.isnan(back[1]["deployed_true_utility"])


def test_plot_runs_draws_best_and_deployed_when_a_run_deployed_safely(tmp_path):
    rows = [dict(r, deployed_true_utility=0.5 * r["true_utility"]) for r in _rows()]
    write_metrics_csv(rows, tmp_path / "safe" / "metrics.csv")
    write_metrics_csv(_rows(), tmp_path / "plain" / "metrics.csv")  # one without: not drawn
    written = plot_runs([tmp_path / "safe"], tmp_path / "out")
    assert [p.name for p in written] == [
        "learning_curve.png",
        "teacher_error_rate.png",
        "deployed.png",
    ]
    img = imread(written[2])
    assert img.shape[:2] == (400, 640) and (img[..., :3] < 0.5).any()
    # the deployed curve is the column's quartiles over seeds: half the best's here
    c = curves(read_metrics_csv(tmp_path / "safe" / "metrics.csv"), "deployed_true_utility")
    np.testing.assert_allclose(c[("maze", "april", "oracle")].median, [1.25, 0.25])
    assert [p.name for p in plot_runs([tmp_path / "plain"], tmp_path / "o2")] == [
        "learning_curve.png",
        "teacher_error_rate.png",
    ]


def test_the_best_beside_the_deployed_is_over_the_deploying_runs_only():
    from swarm.plots import _deployed_pairs

    safe = [dict(r, teachers="oracle", deployed_true_utility=0.0) for r in _rows() if r["seed"] < 2]
    plain = [dict(r, teachers="oracle") for r in _rows() if r["seed"] >= 2]
    pairs = _deployed_pairs(safe + plain)
    key = ("maze", "april", "oracle")
    # seeds 0 and 1 only: at query 1 values 1 and 2 (median 1.5), at query 2 values 0 and 0
    np.testing.assert_allclose(pairs[(*key, "best")].median, [1.5, 0.0])
    assert list(pairs[(*key, "best")].n_seeds) == [2, 2]
    np.testing.assert_allclose(pairs[(*key, "deployed")].median, [0.0, 0.0])
    assert _deployed_pairs(plain) == {}
