"""Tests of protocol.zenoh_bus and protocol.config on real Zenoh sessions over loopback: a router
(mode router, tcp/127.0.0.1, multicast scouting off) and client sessions. Every session is closed
by a fixture; waits are on events with timeouts."""

from __future__ import annotations

import json
import re
import socket
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from protocol import keys
from protocol.bus import Bus
from protocol.config import (
    acl_rules,
    session_config,
    session_config_json5,
    validate_endpoint,
    write_users_file,
    zenoh_config,
    zenoh_config_from_file,
)
from protocol.errors import BusClosed
from protocol.zenoh_bus import ZenohBus

SWARM = "s1"
PROBE = b"probe"
CREDENTIALS = {"alice": "a-pw", "bob": "b-pw", "r1": "r1-pw", "r2": "r2-pw", "obs": "o-pw"}


def free_endpoint() -> str:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


class Inbox:
    """Thread-safe record of callback calls, with waiting."""

    def __init__(self) -> None:
        self.items: list[tuple[str, Any]] = []
        self._cond = threading.Condition()

    def __call__(self, key: str, value: Any) -> None:
        with self._cond:
            self.items.append((key, value))
            self._cond.notify_all()

    def wait_for(self, predicate: Callable[[list[tuple[str, Any]]], bool], timeout: float) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: predicate(self.items), timeout)

    def values(self) -> list[Any]:
        with self._cond:
            return [v for _, v in self.items if v != PROBE]


def await_route(publisher: Bus, key: str, inbox: Inbox, timeout: float = 5.0) -> None:
    """Put probes on ``key`` until one reaches ``inbox``: the subscription is then routed."""
    deadline = threading.Event()
    timer = threading.Timer(timeout, deadline.set)
    timer.start()
    try:
        while not deadline.is_set():
            publisher.publish(key, PROBE)
            if inbox.wait_for(lambda items: any(v == PROBE for _, v in items), 0.02):
                return
        pytest.fail(f"no route to a subscriber of {key!r} within {timeout} s")
    finally:
        timer.cancel()


class Net:
    """Opens sessions and closes them all (clients first) at teardown."""

    def __init__(self) -> None:
        self.buses: list[ZenohBus] = []

    def open(self, **config: Any) -> ZenohBus:
        bus = ZenohBus(session_config(**config))
        self.buses.append(bus)
        return bus

    def close(self) -> None:
        for bus in reversed(self.buses):
            bus.close()


@pytest.fixture(scope="module")
def plain() -> Iterator[tuple[Net, str]]:
    """A router without auth; yields (net, endpoint)."""
    net = Net()
    endpoint = free_endpoint()
    net.open(mode="router", listen=[endpoint])
    yield net, endpoint
    net.close()


@pytest.fixture
def clients(plain: tuple[Net, str]) -> Iterator[Callable[[], ZenohBus]]:
    _, endpoint = plain
    net = Net()
    yield lambda: net.open(connect=[endpoint])
    net.close()


@pytest.fixture(scope="module")
def secure(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Net, str]]:
    """A router with password auth and the generated ACL (alice, bob, r1, r2, observer obs)."""
    users: Path = write_users_file(tmp_path_factory.mktemp("auth") / "users.txt", CREDENTIALS)
    net = Net()
    endpoint = free_endpoint()
    acl = acl_rules(SWARM, teachers=["alice", "bob"], robots=["r1", "r2"], observers=["obs"])
    net.open(mode="router", listen=[endpoint], users_file=users, acl=acl)
    yield net, endpoint
    net.close()


@pytest.fixture
def users(secure: tuple[Net, str]) -> Iterator[Callable[..., ZenohBus]]:
    _, endpoint = secure
    net = Net()

    def login(user: str | None, password: str | None = None) -> ZenohBus:
        if user is None:
            return net.open(connect=[endpoint])
        return net.open(connect=[endpoint], user=user, password=password or CREDENTIALS[user])

    yield login
    net.close()


