"""Vectorized sensors: infrared proximity rays, the camera-like sensor, and the zone sensor.

All functions are pure numpy over all robots at once. Ray casting culls candidate (robot, segment)
and (robot, disc) pairs by distance first, so the cost grows with the number of nearby pairs, not
with N^2: neighbours come from a k-d tree (scipy) above ``BRUTE_FORCE_MAX`` robots.

Conventions: positions ``(n, 2)`` [m], headings ``(n,)`` [rad], segments ``(S, 4)`` x0, y0, x1, y1.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

_END_TOL = 1e-9
"""Slack on a segment's parameter at its end points (rounding of an exact end-point hit)."""

__all__ = [
    "EPUCK_IR_ANGLES",
    "ir_angles",
    "ray_distances",
    "ir_readings",
    "camera_readings",
    "zone_onehot",
    "close_pairs",
]

#: e-puck IR sensor bearings [rad], counter-clockwise from the heading (front-right first).
EPUCK_IR_ANGLES = np.radians([-17.0, -49.0, -90.0, -150.0, 150.0, 90.0, 49.0, 17.0])

#: Below this many discs, neighbour pairs are found by a dense distance matrix.
BRUTE_FORCE_MAX = 96


def ir_angles(n_rays: int) -> np.ndarray:
    """Bearings of ``n_rays`` IR sensors: the e-puck layout for 8, evenly spaced otherwise."""
    if n_rays == 8:
        return EPUCK_IR_ANGLES.copy()
    return np.linspace(-math.pi, math.pi, n_rays, endpoint=False) + math.pi / max(n_rays, 1)


def close_pairs(
    points: np.ndarray, others: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) with ``|points[i] - others[j]| <= radius``; ``others`` may be ``points``.

    When ``others is points``, the pairs (i, i) are excluded and both (i, j) and (j, i) returned.
    """
    same = others is points
    if len(points) == 0 or len(others) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if len(points) <= BRUTE_FORCE_MAX and len(others) <= BRUTE_FORCE_MAX:
        d2 = ((points[:, None, :] - others[None, :, :]) ** 2).sum(-1)
        mask = d2 <= radius * radius
        if same:
            np.fill_diagonal(mask, False)
        i, j = np.nonzero(mask)
        return i, j
    if same:
        tree = cKDTree(points)
        pairs = tree.query_pairs(radius, output_type="ndarray")
        if len(pairs) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate([pairs[:, 0], pairs[:, 1]]), np.concatenate(
            [pairs[:, 1], pairs[:, 0]]
        )
    tree_a, tree_b = cKDTree(points), cKDTree(others)
    m = tree_a.sparse_distance_matrix(tree_b, radius, output_type="ndarray")
    return m["i"].astype(np.int64), m["j"].astype(np.int64)


def _segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    a = segments[:, :2]
    e = segments[:, 2:] - a
    ee = np.maximum((e * e).sum(-1), 1e-300)
    rel = points[:, None, :] - a[None]
    t = np.clip((rel * e[None]).sum(-1) / ee, 0.0, 1.0)
    diff = rel - t[..., None] * e[None]
    return np.sqrt((diff * diff).sum(-1))


def _crossing(
    p: np.ndarray, u: np.ndarray, a: np.ndarray, e: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the lines ``p + t u`` and ``a + s e`` cross, row by row (all ``(R, 2)``):
    ``(t, s, ok)``, ``ok`` False for parallel lines (their ``t``, ``s`` are meaningless)."""
    ap = a - p
    denom = u[:, 0] * e[:, 1] - u[:, 1] * e[:, 0]
    ok = np.abs(denom) > 1e-15
    safe = np.where(ok, denom, 1.0)
    t = (ap[:, 0] * e[:, 1] - ap[:, 1] * e[:, 0]) / safe
    s = (ap[:, 0] * u[:, 1] - ap[:, 1] * u[:, 0]) / safe
    return t, s, ok


