"""Calibration queries through a robot node (IBPS ``calibration > 0``) on the in-memory bus:
routing, the window, the budget, dropping on deadline or departure, the archive and resume."""

from __future__ import annotations

import sqlite3
import time

import numpy as np
import pytest

from protocol import keys
from protocol.bus import InMemoryBus, InMemoryHub
from protocol.codec import decode, encode
from protocol.messages import Answer, Query, Status
from swarm.learners.harness import make_learner, make_teacher
from swarm.learners.problem import PolicySearchProblem
from swarm.nodes.robot import TOKEN_GRACE_S, LearnerBrain, RobotHost, RobotNode
from swarm.nodes.store import ArchiveStore
from teachers.node import TeacherPool
from tests.swarm.test_robot_node import SC, Clock, learner_node

S = "s1"


def ibps_node(max_queries: int, calibration: float = 0.5, rid: str = "r1") -> RobotNode:
    learner = make_learner(
        "ibps", n_particles=300, popsize=4, generations=1, calibration=calibration
    )
    return learner_node(learner, rid, max_queries)


class Net:
    """One robot host on an in-memory bus; the test plays the teachers on another bus."""

    def __init__(self, tmp_path, node: RobotNode) -> None:
        self.hub = InMemoryHub()
        self.bus = InMemoryBus(self.hub)
        self.other = InMemoryBus(self.hub)
        self.clock = Clock()
        self.store = ArchiveStore(tmp_path / "archive.sqlite")
        node.incarnation = self.store.begin_incarnation(node.robot_id)
        self.node = node
        self.host = RobotHost(self.bus, S, [node], self.store, gossip=False, clock=self.clock)
        self.host.start()
        self.queries: list[Query] = []
        self.other.subscribe(
            "swarm/s1/query/*/*", lambda k, p: self.queries.append(decode(p, Query))
        )
        self.tokens = {}

    def teacher(self, tid: str) -> None:
        self.tokens[tid] = self.other.declare_liveliness(keys.alive_teacher(S, tid))

    def answer(self, q: Query, verdict: str = "a", teacher: str | None = None) -> None:
        teacher = teacher or q.teacher
        ans = Answer(
            query_id=q.query_id,
            robot=q.robot,
            teacher=teacher,
            verdict=verdict,
            answered_at=self.clock.t,
        )
        self.other.publish(keys.answer(S, q.robot, teacher), encode(ans))

    def answer_first_then_calibration(self, verdict: str = "a") -> tuple[Query, Query]:
        """Answer the one query sent so far; return it and the calibration query it brought."""
        (first,) = self.queries
        self.answer(first, verdict)
        self.host.step(0)
        (cal,) = self.open_calibration()
        return first, cal

    def open_calibration(self) -> list[Query]:
        """The open queries whose pair is a calibration pair, as sent."""
        ids = {qid for qid, q in self.node.open.items() if q.pair.calibration_teacher is not None}
        return [q for q in self.queries if q.query_id in ids]

    def close(self) -> None:
        self.host.stop()
        self.bus.close()
        self.other.close()
        self.store.close()


@pytest.fixture
def net(tmp_path):
    n = Net(tmp_path, ibps_node(max_queries=6))
    n.teacher("alice")
    n.teacher("bob")
    n.host.step(0)
    yield n
    n.close()


def test_a_counted_answer_brings_a_calibration_query_to_another_teacher(net):
    node, lrn = net.node, net.node.brain.learner
    (first,) = net.queries
    net.answer(first, "b")  # the teacher prefers the challenger (wire b)
    report = net.host.step(0)
    assert report.answers == 1 and report.sent == 2
    (cal,) = net.open_calibration()
    # the already answered pair, in the learner's order (challenger, incumbent) = wire (b, a)
    assert cal.teacher != first.teacher
    assert cal.a.descriptor == first.b.descriptor and cal.b.descriptor == first.a.descriptor
    assert lrn.calibration_pending_ is not None and lrn.calibration_pending_[0] == cal.teacher
    # the robot's own window (max_open 1) is full beside it: one normal query open
    assert len(node.open) == 2 and node.calibration_open
    net.answer(cal, "a")
    report = net.host.step(0)
    assert report.answers == 1
    assert lrn.n_calibrations_ == 1 and lrn.calibration_pending_ is None
    assert node.n_calibrations == 1 and node.n_answers == 2
    assert lrn.answers_ == {first.teacher: 1, cal.teacher: 1}
    events = net.store.events("r1")
    assert [e.calibration for e in events] == [False, True]
    assert events[1].teacher == cal.teacher and events[1].verdict == "a"
    np.testing.assert_array_equal(events[1].a_phi, np.asarray(first.b.descriptor))
    net.host._refresh_status(force=True)
    status = decode(node.status_bytes, Status)
    assert status.extra["calibrations"] == 1.0


