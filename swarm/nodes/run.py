"""The composition of a swarm run: hub, robots, simulated teachers, run directory.

`run_swarm` is what ``swarm run`` does. By default it hosts, in one process:

- the hub: a Zenoh session in router mode listening on ``listen`` (default
  ``tcp/127.0.0.1:<free port>``), multicast scouting off;
- one client session shared by every node of the process (DESIGN.md: the single-process
  default opens one session);
- a `RobotHost` stepping every robot in the main loop, and a `teachers.node.TeacherPool`
  serving the simulated teachers on one thread.

Other processes join through the hub: ``swarm teach --connect <listen>`` adds a teacher (robots
see its liveliness token and start asking it), ``swarm robots --connect`` adds robots. With
``connect`` instead of ``listen`` the run uses an existing hub and hosts no router.

The run directory holds ``run.json`` (the configuration and the plugin modules loaded,
`swarm.plugins`; ``--resume DIR`` reads it back, and refuses while a recorded plugin is not
loaded),
``archive.sqlite`` (every robot's archive, a robot column; `swarm.nodes.store`) and
``metrics.csv`` (long format, one row per robot per accepted answer: ``scenario, learner,
teacher, seed, robot, query, true_utility, estimated_utility, goal_met, teacher_error_rate``,
``deployed_true_utility`` with safe deployments (``safe_deploy``), and a
``competence:<teacher>`` column per teacher); with safe deployments also
``deploy_decisions.csv`` (the gate's outcome after each answer, `write_deploy_decisions`).
With ``processes > 1`` the other processes' run directories are ``shards/<k>``. ``.lock`` is
held by the process running the directory (`RunDirLock`): a second one is refused.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import math
import os
import re
import socket
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import scenarios
from protocol.bus import Bus
from protocol.messages import is_identifier
from swarm.checks import check_count
from swarm.learners.base import check_descriptor_for
from swarm.learners.harness import LEARNERS, make_learner, make_teacher
from swarm.learners.problem import PolicySearchProblem, check_descriptor
from swarm.nodes.robot import LearnerBrain, RobotHost, RobotNode, StepReport
from swarm.nodes.store import DECISION_FIELDS, ArchiveStore, peek_answers, peek_metrics
from swarm.plots import REQUIRED_COLUMNS, write_metrics_csv
from swarm.plugins import PLUGINS_ENV, loaded_plugins, missing_plugins
from teachers.node import TeacherPool

if TYPE_CHECKING:
    from swarm.safety.deploy import SafeDeployment

__all__ = [
    "METRICS_COLUMNS",
    "RunConfig",
    "RunDirLock",
    "RunSummary",
    "build_robots",
    "build_teachers",
    "free_endpoint",
    "learner_stream",
    "load_config",
    "open_client",
    "run_swarm",
    "teacher_ids",
    "write_deploy_decisions",
    "write_metrics",
]

METRICS_COLUMNS = REQUIRED_COLUMNS
"""The fixed columns of ``metrics.csv`` (then the optional ones, `swarm.plots.OPTIONAL_COLUMNS`,
and ``competence:<teacher>`` columns, sorted)."""


@dataclass
class RunConfig:
    """What a swarm run is (written to ``run.json``).

    Attributes:
        scenario: scenario name.
        robots: number of robots (ids ``r0 .. r{robots-1}`` unless ``robot_ids`` is given).
        teachers: simulated teacher specs hosted by this run (may be empty: outside teachers).
        learner: learner name (`swarm.learners.harness.LEARNERS`).
        learner_params: its hyperparameters.
        scenario_overrides: scenario fields changed (e.g. ``{"horizon": 60}``).
        queries: answers each robot collects before it stops.
        seed: seeds the start poses (shared by all robots), learners and teachers.
        swarm_id: the key-space id.
        deadline_s: how long a teacher has to answer a query [s].
        gossip: robots share constraints.
        robot_ids: explicit robot ids (overrides ``robots``).
        descriptor: every robot's behavioral descriptor (`PolicySearchProblem.descriptor`:
            ``sensorimotor``, the seed's, ``occupancy`` or ``both``).
        occupancy_smooth: the blur of the occupancy histogram [grid cells]
            (`PolicySearchProblem.occupancy_smooth`; 0: none).
        safe_deploy: the parameters of each robot's safe deployment
            (`swarm.safety.deploy.SafeDeployment.from_params`; ``{}``: the defaults), or None
            for none: the robot also keeps a deployed controller, moved toward its best only
            through the safe-switch gate (wheel noise: the sensorimotor descriptor only;
            ``noise="parameter"``: any histogram descriptor).
    """

    scenario: str = "arena"
    robots: int = 4
    teachers: list[str] = field(default_factory=lambda: ["expert", "competent", "novice"])
    learner: str = "april"
    learner_params: dict[str, Any] = field(default_factory=dict)
    scenario_overrides: dict[str, Any] = field(default_factory=dict)
    queries: int = 20
    seed: int = 0
    swarm_id: str = "s0"
    deadline_s: float = 30.0
    gossip: bool = True
    robot_ids: list[str] | None = None
    descriptor: str = "sensorimotor"
    occupancy_smooth: float = 0.0
    safe_deploy: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        for name in ("robots", "queries"):
            check_count(name, getattr(self, name), 1)
        if self.learner not in LEARNERS:
            raise ValueError(
                f"unknown learner {self.learner!r}; expected one of {sorted(LEARNERS)}"
            )
        if not is_identifier(self.swarm_id):
            raise ValueError(f"swarm_id must match [A-Za-z0-9_-]{{1,64}}, got {self.swarm_id!r}")
        if not (
            isinstance(self.deadline_s, int | float)
            and not isinstance(self.deadline_s, bool)
            and math.isfinite(self.deadline_s)
            and self.deadline_s > 0
        ):
            raise ValueError(
                f"deadline_s must be a positive number of seconds, got {self.deadline_s!r}"
            )
        ids = self.ids
        bad = [r for r in ids if not is_identifier(r)]
        if bad or len(set(ids)) != len(ids):
            raise ValueError(f"robot ids must be unique identifiers, got {ids}")
        scenarios.get(self.scenario, **self.scenario_overrides)  # validates both
        self.descriptor, self.occupancy_smooth = check_descriptor(
            self.descriptor, self.occupancy_smooth
        )
        # its hyperparameters, and whether its model holds for the descriptor
        check_descriptor_for(make_learner(self.learner, **self.learner_params), self.descriptor)
        if self.safe_deploy is not None:
            # validates the parameters, the learner and the descriptor; the given keys are kept
            # as plain Python values (numpy numbers, tuples: run.json is JSON)
            deployment = self.deployment()
            assert deployment is not None  # safe_deploy is given
            plain = deployment.params()
            self.safe_deploy = {k: plain[k] for k in self.safe_deploy}
        for spec in self.teachers:
            make_teacher(spec, self.scenario_obj, seed=0)  # validates the spec

    def deployment(self) -> SafeDeployment | None:
        """A new, unstarted safe deployment of one robot (None without ``safe_deploy``)."""
        if self.safe_deploy is None:
            return None
        from swarm.safety.deploy import SafeDeployment, check_deployable

        if not isinstance(self.safe_deploy, dict):
            raise ValueError(
                f"safe_deploy must be a dict of parameters or None, got {self.safe_deploy!r}"
            )
        deployment = SafeDeployment.from_params(self.safe_deploy)
        check_deployable(
            make_learner(self.learner, **self.learner_params),
            deployment,
            descriptor=self.descriptor,
            horizon=self.scenario_obj.horizon,
        )
        return deployment

    @property
    def ids(self) -> list[str]:
        """The robot ids."""
        return list(self.robot_ids) if self.robot_ids else [f"r{i}" for i in range(self.robots)]

    @property
    def scenario_obj(self) -> scenarios.Scenario:
        return scenarios.get(self.scenario, **self.scenario_overrides)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def load_config(run_dir: str | Path) -> RunConfig:
    """The `RunConfig` of an existing run directory (its ``run.json``)."""
    path = Path(run_dir) / "run.json"
    if not path.is_file():
        raise ValueError(f"--resume needs a run directory with run.json, got {str(run_dir)!r}")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not the JSON a run writes: {err}") from None
    config = data.get("config", data) if isinstance(data, dict) else None
    if not isinstance(config, dict):
        raise ValueError(f"{path} must hold a JSON object with a 'config' object")
    known = set(RunConfig.__dataclass_fields__)
    # a run directory records every field; one that lacks the run's shape is not a run's
    missing = sorted(_RESUME_REQUIRED - set(config))
    if missing:
        raise ValueError(f"{path}: 'config' lacks {missing}; it was not written by a run")
    plugins = data.get("plugins", []) if isinstance(data, dict) else []
    if not isinstance(plugins, list) or not all(isinstance(p, str) for p in plugins):
        raise ValueError(f"{path}: 'plugins' must be a list of module names, got {plugins!r}")
    # a run directory is data: the modules it names are never imported from here
    absent = missing_plugins(plugins)
    if absent:
        raise ValueError(
            f"{path} was run with plugins {absent}, which are not loaded; a resume does not "
            f"import the modules a run directory names: pass --plugin {','.join(absent)} (or "
            f"set ${PLUGINS_ENV}) if you trust them"
        )
    try:
        return RunConfig(**{k: v for k, v in config.items() if k in known})
    except TypeError as err:
        raise ValueError(f"{path}: bad 'config': {err}") from None


#: fields a run directory's ``run.json`` must have for ``--resume`` (every run writes them all)
_RESUME_REQUIRED = frozenset({"scenario", "robots", "teachers", "learner", "queries", "seed"})


def teacher_ids(specs: Sequence[str]) -> list[str]:
    """Ids of the run's simulated teachers: ``t<i>-<spec>`` with the spec made a key chunk."""
    out = []
    for i, spec in enumerate(specs):
        clean = re.sub(r"[^A-Za-z0-9_-]", "_", spec)
        out.append(f"t{i}-{clean}"[:64])
    return out


