from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest

from scenarios.mdps.feature_grid import FeatureGrid, FeatureGridConfig
from swarm.safety.active_irl import query_scores
from swarm.safety.birl import PolicyWalkBIRL, demo_log_likelihood, demo_pairs
from swarm.safety.critique import (
    MAX_JOINT_PAIRS,
    ActiveCritiqueIRL,
    CritiqueBIRL,
    SimulatedCritic,
    candidate_trajectories,
    critique_gains,
    critique_label_log_probs,
    critique_log_likelihood,
    posterior_q_values,
    trajectory_info_gain,
)

# the 2-cell corridor: cell 0 (colour 0), cell 1 (colour 1), w = (0, 1), gamma = 0.5.
# V*(1) = 1 / (1 - 0.5) = 2 (stay), V*(0) = 0 + 0.5 V*(1) = 1 (move right).
# Q(0, up | down | left) = 0 + 0.5 V(0) = 0.5 (a wall: stay), Q(0, right) = 0.5 V(1) = 1;
# Q(1, up | down | right) = 1 + 0.5 V(1) = 2, Q(1, left) = 1 + 0.5 V(0) = 1.5.
Q_CORRIDOR = np.array([[0.5, 0.5, 0.5, 1.0], [2.0, 2.0, 1.5, 2.0]])


def corridor() -> FeatureGrid:
    return FeatureGrid(2, 1, np.eye(2), np.array([0.0, 1.0]), np.array([0]), 1.0, 0.5)


def test_corridor_q_by_hand():
    _, q, _ = corridor().policy_iteration()
    np.testing.assert_allclose(q, Q_CORRIDOR, atol=1e-12)


def _p_good(q: np.ndarray, s: int, a: int, alpha: float) -> float:
    return math.exp(alpha * q[s, a]) / sum(math.exp(alpha * v) for v in q[s])


@pytest.mark.parametrize("eps", [0.0, 0.1, 0.35])
def test_likelihood_equals_brute_force_enumeration_of_every_labelling(eps):
    q, alpha = Q_CORRIDOR, 2.0
    pairs = [(s, a) for s in range(2) for a in range(4)]
    total = 0.0
    for labels in itertools.product((True, False), repeat=len(pairs)):
        good = np.array([p for p, y in zip(pairs, labels, strict=True) if y], dtype=int)
        bad = np.array([p for p, y in zip(pairs, labels, strict=True) if not y], dtype=int)
        brute = 1.0
        for (s, a), y in zip(pairs, labels, strict=True):
            # a critic who flips a label with probability eps (eps = 0: the seed's model)
            pg = (1 - eps) * _p_good(q, s, a, alpha) + eps * (1 - _p_good(q, s, a, alpha))
            brute *= pg if y else 1.0 - pg
        got = critique_log_likelihood(
            q, good.reshape(-1, 2), bad.reshape(-1, 2), alpha, label_noise=eps
        )
        assert got == pytest.approx(math.log(brute), rel=1e-12, abs=1e-12)
        total += math.exp(got)
    # a distribution over the 2^8 labellings of every pair
    assert total == pytest.approx(1.0, rel=1e-12)
    if eps == 0.0:
        # the seed's formula by hand: good (0, right), bad (0, up) and (1, left)
        z0, z1 = math.e**2 + 3 * math.e, 3 * math.e**4 + math.e**3
        expected = (
            math.log(math.e**2 / z0) + math.log(1 - math.e / z0) + math.log(1 - math.e**3 / z1)
        )
        got = critique_log_likelihood(q, np.array([[0, 3]]), np.array([[0, 0], [1, 2]]), alpha)
        assert got == pytest.approx(expected, rel=1e-12)
        assert critique_log_likelihood(q, None, np.zeros((0, 2), dtype=int), alpha) == 0.0
        # label_noise=0 is the default, exactly
        lg0, lb0 = critique_label_log_probs(q, np.array([[0, 3], [1, 2]]), alpha)
        lg, lb = critique_label_log_probs(q, np.array([[0, 3], [1, 2]]), alpha, label_noise=0.0)
        assert np.array_equal(lg, lg0) and np.array_equal(lb, lb0)
    else:
        # with a huge alpha a "bad" label on the one optimal action costs log(eps + ...), not
        # -alpha / 2: a flipped label cannot outweigh everything else
        got = critique_log_likelihood(q, None, np.array([[0, 3]]), 1e4, label_noise=eps)
        assert got == pytest.approx(math.log(eps), rel=1e-12)
        assert critique_log_likelihood(q, None, np.array([[0, 3]]), 1e4) < -4000


