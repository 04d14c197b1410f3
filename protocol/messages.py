"""Wire message schemas, protocol v1 and its batch extension: frozen msgspec structs with a
version and a kind.

Every message is a msgpack map carrying ``v`` (the schema version, `SCHEMA_VERSION`) and ``kind``
(the msgspec tag: ``"demonstration"``, ``"query"``, ``"answer"``, ``"gossip"``, ``"status"``, and
the batch extension ``"query_batch"``, ``"answer_batch"``).
Constructing a message validates it (``__post_init__``), so a node cannot build what a receiver
would reject; `protocol.codec.decode` builds the same structs from received bytes and so applies
the same rules, plus the structural ones (types, missing and unknown fields, ``kind``, ``v``).

Validation rules (`docs/protocol.md` is the normative text):

- identifiers (``robot``, ``teacher``, ``query_id``, ``scenario``, keys of the per-teacher maps)
  match ``[A-Za-z0-9_-]{1,64}``, so each is usable as one key-expression chunk;
- labels (``policy``, keys of ``summary`` and ``extra``) match ``[A-Za-z0-9_.:-]{1,128}``;
- every float is finite; times are Unix seconds; durations are positive;
- a float field holds a Python float or int: a bool or a numpy scalar is refused (msgpack would
  carry a bool as ``true``, which receivers refuse, and msgspec cannot encode a numpy scalar;
  only a bool inside ``tracks`` is not looked for);
- tracks are ``[robot][step] -> [x, y, heading]``: at least one robot, every robot the same
  number (>= 1) of rows, every row exactly 3 floats; descriptors are non-empty, and the two of a
  pair have the same length;
- counts are integers in [0, 2**63 - 1] (signed 64-bit); competence estimates are probabilities in [0, 1];
- a batch (`QueryBatch`, `AnswerBatch`: an extension of DESIGN.md's v1, `docs/protocol.md`
  section 5.6) holds 1 to `MAX_BATCH` complete v1 messages of one robot and one teacher (those of
  the envelope), with distinct ``query_id`` s.

Violations raise the matching `protocol.errors.ProtocolError` subclass. Lists are not copied:
do not mutate a message's lists after constructing it.
"""

from __future__ import annotations

import math
import re
from typing import Any, Final, Literal, TypeGuard

import msgspec

from protocol.errors import (
    InvalidIdentifier,
    MalformedMessage,
    NonFiniteValue,
    WrongVersion,
)

__all__ = [
    "GOSSIP_VERDICTS",
    "IDENTIFIER_PATTERN",
    "LABEL_PATTERN",
    "MAX_BATCH",
    "MESSAGE_TYPES",
    "SCHEMA_VERSION",
    "VERDICTS",
    "Answer",
    "AnswerBatch",
    "DemonstrationMsg",
    "Gossip",
    "GossipVerdict",
    "Message",
    "Query",
    "QueryBatch",
    "Status",
    "Verdict",
    "check_identifier",
    "is_identifier",
]

SCHEMA_VERSION: Final = 1
"""The ``v`` every v1 message carries."""

IDENTIFIER_PATTERN: Final = r"[A-Za-z0-9_-]{1,64}"
"""Robot, teacher, query, scenario ids: one key-expression chunk, no wildcard, no separator."""

LABEL_PATTERN: Final = r"[A-Za-z0-9_.:-]{1,128}"
"""Policy ids and the keys of free-form float maps (``summary``, ``extra``)."""

Verdict = Literal["a", "b", "tie", "skip"]
"""A teacher's answer: ``a`` or ``b`` preferred, ``tie`` (equally good), ``skip`` (no opinion)."""

GossipVerdict = Literal["a", "b", "tie"]
"""A shared constraint's verdict: a skipped query carries no constraint, so no ``skip``."""

MAX_BATCH: Final = 256
"""Most queries in one `QueryBatch`, answers in one `AnswerBatch`."""

VERDICTS: Final = ("a", "b", "tie", "skip")
GOSSIP_VERDICTS: Final = ("a", "b", "tie")

_INF: Final = math.inf
_is_identifier = re.compile(IDENTIFIER_PATTERN).fullmatch
_is_label = re.compile(LABEL_PATTERN).fullmatch