def test_a_wrong_teacher_cannot_answer_a_calibration_query(net):
    first, cal = net.answer_first_then_calibration()
    net.answer(cal, "a", teacher=first.teacher)  # under the other teacher's key
    report = net.host.step(0)
    assert report.answers == 0 and report.rejected == 1
    assert net.node.rejections == {first.teacher: 1}
    assert net.node.brain.learner.calibration_pending_ is not None
    assert net.node.n_calibrations == 0


def test_a_calibration_query_whose_teacher_leaves_is_dropped_not_reassigned(net):
    node, lrn = net.node, net.node.brain.learner
    _, cal = net.answer_first_then_calibration()
    normal = [q for q in node.open.values() if q.pair.calibration_teacher is None]
    net.tokens.pop(cal.teacher).close()
    net.host.step(0)  # the token's grace: the queries stay open
    net.clock.t += TOKEN_GRACE_S
    report = net.host.step(0)
    assert report.reassigned >= 1
    assert not node.calibration_open and lrn.calibration_pending_ is None
    # nothing of the calibration pair was asked again: every open query is a normal one
    assert all(q.pair.calibration_teacher is None for q in node.open.values())
    assert len(node.open) == 1 and len(normal) == 1


def test_a_calibration_query_past_its_deadline_is_dropped(net):
    node, lrn = net.node, net.node.brain.learner
    _, cal = net.answer_first_then_calibration()
    net.clock.t += 11.0  # past both deadlines
    net.host.step(0)
    assert lrn.calibration_pending_ is None
    assert cal.query_id not in node.open
    net.answer(cal, "a")  # too late: not open any more
    report = net.host.step(0)
    assert report.answers == 0 and report.rejected == 1
    assert node.n_calibrations == 0


@pytest.mark.parametrize("max_queries, calibrated", [(2, False), (3, True)])
def test_calibration_queries_count_against_the_budget(tmp_path, max_queries, calibrated):
    net = Net(tmp_path, ibps_node(max_queries=max_queries))
    try:
        net.teacher("alice")
        net.teacher("bob")
        net.host.step(0)
        for _ in range(10):
            open_now = [q for q in net.queries if q.query_id in net.node.open]
            if not open_now:
                break
            for q in open_now:
                net.answer(q, "a")
            net.host.step(0)
        node = net.node
        assert node.done and node.n_answers == max_queries and not node.open
        assert (node.n_calibrations > 0) == calibrated
        assert len(net.queries) == max_queries
    finally:
        net.close()


def test_an_april_robot_sends_no_calibration_query(tmp_path):
    learner = make_learner("april", popsize=4, generations=1)
    learner.start(PolicySearchProblem(SC, seed=0), np.random.default_rng(0))
    node = RobotNode("r1", LearnerBrain(learner, "arena"), swarm_id=S, max_queries=4)
    net = Net(tmp_path, node)
    try:
        net.teacher("alice")
        net.teacher("bob")
        net.host.step(0)
        for _ in range(3):
            (q,) = [q for q in net.queries if q.query_id in node.open]
            net.answer(q, "a")
            net.host.step(0)
        assert len(node.open) == 1 and node.n_calibrations == 0
    finally:
        net.close()


def test_resume_replays_calibration_answers(tmp_path):
    node = ibps_node(max_queries=8)
    net = Net(tmp_path, node)
    try:
        teachers = [
            make_teacher("oracle", SC, seed=0, teacher_id="alice"),
            make_teacher("random", SC, seed=1, teacher_id="bob"),
        ]
        pool = TeacherPool(net.other, S, teachers, scenario="arena").start()
        net.clock.t = time.time()
        while not net.host.done:
            net.host.step(0)
            net.clock.t = time.time()
            pool.poll(0)
        pool.stop()
        lrn = node.brain.learner
        constraints = lrn.archive_.constraints.copy()
        answers, n_cal = dict(lrn.answers_), lrn.n_calibrations_
        best = lrn.best_.theta.copy()
    finally:
        net.close()
    assert n_cal >= 2  # calibration 0.5 of 8 answers, one open at a time
    with ArchiveStore(tmp_path / "archive.sqlite") as store:
        assert sum(e.calibration for e in store.events("r1")) == n_cal
        again = ibps_node(max_queries=8)
        again.restore(store.events("r1"))
    lrn2 = again.brain.learner
    np.testing.assert_array_equal(lrn2.archive_.constraints, constraints)
    np.testing.assert_array_equal(lrn2.best_.theta, best)
    assert lrn2.answers_ == answers and lrn2.n_calibrations_ == n_cal
    assert again.n_calibrations == n_cal and again.n_answers == 8 and again.done
    assert lrn2.calibration_pending_ is None


