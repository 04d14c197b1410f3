from __future__ import annotations

import re

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import scenarios
from swarm.env import SwarmEnv, observation_size

SMALL = {"maze": {}, "arena": {}, "docking": {}, "swarm": {"n_robots": 6}}


@pytest.mark.parametrize("name", scenarios.names())
def test_pettingzoo_parallel_api(name):
    env = SwarmEnv(name, **SMALL[name])
    parallel_api_test(env, num_cycles=60)


@pytest.mark.parametrize("name", scenarios.names())
def test_pettingzoo_parallel_seed(name):
    parallel_seed_test(lambda: SwarmEnv(name, **SMALL[name]))


def test_every_registered_scenario_has_a_smoke_config():
    assert sorted(SMALL) == scenarios.names()


def test_spaces_are_cached_objects():
    env = SwarmEnv("arena")
    assert env.observation_space("robot_0") is env.observation_space("robot_0")
    assert env.action_space("robot_1") is env.action_space("robot_1")
    assert env.observation_space("robot_0").shape == (8,)


def test_observation_layout_sizes():
    assert observation_size(scenarios.get("maze")) == 8
    assert observation_size(scenarios.get("docking")) == 8 + 6
    assert observation_size(scenarios.get("arena", zone_sensor=True)) == 8 + 5
    assert observation_size(scenarios.get("maze", ir_rays=16)) == 16


def test_same_seed_same_trajectory_and_other_seed_differs():
    def run(seed):
        env = SwarmEnv("swarm", n_robots=10)
        obs = env.reset_arrays(seed=seed)
        rng = np.random.default_rng(1)
        out = []
        for _ in range(50):
            obs, *_ = env.step_arrays(rng.uniform(-1, 1, (10, 2)))
            out.append(env.poses)
        return np.array(out), obs

    a, oa = run(4)
    b, ob = run(4)
    c, _ = run(5)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(oa, ob)
    assert not np.allclose(a, c)


def test_an_episode_does_not_depend_on_the_episodes_before_it():
    # pymunk keeps contacts (warm-start impulses) and its spatial index's order across steps; a
    # reset used to keep them, so the same seed after another episode gave another trajectory
    def episode(env, seed, steps=150):
        env.reset_arrays(seed=seed)
        rng = np.random.default_rng(seed)
        out = []
        for t in range(steps):
            if t % 20 == 0:  # persistent commands push robots into walls and each other
                a = rng.uniform(-1, 1, (env.n, 2))
            env.step_arrays(a)
            out.append(env.poses)
        return np.array(out)

    fresh = episode(SwarmEnv("swarm", n_robots=20), 0)
    env = SwarmEnv("swarm", n_robots=20)
    episode(env, 1)
    np.testing.assert_array_equal(episode(env, 0), fresh)
    episode(env, 2, steps=7)
    np.testing.assert_array_equal(episode(env, 0), fresh)


def test_copies_are_independent_replicas():
    single = SwarmEnv("arena")
    multi = SwarmEnv("arena", copies=3)
    s0 = single.reset_arrays(seed=2)
    m0 = multi.reset_arrays(seed=2, common_start=True)
    np.testing.assert_allclose(m0[:2], s0)
    np.testing.assert_allclose(m0[2:4], s0)
    rng = np.random.default_rng(0)
    for _ in range(100):
        a = rng.uniform(-1, 1, (2, 2))
        s, *_ = single.step_arrays(a)
        # copies 1 and 2 get other actions: copy 0 must not notice
        m, *_ = multi.step_arrays(np.vstack([a, rng.uniform(-1, 1, (4, 2))]))
    np.testing.assert_allclose(multi.positions[:2], single.positions, atol=1e-9)
    np.testing.assert_allclose(m[:2], s, atol=1e-6)


def test_straight_drive_speed_and_spin_rate():
    env = SwarmEnv("swarm", n_robots=1)
    env.reset_arrays(poses=np.array([[1.0, 1.0, 0.0]]))
    for _ in range(10):
        env.step_arrays(np.array([[1.0, 1.0]]))
    # 10 steps of 0.1 s at 0.13 m/s
    np.testing.assert_allclose(env.positions[0], [1.13, 1.0], atol=1e-6)
    env.reset_arrays(poses=np.array([[1.0, 1.0, 0.0]]))
    env.step_arrays(np.array([[-0.5, 0.5]]))
    # omega = (0.065 + 0.065) / 0.053 rad/s for 0.1 s
    assert env.headings[0] == pytest.approx(0.13 / 0.053 * 0.1, rel=1e-6)
    np.testing.assert_allclose(env.positions[0], [1.0, 1.0], atol=1e-9)


