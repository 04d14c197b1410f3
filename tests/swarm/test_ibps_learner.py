"""IBPSLearner: the learner contract, posterior and competence updates, teacher choice."""

from __future__ import annotations

import copy
import math
import re

import numpy as np
import pytest

from protocol.demonstration import Demonstration
from swarm.learners.ibps import IBPS
from swarm.learners.ibps_learner import IBPSLearner, utility_range
from swarm.learners.problem import Candidate


class LinearProblem:
    """A tiny policy-search problem: theta (D = 3) -> descriptor = softmax(A theta) (d = 4)."""

    dim = 3
    descriptor_dim = 4

    def __init__(self) -> None:
        self.A = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [-1.0, -1.0, -1.0]])
        self.rollouts = 0

    def random_thetas(self, rng: np.random.Generator, k: int) -> np.ndarray:
        return rng.normal(0.0, 1.0, (k, self.dim))

    def evaluate(self, thetas: np.ndarray) -> list[Candidate]:
        out = []
        for th in np.atleast_2d(thetas):
            e = np.exp(self.A @ th - np.max(self.A @ th))
            phi = e / e.sum()
            demo = Demonstration("toy", f"p{self.rollouts}", np.zeros((1, 2, 3)), phi, 0.1)
            self.rollouts += 1
            out.append(Candidate(np.array(th, dtype=float), demo))
        return out


W_TRUE = np.array([1.0, 0.2, 0.0, -0.5])


def oracle(a: Candidate, b: Candidate) -> str:
    ua, ub = W_TRUE @ a.phi, W_TRUE @ b.phi
    return "a" if ua > ub else "b"


def small(**kw) -> IBPSLearner:
    params = dict(n_particles=400, popsize=6, generations=2, n_rejuvenation_moves=2)
    params.update(kw)
    return IBPSLearner(**params)


def test_utility_range_hand_computed() -> None:
    w = np.array([[1.0, -1.0, 0.0], [0.5, 0.25, 0.0]])
    assert utility_range(w) == pytest.approx((2.0 + 0.5) / 2)
    with pytest.raises(ValueError, match=re.escape("particles must have shape (N, d) with d >= 2")):
        utility_range(np.ones((3, 1)))


def test_init_stores_hyperparameters_only() -> None:
    lrn = IBPSLearner(M=0.3, n_particles=50)
    assert lrn.M == 0.3 and lrn.n_particles == 50
    assert not any(k.endswith("_") for k in vars(lrn))


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        ({"M": 0.0}, "M must be a finite number > 0, got 0.0"),
        ({"popsize": 1}, "popsize must be an integer >= 2, got 1"),
        ({"teacher_selection": "ucb"}, "teacher_selection must be one of"),
        ({"acquisition": "max"}, "acquisition must be one of"),
        ({"incumbent": "best"}, "incumbent must be one of"),
        ({"min_answers": -1}, "min_answers must be an integer >= 0, got -1"),
        ({"calibration": 1.0}, "calibration must be a number in [0, 1), got 1.0"),
        ({"exclude_random": 0.0}, "exclude_random must be None or a number in (0, 1], got 0.0"),
    ],
)
def test_bad_hyperparameters_are_rejected_at_start(kw: dict, msg: str) -> None:
    with pytest.raises(ValueError, match=re.escape(msg)):
        small(**kw).start(LinearProblem(), np.random.default_rng(0))


def test_numpy_numbers_are_hyperparameters_and_booleans_are_not() -> None:
    # numpy integers used to be refused as "must be an integer" (APRIL takes them), and M=True
    # used to pass as M = 1
    lrn = small(popsize=np.int64(4), generations=np.int32(1), min_answers=np.int64(1))
    lrn.M = np.float32(0.25)
    lrn.start(LinearProblem(), np.random.default_rng(0))
    assert lrn.posterior_.M == pytest.approx(0.25 * lrn.range_)
    with pytest.raises(ValueError, match=re.escape("M must be a finite number > 0, got True")):
        small(M=True).start(LinearProblem(), np.random.default_rng(0))
    with pytest.raises(ValueError, match=re.escape("popsize must be an integer >= 2, got True")):
        small(popsize=True).start(LinearProblem(), np.random.default_rng(0))


