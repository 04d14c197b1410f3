"""Robot nodes: a learner on the bus, asking live teachers, keeping a durable archive, gossiping.

One `RobotHost` per process hosts any number of `RobotNode` s on one bus and steps them all in
one loop (`RobotHost.step`). Zenoh callbacks run on their own threads: here they only put
``(what, node, key, payload, arrival time)`` on the host's inbox. The loop does the rest:

1. drain the inbox; decode and validate every answer (or `AnswerBatch`) and gossip message and
   apply the acceptance rules (`docs/protocol.md` section 7); count every rejection per claimed
   sender;
2. commit every accepted answer and gossiped constraint to the `ArchiveStore` (SQLite, WAL) in
   one transaction, and only then count it and tell the learner;
3. gossip each new constraint (not skips) on ``gossip/<robot>``; write the metrics rows of
   the answers counted (one transaction) and, every ``status_period_s``, refresh each robot's
   `Status` reply (served by its ``status/<robot>`` queryable, which only returns the last
   bytes the loop prepared), before asking, so that none of this runs while the answers to
   the queries asked next come back;
4. follow the teachers' liveliness tokens: a query whose deadline passed, or whose teacher's
   token has been gone for `TOKEN_GRACE_S`, is closed and its pair asked again, under a new
   query id, to another live teacher;
5. ask for new pairs (the learner's ``next_query``; this is where self-training runs) and send
   each to one live teacher: the learner's ``select_teacher(teachers, challenger, incumbent)``
   when it has one, else the live teacher this robot has the fewest open queries with (then the
   fewest sent, then a per-robot rotation); with ``batch_queries``, one robot's queries for one
   teacher in one iteration go as one `QueryBatch` (`docs/protocol.md` 5.6); robots are visited
   when they closed a query, when a teacher's token changed, and every `SCAN_PERIOD_S`;
6. after an answer was counted, a learner with calibration queries (IBPS with
   ``calibration > 0``: ``calibration_query(live teachers)``) may have one due: an already
   answered pair, sent as an ordinary `Query` to the teacher the learner names (nothing on the
   wire tells it apart). At most one is open, beside the learner's window of ``max_open``; it
   counts against ``max_queries``; its answer goes to ``tell_calibration`` and is stored with
   ``calibration = 1`` (so ``--resume`` replays it as one); past its deadline or once its
   teacher's token has been gone for the grace it is dropped (``cancel_calibration``), not
   asked again.

Verdict convention. A learner's ``next_query()`` returns ``(challenger, incumbent)`` and its
``tell`` reads ``a`` as "the challenger is better". On the wire a query's ``a`` is the robot's
current best (the incumbent) and ``b`` the candidate (`docs/protocol.md` 5.2), so the node sends
``a = incumbent, b = challenger`` and flips ``a`` <-> ``b`` when it tells the learner. The store
keeps the wire convention.

Gossip. A robot adds a neighbour's constraint when the neighbour's scenario is its own and the
descriptor dimension is its own (so the descriptors are of one kind: by default 16 codebook
states, 48 occupancy cells, 64 for both, or the controller's D weights for ``parametric``;
blurred and unblurred occupancy histograms are not told apart, so gossiping robots should share
``occupancy_smooth``), its entries are at most `MAX_GOSSIP_MAGNITUDE` in magnitude (so that
the learners' arithmetic cannot overflow) and it names one of at most `MAX_GOSSIP_TEACHERS`
teachers (so that the status reply stays small), with weight the sender's competence estimate of that
teacher; estimates at or below 1/2 (no better than a coin) are ignored, except by a learner
that weighs gossip by its own estimates (``add_gossip``: IBPS), which gets them all but those
of competence 0 (a weight of 0, which no archive holds: weights are in (0, 1]): the answers of
a teacher judged random are the evidence that it is. The constraint joins the learner's archive as two
descriptor-only policies (no controller weights cross the wire), which APRIL's Ranking-SVM uses
like any other constraint; a learner with an ``add_gossip(phi_a, phi_b, verdict, teacher,
weight)`` method gets it there instead (IBPS: evidence about that teacher and about ``w``,
`IBPSLearner.add_gossip`).

Competence estimates (in `Status` and `Gossip`): the learner's own ``competence_`` when it has
one (IBPS); otherwise the agreement of the teacher's strict verdicts with the learner's own
utility estimate before the answer, as a Beta(3, 1)-prior mean ``(agree + 3) / (n + 4)``.
"""

from __future__ import annotations

import gc
import hashlib
import logging
import math
import queue
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, cast, runtime_checkable

import msgspec
import numpy as np

from protocol import keys
from protocol.bus import Bus, Handle, drain
from protocol.codec import decode, demo_to_msg, encode, msg_to_demo
from protocol.errors import OversizedMessage, ProtocolError
from protocol.messages import (
    MAX_BATCH,
    Answer,
    AnswerBatch,
    DemonstrationMsg,
    Gossip,
    GossipVerdict,
    Query,
    QueryBatch,
    Status,
    is_identifier,
)
from scenarios.base import Scenario
from swarm.checks import check_count
from swarm.learners.base import PreferenceLearner
from swarm.learners.problem import Candidate
from swarm.nodes.store import ArchiveStore, StoredEvent, answer_event

if TYPE_CHECKING:
    from protocol.demonstration import Demonstration
    from swarm.safety.deploy import DeployRecord, SafeDeployment

__all__ = [
    "FixedPairBrain",
    "LearnerBrain",
    "OpenQuery",
    "Pair",
    "RobotHost",
    "RobotNode",
    "flip_verdict",
]

logger = logging.getLogger(__name__)

_FLIP = {"a": "b", "b": "a", "tie": "tie", "skip": "skip"}
UNKNOWN = "_unknown"
"""Rejection-count key when the sender cannot be read from the key."""
MAX_REJECTION_SENDERS = 256
"""Most claimed senders whose rejections a robot counts by name (`RobotNode.rejections`); the
rejections of any further sender are counted under `OTHER_SENDERS`, so that messages under
many made-up sender ids cannot grow the robot's `Status` reply past the payload limit."""
OTHER_SENDERS = "_others"
"""Rejection-count key of the senders beyond the first `MAX_REJECTION_SENDERS`."""
MAX_GOSSIP_MAGNITUDE = 1e100
"""Largest magnitude of a gossiped descriptor entry a robot accepts. The wire allows any finite
float, but the learners' float64 arithmetic on descriptors (differences, dot products; squares
pass the float64 limit beyond about 1.3e154) can overflow, and a constraint is stored before
the learner fails on it, so every ``--resume`` would fail again (measured: entries of 1e308
stopped APRIL and IBPS robots, 1e200 did not). The reference's descriptors are shares in
[0, 1], or controller weights of order 1 for ``parametric``."""
MAX_GOSSIP_TEACHERS = 256
"""Most distinct teachers a robot takes gossip about (`RobotNode.check_gossip`); gossip naming
a further teacher is refused and counted. A learner that keeps an estimate per gossiped teacher
(IBPS) reports them all in its `Status`, so gossip naming made-up teachers could otherwise grow
that reply past the payload limit, as made-up senders could the rejection counts."""


def flip_verdict(verdict: str) -> str:
    """Wire verdict about (incumbent, challenger) <-> learner verdict about (challenger, incumbent)."""
    return _FLIP[verdict]


def _stored_demo(payload: bytes, scenario_name: str) -> Demonstration:
    """A demonstration from its stored msgpack ``DemonstrationMsg``."""
    return msg_to_demo(decode(payload, DemonstrationMsg), scenario_name)


@runtime_checkable
class _CalibratingLearner(Protocol):
    """The calibration hooks of a learner with calibration queries (`IBPSLearner`)."""

    def tell_calibration(self, verdict: str, teacher: str) -> object: ...

    def cancel_calibration(self) -> object: ...

    def restore_calibration(self, teacher: str, phi_a: np.ndarray, phi_b: np.ndarray) -> object: ...


