from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swarm.safety.birl import expected_value_difference
from swarm.safety.critique import ActiveCritiqueIRL, SimulatedCritic
from tools import reproduce_critique as tool


def tiny(tmp_path: Path, **overrides: object) -> tool.Args:
    base = dict(
        seeds=2,
        rounds=2,
        size=4,
        features=3,
        horizon=3,
        candidates=3,
        init=2,
        samples=30,
        burn=30,
        thin=1,
        budgets=(2, 4),
        out=str(tmp_path / "out"),
    )
    return tool.Args(**{**base, **overrides})


def test_reproduce_critique_tiny(tmp_path, capsys):
    args = tiny(tmp_path)
    report = tool.main(args)
    strategies = ("info_gain", "random", "demo")
    assert [(r.strategy, r.round) for r in report.curves] == [
        (s, r) for s in strategies for r in range(3)
    ]
    # common random numbers: round 0 (before any query) is the same chain for every strategy
    assert len({(r.evd_median, r.wrong_median) for r in report.curves if r.round == 0}) == 1
    for r in report.curves:
        assert r.evd_q1 <= r.evd_median <= r.evd_q3 and r.wrong_q1 <= r.wrong_median <= r.wrong_q3
        values = [run[r.round] for run in report.evd[r.strategy]]
        assert r.evd_median == pytest.approx(float(np.median(values)), rel=1e-12)
    assert [(c.metric, c.other) for c in report.comparisons] == [
        ("evd", "random"),
        ("evd", "demo"),
        ("wrong", "random"),
        ("wrong", "demo"),
    ]
    for c in report.comparisons:
        assert c.info_gain_lower + c.ties + c.info_gain_higher == 2
        assert c.p_value == tool.sign_test_p(c.info_gain_lower, c.info_gain_higher)
    assert [(b.strategy, b.budget) for b in report.budgets] == [
        (s, b) for s in strategies for b in (2, 4)
    ]
    # the final policies' true EVD and % of non-optimal cells, recomputed independently:
    # value iteration for V* and Q*, a linear solve for V^pi
    for seed in range(2):
        g, init = tool.task(args, seed)
        assert init.shape == (2, 2)
        v_star, q_star, _ = g.value_iteration(tol=1e-12)
        for s in strategies:
            pi = np.array(report.final_policies[s][seed])
            evd = float(g.start @ (v_star - g.policy_evaluation(pi)))
            assert report.evd[s][seed][-1] == pytest.approx(evd, abs=1e-8)
            wrong = q_star[np.arange(16), pi] < q_star.max(axis=1) - 1e-8
            assert report.wrong[s][seed][-1] == pytest.approx(100.0 * wrong.mean(), abs=1e-9)
            assert report.labels[s][seed][0] == 0
            assert np.all(np.diff(report.labels[s][seed]) >= 0)
    saved = json.loads((tmp_path / "out" / "results.json").read_text())
    assert saved["evd"] == report.evd and saved["args"]["seeds"] == 2
    out = capsys.readouterr().out
    assert "| round | info_gain | random | demo |" in out
    assert "| metric | other | info_gain lower | tie | info_gain higher | sign test p |" in out
    assert "at equal labels" in out


def test_tables_recomputed_from_the_stored_runs(tmp_path, capsys):
    args = tiny(tmp_path, seeds=4, rounds=3, budgets=(1, 3, 6, 100))
    report = tool.main(args)
    capsys.readouterr()
    n = args.rounds + 1
    for r in report.curves:
        evd = np.array([run[r.round] for run in report.evd[r.strategy]])
        wrong = np.array([run[r.round] for run in report.wrong[r.strategy]])
        np.testing.assert_allclose([r.evd_q1, r.evd_q3], np.percentile(evd, [25, 75]))
        np.testing.assert_allclose([r.wrong_q1, r.wrong_q3], np.percentile(wrong, [25, 75]))
        labels = [run[r.round] for run in report.labels[r.strategy]]
        assert r.mean_labels == pytest.approx(np.mean(labels))
    for b in report.budgets:
        runs = zip(report.evd[b.strategy], report.labels[b.strategy], strict=True)
        assert b.evd_median == pytest.approx(
            np.median([tool.at_budget(v, lab, b.budget) for v, lab in runs])
        )
        assert b.reached == sum(lab[-1] >= b.budget for lab in report.labels[b.strategy])
    assert {b.reached for b in report.budgets if b.budget == 100} == {0}
    for c in report.comparisons:
        data = getattr(report, c.metric)
        ref = np.array([np.mean(run[1:n]) for run in data["info_gain"]])
        oth = np.array([np.mean(run[1:n]) for run in data[c.other]])
        assert (c.info_gain_lower, c.info_gain_higher) == (
            int(np.sum(ref < oth - 1e-12)),
            int(np.sum(ref > oth + 1e-12)),
        )
    assert any(c.info_gain_lower != c.info_gain_higher for c in report.comparisons)