@pytest.mark.timeout(30)
def test_pub_sub_delivers_every_message_in_order(clients: Callable[[], ZenohBus]) -> None:
    robot, teacher = clients(), clients()
    inbox = Inbox()
    robot.subscribe(keys.answers_for(SWARM, "r1"), inbox)
    key = keys.answer(SWARM, "r1", "alice")
    await_route(teacher, key, inbox)
    sent = [f"answer {i}".encode() for i in range(50)]
    for payload in sent:
        teacher.publish(key, payload)
    assert inbox.wait_for(lambda items: items[-1][1] == sent[-1], 5)
    assert inbox.values() == sent
    assert {k for k, _ in inbox.items} == {key}
    assert robot.callback_errors == 0


@pytest.mark.timeout(30)
def test_liveliness_follows_token_and_session(clients: Callable[[], ZenohBus]) -> None:
    watcher, teacher = clients(), clients()
    alice, bob = keys.alive_teacher(SWARM, "alice"), keys.alive_teacher(SWARM, "bob")
    token = teacher.declare_liveliness(alice)
    inbox = Inbox()
    watcher.subscribe_liveliness(keys.all_alive_teachers(SWARM), inbox, history=True)
    assert inbox.wait_for(lambda items: (alice, True) in items, 5)  # reported by history
    token.close()
    assert inbox.wait_for(lambda items: (alice, False) in items, 5)
    teacher.declare_liveliness(bob)
    assert inbox.wait_for(lambda items: (bob, True) in items, 5)
    teacher.close()  # the whole client session goes away
    assert inbox.wait_for(lambda items: (bob, False) in items, 5)
    assert inbox.items == [(alice, True), (alice, False), (bob, True), (bob, False)]


@pytest.mark.timeout(30)
def test_queryable_answers_get(clients: Callable[[], ZenohBus]) -> None:
    robot, other, asker = clients(), clients(), clients()
    robot.declare_queryable(keys.status(SWARM, "r1"), lambda key, payload: b"r1 status:" + payload)
    other.declare_queryable(keys.status(SWARM, "r2"), lambda key, payload: key.encode())
    replies: list[tuple[str, bytes]] = []
    for _ in range(100):  # until both queryables are routed
        replies = sorted(asker.query(keys.all_status(SWARM), b"?", timeout_s=2.0))
        if len(replies) == 2:
            break
    assert replies == [
        (keys.status(SWARM, "r1"), b"r1 status:?"),
        (keys.status(SWARM, "r2"), keys.all_status(SWARM).encode()),
    ]
    assert asker.query(keys.status(SWARM, "r1"), timeout_s=2.0) == [
        (keys.status(SWARM, "r1"), b"r1 status:")
    ]


@pytest.mark.timeout(30)
def test_query_returns_every_reply_on_one_key(clients: Callable[[], ZenohBus]) -> None:
    # no consolidation: zenoh's default keeps one reply per key and would drop one of these
    first, second, asker = clients(), clients(), clients()
    key = keys.status(SWARM, "r1")
    first.declare_queryable(key, lambda key, payload: b"first")
    second.declare_queryable(key, lambda key, payload: b"second")
    replies: list[tuple[str, bytes]] = []
    for _ in range(100):  # until both queryables are routed
        replies = sorted(asker.query(key, timeout_s=2.0))
        if len(replies) == 2:
            break
    assert replies == [(key, b"first"), (key, b"second")]


@pytest.mark.timeout(30)
def test_raising_callback_is_counted_and_later_messages_arrive(
    clients: Callable[[], ZenohBus],
) -> None:
    robot, teacher = clients(), clients()
    inbox = Inbox()

    def fragile(key: str, payload: bytes) -> None:
        if payload == b"boom":
            raise RuntimeError("node bug")
        inbox(key, payload)

    robot.subscribe(keys.all_gossip(SWARM), fragile)
    key = keys.gossip(SWARM, "r2")
    await_route(teacher, key, inbox)
    for payload in (b"boom", b"one", b"boom", b"two"):
        teacher.publish(key, payload)
    assert inbox.wait_for(lambda items: items[-1][1] == b"two", 5)
    assert inbox.values() == [b"one", b"two"]
    assert robot.callback_errors == 2
    assert isinstance(robot.last_callback_error, RuntimeError)


