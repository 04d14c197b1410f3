"""Behavior policy search against brute-force enumeration and exact grid-world values."""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest

from scenarios.mdps.gridworld import GridWorld, GridWorldConfig
from swarm.safety.behavior_search import (
    behavior_policy_gradient,
    bpg_gradient,
    bpg_gradient_samples,
    exact_mse,
    log_softmax_grad,
    optimal_behavior_probs,
    sample_optimal_behavior,
    softmax_policy,
    theta_from_policy,
)
from swarm.safety.ope import (
    TabularMDP,
    Trajectories,
    is_samples,
    model_q_values,
    pdis_samples,
    policy_value,
    sample_trajectories,
)

L_TINY = 3
PI_E_TINY = np.array([[0.7, 0.3], [0.2, 0.8]])
THETA_TINY = np.array([[0.4, -0.9], [-0.3, 0.5]])


@pytest.fixture(scope="module")
def tiny() -> TabularMDP:
    """2 states, 2 actions, stochastic transitions and start, rewards in [0.1, 1]."""
    p = np.array([[[0.9, 0.1], [0.3, 0.7]], [[0.5, 0.5], [0.2, 0.8]]])
    r = np.array([[0.1, 1.0], [0.6, 0.3]])
    return TabularMDP(p, r, np.array([0.6, 0.4]), 0.9)


def _enumerate(mdp: TabularMDP, behavior: np.ndarray, horizon: int):
    """Every trajectory of ``horizon`` steps with its probability under ``behavior``."""
    n_s, n_a = mdp.n_states, mdp.n_actions
    rows, probs = [], []
    for s_seq in itertools.product(range(n_s), repeat=horizon):
        for a_seq in itertools.product(range(n_a), repeat=horizon):
            p = mdp.start[s_seq[0]]
            for t in range(horizon):
                p *= behavior[s_seq[t], a_seq[t]]
                if t + 1 < horizon:
                    p *= mdp.transitions[s_seq[t], a_seq[t], s_seq[t + 1]]
            rows.append((s_seq, a_seq))
            probs.append(p)
    st = np.array([r[0] for r in rows])
    ac = np.array([r[1] for r in rows])
    data = Trajectories(
        st, ac, mdp.rewards[st, ac], behavior[st, ac], mdp.gamma, behavior_policy=behavior
    )
    return data, np.array(probs)


def _brute_mse(mdp: TabularMDP, theta: np.ndarray, estimator: str) -> float:
    data, p = _enumerate(mdp, softmax_policy(theta), L_TINY)
    x = (is_samples if estimator == "is" else pdis_samples)(data, PI_E_TINY)
    return float(p @ (x - policy_value(mdp, PI_E_TINY, L_TINY)) ** 2)


def _finite_difference(mdp: TabularMDP, theta: np.ndarray, estimator: str) -> np.ndarray:
    h = 1e-6
    out = np.zeros_like(theta)
    for idx in np.ndindex(theta.shape):
        up, down = theta.copy(), theta.copy()
        up[idx] += h
        down[idx] -= h
        out[idx] = (_brute_mse(mdp, up, estimator) - _brute_mse(mdp, down, estimator)) / (2 * h)
    return out


# ---------------------------------------------------------------- parameterization


def test_softmax_and_its_score_by_hand():
    theta = np.array([[0.0, np.log(3.0)], [5.0, 5.0]])
    pi = softmax_policy(theta)
    np.testing.assert_allclose(pi, [[0.25, 0.75], [0.5, 0.5]], rtol=1e-12)
    np.testing.assert_allclose(softmax_policy(theta_from_policy(pi)), pi, rtol=1e-12)
    score = log_softmax_grad(theta, np.array([0, 1]), np.array([0, 1]))
    np.testing.assert_allclose(score[0], [[0.75, -0.75], [0.0, 0.0]], atol=1e-15)
    np.testing.assert_allclose(score[1], [[0.0, 0.0], [-0.5, 0.5]], atol=1e-15)
    # the score is the derivative of log pi: finite differences at (s=0, a=1)
    h = 1e-6
    for b in range(2):
        up, down = theta.copy(), theta.copy()
        up[0, b] += h
        down[0, b] -= h
        fd = (np.log(softmax_policy(up)[0, 1]) - np.log(softmax_policy(down)[0, 1])) / (2 * h)
        score01 = log_softmax_grad(theta, np.array(0), np.array(1))
        assert score01[0, b] == pytest.approx(fd, abs=1e-8)


