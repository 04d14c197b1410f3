"""APRIL, PPL and the baselines, through the learner contract and the synchronous harness."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

import scenarios
from swarm.cli import main
from swarm.learners.april import APRIL, PPL
from swarm.learners.baselines import ExpertOnly, NoveltySearch, RandomQueries
from swarm.learners.harness import LEARNERS, learn, make_learner, make_teacher
from swarm.learners.ibps_learner import IBPSLearner
from swarm.learners.problem import PolicySearchProblem

FAST = {"popsize": 4, "generations": 1}


@pytest.fixture(scope="module")
def problem():
    return PolicySearchProblem(scenarios.get("maze", horizon=60), seed=0)


def test_tell_records_constraints_and_best(problem):
    lrn = RandomQueries().start(problem, np.random.default_rng(0))
    a, b = lrn.next_query()
    assert lrn.next_query() == (a, b)  # pending until answered
    lrn.tell("a", teacher="t1")
    assert lrn.best_ is a
    assert lrn.archive_.constraints.tolist() == [[1, 0]]
    c, inc = lrn.next_query()
    assert inc is a
    lrn.tell("b")
    assert lrn.best_ is a
    assert lrn.archive_.constraints.tolist() == [[1, 0], [1, 2]]
    lrn.next_query()
    lrn.tell("tie")
    assert lrn.archive_.ties.tolist() == [[3, 1]]
    lrn.next_query()
    lrn.tell("skip")
    assert len(lrn.archive_) == 5 and lrn.archive_.n_constraints == 2
    assert lrn.n_queries_ == 4


def test_tell_bad_input(problem):
    lrn = RandomQueries()
    with pytest.raises(ValueError, match="is not started"):
        lrn.next_query()
    lrn.start(problem, np.random.default_rng(0))
    with pytest.raises(ValueError, match="tell\\(\\) without a pending query"):
        lrn.tell("a")
    lrn.next_query()
    with pytest.raises(
        ValueError, match=re.escape("verdict must be one of ('a', 'b', 'tie', 'skip'), got 'yes'")
    ):
        lrn.tell("yes")


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"weight": 2.0}, "weight must be in (0, 1], got 2.0"),
        ({"weight": 0.0}, "weight must be in (0, 1], got 0.0"),
        ({"teacher": 5}, "teacher must be a str, got 5"),
        ({"teacher": "t\x00"}, "teacher must not contain NUL characters"),
    ],
)
def test_a_refused_answer_leaves_the_query_pending(problem, kw, message):
    # the answer used to be refused only by the archive, after the pending query was dropped,
    # n_queries_ counted and the challenger stored without its constraint
    lrn = RandomQueries().start(problem, np.random.default_rng(0))
    pair = lrn.next_query()
    with pytest.raises(ValueError, match=re.escape(message)):
        lrn.tell("a", **kw)
    assert lrn.pending_ == pair and lrn.n_queries_ == 0
    assert len(lrn.archive_) == 1 and lrn.archive_.n_constraints == 0
    lrn.tell("a", teacher="t1", weight=0.5)  # the same query, answered properly
    assert lrn.best_ is pair[0] and lrn.archive_.constraints.tolist() == [[1, 0]]
    assert lrn.archive_.weights.tolist() == [0.5] and lrn.n_queries_ == 1


def test_a_refused_start_keeps_the_previous_run(problem):
    # start() used to reset the archive and the best before checking the hyperparameters, so a
    # refused restart wiped the run and left a stale n_queries_
    lrn = ExpertOnly().start(problem, np.random.default_rng(0))
    a, _ = lrn.next_query()
    lrn.tell("a")
    lrn.sigma0 = -1.0
    with pytest.raises(ValueError, match=re.escape("sigma0 must be a finite number > 0, got -1.0")):
        lrn.start(problem, np.random.default_rng(1))
    assert lrn.n_queries_ == 1 and len(lrn.archive_) == 2 and lrn.best_ is a
    assert lrn.archive_.constraints.tolist() == [[1, 0]]


@pytest.mark.parametrize(
    ("param", "bad", "message"),
    [
        ("ess_threshold", 1.5, "ess_threshold must be a number in [0, 1], got 1.5"),
        ("n_particles", 1, "n_particles must be an int >= 2, got 1"),
        ("n_rejuvenation_moves", -1, "n_rejuvenation_moves must be an int >= 0, got -1"),
    ],
)
def test_a_refused_ibps_restart_keeps_the_previous_run(problem, param, bad, message):
    # the posterior's settings were checked only when _start built it, after the reset
    lrn = IBPSLearner(n_particles=200, popsize=4, generations=1)
    lrn.start(problem, np.random.default_rng(0))
    lrn.next_query()
    lrn.tell("a")
    best = lrn.best_
    setattr(lrn, param, bad)
    with pytest.raises(ValueError, match=re.escape(message)):
        lrn.start(problem, np.random.default_rng(1))
    assert lrn.n_queries_ == 1 and len(lrn.archive_) == 2 and lrn.best_ is best
    setattr(lrn, param, 0.5 if param == "ess_threshold" else 3 if param != "n_particles" else 200)
    lrn.calibration = np.float32(0.25)  # numpy numbers, as for every other setting
    lrn.exclude_random = np.float64(0.9)
    assert lrn.start(problem, np.random.default_rng(1)).n_queries_ == 0


def test_expert_only_one_fifth_rule(problem):
    lrn = ExpertOnly(sigma0=0.5).start(problem, np.random.default_rng(0))
    lrn.next_query()
    lrn.tell("a")  # the first query (two random policies) does not adapt the step
    assert lrn.sigma_ == 0.5
    lrn.next_query()
    lrn.tell("a")
    assert lrn.sigma_ == pytest.approx(0.5 * math.exp(0.8 / 3))
    for _ in range(4):
        lrn.next_query()
        lrn.tell("b")
    # one success and four failures: back where it started
    assert lrn.sigma_ == pytest.approx(0.5)


def test_novelty_measure_by_hand():
    ns = NoveltySearch(k=2)
    phis = np.array([[0.0, 0.0], [1.0, 0.0]])
    ref = np.vstack([np.array([[0.0, 3.0]]), phis])
    # row 0: distances to ref (3, 0, 1) -> drop self -> nearest two (1, 3): 2
    # row 1: distances (sqrt(10), 1, 0) -> (1, sqrt(10))
    np.testing.assert_allclose(ns._novelty(phis, ref), [2.0, (1 + math.sqrt(10)) / 2])


def test_april_challenger_maximizes_its_acquisition(problem):
    lrn = APRIL(popsize=4, generations=2).start(problem, np.random.default_rng(3))
    lrn.next_query()
    lrn.tell("a")
    challenger, incumbent = lrn.next_query()
    model = lrn.model_
    # the challenger scores at least as well as controllers drawn from CMA-ES's first
    # search distribution around the best
    thetas = incumbent.theta + lrn.sigma0 * np.random.default_rng(9).standard_normal(
        (8, problem.dim)
    )
    others = problem.evaluate(thetas)
    s_ch = model.score(challenger.phi[None])[0]
    assert np.isfinite(s_ch)
    assert s_ch >= np.median(model.score(np.stack([c.phi for c in others])))
    assert np.isfinite(lrn.estimated_utility(challenger.phi))


def test_harness_is_deterministic_and_reports_everything():
    kw = dict(queries=4, seed=5, learner_params=FAST)
    r1 = learn(scenarios.get("maze", horizon=60), "april", "novice", **kw)
    r2 = learn(scenarios.get("maze", horizon=60), "april", "novice", **kw)
    assert r1.true_utility == r2.true_utility and r1.verdicts == r2.verdicts
    assert len(r1.true_utility) == 4 and len(r1.goal_met) == 4
    assert 0 <= r1.teacher_error_rate <= 1
    assert r1.rollouts == 2 + 3 * 4 * 1
    d = r1.to_dict()
    for key in (
        "scenario",
        "learner",
        "teacher",
        "seed",
        "queries",
        "true_utility",
        "queries_to_goal",
        "teacher_error_rate",
    ):
        assert key in d
    json.dumps(d)


def test_april_gets_out_of_the_maze_with_an_oracle():
    # a known outcome for this seed (one of the tuning seeds of sigma0, see APRIL's docstring)
    res = learn("maze", "april", "oracle", queries=12, seed=16, stop_at_goal=True)
    assert res.queries_to_goal is not None and res.queries_to_goal <= 12
    assert res.true_utility[-1] > 1.0
    # the utility of the best never decreases under a noiseless teacher
    assert all(b >= a for a, b in zip(res.true_utility, res.true_utility[1:], strict=False))


def test_oracle_teacher_never_errs_and_random_teacher_does():
    sc = scenarios.get("maze", horizon=60)
    oracle = learn(sc, "random", "oracle", queries=12, seed=1)
    assert oracle.teacher_error_rate == 0.0
    rnd = learn(sc, "random", "random", queries=40, seed=1)
    assert rnd.teacher_stats["errors"] > 0


def test_registry_and_bad_names():
    assert sorted(LEARNERS) == ["april", "expert-only", "ibps", "novelty", "ppl", "random"]
    assert isinstance(make_learner("ppl"), PPL) and not make_learner("ppl").active
    with pytest.raises(
        ValueError, match=re.escape("unknown learner 'aprl'; expected one of ['april'")
    ):
        make_learner("aprl")
    # an unknown hyperparameter is named with the ones the learner takes
    with pytest.raises(
        ValueError,
        match=re.escape(
            "bad hyperparameters for learner 'april': unknown popsise; it takes C, active, "
            "generations, min_change, normalize, popsize, sigma0"
        ),
    ):
        make_learner("april", popsise=3)
    with pytest.raises(ValueError, match="learner 'random': unknown C; it takes none"):
        make_learner("random", C=100)
    with pytest.raises(ValueError, match="unknown teacher spec 'guru'"):
        make_teacher("guru", scenarios.get("maze"), seed=0)
    with pytest.raises(ValueError, match=re.escape("queries must be an integer >= 1, got 0")):
        learn("maze", "random", "oracle", queries=0, seed=0)
    # a bool is not a count (True used to run one query)
    with pytest.raises(ValueError, match=re.escape("queries must be an integer >= 1, got True")):
        learn("maze", "random", "oracle", queries=True, seed=0)


def test_cli_learn_json(capsys, tmp_path):
    rc = main(
        [
            "learn",
            "maze",
            "--learner",
            "expert-only",
            "--teacher",
            "delta=0.1",
            "--queries",
            "5",
            "--seed",
            "2",
            "--json",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["learner"] == "expert-only" and out["teacher"] == "delta=0.1" and out["queries"] == 5
    assert len(out["true_utility"]) == 5
    lines = (tmp_path / "metrics.csv").read_text().strip().splitlines()
    assert lines[0].startswith("scenario,learner,teacher,seed,robot,query,true_utility")
    assert len(lines) == 6
    assert (tmp_path / "learning_curve.png").stat().st_size > 1000
    assert main(["learn", "maze", "--learner", "nope"]) == 2
    assert (
        "expected one of ['april', 'expert-only', 'ibps', 'novelty', 'ppl', 'random']"
        in capsys.readouterr().err
    )


def test_problem_descriptors_occupancy_and_both():
    sc = scenarios.get("maze", horizon=40)
    base = PolicySearchProblem(sc, seed=0)
    both = PolicySearchProblem(sc, seed=0, descriptor="both", codebook=base.codebook)
    occ = PolicySearchProblem(sc, seed=0, descriptor="occupancy", codebook=base.codebook)
    theta = base.random_thetas(np.random.default_rng(0), 1)
    (cb,), (cboth,), (cocc,) = base.evaluate(theta), both.evaluate(theta), occ.evaluate(theta)
    assert both.descriptor_dim == 16 + 48 and occ.descriptor_dim == 48
    assert cboth.phi.sum() == pytest.approx(1.0) and cocc.phi.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(cboth.phi[:16], 0.5 * cb.phi)
    np.testing.assert_allclose(cboth.phi[16:], 0.5 * cocc.phi)
    np.testing.assert_array_equal(cb.demo.tracks, cocc.demo.tracks)
    with pytest.raises(
        ValueError,
        match=re.escape(
            "descriptor must be one of ('sensorimotor', 'occupancy', 'both', 'parametric'), "
            "got 'xy'"
        ),
    ):
        PolicySearchProblem(sc, seed=0, descriptor="xy", codebook=base.codebook)


def test_problem_without_the_sensorimotor_histogram_fits_no_codebook(tmp_path, monkeypatch):
    """Occupancy and parametric problems need no codebook: none is fitted (the empty cache stays
    empty), and their descriptors are those of a problem given one."""
    sc = scenarios.get("maze", horizon=40)
    given = PolicySearchProblem(sc, seed=0)
    monkeypatch.setenv("SWARM_TUTOR_CACHE", str(tmp_path))
    theta = given.random_thetas(np.random.default_rng(0), 2)
    for descriptor in ("occupancy", "parametric"):
        bare = PolicySearchProblem(sc, seed=0, descriptor=descriptor)
        ref = PolicySearchProblem(sc, seed=0, descriptor=descriptor, codebook=given.codebook)
        assert bare.codebook is None and bare.descriptor_dim == ref.descriptor_dim
        # a given codebook is not used either: no rollout computes the unused histogram
        assert bare._runner.codebook is None and ref._runner.codebook is None
        for c, r in zip(bare.evaluate(theta), ref.evaluate(theta), strict=True):
            np.testing.assert_array_equal(c.phi, r.phi)
    assert list(tmp_path.iterdir()) == []
    assert PolicySearchProblem(sc, seed=0, descriptor="both").codebook.size == 16
    assert [p.name for p in (tmp_path / "codebooks").iterdir()] != []


def test_parametric_descriptor_is_the_controllers_weights():
    """Talk 1's PPL_D: phi(theta) = theta, so the learned utility is linear in the weights."""
    sc = scenarios.get("maze", horizon=40)
    base = PolicySearchProblem(sc, seed=0)
    par = PolicySearchProblem(sc, seed=0, descriptor="parametric", codebook=base.codebook)
    assert par.descriptor_dim == par.dim == base.dim == 90
    thetas = par.random_thetas(np.random.default_rng(3), 2)
    cands, ref = par.evaluate(thetas), base.evaluate(thetas)
    for c, r, th in zip(cands, ref, thetas, strict=True):
        np.testing.assert_array_equal(c.phi, th)
        np.testing.assert_array_equal(c.demo.tracks, r.demo.tracks)  # same behaviour
        assert c.phi is not c.theta  # a copy: the learner may not alias the weights
    # PPL on the weights: each answer's constraint is between the two candidates' weights
    res = learn(
        sc, "ppl", "oracle", queries=3, seed=0, learner_params=FAST, descriptor="parametric"
    )
    assert len(res.true_utility) == 3 and res.descriptor_dim == 90


