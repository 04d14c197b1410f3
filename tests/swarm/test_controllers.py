from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.stats import norm

from swarm.controllers import Controller


def test_dimension():
    assert Controller(8, hidden=8).dim == 9 * 8 + 9 * 2
    assert Controller(8, hidden=0).dim == 9 * 2


def test_linear_controller_by_hand():
    c = Controller(2, hidden=0)
    # weights (k+1, 2) row-major: rows are input 0, input 1, bias
    theta = np.array([1.0, 0.0, 0.0, 2.0, 0.5, -0.5])
    obs = np.array([[0.3, 0.1]])
    np.testing.assert_allclose(c.mean(obs, theta), np.tanh([[0.3 + 0.5, 0.2 - 0.5]]))


def test_batched_per_robot_weights_equal_a_loop():
    rng = np.random.default_rng(0)
    for hidden in (0, 6):
        c = Controller(5, hidden=hidden)
        obs = rng.uniform(-1, 1, (7, 5))
        thetas = np.stack([c.init(rng) for _ in range(7)])
        batched = c.mean(obs, thetas)
        loop = np.vstack([c.mean(obs[i : i + 1], thetas[i]) for i in range(7)])
        np.testing.assert_allclose(batched, loop, rtol=1e-12)


def test_stochastic_log_prob_matches_scipy():
    rng = np.random.default_rng(1)
    c = Controller(3, hidden=4, sigma=0.2)
    theta = c.init(rng)
    obs = rng.uniform(-1, 1, (5, 3))
    acts = c.act(obs, theta, rng)
    mu = c.mean(obs, theta)
    expected = norm.logpdf(acts, loc=mu, scale=0.2).sum(axis=1)
    np.testing.assert_allclose(c.log_prob(obs, acts, theta), expected, rtol=1e-12)
    # the noise has the stated standard deviation
    big = np.repeat(obs[:1], 20_000, axis=0)
    draws = c.act(big, theta, rng) - c.mean(big, theta)
    assert draws.std() == pytest.approx(0.2, abs=5 * 0.2 / math.sqrt(2 * 40_000))


def test_bad_input():
    c = Controller(3, hidden=2)
    with pytest.raises(
        ValueError, match=re.escape(f"theta must have shape ({c.dim},) or (4, {c.dim}), got (5,)")
    ):
        c.mean(np.zeros((4, 3)), np.zeros(5))
    with pytest.raises(ValueError, match=re.escape("obs must have shape (n, 3), got (4, 2)")):
        c.mean(np.zeros((4, 2)), np.zeros(c.dim))
    with pytest.raises(ValueError, match="needs an rng"):
        Controller(3, sigma=0.1).act(np.zeros((1, 3)), np.zeros(Controller(3).dim))
    with pytest.raises(ValueError, match="log_prob needs a stochastic controller"):
        c.log_prob(np.zeros((1, 3)), np.zeros((1, 2)), np.zeros(c.dim))
    with pytest.raises(ValueError, match=re.escape("sigma must be a finite number >= 0, got -1")):
        Controller(3, sigma=-1)


def test_numpy_integers_are_taken_and_bools_refused():
    # a numpy integer (e.g. an observation size computed with numpy) used to be refused as "not an
    # integer", and True was taken for 1
    c = Controller(np.int64(3), hidden=np.int32(2), sigma=np.float32(0.5))
    assert (c.n_inputs, c.hidden, c.sigma) == (3, 2, 0.5)
    assert type(c.n_inputs) is int and type(c.hidden) is int and type(c.sigma) is float
    assert c == Controller(3, hidden=2, sigma=0.5)
    with pytest.raises(ValueError, match=re.escape("n_inputs must be an integer >= 1, got True")):
        Controller(True)
    with pytest.raises(ValueError, match=re.escape("hidden must be an integer >= 0, got False")):
        Controller(3, hidden=False)
    with pytest.raises(ValueError, match=re.escape("sigma must be a finite number >= 0, got '1'")):
        Controller(3, sigma="1")