# ---------------------------------------------------------------- exact MSE and the BPG theorem


@pytest.mark.parametrize("estimator", ["is", "pdis"])
def test_exact_mse_equals_enumeration(tiny, estimator):
    for theta in (THETA_TINY, theta_from_policy(PI_E_TINY), np.zeros((2, 2))):
        want = _brute_mse(tiny, theta, estimator)
        got = exact_mse(tiny, PI_E_TINY, softmax_policy(theta), L_TINY, estimator)
        assert got == pytest.approx(want, rel=1e-12)
    # on-policy IS is Monte Carlo: its MSE is the variance of the return
    data, p = _enumerate(tiny, PI_E_TINY, L_TINY)
    g = data.returns()
    assert exact_mse(tiny, PI_E_TINY, PI_E_TINY, L_TINY, "is") == pytest.approx(
        p @ g**2 - (p @ g) ** 2, rel=1e-12
    )


@pytest.mark.parametrize("estimator", ["is", "pdis"])
def test_bpg_theorem_exact_expectation_equals_finite_differences(tiny, estimator):
    """E_theta[BPG sample] over every trajectory = d/dtheta of the enumerated MSE."""
    data, p = _enumerate(tiny, softmax_policy(THETA_TINY), L_TINY)
    expected = np.einsum(
        "n,nsa->sa", p, bpg_gradient_samples(data, THETA_TINY, PI_E_TINY, estimator)
    )
    fd = _finite_difference(tiny, THETA_TINY, estimator)
    assert np.max(np.abs(fd)) > 0.5  # a gradient worth checking
    np.testing.assert_allclose(expected, fd, atol=1e-6)


def test_naive_pdis_gradient_differs_from_the_correct_one(tiny):
    """IS's formula applied to PDIS values is not PDIS's gradient (so the PDIS check has power)."""
    data, p = _enumerate(tiny, softmax_policy(THETA_TINY), L_TINY)
    x = pdis_samples(data, PI_E_TINY)
    score = log_softmax_grad(THETA_TINY, data.states, data.actions).sum(axis=1)
    naive = np.einsum("n,n,nsa->sa", p, -(x**2), score)
    fd = _finite_difference(tiny, THETA_TINY, "pdis")
    assert np.max(np.abs(naive - fd)) > 0.1


@pytest.mark.parametrize("estimator", ["is", "pdis"])
def test_bpg_batches_are_unbiased_for_the_gradient(tiny, estimator):
    fd = _finite_difference(tiny, THETA_TINY, estimator)
    pi = softmax_policy(THETA_TINY)
    grads = np.array(
        [
            bpg_gradient(
                sample_trajectories(tiny, pi, 100, L_TINY, np.random.default_rng(seed)),
                THETA_TINY,
                PI_E_TINY,
                estimator,
            )
            for seed in range(200)
        ]
    )
    mean = grads.mean(axis=0)
    se = grads.std(axis=0, ddof=1) / np.sqrt(len(grads))
    assert np.all(np.abs(mean - fd) < 5 * se), (mean, fd, se)
    assert np.max(np.abs(fd) / se) > 10  # the batches resolve the gradient: a sign error fails


# ---------------------------------------------------------------- the zero-variance behavior