@dataclass(eq=False, slots=True)
class Pair:
    """Two demonstrations to show, in the wire order.

    Attributes:
        a: the incumbent (current best), or None for a `FixedPairBrain`.
        b: the challenger, or None.
        a_msg: wire form of ``a``'s demonstration.
        b_msg: wire form of ``b``'s demonstration.
        a_phi: ``(d,)`` descriptor of ``a``.
        b_phi: ``(d,)`` descriptor of ``b``.
        tries: queries sent for this pair (> 1 after a reassignment).
        a_bytes: msgpack of ``a_msg`` as stored in the archive (encoded on first use: the host
            encodes it once the query is sent, so that the answer's commit does not wait).
        b_bytes: msgpack of ``b_msg`` (encoded on first use).
        calibration_teacher: for a calibration query (the learner's ``calibration_query``),
            the teacher it must go to; ``a``/``b`` are then the learner's already answered pair
            in its own order (not incumbent/challenger). None for the robot's own queries.
        last_teacher: the teacher its last query went to (a reassignment goes to another live
            teacher when there is one).
    """

    a: Candidate | None
    b: Candidate | None
    a_msg: DemonstrationMsg
    b_msg: DemonstrationMsg
    a_phi: np.ndarray
    b_phi: np.ndarray
    tries: int = 0
    a_bytes: bytes | None = None
    b_bytes: bytes | None = None
    calibration_teacher: str | None = None
    last_teacher: str | None = None

    def demo_bytes(self) -> tuple[bytes, bytes]:
        """``(a_bytes, b_bytes)``, encoding them the first time."""
        if self.a_bytes is None or self.b_bytes is None:
            self.a_bytes, self.b_bytes = encode(self.a_msg), encode(self.b_msg)
        return self.a_bytes, self.b_bytes


@dataclass(eq=False, slots=True)
class OpenQuery:
    """A query sent and not yet answered or expired.

    Attributes:
        query_id: its id.
        pair: what it shows.
        teacher: the teacher asked.
        sent_at: Unix time sent [s].
        deadline_at: Unix time after which an answer is stale [s].
    """

    query_id: str
    pair: Pair
    teacher: str
    sent_at: float
    deadline_at: float


def _pair(a: Candidate, b: Candidate, calibration_teacher: str | None = None) -> Pair:
    """The `Pair` showing ``a`` then ``b`` (wire order)."""
    return Pair(
        a=a,
        b=b,
        a_msg=demo_to_msg(a.demo),
        b_msg=demo_to_msg(b.demo),
        a_phi=a.phi,
        b_phi=b.phi,
        calibration_teacher=calibration_teacher,
    )


class LearnerBrain:
    """Adapts a `PreferenceLearner` to a robot node (one pair at a time).

    Args:
        learner: a started learner (``start(problem, rng)`` called).
        scenario_name: the scenario its demonstrations come from.
    """

    max_open = 1

    def __init__(self, learner: PreferenceLearner, scenario_name: str) -> None:
        if not hasattr(learner, "archive_"):
            raise ValueError("learner must be started (start(problem, rng)) before use")
        self.learner = learner
        self.scenario_name = scenario_name
        self.descriptor_dim = int(learner.problem_.descriptor_dim)
        self.name = learner.name
        self._agree: dict[str, list[int]] = {}
        self._calibration: Pair | None = None

    def next_pair(self) -> Pair:
        challenger, incumbent = self.learner.next_query()
        return _pair(incumbent, challenger)

    def select_teacher(self, teachers: Sequence[str], pair: Pair) -> str | None:
        select = getattr(self.learner, "select_teacher", None)
        if select is None or pair.b is None:
            return None
        return str(select(list(teachers), pair.b, pair.a))

    def tell(self, pair: Pair, verdict: str, teacher: str, weight: float = 1.0) -> None:
        """Record a wire verdict about ``(pair.a, pair.b)`` (the pair must be pending).

        The answer to a calibration pair goes to the learner's ``tell_calibration`` (its
        ``a`` is the learner's first policy: no flip).
        """
        if pair.calibration_teacher is not None:
            learner = self._calibrating(  # refused before anything is counted
                f"a calibration pair for {pair.calibration_teacher!r} was answered"
            )
            self._observe_agreement(pair.a_phi, pair.b_phi, verdict, teacher)
            if pair is self._calibration:
                self._calibration = None
            learner.tell_calibration(verdict, teacher)
            return
        self._observe_agreement(pair.a_phi, pair.b_phi, verdict, teacher)
        self.learner.tell(flip_verdict(verdict), teacher=teacher, weight=weight)

    def calibration_pair(self, teachers: Sequence[str]) -> Pair | None:
        """The learner's calibration query, as a pair bound to its teacher, or None.

        None when the learner has no ``calibration_query`` (APRIL, the baselines), when its
        ``calibration`` share is 0, when one is already open (one at a time), or when the
        learner has none due (``IBPSLearner.calibration_query``).
        """
        ask = getattr(self.learner, "calibration_query", None)
        if ask is None or not getattr(self.learner, "calibration", 0.0) or self.calibration_pending:
            return None
        request = ask(list(teachers))
        if request is None:
            return None
        teacher, first, second = request
        pair = _pair(first, second, calibration_teacher=str(teacher))
        self._calibration = pair
        return pair

    def _calibrating(self, what: str) -> _CalibratingLearner:
        """The learner, which must have the calibration hooks (``what`` needs them)."""
        learner = self.learner
        if not isinstance(learner, _CalibratingLearner):
            raise ValueError(f"{what} but learner {self.name!r} has no calibration queries")
        return learner

    @property
    def calibration_pending(self) -> bool:
        """A calibration pair was handed out and is neither answered nor cancelled."""
        return self._calibration is not None

    def cancel_calibration(self, pair: Pair) -> None:
        """Drop an unanswered calibration pair (deadline passed, teacher gone, budget spent)."""
        if pair is self._calibration:
            self._calibration = None
            self._calibrating("a calibration pair was handed out").cancel_calibration()

    def _observe_agreement(self, phi_a: Any, phi_b: Any, verdict: str, teacher: str) -> None:
        if verdict not in ("a", "b"):
            return
        ua = self.learner.estimated_utility(phi_a)
        ub = self.learner.estimated_utility(phi_b)
        counts = self._agree.setdefault(teacher, [0, 0])
        if math.isfinite(ua) and math.isfinite(ub) and ua != ub:
            counts[0] += (ua > ub) == (verdict == "a")
            counts[1] += 1

    def competence(self) -> dict[str, float]:
        own = getattr(self.learner, "competence_", None)
        if isinstance(own, dict) and own:
            return {str(t): min(1.0, max(0.0, float(c))) for t, c in own.items()}
        return {t: (agree + 3) / (n + 4) for t, (agree, n) in self._agree.items()}

    @property
    def weighs_gossip(self) -> bool:
        """Whether the learner takes gossip itself (``add_gossip``) and weighs it by its own
        competence estimates; its node then passes it every neighbour's constraint, also those
        whose sender judged the teacher no better than a coin."""
        return getattr(self.learner, "add_gossip", None) is not None

    def add_gossip(
        self,
        phi_a: np.ndarray,
        phi_b: np.ndarray,
        verdict: str,
        teacher: str,
        weight: float,
        tag: str,
    ) -> None:
        hook = getattr(self.learner, "add_gossip", None)
        if hook is not None:
            hook(phi_a, phi_b, verdict, teacher, weight)
            return
        archive = self.learner.archive_
        ia = archive.add_policy(None, phi_a, policy_id=f"g:{tag}:a")
        ib = archive.add_policy(None, phi_b, policy_id=f"g:{tag}:b")
        archive.add_verdict(ia, ib, verdict, teacher=teacher, weight=weight, update_best=False)

    def replay(self, ev: StoredEvent) -> None:
        """Re-apply a stored answer (the learner's state is rebuilt from its archive)."""
        lrn = self.learner
        self._observe_agreement(ev.a_phi, ev.b_phi, ev.verdict, ev.teacher)
        if ev.calibration:  # a pair the learner already holds: nothing to rebuild
            calibrating = self._calibrating(
                f"the archive holds a calibration answer ({ev.query_id!r})"
            )
            calibrating.restore_calibration(ev.teacher, ev.a_phi, ev.b_phi)
            calibrating.tell_calibration(ev.verdict, ev.teacher)
            return
        if ev.a_theta is None or ev.b_theta is None or ev.a_demo is None or ev.b_demo is None:
            raise ValueError(
                f"stored answer {ev.query_id!r} of robot {ev.robot!r} has no controller weights "
                "or demonstrations: a learner's robot stores both"
            )
        a = Candidate(ev.a_theta, _stored_demo(ev.a_demo, self.scenario_name))
        b = Candidate(ev.b_theta, _stored_demo(ev.b_demo, self.scenario_name))
        if lrn.best_ is None:
            lrn.best_index_ = lrn.archive_.add_policy(a.theta, a.phi)
            lrn.best_ = a
        lrn.pending_ = (b, a)
        lrn.tell(flip_verdict(ev.verdict), teacher=ev.teacher, weight=ev.weight)

    @property
    def best(self) -> Candidate | None:
        return self.learner.best_

    def estimated_utility(self) -> float:
        best = self.learner.best_
        return math.nan if best is None else float(self.learner.estimated_utility(best.phi))

    @property
    def archive_size(self) -> int:
        return len(self.learner.archive_)


