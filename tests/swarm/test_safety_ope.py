"""Off-policy estimators against hand-computed values and exact (dynamic programming) values."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from scenarios.mdps.gridworld import GridWorld, GridWorldConfig
from swarm.safety.ope import (
    TabularMDP,
    Trajectories,
    check_policy,
    cumulative_weights,
    dr_estimate,
    dr_samples,
    estimate,
    fit_tabular_mdp,
    importance_ratios,
    is_estimate,
    is_samples,
    max_importance_ratio,
    model_q_values,
    pdis_estimate,
    pdis_samples,
    policy_value,
    sample_trajectories,
    wdr_estimate,
    wis_estimate,
    wpdis_estimate,
)

HORIZON = 10


def _policies(world: GridWorld) -> dict[str, np.ndarray]:
    _, q, greedy = world.value_iteration()
    optimal = np.eye(world.n_actions)[greedy]
    uniform = world.uniform_policy()
    return {
        "behavior": 0.5 * optimal + 0.5 * uniform,  # greedy action 0.6, the others 0.1
        "target": 0.8 * optimal + 0.2 * uniform,  # greedy action 0.84, the others 0.04
        "optimal": optimal,
        "uniform": uniform,
    }


@pytest.fixture(scope="module")
def grid() -> tuple[GridWorld, TabularMDP, dict[str, np.ndarray]]:
    world = GridWorld()
    return world, TabularMDP.from_gridworld(world), _policies(world)


# ---------------------------------------------------------------- hand-computed tiny case


def _tiny() -> tuple[Trajectories, np.ndarray, np.ndarray]:
    """Two trajectories of length 2 on 2 states x 2 actions, behavior 0.5 everywhere."""
    data = Trajectories(
        states=np.array([[0, 1], [0, 0]]),
        actions=np.array([[0, 1], [1, 0]]),
        rewards=np.array([[1.0, 2.0], [0.0, 1.0]]),
        behavior_probs=np.full((2, 2), 0.5),
        gamma=0.5,
    )
    target = np.array([[0.8, 0.2], [0.4, 0.6]])
    q_hat = np.array([[1.0, 0.5], [2.0, 1.0]])
    return data, target, q_hat


def test_tiny_weights_and_returns_by_hand():
    data, target, _ = _tiny()
    # rho: traj 1: 0.8/0.5, 0.6/0.5; traj 2: 0.2/0.5, 0.8/0.5
    np.testing.assert_allclose(importance_ratios(data, target), [[1.6, 1.2], [0.4, 1.6]])
    np.testing.assert_allclose(cumulative_weights(data, target), [[1.6, 1.92], [0.4, 0.64]])
    np.testing.assert_allclose(data.returns(), [1 + 0.5 * 2, 0 + 0.5 * 1])  # 2, 0.5


def test_tiny_estimators_by_hand():
    data, target, q_hat = _tiny()
    # IS: (1.92 * 2 + 0.64 * 0.5) / 2
    np.testing.assert_allclose(is_samples(data, target), [3.84, 0.32])
    assert is_estimate(data, target) == pytest.approx(2.08, abs=1e-12)
    # PDIS: traj 1: 1.6 * 1 + 0.5 * 1.92 * 2 = 3.52; traj 2: 0.4 * 0 + 0.5 * 0.64 * 1 = 0.32
    np.testing.assert_allclose(pdis_samples(data, target), [3.52, 0.32])
    assert pdis_estimate(data, target) == pytest.approx(1.92, abs=1e-12)
    # WIS: (3.84 + 0.32) / (1.92 + 0.64)
    assert wis_estimate(data, target) == pytest.approx(1.625, abs=1e-12)
    # WPDIS: t=0: (1.6 * 1 + 0.4 * 0) / 2.0 = 0.8; t=1: (1.92 * 2 + 0.64 * 1) / 2.56 = 1.75
    assert wpdis_estimate(data, target) == pytest.approx(0.8 + 0.5 * 1.75, abs=1e-12)
    # v_hat(0) = 0.8 * 1 + 0.2 * 0.5 = 0.9, v_hat(1) = 0.4 * 2 + 0.6 * 1 = 1.4
    # DR traj 1: t=0: 1.6 - (1.6 * 1 - 0.9) = 0.9; t=1: 0.5 (3.84 - (1.92 * 1 - 1.6 * 1.4)) = 2.08
    # DR traj 2: t=0: 0 - (0.4 * 0.5 - 0.9) = 0.7; t=1: 0.5 (0.64 - (0.64 * 1 - 0.4 * 0.9)) = 0.18
    np.testing.assert_allclose(dr_samples(data, target, q_hat), [2.98, 0.88])
    assert dr_estimate(data, target, q_hat) == pytest.approx(1.93, abs=1e-12)
    # WDR: normalized weights t=-1: (.5, .5), t=0: (.8, .2), t=1: (.75, .25)
    # t=0: (0.8 - 0.8 + 0.5 * 0.9) + (0 - 0.2 * 0.5 + 0.5 * 0.9) = 0.8
    # t=1: (1.5 - 0.75 + 0.8 * 1.4) + (0.25 - 0.25 + 0.2 * 0.9) = 2.05
    assert wdr_estimate(data, target, q_hat) == pytest.approx(0.8 + 0.5 * 2.05, abs=1e-12)
    # a time-indexed (L, S, A) model with the same table at both steps gives the same values
    np.testing.assert_allclose(dr_samples(data, target, np.stack([q_hat, q_hat])), [2.98, 0.88])
    assert estimate("wdr", data, target, q_hat) == wdr_estimate(data, target, q_hat)


def test_zero_model_reduces_dr_to_pdis_and_wdr_to_wpdis(grid):
    _, mdp, pol = grid
    data = sample_trajectories(mdp, pol["behavior"], 50, HORIZON, np.random.default_rng(3))
    zero = np.zeros((mdp.n_states, mdp.n_actions))
    np.testing.assert_allclose(
        dr_samples(data, pol["target"], zero), pdis_samples(data, pol["target"]), rtol=1e-12
    )
    assert wdr_estimate(data, pol["target"], zero) == pytest.approx(
        wpdis_estimate(data, pol["target"]), rel=1e-12
    )


def test_on_policy_weights_are_one_and_is_is_monte_carlo(grid):
    _, mdp, pol = grid
    data = sample_trajectories(mdp, pol["behavior"], 30, HORIZON, np.random.default_rng(4))
    np.testing.assert_allclose(cumulative_weights(data, pol["behavior"]), 1.0)
    np.testing.assert_allclose(is_samples(data, pol["behavior"]), data.returns())
    np.testing.assert_allclose(pdis_samples(data, pol["behavior"]), data.returns())
    assert wis_estimate(data, pol["behavior"]) == pytest.approx(data.returns().mean())


# ---------------------------------------------------------------- exact values


def test_policy_value_hand_computed_one_state():
    mdp = TabularMDP(np.ones((1, 1, 1)), np.ones((1, 1)), np.ones(1), gamma=0.5)
    assert policy_value(mdp, np.ones((1, 1)), 3) == pytest.approx(1 + 0.5 + 0.25)
    assert policy_value(mdp, np.ones((1, 1)), math.inf) == pytest.approx(2.0)


def test_policy_value_matches_the_grid_world(grid):
    world, mdp, pol = grid
    for policy in pol.values():
        for horizon in (1, 7, 300):
            assert policy_value(mdp, policy, horizon) == pytest.approx(
                world.expected_return(policy, horizon), rel=1e-12
            )
        assert policy_value(mdp, policy, math.inf) == pytest.approx(
            world.expected_return(policy, math.inf), rel=1e-10
        )
    q = model_q_values(mdp, pol["target"], HORIZON)
    assert q.shape == (HORIZON, mdp.n_states, mdp.n_actions)
    np.testing.assert_allclose(q[-1], mdp.rewards)


def test_sampler_follows_the_behavior_policy(grid):
    _, mdp, pol = grid
    beh = pol["behavior"]
    data = sample_trajectories(mdp, beh, 4000, HORIZON, np.random.default_rng(5))
    np.testing.assert_array_equal(data.behavior_probs, beh[data.states, data.actions])
    g = data.returns()
    assert abs(g.mean() - policy_value(mdp, beh, HORIZON)) < 5 * g.std() / math.sqrt(data.n)
    # the first action at the (deterministic) start state follows beh[start]
    start = int(np.argmax(mdp.start))
    freq = np.bincount(data.actions[:, 0], minlength=mdp.n_actions) / data.n
    p = beh[start]
    assert np.all(np.abs(freq - p) < 5 * np.sqrt(p * (1 - p) / data.n))
    # a zero-probability action is never drawn
    det = sample_trajectories(mdp, pol["optimal"], 200, HORIZON, np.random.default_rng(6))
    np.testing.assert_array_equal(det.behavior_probs, 1.0)


# ---------------------------------------------------------------- statistical properties


def test_is_pdis_dr_unbiased_on_the_grid_world(grid):
    """Mean over 200 seeded datasets of 50 trajectories within 5 standard errors of the exact value."""
    _, mdp, pol = grid
    exact = policy_value(mdp, pol["target"], HORIZON)
    wrong_model = model_q_values(mdp, pol["uniform"], HORIZON)  # DR is unbiased for any q_hat
    est = {"is": [], "pdis": [], "dr": []}
    for seed in range(200):
        data = sample_trajectories(mdp, pol["behavior"], 50, HORIZON, np.random.default_rng(seed))
        est["is"].append(is_estimate(data, pol["target"]))
        est["pdis"].append(pdis_estimate(data, pol["target"]))
        est["dr"].append(dr_estimate(data, pol["target"], wrong_model))
    behavior_value = policy_value(mdp, pol["behavior"], HORIZON)
    for name, values in est.items():
        v = np.asarray(values)
        se = v.std(ddof=1) / math.sqrt(v.size)
        assert abs(v.mean() - exact) < 5 * se, name
        # and the test has power: the behavior's own value is far outside those 5 SE
        assert abs(behavior_value - exact) > 10 * se, name


def test_weighted_estimators_are_consistent(grid):
    _, mdp, pol = grid
    exact = policy_value(mdp, pol["target"], HORIZON)
    wrong_model = model_q_values(mdp, pol["behavior"], HORIZON)
    rmse = {}
    for n in (25, 1600):
        errors = {"wis": [], "wpdis": [], "wdr": [], "wdr-fitted": []}
        for seed in range(40):
            data = sample_trajectories(
                mdp, pol["behavior"], n, HORIZON, np.random.default_rng(1000 + seed)
            )
            fitted = model_q_values(
                fit_tabular_mdp(data, mdp.n_states, mdp.n_actions), pol["target"], HORIZON
            )
            errors["wis"].append(wis_estimate(data, pol["target"]) - exact)
            errors["wpdis"].append(wpdis_estimate(data, pol["target"]) - exact)
            errors["wdr"].append(wdr_estimate(data, pol["target"], wrong_model) - exact)
            errors["wdr-fitted"].append(wdr_estimate(data, pol["target"], fitted) - exact)
        rmse[n] = {k: math.sqrt(np.mean(np.square(e))) for k, e in errors.items()}
    for name in rmse[25]:
        # 64 times the data: the error of a consistent estimator shrinks ~8-fold
        assert rmse[1600][name] < rmse[25][name] / 3, name
        assert rmse[1600][name] < 0.1 * exact, name


def test_dr_with_exact_model_and_deterministic_transitions_is_exact():
    """Exact model + deterministic dynamics: every DR term telescopes to v_hat_0(S_0) = V."""
    world = GridWorld(GridWorldConfig(p_success=1.0))
    mdp = TabularMDP.from_gridworld(world)
    pol = _policies(world)
    for behavior in ("target", "behavior"):  # on-policy (weights 1), then off-policy
        data = sample_trajectories(mdp, pol[behavior], 40, HORIZON, np.random.default_rng(7))
        q = model_q_values(mdp, pol["target"], HORIZON)
        exact = policy_value(mdp, pol["target"], HORIZON)
        np.testing.assert_allclose(dr_samples(data, pol["target"], q), exact, rtol=1e-12)
        assert wdr_estimate(data, pol["target"], q) == pytest.approx(exact, rel=1e-12)
    # the fitted model of deterministic data is exact on every pair it saw
    data = sample_trajectories(mdp, pol["uniform"], 500, HORIZON, np.random.default_rng(8))
    fitted = fit_tabular_mdp(data, mdp.n_states, mdp.n_actions)
    seen = np.zeros((mdp.n_states, mdp.n_actions), dtype=bool)
    seen[data.states[:, :-1], data.actions[:, :-1]] = True
    np.testing.assert_allclose(fitted.transitions[seen], mdp.transitions[seen])
    np.testing.assert_allclose(fitted.rewards[seen], mdp.rewards[seen])


def test_dr_with_exact_model_on_policy_beats_monte_carlo(grid):
    """Stochastic dynamics: on-policy DR with the exact model is unbiased and less variable."""
    _, mdp, pol = grid
    data = sample_trajectories(mdp, pol["target"], 3000, HORIZON, np.random.default_rng(9))
    q = model_q_values(mdp, pol["target"], HORIZON)
    dr = dr_samples(data, pol["target"], q)
    exact = policy_value(mdp, pol["target"], HORIZON)
    assert abs(dr.mean() - exact) < 5 * dr.std() / math.sqrt(data.n)
    assert dr.std() < 0.9 * data.returns().std()  # measured 0.81: the action noise is gone


# ---------------------------------------------------------------- validation


def test_trajectories_validation_messages():
    ok = {
        "states": np.zeros((2, 3), dtype=int),
        "actions": np.zeros((2, 3), dtype=int),
        "rewards": np.zeros((2, 3)),
        "behavior_probs": np.full((2, 3), 0.5),
        "gamma": 0.9,
    }
    Trajectories(**ok)
    with pytest.raises(ValueError, match=re.escape("actions must have shape (2, 3), got (2, 2)")):
        Trajectories(**(ok | {"actions": np.zeros((2, 2), dtype=int)}))
    with pytest.raises(ValueError, match=re.escape("states must be ints, got dtype float64")):
        Trajectories(**(ok | {"states": np.zeros((2, 3))}))
    bad = np.full((2, 3), 0.5)
    bad[1, 2] = 0.0
    with pytest.raises(
        ValueError,
        match=re.escape(
            "must be in (0, 1] (the probability of the action taken), got 0.0 at trajectory 1, step 2"
        ),
    ):
        Trajectories(**(ok | {"behavior_probs": bad}))
    bad[1, 2] = 1.5
    with pytest.raises(ValueError, match=re.escape("got 1.5 at trajectory 1, step 2")):
        Trajectories(**(ok | {"behavior_probs": bad}))
    with pytest.raises(ValueError, match=re.escape("gamma must be in [0, 1], got 1.2")):
        Trajectories(**(ok | {"gamma": 1.2}))
    with pytest.raises(
        ValueError, match=re.escape("behavior_probs[0, 0] = 0.5 but behavior_policy gives 1.0")
    ):
        Trajectories(**ok, behavior_policy=np.array([[1.0, 0.0]]))


def test_policy_and_support_validation(grid):
    _, mdp, pol = grid
    with pytest.raises(
        ValueError, match=re.escape("target: each row must sum to 1, state 1 sums to 0.9")
    ):
        check_policy(np.array([[0.5, 0.5], [0.5, 0.4]]), 2, 2, "target")
    with pytest.raises(
        ValueError,
        match=re.escape("policy must have shape (2, 2) (or (2,) int actions), got (3, 2)"),
    ):
        check_policy(np.full((3, 2), 0.5), 2, 2)
    # behavior = the deterministic greedy policy: the uniform target has mass where it has none
    data = sample_trajectories(mdp, pol["optimal"], 5, HORIZON, np.random.default_rng(0))
    greedy = int(np.argmax(pol["optimal"][0]))
    other = 0 if greedy != 0 else 1
    msg = f"the target policy puts mass 0.2 on state 0, action {other}, where the behavior policy has probability 0"
    for fn in (is_estimate, pdis_estimate, wis_estimate, wpdis_estimate):
        with pytest.raises(ValueError, match=re.escape(msg)):
            fn(data, pol["uniform"])
    with pytest.raises(ValueError, match=re.escape(msg)):
        max_importance_ratio(pol["uniform"], pol["optimal"])
    assert max_importance_ratio(pol["target"], pol["behavior"]) == pytest.approx(0.84 / 0.6)


def test_estimator_argument_validation(grid):
    data, target, q_hat = _tiny()
    with pytest.raises(
        ValueError, match=re.escape("q_hat must have shape (2, 2) or (2, 2, 2), got (3, 2)")
    ):
        dr_estimate(data, target, np.zeros((3, 2)))
    with pytest.raises(ValueError, match=re.escape("unknown estimator 'mc'; expected one of")):
        estimate("mc", data, target)
    with pytest.raises(ValueError, match=re.escape("estimator 'dr' needs q_hat, got None")):
        estimate("dr", data, target)
    with pytest.raises(
        ValueError, match=re.escape("target has shape (1, 2) but the data has states up to 1")
    ):
        is_estimate(data, np.array([[0.5, 0.5]]))
    _, mdp, pol = grid
    with pytest.raises(ValueError, match=re.escape("n must be an int >= 1, got 0")):
        sample_trajectories(mdp, pol["behavior"], 0, HORIZON, np.random.default_rng(0))
    with pytest.raises(ValueError, match=re.escape("transitions[0, 0] must sum to 1, got 0.5")):
        TabularMDP(np.full((1, 1, 1), 0.5), np.zeros((1, 1)), np.ones(1), 0.9)


def test_max_importance_ratio_by_hand_and_refuses_non_policies():
    # max over the target's support of pi_e / pi_b: 0.8 / 0.25 = 3.2 (state 1, action 0)
    target = np.array([[0.5, 0.5], [0.8, 0.2]])
    behavior = np.array([[0.5, 0.5], [0.25, 0.75]])
    assert max_importance_ratio(target, behavior) == pytest.approx(3.2)
    with pytest.raises(ValueError, match="target"):
        max_importance_ratio(np.array([[2.0, -1.0]]), np.array([[0.5, 0.5]]))
    with pytest.raises(ValueError, match=re.escape("behavior must have shape (S, A), got (2,)")):
        max_importance_ratio(target, np.array([0.5, 0.5]))


def test_the_safety_entry_points_want_one_explicit_generator(grid):
    """A seed or None in place of the generator is refused where it enters, not deep inside."""
    from scenarios.mdps.feature_grid import FeatureGrid, FeatureGridConfig
    from swarm.safety.active_irl import ActiveSafeIRL
    from swarm.safety.birl import PolicyWalkBIRL
    from swarm.safety.improvement import safe_improvement
    from swarm.safety.model_bootstrap import mb_bootstrap, resample_counts
    from swarm.safety.ope import sample_trajectories

    world, mdp, pol = grid
    data, target, _ = _tiny()
    cfg = FeatureGridConfig(width=3, height=3, n_features=2, n_starts=2)
    fg = FeatureGrid.random(cfg, np.random.default_rng(0))
    calls = [
        lambda r: sample_trajectories(mdp, pol["behavior"], 3, 5, r),
        lambda r: PolicyWalkBIRL(n_samples=5, burn=0).fit(fg, np.array([[0, 0]]), r),
        lambda r: safe_improvement(data, 0.0, 0.1, r, candidate=target, bound="t"),
        lambda r: mb_bootstrap(data, target, r, n_resamples=20),
        lambda r: resample_counts(2, 5, r),
        lambda r: ActiveSafeIRL(n_queries=1, n_samples=60).fit(fg, np.zeros(9, dtype=int), r),
    ]
    for call in calls:
        for bad in (0, None):
            with pytest.raises(ValueError, match="rng must be a numpy.random.Generator"):
                call(bad)
    with pytest.raises(ValueError, match="data must be Trajectories, got list"):
        safe_improvement([1, 2], 0.0, 0.1, np.random.default_rng(0), candidate=target, bound="t")


def test_a_start_distribution_with_nan_is_refused():
    # NaN fails every comparison, so "sum off by more than the tolerance" let [nan, 1] through and
    # every value computed from it was NaN
    p = np.zeros((2, 1, 2))
    p[:, :, 0] = 1.0
    with pytest.raises(ValueError, match=re.escape("start must be a distribution (>= 0, sum 1)")):
        TabularMDP(p, np.ones((2, 1)), np.array([np.nan, 1.0]), 0.9)
    with pytest.raises(ValueError, match=re.escape("start must be a distribution (>= 0, sum 1)")):
        TabularMDP(p, np.ones((2, 1)), np.array([-0.5, 1.5]), 0.9)
    mdp = TabularMDP(p, np.ones((2, 1)), np.array([0.25, 0.75]), 0.9)
    assert policy_value(mdp, np.zeros(2, dtype=int), 2) == pytest.approx(1.9)