@pytest.mark.timeout(30)
def test_close_undeclares_everything_and_refuses_use(clients: Callable[[], ZenohBus]) -> None:
    bus = clients()
    handles = [
        bus.subscribe("swarm/s1/gossip/*", Inbox()),
        bus.subscribe_liveliness("swarm/s1/alive/*/*", Inbox()),
        bus.declare_liveliness("swarm/s1/alive/robot/r9"),
        bus.declare_queryable("swarm/s1/status/r9", lambda k, p: b""),
    ]
    bus.close()
    bus.close()
    assert all(h.closed for h in handles) and bus.session.is_closed()
    with pytest.raises(BusClosed):
        bus.publish("swarm/s1/gossip/r9", b"")


@pytest.mark.timeout(30)
def test_client_without_router_fails_at_open() -> None:
    with pytest.raises(ConnectionError, match="could not open a zenoh session"):
        ZenohBus(session_config(connect=[free_endpoint()]))


@pytest.mark.timeout(30)
def test_a_port_in_use_is_one_plain_line_with_a_hint() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ConnectionError) as exc:
            ZenohBus(session_config(mode="router", listen=[f"tcp/127.0.0.1:{port}"]))
    text = str(exc.value)
    assert "Address already in use" in text and f"tcp/127.0.0.1:{port}" in text
    assert "choose another port (or, if that process is a hub of this swarm, join it" in text
    assert ".rs:" not in text and "/.cargo/" not in text  # Zenoh's Rust source locations


@pytest.mark.timeout(30)
def test_auth_right_password_connects_wrong_or_missing_fails(
    users: Callable[..., ZenohBus],
) -> None:
    alice = users("alice")
    assert not alice.session.is_closed()
    with pytest.raises(ConnectionError):
        users("alice", "not-her-password")
    with pytest.raises(ConnectionError):
        users(None)
    with pytest.raises(ConnectionError):
        users("mallory", "whatever")


@pytest.mark.timeout(30)
def test_acl_lets_each_node_use_only_its_own_keys(users: Callable[..., ZenohBus]) -> None:
    robot, alice = users("r1"), users("alice")
    answers, queries, teachers = Inbox(), Inbox(), Inbox()
    robot.subscribe(keys.answers_for(SWARM, "r1"), answers)
    robot.subscribe_liveliness(keys.all_alive_teachers(SWARM), teachers)
    alice.subscribe(keys.queries_for(SWARM, "alice"), queries)

    # a teacher announces itself and receives the queries addressed to it
    alice.declare_liveliness(keys.alive_teacher(SWARM, "alice"))
    alice.declare_liveliness(keys.alive_teacher(SWARM, "bob"))  # not its token: refused
    await_route(robot, keys.query(SWARM, "alice", "r1"), queries)
    assert teachers.wait_for(lambda items: items == [(keys.alive_teacher(SWARM, "alice"), True)], 5)

    # its own answers reach the robot; an answer signed as another teacher does not. Puts from
    # one session reach one subscriber in order, so the marker arriving after the forgery
    # proves the forgery was dropped rather than late.
    own, forged = keys.answer(SWARM, "r1", "alice"), keys.answer(SWARM, "r1", "bob")
    await_route(alice, own, answers)
    alice.publish(forged, b"forged")
    alice.publish(own, b"marker")
    assert answers.wait_for(lambda items: items[-1] == (own, b"marker"), 5)
    assert answers.values() == [b"marker"]
    assert teachers.items == [(keys.alive_teacher(SWARM, "alice"), True)]


@pytest.mark.timeout(30)
def test_acl_robots_share_gossip_and_status_but_not_each_others_keys(
    users: Callable[..., ZenohBus],
) -> None:
    r1, r2 = users("r1"), users("r2")
    gossip = Inbox()
    r1.subscribe(keys.all_gossip(SWARM), gossip)
    r1.declare_queryable(keys.status(SWARM, "r1"), lambda key, payload: b"r1 is fine")
    own, forged = keys.gossip(SWARM, "r2"), keys.gossip(SWARM, "r1")
    await_route(r2, own, gossip)
    r2.publish(forged, b"forged")
    r2.publish(own, b"marker")
    assert gossip.wait_for(lambda items: items[-1] == (own, b"marker"), 5)
    assert gossip.values() == [b"marker"]
    replies: list[tuple[str, bytes]] = []
    for _ in range(100):  # until r1's queryable is routed
        replies = r2.query(keys.all_status(SWARM), timeout_s=2.0)
        if replies:
            break
    assert replies == [(keys.status(SWARM, "r1"), b"r1 is fine")]


