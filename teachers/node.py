"""Teacher nodes: any `Teacher` answering the queries addressed to it over a `protocol.bus.Bus`.

A `TeacherNode` subscribes to ``query/<teacher>/*``, then declares its liveliness token
``alive/teacher/<teacher>`` (in that order, so that a robot that sees the token finds the
subscription routed). The bus callback only enqueues ``(node, key, payload, arrival time)``; the
node's loop (`TeacherNode.poll`, or a host stepping several nodes through a shared inbox) does
the work: decode and validate, apply the acceptance rules of `docs/protocol.md` section 7, judge,
and put one `Answer` on ``answer/<robot>/<teacher>``. With ``answer_in_callback`` (opt-in, for
teachers that answer at once, such as simulated ones) the callback does that work itself, under
the node's lock, which saves the hand-off to the loop's thread (about 80 us of a 630 us round
trip measured by ``tools/bench_protocol.py latency``) but blocks the session's delivery thread
while the teacher judges. A `QueryBatch` (the batch extension,
`docs/protocol.md` 5.6) is answered in kind: its envelope passes rules 1-2 as a whole, each of
its queries passes rules 3-5 on its own (a refused one is counted and left out), and the verdicts
sent go back as one `AnswerBatch` (nothing is sent when none is).

Acceptance rules applied here (anything else is rejected, counted per claimed robot, never
answered):

1. the key is ``query/<this teacher>/<robot>`` of this swarm (checked first, before decoding);
2. the payload is a valid ``query`` (`protocol.codec.decode`) whose ``Query.teacher`` is this
   teacher and whose ``Query.robot`` is the key's robot chunk;
3. when the node has a ``scenario``, ``Query.scenario`` is it (a simulated teacher judges only
   its own scenario's demonstrations);
4. each ``(robot, query_id)`` is answered at most once (a repeat is a duplicate);
5. the query's deadline ``sent_at + deadline_s`` has not passed on arrival; a verdict reached
   after the deadline (a slow human) is not sent either (counted in ``late``).

A query the teacher cannot judge (its ``judge`` raises `ValueError` or `ArithmeticError` on
the pair, e.g. a simulated teacher whose hidden utility is not finite on tracks of 1e300 m) is
counted as a rejection and not answered; it does not stop the node (or the `TeacherPool`
thread that serves every simulated teacher of a run). A verdict that is not one of ``a``,
``b``, ``tie``, ``skip`` is a broken teacher: `handle` raises.

`HumanTeacher` is a terminal teacher: it prints both demonstrations as a text summary (and calls
an optional ``show(a, b)`` hook, e.g. a Rerun view) and reads ``a``, ``b``, ``=`` (tie), ``s``
(skip) or ``q`` (quit, raising `TeacherQuit`).

Imports: protocol and teachers only.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from protocol import keys
from protocol.bus import Bus, Handle, drain
from protocol.codec import decode, encode, msg_to_demo
from protocol.demonstration import Demonstration
from protocol.errors import InvalidKey, ProtocolError
from protocol.messages import Answer, AnswerBatch, Query, QueryBatch, is_identifier
from teachers.base import Teacher, Verdict

__all__ = [
    "LEAVE_LINGER_S",
    "HumanTeacher",
    "RobotPresence",
    "TeacherNode",
    "TeacherPool",
    "TeacherQuit",
    "describe_demonstration",
]

logger = logging.getLogger(__name__)

LEAVE_LINGER_S = 0.5
"""How long [s] a teacher process that stops on its own (``--max-answers``, a person typing
``q``) keeps its token after its last answer: the withdrawal can reach a robot before that
answer (`docs/protocol.md` section 3), and a robot that closes the query on the withdrawal
refuses it. The reference robots wait themselves (`swarm.nodes.robot.TOKEN_GRACE_S`); this is
for the others."""

_SEEN_CAPACITY = 1_000_000
"""Remembered ``(robot, query_id)`` pairs for duplicate detection (oldest forgotten first)."""

InboxItem = tuple[Any, str, bytes, float]
"""``(node, key, payload, arrival Unix time [s])`` as the bus callback enqueues it."""


class TeacherQuit(Exception):
    """Raised by a teacher (the human pressing ``q``) to stop its node."""


class _RateLimitedLog:
    """Log at most one rejection per ``period`` seconds (the rest are only counted)."""

    def __init__(self, period: float = 5.0) -> None:
        self.period = period
        self._last = -math.inf

    def __call__(self, msg: str, *args: object) -> None:
        now = time.monotonic()
        if now - self._last >= self.period:
            self._last = now
            logger.warning(msg, *args)


class TeacherNode:
    """A teacher on the bus: answers the queries addressed to it, declares its liveliness.

    Args:
        bus: the bus (one session may host several nodes).
        swarm_id: the swarm's id.
        teacher: what judges; its ``teacher_id`` is the node's id.
        scenario: only accept queries of this scenario (None: any).
        inbox: a queue shared with other nodes (a host loop drains it and calls `handle`);
            None: the node's own queue, drained by `poll`.
        clock: Unix time source [s].
        answer_in_callback: handle each query in the bus callback (under the node's lock)
            instead of queueing it; `poll` then only waits, returns the answers sent since the
            previous call and raises what a callback met (`TeacherQuit` included). Only for
            teachers that answer at once: a `HumanTeacher` is refused.
        quit_event: set when a teacher quits inside a callback (``answer_in_callback``);
            None: the node's own.
        max_answers: the teacher quits (`TeacherQuit`) at the first query after this many
            answers, even within one `poll` or one batch (None: no limit).

    Raises:
        ValueError: ``teacher`` is not a `Teacher`, an id is invalid, or
            ``answer_in_callback`` with a `HumanTeacher`.

    Attributes:
        answered: answers sent.
        answered_by_robot: answers sent per robot id.
        rejected: rejected messages per claimed robot id (``"?"`` when the key has none).
        late: verdicts reached after the deadline and not sent.
        last_error: text of the most recent rejection.
    """

    def __init__(
        self,
        bus: Bus,
        swarm_id: str,
        teacher: Teacher,
        *,
        scenario: str | None = None,
        inbox: queue.SimpleQueue[InboxItem] | None = None,
        clock: Callable[[], float] = time.time,
        answer_in_callback: bool = False,
        quit_event: threading.Event | None = None,
        max_answers: int | None = None,
    ) -> None:
        if not isinstance(teacher, Teacher):
            raise ValueError(f"teacher must be a Teacher, got {type(teacher).__name__}")
        if answer_in_callback and isinstance(teacher, HumanTeacher):
            raise ValueError(
                "answer_in_callback is for teachers that answer at once, got a HumanTeacher "
                "(it would block the bus's delivery thread while the person decides)"
            )
        keys.alive_teacher(swarm_id, teacher.teacher_id)  # validates both ids
        self.bus = bus
        self.swarm_id = swarm_id
        self.teacher = teacher
        self.teacher_id = teacher.teacher_id
        self.scenario = scenario
        self.own_inbox = inbox is None
        self.inbox: queue.SimpleQueue[InboxItem] = queue.SimpleQueue() if inbox is None else inbox
        self.clock = clock
        if max_answers is not None and (
            isinstance(max_answers, bool) or not isinstance(max_answers, int) or max_answers < 1
        ):
            raise ValueError(f"max_answers must be an integer >= 1 or None, got {max_answers!r}")
        self.max_answers = max_answers
        self.answered = 0
        self.answered_by_robot: dict[str, int] = {}
        self.rejected: dict[str, int] = {}
        self.late = 0
        self.last_error = ""
        self._seen: OrderedDict[tuple[str, str], None] = OrderedDict()
        self._query_prefix = keys.queries_for(swarm_id, self.teacher_id)[:-1]
        self._answer_keys: dict[str, str] = {}
        self._handles: list[Handle] = []
        self._log = _RateLimitedLog()
        self.answer_in_callback = bool(answer_in_callback)
        """Queries are handled in the bus callback (constructor argument)."""
        self.quit_event = threading.Event() if quit_event is None else quit_event
        self._lock = threading.Lock()
        self._error: BaseException | None = None
        self._polled = 0

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> TeacherNode:
        """Subscribe to the queries addressed to this teacher, then declare liveliness."""
        if self._handles:
            return self
        put, clock = self.inbox.put, self.clock

        def on_query(key: str, payload: bytes) -> None:
            put((self, key, payload, clock()))

        callback = self._handle_in_callback if self.answer_in_callback else on_query
        self._handles.append(
            self.bus.subscribe(keys.queries_for(self.swarm_id, self.teacher_id), callback)
        )
        self._handles.append(
            self.bus.declare_liveliness(keys.alive_teacher(self.swarm_id, self.teacher_id))
        )
        return self

    def stop(self) -> None:
        """Withdraw the token and the subscription (idempotent); the bus stays open."""
        handles, self._handles = self._handles, []
        for handle in reversed(handles):
            handle.close()

    @property
    def n_rejected(self) -> int:
        return sum(self.rejected.values())

    # ------------------------------------------------------------------ work

    def _handle_in_callback(self, key: str, payload: bytes) -> None:
        """``answer_in_callback``: `handle` on the bus's thread; keep what it raised for `poll`."""
        arrived = self.clock()
        with self._lock:
            if self.quit_event.is_set() or self._error is not None:
                return  # the teacher quit or failed: nothing more is answered
            try:
                self.handle(key, payload, arrived)
            except Exception as err:  # TeacherQuit included: raised again by poll
                self._error = err
                self.quit_event.set()

    def poll(self, timeout: float = 0.1) -> int:
        """Handle every queued query (waiting up to ``timeout`` [s] for the first).

        With ``answer_in_callback`` nothing is queued: wait up to ``timeout`` [s] for the
        teacher to quit or fail.

        Returns:
            The number of answers sent (since the previous call, with ``answer_in_callback``).

        Raises:
            TeacherQuit: the teacher asked to stop.
            Exception: with ``answer_in_callback``, what handling a query raised in a callback.
        """
        if self.answer_in_callback:
            self.quit_event.wait(timeout)
            with self._lock:
                if self._error is not None:
                    raise self._error
                sent, self._polled = self.answered - self._polled, self.answered
            return sent
        if not self.own_inbox:
            raise ValueError("this node shares its inbox: the host that owns it calls handle()")
        return sum(
            _n_answers(self.handle(key, payload, arrived))
            for _, key, payload, arrived in drain(self.inbox, timeout)
        )

    def run(self, stop: threading.Event, max_answers: int | None = None) -> None:
        """`poll` until ``stop`` is set, the teacher quits, or ``max_answers`` were sent (given:
        it replaces the node's own ``max_answers``, so no poll answers more)."""
        if max_answers is not None:
            self.max_answers = max_answers
        try:
            while not stop.is_set():
                self.poll(0.1)
                if max_answers is not None and self.answered >= max_answers:
                    return
        except TeacherQuit:
            return

    def handle(
        self, key: str, payload: bytes, arrived_at: float | None = None
    ) -> Answer | AnswerBatch | None:
        """Apply the acceptance rules to one received sample; judge and answer what is accepted.

        Args:
            key: the concrete key it came on.
            payload: the bytes (a `Query` or a `QueryBatch`).
            arrived_at: Unix time of arrival [s] (default: now).

        Returns:
            The `Answer` (or, for a batch, the `AnswerBatch`) sent, or None (nothing sent:
            rejected, duplicate or late).

        Raises:
            TeacherQuit: the teacher asked to stop.
        """
        now = self.clock() if arrived_at is None else arrived_at
        # the common case: a key under this node's own prefix whose rest is one id (what
        # keys.parse would accept as this swarm's query for this teacher), without parsing
        prefix = self._query_prefix
        robot = key[len(prefix) :] if type(key) is str and key.startswith(prefix) else ""
        if not (robot and is_identifier(robot)):
            try:
                parsed = keys.parse(key)
            except ProtocolError as err:
                self._reject("?", f"bad key: {err}")
                return None
            robot = parsed.fields.get("robot", "?")
            if parsed.kind != "query" or parsed.fields["teacher"] != self.teacher_id:
                why = f"key {key!r} is not a query for teacher {self.teacher_id!r}"
            else:  # a query for this teacher under its own prefix would have matched above
                why = f"query of swarm {parsed.fields['swarm']!r}"
            self._reject(robot, why)
            return None
        try:
            msg = decode(payload, (Query, QueryBatch))
            what = type(msg).__name__
            if msg.teacher != self.teacher_id:
                raise ProtocolError(f"{what}.teacher {msg.teacher!r} is not {self.teacher_id!r}")
            if msg.robot != robot:
                raise ProtocolError(
                    f"{what}.robot {msg.robot!r} disagrees with the key's {robot!r}"
                )
        except ProtocolError as err:
            self._reject(robot, str(err))
            return None
        if isinstance(msg, Query):  # else a QueryBatch (decode returns exactly one of the two)
            return self._answer_one(msg, now)
        answers: list[Answer] = []
        try:
            for q in msg.queries:
                answer = self._answer_one(q, now, publish=False)
                if answer is not None:
                    answers.append(answer)
        finally:  # a teacher quitting mid-batch still sends the verdicts it gave
            batch = None
            if answers:
                batch = AnswerBatch(robot=robot, teacher=self.teacher_id, answers=answers)
                self.bus.publish(self._answer_key(robot), encode(batch))
        return batch

    def _answer_one(self, q: Query, now: float, publish: bool = True) -> Answer | None:
        """Rules 3-5 for one query of an accepted envelope; judge; count (and publish) it."""
        try:
            if self.scenario is not None and q.scenario != self.scenario:
                raise ProtocolError(
                    f"query of scenario {q.scenario!r}; this teacher judges {self.scenario!r}"
                )
            if (q.robot, q.query_id) in self._seen:
                raise ProtocolError(f"duplicate query {q.query_id!r}")
            if now > q.sent_at + q.deadline_s:
                raise ProtocolError(f"stale query {q.query_id!r}: its deadline has passed")
        except ProtocolError as err:
            self._reject(q.robot, str(err))
            return None
        if self.max_answers is not None and self.answered >= self.max_answers:
            raise TeacherQuit(f"{self.teacher_id} gave its {self.max_answers} answers")
        self._remember(q.robot, q.query_id)
        try:
            raw = self._raw_verdict(q)
        except (ValueError, ArithmeticError) as err:  # e.g. a utility not finite on this pair
            self._reject(q.robot, f"query {q.query_id!r} cannot be judged: {err}")
            return None
        verdict = self._checked_verdict(raw)
        answered_at = self.clock()
        if answered_at > q.sent_at + q.deadline_s:
            self.late += 1
            note = getattr(self.teacher, "note_late", None)
            if note is not None:  # e.g. a person, who should know the answer was not sent
                note(q.query_id, answered_at - (q.sent_at + q.deadline_s))
            return None
        answer = Answer(
            query_id=q.query_id,
            robot=q.robot,
            teacher=self.teacher_id,
            verdict=verdict,
            answered_at=answered_at,
        )
        if publish:
            self.bus.publish(self._answer_key(q.robot), encode(answer))
        self.answered += 1
        self.answered_by_robot[q.robot] = self.answered_by_robot.get(q.robot, 0) + 1
        return answer

    def _answer_key(self, robot: str) -> str:
        """``answer/<robot>/<teacher>`` of this swarm (built once per robot)."""
        key = self._answer_keys.get(robot)
        if key is None:
            key = self._answer_keys[robot] = keys.answer(self.swarm_id, robot, self.teacher_id)
        return key

    def judge(self, q: Query) -> Verdict:
        """The teacher's verdict on a validated query (a and b as the robot sent them)."""
        return self._checked_verdict(self._raw_verdict(q))

    def _raw_verdict(self, q: Query) -> object:
        """What the teacher says about ``q``'s pair, not yet checked to be a verdict."""
        return self.teacher.judge(msg_to_demo(q.a, q.scenario), msg_to_demo(q.b, q.scenario))

    def _checked_verdict(self, verdict: object) -> Verdict:
        """``verdict`` if it is one; a teacher that returns anything else is broken: raise."""
        if verdict not in ("a", "b", "tie", "skip"):
            raise ValueError(f"{self.teacher!r} returned verdict {verdict!r}")
        return verdict

    def _remember(self, robot: str, query_id: str) -> None:
        self._seen[(robot, query_id)] = None
        if len(self._seen) > _SEEN_CAPACITY:
            self._seen.popitem(last=False)

    def _reject(self, robot: str, why: str) -> None:
        self.rejected[robot] = self.rejected.get(robot, 0) + 1
        self.last_error = why
        self._log("teacher %s rejected a message: %s", self.teacher_id, why)


class RobotPresence:
    """Which robots of a swarm are up (their liveliness tokens), for a teacher to say when it
    is waiting for nobody: before any robot is up (a wrong ``--swarm-id``, a swarm that ended),
    and when the last one leaves.

    Call `start`, then `news` from the teacher's loop: it returns at most one line per change.
    """

    def __init__(
        self,
        bus: Bus,
        swarm_id: str,
        wait_s: float = 3.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.bus, self.swarm_id, self.wait_s, self.clock = bus, swarm_id, wait_s, clock
        self._up: set[str] = set()
        self._lock = threading.Lock()
        self._handle: Any = None
        self._started = 0.0
        self._told = "start"  # the state last told: start, waiting, up, gone

    def start(self) -> RobotPresence:
        self._started = self.clock()
        self._handle = self.bus.subscribe_liveliness(
            keys.all_alive_robots(self.swarm_id), self._on_token, history=True
        )
        return self

    def _on_token(self, key: str, alive: bool) -> None:
        try:
            robot = keys.parse(key).fields["robot"]
        except (InvalidKey, KeyError):
            return  # not a robot token of this layout: nothing to count
        with self._lock:
            (self._up.add if alive else self._up.discard)(robot)

    @property
    def up(self) -> frozenset[str]:
        """The robots up now (a copy: the bus's thread changes the set)."""
        with self._lock:
            return frozenset(self._up)

    def news(self) -> str | None:
        """A line when the swarm's robots changed in a way the teacher should hear, else None."""
        up = sorted(self.up)
        swarm = self.swarm_id
        if up and self._told != "up":
            self._told = "up"
            return f"{len(up)} robot(s) of swarm {swarm} up: {', '.join(up[:8])}" + (
                ", ..." if len(up) > 8 else ""
            )
        if not up and self._told == "up":
            self._told = "gone"
            return f"no robot of swarm {swarm} is up any more: waiting for robots (Ctrl-C leaves)"
        if not up and self._told == "start" and self.clock() - self._started >= self.wait_s:
            self._told = "waiting"
            return (
                f"no robot of swarm {swarm} is up yet: waiting (is --swarm-id {swarm} the "
                "swarm's, and is it still running?)"
            )
        return None

    def stop(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None


class TeacherPool:
    """Several teacher nodes on one bus sharing one inbox, served by one loop (or thread).

    Args:
        bus: the bus.
        swarm_id: the swarm's id.
        teachers: what judges, one node each.
        scenario: passed to every node.
        answer_in_callback: passed to every node (`TeacherNode`); `poll` then waits for a
            teacher to quit or fail and raises what it met.

    Attributes:
        nodes: the `TeacherNode` s, by teacher id.
    """

    def __init__(
        self,
        bus: Bus,
        swarm_id: str,
        teachers: list[Teacher],
        *,
        scenario: str | None = None,
        answer_in_callback: bool = False,
    ) -> None:
        ids = [t.teacher_id for t in teachers]
        if len(set(ids)) != len(ids):
            raise ValueError(f"teacher ids must be unique, got {ids}")
        self.inbox: queue.SimpleQueue[InboxItem] = queue.SimpleQueue()
        self.answer_in_callback = bool(answer_in_callback)
        self._quit = threading.Event()
        self.nodes = {
            t.teacher_id: TeacherNode(
                bus,
                swarm_id,
                t,
                scenario=scenario,
                inbox=self.inbox,
                answer_in_callback=self.answer_in_callback,
                quit_event=self._quit,
            )
            for t in teachers
        }
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def start(self) -> TeacherPool:
        for node in self.nodes.values():
            node.start()
        return self

    def poll(self, timeout: float = 0.1) -> int:
        """Handle every queued query of every node (waiting up to ``timeout`` [s] for one).

        With ``answer_in_callback``: wait up to ``timeout`` [s] for a teacher to quit or fail,
        raise what it met, else return the answers sent since the previous call.
        """
        if self.answer_in_callback:
            self._quit.wait(timeout)
            return sum(node.poll(0) for node in self.nodes.values())
        return sum(
            _n_answers(node.handle(key, payload, arrived))
            for node, key, payload, arrived in drain(self.inbox, timeout)
        )

    def run(self, stop: threading.Event) -> None:
        """`poll` until ``stop`` is set or a teacher quits."""
        try:
            while not stop.is_set():
                self.poll(0.05)
        except TeacherQuit:
            return

    def start_thread(self) -> TeacherPool:
        """Start the nodes and serve them on a daemon thread until `stop`."""
        self.start()
        self._thread = threading.Thread(target=self.run, args=(self._stop,), daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread (if any) and undeclare every node (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        for node in self.nodes.values():
            node.stop()

    @property
    def answered(self) -> dict[str, int]:
        """Answers sent per teacher id."""
        return {t: n.answered for t, n in self.nodes.items()}


def _n_answers(sent: Answer | AnswerBatch | None) -> int:
    """How many answers `TeacherNode.handle` sent."""
    if sent is None:
        return 0
    return len(sent.answers) if type(sent) is AnswerBatch else 1


def describe_demonstration(demo: Demonstration, label: str) -> str:
    """A few lines describing a demonstration for a person at a terminal.

    Args:
        demo: tracks ``(n_robots, steps + 1, 3)``, descriptor ``(d,)``.
        label: ``a`` or ``b``.

    Returns:
        Text: policy, duration [s], per robot the distance travelled [m] and the net
        displacement [m], the summary values, and the descriptor's three largest entries (as
        shares when it is a histogram).
    """
    tracks = demo.tracks
    steps = demo.steps
    lines = [
        f"[{label}] policy {demo.policy}: {demo.n_robots} robot(s), {steps} steps "
        f"({steps * demo.dt:.1f} s)"
    ]
    for r in range(demo.n_robots):
        xy = tracks[r, :, :2]
        path = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if steps else 0.0
        net = float(np.linalg.norm(xy[-1] - xy[0]))
        lines.append(
            f"    robot {r}: travelled {path:.2f} m, net {net:.2f} m, "
            f"from ({xy[0, 0]:.2f}, {xy[0, 1]:.2f}) to ({xy[-1, 0]:.2f}, {xy[-1, 1]:.2f})"
        )
    if demo.summary:
        values = ", ".join(f"{k} = {v:g}" for k, v in sorted(demo.summary.items()))
        lines.append(f"    {values}")
    phi = demo.descriptor
    top = np.argsort(phi)[::-1][:3]
    if np.all(phi >= 0) and abs(float(phi.sum()) - 1.0) < 1e-6:
        bins = ", ".join(f"bin {i}: {phi[i]:.0%}" for i in top)
        lines.append(f"    largest descriptor bins: {bins}")
    else:  # not a histogram, e.g. the parametric descriptor (the controller's weights)
        lines.append(
            f"    descriptor: {len(phi)} values, not a histogram; largest: "
            + ", ".join(f"[{i}] {phi[i]:.3g}" for i in top)
        )
    return "\n".join(lines)


_KEYS: dict[str, Verdict] = {"a": "a", "b": "b", "=": "tie", "s": "skip"}


class HumanTeacher(Teacher):
    """A person at a terminal: reads ``a``, ``b``, ``=`` (tie), ``s`` (skip) or ``q`` (quit).

    Args:
        teacher_id: the id answered under.
        read: prompt -> line (default `input`); end of input counts as ``q``.
        write: prints a block of text (default `print`).
        show: optional ``show(a, b)`` called before the prompt (e.g. a Rerun view of the two
            demonstrations); its exceptions are logged, not raised.
    """

    def __init__(
        self,
        teacher_id: str,
        read: Callable[[str], str] = input,
        write: Callable[[str], Any] = print,
        show: Callable[[Demonstration, Demonstration], Any] | None = None,
    ) -> None:
        if not isinstance(teacher_id, str) or not teacher_id:
            raise ValueError(f"teacher_id must be a non-empty string, got {teacher_id!r}")
        self.teacher_id = teacher_id
        self.read = read
        self.write = write
        self.show = show
        self.n_queries = 0

    def judge(self, a: Demonstration, b: Demonstration) -> Verdict:
        if self.show is not None:
            try:
                self.show(a, b)
            except Exception:  # a broken viewer must not stop the teacher from answering
                logger.exception("show hook failed")
        self.write(describe_demonstration(a, "a") + "\n" + describe_demonstration(b, "b"))
        while True:
            try:
                line = self.read("which is better? [a] [b] [=] tie [s] skip [q] quit: ")
            except EOFError:
                raise TeacherQuit("end of input") from None
            except UnicodeDecodeError:  # bytes the terminal's encoding cannot read: ask again
                self.write("expected one of a, b, =, s, q; got bytes that are not text")
                continue
            choice = line.strip().lower()
            if choice == "q":
                raise TeacherQuit("the teacher quit")
            if choice in _KEYS:
                self.n_queries += 1
                return _KEYS[choice]
            self.write(f"expected one of a, b, =, s, q; got {line.strip()!r}")

    def note_late(self, query_id: str, seconds_late: float) -> None:
        """Tell the person their verdict came after the robot's deadline and was not sent."""
        self.write(
            f"too late: the deadline of query {query_id} passed {seconds_late:.1f} s before your "
            "answer, which was not sent; the robot asks again (maybe another teacher)"
        )
