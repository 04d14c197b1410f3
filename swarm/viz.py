"""Rerun visualization of the swarm: robots, teachers and learning, in one place.

The simulator never imports rerun; this module reads its arrays. Every call logs to the
``rr.RecordingStream`` held by a :class:`Viz` (never rerun's global stream), so tests and threads
are isolated, and sets its own timeline before logging (rerun's time is per thread).

Entity tree (units: metres, radians; the y axis points up, see ``flip_y``). Timelines: ``step``
(control steps), ``query`` (query counter), ``demo_step`` (step within a query's demonstration).

======================================  ==========================  ================================
entity path                             archetype                   logged
======================================  ==========================  ================================
``world``                               Transform3D (y flip)        static
``world/arena/walls``                   LineStrips2D, one per wall  static, by ``log_arena``
``world/arena/obstacles``               Boxes2D                     static
``world/arena/zones``                   Boxes2D, ``zone i``         static
``world/arena/exit``                    Boxes2D, ``exit``           static (scenarios with an exit)
``world/arena/beacons``                 Points2D                    static
``world/arena/static_robots``           Points2D, robot discs       static
``world/robots``                        Points2D, all robot discs   ``step``, by ``log_robots``
``world/robots/heading``                Arrows2D, centre to rim     ``step``
``world/robots/ir``                     LineStrips2D, n * k rays    ``step`` (optional)
``world/robots/trails``                 LineStrips2D, last moves    ``step``
``world/zones/visits``                  Boxes2D, visit colours      ``step`` (scenarios with zones)
``world/teachers``                      Points2D, labelled          static, right of the arena
``world/links``                         LineStrips2D robot->teacher ``step`` + ``query``
``learning/true_utility/<robot>``       Scalars                     ``query`` (+ ``step``)
``learning/estimated_utility/<robot>``  Scalars                     ``query`` (+ ``step``)
``learning/queries/<robot>``            Scalars                     ``query`` (+ ``step``)
``learning/deployed_utility/<robot>``   Scalars                     ``query`` (safe deployments)
``teachers/answers/<teacher>``          Scalars                     ``query`` (+ ``step``)
``teachers/error_rate/<teacher>``       Scalars                     ``query`` (+ ``step``)
``teachers/competence/<t>/<robot>``     Scalars                     ``query`` (+ ``step``)
``log/queries``                         TextLog                     ``query`` (+ ``step``)
``query/{a,b}/arena/...``               as ``world/arena``          static, by ``log_query_pair``
``query/{a,b}/tracks``, ``.../info``    LineStrips2D, TextDocument  ``query`` + ``demo_step`` 0
``query/{a,b}/robots`` (+ ``heading``)  Points2D (+ Arrows2D)       ``demo_step`` + ``query``
======================================  ==========================  ================================

Robots are drawn in copy 0's frame (``SwarmEnv.positions``). Rerun's 2D views put +y down; a
static ``Transform3D(scale=(1, -1, 1))`` on each root (``world``, ``query/a``, ``query/b``) shows
the arena as the papers and ``swarm.render`` draw it, y up, while the logged values stay in world
coordinates.

Sinks (:meth:`Viz.open`): ``save`` writes an ``.rrd`` file (deterministic: fixed recording id, no
``log_time`` timeline, chunks cut by size only, so two identical runs give recordings that
``rerun rrd compare`` finds equal); ``spawn`` starts a viewer; ``serve`` hosts a gRPC server on
``127.0.0.1`` unless told otherwise; ``none`` logs nothing. ``spawn`` and ``serve`` also save to
``path`` when one is given.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import threading
import uuid
from collections.abc import Mapping, Sequence
from datetime import timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb
from rerun.components import LineStrip2DBatch

from protocol.demonstration import Demonstration
from scenarios.base import ROBOT_RADIUS, Scenario, rect_contains

if TYPE_CHECKING:
    from swarm.env import SwarmEnv

__all__ = [
    "MODES",
    "Viz",
    "EnvLogger",
    "blueprint",
    "check_display",
    "next_recording_path",
    "open_from_cli",
    "open_viewer",
    "recording_sessions",
    "robot_colors",
    "state_colors",
]

#: Sinks accepted by :meth:`Viz.open`.
MODES = ("save", "spawn", "serve", "none")
DEFAULT_PORT = 9876

_PALETTE = np.array(
    [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ],
    dtype=np.uint8,
)
# viridis at 0, 0.25, 0.5, 0.75, 1
_VIRIDIS = np.array(
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=np.float64
)
_WALL = (40, 40, 40)
_OBSTACLE = (120, 120, 120)
_ZONE = (120, 190, 120)
_EXIT = (230, 170, 0)
_BEACON = (230, 180, 0)
_STATIC_ROBOT = (90, 90, 90)
_IR_HIT = (220, 30, 30, 255)
_IR_CLEAR = (170, 170, 255, 120)
_ZONE_NEVER = (190, 190, 190, 255)
_ZONE_VISITED = (120, 190, 120, 255)
_ZONE_OCCUPIED = (0, 150, 0, 255)
_LINK = (200, 0, 200, 255)
_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")
_ROBOT_NAME = re.compile(r"^robot_(\d+)$")
_FLIP = rr.Transform3D(scale=[1.0, -1.0, 1.0])


def robot_colors(n: int) -> np.ndarray:
    """``(n, 3)`` uint8 colours, one per robot index, cycling a 10-colour palette."""
    return _PALETTE[np.arange(n) % len(_PALETTE)]


def state_colors(values: Any, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """Colours of a per-robot learner state (e.g. estimated utility), viridis from ``lo`` to ``hi``.

    Args:
        values: ``(n,)`` finite numbers.
        lo, hi: the ends of the scale (default: the min and max of ``values``).

    Returns:
        ``(n, 3)`` uint8.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1 or not np.all(np.isfinite(v)):
        raise ValueError(f"values must be a finite (n,) array, got shape {v.shape}")
    if lo is None:
        lo = float(v.min()) if v.size else 0.0
    if hi is None:
        hi = float(v.max()) if v.size else 1.0
    t = np.clip((v - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.zeros_like(v)
    stops = np.linspace(0.0, 1.0, len(_VIRIDIS))
    rgb = np.stack([np.interp(t, stops, _VIRIDIS[:, c]) for c in range(3)], axis=-1)
    return np.rint(rgb).astype(np.uint8)


def _strips(points: np.ndarray | Sequence[np.ndarray]) -> pa.Array:
    """Line strips as rerun's arrow type, without rerun's per-strip Python loop.

    Args:
        points: ``(S, L, 2)`` (S strips of L points), or a list of such arrays (their L may
            differ), concatenated in order.
    """
    parts = [points] if isinstance(points, np.ndarray) else list(points)
    dtype = LineStrip2DBatch._ARROW_DATATYPE
    flat = np.concatenate(
        [np.ascontiguousarray(a, dtype=np.float32).reshape(-1) for a in parts]
        + [np.zeros(0, np.float32)]
    )
    ends = [np.zeros(1, np.int32)]
    start = 0
    for a in parts:
        s, length = a.shape[0], a.shape[1]
        ends.append(start + length * np.arange(1, s + 1, dtype=np.int32))
        start += s * length
    offsets = pa.array(np.concatenate(ends))
    inner = pa.FixedSizeListArray.from_arrays(pa.array(flat), type=dtype.value_type)
    return pa.ListArray.from_arrays(offsets, inner, type=dtype)


def _pack(rgb: np.ndarray) -> np.ndarray:
    """``(n, 3)`` or ``(n, 4)`` uint8 colours -> ``(n,)`` uint32 0xRRGGBBAA (rerun's encoding)."""
    c = rgb.astype(np.uint32)
    a = c[:, 3] if c.shape[1] == 4 else np.uint32(255)
    return (c[:, 0] << 24) | (c[:, 1] << 16) | (c[:, 2] << 8) | a


_IR_HIT_U32 = _pack(np.array([_IR_HIT], np.uint8))[0]
_IR_CLEAR_U32 = _pack(np.array([_IR_CLEAR], np.uint8))[0]
_ZONE_NEVER_U32 = _pack(np.array([_ZONE_NEVER], np.uint8))[0]
_ZONE_VISITED_U32 = _pack(np.array([_ZONE_VISITED], np.uint8))[0]
_ZONE_OCCUPIED_U32 = _pack(np.array([_ZONE_OCCUPIED], np.uint8))[0]


class _Columnar(Protocol):
    """An archetype with a column constructor (``rr.Points2D``, ``rr.LineStrips2D``, ...)."""

    @classmethod
    def columns(cls, *args: Any, **kwargs: Any) -> rr.ComponentColumnList: ...


class _Rows:
    """Rows of one entity waiting to be sent in one ``send_columns`` call."""

    def __init__(self, archetype: type[_Columnar]) -> None:
        self.archetype = archetype
        self.steps: list[int] = []
        self.lengths: list[int] = []
        self.fields: dict[str, list] = {}

    def add(self, step: int, length: int, fields: dict[str, Any]) -> None:
        self.steps.append(step)
        self.lengths.append(length)
        for k, v in fields.items():
            self.fields.setdefault(k, []).append(v)

    def columns(self) -> rr.ComponentColumnList:
        data: dict[str, Any] = {}
        for k, parts in self.fields.items():
            if len(parts) != len(self.steps):
                raise ValueError(f"field {k!r} missing from some rows of a {self.archetype}")
            if k == "strips":
                data[k] = _strips(parts)
            elif isinstance(parts[0], list):
                data[k] = [x for part in parts for x in part]
            else:
                data[k] = np.concatenate(parts)
        return self.archetype.columns(**data).partition(self.lengths)


def _name(kind: str, value: object) -> str:
    """An entity-path part for a robot or teacher id (ints become ``robot_<i>``)."""
    if kind == "robot" and isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        if value < 0:
            raise ValueError(f"robot id must be >= 0, got {value}")
        return f"robot_{int(value)}"
    if isinstance(value, str) and _NAME.match(value):
        return value
    raise ValueError(
        f"{kind} id must be a non-negative int or a string of letters, digits, '_', '.', '-', "
        f"got {value!r}"
    )


def _finite(name: str, value: object) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def _index(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
    return int(value)


def _colors(colors: Any, n: int) -> np.ndarray:
    c = np.asarray(colors)
    if c.ndim != 2 or c.shape[0] != n or c.shape[1] not in (3, 4):
        raise ValueError(f"colors must have shape ({n}, 3) or ({n}, 4), got {c.shape}")
    if c.dtype != np.uint8:
        if c.dtype.kind not in "fiu" or not np.all(np.isfinite(c)) or c.min() < 0 or c.max() > 255:
            raise ValueError("colors must be uint8 or numbers in [0, 255]")
        c = np.rint(c).astype(np.uint8)
    return c


class Viz:
    """A rerun recording of one run and what has been drawn so far.

    Build one with :meth:`Viz.open`. All methods are thread-safe (one lock) and return at once when
    the mode is ``none``.

    Attributes:
        mode: the sink, one of :data:`MODES`.
        path: the ``.rrd`` file written, or None.
        uri: the gRPC address a viewer connects to (``serve`` mode), or None.
        recording: the ``rr.RecordingStream`` (None in ``none`` mode).
        flip_y: whether the roots carry the y-flipping transform.
    """

    def __init__(
        self,
        recording: rr.RecordingStream | None,
        mode: str = "none",
        path: Path | None = None,
        uri: str | None = None,
        flip_y: bool = True,
        batch_rows: int = 1,
    ) -> None:
        if not isinstance(batch_rows, int) or batch_rows < 1:
            raise ValueError(f"batch_rows must be an integer >= 1, got {batch_rows!r}")
        self.recording = recording
        self.batch_rows = batch_rows
        self.mode = mode
        self.path = path
        self.uri = uri
        self.flip_y = flip_y
        self._lock = threading.RLock()
        self._closed = recording is None
        self._roots: set[str] = set()
        self._series: set[str] = set()
        self._bounds: tuple[float, float, float, float] | None = None
        self._zones = np.zeros((0, 4))
        self._visited = np.zeros(0, dtype=bool)
        self._prev_positions: np.ndarray | None = None  # (n, 2) float32, last logged
        self._positions: np.ndarray | None = None
        self._step: int | None = None
        self._query: int | None = None
        self._teachers: list[str] = []
        self._links: dict[tuple[str, str], int | None] = {}
        self._labels: dict[str, int] = {}  # robot labels of log_best_paths -> index
        self._pending: dict[str, _Rows] = {}
        self._statics_done = False
        self._demo_rows: dict[str, int] = {}

    # --- opening and closing ----------------------------------------------------------------------
    @classmethod
    def open(
        cls,
        mode: str = "save",
        path: str | Path | None = None,
        app_id: str = "swarm-tutor",
        recording_id: str | None = None,
        bind: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        default_blueprint: rrb.Blueprint | None = None,
        flip_y: bool = True,
        batch_rows: int | None = None,
    ) -> Viz:
        """Open a recording.

        Args:
            mode: ``save`` (to ``path``), ``spawn`` (a viewer), ``serve`` (a gRPC server on
                ``bind:port``), or ``none``.
            path: the ``.rrd`` file; required for ``save``, optional (a copy) for spawn and serve.
            app_id: rerun application id; recordings of one app share blueprints in the viewer.
            recording_id: rerun recording id. Default: for ``save`` a fixed id derived from
                ``app_id`` (identical runs, identical recordings); otherwise a fresh one, so that
                two live runs in one viewer are not merged.
            bind: interface of the ``serve`` gRPC server (loopback by default).
            port: port of the spawned viewer or of the gRPC server.
            default_blueprint: the layout (default: ``blueprint()``).
            flip_y: show the arena with y up (see the module docstring).
            batch_rows: per-step rows buffered per entity before one ``send_columns`` call
                (default: 32 for ``save``, where latency does not matter and it makes logging
                several times cheaper; 1, i.e. at once, for the live sinks).
        """
        if mode not in MODES:
            raise ValueError(f"rerun mode must be one of {list(MODES)}, got {mode!r}")
        if mode == "none":
            return cls(None, "none")
        if mode == "save" and path is None:
            raise ValueError("rerun mode 'save' needs a path to the .rrd file, got None")
        if not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"port must be an integer in [0, 65535], got {port!r}")
        out = None if path is None else Path(path)
        if out is not None:
            if out.is_dir():
                raise ValueError(
                    f"rerun path must be a file (e.g. recording.rrd), got directory {out}"
                )
            out.parent.mkdir(parents=True, exist_ok=True)
        if recording_id is None:
            recording_id = (
                str(uuid.uuid5(uuid.NAMESPACE_URL, f"swarm-tutor/{app_id}"))
                if mode == "save"
                else uuid.uuid4().hex
            )
        # A saved recording is cut into chunks by size only (never by the 200 ms clock), so that
        # the same run gives the same chunks; live sinks keep rerun's default latency.
        batcher = rr.ChunkBatcherConfig(flush_tick=timedelta(days=1)) if mode == "save" else None
        rec = rr.RecordingStream(app_id, recording_id=recording_id, batcher_config=batcher)
        # wall-clock time makes recordings of identical runs differ; the step timeline is the clock
        rec.set_log_time_enabled(False)
        bp = default_blueprint if default_blueprint is not None else blueprint()
        uri = None
        if mode == "save":
            assert out is not None  # 'save' without a path was refused above
            rec.save(out, default_blueprint=bp)
        elif mode == "spawn":
            check_display()
            _viewer_on_path()
            if out is None:
                rec.spawn(port=port, default_blueprint=bp)
            else:
                rec.spawn(port=port, connect=False)
                rec.set_sinks(
                    rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"),
                    rr.FileSink(out),
                    default_blueprint=bp,
                )
        else:  # serve
            server = rr.GrpcServerSink(bind_ip=bind, port=port)
            sinks = [server] if out is None else [server, rr.FileSink(out)]
            rec.set_sinks(*sinks, default_blueprint=bp)
            uri = server.uri
        rows = batch_rows if batch_rows is not None else (32 if mode == "save" else 1)
        return cls(rec, mode, out, uri, flip_y=flip_y, batch_rows=rows)

    @property
    def enabled(self) -> bool:
        """Whether calls log anything (False in ``none`` mode and after :meth:`close`)."""
        return not self._closed

    @property
    def _rec(self) -> rr.RecordingStream:
        """The recording, for code that runs only while :attr:`enabled` (so it is never None)."""
        if self.recording is None:
            raise RuntimeError("this Viz has no recording (mode 'none'); check .enabled first")
        return self.recording

    def send_blueprint(self, bp: rrb.Blueprint) -> None:
        """Make ``bp`` the active and default layout."""
        with self._lock:
            if self.enabled:
                self._rec.send_blueprint(bp, make_active=True, make_default=True)

    def flush(self) -> None:
        """Wait until everything logged so far has reached the sinks."""
        with self._lock:
            if self.enabled:
                self._send_all()
                self._rec.flush()

    def close(self) -> None:
        """Flush and close the sinks (the ``.rrd`` file is complete afterwards). Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._send_all()
            self._closed = True
            try:
                self._rec.flush()
            except RuntimeError as exc:
                # a live sink that never connected (the viewer did not start, the server had no
                # client): the file sink, if any, is flushed all the same; nothing is lost there
                print(f"rerun: the live view was not reached ({exc})", file=sys.stderr, flush=True)
            self._rec.disconnect()

    def __enter__(self) -> Viz:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- helpers ----------------------------------------------------------------------------------
    def _time(self, **timelines: int | None) -> None:
        rec = self._rec
        rec.reset_time()
        for name, value in timelines.items():
            if value is not None:
                rec.set_time(name, sequence=int(value))

    def _root(self, root: str) -> None:
        if root not in self._roots:
            self._roots.add(root)
            if self.flip_y:
                self._rec.log(root, _FLIP, static=True)

    def _series_style(self, path: str, name: str, color: Any | None = None) -> None:
        if path not in self._series:
            self._series.add(path)
            style = (
                rr.SeriesLines(names=[name])
                if color is None
                else rr.SeriesLines(names=[name], colors=[color])
            )
            self._rec.log(path, style, static=True)

    # --- the arena --------------------------------------------------------------------------------
    def log_arena(
        self,
        scenario: Scenario,
        copy_offset: tuple[float, float] = (0.0, 0.0),
        root: str = "world",
        copy: int = 0,
    ) -> None:
        """Log a scenario's geometry as static data under ``<root>/arena`` (copy 0) or
        ``<root>/arena_copy<c>``, translated by ``copy_offset`` [m].

        Draws ``walls()``, ``obstacles()``, ``zones()``, ``beacons()``, ``static_robots()`` and,
        where the scenario has one, ``exit_region()``.
        """
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        off = np.asarray(copy_offset, dtype=np.float64)
        if off.shape != (2,) or not np.all(np.isfinite(off)):
            raise ValueError(f"copy_offset must be two finite numbers, got {copy_offset!r}")
        _index("copy", copy)
        with self._lock:
            if not self.enabled:
                return
            rec = self._rec
            self._root(root)
            base = f"{root}/arena" if copy == 0 else f"{root}/arena_copy{copy}"
            walls = scenario.walls().reshape(-1, 2, 2) + off
            rec.log(
                f"{base}/walls",
                rr.LineStrips2D(_strips(walls), colors=_WALL, radii=0.004),
                static=True,
            )

            def boxes(
                rects: np.ndarray, color: tuple[int, int, int], labels: list[str] | None = None
            ) -> rr.Boxes2D:
                rects = np.asarray(rects, dtype=np.float64).reshape(-1, 4)
                return rr.Boxes2D(
                    mins=rects[:, :2] + off,
                    sizes=rects[:, 2:] - rects[:, :2],
                    colors=color,
                    labels=labels,
                    radii=0.003,
                )

            obstacles = scenario.obstacles()
            if len(obstacles):
                rec.log(f"{base}/obstacles", boxes(obstacles, _OBSTACLE), static=True)
            zones = scenario.zones()
            if len(zones):
                labels = [f"zone {i}" for i in range(len(zones))]
                rec.log(f"{base}/zones", boxes(zones, _ZONE, labels), static=True)
            exit_region = getattr(scenario, "exit_region", None)
            if callable(exit_region):
                rec.log(
                    f"{base}/exit", boxes(np.array([exit_region()]), _EXIT, ["exit"]), static=True
                )
            beacons = scenario.beacons()
            if len(beacons):
                rec.log(
                    f"{base}/beacons",
                    rr.Points2D(beacons + off, radii=ROBOT_RADIUS / 2, colors=_BEACON),
                    static=True,
                )
            static_robots = scenario.static_robots()
            if len(static_robots):
                rec.log(
                    f"{base}/static_robots",
                    rr.Points2D(static_robots + off, radii=ROBOT_RADIUS, colors=_STATIC_ROBOT),
                    static=True,
                )
            if root == "world" and copy == 0:
                self._bounds = scenario.bounds()
                self._zones = np.asarray(zones, dtype=np.float64).reshape(-1, 4)
                self._visited = np.zeros(len(self._zones), dtype=bool)
                if len(zones):
                    z = self._zones
                    rec.log(
                        "world/zones/visits",
                        rr.Boxes2D(mins=z[:, :2], sizes=z[:, 2:] - z[:, :2], radii=0.006),
                        static=True,
                    )
                if self._teachers:
                    self._log_teacher_markers()

    # --- robots -----------------------------------------------------------------------------------
    def log_robots(
        self,
        step: int,
        positions: Any,
        headings: Any,
        colors: Any | None = None,
        ir: Any | None = None,
        ir_angles: Any | None = None,
        ir_range: float | None = None,
        trails: bool = True,
        zone_visits: bool = True,
    ) -> None:
        """Log every robot at control step ``step`` (timeline ``step``), one batch per archetype.

        Rows are buffered and sent ``batch_rows`` steps at a time, one ``send_columns`` call per
        entity (see :meth:`Viz.open`); :meth:`flush` and :meth:`close` send what is pending.

        Args:
            step: the step index (>= 0).
            positions: ``(n, 2)`` robot centres [m].
            headings: ``(n,)`` headings [rad], counter-clockwise from +x.
            colors: ``(n, 3)`` or ``(n, 4)`` colours (default: one per robot, ``robot_colors``);
                use ``state_colors`` to colour by learner state.
            ir: ``(n, k)`` IR readings in [0, 1] (``1 - distance / ir_range``), or None for no rays.
            ir_angles: ``(k,)`` ray angles relative to the heading [rad]; required with ``ir``.
            ir_range: IR range from the robot's surface [m]; required with ``ir``.
            trails: log each robot's move since the previous call as a segment of
                ``world/robots/trails``; the blueprint shows the last ``trail_steps`` steps of
                them, which draws the trailing trajectories (rerun's time-windowed trails) at the
                cost of one segment per robot per call. See :meth:`reset_trails`.
            zone_visits: colour the zones by who is in them and who has been (when the arena
                logged by ``log_arena`` has zones).
        """
        step = _index("step", step)
        p = np.asarray(positions, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"positions must have shape (n, 2), got {p.shape}")
        n = p.shape[0]
        h = np.asarray(headings, dtype=np.float64)
        if h.shape != (n,):
            raise ValueError(f"headings must have shape {(n,)}, got {h.shape}")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(h))):
            raise ValueError("positions and headings must be finite")
        col = _pack(robot_colors(n) if colors is None else _colors(colors, n))
        if ir is not None:
            ir = np.asarray(ir, dtype=np.float64)
            if ir.ndim != 2 or ir.shape[0] != n:
                raise ValueError(f"ir must have shape ({n}, k), got {ir.shape}")
            if ir_angles is None or ir_range is None:
                raise ValueError("ir needs ir_angles (k,) and ir_range (metres)")
            ang = np.asarray(ir_angles, dtype=np.float64)
            if ang.shape != (ir.shape[1],):
                raise ValueError(f"ir_angles must have shape {(ir.shape[1],)}, got {ang.shape}")
            reach = _finite("ir_range", ir_range)
            if reach <= 0:
                raise ValueError(f"ir_range must be > 0 metres, got {reach}")
        with self._lock:
            if not self.enabled:
                return
            self._root("world")
            self._robot_statics()
            p32 = p.astype(np.float32)
            vec = (ROBOT_RADIUS * np.column_stack([np.cos(h), np.sin(h)])).astype(np.float32)
            self._row("world/robots", rr.Points2D, step, n, positions=p32, colors=col)
            self._row("world/robots/heading", rr.Arrows2D, step, n, origins=p32, vectors=vec)
            if ir is not None:
                th = h[:, None] + ang[None, :]
                cos, sin = np.cos(th), np.sin(th)  # (n, k)
                far = ROBOT_RADIUS + (1.0 - ir) * reach  # hit point, from the centre
                segs = np.empty((n, len(ang), 2, 2), dtype=np.float32)  # ray, start/end, xy
                segs[:, :, 0, 0] = p[:, :1] + ROBOT_RADIUS * cos
                segs[:, :, 0, 1] = p[:, 1:] + ROBOT_RADIUS * sin
                segs[:, :, 1, 0] = p[:, :1] + far * cos
                segs[:, :, 1, 1] = p[:, 1:] + far * sin
                rays = segs.reshape(-1, 2, 2)
                ray_col = np.where(ir.reshape(-1) > 0, _IR_HIT_U32, _IR_CLEAR_U32)
                self._row(
                    "world/robots/ir", rr.LineStrips2D, step, len(rays), strips=rays, colors=ray_col
                )
            if trails:
                prev = self._prev_positions
                if prev is not None and prev.shape == p32.shape:
                    segs = np.stack([prev, p32], axis=1)  # (n, 2, 2)
                    self._row(
                        "world/robots/trails", rr.LineStrips2D, step, n, strips=segs, colors=col
                    )
                self._prev_positions = p32
            if zone_visits and len(self._zones):
                inside = rect_contains(self._zones, p)  # (n, Z)
                count = inside.sum(axis=0)
                self._visited |= count > 0
                zc = np.where(
                    count > 0,
                    _ZONE_OCCUPIED_U32,
                    np.where(self._visited, _ZONE_VISITED_U32, _ZONE_NEVER_U32),
                )
                labels = [
                    f"{c} here" if c else ("visited" if v else "never visited")
                    for c, v in zip(count.tolist(), self._visited.tolist(), strict=True)
                ]
                self._row(
                    "world/zones/visits", rr.Boxes2D, step, len(count), colors=zc, labels=labels
                )
            self._positions = p
            self._step = step
            if self._links:
                self._log_links()

    def reset_trails(self) -> None:
        """Start the trails afresh (no segment joins the next positions to the last ones), e.g.
        after an episode reset teleports the robots."""
        with self._lock:
            self._prev_positions = None

    def _robot_statics(self) -> None:
        """Components of the per-step entities that never change, logged once as static."""
        if self._statics_done:
            return
        self._statics_done = True
        rec = self._rec
        rec.log("world/robots", rr.Points2D.from_fields(radii=ROBOT_RADIUS), static=True)
        rec.log(
            "world/robots/heading",
            rr.Arrows2D.from_fields(radii=0.004, colors=(255, 255, 255)),
            static=True,
        )
        rec.log("world/robots/ir", rr.LineStrips2D.from_fields(radii=0.0015), static=True)
        rec.log("world/robots/trails", rr.LineStrips2D.from_fields(radii=0.002), static=True)

    def _row(
        self, path: str, archetype: type[_Columnar], step: int, length: int, **fields: Any
    ) -> None:
        """Buffer one row of ``path``; send the buffer when it holds ``batch_rows`` rows."""
        buf = self._pending.get(path)
        if buf is None:
            buf = self._pending[path] = _Rows(archetype)
        buf.add(step, length, fields)
        if len(buf.steps) >= self.batch_rows:
            self._send(path)

    def _send(self, path: str) -> None:
        buf = self._pending.pop(path, None)
        if buf is not None and buf.steps:
            self._rec.send_columns(
                path, indexes=[rr.TimeColumn("step", sequence=buf.steps)], columns=buf.columns()
            )

    def _send_all(self) -> None:
        for path in sorted(self._pending):
            self._send(path)

    # --- learning ---------------------------------------------------------------------------------
    def log_learning(
        self,
        query_index: int,
        robot_id: int | str,
        true_utility: float | None,
        estimated_utility: float | None,
        n_queries: int,
        deployed_utility: float | None = None,
    ) -> None:
        """Log one robot's learning state after query ``query_index``.

        Stamped with ``query`` = ``query_index`` and, once robots have been logged, ``step`` = the
        last logged step, so the curves show against either timeline.

        Args:
            query_index: the query counter (>= 0).
            robot_id: int index (drawn as ``robot_<i>``) or a string id.
            true_utility: the hidden utility of the robot's current best (None: not logged).
            estimated_utility: the robot's own estimate of it (None: not logged).
            n_queries: the robot's number of queries so far.
            deployed_utility: with a safe deployment, the hidden utility of the robot's deployed
                controller (None: not logged).
        """
        q = _index("query_index", query_index)
        r = _name("robot", robot_id)
        values = {
            "true_utility": None if true_utility is None else _finite("true_utility", true_utility),
            "estimated_utility": None
            if estimated_utility is None
            else _finite("estimated_utility", estimated_utility),
            "queries": float(_index("n_queries", n_queries)),
            "deployed_utility": None
            if deployed_utility is None
            else _finite("deployed_utility", deployed_utility),
        }
        color = self._robot_color(r)
        with self._lock:
            if not self.enabled:
                return
            self._time(query=q, step=self._step)
            self._query = q
            for key, v in values.items():
                if v is None:
                    continue
                path = f"learning/{key}/{r}"
                self._series_style(path, r, color)
                self._rec.log(path, rr.Scalars(v))

    def log_teacher(
        self,
        query_index: int,
        teacher_id: str,
        answers: int,
        error_rate: float | None,
        competence: Mapping[int | str, float] | None = None,
    ) -> None:
        """Log one teacher's record after query ``query_index`` (timelines as ``log_learning``).

        Args:
            query_index: the query counter (>= 0).
            teacher_id: the teacher's id.
            answers: answers given so far.
            error_rate: measured fraction of wrong answers so far (None: not yet defined).
            competence: each robot's estimate of this teacher's competence (e.g. estimated delta
                or P(correct)), by robot id.
        """
        q = _index("query_index", query_index)
        t = _name("teacher", teacher_id)
        a = float(_index("answers", answers))
        err = None if error_rate is None else _finite("error_rate", error_rate)
        comp = {}
        for robot, value in (competence or {}).items():
            comp[_name("robot", robot)] = _finite(f"competence[{robot!r}]", value)
        with self._lock:
            if not self.enabled:
                return
            rec = self._rec
            self._ensure_teacher(t)
            self._time(query=q, step=self._step)
            self._query = q
            color = _PALETTE[(self._teachers.index(t) + 3) % len(_PALETTE)]
            self._series_style(f"teachers/answers/{t}", t, color)
            rec.log(f"teachers/answers/{t}", rr.Scalars(a))
            if err is not None:
                self._series_style(f"teachers/error_rate/{t}", t, color)
                rec.log(f"teachers/error_rate/{t}", rr.Scalars(err))
            for r, v in comp.items():
                path = f"teachers/competence/{t}/{r}"
                self._series_style(path, f"{r} on {t}", self._robot_color(r))
                rec.log(path, rr.Scalars(v))

    def log_query_link(
        self,
        robot_id: int | str,
        teacher_id: str,
        open: bool,
        verdict: str | None = None,
        query_index: int | None = None,
    ) -> None:
        """Open or close the robot -> teacher link of a query, and note it in ``log/queries``.

        Open links are drawn in ``world/links`` from the robot's last logged position to the
        teacher's marker (``world/teachers``, right of the arena) at the last logged step and
        query, and follow the robot while open.

        Args:
            robot_id: int index or ``robot_<i>`` (both locate the robot), or another string id.
            teacher_id: the teacher asked.
            open: True when the query is sent, False when it is answered or dropped.
            verdict: the answer (``a``, ``b``, ``tie``, ``skip``) when closing, if any.
            query_index: the query counter (default: the last one logged).

        Raises:
            ValueError: when closing a link that is not open.
        """
        r = _name("robot", robot_id)
        t = _name("teacher", teacher_id)
        q = None if query_index is None else _index("query_index", query_index)
        if verdict is not None and verdict not in ("a", "b", "tie", "skip"):
            raise ValueError(f"verdict must be one of a, b, tie, skip or None, got {verdict!r}")
        with self._lock:
            if not self.enabled:
                return
            if q is not None:
                self._query = q
            key = (r, t)
            if open:
                self._links[key] = self._robot_index(r)
            elif key in self._links:
                del self._links[key]
            else:
                raise ValueError(f"no open query link {r} -> {t} to close")
            self._ensure_teacher(t)
            self._log_links()
            qtext = "" if self._query is None else f"query {self._query}: "
            if open:
                text, level = f"{qtext}{r} -> {t}", "INFO"
            else:
                text = f"{qtext}{r} <- {t}: {verdict if verdict is not None else 'closed'}"
                level = "WARN" if verdict in (None, "skip") else "INFO"
            self._time(step=self._step, query=self._query)
            self._rec.log("log/queries", rr.TextLog(text, level=level))

    def log_best_paths(
        self,
        query_index: int,
        paths: Sequence[Any | None],
        labels: Sequence[str] | None = None,
    ) -> None:
        """Each swarm robot's current best behaviour in the arena, on the ``query`` timeline.

        For a swarm whose robots are learners (``swarm run``), not bodies stepped in one world:
        robot ``i`` is drawn by the demonstration of its current best controller. Its tracks go
        to ``world/best`` (line strips in robot ``i``'s colour) and the end of its first track
        to ``world/best/ends`` (a labelled disc), where its query links
        (``log_query_link(i, ...)``) start. Call it again when a best changes.

        Args:
            query_index: the query counter.
            paths: per robot, ``(m, T, 2)`` or ``(m, T, 3)`` tracks (the ``m`` simulated robots
                of its best's demonstration; x, y [m], heading ignored), or None (no best yet:
                not drawn, and its links are not drawn either).
            labels: per robot, the disc's label (default ``robot_<i>``); a label then locates
                robot ``i`` for the query links as ``robot_<i>`` does.
        """
        q = _index("query_index", query_index)
        n = len(paths)
        if labels is not None and len(labels) != n:
            raise ValueError(f"labels must have one entry per path ({n}), got {len(labels)}")
        ends = np.full((n, 2), np.nan)
        strips: list[np.ndarray] = []
        colors: list[np.ndarray] = []
        palette = robot_colors(n)
        for i, path in enumerate(paths):
            if path is None:
                continue
            a = np.asarray(path, dtype=np.float64)
            if a.ndim != 3 or a.shape[2] not in (2, 3) or a.shape[1] < 1 or a.shape[0] < 1:
                raise ValueError(
                    f"paths[{i}] must have shape (m, T, 2) or (m, T, 3), got {a.shape}"
                )
            if not np.isfinite(a[:, :, :2]).all():
                raise ValueError(f"paths[{i}] must be finite")
            strips.append(a[:, :, :2])
            colors.extend([palette[i]] * a.shape[0])
            ends[i] = a[0, -1, :2]
        drawn = np.flatnonzero(np.isfinite(ends[:, 0]))
        names = [labels[int(i)] if labels is not None else f"robot_{i}" for i in drawn]
        with self._lock:
            if not self.enabled:
                return
            self._root("world")
            self._query = q
            self._time(step=self._step, query=q)
            rec = self._rec
            if strips:
                rec.log(
                    "world/best",
                    rr.LineStrips2D(_strips(strips), colors=np.asarray(colors), radii=0.004),
                )
            else:
                rec.log("world/best", rr.LineStrips2D(_strips(np.zeros((0, 2, 2)))))
            rec.log(
                "world/best/ends",
                rr.Points2D(
                    ends[drawn],
                    radii=ROBOT_RADIUS,
                    colors=palette[drawn],
                    labels=names,
                    show_labels=True,
                ),
            )
            self._positions = ends
            if labels is not None:
                self._labels = {str(lab): i for i, lab in enumerate(labels)}
                # links opened before the labels were known locate their robot now
                self._links = {k: self._robot_index(k[0]) for k in self._links}
            if self._links:
                self._log_links()

    def log_event(self, text: str, level: str = "INFO") -> None:
        """A line in ``log/queries`` at the last logged step and query."""
        with self._lock:
            if not self.enabled:
                return
            self._time(step=self._step, query=self._query)
            self._rec.log("log/queries", rr.TextLog(str(text), level=level))

    def _robot_index(self, r: str) -> int | None:
        if r in self._labels:
            return self._labels[r]
        m = _ROBOT_NAME.match(r)
        return int(m.group(1)) if m else None

    def _robot_color(self, r: str) -> np.ndarray:
        i = self._robot_index(r)
        return _PALETTE[(i if i is not None else sum(map(ord, r))) % len(_PALETTE)]

    def _teacher_xy(self) -> np.ndarray:
        x0, y0, x1, y1 = self._bounds if self._bounds is not None else (0.0, 0.0, 1.0, 1.0)
        k = len(self._teachers)
        x = x1 + 0.15 * max(x1 - x0, y1 - y0)
        ys = y1 - (np.arange(k) + 0.5) * (y1 - y0) / max(k, 1)
        return np.column_stack([np.full(k, x), ys])

    def _ensure_teacher(self, t: str) -> None:
        if t not in self._teachers:
            self._teachers.append(t)
            self._log_teacher_markers()

    def _log_teacher_markers(self) -> None:
        self._root("world")
        xy = self._teacher_xy()
        colors = _PALETTE[(np.arange(len(xy)) + 3) % len(_PALETTE)]
        self._rec.log(
            "world/teachers",
            rr.Points2D(
                xy, radii=2 * ROBOT_RADIUS, colors=colors, labels=self._teachers, show_labels=True
            ),
            static=True,
        )

    def _log_links(self) -> None:
        self._root("world")
        txy = self._teacher_xy()
        segs = []
        for (_, t), i in self._links.items():
            if i is None or self._positions is None or i >= len(self._positions):
                continue
            if not np.isfinite(self._positions[i]).all():  # a learner with no best yet
                continue
            segs.append([self._positions[i], txy[self._teachers.index(t)]])
        arr = np.asarray(segs, dtype=np.float64).reshape(-1, 2, 2)
        self._time(step=self._step, query=self._query)
        self._rec.log("world/links", rr.LineStrips2D(_strips(arr), colors=_LINK, radii=0.003))

    # --- the two demonstrations of a query --------------------------------------------------------
    def log_query_pair(
        self,
        scenario: Scenario,
        demo_a: Demonstration,
        demo_b: Demonstration,
        query_index: int | None = None,
    ) -> None:
        """Log the two demonstrations of a query side by side, under ``query/a`` and ``query/b``.

        Each side gets the arena (static), the tracks as one line strip per robot and a short text
        (policy, steps) at ``query`` = the query and ``demo_step`` = 0, and the robots animated over
        the demonstration (timeline ``demo_step``, also stamped with ``query``). A demonstration
        shorter than an earlier one on the same side holds its last pose up to the earlier one's
        length. Use ``blueprint(layout="teach")``.

        Args:
            scenario: the scenario both were recorded in.
            demo_a, demo_b: the demonstrations; ``tracks`` ``(n_robots, steps + 1, 3)``.
            query_index: the query counter (default: the last one logged, else 0).
        """
        for label, demo in (("demo_a", demo_a), ("demo_b", demo_b)):
            if not isinstance(demo, Demonstration):
                raise ValueError(f"{label} must be a Demonstration, got {type(demo).__name__}")
        q = None if query_index is None else _index("query_index", query_index)
        with self._lock:
            if not self.enabled:
                return
            q = q if q is not None else (self._query if self._query is not None else 0)
            self._query = q
            for side, demo in (("a", demo_a), ("b", demo_b)):
                root = f"query/{side}"
                self.log_arena(scenario, root=root)
                self._log_demo(root, side, demo, q)
            self._time(query=q, demo_step=0)
            self._rec.log(
                "log/queries",
                rr.TextLog(f"query {q}: A = {demo_a.policy} vs B = {demo_b.policy}", level="INFO"),
            )

    def _log_demo(self, root: str, side: str, demo: Demonstration, q: int) -> None:
        rec = self._rec
        tracks = demo.tracks
        n, rows, _ = tracks.shape
        col = robot_colors(n)
        # stamped on both timelines, so that they show whichever one the viewer follows
        self._time(query=q, demo_step=0)
        rec.log(
            f"{root}/tracks", rr.LineStrips2D(_strips(tracks[:, :, :2]), colors=col, radii=0.002)
        )
        rec.log(
            f"{root}/info",
            rr.TextDocument(
                f"{side.upper()}: policy {demo.policy}, {demo.steps} steps of {demo.dt:g} s, "
                f"{n} robot(s)"
            ),
        )
        # On demo_step the viewer shows the latest row at or before the cursor, whatever its
        # query: a demonstration shorter than an earlier one holds its last pose to the end of
        # the earlier one, so that no robot of an old query is left showing.
        span = max(rows, self._demo_rows.get(root, 0))
        self._demo_rows[root] = span
        idx = np.minimum(np.arange(span), rows - 1)
        per_step = tracks[:, idx].transpose(1, 0, 2)  # (span, n, 3)
        xy = per_step[:, :, :2].reshape(-1, 2).astype(np.float32)
        h = per_step[:, :, 2].reshape(-1)
        vec = (ROBOT_RADIUS * np.column_stack([np.cos(h), np.sin(h)])).astype(np.float32)
        lengths = np.full(span, n)
        times = [
            rr.TimeColumn("demo_step", sequence=np.arange(span)),
            rr.TimeColumn("query", sequence=np.full(span, q)),
        ]
        rec.send_columns(
            f"{root}/robots",
            indexes=times,
            columns=rr.Points2D.columns(
                positions=xy,
                radii=np.full(len(xy), ROBOT_RADIUS, np.float32),
                colors=np.tile(col, (span, 1)),
            ).partition(lengths),
        )
        rec.send_columns(
            f"{root}/robots/heading",
            indexes=times,
            columns=rr.Arrows2D.columns(origins=xy, vectors=vec).partition(lengths),
        )


def blueprint(
    scenario: Scenario | None = None, layout: str = "run", trail_steps: int = 100
) -> rrb.Blueprint:
    """The viewer layout, defined once.

    Args:
        scenario: when given, the arena views start framed on its bounds.
        trail_steps: how many steps back the trails reach (a visible time range on
            ``world/robots/trails``).
        layout: ``run`` (arena with robots, teachers and links; learning curves, queries,
            teachers' answers, error rates and competence estimates; the query log) or ``teach``
            (the two demonstrations of the open query side by side, and the query log).
    """
    if layout not in ("run", "teach"):
        raise ValueError(f"layout must be 'run' or 'teach', got {layout!r}")
    bounds = None
    if scenario is not None:
        x0, y0, x1, y1 = scenario.bounds()
        pad = 0.05 * max(x1 - x0, y1 - y0)
        right = x1 + (0.3 * max(x1 - x0, y1 - y0) if layout == "run" else pad)
        bounds = rrb.VisualBounds2D(x_range=[x0 - pad, right], y_range=[-y1 - pad, -y0 + pad])
    log = rrb.TextLogView(name="queries", origin="/log")
    if layout == "teach":
        sides = [
            rrb.Spatial2DView(
                name=f"demonstration {s.upper()}",
                origin="/query",
                contents=[f"+ /query/{s}/**"],
                visual_bounds=bounds,
            )
            for s in ("a", "b")
        ]
        return rrb.Blueprint(
            rrb.Vertical(rrb.Horizontal(*sides), log, row_shares=[4, 1]),
            rrb.TimePanel(timeline="demo_step"),
            collapse_panels=False,
        )
    if not isinstance(trail_steps, int) or trail_steps < 0:
        raise ValueError(f"trail_steps must be an integer >= 0, got {trail_steps!r}")
    trail_window = rrb.VisibleTimeRanges(
        timeline="step",
        start=rrb.TimeRangeBoundary.cursor_relative(seq=-trail_steps),
        end=rrb.TimeRangeBoundary.cursor_relative(seq=0),
    )
    arena = rrb.Spatial2DView(
        name="arena",
        origin="/",
        contents=["+ /world/**"],
        visual_bounds=bounds,
        overrides={"world/robots/trails": trail_window},
    )
    curves = rrb.Vertical(
        rrb.TimeSeriesView(name="hidden utility of current best", origin="/learning/true_utility"),
        rrb.TimeSeriesView(name="estimated utility", origin="/learning/estimated_utility"),
        rrb.Tabs(
            rrb.TimeSeriesView(name="queries per robot", origin="/learning/queries"),
            rrb.TimeSeriesView(
                name="hidden utility of the deployed controller",
                origin="/learning/deployed_utility",
            ),
            rrb.TimeSeriesView(name="teacher answers", origin="/teachers/answers"),
            rrb.TimeSeriesView(name="teacher error rate", origin="/teachers/error_rate"),
            rrb.TimeSeriesView(name="competence estimates", origin="/teachers/competence"),
        ),
        log,
    )
    return rrb.Blueprint(
        rrb.Horizontal(arena, curves, column_shares=[3, 2]),
        rrb.TimePanel(timeline="step"),
        collapse_panels=False,
    )


class EnvLogger:
    """Logs a ``SwarmEnv`` every ``every``-th step into a :class:`Viz`.

    Call :meth:`after_reset` after ``reset_arrays`` and :meth:`after_step` after each
    ``step_arrays``. Steps are logged on the ``step`` timeline as ``step_offset + env.t``; each new
    episode starts after the last one (``step_offset`` grows), so episodes do not overwrite each
    other. The arena is logged before the first robots (again if the env's scenario changes).
    Only copy 0 of a replicated world is drawn.

    Attributes:
        env, viz, every, ir, trails: as given.
        colors: ``(n_robots, 3)`` colours for the robots, or None for one colour per robot (set it
            from the learner state with ``state_colors``).
        step_offset: added to ``env.t`` on the ``step`` timeline.
    """

    def __init__(
        self, env: SwarmEnv, viz: Viz, every: int = 5, ir: bool = True, trails: bool = True
    ) -> None:
        if not isinstance(every, int) or every < 1:
            raise ValueError(f"every must be an integer >= 1, got {every!r}")
        self.env = env
        self.viz = viz
        self.every = every
        self.ir = ir
        self.trails = trails
        self.colors: np.ndarray | None = None
        self.step_offset = 0
        self._arena_key: str | None = None
        self._last = -1

    def after_reset(self, env: SwarmEnv | None = None) -> None:
        """Log step 0 of a new episode."""
        if env is not None:
            self.env = env
        if self._last >= 0:
            self.step_offset = self._last + 1
        self.viz.reset_trails()
        self._log()

    def after_step(self, env: SwarmEnv | None = None) -> None:
        """Log the current step if ``env.t`` is a multiple of ``every``."""
        if env is not None:
            self.env = env
        if self.env.t % self.every == 0:
            self._log()

    def _log(self) -> None:
        viz, env = self.viz, self.env
        if not viz.enabled:
            return
        if self._arena_key != env.scenario.key:
            viz.log_arena(env.scenario)
            self._arena_key = env.scenario.key
        m = env.scenario.n_robots
        step = self.step_offset + env.t
        viz.log_robots(
            step,
            env.positions[:m],
            env.headings[:m],
            colors=self.colors,
            ir=env._last_ir[:m] if self.ir and env._last_ir.shape[1] else None,
            ir_angles=env._angles,
            ir_range=env.scenario.ir_range,
            trails=self.trails,
        )
        self._last = step


_NO_DISPLAY_HINT = (
    "use --rerun save PATH (then `swarm view` where there is a display) or "
    "--rerun serve HOST:PORT (then `rerun --connect` from another machine)"
)


def check_display(
    env: Mapping[str, str] | None = None, platform: str | None = None, hint: str = _NO_DISPLAY_HINT
) -> None:
    """Refuse to start a viewer where it cannot open a window (Linux without X11 or Wayland).

    Without this, ``spawn`` starts a viewer that exits at once, and the recording stream waits
    about 20 s for it before giving up. ``hint`` ends the error: what to do instead.

    Raises:
        ValueError: on Linux when neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` is set.
    """
    import os

    env = os.environ if env is None else env
    platform = sys.platform if platform is None else platform
    if platform.startswith("linux") and not (env.get("DISPLAY") or env.get("WAYLAND_DISPLAY")):
        raise ValueError(
            "the Rerun viewer needs a display, but neither DISPLAY nor WAYLAND_DISPLAY is set; "
            + hint
        )


def _viewer_on_path() -> None:
    """rerun's spawn looks for the ``rerun`` viewer on PATH; a virtual environment that is not
    activated has it beside the interpreter instead (``.venv/bin/rerun``)."""
    import os
    import shutil
    import sys

    beside = Path(sys.executable).parent
    if shutil.which("rerun") is None and (beside / "rerun").exists():
        os.environ["PATH"] = f"{beside}{os.pathsep}{os.environ.get('PATH', '')}"


def open_from_cli(
    spec: Sequence[str] | None,
    run_dir: str | Path | None = None,
    *,
    new_session: bool = False,
    **kwargs: Any,
) -> Viz:
    """A :class:`Viz` from the CLI's ``--rerun`` values.

    Args:
        spec: None (default: ``save`` to ``run_dir/recording.rrd`` if there is a run directory,
            else ``none``), ``["save"]``, ``["save", PATH]``, ``["spawn"]``, ``["serve"]``,
            ``["serve", HOST]``, ``["serve", HOST:PORT]`` or ``["none"]``. With a run directory,
            spawn and serve also save ``recording.rrd`` there.
        run_dir: the run directory, if any.
        new_session: the run directory's earlier recordings are kept: the default file is
            :func:`next_recording_path` (``recording-2.rrd``, ...) instead of ``recording.rrd``
            (a resumed run).
        **kwargs: passed to :meth:`Viz.open` (``app_id``, ``recording_id``, ``default_blueprint``).
    """
    if run_dir is None:
        default_path = None
    elif new_session:
        default_path = next_recording_path(run_dir)
    else:
        default_path = Path(run_dir) / "recording.rrd"
    if isinstance(spec, str):
        raise ValueError(
            f"spec must be a list of --rerun values, e.g. ['save', 'x.rrd'], got the string {spec!r}"
        )
    if not spec:
        mode = "save" if default_path is not None else "none"
        return Viz.open(mode, path=default_path, **kwargs)
    mode, *rest = list(spec)
    if mode not in MODES or len(rest) > 1 or (rest and mode in ("spawn", "none")):
        raise ValueError(
            "--rerun expects spawn | save [PATH] | serve [HOST[:PORT]] | none, "
            f"got {' '.join(spec)!r}"
        )
    if mode == "save":
        path = Path(rest[0]) if rest else default_path
        if path is None:
            raise ValueError("--rerun save needs a PATH when there is no run directory")
        if rest and path.is_file():  # as --out: a recording is not overwritten
            raise ValueError(
                f"--rerun save: {str(path)!r} exists already; remove it or give another PATH"
            )
        return Viz.open("save", path=path, **kwargs)
    if mode == "serve" and rest:
        host, sep, port = rest[0].rpartition(":")
        if not sep:
            host, port = rest[0], ""
        if (sep and not port.isdigit()) or not host:
            raise ValueError(f"--rerun serve expects HOST or HOST:PORT, got {rest[0]!r}")
        kwargs["bind"] = host
        if port:
            kwargs["port"] = int(port)
    return Viz.open(mode, path=default_path if mode != "none" else None, **kwargs)


def open_viewer(run_dir: str | Path, wait: bool = False) -> subprocess.Popen:
    """Open ``<run_dir>/recording.rrd`` (or an ``.rrd`` file given directly) in the rerun viewer.

    Launches ``python -m rerun PATH...`` (the viewer bundled with rerun-sdk) as a subprocess.
    A run directory that was resumed holds one recording per session (``recording.rrd``, then
    ``recording-2.rrd``, ...); all of them are opened.

    Raises:
        ValueError: when there is no recording, or no display to open a window on.
        RuntimeError: with ``wait``, when the viewer exits with an error.
    """
    p = Path(run_dir)
    path = p if p.suffix == ".rrd" and not p.is_dir() else p / "recording.rrd"
    if not path.is_file():
        raise ValueError(
            f"no recording at {path}: expected a run directory holding recording.rrd "
            "(written by --rerun save, the default inside a run directory)"
        )
    paths = [path] + (recording_sessions(p)[1:] if p.is_dir() else [])
    check_display(
        hint=f"open {path} on a machine that has one (`swarm view` or `rerun` there), or serve "
        "a live run with --rerun serve HOST:PORT instead of saving it"
    )
    proc = subprocess.Popen([sys.executable, "-m", "rerun", *map(str, paths)])
    if wait and proc.wait() != 0:
        raise RuntimeError(f"the Rerun viewer exited with status {proc.returncode}")
    return proc


def recording_sessions(run_dir: str | Path) -> list[Path]:
    """The recordings of a run directory in session order: ``recording.rrd``, ``recording-2.rrd``..."""
    d = Path(run_dir)
    found = [(1, d / "recording.rrd")] if (d / "recording.rrd").is_file() else []
    for f in d.glob("recording-*.rrd"):
        n = f.stem.rpartition("-")[2]
        if n.isdigit() and int(n) >= 2:
            found.append((int(n), f))
    return [f for _, f in sorted(found)]


def next_recording_path(run_dir: str | Path) -> Path:
    """Where a new session of a run directory records: ``recording.rrd`` for the first, else
    ``recording-<k>.rrd`` after the last one (a resumed run keeps its earlier recordings)."""
    d = Path(run_dir)
    have = recording_sessions(d)
    if not have:
        return d / "recording.rrd"
    last = have[-1].stem.rpartition("-")[2]
    return d / f"recording-{int(last) + 1 if last.isdigit() else 2}.rrd"
