from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.stats import binom

from scenarios.mdps.feature_grid import FeatureGrid, FeatureGridConfig, sample_l1_sphere
from swarm.safety.birl import (
    PolicyWalkBIRL,
    demo_log_likelihood,
    demo_pairs,
    expected_value_difference,
    syed_schapire_bound,
    syed_schapire_demos_needed,
    value_at_risk,
    var_order_index,
    var_upper_bound,
)


def test_likelihood_by_hand_two_states_two_actions():
    q = np.array([[1.0, 0.0], [0.5, 2.0]])
    demos = np.array([[0, 0], [1, 0], [1, 0]])
    c = 2.0
    # state 0, action 0: 2 - log(e^2 + e^0); state 1, action 0 (twice): 1 - log(e^1 + e^4)
    expected = (2.0 - math.log(math.e**2 + 1.0)) + 2.0 * (1.0 - math.log(math.e + math.e**4))
    assert demo_log_likelihood(q, demos, c) == pytest.approx(expected, rel=1e-12)
    assert demo_log_likelihood(q, np.zeros((0, 2), dtype=int), c) == 0.0
    # large c: the log-likelihood of an optimal action -> 0, of a worse one -> -c * gap
    assert demo_log_likelihood(q, np.array([[1, 0]]), 1e3) == pytest.approx(-1.5e3, rel=1e-9)


def test_demo_pairs_remove_duplicates_in_order():
    states = np.array([[3, 1, 3, 1], [2, 3, 3, 3]])
    actions = np.array([[0, 2, 0, 2], [1, 0, 0, 1]])
    np.testing.assert_array_equal(demo_pairs(states, actions), [[3, 0], [1, 2], [2, 1], [3, 1]])
    assert demo_pairs(states, actions, remove_duplicates=False).shape == (8, 2)


def test_var_order_statistics_by_hand():
    # binomial: 1 - 0.95^59 = 0.9515 >= 0.95 > 1 - 0.95^58 = 0.9490
    assert var_order_index(59, 0.95, 0.05) == 59
    with pytest.raises(ValueError, match=re.escape("58 samples are too few")):
        var_order_index(58, 0.95, 0.05)
    # the paper's normal approximation: ceil(95 + 1.6449 * sqrt(4.75) - 0.5) = ceil(98.085) = 99
    assert var_order_index(100, 0.95, 0.05, method="normal") == 99
    # the exact binomial index for n = 100: smallest k with P(Bin(100, .95) <= k - 1) >= .95
    k = var_order_index(100, 0.95, 0.05)
    assert binom.cdf(k - 1, 100, 0.95) >= 0.95 > binom.cdf(k - 2, 100, 0.95)
    z = np.arange(1.0, 101.0)[::-1]
    assert value_at_risk(z, 0.95) == 95.0  # inf{z : F_N(z) >= .95}
    assert value_at_risk(z, 0.951) == 96.0
    assert var_upper_bound(z, 0.95, 0.05) == float(k)
    assert var_upper_bound(z, 0.95, 0.05, method="normal") == 99.0


def test_var_bound_coverage_on_iid_samples():
    # Z ~ U(0, 1): nu_0.9 = 0.9. The bound Z_(k) >= 0.9 exactly when fewer than k samples are
    # below 0.9, i.e. with probability P(Bin(n, 0.9) <= k - 1): check the rate within 5 SE.
    rng = np.random.default_rng(0)
    n, trials, alpha, delta = 80, 2000, 0.9, 0.1
    z = rng.random((trials, n))
    hits = np.array([var_upper_bound(row, alpha, delta) >= alpha for row in z])
    k = var_order_index(n, alpha, delta)
    p = binom.cdf(k - 1, n, alpha)
    assert p >= 1 - delta
    assert abs(hits.mean() - p) <= 5 * math.sqrt(p * (1 - p) / trials)


def test_syed_schapire_bound_and_demos_needed():
    # eq. 28 with m = 1, gamma = 0.95, k = 8: delta = 0.05 gives 60 sqrt(2 ln 320) = 203.79;
    # the paper's Table 1 value 142.59 is what delta = 0.95 gives (60 sqrt(2 ln(16 / 0.95)))
    assert syed_schapire_bound(1, 0.95, 8, 0.05) == pytest.approx(
        60 * math.sqrt(2 * math.log(320)), rel=1e-12
    )
    assert syed_schapire_bound(1, 0.95, 8, 0.95) == pytest.approx(142.59, abs=0.005)
    assert syed_schapire_bound(5, 0.95, 8, 0.95) == pytest.approx(63.77, abs=0.005)
    for eps in (0.5, 3.0, 40.0):
        m = syed_schapire_demos_needed(eps, 0.9, 4, 0.05)
        assert syed_schapire_bound(m, 0.9, 4, 0.05) <= eps
        if m > 1:
            assert syed_schapire_bound(m - 1, 0.9, 4, 0.05) > eps


@pytest.fixture(scope="module")
def grid() -> FeatureGrid:
    return FeatureGrid.random(FeatureGridConfig(p_success=0.9), np.random.default_rng(4))


