"""Physics: robots never end up inside a wall or another robot."""

from __future__ import annotations

import numpy as np
import pytest

import scenarios
from scenarios.base import ROBOT_RADIUS, rect_contains, segment_point_distance
from swarm.env import SwarmEnv
from swarm.physics import World

#: allowed penetration [m]. pymunk's contacts are soft: a contact appears only once shapes overlap,
#: after at most one substep of motion (0.13 m/s x 0.025 s = 3.25 mm for two robots closing at full
#: speed, half that against a wall), and is then corrected over a few steps. Measured worst case over
#: these runs: 2.4 mm (walls), 3.1 mm (robots); 4 mm is about a ninth of the robot's radius.
TOLERANCE = 0.004


@pytest.mark.parametrize(
    ("name", "overrides"), [("swarm", {"n_robots": 40}), ("maze", {}), ("docking", {})]
)
def test_no_robot_inside_a_wall_or_another_over_10000_random_steps(name, overrides):
    env = SwarmEnv(name, max_cycles=10_000, **overrides)
    rng = np.random.default_rng(0)
    env.reset_arrays(seed=0)
    sc = env.scenario
    walls = sc.walls()
    worst_wall = worst_pair = np.inf
    statics = sc.static_robots()
    for t in range(10_000):
        # persistent random commands (changed every 20 steps) push robots into walls and each other
        if t % 20 == 0:
            a = rng.uniform(-1, 1, (env.n, 2))
        env.step_arrays(a)
        if t % 10 == 0:
            p = env.positions
            worst_wall = min(worst_wall, segment_point_distance(walls, p).min())
            if env.n > 1:
                d = np.linalg.norm(p[:, None] - p[None], axis=-1) + 9 * np.eye(env.n)
                worst_pair = min(worst_pair, d.min())
            if len(statics):
                worst_pair = min(
                    worst_pair, np.linalg.norm(p[:, None] - statics[None], axis=-1).min()
                )
            x0, y0, x1, y1 = sc.bounds()
            assert ((p > [x0, y0]) & (p < [x1, y1])).all()
            assert not rect_contains(sc.obstacles(), p).any()
    assert worst_wall > ROBOT_RADIUS - TOLERANCE
    if env.n > 1 or len(statics):
        assert worst_pair > 2 * ROBOT_RADIUS - TOLERANCE


def test_world_maps_batched_rows_to_robots():
    w = World(scenarios.get("swarm", n_robots=5), copies=2)
    poses = np.column_stack([np.linspace(0.2, 1.0, 10), np.full(10, 0.5), np.linspace(-1, 1, 10)])
    w.set_poses(poses)
    copy_of = np.arange(10) // 5
    np.testing.assert_allclose(w.positions, poses[:, :2] + w.offsets[copy_of])
    np.testing.assert_allclose(w.headings, poses[:, 2])
    with pytest.raises(ValueError, match=r"poses must have shape \(10, 3\), got \(5, 3\)"):
        w.set_poses(poses[:5])
    with pytest.raises(ValueError, match="copies must be an integer >= 1, got 0"):
        World(scenarios.get("maze"), copies=0)


def test_start_headings_are_wrapped_like_stepped_ones():
    # set_poses used to keep an unwrapped start heading until the first step
    w = World(scenarios.get("maze"))
    w.set_poses(np.array([[0.1, 0.12, 3 * np.pi / 2]]))
    assert w.headings[0] == pytest.approx(-np.pi / 2)
    w.set_poses(np.array([[0.1, 0.12, np.pi]]))
    assert w.headings[0] == pytest.approx(-np.pi)


def test_copies_takes_numpy_integers_and_refuses_bools():
    assert World(scenarios.get("maze"), copies=np.int64(3)).n == 3
    with pytest.raises(ValueError, match="copies must be an integer >= 1, got True"):
        World(scenarios.get("maze"), copies=True)