class FixedPairBrain:
    """A trivial query source for throughput runs: the same pre-built pair, no learning.

    Args:
        scenario_name: the scenario named in its queries.
        a: first demonstration (wire form).
        b: second demonstration (wire form), same descriptor length.
        max_open: queries a robot keeps open at once.
    """

    name = "fixed-pair"
    weighs_gossip = False  # no learner: the node applies its own gate

    def __init__(
        self, scenario_name: str, a: DemonstrationMsg, b: DemonstrationMsg, max_open: int = 1
    ) -> None:
        check_count("max_open", max_open, 1)
        self.scenario_name = scenario_name
        self.a, self.b = a, b
        self._phi_a = np.asarray(a.descriptor, dtype=np.float64)
        self._phi_b = np.asarray(b.descriptor, dtype=np.float64)
        self._bytes = (encode(a), encode(b))
        self.descriptor_dim = len(a.descriptor)
        self.max_open = max_open
        self.told = 0
        self.gossiped = 0

    def next_pair(self) -> Pair:
        return Pair(None, None, self.a, self.b, self._phi_a, self._phi_b, 0, *self._bytes)

    def select_teacher(self, teachers: Sequence[str], pair: Pair) -> str | None:
        return None

    def tell(self, pair: Pair, verdict: str, teacher: str, weight: float = 1.0) -> None:
        self.told += 1

    def calibration_pair(self, teachers: Sequence[str]) -> Pair | None:
        return None

    calibration_pending = False

    def cancel_calibration(self, pair: Pair) -> None:
        return None

    def competence(self) -> dict[str, float]:
        return {}

    def add_gossip(self, *args: Any) -> None:
        self.gossiped += 1

    def replay(self, ev: StoredEvent) -> None:
        self.told += ev.kind == "answer"

    best = None
    archive_size = 0

    def estimated_utility(self) -> float:
        return math.nan


Brain = LearnerBrain | FixedPairBrain


