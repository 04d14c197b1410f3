"""``SwarmEnv``: a PettingZoo ``ParallelEnv`` of e-puck-like robots simulated with pymunk.

Every robot is a differential-drive disc (radius 3.5 cm, wheel speeds in [-1, 1] scaled to 13 cm/s,
axle 5.3 cm). The environment is built directly as a ``ParallelEnv`` over an array API:
``reset_arrays(seed) -> obs (n, k)`` and ``step_arrays(actions (n, 2)) -> obs, rewards, terminated,
truncated``; the dict API (``reset``/``step``) is a thin layer over it.

Observation of a robot (``Box(-1, 1, (k,), float32)``), in this order:

=================  ==========================  ==========================================
index              what                        range
=================  ==========================  ==========================================
0 .. R-1           IR proximity, R rays        [0, 1]: 1 - distance / ir_range (0 = clear)
R .. R+2           camera, nearest robot       visible {0, 1}, bearing / (fov/2) in [-1, 1],
                                               distance / camera_range in [0, 1]
R+3 .. R+5         camera, nearest beacon      same
next Z             zone sensor                 one-hot of the zone the centre is in
=================  ==========================  ==========================================

The camera block is present only when ``camera=True``, the zone block only when
``zone_sensor=True``. With the e-puck layout (R = 8) the rays point at -17, -49, -90, -150, 150,
90, 49, 17 degrees from the heading (counter-clockwise).

Action of a robot: ``Box(-1, 1, (2,), float32)``, (left, right) wheel speeds; finite values outside
[-1, 1] are clipped.

Reward: always 0. The robots learn from their teachers' preferences between demonstrations, never
from a reward; the scenario's hidden utilities (``scenarios``) judge whole demonstrations.

Episodes end by truncation after ``max_cycles`` steps (default: the scenario's horizon).

Arguments: ``SwarmEnv(scenario="maze", render_mode=None, copies=1, max_cycles=None,
**overrides)``, where ``overrides`` are fields of the scenario's config dataclass (``n_robots``,
``ir_rays``, ``ir_range``, ``camera``, ``zone_sensor``, ``horizon``, ...). ``copies`` replicates the
world K times side by side without interaction (robot ``c * n_robots + i`` is robot ``i`` of copy
``c``), which rollouts use to evaluate K controllers in one simulation. ``render_mode`` is None
(``render()`` returns None) or ``"rgb_array"`` (``render()`` returns a ``(H, W, 3)`` uint8 top-down
frame of the arena, robots, IR rays, zones and beacons, drawn without a display); ``"human"`` is
refused: live viewing is the Rerun viewer's job (``--rerun spawn``, ``docs/visualization.md``).

Bad input (wrong action shape or dtype, NaN or inf, unknown agent, unknown scenario or keyword) is a
``ValueError`` saying what was expected and what came. Same seed, same trajectory.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

import scenarios
from scenarios.base import ROBOT_RADIUS, Scenario
from swarm import sensors
from swarm.physics import World

__all__ = ["SwarmEnv", "observation_size"]


def observation_size(scenario: Scenario) -> int:
    """Length k of one robot's observation vector in ``scenario``."""
    return (
        scenario.ir_rays
        + (6 if scenario.camera else 0)
        + (len(scenario.zones()) if scenario.zone_sensor else 0)
    )


