"""`swarm status`: robots' status read over a real Zenoh session on loopback, every reply
checked (a malformed reply or one whose robot disagrees with its key is listed as refused, the
others still shown)."""

from __future__ import annotations

import json

import msgspec
import pytest

from protocol import keys
from protocol.codec import decode, encode
from protocol.config import session_config
from protocol.messages import DemonstrationMsg, Status
from protocol.zenoh_bus import ZenohBus
from swarm.cli import main
from swarm.nodes.robot import FixedPairBrain, RobotHost, RobotNode
from swarm.nodes.run import free_endpoint
from swarm.nodes.status import status_lines
from swarm.nodes.store import ArchiveStore

S = "st"
A = DemonstrationMsg(policy="a", descriptor=[0.5, 0.5], dt=0.1, tracks=[[[0.0, 0.0, 0.0]]])
B = DemonstrationMsg(policy="b", descriptor=[1.0, 0.0], dt=0.1, tracks=[[[1.0, 0.0, 0.0]]])


@pytest.fixture
def swarm(tmp_path):
    """A hub, two robots serving status, and two broken status queryables (r8, r9)."""
    ep = free_endpoint()
    router = ZenohBus(session_config(mode="router", listen=[ep]))
    client = ZenohBus(session_config(connect=[ep]))
    rogue = ZenohBus(session_config(connect=[ep]))
    store = ArchiveStore(tmp_path / "archive.sqlite")
    nodes = [
        RobotNode(r, FixedPairBrain("arena", A, B), swarm_id=S, max_queries=5) for r in ("r2", "r1")
    ]
    host = RobotHost(client, S, nodes, store, gossip=False).start()
    nodes[0].answers.update({"alice": 3, "bob": 1})
    nodes[0].rejections["mallory"] = 2
    host._refresh_status(force=True)
    wrong = Status(
        robot="r7",
        iteration=0,
        archive_size=0,
        answers={},
        rejections={},
        competence={},
        utility=0.0,
        reported_at=1.0,
    )
    rogue.declare_queryable(keys.status(S, "r8"), lambda k, p: encode(wrong))
    rogue.declare_queryable(keys.status(S, "r9"), lambda k, p: b"\xc1 not msgpack")
    try:
        yield ep, nodes
    finally:
        host.stop()
        rogue.close()
        client.close()
        router.close()
        store.close()


@pytest.mark.timeout(60)
def test_status_lists_every_robot_and_refuses_bad_replies(swarm, capsys):
    ep, nodes = swarm
    assert main(["status", "--connect", ep, "--swarm-id", S, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["robot"] for r in out["robots"]] == ["r1", "r2"]
    r2 = out["robots"][1]
    served = decode(nodes[0].status_bytes, Status)
    assert r2["answers"] == {"alice": 3, "bob": 1} == served.answers
    assert r2["answers_total"] == 4 and r2["rejections"] == {"mallory": 2}
    assert r2["rejections_total"] == 2 and r2["iteration"] == served.iteration
    assert r2["reported_at"] == served.reported_at
    refused = {r["key"]: r["reason"] for r in out["refused"]}
    assert set(refused) == {keys.status(S, "r8"), keys.status(S, "r9")}
    assert "Status.robot 'r7' disagrees with the key's 'r8'" in refused[keys.status(S, "r8")]


@pytest.mark.timeout(60)
def test_status_of_one_robot_as_lines(swarm, capsys):
    ep, _ = swarm
    assert main(["status", "--connect", ep, "--swarm-id", S, "--robot", "r2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("r2: iteration 0, archive ")
    assert "answers 4 (alice 3, bob 1), rejected mallory 2," in lines[0]
    assert lines[0].endswith("estimated utility -, hidden utility -")


@pytest.mark.timeout(60)
def test_status_with_only_refused_replies_says_so(swarm, capsys):
    ep, _ = swarm
    assert main(["status", "--connect", ep, "--swarm-id", S, "--robot", "r8"]) == 1
    out, err = capsys.readouterr()
    assert out.splitlines() == [
        f"refused a reply on {keys.status(S, 'r8')!r}: Status.robot 'r7' disagrees with the "
        "key's 'r8'"
    ]
    assert f"no valid reply on {keys.status(S, 'r8')} (1 refused, listed above)" in err


@pytest.mark.timeout(60)
def test_status_of_an_empty_swarm_fails_with_a_pointer(swarm, capsys):
    ep, _ = swarm
    assert main(["status", "--connect", ep, "--swarm-id", "nobody", "--timeout", "0.5"]) == 1
    err = capsys.readouterr().err
    assert "no robot replied on swarm/nobody/status/* within 0.5 s" in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["status", "--connect", "tcp/127.0.0.1:7447", "--robot", "a/b"], "--robot must match"),
        (["status", "--connect", "tcp/127.0.0.1:7447", "--swarm-id", "x y"], "--swarm-id must"),
        (["status"], "expected --connect ENDPOINT or --zenoh-config FILE, got neither"),
    ],
)
def test_status_refuses_bad_arguments(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_status_timeout_must_be_finite(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["status", "--connect", "tcp/127.0.0.1:7447", "--timeout", "inf"])
    assert exc.value.code == 2
    assert "--timeout: expected a positive number of seconds up to 1e6, got inf" in (
        capsys.readouterr().err
    )


def test_status_lines_of_a_report_by_hand():
    from swarm.nodes.status import StatusReport

    s = Status(
        robot="r1",
        iteration=3,
        archive_size=7,
        answers={"t1": 2},
        rejections={},
        competence={"t1": 0.875},
        utility=0.25,
        reported_at=5.0,
        true_utility=1.5,
    )
    report = StatusReport("swarm/x/status/*", [s], [("swarm/x/status/r9", "bad")])
    assert status_lines(report) == [
        "r1: iteration 3, archive 7, answers 2 (t1 2), rejected none, competence t1 0.88, "
        "estimated utility 0.25, hidden utility 1.5",
        "refused a reply on 'swarm/x/status/r9': bad",
    ]
    # a robot with a safe deployment: its switches, decisions and deployed utility (once known)
    d = msgspec.structs.replace(s, extra={"deploy_switches": 2.0, "deploy_decisions": 9.0})
    line = status_lines(StatusReport("swarm/x/status/*", [d], []))[0]
    assert line.endswith(
        "hidden utility 1.5, deployed: 2 switches in 9 decisions, hidden utility -"
    )
    d = msgspec.structs.replace(d, extra={**d.extra, "deployed_true_utility": 0.125})
    line = status_lines(StatusReport("swarm/x/status/*", [d], []))[0]
    assert line.endswith("deployed: 2 switches in 9 decisions, hidden utility 0.125")