def test_likelihood_is_finite_and_exact_for_a_huge_alpha():
    q, alpha = Q_CORRIDOR, 1e4
    # bad label on the unique optimal action of cell 0: log(1 - softmax) = LSE of the three
    # 0.5-valued actions - LSE of all = (0.5 alpha + log 3) - (alpha + log(1 + 3 e^(-0.5 alpha)))
    got = critique_log_likelihood(q, None, np.array([[0, 3]]), alpha)
    assert got == pytest.approx(-0.5 * alpha + math.log(3.0), rel=1e-12)
    # good label on it: -log(1 + 3 e^(-0.5 alpha)), 0 to double precision
    assert critique_log_likelihood(q, np.array([[0, 3]]), None, alpha) == pytest.approx(
        0, abs=1e-300
    )
    # good label on the worse (1, left): -0.5 alpha - log 3 (three tied best actions)
    got = critique_log_likelihood(q, np.array([[1, 2]]), None, alpha)
    assert got == pytest.approx(-0.5 * alpha - math.log(3.0), rel=1e-12)
    lg, lb = critique_label_log_probs(q, np.array([[1, 0], [1, 2]]), alpha)
    assert np.all(np.isfinite(lg)) and np.all(np.isfinite(lb))
    # a best action tied with two others: softmax 1/3, bad probability 2/3
    assert lg[0] == pytest.approx(math.log(1 / 3), rel=1e-12)
    assert lb[0] == pytest.approx(math.log(2 / 3), rel=1e-12)


def test_label_log_probs_per_sample_and_complementary():
    rng = np.random.default_rng(0)
    qs = rng.normal(size=(4, 3, 3))
    pairs = np.array([[0, 1], [2, 2], [1, 0]])
    lg, lb = critique_label_log_probs(qs, pairs, 1.7)
    assert lg.shape == lb.shape == (4, 3)
    np.testing.assert_allclose(np.exp(lg) + np.exp(lb), 1.0, rtol=1e-12)
    for i in range(4):
        gi, bi = critique_label_log_probs(qs[i], pairs, 1.7)
        np.testing.assert_allclose(gi, lg[i], rtol=1e-13)
        np.testing.assert_allclose(bi, lb[i], rtol=1e-13)
        for j, (s, a) in enumerate(pairs):
            assert math.exp(lg[i, j]) == pytest.approx(_p_good(qs[i], s, a, 1.7), rel=1e-12)


# three samples whose softmax probability of the one pair (state 0, action 0) is 0.8, 0.5, 0.2
# at alpha = 1 with two actions: p = 1 / (1 + e^(Q1 - Q0)), Q1 - Q0 = log(1 / p - 1)
Q_THREE = np.array([[[0.0, math.log(0.25)]], [[0.0, 0.0]], [[0.0, math.log(4.0)]]])


def test_gains_by_hand_with_three_samples():
    gain = critique_gains(Q_THREE, np.array([[0, 0]]), 1.0)
    np.testing.assert_allclose(gain.p_good, [0.5], rtol=1e-12)
    # Be'_+ = (0.8, 0.5, 0.2) / 1.5 = (8, 5, 2) / 15; KL(Be'_+ || uniform) by hand
    kl = 8 / 15 * math.log(8 / 5) + 5 / 15 * math.log(1.0) + 2 / 15 * math.log(2 / 5)
    assert kl == pytest.approx(0.128497, abs=1e-6)
    np.testing.assert_allclose(gain.g_plus, [0.5 * kl], rtol=1e-12)
    np.testing.assert_allclose(gain.g_minus, [0.5 * kl], rtol=1e-12)  # symmetric by design
    # G+ + G- is the mutual information H(P+) - mean_i h(p_i) (binary entropies)
    h = lambda p: -p * math.log(p) - (1 - p) * math.log(1 - p)  # noqa: E731
    mi = h(0.5) - (h(0.8) + h(0.5) + h(0.2)) / 3
    assert float(gain.g_plus[0] + gain.g_minus[0]) == pytest.approx(mi, rel=1e-12)
    # the other direction, KL(uniform || Be'_+) = (1/3) log(25 / 16)
    rev = critique_gains(Q_THREE, np.array([[0, 0]]), 1.0, divergence="current_updated")
    np.testing.assert_allclose(rev.g_plus, [0.5 * math.log(25 / 16) / 3], rtol=1e-12)
    # identical samples: nothing to learn
    same = critique_gains(np.repeat(Q_THREE[:1], 5, axis=0), np.array([[0, 0], [0, 1]]), 1.0)
    np.testing.assert_array_equal(same.g_plus, 0.0)
    np.testing.assert_array_equal(same.g_minus, 0.0)


def _brute_gain(q, pairs, alpha, w, direction, eps=0.0):
    """G+ and G- per pair by loops: explicit reweighting and KL sums."""
    w = np.asarray(w, dtype=float) / np.sum(w)
    out = []
    for s, a in pairs:
        pg = np.array([_p_good(qi, s, a, alpha) for qi in q])
        pg = (1 - eps) * pg + eps * (1 - pg)
        terms = []
        for lik in (pg, 1.0 - pg):
            p_y = float(w @ lik)
            post = w * lik / p_y
            if direction == "updated_current":
                kl = sum(post[i] * math.log(post[i] / w[i]) for i in range(len(w)) if w[i] > 0)
            else:
                kl = sum(w[i] * math.log(w[i] / post[i]) for i in range(len(w)) if w[i] > 0)
            terms.append(p_y * kl)
        out.append(terms)
    return np.array(out)


