"""Zenoh session configuration: endpoints, scouting, user/password auth, access control.

`session_config` returns the JSON-able dict of a Zenoh JSON5 config; `zenoh_config` turns the same
arguments into a ``zenoh.Config`` (zenoh is imported there, lazily, so this module stays light).
`acl_rules` generates the ``access_control`` section a router enforces: each teacher may put
only its own answers, each robot only its own queries, gossip, token and status.

Typical use (what `swarm router` and the nodes do)::

    router = zenoh_config(mode="router", listen=["tcp/0.0.0.0:7447"], users_file="users.txt",
                          acl=acl_rules("s1", teachers=["alice"], robots=["r1", "r2"]))
    alice = zenoh_config(connect=["tcp/hub:7447"], user="alice", password="...")

Multicast scouting is off unless asked for: endpoints are explicit.
"""

from __future__ import annotations

import ipaddress
import json
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from protocol import keys
from protocol.messages import IDENTIFIER_PATTERN, is_identifier

if TYPE_CHECKING:
    import zenoh

__all__ = [
    "MODES",
    "acl_rules",
    "session_config",
    "session_config_json5",
    "validate_endpoint",
    "merged_zenoh_config",
    "read_users_file",
    "write_users_file",
    "zenoh_config",
    "zenoh_config_from_file",
]

MODES: Final = ("client", "peer", "router")
_HOST_PORT_PROTOCOLS: Final = ("tcp", "udp", "tls", "quic", "ws")
_HOSTNAME: Final = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9.-]{0,251}[A-Za-z0-9])?")
_ENDPOINT_HELP: Final = "'<tcp|udp|tls|quic|ws>/<host>:<port>' (e.g. 'tcp/127.0.0.1:7447')"


def validate_endpoint(endpoint: str, *, listening: bool = False) -> str:
    """Check a Zenoh locator such as ``tcp/127.0.0.1:7447`` or ``tcp/[::1]:7447``.

    Args:
        endpoint: ``<protocol>/<host>:<port>`` with protocol tcp, udp, tls, quic or ws; host an
            IPv4 address, a bracketed IPv6 address or a host name; port 1..65535 (0 allowed
            when ``listening``: the OS picks one).
        listening: whether the endpoint is to listen on.

    Returns:
        ``endpoint`` unchanged.

    Raises:
        ValueError: naming what is wrong.
    """
    if not isinstance(endpoint, str):
        raise ValueError(f"endpoint must be a str {_ENDPOINT_HELP}, got {endpoint!r}")
    protocol, sep, address = endpoint.partition("/")
    if not sep or protocol not in _HOST_PORT_PROTOCOLS:
        raise ValueError(f"endpoint must look like {_ENDPOINT_HELP}, got {endpoint!r}")
    host, sep, port = address.rpartition(":")
    if not sep or not (port.isascii() and port.isdigit()) or not host:
        raise ValueError(f"endpoint must look like {_ENDPOINT_HELP}, got {endpoint!r}")
    low = 0 if listening else 1
    if not low <= int(port) <= 65535:
        raise ValueError(f"endpoint port must be in [{low}, 65535], got {endpoint!r}")
    if host.startswith("["):
        if not host.endswith("]") or not _is_ip(host[1:-1], 6):
            raise ValueError(f"endpoint has an invalid IPv6 address, got {endpoint!r}")
    elif not (_is_ip(host, 4) or _is_hostname(host)):
        raise ValueError(f"endpoint has an invalid host {host!r}, got {endpoint!r}")
    return endpoint


def _is_hostname(text: str) -> bool:
    # all-digit dotted names (e.g. '999.1.1.1') are malformed IPv4 addresses, not host names
    return _HOSTNAME.fullmatch(text) is not None and not text.replace(".", "").isdigit()


def _is_ip(text: str, version: int) -> bool:
    try:
        return ipaddress.ip_address(text).version == version
    except ValueError:
        return False


def _endpoints(name: str, values: Sequence[str], *, listening: bool) -> list[str]:
    if isinstance(values, str):
        raise ValueError(f"{name} must be a list of endpoints, got the str {values!r}")
    return [validate_endpoint(e, listening=listening) for e in values]