def _chain() -> TabularMDP:
    """3 states, 2 actions, deterministic moves, rewards > 0, deterministic start."""
    nxt = np.array([[1, 2], [2, 0], [0, 1]])
    p = np.zeros((3, 2, 3))
    for s in range(3):
        for a in range(2):
            p[s, a, nxt[s, a]] = 1.0
    r = np.array([[0.2, 1.0], [0.5, 0.1], [0.9, 0.3]])
    return TabularMDP(p, r, np.array([1.0, 0.0, 0.0]), 0.9)


def test_optimal_behavior_is_a_distribution_proportional_to_return_times_target():
    mdp, pi_e, horizon = _chain(), np.array([[0.5, 0.5], [0.8, 0.2], [0.3, 0.7]]), 4
    seqs = np.array(list(itertools.product(range(2), repeat=horizon)))
    states = np.empty_like(seqs)
    s = np.zeros(len(seqs), dtype=np.int64)
    for t in range(horizon):
        states[:, t] = s
        s = np.argmax(mdp.transitions[s, seqs[:, t]], axis=1)
    p_star = optimal_behavior_probs(mdp, pi_e, states, seqs).prod(axis=1)
    g = mdp.rewards[states, seqs] @ mdp.gamma ** np.arange(horizon)
    p_e = pi_e[states, seqs].prod(axis=1)
    value = policy_value(mdp, pi_e, horizon)
    assert p_star.sum() == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(p_star, g * p_e / value, rtol=1e-12)


def test_optimal_behavior_gives_the_true_value_on_every_trajectory():
    mdp, pi_e, horizon = _chain(), np.array([[0.5, 0.5], [0.8, 0.2], [0.3, 0.7]]), 4
    value = policy_value(mdp, pi_e, horizon)
    data = sample_optimal_behavior(mdp, pi_e, 300, horizon, np.random.default_rng(0))
    assert len({tuple(a) for a in data.actions}) > 5  # many different trajectories
    np.testing.assert_allclose(is_samples(data, pi_e), value, rtol=1e-12)
    mc = sample_trajectories(mdp, pi_e, 300, horizon, np.random.default_rng(0)).returns()
    assert mc.std() > 0.1  # on-policy data does have variance here


def test_optimal_behavior_on_the_deterministic_grid_world():
    world = GridWorld(GridWorldConfig(p_success=1.0))
    mdp = TabularMDP.from_gridworld(world)
    _, _, greedy = world.value_iteration()
    pi_e = 0.5 * np.eye(5)[greedy] + 0.5 * world.uniform_policy()
    value = policy_value(mdp, pi_e, 10)
    data = sample_optimal_behavior(mdp, pi_e, 200, 10, np.random.default_rng(1))
    np.testing.assert_allclose(is_samples(data, pi_e), value, rtol=1e-10)
    assert exact_mse(mdp, pi_e, pi_e, 10) > 0.1  # Monte Carlo's MSE (0.20) it removes


def test_optimal_behavior_with_a_random_start_leaves_only_the_start_variance():
    mdp0 = _chain()
    mdp = TabularMDP(mdp0.transitions, mdp0.rewards, np.array([0.5, 0.25, 0.25]), mdp0.gamma)
    pi_e = np.array([[0.5, 0.5], [0.8, 0.2], [0.3, 0.7]])
    v0 = np.einsum("sa,sa->s", pi_e, model_q_values(mdp, pi_e, 4)[0])
    data = sample_optimal_behavior(mdp, pi_e, 200, 4, np.random.default_rng(2))
    np.testing.assert_allclose(is_samples(data, pi_e), v0[data.states[:, 0]], rtol=1e-12)


# ---------------------------------------------------------------- BPG as a search