@pytest.mark.parametrize("direction", ["updated_current", "current_updated"])
def test_gains_equal_a_brute_force_with_weights(direction):
    rng = np.random.default_rng(1)
    q = rng.normal(size=(5, 3, 4))
    pairs = np.array([[0, 0], [1, 3], [2, 1], [2, 2]])
    w = np.array([0.1, 0.4, 0.0, 0.2, 0.3])
    gain = critique_gains(q, pairs, 2.5, weights=w * 7.0, divergence=direction)
    brute = _brute_gain(q, pairs, 2.5, w, direction)
    np.testing.assert_allclose(gain.g_plus, brute[:, 0], rtol=1e-10)
    np.testing.assert_allclose(gain.g_minus, brute[:, 1], rtol=1e-10)
    # a critic who flips 20 % of the labels: less to learn from each, by the same sums
    noisy = critique_gains(q, pairs, 2.5, w * 7.0, direction, label_noise=0.2)
    brute_noisy = _brute_gain(q, pairs, 2.5, w, direction, eps=0.2)
    np.testing.assert_allclose(noisy.g_plus, brute_noisy[:, 0], rtol=1e-10)
    np.testing.assert_allclose(noisy.g_minus, brute_noisy[:, 1], rtol=1e-10)
    assert np.all(noisy.g_plus + noisy.g_minus < gain.g_plus + gain.g_minus)
    # the predictive P(+) = sum_i p_i Pr(a in O(s) | w_i), not P(-)
    p_good = [w @ [_p_good(qi, s, a, 2.5) for qi in q] for s, a in pairs]
    np.testing.assert_allclose(gain.p_good, p_good, rtol=1e-12)
    assert np.ptp(gain.p_good) > 0.1 and not np.allclose(gain.p_good, 0.5, atol=0.05)


def test_trajectory_gains_equal_brute_force():
    rng = np.random.default_rng(2)
    q = rng.normal(size=(6, 4, 3))
    pairs = np.array([[0, 0], [1, 2], [3, 1]])
    alpha = 1.5
    pg = np.array([[_p_good(qi, s, a, alpha) for s, a in pairs] for qi in q])  # (N, n)
    w = np.full(6, 1 / 6)
    # joint: sum over the 8 label vectors of P(y) KL(Be'_y || Be)
    joint = 0.0
    h_y = 0.0
    for ys in itertools.product((1, 0), repeat=3):
        lik = np.prod([pg[:, t] if y else 1 - pg[:, t] for t, y in enumerate(ys)], axis=0)
        p_y = float(w @ lik)
        post = w * lik / p_y
        joint += p_y * float(np.sum(post * np.log(post / w)))
        h_y -= p_y * math.log(p_y)
    got = trajectory_info_gain(q, pairs, alpha, method="joint")
    assert got == pytest.approx(joint, rel=1e-10)
    # ... the mutual information H(Y) - E_i H(Y | i), labels independent given the sample
    h_cond = -np.sum(pg * np.log(pg) + (1 - pg) * np.log(1 - pg), axis=1).mean()
    assert got == pytest.approx(h_y - h_cond, rel=1e-10)
    # ... at most the sum of the pairs' own gains (conditionally independent labels)
    single = critique_gains(q, pairs, alpha)
    assert got <= float(np.sum(single.g_plus + single.g_minus)) + 1e-12
    # predicted: discounted gains, each belief updated with the more likely label
    wt, pred = w.copy(), 0.0
    for t in range(3):
        g = _brute_gain(q, pairs[t : t + 1], alpha, wt, "updated_current")[0]
        pred += 0.8**t * (g[0] + g[1])
        p_good = float(wt @ pg[:, t])
        wt = wt * (pg[:, t] if p_good > 0.5 else 1 - pg[:, t])
        wt /= wt.sum()
    got = trajectory_info_gain(q, pairs, alpha, method="predicted", discount=0.8)
    assert got == pytest.approx(pred, rel=1e-10)
    # one pair: both are G+ + G-
    one = float(single.g_plus[1] + single.g_minus[1])
    for method in ("predicted", "joint"):
        assert trajectory_info_gain(q, pairs[1:2], alpha, method=method) == pytest.approx(one)
    assert trajectory_info_gain(q, np.zeros((0, 2), dtype=int), alpha) == 0.0


