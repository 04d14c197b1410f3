"""`swarm run` over a real loopback hub: the run directory, and an outside teacher joining."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swarm.net_cli import _summary_text
from swarm.nodes.run import (
    METRICS_COLUMNS,
    RunConfig,
    RunSummary,
    free_endpoint,
    run_swarm,
    teacher_ids,
)
from swarm.nodes.store import ArchiveStore

TINY = dict(
    scenario="arena",
    robots=3,
    learner_params={"popsize": 4, "generations": 1},
    scenario_overrides={"horizon": 30},
    queries=4,
    deadline_s=5.0,
)


def test_teacher_ids_are_key_chunks():
    assert teacher_ids(["expert", "delta=0.1", "drift:delta0=0,rate=0.01"]) == [
        "t0-expert",
        "t1-delta_0_1",
        "t2-drift_delta0_0_rate_0_01",
    ]


def test_end_of_run_summary_reads_per_robot():
    summary = RunSummary(
        out=Path("runs/x"),
        endpoint="tcp/127.0.0.1:7447",
        done=True,
        answers={"r0": 3, "r1": 3},
        answers_per_teacher={"t1-novice": 2, "t0-expert": 4},
        true_utility={"r0": 2.1, "r1": 0.04999},
        queries_to_goal={"r0": 3, "r1": None},
        reassigned=1,
        rejected=0,
        seconds=12.34,
    )
    assert _summary_text(summary).splitlines() == [
        "done in 12.3 s, run directory runs/x",
        "  answers per teacher: t0-expert 4, t1-novice 2; 1 reassigned, 0 rejected",
        "  hidden utility of each robot's best: r0 2.1, r1 0.05",
        "  queries to goal: r0 3, r1 - (reached by 1 of 2)",
    ]


def test_end_of_run_summary_counts_every_robot_of_the_run():
    # metrics rows come sorted by robot id (r10 before r2) and a robot without an accepted answer
    # has none; the summary follows the run's robots, with "-" for the robot without a row
    summary = RunSummary(
        out=Path("runs/y"),
        endpoint="tcp/127.0.0.1:7447",
        done=False,
        answers={"r2": 0, "r10": 4},
        answers_per_teacher={},
        true_utility={"r10": float("nan")},
        queries_to_goal={"r10": 2},
        reassigned=0,
        rejected=3,
        seconds=1.0,
    )
    assert _summary_text(summary).splitlines() == [
        "stopped in 1.0 s, run directory runs/y",
        "  answers per teacher: none; 0 reassigned, 3 rejected",
        "  hidden utility of each robot's best: r10 nan",
        "  queries to goal: r2 -, r10 2 (reached by 1 of 2)",
    ]
    empty = RunSummary(Path("runs/z"), "tcp/127.0.0.1:7447", False, {}, {}, {}, {}, 0, 0, 0.0)
    gossiped = RunSummary(Path("runs/g"), "tcp/127.0.0.1:7447", True, {}, {}, {}, {}, 0, 0, 0.0, 7)
    assert (
        _summary_text(gossiped).splitlines()[2]
        == "  gossip: 7 constraints accepted from neighbours"
    )
    assert _summary_text(empty).splitlines()[2:] == [
        "  hidden utility of each robot's best: none",
        "  queries to goal: none (reached by 0 of 0)",
    ]


def test_config_refuses_bad_input():
    with pytest.raises(ValueError, match="unknown learner"):
        RunConfig(learner="nope")
    with pytest.raises(ValueError, match="robots must be an integer >= 1"):
        RunConfig(robots=0)
    with pytest.raises(ValueError, match="unknown scenario"):
        RunConfig(scenario="nowhere")
    with pytest.raises(ValueError, match=r"descriptor must be one of .*'occupancy'.*got 'grid'"):
        RunConfig(descriptor="grid")
    for bad in (-1.0, float("nan"), float("inf"), 1e9, True, "2"):
        with pytest.raises(
            ValueError, match=r"occupancy_smooth must be a number of cells in \[0, 100\]"
        ):
            RunConfig(occupancy_smooth=bad)


def test_cli_descriptor_choices_and_blur_bound_are_the_problems():
    import argparse

    from swarm.cli_args import DESCRIPTOR_NAMES, blur_cells
    from swarm.descriptors import MAX_OCCUPANCY_SMOOTH
    from swarm.learners.problem import DESCRIPTORS

    assert DESCRIPTOR_NAMES == DESCRIPTORS
    assert blur_cells(str(MAX_OCCUPANCY_SMOOTH)) == MAX_OCCUPANCY_SMOOTH
    with pytest.raises(argparse.ArgumentTypeError):
        blur_cells(str(MAX_OCCUPANCY_SMOOTH * 1.0001))


@pytest.mark.timeout(90)
def test_robots_learn_on_the_configured_descriptor_and_resume_keeps_it(tmp_path, capsys):
    """`swarm run --descriptor occupancy --occupancy-smooth 2`: every stored descriptor is the
    blurred occupancy histogram of the demonstration's own tracks (recomputed here from the
    archive), and a resumed run keeps the recorded descriptor whatever the flags say."""
    from protocol.codec import decode
    from protocol.messages import DemonstrationMsg
    from swarm.cli import main
    from swarm.descriptors import occupancy_histogram, smooth_occupancy

    d = tmp_path / "run"
    tiny = [
        "--teachers",
        "oracle",
        "--set",
        "horizon=30",
        "--learner-params",
        "popsize=4,generations=1",
        "--deadline",
        "5",
        "--rerun",
        "none",
        "--robots",
        "2",
    ]
    args = ["run", "maze", *tiny, "--descriptor", "occupancy", "--occupancy-smooth", "2"]
    assert main([*args, "--queries", "2", "--out", str(d)]) == 0
    config = json.loads((d / "run.json").read_text())["config"]
    assert config["descriptor"] == "occupancy" and config["occupancy_smooth"] == 2.0
    capsys.readouterr()
    assert main(["run", "--resume", str(d), "--queries", "3", "--descriptor", "both"]) == 0
    err = capsys.readouterr().err
    assert "ignored: --queries 3 (the run has 2); --descriptor both (the run has occupancy)" in err
    bounds = RunConfig(scenario="maze", scenario_overrides={"horizon": 30}).scenario_obj.bounds()
    with ArchiveStore(d / "archive.sqlite") as store:
        events = [ev for r in ("r0", "r1") for ev in store.events(r) if ev.kind == "answer"]
    assert len(events) == 4
    for ev in events:
        for phi, blob in ((ev.a_phi, ev.a_demo), (ev.b_phi, ev.b_demo)):
            msg = decode(blob, DemonstrationMsg)
            tracks = np.asarray(msg.tracks, dtype=float)
            want = smooth_occupancy(occupancy_histogram(tracks, bounds, (8, 6)), (8, 6), 2.0)
            assert phi.shape == (48,)
            np.testing.assert_allclose(phi, want, rtol=0, atol=1e-12)
            np.testing.assert_allclose(msg.descriptor, want, rtol=0, atol=1e-12)


@pytest.mark.timeout(60)
def test_single_process_run_writes_the_run_directory(tmp_path):
    lines = []
    config = RunConfig(teachers=["oracle", "expert", "random"], **TINY)
    summary = run_swarm(config, tmp_path / "run", progress=lines.append)
    assert summary.done and summary.answers == {"r0": 4, "r1": 4, "r2": 4}
    assert sum(summary.answers_per_teacher.values()) == 12
    assert set(summary.answers_per_teacher) <= set(teacher_ids(config.teachers))
    assert lines[0].startswith("swarm s0: hub tcp/127.0.0.1:")
    assert "answers per teacher" in lines[-1]
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["config"]["queries"] == 4 and run["config"]["teachers"][0] == "oracle"
    with open(tmp_path / "run" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0])[: len(METRICS_COLUMNS)] == list(METRICS_COLUMNS)
    assert len(rows) == 12
    assert sorted((r["robot"], int(r["query"])) for r in rows) == [
        (f"r{i}", q) for i in range(3) for q in range(1, 5)
    ]
    oracle_rows = [r for r in rows if r["teacher"] == "t0-oracle"]
    assert all(float(r["teacher_error_rate"]) == 0.0 for r in oracle_rows)
    with ArchiveStore(tmp_path / "run" / "archive.sqlite") as store:
        assert [store.counts(r)["answer"] for r in ("r0", "r1", "r2")] == [4, 4, 4]
        # every gossiped constraint the run counted is stored, and some were (3 robots, 12 answers)
        stored_gossip = sum(store.counts(r).get("gossip", 0) for r in ("r0", "r1", "r2"))
        assert summary.gossip == stored_gossip > 0
    # resuming a finished run does nothing more and keeps the archive
    again = run_swarm(config, tmp_path / "run", progress=None)
    assert again.done and again.answers == {"r0": 4, "r1": 4, "r2": 4}


@pytest.mark.timeout(60)
def test_cli_run_with_an_outside_teacher_joining_through_listen(tmp_path):
    endpoint = free_endpoint()
    cmd = [sys.executable, "-m", "swarm.cli"]
    run = subprocess.Popen(
        [
            *cmd,
            "run",
            "arena",
            "--robots",
            "2",
            "--teachers",
            "",
            "--queries",
            "3",
            "--learner-params",
            "popsize=4,generations=1",
            "--set",
            "horizon=30",
            "--listen",
            endpoint,
            "--out",
            str(tmp_path / "run"),
            "--timeout",
            "40",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    teacher = None
    try:
        first = run.stdout.readline()
        assert first.startswith(f"swarm s0: hub {endpoint}"), first
        watch = run.stdout.readline()
        assert f"swarm status --connect {endpoint} --swarm-id s0" in watch, watch
        hint = run.stdout.readline()
        assert hint.startswith("no simulated teachers") and f"--connect {endpoint}" in hint, hint
        # the advertised command, while the robots wait for a teacher: both report 0 answers
        status = subprocess.run(
            [*cmd, "status", "--connect", endpoint, "--json"],
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert status.returncode == 0, status.stderr
        robots = json.loads(status.stdout)["robots"]
        assert [(r["robot"], r["answers_total"]) for r in robots] == [("r0", 0), ("r1", 0)]
        teacher = subprocess.Popen(
            [
                *cmd,
                "teach",
                "--connect",
                endpoint,
                "--id",
                "remote",
                "--simulated",
                "oracle",
                "--scenario",
                "arena",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        out, _ = run.communicate(timeout=45)
        assert run.returncode == 0, out
        assert "done in" in out and "answers per teacher: remote 6;" in out
        # the teacher saw the robots come, and says when the last one has gone
        lines: list[str] = []
        while not any("is up any more" in line for line in lines):
            line = teacher.stdout.readline()
            assert line, "".join(lines)  # it stays until told to leave
            lines.append(line)
        assert "teacher remote up (simulated oracle)\n" in lines
        # both were up before it joined; their tokens may reach it one by one
        assert any(" robot(s) of swarm s0 up: r" in line for line in lines), lines
    finally:
        for p in (run, teacher):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    with open(tmp_path / "run" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["teacher"] for r in rows} == {"remote"} and len(rows) == 6
    assert all(float(r["teacher_error_rate"]) == 0.0 for r in rows)


@pytest.mark.timeout(60)
def test_run_observer_records_learning_teachers_and_links(tmp_path):
    from rerun.chunk import RrdReader

    import scenarios
    from swarm.nodes.observe import RunObserver
    from swarm.viz import Viz

    config = RunConfig(teachers=["oracle", "expert"], **TINY)
    viz = Viz.open("save", path=tmp_path / "recording.rrd")
    viz.log_arena(scenarios.get(config.scenario))
    observer = RunObserver(viz)
    seen_open = []
    try:
        run_swarm(
            config,
            tmp_path / "run",
            progress=None,
            on_step=lambda host, rep: (observer(host, rep), seen_open.append(len(observer._open))),
        )
    finally:
        viz.close()
    chunks = RrdReader(tmp_path / "recording.rrd").stream().to_chunks()
    rows: dict[str, int] = {}
    for c in chunks:
        if not c.is_static:  # static rows hold series styles, not data
            rows[c.entity_path] = rows.get(c.entity_path, 0) + c.num_rows
    # one learning row per accepted answer: 3 robots x 4 answers
    assert sum(n for p, n in rows.items() if p.startswith("/learning/true_utility/")) == 12
    assert {p.rsplit("/", 1)[1] for p in rows if p.startswith("/learning/queries/")} == {
        "r0",
        "r1",
        "r2",
    }
    assert {p.rsplit("/", 1)[1] for p in rows if p.startswith("/teachers/answers/")} <= set(
        teacher_ids(config.teachers)
    )
    assert any(p.startswith("/world/links") for p in rows)
    assert not any(p.startswith("/learning/deployed_utility/") for p in rows)  # no deployment
    # links were open while queries were out, and all closed at the end
    assert max(seen_open) >= 1 and seen_open[-1] == 0
    # each robot is drawn where its best behaviour ends, and links start there (they were
    # logged but never drawn before the robots had a place in the arena)
    strips = {"/world/links": [], "/world/best/ends": []}
    for c in chunks:
        if c.entity_path in strips and not c.is_static:
            data = c.to_record_batch().to_pydict()
            col = "LineStrips2D:strips" if c.entity_path == "/world/links" else "Points2D:labels"
            strips[c.entity_path].extend(data[col])
    assert any(len(s) >= 1 for s in strips["/world/links"])
    assert {lab for labels in strips["/world/best/ends"] for lab in labels} == {"r0", "r1", "r2"}


@pytest.mark.timeout(90)
def test_ibps_robots_send_calibration_queries_over_zenoh_and_resume_them(tmp_path):
    config = RunConfig(
        scenario="arena",
        robots=2,
        teachers=["oracle", "novice", "random"],
        learner="ibps",
        learner_params={"n_particles": 300, "popsize": 4, "generations": 1, "calibration": 0.5},
        scenario_overrides={"horizon": 30},
        queries=6,
        deadline_s=5.0,
    )
    summary = run_swarm(config, tmp_path / "run", progress=None)
    assert summary.done and summary.answers == {"r0": 6, "r1": 6}
    with ArchiveStore(tmp_path / "run" / "archive.sqlite") as store:
        for robot in ("r0", "r1"):
            events = [e for e in store.events(robot) if e.kind == "answer"]
            assert len(events) == 6 and not events[0].calibration
            calibrations = [e for e in events if e.calibration]
            # calibration 0.5: due after each answer with n_cal + 1 <= 0.5 (answers + 1)
            assert len(calibrations) >= 2
            for cal in calibrations:  # an answered pair, asked again of another teacher
                earlier = [
                    e
                    for e in events
                    if not e.calibration
                    and e.seq < cal.seq
                    and (e.b_phi == cal.a_phi).all()
                    and (e.a_phi == cal.b_phi).all()
                ]
                assert earlier and all(e.teacher != cal.teacher for e in earlier)
    again = run_swarm(config, tmp_path / "run", progress=None)  # replays them
    assert again.done and again.answers == {"r0": 6, "r1": 6}


@pytest.mark.timeout(60)
def test_an_outside_teacher_with_a_robot_s_id_is_warned(tmp_path):
    endpoint = free_endpoint()
    cmd = [sys.executable, "-m", "swarm.cli"]
    run = subprocess.Popen(
        [*cmd, "run", "arena", "--robots", "1", "--teachers", "", "--queries", "1"]
        + ["--learner-params", "popsize=4,generations=1", "--set", "horizon=30"]
        + ["--listen", endpoint, "--out", str(tmp_path / "run"), "--timeout", "40"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    teacher = None
    try:
        assert run.stdout.readline().startswith("swarm s0: hub"), "the hub did not come up"
        teacher = subprocess.Popen(
            [*cmd, "teach", "--connect", endpoint, "--id", "r0", "--simulated", "oracle"]
            + ["--scenario", "arena"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        err = teacher.stderr.readline()  # its first complaint; it says nothing else on stderr
        assert "'r0' is also the id of a robot of swarm s0; no id may be both" in err, err
    finally:
        for p in (run, teacher):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()


@pytest.mark.timeout(120)
def test_cli_run_with_safe_deployments_over_zenoh_records_and_resumes_them(tmp_path, capsys):
    """`swarm run --safe-deploy`: each robot's certified switches are in the archive, the
    metrics carry the deployed controller's hidden utility, the summary names it, and a resumed
    run keeps the recorded deployment parameters."""
    from swarm.cli import main

    d = tmp_path / "run"
    argv = [
        "run", "arena", "--teachers", "oracle", "--set", "horizon=30", "--robots", "2",
        "--learner-params", "popsize=4,generations=1", "--deadline", "5",
        "--safe-deploy", "--deploy-params", "episodes=20,steps=5,bound=t",
    ]  # fmt: skip
    assert main([*argv, "--queries", "3", "--out", str(d)]) == 0
    out = capsys.readouterr().out
    assert "hidden utility of each robot's deployed controller: r0 " in out
    config = json.loads((d / "run.json").read_text())["config"]
    assert config["safe_deploy"] == {"episodes": 20, "steps": 5, "bound": "t"}
    with open(d / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 and all(r["deployed_true_utility"] != "" for r in rows)
    # the recording has the deployed controller's hidden utility beside the best's, per answer
    from rerun.chunk import RrdReader

    logged = {}
    for c in RrdReader(d / "recording.rrd").stream().to_chunks():
        if not c.is_static and c.entity_path.startswith("/learning/deployed_utility/"):
            values = c.to_record_batch().to_pydict()["Scalars:scalars"]
            logged.setdefault(c.entity_path.rsplit("/", 1)[1], []).extend(v[0] for v in values)
    for r in ("r0", "r1"):
        want = [float(x["deployed_true_utility"]) for x in rows if x["robot"] == r]
        assert logged[r] == pytest.approx(want)
    with ArchiveStore(d / "archive.sqlite") as store:
        switches = {r: len(store.deployments(r)) for r in ("r0", "r1")}
    for r in ("r0", "r1"):
        assert f"{r} " in out and f"({switches[r]} switches)" in out

    def decisions() -> list[dict[str, str]]:
        with open(d / "deploy_decisions.csv") as f:
            return list(csv.DictReader(f))

    # the gate's outcome after each answer, a row each, its switches those of the archive
    log = decisions()
    assert sorted((r["robot"], int(r["query"])) for r in log) == [
        (r, q) for r in ("r0", "r1") for q in (1, 2, 3)
    ]
    for r in ("r0", "r1"):
        assert sum(x["deployed"] == "True" for x in log if x["robot"] == r) == switches[r]
    capsys.readouterr()
    same = ["--safe-deploy", "--deploy-params", "episodes=20,steps=5,bound=t"]
    assert main(["run", "--resume", str(d), *same]) == 0
    assert "ignored" not in capsys.readouterr().err  # the flags the run was made with
    assert decisions() == log  # restored from the archive, not lost or counted twice
    assert main(["run", "--resume", str(d), "--deploy-params", "episodes=50"]) == 0
    err = capsys.readouterr().err
    assert "ignored: --deploy-params {'episodes': 50} (the run has" in err
    assert (
        main(["run", "arena", "--deploy-params", "episodes=50", "--out", str(tmp_path / "x")]) == 2
    )
    assert "--deploy-params needs --safe-deploy" in capsys.readouterr().err


@pytest.mark.timeout(120)
def test_a_run_over_two_processes_covers_every_robot_and_each_learns_as_in_one(tmp_path):
    config = RunConfig(teachers=["oracle"], **TINY)
    assert run_swarm(config, tmp_path / "one", progress=None).done
    lines: list[str] = []
    observed: list[tuple[str, int]] = []  # what an observer (the Rerun one) is shown
    two = run_swarm(
        config,
        tmp_path / "two",
        progress=lines.append,
        processes=2,
        on_step=lambda host, rep: observed.extend((r["robot"], r["query"]) for r in rep.metrics),
    )
    assert two.done and two.answers == {"r0": 4, "r1": 4, "r2": 4}
    assert sum(two.answers_per_teacher.values()) == 12
    # r0 and r1 here, r2 in the other process's archive, none in both
    with ArchiveStore(tmp_path / "two" / "archive.sqlite") as store:
        assert [store.counts(r).get("answer", 0) for r in ("r0", "r1", "r2")] == [4, 4, 0]
    with ArchiveStore(tmp_path / "two" / "shards" / "1" / "archive.sqlite") as store:
        assert [store.counts(r).get("answer", 0) for r in ("r0", "r1", "r2")] == [0, 0, 4]
    assert any("robots r2 in process" in line for line in lines)
    assert "process 1 [r2 4q]" in lines[-1]
    assert json.loads((tmp_path / "two" / "run.json").read_text())["processes"] == 2

    def rows(d):
        with open(d / "metrics.csv") as f:
            return list(csv.DictReader(f))

    got, want = rows(tmp_path / "two"), rows(tmp_path / "one")
    # every robot's rows reach the observer once, the other process's too
    assert sorted(observed) == [(f"r{i}", q) for i in range(3) for q in range(1, 5)]
    assert sorted((r["robot"], int(r["query"])) for r in got) == [
        (f"r{i}", q) for i in range(3) for q in range(1, 5)
    ]
    # a robot is the same robot in either process: its first pair and the oracle's verdict
    # on it give the same best (later pairs depend on when gossip arrives)
    first = {r["robot"]: r["true_utility"] for r in got if r["query"] == "1"}
    assert first == {r["robot"]: r["true_utility"] for r in want if r["query"] == "1"}
    assert two.true_utility["r2"] == float(
        next(r for r in reversed(got) if r["robot"] == "r2")["true_utility"]
    )


@pytest.mark.timeout(180)
def test_a_two_process_run_stopped_early_resumes_every_robot_to_its_budget(tmp_path, capsys):
    import threading

    from swarm.cli import main
    from swarm.nodes.run import shard_dir

    d = tmp_path / "run"
    config = RunConfig(teachers=["oracle"], **{**TINY, "queries": 8})

    def answers() -> dict[str, list[str]]:
        out = {}
        for path, robots in ((d, ("r0", "r1")), (shard_dir(d, 1), ("r2",))):
            with ArchiveStore(path / "archive.sqlite") as store:
                for r in robots:
                    out[r] = [e.query_id for e in store.events(r) if e.kind == "answer"]
        return out

    # stopped once both processes have stored an answer, long before the budget
    stop = threading.Event()

    def watch(host, report) -> None:
        if (shard_dir(d, 1) / "archive.sqlite").exists() and all(
            n.n_answers >= 1 for n in host.robots
        ):
            with ArchiveStore(shard_dir(d, 1) / "archive.sqlite") as store:
                if store.counts("r2")["answer"] >= 1:
                    stop.set()

    first = run_swarm(config, d, progress=None, processes=2, stop=stop, on_step=watch)
    assert stop.is_set() and not first.done
    before = answers()
    assert before["r2"] and min(map(len, before.values())) < 8, before  # the shard had begun
    assert first.answers == {r: len(v) for r, v in before.items()}
    # resumed (by the command line, which keeps the recorded processes) to the budget
    argv = ["run", "--resume", str(d), "--processes", "3", "--rerun", "none"]
    assert main(argv) == 0
    assert "ignored: --processes 3 (the run has 2" in capsys.readouterr().err
    after = answers()
    for r in ("r0", "r1", "r2"):
        assert after[r][: len(before[r])] == before[r]  # every stored answer kept, in order
        assert len(after[r]) == len(set(after[r])) == 8  # none twice: exactly the budget
    with open(d / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert sorted((r["robot"], int(r["query"])) for r in rows) == [
        (f"r{i}", q) for i in range(3) for q in range(1, 9)
    ]
    # the library refuses a resume with another number of processes
    with pytest.raises(ValueError, match="was run with processes=2; .* got 1"):
        run_swarm(config, d, progress=None)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--processes", "4"], "processes must be at most the run's 3 robots"),
        (["--processes", "2", "--user", "u", "--password", "p"], "start them yourself"),
    ],
)
def test_processes_that_cannot_be_are_refused_before_any_file(tmp_path, capsys, extra, message):
    from swarm.cli import main

    argv = ["run", "arena", "--robots", "3", "--out", str(tmp_path / "run"), *extra]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.timeout(60)
def test_a_run_directory_in_use_by_another_process_is_refused(tmp_path, capsys):
    import os

    from swarm.cli import main
    from swarm.nodes.run import RunDirLock

    config = RunConfig(teachers=["oracle"], **{**TINY, "queries": 1})
    assert run_swarm(config, tmp_path / "run", progress=None).done
    held = f"is in use by another process (pid {os.getpid()})"
    with RunDirLock(tmp_path / "run"):  # as a run still running would hold it
        with pytest.raises(ValueError, match=re.escape(held)):
            run_swarm(config, tmp_path / "run", progress=None)
        before = sorted(p.name for p in (tmp_path / "run").iterdir())
        assert main(["run", "--resume", str(tmp_path / "run")]) == 2  # default: a recording
        assert held in capsys.readouterr().err
        assert sorted(p.name for p in (tmp_path / "run").iterdir()) == before  # no file added
    # released with the process's hold: the resume goes ahead
    assert run_swarm(config, tmp_path / "run", progress=None).done


@pytest.mark.timeout(120)
def test_a_two_process_run_resumed_with_a_larger_budget_continues_every_robot(tmp_path):
    d = tmp_path / "run"
    config = RunConfig(teachers=["oracle"], **{**TINY, "queries": 2})
    assert run_swarm(config, d, progress=None, processes=2).done
    more = RunConfig(teachers=["oracle"], **{**TINY, "queries": 3})
    summary = run_swarm(more, d, progress=None, processes=2)
    assert summary.done and summary.answers == {"r0": 3, "r1": 3, "r2": 3}
    # a processes value the run was not made with is refused, naming both
    with pytest.raises(ValueError, match="was run with processes=2; .* processes=2, got 3"):
        run_swarm(more, d, progress=None, processes=3)
