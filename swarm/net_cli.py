"""The networked subcommands of ``swarm``: ``run``, ``router``, ``robots``, ``teach``.

    swarm run SCENARIO --robots N --teachers expert,novice,... [--learner april] [--queries K]
              [--listen ENDPOINT | --connect ENDPOINT] [--out DIR] [--resume DIR]
        the swarm over Zenoh: by default a hub on tcp/127.0.0.1:<free port>, robots and
        simulated teachers in this process, progress lines, a run directory under runs/<id>/.
    swarm router --listen ENDPOINT [--users FILE --teacher-ids a,b --robot-ids r0,r1]
        a hub (Zenoh router); with --users, user/password authentication and generated access
        control (a teacher may put only its own answers, a robot only its own keys).
    swarm robots --connect ENDPOINT --scenario S (--robots N [--first K] | --ids r0,r1) --out DIR
        a process hosting a shard of robots (``--resume DIR`` continues from its archive).
    swarm teach --connect ENDPOINT --id NAME [--simulated LEVEL --scenario S]
        a teacher: a person at the terminal (a/b/=/s/q), or a simulated one in its own process.
    swarm status --connect ENDPOINT [--robot R] [--json]
        every robot's status (iteration, archive, answers and rejections per teacher,
        competence estimates, utilities), read from their status queryables.

Credentials: ``--user``/``--password`` or ``--zenoh-config FILE`` (``swarm router`` takes
``--users FILE`` and a ``--zenoh-config FILE`` its flags are written over, e.g. for TLS). SIGTERM and SIGINT stop a
command cleanly (sessions closed, run directory written).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm.cli_args import (
    SET_HELP,
    MergeKeyValues,
    add_descriptor_args,
    add_rerun,
    check_descriptor_args,
    check_out_dir,
    counted,
    nonnegative_int,
    positive_float,
    positive_int,
    show_defaults,
)
from swarm.cli_args import id_list as _ids
from swarm.cli_args import seconds as seconds_type
from swarm.cli_args import seed as seed_type

if TYPE_CHECKING:
    from swarm.nodes.run import RunSummary

__all__ = ["register"]


#: `swarm run` flags that parse to None when not given, so that ``--resume`` can tell which were
#: given; a new run fills them with these defaults
_RUN_DEFAULTS = {
    "scenario": "arena",
    "robots": 4,
    "teachers": "expert,competent,novice",
    "queries": 20,
    "learner": "april",
    "learner_params": {},
    "set": {},
    "seed": 0,
    "deadline": 30.0,
    "no_gossip": False,
    "descriptor": "sensorimotor",
    "occupancy_smooth": 0.0,
    "swarm_id": "s0",
    "safe_deploy": False,
    "deploy_params": None,
}

#: `swarm robots` flags that parse to None, so that ``--ids`` with either is refused
_ROBOTS_DEFAULTS = {"robots": 1, "first": 0}

#: the `_RUN_DEFAULTS` flags `swarm robots` has too, None when not given (``--resume`` names
#: those it ignores); a new shard fills them with these defaults
_SHARD_DEFAULTS = {k: v for k, v in _RUN_DEFAULTS.items() if k not in ("robots", "teachers")}


def _teacher_specs(text: str) -> list[str]:
    from teachers import split_teacher_specs

    return split_teacher_specs(text) if text.strip() else []


#: how a `_RUN_DEFAULTS` flag is recorded in `RunConfig` (attribute, flag value -> recorded value)
_RUN_FIELDS: dict[str, tuple[str, Callable[[Any], Any]]] = {
    "teachers": ("teachers", _teacher_specs),
    "learner_params": ("learner_params", dict),
    "set": ("scenario_overrides", dict),
    "deadline": ("deadline_s", float),
    "no_gossip": ("gossip", lambda v: not v),
    "safe_deploy": ("safe_deploy", lambda v: {} if v else None),
    "deploy_params": ("safe_deploy", dict),
}


def _add_credentials(p: argparse.ArgumentParser) -> None:
    p.add_argument("--user", default=None, help="user name for the hub's authentication")
    p.add_argument("--password", default=None, help="password for the hub's authentication")
    p.add_argument(
        "--zenoh-config", type=Path, default=None, help="a Zenoh config file for the session"
    )
    p.add_argument("--swarm-id", default="s0", help="the swarm's key-space id")


def _add_learning(p: argparse.ArgumentParser) -> None:
    p.add_argument("--learner", default="april", help="learner name")
    p.add_argument(
        "--learner-params",
        action=MergeKeyValues,
        default={},
        help="k=v,... hyperparameters (repeatable)",
    )
    p.add_argument("--set", action=MergeKeyValues, default={}, help=SET_HELP)
    p.add_argument("--queries", type=positive_int, default=20, help="answers per robot")
    p.add_argument(
        "--seed",
        type=seed_type,
        default=0,
        help="seed of starts, learners and (swarm run) simulated teachers",
    )
    p.add_argument("--deadline", type=positive_float, default=30.0, help="answer deadline [s]")
    p.add_argument("--no-gossip", action="store_true", help="robots do not share constraints")
    add_descriptor_args(p, "the robots'")
    p.add_argument(
        "--safe-deploy",
        action="store_true",
        default=None,
        help="each robot also keeps a deployed controller, moved toward its best only through "
        "the safe-switch gate (wheel noise: sensorimotor descriptor; noise=parameter: any "
        "histogram descriptor; docs/safety_robots.md)",
    )
    p.add_argument(
        "--deploy-params",
        action=MergeKeyValues,
        default=None,
        help="k=v,... of the safe deployment (see `swarm learn --help`; repeatable)",
    )


def register(subparsers: Any) -> None:
    """Add ``run``, ``router``, ``robots`` and ``teach`` to the ``swarm`` subcommands."""
    r = subparsers.add_parser(
        "run",
        help="the swarm over Zenoh: robots and teachers",
        description="The swarm over Zenoh: robots and teachers.",
    )
    r.add_argument("scenario", nargs="?", default="arena", help="scenario name")
    r.add_argument("--robots", type=positive_int, default=4, help="number of robots")
    r.add_argument(
        "--teachers",
        default="expert,competent,novice",
        help="simulated teacher specs, comma-separated ('' for outside teachers only)",
    )
    _add_learning(r)
    r.add_argument("--listen", default=None, help="host the hub on this endpoint")
    r.add_argument("--connect", default=None, help="join the hub at this endpoint")
    r.add_argument("--out", type=Path, default=None, help="run directory (default runs/<id>)")
    r.add_argument("--resume", type=Path, default=None, help="continue the run in DIR")
    r.add_argument(
        "--processes",
        type=positive_int,
        default=None,
        help="robot processes, for several cores: this one hosts the first robots, each other "
        "a `swarm robots` on DIR/shards/<k> (default: 1; a resume keeps the run's)",
    )
    r.add_argument(
        "--timeout", type=positive_float, default=None, help="stop after [s] (default: when done)"
    )
    add_rerun(r, "default: save recording.rrd in the run directory")
    _add_credentials(r)
    show_defaults(r, _RUN_DEFAULTS)
    r.set_defaults(handler=_cmd_run, **dict.fromkeys(_RUN_DEFAULTS))

    h = subparsers.add_parser(
        "router", help="a hub: a Zenoh router", description="A hub: a Zenoh router."
    )
    h.add_argument("--listen", required=True, action="append", help="endpoint(s) to listen on")
    h.add_argument("--users", type=Path, default=None, help="file of user:password lines")
    h.add_argument("--teacher-ids", type=_ids, default=[], help="teacher user names (ACL)")
    h.add_argument("--robot-ids", type=_ids, default=[], help="robot user names (ACL)")
    h.add_argument("--observer-ids", type=_ids, default=[], help="read-only user names (ACL)")
    h.add_argument("--swarm-id", default="s0", help="the swarm the ACL is for")
    h.add_argument(
        "--zenoh-config",
        type=Path,
        default=None,
        help="a Zenoh config file the flags are written over (e.g. TLS certificates)",
    )
    h.set_defaults(handler=_cmd_router)

    b = subparsers.add_parser(
        "robots",
        help="a process hosting a shard of robots",
        description="A process hosting a shard of robots.",
    )
    b.add_argument("--connect", default=None, help="the hub's endpoint")
    b.add_argument("--scenario", default="arena", help="scenario name")
    b.add_argument("--robots", type=positive_int, default=None, help="number of robots")
    b.add_argument(
        "--first", type=nonnegative_int, default=None, help="index of the first robot, r<first>"
    )
    b.add_argument(
        "--ids", type=_ids, default=None, help="explicit robot ids, instead of --robots and --first"
    )
    _add_learning(b)
    b.add_argument(
        "--out",
        type=Path,
        default=None,
        help="the shard's run directory (required unless --resume)",
    )
    b.add_argument("--resume", type=Path, default=None, help="continue the shard in DIR")
    b.add_argument(
        "--timeout", type=positive_float, default=None, help="stop after [s] (default: when done)"
    )
    b.add_argument(
        "--until-stdin-closes",
        action="store_true",
        help="also stop when standard input reaches its end (`swarm run --processes` starts "
        "its other robot processes so, on a pipe: they stop with it, even when it is killed)",
    )
    _add_credentials(b)
    show_defaults(b, {**_ROBOTS_DEFAULTS, **_SHARD_DEFAULTS})
    b.set_defaults(handler=_cmd_robots, **dict.fromkeys(_SHARD_DEFAULTS))

    t = subparsers.add_parser(
        "teach",
        help="a teacher: a person at the terminal, or simulated",
        description="A teacher: a person at the terminal, or simulated.",
    )
    t.add_argument("--connect", default=None, help="the hub's endpoint")
    t.add_argument("--id", required=True, help="the teacher's id")
    t.add_argument("--simulated", default=None, help="a simulated teacher of this spec")
    t.add_argument("--scenario", default=None, help="scenario (required with --simulated)")
    t.add_argument("--set", action=MergeKeyValues, default={}, help=SET_HELP)
    t.add_argument("--seed", type=seed_type, default=0, help="the simulated teacher's seed")
    t.add_argument(
        "--max-answers",
        type=positive_int,
        default=None,
        help="stop after N answers (default: no limit)",
    )
    add_rerun(t, "default for a human teacher: spawn a viewer showing each query's pair")
    _add_credentials(t)
    t.set_defaults(handler=_cmd_teach)

    q = subparsers.add_parser(
        "status",
        help="the robots' status, read over the network",
        description="The robots' status, read over the network.",
    )
    q.add_argument("--connect", default=None, help="the hub's endpoint")
    q.add_argument("--robot", default=None, help="one robot's id (default: every robot)")
    q.add_argument(
        "--timeout", type=seconds_type, default=2.0, help="how long to wait for replies [s]"
    )
    q.add_argument("--json", action="store_true", help="one JSON object instead of lines")
    _add_credentials(q)
    q.set_defaults(handler=_cmd_status)


# ---------------------------------------------------------------------- helpers


def _stop_on_signals() -> threading.Event:
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, handler)
    return stop


def _say(text: str) -> None:
    print(text, flush=True)


def _need_endpoint(args: argparse.Namespace) -> None:
    if args.connect is None and args.zenoh_config is None:
        raise ValueError("expected --connect ENDPOINT or --zenoh-config FILE, got neither")


def _open(args: argparse.Namespace) -> Any:
    from protocol.config import validate_endpoint
    from swarm.nodes.run import open_client

    if args.connect is not None:
        validate_endpoint(args.connect)
    elif args.zenoh_config is not None:  # the file alone configures the session
        from protocol.config import scouting_warning

        warning = scouting_warning(args.zenoh_config)
        if warning is not None:
            print(warning, file=sys.stderr, flush=True)
    try:
        return open_client(
            args.connect,
            user=args.user,
            password=args.password,
            zenoh_config_file=args.zenoh_config,
        )
    except ConnectionError as err:
        where = args.connect if args.connect is not None else f"the hub of {args.zenoh_config}"
        why = (
            "nobody listens there, or the hub refused the credentials"
            if args.user is not None or args.zenoh_config is not None
            else "nobody listens there, or the hub requires --user/--password"
        )
        raise ConnectionError(f"cannot connect to {where} ({why}): {err}") from None


# ---------------------------------------------------------------------- run


def _run_config(args: argparse.Namespace, *, robots: int, teachers: list[str], **extra: Any):
    """The `RunConfig` of `swarm run` / `swarm robots` from their shared learning flags."""
    from swarm.nodes.run import RunConfig

    check_descriptor_args(args.descriptor, args.occupancy_smooth)
    if args.deploy_params is not None and not args.safe_deploy:
        raise ValueError("--deploy-params needs --safe-deploy")

    return RunConfig(
        scenario=args.scenario,
        robots=robots,
        teachers=teachers,
        learner=args.learner,
        learner_params=args.learner_params,
        scenario_overrides=args.set,
        queries=args.queries,
        seed=args.seed,
        swarm_id=args.swarm_id,
        deadline_s=args.deadline,
        gossip=not args.no_gossip,
        descriptor=args.descriptor,
        occupancy_smooth=args.occupancy_smooth,
        safe_deploy=(args.deploy_params or {}) if args.safe_deploy else None,
        **extra,
    )


def _cmd_run(args: argparse.Namespace) -> int:
    from protocol.config import validate_endpoint
    from swarm.nodes.run import load_config

    if args.listen is not None and args.connect is not None:
        raise ValueError("give --listen (host the hub) or --connect (join a hub), not both")
    if args.listen is not None:
        validate_endpoint(args.listen, listening=True)
    if args.connect is not None:
        validate_endpoint(args.connect)
    if args.resume is not None:
        config = load_config(args.resume)
        out = args.resume
        _warn_ignored_on_resume(args, config)
        from swarm.nodes.run import recorded_processes

        recorded = recorded_processes(out) or 1
        if args.processes is not None and args.processes != recorded:
            print(
                f"swarm run: ignored: --processes {args.processes} (the run has {recorded}: "
                "its robots' archives are where those processes left them)",
                file=sys.stderr,
                flush=True,
            )
        args.processes = recorded
    else:
        for flag, default in _RUN_DEFAULTS.items():
            if getattr(args, flag) is None:
                setattr(args, flag, default)
        config = _run_config(args, robots=args.robots, teachers=_teacher_specs(args.teachers))
        out = args.out or _fresh_run_dir(config.scenario)
        _refuse_existing_run(out)
    from swarm.nodes.run import check_processes

    args.processes = check_processes(
        1 if args.processes is None else args.processes,
        config,
        credentials=args.user is not None or args.zenoh_config is not None,
    )
    created = not Path(out).exists()
    stop = _stop_on_signals()
    from swarm.nodes.observe import RunObserver
    from swarm.nodes.run import RunDirLock
    from swarm.viz import blueprint, open_from_cli

    scenario = config.scenario_obj
    with RunDirLock(out):  # before the recording: a directory in use gets no file of ours
        viz = open_from_cli(
            args.rerun,
            out,
            new_session=args.resume is not None,
            default_blueprint=blueprint(scenario),
        )
        on_step = None
        if viz.enabled:
            viz.log_arena(scenario)
            on_step = RunObserver(viz)
        try:
            summary = _run(config, out, args, stop, on_step)
        except ConnectionError:
            viz.close()
            if created:  # nothing ran: leave no empty run directory behind
                shutil.rmtree(out, ignore_errors=True)
            raise
        finally:
            viz.close()
    if (Path(out) / "metrics.csv").exists():
        from swarm.plots import plot_runs

        try:
            plot_runs([Path(out)], Path(out))
        except ValueError as exc:  # e.g. no answer yet: nothing to plot
            _say(f"no plots: {exc}")
    _say(_summary_text(summary))
    return 0 if summary.done or stop.is_set() else 1


def _summary_text(summary: RunSummary) -> str:
    """The end-of-run lines of `swarm run`: answers per teacher, the constraints accepted by
    gossip (when any), each robot's hidden utility and queries to goal (``-``: not reached, also for a robot with no metrics row yet), robots in
    the run's order."""
    answers = ", ".join(f"{t} {n}" for t, n in sorted(summary.answers_per_teacher.items()))
    robots = list(
        dict.fromkeys([*summary.answers, *summary.true_utility, *summary.queries_to_goal])
    )
    utility = ", ".join(
        f"{r} {summary.true_utility[r]:.3g}" for r in robots if r in summary.true_utility
    )
    goal = [summary.queries_to_goal.get(r) for r in robots]
    reached = sum(q is not None for q in goal)
    goals = ", ".join(f"{r} {'-' if q is None else q}" for r, q in zip(robots, goal, strict=True))
    lines = [
        f"{'done' if summary.done else 'stopped'} in {summary.seconds:.1f} s, run directory "
        f"{summary.out}",
        f"  answers per teacher: {answers or 'none'}; {summary.reassigned} reassigned, "
        f"{summary.rejected} rejected",
    ]
    if summary.gossip:
        lines.append(f"  gossip: {summary.gossip} constraints accepted from neighbours")
    lines += [
        f"  hidden utility of each robot's best: {utility or 'none'}",
        f"  queries to goal: {goals or 'none'} (reached by {reached} of {len(robots)})",
    ]
    if summary.deployed:
        deployed = ", ".join(
            f"{r} {summary.deployed[r][0]:.3g} ({summary.deployed[r][1]} switches)"
            for r in robots
            if r in summary.deployed
        )
        lines.append(f"  hidden utility of each robot's deployed controller: {deployed}")
    return "\n".join(lines)


