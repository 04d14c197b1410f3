"""Tests of protocol.messages and protocol.codec: round trips, the pinned wire format, and that
every bad payload raises the matching ProtocolError subclass and nothing else."""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.codec import MAX_PAYLOAD_BYTES, decode, demo_to_msg, encode, kind_of, msg_to_demo
from protocol.demonstration import Demonstration
from protocol.errors import (
    InvalidIdentifier,
    MalformedMessage,
    NonFiniteValue,
    OversizedMessage,
    ProtocolError,
    WrongKind,
    WrongVersion,
)
from protocol.messages import (
    MAX_BATCH,
    MESSAGE_TYPES,
    SCHEMA_VERSION,
    Answer,
    AnswerBatch,
    DemonstrationMsg,
    Gossip,
    Query,
    QueryBatch,
    Status,
)

SETTINGS = settings(
    max_examples=120,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# -- strategies ---------------------------------------------------------------------------------

ids = st.from_regex(r"[A-Za-z0-9_-]{1,64}", fullmatch=True)
labels = st.from_regex(r"[A-Za-z0-9_.:-]{1,128}", fullmatch=True)
finite = st.floats(allow_nan=False, allow_infinity=False)
positive = st.floats(min_value=1e-9, max_value=1e9, allow_nan=False)
unit = st.floats(min_value=0.0, max_value=1.0)
counts = st.integers(min_value=0, max_value=2**40)
float_maps = st.dictionaries(labels, finite, max_size=4)


def vectors(d: int) -> st.SearchStrategy[list[float]]:
    return st.lists(finite, min_size=d, max_size=d)


@st.composite
def demonstrations(draw: Any, d: int | None = None) -> DemonstrationMsg:
    d = draw(st.integers(1, 8)) if d is None else d
    n_robots = draw(st.integers(1, 3))
    rows = draw(st.integers(1, 5))
    row = st.lists(finite, min_size=3, max_size=3)
    tracks = draw(
        st.lists(st.lists(row, min_size=rows, max_size=rows), min_size=n_robots, max_size=n_robots)
    )
    return DemonstrationMsg(
        policy=draw(labels),
        descriptor=draw(vectors(d)),
        dt=draw(positive),
        tracks=tracks,
        summary=draw(float_maps),
    )


@st.composite
def queries(draw: Any) -> Query:
    d = draw(st.integers(1, 8))
    return Query(
        query_id=draw(ids),
        robot=draw(ids),
        teacher=draw(ids),
        scenario=draw(ids),
        iteration=draw(counts),
        sent_at=draw(finite),
        deadline_s=draw(positive),
        a=draw(demonstrations(d)),
        b=draw(demonstrations(d)),
    )


answers = st.builds(
    Answer,
    query_id=ids,
    robot=ids,
    teacher=ids,
    verdict=st.sampled_from(["a", "b", "tie", "skip"]),
    answered_at=finite,
)


@st.composite
def gossips(draw: Any) -> Gossip:
    d = draw(st.integers(1, 8))
    return Gossip(
        robot=draw(ids),
        scenario=draw(ids),
        a=draw(vectors(d)),
        b=draw(vectors(d)),
        verdict=draw(st.sampled_from(["a", "b", "tie"])),
        teacher=draw(ids),
        competence=draw(unit),
        query_id=draw(st.none() | ids),
    )


statuses = st.builds(
    Status,
    robot=ids,
    iteration=counts,
    archive_size=counts,
    answers=st.dictionaries(ids, counts, max_size=3),
    rejections=st.dictionaries(ids, counts, max_size=3),
    competence=st.dictionaries(ids, unit, max_size=3),
    utility=finite,
    reported_at=finite,
    true_utility=st.none() | finite,
    extra=float_maps,
)


@st.composite
def query_batches(draw: Any) -> QueryBatch:
    robot, teacher = draw(ids), draw(ids)
    qids = draw(st.lists(ids, min_size=1, max_size=3, unique=True))
    items = [
        msgspec.structs.replace(draw(queries()), query_id=q, robot=robot, teacher=teacher)
        for q in qids
    ]
    return QueryBatch(robot=robot, teacher=teacher, queries=items)


@st.composite
def answer_batches(draw: Any) -> AnswerBatch:
    robot, teacher = draw(ids), draw(ids)
    qids = draw(st.lists(ids, min_size=1, max_size=4, unique=True))
    items = [
        msgspec.structs.replace(draw(answers), query_id=q, robot=robot, teacher=teacher)
        for q in qids
    ]
    return AnswerBatch(robot=robot, teacher=teacher, answers=items)


messages = st.one_of(
    demonstrations(), queries(), answers, gossips(), statuses, query_batches(), answer_batches()
)


def answer() -> Answer:
    return Answer(query_id="q7", robot="r1", teacher="alice", verdict="b", answered_at=1.5)


def demo_msg(**changes: Any) -> DemonstrationMsg:
    fields = {
        "policy": "p0",
        "descriptor": [0.25, 0.75],
        "dt": 0.1,
        "tracks": [[[0.0, 0.0, 0.0], [0.01, 0.0, 0.1]], [[1.0, 1.0, 3.1], [1.0, 1.01, 3.0]]],
        "summary": {"zones_both": 1.0},
    }
    fields.update(changes)
    return DemonstrationMsg(**fields)


def query(**changes: Any) -> Query:
    fields = {
        "query_id": "q7",
        "robot": "r1",
        "teacher": "alice",
        "scenario": "arena",
        "iteration": 3,
        "sent_at": 1_700_000_000.0,
        "deadline_s": 30.0,
        "a": demo_msg(),
        "b": demo_msg(policy="p1"),
    }
    fields.update(changes)
    return Query(**fields)


def answer_batch(n: int = 2, **changes: Any) -> AnswerBatch:
    fields = {
        "robot": "r1",
        "teacher": "alice",
        "answers": [
            Answer(query_id=f"q{i}", robot="r1", teacher="alice", verdict="a", answered_at=1.5)
            for i in range(n)
        ],
    }
    fields.update(changes)
    return AnswerBatch(**fields)


def query_batch(n: int = 2, **changes: Any) -> QueryBatch:
    fields = {
        "robot": "r1",
        "teacher": "alice",
        "queries": [query(query_id=f"q{i}") for i in range(n)],
    }
    fields.update(changes)
    return QueryBatch(**fields)


def raw(msg: Any) -> dict[str, Any]:
    """The message as the plain msgpack map a foreign implementation would produce."""
    return msgspec.msgpack.decode(encode(msg))


def pack(obj: Any) -> bytes:
    return msgspec.msgpack.encode(obj)


def float_paths(obj: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    if type(obj) is float:
        return [path]
    if isinstance(obj, dict):
        return [p for k, v in obj.items() for p in float_paths(v, (*path, k))]
    if isinstance(obj, list):
        return [p for i, v in enumerate(obj) for p in float_paths(v, (*path, i))]
    return []


def all_paths(obj: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    here = [path] if path else []
    if isinstance(obj, dict):
        return here + [p for k, v in obj.items() for p in all_paths(v, (*path, k))]
    if isinstance(obj, list):
        return here + [p for i, v in enumerate(obj) for p in all_paths(v, (*path, i))]
    return here


def set_path(obj: Any, path: tuple[Any, ...], value: Any) -> None:
    for step in path[:-1]:
        obj = obj[step]
    obj[path[-1]] = value


def get_path(obj: Any, path: tuple[Any, ...]) -> Any:
    for step in path:
        obj = obj[step]
    return obj


# -- round trips and the pinned format ----------------------------------------------------------


@SETTINGS
@given(messages)
def test_every_message_round_trips(msg: Any) -> None:
    assert decode(encode(msg), type(msg)) == msg
    assert decode(encode(msg), MESSAGE_TYPES) == msg


def test_answer_encoding_is_pinned() -> None:
    # the example of docs/protocol.md: kind first, then v, then the fields in declaration order,
    # floats as float64
    documented = bytes.fromhex(
        "87 a4 6b 69 6e 64 a6 61 6e 73 77 65 72 a1 76 01 a8 71 75 65 72 79 5f 69 64 a9 72 31 2d"
        " 30 30 30 30 30 37 a5 72 6f 62 6f 74 a2 72 31 a7 74 65 61 63 68 65 72 a5 61 6c 69 63 65"
        " a7 76 65 72 64 69 63 74 a1 62 ab 61 6e 73 77 65 72 65 64 5f 61 74 cb 41 da 55 6e 40 10"
        " 00 00"
    )
    msg = Answer(
        query_id="r1-000007", robot="r1", teacher="alice", verdict="b", answered_at=1767225600.25
    )
    assert encode(msg) == documented
    assert decode(documented, Answer) == msg
    assert documented[:7] == b"\x87\xa4kind\xa6"  # a 7-entry map whose first key is "kind"


def test_decoding_accepts_any_field_order_and_integer_floats() -> None:
    # a foreign encoder may order keys differently and write 2.0 as the integer 2
    payload = pack(
        {
            "answered_at": 2,
            "verdict": "tie",
            "teacher": "alice",
            "robot": "r1",
            "query_id": "q7",
            "v": 1,
            "kind": "answer",
        }
    )
    msg = decode(payload, Answer)
    assert msg == Answer(query_id="q7", robot="r1", teacher="alice", verdict="tie", answered_at=2.0)
    assert type(msg.answered_at) is float


def test_defaulted_fields_may_be_omitted_on_the_wire() -> None:
    m = raw(
        Gossip(
            robot="r1", scenario="arena", a=[1.0], b=[0.0], verdict="a", teacher="t", competence=0.5
        )
    )
    del m["query_id"]
    assert decode(pack(m), Gossip).query_id is None


def test_kind_of_names_every_message() -> None:
    assert [kind_of(c) for c in MESSAGE_TYPES] == [
        "demonstration",
        "query",
        "answer",
        "gossip",
        "status",
        "query_batch",
        "answer_batch",
    ]
    with pytest.raises(TypeError):
        kind_of(dict)


# -- Demonstration conversion -------------------------------------------------------------------


@SETTINGS
@given(
    n_robots=st.integers(1, 3),
    rows=st.integers(1, 6),
    d=st.integers(1, 6),
    seed=st.integers(0, 2**32 - 1),
)
def test_demonstration_round_trips_bit_exactly(n_robots: int, rows: int, d: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    # wide dynamic range, subnormals and signed zeros must all survive
    tracks = rng.normal(size=(n_robots, rows, 3)) * 10.0 ** rng.integers(
        -310, 300, (n_robots, rows, 3)
    )
    tracks[0, 0, 0] = -0.0
    demo = Demonstration(
        scenario="arena",
        policy="gen3:cand7",
        tracks=tracks,
        descriptor=rng.dirichlet(np.ones(d)),
        dt=0.05,
        summary={"zones_both": 2.0, "reached_exit_step": 17.0},
    )
    wire = decode(encode(demo_to_msg(demo)), DemonstrationMsg)
    back = msg_to_demo(wire, "arena")
    assert back.tracks.dtype == np.float64 and back.descriptor.dtype == np.float64
    assert back.tracks.shape == (n_robots, rows, 3)
    assert back.tracks.tobytes() == demo.tracks.tobytes()
    assert back.descriptor.tobytes() == demo.descriptor.tobytes()
    assert (back.scenario, back.policy, back.dt, back.summary) == (
        "arena",
        "gen3:cand7",
        0.05,
        {"zones_both": 2.0, "reached_exit_step": 17.0},
    )
    assert back.sensors is None and back.actions is None


def test_query_carries_two_demonstrations() -> None:
    rng = np.random.default_rng(0)
    demos = [
        Demonstration(
            "arena", f"p{i}", rng.normal(size=(2, 501, 3)), rng.dirichlet(np.ones(16)), 0.1
        )
        for i in range(2)
    ]
    q = query(a=demo_to_msg(demos[0]), b=demo_to_msg(demos[1]))
    got = decode(encode(q), Query)
    assert got == q
    for demo, msg in zip(demos, (got.a, got.b), strict=True):
        assert np.array_equal(msg_to_demo(msg, got.scenario).tracks, demo.tracks)
    assert (got.a.n_robots, got.a.steps) == (2, 500)


def test_demo_to_msg_rejects_an_empty_descriptor() -> None:
    demo = Demonstration("arena", "p0", np.zeros((1, 2, 3)), np.zeros(0), 0.1)
    with pytest.raises(MalformedMessage, match="descriptor must be a non-empty list"):
        demo_to_msg(demo)


# -- construction-time validation ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("build", "error", "message"),
    [
        (lambda: query(robot="r/1"), InvalidIdentifier, "Query.robot must match"),
        (lambda: query(teacher="*"), InvalidIdentifier, "Query.teacher must match"),
        (lambda: query(query_id="q" * 65), InvalidIdentifier, "Query.query_id must match"),
        (lambda: query(iteration=-1), MalformedMessage, "Query.iteration must be an integer in"),
        # above int64: not every reader can hold it
        (lambda: query(iteration=2**63), MalformedMessage, "must be an integer in [0, 2**63 - 1]"),
        (lambda: query(deadline_s=0.0), MalformedMessage, "Query.deadline_s must be > 0"),
        (lambda: query(sent_at=math.inf), NonFiniteValue, "Query.sent_at must be finite"),
        (
            lambda: query(b=demo_msg(descriptor=[1.0, 0.0, 0.0])),
            MalformedMessage,
            "descriptors of the same length, got 2 and 3",
        ),
        (lambda: demo_msg(descriptor=[]), MalformedMessage, "got length 0"),
        (lambda: demo_msg(descriptor=[0.5, math.nan]), NonFiniteValue, "descriptor[1]"),
        (lambda: demo_msg(dt=-0.1), MalformedMessage, "dt must be > 0 seconds"),
        (lambda: demo_msg(tracks=[]), MalformedMessage, "tracks must be a non-empty list"),
        (
            lambda: demo_msg(tracks=[[[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]]),
            MalformedMessage,
            "robot 0 has 1, robot 1 has 2",
        ),
        (
            lambda: demo_msg(tracks=[[[0.0, 0.0, 0.0], [1.0, 1.0]]]),
            MalformedMessage,
            "tracks[0][1] must be [x, y, heading], got length 2",
        ),
        (
            lambda: demo_msg(tracks=[[[0.0, 0.0, 0.0], [1.0, -math.inf, 1.0]]]),
            NonFiniteValue,
            "tracks[0][1][1] must be finite, got -inf",
        ),
        (lambda: demo_msg(policy="a policy"), InvalidIdentifier, "policy must match"),
        (lambda: demo_msg(summary={"ok": math.nan}), NonFiniteValue, "summary['ok']"),
        (lambda: demo_msg(v=2), WrongVersion, "DemonstrationMsg.v must be schema version 1"),
        (
            lambda: Answer(query_id="q", robot="r", teacher="t", verdict="maybe", answered_at=0.0),
            MalformedMessage,
            "Answer.verdict must be one of ('a', 'b', 'tie', 'skip'), got 'maybe'",
        ),
        (
            lambda: Gossip(
                robot="r",
                scenario="s",
                a=[1.0],
                b=[0.0],
                verdict="skip",
                teacher="t",
                competence=0.5,
            ),
            MalformedMessage,
            "Gossip.verdict must be one of ('a', 'b', 'tie')",
        ),
        (
            lambda: Gossip(
                robot="r",
                scenario="s",
                a=[1.0],
                b=[0.0, 1.0],
                verdict="a",
                teacher="t",
                competence=0.5,
            ),
            MalformedMessage,
            "same length, got 1 and 2",
        ),
        (
            lambda: Gossip(
                robot="r", scenario="s", a=[1.0], b=[0.0], verdict="a", teacher="t", competence=1.5
            ),
            MalformedMessage,
            "Gossip.competence must be in [0, 1], got 1.5",
        ),
        (
            lambda: Status(
                robot="r",
                iteration=0,
                archive_size=0,
                answers={"t": -1},
                rejections={},
                competence={},
                utility=0.0,
                reported_at=0.0,
            ),
            MalformedMessage,
            "Status.answers['t'] must be an integer in [0, 2**63 - 1], got -1",
        ),
        (
            lambda: Status(
                robot="r",
                iteration=0,
                archive_size=0,
                answers={},
                rejections={},
                competence={"a b": 0.5},
                utility=0.0,
                reported_at=0.0,
            ),
            InvalidIdentifier,
            "Status.competence key must match",
        ),
        (
            lambda: Status(
                robot="r",
                iteration=0,
                archive_size=0,
                answers={},
                rejections={},
                competence={},
                utility=0.0,
                reported_at=0.0,
                true_utility=math.nan,
            ),
            NonFiniteValue,
            "Status.true_utility must be finite",
        ),
        (
            lambda: answer_batch(answers=[]),
            MalformedMessage,
            "AnswerBatch.answers must be a list of 1 to 256 Answer messages, got length 0",
        ),
        (
            lambda: answer_batch(answers=[answer(), answer()]),
            MalformedMessage,
            "AnswerBatch.answers[1] repeats query_id 'q7'",
        ),
        (
            lambda: answer_batch(robot="r2"),
            MalformedMessage,
            "AnswerBatch.answers[0] is between robot 'r1' and teacher 'alice'; every Answer of the "
            "batch must be between 'r2' and 'alice'",
        ),
        (
            lambda: answer_batch(answers=[query()]),
            MalformedMessage,
            "AnswerBatch.answers[0] must be of type Answer, got Query",
        ),
        (
            lambda: query_batch(teacher="bob"),
            MalformedMessage,
            "QueryBatch.queries[0] is between robot 'r1' and teacher 'alice'; every Query of the "
            "batch must be between 'r1' and 'bob'",
        ),
        (
            lambda: query_batch(queries=[query(query_id="q1"), query(query_id="q1")]),
            MalformedMessage,
            "QueryBatch.queries[1] repeats query_id 'q1'",
        ),
        (
            lambda: query_batch(queries=[query(query_id=f"q{i}") for i in range(MAX_BATCH + 1)]),
            MalformedMessage,
            "QueryBatch.queries must be a list of 1 to 256 Query messages, got length 257",
        ),
        (lambda: query_batch(robot="r 1"), InvalidIdentifier, "QueryBatch.robot must match"),
        (lambda: query_batch(queries=(query(),)), MalformedMessage, "got tuple"),
    ],
)
def test_construction_validates(build: Any, error: type, message: str) -> None:
    with pytest.raises(error, match=re.escape(message)):
        build()


def test_encode_refuses_non_messages_and_oversized_messages() -> None:
    with pytest.raises(TypeError, match="expected one of"):
        encode({"kind": "answer"})  # type: ignore[arg-type]
    rows = MAX_PAYLOAD_BYTES // 28 + 1  # a row costs 1 + 3 * 9 bytes
    big = demo_msg(tracks=[[[0.5, 0.5, 0.5]] * rows], descriptor=[1.0])
    with pytest.raises(OversizedMessage, match=f"more than the {MAX_PAYLOAD_BYTES} allowed"):
        encode(big)


def test_decode_refuses_a_non_message_expected_type() -> None:
    with pytest.raises(TypeError, match="expected must be a message class"):
        decode(encode(answer()), dict)
    with pytest.raises(TypeError, match="expected must be a message class"):
        decode(encode(answer()), ())


# -- targeted bad payloads ----------------------------------------------------------------------


def test_oversized_payload_is_refused_before_decoding() -> None:
    with pytest.raises(OversizedMessage, match=f"is {MAX_PAYLOAD_BYTES + 1} bytes"):
        decode(b"\x00" * (MAX_PAYLOAD_BYTES + 1), Answer)
    assert decode(encode(answer()), Answer) == answer()  # the limit is not hit by small ones


@pytest.mark.parametrize(
    ("payload", "error", "message"),
    [
        (b"", MalformedMessage, "not valid msgpack"),
        (b"\xc1", MalformedMessage, "not valid msgpack"),
        (pack([1, 2, 3]), MalformedMessage, "expected a msgpack map, got list"),
        (pack("answer"), MalformedMessage, "expected a msgpack map, got str"),
        (pack({"kind": "answer"}), MalformedMessage, "no 'v'"),
        (pack({"v": 1}), MalformedMessage, "no 'kind'"),
        (pack({"v": 2, "kind": "answer"}), WrongVersion, "expected schema version 1, got v=2"),
        (pack({"v": "1", "kind": "answer"}), WrongVersion, "got v='1'"),
        (pack({"v": 1.0, "kind": "answer"}), WrongVersion, "got v=1.0"),
        (pack({"v": 1, "kind": "hello"}), WrongKind, "expected kind in ('answer',), got 'hello'"),
        (pack({"v": 1, "kind": ["answer"]}), WrongKind, "got ['answer']"),
        (b"\x91" * 100_000, MalformedMessage, "nested too deeply"),
        (b"\xdd\xff\xff\xff\xff", MalformedMessage, "not valid msgpack"),
    ],
)
def test_bad_payloads(payload: bytes, error: type, message: str) -> None:
    with pytest.raises(error, match=re.escape(message)):
        decode(payload, Answer)


def test_wrong_kind_is_reported_for_a_valid_message_of_another_kind() -> None:
    with pytest.raises(
        WrongKind, match=re.escape("expected kind in ('query', 'gossip'), got 'answer'")
    ):
        decode(encode(answer()), (Query, Gossip))


def test_version_is_checked_before_kind_and_fields() -> None:
    m = raw(answer())
    m["v"] = 2
    m["kind"] = "nonsense"
    m["extra_field"] = 1
    with pytest.raises(WrongVersion):
        decode(pack(m), Answer)
    m = raw(answer())
    m["v"] = 2
    with pytest.raises(WrongVersion):  # a future version with a v1-compatible shape
        decode(pack(m), Answer)


@pytest.mark.parametrize(
    ("mutate", "error", "message"),
    [
        (lambda m: m.pop("verdict"), MalformedMessage, "missing required field `verdict`"),
        (lambda m: m.update(colour="red"), MalformedMessage, "unknown field `colour`"),
        (lambda m: m.update(verdict="maybe"), MalformedMessage, "`$.verdict`"),
        (lambda m: m.update(answered_at=True), MalformedMessage, "Expected `float`, got `bool`"),
        (lambda m: m.update(answered_at=math.nan), NonFiniteValue, "Answer.answered_at"),
        (lambda m: m.update(robot="r 1"), InvalidIdentifier, "Answer.robot must match"),
    ],
)
def test_mutated_answers(mutate: Any, error: type, message: str) -> None:
    m = raw(answer())
    mutate(m)
    with pytest.raises(error, match=re.escape(message)):
        decode(pack(m), Answer)


def test_integer_fields_refuse_floats_and_negatives() -> None:
    m = raw(query())
    m["iteration"] = 3.0
    with pytest.raises(
        MalformedMessage, match=re.escape("Expected `int`, got `float` - at `$.iteration`")
    ):
        decode(pack(m), Query)
    m["iteration"] = -3
    with pytest.raises(MalformedMessage, match="iteration must be an integer in"):
        decode(pack(m), Query)
    m["iteration"] = 2**64 - 1  # a valid msgpack uint64, out of the protocol's range
    with pytest.raises(MalformedMessage, match="iteration must be an integer in"):
        decode(pack(m), Query)
    m["iteration"] = 2**63 - 1
    assert decode(pack(m), Query).iteration == 2**63 - 1


@pytest.mark.parametrize(("v", "error"), [(2, WrongVersion), (1.0, MalformedMessage)])
def test_a_nested_v_is_a_wrong_version_only_when_it_is_an_integer(v, error) -> None:
    # docs/protocol.md section 6: a nested v that is not an integer is a mistyped field
    m = raw(query())
    m["a"]["v"] = v
    with pytest.raises(error):
        decode(pack(m), Query)
    top = raw(query())
    top["v"] = v
    with pytest.raises(WrongVersion):  # at the top level, any v but the integer 1
        decode(pack(top), Query)


def test_nested_demonstration_problems_name_their_place() -> None:
    m = raw(query())
    m["b"]["v"] = 2
    with pytest.raises(WrongVersion, match=re.escape("Query.b: DemonstrationMsg.v")):
        decode(pack(m), Query)
    m = raw(query())
    del m["a"]["kind"]
    with pytest.raises(MalformedMessage, match="missing required field `kind`"):
        decode(pack(m), Query)
    m = raw(query())
    m["a"]["kind"] = "answer"
    with pytest.raises(MalformedMessage, match=re.escape("$.a.kind")):
        decode(pack(m), Query)
    m = raw(query())
    m["a"]["tracks"][1][0][2] = math.inf
    with pytest.raises(
        NonFiniteValue, match=re.escape("Query.a: DemonstrationMsg.tracks[1][0][2]")
    ):
        decode(pack(m), Query)
    m = raw(query())
    m["a"]["tracks"][1].append([1.0, 2.0, 3.0])
    with pytest.raises(MalformedMessage, match="robot 0 has 2, robot 1 has 3"):
        decode(pack(m), Query)


def test_non_finite_value_wins_over_other_problems_in_the_same_payload() -> None:
    m = raw(query())
    m["a"]["tracks"][0][1][0] = math.nan
    m["a"]["tracks"][0][0] = [0.0, 0.0]  # a second, structural problem
    m["b"]["unknown"] = 1  # and a third
    with pytest.raises(NonFiniteValue, match=re.escape("$.a.tracks[0][1][0]")):
        decode(pack(m), Query)


# -- the batch extension on the wire -----------------------------------------------------------


def test_batches_carry_complete_v1_messages() -> None:
    m = raw(answer_batch(2))
    assert list(m) == ["kind", "v", "robot", "teacher", "answers"]
    assert (m["kind"], m["v"], m["robot"], m["teacher"]) == ("answer_batch", 1, "r1", "alice")
    assert m["answers"][1] == raw(
        Answer(query_id="q1", robot="r1", teacher="alice", verdict="a", answered_at=1.5)
    )
    q = raw(query_batch(2))
    assert q["kind"] == "query_batch" and q["queries"][0] == raw(query(query_id="q0"))
    assert decode(pack(q), (Query, QueryBatch)) == query_batch(2)
    # a v1 message is still a v1 message where a batch is also accepted
    assert decode(encode(answer()), (Answer, AnswerBatch)) == answer()


def test_the_documented_answer_batch_example_decodes() -> None:
    # docs/protocol.md section 5.6, as msgpack-as-JSON
    example = {
        "kind": "answer_batch",
        "v": 1,
        "robot": "r1",
        "teacher": "alice",
        "answers": [
            {
                "kind": "answer",
                "v": 1,
                "query_id": "q0-4",
                "robot": "r1",
                "teacher": "alice",
                "verdict": "a",
                "answered_at": 1767225600.25,
            },
            {
                "kind": "answer",
                "v": 1,
                "query_id": "q0-5",
                "robot": "r1",
                "teacher": "alice",
                "verdict": "tie",
                "answered_at": 1767225600.25,
            },
        ],
    }
    got = decode(pack(example), (Answer, AnswerBatch))
    assert type(got) is AnswerBatch
    assert [(a.query_id, a.verdict) for a in got.answers] == [("q0-4", "a"), ("q0-5", "tie")]
    assert raw(got) == example


def _batch_payload(mutate: Any, batch: Any = None) -> bytes:
    m = raw(answer_batch(3) if batch is None else batch)
    mutate(m)
    return pack(m)


@pytest.mark.parametrize(
    ("mutate", "error", "message"),
    [
        (
            lambda m: m["answers"][2].update(query_id="q0"),
            MalformedMessage,
            "AnswerBatch.answers[2] repeats query_id 'q0'",
        ),
        (
            lambda m: m["answers"][1].update(robot="r2"),
            MalformedMessage,
            "AnswerBatch.answers[1] is between robot 'r2' and teacher 'alice'",
        ),
        (
            lambda m: m["answers"][0].update(teacher="bob"),
            MalformedMessage,
            "AnswerBatch.answers[0] is between robot 'r1' and teacher 'bob'",
        ),
        (lambda m: m["answers"][1].update(v=2), WrongVersion, "AnswerBatch.answers[1]: Answer.v"),
        (
            lambda m: m["answers"][1].update(answered_at=math.inf),
            NonFiniteValue,
            "AnswerBatch.answers[1]: Answer.answered_at must be finite",
        ),
        (lambda m: m["answers"][1].update(kind="query"), MalformedMessage, "answers[1].kind"),
        (lambda m: m["answers"][1].pop("kind"), MalformedMessage, "invalid answer_batch message"),
        (lambda m: m["answers"][1].update(verdict="maybe"), MalformedMessage, "answers[1]"),
        (
            lambda m: m["answers"][1].update(robot="r 1"),
            InvalidIdentifier,
            "AnswerBatch.answers[1]: Answer.robot must match",
        ),
        (lambda m: m.update(answers=[]), MalformedMessage, "got length 0"),
        (lambda m: m.update(answers=m["answers"][0]), MalformedMessage, "answer_batch"),
        (lambda m: m.update(extra=1), MalformedMessage, "invalid answer_batch message"),
        (lambda m: m.pop("teacher"), MalformedMessage, "invalid answer_batch message"),
        (lambda m: m.update(v=2), WrongVersion, "got v=2"),
    ],
)
def test_bad_answer_batches(mutate: Any, error: type, message: str) -> None:
    with pytest.raises(error, match=re.escape(message)):
        decode(_batch_payload(mutate), (Answer, AnswerBatch))


@pytest.mark.parametrize(
    ("mutate", "error", "message"),
    [
        (
            lambda m: m["queries"][1].update(robot="r9"),
            MalformedMessage,
            "QueryBatch.queries[1] is between robot 'r9' and teacher 'alice'",
        ),
        (
            lambda m: m["queries"][1].update(query_id="q0"),
            MalformedMessage,
            "QueryBatch.queries[1] repeats query_id 'q0'",
        ),
        (
            lambda m: m["queries"][1]["a"]["tracks"][0][1].__setitem__(2, math.nan),
            NonFiniteValue,
            "QueryBatch.queries[1].a: DemonstrationMsg.tracks[0][1][2] must be finite",
        ),
        (
            lambda m: m["queries"][0]["b"].update(kind="answer"),
            MalformedMessage,
            "invalid query_batch message",
        ),
        (lambda m: m["queries"][0]["b"].update(v=0), WrongVersion, "QueryBatch.queries[0].b"),
        (lambda m: m["queries"].append(raw(answer())), MalformedMessage, "queries[2].kind"),
    ],
)
def test_bad_query_batches(mutate: Any, error: type, message: str) -> None:
    with pytest.raises(error, match=re.escape(message)):
        decode(_batch_payload(mutate, query_batch(2)), (Query, QueryBatch))


def test_a_batch_is_refused_where_only_v1_is_expected_and_oversized_batches_are_refused() -> None:
    with pytest.raises(
        WrongKind, match=re.escape("expected kind in ('answer',), got 'answer_batch'")
    ):
        decode(encode(answer_batch(2)), Answer)
    big = demo_msg(tracks=[[[0.5, 0.5, 0.5]] * 20_000], descriptor=[1.0])  # ~0.5 MiB each
    batch = query_batch(queries=[query(query_id=f"q{i}", a=big, b=big) for i in range(5)])
    with pytest.raises(OversizedMessage, match=f"more than the {MAX_PAYLOAD_BYTES} allowed"):
        encode(batch)
    payload = msgspec.msgpack.encode(batch)  # a foreign sender ignoring the limit
    with pytest.raises(OversizedMessage, match=f"is {len(payload)} bytes"):
        decode(payload, QueryBatch)


def test_msg_to_demo_builds_what_the_validating_constructor_builds() -> None:
    msg = demo_msg(summary={"zones_both": 1, "t": 0.5})  # an int summary value becomes a float
    got = msg_to_demo(msg, "arena")
    want = Demonstration(
        scenario="arena",
        policy=msg.policy,
        tracks=np.array(msg.tracks),
        descriptor=np.array(msg.descriptor),
        dt=msg.dt,
        summary=dict(msg.summary),
    )
    names = [f.name for f in dataclasses.fields(Demonstration)]
    assert sorted(vars(got)) == sorted(names)  # every field set, no other attribute
    for name in names:
        a, b = getattr(got, name), getattr(want, name)
        if isinstance(b, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
        else:
            assert a == b and type(a) is type(b), name
    assert type(got.summary["zones_both"]) is float
    assert (got.n_robots, got.steps) == (2, 1)


# -- fuzzing: nothing but ProtocolError ---------------------------------------------------------


@SETTINGS
@given(st.binary(max_size=256))
def test_random_bytes_raise_protocol_errors(payload: bytes) -> None:
    with pytest.raises(ProtocolError):
        decode(payload, MESSAGE_TYPES)


json_like = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats()
    | st.text(max_size=8)
    | st.binary(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(
            st.sampled_from(["v", "kind", "a", "b", "robot", "tracks"]) | st.text(max_size=4),
            inner,
            max_size=4,
        )
    ),
    max_leaves=20,
)


@SETTINGS
@given(json_like, st.sampled_from(["answer", "query", "gossip", "status", "demonstration", "x"]))
def test_valid_msgpack_of_wrong_shape_raises_protocol_errors(obj: Any, kind: str) -> None:
    if isinstance(obj, dict) and obj.get("kind") is None:
        obj = {**obj, "v": 1, "kind": kind}  # reach the field checks, not only the header
    with pytest.raises(ProtocolError):
        decode(pack(obj), MESSAGE_TYPES)


@SETTINGS
@given(messages, st.data())
def test_flipped_bytes_raise_protocol_errors_or_decode_validly(msg: Any, data: Any) -> None:
    payload = bytearray(encode(msg))
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.integers(0, len(payload) - 1))
        payload[i] ^= data.draw(st.integers(1, 255))
    try:
        got = decode(bytes(payload), type(msg))
    except ProtocolError:
        return
    assert type(got) is type(msg)  # e.g. a flipped mantissa bit: still a valid message


@SETTINGS
@given(messages, st.data())
def test_truncated_payloads_raise_protocol_errors(msg: Any, data: Any) -> None:
    payload = encode(msg)
    cut = data.draw(st.integers(0, len(payload) - 1))
    with pytest.raises(ProtocolError):
        decode(payload[:cut], type(msg))


@SETTINGS
@given(messages, st.data(), st.sampled_from([math.nan, math.inf, -math.inf]))
def test_injected_non_finite_floats_raise_non_finite_value(msg: Any, data: Any, bad: float) -> None:
    m = raw(msg)
    paths = float_paths(m)
    if not paths:  # e.g. a Status whose maps are empty still has utility and reported_at
        pytest.fail(f"{type(msg).__name__} has no float")
    set_path(m, data.draw(st.sampled_from(paths)), bad)
    with pytest.raises(NonFiniteValue):
        decode(pack(m), type(msg))


@SETTINGS
@given(messages, st.data())
def test_mistyped_values_raise_the_matching_error(msg: Any, data: Any) -> None:
    m = raw(msg)
    path = data.draw(st.sampled_from(all_paths(m)))
    old = get_path(m, path)
    replacement = {str: 1.5, type(None): []}.get(type(old), "x")
    set_path(m, path, replacement)
    if path == ("v",):
        expected: type = WrongVersion
    elif path == ("kind",):
        expected = WrongKind
    else:
        expected = MalformedMessage
    with pytest.raises(expected):
        decode(pack(m), type(msg))


@SETTINGS
@given(messages, st.data())
def test_removed_or_added_fields_raise_malformed(msg: Any, data: Any) -> None:
    m = raw(msg)
    required = [
        k for k in m if k not in ("v", "kind", "summary", "query_id", "true_utility", "extra")
    ]
    if data.draw(st.booleans()):
        del m[data.draw(st.sampled_from(required))]
    else:
        m[data.draw(st.text(min_size=1, max_size=6).filter(lambda k: k not in m))] = 0
    with pytest.raises(MalformedMessage):
        decode(pack(m), type(msg))


def test_schema_version_constant() -> None:
    assert SCHEMA_VERSION == 1
    assert raw(answer())["v"] == 1


# ---------------------------------------------------------------- the constructors' fast paths

_FP_DEMO = dict(policy="p", descriptor=[0.5, 0.5], dt=0.1, tracks=[[[0.0, 0.0, 0.0]]])
_FP_QUERY = dict(
    query_id="q0-1",
    robot="r1",
    teacher="t1",
    scenario="arena",
    iteration=0,
    sent_at=10.0,
    deadline_s=5.0,
)
_FP_ANSWER = dict(query_id="q0-1", robot="r1", teacher="t1", verdict="a", answered_at=10.0)


@pytest.mark.parametrize(
    ("cls", "change", "error", "text"),
    [
        (DemonstrationMsg, {"v": True}, WrongVersion, "schema version"),
        (DemonstrationMsg, {"policy": "a/b"}, InvalidIdentifier, "policy"),
        (DemonstrationMsg, {"dt": 0.0}, MalformedMessage, "dt must be > 0"),
        (DemonstrationMsg, {"dt": math.inf}, NonFiniteValue, "dt"),
        (DemonstrationMsg, {"descriptor": [0.5, math.nan]}, NonFiniteValue, r"descriptor\[1\]"),
        (DemonstrationMsg, {"descriptor": []}, MalformedMessage, "descriptor"),
        (DemonstrationMsg, {"tracks": [[[0.0, 0.0]]]}, MalformedMessage, r"tracks\[0\]\[0\]"),
        (
            DemonstrationMsg,
            {"tracks": [[[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]] * 2]},
            MalformedMessage,
            "same number of rows",
        ),
        (DemonstrationMsg, {"tracks": [[[0.0, -math.inf, 0.0]]]}, NonFiniteValue, "tracks"),
        (DemonstrationMsg, {"summary": {"z": math.nan}}, NonFiniteValue, "summary"),
        (Query, {"v": 2}, WrongVersion, "Query.v"),
        (Query, {"query_id": "q 1"}, InvalidIdentifier, "Query.query_id"),
        (Query, {"scenario": ""}, InvalidIdentifier, "Query.scenario"),
        (Query, {"iteration": True}, MalformedMessage, "Query.iteration"),
        (Query, {"iteration": -1}, MalformedMessage, "Query.iteration"),
        (Query, {"sent_at": math.nan}, NonFiniteValue, "Query.sent_at"),
        (Query, {"deadline_s": 0.0}, MalformedMessage, "Query.deadline_s"),
        (Query, {"deadline_s": math.inf}, NonFiniteValue, "Query.deadline_s"),
        (Answer, {"v": 1.0}, WrongVersion, "Answer.v"),
        (Answer, {"teacher": "t*"}, InvalidIdentifier, "Answer.teacher"),
        (Answer, {"verdict": "A"}, MalformedMessage, "Answer.verdict"),
        (Answer, {"answered_at": -math.inf}, NonFiniteValue, "Answer.answered_at"),
        (Answer, {"answered_at": True}, MalformedMessage, "Answer.answered_at"),
    ],
)
def test_the_fast_path_of_a_constructor_refuses_what_the_full_checks_refuse(
    cls, change, error, text
):
    base = {DemonstrationMsg: _FP_DEMO, Answer: _FP_ANSWER}.get(cls)
    if cls is Query:
        base = dict(_FP_QUERY, a=DemonstrationMsg(**_FP_DEMO), b=DemonstrationMsg(**_FP_DEMO))
    cls(**base)  # the unchanged message is valid
    with pytest.raises(error, match=text):
        cls(**dict(base, **change))


def test_the_full_checks_still_accept_what_the_fast_path_leaves_to_them():
    # an overflowing sum of finite floats, ints where floats go, a summary, a tuple row
    big = DemonstrationMsg(policy="p", descriptor=[1e308, 1e308], dt=1, tracks=[[(0.0, 0, 0)]])
    assert big.descriptor == [1e308, 1e308]
    demo = DemonstrationMsg(**dict(_FP_DEMO, summary={"zones": 2.0}))
    q = Query(**dict(_FP_QUERY, sent_at=10, deadline_s=5, a=demo, b=demo))
    assert (q.sent_at, q.deadline_s) == (10, 5)
    assert Answer(**dict(_FP_ANSWER, answered_at=3)).answered_at == 3
    with pytest.raises(MalformedMessage, match="same length"):
        Query(**dict(_FP_QUERY, a=demo, b=DemonstrationMsg(**dict(_FP_DEMO, descriptor=[1.0]))))


@pytest.mark.parametrize(
    ("field", "value", "text"),
    [
        ("descriptor", [0.5, True], r"descriptor\[1\] must be a float, got bool"),
        ("descriptor", [np.float64(0.5)], r"descriptor\[0\] must be a float, got float64"),
        ("descriptor", [0.5, np.float32(0.5)], r"descriptor\[1\] must be a float, got float32"),
        ("tracks", [[[0.0, 0.0, np.float64(1.0)]]], r"tracks\[0\]\[0\]\[2\] must be a float"),
        ("tracks", [[[0.0, 0.0, 0.0], np.zeros(3)]], r"tracks\[0\]\[1\]\[0\] must be a float"),
    ],
)
def test_a_constructor_refuses_values_that_cannot_go_on_the_wire(field, value, text):
    # a bool would be encoded as msgpack true, which every receiver refuses; msgspec cannot
    # encode a numpy scalar at all: neither may be built (messages.py's promise)
    with pytest.raises(MalformedMessage, match=text):
        DemonstrationMsg(**dict(_FP_DEMO, **{field: value}))
    gossip = dict(robot="r1", scenario="arena", verdict="a", teacher="t1", competence=0.9)
    if field == "descriptor":
        with pytest.raises(MalformedMessage, match="Gossip.b"):
            Gossip(a=[0.5] * len(value), b=value, **gossip)


def test_messages_are_not_tracked_by_the_garbage_collector():
    import gc

    demo = DemonstrationMsg(**_FP_DEMO)
    q = Query(**dict(_FP_QUERY, a=demo, b=demo))
    batch = decode(encode(QueryBatch(robot="r1", teacher="t1", queries=[q])), QueryBatch)
    assert batch.queries == [q]
    for msg in (demo, q, batch, batch.queries[0], batch.queries[0].a):
        assert not gc.is_tracked(msg)


# -- integers beyond the float range (only Python code builds them: msgpack ints have 64 bits) ---


@pytest.mark.parametrize(
    "build, where",
    [
        (lambda: msgspec.structs.replace(answer(), answered_at=10**400), "Answer.answered_at"),
        (lambda: demo_msg(descriptor=[0.5, 10**400]), "DemonstrationMsg.descriptor[1]"),
        (lambda: demo_msg(tracks=[[[0.0, 0.0, 0.0], [1.0, -(10**400), 0.0]]]), "tracks[0][1][1]"),
    ],
)
def test_an_integer_too_large_for_a_float_is_a_non_finite_value(build: Any, where: str) -> None:
    with pytest.raises(NonFiniteValue, match=re.escape(where) + ".*too large for a float"):
        build()
