"""``arena``: two robots driven by the same controller explore an arena together.

The seed's coordinated-exploration task. Arena 1 m x 1 m with five square floor zones (four corners
and the centre). Sensors: 8 IR rays only by default (the seed's setting: no visual primitive); the
zone sensor can be switched on with ``zone_sensor=True``.

Hidden utility ``zones_both``: the number of zones in which both robots were present at the same
step, plus ``0.25 x`` the mean over robots of the fraction of zones each visited (a tie-breaker in
[0, 0.25)). Goal: ``zones_both >= goal_zones``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.demonstration import Demonstration
from scenarios import register
from scenarios.base import Scenario, rect_contains

__all__ = ["Arena"]


@register
@dataclass(frozen=True)
class Arena(Scenario):
    name = "arena"
    description = (
        "two robots, one controller, explore together; utility: zones visited by both at once"
    )

    n_robots: int = 2
    horizon: int = 400
    side: float = 1.0
    """Arena side [m]."""
    zone_side: float = 0.3
    """Side of each square floor zone [m]."""
    goal_zones: int = 3
    """Zones that both robots must share (at the same step) for the goal."""

    def __post_init__(self) -> None:
        super().__post_init__()
        # the centre zone starts at (side - zone_side) / 2: beyond side / 3 it overlaps the
        # corner zones, where the zone sensor reports one zone and the utility counts both
        if not (0 < self.zone_side <= self.side / 3):
            raise ValueError(
                f"zone_side must be in (0, side/3] = (0, {self.side / 3:g}] (larger ones overlap "
                f"the centre zone with the corner zones), got {self.zone_side}"
            )
        if not (1 <= self.goal_zones <= 5):
            raise ValueError(f"goal_zones must be in [1, 5], got {self.goal_zones}")

    def bounds(self) -> tuple[float, float, float, float]:
        return (0.0, 0.0, self.side, self.side)

    def zones(self) -> np.ndarray:
        s, z = self.side, self.zone_side
        c = (s - z) / 2
        return np.array(
            [
                [0, 0, z, z],
                [s - z, 0, s, z],
                [s - z, s - z, s, s],
                [0, s - z, z, s],
                [c, c, c + z, c + z],
            ],
            dtype=np.float64,
        )

    def start_region(self) -> tuple[float, float, float, float]:
        s, z = self.side, self.zone_side
        return (z, 0.0, s - z, (s - z) / 2)

    def summarize(self, tracks: np.ndarray) -> dict[str, float]:
        inside = rect_contains(self.zones(), tracks[:, :, :2])  # (robots, steps, Z)
        together = inside.all(axis=0).any(axis=0)  # (Z,)
        per_robot = inside.any(axis=1).mean(axis=1)  # (robots,)
        return {
            "zones_both": float(together.sum()),
            "zones_any": float(inside.any(axis=(0, 1)).sum()),
            "zones_per_robot": float(per_robot.mean()),
        }

    def _zones_both(self, demo: Demonstration) -> float:
        s = self.summarize(demo.tracks)
        return s["zones_both"] + 0.25 * min(s["zones_per_robot"], 0.999)

    def utilities(self):
        return {"zones_both": self._zones_both}

    def utility_range(self) -> tuple[float, float]:
        return (0.0, float(len(self.zones())) + 0.25)

    def goal_met(self, demo: Demonstration) -> bool:
        return self.summarize(demo.tracks)["zones_both"] >= self.goal_zones