_RUN_FILES = ("run.json", "archive.sqlite", "metrics.csv")


def _fresh_run_dir(scenario: str, root: Path = Path("runs"), stamp: str | None = None) -> Path:
    """``runs/<time>-<scenario>``, with ``-2``, ``-3``, ... when a run started in the same second
    (``stamp``: the time part, default now)."""
    base = root / f"{stamp or time.strftime('%Y%m%d-%H%M%S')}-{scenario}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = base.with_name(f"{base.name}-{k}")
    return out


def _refuse_existing_run(out: Path) -> None:
    """A new run must not write into another run's directory (its archive would be replayed)."""
    out = check_out_dir(out)
    held = [f for f in _RUN_FILES if (out / f).exists()]
    if held and (out / "run.json").exists():
        raise ValueError(
            f"{str(out)!r} already holds a run ({', '.join(held)}): continue it with "
            f"--resume {out}, or choose another --out"
        )
    if held:  # e.g. a `swarm learn --out` directory: nothing to resume
        raise ValueError(
            f"{str(out)!r} already holds results ({', '.join(held)}) but no run.json, so it "
            "cannot be resumed: choose another --out"
        )


def _warn_ignored_on_resume(
    args: argparse.Namespace,
    config: Any,
    flags: dict[str, Any] = _RUN_DEFAULTS,
    command: str = "run",
) -> None:
    """A resumed run is the run in its ``run.json``; say which flags given now it ignores
    (``flags``: the command's flags that parse to None when not given)."""
    ignored = []
    for flag in flags:
        given = getattr(args, flag)
        if given is None:
            continue
        attr, recorded = _RUN_FIELDS.get(flag, (flag, lambda v: v))
        try:
            now = recorded(given)
        except ValueError:  # e.g. a teacher spec that does not parse: it is ignored all the same
            now = given
        if now == getattr(config, attr):
            continue
        if flag == "safe_deploy" and config.safe_deploy is not None:
            continue  # the run deploys safely; its parameters are --deploy-params' to name
        if flag == "no_gossip":
            ignored.append("--no-gossip (the run's robots gossip)")
        else:
            positional = flag == "scenario" and command == "run"  # `swarm robots --scenario`
            name = "scenario" if positional else f"--{flag.replace('_', '-')}"
            ignored.append(f"{name} {given} (the run has {getattr(config, attr)})")
    if command == "robots" and not (
        args.ids is None and args.first is None and args.robots is None
    ):
        first = _ROBOTS_DEFAULTS["first"] if args.first is None else args.first
        n = _ROBOTS_DEFAULTS["robots"] if args.robots is None else args.robots
        ids = args.ids or [f"r{i}" for i in range(first, first + n)]
        if ids != config.ids:
            ignored.append(f"robots {','.join(ids)} (the run has {','.join(config.ids)})")
    if args.out is not None and Path(args.out).resolve() != Path(args.resume).resolve():
        ignored.append(f"--out {args.out} (the run's directory is {args.resume})")
    if ignored:
        print(
            f"swarm {command}: --resume continues the run as recorded in {args.resume}/run.json; "
            f"ignored: {'; '.join(ignored)}",
            file=sys.stderr,
            flush=True,
        )