def test_bpg_finds_the_zero_variance_behavior_of_a_bandit():
    """One state, one step: the optimal behavior is Markov, pi_b*(a) = pi_e(a) r(a) / V."""
    mdp = TabularMDP(np.ones((1, 3, 1)), np.array([[1.0, 2.0, 4.0]]), np.array([1.0]), 1.0)
    pi_e = np.full((1, 3), 1.0 / 3.0)
    mc = exact_mse(mdp, pi_e, pi_e, 1)
    assert mc == pytest.approx(7.0 - 49.0 / 9.0)  # Var(r) under the uniform target
    for seed in range(3):
        res = behavior_policy_gradient(
            mdp, pi_e, 1, np.random.default_rng(seed), step_size=0.05, iterations=300, batch_size=20
        )
        np.testing.assert_allclose(softmax_policy(res.theta)[0], [1 / 7, 2 / 7, 4 / 7], atol=0.04)
        assert res.mse[0] == pytest.approx(mc)
        assert res.mse[-1] < 0.05 * mc


@pytest.fixture(scope="module")
def grid():
    world = GridWorld()
    mdp = TabularMDP.from_gridworld(world)
    _, _, greedy = world.value_iteration()
    target = 0.8 * np.eye(5)[greedy] + 0.2 * world.uniform_policy()
    res = behavior_policy_gradient(
        mdp, target, 10, np.random.default_rng(0), step_size=0.3, iterations=100, batch_size=50
    )
    return mdp, target, res


def test_bpg_reduces_the_mse_of_is_below_monte_carlo_on_the_grid_world(grid):
    mdp, target, res = grid
    mc = exact_mse(mdp, target, target, 10)
    assert res.mse[0] == pytest.approx(mc)  # starts on-policy
    assert res.mse[-1] < 0.8 * mc  # exact, for this seed
    # measured: the sample variances of IS under the adapted behavior and of on-policy returns
    n = 4000
    behavior = softmax_policy(res.theta)
    x_is = is_samples(sample_trajectories(mdp, behavior, n, 10, np.random.default_rng(1)), target)
    x_mc = sample_trajectories(mdp, target, n, 10, np.random.default_rng(2)).returns()
    var, se = [], []
    for x in (x_is, x_mc):
        d2 = (x - x.mean()) ** 2
        var.append(d2.mean())
        se.append(d2.std() / np.sqrt(n))  # standard error of a sample variance
    assert abs(var[0] - res.mse[-1]) < 5 * se[0]  # exact_mse agrees with sampling
    assert abs(var[1] - mc) < 5 * se[1]
    assert var[1] - var[0] > 5 * np.hypot(*se)


def test_bpg_pdis_reduces_its_mse_too(grid):
    mdp, target, _ = grid
    res = behavior_policy_gradient(
        mdp,
        target,
        10,
        np.random.default_rng(3),
        step_size=0.3,
        iterations=60,
        batch_size=50,
        estimator="pdis",
    )
    assert res.mse[0] == pytest.approx(exact_mse(mdp, target, target, 10, "pdis"))
    assert res.mse[-1] < 0.85 * res.mse[0]


def test_estimates_stay_unbiased_under_the_adapted_behavior(grid):
    mdp, target, res = grid
    value = policy_value(mdp, target, 10)
    behavior = softmax_policy(res.theta)
    data = sample_trajectories(mdp, behavior, 20_000, 10, np.random.default_rng(4))
    x = is_samples(data, target)
    se = x.std(ddof=1) / np.sqrt(len(x))
    assert abs(x.mean() - value) < 5 * se
    g = data.returns()  # the same data without the importance weights is biased
    assert abs(g.mean() - value) > 10 * g.std(ddof=1) / np.sqrt(len(g))
    # Algorithm 1's estimate (all batches, each under its own behavior) over seeded runs
    runs = np.array(
        [
            behavior_policy_gradient(
                mdp,
                target,
                10,
                np.random.default_rng(100 + seed),
                step_size=0.3,
                iterations=10,
                batch_size=20,
                track_mse=False,
            ).estimate
            for seed in range(100)
        ]
    )
    assert abs(runs.mean() - value) < 5 * runs.std(ddof=1) / np.sqrt(len(runs))