def test_cli_learn_parametric(capsys):
    rc = main(
        [
            "learn",
            "maze",
            "--learner",
            "april",
            "--descriptor",
            "parametric",
            "--queries",
            "2",
            "--set",
            "horizon=40",
            "--learner-params",
            "popsize=4,generations=1",
            "--json",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["descriptor"] == "parametric" and len(out["true_utility"]) == 2
    assert out["descriptor_dim"] == 90 and out["occupancy_smooth"] == 0.0


def test_ibps_refuses_the_weights_as_a_descriptor_and_blur_is_recorded_where_it_acts():
    from swarm.nodes.run import RunConfig

    sc = scenarios.get("maze", horizon=30)
    with pytest.raises(ValueError, match="learner 'ibps' models histogram descriptors"):
        learn(sc, "ibps", "oracle", queries=1, seed=0, descriptor="parametric")
    with pytest.raises(ValueError, match="learner 'ibps' models histogram descriptors"):
        RunConfig(scenario="maze", learner="ibps", descriptor="parametric")
    # a blur only acts on the occupancy histogram: a run on another descriptor records none
    kw = dict(queries=1, seed=0, learner_params=FAST, occupancy_smooth=2.0)
    assert learn(sc, "ppl", "oracle", descriptor="sensorimotor", **kw).occupancy_smooth == 0.0
    assert learn(sc, "ppl", "oracle", descriptor="occupancy", **kw).occupancy_smooth == 2.0


def test_problem_occupancy_smooth_blurs_the_occupancy_histogram():
    from swarm.descriptors import smooth_occupancy

    sc = scenarios.get("maze", horizon=40)
    occ = PolicySearchProblem(sc, seed=0, descriptor="occupancy")
    smooth = PolicySearchProblem(
        sc, seed=0, descriptor="occupancy", codebook=occ.codebook, occupancy_smooth=1.0
    )
    theta = occ.random_thetas(np.random.default_rng(0), 1)
    (c,), (cs,) = occ.evaluate(theta), smooth.evaluate(theta)
    np.testing.assert_allclose(cs.phi, smooth_occupancy(c.phi, (8, 6), 1.0))
    assert not np.allclose(cs.phi, c.phi) and smooth.descriptor_dim == 48
    for bad in (-1, 1e9):
        with pytest.raises(ValueError, match=rf"occupancy_smooth must be .* \[0, 100\], got {bad}"):
            PolicySearchProblem(sc, seed=0, codebook=occ.codebook, occupancy_smooth=bad)


def test_ibps_through_the_harness_reports_competence(tmp_path):
    sc = scenarios.get("maze", horizon=60)
    params = {"n_particles": 500, "popsize": 4, "generations": 1}
    res = learn(sc, "ibps", "novice", queries=4, seed=3, learner_params=params)
    assert res.learner == "ibps" and len(res.competence) == 4
    assert all(c is not None and 0.0 <= c <= 1.0 for c in res.competence)
    rows = res.metrics_rows()
    assert f"competence:{res.teacher_id}" in rows[0]
    # learners that do not model the teacher report none
    plain = learn(sc, "random", "novice", queries=2, seed=3)
    assert plain.competence == [None, None]
    assert not any(k.startswith("competence:") for k in plain.metrics_rows()[0])


def test_april_never_shows_a_duplicate_of_the_best_when_another_candidate_differs(problem):
    lrn = APRIL(popsize=6, generations=2).start(problem, np.random.default_rng(4))
    lrn.next_query()
    lrn.tell("a")
    for _ in range(4):
        challenger, incumbent = lrn.next_query()
        assert np.abs(challenger.phi - incumbent.phi).sum() >= lrn.min_change
        lrn.tell("b")


def test_learn_takes_a_simulated_teacher_of_your_own():
    from teachers import Oracle, SimulatedTeacher

    sc = scenarios.get("maze", horizon=60)
    mine = SimulatedTeacher("mine", sc.utility, Oracle(), seed=0)
    own = learn(sc, "random", mine, queries=6, seed=4)
    spec = learn(sc, "random", "oracle", queries=6, seed=4)
    # the oracle draws nothing, so the two runs see the same answers
    assert own.verdicts == spec.verdicts and own.true_utility == spec.true_utility
    assert own.teacher == own.teacher_id == "mine" and mine.n_queries == 6
    with pytest.raises(ValueError, match="teacher 'mine' has answered 6 queries; learn"):
        learn(sc, "random", mine, queries=2, seed=4)
    with pytest.raises(ValueError, match="teacher must be a spec string or a SimulatedTeacher"):
        learn(sc, "random", Oracle(), queries=2, seed=4)
    # a teacher judging another scenario's utility (here: another horizon) is refused
    other = SimulatedTeacher("far", scenarios.get("maze").utility, Oracle(), seed=0)
    with pytest.raises(
        ValueError, match=r"teacher 'far' judges by the utility of maze\(.*horizon=400"
    ):
        learn(sc, "random", other, queries=2, seed=4)
