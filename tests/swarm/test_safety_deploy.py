"""Tests of swarm.safety.deploy: a robot's deployed controller, switched only through the gate.

The gate's own statistics are tested in ``test_safety_robots.py``; here: that the deployment
runs it on the learner's own utility, toward the learner's best, keeps what it certifies and
nothing else, leaves the learner's run unchanged, and refuses what it cannot certify.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict

import numpy as np
import pytest

import scenarios
from swarm.learners.base import PreferenceLearner
from swarm.learners.harness import learn, make_learner
from swarm.learners.problem import PolicySearchProblem
from swarm.safety.deploy import (
    DEPLOY_PARAMS,
    SafeDeployment,
    check_deployable,
    utility_weights,
)
from swarm.safety.robots import collect_episodes, on_policy_returns


class ScriptedLearner(PreferenceLearner):
    """A learner whose best the test sets and whose utility is a fixed ``w`` on the histogram."""

    name = "scripted"

    def __init__(self, w: np.ndarray | None = None, square: bool = False) -> None:
        self.w = w
        self.square = square

    def _challenger(self):  # never asked: the tests set best_ themselves
        raise AssertionError("not used")

    def estimated_utility(self, phi: np.ndarray) -> float:
        u = float(np.asarray(phi) @ self.w)
        return u * u if self.square else u


MAZE = scenarios.get("maze")


@pytest.fixture(scope="module")
def linear_maze():
    """The maze with a linear controller, ``w`` = the forward wheel command of each codebook
    state, and ``u``, the unit vector on both output biases (both wheels faster: better)."""
    problem = PolicySearchProblem(MAZE, hidden=0)
    assert problem.codebook is not None
    w = problem.codebook.centroids[:, -2:].mean(axis=1)
    u = np.zeros(problem.dim)
    u[-2:] = 1 / math.sqrt(2)
    return problem, w, u


def _scripted(problem, w, best_theta, **kw) -> ScriptedLearner:
    lrn = ScriptedLearner(w, **kw).start(problem, np.random.default_rng(0))
    lrn.best_ = problem.evaluate(np.asarray(best_theta)[None])[0]
    return lrn


def test_a_truly_better_best_is_deployed_and_a_worse_one_never(linear_maze):
    problem, w, u = linear_maze
    theta0 = np.zeros(problem.dim)
    dep = SafeDeployment(sigma=1.0, episodes=2000, steps=3).start(
        problem, theta0, np.random.default_rng(1)
    )
    # the worse direction first: refused, and the deployed controller is exactly unchanged
    rec = dep.after_answer(_scripted(problem, w, -0.6 * u), 1)
    assert rec.considered and not rec.deployed and rec.lower_bound <= rec.baseline == 0.0
    np.testing.assert_array_equal(dep.deployed_, theta0)
    assert dep.n_switches_ == 0 and dep.n_decisions_ == 1
    # the better one: the exact Thomas bound on the paired differences passes
    rec = dep.after_answer(_scripted(problem, w, 0.6 * u), 2)
    assert rec.considered and rec.deployed and rec.lower_bound > 0.0
    assert dep.last_ is not None and rec.step == dep.last_.step
    np.testing.assert_allclose(dep.deployed_, rec.step * 0.6 * u, rtol=0, atol=1e-15)
    assert dep.n_switches_ == 1 and dep.n_decisions_ == 2
    assert [r.query for r in dep.records_] == [1, 2]
    # and it is truly better under w: on-policy Monte Carlo of both, far beyond their SE
    ctrl = dep.controller_
    rng = np.random.default_rng(7)
    g0 = on_policy_returns(collect_episodes(MAZE, ctrl, theta0, problem.codebook, 2000, rng, 3), w)
    g1 = on_policy_returns(
        collect_episodes(MAZE, ctrl, dep.deployed_, problem.codebook, 2000, rng, 3), w
    )
    se = math.sqrt(g0.var(ddof=1) / g0.size + g1.var(ddof=1) / g1.size)
    assert g1.mean() - g0.mean() > 5 * se


def test_nothing_runs_when_the_best_is_the_deployed_controller_or_between_every_th_answers(
    linear_maze,
):
    problem, w, u = linear_maze
    dep = SafeDeployment(sigma=1.0, episodes=40, steps=3, every=2).start(
        problem, 0.6 * u, np.random.default_rng(1)
    )
    rec = dep.after_answer(_scripted(problem, w, 0.6 * u), 1)
    assert not rec.considered and "is the deployed controller" in rec.reason
    rec = dep.after_answer(_scripted(problem, w, u), 3)
    assert not rec.considered and "every 2 answers" in rec.reason
    assert dep.n_decisions_ == 0 and math.isnan(rec.lower_bound) and math.isnan(rec.step)
    assert dep.after_answer(_scripted(problem, w, u), 4).considered


def test_same_generator_same_decisions(linear_maze):
    problem, w, u = linear_maze

    def run() -> list:
        dep = SafeDeployment(sigma=1.0, episodes=60, steps=3, bound="t").start(
            problem, np.zeros(problem.dim), np.random.default_rng(5)
        )
        for q, s in enumerate((0.3, 0.6, -0.2), start=1):
            dep.after_answer(_scripted(problem, w, s * u), q)
        return [*dep.records_, dep.deployed_.tolist()]

    assert run() == run()


def test_utility_weights_are_the_learners_own_model(linear_maze):
    problem, w, u = linear_maze
    np.testing.assert_array_equal(utility_weights(_scripted(problem, w, u)), w)
    assert utility_weights(_scripted(problem, w, u, square=True)) is None  # not affine
    # APRIL: its Ranking-SVM weights, once fitted; IBPS: its posterior mean
    sc = scenarios.get("arena", horizon=30)
    for name, get in (("april", lambda m: m.model_.w_), ("ibps", lambda m: m.posterior_.mean_)):
        lrn = make_learner(name, popsize=4, generations=1)
        lrn.start(PolicySearchProblem(sc, seed=0), np.random.default_rng(0))
        if name == "april":
            lrn.next_query()
            assert utility_weights(lrn) is None  # no model before the first answer
        for verdict in ("a", "b", "a"):
            lrn.next_query()
            lrn.tell(verdict)
        lrn.next_query()  # fits APRIL's model on the answers
        np.testing.assert_allclose(utility_weights(lrn), get(lrn), rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"sigma": 0}, "sigma must be a finite number > 0"),
        ({"sigma": True}, "sigma must be a finite number > 0"),
        ({"sigma": 1e308}, "sigma must be <= 10"),
        ({"episodes": 10**9}, "episodes must be <= 4000000"),
        ({"episodes": 1000, "steps": 10**5}, "episodes x steps must be <= 4000000"),
        ({"episodes": 12}, "gives 6 to choose and 6 to test; need >= 4 and >= 10"),
        ({"episodes": "100"}, "episodes must be an integer"),
        ({"steps": 0}, "steps must be an integer >= 1"),
        ({"delta": 1.0}, "delta must be in (0, 1)"),
        ({"bound": "hoeffding"}, "bound must be one of ('thomas', 't')"),
        ({"baseline": 0.3}, "baseline must be one of ('upper', 'paired', 'estimate')"),
        ({"select_fraction": 1.0}, "select_fraction must be in (0, 1)"),
        ({"every": 0}, "every must be an integer >= 1"),
        ({"noise": "weights"}, "noise must be one of ('action', 'parameter'), got 'weights'"),
        ({"gradient": [0.5]}, "gradient steps need noise=parameter"),
        ({"noise": "parameter", "gradient": [0.5, -1]}, "gradient must be a non-empty sequence"),
        ({"fractions": []}, "fractions must be a non-empty sequence"),
        ({"fractions": [0.5, -1]}, "fractions must be a non-empty sequence"),
        ({"episodes_": 3}, "unknown deployment parameter(s) ['episodes_']; expected some of"),
    ],
)
def test_bad_parameters_are_refused_naming_them(params, message):
    with pytest.raises(ValueError) as err:
        SafeDeployment.from_params(params)
    assert message in str(err.value)


def test_from_params_takes_every_named_parameter():
    given = {
        "sigma": 1.0,
        "episodes": 30,
        "steps": 5,
        "delta": 0.1,
        "bound": "t",
        "baseline": "upper",
        "fractions": [0.5, 0.1],
        "select_fraction": 0.25,
        "every": 3,
        "noise": "parameter",
        "center": "min",
        "gradient": [0.5, 1.0],
    }
    dep = SafeDeployment.from_params(given)
    assert dep.params() == given and dep.fractions == (0.5, 0.1)
    assert set(dep.params()) == {*DEPLOY_PARAMS, "fractions", "gradient"}


def test_start_and_after_answer_refuse_what_they_cannot_use(linear_maze):
    problem, w, u = linear_maze
    dep = SafeDeployment(episodes=40)
    with pytest.raises(ValueError, match="not started"):
        dep.after_answer(_scripted(problem, w, u), 1)
    occ = PolicySearchProblem(MAZE, descriptor="occupancy")
    with pytest.raises(ValueError, match="needs the sensorimotor descriptor.*'occupancy'"):
        dep.start(occ, np.zeros(occ.dim), np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"theta must be 18 finite controller weights.*\(17,\)"):
        dep.start(problem, np.zeros(17), np.random.default_rng(0))
    with pytest.raises(ValueError, match="finite controller weights"):
        dep.start(problem, np.full(18, np.nan), np.random.default_rng(0))
    with pytest.raises(ValueError, match="numpy.random.Generator"):
        dep.start(problem, np.zeros(18), 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="has no utility model"):
        check_deployable(make_learner("expert-only"), dep)
    with pytest.raises(ValueError, match="must be a SafeDeployment"):
        check_deployable(make_learner("april"), {"episodes": 40})


def test_the_harness_learns_the_same_with_a_deployment_and_reports_it():
    sc = scenarios.get("arena", horizon=30)
    kw = dict(learner_params={"popsize": 4, "generations": 1})
    plain = learn(sc, "april", "oracle", 6, 2, **kw)
    dep = SafeDeployment(episodes=20, steps=5, bound="t")
    res = learn(sc, "april", "oracle", 6, 2, deployment=dep, **kw)
    # the gate ran, and switched, beside the learner: which learned exactly as without it
    assert dep.n_decisions_ >= 3 and dep.n_switches_ >= 1
    assert res.true_utility == plain.true_utility and res.verdicts == plain.verdicts
    np.testing.assert_array_equal(res.estimated_utility, plain.estimated_utility)  # nan first
    assert res.rollouts == plain.rollouts  # the deployment's rollouts are not the learner's
    assert len(res.deploy_records) == len(res.deployed_true_utility) == 6
    assert res.deploy_switches == dep.n_switches_ == sum(r["deployed"] for r in res.deploy_records)
    # the reported utility is the deployed controller's, measured as the best's is
    demo = PolicySearchProblem(sc, seed=0).evaluate(dep.deployed_[None])[0].demo
    assert res.deployed_true_utility[-1] == float(sc.utility(demo))
    assert res.deploy_params == dep.params()
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))  # no NaN in the JSON
    assert d["deploy_records"][0]["query"] == 1
    rows = res.metrics_rows()
    assert [r["deployed_true_utility"] for r in rows] == res.deployed_true_utility
    assert "deployed_true_utility" not in plain.metrics_rows()[0]


def test_the_harness_refuses_a_deployment_before_any_rollout():
    with pytest.raises(ValueError, match="needs the sensorimotor descriptor"):
        learn("arena", "april", "oracle", 2, 0, descriptor="occupancy", deployment=SafeDeployment())
    with pytest.raises(ValueError, match="'novelty' has no utility model"):
        learn("arena", "novelty", "oracle", 2, 0, deployment=SafeDeployment())
    with pytest.raises(ValueError, match="must be a SafeDeployment"):
        learn("arena", "april", "oracle", 2, 0, deployment="yes")  # type: ignore[arg-type]


def test_april_certifies_under_its_model_of_every_answer_so_far():
    """APRIL fits model_ before the answer to its pair; the deployment's w includes it: it is
    the model the next next_query fits, and computing it changes nothing."""
    sc = scenarios.get("arena", horizon=30)
    lrn = make_learner("april", popsize=4, generations=1)
    lrn.start(PolicySearchProblem(sc, seed=0), np.random.default_rng(0))
    lrn.next_query()
    assert utility_weights(lrn) is None  # no answer yet
    for verdict in ("a", "b", "a"):
        lrn.tell(verdict)
        w = utility_weights(lrn)
        before = None if lrn.model_ is None else lrn.model_.w_.copy()
        lrn.next_query()  # fits model_ on the same archive
        np.testing.assert_array_equal(w, lrn.model_.w_)
        if before is not None:
            assert not np.array_equal(before, w)  # the old model missed the latest answer
    # a constant utility certifies nothing: after ties only, w is 0
    tie = make_learner("april", popsize=4, generations=1)
    tie.start(PolicySearchProblem(sc, seed=0), np.random.default_rng(0))
    tie.next_query()
    tie.tell("tie")
    np.testing.assert_array_equal(tie.utility_weights(), 0.0)
    assert utility_weights(tie) is None


def test_a_refused_decision_counts_nothing_and_changes_nothing(linear_maze):
    problem, w, u = linear_maze

    class WrongShape(ScriptedLearner):
        def utility_weights(self):
            return np.zeros(3)

    dep = SafeDeployment(sigma=1.0, episodes=40, steps=3).start(
        problem, np.zeros(problem.dim), np.random.default_rng(1)
    )
    lrn = WrongShape(w).start(problem, np.random.default_rng(0))
    lrn.best_ = problem.evaluate((0.6 * u)[None])[0]
    with pytest.raises(ValueError, match=r"must give 16 weights, got shape \(3,\)"):
        dep.after_answer(lrn, 1)
    assert dep.n_decisions_ == 0 and dep.records_ == [] and dep.last_ is None
    np.testing.assert_array_equal(dep.deployed_, 0.0)
    rec = dep.record_failure(1, "ValueError: bad hook")
    assert not rec.considered and rec.reason == "no decision: ValueError: bad hook"


def test_a_collapsed_bound_is_null_in_the_json():
    from swarm.learners.harness import LearnResult

    res = LearnResult("arena", "april", "oracle", 0, 1)
    res.deploy_records = [{"query": 1, "lower_bound": -math.inf, "ess": math.nan}]
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert d["deploy_records"] == [{"query": 1, "lower_bound": None, "ess": None}]


def test_sizes_and_fractions_are_refused_with_their_own_names_before_any_rollout():
    from swarm.nodes.run import RunConfig

    with pytest.raises(ValueError, match="fractions must be a non-empty sequence"):
        SafeDeployment.from_params({"fractions": [0]})
    # 10,001 episodes of the arena's 400 steps: more than a decision may collect
    with pytest.raises(ValueError, match=r"episodes x steps must be <= 4000000.* 10001 x 400"):
        RunConfig(scenario="arena", safe_deploy={"episodes": 10001})
    with pytest.raises(ValueError, match=r"10001 x 400"):
        learn("arena", "april", "oracle", 1, 0, deployment=SafeDeployment(episodes=10001))
    config = RunConfig(scenario="arena", safe_deploy={"episodes": np.int64(100), "sigma": 1})
    assert config.safe_deploy == {"episodes": 100, "sigma": 1.0}
    assert type(config.safe_deploy["episodes"]) is int
    assert RunConfig(**json.loads(json.dumps(config.to_json()))) == config


def test_an_archive_with_switches_from_before_its_decisions_resumes_again_and_again(linear_maze):
    from swarm.safety.deploy import DeployRecord

    problem, _, u = linear_maze

    def rec(q, deployed=False):
        return asdict(DeployRecord(q, True, deployed, 0.5, 0.1, 0.0, 30.0, "r", "target"))

    # switches after answers 2 and 4 from before decisions were stored, then answers 6-8 with
    # their decisions, one of them the switch after answer 7
    switches = [(1, 2, u), (2, 4, 2 * u), (3, 7, 3 * u)]
    records = [rec(6), rec(7, deployed=True), rec(8)]
    dep = SafeDeployment(episodes=40).start(
        problem, np.zeros(problem.dim), np.random.default_rng(0)
    )
    dep.restore_switches(switches)
    dep.restore_records(records)
    assert dep.n_switches_ == 3 and dep.n_decisions_ == 3
    np.testing.assert_array_equal(dep.deployed_, 3 * u)
    # a decision log that misses a switch made since its first answer is refused, naming both
    again = SafeDeployment(episodes=40).start(
        problem, np.zeros(problem.dim), np.random.default_rng(0)
    )
    again.restore_switches(switches)
    with pytest.raises(
        ValueError,
        match=r"from answer 6 on\) record 0 switches after answers \[\], the stored deployments "
        r"1 since then, after answers \[7\] \(2 older ones without decisions\)",
    ):
        again.restore_records([rec(6), rec(7), rec(8)])
    # as is one whose switch sits on another answer than the stored one
    with pytest.raises(ValueError, match=r"after answers \[8\], .* after answers \[7\]"):
        again.restore_records([rec(6), rec(7), rec(8, deployed=True)])
    assert again.n_decisions_ == 0 and again.records_ == []  # nothing of a refused log is kept