def test_one_run_recomputed_with_every_setting_passed(tmp_path, capsys):
    args = tiny(
        tmp_path,
        seeds=1,
        strategies=("info_gain",),
        alpha=7.0,
        c=20.0,
        flip=0.3,
        trajectory_gain="joint",
        candidates=5,
        step=0.5,
    )
    report = tool.main(args)
    capsys.readouterr()
    g, init = tool.task(args, 0)
    critic = SimulatedCritic(g, 0.3, np.random.default_rng([0, 2_000]))
    learner = ActiveCritiqueIRL(
        "info_gain",
        2,
        3,
        5,
        7.0,
        20.0,
        trajectory_gain="joint",
        n_samples=30,
        step=0.5,
        burn=30,
        thin=1,
    ).fit(g, critic, np.random.default_rng([0, 0]), init_demos=init)
    assert report.evd["info_gain"][0] == [
        expected_value_difference(g, p) for p in learner.policies_
    ]
    assert report.labels["info_gain"][0] == learner.n_labels_.tolist()
    assert report.final_policies["info_gain"][0] == learner.policies_[-1].tolist()
    assert critic.n_flipped > 0 and all(sc.shape == (5,) for sc in learner.candidate_scores_)


def test_every_setting_reaches_the_learner(tmp_path):
    args = tiny(
        tmp_path,
        rounds=4,
        horizon=6,
        candidates=5,
        alpha=7.0,
        c=20.0,
        samples=33,
        burn=11,
        thin=3,
        step=0.7,
        trajectory_gain="joint",
    )
    for strategy in tool.CRITIQUE_STRATEGIES:
        learner = tool.make_learner(args, strategy)
        got = {
            k: getattr(learner, k)
            for k in (
                "strategy",
                "n_rounds",
                "horizon",
                "n_candidates",
                "alpha",
                "c",
                "trajectory_gain",
                "n_samples",
                "burn",
                "thin",
                "step",
            )
        }
        assert got == dict(
            strategy=strategy,
            n_rounds=4,
            horizon=6,
            n_candidates=5,
            alpha=7.0,
            c=20.0,
            trajectory_gain="joint",
            n_samples=33,
            burn=11,
            thin=3,
            step=0.7,
        )


def test_at_budget_and_sign_test_by_hand():
    values, labels = [0.5, 0.3, 0.2, 0.1], [0, 4, 9, 12]
    assert tool.at_budget(values, labels, 3) == 0.5  # only round 0 has <= 3 labels
    assert tool.at_budget(values, labels, 9) == 0.2
    assert tool.at_budget(values, labels, 100) == 0.1
    # P(X >= 9), X ~ Bin(12, 1/2) = (C(12,9) + C(12,10) + C(12,11) + C(12,12)) / 2^12
    assert tool.sign_test_p(9, 3) == pytest.approx(299 / 4096, rel=1e-12)
    exact = sum(math.comb(20, k) for k in range(15, 21)) / 2**20
    assert tool.sign_test_p(15, 5) == pytest.approx(exact, rel=1e-12)
    assert tool.sign_test_p(0, 0) == 1.0


def test_json_and_two_strategies(tmp_path, capsys):
    tool.main(tiny(tmp_path, seeds=1, rounds=1, strategies=("info_gain", "random"), json=True))
    data = json.loads(capsys.readouterr().out)
    assert {r["strategy"] for r in data["curves"]} == {"info_gain", "random"}
    assert [c["other"] for c in data["comparisons"]] == ["random", "random"]
    with pytest.raises(ValueError, match="strategies must be among"):
        tool.run(tiny(tmp_path, strategies=("oracle",)))


def test_bad_counts_are_refused_at_parse_time():
    path = Path(__file__).resolve().parents[2] / "tools" / "reproduce_critique.py"
    done = subprocess.run(
        [sys.executable, str(path), "--seeds", "0"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2
    assert "argument --seeds: expected a positive integer, got 0" in done.stderr


def test_compare_two_runs_seed_by_seed_and_the_learner_gets_its_label_noise(tmp_path, capsys):
    base = tiny(tmp_path, strategies=("info_gain",), flip=0.2, out=str(tmp_path / "a"))
    noisy = tiny(tmp_path, strategies=("info_gain",), flip=0.2, label_noise=0.2,
                 out=str(tmp_path / "b"))  # fmt: skip
    assert tool.make_learner(noisy, "info_gain").label_noise == 0.2
    ra, rb = tool.main(base), tool.main(noisy)
    assert ra.args["label_noise"] == 0.0 and rb.args["label_noise"] == 0.2  # recorded
    capsys.readouterr()
    rows = tool.compare(tmp_path / "a", tmp_path / "b")
    assert [(r["strategy"], r["metric"]) for r in rows] == [
        ("info_gain", "evd"),
        ("info_gain", "wrong"),
    ]
    for r, metric in zip(rows, ("evd", "wrong"), strict=True):
        a = [np.mean(run[1:]) for run in getattr(ra, metric)["info_gain"]]
        b = [np.mean(run[1:]) for run in getattr(rb, metric)["info_gain"]]
        lower = sum(y < x - 1e-12 for x, y in zip(a, b, strict=True))
        higher = sum(y > x + 1e-12 for x, y in zip(a, b, strict=True))
        assert (r["other_lower"], r["other_higher"]) == (lower, higher)
        assert r["other_lower"] + r["ties"] + r["other_higher"] == 2
        assert r["median_base"] == pytest.approx(float(np.median(a)))
    assert "| info_gain | evd |" in capsys.readouterr().out
    other_seeds = tiny(tmp_path, strategies=("info_gain",), seeds=1, out=str(tmp_path / "c"))
    tool.main(other_seeds)
    with pytest.raises(ValueError, match="compare runs of the same seeds and rounds"):
        tool.compare(tmp_path / "a", tmp_path / "c")
    with pytest.raises(ValueError, match="results.json"):
        tool.compare(tmp_path / "a", tmp_path / "nothing")