def is_identifier(value: object) -> TypeGuard[str]:
    """Whether ``value`` is a str matching `IDENTIFIER_PATTERN`."""
    return isinstance(value, str) and _is_identifier(value) is not None


def check_identifier(name: str, value: object) -> str:
    """Return ``value`` if it is an identifier, else raise `InvalidIdentifier` naming ``name``."""
    if not (isinstance(value, str) and _is_identifier(value)):  # is_identifier, inlined
        raise InvalidIdentifier(f"{name} must match {IDENTIFIER_PATTERN}, got {value!r}")
    return value


def _check_label(name: str, value: object) -> None:
    if not (isinstance(value, str) and _is_label(value)):
        raise InvalidIdentifier(f"{name} must match {LABEL_PATTERN}, got {value!r}")


def _check_version(owner: str, v: object) -> None:
    if type(v) is not int or v != SCHEMA_VERSION:
        raise WrongVersion(f"{owner}.v must be schema version {SCHEMA_VERSION}, got {v!r}")


def _check_finite(name: str, x: object) -> float:
    if type(x) is not float and type(x) is not int:  # exact types: no bool, no subclass
        raise MalformedMessage(f"{name} must be a float, got {type(x).__name__}")
    if not _finite(x):
        got = "an integer too large for a float" if type(x) is int else repr(x)
        raise NonFiniteValue(f"{name} must be finite, got {got}")
    return float(x)


def _finite(total: float) -> bool:
    """``math.isfinite``, False for an int beyond the float range (only Python code can build
    one: msgpack integers have at most 64 bits)."""
    try:
        return math.isfinite(total)
    except OverflowError:
        return False


_MAX_COUNT = 2**63 - 1
"""Largest count on the wire: a signed 64-bit integer, what every msgpack reader can hold."""


def _check_count(name: str, x: object) -> None:
    if type(x) is not int or not 0 <= x <= _MAX_COUNT:
        raise MalformedMessage(f"{name} must be an integer in [0, 2**63 - 1], got {x!r}")


def _check_probability(name: str, x: object) -> None:
    p = _check_finite(name, x)
    if not 0.0 <= p <= 1.0:
        raise MalformedMessage(f"{name} must be in [0, 1], got {p!r}")


def _check_choice(name: str, x: object, choices: tuple[str, ...]) -> None:
    if x not in choices or type(x) is not str:
        raise MalformedMessage(f"{name} must be one of {choices}, got {x!r}")


_NUMBER_TYPES: Final = frozenset((float, int))
"""The exact types a float field holds (no bool, no numpy scalar: msgspec cannot encode one)."""


def _check_vector(name: str, values: object) -> int:
    """Check a non-empty list of finite floats; return its length."""
    if type(values) is not list or not values:
        got = f"length {len(values)}" if type(values) is list else type(values).__name__
        raise MalformedMessage(f"{name} must be a non-empty list of floats, got {got}")
    total: float
    try:
        total = sum(values)
    except (TypeError, OverflowError):
        total = math.nan  # a non-number or a huge int: located below
    # NaN/inf propagate through the sum; overflow, a bool or a numpy scalar is rescanned
    if not _finite(total) or not _NUMBER_TYPES.issuperset(map(type, values)):
        for i, x in enumerate(values):
            _check_finite(f"{name}[{i}]", x)
    return len(values)