def test_evd_is_zero_for_the_optimal_policy_and_exact_otherwise(grid):
    _, _, pi = grid.value_iteration(tol=1e-12)
    assert abs(expected_value_difference(grid, pi)) < 1e-9
    uniform = np.full((grid.n_states, 4), 0.25)
    v_star, _, _ = grid.policy_iteration()
    expected = grid.start @ v_star - grid.expected_value(uniform)
    assert expected > 0.1
    assert expected_value_difference(grid, uniform) == pytest.approx(expected, abs=1e-9)


def test_mcmc_matches_the_exact_posterior_of_a_two_feature_task():
    # k = 2: the L1 circle is 4 segments w = (s1 u, s2 (1 - u)), u ~ U(0, 1) under the prior, so
    # the posterior expectation is a 1-d integral per segment (midpoint rule)
    phi = np.eye(2)[[0, 1, 0, 1, 0, 0]]
    g = FeatureGrid(3, 2, phi, np.array([-0.3, 0.7]), np.array([0, 2]), 1.0, 0.8)
    _, _, pi = g.policy_iteration()
    demos = np.array([[0, pi[0]], [2, pi[2]], [5, pi[5]]])
    c = 2.0
    u = (np.arange(250) + 0.5) / 250
    ws = np.array([[s1 * x, s2 * (1 - x)] for s1 in (-1, 1) for s2 in (-1, 1) for x in u])
    lik = np.exp([demo_log_likelihood(g.policy_iteration(w)[1], demos, c) for w in ws])
    gap = ws[:, 1] - ws[:, 0]  # the likelihood depends on w only through w_1 - w_0 here
    exact_mean = lik @ gap / lik.sum()
    exact_p = lik @ (gap > 0) / lik.sum()
    birl = PolicyWalkBIRL(c=c, n_samples=3000, step=1.0, burn=200, thin=2)
    birl.fit(g, demos, np.random.default_rng(0))
    s = birl.samples_[:, 1] - birl.samples_[:, 0]
    for stat, exact in ((s, exact_mean), (s > 0, exact_p)):
        batches = stat.reshape(20, -1).mean(axis=1)  # batch means: SE under autocorrelation
        se = batches.std(ddof=1) / math.sqrt(20)
        assert abs(stat.mean() - exact) <= 5 * se, (stat.mean(), exact, se)
    assert 0.2 < birl.acceptance_rate_ < 0.9
    np.testing.assert_allclose(np.abs(birl.samples_).sum(axis=1), 1.0)


def _centered(w: np.ndarray) -> np.ndarray:
    """Unit vectors of ``w - mean(w)``: with one-hot features and no terminal state, adding a
    constant to every weight changes no policy, so only this direction is identifiable."""
    w = w - w.mean(axis=-1, keepdims=True)
    return w / np.linalg.norm(w, axis=-1, keepdims=True)


def test_posterior_concentrates_near_true_w_with_many_optimal_demos():
    cfg = FeatureGridConfig(width=5, height=5, n_features=3)
    g = FeatureGrid.random(cfg, np.random.default_rng(11))
    _, _, pi = g.policy_iteration()
    demos = np.stack([np.arange(g.n_states), pi], axis=1)  # the optimal action everywhere
    rng = np.random.default_rng(1)
    birl = PolicyWalkBIRL(c=100.0, n_samples=300, step=0.3, burn=300, thin=2).fit(g, demos, rng)
    # prior: the identifiable direction is uniform-ish, mean cosine 0 (checked by Monte Carlo)
    prior_cos = _centered(sample_l1_sphere(3, rng, size=20_000)) @ _centered(g.weights)
    assert abs(prior_cos.mean()) < 5 * prior_cos.std() / math.sqrt(20_000)
    post_cos = _centered(birl.samples_) @ _centered(g.weights)
    assert post_cos.mean() > 0.8, post_cos.mean()
    # nearly every posterior sample makes every demonstrated action optimal (w in the BEC)
    in_bec = []
    for w in birl.samples_:
        q = g.policy_iteration(w)[1]
        in_bec.append(np.all(q[demos[:, 0], demos[:, 1]] >= q.max(axis=1) - 1e-3))
    assert np.mean(in_bec) >= 0.95
    # and the optimal policy's 0.95-VaR EVD bound is small next to a uniform policy's true EVD
    uniform = np.full((g.n_states, 4), 0.25)
    bound = var_upper_bound(birl.evd_samples(g, pi), 0.95, 0.05)
    assert 0.0 <= bound < 0.05 * expected_value_difference(g, uniform)


def softmax_demos(g: FeatureGrid, c: float, horizon: int, rng: np.random.Generator) -> np.ndarray:
    """Trajectories of the softmax demonstrator BIRL assumes, from every start state, every pair
    kept (with duplicates removed the likelihood would not be that of the data generated)."""
    _, q, _ = g.policy_iteration()
    p = np.exp(c * (q - q.max(axis=1, keepdims=True)))
    pol = p / p.sum(axis=1, keepdims=True)
    runs = [g.rollout(pol, int(s0), horizon, rng) for s0 in g.start_states]
    states = np.stack([r[0] for r in runs])
    return demo_pairs(states, np.stack([r[1] for r in runs]), remove_duplicates=False)