def test_range_and_M_set_the_posterior_noise_scale() -> None:
    lrn = small(M=0.25).start(LinearProblem(), np.random.default_rng(0))
    # sphere prior: every particle has norm 1, so the range is at most 2 and positive
    assert np.allclose(np.linalg.norm(lrn.posterior_.particles_, axis=1), 1.0)
    assert 0.0 < lrn.range_ < 2.0
    assert lrn.posterior_.M == pytest.approx(0.25 * lrn.range_)
    assert lrn.competence_estimator_.M_max == pytest.approx(0.25 * lrn.range_)


def test_tell_updates_archive_posterior_and_competence() -> None:
    lrn = small().start(LinearProblem(), np.random.default_rng(1))
    a, b = lrn.next_query()
    lrn.tell("a", teacher="alice")
    assert lrn.best_ is a and lrn.posterior_.n_updates_ == 1
    assert lrn.answers_ == {"alice": 1} and set(lrn.competence_) == {"alice"}
    assert 0.5 <= lrn.competence_["alice"] <= 1.0
    c, best = lrn.next_query()
    assert best is a
    lrn.tell("skip", teacher="bob")  # a skip changes the posterior not at all
    assert lrn.posterior_.n_updates_ == 1 and lrn.answers_["bob"] == 1
    lrn.next_query()
    lrn.tell("tie", teacher="alice")
    assert lrn.posterior_.n_updates_ == 2 and bool(lrn.posterior_.is_tie_[-1])
    with pytest.raises(ValueError, match=re.escape("verdict must be one of")):
        lrn.next_query()
        lrn.tell("maybe")


def test_reweight_matches_a_posterior_built_from_scratch() -> None:
    """After each answer the particle weights equal prior-particles x every answer's likelihood
    under the teachers' *current* models, as long as no resampling happened."""
    lrn = small(ess_threshold=0.0).start(LinearProblem(), np.random.default_rng(2))
    start = lrn.posterior_.particles_.copy()
    for t in ("alice", "bob", "alice", "bob"):
        a, b = lrn.next_query()
        lrn.tell(oracle(a, b), teacher=t)
    post = lrn.posterior_
    assert post.n_resamples_ == 0
    np.testing.assert_array_equal(post.particles_, start)
    ref = IBPS(
        n_particles=post.particles_.shape[0], prior="sphere", M=post.M, ess_threshold=0.0
    ).initialize(particles=start)
    a = lrn.archive_
    models = [lrn.competence_estimator_.response_model(t) for t in lrn._constraint_teachers]
    for (w, l_), m in zip(a.constraints, models, strict=True):
        ref.update(a.descriptors[w], a.descriptors[l_], m)
    np.testing.assert_allclose(post.log_weights_, ref.log_weights_, atol=1e-9)


def test_without_competence_answers_use_the_closed_form() -> None:
    lrn = small(competence=False, ess_threshold=0.0).start(
        LinearProblem(), np.random.default_rng(3)
    )
    a, b = lrn.next_query()
    before = lrn.posterior_.log_weights_.copy()
    lrn.tell("a", teacher="t")
    z = lrn.posterior_.particles_ @ (a.phi - b.phi)
    from swarm.learners.ibps import log_likelihood

    expected = before + log_likelihood(z, lrn.posterior_.M)
    expected -= np.log(np.sum(np.exp(expected)))
    np.testing.assert_allclose(lrn.posterior_.log_weights_, expected, atol=1e-12)
    assert lrn.competence_estimator_ is None and lrn.competence_ == {}
    # round robin when nothing is estimated: the least asked teacher
    c, d = lrn.next_query()
    assert lrn.select_teacher(["t", "u"], c, d) == "u"


def test_oracle_teaching_improves_the_true_utility() -> None:
    """On the toy problem an oracle's answers drive the best toward the true optimum (bin 0)."""
    finals = []
    for seed in range(3):
        lrn = small().start(LinearProblem(), np.random.default_rng(seed))
        for _ in range(12):
            a, b = lrn.next_query()
            lrn.tell(oracle(a, b), teacher="o")
        finals.append(W_TRUE @ lrn.best_.phi)
    # random descriptors score about mean(W_TRUE) = 0.175 on average; the optimum is 1.0
    assert min(finals) > 0.6
    assert math.isfinite(lrn.estimated_utility(lrn.best_.phi))