def _run(config, out, args: argparse.Namespace, stop, on_step):
    from swarm.nodes.run import run_swarm

    return run_swarm(
        config,
        out,
        listen=args.listen,
        connect=args.connect,
        user=args.user,
        password=args.password,
        zenoh_config_file=args.zenoh_config,
        progress=_say,
        timeout_s=args.timeout,
        stop=stop,
        on_step=on_step,
        processes=args.processes,
        lock=False,  # `_cmd_run` holds it
    )


# ---------------------------------------------------------------------- router


def _cmd_router(args: argparse.Namespace) -> int:
    from protocol.config import (
        acl_rules,
        merged_zenoh_config,
        read_users_file,
        session_config,
        validate_endpoint,
    )
    from protocol.zenoh_bus import ZenohBus

    for e in args.listen:
        validate_endpoint(e, listening=True)
    acl = None
    if args.users is not None:
        if not (args.teacher_ids or args.robot_ids or args.observer_ids):
            raise ValueError(
                "--users needs the roles of its users for the access rules: --teacher-ids, "
                "--robot-ids and/or --observer-ids"
            )
        acl = acl_rules(
            args.swarm_id, args.teacher_ids, args.robot_ids, observers=args.observer_ids
        )
        known = set(read_users_file(args.users))
        missing = [
            u for u in [*args.teacher_ids, *args.robot_ids, *args.observer_ids] if u not in known
        ]
        if missing:
            raise ValueError(
                f"every id given a role needs a line in {args.users}; no password for {missing}"
            )
    elif args.teacher_ids or args.robot_ids or args.observer_ids:
        raise ValueError("--teacher-ids/--robot-ids/--observer-ids need --users FILE")
    settings = session_config(mode="router", listen=args.listen, users_file=args.users, acl=acl)
    config = (
        settings if args.zenoh_config is None else merged_zenoh_config(args.zenoh_config, settings)
    )
    stop = _stop_on_signals()
    try:
        bus = ZenohBus(config)
    except ConnectionError as err:
        raise ValueError(f"cannot start the router: {err}") from None
    try:
        _say(f"router listening on {', '.join(args.listen)}" + (" (auth, ACL)" if acl else ""))
        while not stop.wait(0.2):
            continue  # wake regularly so that a signal is handled promptly
    finally:
        bus.close()
    return 0