@pytest.mark.parametrize("data", ["bad only", "good, bad and a demo", "noisy labels"])
def test_sampler_matches_the_exact_posterior_of_a_two_feature_task(data):
    # k = 2: the L1 circle is 4 segments w = (s1 u, s2 (1 - u)), u ~ U(0, 1) under the prior;
    # the posterior of E[w_1 - w_0] and P(w_1 > w_0) is a 1-d integral per segment
    phi = np.eye(2)[[0, 1, 0, 1, 0, 0]]
    g = FeatureGrid(3, 2, phi, np.array([-0.3, 0.7]), np.array([0, 2]), 1.0, 0.8)
    _, _, pi = g.policy_iteration()
    eps = 0.0
    if data == "bad only":  # three non-optimal moves labelled bad (the prior has E = 0)
        good, bad, demos, alpha, c = None, np.array([[0, 2], [2, 3], [4, 0]]), None, 3.0, 1.0
    elif data == "noisy labels":  # the same, and one optimal move labelled bad, eps = 0.2
        good, demos, alpha, c, eps = None, None, 3.0, 1.0, 0.2
        bad = np.array([[0, 2], [2, 3], [4, 0], [5, pi[5]]])
    else:
        good = np.array([[0, pi[0]], [5, pi[5]]])
        bad = np.array([[2, (pi[2] + 1) % 4], [4, (pi[4] + 2) % 4]])
        demos, alpha, c = np.array([[1, pi[1]]]), 2.0, 1.5
    u = (np.arange(250) + 0.5) / 250
    ws = np.array([[s1 * x, s2 * (1 - x)] for s1 in (-1, 1) for s2 in (-1, 1) for x in u])
    log_lik = []
    for w in ws:
        q = g.policy_iteration(w)[1]
        ll = critique_log_likelihood(q, good, bad, alpha, label_noise=eps)
        log_lik.append(ll + (0.0 if demos is None else demo_log_likelihood(q, demos, c)))
    lik = np.exp(np.array(log_lik) - max(log_lik))
    gap = ws[:, 1] - ws[:, 0]
    exact_mean = lik @ gap / lik.sum()
    exact_p = lik @ (gap > 0) / lik.sum()
    # the labels move the posterior well away from the prior's 0 (less with a contradiction)
    assert exact_mean > (0.2 if eps else 0.4)
    birl = CritiqueBIRL(
        alpha=alpha, c=c, n_samples=1500, step=1.0, burn=200, thin=2, label_noise=eps
    )
    birl.fit(g, demos, np.random.default_rng(0), good=good, bad=bad)
    s = birl.samples_[:, 1] - birl.samples_[:, 0]
    for stat, exact in ((s, exact_mean), (s > 0, exact_p)):
        batches = stat.reshape(20, -1).mean(axis=1)  # batch means: SE under autocorrelation
        se = batches.std(ddof=1) / math.sqrt(20)
        assert abs(stat.mean() - exact) <= 5 * se, (stat.mean(), exact, se)
    np.testing.assert_allclose(np.abs(birl.samples_).sum(axis=1), 1.0)
    # each kept sample's cached Q* and total log-likelihood, recomputed independently
    for i in (0, 1234, 1499):
        q = g.policy_iteration(birl.samples_[i])[1]
        np.testing.assert_allclose(birl.q_values_[i], q, atol=1e-10)
        ll = critique_log_likelihood(q, good, bad, alpha, label_noise=eps)
        ll += 0.0 if demos is None else demo_log_likelihood(q, demos, c)
        assert birl.log_likelihoods_[i] == pytest.approx(ll, rel=1e-9)


