"""Tests of teachers.node: the teacher node's acceptance rules, the pool and the human teacher."""

from __future__ import annotations

import dataclasses
import re
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import scenarios
from protocol import keys
from protocol.bus import InMemoryBus, InMemoryHub
from protocol.codec import decode, encode, msg_to_demo
from protocol.messages import Answer, AnswerBatch, DemonstrationMsg, Query, QueryBatch
from teachers import Oracle, SimulatedTeacher
from teachers.base import Teacher
from teachers.node import (
    HumanTeacher,
    TeacherNode,
    TeacherPool,
    TeacherQuit,
    describe_demonstration,
)

S = "s1"
ARENA = scenarios.get("arena")
# both robots in the corner zone [0, 0.3]^2 at every step: zones_both = 1, utility 1.05
GOOD = DemonstrationMsg(
    policy="good",
    descriptor=[1.0, 0.0],
    dt=0.1,
    tracks=[[[0.1, 0.1, 0.0], [0.2, 0.1, 0.0]], [[0.1, 0.2, 0.0], [0.1, 0.2, 0.0]]],
)
# both outside every zone: utility 0
BAD = DemonstrationMsg(
    policy="bad",
    descriptor=[0.0, 1.0],
    dt=0.1,
    tracks=[[[0.5, 0.2, 0.0], [0.5, 0.2, 0.0]], [[0.5, 0.2, 0.0], [0.5, 0.2, 0.0]]],
)


def query(
    qid="q0-0", robot="r1", teacher="alice", a=GOOD, b=BAD, sent_at=1000.0, scenario="arena"
) -> Query:
    return Query(
        query_id=qid,
        robot=robot,
        teacher=teacher,
        scenario=scenario,
        iteration=0,
        sent_at=sent_at,
        deadline_s=10.0,
        a=a,
        b=b,
    )


class Net:
    def __init__(self, now: float = 1001.0) -> None:
        self.hub = InMemoryHub()
        self.teacher_bus = InMemoryBus(self.hub)
        self.robot_bus = InMemoryBus(self.hub)
        self.answers: list[tuple[str, Answer | AnswerBatch]] = []
        self.robot_bus.subscribe(
            "swarm/s1/answer/*/*",
            lambda k, p: self.answers.append((k, decode(p, (Answer, AnswerBatch)))),
        )
        self.now = now
        oracle = SimulatedTeacher("alice", ARENA.utility, Oracle(), seed=0)
        self.node = TeacherNode(
            self.teacher_bus, S, oracle, scenario="arena", clock=lambda: self.now
        ).start()

    def put(self, q: Query | QueryBatch | bytes, key: str | None = None) -> None:
        payload = q if isinstance(q, bytes) else encode(q)
        robot = "r1" if isinstance(q, bytes) else q.robot
        self.robot_bus.publish(key or keys.query(S, "alice", robot), payload)

    def close(self) -> None:
        self.node.stop()
        self.teacher_bus.close()
        self.robot_bus.close()


@pytest.fixture
def net():
    n = Net()
    yield n
    n.close()


def test_declares_liveliness_after_subscribing_and_withdraws_it(net):
    assert net.hub.alive_keys() == ["swarm/s1/alive/teacher/alice"]
    net.node.stop()
    assert net.hub.alive_keys() == []


def test_answers_a_valid_query_once_with_the_oracle_verdict(net):
    net.put(query())
    net.put(query(qid="q0-1", a=BAD, b=GOOD))
    assert net.node.poll(0) == 2
    assert [(k, a.query_id, a.verdict) for k, a in net.answers] == [
        ("swarm/s1/answer/r1/alice", "q0-0", "a"),
        ("swarm/s1/answer/r1/alice", "q0-1", "b"),
    ]
    assert net.answers[0][1].answered_at == 1001.0
    net.put(query())  # the same query again: a duplicate
    assert net.node.poll(0) == 0
    assert len(net.answers) == 2 and net.node.rejected == {"r1": 1}
    assert net.node.answered_by_robot == {"r1": 2}


