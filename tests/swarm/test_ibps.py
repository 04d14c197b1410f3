"""IBPS: the integrated noise model, the particle posterior, and query selection."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy import integrate

from swarm.learners.ibps import (
    IBPS,
    DeltaMixtureModel,
    UniformDeltaModel,
    likelihood,
    log_likelihood,
    piecewise_likelihood,
)

# ------------------------------------------------------------------------------------- likelihood


def _integrated(z: float, M: float) -> float:
    """(1/M) int_0^M P_N(z | delta) d delta by quadrature, split at the kink delta = |z|."""
    f = lambda delta: piecewise_likelihood(z, delta) / M  # noqa: E731
    if 0.0 < abs(z) < M:
        a, _ = integrate.quad(f, 0.0, abs(z), epsabs=1e-13, epsrel=1e-12)
        b, _ = integrate.quad(f, abs(z), M, epsabs=1e-13, epsrel=1e-12)
        return a + b
    value, _ = integrate.quad(f, 0.0, M, epsabs=1e-13, epsrel=1e-12)
    return value


@pytest.mark.parametrize("M", [0.3, 1.0, 7.0])
def test_closed_form_equals_integral_over_delta(M: float) -> None:
    zs = np.concatenate(
        [np.linspace(-2 * M, 2 * M, 81), M * np.array([1e-9, -1e-6, 0.999, -0.999])]
    )
    closed = likelihood(zs, M)
    reference = np.array([_integrated(float(z), M) for z in zs])
    np.testing.assert_allclose(closed, reference, rtol=0.0, atol=1e-6)


def test_hand_values() -> None:
    # t = z / M = 1/e: 1/2 + (t / 2)(1 - ln t) = 1/2 + 1/e.
    assert likelihood(2.0 / math.e, 2.0) == pytest.approx(0.5 + 1.0 / math.e, abs=1e-15)
    assert likelihood(0.0, 1.0) == 0.5
    assert likelihood(1.0, 1.0) == 1.0
    assert likelihood(-1.0, 1.0) == 0.0
    assert likelihood(3.0, 1.0) == 1.0
    # z = M / 4: 1/2 + (1/8)(1 + ln 4).
    assert likelihood(0.25, 1.0) == pytest.approx(0.5 + (1 + math.log(4)) / 8, abs=1e-15)


def test_symmetry_and_monotonicity() -> None:
    z = np.linspace(-3.0, 3.0, 20001)
    p = likelihood(z, 2.0)
    np.testing.assert_allclose(likelihood(-z, 2.0), 1.0 - p, rtol=0.0, atol=1e-15)
    assert np.all(np.diff(p) >= 0.0)
    inside = np.abs(z) < 2.0
    assert np.all(np.diff(p[inside]) > 0.0)  # strictly increasing where the noise acts
    assert np.all((p >= 0.0) & (p <= 1.0))


def test_lower_tail_is_accurate_relative_to_its_size() -> None:
    # P_N(-(1 - eps) M) ~ eps^2 / 4: the series branch must keep relative accuracy there.
    M = 1.0
    for eps in (0.3, 0.1, 0.09, 1e-2, 1e-3, 1e-5):
        a = 1.0 - eps
        ref, _ = integrate.quad(
            lambda d, a=a: 0.5 - a / (2 * d), a, M, epsabs=0.0, epsrel=1e-13
        )  # (1/M) int_a^M (1/2 - a / (2 delta)) d delta
        assert likelihood(-a, M) == pytest.approx(ref, rel=1e-9)


def test_extreme_arguments() -> None:
    z = np.array([1e300, -1e300, 5e-324, -5e-324, np.inf, -np.inf, 0.0, 1e-300])
    p = likelihood(z, 1.0)
    np.testing.assert_array_equal(p, [1.0, 0.0, 0.5, 0.5, 1.0, 0.0, 0.5, 0.5])
    assert likelihood(1.0, 1e300) == pytest.approx(0.5, abs=1e-290)
    assert likelihood(1e-300, 1e-300) == 1.0
    assert likelihood(-1e-300, 1e-300) == 0.0
    ll = log_likelihood(z, 1.0)
    assert np.all(np.isfinite(ll))
    assert log_likelihood(-1e6, 1.0) == pytest.approx(math.log(1e-12))
    assert log_likelihood(1e6, 1.0) == 0.0
    assert log_likelihood(-0.5, 1.0) == pytest.approx(math.log(likelihood(-0.5, 1.0)), rel=1e-14)
    assert log_likelihood(-2.0, 1.0, floor=1e-3) == pytest.approx(math.log(1e-3))


def test_piecewise_model_hand_values() -> None:
    np.testing.assert_array_equal(
        piecewise_likelihood(np.array([-2.0, -0.5, 0.0, 0.5, 2.0]), 1.0),
        [0.0, 0.25, 0.5, 0.75, 1.0],
    )
    np.testing.assert_array_equal(
        piecewise_likelihood(np.array([-1e-9, 0.0, 1e-9]), 0.0), [0, 0.5, 1]
    )


def test_likelihood_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match=re.escape("M must be a finite positive number, got 0")):
        likelihood(0.1, 0)
    with pytest.raises(ValueError, match=re.escape("M must be a finite positive number, got -1.0")):
        likelihood(0.1, -1.0)
    with pytest.raises(ValueError, match=re.escape("M must be a finite positive number, got inf")):
        likelihood(0.1, math.inf)
    with pytest.raises(ValueError, match=re.escape("z must not contain NaN")):
        likelihood(np.array([0.0, np.nan]), 1.0)
    with pytest.raises(ValueError, match=re.escape("delta must be a finite number >= 0, got -0.1")):
        piecewise_likelihood(0.0, -0.1)
    with pytest.raises(ValueError, match=re.escape("floor must be in (0, 0.5], got 0.0")):
        log_likelihood(0.0, 1.0, floor=0.0)


# -------------------------------------------------------------------------------- response models


def test_uniform_model_is_the_closed_form() -> None:
    z = np.linspace(-2.0, 2.0, 101)
    np.testing.assert_array_equal(UniformDeltaModel(1.5).prob(z), likelihood(z, 1.5))
    np.testing.assert_array_equal(UniformDeltaModel(1.5).log_prob(z), log_likelihood(z, 1.5))


def test_mixture_model_equals_brute_force_sum() -> None:
    rng = np.random.default_rng(3)
    deltas = np.array([0.0, 0.1, 0.25, 0.5, 1.0])
    probs = rng.random(5)
    probs /= probs.sum()
    model = DeltaMixtureModel(deltas, probs, p_random=0.2)
    z = np.concatenate([np.linspace(-1.5, 1.5, 301), deltas, -deltas])
    brute = sum(q * piecewise_likelihood(z, d) for q, d in zip(probs, deltas, strict=True))
    np.testing.assert_allclose(model.prob(z), 0.1 + 0.8 * brute, rtol=0.0, atol=1e-14)
    single = DeltaMixtureModel([0.4], [1.0])
    np.testing.assert_allclose(single.prob(z), piecewise_likelihood(z, 0.4), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(
        DeltaMixtureModel([0.0], [1.0]).prob([-1e-9, 0.0, 2.0]), [0, 0.5, 1]
    )
    np.testing.assert_array_equal(
        DeltaMixtureModel([0.3], [1.0], 1.0).prob([-5.0, 5.0]), [0.5, 0.5]
    )


def test_fine_mixture_approaches_uniform_model() -> None:
    g = 4000
    deltas = (np.arange(g) + 0.5) / g  # midpoints of [0, 1]
    model = DeltaMixtureModel(deltas, np.ones(g))
    z = np.linspace(-1.2, 1.2, 97)
    np.testing.assert_allclose(model.prob(z), likelihood(z, 1.0), rtol=0.0, atol=1e-3)


def test_mixture_model_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match=re.escape("deltas and probs must be non-empty")):
        DeltaMixtureModel([0.1, 0.2], [1.0])
    with pytest.raises(ValueError, match=re.escape("deltas must be finite and >= 0")):
        DeltaMixtureModel([-0.1], [1.0])
    with pytest.raises(ValueError, match=re.escape("p_random must be in [0, 1], got 1.5")):
        DeltaMixtureModel([0.1], [1.0], 1.5)


# -------------------------------------------------------------------------------- the posterior


def _teacher_answers(
    w_star: np.ndarray, phi: np.ndarray, n_pairs: int, M_E: float | None, rng: np.random.Generator
) -> np.ndarray:
    """(n_pairs, 2) winner/loser indices; M_E None: noiseless, else delta ~ U[0, M_E] per answer."""
    out = []
    for _ in range(n_pairs):
        i, j = rng.choice(phi.shape[0], size=2, replace=False)
        z = float((phi[i] - phi[j]) @ w_star)
        p = float(z > 0) if M_E is None else piecewise_likelihood(z, rng.uniform(0.0, M_E))
        out.append((i, j) if rng.random() < p else (j, i))
    return np.array(out)


def _cosine(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


@pytest.mark.parametrize(("d", "M_E"), [(3, None), (5, None), (3, 0.5), (5, 0.5)])
def test_posterior_mean_converges_to_true_weights(d: int, M_E: float | None) -> None:
    rng = np.random.default_rng(10 + d)
    w_star = rng.standard_normal(d)
    w_star /= np.linalg.norm(w_star)
    phi = rng.standard_normal((30, d))
    prefs = _teacher_answers(w_star, phi, 60, M_E, rng)
    model = IBPS(n_particles=4000, M=0.5, random_state=1).fit(phi, prefs)
    prior_cos = _cosine(IBPS(n_particles=4000, random_state=1).initialize(d=d).mean_, w_star)
    assert _cosine(model.mean_, w_star) > 0.9
    assert abs(prior_cos) < 0.9  # the prior alone does not already point there
    assert model.n_resamples_ > 0 and model.n_rejuvenations_ == model.n_resamples_
    assert np.all(np.isfinite(model.log_weights_))
    assert np.exp(model.log_weights_).sum() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("prior", ["sphere", "ball"])
def test_other_priors_converge_and_respect_their_support(prior: str) -> None:
    rng = np.random.default_rng(4)
    d = 4
    w_star = rng.standard_normal(d)
    phi = rng.standard_normal((30, d))
    prefs = _teacher_answers(w_star, phi, 60, None, rng)
    model = IBPS(n_particles=3000, M=0.3, prior=prior, prior_scale=2.0, random_state=0)
    model.fit(phi, prefs)
    norms = np.linalg.norm(model.particles_, axis=1)
    if prior == "sphere":
        np.testing.assert_allclose(norms, 2.0, rtol=1e-12)
    else:
        assert norms.max() <= 2.0
    assert _cosine(model.mean_, w_star) > 0.9


def test_fit_equals_sequential_updates() -> None:
    rng = np.random.default_rng(5)
    phi = rng.standard_normal((12, 3))
    prefs = _teacher_answers(np.array([1.0, -0.5, 0.2]), phi, 15, 0.3, rng)
    ties = np.array([[0, 1], [2, 3]])
    fitted = IBPS(n_particles=500, M=0.4, random_state=7).fit(phi, prefs, ties=ties)
    seq = IBPS(n_particles=500, M=0.4, random_state=7).initialize(d=3)
    for i, j in prefs:
        seq.update(phi[i], phi[j])
    for i, j in ties:
        seq.update_tie(phi[i], phi[j])
    np.testing.assert_array_equal(fitted.particles_, seq.particles_)
    np.testing.assert_array_equal(fitted.log_weights_, seq.log_weights_)
    assert fitted.constraints_.shape == (17, 3)
    np.testing.assert_array_equal(fitted.is_tie_, [False] * 15 + [True, True])


def test_update_reweights_by_the_likelihood() -> None:
    particles = np.array([[1.0, 0.0], [0.0, 1.0], [0.3, 0.3], [-1.0, 2.0]])
    model = IBPS(M=2.0, ess_threshold=0.0, random_state=0).initialize(particles=particles)
    a, b = np.array([1.0, 0.0]), np.array([0.0, 0.5])
    model.update(a, b)
    z = particles @ (a - b)  # the last particle has z = -2 <= -M: its likelihood is floored
    raw = np.log(np.maximum(likelihood(z, 2.0), 1e-12))
    assert raw[3] == pytest.approx(math.log(1e-12))
    expected = raw - np.log(np.exp(raw).sum())
    np.testing.assert_allclose(model.log_weights_, expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(model.loglik_, raw, rtol=0, atol=1e-14)
    w = np.exp(expected)
    assert model.ess_ == pytest.approx(1.0 / np.sum(w * w), rel=1e-12)
    np.testing.assert_allclose(model.mean_, w @ particles, rtol=0, atol=1e-14)


def test_verdicts_ties_and_skips() -> None:
    particles = np.array([[0.0], [2.0], [0.5]])
    tie = IBPS(M=1.0, ess_threshold=0.0).initialize(particles=particles)
    tie.update_answer([1.0], [0.0], "tie")
    # Half a vote each way: z = 0 -> ln(1/2); z = 2 >= M -> 0.5 ln(floor); z = 0.5.
    lo = likelihood(-0.5, 1.0)
    raw = np.array([math.log(0.5), 0.5 * math.log(1e-12), 0.5 * (math.log(lo) + math.log(1 - lo))])
    np.testing.assert_allclose(tie.loglik_, raw, rtol=0, atol=1e-13)
    skip = IBPS(M=1.0, ess_threshold=0.0).initialize(particles=particles)
    skip.update_answer([1.0], [0.0], "skip")
    assert skip.n_updates_ == 0 and skip.constraints_.shape == (0, 1)
    np.testing.assert_array_equal(skip.log_weights_, np.full(3, -math.log(3)))
    via_b = IBPS(M=1.0, ess_threshold=0.0).initialize(particles=particles)
    via_b.update_answer([1.0], [0.0], "b")
    direct = IBPS(M=1.0, ess_threshold=0.0).initialize(particles=particles)
    direct.update([0.0], [1.0])
    np.testing.assert_array_equal(via_b.log_weights_, direct.log_weights_)


def test_random_teacher_model_leaves_the_posterior_unchanged() -> None:
    model = IBPS(n_particles=200, M=0.5, ess_threshold=0.0, random_state=2).initialize(d=3)
    before = model.log_weights_.copy()
    random_teacher = DeltaMixtureModel([0.1], [1.0], p_random=1.0)
    model.update([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], response_model=random_teacher)
    np.testing.assert_allclose(model.log_weights_, before, rtol=0, atol=1e-14)
    expert = DeltaMixtureModel([0.0], [1.0])  # noiseless: violating particles drop to the floor
    model.update([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], response_model=expert)
    good = model.particles_[:, 0] > model.particles_[:, 1]
    half = math.log(0.5)  # the random answer cost every particle the same ln(1/2)
    np.testing.assert_allclose(model.loglik_[good], half, rtol=0, atol=1e-15)
    np.testing.assert_allclose(model.loglik_[~good], half + math.log(1e-12), rtol=1e-14)


def test_weights_stay_finite_for_extreme_gaps() -> None:
    model = IBPS(n_particles=1000, M=1.0, ess_threshold=0.0, random_state=3).initialize(d=2)
    big = np.array([1e6, 0.0])
    model.update(big, np.zeros(2))  # z = 1e6 w_0: the w_0 < 0 half falls to the floor
    assert np.all(np.isfinite(model.log_weights_))
    assert model.ess_ == pytest.approx(np.sum(model.particles_[:, 0] > 0), rel=1e-9)
    model.update(np.zeros(2), big)  # now every particle has violated one answer
    assert np.all(np.isfinite(model.log_weights_))
    assert model.ess_ == pytest.approx(1000.0, rel=1e-9)
    np.testing.assert_allclose(model.loglik_, math.log(1e-12))


def test_ess_counters() -> None:
    rng = np.random.default_rng(6)
    phi = rng.standard_normal((10, 3))
    prefs = _teacher_answers(np.array([1.0, 0.5, -0.5]), phi, 12, None, rng)
    never = IBPS(n_particles=300, ess_threshold=0.0, random_state=0).fit(phi, prefs)
    assert never.n_resamples_ == 0 and never.n_rejuvenations_ == 0
    assert never.ess_ < 300 and math.isnan(never.acceptance_rate_)
    always = IBPS(n_particles=300, ess_threshold=1.0, random_state=0).fit(phi, prefs)
    assert always.n_resamples_ == 12 and always.n_rejuvenations_ == 12
    assert always.ess_ == 300.0 and 0.0 < always.acceptance_rate_ <= 1.0
    no_moves = IBPS(n_particles=300, ess_threshold=1.0, n_rejuvenation_moves=0, random_state=0)
    no_moves.fit(phi, prefs)
    assert no_moves.n_resamples_ == 12 and no_moves.n_rejuvenations_ == 0
    # Without moves resampling only duplicates; rejuvenation restores distinct particles.
    assert len(np.unique(no_moves.particles_, axis=0)) < 150
    assert len(np.unique(always.particles_, axis=0)) > 150
    hand = IBPS().initialize(particles=np.eye(3), weights=[1.0, 1.0, 2.0])
    assert hand.ess_ == pytest.approx(8.0 / 3.0, rel=1e-12)


def test_rejuvenation_targets_the_posterior() -> None:
    # d = 1, prior N(0, 1), one answer under the uniform-delta model: posterior mean by quadrature.
    M, n = 1.0, 20_000
    model = IBPS(n_particles=n, M=M, ess_threshold=1.0, n_rejuvenation_moves=20, random_state=8)
    model.initialize(d=1).update([1.0], [0.0])
    dens = lambda w: math.exp(-0.5 * w * w) * likelihood(w, M)  # noqa: E731
    z0, _ = integrate.quad(dens, -12, 12, points=[-1, 0, 1])
    m1, _ = integrate.quad(lambda w: w * dens(w), -12, 12, points=[-1, 0, 1])
    m2, _ = integrate.quad(lambda w: w * w * dens(w), -12, 12, points=[-1, 0, 1])
    mean, sd = m1 / z0, math.sqrt(m2 / z0 - (m1 / z0) ** 2)
    assert model.n_rejuvenations_ == 1
    # 20 moves leave the particles close to independent: 5 standard errors of n draws, doubled.
    assert model.mean_[0] == pytest.approx(mean, abs=10 * sd / math.sqrt(n))
    # Relative standard error of a standard deviation is 1 / sqrt(2 n): 5 of them, doubled.
    assert float(np.std(model.particles_[:, 0])) == pytest.approx(sd, rel=10 / math.sqrt(2 * n))


def test_log_target_is_prior_plus_constraints() -> None:
    model = IBPS(M=1.0, prior_scale=2.0).initialize(particles=np.zeros((2, 2)))
    model.update([1.0, 0.0], [0.0, 0.0]).update_tie([0.0, 1.0], [0.0, 0.0])
    w = np.array([[0.5, -0.2], [3.0, 1.5]])
    expected = -0.5 * np.sum(w * w, axis=1) / 4.0
    expected += np.log(likelihood(w[:, 0], 1.0))
    lo = likelihood(-np.abs(w[:, 1]), 1.0)
    expected += 0.5 * (np.log(np.maximum(lo, 1e-12)) + np.log(1 - lo))
    np.testing.assert_allclose(model.log_target(w), expected, rtol=1e-13)


# -------------------------------------------------------------------------------- query selection


def _two_hypotheses(M: float) -> IBPS:
    """Equal belief in w = (1, 0) and w = (0, 1)."""
    return IBPS(M=M).initialize(particles=np.array([[1.0, 0.0], [0.0, 1.0]]))


def test_epu_prefers_the_informative_pair() -> None:
    model = _two_hypotheses(M=0.1)
    e1, e2, mid = np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([0.5, 0.5])
    cands = np.stack([e1, e2, mid])
    # Informative: the answer reveals w; EU* = 1 after either answer, each with probability 1/2.
    # Uninformative (mid vs mid): nothing learned, EU* = 1/2 either way.
    epu = model.epu(np.stack([e1, mid]), np.stack([e2, mid]), candidates_for_max=cands)
    np.testing.assert_allclose(epu, [1.0, 0.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(model.eus(np.stack([e1, mid]), mid), [0.75, 0.5], atol=1e-15)
    np.testing.assert_allclose(model.eus(e1, e2), [1.0], atol=1e-15)
    np.testing.assert_allclose(model.prob_prefer(e1, e2), [0.5], atol=1e-15)
    np.testing.assert_allclose(model.expected_utility(cands), [0.5, 0.5, 0.5], atol=1e-15)


def test_epu_under_noise_is_hand_computable() -> None:
    # With M = 4 the answer about (e1, e2) is right with probability F = P_N(1), so EPU = F.
    model = _two_hypotheses(M=4.0)
    f = 0.5 + (1.0 / 8.0) * (1.0 + math.log(4.0))
    e1, e2 = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    np.testing.assert_allclose(model.epu(e1, e2), [f], rtol=0, atol=1e-15)
    assert f == pytest.approx(float(likelihood(1.0, 4.0)), abs=1e-15)
    np.testing.assert_allclose(model.prob_prefer(e1, e2), [0.5], atol=1e-15)


def test_epu_with_noiseless_model_equals_eus() -> None:
    rng = np.random.default_rng(9)
    model = IBPS(n_particles=500, random_state=1).initialize(d=4)
    phi = rng.standard_normal((30, 4))
    prefs = _teacher_answers(np.ones(4), phi, 5, None, rng)
    model.fit(phi, prefs)
    a, b = rng.standard_normal((8, 4)), rng.standard_normal((8, 4))
    noiseless = DeltaMixtureModel([0.0], [1.0])
    np.testing.assert_allclose(
        model.epu(a, b, response_model=noiseless), model.eus(a, b), rtol=1e-12
    )
    # Adding candidates to the max can only raise EPU; the noisy model can only lower it.
    assert np.all(
        model.epu(a, b, candidates_for_max=phi, response_model=noiseless) >= model.eus(a, b)
    )
    assert np.all(model.epu(a, b) <= model.eus(a, b) + 1e-12)


# -------------------------------------------------------------------------------- bad input


def test_ibps_rejects_bad_input() -> None:
    phi = np.zeros((4, 3))
    with pytest.raises(ValueError, match=re.escape("M must be a finite positive number, got 0")):
        IBPS(M=0).fit(phi, [[0, 1]])
    for bad in (1.5, "0.5", True):  # a string was parsed by float(), True taken as 1
        with pytest.raises(
            ValueError, match=re.escape(f"ess_threshold must be a number in [0, 1], got {bad!r}")
        ):
            IBPS(ess_threshold=bad).initialize(d=3)
    for bad in (None, "0.1", False):  # None was float()'s TypeError
        with pytest.raises(
            ValueError, match=re.escape(f"floor must be a number in (0, 0.5], got {bad!r}")
        ):
            IBPS(likelihood_floor=bad).initialize(d=3)
    ok = IBPS(ess_threshold=np.float32(0.5), likelihood_floor=np.float64(0.01)).initialize(d=3)
    assert ok.particles_.shape[1] == 3 and float(ok.ess_threshold) == 0.5
    assert float(ok.likelihood_floor) == 0.01
    with pytest.raises(ValueError, match=re.escape("prior must be one of")):
        IBPS(prior="laplace").initialize(d=3)
    with pytest.raises(ValueError, match=re.escape("n_particles must be an int >= 2, got 1")):
        IBPS(n_particles=1).initialize(d=3)
    with pytest.raises(ValueError, match=re.escape("preferences must have shape (m, 2), got (3,)")):
        IBPS().fit(phi, [0, 1, 2])
    with pytest.raises(
        ValueError, match=re.escape("preferences indices must be in [0, 4), got [0, 4]")
    ):
        IBPS().fit(phi, [[0, 4]])
    with pytest.raises(ValueError, match=re.escape("descriptors must be finite (no NaN or inf)")):
        IBPS().fit(np.full((4, 3), np.nan), [[0, 1]])
    with pytest.raises(ValueError, match=re.escape("response_models must have 1 entries")):
        IBPS().fit(phi, [[0, 1]], response_models=[None, None])
    model = IBPS(n_particles=10).initialize(d=3)
    with pytest.raises(ValueError, match=re.escape("phi_loser must have shape (3,), got (4,)")):
        model.update(np.ones(3), np.ones(4))
    with pytest.raises(ValueError, match=re.escape("phi_winner must have shape (3,), got (2, 3)")):
        model.update(np.ones((2, 3)), np.ones(3))
    with pytest.raises(ValueError, match=re.escape("phi_winner must be finite (no NaN or inf)")):
        model.update(np.array([np.nan, 0.0, 0.0]), np.ones(3))
    with pytest.raises(ValueError, match=re.escape("verdict must be one of")):
        model.update_answer(np.ones(3), np.ones(3), "A")
    with pytest.raises(
        ValueError, match=re.escape("phi_a must have shape (k, 3) or (3,), got (2,)")
    ):
        model.epu(np.ones(2), np.ones(3))
    with pytest.raises(ValueError, match=re.escape("phi_a and phi_b must have the same number")):
        model.prob_prefer(np.ones((2, 3)), np.ones((3, 3)))
    with pytest.raises(ValueError, match=re.escape("IBPS has no posterior yet")):
        IBPS().expected_utility(np.ones(3))
    assert model.n_updates_ == 0  # nothing rejected above changed the posterior