def test_history_shapes_and_running_estimate(tiny):
    res = behavior_policy_gradient(
        tiny, PI_E_TINY, L_TINY, np.random.default_rng(0), step_size=0.1, iterations=4, batch_size=3
    )
    assert res.thetas.shape == (5, 2, 2) and res.samples.shape == (4, 3) and res.mse.shape == (5,)
    np.testing.assert_allclose(res.thetas[0], np.log(PI_E_TINY))
    np.testing.assert_allclose(res.behavior_policies[0], PI_E_TINY)
    np.testing.assert_allclose(res.running_estimates[1], res.samples[:2].mean())
    assert res.estimate == pytest.approx(res.samples.mean())
    np.testing.assert_allclose(res.batch_estimates, res.samples.mean(axis=1))
    # the same seed gives the same run
    again = behavior_policy_gradient(
        tiny, PI_E_TINY, L_TINY, np.random.default_rng(0), step_size=0.1, iterations=4, batch_size=3
    )
    np.testing.assert_array_equal(res.thetas, again.thetas)


# ---------------------------------------------------------------- bad inputs


def test_bad_inputs_raise(tiny):
    rng = np.random.default_rng(0)
    pi = softmax_policy(THETA_TINY)
    data = sample_trajectories(tiny, pi, 5, L_TINY, rng)

    def bpg(**kw):
        args = dict(step_size=0.1, iterations=2, batch_size=2)
        return behavior_policy_gradient(tiny, PI_E_TINY, L_TINY, rng, **(args | kw))

    with pytest.raises(
        ValueError, match=re.escape("theta must have shape (S, A) with S, A >= 1, got (4,)")
    ):
        softmax_policy(np.zeros(4))
    with pytest.raises(ValueError, match=re.escape("theta must have shape (2, 2), got (2, 3)")):
        bpg(theta0=np.zeros((2, 3)))
    with pytest.raises(
        ValueError, match=re.escape("theta must be finite, got nan at (state, action) (1, 0)")
    ):
        bpg(theta0=np.array([[0.0, 0.0], [np.nan, 0.0]]))
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(
            ValueError, match=re.escape(f"step_size must be finite and > 0, got {bad!r}")
        ):
            bpg(step_size=bad)
    with pytest.raises(ValueError, match=re.escape("iterations must be an int >= 1, got 0")):
        bpg(iterations=0)
    with pytest.raises(ValueError, match=re.escape("batch_size must be an int >= 1, got 2.5")):
        bpg(batch_size=2.5)
    with pytest.raises(
        ValueError, match=re.escape("estimator must be one of ('is', 'pdis'), got 'wis'")
    ):
        bpg(estimator="wis")
    with pytest.raises(ValueError, match=re.escape("target must have shape (2, 2)")):
        bpg_gradient(data, THETA_TINY, np.full((3, 2), 0.5))
    with pytest.raises(ValueError, match=re.escape("trajectories sampled under pi_theta")):
        bpg_gradient(data, np.zeros((2, 2)), PI_E_TINY)
    with pytest.raises(
        ValueError, match=re.escape("theta has shape (1, 2) but the data has states up to 1")
    ):
        bpg_gradient(data, np.zeros((1, 2)), PI_E_TINY)
    with pytest.raises(ValueError, match=re.escape("policy[0, 1] = 0; mix it with the uniform")):
        theta_from_policy(np.array([[1.0, 0.0], [0.5, 0.5]]))
    with pytest.raises(ValueError, match=re.escape("policy[0, 1] = 0")):
        behavior_policy_gradient(
            tiny,
            np.array([[1.0, 0.0], [0.5, 0.5]]),
            L_TINY,
            rng,
            step_size=0.1,
            iterations=1,
            batch_size=1,
        )
    # a target with mass where the behavior has none: the softmax underflows to an exact 0
    theta_zero = np.array([[0.0, -800.0], [0.0, 0.0]])
    assert softmax_policy(theta_zero)[0, 1] == 0.0
    d0 = sample_trajectories(tiny, softmax_policy(theta_zero), 5, L_TINY, rng)
    msg = "the target policy puts mass 0.3 on state 0, action 1, where the behavior policy has probability 0"
    with pytest.raises(ValueError, match=re.escape(msg)):
        bpg_gradient(d0, theta_zero, PI_E_TINY)
    with pytest.raises(ValueError, match=re.escape(msg)):
        exact_mse(tiny, PI_E_TINY, softmax_policy(theta_zero), L_TINY)
    with pytest.raises(ValueError, match=re.escape("horizon must be an int >= 1, got 0")):
        exact_mse(tiny, PI_E_TINY, pi, 0)