class RobotNode:
    """One robot: its open queries, counters and acceptance rules (stepped by a `RobotHost`).

    Args:
        robot_id: identifier.
        brain: `LearnerBrain` or `FixedPairBrain`.
        swarm_id: the swarm's id.
        max_queries: stop asking after this many accepted answers (skips included).
        deadline_s: how long a teacher has to answer [s].
        truth: the scenario with its hidden utility, for the metrics of simulated runs (the
            learner never sees it); None when unknown.
        seed: the run's seed (a metrics column).
        deployment: an unstarted `swarm.safety.deploy.SafeDeployment` (None: none): the robot
            also keeps a deployed controller, started at its first pair's incumbent and moved
            toward the learner's best only through the safe-switch gate after each answer;
            its switches go to the store (`deploy_rows`) and are restored by `restore`.
        deployment_entropy: seeds the deployment's generator (with the number of stored
            events, so a resumed robot draws new episodes).

    Attributes:
        answers: accepted answers per teacher.
        rejections: rejected messages per claimed sender (teacher or robot id); past
            `MAX_REJECTION_SENDERS` senders, a new one's under `OTHER_SENDERS`.
        n_answers: accepted answers.
        n_gossip: gossiped constraints added.
        n_sent: queries sent (a reassigned pair counts once per query).
        n_reassigned: queries closed unanswered (deadline passed or teacher gone); a
            calibration query closed so is dropped, not asked again.
        n_calibrations: accepted answers to calibration queries (included in ``n_answers``).
        calibration_due: an answer was counted since the last `send_calibration`.
        n_rejected: rejected messages and answers (the sum of ``rejections``).
        iteration: pairs asked for.
    """

    def __init__(
        self,
        robot_id: str,
        brain: Brain,
        *,
        swarm_id: str,
        max_queries: int,
        deadline_s: float = 30.0,
        truth: Scenario | None = None,
        seed: int = 0,
        deployment: SafeDeployment | None = None,
        deployment_entropy: Sequence[int] = (),
    ) -> None:
        keys.alive_robot(swarm_id, robot_id)  # validates both
        if deployment is not None:
            from swarm.safety.deploy import check_deployable

            if not isinstance(brain, LearnerBrain):
                raise ValueError(
                    f"a safe deployment needs a learner's robot, got a {type(brain).__name__}"
                )
            check_deployable(brain.learner, deployment)
        check_count("max_queries", max_queries, 0)
        if not (
            isinstance(deadline_s, int | float)
            and not isinstance(deadline_s, bool)
            and math.isfinite(deadline_s)
            and deadline_s > 0
        ):
            raise ValueError(f"deadline_s must be a positive number of seconds, got {deadline_s!r}")
        self.robot_id = robot_id
        self.brain = brain
        self.swarm_id = swarm_id
        self.max_queries = max_queries
        self.deadline_s = float(deadline_s)
        self.truth = truth
        self.seed = seed
        self.incarnation = 0
        self.open: dict[str, OpenQuery] = {}
        self.waiting: deque[Pair] = deque()
        self.answers: dict[str, int] = {}
        self.rejections: dict[str, int] = {}
        self.sent_to: dict[str, int] = {}
        self.n_answers = 0
        self.n_gossip = 0
        self.n_sent = 0
        self.n_reassigned = 0
        self.n_rejected = 0
        self.iteration = 0
        self.gossip_seen: set[tuple[str, str]] = set()
        self.gossip_teachers: set[str] = set()  # the teachers named by accepted gossip
        self._status_truncated = False  # warned that the status had to be truncated
        self.n_calibrations = 0
        self.calibration_due = False
        self.status_bytes: bytes | None = None
        self.metrics_rows: list[tuple[str, int, dict[str, Any]]] = []
        self._errors: dict[str, list[int]] = {}
        self._counter = 0
        self._offset = int(hashlib.sha1(robot_id.encode()).hexdigest()[:8], 16)
        self._answer_prefix = keys.answer(swarm_id, robot_id, "x")[:-1]
        self._query_keys: dict[str, str] = {}
        self.last_error = ""
        self.deployment = deployment
        self._deployment_entropy = [
            check_count("deployment_entropy entries", x, 0) for x in deployment_entropy
        ]
        self.deploy_rows: list[tuple[str, int, int, np.ndarray]] = []
        """certified switches not yet stored: ``(robot, n, query, theta)``"""
        self.decision_rows: list[tuple[str, DeployRecord]] = []
        """the gate's decisions not yet stored: ``(robot, record)``"""
        self._deployed_truth: tuple[float, float] | None = None
        self._row_head: dict[str, Any] = {
            "scenario": brain.scenario_name,
            "learner": brain.name,
            "teacher": "",
            "seed": seed,
            "robot": robot_id,
            "query": 0,
            "true_utility": math.nan,
            "estimated_utility": math.nan,
            "goal_met": math.nan,
            "teacher_error_rate": math.nan,
        }
        """A metrics row's fixed columns, in order (`_metrics_row` copies it)."""

    # ------------------------------------------------------------------ state

    @property
    def outstanding(self) -> int:
        """Pairs asked and not yet answered (open or waiting for a teacher)."""
        return len(self.open) + len(self.waiting)

    @property
    def calibration_open(self) -> bool:
        """Whether a calibration query is open (it is asked beside the brain's window): the
        brain's pair is opened as soon as it is handed out, and closed when answered or
        cancelled."""
        return self.brain.calibration_pending

    @property
    def done(self) -> bool:
        return self.n_answers >= self.max_queries

    def restore(
        self,
        events: Iterable[StoredEvent],
        deployments: Sequence[tuple[int, int, np.ndarray]] = (),
        decisions: Sequence[Mapping[str, Any]] = (),
    ) -> None:
        """Rebuild the learner and counters from the robot's stored archive (``--resume``),
        and, with a deployment, its deployed controller from the stored switches
        (`ArchiveStore.deployments`; none: the first answer's incumbent) and its decision
        log and count from the stored decisions (`ArchiveStore.deploy_decisions`)."""
        events = list(events)
        if self.deployment is not None:
            first = next(
                (
                    e.a_theta
                    for e in events
                    if e.kind == "answer" and not e.calibration and e.a_theta is not None
                ),
                None,
            )
            if first is not None:
                self._start_deployment(first, len(events))
                try:
                    self.deployment.restore_switches(deployments)
                    self.deployment.restore_records(decisions)
                except ValueError as err:
                    raise ValueError(f"robot {self.robot_id!r}: {err}") from None
            elif deployments or decisions:
                raise ValueError(
                    f"robot {self.robot_id!r}: the archive holds deployments or deploy "
                    "decisions but no answer to start the deployment from"
                )
        for ev in events:
            if ev.kind == "answer":
                self.brain.replay(ev)
                self.answers[ev.teacher] = self.answers.get(ev.teacher, 0) + 1
                self.n_answers += 1
                if ev.calibration:
                    self.n_calibrations += 1
                else:
                    self.iteration += 1
                self._count_error(ev)
            else:
                self.brain.add_gossip(
                    ev.a_phi,
                    ev.b_phi,
                    ev.verdict,
                    ev.teacher,
                    ev.weight,
                    f"{ev.source}:{ev.query_id}",
                )
                self.gossip_seen.add((ev.source, ev.query_id))
                self.gossip_teachers.add(ev.teacher)
                self.n_gossip += 1

    def reject(self, sender: str, why: str) -> None:
        counts = self.rejections
        if sender not in counts and len(counts) >= MAX_REJECTION_SENDERS:
            sender = OTHER_SENDERS
        counts[sender] = counts.get(sender, 0) + 1
        self.n_rejected += 1
        self.last_error = why

    # ------------------------------------------------------------------ answers

    def check_answer(
        self, key: str, payload: bytes, arrived_at: float
    ) -> list[tuple[StoredEvent, Pair]]:
        """Acceptance rules 1-6 of `docs/protocol.md` section 7 for one received sample.

        The sample is an `Answer` or an `AnswerBatch` (whose envelope must pass rules 1-2 as a
        whole; each of its answers then passes rules 3-6 on its own). An accepted answer closes
        its query at once (a second copy in the same step is a duplicate) and is returned as the
        event to commit; every rejection is counted (`reject`).

        Returns:
            ``(event, pair)`` of each accepted answer, in the sample's order.
        """
        # the common case: a key under this robot's own answer prefix whose rest is one id
        # (what keys.parse accepts as an answer for this robot in this swarm), without parsing
        prefix = self._answer_prefix
        teacher = key[len(prefix) :] if type(key) is str and key.startswith(prefix) else ""
        if not is_identifier(teacher):
            try:
                parsed = keys.parse(key)
            except ProtocolError as err:
                self.reject(UNKNOWN, f"bad key: {err}")
                return []
            teacher = parsed.fields.get("teacher", UNKNOWN)
            if parsed.kind != "answer" or parsed.fields["robot"] != self.robot_id:
                why = f"key {key!r} is not an answer for {self.robot_id!r}"
            else:
                why = f"answer of swarm {parsed.fields['swarm']!r}"
            self.reject(teacher, why)
            return []
        try:
            msg = decode(payload, (Answer, AnswerBatch))
            what = type(msg).__name__
            if msg.robot != self.robot_id:
                raise ProtocolError(f"{what}.robot {msg.robot!r} is not {self.robot_id!r}")
            if msg.teacher != teacher:
                raise ProtocolError(f"{what}.teacher {msg.teacher!r} disagrees with the key")
        except ProtocolError as err:
            self.reject(teacher, str(err))
            return []
        answers: Sequence[Answer] = (msg,) if isinstance(msg, Answer) else msg.answers
        out = []
        for ans in answers:
            q = self.open.get(ans.query_id)
            if q is None:
                self.reject(teacher, f"answer to {ans.query_id!r}, which is not open")
            elif q.teacher != teacher:
                self.reject(teacher, f"{ans.query_id!r} was sent to {q.teacher!r}, not {teacher!r}")
            elif arrived_at > q.deadline_at:
                self.reject(teacher, f"stale answer to {ans.query_id!r}")
            else:
                del self.open[q.query_id]
                out.append((self._event(q, ans.verdict, arrived_at), q.pair))
        return out

    def _event(self, q: OpenQuery, verdict: str, arrived_at: float) -> StoredEvent:
        pair = q.pair
        a_demo, b_demo = pair.demo_bytes()
        return answer_event(
            self.robot_id,
            q.query_id,
            q.teacher,
            verdict,
            pair.a_phi,
            pair.b_phi,
            None if pair.a is None else pair.a.theta,
            None if pair.b is None else pair.b.theta,
            a_demo,
            b_demo,
            arrived_at,
            pair.calibration_teacher is not None,
        )

    def apply_answer(
        self, ev: StoredEvent, pair: Pair | None, gossip: bool = True
    ) -> Gossip | None:
        """Count a committed answer, tell the learner; return the gossip to publish (or None).

        Args:
            ev: the committed answer.
            pair: the pair it answers (None when replaying without one).
            gossip: build the gossip message (False: the host does not gossip; return None).
        """
        self.answers[ev.teacher] = self.answers.get(ev.teacher, 0) + 1
        self.n_answers += 1
        self.n_calibrations += ev.calibration
        self.calibration_due = True
        if pair is not None:
            self.brain.tell(pair, ev.verdict, ev.teacher, ev.weight)
            if self.deployment is not None and pair.calibration_teacher is None:
                self._deploy(pair)
        self._count_error(ev)
        self._metrics_row(ev.teacher)
        if ev.verdict == "skip" or not gossip:
            return None
        competence = self.brain.competence().get(ev.teacher, 0.75)
        return Gossip(
            robot=self.robot_id,
            scenario=self.brain.scenario_name,
            a=[float(x) for x in ev.a_phi],
            b=[float(x) for x in ev.b_phi],
            verdict=cast(GossipVerdict, ev.verdict),  # an answer's verdict, not "skip"
            teacher=ev.teacher,
            competence=float(competence),
            query_id=ev.query_id,
        )

    def _start_deployment(self, theta: np.ndarray, n_events: int) -> None:
        dep = self.deployment
        assert dep is not None and isinstance(self.brain, LearnerBrain)
        rng = np.random.default_rng([*self._deployment_entropy, n_events])
        dep.start(self.brain.learner.problem_, theta, rng)
        self._deployed_truth = None

    def _deploy(self, pair: Pair) -> None:
        """After an answer: the safe-switch gate on the learner's best (`SafeDeployment`)."""
        dep = self.deployment
        assert dep is not None and isinstance(self.brain, LearnerBrain)
        if pair.a is None:
            return
        try:
            if not dep.started:  # the first pair's incumbent is deployed first
                self._start_deployment(pair.a.theta, 0)
            rec = dep.after_answer(self.brain.learner, self.n_answers)
        except Exception as err:  # noqa: BLE001  (the gate never stops the robot's loop)
            why = f"{type(err).__name__}: {err}"
            logger.warning("robot %s: safe deployment failed: %s", self.robot_id, why)
            self.last_error = f"safe deployment: {why}"
            if dep.started:
                self.decision_rows.append((self.robot_id, dep.record_failure(self.n_answers, why)))
            return
        self.decision_rows.append((self.robot_id, rec))
        if rec.deployed:
            self.deploy_rows.append(
                (self.robot_id, dep.n_switches_, self.n_answers, dep.deployed_.copy())
            )
            self._deployed_truth = None

    def deployed_truth(self) -> tuple[float, float]:
        """``(hidden utility, goal met 0/1)`` of the deployed controller (nan, nan without a
        started deployment or a known truth); computed once per switch."""
        dep = self.deployment
        if dep is None or self.truth is None or not dep.started:
            return math.nan, math.nan
        if self._deployed_truth is None:
            demo = dep.deployed_demo()
            self._deployed_truth = (
                float(self.truth.utility(demo)),
                float(bool(self.truth.goal_met(demo))),
            )
        return self._deployed_truth

    def _count_error(self, ev: StoredEvent) -> None:
        if self.truth is None or ev.a_demo is None or ev.b_demo is None:
            return
        counts = self._errors.setdefault(ev.teacher, [0, 0])
        a = _stored_demo(ev.a_demo, self.brain.scenario_name)
        b = _stored_demo(ev.b_demo, self.brain.scenario_name)
        ja, jb = self.truth.utility(a), self.truth.utility(b)
        counts[0] += (ev.verdict == "a" and jb > ja) or (ev.verdict == "b" and ja > jb)
        counts[1] += 1

    def _metrics_row(self, teacher: str) -> None:
        brain = self.brain
        best = brain.best
        true_u = goal = math.nan
        if self.truth is not None and best is not None:
            true_u = float(self.truth.utility(best.demo))
            goal = int(bool(self.truth.goal_met(best.demo)))
        errors = self._errors.get(teacher)
        row = self._row_head.copy()  # scenario, learner, teacher, seed, robot, ... in order
        row["teacher"] = teacher
        row["query"] = self.n_answers
        row["true_utility"] = true_u
        row["estimated_utility"] = brain.estimated_utility()
        row["goal_met"] = goal
        row["teacher_error_rate"] = errors[0] / errors[1] if errors and errors[1] else math.nan
        if self.deployment is not None:
            row["deployed_true_utility"] = self.deployed_truth()[0]
        competence = brain.competence()
        if competence:
            for t in sorted(competence):
                row[f"competence:{t}"] = competence[t]
        self.metrics_rows.append((self.robot_id, self.n_answers, row))

    # ------------------------------------------------------------------ gossip

    def check_gossip(
        self, sender: str, msg: Gossip, tag: str, arrived_at: float
    ) -> StoredEvent | None:
        """Acceptance of a decoded gossip message (its key's robot is ``sender``)."""
        if sender == self.robot_id:
            return None  # our own gossip, delivered back by the session
        try:
            if msg.robot != sender:
                raise ProtocolError(
                    f"Gossip.robot {msg.robot!r} disagrees with the key's {sender!r}"
                )
            if msg.scenario != self.brain.scenario_name:
                raise ProtocolError(f"gossip of scenario {msg.scenario!r}")
            if len(msg.a) != self.brain.descriptor_dim:
                raise ProtocolError(
                    f"gossip descriptors have {len(msg.a)} dimensions, expected "
                    f"{self.brain.descriptor_dim}"
                )
            a = np.asarray(msg.a, dtype=np.float64)
            b = np.asarray(msg.b, dtype=np.float64)
            if max(np.abs(a).max(), np.abs(b).max()) > MAX_GOSSIP_MAGNITUDE:
                raise ProtocolError(
                    f"gossip descriptor entries beyond {MAX_GOSSIP_MAGNITUDE:g} in magnitude"
                )
            if (sender, tag) in self.gossip_seen:
                raise ProtocolError(f"duplicate gossip {tag!r} from {sender!r}")
            teachers = self.gossip_teachers
            if msg.teacher not in teachers and len(teachers) >= MAX_GOSSIP_TEACHERS:
                raise ProtocolError(
                    f"gossip about teacher {msg.teacher!r}: gossip about at most "
                    f"{MAX_GOSSIP_TEACHERS} teachers is taken"
                )
        except ProtocolError as err:
            self.reject(sender, str(err))
            return None
        self.gossip_seen.add((sender, tag))
        if msg.competence <= 0.5 and not self.brain.weighs_gossip:
            return None  # no better than a coin, by the sender's estimate: carries nothing
        if msg.competence <= 0.0:
            return None  # weight 0: no archive holds it (weights are in (0, 1]), not an error
        self.gossip_teachers.add(msg.teacher)
        return StoredEvent(
            robot=self.robot_id,
            kind="gossip",
            query_id=tag,
            source=sender,
            teacher=msg.teacher,
            verdict=msg.verdict,
            weight=float(msg.competence),
            competence=float(msg.competence),
            a_phi=a,
            b_phi=b,
            at=arrived_at,
        )

    def apply_gossip(self, ev: StoredEvent) -> None:
        self.brain.add_gossip(
            ev.a_phi, ev.b_phi, ev.verdict, ev.teacher, ev.weight, f"{ev.source}:{ev.query_id}"
        )
        self.n_gossip += 1

    # ------------------------------------------------------------------ asking

    def expire(
        self, now: float, live: set[str], sent_before: dict[str, float] | None = None
    ) -> list[Pair]:
        """Close queries past their deadline, whose teacher is not in ``live``, or sent to a
        teacher of ``sent_before`` before its time there (a teacher that left and came back: the
        queries sent before it came back are closed); return the pairs to ask again (a
        calibration pair is dropped instead: it was meant for that teacher)."""
        cut = sent_before or {}
        gone = [
            q
            for q in self.open.values()
            if now > q.deadline_at
            or q.teacher not in live
            or (q.teacher in cut and q.sent_at < cut[q.teacher])
        ]
        again = []
        for q in gone:
            del self.open[q.query_id]
            self.n_reassigned += 1
            if q.pair.calibration_teacher is None:
                again.append(q.pair)
            else:
                self.brain.cancel_calibration(q.pair)
        return again

    def send_calibration(self, now: float, live: Sequence[str]) -> tuple[str, bytes] | None:
        """After a counted answer, ask the brain for a calibration pair and open it.

        At most one calibration query is open; it is asked beside the brain's window (one
        beyond ``max_open``) and counts against ``max_queries`` like any answer. Its teacher is
        the brain's choice among the live ones.

        Returns:
            ``(key, payload)`` of the query, or None (none due, none possible, budget spent).
        """
        if not self.calibration_due:
            return None
        self.calibration_due = False
        if self.n_answers + self.outstanding >= self.max_queries or self.calibration_open:
            return None
        pair = self.brain.calibration_pair(live)
        if pair is None:
            return None
        teacher = pair.calibration_teacher
        if teacher is None or teacher not in live:  # the brain must choose among the live ones
            self.brain.cancel_calibration(pair)
            return None
        q = self._open_query(pair, teacher, now)
        return self._query_key(teacher), encode(q)

    def choose_teacher(self, pair: Pair, live: Sequence[str], avoid: str | None) -> str:
        candidates = [t for t in live if t != avoid] or list(live)
        chosen = self.brain.select_teacher(candidates, pair)
        if chosen in candidates:
            return chosen
        return self._least_loaded(candidates)

    def _least_loaded(self, candidates: Sequence[str]) -> str:
        """The candidate with the fewest open queries, then fewest sent, then a rotation."""
        open_to: dict[str, int] = {}
        for q in self.open.values():
            open_to[q.teacher] = open_to.get(q.teacher, 0) + 1
        n = len(candidates)
        sent_to = self.sent_to
        best, best_key = candidates[0], None
        for i, t in enumerate(candidates):
            k = (open_to.get(t, 0), sent_to.get(t, 0), (i + self._offset) % n)
            if best_key is None or k < best_key:
                best, best_key = t, k
        return best

    def _open_query(self, pair: Pair, teacher: str, now: float) -> Query:
        """Build the query for ``pair`` to ``teacher`` and record it as open."""
        qid = f"q{self.incarnation}-{self._counter}"
        self._counter += 1
        q = Query(
            query_id=qid,
            robot=self.robot_id,
            teacher=teacher,
            scenario=self.brain.scenario_name,
            iteration=self.iteration,
            sent_at=now,
            deadline_s=self.deadline_s,
            a=pair.a_msg,
            b=pair.b_msg,
        )
        pair.tries += 1
        pair.last_teacher = teacher
        self.open[qid] = OpenQuery(qid, pair, teacher, now, now + self.deadline_s)
        self.sent_to[teacher] = self.sent_to.get(teacher, 0) + 1
        self.n_sent += 1
        return q

    def _query_key(self, teacher: str) -> str:
        """``query/<teacher>/<robot>`` of this swarm (built once per teacher)."""
        key = self._query_keys.get(teacher)
        if key is None:
            key = self._query_keys[teacher] = keys.query(self.swarm_id, teacher, self.robot_id)
        return key

    def send(
        self, pair: Pair, now: float, live: Sequence[str], avoid: str | None = None
    ) -> tuple[str, bytes]:
        """Build the query for ``pair`` to a live teacher and open it; return (key, payload).

        ``avoid`` (default: the teacher the pair was last sent to) is passed over unless it is
        the only live one.
        """
        teacher = self.choose_teacher(pair, live, pair.last_teacher if avoid is None else avoid)
        q = self._open_query(pair, teacher, now)
        return self._query_key(teacher), encode(q)

    def send_batched(
        self, pairs: Sequence[Pair], now: float, live: Sequence[str]
    ) -> list[tuple[str, bytes]]:
        """Open a query for each pair and group them per teacher (batch extension).

        A pair goes to the brain's ``select_teacher`` choice when it makes one, else every
        such pair goes to the one least-loaded teacher (so that they share a sample).

        Returns:
            ``(key, payload)`` per sample: a v1 `Query` for a teacher with one query, else
            `QueryBatch` es of at most `MAX_BATCH` queries (split further when one would
            exceed the payload limit).
        """
        groups: dict[str, list[Query]] = {}
        default: str | None = None
        for pair in pairs:
            if pair.last_teacher is not None:  # a reassigned pair: another teacher if any
                teacher = self.choose_teacher(pair, live, pair.last_teacher)
            else:
                chosen = self.brain.select_teacher(live, pair)
                if chosen is not None and chosen in live:
                    teacher = chosen
                else:
                    if default is None:
                        default = self._least_loaded(live)
                    teacher = default
            groups.setdefault(teacher, []).append(self._open_query(pair, teacher, now))
        out: list[tuple[str, bytes]] = []
        for teacher, queries in groups.items():
            key = self._query_key(teacher)
            for i in range(0, len(queries), MAX_BATCH):
                out.extend((key, p) for p in self._encode_queries(queries[i : i + MAX_BATCH]))
        return out

    def _encode_queries(self, queries: list[Query]) -> list[bytes]:
        if len(queries) == 1:
            return [encode(queries[0])]
        try:
            return [
                encode(QueryBatch(robot=self.robot_id, teacher=queries[0].teacher, queries=queries))
            ]
        except OversizedMessage:
            half = len(queries) // 2
            return self._encode_queries(queries[:half]) + self._encode_queries(queries[half:])

    def new_pairs(self) -> list[Pair]:
        """Pairs to ask now: up to the brain's window, without exceeding ``max_queries``."""
        out: list[Pair] = []
        window = self.outstanding - self.calibration_open  # the calibration query is extra
        while (
            window + len(out) < self.brain.max_open
            and self.n_answers + self.outstanding + len(out) < self.max_queries
        ):
            out.append(self.brain.next_pair())
            self.iteration += 1
        return out

    # ------------------------------------------------------------------ status

    def status(self, now: float) -> Status:
        est = self.brain.estimated_utility()
        best = self.brain.best
        true_u = None
        if self.truth is not None and best is not None:
            true_u = float(self.truth.utility(best.demo))
        return Status(
            robot=self.robot_id,
            iteration=self.iteration,
            archive_size=int(self.brain.archive_size),
            answers=dict(self.answers),
            rejections={k: v for k, v in self.rejections.items()},
            competence=self.brain.competence(),
            utility=est if math.isfinite(est) else 0.0,
            reported_at=now,
            true_utility=true_u,
            extra={
                "open": float(len(self.open)),
                "sent": float(self.n_sent),
                "reassigned": float(self.n_reassigned),
                "gossip": float(self.n_gossip),
                "calibrations": float(self.n_calibrations),
                "utility_known": float(math.isfinite(est)),
                **self._deployment_status(),
            },
        )

    def _deployment_status(self) -> dict[str, float]:
        dep = self.deployment
        if dep is None:
            return {}
        out = {
            "deploy_switches": float(dep.n_switches_),
            "deploy_decisions": float(dep.n_decisions_),
        }
        truth = self.deployed_truth()[0]
        if math.isfinite(truth):  # a status number is finite: absent until known
            out["deployed_true_utility"] = truth
        return out

    def status_payload(self, now: float) -> bytes:
        """The encoded `status`; should it pass the payload limit (its maps are keyed by
        teachers and senders, which the caps above bound, but teachers the robot asked are
        not capped), each map keeps its `MAX_REJECTION_SENDERS` largest entries and
        ``extra["truncated"]`` is 1, so the reply never fails the loop."""
        st = self.status(now)
        try:
            return encode(st)
        except OversizedMessage:
            if not self._status_truncated:  # once: the status is refreshed 4 times a second
                self._status_truncated = True
                logger.warning("robot %s: status too large, its maps truncated", self.robot_id)

        def top(m: dict[str, Any]) -> dict[str, Any]:
            keep = sorted(m, key=lambda k: (-m[k], k))[:MAX_REJECTION_SENDERS]
            return {k: m[k] for k in keep}

        return encode(
            msgspec.structs.replace(
                st,
                answers=top(st.answers),
                rejections=top(st.rejections),
                competence=top(st.competence),
                extra={**st.extra, "truncated": 1.0},
            )
        )