def build_teachers(config: RunConfig) -> list[Any]:
    """The run's simulated teachers (`teachers.SimulatedTeacher`), each with its own seed."""
    sc = config.scenario_obj
    return [
        make_teacher(
            spec,
            sc,
            seed=int(np.random.SeedSequence([config.seed, 2, i]).generate_state(1)[0]),
            teacher_id=tid,
        )
        for i, (spec, tid) in enumerate(
            zip(config.teachers, teacher_ids(config.teachers), strict=True)
        )
    ]


_NUMBERED_ROBOT = re.compile(r"r(0|[1-9][0-9]*)")


def learner_stream(seed: int, robot_id: str) -> list[int]:
    """The entropy of robot ``robot_id``'s learner generator in a run of ``seed``.

    ``[seed, 1, k]`` for the robot ``r<k>`` (``r0``, ``r1``, ...; what ``swarm run --robots N``
    names its robots), so that ``r4`` learns alike whether one process hosts ``r0`` to ``r7``
    or ``swarm robots --first 4`` hosts it beside ``r5`` to ``r7``; for any other id, ``[seed,
    3, h]`` with ``h`` the first 64 bits of the id's SHA-1. Robots of different ids never share
    a stream (short of a SHA-1 collision), whichever processes host them.
    """
    match = _NUMBERED_ROBOT.fullmatch(robot_id)
    if match is not None:
        return [seed, 1, int(match.group(1))]
    return [seed, 3, int(hashlib.sha1(robot_id.encode()).hexdigest()[:16], 16)]