@pytest.mark.parametrize(
    ("q", "key", "why"),
    [
        (query(teacher="bob"), None, "Query.teacher 'bob' is not 'alice'"),
        (query(robot="r2"), "swarm/s1/query/alice/r1", "Query.robot 'r2' disagrees"),
        (query(sent_at=900.0), None, "stale query"),
        (query(scenario="maze"), None, "this teacher judges 'arena'"),
    ],
)
def test_rejects_what_section_7_refuses(net, q, key, why):
    net.put(q, key)
    assert net.node.poll(0) == 0
    assert net.answers == [] and net.node.n_rejected == 1
    assert why in net.node.last_error


#: random bytes, and a valid query with one byte changed
QUERY_PAYLOADS = st.one_of(
    st.binary(max_size=200),
    st.builds(
        lambda b, i, x: b[:i] + bytes([x]) + b[i + 1 :],
        st.just(encode(query())),
        st.integers(0, 400),
        st.integers(0, 255),
    ),
)


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(payload=QUERY_PAYLOADS)
def test_random_and_mutated_payloads_never_crash_and_are_counted(net, payload):
    before = net.node.n_rejected + net.node.answered
    net.put(payload)
    net.node.poll(0)
    # a mutation may still be a valid, new query (answered); everything else is rejected
    assert net.node.n_rejected + net.node.answered == before + 1


def test_pool_serves_several_teachers_from_one_inbox():
    hub = InMemoryHub()
    tb, rb = InMemoryBus(hub), InMemoryBus(hub)
    got = []
    rb.subscribe("swarm/s1/answer/r1/*", lambda k, p: got.append(k))
    teachers = [SimulatedTeacher(t, ARENA.utility, Oracle(), seed=0) for t in ("alice", "bob")]
    pool = TeacherPool(tb, S, teachers).start()
    try:
        now = time.time()
        rb.publish(keys.query(S, "bob", "r1"), encode(query(teacher="bob", sent_at=now)))
        rb.publish(keys.query(S, "alice", "r1"), encode(query(sent_at=now)))
        assert pool.poll(0) == 2
        assert got == ["swarm/s1/answer/r1/bob", "swarm/s1/answer/r1/alice"]
        assert pool.answered == {"alice": 1, "bob": 1}
        with pytest.raises(ValueError, match="unique"):
            TeacherPool(tb, S, teachers + teachers[:1])
    finally:
        pool.stop()
        tb.close()
        rb.close()


def test_describe_demonstration_hand_computed():
    demo = msg_to_demo(
        DemonstrationMsg(
            policy="p7",
            descriptor=[0.5, 0.2, 0.3],
            dt=0.5,
            tracks=[[[0.0, 0.0, 0.0], [0.3, 0.4, 0.0], [0.3, 0.0, 0.0]]],
            summary={"zones_both": 2.0},
        ),
        "arena",
    )
    text = describe_demonstration(demo, "a")
    assert text.splitlines()[0] == "[a] policy p7: 1 robot(s), 2 steps (1.0 s)"
    assert "travelled 0.90 m, net 0.30 m, from (0.00, 0.00) to (0.30, 0.00)" in text
    assert "zones_both = 2" in text
    assert "largest descriptor bins: bin 0: 50%, bin 2: 30%, bin 1: 20%" in text
    weights = dataclasses.replace(demo, descriptor=np.array([0.5, -2.0, 1.25, 0.0]))
    text = describe_demonstration(weights, "b")
    assert "descriptor: 4 values, not a histogram; largest: [2] 1.25, [0] 0.5, [3] 0" in text


def test_human_teacher_reads_keys_until_a_valid_one():
    lines = iter(["x", " B ", "=", "s", "a", "q"])
    shown, written = [], []
    human = HumanTeacher(
        "ann",
        read=lambda prompt: next(lines),
        write=written.append,
        show=lambda a, b: shown.append((a.policy, b.policy)),
    )
    a, b = msg_to_demo(GOOD, "arena"), msg_to_demo(BAD, "arena")
    assert [human.judge(a, b) for _ in range(4)] == ["b", "tie", "skip", "a"]
    assert "expected one of a, b, =, s, q; got 'x'" in written
    assert shown == [("good", "bad")] * 4
    with pytest.raises(TeacherQuit):
        human.judge(a, b)