def session_config(
    mode: str = "client",
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    multicast_scouting: bool = False,
    user: str | None = None,
    password: str | None = None,
    users_file: str | os.PathLike[str] | None = None,
    acl: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Build a Zenoh session config as a JSON-able dict.

    Args:
        mode: ``client`` (robots, teachers), ``router`` (the hub) or ``peer``.
        connect: endpoints to connect to; a client needs at least one.
        listen: endpoints to listen on; a router needs at least one; a client cannot listen.
        multicast_scouting: enable multicast discovery (off: only explicit endpoints).
        user: user name this session authenticates with (needs ``password``).
        password: its password.
        users_file: router/peer side: file of ``user:password`` lines that incoming sessions
            must match (`write_users_file` writes one).
        acl: router/peer side: an ``access_control`` section, e.g. from `acl_rules`.

    Returns:
        the config dict (``json.dumps`` of it is valid Zenoh JSON5).

    Raises:
        ValueError: an unknown mode, a bad endpoint, or an inconsistent combination.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    connect_list = _endpoints("connect", connect, listening=False)
    listen_list = _endpoints("listen", listen, listening=True)
    if mode == "client" and not connect_list:
        raise ValueError("a client needs at least one connect endpoint, got none")
    if mode == "client" and listen_list:
        raise ValueError(f"a client cannot listen, got listen={listen_list}")
    if mode == "router" and not listen_list:
        raise ValueError("a router needs at least one listen endpoint, got none")
    if (user is None) != (password is None):
        raise ValueError("user and password go together, got only one of them")
    if user is not None and not (isinstance(user, str) and user and ":" not in user):
        raise ValueError(f"user must be a non-empty str without ':', got {user!r}")
    if password is not None and not (isinstance(password, str) and password):
        raise ValueError("password must be a non-empty str")
    if mode == "client" and (users_file is not None or acl is not None):
        raise ValueError("users_file and acl are enforced by a router or peer, not a client")
    if not isinstance(multicast_scouting, bool):
        raise ValueError(f"multicast_scouting must be a bool, got {multicast_scouting!r}")

    config: dict[str, Any] = {
        "mode": mode,
        "scouting": {"multicast": {"enabled": multicast_scouting}},
    }
    if not multicast_scouting:
        # without multicast there is nothing to wait for: a router would otherwise spend its
        # default 500 ms scouting delay inside zenoh.open
        config["scouting"]["delay"] = 0
    if connect_list:
        config["connect"] = {"endpoints": connect_list}
    if listen_list:
        config["listen"] = {"endpoints": listen_list}
    usrpwd: dict[str, str] = {}
    if user is not None and password is not None:  # both or neither (checked above)
        usrpwd["user"] = user
        usrpwd["password"] = password
    if users_file is not None:
        path = Path(users_file)
        if not path.is_file():
            raise ValueError(f"users_file must be an existing file, got {str(path)!r}")
        usrpwd["dictionary_file"] = str(path.resolve())
    if usrpwd:
        config["transport"] = {"auth": {"usrpwd": usrpwd}}
    if acl is not None:
        if not isinstance(acl, Mapping) or "enabled" not in acl:
            raise ValueError(f"acl must be an access_control mapping (see acl_rules), got {acl!r}")
        config["access_control"] = dict(acl)
    return config


def session_config_json5(**kwargs: Any) -> str:
    """`session_config` serialized (JSON is valid JSON5): for a file or ``Config.from_json5``."""
    return json.dumps(session_config(**kwargs), indent=2)


def zenoh_config(**kwargs: Any) -> zenoh.Config:
    """A ``zenoh.Config`` from the arguments of `session_config` (imports zenoh)."""
    import zenoh

    return zenoh.Config.from_json5(json.dumps(session_config(**kwargs)))


def zenoh_config_from_file(path: str | os.PathLike[str]) -> zenoh.Config:
    """Load a user-supplied Zenoh config file (JSON5 or YAML, as Zenoh reads them).

    Raises:
        ValueError: the file does not exist or Zenoh cannot parse it.
    """
    import zenoh

    file = Path(path)
    if not file.is_file():
        raise ValueError(f"zenoh config file must exist, got {str(file)!r}")
    try:
        return zenoh.Config.from_file(str(file))
    except zenoh.ZError as err:
        raise ValueError(f"zenoh cannot read config file {str(file)!r}: {err}") from None


def multicast_scouting_on(config: zenoh.Config) -> bool:
    """Whether a session of ``config`` scouts by multicast, and may then find and join peers and
    routers on the local network: Zenoh does unless the config says
    ``scouting/multicast/enabled: false``, except a client that names the endpoints it connects
    to (it scouts only when it has none). The mode defaults to ``peer``, as in Zenoh."""
    if json.loads(config.get_json("scouting/multicast/enabled")) is False:
        return False
    mode = json.loads(config.get_json("mode")) or "peer"
    return not (mode == "client" and json.loads(config.get_json("connect/endpoints")))


def scouting_warning(path: str | os.PathLike[str]) -> str | None:
    """The warning a command gives before opening a session from the Zenoh config file ``path``
    alone, or None when that session does not scout by multicast (`multicast_scouting_on`)."""
    if not multicast_scouting_on(zenoh_config_from_file(path)):
        return None
    return (
        f"warning: {path} leaves multicast scouting on (Zenoh's default): this session may find "
        "and join peers and routers on the local network; set scouting/multicast/enabled to "
        "false to stay on the endpoints it names"
    )


def _leaves(tree: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """``{"a": {"b": 1}}`` -> ``[("a/b", 1)]``; ``access_control`` stays one leaf."""
    out: list[tuple[str, Any]] = []
    for key, value in tree.items():
        path = f"{prefix}{key}"
        if isinstance(value, Mapping) and value and path != "access_control":
            out.extend(_leaves(value, path + "/"))
        else:
            out.append((path, value))
    return out


def merged_zenoh_config(path: str | os.PathLike[str], settings: Mapping[str, Any]) -> zenoh.Config:
    """A user's Zenoh config file with `session_config` settings written over it, leaf by leaf.

    For what the flags cannot say (TLS certificates, timeouts, ...): the file's other keys stay,
    e.g. ``transport/link/tls`` survives ``transport/auth/usrpwd`` from ``--users``. The
    ``access_control`` section is replaced whole, since its rules are one list.

    Raises:
        ValueError: the file does not exist, Zenoh cannot parse it, or refuses a setting.
    """
    import zenoh

    config = zenoh_config_from_file(path)
    for key, value in _leaves(settings):
        try:
            config.insert_json5(key, json.dumps(value))
        except zenoh.ZError as err:
            raise ValueError(
                f"zenoh refuses {key} = {value!r} over config file {str(path)!r}: {err}"
            ) from None
    return config


def read_users_file(path: str | os.PathLike[str]) -> list[str]:
    """The user names of a ``user:password`` dictionary file, in file order.

    Raises:
        ValueError: the file is missing, or a line is not ``user:password`` with a valid user.
    """
    file = Path(path)
    if not file.is_file():
        raise ValueError(f"users file must be an existing file, got {str(file)!r}")
    users = []
    for n, line in enumerate(file.read_text(encoding="ascii", errors="replace").splitlines(), 1):
        if not line.strip():
            continue
        user, sep, password = line.partition(":")
        if not sep or not password or not is_identifier(user):
            raise ValueError(
                f"{file}:{n}: expected user:password with user matching {IDENTIFIER_PATTERN}, "
                f"got {line[:40]!r}"
            )
        users.append(user)
    return users


def write_users_file(path: str | os.PathLike[str], credentials: Mapping[str, str]) -> Path:
    """Write the router's ``user:password`` dictionary file (mode 0600).

    Args:
        path: where to write.
        credentials: password per user; users match ``[A-Za-z0-9_-]{1,64}`` (robot and teacher
            ids), passwords are non-empty printable ASCII without spaces or ``:``.

    Returns:
        the path written.
    """
    lines = []
    for user, password in credentials.items():
        if not is_identifier(user):
            raise ValueError(f"user must match {IDENTIFIER_PATTERN}, got {user!r}")
        if not (
            isinstance(password, str)
            and password
            and password.isascii()
            and password.isprintable()
            and " " not in password
            and ":" not in password
        ):
            raise ValueError(
                f"password of {user!r} must be non-empty printable ASCII without ' ' or ':'"
            )
        lines.append(f"{user}:{password}\n")
    file = Path(path)
    fd = os.open(file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as handle:
        # os.open's mode applies to a new file only: an existing one keeps its own (e.g. 0644)
        os.fchmod(handle.fileno(), 0o600)
        handle.writelines(lines)
    return file


def acl_rules(
    swarm_id: str,
    teachers: Sequence[str],
    robots: Sequence[str],
    *,
    observers: Sequence[str] = (),
) -> dict[str, Any]:
    """The router's ``access_control`` section for one swarm (default: deny).

    Each id is also the user name the node authenticates with. Ingress rules say what a session
    may send to the router, egress rules what the router may forward to it:

    - teacher ``t``: put ``answer/*/t``; subscribe ``query/t/*`` (and receive those puts);
      declare its token ``alive/teacher/t``; watch and list the robots' tokens.
    - robot ``r``: put ``query/*/r`` and ``gossip/r``; subscribe ``answer/r/*`` and
      ``gossip/*`` (and receive those puts); declare its token ``alive/robot/r``; watch and list
      every token; serve the queryable ``status/r`` and query ``status/*``.
    - observer ``o`` (dashboards, the CLI's monitor): subscribe to, query and watch everything of
      the swarm (``swarm/<id>/**``), send nothing.

    Nodes must declare on exactly these expressions (the `protocol.keys` builders): Zenoh's ACL
    matches a declaration only against a rule expression that includes it.

    Args:
        swarm_id: the swarm's id.
        teachers: teacher ids.
        robots: robot ids.
        observers: read-only user names.

    Returns:
        the mapping for `session_config(acl=...)`.

    Raises:
        ValueError: an invalid id, or one id in two roles or twice.
    """
    keys.swarm_root(swarm_id)  # validates swarm_id
    seen: dict[str, str] = {}
    for role, ids in (("teacher", teachers), ("robot", robots), ("observer", observers)):
        if isinstance(ids, str):
            raise ValueError(f"{role}s must be a list of ids, got the str {ids!r}")
        for node in ids:
            if not is_identifier(node):
                raise ValueError(f"{role} id must match {IDENTIFIER_PATTERN}, got {node!r}")
            if node in seen:
                raise ValueError(f"id {node!r} is given twice (as {seen[node]} and as {role})")
            seen[node] = role

    s = swarm_id
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []

    def grant(node: str, flow: str, messages: list[str], key_exprs: list[str]) -> str:
        rule_id = f"{node}-{flow}-{len(rules)}"
        rules.append(
            {
                "id": rule_id,
                "permission": "allow",
                "flows": [flow],
                "messages": messages,
                "key_exprs": key_exprs,
            }
        )
        return rule_id

    def policy(node: str, rule_ids: list[str]) -> None:
        subjects.append({"id": f"user-{node}", "usernames": [node]})
        policies.append({"id": f"policy-{node}", "rules": rule_ids, "subjects": [f"user-{node}"]})

    for t in teachers:
        policy(
            t,
            [
                grant(t, "ingress", ["put"], [keys.answers_from(s, t)]),
                grant(t, "ingress", ["declare_subscriber"], [keys.queries_for(s, t)]),
                grant(t, "egress", ["put"], [keys.queries_for(s, t)]),
                grant(t, "ingress", ["liveliness_token"], [keys.alive_teacher(s, t)]),
                grant(
                    t,
                    "ingress",
                    ["declare_liveliness_subscriber", "liveliness_query"],
                    [keys.all_alive_robots(s)],
                ),
                grant(t, "egress", ["liveliness_token"], [keys.all_alive_robots(s)]),
            ],
        )
    for r in robots:
        policy(
            r,
            [
                grant(r, "ingress", ["put"], [keys.queries_from(s, r), keys.gossip(s, r)]),
                grant(
                    r,
                    "ingress",
                    ["declare_subscriber"],
                    [keys.answers_for(s, r), keys.all_gossip(s)],
                ),
                grant(r, "egress", ["put"], [keys.answers_for(s, r), keys.all_gossip(s)]),
                grant(r, "ingress", ["liveliness_token"], [keys.alive_robot(s, r)]),
                grant(
                    r,
                    "ingress",
                    ["declare_liveliness_subscriber", "liveliness_query"],
                    [keys.all_alive_robots(s), keys.all_alive_teachers(s), keys.all_alive(s)],
                ),
                grant(r, "egress", ["liveliness_token"], [keys.all_alive(s)]),
                grant(r, "ingress", ["declare_queryable", "reply"], [keys.status(s, r)]),
                # a query is matched by its own key expression, e.g. status/* for a sweep
                grant(r, "egress", ["query"], [keys.status(s, r), keys.all_status(s)]),
                grant(r, "ingress", ["query"], [keys.all_status(s)]),
                grant(r, "egress", ["reply"], [keys.all_status(s)]),
            ],
        )
    everything = [keys.swarm_root(s)]
    read_messages = [
        "declare_subscriber",
        "query",
        "declare_liveliness_subscriber",
        "liveliness_query",
    ]
    for o in observers:
        policy(
            o,
            [
                grant(o, "ingress", read_messages, everything),
                grant(o, "egress", ["put", "reply", "liveliness_token"], everything),
            ],
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