@pytest.mark.parametrize("selection", ["thompson", "accuracy"])
def test_select_teacher_prefers_the_competent_teacher(selection) -> None:
    rng = np.random.default_rng(4)
    lrn = small(n_particles=600, teacher_selection=selection)
    lrn.start(LinearProblem(), np.random.default_rng(5))
    for _ in range(16):
        a, b = lrn.next_query()
        good = oracle(a, b)
        lrn.tell(good, teacher="expert")
        a, b = lrn.next_query()
        lrn.tell("a" if rng.random() < 0.5 else "b", teacher="coin")
    assert lrn.p_random_["coin"] > lrn.p_random_["expert"]
    assert lrn.competence_["expert"] > lrn.competence_["coin"]
    # a pair the particles disagree on (where asking anybody is informative at all)
    cands = lrn.problem_.evaluate(lrn.problem_.random_thetas(rng, 30))
    info = [
        float(
            lrn.competence_estimator_.expected_information(
                "expert", lrn.posterior_, c.phi, lrn.best_.phi
            )[0]
        )
        for c in cands
    ]
    a, b = cands[int(np.argmax(info))], lrn.best_
    picks = [lrn.select_teacher(["expert", "coin"], a, b) for _ in range(40)]
    # the coin is asked only when its posterior draw is a delta at least as sharp as the
    # expert's: about (1 - p_random) * P(delta small), well under a quarter here
    assert picks.count("expert") >= 30
    with pytest.raises(ValueError, match=re.escape("select_teacher needs at least one teacher")):
        lrn.select_teacher([], a, b)


def test_uniform_selection_ignores_competence() -> None:
    """The no-routing baseline: each teacher about as often, however it has answered."""
    rng = np.random.default_rng(4)
    lrn = small(n_particles=300, teacher_selection="uniform")
    lrn.start(LinearProblem(), np.random.default_rng(5))
    for _ in range(10):
        a, b = lrn.next_query()
        lrn.tell(oracle(a, b), teacher="expert")
        a, b = lrn.next_query()
        lrn.tell("a" if rng.random() < 0.5 else "b", teacher="coin")
    assert lrn.p_random_["coin"] > lrn.p_random_["expert"]  # the coin is told apart...
    a, b = lrn.next_query()
    n = 2000
    picks = [lrn.select_teacher(["expert", "coin", "new"], a, b) for _ in range(n)]
    for t in ("expert", "coin", "new"):  # ...and asked a third of the time all the same
        # binomial(n, 1/3): 4.5 standard deviations is about 48
        assert abs(picks.count(t) - n / 3) < 4.5 * math.sqrt(n * (1 / 3) * (2 / 3))
    # exclude_random still applies before the draw
    assert lrn.p_random_["coin"] >= 0.5 > lrn.p_random_["expert"]
    lrn.exclude_random = 0.5
    assert {lrn.select_teacher(["expert", "coin"], a, b) for _ in range(50)} == {"expert"}


def test_accuracy_of_a_teacher_model_on_a_pair_by_hand() -> None:
    from swarm.learners.ibps_learner import _pair_accuracy

    # particles see the pair as a > b, b > a and a tie; the model says "a" with f
    z = np.array([1.0, -1.0, 0.0])
    w = np.array([0.5, 0.25, 0.25])
    f = np.array([0.9, 0.2, 0.5])
    assert _pair_accuracy(z, w, f) == pytest.approx(0.5 * 0.9 + 0.25 * 0.8 + 0.25 * 0.5)
    assert _pair_accuracy(z, w, np.full(3, 0.5)) == pytest.approx(0.5)  # a coin


def test_same_seed_same_run() -> None:
    def run() -> list[float]:
        lrn = small().start(LinearProblem(), np.random.default_rng(7))
        out = []
        for _ in range(4):
            a, b = lrn.next_query()
            lrn.tell(oracle(a, b), teacher="o")
            out.append(float(W_TRUE @ lrn.best_.phi))
        return out

    assert run() == run()


