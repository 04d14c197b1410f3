"""Security on real sessions: user/password authentication and the generated access rules.

A router (in-process, mode router, tcp/127.0.0.1, users file and `acl_rules`) and client
sessions: a robot host as user ``r1``, teachers ``alice`` and ``bob``."""

from __future__ import annotations

import time

import pytest

import scenarios
from protocol import keys
from protocol.codec import encode
from protocol.config import acl_rules, session_config, write_users_file
from protocol.messages import Answer, AnswerBatch, DemonstrationMsg
from protocol.zenoh_bus import ZenohBus
from swarm.nodes.robot import FixedPairBrain, RobotHost, RobotNode
from swarm.nodes.run import RunConfig, build_robots, free_endpoint
from swarm.nodes.store import ArchiveStore
from teachers import Oracle, SimulatedTeacher
from teachers.node import TeacherNode

S = "s0"
USERS = {"alice": "alice-pw", "bob": "bob-pw", "r1": "r1-pw"}


@pytest.fixture
def hub(tmp_path):
    ep = free_endpoint()
    users = write_users_file(tmp_path / "users.txt", USERS)
    acl = acl_rules(S, teachers=["alice", "bob"], robots=["r1"])
    router = ZenohBus(session_config(mode="router", listen=[ep], users_file=users, acl=acl))
    opened = []

    def client(user=None, password=None):
        bus = ZenohBus(session_config(connect=[ep], user=user, password=password))
        opened.append(bus)
        return bus

    yield client
    for bus in reversed(opened):
        bus.close()
    router.close()


@pytest.mark.timeout(30)
@pytest.mark.parametrize(("user", "password"), [("alice", "wrong"), ("mallory", "x"), (None, None)])
def test_wrong_or_missing_credentials_cannot_connect(hub, user, password):
    with pytest.raises(ConnectionError):
        hub(user, password)


@pytest.mark.timeout(30)
def test_a_teacher_cannot_answer_under_another_teacher_s_key(hub, tmp_path):
    config = RunConfig(
        robots=1,
        robot_ids=["r1"],
        teachers=[],
        queries=1,
        swarm_id=S,
        learner_params={"popsize": 4, "generations": 1},
        scenario_overrides={"horizon": 30},
        deadline_s=20.0,
    )
    store = ArchiveStore(tmp_path / "archive.sqlite")
    robot_bus = hub("r1", "r1-pw")
    host = RobotHost(robot_bus, S, build_robots(config, store), store).start()
    alice_bus = hub("alice", "alice-pw")
    bob_bus = hub("bob", "bob-pw")
    # alice is alive but her node only queues queries: we answer by hand
    sc = scenarios.get("arena", horizon=30)
    alice = TeacherNode(alice_bus, S, SimulatedTeacher("alice", sc.utility, Oracle(), 0)).start()
    try:
        node = host.robots[0]
        end = time.monotonic() + 10
        while not node.open and time.monotonic() < end:
            host.step(0.05)
        (q,) = node.open.values()
        assert q.teacher == "alice"
        forged = Answer(
            query_id=q.query_id, robot="r1", teacher="alice", verdict="b", answered_at=time.time()
        )
        for _ in range(20):  # bob puts alice's answer under alice's key: the router drops it
            bob_bus.publish(keys.answer(S, "r1", "alice"), encode(forged))
            host.step(0.05)
        assert node.n_answers == 0 and store.events("r1") == [] and node.rejections == {}
        assert list(node.open) == [q.query_id]
        # bob's route to r1 works: under his own key the same answer arrives (and is rejected:
        # the query was sent to alice)
        own = Answer(
            query_id=q.query_id, robot="r1", teacher="bob", verdict="b", answered_at=time.time()
        )
        while not node.rejections and time.monotonic() < end + 5:
            bob_bus.publish(keys.answer(S, "r1", "bob"), encode(own))
            host.step(0.05)
        assert node.rejections.get("bob", 0) >= 1 and node.n_answers == 0
        # alice herself answers: accepted (the route works, only bob was denied)
        while node.n_answers == 0 and time.monotonic() < end + 10:
            alice.poll(0.05)
            host.step(0.05)
        assert node.n_answers == 1 and [e.teacher for e in store.events("r1")] == ["alice"]
    finally:
        alice.stop()
        host.stop()
        store.close()


@pytest.mark.timeout(30)
def test_the_access_rules_hold_for_answer_batches(hub, tmp_path):
    demo = DemonstrationMsg(policy="a", descriptor=[1.0], dt=0.1, tracks=[[[0.0, 0.0, 0.0]]])
    node = RobotNode(
        "r1",
        FixedPairBrain("arena", demo, demo, max_open=2),
        swarm_id=S,
        max_queries=2,
        deadline_s=20.0,
    )
    store = ArchiveStore(tmp_path / "archive.sqlite")
    host = RobotHost(hub("r1", "r1-pw"), S, [node], store, batch_queries=True).start()
    bob_bus = hub("bob", "bob-pw")
    sc = scenarios.get("arena", horizon=30)
    alice = TeacherNode(
        hub("alice", "alice-pw"), S, SimulatedTeacher("alice", sc.utility, Oracle(), 0)
    ).start()
    try:
        end = time.monotonic() + 10
        while len(node.open) < 2 and time.monotonic() < end:
            host.step(0.05)
        assert {q.teacher for q in node.open.values()} == {"alice"}
        forged = AnswerBatch(
            robot="r1",
            teacher="alice",
            answers=[
                Answer(
                    query_id=q, robot="r1", teacher="alice", verdict="b", answered_at=time.time()
                )
                for q in sorted(node.open)
            ],
        )
        for _ in range(20):  # bob's batch under alice's key: the router drops it
            bob_bus.publish(keys.answer(S, "r1", "alice"), encode(forged))
            host.step(0.05)
        assert node.n_answers == 0 and store.events("r1") == [] and node.rejections == {}
        while node.n_answers < 2 and time.monotonic() < end + 10:  # alice's own batch: accepted
            alice.poll(0.05)
            host.step(0.05)
        assert node.n_answers == 2 and [e.teacher for e in store.events("r1")] == ["alice"] * 2
    finally:
        alice.stop()
        host.stop()
        store.close()
