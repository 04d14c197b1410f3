"""Tests of swarm.nodes.robot on the in-memory bus: acceptance rules, commit-before-count,
reassignment, verdict convention, gossip, status, resume, and bad payloads."""

from __future__ import annotations

import hashlib
import math

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import scenarios
from protocol import keys
from protocol.bus import InMemoryBus, InMemoryHub
from protocol.codec import decode, encode
from protocol.errors import OversizedMessage
from protocol.messages import (
    Answer,
    AnswerBatch,
    DemonstrationMsg,
    Gossip,
    Query,
    QueryBatch,
    Status,
)
from swarm.learners.harness import make_learner, make_teacher
from swarm.learners.problem import PolicySearchProblem
from swarm.nodes.robot import (
    TOKEN_GRACE_S,
    FixedPairBrain,
    LearnerBrain,
    RobotHost,
    RobotNode,
    flip_verdict,
)
from swarm.nodes.run import RunConfig, build_robots, learner_stream
from swarm.nodes.store import ArchiveStore
from teachers.node import TeacherPool

S = "s1"
A = DemonstrationMsg(policy="a", descriptor=[0.5, 0.5], dt=0.1, tracks=[[[0.0, 0.0, 0.0]]])
B = DemonstrationMsg(policy="b", descriptor=[1.0, 0.0], dt=0.1, tracks=[[[1.0, 0.0, 0.0]]])
SC = scenarios.get("arena", horizon=30)


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


class Net:
    """A host with robots on one in-memory bus; teachers are tokens on another bus."""

    def __init__(self, tmp_path, nodes, gossip=True, batch=False) -> None:
        self.hub = InMemoryHub()
        self.bus = InMemoryBus(self.hub)
        self.other = InMemoryBus(self.hub)
        self.clock = Clock()
        self.store = ArchiveStore(tmp_path / "archive.sqlite")
        for n in nodes:
            n.incarnation = self.store.begin_incarnation(n.robot_id)
        self.host = RobotHost(
            self.bus, S, nodes, self.store, gossip=gossip, clock=self.clock, batch_queries=batch
        )
        self.host.start()
        self.queries: list[tuple[str, Query]] = []
        self.samples: list[tuple[str, Query | QueryBatch]] = []
        self.other.subscribe("swarm/s1/query/*/*", self._on_query)
        self.tokens = {}

    def _on_query(self, key: str, payload: bytes) -> None:
        msg = decode(payload, (Query, QueryBatch))
        self.samples.append((key, msg))
        self.queries.extend((key, q) for q in (msg.queries if type(msg) is QueryBatch else [msg]))

    def answer_batch(self, qs, verdicts="a", teacher=None, key=None) -> None:
        teacher = teacher or qs[0].teacher
        batch = AnswerBatch(
            robot=qs[0].robot,
            teacher=teacher,
            answers=[
                Answer(
                    query_id=q.query_id,
                    robot=q.robot,
                    teacher=teacher,
                    verdict=v,
                    answered_at=self.clock.t,
                )
                for q, v in zip(qs, verdicts * len(qs), strict=False)
            ],
        )
        self.other.publish(key or keys.answer(S, qs[0].robot, teacher), encode(batch))

    def teacher(self, tid: str) -> None:
        self.tokens[tid] = self.other.declare_liveliness(keys.alive_teacher(S, tid))

    def answer(self, q: Query, verdict="a", teacher=None, robot=None, key=None) -> None:
        teacher = teacher or q.teacher
        ans = Answer(
            query_id=q.query_id,
            robot=robot or q.robot,
            teacher=teacher,
            verdict=verdict,
            answered_at=self.clock.t,
        )
        self.other.publish(key or keys.answer(S, q.robot, teacher), encode(ans))

    def close(self) -> None:
        self.host.stop()
        self.bus.close()
        self.other.close()
        self.store.close()


def fixed_node(rid="r1", max_queries=5, max_open=1) -> RobotNode:
    return RobotNode(
        rid,
        FixedPairBrain("arena", A, B, max_open=max_open),
        swarm_id=S,
        max_queries=max_queries,
        deadline_s=10.0,
    )


def learner_node(learner, rid="r1", max_queries=5, index=0) -> RobotNode:
    """A robot on the arena (horizon 30) running ``learner``, started with seed ``index``."""
    learner.start(PolicySearchProblem(SC, seed=0), np.random.default_rng(index))
    return RobotNode(
        rid,
        LearnerBrain(learner, "arena"),
        swarm_id=S,
        max_queries=max_queries,
        deadline_s=10.0,
        truth=SC,
    )


def april_node(rid="r1", max_queries=5, index=0) -> RobotNode:
    return learner_node(make_learner("april", popsize=4, generations=1), rid, max_queries, index)


@pytest.fixture
def one(tmp_path):
    net = Net(tmp_path, [fixed_node()])
    net.teacher("alice")
    net.host.step(0)
    yield net
    net.close()


def test_flip_verdict():
    assert [flip_verdict(v) for v in ("a", "b", "tie", "skip")] == ["b", "a", "tie", "skip"]


def test_asks_a_live_teacher_and_accepts_its_answer_once(one):
    node = one.host.robots[0]
    assert [(k, q.teacher, q.query_id, q.a.policy, q.b.policy) for k, q in one.queries] == [
        ("swarm/s1/query/alice/r1", "alice", "q0-0", "a", "b")
    ]
    q = one.queries[0][1]
    assert q.sent_at == 1000.0 and q.deadline_s == 10.0
    one.answer(q, "b")
    one.answer(q, "b")  # duplicate, in the same batch
    report = one.host.step(0)
    assert report.answers == 1 and node.n_answers == 1
    assert node.answers == {"alice": 1} and node.rejections == {"alice": 1}
    assert [(e.query_id, e.teacher, e.verdict) for e in one.store.events("r1")] == [
        ("q0-0", "alice", "b")
    ]
    assert node.brain.told == 1
    # the next pair went out at once
    assert [q.query_id for _, q in one.queries] == ["q0-0", "q0-1"]
    one.answer(q, "b")  # a third copy, after the query closed
    one.host.step(0)
    assert node.rejections == {"alice": 2} and len(one.store.events("r1")) == 1


@pytest.mark.parametrize(
    ("kwargs", "claimed", "why"),
    [
        ({"teacher": "bob"}, "bob", "was sent to 'alice', not 'bob'"),
        ({"key": "swarm/s1/answer/r1/bob"}, "bob", "Answer.teacher 'alice' disagrees"),
        ({"robot": "r2"}, "alice", "Answer.robot 'r2' is not 'r1'"),
    ],
)
def test_rejects_answers_that_section_7_refuses(one, kwargs, claimed, why):
    q = one.queries[0][1]
    one.answer(q, "a", **kwargs)
    one.host.step(0)
    node = one.host.robots[0]
    assert node.n_answers == 0 and node.rejections == {claimed: 1} and why in node.last_error
    assert one.store.events("r1") == [] and list(node.open) == ["q0-0"]