def _check_tracks(name: str, tracks: object) -> None:
    if type(tracks) is not list or not tracks:
        raise MalformedMessage(
            f"{name} must be a non-empty list [robot][step] -> [x, y, heading], got "
            f"{'an empty list' if type(tracks) is list else type(tracks).__name__}"
        )
    n_rows = -1
    for r, robot in enumerate(tracks):
        if type(robot) is not list or not robot:
            raise MalformedMessage(f"{name}[{r}] must be a non-empty list of [x, y, heading] rows")
        if n_rows < 0:
            n_rows = len(robot)
        elif len(robot) != n_rows:
            raise MalformedMessage(
                f"{name}: every robot must have the same number of rows, robot 0 has {n_rows}, "
                f"robot {r} has {len(robot)}"
            )
        try:
            lengths_ok = set(map(len, robot)) == {3}
            total = sum(map(sum, robot)) if lengths_ok else math.nan
        except (TypeError, OverflowError):  # no length, a non-number, a huge int: located below
            lengths_ok, total = False, math.nan
        if not lengths_ok:
            for i, row in enumerate(robot):
                if type(row) is not list or len(row) != 3:
                    got = f"length {len(row)}" if type(row) is list else type(row).__name__
                    raise MalformedMessage(f"{name}[{r}][{i}] must be [x, y, heading], got {got}")
        # a numpy scalar anywhere makes the sum one (checking every element's type here would
        # double the cost of decoding; a bool in a row is not detected)
        if not _finite(total) or type(total) not in _NUMBER_TYPES:
            for i, row in enumerate(robot):
                for j, x in enumerate(row):
                    _check_finite(f"{name}[{r}][{i}][{j}]", x)


def _vector_ok(values: object) -> bool:
    """Whether `_check_vector` accepts ``values`` (True), or may refuse it (False)."""
    if type(values) is not list or not values:
        return False
    try:
        return _finite(sum(values)) and _NUMBER_TYPES.issuperset(map(type, values))
    except (TypeError, OverflowError):
        return False


def _tracks_ok(tracks: object) -> bool:
    """Whether `_check_tracks` accepts ``tracks`` (True), or may refuse it (False)."""
    if type(tracks) is not list or not tracks:
        return False
    n_rows = -1
    for robot in tracks:
        if type(robot) is not list or not robot:
            return False
        if n_rows < 0:
            n_rows = len(robot)
        elif len(robot) != n_rows:
            return False
        try:
            if set(map(len, robot)) != {3}:
                return False
            total = sum(map(sum, robot))
            if not _finite(total) or type(total) not in _NUMBER_TYPES:
                return False
        except (TypeError, OverflowError):
            return False
    return True


def _check_float_map(name: str, values: object, key_check: Any) -> None:
    if type(values) is not dict:
        raise MalformedMessage(f"{name} must be a map of floats, got {type(values).__name__}")
    for k, x in values.items():
        key_check(f"{name} key", k)
        _check_finite(f"{name}[{k!r}]", x)


class _Message(
    msgspec.Struct,
    tag_field="kind",
    frozen=True,
    forbid_unknown_fields=True,
    kw_only=True,
    gc=False,
):
    """Base of every message: the schema version ``v`` (the ``kind`` tag is per subclass).

    ``gc=False``: messages are not tracked by the cyclic garbage collector (fewer objects for
    its collections to visit). A frozen message cannot be part of a reference cycle unless one
    of its lists or maps is mutated to contain it, which the module docstring forbids.

    Subclasses inherit the other options and repeat two: ``kw_only`` (without it a subclass's
    fields would come before ``v``, in the constructor and on the wire) and ``frozen`` (which
    type checkers do not see inherited).
    """

    v: int = SCHEMA_VERSION


class DemonstrationMsg(_Message, tag="demonstration", frozen=True, kw_only=True):
    """One rollout on the wire (`protocol.demonstration.Demonstration` without the arrays).

    Attributes:
        policy: label of the controller that produced it (e.g. an archive key).
        descriptor: behavioral descriptor, ``d >= 1`` floats (a normalized histogram).
        dt: control period between two rows of ``tracks`` [s], > 0.
        tracks: ``[robot][step] -> [x [m], y [m], heading [rad]]``, ``n_robots >= 1`` lists of
            the same number ``steps + 1 >= 1`` of rows (the initial pose included).
        summary: scenario summary values by label (e.g. ``zones_both``), floats.
    """

    policy: str
    descriptor: list[float]
    dt: float
    tracks: list[list[list[float]]]
    summary: dict[str, float] = {}

    def __post_init__(self) -> None:
        if (  # the common, valid case in one expression; else the checks below name the problem
            type(self.v) is int
            and self.v == SCHEMA_VERSION
            and type(self.policy) is str
            and _is_label(self.policy) is not None
            and type(self.dt) is float
            and 0.0 < self.dt < _INF
            and type(self.summary) is dict
            and not self.summary
            and _vector_ok(self.descriptor)
            and _tracks_ok(self.tracks)
        ):
            return
        _check_version("DemonstrationMsg", self.v)
        _check_label("DemonstrationMsg.policy", self.policy)
        _check_vector("DemonstrationMsg.descriptor", self.descriptor)
        if _check_finite("DemonstrationMsg.dt", self.dt) <= 0.0:
            raise MalformedMessage(f"DemonstrationMsg.dt must be > 0 seconds, got {self.dt!r}")
        _check_tracks("DemonstrationMsg.tracks", self.tracks)
        _check_float_map("DemonstrationMsg.summary", self.summary, _check_label)

    @property
    def n_robots(self) -> int:
        return len(self.tracks)

    @property
    def steps(self) -> int:
        """Number of control steps (one fewer than the rows of each robot's track)."""
        return len(self.tracks[0]) - 1