def test_human_teacher_asks_again_after_bytes_that_are_not_text():
    # input() raises UnicodeDecodeError (a ValueError) on such bytes; the node would have
    # refused the query as one that "cannot be judged", with nothing said to the person
    lines = iter([b"\xff".decode, "a"])

    def read(prompt):
        line = next(lines)
        return line if isinstance(line, str) else line()

    written = []
    human = HumanTeacher("ann", read=read, write=written.append)
    assert human.judge(msg_to_demo(GOOD, "arena"), msg_to_demo(BAD, "arena")) == "a"
    assert "expected one of a, b, =, s, q; got bytes that are not text" in written


def test_human_teacher_quits_at_end_of_input_and_survives_a_broken_viewer():
    def eof(prompt):
        raise EOFError

    def broken(a, b):
        raise RuntimeError("viewer down")

    human = HumanTeacher("ann", read=eof, write=lambda s: None, show=broken)
    with pytest.raises(TeacherQuit):
        human.judge(msg_to_demo(GOOD, "arena"), msg_to_demo(BAD, "arena"))


def test_node_refuses_a_non_teacher_and_a_bad_id():
    bus = InMemoryBus()
    try:
        with pytest.raises(ValueError, match="teacher must be a Teacher"):
            TeacherNode(bus, S, object())  # type: ignore[arg-type]
        with pytest.raises(ValueError, match=re.escape("teacher must be a key chunk")):
            TeacherNode(bus, S, HumanTeacher("a b"))
    finally:
        bus.close()


def test_oracle_utilities_of_the_fixture_demonstrations():
    assert ARENA.utility(msg_to_demo(GOOD, "arena")) == pytest.approx(1.05)
    assert ARENA.utility(msg_to_demo(BAD, "arena")) == 0.0
    assert np.isfinite(ARENA.utility(msg_to_demo(GOOD, "arena")))


# -- the batch extension ------------------------------------------------------------------------


def batch(*qs: Query, robot: str = "r1", teacher: str = "alice") -> QueryBatch:
    return QueryBatch(robot=robot, teacher=teacher, queries=list(qs))


def test_a_query_batch_is_answered_in_one_answer_batch_query_by_query(net):
    net.put(batch(query(), query(qid="q0-1", a=BAD, b=GOOD), query(qid="q0-2", sent_at=900.0)))
    assert net.node.poll(0) == 2
    ((key, sent),) = net.answers
    assert key == "swarm/s1/answer/r1/alice" and type(sent) is AnswerBatch
    assert (sent.robot, sent.teacher) == ("r1", "alice")
    assert [(a.query_id, a.verdict, a.answered_at) for a in sent.answers] == [
        ("q0-0", "a", 1001.0),
        ("q0-1", "b", 1001.0),
    ]
    assert net.node.rejected == {"r1": 1} and "stale query 'q0-2'" in net.node.last_error
    assert net.node.answered == 2 and net.node.answered_by_robot == {"r1": 2}
    # the same batch again: two duplicates and the stale one, nothing sent
    net.put(batch(query(), query(qid="q0-1", a=BAD, b=GOOD), query(qid="q0-2", sent_at=900.0)))
    assert net.node.poll(0) == 0 and len(net.answers) == 1 and net.node.rejected == {"r1": 4}
    # a v1 query is still answered with a v1 answer
    net.put(query(qid="q0-3"))
    assert net.node.poll(0) == 1 and type(net.answers[-1][1]) is Answer


@pytest.mark.parametrize(
    ("msg", "key", "why"),
    [
        (
            batch(query(teacher="bob"), teacher="bob"),
            None,
            "QueryBatch.teacher 'bob' is not 'alice'",
        ),
        (batch(query()), "swarm/s1/query/alice/r2", "QueryBatch.robot 'r1' disagrees"),
    ],
)
def test_a_query_batch_whose_envelope_section_7_refuses_is_refused_whole(net, msg, key, why):
    net.put(msg, key)
    assert net.node.poll(0) == 0
    assert net.answers == [] and net.node.n_rejected == 1 and why in net.node.last_error
    net.put(batch(query()))  # nothing was remembered: the same query, properly sent, is answered
    assert net.node.poll(0) == 1