class SwarmEnv(ParallelEnv):
    """PettingZoo parallel environment of a scenario; see the module docstring."""

    metadata = {"name": "swarm_tutor_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(
        self,
        scenario: str | Scenario = "maze",
        render_mode: str | None = None,
        copies: int = 1,
        max_cycles: int | None = None,
        **overrides: Any,
    ) -> None:
        self.scenario = scenarios.get(scenario, **overrides)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.world = World(self.scenario, copies=copies)
        self.n = self.world.n
        if max_cycles is not None and (
            isinstance(max_cycles, bool)
            or not isinstance(max_cycles, int | np.integer)
            or max_cycles < 1
        ):
            raise ValueError(f"max_cycles must be an integer >= 1 or None, got {max_cycles!r}")
        self.max_cycles = int(max_cycles if max_cycles is not None else self.scenario.horizon)
        self.possible_agents = [f"robot_{i}" for i in range(self.n)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self.k = observation_size(self.scenario)
        obs_space = spaces.Box(-1.0, 1.0, shape=(self.k,), dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        # the same object on every call, as PettingZoo's API test requires
        self._obs_spaces = {a: obs_space for a in self.possible_agents}
        self._act_spaces = {a: act_space for a in self.possible_agents}
        self._angles = sensors.ir_angles(self.scenario.ir_rays)
        robot_owner = np.arange(self.n)
        self._disc_owner = np.concatenate(
            [robot_owner, -np.ones(len(self.world.static_discs), dtype=np.int64)]
        )
        self._rng = np.random.default_rng()
        self.t = 0
        self._last_ir = np.zeros((self.n, self.scenario.ir_rays))
        self._obs = np.zeros((self.n, self.k), dtype=np.float32)

    # --- spaces ---------------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_spaces[self._check_agent(agent)]

    def _check_agent(self, agent: str) -> str:
        if agent not in self._index:
            raise ValueError(
                f"unknown agent {agent!r}; expected one of robot_0 .. robot_{self.n - 1}"
            )
        return agent

    # --- state as arrays ------------------------------------------------------------------------
    @property
    def positions(self) -> np.ndarray:
        """``(n, 2)`` robot centres [m], each in its copy's own frame."""
        copy_of = np.arange(self.n) // self.world.n_per_copy
        return self.world.positions - self.world.offsets[copy_of]

    @property
    def headings(self) -> np.ndarray:
        """``(n,)`` robot headings [rad] in [-pi, pi)."""
        return self.world.headings.copy()

    @property
    def poses(self) -> np.ndarray:
        """``(n, 3)`` x, y, heading."""
        return np.column_stack([self.positions, self.headings])

    # --- array API ------------------------------------------------------------------------------
    def reset_arrays(
        self, seed: int | None = None, poses: np.ndarray | None = None, common_start: bool = False
    ) -> np.ndarray:
        """Start an episode and return the observations ``(n, k)`` float32.

        Args:
            seed: seeds the episode's generator (start poses); None draws fresh entropy.
            poses: ``(n, 3)`` start poses to use instead of the scenario's random ones.
            common_start: with several copies, give every copy the same start poses (common random
                numbers for comparing controllers).
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        if poses is None:
            if common_start:
                one = self.scenario.start_poses(self._rng)
                poses = np.tile(one, (self.world.copies, 1))
            else:
                poses = np.vstack(
                    [self.scenario.start_poses(self._rng) for _ in range(self.world.copies)]
                )
        self.world.set_poses(poses)
        self.t = 0
        self.agents = list(self.possible_agents)
        return self._observe()

    def step_arrays(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply wheel speeds ``actions (n, 2)`` for one control step.

        Returns:
            obs ``(n, k)`` float32, rewards ``(n,)`` (zeros), terminated ``(n,)`` bool (never),
            truncated ``(n,)`` bool (after ``max_cycles`` steps).
        """
        a = np.asarray(actions)
        if a.shape != (self.n, 2):
            raise ValueError(f"actions must have shape {(self.n, 2)}, got {a.shape}")
        if a.dtype.kind not in "fiu":
            raise ValueError(f"actions must be a real numeric array, got dtype {a.dtype}")
        a = a.astype(np.float64)
        if not np.all(np.isfinite(a)):
            raise ValueError("actions must be finite, got NaN or inf")
        if not self.agents:
            raise ValueError("step() called on a finished episode; call reset() first")
        self.world.step(np.clip(a, -1.0, 1.0))
        self.t += 1
        obs = self._observe()
        truncated = np.full(self.n, self.t >= self.max_cycles)
        if truncated[0]:
            self.agents = []
        return obs, np.zeros(self.n), np.zeros(self.n, dtype=bool), truncated

    def _observe(self) -> np.ndarray:
        sc, w = self.scenario, self.world
        pos, head = w.positions, w.headings
        discs = np.vstack([pos, w.static_discs]) if len(w.static_discs) else pos
        parts = []
        ir = sensors.ir_readings(
            pos, head, self._angles, sc.ir_range, ROBOT_RADIUS, w.segments, discs, self._disc_owner
        )
        self._last_ir = ir
        parts.append(ir)
        if sc.camera:
            parts.append(
                sensors.camera_readings(
                    pos,
                    head,
                    discs,
                    self._disc_owner,
                    w.beacons,
                    sc.camera_fov,
                    sc.camera_range,
                    w.segments,
                )
            )
        if sc.zone_sensor:
            parts.append(sensors.zone_onehot(pos, w.zones))
        obs = np.hstack(parts) if parts else np.zeros((self.n, 0))
        self._obs = np.clip(obs, -1.0, 1.0).astype(np.float32)
        return self._obs

    # --- PettingZoo dict API --------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """PettingZoo reset. ``options`` may hold ``poses`` and ``common_start`` (see
        ``reset_arrays``); other keys are ignored, as PettingZoo's API test requires of a
        ``ParallelEnv`` (the array API is the strict one)."""
        options = dict(options or {})
        poses = options.pop("poses", None)
        common = bool(options.pop("common_start", False))
        obs = self.reset_arrays(seed=seed, poses=poses, common_start=common)
        return (
            {a: obs[i] for i, a in enumerate(self.possible_agents)},
            {a: {} for a in self.possible_agents},
        )

    def step(self, actions: dict[str, Any]):
        if not isinstance(actions, dict):
            raise ValueError(
                f"actions must be a dict agent -> (2,) array, got {type(actions).__name__}"
            )
        for agent in actions:
            if agent not in self._index:
                raise ValueError(
                    f"unknown agent {agent!r} in actions; expected robot_0 .. robot_{self.n - 1}"
                )
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions missing for live agent(s) {missing[:5]}")
        arr = np.zeros((self.n, 2))
        for agent, act in actions.items():
            v = np.asarray(act)
            if v.shape != (2,):
                raise ValueError(f"action of {agent} must have shape (2,), got {v.shape}")
            arr[self._index[agent]] = v if v.dtype.kind in "fiu" else np.nan
            if v.dtype.kind not in "fiu":
                raise ValueError(f"action of {agent} must be numeric, got dtype {v.dtype}")
        obs, rew, term, trunc = self.step_arrays(arr)
        agents = self.possible_agents
        return (
            {a: obs[i] for i, a in enumerate(agents)},
            {a: float(rew[i]) for i, a in enumerate(agents)},
            {a: bool(term[i]) for i, a in enumerate(agents)},
            {a: bool(trunc[i]) for i, a in enumerate(agents)},
            {a: {} for a in agents},
        )

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        from swarm.render import render_rgb

        return render_rgb(self)

    def close(self) -> None:
        pass