class Query(_Message, tag="query", frozen=True, kw_only=True):
    """A robot asks one teacher to compare two of its demonstrations.

    Attributes:
        query_id: identifier unique per robot; the answer quotes it.
        robot: id of the asking robot (also the last chunk of the key it is put under).
        teacher: id of the teacher asked.
        scenario: scenario name both demonstrations were recorded in.
        iteration: the robot's learning iteration, >= 0.
        sent_at: Unix time the query was sent [s].
        deadline_s: how long the robot waits for an answer after ``sent_at`` [s], > 0.
        a: the first demonstration (by convention the current best).
        b: the second demonstration (the candidate); same descriptor length as ``a``.
    """

    query_id: str
    robot: str
    teacher: str
    scenario: str
    iteration: int
    sent_at: float
    deadline_s: float
    a: DemonstrationMsg
    b: DemonstrationMsg

    def __post_init__(self) -> None:
        a, b, t = self.a, self.b, self.sent_at
        if (  # the common, valid case in one expression; else the checks below name the problem
            type(self.v) is int
            and self.v == SCHEMA_VERSION
            and type(self.query_id) is str
            and _is_identifier(self.query_id) is not None
            and type(self.robot) is str
            and _is_identifier(self.robot) is not None
            and type(self.teacher) is str
            and _is_identifier(self.teacher) is not None
            and type(self.scenario) is str
            and _is_identifier(self.scenario) is not None
            and type(self.iteration) is int
            and 0 <= self.iteration <= _MAX_COUNT
            and type(t) is float
            and -_INF < t < _INF
            and type(self.deadline_s) is float
            and 0.0 < self.deadline_s < _INF
            and type(a) is DemonstrationMsg
            and type(b) is DemonstrationMsg
            and len(a.descriptor) == len(b.descriptor)
        ):
            return
        _check_version("Query", self.v)
        check_identifier("Query.query_id", self.query_id)
        check_identifier("Query.robot", self.robot)
        check_identifier("Query.teacher", self.teacher)
        check_identifier("Query.scenario", self.scenario)
        _check_count("Query.iteration", self.iteration)
        _check_finite("Query.sent_at", self.sent_at)
        if _check_finite("Query.deadline_s", self.deadline_s) <= 0.0:
            raise MalformedMessage(f"Query.deadline_s must be > 0 seconds, got {self.deadline_s!r}")
        for name in ("a", "b"):
            demo = getattr(self, name)
            if not isinstance(demo, DemonstrationMsg):
                raise MalformedMessage(
                    f"Query.{name} must be a DemonstrationMsg, got {type(demo).__name__}"
                )
        if len(self.a.descriptor) != len(self.b.descriptor):
            raise MalformedMessage(
                f"Query.a and Query.b must have descriptors of the same length, got "
                f"{len(self.a.descriptor)} and {len(self.b.descriptor)}"
            )