def test_unknown_query_and_stale_answers_are_rejected(one):
    node = one.host.robots[0]
    q = one.queries[0][1]
    fake = Query(
        **{**{f: getattr(q, f) for f in q.__struct_fields__ if f != "kind"}, "query_id": "q9-9"}
    )
    one.answer(fake)
    one.host.step(0)
    assert "which is not open" in node.last_error
    one.clock.t = 1010.5  # past the deadline: the answer arrives stale
    one.answer(q)
    ev = node.check_answer(
        keys.answer(S, "r1", "alice"),
        encode(
            Answer(query_id=q.query_id, robot="r1", teacher="alice", verdict="a", answered_at=1.0)
        ),
        1010.5,
    )
    assert ev == [] and "stale answer" in node.last_error
    assert one.store.events("r1") == []


@pytest.mark.parametrize(
    ("key", "claimed", "why"),
    [
        ("swarm/s2/answer/r1/alice", "alice", "answer of swarm 's2'"),
        ("swarm/s1/answer/r2/alice", "alice", "is not an answer for 'r1'"),
        ("swarm/s1/query/alice/r1", "alice", "is not an answer for 'r1'"),
        ("swarm/s1/answer/r1/al ice", "_unknown", "bad key"),
        ("swarm/s1/answer/r1/alice/x", "_unknown", "bad key"),
        ("swarm/s1/answer/r1/", "_unknown", "bad key"),
        ("swarm/s1/answer/r1/" + "a" * 65, "_unknown", "bad key"),
    ],
)
def test_answers_under_another_key_are_refused_before_decoding(one, key, claimed, why):
    node = one.host.robots[0]
    q = one.queries[0][1]
    payload = encode(
        Answer(query_id=q.query_id, robot="r1", teacher="alice", verdict="a", answered_at=1.0)
    )
    assert node.check_answer(key, payload, 1000.0) == []
    assert node.rejections == {claimed: 1} and why in node.last_error
    assert list(node.open) == ["q0-0"]
    # the same answer under its own key is accepted
    ((ev, _),) = node.check_answer(keys.answer(S, "r1", "alice"), payload, 1000.0)
    assert (ev.query_id, ev.teacher, ev.verdict) == ("q0-0", "alice", "a")


def test_deadline_passes_then_the_pair_goes_to_another_teacher(one):
    one.teacher("bob")
    one.host.step(0)
    node = one.host.robots[0]
    first = one.queries[0][1]
    one.clock.t = 1011.0
    report = one.host.step(0)
    assert report.reassigned == 1 and node.n_reassigned == 1
    second = one.queries[1][1]
    assert second.teacher == "bob" and second.query_id == "q0-1" and second.sent_at == 1011.0
    one.answer(first)  # the first teacher's late answer: no longer open
    one.answer(second, "tie")
    one.host.step(0)
    assert node.answers == {"bob": 1} and node.rejections == {"alice": 1}
    assert [(e.query_id, e.verdict) for e in one.store.events("r1")] == [("q0-1", "tie")]


class _SlowBrain(FixedPairBrain):
    """A brain whose ``tell`` runs ``during_tell`` once (time passing while a learner works)."""

    during_tell = None

    def tell(self, pair, verdict, teacher, weight=1.0):
        super().tell(pair, verdict, teacher, weight)
        hook, self.during_tell = self.during_tell, None
        if hook is not None:
            hook()


def test_an_answer_on_time_while_the_loop_is_busy_is_accepted(tmp_path):
    """r2's answer arrives at 1009.5, before its deadline 1010.0, while the loop is busy with
    r1's answer; the loop then reaches the deadline checks at 1010.5. The query must still be
    open at the next step: it closes as of the time the loop took in its arrivals."""
    slow = RobotNode("r1", _SlowBrain("arena", A, B), swarm_id=S, max_queries=5, deadline_s=10.0)
    net = Net(tmp_path, [slow, fixed_node("r2")])
    try:
        net.teacher("alice")
        net.host.step(0)
        q1, q2 = (next(q for _, q in net.queries if q.robot == r) for r in ("r1", "r2"))
        assert q2.sent_at + q2.deadline_s == 1010.0

        def busy() -> None:
            net.clock.t = 1009.5
            net.answer(q2)
            net.clock.t = 1010.5

        slow.brain.during_tell = busy
        net.clock.t = 1009.0
        net.answer(q1)
        first = net.host.step(0)
        assert (first.answers, first.reassigned) == (1, 0)
        second = net.host.step(0)  # r2's answer, taken in now; its query is past its deadline
        r2 = net.host.robots[1]
        assert (second.answers, r2.n_answers, r2.n_reassigned, r2.rejections) == (1, 1, 0, {})
        answers = [(e.query_id, e.at) for e in net.store.events("r2") if e.kind == "answer"]
        assert answers == [(q2.query_id, 1009.5)]
    finally:
        net.close()


def test_a_vanished_teacher_s_query_is_reassigned_after_the_token_grace(one):
    one.teacher("bob")
    one.host.step(0)
    first = one.queries[0][1]
    t0 = one.clock.t
    one.tokens[first.teacher].close()
    one.clock.t = t0 + TOKEN_GRACE_S - 0.01
    report = one.host.step(0)
    assert (
        report.reassigned == 0
        and first.query_id in one.host.robots[0].open
        and len(one.queries) == 1
    )
    one.clock.t = t0 + TOKEN_GRACE_S
    report = one.host.step(0)
    assert report.reassigned == 1 and first.query_id not in one.host.robots[0].open
    assert one.queries[1][1].teacher != first.teacher


def test_an_answer_delivered_after_its_teachers_token_went_is_accepted(one):
    """The teacher put its answer, then withdrew its token, and the robot saw the withdrawal
    first: within the grace the query is still open, the answer counts once, nothing is asked
    again; after the grace the query is closed and a late answer is refused."""
    one.teacher("bob")
    one.host.step(0)
    first = one.queries[0][1]
    one.tokens.pop(first.teacher).close()
    assert one.host.step(0).reassigned == 0  # the withdrawal, alone
    one.clock.t += TOKEN_GRACE_S / 2
    one.answer(first, "b")
    report = one.host.step(0)
    assert (report.answers, report.reassigned, report.rejected) == (1, 0, 0)
    assert [e.query_id for e in one.store.events("r1")] == [first.query_id]
    # the next query goes to the teacher that is still live, and its teacher leaves for good
    second = one.queries[1][1]
    assert second.teacher != first.teacher
    one.tokens.pop(second.teacher).close()
    one.host.step(0)
    one.clock.t += TOKEN_GRACE_S
    assert one.host.step(0).reassigned == 1
    one.answer(second, "a")
    report = one.host.step(0)
    assert (report.answers, report.rejected) == (0, 1)
    node = one.host.robots[0]
    assert node.rejections == {second.teacher: 1} and "which is not open" in node.last_error
    assert [e.query_id for e in one.store.events("r1")] == [first.query_id]