def _raw(msg):
    import msgspec

    return msgspec.msgpack.decode(encode(msg))


@pytest.mark.parametrize(
    ("mutate", "why"),
    [
        (lambda m: m["queries"][1].update(robot="r2"), "every Query of the batch must be between"),
        (lambda m: m["queries"][1].update(query_id="q0-0"), "repeats query_id 'q0-0'"),
        (lambda m: m["queries"][0]["a"]["descriptor"].__setitem__(0, float("inf")), "finite"),
        (lambda m: m["queries"][0].update(kind="answer"), "invalid query_batch message"),
        (lambda m: m.update(queries=[]), "got length 0"),
    ],
)
def test_a_malformed_query_batch_is_refused_whole(net, mutate, why):
    import msgspec

    m = _raw(batch(query(), query(qid="q0-1")))
    mutate(m)
    net.put(msgspec.msgpack.encode(m))
    assert net.node.poll(0) == 0
    assert net.answers == [] and net.node.rejected == {"r1": 1} and why in net.node.last_error


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_mutated_query_batches_never_crash_and_every_query_is_counted(net, data):
    payload = bytearray(encode(batch(query(qid="b0"), query(qid="b1", a=BAD, b=GOOD))))
    for _ in range(data.draw(st.integers(1, 2))):
        i = data.draw(st.integers(0, len(payload) - 1))
        payload[i] ^= data.draw(st.integers(1, 255))
    before = net.node.n_rejected + net.node.answered
    sent_before = len(net.answers)
    net.put(bytes(payload))
    net.node.poll(0)
    # rejected whole (1), or each of its (up to 2) queries answered or rejected
    assert 1 <= net.node.n_rejected + net.node.answered - before <= 2
    assert len(net.answers) - sent_before <= 1
    assert net.teacher_bus.callback_errors == 0 and net.robot_bus.callback_errors == 0


@pytest.mark.parametrize("in_callback", [False, True])
def test_max_answers_holds_within_one_poll_and_one_batch(in_callback):
    """Five queries and a batch of two queued before one poll, a budget of 3: three answers
    are sent (the batch's first verdict included), then the teacher quits; before, a poll
    answered everything queued and the budget was checked only after it."""
    hub = InMemoryHub()
    tb, rb = InMemoryBus(hub), InMemoryBus(hub)
    got: list[str] = []

    def on_answer(k: str, p: bytes) -> None:
        m = decode(p, (Answer, AnswerBatch))
        got.extend(a.query_id for a in (m.answers if isinstance(m, AnswerBatch) else [m]))

    rb.subscribe("swarm/s1/answer/r1/*", on_answer)
    oracle = SimulatedTeacher("alice", ARENA.utility, Oracle(), seed=0)
    node = TeacherNode(
        tb, S, oracle, clock=lambda: 1001.0, max_answers=3, answer_in_callback=in_callback
    ).start()
    try:
        for i in range(2):
            rb.publish(keys.query(S, "alice", "r1"), encode(query(qid=f"q0-{i}")))
        rb.publish(
            keys.query(S, "alice", "r1"), encode(batch(query(qid="q0-2"), query(qid="q0-3")))
        )
        rb.publish(keys.query(S, "alice", "r1"), encode(query(qid="q0-4")))
        with pytest.raises(TeacherQuit, match="alice gave its 3 answers"):
            node.poll(0)
        assert got == ["q0-0", "q0-1", "q0-2"] and node.answered == 3
    finally:
        node.stop()
        tb.close()
        rb.close()
    with pytest.raises(ValueError, match=re.escape("max_answers must be an integer >= 1 or None")):
        TeacherNode(tb, S, oracle, max_answers=0)


