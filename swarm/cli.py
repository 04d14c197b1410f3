"""The ``swarm`` command: the composition root, the one place that wires the layers together.

Subcommands:
    swarm scenarios                         list the scenarios, one line each
    swarm demo SCENARIO [--robots N] [--steps K] [--seed S] [--set K=V,...] [--out DIR]
                                            random controllers; prints a summary
    swarm learn SCENARIO --learner L --teacher T --queries K --seed S [--json] [--out DIR]
                                            one robot, one simulated teacher, in-process
"""

from __future__ import annotations

import os

# one BLAS thread per process: multithreaded OpenBLAS stalls 4-27 ms on the small products of
# the learners on these 2-core machines (set before numpy loads; an explicit setting wins)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from swarm.cli_args import (  # noqa: E402
    SET_HELP,
    MergeKeyValues,
    add_descriptor_args,
    add_rerun,
    check_descriptor_args,
    check_out_dir,
    counted,
    positive_int,
    with_defaults,
)
from swarm.cli_args import seed as seed_type  # noqa: E402
from swarm.plugins import PLUGINS_ENV, load_plugins  # noqa: E402

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm",
        description="Robots that learn what fallible teachers want, in swarms.",
        allow_abbrev=False,  # `--plug x` would parse but load nothing (`_plugin_flags`)
    )
    p.add_argument(
        "--plugin",
        action="append",
        default=[],
        metavar="MODULE",
        help=f"import MODULE first, which may register learners, teacher models and scenarios "
        f"(repeatable; also "
        f"${PLUGINS_ENV}, comma-separated; docs/extending.md)",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser(
        "scenarios",
        help="list the scenarios, one line each",
        description="List the scenarios, one line each.",
    )
    d = sub.add_parser(
        "demo",
        help="run random controllers in a scenario and print a summary",
        description="Run random controllers in a scenario and print a summary.",
    )
    d.add_argument("scenario", help="scenario name (see `swarm scenarios`)")
    d.add_argument(
        "--robots",
        type=positive_int,
        default=None,
        help="number of robots (default: the scenario's)",
    )
    d.add_argument(
        "--steps", type=positive_int, default=None, help="control steps (default: horizon)"
    )
    d.add_argument("--seed", type=seed_type, default=0, help="seed of start poses and controllers")
    d.add_argument("--set", action=MergeKeyValues, default={}, help=SET_HELP)
    d.add_argument("--hidden", type=int, default=8, help="hidden units of the random controllers")
    d.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write summary.json and frame.png under DIR/<run id>/",
    )
    d.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    add_rerun(d, "default: save recording.rrd in the --out run directory", every=True)
    v = sub.add_parser(
        "view",
        help="open a run directory's Rerun recording in the viewer",
        description="Open a run directory's Rerun recording in the viewer.",
    )
    v.add_argument("run_dir", type=Path, help="a run directory (its recordings) or one .rrd file")
    v.set_defaults(handler=_cmd_view)
    pl = sub.add_parser(
        "plot",
        help="plots for papers from the metrics.csv of run directories",
        description="Plots for papers from the metrics.csv of run directories.",
    )
    pl.add_argument(
        "run_dirs", type=Path, nargs="+", help="run directories, each holding a metrics.csv"
    )
    pl.add_argument("--out", type=Path, default=Path("plots"), help="directory for the PNGs")
    pl.set_defaults(handler=_cmd_plot)
    sub.choices["scenarios"].set_defaults(handler=_cmd_scenarios)
    d.set_defaults(handler=_cmd_demo)
    _add_learn(sub)
    # feature modules add their own subcommands; each sets `handler` on its parsers
    for module in _COMMAND_MODULES:
        importlib.import_module(module).register(sub)
    for command in sub.choices.values():
        # a HelpFormatter subclass, unless a parser was given another formatter factory
        formatter = command.formatter_class
        if isinstance(formatter, type) and issubclass(formatter, argparse.HelpFormatter):
            command.formatter_class = with_defaults(formatter)
    return p


#: modules with a ``register(subparsers)`` function adding subcommands
_COMMAND_MODULES: tuple[str, ...] = ("swarm.net_cli",)