def test_bad_inputs_for_the_optimal_behavior_raise(tiny):
    rng = np.random.default_rng(0)
    with pytest.raises(
        ValueError,
        match=re.escape(
            "needs deterministic transitions: P[s, a] must be one-hot, but P[0, 0] has max 0.9"
        ),
    ):
        sample_optimal_behavior(tiny, PI_E_TINY, 5, 2, rng)
    chain = _chain()
    neg = TabularMDP(chain.transitions, chain.rewards - 0.5, chain.start, chain.gamma)
    with pytest.raises(
        ValueError, match=re.escape("needs rewards >= 0 (positive returns), got r[0, 0] = -0.3")
    ):
        sample_optimal_behavior(neg, np.full((3, 2), 0.5), 5, 2, rng)
    zero = TabularMDP(chain.transitions, np.zeros((3, 2)), chain.start, chain.gamma)
    with pytest.raises(
        ValueError,
        match=re.escape("positive expected return from every start state, got v_0(0) = 0.0"),
    ):
        sample_optimal_behavior(zero, np.full((3, 2), 0.5), 5, 2, rng)
    with pytest.raises(
        ValueError,
        match=re.escape("states and actions must both have shape (n, L), got (2,) and (2,)"),
    ):
        optimal_behavior_probs(chain, np.full((3, 2), 0.5), np.zeros(2, int), np.zeros(2, int))
    with pytest.raises(ValueError, match=re.escape("n must be an int >= 1, got 0")):
        sample_optimal_behavior(chain, np.full((3, 2), 0.5), 0, 2, rng)


def test_states_and_actions_out_of_range_are_refused(tiny):
    with pytest.raises(ValueError, match=re.escape("states must be in [0, 2), got [0, 5]")):
        log_softmax_grad(THETA_TINY, np.array([0, 5]), np.array([0, 1]))
    with pytest.raises(ValueError, match=re.escape("actions must be in [0, 2), got [-1, 0]")):
        log_softmax_grad(THETA_TINY, np.array([0, 1]), np.array([-1, 0]))
    with pytest.raises(ValueError, match="states must be integers, got dtype float64"):
        log_softmax_grad(THETA_TINY, np.array([0.0, 1.0]), np.array([0, 1]))
    chain = _chain()
    pi_e = np.full((chain.transitions.shape[0], chain.transitions.shape[1]), 0.5)
    n_a = chain.transitions.shape[1]
    with pytest.raises(ValueError, match=re.escape(f"actions must be in [0, {n_a}), got [0, 7]")):
        optimal_behavior_probs(chain, pi_e, np.zeros((1, 2), dtype=int), np.array([[0, 7]]))


@pytest.mark.parametrize("estimator", ["is", "pdis"])
def test_exact_mse_refuses_a_behavior_policy_whose_ratios_overflow(tiny, estimator):
    # pi_b gives 1e-200 to action 1, which pi_e takes with 0.3 / 0.8: each step multiplies the
    # second moment by about 1e200, so three steps overflow float64 (a diverged BPG step)
    pi_b = np.array([[1.0 - 1e-200, 1e-200], [1.0 - 1e-200, 1e-200]])
    with pytest.raises(ValueError, match=r"second moment overflows to (inf|nan).* gives 1e-200"):
        exact_mse(tiny, PI_E_TINY, pi_b, L_TINY, estimator)
    # a small but safe probability still gives the exact, finite value
    assert math.isfinite(exact_mse(tiny, PI_E_TINY, np.array([[0.9, 0.1], [0.9, 0.1]]), L_TINY))