def build_robots(
    config: RunConfig, store: ArchiveStore, ids: Sequence[str] | None = None
) -> list[RobotNode]:
    """Robot nodes for ``ids`` (default all), each restored from its archive in ``store``.

    Every robot works on the same start (``seed``) with its own learner stream
    (`learner_stream`), which depends on its id, not on the other robots of the process; a
    robot with stored events replays them (``--resume``) and starts a new incarnation.
    """
    sc = config.scenario_obj
    all_ids = config.ids
    nodes: list[RobotNode] = []
    for rid in all_ids if ids is None else ids:
        problem = PolicySearchProblem(
            sc,
            seed=config.seed,
            descriptor=config.descriptor,
            occupancy_smooth=config.occupancy_smooth,
        )
        learner = make_learner(config.learner, **config.learner_params)
        learner.start(problem, np.random.default_rng(learner_stream(config.seed, rid)))
        node = RobotNode(
            rid,
            LearnerBrain(learner, sc.name),
            swarm_id=config.swarm_id,
            max_queries=config.queries,
            deadline_s=config.deadline_s,
            truth=sc,
            seed=config.seed,
            deployment=config.deployment(),
            deployment_entropy=[*learner_stream(config.seed, rid), 5],
        )
        node.restore(store.events(rid), store.deployments(rid), store.deploy_decisions(rid))
        node.incarnation = store.begin_incarnation(rid)
        nodes.append(node)
    return nodes


def free_endpoint(host: str = "127.0.0.1") -> str:
    """``tcp/<host>:<port>`` with a port the OS reports free now."""
    with socket.socket() as sock:
        sock.bind((host, 0))
        return f"tcp/{host}:{sock.getsockname()[1]}"


