"""Watching a running swarm in Rerun: learning curves, teachers and open query links.

`RunObserver` is an ``on_step`` callback of `swarm.nodes.run.run_swarm`: after each loop step it
logs, on the ``query`` timeline, each robot's hidden utility, estimated utility and answer count
(and its deployed controller's hidden utility with safe deployments),
each teacher's answers, measured error rate and the robots' competence estimates of it, each
robot's current best behaviour in the arena (the tracks of its best's demonstration, redrawn when
a best changes; `Viz.log_best_paths`), and a robot -> teacher link, from where that behaviour
ends, for every query while it is open. It reads only what the nodes already
computed (the metrics rows of accepted answers and the nodes' open queries).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from swarm.nodes.robot import RobotHost, StepReport
    from swarm.viz import Viz

__all__ = ["RunObserver"]


def _finite(v: object) -> float | None:
    try:
        f = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


class RunObserver:
    """Logs a run to a `Viz` recording (see the module docstring)."""

    def __init__(self, viz: Viz) -> None:
        self.viz = viz
        self._open: set[tuple[str, str]] = set()
        self._answers: dict[str, int] = {}
        self._q = 0
        self._bests: list[Any] = []  # each robot's best when last drawn (kept: ids are reused)

    def __call__(self, host: RobotHost, report: StepReport) -> None:
        v = self.viz
        for row in report.metrics:
            self._q += 1
            robot, teacher = str(row["robot"]), str(row["teacher"])
            self._answers[teacher] = self._answers.get(teacher, 0) + 1
            v.log_learning(
                self._q,
                robot,
                _finite(row.get("true_utility")),
                _finite(row.get("estimated_utility")),
                int(row["query"]),
                _finite(row.get("deployed_true_utility")),  # with safe deployments only
            )
            c = _finite(row.get(f"competence:{teacher}"))
            competence: dict[int | str, float] | None = None if c is None else {robot: c}
            v.log_teacher(
                self._q,
                teacher,
                self._answers[teacher],
                _finite(row.get("teacher_error_rate")),
                competence,
            )
        bests = [n.brain.best for n in host.robots]
        if len(bests) != len(self._bests) or any(
            b is not old for b, old in zip(bests, self._bests, strict=False)
        ):
            self._bests = bests
            v.log_best_paths(
                self._q,
                [None if b is None else b.demo.tracks for b in bests],
                labels=[n.robot_id for n in host.robots],
            )
        now_open = {(n.robot_id, q.teacher) for n in host.robots for q in n.open.values()}
        for robot, teacher in sorted(now_open - self._open):
            v.log_query_link(robot, teacher, True, query_index=self._q)
        for robot, teacher in sorted(self._open - now_open):
            v.log_query_link(robot, teacher, False, query_index=self._q)
        self._open = now_open
