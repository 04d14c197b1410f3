"""Hidden utilities on hand-built tracks, with hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

import scenarios
from protocol.demonstration import Demonstration
from scenarios.base import ROBOT_RADIUS, rect_contains, sample_poses, segment_point_distance


def demo(tracks: np.ndarray, name: str) -> Demonstration:
    return Demonstration(scenario=name, policy="p", tracks=tracks, descriptor=np.ones(1), dt=0.1)


def line(p, q, steps):
    t = np.linspace(0, 1, steps + 1)[:, None]
    xy = np.asarray(p) + t * (np.asarray(q) - np.asarray(p))
    return np.column_stack([xy, np.zeros(steps + 1)])


def test_segment_point_distance_by_hand():
    seg = np.array([[0.0, 0.0, 1.0, 0.0]])
    pts = np.array([[0.5, 0.3], [-0.3, 0.4], [1.0, -2.0]])
    np.testing.assert_allclose(segment_point_distance(seg, pts)[:, 0], [0.3, 0.5, 2.0])


def test_rect_contains():
    r = np.array([[0, 0, 1, 1], [0.5, 0.5, 2, 2]])
    got = rect_contains(r, np.array([[0.2, 0.2], [0.7, 0.7], [1.5, 1.5], [3, 3]]))
    assert got.tolist() == [[True, False], [True, True], [False, True], [False, False]]


def test_maze_geodesic_straight_corridor():
    maze = scenarios.get("maze")
    # in the top corridor, straight towards the exit, the geodesic distance is the straight one
    exit_x0 = maze.exit_region()[0]
    g = maze.geodesic(np.array([[exit_x0 - 0.3, 0.62], [exit_x0 - 0.1, 0.62]]))
    np.testing.assert_allclose(g, [0.3, 0.1], atol=0.012)
    # the start is much farther along the path than in a straight line
    start = np.array([[0.1, 0.12]])
    straight = np.linalg.norm(start[0] - [exit_x0, 0.5])
    assert maze.geodesic(start)[0] > 2.5 * straight


def test_maze_utility_reached_and_progress():
    maze = scenarios.get("maze")
    # a track that teleports into the exit region at step 50 of 100: 1 + (1 - 50/100) = 1.5
    tr = np.zeros((1, 101, 3))
    tr[0, :, :2] = [0.1, 0.12]
    tr[0, 50:, :2] = [0.95, 0.7]
    assert maze.utility(demo(tr, "maze")) == pytest.approx(1.5)
    assert maze.goal_met(demo(tr, "maze"))
    # no exit: progress = 1 - g_min / g_start
    tr2 = np.zeros((1, 11, 3))
    tr2[0, :, :2] = line([0.1, 0.12], [0.6, 0.12], 10)[:, :2]
    g = maze.geodesic(tr2[0, :, :2])
    expected = 1 - g.min() / g[0]
    assert maze.utility(demo(tr2, "maze")) == pytest.approx(expected)
    assert 0.1 < expected < 0.4
    assert not maze.goal_met(demo(tr2, "maze"))


def test_arena_zones_both_by_hand():
    arena = scenarios.get("arena")
    zones = arena.zones()
    centre = lambda z: [(zones[z, 0] + zones[z, 2]) / 2, (zones[z, 1] + zones[z, 3]) / 2]  # noqa: E731
    tr = np.zeros((2, 4, 3))
    # step 0: both in zone 0; step 1: robot 0 in zone 1, robot 1 in zone 2; step 2: both in zone 4
    tr[0, :, :2] = [centre(0), centre(1), centre(4), [0.5, 0.1]]
    tr[1, :, :2] = [centre(0), centre(2), centre(4), [0.5, 0.1]]
    s = arena.summarize(tr)
    assert s["zones_both"] == 2.0
    assert s["zones_any"] == 4.0
    # robot 0 visited {0, 1, 4}, robot 1 {0, 2, 4}: 3/5 each
    assert s["zones_per_robot"] == pytest.approx(0.6)
    assert arena.utility(demo(tr, "arena")) == pytest.approx(2 + 0.25 * 0.6)
    assert not arena.goal_met(demo(tr, "arena"))


def test_docking_utility():
    dock = scenarios.get("docking")
    tx, ty = dock.target
    tr = np.zeros((1, 5, 3))
    tr[0, :, :2] = [[0.2, 0.2], [0.4, 0.4], [tx - 0.08, ty], [tx - 0.08, ty], [0.5, 0.5]]
    assert dock.utility(demo(tr, "docking")) == pytest.approx(1 + (1 - 2 / 4))
    d0 = np.hypot(tx - 0.2, ty - 0.2)
    tr[0, 2:, :2] = [0.4, 0.4]
    expected = 1 - np.hypot(tx - 0.4, ty - 0.4) / d0
    assert dock.utility(demo(tr, "docking")) == pytest.approx(expected)


def _reachable_by_sampling(sw, k: int = 53) -> np.ndarray:
    """Brute force: a cell is reachable when one of ``k x k`` points spread over it (its edges
    included) is a possible robot centre: in the arena, outside the obstacles, a robot radius
    from every wall."""
    n = int(np.ceil(sw.side / sw.cell))
    out = np.zeros((n, n), dtype=bool)
    u = np.linspace(0.0, 1.0, k)
    for i in range(n):
        for j in range(n):
            x = np.minimum((i + u) * sw.cell, sw.side)
            y = np.minimum((j + u) * sw.cell, sw.side)
            p = np.stack(np.meshgrid(x, y), axis=-1).reshape(-1, 2)
            free = segment_point_distance(sw.walls(), p).min(axis=1) >= ROBOT_RADIUS
            free &= ~rect_contains(sw.obstacles(), p).any(axis=1)
            out[i, j] = free.any()
    return out


@pytest.mark.parametrize("n_robots, cell", [(2, 0.13), (20, 0.1)])
def test_swarm_reachable_cells_match_sampling(n_robots, cell):
    sw = scenarios.get("swarm", n_robots=n_robots, cell=cell)
    reach = sw.reachable_cells
    np.testing.assert_array_equal(reach, _reachable_by_sampling(sw))
    assert 0 < (~reach).sum() < reach.size
    if n_robots == 20:  # side 1.732: the last row and column are 3.2 cm wide, under a radius
        assert not reach[-1].any() and not reach[:, -1].any() and reach[:-1, :-1].sum() > 270


def test_swarm_coverage_and_aggregation():
    sw = scenarios.get("swarm", n_robots=2)
    n_cells = int(sw.reachable_cells.sum())  # side 1.5: only obstacle cells are unreachable
    assert n_cells < int(np.ceil(sw.side / sw.cell)) ** 2
    tr = np.zeros((2, 3, 3))
    tr[0, :, :2] = [[0.05, 0.05], [0.15, 0.05], [0.15, 0.05]]
    tr[1, :, :2] = [[0.05, 0.05], [0.05, 0.05], [0.35, 0.05]]
    u = sw.utilities()
    d = demo(tr, "swarm")
    assert u["coverage"](d) == pytest.approx(3 / n_cells)
    # every reachable cell's centre visited (by one robot, then held): coverage 1, the goal met
    reach = np.argwhere(sw.reachable_cells)
    full = np.zeros((2, len(reach), 3))
    full[0, :, :2] = np.clip((reach + 0.5) * sw.cell, ROBOT_RADIUS, sw.side - ROBOT_RADIUS)
    full[1] = full[0, :1]
    assert u["coverage"](demo(full, "swarm")) == pytest.approx(1.0)
    assert sw.goal_met(demo(full, "swarm"))
    # final positions 0.2 apart: mean distance to centroid 0.1
    assert u["aggregation"](d) == pytest.approx(1 - 0.1 / (sw.side / 2))


def test_sample_poses_clear_and_deterministic():
    sw = scenarios.get("swarm", n_robots=200)
    a = sw.start_poses(np.random.default_rng(3))
    b = sw.start_poses(np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    d = np.linalg.norm(a[:, None, :2] - a[None, :, :2], axis=-1) + np.eye(len(a)) * 9
    assert d.min() > 2 * ROBOT_RADIUS
    assert segment_point_distance(sw.walls(), a[:, :2]).min() > ROBOT_RADIUS
    assert not rect_contains(sw.obstacles(), a[:, :2]).any()


def test_sample_poses_refuses_overfull_region():
    with pytest.raises(ValueError, match="cannot place 50 robots in start region"):
        sample_poses(np.random.default_rng(0), 50, (0, 0, 0.3, 0.3), np.zeros((0, 4)))


def test_sample_poses_lattice_cache_is_keyed_by_the_geometry():
    region = (0.0, 0.0, 0.3, 0.3)
    no_walls = np.zeros((0, 4))
    wall = np.array([[0.0, 0.15, 0.3, 0.15]])  # a wall across the middle of the region
    free = sample_poses(np.random.default_rng(0), 3, region, no_walls)
    blocked = sample_poses(np.random.default_rng(0), 3, region, wall)
    # the same draws from different lattices: the wall's lattice has no point near y = 0.15
    assert segment_point_distance(wall, blocked[:, :2]).min() > 1.1 * ROBOT_RADIUS
    assert not np.array_equal(free, blocked)
    # 3 x 3 lattice points; the wall removes its middle row, whatever was cached before
    assert len(sample_poses(np.random.default_rng(0), 9, region, no_walls)) == 9
    with pytest.raises(ValueError, match="room for 6 at most"):
        sample_poses(np.random.default_rng(0), 9, region, wall)
    assert len(sample_poses(np.random.default_rng(0), 9, region, no_walls)) == 9
    # the cached lattice cannot be changed through a result: results are copies
    again = sample_poses(np.random.default_rng(0), 3, region, no_walls)
    np.testing.assert_array_equal(free, again)
    again[:] = 0.0
    np.testing.assert_array_equal(sample_poses(np.random.default_rng(0), 3, region, no_walls), free)


def test_sample_poses_sees_an_array_changed_in_place():
    # the cache keys on the values, not on the array object: moving a wall in place after a call
    # changes the lattice of the next call
    region = (0.0, 0.0, 0.3, 0.3)
    wall = np.array([[0.0, 0.15, 0.3, 0.15]])  # removes the middle row of the 3 x 3 lattice
    with pytest.raises(ValueError, match="room for 6 at most"):
        sample_poses(np.random.default_rng(0), 9, region, wall)
    wall[:] = [[1.0, 1.0, 2.0, 1.0]]  # now far outside the region
    assert len(sample_poses(np.random.default_rng(0), 9, region, wall)) == 9