def open_client(
    connect: str | None,
    *,
    user: str | None = None,
    password: str | None = None,
    zenoh_config_file: str | Path | None = None,
) -> Bus:
    """A client `ZenohBus` connected to ``connect``.

    With a Zenoh config file, the file configures the session and ``connect`` (and the
    credentials), when given, are written over it (`protocol.config.merged_zenoh_config`);
    without ``connect`` the file alone says where to connect.

    Raises:
        ValueError: neither ``connect`` nor a config file, or a config Zenoh refuses.
        ConnectionError: the session cannot be opened (nobody listens, credentials refused).
    """
    from protocol.config import merged_zenoh_config, session_config, zenoh_config_from_file
    from protocol.zenoh_bus import ZenohBus

    if zenoh_config_file is not None:
        if connect is None:
            return ZenohBus(zenoh_config_from_file(zenoh_config_file))
        flags = session_config(connect=[connect], user=user, password=password)
        return ZenohBus(merged_zenoh_config(zenoh_config_file, flags))
    if connect is None:
        raise ValueError("expected an endpoint to connect to or a Zenoh config file, got neither")
    return ZenohBus(session_config(connect=[connect], user=user, password=password))


def write_metrics(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """Write ``metrics.csv``: the fixed columns, the optional ones the rows have, then the sorted
    ``competence:*`` columns (`swarm.plots.write_metrics_csv`)."""
    write_metrics_csv(rows, path)


def write_deploy_decisions(
    path: Path,
    store: ArchiveStore,
    robots: Sequence[str],
    *more: tuple[ArchiveStore, Sequence[str]],
) -> int:
    """Write ``deploy_decisions.csv``: every stored safe-deployment decision of ``robots``
    (`ArchiveStore.deploy_decisions`; then those of each ``(store, robots)`` in ``more``, e.g.
    a run's other processes), a row each: ``robot`` then `DECISION_FIELDS` (nan for a step or
    bound the gate did not compute, ``-inf`` for a bound that collapsed). Returns the number of
    rows."""
    n = 0
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["robot", *DECISION_FIELDS])
        for st, rids in ((store, robots), *more):
            for rid in rids:
                for d in st.deploy_decisions(rid):
                    out.writerow([rid, *(d[k] for k in DECISION_FIELDS)])
                    n += 1
    return n


