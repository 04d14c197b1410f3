"""Every key expression of protocol v1, built and parsed in one place.

Key space (all under ``swarm/<swarm_id>/``; ids match ``[A-Za-z0-9_-]{1,64}``):

=================================  ==============================  =====================
key                                builder                         parse kind
=================================  ==============================  =====================
``alive/robot/<robot>``            `alive_robot`                   ``alive_robot``
``alive/teacher/<teacher>``        `alive_teacher`                 ``alive_teacher``
``query/<teacher>/<robot>``        `query`                         ``query``
``answer/<robot>/<teacher>``       `answer`                        ``answer``
``gossip/<robot>``                 `gossip`                        ``gossip``
``status/<robot>``                 `status`                        ``status``
=================================  ==============================  =====================

Subscriptions use the wildcard forms (`queries_for`, `answers_for`, ...); they are exactly the
expressions the generated access-control rules (`protocol.config.acl_rules`) allow, so a node
that subscribes through these functions is never refused by a router running those rules.
"""

from __future__ import annotations

from typing import Final, NamedTuple

from protocol.errors import InvalidKey
from protocol.messages import IDENTIFIER_PATTERN, is_identifier

__all__ = [
    "KINDS",
    "ROOT",
    "ParsedKey",
    "alive_robot",
    "alive_teacher",
    "all_alive",
    "all_alive_robots",
    "all_alive_teachers",
    "all_gossip",
    "all_status",
    "answer",
    "answers_for",
    "answers_from",
    "gossip",
    "parse",
    "queries_for",
    "queries_from",
    "query",
    "status",
    "swarm_root",
]

ROOT: Final = "swarm"
"""First chunk of every protocol key."""

KINDS: Final = ("alive_robot", "alive_teacher", "query", "answer", "gossip", "status")
"""The ``kind`` values `parse` returns."""


class ParsedKey(NamedTuple):
    """A parsed concrete key: its kind and its named chunks (always including ``swarm``)."""

    kind: str
    fields: dict[str, str]


def _chunk(name: str, value: object) -> str:
    if not is_identifier(value):
        raise InvalidKey(f"{name} must be a key chunk matching {IDENTIFIER_PATTERN}, got {value!r}")
    return value


def _key(swarm: str, *chunks: str) -> str:
    return "/".join((ROOT, _chunk("swarm", swarm), *chunks))


def swarm_root(swarm: str) -> str:
    """``swarm/<swarm>/**``: everything of one swarm (observers, the router's ACL scope)."""
    return _key(swarm, "**")


def alive_robot(swarm: str, robot: str) -> str:
    """``swarm/<swarm>/alive/robot/<robot>``: a robot's liveliness token."""
    return _key(swarm, "alive", "robot", _chunk("robot", robot))


def alive_teacher(swarm: str, teacher: str) -> str:
    """``swarm/<swarm>/alive/teacher/<teacher>``: a teacher's liveliness token."""
    return _key(swarm, "alive", "teacher", _chunk("teacher", teacher))


def query(swarm: str, teacher: str, robot: str) -> str:
    """``swarm/<swarm>/query/<teacher>/<robot>``: where ``robot`` puts a Query for ``teacher``."""
    return _key(swarm, "query", _chunk("teacher", teacher), _chunk("robot", robot))


def answer(swarm: str, robot: str, teacher: str) -> str:
    """``swarm/<swarm>/answer/<robot>/<teacher>``: where ``teacher`` puts its Answer."""
    return _key(swarm, "answer", _chunk("robot", robot), _chunk("teacher", teacher))


def gossip(swarm: str, robot: str) -> str:
    """``swarm/<swarm>/gossip/<robot>``: where ``robot`` puts its Gossip."""
    return _key(swarm, "gossip", _chunk("robot", robot))


def status(swarm: str, robot: str) -> str:
    """``swarm/<swarm>/status/<robot>``: the key of ``robot``'s Status queryable."""
    return _key(swarm, "status", _chunk("robot", robot))


