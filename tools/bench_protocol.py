"""Benchmarks of the protocol nodes over real Zenoh sessions, and of gossip.

Three measurements (``python tools/bench_protocol.py --help``):

- ``latency``: query -> answer round trip through the nodes (a `RobotHost` with one robot in
  this process, which also hosts the router; a `TeacherPool` with one teacher that answers ``a``
  at once in a second process), p50/p99, and in the same run the raw Zenoh put/subscribe
  ping-pong between the same two processes (the second process echoes ``bench/ping`` to
  ``bench/pong`` from its callback), in alternating blocks of 50 after a warm-up of 50 each, so
  that both see the same machine load. The round trip is measured from the query's ``sent_at``
  (taken before the query is built) to the moment the robot loop has committed the answer to
  SQLite and counted it (`StepReport.counted_at`); ``nodes_round_trip_to_step_end`` is the same
  to the end of that loop iteration (which also sends the next query and writes the metrics
  row), the definition used before. A second raw baseline, ``raw_recv_ping_pong``, skips the
  bus's Python callbacks: Zenoh channel handlers with a ``recv()`` loop on both sides (the
  fastest ping-pong the Python binding gives; ``ratio_p50_recv`` is the nodes against it); its
  blocks alternate with the other two. The teachers answer in their bus callback
  (`TeacherPool` ``answer_in_callback``, for teachers that answer at once); ``--queued-teachers``
  measures the default instead, where the callback queues the query for the pool's loop.
- ``throughput``: 100 robots in this process, 20 teachers in a second one, for a fixed time:
  answers per second, and the accounting ``sent = answered + reassigned + open at the end``
  (nothing lost). The robots use a trivial query source (`FixedPairBrain`: one pre-built pair of
  one-robot, 2-row demonstrations, ``--max-open`` queries open per robot), not a learner. By
  default the robots use the batch extension (`RobotHost(batch_queries=True)`: a robot's queries
  of one loop iteration go to one teacher as one `QueryBatch`, answered as one `AnswerBatch`);
  ``--no-batch`` sends one v1 message per query. Both processes call `gc.freeze` once their
  nodes are up (`RobotHost` ``freeze_gc``), so that the garbage collector's full collections
  do not revisit every module's objects; ``--no-freeze-gc`` leaves the collector as it is.
- ``gossip``: an 8-robot APRIL swarm with simulated teachers on the in-memory bus, with and
  without gossip: queries per robot until its best policy meets the scenario's goal.

Results are printed as one JSON object per measurement.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from protocol.bus import Bus, InMemoryBus, InMemoryHub, drain
from protocol.config import session_config
from protocol.demonstration import Demonstration
from protocol.messages import DemonstrationMsg
from swarm.cli_args import (
    MergeKeyValues,
    blur_cells,
    check_descriptor_args,
    id_list,
    nonnegative_int,
    positive_float,
    positive_int,
)
from swarm.learners.problem import DESCRIPTORS
from swarm.nodes.robot import FixedPairBrain, RobotHost, RobotNode
from swarm.nodes.run import RunConfig, build_robots, build_teachers, free_endpoint
from swarm.nodes.store import ArchiveStore
from teachers.base import Teacher, Verdict
from teachers.node import TeacherPool

__all__ = ["bench_gossip", "bench_latency", "bench_throughput", "main"]

SWARM = "bench"
DEMO_A = DemonstrationMsg(
    policy="a", descriptor=[0.5, 0.5], dt=0.1, tracks=[[[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]]]
)
DEMO_B = DemonstrationMsg(
    policy="b", descriptor=[1.0, 0.0], dt=0.1, tracks=[[[0.0, 0.0, 0.0], [0.0, 0.01, 0.0]]]
)


class AlwaysA(Teacher):
    """Answers ``a`` at once (the benchmark measures the plumbing, not judging)."""

    def __init__(self, teacher_id: str) -> None:
        self.teacher_id = teacher_id

    def judge(self, a: Demonstration, b: Demonstration) -> Verdict:
        return "a"


def _zenoh(config: dict[str, Any]) -> Bus:
    from protocol.zenoh_bus import ZenohBus

    return ZenohBus(config)


def teacher_process(
    endpoint: str, n_teachers: int, freeze_gc: bool = False, answer_in_callback: bool = False
) -> None:
    """The second process: teachers answering at once, and the raw ping echo.

    ``freeze_gc``: `gc.freeze` once the teachers are up (as `RobotHost` ``freeze_gc``).
    ``answer_in_callback``: the teachers answer in their bus callback (`TeacherPool`).
    """
    sys.setswitchinterval(0.0005)
    bus = _zenoh(session_config(connect=[endpoint]))
    teachers: list[Teacher] = [AlwaysA(f"t{i}") for i in range(n_teachers)]
    pool = TeacherPool(bus, SWARM, teachers, answer_in_callback=answer_in_callback).start()
    bus.subscribe("bench/ping", lambda k, p: bus.publish("bench/pong", p))
    # the recv-loop echo: a channel subscriber drained by a plain thread, no bus callback
    import zenoh

    session = bus.session  # type: ignore[attr-defined]
    rsub = session.declare_subscriber("bench/rping", zenoh.handlers.FifoChannel(256))

    def recv_echo() -> None:
        while True:
            sample = rsub.recv()
            payload = sample.payload.to_bytes()
            if payload == b"quit":
                return
            session.put("bench/rpong", payload)

    echo = threading.Thread(target=recv_echo, daemon=True)
    echo.start()
    if freeze_gc:
        gc.freeze()
    print("ready", flush=True)
    stop = threading.Event()

    def stop_at_eof() -> None:
        sys.stdin.read()  # the parent closes our stdin to stop us
        stop.set()

    threading.Thread(target=stop_at_eof, daemon=True).start()
    try:
        pool.run(stop)
    finally:
        session.put("bench/rping", b"quit")
        echo.join(5.0)
        rsub.undeclare()
        pool.stop()
        bus.close()


def _spawn(
    endpoint: str, n_teachers: int, freeze_gc: bool = False, answer_in_callback: bool = False
) -> subprocess.Popen:
    flags = [str(int(freeze_gc)), str(int(answer_in_callback))]
    p = subprocess.Popen(
        [sys.executable, __file__, "_teachers", endpoint, str(n_teachers), *flags],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    line = p.stdout.readline()  # type: ignore[union-attr]
    if line.strip() != "ready":
        p.kill()
        raise RuntimeError(f"teacher process failed to start: {line!r}")
    return p


def _stop(p: subprocess.Popen) -> None:
    try:
        p.stdin.close()  # type: ignore[union-attr]
        p.wait(timeout=10)
    except (subprocess.TimeoutExpired, OSError):
        p.kill()
        p.wait()


def _percentiles(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples) * 1e6
    return {
        "p50_us": float(np.percentile(a, 50)),
        "p99_us": float(np.percentile(a, 99)),
        "n": int(a.size),
    }


def _host(
    bus: Bus,
    n_robots: int,
    max_open: int,
    store: ArchiveStore,
    batch: bool = False,
    freeze_gc: bool = False,
) -> RobotHost:
    nodes = [
        RobotNode(
            f"r{i}",
            FixedPairBrain("arena", DEMO_A, DEMO_B, max_open=max_open),
            swarm_id=SWARM,
            max_queries=10**9,
            deadline_s=30.0,
        )
        for i in range(n_robots)
    ]
    for n in nodes:
        n.incarnation = store.begin_incarnation(n.robot_id)
    return RobotHost(
        bus,
        SWARM,
        nodes,
        store,
        gossip=False,
        status_period_s=1.0,
        batch_queries=batch,
        freeze_gc=freeze_gc,
    ).start()


def _absorb_alive(host: RobotHost) -> None:
    for what, _, key, payload, _ in drain(host.inbox, 0.02):
        if what == "alive":
            host._on_alive(key, payload)


_LATENCY_BLOCK = 50
"""Round trips per block; ping-pong and node blocks alternate."""


def bench_latency(n: int = 500, answer_in_callback: bool = True) -> dict[str, Any]:
    """Round trips through the nodes and raw ping-pong, between two processes (module doc).

    ``answer_in_callback``: the teacher answers in its bus callback (False: it queues the query
    for its pool's loop, the default of `TeacherPool`).
    """
    sys.setswitchinterval(0.0005)
    endpoint = free_endpoint()
    router = _zenoh(session_config(mode="router", listen=[endpoint]))
    proc = _spawn(endpoint, 1, answer_in_callback=answer_in_callback)
    tmp = tempfile.TemporaryDirectory()
    store = ArchiveStore(Path(tmp.name) / "archive.sqlite")
    host: RobotHost | None = None
    rpong = None
    try:
        got = threading.Event()
        router.subscribe("bench/pong", lambda k, p: got.set())
        import zenoh

        rpong = router.session.declare_subscriber(  # type: ignore[attr-defined]
            "bench/rpong", zenoh.handlers.FifoChannel(256)
        )
        payload = b"x" * 64
        raw: list[float] = []
        raw_recv: list[float] = []
        rtt: list[float] = []
        rtt_step: list[float] = []

        def ping_pong(k: int) -> None:
            for _ in range(k):
                got.clear()
                t0 = time.perf_counter()
                router.publish("bench/ping", payload)
                if not got.wait(5.0):
                    raise RuntimeError("no pong")
                raw.append(time.perf_counter() - t0)

        def recv_ping_pong(k: int) -> None:
            session = router.session  # type: ignore[attr-defined]
            for _ in range(k):
                t0 = time.perf_counter()
                session.put("bench/rping", payload)
                rpong.recv()
                raw_recv.append(time.perf_counter() - t0)

        # through the nodes: one robot, one query open at a time
        host = _host(router, 1, 1, store)
        node = host.robots[0]

        def round_trips(k: int) -> None:
            # the first answer of a block waited through the ping-pong block before: dropped
            goal, first = len(rtt) + k, True
            while len(rtt) < goal:
                sent = {q: oq.sent_at for q, oq in node.open.items()}
                report = host.step(0.5)
                done = time.time()
                for ev in report.accepted:
                    if first:
                        first = False
                        continue
                    rtt.append(report.counted_at - sent[ev.query_id])
                    rtt_step.append(done - sent[ev.query_id])

        while not host.live:
            _absorb_alive(host)
        ping_pong(50)  # warm-up of every path, not counted
        recv_ping_pong(50)
        round_trips(50)
        del raw[:], raw_recv[:], rtt[:], rtt_step[:]
        # alternating blocks, so that every path sees the same machine load
        while len(raw) < n:
            k = min(_LATENCY_BLOCK, n - len(raw))
            ping_pong(k)
            recv_ping_pong(k)
            round_trips(k)
        nodes = _percentiles(rtt)
        rawp = _percentiles(raw)
        recvp = _percentiles(raw_recv)
        return {
            "measurement": "latency",
            "teacher_answers_in_callback": answer_in_callback,
            "nodes_round_trip": nodes,
            "nodes_round_trip_to_step_end": _percentiles(rtt_step),
            "raw_ping_pong": rawp,
            "raw_recv_ping_pong": recvp,
            "ratio_p50": nodes["p50_us"] / rawp["p50_us"],
            "ratio_p50_recv": nodes["p50_us"] / recvp["p50_us"],
        }
    finally:
        if host is not None:
            host.stop()
        _stop(proc)
        if rpong is not None:
            rpong.undeclare()
        router.close()
        store.close()
        tmp.cleanup()


def bench_throughput(
    robots: int = 100,
    teachers: int = 20,
    seconds: float = 5.0,
    max_open: int = 4,
    batch: bool = True,
    freeze_gc: bool = True,
) -> dict[str, Any]:
    """Answers per second, robots in this process and teachers in another (module doc).

    ``batch``: the robots send a step's queries to one teacher as one `QueryBatch` (the batch
    extension; the teachers answer in `AnswerBatch` es); False: one v1 message per query.
    ``freeze_gc``: both processes `gc.freeze` once started (`RobotHost` ``freeze_gc``).
    """
    sys.setswitchinterval(0.0005)
    endpoint = free_endpoint()
    router = _zenoh(session_config(mode="router", listen=[endpoint]))
    proc = _spawn(endpoint, teachers, freeze_gc)
    tmp = tempfile.TemporaryDirectory()
    store = ArchiveStore(Path(tmp.name) / "archive.sqlite")
    host = None
    try:
        host = _host(router, robots, max_open, store, batch, freeze_gc)
        end = time.monotonic() + 10
        while len(host.live) < teachers and time.monotonic() < end:
            _absorb_alive(host)
        time.sleep(0.5)  # let the teachers' subscriptions settle
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            host.step(0.01)
        elapsed = time.monotonic() - t0
        answered = sum(n.n_answers for n in host.robots)
        sent = sum(n.n_sent for n in host.robots)
        reassigned = sum(n.n_reassigned for n in host.robots)
        still_open = sum(len(n.open) for n in host.robots)
        stored = sum(store.counts(n.robot_id)["answer"] for n in host.robots)
        return {
            "measurement": "throughput",
            "robots": robots,
            "teachers": teachers,
            "max_open_per_robot": max_open,
            "batch": batch,
            "freeze_gc": freeze_gc,
            "seconds": elapsed,
            "answers_per_s": answered / elapsed,
            "sent": sent,
            "answered": answered,
            "stored": stored,
            "reassigned": reassigned,
            "open_at_end": still_open,
            "lost": sent - answered - reassigned - still_open,
            "rejected": sum(sum(n.rejections.values()) for n in host.robots),
        }
    finally:
        if host is not None:
            host.stop()
        _stop(proc)
        router.close()
        store.close()
        tmp.cleanup()


def bench_gossip(
    scenario: str = "arena",
    robots: int = 8,
    queries: int = 30,
    seeds: tuple[int, ...] = (0, 1),
    teachers: tuple[str, ...] = ("expert", "expert", "competent"),
    horizon: int = 150,
    goal_zones: int = 2,
    popsize: int = 6,
    generations: int = 2,
    *,
    scenario_overrides: dict[str, Any] | None = None,
    descriptor: str = "sensorimotor",
    occupancy_smooth: float = 0.0,
    learner_params: dict[str, Any] | None = None,
    arms: tuple[bool, ...] = (False, True),
    learner: str = "april",
) -> dict[str, Any]:
    """Queries per robot to reach the goal, with and without gossip (in-memory bus).

    ``scenario_overrides`` replaces ``{"horizon": horizon, "goal_zones": goal_zones}`` (the
    arena's) when given; ``learner_params`` are added to ``popsize`` and ``generations``;
    ``descriptor`` and ``occupancy_smooth`` are the robots' (`RunConfig`); ``arms`` chooses the
    arms (False: without gossip, True: with), e.g. one per process; ``learner`` names the robots'
    learner (``ibps``: gossip is evidence about the teachers too, so the arms also report how
    the robots' answers spread over the teachers, ``answers_per_teacher``, also per seed; robots
    of one seed share their gossip, so the seed is the independent unit). ``gossip_taken``
    counts the neighbours' constraints the robots took in.

    A robot that never reaches the goal within ``queries`` counts as ``queries + 1`` (a censored
    value: the mean is then a lower bound; the median is exact while fewer than half are
    censored), and is reported separately. ``queries_to_goal`` lists every robot's value, seed by
    seed and robot by robot in the same order in both arms (paired comparisons).
    """
    out: dict[str, Any] = {
        "measurement": "gossip",
        "scenario": scenario,
        "robots": robots,
        "queries": queries,
        "seeds": list(seeds),
        "teachers": list(teachers),
    }
    if scenario_overrides is None:  # the arena's two fields, recorded at the top level
        overrides = {"horizon": horizon, "goal_zones": goal_zones}
        out.update(overrides)
    else:
        overrides = dict(scenario_overrides)
        out["scenario_overrides"] = overrides
    params = {"popsize": popsize, "generations": generations, **(learner_params or {})}
    out.update(descriptor=descriptor, occupancy_smooth=occupancy_smooth, learner_params=params)
    out["learner"] = learner
    for gossip in arms:
        reached, censored, taken = [], 0, 0
        per_seed: list[dict[str, int]] = []
        wrong: Counter[str] = Counter()
        final_competence: dict[str, list[float]] = {}
        for seed in seeds:
            config = RunConfig(
                scenario=scenario,
                robots=robots,
                teachers=list(teachers),
                queries=queries,
                seed=seed,
                gossip=gossip,
                learner=learner,
                learner_params=params,
                scenario_overrides=overrides,
                swarm_id="g",
                descriptor=descriptor,
                occupancy_smooth=occupancy_smooth,
            )
            with tempfile.TemporaryDirectory() as tmp:
                store = ArchiveStore(Path(tmp) / "archive.sqlite")
                bus = InMemoryBus(InMemoryHub())
                nodes = build_robots(config, store)
                host = RobotHost(bus, "g", nodes, store, gossip=gossip)
                pool = TeacherPool(bus, "g", build_teachers(config), scenario=scenario).start()
                host.start()
                while not host.done:
                    host.step(0)
                    pool.poll(0)
                rows = store.metrics()
                taken += sum(n.n_gossip for n in nodes)
                pool.stop()
                host.stop()
                bus.close()
                store.close()
            first: dict[str, int] = {}
            seed_teachers = Counter(row["teacher"] for row in rows)
            for row in rows:
                if row["goal_met"] == 1 and row["robot"] not in first:
                    first[row["robot"]] = int(row["query"])
            per_seed.append(dict(sorted(seed_teachers.items())))
            wrong += _teacher_errors(rows)
            for t, values in _final_competence(rows).items():
                final_competence.setdefault(t, []).extend(values)
            for rid in config.ids:
                if rid in first:
                    reached.append(first[rid])
                else:
                    censored += 1
                    reached.append(queries + 1)
        a = np.asarray(reached, dtype=float)
        answered = sum(map(Counter, per_seed), Counter())
        out["with_gossip" if gossip else "without_gossip"] = {
            "queries_to_goal": [int(v) for v in a],
            "median_queries_to_goal": float(np.median(a)),
            "mean_queries_to_goal": float(a.mean()),
            "standard_error": float(a.std(ddof=1) / np.sqrt(a.size)) if a.size > 1 else 0.0,
            "robots_never_reaching_goal": censored,
            "robot_runs": int(a.size),
            "answers_per_teacher": {t: answered[t] for t in sorted(answered)},
            "answers_per_teacher_per_seed": per_seed,
            "gossip_taken": taken,
            "wrong_answers_per_teacher": {t: wrong[t] for t in sorted(answered)},
            "teacher_error_rate": {t: wrong[t] / answered[t] for t in sorted(answered)},
        }
        if final_competence:
            arm = out["with_gossip" if gossip else "without_gossip"]
            arm["final_competence"] = {t: sorted(v) for t, v in sorted(final_competence.items())}
    return out


def _teacher_errors(rows: list[dict[str, Any]]) -> Counter[str]:
    """Wrong answers per teacher, from one run's metrics rows.

    A row's ``teacher_error_rate`` is its robot's running rate for that teacher (wrong strict
    verdicts over answers judged, ties and skips never wrong); every answer in the bench carries
    its demonstrations, so the last row of a (robot, teacher) times that pair's row count is the
    number of wrong answers.
    """
    last: dict[tuple[str, str], tuple[int, float]] = {}
    count: Counter[tuple[str, str]] = Counter()
    for row in rows:
        key = (row["robot"], row["teacher"])
        count[key] += 1
        if key not in last or row["query"] > last[key][0]:
            last[key] = (int(row["query"]), float(row["teacher_error_rate"]))
    out: Counter[str] = Counter()
    for key, (_, rate) in last.items():
        if math.isnan(rate):  # a robot without the hidden utility judges nothing
            raise ValueError(f"robot {key[0]!r} measured no error rate for {key[1]!r}")
        out[key[1]] += round(rate * count[key])
    return out


def _final_competence(rows: list[dict[str, Any]]) -> dict[str, list[float]]:
    """Each robot's last competence estimate of each teacher (learners that estimate one)."""
    last: dict[str, dict[str, Any]] = {}
    for row in rows:
        if row["robot"] not in last or row["query"] > last[row["robot"]]["query"]:
            last[row["robot"]] = row
    out: dict[str, list[float]] = {}
    for row in last.values():
        for k, v in row.items():
            if k.startswith("competence:"):
                out.setdefault(k.removeprefix("competence:"), []).append(float(v))
    return out


MEASUREMENTS = ("latency", "throughput", "gossip")


def _seconds(text: str) -> float:
    """A finite positive duration (``inf`` or ``nan`` would never end the run)."""
    v = positive_float(text)
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite positive number, got {v}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The command line (counts and the duration checked at parse time)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "what",
        nargs="*",
        default=["latency", "throughput"],
        help="latency, throughput and/or gossip",
    )
    p.add_argument("--n", type=positive_int, default=500, help="round trips for latency")
    p.add_argument("--seconds", type=_seconds, default=5.0, help="throughput duration [s]")
    p.add_argument("--robots", type=positive_int, default=100, help="throughput robots")
    p.add_argument("--teachers", type=positive_int, default=20, help="throughput teachers")
    p.add_argument("--max-open", type=positive_int, default=4, help="open queries per robot")
    p.add_argument(
        "--no-batch",
        action="store_true",
        help="throughput: one v1 message per query (no QueryBatch/AnswerBatch)",
    )
    p.add_argument(
        "--no-freeze-gc",
        action="store_true",
        help="throughput: leave the garbage collector as it is (no gc.freeze after start)",
    )
    p.add_argument(
        "--queued-teachers",
        action="store_true",
        help="latency: the teacher queues each query for its pool's loop (TeacherPool's "
        "default) instead of answering in the bus callback",
    )
    g = p.add_argument_group("gossip (bench_gossip; defaults: its arena run)")
    g.add_argument("--gossip-queries", type=positive_int, default=30, help="queries per robot")
    g.add_argument("--gossip-seeds", type=positive_int, default=2, help="number of seeds")
    g.add_argument("--gossip-first-seed", type=nonnegative_int, default=0, help="first seed")
    g.add_argument("--gossip-scenario", default="arena", help="scenario")
    g.add_argument("--gossip-robots", type=positive_int, default=8, help="robots per swarm")
    g.add_argument(
        "--gossip-teachers",
        type=id_list,
        default=["expert", "expert", "competent"],
        help="teacher specs, comma-separated",
    )
    g.add_argument("--gossip-learner", default="april", help="the robots' learner")
    g.add_argument(
        "--gossip-learner-params",
        action=MergeKeyValues,
        default={},
        help="k=v,... added to popsize=6,generations=2, e.g. sigma0=0.3,teacher_selection=greedy",
    )
    g.add_argument(
        "--gossip-set",
        action=MergeKeyValues,
        default=None,
        help="scenario overrides k=v,... (default: the arena's horizon=150,goal_zones=2)",
    )
    g.add_argument(
        "--gossip-descriptor", choices=DESCRIPTORS, default="sensorimotor", help="descriptor"
    )
    g.add_argument(
        "--gossip-occupancy-smooth", type=blur_cells, default=0.0, help="occupancy blur [cells]"
    )
    g.add_argument(
        "--gossip-arms",
        choices=("both", "with", "without"),
        default="both",
        help="run with gossip, without it, or both",
    )
    return p


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Parse ``argv`` (default ``sys.argv[1:]``); bad arguments exit with status 2."""
    p = build_parser()
    args = p.parse_args(argv)
    unknown = [w for w in args.what if w not in MEASUREMENTS]
    if unknown:
        p.error(f"unknown measurement {unknown}; expected some of {', '.join(MEASUREMENTS)}")
    try:
        check_descriptor_args(
            args.gossip_descriptor,
            args.gossip_occupancy_smooth,
            flags=("--gossip-descriptor", "--gossip-occupancy-smooth"),
        )
    except ValueError as exc:
        p.error(str(exc))
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    for what in args.what:
        if what == "latency":
            res = bench_latency(args.n, not args.queued_teachers)
        elif what == "throughput":
            res = bench_throughput(
                args.robots,
                args.teachers,
                args.seconds,
                args.max_open,
                not args.no_batch,
                not args.no_freeze_gc,
            )
        elif what == "gossip":
            first = args.gossip_first_seed
            res = bench_gossip(
                scenario=args.gossip_scenario,
                robots=args.gossip_robots,
                queries=args.gossip_queries,
                seeds=tuple(range(first, first + args.gossip_seeds)),
                teachers=tuple(args.gossip_teachers),
                scenario_overrides=args.gossip_set,
                descriptor=args.gossip_descriptor,
                occupancy_smooth=args.gossip_occupancy_smooth,
                learner_params=args.gossip_learner_params,
                arms={"both": (False, True), "with": (True,), "without": (False,)}[
                    args.gossip_arms
                ],
                learner=args.gossip_learner,
            )
        else:
            raise SystemExit(f"unknown measurement {what!r}; expected latency, throughput, gossip")
        print(json.dumps(res), flush=True)
    return 0


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "_teachers":
        flags = [*sys.argv[4:6], "0", "0"]
        teacher_process(sys.argv[2], int(sys.argv[3]), flags[0] == "1", flags[1] == "1")
        sys.exit(0)
    sys.exit(main())