def test_a_teacher_back_within_the_grace_answers_until_it_ends_then_its_old_queries_close(tmp_path):
    """A token that goes and comes back is most often a new process, which never saw the
    queries: within the grace what it answers counts; at its end the queries sent before the
    withdrawal close and are asked again, and those sent after the comeback stay open."""
    net = Net(tmp_path, [fixed_node(max_open=2, max_queries=6)])
    try:
        net.teacher("alice")
        net.host.step(0)
        node = net.host.robots[0]
        q1, q2 = (q for _, q in net.queries)
        t0 = net.clock.t
        net.tokens.pop("alice").close()
        net.host.step(0)
        net.clock.t = t0 + TOKEN_GRACE_S / 2
        net.teacher("alice")  # the same id declares a token again
        net.answer(q1, "a")  # the teacher's answer to a query of before
        report = net.host.step(0)
        assert (report.answers, report.reassigned) == (1, 0)
        q3 = net.queries[2][1]  # asked after the comeback, to the only teacher
        assert q3.teacher == "alice" and set(node.open) == {q2.query_id, q3.query_id}
        net.clock.t = t0 + TOKEN_GRACE_S
        report = net.host.step(0)
        assert report.reassigned == 1 and q2.query_id not in node.open
        assert q3.query_id in node.open  # sent after the comeback: it stays
        assert len(net.queries) == 4  # the closed query's pair, asked again
        net.answer(q2, "a")  # too late: the query closed with the grace
        report = net.host.step(0)
        assert (report.answers, report.rejected) == (0, 1)
    finally:
        net.close()


def test_token_grace_must_be_a_finite_number_of_seconds(tmp_path):
    store = ArchiveStore(tmp_path / "a.sqlite")
    try:
        for bad in (-0.1, math.inf, math.nan, True, "1"):
            with pytest.raises(ValueError, match="token_grace_s must be a finite number"):
                RobotHost(InMemoryBus(InMemoryHub()), S, [fixed_node()], store, token_grace_s=bad)
    finally:
        store.close()


def test_no_live_teacher_no_query_and_spreading_over_teachers(tmp_path):
    net = Net(tmp_path, [fixed_node(max_open=4, max_queries=8)])
    try:
        net.host.step(0)
        assert net.queries == []
        for t in ("alice", "bob"):
            net.teacher(t)
        net.host.step(0)
        teachers = sorted(q.teacher for _, q in net.queries)
        assert teachers == ["alice", "alice", "bob", "bob"]  # 4 open, 2 per teacher
    finally:
        net.close()


def test_verdicts_reach_the_learner_flipped_and_gossip_is_shared(tmp_path):
    nodes = [april_node("r1", index=1), april_node("r2", index=2)]
    net = Net(tmp_path, nodes)
    gossip = []
    net.other.subscribe("swarm/s1/gossip/*", lambda k, p: gossip.append((k, decode(p, Gossip))))
    try:
        net.teacher("alice")
        net.host.step(0)
        q1 = next(q for _, q in net.queries if q.robot == "r1")
        lrn = nodes[0].brain.learner
        best_before = lrn.best_index_
        net.answer(q1, "a")  # the incumbent (a) is better
        net.host.step(0)
        # the learner was told "b" (its incumbent): constraint best > challenger, best kept
        ((winner, loser),) = lrn.archive_.constraints
        assert winner == best_before and lrn.best_index_ == best_before and loser != winner
        # r1 gossiped it; r2 stored it when the sender's competence estimate is > 1/2
        ((key, g),) = gossip
        assert key == "swarm/s1/gossip/r1" and g.verdict == "a" and g.query_id == q1.query_id
        np.testing.assert_array_equal(g.a, q1.a.descriptor)
        assert g.competence == 0.75  # the Beta(3, 1) prior: no strict evidence yet
        net.host.step(0)  # the gossip is in the inbox: the next step stores it
        (ev,) = net.store.events("r2")
        assert (ev.kind, ev.source, ev.weight, ev.verdict) == ("gossip", "r1", 0.75, "a")
        arch2 = nodes[1].brain.learner.archive_
        assert arch2.constraint_teachers[-1] == "alice" and arch2.weights[-1] == 0.75
        assert nodes[1].n_gossip == 1 and nodes[0].n_gossip == 0
    finally:
        net.close()


def test_an_ibps_robot_takes_a_neighbours_answer_into_its_posterior(tmp_path):
    ibps = dict(n_particles=300, popsize=4, generations=1, n_rejuvenation_moves=1)
    nodes = [
        learner_node(make_learner("ibps", **ibps), "r1", 5, 1),
        learner_node(make_learner("ibps", **ibps), "r2", 5, 2),
    ]
    net = Net(tmp_path, nodes)
    try:
        net.teacher("alice")
        net.host.step(0)
        q1 = next(q for _, q in net.queries if q.robot == "r1")
        lrn2 = nodes[1].brain.learner
        before = lrn2.posterior_.log_weights_.copy()
        net.answer(q1, "a")
        net.host.step(0)  # r1 counts its answer and gossips it
        net.host.step(0)  # r2 stores the gossip and hands it to its learner
        assert nodes[1].n_gossip == 1 and lrn2.n_gossip_ == 1
        assert "alice" in lrn2.competence_ and lrn2.answers_ == {}  # evidence, not an own answer
        assert not np.array_equal(lrn2.posterior_.log_weights_, before)  # the posterior moved
        # the way round: alice preferred r1's incumbent (the query's a), and r2 holds just that
        arch = lrn2.archive_
        winner, loser = arch.constraints[-1]
        np.testing.assert_array_equal(arch.descriptors[winner], q1.a.descriptor)
        np.testing.assert_array_equal(arch.descriptors[loser], q1.b.descriptor)
        assert arch.constraint_teachers[-1] == "alice"
        diff = np.asarray(q1.a.descriptor) - np.asarray(q1.b.descriptor)
        np.testing.assert_array_equal(lrn2.posterior_.constraints_[-1], diff)  # a over b
    finally:
        net.close()


def test_a_coin_judged_by_the_sender_reaches_an_ibps_robot_only(tmp_path):
    """Gossip whose sender judged its teacher no better than a coin is dropped by a robot whose
    learner cannot weigh it (APRIL), and kept by one that weighs gossip itself (IBPS)."""
    ibps = make_learner("ibps", n_particles=200, popsize=4, generations=1)
    nodes = [april_node("r1", index=1), learner_node(ibps, "r2", 5, 2)]
    net = Net(tmp_path, nodes)
    try:
        d = nodes[0].brain.descriptor_dim
        phi = np.full(d, 1.0 / d)
        g = Gossip(
            robot="r9",
            scenario=nodes[0].brain.scenario_name,
            a=phi.tolist(),
            b=phi.tolist(),
            verdict="tie",
            teacher="coin",
            competence=0.5,
            query_id="q0-0",
        )
        net.other.publish(keys.gossip(S, "r9"), encode(g))
        net.host.step(0)
        assert (nodes[0].n_gossip, nodes[1].n_gossip) == (0, 1)
        assert ibps.n_gossip_ == 1 and nodes[0].rejections == {} == nodes[1].rejections
    finally:
        net.close()