# ---------------------------------------------------------------------- robots


def _cmd_robots(args: argparse.Namespace) -> int:
    from swarm.nodes.robot import RobotHost
    from swarm.nodes.run import (
        RunDirLock,
        build_robots,
        load_config,
        write_deploy_decisions,
        write_metrics,
    )
    from swarm.nodes.store import ArchiveStore

    _need_endpoint(args)
    record = None
    if args.resume is not None:
        config = load_config(args.resume)
        out = args.resume
        _warn_ignored_on_resume(args, config, _SHARD_DEFAULTS, "robots")
    else:
        for flag, default in _SHARD_DEFAULTS.items():
            if getattr(args, flag) is None:
                setattr(args, flag, default)
        if args.out is None:
            raise ValueError("swarm robots needs --out DIR (or --resume DIR)")
        _refuse_existing_run(args.out)
        if args.ids and (args.first is not None or args.robots is not None):
            raise ValueError(
                "give either --ids (the robots by name) or --first/--robots (r<first>, ...), "
                f"not both: got --ids {','.join(args.ids)}"
            )
        first = _ROBOTS_DEFAULTS["first"] if args.first is None else args.first
        n = _ROBOTS_DEFAULTS["robots"] if args.robots is None else args.robots
        ids = args.ids or [f"r{i}" for i in range(first, first + n)]
        config = _run_config(args, robots=len(ids), teachers=[], robot_ids=ids)
        out = args.out
        from swarm.plugins import loaded_plugins

        record = {"config": config.to_json(), "plugins": loaded_plugins()}
    others = [r for r in config.ids if args.user is not None and r != args.user]
    if others:
        print(
            f"swarm robots: this process authenticates as {args.user!r}; under the hub's access "
            f"control a robot may put only under its own keys, so {others} will get no answers "
            "there (run one process per robot, each with its own --user)",
            file=sys.stderr,
            flush=True,
        )
    stop = _stop_on_signals()
    if args.until_stdin_closes:

        def stop_at_eof() -> None:
            with contextlib.suppress(OSError, ValueError):
                sys.stdin.read()  # returns at the end of input: the parent closed or died
            stop.set()

        threading.Thread(target=stop_at_eof, name="stdin-eof", daemon=True).start()
    # the session first: a hub that cannot be reached leaves no run.json behind, which would
    # make the same command refuse the directory as another run's the next time
    bus = _open(args)
    store = None
    host = None
    stack = contextlib.ExitStack()
    try:
        stack.enter_context(RunDirLock(out))  # one process per run directory
        if record is not None:
            out.mkdir(parents=True, exist_ok=True)
            (out / "run.json").write_text(json.dumps(record, indent=2))
        store = ArchiveStore(Path(out) / "archive.sqlite")
        robots = build_robots(config, store)
        host = RobotHost(bus, config.swarm_id, robots, store, gossip=config.gossip).start()
        resumed = {r.robot_id: r.n_answers for r in robots}
        _say(f"robots {config.ids} up (answers already in the archive: {resumed})")
        host.run(until=stop.is_set, timeout_s=args.timeout)
        write_metrics(Path(out) / "metrics.csv", store.metrics())
        if config.safe_deploy is not None:
            write_deploy_decisions(
                Path(out) / "deploy_decisions.csv", store, [r.robot_id for r in robots]
            )
        _say(
            f"robots {'done' if host.done else 'stopped'}: "
            f"{ {r.robot_id: r.n_answers for r in robots} } answers, "
            f"{sum(r.n_reassigned for r in robots)} reassigned"
        )
        return 0 if host.done or stop.is_set() else 1
    finally:
        if host is not None:
            host.stop()
        bus.close()
        if store is not None:
            store.close()
        stack.close()  # the lock, last