def test_a_teacher_quitting_mid_batch_still_sends_the_verdicts_it_gave():
    hub = InMemoryHub()
    tb, rb = InMemoryBus(hub), InMemoryBus(hub)
    got = []
    rb.subscribe("swarm/s1/answer/r1/*", lambda k, p: got.append(decode(p, AnswerBatch)))
    lines = iter(["a", "q"])
    human = HumanTeacher("alice", read=lambda prompt: next(lines), write=lambda s: None)
    node = TeacherNode(tb, S, human, clock=lambda: 1001.0).start()
    try:
        rb.publish(keys.query(S, "alice", "r1"), encode(batch(query(), query(qid="q0-1"))))
        with pytest.raises(TeacherQuit):
            node.poll(0)
        ((sent,),) = [b.answers for b in got]
        assert (sent.query_id, sent.verdict) == ("q0-0", "a") and node.answered == 1
    finally:
        node.stop()
        tb.close()
        rb.close()


@pytest.mark.parametrize(
    ("key", "claimed", "why"),
    [
        ("swarm/s2/query/alice/r1", "r1", "query of swarm 's2'"),
        ("swarm/s1/query/bob/r1", "r1", "is not a query for teacher 'alice'"),
        ("swarm/s1/answer/r1/alice", "r1", "is not a query for teacher 'alice'"),
        ("swarm/s1/query/alice/r 1", "?", "bad key"),
        ("swarm/s1/query/alice/r1/x", "?", "bad key"),
        ("swarm/s1/query/alice/", "?", "bad key"),
    ],
)
def test_queries_under_another_key_are_refused(net, key, claimed, why):
    assert net.node.handle(key, encode(query()), 1001.0) is None
    assert net.node.rejected == {claimed: 1} and why in net.node.last_error
    assert net.answers == []
    # the same query under its own key is answered
    assert net.node.handle(keys.query(S, "alice", "r1"), encode(query()), 1001.0).verdict == "a"


class _Scripted(Teacher):
    """Answers from a script: a verdict, ``quit`` (raise TeacherQuit) or ``bad`` (not a verdict)."""

    def __init__(self, teacher_id: str, script: list[str]) -> None:
        self.teacher_id = teacher_id
        self.script = iter(script)

    def judge(self, a, b) -> str:
        step = next(self.script)
        if step == "quit":
            raise TeacherQuit("scripted")
        return "maybe" if step == "bad" else step


def _callback_net(script: list[str]):
    hub = InMemoryHub()
    tb, rb = InMemoryBus(hub), InMemoryBus(hub)
    got: list[Answer] = []
    rb.subscribe("swarm/s1/answer/r1/*", lambda k, p: got.append(decode(p, Answer)))
    node = TeacherNode(
        tb, S, _Scripted("alice", script), clock=lambda: 1001.0, answer_in_callback=True
    ).start()
    return tb, rb, node, got


def test_answer_in_callback_answers_on_arrival_and_poll_counts_what_was_sent():
    tb, rb, node, got = _callback_net(["a", "b", "tie"])
    try:
        key = keys.query(S, "alice", "r1")
        rb.publish(key, encode(query()))
        rb.publish(key, encode(query(qid="q0-1")))
        # answered inside the publish (the in-memory bus delivers synchronously), no poll
        assert [(a.query_id, a.verdict) for a in got] == [("q0-0", "a"), ("q0-1", "b")]
        assert node.poll(0) == 2 and node.poll(0) == 0
        rb.publish(key, encode(query()))  # a duplicate: rejected, as in the queued mode
        rb.publish(key, encode(batch(query(qid="q0-2"))))
        assert node.rejected == {"r1": 1} and node.answered == 3 and node.poll(0) == 1
        assert node.inbox.empty()
    finally:
        node.stop()
        tb.close()
        rb.close()