_TEACHER_HELP = """teacher: a competence level (oracle, expert, competent, novice, random:
delta = 0, 0.05, 0.2, 0.5 of the utility range, or coin flips), a B-Pref teacher (bpref-oracle,
bpref-stochastic or its alias bpref-noisy, bpref-mistake, bpref-skip, bpref-equal,
bpref-myopic), or a parameterized model on the normalized utility scale: delta=0.1 |
gaussian:eps=0.05 | luce:temperature=0.1 | drift:delta0=0.05,rate=0.001 |
bpref:beta=10,eps_mistake=0.1"""


def _add_learn(sub) -> None:
    from swarm.learners.harness import LEARNERS

    p = sub.add_parser(
        "learn",
        help="one robot learns from one simulated teacher, in-process and deterministic",
        description="Run a learner against a simulated teacher.\n\n" + _TEACHER_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", help="scenario name (see `swarm scenarios`)")
    p.add_argument("--learner", default="april", help=f"one of {', '.join(sorted(LEARNERS))}")
    p.add_argument("--teacher", default="oracle", help="teacher spec (see above)")
    p.add_argument("--queries", type=positive_int, default=30, help="number of queries")
    p.add_argument("--seed", type=seed_type, default=0, help="seed of start, learner and teacher")
    p.add_argument("--stop-at-goal", action="store_true", help="stop once the goal is met")
    add_descriptor_args(p)
    p.add_argument(
        "--learner-params",
        action=MergeKeyValues,
        default={},
        help="k=v,... hyperparameters, e.g. C=100 (repeatable; a wrong name lists the right ones)",
    )
    p.add_argument("--set", action=MergeKeyValues, default={}, help=SET_HELP)
    p.add_argument(
        "--safe-deploy",
        action="store_true",
        help="also keep a deployed controller, moved toward the best only through the "
        "safe-switch gate (wheel noise: sensorimotor descriptor; noise=parameter: any histogram "
        "descriptor; docs/safety_robots.md)",
    )
    p.add_argument(
        "--deploy-params",
        action=MergeKeyValues,
        default=None,
        help="k=v,... of the safe deployment: noise (action|parameter), sigma (0.5), episodes "
        "(200), steps (the horizon), delta (0.05), bound (thomas|t), baseline "
        "(paired|upper|estimate), every (1), select_fraction (0.5), fractions=[1,0.5,...], "
        "center (min|selection: with bound=t, baseline=paired), gradient=[0.25,0.5,1] (with "
        "noise=parameter: steps of sigma along the utility's gradient); repeatable",
    )
    p.add_argument("--json", action="store_true", help="last line of output: one JSON object")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write metrics.csv, learning_curve.png and recording.rrd into this directory",
    )
    add_rerun(p, "default: save recording.rrd in the --out directory")
    p.set_defaults(handler=_cmd_learn)


def _cmd_learn(args: argparse.Namespace) -> int:
    from swarm.learners.harness import learn, make_learner

    learner = make_learner(args.learner, **args.learner_params)  # validates before any work
    check_descriptor_args(args.descriptor, args.occupancy_smooth)
    deployment = None
    if args.deploy_params is not None and not args.safe_deploy:
        raise ValueError("--deploy-params needs --safe-deploy")
    if args.safe_deploy:
        from swarm.safety.deploy import SafeDeployment, check_deployable

        deployment = SafeDeployment.from_params(args.deploy_params or {})
        check_deployable(learner, deployment, descriptor=args.descriptor)
    show = not args.json and sys.stderr.isatty()
    scenario = __import__("scenarios").get(args.scenario, **args.set)
    if args.out is not None:  # refused now, not when the outputs are written after the run
        check_out_dir(args.out)
    if args.out is not None and (args.out / "metrics.csv").exists():
        raise ValueError(
            f"{str(args.out)!r} already holds a run's metrics.csv: choose another --out (one "
            "directory per run; `swarm plot DIR1 DIR2 ...` reads several)"
        )

    viz, _ = _open_viz(args, args.out, scenario)

    def progress(q: int, res) -> None:
        if viz is not None:
            est = res.estimated_utility[-1]
            err = res._running_error[-1]
            deployed = res.deployed_true_utility[-1] if res.deployed_true_utility else None
            viz.log_learning(
                q, "robot_0", res.true_utility[-1], None if est != est else est, q, deployed
            )
            viz.log_teacher(q, res.teacher_id, q, None if err != err else err)
        if show:
            bar = "#" * int(30 * q / args.queries)
            print(
                f"\r[{bar:30s}] {q}/{args.queries} utility {res.true_utility[-1]:.3f}",
                end="",
                file=sys.stderr,
            )

    res = learn(
        scenario,
        learner,
        args.teacher,
        args.queries,
        args.seed,
        stop_at_goal=args.stop_at_goal,
        progress=progress,
        descriptor=args.descriptor,
        occupancy_smooth=args.occupancy_smooth,
        deployment=deployment,
    )
    if show:
        print(file=sys.stderr)
    try:
        if args.out is not None:
            _write_learn_outputs(args.out, res)
    finally:
        if viz is not None:
            viz.close()
    if args.json:
        print(json.dumps(res.to_dict()))
    else:
        err = res.teacher_error_rate
        print(
            f"{res.learner} on {res.scenario}, teacher {res.teacher}, seed {res.seed}: "
            f"{counted(len(res.true_utility), 'query')}, final utility "
            f"{res.true_utility[-1]:.3f}, "
            + (
                f"goal after {counted(res.queries_to_goal, 'query')}, "
                if res.queries_to_goal
                else "goal not reached, "
            )
            + f"teacher error rate {err:.2f}, {res.seconds:.1f} s "
            f"({res.rollout_seconds / max(res.seconds, 1e-9):.0%} in rollouts)"
        )
        if res.deploy_params is not None:
            print(
                f"deployed controller: {counted(res.deploy_switches, 'certified switch', 'certified switches')} in "
                f"{counted(sum(r['considered'] for r in res.deploy_records), 'decision')}, final utility "
                f"{res.deployed_true_utility[-1]:.3f} (the best's {res.true_utility[-1]:.3f})"
            )
    return 0