def test_without_refresh_the_competence_evidence_is_prequential() -> None:
    """refresh=False: each answer is scored once, against the belief just before it."""
    lrn = small(refresh=False).start(LinearProblem(), np.random.default_rng(8))
    est = lrn.competence_estimator_
    est._setup()
    total = np.zeros(est.grid_.size + 1)
    for _ in range(4):
        a, b = lrn.next_query()
        verdict = oracle(a, b)
        post = lrn.posterior_
        z = post.particles_ @ (a.phi - b.phi)
        total = total + est._verdict_loglik(z, post.weights_, verdict)
        lrn.tell(verdict, teacher="o")
    np.testing.assert_allclose(est.loglik_["o"], total, rtol=1e-12)
    with_refresh = small(refresh=True).start(LinearProblem(), np.random.default_rng(8))
    for _ in range(4):
        a, b = with_refresh.next_query()
        with_refresh.tell(oracle(a, b), teacher="o")
    assert not np.allclose(with_refresh.competence_estimator_.loglik_["o"], total)


def test_calibration_query_schedule_and_answer() -> None:
    lrn = small(calibration=0.5).start(LinearProblem(), np.random.default_rng(9))
    assert lrn.calibration_query(["x", "y"]) is None  # nothing answered yet
    a, b = lrn.next_query()
    lrn.tell(oracle(a, b), teacher="x")
    best = lrn.best_
    # due: 1 calibration <= 0.5 x 2 answers; the only answered pair, the only other teacher
    request = lrn.calibration_query(["x", "y"])
    assert request is not None and request[0] == "y"
    assert request[1] is a and request[2] is b
    assert lrn.calibration_query(["x", "y"]) is request  # pending until answered
    with pytest.raises(ValueError, match=re.escape("was sent to 'y', got an answer of 'x'")):
        lrn.tell_calibration("a", "x")
    n_constraints = lrn.archive_.n_constraints
    lrn.tell_calibration("b", "y")
    assert lrn.n_calibrations_ == 1 and lrn.answers_ == {"x": 1, "y": 1}
    assert lrn.archive_.n_constraints == n_constraints + 1
    assert lrn.archive_.constraint_teachers[-1] == "y"
    ci = len(lrn.archive_) - 1  # "b": the incumbent (index 0) is preferred to the challenger
    assert tuple(lrn.archive_.constraints[-1]) == (0, ci)
    assert lrn.best_ is best  # a calibration answer never moves the best under "verdict"
    assert lrn.posterior_.n_updates_ == 2 and set(lrn.competence_) == {"x", "y"}
    # 1 calibration of 2 answers: the next is due only when 2 <= 0.5 x (answers + 1)
    assert lrn.calibration_query(["x", "y"]) is None
    # due again (2 <= 0.5 x 4), but x answered both pairs: no candidate
    c, d = lrn.next_query()
    lrn.tell(oracle(c, d), teacher="x")
    assert lrn.calibration_query(["x"]) is None
    request = lrn.calibration_query(["x", "y"])
    assert request is not None and request[0] == "y" and request[1] is c
    lrn.cancel_calibration()
    assert lrn.calibration_pending_ is None and lrn.n_calibrations_ == 1
    with pytest.raises(ValueError, match=re.escape("without a pending calibration query")):
        small().start(LinearProblem(), np.random.default_rng(0)).tell_calibration("a", "y")
    off = small().start(LinearProblem(), np.random.default_rng(9))
    off.next_query()
    off.tell("a", teacher="x")
    assert off.calibration_query(["x", "y"]) is None  # calibration=0: never


def test_min_answers_asks_every_teacher_first() -> None:
    lrn = small(min_answers=2).start(LinearProblem(), np.random.default_rng(10))
    asked = []
    for _ in range(6):
        a, b = lrn.next_query()
        t = lrn.select_teacher(["p", "q", "r"], a, b)
        asked.append(t)
        lrn.tell(oracle(a, b), teacher=t)
    assert asked == ["p", "q", "r", "p", "q", "r"]


@pytest.mark.parametrize("rule", ["gated", "posterior"])
def test_incumbent_follows_the_posterior(rule: str) -> None:
    lrn = small(incumbent=rule).start(LinearProblem(), np.random.default_rng(11))
    rng = np.random.default_rng(12)
    for _ in range(8):
        lrn.next_query()
        bi = lrn.best_index_
        lrn.tell("a" if rng.random() < 0.5 else "b", teacher="coin")
        eu = {i: lrn.estimated_utility(c.phi) for i, c in lrn._shown.items()}
        if rule == "posterior":
            assert lrn.best_index_ == max(eu, key=eu.get)
        else:  # the better of the pair just answered, under the updated posterior
            ci = len(lrn.archive_) - 1
            assert lrn.best_index_ == (ci if eu[ci] > eu[bi] else bi)
        assert lrn.best_ is lrn._shown[lrn.best_index_]
        assert lrn.archive_.best == lrn.best_index_


