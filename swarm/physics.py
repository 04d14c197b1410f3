"""The pymunk world: the one stateful thing of the simulator, synced to numpy arrays once per step.

Robots are dynamic discs whose velocity is set each control step from their wheel speeds
(differential drive); pymunk resolves contacts with walls (static segments), obstacles, static
robots and each other. All robots are read and written in one batched call (``pymunk.batch``).

A world can hold ``copies`` independent replicas of a scenario side by side (far enough apart that
no sensor or contact crosses between them): one step then advances K rollouts at once, which is how
candidate controllers are evaluated in batches.

Placing the robots (``set_poses``, which every reset does) after the world has stepped rebuilds the
pymunk space: pymunk keeps contacts (their impulses warm-start the solver) and the order of its
spatial index from earlier steps, so an episode would otherwise depend on the episodes before it.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch as pb

from scenarios.base import MAX_WHEEL_SPEED, ROBOT_RADIUS, Scenario
from swarm.checks import check_count

__all__ = ["World", "AXLE_LENGTH"]

#: Distance between the e-puck's wheels [m].
AXLE_LENGTH = 0.053

_ROBOT_FIELDS = pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY
_READ_FIELDS = pb.BodyFields.BODY_ID | pb.BodyFields.POSITION | pb.BodyFields.ANGLE


class World:
    """pymunk space of one scenario, possibly replicated ``copies`` times.

    Attributes:
        scenario: the scenario simulated.
        copies: number of independent replicas.
        n: robots in total (``copies * scenario.n_robots``); robot ``c * n_robots + i`` is robot i
            of copy c.
        offsets: ``(copies, 2)`` translation of each replica [m].
        segments: ``(copies * S, 4)`` all wall segments, translated.
        static_discs: ``(copies * K, 2)`` static robot centres, translated.
        beacons, zones: translated beacons ``(copies * B, 2)`` and zones ``(copies * Z, 4)``.
        positions: ``(n, 2)`` robot centres [m] after the last sync.
        headings: ``(n,)`` robot headings [rad] in [-pi, pi) after the last sync.
    """

    def __init__(self, scenario: Scenario, copies: int = 1) -> None:
        copies = check_count("copies", copies, 1)
        self.scenario = scenario
        self.copies = copies
        self.n_per_copy = scenario.n_robots
        self.n = copies * scenario.n_robots
        x0, y0, x1, y1 = scenario.bounds()
        margin = max(scenario.camera_range, scenario.ir_range) + 4 * ROBOT_RADIUS + 1.0
        pitch = max(x1 - x0, y1 - y0) + margin
        cols = int(math.ceil(math.sqrt(copies)))
        self.offsets = np.array(
            [[(c % cols) * pitch, (c // cols) * pitch] for c in range(copies)], dtype=np.float64
        )
        walls = scenario.walls()
        self.walls_per_copy = walls
        self.segments = np.vstack([walls + np.tile(o, 2) for o in self.offsets])
        sr = scenario.static_robots()
        self.static_discs = (
            np.vstack([sr + o for o in self.offsets]) if len(sr) else np.zeros((0, 2))
        )
        b = scenario.beacons()
        self.beacons = np.vstack([b + o for o in self.offsets]) if len(b) else np.zeros((0, 2))
        z = scenario.zones()
        self.zones = (
            np.vstack([z + np.tile(o, 2) for o in self.offsets]) if len(z) else np.zeros((0, 4))
        )
        self.substeps = scenario.physics_substeps
        self.dt = scenario.dt
        self._build()

    def _build(self) -> None:
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.damping = 1.0
        # pymunk's defaults assume pixels; in metres a 0.1 slop would let robots sink 10 cm.
        space.collision_slop = 0.0005
        space.iterations = 10
        # correct overlaps within a few steps (the default leaves most of it for a second)
        space.collision_bias = 1e-12
        for x0, y0, x1, y1 in self.segments:
            seg = pymunk.Segment(space.static_body, (x0, y0), (x1, y1), 0.0)
            seg.friction = 0.0
            seg.elasticity = 0.0
            space.add(seg)
        for cx, cy in self.static_discs:
            c = pymunk.Circle(space.static_body, ROBOT_RADIUS, (cx, cy))
            c.friction = 0.0
            space.add(c)
        self.bodies: list[pymunk.Body] = []
        self.shapes: list[pymunk.Circle] = []
        mass = 0.2
        moment = pymunk.moment_for_circle(mass, 0.0, ROBOT_RADIUS)
        for i in range(self.n):
            body = pymunk.Body(mass, moment)
            shape = pymunk.Circle(body, ROBOT_RADIUS)
            shape.friction = 0.0
            shape.elasticity = 0.0
            # a unique group per robot lets a segment query skip the robot's own disc
            shape.filter = pymunk.ShapeFilter(group=i + 1)
            space.add(body, shape)
            self.bodies.append(body)
            self.shapes.append(shape)
        self.space = space
        # map pymunk's native body order (it may include the static body) to robot indices
        buf = pb.Buffer()
        pb.get_space_bodies(space, _READ_FIELDS, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.uintp).copy()
        by_id = {b.id: i for i, b in enumerate(self.bodies)}
        self._row_robot = np.array([by_id.get(int(i), -1) for i in ids], dtype=np.int64)
        self._n_rows = len(ids)
        self._robot_rows = np.flatnonzero(self._row_robot >= 0)
        self._robot_of_row = self._row_robot[self._robot_rows]
        layout = pb.get_body_layout(_ROBOT_FIELDS)
        self._set_stride = layout.float_stride
        self._vel_off = layout[pb.BodyFields.VELOCITY][0]
        self._ang_off = layout[pb.BodyFields.ANGULAR_VELOCITY][0]
        self._set_buf = np.zeros((self._n_rows, self._set_stride), dtype=np.float64)
        rl = pb.get_body_layout(pb.BodyFields.POSITION | pb.BodyFields.ANGLE)
        self._read_stride = rl.float_stride
        self._pos_off = rl[pb.BodyFields.POSITION][0]
        self._angle_off = rl[pb.BodyFields.ANGLE][0]
        self._read_buf = pb.Buffer()
        self._write_buf = pb.Buffer()
        self.positions = np.zeros((self.n, 2))
        self.headings = np.zeros(self.n)
        self._stepped = False

    def set_poses(self, poses: np.ndarray) -> None:
        """Place every robot: ``poses (n, 3)`` x, y, heading, each in its copy's own frame (the
        copy's offset is added here). Velocities are zeroed, and the space is rebuilt if it has
        stepped, so that what follows does not depend on what came before."""
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != (self.n, 3):
            raise ValueError(f"poses must have shape {(self.n, 3)}, got {poses.shape}")
        bad = ~np.isfinite(poses).all(axis=1)
        if bad.any():
            raise ValueError(
                f"poses must be finite, got {poses[bad][0].tolist()} for robot {int(np.argmax(bad))}"
            )
        if self._stepped:
            self._build()
        copy_of = np.arange(self.n) // self.n_per_copy
        world_xy = poses[:, :2] + self.offsets[copy_of]
        for body, (x, y), th in zip(self.bodies, world_xy, poses[:, 2], strict=True):
            body.position = (float(x), float(y))
            body.angle = float(th)
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
        for body in self.bodies:
            self.space.reindex_shapes_for_body(body)
        self.sync()

    def sync(self) -> None:
        """Read all robot positions and headings from pymunk in one batched call."""
        self._read_buf.clear()
        pb.get_space_bodies(
            self.space, pb.BodyFields.POSITION | pb.BodyFields.ANGLE, self._read_buf
        )
        rows = np.frombuffer(self._read_buf.float_buf(), dtype=np.float64).reshape(
            self._n_rows, self._read_stride
        )
        r = rows[self._robot_rows]
        self.positions[self._robot_of_row] = r[:, self._pos_off : self._pos_off + 2]
        # headings wrap to [-pi, pi); pymunk's angle accumulates (and start poses may be unwrapped)
        self.headings[self._robot_of_row] = (r[:, self._angle_off] + math.pi) % (
            2 * math.pi
        ) - math.pi

    def step(self, wheels: np.ndarray) -> None:
        """Advance one control step with wheel commands ``wheels (n, 2)`` in [-1, 1] (left, right)."""
        left = wheels[:, 0] * MAX_WHEEL_SPEED
        right = wheels[:, 1] * MAX_WHEEL_SPEED
        v = 0.5 * (left + right)
        omega = (right - left) / AXLE_LENGTH
        buf = self._set_buf
        rr = self._robot_rows
        ro = self._robot_of_row
        buf[rr, self._vel_off] = v[ro] * np.cos(self.headings[ro])
        buf[rr, self._vel_off + 1] = v[ro] * np.sin(self.headings[ro])
        buf[rr, self._ang_off] = omega[ro]
        self._write_buf.set_float_buf(buf.tobytes())
        pb.set_space_bodies(self.space, _ROBOT_FIELDS, self._write_buf)
        self._stepped = True
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            self.space.step(h)
        self.sync()