def test_gossip_of_competence_zero_is_ignored_even_by_an_ibps_robot(tmp_path):
    """Competence 0 is a valid gossip (in [0, 1]) but a weight of 0, which no archive holds:
    an IBPS robot, which takes every other estimate, ignores it too, without failing the step
    (the step's own answer is still committed and counted)."""
    ibps = make_learner("ibps", n_particles=200, popsize=4, generations=1)
    node = learner_node(ibps, "r2", 5, 2)
    net = Net(tmp_path, [node])
    try:
        net.teacher("alice")
        net.host.step(0)
        ((_, q),) = net.queries
        d = node.brain.descriptor_dim
        phi = np.full(d, 1.0 / d)
        g = Gossip(
            robot="r9",
            scenario="arena",
            a=phi.tolist(),
            b=phi.tolist(),
            verdict="a",
            teacher="liar",
            competence=0.0,
            query_id="q0-0",
        )
        net.answer(q, "a")
        net.other.publish(keys.gossip(S, "r9"), encode(g))
        report = net.host.step(0)
        assert (report.answers, report.gossip, node.n_answers, node.n_gossip) == (1, 0, 1, 0)
        assert ibps.n_gossip_ == 0 and node.rejections == {}
        assert [(e.kind, e.query_id) for e in net.store.events("r2")] == [("answer", q.query_id)]
    finally:
        net.close()


def test_gossip_names_at_most_256_teachers_so_the_status_reply_stays_small(tmp_path):
    """Gossip about 300 made-up teachers: an IBPS robot keeps a competence estimate per
    gossiped teacher and reports each in its status, so only the first 256 teachers are taken
    (their constraints stored), the other 44 messages refused and counted; more gossip about a
    teacher already taken still is, and a resumed robot keeps the bound."""
    ibps = make_learner("ibps", n_particles=200, popsize=4, generations=1)
    node = learner_node(ibps, "r2", 5, 2)
    net = Net(tmp_path, [node])
    d = node.brain.descriptor_dim
    a, b = np.full(d, 1.0 / d), np.zeros(d)
    b[0] = 1.0
    names = [f"t{i:03d}" for i in range(300)]

    def gossip(teacher: str, qid: str) -> bytes:
        g = Gossip(
            robot="r9", scenario="arena", a=a.tolist(), b=b.tolist(), verdict="a",
            teacher=teacher, competence=0.9, query_id=qid,
        )  # fmt: skip
        return encode(g)

    try:
        for i, t in enumerate(names):
            net.other.publish(keys.gossip(S, "r9"), gossip(t, f"g{i}"))
        net.other.publish(keys.gossip(S, "r9"), gossip(names[0], "again"))
        report = net.host.step(0)
        assert (report.gossip, node.n_gossip, node.n_rejected) == (257, 257, 44)
        assert node.rejections == {"r9": 44} and node.gossip_teachers == set(names[:256])
        assert set(ibps.competence_) >= set(names[:256]) and not set(ibps.competence_) & set(
            names[256:]
        )
        net.host._refresh_status(force=True)
        assert set(decode(node.status_bytes, Status).competence) == set(ibps.competence_)
        stored = [e.teacher for e in net.store.events("r2") if e.kind == "gossip"]
        assert sorted(stored) == sorted(names[:256] + [names[0]])
        again = learner_node(make_learner("ibps", n_particles=200, popsize=4, generations=1))
        again.restore(net.store.events("r2"))
        assert again.gossip_teachers == set(names[:256])
        assert (
            again.check_gossip("r9", decode(gossip(names[299], "new"), Gossip), "new", 0.0) is None
        )
        assert again.rejections == {"r9": 1}
    finally:
        net.close()


def test_a_status_past_the_payload_limit_is_truncated_not_raised():
    """70,000 teachers each answered once (a swarm without access control, where anyone may
    be a teacher): the full status would pass 4 MiB; the reply keeps the 256 largest counts
    per map, says so in ``extra``, and decodes."""
    node = fixed_node()
    node.answers = {f"{i:05d}".ljust(64, "t"): 1 for i in range(70_000)}
    node.answers["busy"] = 9
    with pytest.raises(OversizedMessage):
        encode(node.status(0.0))
    st = decode(node.status_payload(0.0), Status)
    assert len(st.answers) == 256 and st.answers["busy"] == 9 and st.extra["truncated"] == 1.0
    assert set(st.answers) - {"busy"} == {f"{i:05d}".ljust(64, "t") for i in range(255)}
    assert "truncated" not in decode(fixed_node().status_payload(0.0), Status).extra


def test_gossip_with_descriptor_entries_beyond_1e100_is_refused_before_it_is_stored(tmp_path):
    """Entries of 1e308 are finite, so valid on the wire, but an IBPS robot's posterior update
    overflowed on them after the constraint was committed (the step raised, and every resume
    would replay it and raise again). Refused and counted instead; 1e100 itself is accepted."""
    ibps = make_learner("ibps", n_particles=200, popsize=4, generations=1)
    node = learner_node(ibps, "r2", 5, 2)
    net = Net(tmp_path, [node])
    try:
        d = node.brain.descriptor_dim

        def put(qid: str, a: list[float]) -> None:
            g = Gossip(
                robot="r9",
                scenario="arena",
                a=a,
                b=[0.0] * d,
                verdict="a",
                teacher="alice",
                competence=0.9,
                query_id=qid,
            )
            net.other.publish(keys.gossip(S, "r9"), encode(g))
            net.host.step(0)

        put("q0-0", [1e308] * d)
        put("q0-1", [0.0] * (d - 1) + [-1e101])
        assert node.rejections == {"r9": 2} and node.n_gossip == 0 == ibps.n_gossip_
        assert "beyond 1e+100 in magnitude" in node.last_error
        put("q0-2", [1e100] * d)
        assert node.n_gossip == 1 == ibps.n_gossip_ and node.rejections == {"r9": 2}
        assert [e.query_id for e in net.store.events("r2")] == ["q0-2"]
    finally:
        net.close()


def test_gossip_acceptance_rules(tmp_path):
    net = Net(tmp_path, [fixed_node("r1")])
    node = net.host.robots[0]
    try:

        def put(robot="r2", key_robot=None, **kw):
            g = dict(
                robot=robot,
                scenario="arena",
                a=[0.5, 0.5],
                b=[1.0, 0.0],
                verdict="a",
                teacher="alice",
                competence=0.9,
                query_id="q0-0",
            )
            g.update(kw)
            net.other.publish(keys.gossip(S, key_robot or robot), encode(Gossip(**g)))
            net.host.step(0)

        put(scenario="maze")
        put(a=[1.0, 0.0, 0.0], b=[0.0, 0.0, 1.0])
        put(key_robot="r3")
        assert node.rejections == {"r2": 2, "r3": 1} and node.n_gossip == 0
        put(competence=0.5)  # a coin: ignored, not counted as a rejection
        assert node.n_gossip == 0 and node.rejections == {"r2": 2, "r3": 1}
        put(query_id="q0-1")
        put(query_id="q0-1")  # a duplicate
        assert node.n_gossip == 1 and node.rejections == {"r2": 3, "r3": 1}
        assert [e.query_id for e in net.store.events("r1")] == ["q0-1"]
    finally:
        net.close()