def test_trusted_incumbent_ignores_a_teacher_judged_random() -> None:
    # prior p_random 0.95: one answer cannot bring it under 1/2 (the evidence of one answer is at
    # most ln 2 in favour of a sharp delta), so the teacher stays "judged random"
    doubtful = small(incumbent="trusted", p_random_prior=0.95).start(
        LinearProblem(), np.random.default_rng(13)
    )
    a, b = doubtful.next_query()
    doubtful.tell("a", teacher="t")
    assert doubtful.p_random_["t"] >= 0.5
    assert doubtful.best_ is b and doubtful.archive_.best == doubtful.best_index_
    assert doubtful.archive_.n_constraints == 1  # the answer is still recorded
    trusted = small(incumbent="trusted", p_random_prior=0.01).start(
        LinearProblem(), np.random.default_rng(13)
    )
    a, b = trusted.next_query()
    trusted.tell("a", teacher="t")
    assert trusted.p_random_["t"] < 0.5 and trusted.best_ is a


def test_exclude_random_stops_asking_a_teacher_judged_random() -> None:
    rng = np.random.default_rng(14)
    lrn = small(n_particles=600, leave_one_out=True, exclude_random=0.5, min_answers=2).start(
        LinearProblem(), np.random.default_rng(15)
    )
    for _ in range(12):
        a, b = lrn.next_query()
        lrn.tell(oracle(a, b), teacher="expert")
        lrn.next_query()
        lrn.tell("a" if rng.random() < 0.5 else "b", teacher="coin")
    assert lrn.p_random_["coin"] >= 0.5 > lrn.p_random_["expert"]
    a, b = lrn.next_query()
    assert {lrn.select_teacher(["coin", "expert"], a, b) for _ in range(20)} == {"expert"}
    # every candidate judged random: the least likely random one
    assert lrn.select_teacher(["coin"], a, b) == "coin"
    # forced exploration comes first: an unseen teacher is asked before anything is excluded
    assert lrn.select_teacher(["coin", "expert", "new"], a, b) == "new"


def test_an_answer_of_a_teacher_judged_random_moves_neither_best_nor_posterior() -> None:
    """The derailing guard: once the coin is judged random, its "a" against the oracle leaves the
    best in place (``trusted``) and turns the posterior mean far less than an expert answer."""
    rng = np.random.default_rng(14)
    lrn = small(n_particles=600, leave_one_out=True, incumbent="trusted", ess_threshold=0.0)
    lrn.start(LinearProblem(), np.random.default_rng(15))
    for _ in range(12):
        a, b = lrn.next_query()
        lrn.tell(oracle(a, b), teacher="expert")
        lrn.next_query()
        lrn.tell("a" if rng.random() < 0.5 else "b", teacher="coin")
    assert lrn.p_random_["coin"] > 0.99 and lrn.p_random_["expert"] < 0.01
    shift = {}
    for who in ("coin", "expert"):
        twin = copy.deepcopy(lrn)  # the same pair for both teachers
        a, b = twin.next_query()
        assert oracle(a, b) == "b"  # the coin's "a" below is wrong
        before, best, n = (
            twin.posterior_.mean_.copy(),
            twin.best_index_,
            twin.archive_.n_constraints,
        )
        twin.tell("a" if who == "coin" else "b", teacher=who)
        after = twin.posterior_.mean_
        shift[who] = 1.0 - before @ after / (np.linalg.norm(before) * np.linalg.norm(after))
        assert twin.best_index_ == best and twin.archive_.n_constraints == n + 1
    assert shift["coin"] < 1e-3 * shift["expert"]