def _ident(ev: StoredEvent) -> tuple[str, str, str]:
    """An event's unique key in the store."""
    return ev.robot, ev.source, ev.query_id


SCAN_PERIOD_S = 0.05
"""Longest time [s] between two visits of every robot by `RobotHost._ask` (deadline checks)."""

TOKEN_GRACE_S = 0.5
"""How long [s] the queries of a teacher whose liveliness token went stay open.

A teacher that answers and then leaves (``swarm teach --max-answers``) puts its last answer just
before it withdraws its token, but the robot's session can deliver the withdrawal first (measured
without the grace: a teacher leaving after 6 answers lost its last one in 9 of 60 runs, refused
as "not open" and asked again; with it, 0 of 20). During the grace the queries stay open, so that
answer is accepted as any other, and no new query goes to the teacher. A teacher that died
mid-query has its queries asked again this much later. A teacher whose token comes back within
the grace (most often a new process or session, which never saw the queries) gets new queries;
the ones sent before it came back close when the grace ends, and what it answered before that is
accepted. The grace is judged when the loop runs, after it has taken in what arrived: an answer
that arrives within one loop step after the grace can still be accepted."""

InboxItem = tuple[str, Any, str, Any, float]
"""``(what, node or None, key, payload or alive flag, arrival Unix time [s])``."""