class RunDirLock:
    """An exclusive lock on a run directory (``<dir>/.lock``, held by one process at a time),
    so that two processes never host the same robots on one archive (e.g. a run resumed while
    it still runs). POSIX ``flock``; elsewhere nothing is locked. A context manager.

    Raises (on enter):
        ValueError: another process holds the lock; the message names its pid.
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.path = Path(run_dir) / ".lock"
        self._f: Any = None

    def __enter__(self) -> RunDirLock:
        try:
            import fcntl
        except ImportError:  # not POSIX
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        f = open(self.path, "a+")  # noqa: SIM115  (closed in __exit__)
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # held: any other error (e.g. no locks on NFS) is raised as is
            f.seek(0)
            holder = f.read().strip() or "?"
            f.close()
            raise ValueError(
                f"{str(self.path.parent)!r} is in use by another process (pid {holder}): one "
                "process per run directory (wait for it, or stop it, before resuming)"
            ) from None
        except BaseException:
            f.close()
            raise
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        self._f = f
        return self

    def __exit__(self, *exc: object) -> None:
        if self._f is not None:
            self._f.close()  # releases the lock
            self._f = None


def shard_ids(ids: Sequence[str], processes: int) -> list[list[str]]:
    """``ids`` cut into ``processes`` contiguous runs as even as can be (the first ones one
    longer): ``r0 r1 | r2 r3 | r4`` for 5 robots in 3 processes."""
    k, extra = divmod(len(ids), processes)
    out, start = [], 0
    for i in range(processes):
        end = start + k + (1 if i < extra else 0)
        out.append(list(ids[start:end]))
        start = end
    return out


def check_processes(processes: object, config: RunConfig, credentials: bool = False) -> int:
    """``processes`` as a count of robot processes for ``config``'s robots (1 to one per robot;
    ``credentials``: the run authenticates, which only one process may do here)."""
    n = check_count("processes", processes, 1)
    if n > len(config.ids):
        raise ValueError(
            f"processes must be at most the run's {len(config.ids)} robots (one robot per "
            f"process at most), got {n}"
        )
    if n > 1 and credentials:
        raise ValueError(
            "processes > 1 starts the other robot processes without credentials: with a user "
            "or a Zenoh config file, start them yourself (`swarm robots`, one --user each)"
        )
    return n


def recorded_processes(run_dir: str | Path) -> int | None:
    """The robot processes an existing run directory was run with (``run.json``; 1 for a run
    from before the option; None without a ``run.json``).

    Raises:
        ValueError: a ``run.json`` that is not a run's JSON object, or whose ``processes`` is
            not a positive integer.
    """
    path = Path(run_dir) / "run.json"
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not the JSON a run writes: {err}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} must hold a JSON object, got {type(data).__name__}")
    n = data.get("processes", 1)
    return check_count(f"{path}'s processes", n, 1)


def shard_dir(out: str | Path, k: int) -> Path:
    """The run directory of the ``k``-th other robot process of a run (``k >= 1``)."""
    return Path(out) / "shards" / str(k)


class _Shard:
    """Another process hosting some of the run's robots: ``swarm robots --resume`` on its own
    run directory under ``shards/`` (its archive, metrics and ``log.txt``), connected to the
    run's hub. Its standard input is a pipe from this process (``--until-stdin-closes``): it
    stops when this process closes the pipe, or dies."""

    def __init__(self, out: Path, k: int, config: RunConfig, ids: list[str], endpoint: str):
        import subprocess
        import sys

        self.k, self.ids, self.dir = k, ids, shard_dir(out, k)
        self._seen: dict[str, int] = {}  # the last metrics row `new_metrics` gave, per robot
        self.dir.mkdir(parents=True, exist_ok=True)
        # the run's configuration, written again at a resume: the shard runs what this
        # process runs (a resume with a larger budget continues every robot to it)
        shard = {**config.to_json(), "robots": len(ids), "robot_ids": ids, "teachers": []}
        (self.dir / "run.json").write_text(
            json.dumps({"config": shard, "plugins": loaded_plugins(), "shard_of": str(out)})
        )
        plugins = [a for m in loaded_plugins() for a in ("--plugin", m)]
        cmd = [sys.executable, "-m", "swarm.cli", *plugins, "robots", "--connect", endpoint]
        self._log = open(self.dir / "log.txt", "a")  # noqa: SIM115  (closed in wait)
        try:
            self.proc = subprocess.Popen(
                [*cmd, "--resume", str(self.dir), "--until-stdin-closes"],
                stdin=subprocess.PIPE,
                stdout=self._log,
                stderr=subprocess.STDOUT,
            )
        except BaseException:
            self._log.close()
            raise

    def answers(self) -> dict[str, int]:
        """Answers per robot in the shard's archive so far (0 before it has any)."""
        return {**dict.fromkeys(self.ids, 0), **peek_answers(self.dir / "archive.sqlite")}

    def new_metrics(self) -> list[dict[str, Any]]:
        """The metrics rows the shard stored since the last call, in query order per robot."""
        out = []
        for rid in self.ids:
            rows = peek_metrics(self.dir / "archive.sqlite", rid, self._seen.get(rid, 0))
            if rows:
                self._seen[rid] = int(rows[-1]["query"])
                out.extend(rows)
        return out

    def ask_to_stop(self) -> None:
        """Close its standard input: it stores what it has and exits."""
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()

    def wait(self, deadline: float) -> int:
        """Wait until ``deadline`` (``time.monotonic``) for it to exit, then kill it; its exit
        code."""
        import subprocess

        self.ask_to_stop()
        try:
            self.proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        if not self._log.closed:
            self._log.close()
        return int(self.proc.returncode)


def _stop_shards(shards: Sequence[_Shard], grace_s: float = 15.0) -> dict[int, int]:
    """Ask every shard to stop at once, then wait for all against one deadline; exit codes."""
    for sh in shards:
        sh.ask_to_stop()
    deadline = time.monotonic() + grace_s
    return {sh.k: sh.wait(deadline) for sh in shards}


def _local(endpoint: str) -> str:
    """An endpoint another process of this machine can connect to (a wildcard listen address
    becomes loopback)."""
    proto, _, rest = endpoint.partition("/")
    host, sep, port = rest.rpartition(":")
    if host in ("0.0.0.0", "[::]", "::"):
        return f"{proto}/127.0.0.1{sep}{port}"
    return endpoint


