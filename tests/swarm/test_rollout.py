from __future__ import annotations

import re

import numpy as np
import pytest

import scenarios
from swarm.controllers import Controller
from swarm.env import SwarmEnv
from swarm.rollout import Rollouts, policy_id, rollout
from swarm.scripted import WallFollower


def test_wall_follower_gets_out_of_the_maze():
    maze = scenarios.get("maze")
    env = SwarmEnv(maze)
    for seed in range(5):
        obs = env.reset_arrays(seed=seed)
        track = [env.poses]
        for _ in range(maze.horizon):
            obs, *_ = env.step_arrays(WallFollower()(obs))
            track.append(env.poses)
        from protocol.demonstration import Demonstration

        demo = Demonstration("maze", "wall-follower", np.stack(track, axis=1), np.ones(1), maze.dt)
        assert maze.goal_met(demo), f"seed {seed}"
        assert maze.utility(demo) > 1.0


def test_batched_rollouts_equal_single_rollouts():
    sc = scenarios.get("arena", horizon=60)
    c = Controller(8, hidden=4)
    rng = np.random.default_rng(0)
    thetas = np.stack([c.init(rng, scale=2.0) for _ in range(3)])
    batch = Rollouts(sc, c).run(thetas, seed=11)
    for theta, demo in zip(thetas, batch, strict=True):
        single = rollout(sc, c, theta, seed=11)
        np.testing.assert_allclose(demo.tracks, single.tracks, atol=1e-9)
        assert demo.policy == single.policy == policy_id(theta)
        assert demo.summary == pytest.approx(single.summary)
    assert batch[0].tracks.shape == (2, 61, 3)
    assert batch[0].sensors.shape == (60, 2, 8)
    assert not np.allclose(batch[0].tracks, batch[1].tracks)


def test_rollouts_bad_input():
    c = Controller(8, hidden=2)
    with pytest.raises(
        ValueError, match=re.escape("controller expects 8 inputs, scenario 'docking' gives 14")
    ):
        Rollouts("docking", c)
    r = Rollouts("maze", c)
    with pytest.raises(
        ValueError, match=re.escape(f"thetas must have shape (K, {c.dim}), got (2, 3)")
    ):
        r.run(np.zeros((2, 3)), seed=0)
    with pytest.raises(ValueError, match="thetas must be finite"):
        r.run(np.full((1, c.dim), np.nan), seed=0)


def test_rollouts_longer_and_shorter_than_the_horizon():
    # the env truncates at the horizon by default; a longer rollout used to raise "step() called
    # on a finished episode" at step horizon + 1
    sc = scenarios.get("maze", horizon=20)
    c = Controller(8, hidden=4)
    theta = c.init(np.random.default_rng(3), scale=2.0)
    runner = Rollouts(sc, c)
    default = runner.run(theta[None], seed=5)[0]
    longer = runner.run(theta[None], seed=5, steps=35)[0]
    shorter = runner.run(theta[None], seed=5, steps=7)[0]
    assert default.tracks.shape == (1, 21, 3)
    assert longer.tracks.shape == (1, 36, 3)
    assert shorter.tracks.shape == (1, 8, 3)
    np.testing.assert_array_equal(longer.tracks[:, :21], default.tracks)
    np.testing.assert_array_equal(shorter.tracks, default.tracks[:, :8])
