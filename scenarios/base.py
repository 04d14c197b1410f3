"""What every scenario is: a frozen configuration with geometry, start poses and hidden utilities.

A `Scenario` is a world as data. The simulator (`swarm.env.SwarmEnv`) reads its geometry and sensor
settings; a simulated teacher reads only its hidden utilities, which are pure functions of a
`Demonstration` (tracks and summary), so that a teacher in another process can compute the same value
from what crosses the wire.

Units: metres, seconds, radians. Headings are counter-clockwise from the +x axis.
"""

from __future__ import annotations

import abc
import dataclasses
import math
import numbers
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from protocol.demonstration import Demonstration

__all__ = [
    "ROBOT_RADIUS",
    "MAX_WHEEL_SPEED",
    "Scenario",
    "box_walls",
    "rect_contains",
    "sample_poses",
    "segment_point_distance",
]

#: e-puck body radius [m].
ROBOT_RADIUS = 0.035
#: e-puck maximum wheel speed [m/s]; a wheel command of 1.0 means this speed.
MAX_WHEEL_SPEED = 0.13


@dataclass(frozen=True)
class Scenario(abc.ABC):
    """Fields shared by every scenario. Subclasses add their own, each with a docstring.

    Geometry is exposed through methods returning arrays (computed from the fields, never stored as
    defaulted fields, so that an override of ``width`` cannot leave a stale wall list).
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""

    n_robots: int = 1
    """Number of learning robots (all driven by the same controller in a demonstration)."""
    horizon: int = 400
    """Control steps in a rollout (``max_cycles`` of the PettingZoo env)."""
    dt: float = 0.1
    """Control period [s]."""
    physics_substeps: int = 4
    """pymunk steps per control step."""
    ir_rays: int = 8
    """Number of infrared proximity rays (8 uses the e-puck layout, other counts are evenly spaced)."""
    ir_range: float = 0.1
    """Infrared range from the robot's surface [m]; readings are 1 - distance / range, 0 when clear."""
    camera: bool = False
    """Camera-like sensor: (visible, bearing, distance) of the nearest robot and nearest beacon."""
    camera_fov: float = math.radians(120.0)
    """Camera field of view [rad], centred on the heading."""
    camera_range: float = 1.5
    """Camera range [m]."""
    zone_sensor: bool = False
    """Zone sensor: one-hot of the floor zone the robot's centre is in (all zero outside zones)."""
    codebook_size: int = 16
    """Number d of sensori-motor states of the behavioral descriptor."""
    utility_name: str = ""
    """Which hidden utility a simulated teacher judges by (empty: the scenario's default)."""

    def __post_init__(self) -> None:
        if not isinstance(self.n_robots, int) or self.n_robots < 1:
            raise ValueError(f"n_robots must be an integer >= 1, got {self.n_robots!r}")
        if not isinstance(self.horizon, int) or self.horizon < 1:
            raise ValueError(f"horizon must be an integer >= 1, got {self.horizon!r}")
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {self.dt!r}")
        if not isinstance(self.physics_substeps, int) or self.physics_substeps < 1:
            raise ValueError(
                f"physics_substeps must be an integer >= 1, got {self.physics_substeps!r}"
            )
        if not isinstance(self.ir_rays, int) or self.ir_rays < 0:
            raise ValueError(f"ir_rays must be an integer >= 0, got {self.ir_rays!r}")
        if not (self.ir_range > 0 and math.isfinite(self.ir_range)):
            raise ValueError(f"ir_range must be a positive length in metres, got {self.ir_range!r}")
        if not (0 < self.camera_fov <= 2 * math.pi):
            raise ValueError(f"camera_fov must be in (0, 2*pi] radians, got {self.camera_fov!r}")
        if not (self.camera_range > 0 and math.isfinite(self.camera_range)):
            # finite: it sets the spacing of a world's copies (swarm.physics.World)
            raise ValueError(
                f"camera_range must be a positive finite length in metres, got "
                f"{self.camera_range!r}"
            )
        if not isinstance(self.codebook_size, int) or self.codebook_size < 2:
            raise ValueError(f"codebook_size must be an integer >= 2, got {self.codebook_size!r}")
        if self.utility_name and self.utility_name not in self.utilities():
            raise ValueError(
                f"unknown utility {self.utility_name!r} for scenario {self.name!r}; "
                f"expected one of {sorted(self.utilities())}"
            )

    # --- geometry -------------------------------------------------------------------------------
    @abc.abstractmethod
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the arena [m]."""

    def walls(self) -> np.ndarray:
        """Wall segments, ``(S, 4)`` as x0, y0, x1, y1 [m] (obstacle edges included)."""
        return box_walls(self.bounds())

    def obstacles(self) -> np.ndarray:
        """Rectangular obstacles, ``(O, 4)`` xmin, ymin, xmax, ymax [m]; their edges are in walls()."""
        return np.zeros((0, 4))

    def zones(self) -> np.ndarray:
        """Floor zones, ``(Z, 4)`` axis-aligned rectangles xmin, ymin, xmax, ymax [m]."""
        return np.zeros((0, 4))

    def beacons(self) -> np.ndarray:
        """Beacons seen by the camera, ``(B, 2)`` [m]."""
        return np.zeros((0, 2))

    def static_robots(self) -> np.ndarray:
        """Robots that do not move (e.g. a docking target), ``(K, 2)`` [m]: obstacles for the IR
        rays and physics, robots for the camera."""
        return np.zeros((0, 2))

    def start_region(self) -> tuple[float, float, float, float]:
        """Rectangle in which start positions are drawn."""
        return self.bounds()

    def start_poses(self, rng: np.random.Generator) -> np.ndarray:
        """Start poses ``(n_robots, 3)``: x, y, heading, drawn with ``rng``."""
        return sample_poses(
            rng,
            self.n_robots,
            self.start_region(),
            self.walls(),
            self.static_robots(),
            obstacles=self.obstacles(),
        )

    # --- hidden utilities -----------------------------------------------------------------------
    def utilities(self) -> dict[str, Callable[[Demonstration], float]]:
        """Named hidden utilities, each a pure function of a Demonstration."""
        return {}

    @property
    def default_utility(self) -> str:
        return next(iter(self.utilities()))

    def utility(self, demo: Demonstration) -> float:
        """The hidden utility a simulated teacher judges by (``utility_name`` or the default)."""
        return float(self.utilities()[self.utility_name or self.default_utility](demo))

    def utility_range(self) -> tuple[float, float]:
        """(min, max) of the hidden utility: competence levels scale delta by its width."""
        return (0.0, 1.0)

    def goal_met(self, demo: Demonstration) -> bool:
        """Whether a demonstration achieves the scenario's goal (for queries-to-goal)."""
        return False

    def summarize(self, tracks: np.ndarray) -> dict[str, float]:
        """Summary values of a rollout from its tracks ``(n_robots, steps + 1, 3)``."""
        return {}

    # --- helpers --------------------------------------------------------------------------------
    def replace(self, **overrides: object) -> Scenario:
        """A copy with some fields changed.

        An unknown field name, or a value of the wrong type for its field, is a ValueError (an
        ``int`` is taken for a ``float`` field, a pair of numbers for a ``tuple[float, float]``;
        a ``bool`` field takes only ``True`` or ``False``, not the text ``"False"``, which is true).
        """
        known = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(
                f"unknown option(s) {unknown} for scenario {self.name!r}; expected some of "
                f"{sorted(known)}"
            )
        hints = _field_types(type(self))
        # each value now has its field's type, which mypy cannot follow through _typed_option
        checked: dict[str, Any] = {
            k: _typed_option(self.name, k, v, hints.get(k)) for k, v in overrides.items()
        }
        return dataclasses.replace(self, **checked)

    @property
    def key(self) -> str:
        """A stable string naming this exact configuration (used for on-disk caches)."""
        fields = ",".join(f"{f.name}={getattr(self, f.name)!r}" for f in dataclasses.fields(self))
        return f"{self.name}({fields})"