@pytest.mark.timeout(30)
def test_acl_observer_reads_everything_and_writes_nothing(users: Callable[..., ZenohBus]) -> None:
    r1, obs = users("r1"), users("obs")
    seen, gossip = Inbox(), Inbox()
    obs.subscribe(keys.swarm_root(SWARM), seen)
    r1.subscribe(keys.all_gossip(SWARM), gossip)
    r1.declare_queryable(keys.status(SWARM, "r1"), lambda key, payload: b"ok")
    await_route(r1, keys.gossip(SWARM, "r1"), seen)  # the observer hears the robot
    replies: list[tuple[str, bytes]] = []
    for _ in range(100):  # until r1's queryable is routed
        replies = obs.query(keys.all_status(SWARM), timeout_s=2.0)
        if replies:
            break
    assert replies == [(keys.status(SWARM, "r1"), b"ok")]
    # Sequence: the observer's put, then its query, travel in order through the router to r1,
    # so once r1 has replied, a delivered put would already be queued for r1's subscriber,
    # ahead of the marker r1 then puts to itself.
    obs.publish(keys.gossip(SWARM, "r2"), b"observer put")
    assert obs.query(keys.status(SWARM, "r1"), timeout_s=2.0) == [(keys.status(SWARM, "r1"), b"ok")]
    r1.publish(keys.gossip(SWARM, "r1"), b"marker")
    assert gossip.wait_for(lambda items: items[-1][1] == b"marker", 5)
    assert b"observer put" not in gossip.values()


# -- config builder -----------------------------------------------------------------------------


def test_client_config_is_explicit() -> None:
    assert session_config(connect=["tcp/127.0.0.1:7447"], user="alice", password="pw") == {
        "mode": "client",
        "scouting": {"multicast": {"enabled": False}, "delay": 0},
        "connect": {"endpoints": ["tcp/127.0.0.1:7447"]},
        "transport": {"auth": {"usrpwd": {"user": "alice", "password": "pw"}}},
    }


def test_router_config_reaches_zenoh(tmp_path: Path) -> None:
    users = write_users_file(tmp_path / "users.txt", {"alice": "pw1", "r1": "pw2"})
    assert users.read_text() == "alice:pw1\nr1:pw2\n"
    assert users.stat().st_mode & 0o777 == 0o600
    acl = acl_rules(SWARM, ["alice"], ["r1"])
    kwargs = {"mode": "router", "listen": ["tcp/[::1]:0"], "users_file": users, "acl": acl}
    config = zenoh_config(**kwargs)
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/[::1]:0"]
    assert json.loads(config.get_json("transport/auth/usrpwd/dictionary_file")) == str(users)
    assert json.loads(config.get_json("access_control/default_permission")) == "deny"
    path = tmp_path / "router.json5"
    path.write_text(session_config_json5(**kwargs))
    loaded = zenoh_config_from_file(path)
    assert json.loads(loaded.get_json("mode")) == "router"
    assert json.loads(loaded.get_json("scouting/multicast/enabled")) is False
    with pytest.raises(ValueError, match="zenoh config file must exist"):
        zenoh_config_from_file(tmp_path / "missing.json5")


def test_users_file_is_private_even_when_it_existed(tmp_path: Path) -> None:
    existing = tmp_path / "users.txt"
    existing.write_text("old:pw\n")
    existing.chmod(0o644)  # open(..., 0o600) alone leaves an existing file's mode as it was
    users = write_users_file(existing, {"alice": "pw1"})
    assert users.read_text() == "alice:pw1\n"
    assert users.stat().st_mode & 0o777 == 0o600