@dataclass
class StepReport:
    """What one `RobotHost.step` did (counts)."""

    answers: int = 0
    gossip: int = 0
    rejected: int = 0
    sent: int = 0
    reassigned: int = 0
    accepted: list[StoredEvent] = field(default_factory=list)
    metrics: list[dict] = field(default_factory=list)
    """the metrics rows written this step (one per accepted answer), for observers"""
    counted_at: float = math.nan
    """clock time [s] when this step's accepted answers were committed and counted (NaN: none)"""


class RobotHost:
    """Hosts robot nodes on one bus and steps them in one loop (module docstring).

    Args:
        bus: the bus (a `ZenohBus` client session, or an `InMemoryBus` in tests).
        swarm_id: the swarm's id.
        robots: the nodes (restore them from ``store`` before `start`).
        store: their durable archive.
        gossip: publish and accept gossip.
        status_period_s: how often each robot's status reply is refreshed [s].
        clock: Unix time source [s].
        token_grace_s: how long the open queries of a teacher whose token went stay open
            (`TOKEN_GRACE_S`) [s], >= 0.
        batch_queries: send the queries a robot asks one teacher in one step as one
            `QueryBatch` (the batch extension, `docs/protocol.md` 5.6), and give all of a step's
            queries that the learner does not route itself to one least-loaded teacher. Only
            for teachers that implement the extension (this repository's `TeacherNode` does);
            a v1-only teacher refuses batches. Answers in batches are accepted either way.
        freeze_gc: `start` ends with `gc.freeze`: every object that exists then (modules,
            learners, the nodes) moves to the garbage collector's permanent generation, so its
            full collections, which a busy loop triggers every few thousand answers, visit only
            what was allocated since (measured: 90 ms per full collection of about 120,000
            objects, 6 us per answer at 16 open queries per robot, gone with the freeze). This
            changes the whole process: cyclic garbage that exists at that moment is not
            collected until `stop` (`gc.unfreeze`). For the main loop of a robot process
            (``swarm run``, the benchmarks).
    """

    def __init__(
        self,
        bus: Bus,
        swarm_id: str,
        robots: Sequence[RobotNode],
        store: ArchiveStore,
        *,
        gossip: bool = True,
        status_period_s: float = 0.25,
        clock: Callable[[], float] = time.time,
        batch_queries: bool = False,
        freeze_gc: bool = False,
        token_grace_s: float = TOKEN_GRACE_S,
    ) -> None:
        ids = [r.robot_id for r in robots]
        if not (
            isinstance(token_grace_s, int | float)
            and not isinstance(token_grace_s, bool)
            and 0 <= token_grace_s < math.inf
        ):
            raise ValueError(
                f"token_grace_s must be a finite number of seconds >= 0, got {token_grace_s!r}"
            )
        if len(set(ids)) != len(ids):
            raise ValueError(f"robot ids must be unique, got {ids}")
        self.bus = bus
        self.swarm_id = swarm_id
        self.robots = list(robots)
        self.by_id = {r.robot_id: r for r in robots}
        self.store = store
        self.gossip = gossip
        self.status_period_s = status_period_s
        self.clock = clock
        self.batch_queries = bool(batch_queries)
        self.freeze_gc = bool(freeze_gc)
        self.inbox: queue.SimpleQueue[InboxItem] = queue.SimpleQueue()
        self.token_grace_s = float(token_grace_s)
        self.live: set[str] = set()
        self.live_order: list[str] = []
        self.gone_at: dict[str, float] = {}
        """teachers whose token went less than ``token_grace_s`` ago -> when (clock time [s]);
        a teacher back within its grace stays here until the grace ends"""
        self._back_at: dict[str, float] = {}
        """teachers of ``gone_at`` whose token came back -> when (clock time [s])"""
        self.gossip_rejected = 0
        self._handles: list[Handle] = []
        self._last_status = -math.inf
        self._last_scan = -math.inf
        self._rescan = True
        self._active: dict[str, RobotNode] = {}
        """The robots that closed a query this step (they may ask again), in that order."""

    def start(self) -> RobotHost:
        """Subscribe (answers, gossip, teachers' liveliness), serve status, declare tokens."""
        if self._handles:
            return self
        put, clock = self.inbox.put, self.clock
        s = self.swarm_id
        h = self._handles
        now = self.clock()
        for node in self.robots:

            def on_answer(key: str, payload: bytes, node: RobotNode = node) -> None:
                put(("answer", node, key, payload, clock()))

            h.append(self.bus.subscribe(keys.answers_for(s, node.robot_id), on_answer))
            node.status_bytes = node.status_payload(now)

            def on_status(key_expr: str, payload: bytes, node: RobotNode = node) -> bytes | None:
                return node.status_bytes  # prepared by the loop: no work on this thread

            h.append(self.bus.declare_queryable(keys.status(s, node.robot_id), on_status))
        if self.gossip:
            h.append(
                self.bus.subscribe(
                    keys.all_gossip(s), lambda k, p: put(("gossip", None, k, p, clock()))
                )
            )
        h.append(
            self.bus.subscribe_liveliness(
                keys.all_alive_teachers(s),
                lambda k, alive: put(("alive", None, k, alive, clock())),
            )
        )
        for node in self.robots:
            h.append(self.bus.declare_liveliness(keys.alive_robot(s, node.robot_id)))
        if self.freeze_gc:
            gc.freeze()
        return self

    def stop(self) -> None:
        """Undeclare everything (idempotent); the bus and the store stay open. With
        ``freeze_gc``, `gc.unfreeze` (the frozen objects are collectable again)."""
        handles, self._handles = self._handles, []
        for handle in reversed(handles):
            handle.close()
        if handles and self.freeze_gc:
            gc.unfreeze()

    @property
    def done(self) -> bool:
        return all(r.done for r in self.robots)

    def step(self, timeout: float = 0.05) -> StepReport:
        """One loop iteration (module docstring); waits up to ``timeout`` [s] for input.

        The wait ends as soon as a callback enqueues something (a blocking queue get, not a
        polling sleep).
        """
        report = StepReport()
        items = drain(self.inbox, timeout)
        # arrivals up to the drain are in ``items``; one queued in the microseconds between the
        # drain's last get and this clock read may see its query closed as of now
        taken = self.clock()
        answers: list[tuple[RobotNode, StoredEvent, Pair]] = []
        gossips: list[tuple[RobotNode, StoredEvent]] = []
        for what, node, key, payload, arrived in items:
            if what == "answer":
                before = node.n_rejected
                answers.extend(
                    (node, *checked) for checked in node.check_answer(key, payload, arrived)
                )
                report.rejected += node.n_rejected - before
            elif what == "gossip":
                report.rejected += self._check_gossip(key, payload, arrived, gossips)
            else:
                self._on_alive(key, payload, arrived)
        events = [ev for _, ev, _ in answers] + [ev for _, ev in gossips]
        committed = self.store.commit(events)
        # the common case: every event stored (no duplicate), no lookup needed
        stored = None if len(committed) == len(events) else {_ident(ev) for ev in committed}
        # after the commit: count, learn, gossip
        active = self._active
        for node, ev, pair in answers:
            active[node.robot_id] = node  # a query closed: the robot may ask again
            if stored is not None and _ident(ev) not in stored:
                node.reject(ev.teacher, f"duplicate answer {ev.query_id!r} (already stored)")
                continue
            report.answers += 1
            report.accepted.append(ev)
            msg = node.apply_answer(ev, pair, gossip=self.gossip)
            if msg is not None:
                self.bus.publish(keys.gossip(self.swarm_id, node.robot_id), encode(msg))
        for node, ev in gossips:
            if stored is None or _ident(ev) in stored:
                node.apply_gossip(ev)
                report.gossip += 1
        if report.answers:
            report.counted_at = self.clock()
        # bookkeeping before asking: done now, it does not hold the GIL while the next answers
        # arrive (their callbacks wait for it), so it stays out of the next queries' round trips
        report.metrics = self._flush_metrics()
        self._refresh_status()
        self._ask(report, taken)
        return report

    def _check_gossip(
        self, key: str, payload: bytes, arrived: float, out: list[tuple[RobotNode, StoredEvent]]
    ) -> int:
        sender = UNKNOWN
        try:
            parsed = keys.parse(key)
            sender = parsed.fields.get("robot", UNKNOWN)
            if parsed.kind != "gossip" or parsed.fields["swarm"] != self.swarm_id:
                raise ProtocolError(f"key {key!r} is not a gossip key of swarm {self.swarm_id!r}")
            msg = decode(payload, Gossip)
        except ProtocolError as err:
            self.gossip_rejected += 1
            for node in self.robots:
                if node.robot_id != sender:
                    node.reject(sender, str(err))
            return 1
        tag = msg.query_id or "h" + hashlib.sha1(payload).hexdigest()[:20]
        for node in self.robots:
            ev = node.check_gossip(sender, msg, tag, arrived)
            if ev is not None:
                out.append((node, ev))
        return 0

    def _on_alive(self, key: str, alive: bool, arrived: float | None = None) -> None:
        """A teacher's token came or went (``arrived``: when the callback saw it, clock time [s];
        default now): its grace (`TOKEN_GRACE_S`) counts from then."""
        try:
            parsed = keys.parse(key)
        except ProtocolError:
            return
        if parsed.kind != "alive_teacher" or parsed.fields["swarm"] != self.swarm_id:
            return
        teacher = parsed.fields["teacher"]
        at = self.clock() if arrived is None else arrived
        if alive:
            self.live.add(teacher)  # its grace, if any, still closes the queries sent before
            if teacher in self.gone_at:
                self._back_at[teacher] = at
        elif teacher in self.live:
            self.live.discard(teacher)
            self.gone_at[teacher] = at
            self._back_at.pop(teacher, None)
        self.live_order = sorted(self.live)
        self._rescan = True

    def _ask(self, report: StepReport, taken: float | None = None) -> None:
        """Expire, reassign and ask (module docstring, steps 4-5).

        Every robot is visited when a teacher's token changed or `SCAN_PERIOD_S` passed since
        the last full visit (so a deadline is noticed at most that late); in between, only the
        robots that closed a query this step (the others have nothing new to ask).

        Args:
            report: this step's report (``reassigned`` and ``sent`` are added to).
            taken: clock time [s] up to which arrivals were taken in this step (None: now).
                Queries close by their deadline and grace at this time, not at the time the
                loop gets here: an answer that arrived on time while the loop was busy (a
                learner's update, the commit) is accepted at the next step.
        """
        now = self.clock()
        closing = now if taken is None else min(taken, now)
        live = self.live_order
        holding, sent_before = self._holding(closing)
        if self._rescan or now - self._last_scan >= SCAN_PERIOD_S:
            self._rescan, self._last_scan = False, now
            nodes = self.robots
        else:
            nodes = list(self._active.values())
        self._active = {}
        for node in nodes:
            before = node.n_reassigned
            node.waiting.extend(node.expire(closing, holding, sent_before))
            report.reassigned += node.n_reassigned - before
            if node.done:
                node.waiting.clear()
                continue
            if not live:
                continue
            if self.batch_queries:
                pairs = list(node.waiting)
                pairs.extend(node.new_pairs())  # counts the waiting pairs as outstanding
                node.waiting.clear()
                if pairs:
                    for key, payload in node.send_batched(pairs, self.clock(), live):
                        self._publish(key, payload)
                    report.sent += len(pairs)
                    for pair in pairs:  # encoded now, while the queries travel, not on arrival
                        pair.demo_bytes()
            else:
                while node.waiting:
                    pair = node.waiting.popleft()
                    self._publish(*node.send(pair, now, live))
                    pair.demo_bytes()
                    report.sent += 1
                for pair in node.new_pairs():
                    self._publish(*node.send(pair, self.clock(), live))
                    pair.demo_bytes()
                    report.sent += 1
            calibration = node.send_calibration(self.clock(), live)
            if calibration is not None:
                self._publish(*calibration)
                report.sent += 1

    def _holding(self, now: float) -> tuple[set[str], dict[str, float] | None]:
        """``(holding, sent_before)`` for `RobotNode.expire`: the teachers whose open queries
        stay open (the live ones and those whose token went less than ``token_grace_s`` ago,
        `TOKEN_GRACE_S`), and, for a teacher whose grace ended while its token is back, the time
        its token came back (its queries sent before then close: they went to the process that
        left, or were sent before the robot saw it leave). A teacher leaves ``gone_at`` here
        once its grace is over."""
        if not self.gone_at:
            return self.live, None
        over = [t for t, at in self.gone_at.items() if now - at >= self.token_grace_s]
        sent_before = {t: self._back_at[t] for t in over if t in self.live} or None
        for t in over:
            del self.gone_at[t]
            self._back_at.pop(t, None)
            self._rescan = True  # visit every robot now: the teacher's queries close
        return (self.live | self.gone_at.keys() if self.gone_at else self.live), sent_before

    def _publish(self, key: str, payload: bytes) -> None:
        self.bus.publish(key, payload)

    def _flush_metrics(self) -> list[dict]:
        """Store the metrics rows of this step's answers (only robots that closed a query
        counted an answer, so only they have rows)."""
        rows = []
        deployments = []
        decisions = []
        for node in self._active.values():
            if node.metrics_rows:
                rows.extend(node.metrics_rows)
                node.metrics_rows = []
            if node.deploy_rows:
                deployments.extend(node.deploy_rows)
                node.deploy_rows = []
            if node.decision_rows:
                decisions.extend(node.decision_rows)
                node.decision_rows = []
        if deployments or decisions:  # first: a stored metrics row never reports an unstored switch
            self.store.add_deploy_log(deployments, decisions)
        self.store.add_metrics(rows)
        return [row for _, _, row in rows]

    def _refresh_status(self, force: bool = False) -> None:
        now = self.clock()
        if not force and now - self._last_status < self.status_period_s:
            return
        self._last_status = now
        for node in self.robots:
            node.status_bytes = node.status_payload(now)

    def run(self, until: Callable[[], bool] | None = None, timeout_s: float | None = None) -> bool:
        """Step until every robot is done, ``until()`` is true, or ``timeout_s`` [s] passed.

        Returns:
            True when the robots are done.
        """
        end = math.inf if timeout_s is None else time.monotonic() + timeout_s
        while not self.done and time.monotonic() < end and not (until is not None and until()):
            self.step(0.05)
        self._refresh_status(force=True)
        return self.done