def test_without_critiques_the_chain_is_policy_walk():
    g = FeatureGrid.random(FeatureGridConfig(4, 3, 3, 3, 0.9, 0.9), np.random.default_rng(5))
    pi = g.policy_iteration()[2]
    demos = np.array([[0, pi[0]], [4, pi[4]], [7, pi[7]]])
    a = PolicyWalkBIRL(c=5.0, n_samples=80, step=0.4, burn=30, thin=2)
    a.fit(g, demos, np.random.default_rng(9))
    b = CritiqueBIRL(alpha=1.0, c=5.0, n_samples=80, step=0.4, burn=30, thin=2)
    b.fit(g, demos, np.random.default_rng(9))
    np.testing.assert_allclose(b.samples_, a.samples_, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(b.policies_, a.policies_)
    np.testing.assert_allclose(b.log_likelihoods_, a.log_likelihoods_, rtol=1e-12)
    assert b.acceptance_rate_ == a.acceptance_rate_
    np.testing.assert_allclose(b.map_weights_, a.map_weights_, atol=1e-14)
    # the cached Q equal those the active-IRL helper solves from the weights
    np.testing.assert_allclose(
        posterior_q_values(b, g), posterior_q_values(b.samples_, g), atol=1e-9
    )


def test_critic_labels_are_argmax_q_membership():
    for p_success in (1.0, 0.8):
        g = FeatureGrid.random(
            FeatureGridConfig(4, 4, 3, 4, p_success, 0.9), np.random.default_rng(3)
        )
        critic = SimulatedCritic(g)
        # an independent solver: value iteration to 1e-12
        _, q, _ = g.value_iteration(tol=1e-12)
        gaps = q.max(axis=1, keepdims=True) - q
        assert np.all((gaps < 1e-9) | (gaps > 1e-6))  # no near-ties to blur the comparison
        pairs = np.array([(s, a) for s in range(16) for a in range(4)])
        labels = critic.label(pairs)
        np.testing.assert_array_equal(labels, (gaps < 1e-9).reshape(-1))
        assert labels.sum() >= 16 and critic.n_labels == 64 and critic.n_flipped == 0
        assert critic.error_rate(critic.policy) == 0.0
        worst = np.argmin(q, axis=1)
        assert critic.error_rate(worst) == pytest.approx(np.mean(gaps[np.arange(16), worst] > 1e-6))
    g = FeatureGrid.random(FeatureGridConfig(4, 4, 3, 4, 1.0, 0.9), np.random.default_rng(3))
    truth = SimulatedCritic(g).label(pairs)
    always = SimulatedCritic(g, 1 - 1e-12, np.random.default_rng(0))
    np.testing.assert_array_equal(always.label(pairs), ~truth)
    noisy = SimulatedCritic(g, 0.3, np.random.default_rng(1))
    flips = np.concatenate([noisy.label(pairs) != truth for _ in range(50)])
    assert noisy.n_flipped == int(flips.sum()) and noisy.n_labels == flips.size
    assert abs(flips.mean() - 0.3) <= 5 * math.sqrt(0.3 * 0.7 / flips.size)


def test_critic_marks_ties_optimal():
    # corridor cell 1: up, down and right all stay (Q = 2), left is worse
    critic = SimulatedCritic(corridor())
    np.testing.assert_array_equal(critic.optimal, [[0, 0, 0, 1], [1, 1, 0, 1]])


def _small():
    g = FeatureGrid.random(FeatureGridConfig(4, 4, 3, 16, 1.0, 0.9), np.random.default_rng(11))
    critic = SimulatedCritic(g)
    init = np.array([[0, critic.policy[0]], [5, critic.policy[5]]])
    return g, critic, init


def _learner(strategy: str, **kw) -> ActiveCritiqueIRL:
    base = dict(n_rounds=3, horizon=3, n_candidates=4, alpha=10.0, c=10.0)
    base.update(n_samples=40, burn=40, thin=1)
    return ActiveCritiqueIRL(strategy, **{**base, **kw})


def test_candidate_trajectories_are_rollouts_of_the_named_policies():
    g, critic, init = _small()
    birl = CritiqueBIRL(10.0, 10.0, 30, 0.3, 20, 1).fit(g, init, np.random.default_rng(0))
    pi_eval = critic.policy
    starts = np.array([3, 9])
    cands = candidate_trajectories(birl, g, pi_eval, 6, 4, np.random.default_rng(1), starts)
    assert len(cands) == 6
    for j, pairs in enumerate(cands):
        assert 1 <= pairs.shape[0] <= 4 and pairs[0, 0] in starts
        for (s, a), (s2, _) in zip(pairs[:-1], pairs[1:], strict=True):
            assert g.next_state[s, a] == s2  # a feasible deterministic rollout
        if j == 0:
            np.testing.assert_array_equal(pairs[:, 1], pi_eval[pairs[:, 0]])
        else:  # some sample's optimal policy
            assert any(np.array_equal(pairs[:, 1], p[pairs[:, 0]]) for p in birl.policies_)


def test_info_gain_loop_labels_and_refits():
    g, critic, init = _small()
    a = _learner("info_gain").fit(g, critic, np.random.default_rng(4), init_demos=init)
    b = _learner("info_gain").fit(g, critic, np.random.default_rng(4), init_demos=init)
    assert len(a.queries_) == 3 and a.policies_.shape == (4, 16)
    for r in range(3):
        sc = a.candidate_scores_[r]
        assert sc.shape == (4,) and sc[a.chosen_[r]] == pytest.approx(sc.max(), rel=1e-12)
        np.testing.assert_array_equal(a.queries_[r], b.queries_[r])  # seeded
        q = a.queries_[r]
        np.testing.assert_array_equal(a.labels_[r], critic.optimal[q[:, 0], q[:, 1]])
    labelled = np.concatenate(a.queries_)
    assert len({tuple(p) for p in labelled.tolist()} | {tuple(p) for p in init.tolist()}) == (
        labelled.shape[0] + 2
    )  # no pair labelled twice, none of the demonstrated ones
    assert a.good_.shape[0] + a.bad_.shape[0] == labelled.shape[0]
    assert np.all(critic.optimal[a.good_[:, 0], a.good_[:, 1]])
    assert not np.any(critic.optimal[a.bad_[:, 0], a.bad_[:, 1]])
    np.testing.assert_array_equal(a.n_labels_, np.cumsum([0] + [len(q) for q in a.queries_]))
    np.testing.assert_array_equal(a.demos_, init)
    # the last chain used every label
    birl = a.birl_
    for i in (0, 39):
        ll = critique_log_likelihood(birl.q_values_[i], a.good_, a.bad_, 10.0)
        ll += demo_log_likelihood(birl.q_values_[i], init, 10.0)
        assert birl.log_likelihoods_[i] == pytest.approx(ll, rel=1e-9)
    np.testing.assert_array_equal(a.policies_[-1], g.policy_iteration(birl.map_weights_)[2])


def test_random_and_demo_baselines():
    g, critic, init = _small()
    r = _learner("random").fit(g, critic, np.random.default_rng(4), init_demos=init)
    for sc, q in zip(r.candidate_scores_, r.queries_, strict=True):
        assert sc.shape == (4,) and q.shape[0] >= 1  # a candidate with something new
    d = _learner("demo").fit(g, critic, np.random.default_rng(4), init_demos=init)
    assert d.good_.shape[0] == 0 and d.bad_.shape[0] == 0
    assert list(d.chosen_) == [-1, -1, -1]
    shown = np.concatenate(d.queries_)
    np.testing.assert_array_equal(shown[:, 1], critic.policy[shown[:, 0]])  # the oracle's actions
    np.testing.assert_array_equal(d.demos_, np.concatenate([init, shown]))
    starts = [q[0, 0] for q in d.queries_ if q.shape[0]]
    assert not set(starts) & {0, 5} and len(set(starts)) == len(starts)


def test_candidates_use_the_eval_policy_and_distinct_samples():
    g, _, _ = _small()
    # a 3-sample prior chain whose three policies give three different rollouts from one state
    birl = CritiqueBIRL(10.0, 10.0, 3, 2.0, 0, 7).fit(g, None, np.random.default_rng(0))
    for s0 in range(g.n_states):
        rolls = [demo_pairs(*g.rollout(p, s0, 4)) for p in birl.policies_]
        if len({r.tobytes() + bytes(r.shape[0]) for r in rolls}) == 3:
            break
    else:
        raise AssertionError("no state where the three samples' rollouts differ")
    stay_up = np.zeros(g.n_states, dtype=np.int64)  # a policy no sample follows: always "up"
    for seed in range(5):
        cands = candidate_trajectories(
            birl, g, stay_up, 4, 4, np.random.default_rng(seed), np.array([s0])
        )
        np.testing.assert_array_equal(cands[0], demo_pairs(*g.rollout(stay_up, s0, 4)))
        # n - 1 = 3 = N samples: each sample exactly once, in some order
        got = sorted(c.tobytes() for c in cands[1:])
        assert got == sorted(r.tobytes() for r in rolls)


def _round0_chain(learner: ActiveCritiqueIRL, g, init, seed: int) -> CritiqueBIRL:
    """The chain ``fit`` runs before round 1: the first draws of its generator."""
    demos = np.zeros((0, 2), dtype=np.int64) if init is None else init
    b = CritiqueBIRL(
        learner.alpha, learner.c, learner.n_samples, learner.step, learner.burn, learner.thin
    )
    return b.fit(g, demos, np.random.default_rng(seed))


@pytest.mark.parametrize(
    "options",
    [
        dict(trajectory_gain="joint", divergence="current_updated"),
        dict(trajectory_gain="predicted", gain_discount=0.5),
        dict(trajectory_gain="predicted", label_noise=0.25),
    ],
)
def test_loop_scores_with_its_own_label_model_and_options(options):
    g, critic, init = _small()
    learner = _learner("info_gain", n_rounds=1, alpha=4.0, c=25.0, **options)
    learner.fit(g, critic, np.random.default_rng(7), init_demos=init)
    b0 = _round0_chain(learner, g, init, 7)
    np.testing.assert_array_equal(learner.policies_[0], g.policy_iteration(b0.map_weights_)[2])
    j = learner.chosen_[0]
    want = trajectory_info_gain(
        b0.q_values_,
        learner.queries_[0],
        4.0,
        method=options["trajectory_gain"],
        discount=options.get("gain_discount", 0.9),
        divergence=options.get("divergence", "updated_current"),
        label_noise=options.get("label_noise", 0.0),
    )
    assert learner.candidate_scores_[0][j] == pytest.approx(want, rel=1e-12)
    # the refitted posterior's label model is the learner's too
    assert learner.birl_.label_noise == options.get("label_noise", 0.0)
    log_lik = critique_log_likelihood(
        learner.birl_.q_values_[0], learner.good_, learner.bad_, 4.0,
        label_noise=learner.birl_.label_noise,
    )  # fmt: skip
    demo_part = demo_log_likelihood(learner.birl_.q_values_[0], learner.demos_, 25.0)
    assert learner.birl_.log_likelihoods_[0] == pytest.approx(log_lik + demo_part, rel=1e-9)
    # the demonstrations' confidence c is not the critique model's alpha
    other = trajectory_info_gain(b0.q_values_, learner.queries_[0], 25.0, **_gain_kw(options))
    assert abs(other - want) > 1e-3 * want


def _gain_kw(options: dict) -> dict:
    return dict(
        method=options["trajectory_gain"],
        discount=options.get("gain_discount", 0.9),
        divergence=options.get("divergence", "updated_current"),
        label_noise=options.get("label_noise", 0.0),
    )


def test_eval_policy_is_the_map_or_the_mean_policy():
    g, critic, _ = _small()
    got = {}
    for ev in ("map", "mean"):
        a = _learner("info_gain", n_rounds=1, eval_policy=ev)
        a.fit(g, critic, np.random.default_rng(5))
        mp = g.policy_iteration(a.birl_.map_weights_)[2]
        mn = g.policy_iteration(a.birl_.samples_.mean(axis=0))[2]
        assert np.any(mp != mn)  # the two differ here (no initial demonstrations)
        got[ev] = (a.policies_[-1], mp, mn)
    np.testing.assert_array_equal(got["map"][0], got["map"][1])
    np.testing.assert_array_equal(got["mean"][0], got["mean"][2])


def test_random_prefers_candidates_with_something_new():
    g, critic, init = _small()
    # one-step candidates from one state: most of them repeat an already labelled pair
    some = 0
    for seed in range(5):
        r = _learner("random", n_rounds=4, horizon=1, n_candidates=6)
        r.fit(g, critic, np.random.default_rng(seed), init_demos=init, start_states=np.array([6]))
        for sc, q in zip(r.candidate_scores_, r.queries_, strict=True):
            if (sc > 0).any():  # a candidate with a new pair existed
                assert q.shape[0] == 1
                some += int((sc == 0).any())
    assert some >= 3  # ... next to candidates with nothing new
    # info_gain: once nothing at state 6 is new, every candidate scores 0 and the tie is broken
    # uniformly, not always by the first candidate
    tied = []
    for seed in range(5):
        a = _learner("info_gain", n_rounds=4, horizon=1, n_candidates=6)
        a.fit(g, critic, np.random.default_rng(seed), init_demos=init, start_states=np.array([6]))
        for sc, j in zip(a.candidate_scores_, a.chosen_, strict=True):
            assert sc[j] == sc.max()
            if np.all(sc == sc[0]):
                tied.append(int(j))
    assert len(tied) >= 5 and len(set(tied)) >= 2


def test_demo_baseline_asks_new_states_of_the_critic_and_stops_when_none_is_left():
    g2 = FeatureGrid.random(FeatureGridConfig(2, 2, 2, 4, 1.0, 0.9), np.random.default_rng(3))
    c2 = SimulatedCritic(g2)
    d = _learner("demo", n_rounds=6, horizon=1)
    d.fit(g2, c2, np.random.default_rng(0), init_demos=np.array([[0, c2.policy[0]]]))
    assert len(d.queries_) == 3 and d.policies_.shape == (4, 4)  # 3 states were left
    assert sorted(int(q[0, 0]) for q in d.queries_) == [1, 2, 3]
    np.testing.assert_array_equal(d.n_labels_, [0, 1, 2, 3])
    # with no initial data the evaluation policy is wrong somewhere the demonstrator goes; the
    # demonstrations are still the critic's optimal actions
    g, critic, _ = _small()
    d = _learner("demo", n_rounds=3, horizon=3).fit(g, critic, np.random.default_rng(5))
    shown = np.concatenate(d.queries_)
    np.testing.assert_array_equal(shown[:, 1], critic.policy[shown[:, 0]])
    assert any(
        np.any(d.policies_[r][q[:, 0]] != critic.policy[q[:, 0]]) for r, q in enumerate(d.queries_)
    )


@pytest.mark.parametrize("var_alpha", [0.7, 0.95])
def test_demo_baseline_asks_at_the_var_state_of_its_quantile(var_alpha):
    g = FeatureGrid.random(FeatureGridConfig(4, 4, 4, 16, 1.0, 0.9), np.random.default_rng(100))
    critic = SimulatedCritic(g)
    d = _learner("demo", n_rounds=1, var_alpha=var_alpha).fit(g, critic, np.random.default_rng(0))
    b0 = _round0_chain(d, g, None, 0)
    risk = query_scores("risk", b0, g, d.policies_[0], var_alpha, d.c)
    (best,) = np.flatnonzero(risk >= risk.max() - 1e-12)  # unique here, for both quantiles
    other = query_scores("risk", b0, g, d.policies_[0], 1.65 - var_alpha, d.c)
    assert int(np.argmax(other)) != best  # the quantile decides the state
    assert d.queries_[0][0, 0] == best


def test_bad_inputs_raise_with_expected_and_got():
    q = Q_CORRIDOR
    cases = [
        (lambda: critique_log_likelihood(q[0], None, None, 1.0), "q_values must have shape (S, A)"),
        (lambda: critique_log_likelihood(q[:, :1], None, None, 1.0), "at least 2 actions"),
        (
            lambda: critique_log_likelihood(q * np.nan, None, None, 1.0),
            "q_values must be finite, got 8 non-finite",
        ),
        (
            lambda: critique_label_log_probs(np.zeros((1, 1, 2, 2)), np.array([[0, 0]]), 1.0),
            "q_values must have shape (S, A) or (N, S, A) with at least 2 actions",
        ),
        (lambda: critique_log_likelihood(q, np.array([0, 1]), None, 1.0), "got (2,)"),
        (
            lambda: critique_log_likelihood(q, np.array([[2, 0]]), None, 1.0),
            "good states must be in [0, 2), got [2, 2]",
        ),
        (
            lambda: critique_log_likelihood(q, None, np.array([[0, 4]]), 1.0),
            "bad actions must be in [0, 4), got [4, 4]",
        ),
        (
            lambda: critique_log_likelihood(q, np.array([[0.0, 1.0]]), None, 1.0),
            "good must be ints, got dtype float64",
        ),
        (
            lambda: critique_log_likelihood(q, None, None, 0.0),
            "alpha must be a finite number > 0, got 0.0",
        ),
        (
            lambda: critique_log_likelihood(q, None, None, -2),
            "alpha must be a finite number > 0, got -2",
        ),
        (
            lambda: critique_log_likelihood(q, None, None, math.inf),
            "alpha must be a finite number > 0, got inf",
        ),
        (
            lambda: critique_log_likelihood(q, None, None, 1.0, label_noise=0.5),
            "label_noise must be a number in [0, 0.5), got 0.5",
        ),
        (
            lambda: critique_label_log_probs(q, np.array([[0, 0]]), 1.0, label_noise=True),
            "label_noise must be a number in [0, 0.5), got True",
        ),
        (
            lambda: CritiqueBIRL(label_noise=-0.1).fit(corridor(), None, np.random.default_rng(0)),
            "label_noise must be a number in [0, 0.5), got -0.1",
        ),
        (lambda: critique_gains(q, np.array([[0, 0]]), 1.0), "q_samples must have shape (N, S, A)"),
        (
            lambda: critique_gains(Q_THREE, np.array([[0, 0]]), 1.0, weights=np.ones(2)),
            "weights must have shape (3,), got (2,)",
        ),
        (
            lambda: critique_gains(Q_THREE, np.array([[0, 0]]), 1.0, weights=-np.ones(3)),
            "weights must be finite, >= 0 and not all 0, got min -1.0, max -1.0",
        ),
        (
            lambda: critique_gains(Q_THREE, np.array([[0, 0]]), 1.0, divergence="js"),
            "divergence must be one of",
        ),
        (
            lambda: trajectory_info_gain(Q_THREE, np.array([[0, 0]]), 1.0, method="sum"),
            "method must be one of ('predicted', 'joint'), got 'sum'",
        ),
        (
            lambda: trajectory_info_gain(Q_THREE, np.array([[0, 0]]), 1.0, discount=0.0),
            "discount must be a number in (0, 1], got 0.0",
        ),
        (
            lambda: trajectory_info_gain(
                Q_THREE, np.zeros((13, 2), dtype=int), 1.0, method="joint"
            ),
            f"<= {MAX_JOINT_PAIRS}, got 13",
        ),
        (lambda: SimulatedCritic(corridor(), 1.0), "flip_prob must be in [0, 1), got 1.0"),
        (lambda: SimulatedCritic(corridor(), 0.1), "rng must be a numpy.random.Generator"),
        (
            lambda: SimulatedCritic(corridor()).label(np.array([[0, 7]])),
            "pairs actions must be in [0, 4), got [7, 7]",
        ),
        (
            lambda: SimulatedCritic(corridor()).error_rate(np.array([0, 1, 2])),
            "policy must be (2,) int actions",
        ),
    ]
    for call, msg in cases:
        with pytest.raises(ValueError, match=re.escape(msg)):
            call()
    g, critic, init = _small()
    rng = np.random.default_rng(0)
    loop_cases = [
        (
            dict(strategy="active"),
            "strategy must be one of ('info_gain', 'random', 'demo'), got 'active'",
        ),
        (dict(alpha=0.0), "alpha must be a finite number > 0, got 0.0"),
        (dict(horizon=0), "horizon must be an int >= 1, got 0"),
        (dict(trajectory_gain="joint", horizon=13), "needs horizon <= 12"),
        (dict(demo_criterion="oracle"), "demo_criterion must be one of"),
        (dict(var_alpha=1.0), "var_alpha must be a number in (0, 1), got 1.0"),
    ]
    for kw, msg in loop_cases:
        with pytest.raises(ValueError, match=re.escape(msg)):
            _learner(kw.pop("strategy", "info_gain"), **kw).fit(g, critic, rng)
    other = SimulatedCritic(corridor())
    with pytest.raises(
        ValueError,
        match=re.escape("critic's world must have the grid's 16 states and 4 actions, got 2 and 4"),
    ):
        _learner("random").fit(g, other, rng)
    with pytest.raises(ValueError, match=re.escape("init_demos states must be in [0, 16)")):
        _learner("random").fit(g, critic, rng, init_demos=np.array([[16, 0]]))
    with pytest.raises(
        ValueError,
        match=re.escape("distinct ints in [0, 16), got int64 (2,): [1, 1]"),
    ):
        _learner("random").fit(g, critic, rng, start_states=np.array([1, 1]))
    birl = CritiqueBIRL(10.0, 10.0, 5, 0.3, 0, 1).fit(g, init, rng)
    pi = critic.policy
    for starts, got in (
        (np.array([1.5]), "got float64 (1,): [1.5]"),
        (np.array([], dtype=int), "got int64 (0,): []"),
        (np.array([16]), "got int64 (1,): [16]"),
    ):
        with pytest.raises(ValueError, match=re.escape(f"in [0, 16), {got}")):
            candidate_trajectories(birl, g, pi, 3, 2, rng, starts)
    with pytest.raises(ValueError, match=re.escape("rng must be a numpy.random.Generator")):
        candidate_trajectories(birl, g, pi, 3, 2, 0)
    for call in (
        lambda: SimulatedCritic("grid"),
        lambda: CritiqueBIRL().fit("grid", None, rng),
        lambda: _learner("random").fit("grid", critic, rng),
    ):
        with pytest.raises(ValueError, match=re.escape("grid must be a FeatureGrid, got str")):
            call()
    with pytest.raises(ValueError, match=re.escape("rng must be a numpy.random.Generator")):
        _learner("random").fit(g, critic, 0)
    with pytest.raises(ValueError, match=re.escape("bad must have shape (n, 2)")):
        CritiqueBIRL().fit(g, None, rng, bad=np.zeros(3, dtype=int))
