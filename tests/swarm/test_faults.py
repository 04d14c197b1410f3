"""Faults over real loopback sessions, each node its own process (`python -m swarm.cli`):
a teacher killed mid-query, a robot process SIGKILLed and resumed, the hub restarted."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarm.nodes.run import free_endpoint

CMD = [sys.executable, "-m", "swarm.cli"]
LEARN = ["--learner-params", "popsize=4,generations=1", "--set", "horizon=30"]


class Procs:
    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []

    def start(self, *args: str, wait_for: str | None = None, stdin=None) -> subprocess.Popen:
        p = subprocess.Popen(
            [*CMD, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=stdin, text=True
        )
        self.procs.append(p)
        if wait_for is not None:
            line = p.stdout.readline()
            assert wait_for in line, line + p.stdout.read() if p.poll() is not None else line
        return p

    def kill_all(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
            p.wait()


@pytest.fixture
def procs():
    ps = Procs()
    yield ps
    ps.kill_all()


def answers(db: Path, robot: str | None = None) -> list[tuple[str, str, str, str]]:
    if not db.exists():
        return []
    con = sqlite3.connect(db, timeout=10)
    try:
        q = "SELECT robot, query_id, teacher, verdict FROM events WHERE kind = 'answer'"
        return con.execute(q + " ORDER BY robot, seq").fetchall()
    except sqlite3.OperationalError:  # tables not created yet
        return []
    finally:
        con.close()


def wait_until(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.timeout(60)
def test_a_teacher_killed_mid_query_is_replaced(procs, tmp_path):
    ep = free_endpoint()
    procs.start("router", "--listen", ep, wait_for="router listening")
    # a human teacher that never types: it holds every query it gets until it is killed
    slow = procs.start(
        "teach",
        "--connect",
        ep,
        "--id",
        "slow",
        "--rerun",
        "none",
        wait_for="teacher slow up",
        stdin=subprocess.PIPE,
    )
    robots = procs.start(
        "robots",
        "--connect",
        ep,
        "--robots",
        "1",
        "--queries",
        "3",
        "--out",
        str(tmp_path),
        "--deadline",
        "30",
        *LEARN,
        wait_for="up",
    )
    fast = None
    time.sleep(1.0)  # the robot's first query goes to the only teacher alive: slow
    fast = procs.start(
        "teach",
        "--connect",
        ep,
        "--id",
        "fast",
        "--simulated",
        "oracle",
        "--scenario",
        "arena",
        wait_for="teacher fast up",
    )
    slow.kill()
    slow.wait()
    out, _ = robots.communicate(timeout=40)
    assert robots.returncode == 0, out
    assert "robots done: {'r0': 3} answers, 1 reassigned" in out
    assert [a[2] for a in answers(tmp_path / "archive.sqlite")] == ["fast"] * 3
    assert fast is not None


@pytest.mark.timeout(60)
def test_a_robot_process_killed_and_resumed_loses_and_repeats_nothing(procs, tmp_path):
    ep = free_endpoint()
    db = tmp_path / "archive.sqlite"
    procs.start("router", "--listen", ep, wait_for="router listening")
    procs.start(
        "teach",
        "--connect",
        ep,
        "--id",
        "alice",
        "--simulated",
        "expert",
        "--scenario",
        "arena",
        wait_for="teacher alice up",
    )
    robots = procs.start(
        "robots",
        "--connect",
        ep,
        "--robots",
        "2",
        "--queries",
        "24",
        "--out",
        str(tmp_path),
        *LEARN,
        wait_for="up",
    )
    assert wait_until(lambda: len(answers(db)) >= 6, 30)
    robots.kill()  # SIGKILL
    robots.wait()
    acknowledged = answers(db)
    resumed = procs.start(
        "robots",
        "--connect",
        ep,
        "--resume",
        str(tmp_path),
        wait_for="answers already in the archive",
    )
    out, _ = resumed.communicate(timeout=40)
    assert resumed.returncode == 0, out
    final = answers(db)
    for robot in ("r0", "r1"):
        before = [a for a in acknowledged if a[0] == robot]
        after = [a for a in final if a[0] == robot]
        assert after[: len(before)] == before  # every acknowledged answer kept, in order
        assert len(after) == 24  # none counted twice: exactly the budget
        assert len({a[1] for a in after}) == 24
    # the resumed process's queries are of a new incarnation
    assert {a[1].split("-")[0] for a in final} == {"q0", "q1"}


def decisions(db: Path) -> list[tuple[str, int, int]]:
    """``(robot, query, deployed)`` of every stored safe-deployment decision."""
    con = sqlite3.connect(db, timeout=10)
    try:
        q = "SELECT robot, query, deployed FROM deploy_decisions ORDER BY robot, query"
        return con.execute(q).fetchall()
    finally:
        con.close()


@pytest.mark.timeout(90)
def test_a_safely_deploying_robot_killed_and_resumed_keeps_its_decisions(procs, tmp_path):
    ep = free_endpoint()
    db = tmp_path / "archive.sqlite"
    deploy = ["--safe-deploy", "--deploy-params", "episodes=20,steps=5,bound=t"]
    procs.start("router", "--listen", ep, wait_for="router listening")
    procs.start(
        "teach", "--connect", ep, "--id", "alice", "--simulated", "oracle", "--scenario", "arena",
        wait_for="teacher alice up",
    )  # fmt: skip
    robots = procs.start(
        "robots", "--connect", ep, "--robots", "2", "--queries", "10", "--out", str(tmp_path),
        *LEARN, *deploy,
        wait_for="up",
    )  # fmt: skip
    assert wait_until(lambda: len(answers(db)) >= 6, 40)
    robots.kill()  # SIGKILL
    robots.wait()
    before = decisions(db)
    acknowledged = {r: sum(a[0] == r for a in answers(db)) for r in ("r0", "r1")}
    resumed = procs.start(
        "robots", "--connect", ep, "--resume", str(tmp_path),
        wait_for="answers already in the archive",
    )  # fmt: skip
    out, _ = resumed.communicate(timeout=60)
    assert resumed.returncode == 0, out
    final = decisions(db)
    assert set(before) <= set(final) and len(final) > len(before)  # kept, and more made
    con = sqlite3.connect(db)
    switches = dict(con.execute("SELECT robot, COUNT(*) FROM deployments GROUP BY robot"))
    con.close()
    for r in ("r0", "r1"):
        queries = [q for robot, q, _ in final if robot == r]
        # one decision per answer, none twice; only a decision not yet stored at the kill
        # (its answer committed in the same loop step) can be missing
        assert queries == sorted(set(queries)) and queries[-1] == 10
        assert set(range(acknowledged[r] + 1, 11)) <= set(queries)
        assert sum(dep for robot, _, dep in final if robot == r) == switches.get(r, 0)
    with open(tmp_path / "deploy_decisions.csv") as f:
        assert len(f.readlines()) == 1 + len(final)


def _running(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, exited but not yet reaped, does not)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in status


@pytest.mark.timeout(90)
def test_the_other_robot_processes_of_a_killed_run_stop_with_it(procs, tmp_path):
    run = procs.start(
        "run", "arena", "--robots", "2", "--processes", "2", "--teachers", "oracle",
        "--queries", "500", "--rerun", "none", "--out", str(tmp_path / "run"), *LEARN,
        wait_for="swarm s0: hub",
    )  # fmt: skip
    pid = None
    for _ in range(5):
        line = run.stdout.readline()
        if " in process " in line:
            pid = int(line.split(" in process ")[1].split()[0])
            break
    assert pid is not None and _running(pid)
    log = tmp_path / "run" / "shards" / "1" / "log.txt"
    assert wait_until(lambda: log.exists() and "up" in log.read_text(), 40)
    run.kill()  # SIGKILL: no chance to stop its children
    run.wait()
    # its robot process sees its standard input end, stores what it has and exits
    assert wait_until(lambda: not _running(pid), 30)
    assert "robots stopped" in log.read_text()


@pytest.mark.timeout(60)
def test_the_hub_restarted_on_its_port_and_the_run_continues(procs, tmp_path):
    ep = free_endpoint()
    db = tmp_path / "archive.sqlite"
    router = procs.start("router", "--listen", ep, wait_for="router listening")
    procs.start(
        "teach",
        "--connect",
        ep,
        "--id",
        "alice",
        "--simulated",
        "oracle",
        "--scenario",
        "arena",
        wait_for="teacher alice up",
    )
    robots = procs.start(
        "robots",
        "--connect",
        ep,
        "--robots",
        "2",
        "--queries",
        "30",
        "--out",
        str(tmp_path),
        "--deadline",
        "3",
        *LEARN,
        wait_for="up",
    )
    assert wait_until(lambda: len(answers(db)) >= 6, 30)
    router.kill()
    router.wait()
    during = len(answers(db))
    time.sleep(0.5)
    procs.start("router", "--listen", ep, wait_for="router listening")
    out, _ = robots.communicate(timeout=45)
    assert robots.returncode == 0, out
    final = answers(db)
    assert len(final) == 60 and len(final) > during
    assert len({(a[0], a[1]) for a in final}) == 60


@pytest.mark.timeout(60)
def test_a_person_can_leave_while_no_query_is_shown(procs):
    ep = free_endpoint()
    procs.start("router", "--listen", ep, wait_for="router listening")
    person = procs.start(
        "teach", "--connect", ep, "--id", "hana", "--rerun", "none",
        wait_for="teacher hana up",
        stdin=subprocess.PIPE,
    )  # fmt: skip
    person.stdin.write("a\n")  # not an answer: no query is shown
    person.stdin.flush()
    lines = [person.stdout.readline() for _ in range(2)]  # and the no-robot notice, 3 s on
    assert "no query is waiting for an answer: type q (and Enter) to leave\n" in lines, lines
    person.stdin.write("q\n")
    person.stdin.flush()
    out, _ = person.communicate(timeout=20)
    assert person.returncode == 0 and "teacher hana: 0 answers, 0 rejected" in out