@dataclass
class RunSummary:
    """What a run did.

    Attributes:
        out: the run directory.
        endpoint: the hub's endpoint.
        done: every robot collected its answers.
        answers: accepted answers per robot.
        answers_per_teacher: accepted answers per teacher, over all robots.
        true_utility: the hidden utility of each robot's best at the end.
        queries_to_goal: per robot, the first answer count at which its best met the goal (None:
            never).
        reassigned: queries closed unanswered and asked again, over this process's robots
            (with ``processes > 1`` the others' are in their status, `swarm status`).
        rejected: rejected messages, over this process's robots (likewise).
        seconds: wall time of the loop [s].
        gossip: constraints the robots accepted from their neighbours, over all robots.
        deployed: with safe deployments, per robot ``(hidden utility of the deployed
            controller, certified switches)``; empty without.
    """

    out: Path
    endpoint: str
    done: bool
    answers: dict[str, int]
    answers_per_teacher: dict[str, int]
    true_utility: dict[str, float]
    queries_to_goal: dict[str, int | None]
    reassigned: int
    rejected: int
    seconds: float
    gossip: int = 0
    deployed: dict[str, tuple[float, int]] = field(default_factory=dict)


def _queries_to_goal(rows: Sequence[Mapping[str, Any]]) -> dict[str, int | None]:
    out: dict[str, int | None] = {}
    for row in rows:
        rid = row["robot"]
        out.setdefault(rid, None)
        if out[rid] is None and row["goal_met"] == 1:
            out[rid] = int(row["query"])
    return out


def _summary(
    out: Path,
    endpoint: str,
    host: RobotHost,
    rows: Sequence[Mapping[str, Any]],
    switches: Mapping[str, int],
    counts: Mapping[str, Mapping[str, int]],
    queries: int,
    seconds: float,
) -> RunSummary:
    """The run's summary: this process's robots from their nodes, the other processes' from
    their archives (``counts``: stored events per kind, ``switches``: stored switches, per
    robot) and metrics rows; done when every robot has stored ``queries`` answers."""
    mine = {n.robot_id for n in host.robots}
    last: dict[str, Mapping[str, Any]] = {}
    per_teacher: dict[str, int] = {}
    for node in host.robots:
        for t, n in node.answers.items():
            per_teacher[t] = per_teacher.get(t, 0) + n
    for row in rows:
        rid = str(row["robot"])
        if rid in mine:
            continue
        last[rid] = row  # rows are in query order per robot
        per_teacher[str(row["teacher"])] = per_teacher.get(str(row["teacher"]), 0) + 1
    answers = {n.robot_id: n.n_answers for n in host.robots}
    answers.update({rid: int(c.get("answer", 0)) for rid, c in counts.items()})
    true_utility = {
        n.robot_id: float(n.truth.utility(n.brain.best.demo))
        for n in host.robots
        if n.brain.best is not None and n.truth is not None
    }
    true_utility.update({rid: float(row["true_utility"]) for rid, row in last.items()})
    deployed = {
        n.robot_id: (n.deployed_truth()[0], n.deployment.n_switches_)
        for n in host.robots
        if n.deployment is not None and n.deployment.started
    }
    deployed.update(
        {
            rid: (float(row["deployed_true_utility"]), switches.get(rid, 0))
            for rid, row in last.items()
            if "deployed_true_utility" in row
        }
    )
    return RunSummary(
        out=out,
        endpoint=endpoint,
        done=host.done and all(answers[rid] >= queries for rid in counts),
        answers=answers,
        answers_per_teacher=per_teacher,
        true_utility=true_utility,
        queries_to_goal=_queries_to_goal(rows),
        reassigned=sum(n.n_reassigned for n in host.robots),
        rejected=sum(sum(n.rejections.values()) for n in host.robots),
        seconds=seconds,
        gossip=sum(n.n_gossip for n in host.robots)
        + sum(int(c.get("gossip", 0)) for c in counts.values()),
        deployed=deployed,
    )


def _progress_line(host: RobotHost, pool: TeacherPool | None, others: Sequence[_Shard] = ()) -> str:
    utils = []
    for node in host.robots:
        best = node.brain.best
        u = (
            node.truth.utility(best.demo)
            if (best is not None and node.truth is not None)
            else math.nan
        )
        shown = "-" if math.isnan(u) else f"{u:.2f}"  # no best yet (as `swarm status`)
        utils.append(f"{node.robot_id} {node.n_answers}q u={shown}")
    per_teacher: dict[str, int] = {}
    for node in host.robots:
        for t, n in node.answers.items():
            per_teacher[t] = per_teacher.get(t, 0) + n
    teachers = ", ".join(f"{t}: {n}" for t, n in sorted(per_teacher.items()))
    line = f"robots [{'; '.join(utils)}] | answers per teacher {{{teachers}}}"
    for sh in others:  # the other processes' robots: their answers so far, from their archives
        got = sh.answers()
        line += f" | process {sh.k} [{'; '.join(f'{r} {got.get(r, 0)}q' for r in sh.ids)}]"
    return line