# ---------------------------------------------------------------------- status


def _cmd_status(args: argparse.Namespace) -> int:
    from protocol.messages import check_identifier
    from swarm.nodes.status import read_status, status_lines, status_record

    _need_endpoint(args)
    check_identifier("--swarm-id", args.swarm_id)
    if args.robot is not None:
        check_identifier("--robot", args.robot)
    bus = _open(args)
    try:
        report = read_status(bus, args.swarm_id, args.robot, timeout_s=args.timeout)
    finally:
        bus.close()
    if args.json:
        print(
            json.dumps(
                {
                    "swarm": args.swarm_id,
                    "robots": [status_record(s) for s in report.statuses],
                    "refused": [{"key": k, "reason": why} for k, why in report.refused],
                }
            ),
            flush=True,
        )
    else:
        for line in status_lines(report):
            _say(line)
    if not report.statuses:
        why = (
            f"no valid reply on {report.expr} ({len(report.refused)} refused, listed above)"
            if report.refused
            else f"no robot replied on {report.expr} within {args.timeout:g} s (is the swarm "
            f"id {args.swarm_id!r}, and are its robots up?)"
        )
        print(f"swarm status: {why}", file=sys.stderr, flush=True)
        return 1
    return 0


# ---------------------------------------------------------------------- teach