def _write_learn_outputs(out: Path, res) -> None:
    from swarm.plots import write_metrics_csv

    out.mkdir(parents=True, exist_ok=True)
    write_metrics_csv(res.metrics_rows(), out / "metrics.csv")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(range(1, len(res.true_utility) + 1), res.true_utility, marker=".", label="best")
    if res.deployed_true_utility:
        xs = range(1, len(res.deployed_true_utility) + 1)
        ax.plot(xs, res.deployed_true_utility, marker=".", label="deployed (safe switches)")
        ax.legend(fontsize=8)
    ax.set_xlabel("queries")
    ax.set_ylabel("hidden utility of current best")
    ax.set_title(f"{res.learner} / {res.teacher} on {res.scenario} (seed {res.seed})")
    fig.tight_layout()
    fig.savefig(out / "learning_curve.png", dpi=110)
    plt.close(fig)


def _open_viz(args: argparse.Namespace, run_dir: Path | None, scenario, env=None):
    """The Rerun recording the flags ask for, or (None, None) when there is none."""
    if not args.rerun and run_dir is None:
        return None, None
    from swarm.viz import EnvLogger, blueprint, open_from_cli

    viz = open_from_cli(args.rerun, run_dir, default_blueprint=blueprint(scenario))
    if not viz.enabled:
        viz.close()
        return None, None
    viz.log_arena(scenario)
    if args.rerun and args.rerun[0] == "serve" and getattr(viz, "uri", None):
        print(f"rerun: serving at {viz.uri}", file=sys.stderr)
    logger = EnvLogger(env, viz, every=args.rerun_every) if env is not None else None
    return viz, logger