@pytest.mark.parametrize(
    ("script", "error", "match"),
    [(["a", "quit", "a"], TeacherQuit, "scripted"), (["a", "bad", "a"], ValueError, "maybe")],
)
def test_answer_in_callback_keeps_a_quit_or_error_for_poll_and_answers_nothing_more(
    script, error, match
):
    tb, rb, node, got = _callback_net(script)
    try:
        key = keys.query(S, "alice", "r1")
        for i in range(3):
            rb.publish(key, encode(query(qid=f"q0-{i}")))
        assert [a.query_id for a in got] == ["q0-0"] and node.answered == 1
        assert tb.callback_errors == 0 and node.quit_event.is_set()
        with pytest.raises(error, match=match):
            node.poll(0)
        with pytest.raises(error, match=match):  # and again: the node stays stopped
            node.poll(0)
        if error is TeacherQuit:
            node.run(threading.Event())  # returns at once: the teacher quit
    finally:
        node.stop()
        tb.close()
        rb.close()


def test_answer_in_callback_refuses_a_human_and_serves_a_pool():
    hub = InMemoryHub()
    tb, rb = InMemoryBus(hub), InMemoryBus(hub)
    with pytest.raises(ValueError, match="HumanTeacher"):
        TeacherNode(tb, S, HumanTeacher("alice"), answer_in_callback=True)
    got = []
    rb.subscribe("swarm/s1/answer/r1/*", lambda k, p: got.append(k))
    pool = TeacherPool(
        tb, S, [_Scripted("alice", ["a", "quit"]), _Scripted("bob", ["b"])], answer_in_callback=True
    ).start()
    try:
        now = time.time()
        rb.publish(keys.query(S, "bob", "r1"), encode(query(teacher="bob", sent_at=now)))
        rb.publish(keys.query(S, "alice", "r1"), encode(query(sent_at=now)))
        assert got == ["swarm/s1/answer/r1/bob", "swarm/s1/answer/r1/alice"]
        assert pool.poll(0) == 2 and pool.answered == {"alice": 1, "bob": 1}
        rb.publish(keys.query(S, "alice", "r1"), encode(query(qid="q0-1", sent_at=now)))  # quits
        pool.run(threading.Event())  # returns: a teacher quit (stop was never set)
        q = query(qid="q0-1", teacher="bob", sent_at=now)
        rb.publish(keys.query(S, "bob", "r1"), encode(q))
        assert len(got) == 2 and pool.answered == {"alice": 1, "bob": 1}  # the pool stopped
    finally:
        pool.stop()
        tb.close()
        rb.close()


@settings(max_examples=200, deadline=None)
@given(payload=QUERY_PAYLOADS)
def test_answer_in_callback_survives_random_and_mutated_payloads(payload):
    # the verdict script is long enough for every valid mutation; a bad payload must neither
    # raise out of the callback (publish returns) nor answer, only count a rejection
    tb, rb, node, got = _callback_net(["a"] * 4)
    try:
        rb.publish(keys.query(S, "alice", "r1"), payload)
        assert node.n_rejected + node.answered == 1
        assert len(got) == node.answered
        node.poll(0)  # no error was kept for the loop
    finally:
        node.stop()
        tb.close()
        rb.close()


def test_a_person_answering_after_the_deadline_is_told_the_answer_was_not_sent():
    hub = InMemoryHub()
    tb, rb = InMemoryBus(hub), InMemoryBus(hub)
    got, said = [], []
    rb.subscribe("swarm/s1/answer/r1/*", lambda k, p: got.append(p))
    now = [1001.0]

    def slow_read(prompt):
        now[0] = 1013.5  # the person thinks for 12.5 s; the deadline was 1010
        return "a"

    human = HumanTeacher("alice", read=slow_read, write=said.append)
    node = TeacherNode(tb, S, human, clock=lambda: now[0]).start()
    try:
        rb.publish(keys.query(S, "alice", "r1"), encode(query()))
        node.poll(0)
        assert got == [] and node.late == 1 and node.answered == 0
        assert said[-1].startswith("too late: the deadline of query q0-0 passed 3.5 s before")
    finally:
        node.stop()
        tb.close()
        rb.close()