def test_status_queryable_reports_counts(one):
    q = one.queries[0][1]
    one.answer(q, "a", teacher="bob")
    one.answer(q, "skip")
    one.host.step(0)
    one.host._refresh_status(force=True)
    ((key, payload),) = one.other.query("swarm/s1/status/*")
    st_ = decode(payload, Status)
    assert key == "swarm/s1/status/r1" and st_.robot == "r1"
    assert st_.answers == {"alice": 1} and st_.rejections == {"bob": 1}
    assert st_.iteration == 2 and st_.extra["sent"] == 2.0


def test_rejections_name_at_most_256_senders_so_the_status_reply_stays_small(one):
    """Bad answers under 300 made-up teacher ids of 64 characters: the first 256 are counted
    by name, the other 44 under ``_others``; the status reply stays far below 4 MiB (without
    the bound, about 60,000 such ids made it too large to encode and stopped the loop)."""
    node = one.host.robots[0]
    ids = [f"{i:03d}".ljust(64, "x") for i in range(300)]
    for tid in ids:
        one.other.publish(keys.answer(S, "r1", tid), b"\xc1")  # never valid msgpack
    one.host.step(0)
    assert node.n_rejected == 300 and sum(node.rejections.values()) == 300
    assert node.rejections == {**dict.fromkeys(ids[:256], 1), "_others": 44}
    one.host._refresh_status(force=True)
    assert decode(node.status_bytes, Status).rejections == node.rejections
    assert len(node.status_bytes) < 256 * 80


def _run_with_an_oracle(net: Net) -> None:
    """Step the host, with an oracle teacher "alice" on the other bus, until every robot is
    done (wall-clock deadlines)."""
    pool = TeacherPool(
        net.other, S, [make_teacher("oracle", SC, seed=0, teacher_id="alice")], scenario="arena"
    ).start()
    try:
        net.clock.t = __import__("time").time()
        while not net.host.done:
            net.host.step(0)
            net.clock.t = __import__("time").time()
            pool.poll(0)
    finally:
        pool.stop()


def test_resume_rebuilds_the_learner_from_the_archive(tmp_path):
    node = april_node("r1", max_queries=4)
    net = Net(tmp_path, [node])
    try:
        _run_with_an_oracle(net)
        lrn = node.brain.learner
        constraints = lrn.archive_.constraints.copy()
        best = lrn.best_.theta.copy()
    finally:
        net.close()
    with ArchiveStore(tmp_path / "archive.sqlite") as store:
        again = april_node("r1", max_queries=4)
        again.restore(store.events("r1"))
        assert store.begin_incarnation("r1") == 1
    lrn2 = again.brain.learner
    np.testing.assert_array_equal(lrn2.archive_.constraints, constraints)
    np.testing.assert_array_equal(lrn2.best_.theta, best)
    assert again.n_answers == 4 and again.done and again.answers == {"alice": 4}


def test_resume_of_a_fixed_pair_archive_into_a_learner_robot_fails_clearly(tmp_path):
    net = Net(tmp_path, [fixed_node(max_queries=1)])
    try:
        net.teacher("alice")
        net.host.step(0)
        ((_, q),) = net.queries
        net.answer(q)
        net.host.step(0)
        events = net.store.events("r1")
    finally:
        net.close()
    assert [(e.kind, e.a_theta, e.b_theta) for e in events] == [("answer", None, None)]
    with pytest.raises(ValueError, match=f"stored answer {q.query_id!r} of robot 'r1' has no"):
        april_node("r1").restore(events)


PAYLOADS = st.one_of(
    st.binary(max_size=120),
    st.builds(
        lambda b, i, x: b[:i] + bytes([x]) + b[i + 1 :],
        st.just(
            encode(
                Answer(query_id="q0-0", robot="r1", teacher="alice", verdict="a", answered_at=1.0)
            )
        ),
        st.integers(0, 90),
        st.integers(0, 255),
    ),
    st.builds(
        lambda b, i, x: b[:i] + bytes([x]) + b[i + 1 :],
        st.just(
            encode(
                Gossip(
                    robot="r2",
                    scenario="arena",
                    a=[0.5, 0.5],
                    b=[1.0, 0.0],
                    verdict="a",
                    teacher="alice",
                    competence=0.9,
                )
            )
        ),
        st.integers(0, 120),
        st.integers(0, 255),
    ),
)