def _cmd_teach(args: argparse.Namespace) -> int:
    from protocol.messages import check_identifier
    from teachers.node import LEAVE_LINGER_S, HumanTeacher, RobotPresence, TeacherNode, TeacherQuit

    _need_endpoint(args)
    check_identifier("--id", args.id)  # before the session: bad input is not a network error
    check_identifier("--swarm-id", args.swarm_id)
    if args.user is not None and args.user != args.id:
        print(
            f"swarm teach: this teacher authenticates as {args.user!r} but answers as "
            f"{args.id!r}; under the access control `swarm router --users` generates, a teacher "
            "may put only under its own user name, so its answers would be denied (give --id "
            f"{args.user})",
            file=sys.stderr,
            flush=True,
        )
    scenario = None
    if args.simulated is not None:
        import scenarios
        from swarm.learners.harness import make_teacher

        if args.scenario is None:
            raise ValueError("--simulated needs --scenario S (the teacher judges its utility)")
        sc = scenarios.get(args.scenario, **args.set)
        teacher: Any = make_teacher(args.simulated, sc, seed=args.seed, teacher_id=args.id)
        scenario = sc.name
    else:
        viz = _teach_viz(args)
        teacher = HumanTeacher(args.id, show=None if viz is None else _show_pair(viz, args))
        scenario = args.scenario
    stop = _stop_on_signals()
    bus = _open(args)
    node = TeacherNode(bus, args.swarm_id, teacher, scenario=scenario, max_answers=args.max_answers)
    presence = RobotPresence(bus, args.swarm_id)
    clash_told = False
    try:
        node.start()
        presence.start()
        _say(f"teacher {args.id} up" + (f" (simulated {args.simulated})" if args.simulated else ""))
        with contextlib.suppress(TeacherQuit):  # the human typed q
            while not stop.is_set():
                node.poll(0.1)
                news = presence.news()
                if news is not None:
                    _say(news)
                if args.id in presence.up and not clash_told:
                    clash_told = True
                    print(
                        f"swarm teach: {args.id!r} is also the id of a robot of swarm "
                        f"{args.swarm_id}; no id may be both a robot and a teacher "
                        "(docs/protocol.md section 2): give this teacher another --id",
                        file=sys.stderr,
                        flush=True,
                    )
                if args.max_answers is not None and node.answered >= args.max_answers:
                    break
                if args.simulated is None:  # a person: `q` works between queries too
                    typed = _typed_while_idle()
                    if typed is not None and (not typed or typed.strip().lower() == "q"):
                        break  # q, or the end of input
                    if typed is not None:
                        _say("no query is waiting for an answer: type q (and Enter) to leave")
        if node.answered and not stop.is_set():  # leaving on its own: let the last answer land
            stop.wait(LEAVE_LINGER_S)
        _say(f"teacher {args.id}: {counted(node.answered, 'answer')}, {node.n_rejected} rejected")
        return 0
    finally:
        presence.stop()
        node.stop()
        bus.close()