def _typed_option(scenario: str, name: str, value: object, hint: object) -> object:
    """``value`` for the field ``name`` typed ``hint``, converted where it is lossless (int to
    float, a list to a tuple); a ValueError saying what was expected and what came otherwise.
    Types other than bool, int, float, str and tuples of those (a plugin's) pass unchecked."""

    def refuse(expected: str) -> ValueError:
        shown = repr(value)
        shown = shown if len(shown) <= 60 else f"{shown[:57]}..."
        return ValueError(
            f"option {name!r} of scenario {scenario!r} expects {expected}, got {shown} "
            f"({type(value).__name__})"
        )

    def as_float(v: object, expected: str) -> float:
        # numbers.Real takes numpy's numbers too; bool (and numpy's bool_) is not a number here
        if not isinstance(v, numbers.Real) or isinstance(v, (bool, np.bool_)):
            raise refuse(expected)
        try:
            return float(v)
        except OverflowError:  # an integer beyond the floats
            raise refuse(f"{expected} within the floats") from None

    if hint is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise refuse("true or false")
        return bool(value)
    if hint is int:
        if not isinstance(value, numbers.Integral) or isinstance(value, (bool, np.bool_)):
            raise refuse("an integer")
        return int(value)
    if hint is float:
        return as_float(value, "a number")
    if hint is str:
        if not isinstance(value, str):
            raise refuse("a string")
        return value
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        if args and all(a is float for a in args):
            n = len(args)
            if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != n:
                raise refuse(f"{n} numbers, e.g. {list(range(1, n + 1))}")
            return tuple(as_float(v, f"{n} numbers") for v in value)
    return value