def test_resume_of_a_calibration_answer_into_a_learner_without_calibration_fails_clearly(
    tmp_path,
):
    net = Net(tmp_path, ibps_node(max_queries=3))
    try:
        net.teacher("alice")
        net.teacher("bob")
        net.host.step(0)
        for _ in range(3):
            for q in [q for q in net.queries if q.query_id in net.node.open]:
                net.answer(q, "a")
            net.host.step(0)
        events = net.store.events("r1")
    finally:
        net.close()
    assert any(e.calibration for e in events)
    learner = make_learner("april", popsize=4, generations=1)
    learner.start(PolicySearchProblem(SC, seed=0), np.random.default_rng(0))
    node = RobotNode("r1", LearnerBrain(learner, "arena"), swarm_id=S, max_queries=3)
    with pytest.raises(ValueError, match="calibration answer .* has no calibration queries"):
        node.restore(events)


def test_a_calibration_pair_told_to_a_learner_without_calibration_fails_clearly():
    learner = make_learner("april", popsize=4, generations=1)
    learner.start(PolicySearchProblem(SC, seed=0), np.random.default_rng(0))
    brain = LearnerBrain(learner, "arena")
    pair = brain.next_pair()
    pair.calibration_teacher = "alice"
    with pytest.raises(ValueError, match="for 'alice' was answered but learner 'april' has no"):
        brain.tell(pair, "a", "alice")
    assert len(learner.archive_.constraints) == 0  # nothing was recorded
    assert brain.competence() == {}  # nor counted towards alice's agreement


def test_an_archive_written_before_the_calibration_column_opens_and_reads(tmp_path):
    path = tmp_path / "old.sqlite"
    db = sqlite3.connect(path)
    db.executescript(
        """
        CREATE TABLE incarnations (
            robot TEXT NOT NULL, n INTEGER NOT NULL, started_at REAL NOT NULL,
            PRIMARY KEY (robot, n));
        CREATE TABLE events (
            robot TEXT NOT NULL, seq INTEGER NOT NULL,
            kind TEXT NOT NULL CHECK (kind IN ('answer', 'gossip')),
            query_id TEXT NOT NULL, source TEXT NOT NULL, teacher TEXT NOT NULL,
            verdict TEXT NOT NULL CHECK (verdict IN ('a', 'b', 'tie', 'skip')),
            weight REAL NOT NULL, competence REAL, a_phi BLOB NOT NULL, b_phi BLOB NOT NULL,
            a_theta BLOB, b_theta BLOB, a_demo BLOB, b_demo BLOB, at REAL NOT NULL,
            PRIMARY KEY (robot, seq), UNIQUE (robot, source, query_id));
        CREATE TABLE metrics (
            robot TEXT NOT NULL, query INTEGER NOT NULL, row TEXT NOT NULL,
            PRIMARY KEY (robot, query));
        """
    )
    phi = np.array([0.25, 0.75]).tobytes()
    db.execute(
        "INSERT INTO events VALUES ('r1', 0, 'answer', 'q0-0', 'r1', 'alice', 'b', 1.0, NULL, "
        "?, ?, NULL, NULL, NULL, NULL, 5.0)",
        (phi, phi),
    )
    db.commit()
    db.close()
    from swarm.nodes.store import answer_event

    with ArchiveStore(path) as store:
        (old,) = store.events("r1")
        assert old.calibration is False and old.verdict == "b" and old.at == 5.0
        ev = answer_event(
            "r1", "q0-1", "bob", "a", np.zeros(2), np.ones(2), None, None, None, None, 6.0, True
        )
        (stored,) = store.commit([ev])
        assert stored.seq == 1
        assert [e.calibration for e in store.events("r1")] == [False, True]