def test_actions_are_clipped():
    env = SwarmEnv("swarm", n_robots=1)
    env.reset_arrays(poses=np.array([[1.0, 1.0, 0.0]]))
    env.step_arrays(np.array([[5.0, 5.0]]))
    assert env.positions[0, 0] == pytest.approx(1.013)


def test_truncation_after_max_cycles():
    env = SwarmEnv("maze", max_cycles=3)
    env.reset(seed=0)
    seen = []
    for _ in range(3):
        *_, trunc, _ = env.step({"robot_0": np.zeros(2)})
        seen.append(trunc["robot_0"])
    assert seen == [False, False, True]
    assert env.agents == []
    with pytest.raises(ValueError, match="finished episode"):
        env.step_arrays(np.zeros((1, 2)))


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        (np.zeros((3, 2)), "actions must have shape (2, 2), got (3, 2)"),
        (np.zeros(4), "actions must have shape (2, 2), got (4,)"),
        (np.array([[np.nan, 0], [0, 0]]), "actions must be finite, got NaN or inf"),
        (np.array([[np.inf, 0], [0, 0]]), "actions must be finite, got NaN or inf"),
        (np.array([["a", "b"], ["c", "d"]]), "actions must be a real numeric array, got dtype <U1"),
        (np.zeros((2, 2), dtype=bool), "actions must be a real numeric array, got dtype bool"),
    ],
)
def test_bad_array_actions(actions, message):
    env = SwarmEnv("arena")
    env.reset_arrays(seed=0)
    with pytest.raises(ValueError, match=re.escape(message)):
        env.step_arrays(actions)


def test_bad_dict_actions():
    env = SwarmEnv("arena")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=re.escape("unknown agent 'robot_7' in actions")):
        env.step({"robot_0": [0, 0], "robot_1": [0, 0], "robot_7": [0, 0]})
    with pytest.raises(
        ValueError, match=re.escape("actions missing for live agent(s) ['robot_1']")
    ):
        env.step({"robot_0": [0, 0]})
    with pytest.raises(
        ValueError, match=re.escape("action of robot_1 must have shape (2,), got (3,)")
    ):
        env.step({"robot_0": [0, 0], "robot_1": [0, 0, 0]})
    with pytest.raises(ValueError, match=re.escape("unknown agent 'nobody'")):
        env.observation_space("nobody")


def test_bad_construction():
    with pytest.raises(ValueError, match=re.escape("unknown scenario 'nope'")):
        SwarmEnv("nope")
    with pytest.raises(ValueError, match=re.escape("unknown option(s) ['speed']")):
        SwarmEnv("maze", speed=3)
    with pytest.raises(ValueError, match=re.escape("render_mode must be None or 'rgb_array'")):
        SwarmEnv("maze", render_mode="human")
    with pytest.raises(ValueError, match=re.escape("poses must have shape (1, 3), got (2,)")):
        SwarmEnv("maze").reset(options={"poses": [1.0, 2.0]})


def test_render_rgb_array():
    env = SwarmEnv("docking", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    # walls are black, the robot's colour is present, the static robot grey
    assert (img == 0).all(axis=2).any()
    assert (img == [31, 119, 180]).all(axis=2).sum() > 50
    assert (img == [90, 90, 90]).all(axis=2).sum() > 50
    assert SwarmEnv("maze").render() is None


def test_non_finite_start_poses_are_refused():
    import numpy as np
    import pytest

    from swarm.env import SwarmEnv

    env = SwarmEnv("arena")
    poses = np.tile([0.5, 0.5, 0.0], (env.n, 1))
    for bad in (np.nan, np.inf):
        p = poses.copy()
        p[1, 0] = bad
        with pytest.raises(ValueError, match=r"poses must be finite, got \[.*\] for robot 1"):
            env.reset_arrays(seed=0, poses=p)
    env.reset_arrays(seed=0, poses=poses)  # the finite poses are taken
    assert np.allclose(env.poses[:, :2], poses[:, :2])


def test_max_cycles_must_be_a_positive_integer():
    import pytest

    from swarm.env import SwarmEnv

    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="max_cycles must be an integer >= 1"):
            SwarmEnv("maze", max_cycles=bad)
    assert SwarmEnv("maze", max_cycles=3).max_cycles == 3