class Answer(_Message, tag="answer", frozen=True, kw_only=True):
    """A teacher's verdict on one query.

    Attributes:
        query_id: the ``query_id`` of the query answered.
        robot: id of the robot that asked.
        teacher: id of the answering teacher (also the last chunk of its key).
        verdict: ``a``, ``b``, ``tie`` or ``skip``.
        answered_at: Unix time of the answer [s].
    """

    query_id: str
    robot: str
    teacher: str
    verdict: Verdict
    answered_at: float

    def __post_init__(self) -> None:
        t = self.answered_at
        if (  # the common, valid case in one expression; else the checks below name the problem
            type(self.v) is int
            and self.v == SCHEMA_VERSION
            and type(self.query_id) is str
            and _is_identifier(self.query_id) is not None
            and type(self.robot) is str
            and _is_identifier(self.robot) is not None
            and type(self.teacher) is str
            and _is_identifier(self.teacher) is not None
            and type(self.verdict) is str
            and self.verdict in VERDICTS
            and type(t) is float
            and -_INF < t < _INF
        ):
            return
        _check_version("Answer", self.v)
        check_identifier("Answer.query_id", self.query_id)
        check_identifier("Answer.robot", self.robot)
        check_identifier("Answer.teacher", self.teacher)
        _check_choice("Answer.verdict", self.verdict, VERDICTS)
        _check_finite("Answer.answered_at", self.answered_at)


class Gossip(_Message, tag="gossip", frozen=True, kw_only=True):
    """One ordering constraint a robot learned, shared with the other robots.

    Attributes:
        robot: id of the robot that learned it.
        scenario: scenario the descriptors belong to (descriptors of other scenarios are not
            comparable; receivers ignore them).
        a: descriptor of the first demonstration, ``d >= 1`` floats.
        b: descriptor of the second demonstration, same length as ``a``.
        verdict: ``a``, ``b`` or ``tie``.
        teacher: id of the teacher who gave the verdict.
        competence: the sender's estimate of that teacher's competence: the probability that
            its strict verdicts are right, in [0, 1].
        query_id: the query the constraint came from, or None.
    """

    robot: str
    scenario: str
    a: list[float]
    b: list[float]
    verdict: GossipVerdict
    teacher: str
    competence: float
    query_id: str | None = None

    def __post_init__(self) -> None:
        _check_version("Gossip", self.v)
        check_identifier("Gossip.robot", self.robot)
        check_identifier("Gossip.scenario", self.scenario)
        d_a = _check_vector("Gossip.a", self.a)
        d_b = _check_vector("Gossip.b", self.b)
        if d_a != d_b:
            raise MalformedMessage(
                f"Gossip.a and Gossip.b must have the same length, got {d_a} and {d_b}"
            )
        _check_choice("Gossip.verdict", self.verdict, GOSSIP_VERDICTS)
        check_identifier("Gossip.teacher", self.teacher)
        _check_probability("Gossip.competence", self.competence)
        if self.query_id is not None:
            check_identifier("Gossip.query_id", self.query_id)


class Status(_Message, tag="status", frozen=True, kw_only=True):
    """A robot's progress report, the reply of its ``status`` queryable.

    Attributes:
        robot: id of the reporting robot.
        iteration: learning iteration, >= 0.
        archive_size: number of policies in the archive, >= 0.
        answers: accepted answers per teacher id, integers >= 0.
        rejections: rejected messages per (claimed) teacher id, integers >= 0.
        competence: competence estimate per teacher id, probabilities in [0, 1].
        utility: the robot's own estimate of its deployed policy's utility (model units).
        reported_at: Unix time of the report [s].
        true_utility: the hidden utility of the deployed policy when known (simulated runs),
            else None.
        extra: free-form float values by label (learner-specific diagnostics).
    """

    robot: str
    iteration: int
    archive_size: int
    answers: dict[str, int]
    rejections: dict[str, int]
    competence: dict[str, float]
    utility: float
    reported_at: float
    true_utility: float | None = None
    extra: dict[str, float] = {}

    def __post_init__(self) -> None:
        _check_version("Status", self.v)
        check_identifier("Status.robot", self.robot)
        _check_count("Status.iteration", self.iteration)
        _check_count("Status.archive_size", self.archive_size)
        for name in ("answers", "rejections"):
            counts = getattr(self, name)
            if type(counts) is not dict:
                raise MalformedMessage(f"Status.{name} must be a map, got {type(counts).__name__}")
            for teacher, n in counts.items():
                check_identifier(f"Status.{name} key", teacher)
                _check_count(f"Status.{name}[{teacher!r}]", n)
        if type(self.competence) is not dict:
            raise MalformedMessage(
                f"Status.competence must be a map, got {type(self.competence).__name__}"
            )
        for teacher, p in self.competence.items():
            check_identifier("Status.competence key", teacher)
            _check_probability(f"Status.competence[{teacher!r}]", p)
        _check_finite("Status.utility", self.utility)
        _check_finite("Status.reported_at", self.reported_at)
        if self.true_utility is not None:
            _check_finite("Status.true_utility", self.true_utility)
        _check_float_map("Status.extra", self.extra, _check_label)