def run_swarm(
    config: RunConfig,
    out: str | Path,
    *,
    listen: str | None = None,
    connect: str | None = None,
    user: str | None = None,
    password: str | None = None,
    zenoh_config_file: str | Path | None = None,
    progress: Callable[[str], Any] | None = print,
    progress_period_s: float = 1.0,
    timeout_s: float | None = None,
    stop: threading.Event | None = None,
    on_step: Callable[[RobotHost, StepReport], Any] | None = None,
    processes: int = 1,
    lock: bool = True,
) -> RunSummary:
    """Run a swarm over Zenoh until every robot has ``config.queries`` answers (module doc).

    Args:
        config: the run.
        out: the run directory (created; an existing one is resumed from its archive).
        listen: the hub's endpoint when this process hosts it (default a free loopback port).
        connect: join an existing hub instead of hosting one.
        user: credentials of this process's client session.
        password: its password.
        zenoh_config_file: a Zenoh config file for the client session; the endpoint (the hub
            this process hosts, or ``connect``) and the credentials are written over it.
        progress: receives a progress line about every ``progress_period_s`` [s] (None: quiet).
        progress_period_s: period of the progress lines [s].
        timeout_s: give up after this long [s] (None: never).
        stop: stop early when set (e.g. by a signal handler).
        on_step: called after every loop step with the host and the step's report (e.g. the
            Rerun observer of `swarm.nodes.observe`); it runs on the loop's thread.
        processes: robot processes (1 to one per robot): this one hosts the first of
            `shard_ids`' runs of robots, and each other run is a ``swarm robots`` process on
            ``out/shards/<k>`` (its own archive and ``log.txt``), connected to the hub;
            ``metrics.csv`` and the summary cover every robot, ``on_step``'s reports carry
            the other processes' metrics rows too (read from their archives about every 0.5
            s: the Rerun observer's learning curves cover every robot, its arena view this
            process's); the progress line's utilities are this process's robots'. Not with
            credentials (each process would need a user of its own).
        lock: hold the run directory's `RunDirLock` for the run (False: the caller holds it,
            e.g. `swarm run`, which takes it before it opens the recording there).

    Returns:
        The summary; ``metrics.csv`` and ``run.json`` are written in ``out`` even when the run
        stops early.
    """

    if listen is not None and connect is not None:
        raise ValueError("give either listen (host the hub) or connect (join a hub), not both")
    processes = check_processes(
        processes, config, credentials=user is not None or zenoh_config_file is not None
    )
    shards = shard_ids(config.ids, processes)
    out = Path(out)
    with RunDirLock(out) if lock else contextlib.nullcontext():
        return _run_swarm_locked(
            config,
            out,
            processes,
            shards,
            listen=listen,
            connect=connect,
            user=user,
            password=password,
            zenoh_config_file=zenoh_config_file,
            progress=progress,
            progress_period_s=progress_period_s,
            timeout_s=timeout_s,
            stop=stop,
            on_step=on_step,
        )