def ray_distances(
    origins: np.ndarray,
    directions: np.ndarray,
    owners: np.ndarray,
    max_range: float,
    positions: np.ndarray,
    segments: np.ndarray,
    discs: np.ndarray,
    disc_radius: float,
    disc_owner: np.ndarray | None = None,
) -> np.ndarray:
    """Distance along each ray to the first wall segment or disc, ``max_range`` when clear.

    Args:
        origins: ``(R, 2)`` ray start points [m].
        directions: ``(R, 2)`` unit directions.
        owners: ``(R,)`` index of the robot casting each ray (into ``positions``).
        max_range: ray length [m].
        positions: ``(n, 2)`` centres of the ray-casting robots (for culling, and because a
            wall between a robot's centre and a ray's origin, a robot sunk into the wall, makes
            that ray read 0).
        segments: ``(S, 4)`` wall segments.
        discs: ``(C, 2)`` disc centres that rays can hit (robots, static robots).
        disc_radius: radius of every disc [m].
        disc_owner: ``(C,)`` the robot index each disc belongs to (-1 for none); a robot's rays
            never hit its own disc.

    Returns:
        ``(R,)`` distances in [0, max_range].
    """
    n_rays_total = len(origins)
    out = np.full(n_rays_total, max_range, dtype=np.float64)
    if n_rays_total == 0:
        return out
    n = len(positions)
    # rays of robot i are contiguous: rays_of[i] = the ray indices cast by robot i
    order = np.argsort(owners, kind="stable")
    counts = np.bincount(owners, minlength=n)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    hit_rays: list[np.ndarray] = []
    hit_t: list[np.ndarray] = []

    def expand(robot_idx: np.ndarray, other_idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = counts[robot_idx]
        total = int(c.sum())
        if total == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        rep_other = np.repeat(other_idx, c)
        offs = np.arange(total) - np.repeat(np.cumsum(c) - c, c)
        rays = order[np.repeat(starts[robot_idx], c) + offs]
        return rays, rep_other

    reach = max_range + 2 * disc_radius
    if len(segments):
        d = _segment_distance(positions, segments)  # (n, S)
        ri, sj = np.nonzero(d <= reach)
        rays, seg = expand(ri, sj)
        if len(rays):
            o = origins[rays]
            a = segments[seg, :2]
            e = segments[seg, 2:] - a
            t, s, ok = _crossing(o, directions[rays], a, e)
            # a ray through a segment's end point hits it (as pymunk's segment query does): the
            # end points are solid, so s may miss [0, 1] by rounding only
            ok &= (t >= 0) & (t <= max_range) & (s >= -_END_TOL) & (s <= 1 + _END_TOL)
            hit_rays.append(rays[ok])
            hit_t.append(t[ok])
            # a robot sunk into a wall (contacts are soft) has ray origins beyond it: the wall
            # crosses its body between centre and origin, so the ray reads 0, as it does for an
            # origin inside a disc (a ray cast from the origin alone would miss it and read clear)
            c = positions[owners[rays]]
            tau, sc, inside = _crossing(c, o - c, a, e)
            inside &= (tau >= 0) & (tau <= 1) & (sc >= -_END_TOL) & (sc <= 1 + _END_TOL)
            hit_rays.append(rays[inside])
            hit_t.append(np.zeros(int(inside.sum())))
    if len(discs):
        ri, cj = close_pairs(positions, discs, reach + disc_radius)
        if disc_owner is not None:
            keep = disc_owner[cj] != ri
            ri, cj = ri[keep], cj[keep]
        rays, disc = expand(ri, cj)
        if len(rays):
            f = origins[rays] - discs[disc]
            u = directions[rays]
            b = (f * u).sum(-1)
            c = (f * f).sum(-1) - disc_radius * disc_radius
            disc2 = b * b - c
            ok = disc2 >= 0
            sq = np.sqrt(np.where(ok, disc2, 0.0))
            t_near = -b - sq
            t_far = -b + sq
            # an origin inside a disc (robots in contact) reads distance 0
            t = np.where(t_near >= 0, t_near, np.where(t_far >= 0, 0.0, np.inf))
            ok &= t <= max_range
            hit_rays.append(rays[ok])
            hit_t.append(t[ok])
    if hit_rays:
        r = np.concatenate(hit_rays)
        if len(r):
            np.minimum.at(out, r, np.concatenate(hit_t))
    return out


def ir_readings(
    positions: np.ndarray,
    headings: np.ndarray,
    angles: np.ndarray,
    ir_range: float,
    radius: float,
    segments: np.ndarray,
    discs: np.ndarray,
    disc_owner: np.ndarray,
) -> np.ndarray:
    """IR proximity of every robot, ``(n, k)`` in [0, 1]: ``1 - distance / ir_range``.

    Rays start on the robot's surface; a ray whose origin is inside another disc or beyond a
    wall the robot has sunk into (contacts are soft) reads 1. ``discs`` are all discs rays can
    hit (robots first, as ``disc_owner`` says, then static robots with owner -1).
    """
    n, k = len(positions), len(angles)
    if k == 0 or n == 0:
        return np.zeros((n, k))
    theta = headings[:, None] + angles[None, :]
    u = np.stack([np.cos(theta), np.sin(theta)], axis=-1).reshape(-1, 2)
    origins = np.repeat(positions, k, axis=0) + radius * u
    owners = np.repeat(np.arange(n), k)
    dist = ray_distances(
        origins, u, owners, ir_range, positions, segments, discs, radius, disc_owner
    )
    return 1.0 - dist.reshape(n, k) / ir_range


def _occluded(p: np.ndarray, q: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Whether the straight segment p -> q (both ``(m, 2)``) crosses any wall segment (a wall's
    end points block, as they do for the IR rays)."""
    if len(segments) == 0 or len(p) == 0:
        return np.zeros(len(p), dtype=bool)
    d = q - p
    a = segments[None, :, :2]
    e = segments[None, :, 2:] - a
    ap = a - p[:, None]
    denom = d[:, None, 0] * e[..., 1] - d[:, None, 1] * e[..., 0]
    ok = np.abs(denom) > 1e-15
    safe = np.where(ok, denom, 1.0)
    t = (ap[..., 0] * e[..., 1] - ap[..., 1] * e[..., 0]) / safe
    s = (ap[..., 0] * d[:, None, 1] - ap[..., 1] * d[:, None, 0]) / safe
    return (ok & (t > 0) & (t < 1) & (s >= -_END_TOL) & (s <= 1 + _END_TOL)).any(axis=1)


def _nearest_visible(
    positions: np.ndarray,
    headings: np.ndarray,
    targets: np.ndarray,
    target_owner: np.ndarray | None,
    fov: float,
    max_range: float,
    segments: np.ndarray,
) -> np.ndarray:
    """(visible, bearing / (fov/2), distance / range) of the nearest target in view, ``(n, 3)``."""
    n = len(positions)
    out = np.zeros((n, 3))
    out[:, 2] = 1.0
    if n == 0 or len(targets) == 0:
        return out
    ri, tj = close_pairs(positions, targets, max_range)
    if target_owner is not None:
        keep = target_owner[tj] != ri
        ri, tj = ri[keep], tj[keep]
    if len(ri) == 0:
        return out
    rel = targets[tj] - positions[ri]
    dist = np.sqrt((rel * rel).sum(-1))
    bearing = np.arctan2(rel[:, 1], rel[:, 0]) - headings[ri]
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    ok = np.abs(bearing) <= fov / 2
    ok &= ~_occluded(positions[ri], targets[tj], segments)
    ri, dist, bearing = ri[ok], dist[ok], bearing[ok]
    if len(ri) == 0:
        return out
    # nearest per robot: sort by (robot, distance), take the first of each robot
    order = np.lexsort((dist, ri))
    ri, dist, bearing = ri[order], dist[order], bearing[order]
    first = np.concatenate([[True], ri[1:] != ri[:-1]])
    r = ri[first]
    out[r, 0] = 1.0
    out[r, 1] = bearing[first] / (fov / 2)
    out[r, 2] = dist[first] / max_range
    return out


def camera_readings(
    positions: np.ndarray,
    headings: np.ndarray,
    robot_discs: np.ndarray,
    disc_owner: np.ndarray,
    beacons: np.ndarray,
    fov: float,
    max_range: float,
    segments: np.ndarray,
) -> np.ndarray:
    """Camera of every robot, ``(n, 6)``: (visible, bearing, distance) of the nearest robot in view,
    then of the nearest beacon. Bearing is scaled to [-1, 1] by half the field of view, distance to
    [0, 1] by the range; an empty view reads (0, 0, 1). Walls occlude."""
    robots = _nearest_visible(
        positions, headings, robot_discs, disc_owner, fov, max_range, segments
    )
    beacon = _nearest_visible(positions, headings, beacons, None, fov, max_range, segments)
    return np.hstack([robots, beacon])


def zone_onehot(positions: np.ndarray, zones: np.ndarray) -> np.ndarray:
    """``(n, Z)`` one-hot of the first zone containing each robot's centre (zeros outside)."""
    n, z = len(positions), len(zones)
    out = np.zeros((n, z))
    if z == 0 or n == 0:
        return out
    p = positions[:, None, :]
    inside = (
        (p[..., 0] >= zones[:, 0])
        & (p[..., 0] <= zones[:, 2])
        & (p[..., 1] >= zones[:, 1])
        & (p[..., 1] <= zones[:, 3])
    )
    has = inside.any(axis=1)
    first = inside.argmax(axis=1)
    out[np.flatnonzero(has), first[has]] = 1.0
    return out