def _typed_while_idle() -> str | None:
    """A line the person typed while no query was shown ('' at the end of input), or None when
    nothing is waiting on stdin (or stdin cannot be watched: not POSIX, closed)."""
    import os
    import select

    stdin = sys.stdin
    if os.name != "posix" or stdin is None or stdin.closed:
        return None
    try:
        ready, _, _ = select.select([stdin], [], [], 0)
    except (ValueError, OSError, TypeError):  # no usable file descriptor (e.g. a test's stdin)
        return None
    return stdin.readline() if ready else None


def _teach_viz(args: argparse.Namespace):
    """The human teacher's Rerun view: ``spawn`` by default, ``none`` for text only."""
    spec = args.rerun if args.rerun else ["spawn"]
    if spec[0] == "none":
        return None
    from swarm.viz import blueprint, open_from_cli

    try:
        return open_from_cli(spec, None, default_blueprint=blueprint(None, layout="teach"))
    except Exception as exc:  # no viewer on this machine: the text summary still works
        print(f"no Rerun view ({exc}); showing text summaries only", file=sys.stderr, flush=True)
        return None


def _show_pair(viz, args: argparse.Namespace) -> Callable[..., Any]:
    import scenarios

    def show(a, b) -> None:
        # the query names its scenario; draw that arena under the two demonstrations
        name = args.scenario or a.scenario
        viz.log_query_pair(scenarios.get(name, **args.set), a, b)

    return show


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use the `swarm` command")