@pytest.mark.parametrize(
    ("text", "on"),
    [
        ("{}", True),  # Zenoh's defaults: a peer, scouting by multicast
        ('{mode: "peer", connect: {endpoints: ["tcp/127.0.0.1:7447"]}}', True),
        ('{mode: "client"}', True),  # a client with no endpoint scouts for a router
        ('{mode: "client", scouting: {multicast: {enabled: true}}}', True),
        ('{mode: "client", connect: {endpoints: ["tcp/127.0.0.1:7447"]}}', False),
        ('{mode: "peer", scouting: {multicast: {enabled: false}}}', False),
    ],
)
def test_multicast_scouting_is_on_unless_a_config_turns_it_off(tmp_path, text, on) -> None:
    from protocol.config import multicast_scouting_on, scouting_warning

    path = tmp_path / "z.json5"
    path.write_text(text)
    assert multicast_scouting_on(zenoh_config_from_file(path)) is on
    warning = scouting_warning(path)
    if on:
        assert warning == (
            f"warning: {path} leaves multicast scouting on (Zenoh's default): this session may "
            "find and join peers and routers on the local network; set "
            "scouting/multicast/enabled to false to stay on the endpoints it names"
        )
    else:
        assert warning is None
    assert multicast_scouting_on(zenoh_config(connect=["tcp/127.0.0.1:7447"])) is False


@pytest.mark.parametrize(
    "endpoint",
    ["tcp/127.0.0.1:7447", "tcp/[::1]:7447", "udp/hub.example.org:7447", "tls/10.0.0.2:443"],
)
def test_good_endpoints(endpoint: str) -> None:
    assert validate_endpoint(endpoint) == endpoint


@pytest.mark.parametrize(
    ("endpoint", "message"),
    [
        ("127.0.0.1:7447", "endpoint must look like"),
        ("http/127.0.0.1:7447", "endpoint must look like"),
        ("tcp/127.0.0.1", "endpoint must look like"),
        ("tcp/127.0.0.1:port", "endpoint must look like"),
        ("tcp/127.0.0.1:\uff17\uff14\uff14\uff17", "endpoint must look like"),  # fullwidth 7447
        ("tcp/127.0.0.1:\u00b2", "endpoint must look like"),  # a superscript two
        ("tcp/127.0.0.1:0", "port must be in [1, 65535]"),
        ("tcp/127.0.0.1:70000", "port must be in [1, 65535]"),
        ("tcp/[::g]:7447", "invalid IPv6 address"),
        ("tcp/999.1.1.1:7447", "invalid host '999.1.1.1'"),
        ("tcp/bad host:7447", "invalid host 'bad host'"),
    ],
)
def test_bad_endpoints(endpoint: str, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        validate_endpoint(endpoint)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mode": "hub", "connect": ["tcp/127.0.0.1:1"]}, "mode must be one of"),
        ({}, "a client needs at least one connect endpoint"),
        ({"connect": "tcp/127.0.0.1:1"}, "must be a list of endpoints"),
        ({"connect": ["tcp/127.0.0.1:1"], "listen": ["tcp/127.0.0.1:2"]}, "a client cannot listen"),
        ({"mode": "router"}, "a router needs at least one listen endpoint"),
        ({"connect": ["tcp/127.0.0.1:1"], "user": "alice"}, "user and password go together"),
        (
            {"connect": ["tcp/127.0.0.1:1"], "acl": {"enabled": True}},
            "enforced by a router or peer",
        ),
        (
            {"mode": "router", "listen": ["tcp/127.0.0.1:0"], "users_file": "/nonexistent"},
            "users_file must be an existing file",
        ),
    ],
)
def test_inconsistent_configs_are_refused(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        session_config(**kwargs)


def test_acl_rules_refuse_bad_or_duplicate_ids() -> None:
    with pytest.raises(
        ValueError, match=re.escape("id 'x' is given twice (as teacher and as robot)")
    ):
        acl_rules(SWARM, ["x"], ["x"])
    with pytest.raises(ValueError, match="robot id must match"):
        acl_rules(SWARM, [], ["r/1"])
    with pytest.raises(ValueError, match="teachers must be a list of ids"):
        acl_rules(SWARM, "alice", [])
