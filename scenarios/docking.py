"""``docking``: a robot must reach another, static robot, using its camera.

Arena 1 m x 1 m; the static robot stands near the top-right corner, the learner starts in the
bottom-left quarter with a random heading. Sensors: 8 IR rays and the camera (bearing and distance
of the nearest robot in a 120 degree field of view).

Hidden utility ``dock``: ``1 + (1 - t / horizon)`` if the centres came within ``dock_distance`` at
step ``t``, otherwise ``1 - d_min / d_start`` in [0, 1). Goal: docked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.demonstration import Demonstration
from scenarios import register
from scenarios.base import ROBOT_RADIUS, Scenario

__all__ = ["Docking"]


@register
@dataclass(frozen=True)
class Docking(Scenario):
    name = "docking"
    description = "one robot docks with a static robot using its camera; utility: docked, how soon"

    n_robots: int = 1
    horizon: int = 300
    camera: bool = True
    side: float = 1.0
    """Arena side [m]."""
    target: tuple[float, float] = (0.78, 0.78)
    """Position of the static robot [m]."""
    dock_distance: float = 2 * ROBOT_RADIUS + 0.015
    """Centre-to-centre distance that counts as docked [m]."""

    def __post_init__(self) -> None:
        super().__post_init__()
        lo, hi = ROBOT_RADIUS, self.side - ROBOT_RADIUS
        if len(self.target) != 2 or not all(lo <= v <= hi for v in self.target):
            raise ValueError(
                f"target must be a point (x, y) whose static robot fits in the arena, each in "
                f"[{lo:g}, {hi:g}] m, got {self.target!r}"
            )

    def bounds(self) -> tuple[float, float, float, float]:
        return (0.0, 0.0, self.side, self.side)

    def static_robots(self) -> np.ndarray:
        return np.array([self.target], dtype=np.float64)

    def start_region(self) -> tuple[float, float, float, float]:
        return (0.0, 0.0, self.side * 0.45, self.side * 0.45)

    def summarize(self, tracks: np.ndarray) -> dict[str, float]:
        d = np.linalg.norm(tracks[0, :, :2] - np.asarray(self.target), axis=1)
        docked = d <= self.dock_distance
        return {
            "docked": float(docked.any()),
            "dock_step": float(np.argmax(docked)) if docked.any() else -1.0,
            "min_distance": float(d.min()),
            "approach": float(np.clip(1.0 - d.min() / max(d[0], 1e-9), 0.0, 1.0)),
        }

    def _dock(self, demo: Demonstration) -> float:
        s = self.summarize(demo.tracks)
        if s["docked"]:
            return 1.0 + (1.0 - s["dock_step"] / max(demo.steps, 1))
        return min(s["approach"], 0.999)

    def utilities(self):
        return {"dock": self._dock}

    def utility_range(self) -> tuple[float, float]:
        return (0.0, 2.0)

    def goal_met(self, demo: Demonstration) -> bool:
        return bool(self.summarize(demo.tracks)["docked"])