def test_robot_presence_says_when_a_teacher_waits_for_nobody():
    from teachers.node import RobotPresence

    hub = InMemoryHub()
    now = [0.0]
    presence = RobotPresence(InMemoryBus(hub), "s0", wait_s=3.0, clock=lambda: now[0]).start()
    assert presence.news() is None  # not yet: robots may still be coming
    now[0] = 3.0
    assert presence.news() == (
        "no robot of swarm s0 is up yet: waiting (is --swarm-id s0 the swarm's, and is it still "
        "running?)"
    )
    assert presence.news() is None  # said once
    robots = InMemoryBus(hub)
    r0 = robots.declare_liveliness(keys.alive_robot("s0", "r0"))
    r1 = robots.declare_liveliness(keys.alive_robot("s0", "r1"))
    other = robots.declare_liveliness(keys.alive_robot("s1", "r9"))  # another swarm's
    assert presence.news() == "2 robot(s) of swarm s0 up: r0, r1"
    r0.close()
    assert presence.news() is None  # r1 is still up
    r1.close()
    assert presence.news() == (
        "no robot of swarm s0 is up any more: waiting for robots (Ctrl-C leaves)"
    )
    assert presence.news() is None
    robots.declare_liveliness(keys.alive_robot("s0", "r2"))
    assert presence.news() == "1 robot(s) of swarm s0 up: r2"
    other.close()
    presence.stop()


def test_robot_presence_sees_robots_that_were_up_before_it():
    from teachers.node import RobotPresence

    hub = InMemoryHub()
    InMemoryBus(hub).declare_liveliness(keys.alive_robot("s0", "r0"))
    presence = RobotPresence(InMemoryBus(hub), "s0", clock=lambda: 0.0).start()
    assert presence.up == {"r0"} and presence.news() == "1 robot(s) of swarm s0 up: r0"
    presence.stop()


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the maze's arithmetic on 1e300 m
def test_a_query_the_teacher_cannot_judge_is_refused_and_the_pool_serves_on():
    """Tracks of 1e300 m are finite, so valid on the wire, but the maze's hidden utility is NaN
    on them and a simulated teacher refuses to judge a NaN (ValueError). That used to escape
    `handle` and end the pool's loop, which serves every simulated teacher of a run, while
    their tokens stayed alive. Now: a rejection of that query, and the next one is answered."""
    maze = scenarios.get("maze")
    far = DemonstrationMsg(
        policy="far", descriptor=[0.5, 0.5], dt=0.1, tracks=[[[1e300, 1e300, 0.0]]]
    )
    near = DemonstrationMsg(
        policy="near", descriptor=[0.5, 0.5], dt=0.1, tracks=[[[0.5, 0.5, 0.0]]]
    )
    teacher = SimulatedTeacher("alice", maze.utility, Oracle(), seed=0)
    with pytest.raises(ValueError, match="must be finite, got nan"):
        teacher.judge(msg_to_demo(far, "maze"), msg_to_demo(near, "maze"))
    hub = InMemoryHub()
    tb, rb = InMemoryBus(hub), InMemoryBus(hub)
    got: list[Answer] = []
    rb.subscribe("swarm/s1/answer/r1/*", lambda k, p: got.append(decode(p, Answer)))
    pool = TeacherPool(tb, S, [teacher], scenario="maze").start()
    try:
        key = keys.query(S, "alice", "r1")
        rb.publish(key, encode(query(qid="q0-0", a=far, b=near, scenario="maze", sent_at=1e10)))
        rb.publish(key, encode(query(qid="q0-1", a=near, b=near, scenario="maze", sent_at=1e10)))
        assert pool.poll(0) == 1
        node = pool.nodes["alice"]
        assert [a.query_id for a in got] == ["q0-1"] and node.rejected == {"r1": 1}
        assert "'q0-0' cannot be judged: utility of demonstration 'far'" in node.last_error
        rb.publish(key, encode(query(qid="q0-0", a=near, b=near, scenario="maze", sent_at=1e10)))
        assert pool.poll(0) == 0 and node.rejected == {"r1": 2}  # remembered: a duplicate
    finally:
        pool.stop()
        tb.close()
        rb.close()