def test_var_bound_covers_the_true_evd_on_seeded_tasks():
    # Tasks drawn from the prior with demos from the assumed softmax demonstrator: the true w is
    # then a posterior draw, so the posterior 0.95-quantile of the EVD covers the true EVD with
    # probability 0.95, and the (1 - delta) upper bound on that quantile with at least that. 80
    # tasks, and the count must reach the binomial(80, 0.95) 0.1 % quantile (69): a plain
    # 0.8-quantile (covering with probability 0.8, mean 64) passes that with probability 10 %.
    from scipy.stats import binom

    cfg = FeatureGridConfig(width=4, height=4, n_features=3, n_starts=2, p_success=0.9)
    rng = np.random.default_rng(2024)
    c, tasks, covered = 10.0, 80, 0
    for _ in range(tasks):
        g = FeatureGrid.random(cfg, rng)
        demos = softmax_demos(g, c, 6, rng)
        # the evaluation policy: optimal for a perturbed reward
        w_eval = g.weights + 0.5 * rng.standard_normal(3)
        pi_eval = g.policy_iteration(w_eval)[2]
        birl = PolicyWalkBIRL(c=c, n_samples=200, step=0.5, burn=100, thin=2).fit(g, demos, rng)
        bound = var_upper_bound(birl.evd_samples(g, pi_eval), 0.95, 0.05)
        covered += bound >= expected_value_difference(g, pi_eval) - 1e-9
    assert covered >= binom.ppf(1e-3, tasks, 0.95)


def test_bad_inputs_raise_with_expected_and_got(grid):
    with pytest.raises(ValueError, match=re.escape("demos must have shape (n, 2)")):
        demo_log_likelihood(np.zeros((2, 2)), np.zeros(3, dtype=int), 1.0)
    with pytest.raises(ValueError, match=re.escape("demo actions must be in [0, 2), got [2, 2]")):
        demo_log_likelihood(np.zeros((2, 2)), np.array([[0, 2]]), 1.0)
    with pytest.raises(ValueError, match=re.escape("c must be a finite number > 0, got 0.0")):
        demo_log_likelihood(np.zeros((2, 2)), np.array([[0, 1]]), 0.0)
    with pytest.raises(ValueError, match=re.escape("method must be one of ('binomial', 'normal')")):
        var_upper_bound(np.arange(100.0), 0.95, 0.05, method="bootstrap")
    with pytest.raises(ValueError, match=re.escape("alpha must be in (0, 1), got 1.0")):
        value_at_risk(np.arange(10.0), 1.0)
    with pytest.raises(ValueError, match=re.escape("n_samples must be an int >= 1, got 0")):
        PolicyWalkBIRL(n_samples=0).fit(grid, np.array([[0, 0]]), np.random.default_rng(0))
    with pytest.raises(ValueError, match=re.escape("not fitted")):
        PolicyWalkBIRL().evd_samples(grid, np.zeros(grid.n_states, dtype=int))
    with pytest.raises(ValueError, match=re.escape("m must be an int >= 1, got 0")):
        syed_schapire_bound(0, 0.9, 4, 0.05)


def test_evd_samples_refuse_another_world(grid):
    demos = np.array([[0, int(grid.policy_iteration()[2][0])]])
    birl = PolicyWalkBIRL(n_samples=5, burn=0, thin=1).fit(grid, demos, np.random.default_rng(0))
    pi = grid.policy_iteration()[2]
    # the same world with other weights is fine (the weights are never used)
    same = grid.with_weights(-grid.weights)
    np.testing.assert_array_equal(birl.evd_samples(same, pi), birl.evd_samples(grid, pi))
    other = FeatureGrid.random(FeatureGridConfig(p_success=0.9), np.random.default_rng(5))
    with pytest.raises(ValueError, match="needs the world the posterior was fitted on"):
        birl.evd_samples(other, pi)


def test_evd_of_an_optimal_policy_is_zero_not_round_off_below():
    """Another optimal policy (ties broken the other way) can be valued above V* by about 1e-16;
    its EVD is then exactly 0, while a policy that is truly worse still has EVD > 0."""
    from scenarios.mdps.feature_grid import FeatureGrid, FeatureGridConfig
    from swarm.safety.birl import expected_value_difference

    below = 0
    for seed in range(10):
        g = FeatureGrid.random(
            FeatureGridConfig(5, 5, 5, 25, 1.0, 0.9), np.random.default_rng(seed)
        )
        v, q, pi = g.policy_iteration()
        alt = pi.copy()
        ties = (np.abs(q - v[:, None]) < 1e-12) & (np.arange(g.n_actions) != pi[:, None])
        for s_, a in zip(*np.nonzero(ties), strict=True):
            alt[s_] = a
        below += float(g.start @ v) - g.expected_value(alt, g.weights) < 0.0
        assert expected_value_difference(g, alt) == 0.0
        assert expected_value_difference(g, (pi + 1) % g.n_actions) > 0.0
    assert below >= 3  # the round-off case occurs (5 of these 10 seeds when written)