def queries_for(swarm: str, teacher: str) -> str:
    """``swarm/<swarm>/query/<teacher>/*``: a teacher subscribes to the queries addressed to it."""
    return _key(swarm, "query", _chunk("teacher", teacher), "*")


def queries_from(swarm: str, robot: str) -> str:
    """``swarm/<swarm>/query/*/<robot>``: every query a robot may put."""
    return _key(swarm, "query", "*", _chunk("robot", robot))


def answers_for(swarm: str, robot: str) -> str:
    """``swarm/<swarm>/answer/<robot>/*``: a robot subscribes to the answers addressed to it."""
    return _key(swarm, "answer", _chunk("robot", robot), "*")


def answers_from(swarm: str, teacher: str) -> str:
    """``swarm/<swarm>/answer/*/<teacher>``: every answer a teacher may put."""
    return _key(swarm, "answer", "*", _chunk("teacher", teacher))


def all_alive_robots(swarm: str) -> str:
    """``swarm/<swarm>/alive/robot/*``: liveliness of every robot."""
    return _key(swarm, "alive", "robot", "*")


def all_alive_teachers(swarm: str) -> str:
    """``swarm/<swarm>/alive/teacher/*``: liveliness of every teacher."""
    return _key(swarm, "alive", "teacher", "*")


def all_alive(swarm: str) -> str:
    """``swarm/<swarm>/alive/*/*``: liveliness of every robot and teacher."""
    return _key(swarm, "alive", "*", "*")


def all_gossip(swarm: str) -> str:
    """``swarm/<swarm>/gossip/*``: every robot's gossip."""
    return _key(swarm, "gossip", "*")


def all_status(swarm: str) -> str:
    """``swarm/<swarm>/status/*``: a get on it collects every robot's Status."""
    return _key(swarm, "status", "*")


# chunk layout after ``swarm/<swarm>/``: (literal prefix chunks, names of the id chunks)
_LAYOUTS: Final = {
    ("alive", "robot"): ("alive_robot", ("robot",)),
    ("alive", "teacher"): ("alive_teacher", ("teacher",)),
    ("query",): ("query", ("teacher", "robot")),
    ("answer",): ("answer", ("robot", "teacher")),
    ("gossip",): ("gossip", ("robot",)),
    ("status",): ("status", ("robot",)),
}


def parse(key: str) -> ParsedKey:
    """Parse a concrete incoming key (e.g. ``str(sample.key_expr)``).

    Args:
        key: a key such as ``swarm/s1/answer/r1/alice``.

    Returns:
        ``ParsedKey(kind, fields)``, e.g. ``("answer", {"swarm": "s1", "robot": "r1",
        "teacher": "alice"})``.

    Raises:
        InvalidKey: not a str, not under ``swarm/``, an unknown layout, a wildcard or a chunk
            outside the id charset.
    """
    if not isinstance(key, str):
        raise InvalidKey(f"key must be a str, got {type(key).__name__}")
    chunks = key.split("/")
    if len(chunks) < 3 or chunks[0] != ROOT:
        raise InvalidKey(f"expected a key 'swarm/<swarm_id>/...', got {key!r}")
    swarm, rest = chunks[1], chunks[2:]
    for prefix, (kind, names) in _LAYOUTS.items():
        if tuple(rest[: len(prefix)]) == prefix and len(rest) == len(prefix) + len(names):
            fields = {"swarm": _parse_chunk(key, "swarm", swarm)}
            for name, value in zip(names, rest[len(prefix) :], strict=True):
                fields[name] = _parse_chunk(key, name, value)
            return ParsedKey(kind, fields)
    raise InvalidKey(
        f"expected one of swarm/<id>/{{alive/robot/<id>, alive/teacher/<id>, query/<teacher>/"
        f"<robot>, answer/<robot>/<teacher>, gossip/<robot>, status/<robot>}}, got {key!r}"
    )


def _parse_chunk(key: str, name: str, value: str) -> str:
    if not is_identifier(value):
        raise InvalidKey(f"in key {key!r}: {name} must match {IDENTIFIER_PATTERN}, got {value!r}")
    return value