def _run_swarm_locked(
    config: RunConfig,
    out: Path,
    processes: int,
    shards: list[list[str]],
    *,
    listen: str | None,
    connect: str | None,
    user: str | None,
    password: str | None,
    zenoh_config_file: str | Path | None,
    progress: Callable[[str], Any] | None,
    progress_period_s: float,
    timeout_s: float | None,
    stop: threading.Event | None,
    on_step: Callable[[RobotHost, StepReport], Any] | None,
) -> RunSummary:
    """`run_swarm` holding the run directory's lock."""
    from protocol.config import session_config
    from protocol.zenoh_bus import ZenohBus

    recorded = recorded_processes(out)  # a resume: the robots are where its processes left them
    if recorded is not None and recorded != processes:
        raise ValueError(
            f"{str(out)!r} was run with processes={recorded}; its robots' archives are where "
            f"those processes left them: resume it with processes={recorded}, got {processes}"
        )
    out.mkdir(parents=True, exist_ok=True)
    (out / "run.json").write_text(
        json.dumps(
            {
                "config": config.to_json(),
                "listen": listen,
                "connect": connect,
                "plugins": loaded_plugins(),
                "processes": processes,
            },
            indent=2,
        )
    )
    others: list[_Shard] = []
    router: Bus | None = None
    client: Bus | None = None
    pool: TeacherPool | None = None
    host: RobotHost | None = None
    store = ArchiveStore(out / "archive.sqlite")
    t0 = time.monotonic()
    try:
        if connect is None:
            endpoint = listen or free_endpoint()
            router = ZenohBus(session_config(mode="router", listen=[endpoint]))
        else:
            endpoint = connect
        client = open_client(
            endpoint, user=user, password=password, zenoh_config_file=zenoh_config_file
        )
        # the other processes first: they take a while to start, and the hub is up
        for k, ids in enumerate(shards[1:], 1):
            others.append(_Shard(out, k, config, ids, _local(endpoint)))
        robots = build_robots(config, store, shards[0])
        host = RobotHost(client, config.swarm_id, robots, store, gossip=config.gossip).start()
        if config.teachers:
            pool = TeacherPool(
                client, config.swarm_id, build_teachers(config), scenario=config.scenario
            ).start_thread()
        if progress is not None:
            progress(f"swarm {config.swarm_id}: hub {endpoint}, run directory {out}")
            progress(
                f"each robot's status, from another terminal: swarm status --connect {endpoint} "
                f"--swarm-id {config.swarm_id}"
            )
            for sh in others:
                progress(f"robots {','.join(sh.ids)} in process {sh.proc.pid} ({sh.dir})")
            if not config.teachers:
                progress(
                    "no simulated teachers: the robots wait for outside teachers, e.g. "
                    f"`swarm teach --connect {endpoint} --id alice --swarm-id {config.swarm_id}`"
                )
        last = time.monotonic()
        end = math.inf if timeout_s is None else t0 + timeout_s
        failed: dict[int, int] = {}

        def running() -> bool:
            for sh in others:
                rc = sh.proc.poll()
                if rc not in (None, 0) and sh.k not in failed:
                    failed[sh.k] = rc
                    if progress is not None:
                        progress(
                            f"robot process {sh.k} exited with code {rc}: see {sh.dir}/log.txt"
                        )
            return not host.done or any(sh.proc.poll() is None for sh in others)

        polled = time.monotonic()
        while running() and time.monotonic() < end and not (stop is not None and stop.is_set()):
            report = host.step(0.02)
            if others and on_step is not None and time.monotonic() - polled >= 0.5:
                polled = time.monotonic()  # the other processes' new rows, for the observer
                for sh in others:
                    report.metrics.extend(sh.new_metrics())
            if on_step is not None:
                on_step(host, report)
            if progress is not None and time.monotonic() - last >= progress_period_s:
                last = time.monotonic()
                progress(_progress_line(host, pool, others))
        _stop_shards(others)  # each stores what it has before exiting
        if others and on_step is not None:  # their last rows, stored after the last poll
            last_rows = StepReport()
            for sh in others:
                last_rows.metrics.extend(sh.new_metrics())
            on_step(host, last_rows)
        if progress is not None:
            progress(_progress_line(host, pool, others))
        rows = store.metrics()
        shard_stores: list[ArchiveStore] = []
        try:
            for sh in others:
                shard_stores.append(ArchiveStore(sh.dir / "archive.sqlite"))
            # what the other processes stored, whatever their exit codes say
            counts = {
                rid: st.counts(rid)
                for sh, st in zip(others, shard_stores, strict=True)
                for rid in sh.ids
            }
            for st in shard_stores:
                rows += st.metrics()
            rows.sort(key=lambda r: (str(r["robot"]), int(r["query"])))
            write_metrics(out / "metrics.csv", rows)
            if config.safe_deploy is not None:
                write_deploy_decisions(
                    out / "deploy_decisions.csv",
                    store,
                    [n.robot_id for n in host.robots],
                    *((st, sh.ids) for sh, st in zip(others, shard_stores, strict=True)),
                )
            switches = {
                rid: len(st.deployments(rid))
                for sh, st in zip(others, shard_stores, strict=True)
                for rid in sh.ids
            }
        finally:
            for st in shard_stores:
                st.close()
        return _summary(
            out, endpoint, host, rows, switches, counts, config.queries, time.monotonic() - t0
        )
    finally:
        _stop_shards(others)  # at once (none left running after an error either)
        if host is not None:
            host.stop()
        if pool is not None:
            pool.stop()
        if client is not None:
            client.close()
        if router is not None:
            router.close()
        store.close()