def _cmd_view(args: argparse.Namespace) -> int:
    from swarm.viz import open_viewer

    try:
        open_viewer(args.run_dir, wait=True)
    except RuntimeError as exc:
        print(f"swarm view: error: {exc}", file=sys.stderr)
        return 1
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from swarm.plots import plot_runs

    for path in plot_runs(list(args.run_dirs), check_out_dir(args.out)):
        print(f"wrote {path}")
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    import scenarios

    described = scenarios.describe()
    width = max(map(len, described), default=0)
    for name, line in described.items():
        print(f"{name:{width}s}  {line}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    import scenarios
    from swarm.controllers import Controller
    from swarm.env import SwarmEnv, observation_size

    overrides = dict(args.set)
    if args.robots is not None:
        overrides["n_robots"] = args.robots
    scenario = scenarios.get(args.scenario, **overrides)
    steps = args.steps or scenario.horizon
    env = SwarmEnv(scenario, render_mode="rgb_array", max_cycles=steps)
    rng = np.random.default_rng(args.seed)
    controller = Controller(observation_size(scenario), hidden=args.hidden)
    theta = np.stack([controller.init(rng, scale=2.0) for _ in range(env.n)])  # one per robot
    run = None
    if args.out is not None:
        run = args.out / f"{time.strftime('%Y%m%d-%H%M%S')}-{scenario.name}-demo-s{args.seed}"
        run.mkdir(parents=True, exist_ok=True)
    viz, logger = _open_viz(args, run, scenario, env)
    obs = env.reset_arrays(seed=args.seed)
    if logger is not None:
        logger.after_reset(env)
    tracks = [env.poses]
    t0 = time.perf_counter()
    for _ in range(steps):
        obs, *_ = env.step_arrays(controller.act(obs, theta))
        tracks.append(env.poses)
        if logger is not None:
            logger.after_step(env)
    elapsed = time.perf_counter() - t0
    if viz is not None:
        viz.close()
    tr = np.stack(tracks, axis=1)
    from protocol.demonstration import Demonstration

    demo = Demonstration(
        scenario=scenario.name,
        policy="random",
        tracks=tr,
        descriptor=np.zeros(0),
        dt=scenario.dt,
        summary=scenario.summarize(tr),
    )
    summary = {
        "scenario": scenario.name,
        "robots": env.n,
        "steps": steps,
        "seed": args.seed,
        "utilities": {k: round(float(f(demo)), 6) for k, f in scenario.utilities().items()},
        "summary": {k: round(v, 6) for k, v in demo.summary.items()},
        "goal_met": bool(scenario.goal_met(demo)),
        "robot_steps_per_s": round(env.n * steps / max(elapsed, 1e-9), 1),
    }
    if run is not None:
        (run / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        frame = env.render()
        assert frame is not None  # render_mode="rgb_array"
        plt.imsave(run / "frame.png", frame)
        summary["run_dir"] = str(run)
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"scenario {summary['scenario']}: {env.n} robot(s), {steps} steps, seed {args.seed}")
        for k, v in summary["utilities"].items():
            print(f"  utility {k:12s} {v:.4f}")
        for k, v in summary["summary"].items():
            print(f"  {k:20s} {v:.4f}")
        print(f"  goal met: {summary['goal_met']}")
        print(f"  {summary['robot_steps_per_s']:.0f} robot-steps/s")
        if "run_dir" in summary:
            print(f"  wrote {summary['run_dir']}")
    return 0


#: ``--rerun`` modes that take no value: ``--rerun none arena`` must not read ``arena`` as one
_BARE_RERUN_MODES = ("spawn", "none")


def _bind_bare_rerun_modes(argv: list[str]) -> list[str]:
    """``--rerun spawn`` / ``--rerun none`` -> ``--rerun=spawn``, so that the positional after
    them (``swarm demo --rerun none arena``) is not swallowed by ``--rerun``'s optional value."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        if argv[i] == "--rerun" and i + 1 < len(argv) and argv[i + 1] in _BARE_RERUN_MODES:
            out.append(f"--rerun={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def _plugin_flags(argv: list[str]) -> list[str]:
    """The modules of the ``--plugin M`` / ``--plugin=M`` flags before the subcommand.

    Raises:
        ValueError: a ``--plugin`` after the subcommand (where it would be refused as unknown).
    """
    out = []
    i = 0
    while i < len(argv) and argv[i].startswith("-"):
        if argv[i] == "--plugin" and i + 1 < len(argv):
            out.append(argv[i + 1])
            i += 2
            continue
        if argv[i].startswith("--plugin="):
            out.append(argv[i].partition("=")[2])
        i += 1
    if any(a == "--plugin" or a.startswith("--plugin=") for a in argv[i:]):
        raise ValueError(
            "--plugin goes before the command: swarm --plugin MODULE COMMAND ..., got "
            f"{' '.join(argv)!r}"
        )
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run one ``swarm`` command; returns its exit status.

    2: bad input (a ValueError, named by the command); 1: the command could not do its work
    (the hub is unreachable, a file cannot be written), with a one-line message, no traceback.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    try:  # before the parser: plugins add learner and scenario names to its help and checks
        load_plugins(_plugin_flags(argv))
    except ValueError as exc:
        print(f"swarm: error: {exc}", file=sys.stderr)
        return 2
    args = build_parser().parse_args(_bind_bare_rerun_modes(argv))
    try:
        return int(args.handler(args))
    except ValueError as exc:
        print(f"swarm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (ConnectionError, OSError) as exc:
        print(f"swarm {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