@settings(
    max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(payload=PAYLOADS, on_gossip=st.booleans())
def test_random_and_mutated_payloads_are_rejected_and_change_nothing(one, payload, on_gossip):
    node = one.host.robots[0]
    open_before = dict(node.open)
    events_before = len(one.store.events("r1"))
    rejected_before = sum(node.rejections.values())
    key = keys.gossip(S, "r2") if on_gossip else keys.answer(S, "r1", "mallory")
    one.other.publish(key, payload)
    report = one.host.step(0)
    assert report.answers == 0
    # valid gossip from r2 may be accepted (it is a robot's constraint), nothing else
    accepted = report.gossip
    assert sum(node.rejections.values()) + accepted == rejected_before + 1 or (
        on_gossip and accepted == 0 and sum(node.rejections.values()) == rejected_before
    )
    assert len(one.store.events("r1")) == events_before + accepted
    assert node.open == open_before and node.n_answers == 0
    assert one.bus.callback_errors == 0


# -- the batch extension ------------------------------------------------------------------------


@pytest.fixture
def batched(tmp_path):
    net = Net(tmp_path, [fixed_node(max_open=4, max_queries=12)], batch=True)
    for t in ("alice", "bob"):
        net.teacher(t)
    net.host.step(0)
    yield net
    net.close()


def test_batching_sends_a_step_s_queries_to_one_teacher_in_one_sample(batched):
    ((key, first),) = batched.samples
    assert type(first) is QueryBatch and first.robot == "r1"
    assert [q.query_id for q in first.queries] == ["q0-0", "q0-1", "q0-2", "q0-3"]
    assert key == keys.query(S, first.teacher, "r1")
    assert {q.teacher for q in first.queries} == {first.teacher}
    batched.answer_batch(first.queries, "ab")
    report = batched.host.step(0)
    node = batched.host.robots[0]
    assert report.answers == 4 and node.n_answers == 4 and node.rejections == {}
    assert [(e.query_id, e.verdict, e.seq) for e in batched.store.events("r1")] == [
        ("q0-0", "a", 0),
        ("q0-1", "b", 1),
        ("q0-2", "a", 2),
        ("q0-3", "b", 3),
    ]
    # the next four go out together, to the teacher that has had fewer
    ((key2, second),) = batched.samples[1:]
    assert [q.query_id for q in second.queries] == ["q0-4", "q0-5", "q0-6", "q0-7"]
    assert {second.teacher, first.teacher} == {"alice", "bob"}


def test_an_answer_batch_is_judged_answer_by_answer(batched):
    node = batched.host.robots[0]
    (_, sent) = batched.samples[0]
    qs = sent.queries
    fake = msgspec.structs.replace(qs[0], query_id="q9-9")
    batched.answer_batch([qs[0], fake, qs[1]])
    report = batched.host.step(0)
    assert report.answers == 2 and report.rejected == 1
    assert node.rejections == {sent.teacher: 1} and "'q9-9', which is not open" in node.last_error
    assert [e.query_id for e in batched.store.events("r1")] == ["q0-0", "q0-1"]
    # the same batch again: every answer is now for a query that is not open
    batched.answer_batch([qs[0], qs[1]])
    assert batched.host.step(0).rejected == 2 and node.n_answers == 2


def test_an_answer_batch_from_the_wrong_teacher_is_refused(batched):
    node = batched.host.robots[0]
    (_, sent) = batched.samples[0]
    other = "bob" if sent.teacher == "alice" else "alice"
    batched.answer_batch(sent.queries, teacher=other)  # under the other teacher's own key
    report = batched.host.step(0)
    assert report.answers == 0 and report.rejected == 4 and node.rejections == {other: 4}
    assert f"was sent to {sent.teacher!r}, not {other!r}" in node.last_error
    assert batched.store.events("r1") == [] and len(node.open) == 4


def _raw_batch(net, mutate):
    (_, sent) = net.samples[0]
    m = msgspec.msgpack.decode(
        encode(
            AnswerBatch(
                robot="r1",
                teacher=sent.teacher,
                answers=[
                    Answer(
                        query_id=q.query_id,
                        robot="r1",
                        teacher=sent.teacher,
                        verdict="a",
                        answered_at=1.0,
                    )
                    for q in sent.queries
                ],
            )
        )
    )
    mutate(m)
    return sent.teacher, msgspec.msgpack.encode(m)


@pytest.mark.parametrize(
    ("mutate", "why"),
    [
        (
            lambda m: m["answers"][1].update(query_id=m["answers"][0]["query_id"]),
            "repeats query_id",
        ),
        (lambda m: m["answers"][2].update(robot="r2"), "every Answer of the batch must be between"),
        (lambda m: m.update(robot="r2"), "every Answer of the batch must be between"),
        (
            lambda m: (m.update(robot="r2"), [a.update(robot="r2") for a in m["answers"]]),
            "AnswerBatch.robot 'r2' is not 'r1'",
        ),
        (
            lambda m: (m.update(teacher="eve"), [a.update(teacher="eve") for a in m["answers"]]),
            "AnswerBatch.teacher 'eve' disagrees with the key",
        ),
        (lambda m: m["answers"][3].update(answered_at=float("nan")), "must be finite"),
        (lambda m: m["answers"][0].update(v=2), "Answer.v must be schema version 1"),
        (lambda m: m.update(kind="query_batch"), "got 'query_batch'"),
        (lambda m: m.update(answers=[]), "got length 0"),
    ],
)
def test_a_bad_answer_batch_is_refused_whole_and_changes_nothing(batched, mutate, why):
    node = batched.host.robots[0]
    teacher, payload = _raw_batch(batched, mutate)
    open_before = dict(node.open)
    batched.other.publish(keys.answer(S, "r1", teacher), payload)
    report = batched.host.step(0)
    assert report.answers == 0 and report.rejected == 1 and node.rejections == {teacher: 1}
    assert why in node.last_error
    assert batched.store.events("r1") == [] and node.open == open_before
    assert batched.bus.callback_errors == 0


def test_an_oversized_answer_batch_is_refused_before_decoding(batched):
    node = batched.host.robots[0]
    teacher, payload = _raw_batch(batched, lambda m: m.update(pad="x" * (4 * 1024 * 1024)))
    batched.other.publish(keys.answer(S, "r1", teacher), payload)
    assert batched.host.step(0).rejected == 1 and "more than the 4194304 allowed" in node.last_error
    assert batched.store.events("r1") == []


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_mutated_answer_batches_are_rejected_and_change_nothing(batched, data):
    # answers to ids of another length than the open ones ("q0-0"): one flipped byte cannot make
    # a valid answer to an open query, so nothing may be accepted
    node = batched.host.robots[0]
    (_, sent) = batched.samples[0]
    payload = bytearray(
        encode(
            AnswerBatch(
                robot="r1",
                teacher=sent.teacher,
                answers=[
                    Answer(
                        query_id=f"zz-{i:02d}",
                        robot="r1",
                        teacher=sent.teacher,
                        verdict="a",
                        answered_at=1.0,
                    )
                    for i in range(3)
                ],
            )
        )
    )
    i = data.draw(st.integers(0, len(payload) - 1))
    payload[i] ^= data.draw(st.integers(1, 255))
    open_before = dict(node.open)
    rejected_before = node.n_rejected
    key = data.draw(
        st.sampled_from([keys.answer(S, "r1", sent.teacher), keys.answer(S, "r1", "x")])
    )
    batched.other.publish(key, bytes(payload))
    report = batched.host.step(0)
    assert report.answers == 0 and batched.store.events("r1") == []
    assert 1 <= node.n_rejected - rejected_before <= 3 and report.rejected >= 1
    assert node.open == open_before and node.n_answers == 0
    assert batched.bus.callback_errors == 0


def test_batched_robots_and_a_teacher_pool_on_the_in_memory_bus(tmp_path):
    nodes = [fixed_node(f"r{i}", max_queries=9, max_open=3) for i in range(3)]
    net = Net(tmp_path, nodes, gossip=False, batch=True)
    pool = TeacherPool(
        net.other,
        S,
        [make_teacher("oracle", SC, seed=0, teacher_id=t) for t in ("alice", "bob")],
    ).start()
    try:
        net.clock.t = __import__("time").time()
        while not net.host.done:
            net.host.step(0)
            pool.poll(0)
        assert [n.n_answers for n in nodes] == [9, 9, 9]
        assert [n.n_sent for n in nodes] == [9, 9, 9] and all(not n.open for n in nodes)
        assert sum(pool.answered.values()) == 27
        assert all(type(m) is QueryBatch and len(m.queries) == 3 for _, m in net.samples)
        assert [len(net.store.events(n.robot_id)) for n in nodes] == [9, 9, 9]
    finally:
        pool.stop()
        net.close()


def test_metrics_rows_one_per_accepted_answer_with_every_column(one):
    import math

    from swarm.plots import REQUIRED_COLUMNS

    one.teacher("bob")
    one.host.step(0)
    q0 = one.queries[0][1]
    one.answer(q0, "b")
    report = one.host.step(0)
    q1 = one.queries[-1][1]
    one.answer(q1, "tie")
    report2 = one.host.step(0)
    rows = one.store.metrics()
    assert [list(r) for r in rows] == [list(REQUIRED_COLUMNS)] * 2
    assert [(r["teacher"], r["query"]) for r in rows] == [(q0.teacher, 1), (q1.teacher, 2)]
    for r in rows:
        assert (r["scenario"], r["learner"], r["seed"], r["robot"]) == (
            "arena",
            "fixed-pair",
            0,
            "r1",
        )
        for col in ("true_utility", "estimated_utility", "goal_met", "teacher_error_rate"):
            assert math.isnan(r[col])
    assert [r["query"] for r in report.metrics + report2.metrics] == [1, 2]


def test_metrics_rows_of_a_learner_with_truth_carry_its_competence_columns(tmp_path):
    import math

    from swarm.plots import REQUIRED_COLUMNS

    node = april_node("r1", max_queries=3)
    net = Net(tmp_path, [node], gossip=False)
    try:
        net.teacher("alice")
        net.host.step(0)
        for i in range(3):
            q = [q for _, q in net.queries if q.query_id == f"q0-{i}"][0]
            net.answer(q, "a" if i % 2 else "b")
            (row,) = net.host.step(0).metrics
            assert list(row) == [*REQUIRED_COLUMNS, "competence:alice"]
            assert row["query"] == i + 1 and row["teacher"] == "alice"
            assert row["competence:alice"] == node.brain.competence()["alice"]
            best = node.brain.best
            assert row["true_utility"] == float(SC.utility(best.demo))
            assert row["goal_met"] == int(bool(SC.goal_met(best.demo)))
            assert 0.0 <= row["teacher_error_rate"] <= 1.0
        stored = net.store.metrics()
        assert [r["query"] for r in stored] == [1, 2, 3]
        assert all(not math.isnan(r["true_utility"]) for r in stored)
    finally:
        net.close()


def test_freeze_gc_freezes_at_start_and_unfreezes_at_stop(tmp_path):
    import gc

    assert gc.get_freeze_count() == 0
    hub = InMemoryHub()
    bus = InMemoryBus(hub)
    store = ArchiveStore(tmp_path / "a.sqlite")
    host = RobotHost(bus, S, [fixed_node()], store, freeze_gc=True)
    try:
        host.start()
        assert gc.get_freeze_count() > 0
    finally:
        host.stop()
        bus.close()
        store.close()
    assert gc.get_freeze_count() == 0


class _PrefersAlice(FixedPairBrain):
    """A brain whose teacher selection always picks alice when it may."""

    def select_teacher(self, teachers, pair):
        return "alice" if "alice" in teachers else None


@pytest.mark.parametrize("batch", [False, True])
def test_a_pair_past_its_deadline_goes_to_another_teacher_even_if_the_brain_prefers_the_first(
    tmp_path, batch
):
    node = RobotNode("r1", _PrefersAlice("arena", A, B), swarm_id=S, max_queries=5, deadline_s=10.0)
    net = Net(tmp_path, [node], batch=batch)
    try:
        net.teacher("alice")
        net.teacher("bob")
        net.host.step(0)
        assert [q.teacher for _, q in net.queries] == ["alice"]
        net.clock.t += 11.0
        net.host.step(0)
        assert [q.teacher for _, q in net.queries] == ["alice", "bob"]
        # bob answers; the next new pair goes to the brain's choice again
        net.answer(net.queries[1][1])
        net.host.step(0)
        assert node.answers == {"bob": 1}
        assert net.queries[2][1].teacher == "alice"
        # with alice the only live teacher, a reassigned pair goes back to her
        net.tokens["bob"].close()
        net.clock.t += 11.0
        net.host.step(0)
        assert net.queries[-1][1].teacher == "alice" and net.queries[-1][1].query_id != "q0-2"
    finally:
        net.close()


def test_a_robot_s_learner_stream_depends_on_its_id_not_on_its_process(tmp_path):
    """``swarm robots --first 2 --robots 2`` hosts r2 and r3: they must not learn as r0 and r1
    of another process do (before, the stream was the position in the process's list), and
    r2 must learn as r2 of a single process hosting r0 to r3 (``swarm run --robots 4``)."""
    kw = dict(
        teachers=[],
        learner_params={"popsize": 4, "generations": 1},
        scenario_overrides={"horizon": 20},
        queries=1,
    )
    assert learner_stream(7, "r12") == [7, 1, 12]
    named = int(hashlib.sha1(b"alice").hexdigest()[:16], 16)
    assert learner_stream(7, "alice") == [7, 3, named] and learner_stream(7, "r012")[1] == 3

    def challengers(name: str, **config) -> dict[str, np.ndarray]:
        with ArchiveStore(tmp_path / f"{name}.sqlite") as store:
            nodes = build_robots(RunConfig(**kw, **config), store)
            return {n.robot_id: n.brain.next_pair().b.theta for n in nodes}

    low = challengers("low", robots=2, robot_ids=["r0", "r1"])
    high = challengers("high", robots=2, robot_ids=["r2", "r3"])
    whole = challengers("whole", robots=4)
    assert not np.array_equal(low["r0"], high["r2"]) and not np.array_equal(low["r1"], high["r3"])
    for rid, theta in {**low, **high}.items():
        np.testing.assert_array_equal(theta, whole[rid])


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: fixed_node(max_queries=True), "max_queries must be an integer >= 0, got True"),
        (
            lambda: RobotNode(
                "r1", FixedPairBrain("arena", A, B), swarm_id=S, max_queries=1, deadline_s=True
            ),
            "deadline_s must be a positive number of seconds, got True",
        ),
        (lambda: FixedPairBrain("arena", A, B, max_open=True), "max_open must be .* got True"),
        (lambda: RunConfig(queries=True, teachers=[]), "queries must be .* got True"),
        (lambda: RunConfig(robots=False, teachers=[]), "robots must be .* got False"),
        (lambda: RunConfig(deadline_s=True, teachers=[]), "deadline_s must be .* got True"),
        (lambda: RunConfig(deadline_s="30", teachers=[]), "deadline_s must be .* got '30'"),
    ],
)
def test_booleans_and_strings_are_not_counts_or_seconds(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def _deploying_node(max_queries=6) -> RobotNode:
    from swarm.safety.deploy import SafeDeployment

    learner = make_learner("april", popsize=4, generations=1)
    learner.start(PolicySearchProblem(SC, seed=0), np.random.default_rng(3))
    return RobotNode(
        "r1",
        LearnerBrain(learner, "arena"),
        swarm_id=S,
        max_queries=max_queries,
        deadline_s=10.0,
        truth=SC,
        deployment=SafeDeployment(episodes=40, steps=10, bound="t"),
        deployment_entropy=[0, 1, 1, 2],  # one whose four decisions make one switch
    )


def test_a_deploying_robot_stores_its_certified_switches_and_resumes_them(tmp_path):
    node = _deploying_node()
    net = Net(tmp_path, [node])
    try:
        _run_with_an_oracle(net)
        dep = node.deployment
        stored = net.store.deployments("r1")
        decisions = net.store.deploy_decisions("r1")
        metrics = net.store.metrics()
        status = decode(node.status_payload(net.clock.t), Status)
    finally:
        net.close()
    # every certified switch is stored, in order, with the weights deployed
    assert dep is not None and dep.n_switches_ >= 1
    assert [n for n, _, _ in stored] == list(range(1, dep.n_switches_ + 1))
    np.testing.assert_array_equal(stored[-1][2], dep.deployed_)
    assert dep.n_decisions_ == sum(r.considered for r in dep.records_)
    assert [q for _, q, _ in stored] == [r.query for r in dep.records_ if r.deployed]
    # each answer's row carries the deployed controller's hidden utility
    assert [m["query"] for m in metrics] == list(range(1, 7))
    assert metrics[-1]["deployed_true_utility"] == node.deployed_truth()[0]
    assert status.extra["deploy_switches"] == dep.n_switches_
    assert status.extra["deployed_true_utility"] == node.deployed_truth()[0]
    # every decision is stored with its outcome, nan bounds as nan
    assert [d["query"] for d in decisions] == [r.query for r in dep.records_]
    for d, r in zip(decisions, dep.records_, strict=True):
        for k, v in d.items():
            want = getattr(r, k)
            assert v == want or (math.isnan(v) and math.isnan(want)), (k, v, want)
    # a restart continues from the last certified controller, not from the learner's best,
    # with the decision log and count of before
    with ArchiveStore(tmp_path / "archive.sqlite") as store:
        again = _deploying_node()
        again.restore(store.events("r1"), store.deployments("r1"), store.deploy_decisions("r1"))
        events = store.events("r1")
        theta = dep.deployed_
        for rows, why in (
            ([(1, 2, np.zeros(3))], "stored deployment 1 must be 90 finite weights .* got 3"),
            ([(1, 2, np.full_like(theta, np.nan))], "got 90 weights, not all finite"),
            ([(2, 2, theta)], r"numbered 1, 2, \.\.\., got \[2\]"),
        ):
            with pytest.raises(ValueError, match=why):
                _deploying_node().restore(events, rows)
        switches, log = store.deployments("r1"), store.deploy_decisions("r1")
        switched = [i for i, d in enumerate(log) if d["deployed"]]
        unswitched = [
            {**d, "deployed": False} if i == switched[0] else d for i, d in enumerate(log)
        ]
        for rows, why in (
            (
                unswitched,
                f"record {dep.n_switches_ - 1} switches after answers .*, the stored "
                f"deployments {dep.n_switches_} since then",
            ),
            ([log[1], log[0], *log[2:]], "must have increasing queries, got \\[2, 1,"),
            ([{k: v for k, v in d.items() if k != "ess"} for d in log], r"lacks \['ess'\]"),
            (
                [{**d, "considered": False} if i == switched[0] else d for i, d in enumerate(log)],
                f"decisions \\[{log[switched[0]]['query']}\\] deployed without being considered",
            ),
        ):
            with pytest.raises(ValueError, match=f"robot 'r1': .*{why}"):
                _deploying_node().restore(events, switches, rows)
    assert again.deployment is not None
    np.testing.assert_array_equal(again.deployment.deployed_, dep.deployed_)
    assert again.deployment.n_switches_ == dep.n_switches_
    assert again.deployment.n_decisions_ == dep.n_decisions_ >= 4
    assert [r.query for r in again.deployment.records_] == [r.query for r in dep.records_]
    restored = decode(again.status_payload(0.0), Status)
    assert restored.extra["deploy_decisions"] == dep.n_decisions_
    assert again.deployed_truth() == node.deployed_truth()


def test_a_deployment_is_refused_where_it_cannot_certify_anything(tmp_path):
    from swarm.safety.deploy import SafeDeployment

    with pytest.raises(ValueError, match="needs a learner's robot, got a FixedPairBrain"):
        RobotNode(
            "r1",
            FixedPairBrain("arena", A, B),
            swarm_id=S,
            max_queries=1,
            deployment=SafeDeployment(),
        )
    learner = make_learner("random")
    learner.start(PolicySearchProblem(SC, seed=0), np.random.default_rng(0))
    with pytest.raises(ValueError, match="'random' has no utility model"):
        RobotNode(
            "r1",
            LearnerBrain(learner, "arena"),
            swarm_id=S,
            max_queries=1,
            deployment=SafeDeployment(),
        )
    with pytest.raises(ValueError, match="holds deployments or deploy decisions but no answer"):
        _deploying_node().restore([], [(1, 2, np.zeros(3))])
    for kw, why in (
        ({"safe_deploy": {"bogus": 1}}, r"unknown deployment parameter\(s\) \['bogus'\]"),
        ({"safe_deploy": {}, "descriptor": "occupancy"}, "needs the sensorimotor descriptor"),
        ({"safe_deploy": {}, "learner": "expert-only"}, "'expert-only' has no utility model"),
        ({"safe_deploy": [1]}, "safe_deploy must be a dict of parameters or None"),
    ):
        with pytest.raises(ValueError, match=why):
            RunConfig(scenario="arena", **kw)
    config = RunConfig(scenario="arena", safe_deploy={"episodes": 30})
    assert RunConfig(**config.to_json()).safe_deploy == {"episodes": 30}
    # weight noise takes the (blurred) occupancy histogram, as `make run` uses it
    occ = {"noise": "parameter"}
    config = RunConfig(
        scenario="arena", descriptor="occupancy", occupancy_smooth=2, safe_deploy=occ
    )
    dep = config.deployment()
    assert dep is not None and dep.noise == "parameter"
    with pytest.raises(ValueError, match="noise=parameter needs a histogram descriptor"):
        RunConfig(scenario="arena", descriptor="parametric", safe_deploy=occ)


class _BadHookAPRIL(type(make_learner("april"))):  # type: ignore[misc]
    """APRIL whose utility_weights hook (a plugin's, say) gives the wrong number of weights."""

    def utility_weights(self):
        return np.zeros(3)


def test_a_robot_whose_gate_fails_keeps_learning_and_says_why(tmp_path):
    from swarm.safety.deploy import SafeDeployment

    learner = _BadHookAPRIL(popsize=4, generations=1)
    learner.start(PolicySearchProblem(SC, seed=0), np.random.default_rng(3))
    node = RobotNode(
        "r1",
        LearnerBrain(learner, "arena"),
        swarm_id=S,
        max_queries=4,
        deadline_s=10.0,
        truth=SC,
        deployment=SafeDeployment(episodes=20, steps=5, bound="t"),
    )
    net = Net(tmp_path, [node])
    try:
        _run_with_an_oracle(net)
        assert node.n_answers == 4 and len(net.store.metrics()) == 4
    finally:
        net.close()
    dep = node.deployment
    failed = [r for r in dep.records_ if r.reason.startswith("no decision: ValueError")]
    assert failed and "must give 16 weights, got shape (3,)" in failed[0].reason
    assert dep.n_decisions_ == 0 and dep.n_switches_ == 0
    assert node.last_error.startswith("safe deployment: ValueError")
    with pytest.raises(ValueError, match="deployment_entropy entries must be an integer >= 0"):
        RobotNode(
            "r2", LearnerBrain(learner, "arena"), swarm_id=S, max_queries=1,
            deployment=SafeDeployment(), deployment_entropy=[1, -2],
        )  # fmt: skip