def _check_batch(
    owner: str, items: object, cls: type[Query] | type[Answer], robot: str, teacher: str
) -> None:
    """Check a batch's list: 1 to `MAX_BATCH` ``cls`` messages between ``robot`` and
    ``teacher`` with distinct ``query_id`` s."""
    name = f"{owner}.{'queries' if cls is Query else 'answers'}"
    if type(items) is not list or not 1 <= len(items) <= MAX_BATCH:
        got = f"length {len(items)}" if type(items) is list else type(items).__name__
        raise MalformedMessage(
            f"{name} must be a list of 1 to {MAX_BATCH} {cls.__name__} messages, got {got}"
        )
    seen: set[str] = set()
    for i, item in enumerate(items):
        if type(item) is not cls:
            raise MalformedMessage(
                f"{name}[{i}] must be of type {cls.__name__}, got {type(item).__name__}"
            )
        if item.robot != robot or item.teacher != teacher:
            raise MalformedMessage(
                f"{name}[{i}] is between robot {item.robot!r} and teacher {item.teacher!r}; "
                f"every {cls.__name__} of the batch must be between {robot!r} and {teacher!r}"
            )
        if item.query_id in seen:
            raise MalformedMessage(f"{name}[{i}] repeats query_id {item.query_id!r}")
        seen.add(item.query_id)


class QueryBatch(_Message, tag="query_batch", frozen=True, kw_only=True):
    """Several queries of one robot to one teacher in one sample (batch extension).

    Put under ``query/<teacher>/<robot>`` like a `Query`; the teacher answers with one
    `AnswerBatch`. Each query is judged on its own (acceptance, duplicates, deadline).

    Attributes:
        robot: id of the asking robot; every query's ``robot``.
        teacher: id of the teacher asked; every query's ``teacher``.
        queries: 1 to `MAX_BATCH` complete v1 queries with distinct ``query_id`` s.
    """

    robot: str
    teacher: str
    queries: list[Query]

    def __post_init__(self) -> None:
        _check_version("QueryBatch", self.v)
        check_identifier("QueryBatch.robot", self.robot)
        check_identifier("QueryBatch.teacher", self.teacher)
        _check_batch("QueryBatch", self.queries, Query, self.robot, self.teacher)


class AnswerBatch(_Message, tag="answer_batch", frozen=True, kw_only=True):
    """A teacher's answers to several queries of one robot in one sample (batch extension).

    Put under ``answer/<robot>/<teacher>`` like an `Answer`; the robot applies the acceptance
    rules to each answer on its own.

    Attributes:
        robot: id of the robot that asked; every answer's ``robot``.
        teacher: id of the answering teacher; every answer's ``teacher``.
        answers: 1 to `MAX_BATCH` complete v1 answers with distinct ``query_id`` s.
    """

    robot: str
    teacher: str
    answers: list[Answer]

    def __post_init__(self) -> None:
        _check_version("AnswerBatch", self.v)
        check_identifier("AnswerBatch.robot", self.robot)
        check_identifier("AnswerBatch.teacher", self.teacher)
        _check_batch("AnswerBatch", self.answers, Answer, self.robot, self.teacher)


Message = DemonstrationMsg | Query | Answer | Gossip | Status | QueryBatch | AnswerBatch
"""Any message (v1 and the batch extension)."""

MESSAGE_TYPES: Final[tuple[type[_Message], ...]] = (
    DemonstrationMsg,
    Query,
    Answer,
    Gossip,
    Status,
    QueryBatch,
    AnswerBatch,
)