def test_gossiped_answers_are_evidence_about_the_teachers_and_w() -> None:
    """A neighbour's answers (descriptors only) move the posterior toward W_TRUE and tell a
    consistent teacher from a coin, without moving the best or counting as own answers; at the
    next own answer every constraint, gossiped ones included, is under its teacher's current
    model, and the coin's gossip then weighs (almost) nothing."""
    rng = np.random.default_rng(4)
    lrn = small(n_particles=1000, ess_threshold=0.0).start(
        LinearProblem(), np.random.default_rng(1)
    )
    a, b = lrn.next_query()
    lrn.tell(oracle(a, b), teacher="alice")
    best, n_archive, answers = lrn.best_index_, len(lrn.archive_), dict(lrn.answers_)
    cos0 = _cosine(lrn.posterior_.mean_, W_TRUE)
    for _ in range(40):
        pa, pb = rng.dirichlet(np.ones(4)), rng.dirichlet(np.ones(4))
        lrn.add_gossip(pa, pb, "a" if W_TRUE @ pa > W_TRUE @ pb else "b", "alice")
        lrn.add_gossip(pa, pb, "a" if rng.random() < 0.5 else "b", "coin")
    lrn.add_gossip(pa, pa, "tie", "alice")  # a tie: half a vote each way
    assert lrn.n_gossip_ == 81 and len(lrn.archive_) == n_archive + 162
    assert lrn.best_index_ == best and lrn.answers_ == answers  # never the best, not own answers
    assert lrn.p_random_["coin"] > 0.999 and lrn.p_random_["alice"] < 1e-6
    assert lrn.competence_["alice"] > 0.9 and abs(lrn.competence_["coin"] - 0.5) < 1e-6
    assert _cosine(lrn.posterior_.mean_, W_TRUE) > max(cos0, 0.95)
    # the next own answer re-weights every constraint under its teacher's current model
    a, b = lrn.next_query()
    lrn.tell(oracle(a, b), teacher="alice")
    post, est = lrn.posterior_, lrn.competence_estimator_
    assert len(post.constraints_) == len(post.response_models_) == len(lrn._constraint_teachers)
    assert len(post.constraints_) == 2 + 81 and post.is_tie_.sum() == 1
    for m, t in zip(post.response_models_, lrn._constraint_teachers, strict=True):
        now = est.response_model(t)
        assert m.p_random == now.p_random and np.array_equal(m.probs, now.probs)
    # judged random, the coin's 40 gossiped answers now weigh nothing next to alice's
    coin = [i for i, t in enumerate(lrn._constraint_teachers) if t == "coin"]
    ll = [
        m.lower(np.abs(post.particles_ @ post.constraints_[i]))
        for i, m in ((i, post.response_models_[i]) for i in coin)
    ]
    assert max(float(np.ptp(x)) for x in ll) < 1e-6  # the same likelihood for every particle


def test_a_bad_gossiped_answer_changes_nothing() -> None:
    lrn = small(n_particles=200).start(LinearProblem(), np.random.default_rng(1))
    a, b = lrn.next_query()
    lrn.tell(oracle(a, b), teacher="alice")
    n, post = len(lrn.archive_), lrn.posterior_.log_weights_.copy()
    good = np.full(4, 0.25)
    for args, message in [
        ((good, good, "skip", "alice"), "a gossiped verdict must be 'a', 'b' or 'tie', got 'skip'"),
        ((good, np.ones(3) / 3, "a", "alice"), r"phi_b must be a finite \(4,\) descriptor"),
        ((good, np.array([0.5, np.nan, 0.25, 0.25]), "a", "alice"), "phi_b must be a finite"),
        ((good, good, "a", "alice", 0.0), "weight"),
        ((good, good, "a", "alice", 1.5), r"weight must be in \(0, 1\]"),
        ((good, good, "a", "al\x00ice"), "teacher must not contain NUL characters"),
    ]:
        with pytest.raises(ValueError, match=message):
            lrn.add_gossip(*args)
    assert len(lrn.archive_) == n and lrn.n_gossip_ == 0  # nothing was added
    np.testing.assert_array_equal(lrn.posterior_.log_weights_, post)


def _cosine(u: np.ndarray, v: np.ndarray) -> float:
    """Of the centred vectors: on histograms (summing to 1) w and w + c 1 rank alike."""
    u, v = u - u.mean(), v - v.mean()
    return float(u @ v / (np.linalg.norm(u) * np.linalg.norm(v)))