_TYPE_NAMES: dict[str, object] = {"bool": bool, "int": int, "float": float, "str": str}


def _field_types(cls: type) -> dict[str, object]:
    """The resolved type of each dataclass field of ``cls``. A plugin's scenario whose
    annotations do not resolve here (a name imported only for type checking) still gets its
    plain ``bool``/``int``/``float``/``str`` fields checked; its other fields pass unchecked."""
    try:
        return typing.get_type_hints(cls)
    except Exception:  # NameError, TypeError, ...: whatever the plugin's annotations raise
        out: dict[str, object] = {}
        for f in dataclasses.fields(cls):
            tp = _TYPE_NAMES.get(f.type, f.type) if isinstance(f.type, str) else f.type
            out[f.name] = tp
        return out


def box_walls(bounds: tuple[float, float, float, float]) -> np.ndarray:
    """The four walls of an axis-aligned box, ``(4, 4)``."""
    x0, y0, x1, y1 = bounds
    return np.array(
        [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]], dtype=np.float64
    )


def rect_walls(rect: tuple[float, float, float, float]) -> np.ndarray:
    """The four edges of a rectangular obstacle, ``(4, 4)``."""
    return box_walls(rect)


def rect_contains(rects: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Which rectangles contain which points: ``rects (R, 4)``, ``points (..., 2)`` -> ``(..., R)``."""
    rects = np.asarray(rects, dtype=np.float64).reshape(-1, 4)
    p = np.asarray(points, dtype=np.float64)[..., None, :]
    return (
        (p[..., 0] >= rects[:, 0])
        & (p[..., 0] <= rects[:, 2])
        & (p[..., 1] >= rects[:, 1])
        & (p[..., 1] <= rects[:, 3])
    )


def segment_point_distance(segments: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Euclidean distance from points to segments: ``points (P, 2)``, ``segments (S, 4)`` -> ``(P, S)``."""
    segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    a = segments[:, :2]
    e = segments[:, 2:] - a
    ee = np.maximum(np.einsum("sk,sk->s", e, e), 1e-300)
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("psk,sk->ps", rel, e) / ee, 0.0, 1.0)
    closest = a[None] + t[..., None] * e[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=-1)


