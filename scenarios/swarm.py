"""``swarm``: N robots (up to thousands) in an open arena with box obstacles.

The arena side grows with N (about 0.15 m^2 per robot, at least 1.5 m) so density stays constant;
three box obstacles sit at fixed fractions of the side. Sensors: 8 IR rays.

Hidden utilities:
- ``coverage`` (default): fraction of the arena's reachable 0.1 m cells visited by any robot's
  centre. A cell is reachable when some point of it lies at least a robot radius from the walls
  and the obstacles (`reachable_cells`): the cells inside an obstacle, and the thin last row and
  column when the side is not a whole number of cells, can never be visited, and counting them
  made the best possible coverage depend on N (0.87 at the default 20 robots, whose side is
  1.73 m, against the goal's 0.8).
- ``aggregation``: ``1 - mean distance to the swarm's centroid / (side / 2)`` at the last step,
  clipped to [0, 1].
Goal: coverage >= 0.8 (or aggregation >= 0.8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from protocol.demonstration import Demonstration
from scenarios import register
from scenarios.base import ROBOT_RADIUS, Scenario, box_walls

__all__ = ["Swarm"]


@register
@dataclass(frozen=True)
class Swarm(Scenario):
    name = "swarm"
    description = "N robots in an open arena with obstacles; utilities: coverage, aggregation"

    n_robots: int = 20
    horizon: int = 300
    area_per_robot: float = 0.15
    """Arena area per robot [m^2]."""
    cell: float = 0.1
    """Cell side of the coverage grid [m]."""

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("area_per_robot", "cell"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")

    @property
    def side(self) -> float:
        """Arena side [m], derived from the robot count."""
        return max(1.5, math.sqrt(self.n_robots * self.area_per_robot))

    def bounds(self) -> tuple[float, float, float, float]:
        return (0.0, 0.0, self.side, self.side)

    def obstacles(self) -> np.ndarray:
        s = self.side
        return (
            np.array(
                [[0.2, 0.6, 0.3, 0.7], [0.6, 0.25, 0.75, 0.35], [0.55, 0.7, 0.65, 0.85]],
                dtype=np.float64,
            )
            * s
        )

    def walls(self) -> np.ndarray:
        return np.vstack(
            [box_walls(self.bounds())] + [box_walls(tuple(o)) for o in self.obstacles()]
        )

    def summarize(self, tracks: np.ndarray) -> dict[str, float]:
        return {"coverage": self._coverage_of(tracks), "aggregation": self._aggregation_of(tracks)}

    @cached_property
    def reachable_cells(self) -> np.ndarray:
        """``(n, n)`` bool, ``[i, j]`` for the cell ``[i c, (i + 1) c] x [j c, (j + 1) c]``
        (``c = cell``, the last row and column cut at the side): whether a robot's centre can
        be in it, i.e. the cell meets the arena shrunk by `ROBOT_RADIUS` outside every obstacle
        grown by it (a rounded box). A rectangle lies inside a convex set when its four corners
        do, so a cell is unreachable when its part inside the shrunk arena has all four corners
        within a robot radius of one obstacle (the obstacles are too far apart for two to cover
        one cell together)."""
        n = int(math.ceil(self.side / self.cell))
        r, side = ROBOT_RADIUS, self.side
        lo = np.arange(n) * self.cell
        a = np.maximum(lo, r)  # the cells' extent inside [r, side - r], per axis
        b = np.minimum(lo + self.cell, side - r)
        ok = (a <= b)[:, None] & (a <= b)[None, :]
        x = np.stack([np.broadcast_to(a[:, None], (n, n)), np.broadcast_to(b[:, None], (n, n))])
        y = np.stack([np.broadcast_to(a[None, :], (n, n)), np.broadcast_to(b[None, :], (n, n))])
        for x0, y0, x1, y1 in self.obstacles():
            dx = np.maximum(np.maximum(x0 - x, x - x1), 0.0)  # (2, n, n): per x end
            dy = np.maximum(np.maximum(y0 - y, y - y1), 0.0)
            inside = (dx[:, None] ** 2 + dy[None, :] ** 2) < r * r  # (2, 2, n, n): corners
            ok &= ~inside.all(axis=(0, 1))
        ok.flags.writeable = False  # cached: a caller must not change the scenario's coverage
        return ok

    def _coverage_of(self, tracks: np.ndarray) -> float:
        reach = self.reachable_cells
        n = reach.shape[0]
        ij = np.clip((tracks[:, :, :2] / self.cell).astype(np.int64), 0, n - 1).reshape(-1, 2)
        visited = np.unique(ij[:, 0] * n + ij[:, 1])
        # a centre pressed into the margin (contacts are soft) may touch an unreachable cell
        return int(reach.reshape(-1)[visited].sum()) / float(reach.sum())

    def _aggregation_of(self, tracks: np.ndarray) -> float:
        last = tracks[:, -1, :2]
        spread = np.linalg.norm(last - last.mean(axis=0), axis=1).mean()
        return float(np.clip(1.0 - spread / (self.side / 2), 0.0, 1.0))

    def utilities(self):
        return {
            "coverage": lambda demo: self._coverage_of(demo.tracks),
            "aggregation": lambda demo: self._aggregation_of(demo.tracks),
        }

    def goal_met(self, demo: Demonstration) -> bool:
        if (self.utility_name or self.default_utility) == "aggregation":
            return self._aggregation_of(demo.tracks) >= 0.8
        return self._coverage_of(demo.tracks) >= 0.8
