"""Sensors against hand-computed values and against pymunk's own segment queries."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from scenarios.base import ROBOT_RADIUS, Scenario, box_walls, segment_point_distance
from swarm import sensors
from swarm.env import SwarmEnv


@dataclass(frozen=True)
class Layout(Scenario):
    """An unregistered scenario with given walls, for sensor tests."""

    name = "layout"
    extra_walls: tuple = ()
    static: tuple = ()
    beacon_list: tuple = ()

    def bounds(self):
        return (0.0, 0.0, 1.0, 1.0)

    def walls(self):
        extra = np.array(self.extra_walls, dtype=np.float64).reshape(-1, 4)
        return np.vstack([box_walls(self.bounds()), extra])

    def static_robots(self):
        return np.array(self.static, dtype=np.float64).reshape(-1, 2)

    def beacons(self):
        return np.array(self.beacon_list, dtype=np.float64).reshape(-1, 2)


def test_ir_hand_computed():
    # robot at (0.5, 0.5) facing +x; a wall at x = 0.6: the -17 and 17 degree rays see it at
    # (0.1 - r) / cos(17 deg) from the surface... measured from the surface point on each ray.
    sc = Layout(extra_walls=((0.6, 0.0, 0.6, 1.0),), ir_range=0.1)
    env = SwarmEnv(sc)
    obs = env.reset_arrays(poses=np.array([[0.5, 0.5, 0.0]]))
    a = np.radians(17.0)
    d = (0.1 - ROBOT_RADIUS * math.cos(a)) / math.cos(a)
    assert obs[0, 0] == pytest.approx(1 - d / 0.1, abs=1e-6)
    assert obs[0, 7] == pytest.approx(1 - d / 0.1, abs=1e-6)
    # the side and rear rays see nothing within 10 cm
    assert obs[0, 2:6].tolist() == [0.0, 0.0, 0.0, 0.0]


def test_ir_sees_other_robot_and_not_itself():
    sc = Layout(n_robots=2)
    env = SwarmEnv(sc)
    # robot 1 straight left of robot 0 (90 degrees), 12 cm centre to centre
    obs = env.reset_arrays(poses=np.array([[0.5, 0.5, 0.0], [0.5, 0.62, 0.0]]))
    gap = 0.12 - 2 * ROBOT_RADIUS
    assert obs[0, 5] == pytest.approx(1 - gap / 0.1, abs=1e-6)
    assert obs[1, 2] == pytest.approx(1 - gap / 0.1, abs=1e-6)
    assert obs[0, [0, 1, 2, 3, 4, 7]].max() < obs[0, 5]


def test_camera_hand_computed():
    sc = Layout(camera=True, static=((0.8, 0.5),), beacon_list=((0.5, 0.9),), camera_range=1.0)
    env = SwarmEnv(sc)
    obs = env.reset_arrays(poses=np.array([[0.5, 0.5, 0.0]]))
    cam = obs[0, 8:]
    # static robot dead ahead at 0.3 m: visible, bearing 0, distance 0.3
    np.testing.assert_allclose(cam[:3], [1.0, 0.0, 0.3], atol=1e-6)
    # beacon at 90 degrees: outside the 120 degree field of view
    np.testing.assert_allclose(cam[3:], [0.0, 0.0, 1.0])
    obs = env.reset_arrays(poses=np.array([[0.5, 0.5, math.radians(60.0)]]))
    # now the beacon is 30 degrees to the left (counter-clockwise): bearing 30 / 60, distance 0.4
    np.testing.assert_allclose(obs[0, 11:], [1.0, 0.5, 0.4], atol=1e-6)


def test_camera_occluded_by_wall():
    sc = Layout(camera=True, static=((0.8, 0.5),), extra_walls=((0.65, 0.3, 0.65, 0.7),))
    obs = SwarmEnv(sc).reset_arrays(poses=np.array([[0.5, 0.5, 0.0]]))
    np.testing.assert_allclose(obs[0, 8:11], [0.0, 0.0, 1.0])


def test_zone_onehot():
    zones = np.array([[0, 0, 1, 1], [2, 2, 3, 3]], dtype=np.float64)
    got = sensors.zone_onehot(np.array([[0.5, 0.5], [2.5, 2.1], [5, 5]]), zones)
    assert got.tolist() == [[1, 0], [0, 1], [0, 0]]


def test_close_pairs_brute_force_and_tree_agree():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 3, size=(300, 2))
    i, j = sensors.close_pairs(pts, pts, 0.2)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    expected = {(a, b) for a, b in zip(*np.nonzero(d <= 0.2), strict=True) if a != b}
    assert set(zip(i.tolist(), j.tolist(), strict=True)) == expected
    others = rng.uniform(0, 3, size=(150, 2))
    i, j = sensors.close_pairs(pts, others, 0.25)
    d = np.linalg.norm(pts[:, None] - others[None], axis=-1)
    assert set(zip(i.tolist(), j.tolist(), strict=True)) == set(
        zip(*np.nonzero(d <= 0.25), strict=True)
    )


def _pymunk_reference(env: SwarmEnv) -> np.ndarray:
    """IR readings from pymunk's segment queries, one ray at a time. A ray whose origin is
    beyond a wall the robot has sunk into (a wall segment between its centre and the origin)
    reads 1 (distance 0)."""
    w, sc = env.world, env.scenario
    out = np.zeros((env.n, sc.ir_rays))
    for i in range(env.n):
        p, h = w.positions[i], w.headings[i]
        own = pymunk.ShapeFilter(group=i + 1)
        for k, ang in enumerate(env._angles):
            u = np.array([math.cos(h + ang), math.sin(h + ang)])
            start = p + ROBOT_RADIUS * u
            end = start + sc.ir_range * u
            behind = w.space.segment_query(tuple(p), tuple(start), 0.0, own)
            if any(isinstance(q.shape, pymunk.Segment) for q in behind):
                out[i, k] = 1.0
                continue
            hit = w.space.segment_query_first(tuple(start), tuple(end), 0.0, own)
            out[i, k] = 0.0 if hit is None else 1.0 - hit.alpha
    return out


coord = st.floats(0.05, 0.95, allow_nan=False)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    robots=st.lists(st.tuples(coord, coord, st.floats(-math.pi, math.pi)), min_size=1, max_size=7),
    walls=st.lists(st.tuples(coord, coord, coord, coord), max_size=5),
    rays=st.sampled_from([8, 5, 16]),
    ir_range=st.floats(0.03, 0.3),
)
def test_ir_matches_pymunk_segment_queries(robots, walls, rays, ir_range):
    poses = np.array(robots)
    segs = np.array(walls, dtype=np.float64).reshape(-1, 4)
    segs = segs[np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]) > 1e-3]
    sc = Layout(
        n_robots=len(poses), extra_walls=tuple(map(tuple, segs)), ir_rays=rays, ir_range=ir_range
    )
    d = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=-1) + 9 * np.eye(len(poses))
    assume(d.min() > 2 * ROBOT_RADIUS + 1e-3)
    assume(segment_point_distance(sc.walls(), poses[:, :2]).min() > ROBOT_RADIUS + 1e-3)
    env = SwarmEnv(sc)
    obs = env.reset_arrays(poses=poses)
    np.testing.assert_allclose(obs[:, :rays], _pymunk_reference(env), atol=1e-5)


def test_ir_matches_pymunk_in_a_dense_swarm():
    # above the brute-force threshold, so neighbours come from the k-d tree
    env = SwarmEnv("swarm", n_robots=400)
    rng = np.random.default_rng(0)
    env.reset_arrays(seed=1)
    for _ in range(30):
        obs, *_ = env.step_arrays(rng.uniform(-1, 1, (400, 2)))
    ref = _pymunk_reference(env)
    # robots in contact can have their ray origin inside a neighbour: both read 1 (distance 0)
    np.testing.assert_allclose(obs[:, :8], ref, atol=1e-4)
    assert (ref > 0).sum() > 100


def test_a_ray_through_a_wall_end_point_hits_it():
    # found by hypothesis: the downward ray of a robot at (0.5, 0.75) passes exactly through the
    # end point (0.5, 0.5) of a wall; rounding put the segment parameter at -5e-17 and the ray
    # missed, where pymunk's query hits (reading 1 - 0.215 / 0.25 = 0.14)
    sc = Layout(n_robots=1, extra_walls=((0.5, 0.5, 0.25, 0.5),), ir_rays=8, ir_range=0.25)
    env = SwarmEnv(sc)
    obs = env.reset_arrays(poses=np.array([[0.5, 0.75, 0.0]]))
    reference = _pymunk_reference(env)
    assert reference[0, 2] == pytest.approx(0.14)
    np.testing.assert_allclose(obs[:, :8], reference, atol=1e-5)


def test_a_line_of_sight_through_a_wall_end_point_is_blocked():
    # a wall whose end point lies on the line p -> q (computed in floating point): the segment
    # parameter rounds to just below 0; the end point still blocks, as it does for the IR rays
    rng = np.random.default_rng(0)
    blocked = 0
    for _ in range(200):
        p, q = rng.uniform(0, 1, 2), rng.uniform(0, 1, 2)
        end = p + rng.uniform(0.2, 0.8) * (q - p)
        other = end + rng.uniform(-0.3, 0.3, 2)
        blocked += bool(sensors._occluded(p[None], q[None], np.array([[*end, *other]]))[0])
    assert blocked == 200


def test_a_ray_whose_origin_is_beyond_a_wall_reads_contact():
    # a robot sunk 1 mm into the bottom wall (contacts are soft): its -90 degree ray starts 1 mm
    # below the wall, where a ray cast from the origin alone (pymunk's query) sees nothing; the
    # wall crosses the robot's body, so the ray reads 1 (distance 0), as inside a disc
    env = SwarmEnv(Layout(n_robots=1))
    obs = env.reset_arrays(poses=np.array([[0.5, ROBOT_RADIUS - 0.001, 0.0]]))
    start = (0.5, -0.001)
    miss = env.world.space.segment_query_first(
        start, (0.5, -0.101), 0.0, pymunk.ShapeFilter(group=1)
    )
    assert miss is None
    assert obs[0, 2] == 1.0
    # the -49 degree ray starts above the wall and meets it after y0 / sin(49 deg)
    y0 = ROBOT_RADIUS - 0.001 - ROBOT_RADIUS * math.sin(math.radians(49.0))
    d = y0 / math.sin(math.radians(49.0))
    assert obs[0, 1] == pytest.approx(1 - d / 0.1, abs=1e-6)
    np.testing.assert_allclose(obs[:, :8], _pymunk_reference(env), atol=1e-6)