_LATTICES: dict[tuple, np.ndarray] = {}
_MAX_LATTICES = 256  # a scenario has one start geometry; the bound only matters for odd callers


def _as_points(a: np.ndarray | None) -> np.ndarray | None:
    return None if a is None else np.asarray(a, dtype=np.float64)


def _array_key(a: np.ndarray | None) -> tuple | None:
    return None if a is None else (a.shape, a.tobytes())


def _start_lattice(
    region: tuple[float, float, float, float],
    walls: np.ndarray,
    static_robots: np.ndarray | None,
    radius: float,
    obstacles: np.ndarray | None,
) -> np.ndarray:
    """The free points of the start lattice (read-only ``(L, 2)``), cached per arguments: a
    scenario draws its start poses from the same lattice every episode.

    The key is the bytes of the float64 values the lattice is computed from (not the callers'
    arrays), so equal keys mean equal inputs, and a caller's array changed afterwards has another
    key. Dict reads and writes are atomic under the GIL: threads racing on one key both compute
    the same lattice and one copy stays.
    """
    x0, y0, x1, y1 = box = tuple(float(v) for v in region)
    radius = float(radius)
    walls = np.asarray(walls, dtype=np.float64)
    static_robots = _as_points(static_robots)
    obstacles = _as_points(obstacles)
    key = (box, radius, _array_key(walls), _array_key(static_robots), _array_key(obstacles))
    grid = _LATTICES.get(key)
    if grid is not None:
        return grid
    spacing = 2.6 * radius
    xs = np.arange(x0 + 1.3 * radius, x1 - 1.3 * radius + 1e-12, spacing)
    ys = np.arange(y0 + 1.3 * radius, y1 - 1.3 * radius + 1e-12, spacing)
    grid = np.stack(np.meshgrid(xs, ys, indexing="xy"), axis=-1).reshape(-1, 2)
    if len(grid) and len(walls):
        clear = segment_point_distance(walls, grid).min(axis=1) > 1.2 * radius
        grid = grid[clear]
    if obstacles is not None and len(obstacles) and len(grid):
        grid = grid[~rect_contains(obstacles, grid).any(axis=1)]
    if static_robots is not None and len(static_robots) and len(grid):
        d = np.linalg.norm(grid[:, None] - static_robots[None], axis=-1)
        grid = grid[d.min(axis=1) > 2.6 * radius]
    grid.setflags(write=False)
    if len(_LATTICES) >= _MAX_LATTICES:
        _LATTICES.clear()
    _LATTICES[key] = grid
    return grid


def sample_poses(
    rng: np.random.Generator,
    n: int,
    region: tuple[float, float, float, float],
    walls: np.ndarray,
    static_robots: np.ndarray | None = None,
    radius: float = ROBOT_RADIUS,
    obstacles: np.ndarray | None = None,
) -> np.ndarray:
    """Draw ``n`` non-overlapping poses in ``region``, clear of walls, as ``(n, 3)``.

    Positions are a random subset of a jittered lattice of spacing 2.6 radii, so that any feasible
    count is placed in one pass (no rejection loop that could spin forever).
    """
    grid = _start_lattice(region, walls, static_robots, radius, obstacles)
    if len(grid) < n:
        raise ValueError(
            f"cannot place {n} robots in start region {region}: room for {len(grid)} at most"
        )
    chosen = grid[rng.permutation(len(grid))[:n]]
    jitter = rng.uniform(-0.1 * radius, 0.1 * radius, size=chosen.shape)
    headings = rng.uniform(-math.pi, math.pi, size=n)
    return np.column_stack([chosen + jitter, headings])
