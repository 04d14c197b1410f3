"""Per-teacher competence: delta posterior, the random hypothesis, ranking and teacher selection."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy import integrate

from swarm.learners.competence import (
    CompetenceEstimator,
    expected_piecewise_likelihood,
    response_model_from_competence,
)
from swarm.learners.ibps import IBPS, DeltaMixtureModel, piecewise_likelihood


def test_expected_piecewise_likelihood_equals_brute_force() -> None:
    rng = np.random.default_rng(0)
    z = np.concatenate([rng.normal(0.0, 0.6, 300), [0.0, 0.0, 0.25, -0.25, 0.5]])
    w = rng.random(z.size)
    w /= w.sum()
    deltas = np.array([0.0, 0.01, 0.25, 0.3, 0.5, 1.0, 3.0])  # includes delta = |z_i| exactly
    brute = np.array([w @ piecewise_likelihood(z, d) for d in deltas])
    np.testing.assert_allclose(expected_piecewise_likelihood(z, w, deltas), brute, atol=1e-14)


def test_evidence_is_accumulated_as_hand_computed() -> None:
    est = CompetenceEstimator(M_max=1.0, grid=[0.0, 0.5, 1.0], p_random_prior=0.25, decay=0.5)
    # A known gap z = 0.25: P(a | delta) = 1, 0.75, 0.625 on the grid, 1/2 if random.
    est.observe_utilities("t", [0.25], [1.0], "a")
    first = np.log([1.0, 0.75, 0.625, 0.5])
    np.testing.assert_allclose(est.loglik_["t"], first, rtol=1e-14)
    est.observe_utilities("t", [0.25], [1.0], "b")
    second = np.log([1e-12, 0.25, 0.375, 0.5])
    np.testing.assert_allclose(est.loglik_["t"], 0.5 * first + second, rtol=1e-14)
    est.observe_utilities("t", [0.25], [1.0], "skip")
    assert est.n_answers_["t"] == 2 and est.n_skips_["t"] == 1
    tie = CompetenceEstimator(M_max=1.0, grid=[0.0, 0.5, 1.0]).observe_utilities(
        "u", [0.25], [1.0], "tie"
    )
    np.testing.assert_allclose(
        tie.loglik_["u"],
        0.5 * (np.log([1e-12, 0.75, 0.625, 0.5]) + np.log([1.0, 0.25, 0.375, 0.5])),
        rtol=1e-14,
    )
    # Posterior = prior (0.25 each delta, 0.25 random) times the likelihood, normalized.
    post = np.array([0.25, 0.25, 0.25, 0.25]) * np.exp(0.5 * first + second)
    post /= post.sum()
    np.testing.assert_allclose(est.hypothesis_posterior("t"), post, rtol=1e-12)
    assert est.p_random("t") == pytest.approx(post[3], rel=1e-12)
    grid, probs = est.posterior("t")
    np.testing.assert_allclose(probs, post[:3] / post[:3].sum(), rtol=1e-12)
    assert est.mean_delta("t") == pytest.approx(float(probs @ grid), rel=1e-12)


def test_unseen_teacher_has_the_prior() -> None:
    est = CompetenceEstimator(M_max=2.0, p_random_prior=0.1)
    assert est.p_random("nobody") == pytest.approx(0.1, rel=1e-12)
    assert est.mean_delta("nobody") == pytest.approx(1.0, rel=1e-12)  # uniform on [0, 2]
    assert est.competence("nobody") == pytest.approx(0.05 + 0.9 * (1 - 1.0 / 8.0), rel=1e-12)
    assert est.teachers_ == []


def _sharp_belief(w_star: np.ndarray, n: int, rng: np.random.Generator) -> IBPS:
    """A posterior concentrated at w*: the utility gaps it sees are the true ones to ~1%."""
    particles = w_star + 0.01 * rng.standard_normal((n, w_star.size))
    return IBPS().initialize(particles=particles)


def test_ranks_expert_above_novice_above_random_and_recovers_delta() -> None:
    rng = np.random.default_rng(1)
    d = 3
    w_star = rng.standard_normal(d)
    w_star /= np.linalg.norm(w_star)
    belief = _sharp_belief(w_star, 400, rng)
    phi = rng.standard_normal((60, d))
    truth = {"expert": 0.05, "novice": 0.6}
    est = CompetenceEstimator(M_max=1.0, p_random_prior=0.1)
    for _ in range(200):
        for teacher in ("novice", "random", "expert"):
            i, j = rng.choice(60, size=2, replace=False)
            z = float((phi[i] - phi[j]) @ w_star)
            p = 0.5 if teacher == "random" else piecewise_likelihood(z, truth[teacher])
            est.observe(teacher, belief, phi[i], phi[j], "a" if rng.random() < p else "b")
    assert est.rank() == ["expert", "novice", "random"]
    assert est.competence("expert") > est.competence("novice") > est.competence("random")
    assert est.p_random("random") > 0.99
    assert est.p_random("expert") < 1e-3 and est.p_random("novice") < 1e-3
    for teacher, delta in truth.items():
        # Within 3 posterior standard deviations (plus the grid step, 0.02).
        tol = 3 * est.std_delta(teacher) + 0.02
        assert abs(est.mean_delta(teacher) - delta) < tol, teacher
    assert est.std_delta("novice") < 0.15  # and the posterior is actually informative


def test_response_model_is_the_posterior() -> None:
    est = CompetenceEstimator(M_max=1.0, grid=[0.0, 0.5, 1.0])
    est.observe_utilities("t", [0.25], [1.0], "a")
    model = est.response_model("t")
    assert isinstance(model, DeltaMixtureModel)
    grid, probs = est.posterior("t")
    np.testing.assert_array_equal(model.deltas, grid)
    np.testing.assert_allclose(model.probs, probs, rtol=1e-14)
    assert model.p_random == pytest.approx(est.p_random("t"), rel=1e-14)


@pytest.mark.parametrize("c", [1.0, 0.9, 0.75, 0.6, 0.5, 0.2])
def test_response_model_from_competence_has_that_accuracy(c: float) -> None:
    M = 2.0
    model = response_model_from_competence(c, M)
    accuracy, _ = integrate.quad(lambda z: float(model.prob(z)), 0.0, M, points=[model.mean_delta])
    assert accuracy / M == pytest.approx(max(c, 0.5), abs=1e-9)


@pytest.mark.parametrize("c", [1.0, 0.9, 0.75, 0.6])
def test_competence_inverts_response_model_from_competence(c: float) -> None:
    # An estimator whose prior is the point mass of that model reports the same competence.
    model = response_model_from_competence(c, 2.0)
    est = CompetenceEstimator(M_max=2.0, grid=model.deltas, p_random_prior=model.p_random)
    assert est.competence("unseen") == pytest.approx(c, abs=1e-12)


def test_expected_information() -> None:
    belief = IBPS().initialize(particles=np.array([[1.0, 0.0], [0.0, 1.0]]))
    e1, e2 = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    est = CompetenceEstimator(M_max=1.0, p_random_prior=0.1)
    # Unseen teacher: z = +-1 >= every grid delta, so P(a | w = e1) = 0.9 * 1 + 0.1 / 2 = 0.95.
    h = lambda p: -(p * math.log(p) + (1 - p) * math.log(1 - p))  # noqa: E731
    gain = est.expected_information("new", belief, np.stack([e1, e1]), np.stack([e2, e1]))
    np.testing.assert_allclose(gain, [math.log(2) - h(0.95), 0.0], rtol=1e-12, atol=1e-15)
    # Teachers with known gaps: an expert, a novice and a random answerer.
    rng = np.random.default_rng(2)
    for _ in range(150):
        z = rng.uniform(-1.0, 1.0)
        est.observe_utilities("expert", [z], [1.0], "a" if rng.random() < (z > 0) else "b")
        p_novice = piecewise_likelihood(z, 0.9)
        est.observe_utilities("novice", [z], [1.0], "a" if rng.random() < p_novice else "b")
        est.observe_utilities("random", [z], [1.0], "a" if rng.random() < 0.5 else "b")
    # A pair whose gap is 0.3 under either hypothesis: resolved by the expert, not by the others.
    a, b = np.array([0.3, 0.0]), np.array([0.0, 0.3])
    gains = {t: float(est.expected_information(t, belief, a, b)[0]) for t in est.teachers_}
    assert gains["expert"] > gains["novice"] > gains["random"]
    assert gains["random"] < 1e-3
    assert gains["expert"] > 0.5 * math.log(2)
    assert est.select_teacher(belief, a, b) == "expert"
    assert est.select_teacher(belief, a, b, teachers=["random", "novice"]) == "novice"


def test_refresh_reevaluates_under_the_current_belief() -> None:
    rng = np.random.default_rng(3)
    w_star = np.array([1.0, -1.0, 0.5])
    vague = IBPS(n_particles=300, random_state=0).initialize(d=3)
    sharp = _sharp_belief(w_star, 300, rng)
    answers = []
    for _ in range(30):
        a, b = rng.standard_normal(3), rng.standard_normal(3)
        answers.append((a, b, "a" if (a - b) @ w_star > 0 else "b"))
    online = CompetenceEstimator(M_max=1.0)
    fresh = CompetenceEstimator(M_max=1.0)
    for a, b, v in answers:
        online.observe("t", vague, a, b, v)
        fresh.observe("t", sharp, a, b, v)
    online.observe_utilities("u", [0.3], [1.0], "a")
    kept = online.loglik_["u"].copy()
    online.refresh(sharp)
    np.testing.assert_allclose(online.loglik_["t"], fresh.loglik_["t"], rtol=1e-12)
    np.testing.assert_array_equal(online.loglik_["u"], kept)
    # Judged against the true utilities, the noiseless teacher looks sharper than it did.
    assert online.mean_delta("t") < CompetenceEstimator(M_max=1.0).mean_delta("t")


def _mixed_stream(seed: int) -> tuple[float, float]:
    """An expert (delta = 0.05) and a random teacher alternate; returns (naive, aware) cosines."""
    rng = np.random.default_rng(100 + seed)
    d = 4
    w_star = rng.standard_normal(d)
    w_star /= np.linalg.norm(w_star)
    phi = rng.standard_normal((40, d))
    kw = dict(n_particles=1000, M=0.5, prior="sphere", random_state=seed)
    naive = IBPS(**kw).initialize(d=d)
    aware = IBPS(**kw).initialize(d=d)
    est = CompetenceEstimator(M_max=1.0)
    for k in range(120):
        teacher = ("expert", "random")[k % 2]
        i, j = rng.choice(40, size=2, replace=False)
        z = float((phi[i] - phi[j]) @ w_star)
        p = 0.5 if teacher == "random" else piecewise_likelihood(z, 0.05)
        verdict = "a" if rng.random() < p else "b"
        est.observe(teacher, aware, phi[i], phi[j], verdict)  # before the belief sees it
        naive.update_answer(phi[i], phi[j], verdict)
        aware.update_answer(phi[i], phi[j], verdict, est.response_model(teacher))

    def cos(m: IBPS) -> float:
        return float(m.mean_ @ w_star / np.linalg.norm(m.mean_))

    return cos(naive), cos(aware)


def test_teacher_aware_posterior_beats_the_naive_one_on_a_mixed_stream() -> None:
    results = np.array([_mixed_stream(seed) for seed in range(5)])
    naive, aware = results[:, 0], results[:, 1]
    # Measured: aware > 0.95 in 4 of 5 seeds; seed 3 locks in (both teachers judged random, the
    # seed's "cumulative disadvantage"); naive cosines 0.3..0.7.
    assert np.sum(aware > 0.9) >= 4
    assert aware.mean() > naive.mean() + 0.2


def test_competence_rejects_bad_input() -> None:
    with pytest.raises(
        ValueError, match=re.escape("M_max must be a finite positive number, got 0")
    ):
        CompetenceEstimator(M_max=0).p_random("t")
    with pytest.raises(ValueError, match=re.escape("grid values must be finite and in [0, 1.0]")):
        CompetenceEstimator(M_max=1.0, grid=[0.0, 2.0]).p_random("t")
    with pytest.raises(ValueError, match=re.escape("grid must be strictly increasing")):
        CompetenceEstimator(M_max=1.0, grid=[0.5, 0.1]).p_random("t")
    with pytest.raises(ValueError, match=re.escape("p_random_prior must be in [0, 1), got 1.0")):
        CompetenceEstimator(p_random_prior=1.0).p_random("t")
    with pytest.raises(ValueError, match=re.escape("decay must be in (0, 1], got 0.0")):
        CompetenceEstimator(decay=0.0).p_random("t")
    est = CompetenceEstimator()
    with pytest.raises(ValueError, match=re.escape("verdict must be one of")):
        est.observe_utilities("t", [0.1], [1.0], "yes")
    with pytest.raises(ValueError, match=re.escape("z and weights must have equal shapes")):
        est.observe_utilities("t", [0.1, 0.2], [1.0], "a")
    with pytest.raises(ValueError, match=re.escape("z and weights must be finite")):
        est.observe_utilities("t", [np.nan], [1.0], "a")
    belief = IBPS(n_particles=10).initialize(d=2)
    with pytest.raises(ValueError, match=re.escape("phi_b must have shape (2,), got (3,)")):
        est.observe("t", belief, np.ones(2), np.ones(3), "a")
    # one pair only: a (1, d) row used to be stored as a (1, d) difference that refresh() could
    # not re-evaluate (a matmul error later, far from the call)
    with pytest.raises(ValueError, match=re.escape("phi_a must have shape (2,), got (1, 2)")):
        est.observe("t", belief, np.ones((1, 2)), np.zeros(2), "a")
    with pytest.raises(ValueError, match=re.escape("belief must be an IBPS posterior, got dict")):
        est.observe("t", {}, np.ones(2), np.ones(2), "a")
    with pytest.raises(ValueError, match=re.escape("select_teacher needs at least one teacher")):
        est.select_teacher(belief, np.ones(2), np.zeros(2))
    assert est.teachers_ == []  # rejected input registered no teacher


def test_leave_one_out_refresh_judges_each_answer_without_itself() -> None:
    """One answer held by the belief: its cavity belief is the belief before it, exactly."""
    rng = np.random.default_rng(5)
    prior = rng.standard_normal((50, 3))
    a, b = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    reference = CompetenceEstimator(M_max=1.0, grid=[0.0, 0.5, 1.0])
    reference.observe("t", IBPS().initialize(particles=prior), a, b, "b")
    est = CompetenceEstimator(M_max=1.0, grid=[0.0, 0.5, 1.0])
    belief = IBPS(ess_threshold=0.0).initialize(particles=prior)
    est.observe("t", belief, a, b, "b")
    belief.update_answer(a, b, "b", est.response_model("t"))  # the model the refresh divides out
    est.refresh(belief, leave_one_out=True)
    np.testing.assert_allclose(est.loglik_["t"], reference.loglik_["t"], rtol=1e-10)
    # Without leave-one-out the answer is judged by a belief it moved: it looks more consistent.
    est.refresh(belief)
    assert est.loglik_["t"][0] > reference.loglik_["t"][0]


def test_leave_one_out_scores_agreement_between_teachers() -> None:
    """15 pairs, each answered by an oracle, an echo of it and a coin. Judged with
    leave-one-out, the coin is found random and the two agreeing teachers are not."""
    rng = np.random.default_rng(6)
    d = 3
    w_star = np.array([1.0, -0.5, 0.2])
    prior = IBPS(n_particles=2000, prior="sphere", random_state=0).initialize(d=d).particles_
    belief = IBPS(ess_threshold=0.0).initialize(particles=prior)
    est = CompetenceEstimator(M_max=0.5)
    answers = []
    for _ in range(15):
        a, b = rng.standard_normal(d), rng.standard_normal(d)
        truth = "a" if (a - b) @ w_star > 0 else "b"
        for teacher, verdict in (
            ("oracle", truth),
            ("echo", truth),
            ("coin", "a" if rng.random() < 0.5 else "b"),
        ):
            est.observe(teacher, belief, a, b, verdict)
            belief.update_answer(a, b, verdict, est.response_model(teacher))
            answers.append((teacher, a, b, verdict))
    for _ in range(2):
        # the belief holding every answer under the teachers' current models (what
        # IBPSLearner's re-weighting gives), then the leave-one-out re-scoring
        belief = IBPS(ess_threshold=0.0).initialize(particles=prior)
        for teacher, a, b, verdict in answers:
            belief.update_answer(a, b, verdict, est.response_model(teacher))
        est.refresh(belief, leave_one_out=True)
    assert est.p_random("coin") > 0.99
    assert est.p_random("echo") < 0.01 and est.p_random("oracle") < 0.01
    # identical answers, nearly identical estimates (their models differ only by the order of
    # the prequential phase)
    assert abs(est.mean_delta("echo") - est.mean_delta("oracle")) < 0.01
    assert est.rank()[-1] == "coin"


def test_competence_information_hand_computed() -> None:
    est = CompetenceEstimator(M_max=1.0, grid=[0.0, 0.5, 1.0], p_random_prior=0.25)
    # Two equal particles: the gap is known, z = 0.25 -> P(a | h) = 1, 0.75, 0.625, 1/2 if random.
    belief = IBPS().initialize(particles=np.array([[0.25, 0.0], [0.25, 0.0]]))
    h = lambda p: 0.0 if p in (0.0, 1.0) else -(p * math.log(p) + (1 - p) * math.log(1 - p))  # noqa: E731
    p_a = np.array([1.0, 0.75, 0.625, 0.5])
    prior = np.full(4, 0.25)
    expected = h(prior @ p_a) - sum(q * h(p) for q, p in zip(prior, p_a, strict=True))
    pair_a = np.array([[1.0, 0.0], [0.0, 1.0]])
    pair_b = np.array([[0.0, 0.0], [0.0, 1.0]])  # the second pair: z = 0, nothing to learn
    gains = est.competence_information("t", belief, pair_a, pair_b)
    np.testing.assert_allclose(gains, [expected, 0.0], rtol=1e-12, atol=1e-15)
    # A teacher whose posterior is one hypothesis: no information left to gain.
    sure = CompetenceEstimator(M_max=1.0, grid=[0.5], p_random_prior=0.0)
    assert sure.competence_information("t", belief, pair_a[0], pair_b[0])[0] == pytest.approx(0.0)
