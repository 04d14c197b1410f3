"""Reading robots' status over the bus: what ``swarm status`` prints.

Every robot serves a ``status/<robot>`` queryable (`docs/protocol.md` 5.5) that replies with a
`protocol.messages.Status`: its iteration, archive size, accepted answers and rejected messages
per teacher, competence estimates, and its own (and, in simulation, the hidden) utility.
`read_status` gets them all (or one robot's) and checks each reply as section 7 asks: the key is
a status key of this swarm, the payload a valid ``status``, and ``Status.robot`` the key's robot.
A reply that fails is kept in ``refused`` with the reason, never raised, so one broken robot does
not hide the others.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import msgspec

from protocol import keys
from protocol.bus import Bus
from protocol.codec import decode
from protocol.errors import ProtocolError
from protocol.messages import Status, check_identifier

__all__ = ["MAX_REFUSED_SHOWN", "StatusReport", "read_status", "status_lines", "status_record"]

MAX_REFUSED_SHOWN = 20
"""Refused replies `status_lines` lists one by one (the rest are counted)."""


@dataclass
class StatusReport:
    """The replies to one status get.

    Attributes:
        expr: the key expression asked.
        statuses: the valid replies, sorted by robot id (one per robot: a robot that replied
            twice keeps its latest report).
        refused: ``(reply key, reason)`` of every reply refused.
    """

    expr: str
    statuses: list[Status] = field(default_factory=list)
    refused: list[tuple[str, str]] = field(default_factory=list)


def read_status(
    bus: Bus, swarm_id: str, robot: str | None = None, timeout_s: float = 1.0
) -> StatusReport:
    """Get the status of every robot of ``swarm_id`` (or of ``robot``), checked.

    Args:
        bus: an open bus.
        swarm_id: the swarm's id.
        robot: one robot's id, or None for all.
        timeout_s: how long to wait for replies [s].

    Returns:
        The report (valid statuses and refused replies).

    Raises:
        ValueError: ``swarm_id`` or ``robot`` is not an identifier.
    """
    check_identifier("swarm id", swarm_id)
    if robot is not None:
        check_identifier("robot", robot)
    expr = keys.all_status(swarm_id) if robot is None else keys.status(swarm_id, robot)
    report = StatusReport(expr)
    latest: dict[str, Status] = {}
    for key, payload in bus.query(expr, timeout_s=timeout_s):
        try:
            parsed = keys.parse(key)
            if parsed.kind != "status" or parsed.fields["swarm"] != swarm_id:
                raise ProtocolError(f"not a status key of swarm {swarm_id!r}")
            msg = decode(payload, Status)
            if msg.robot != parsed.fields["robot"]:
                raise ProtocolError(
                    f"Status.robot {msg.robot!r} disagrees with the key's {parsed.fields['robot']!r}"
                )
        except ProtocolError as err:
            report.refused.append((key, str(err)))
            continue
        old = latest.get(msg.robot)
        if old is None or msg.reported_at >= old.reported_at:
            latest[msg.robot] = msg
    report.statuses = [latest[r] for r in sorted(latest)]
    return report


def status_record(s: Status) -> dict[str, Any]:
    """A status as a plain dict (JSON-ready: NaN and infinity cannot occur, the codec refuses
    them), with ``answers_total`` and ``rejections_total`` added."""
    out = msgspec.structs.asdict(s)
    out.pop("v", None)
    out["answers_total"] = sum(s.answers.values())
    out["rejections_total"] = sum(s.rejections.values())
    return out


def _num(x: float | None, fmt: str = ".3g") -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, fmt)


def status_lines(report: StatusReport) -> list[str]:
    """Readable lines: one per robot (iteration, archive size, answers and rejections per
    teacher, competence estimates, utilities, a safe deployment's switches), then one per
    refused reply (its key quoted, so a key with a newline cannot pass for a robot's line; at
    most `MAX_REFUSED_SHOWN`)."""
    lines = []
    for s in report.statuses:
        answers = ", ".join(f"{t} {n}" for t, n in sorted(s.answers.items())) or "none"
        rejected = ", ".join(f"{t} {n}" for t, n in sorted(s.rejections.items())) or "none"
        competence = ", ".join(f"{t} {c:.2f}" for t, c in sorted(s.competence.items())) or "-"
        known = s.extra.get("utility_known", 1.0) != 0.0
        deployed = ""
        if "deploy_switches" in s.extra:  # a robot with a safe deployment
            deployed = (
                f", deployed: {_num(s.extra['deploy_switches'], 'g')} switches in "
                f"{_num(s.extra.get('deploy_decisions'), 'g')} decisions, hidden utility "
                f"{_num(s.extra.get('deployed_true_utility'))}"
            )
        lines.append(
            f"{s.robot}: iteration {s.iteration}, archive {s.archive_size}, "
            f"answers {sum(s.answers.values())} ({answers}), rejected {rejected}, "
            f"competence {competence}, estimated utility {_num(s.utility) if known else '-'}, "
            f"hidden utility {_num(s.true_utility)}{deployed}"
        )
    shown = report.refused[:MAX_REFUSED_SHOWN]
    lines += [f"refused a reply on {key!r}: {why}" for key, why in shown]
    if len(report.refused) > len(shown):
        lines.append(f"... and {len(report.refused) - len(shown)} more refused replies")
    return lines
