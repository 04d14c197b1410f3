"""examples/minimal_teacher.py against real Zenoh sessions on loopback.

(a) a `swarm run` hub whose robots have no simulated teacher is taught by the example alone, and
every verdict in the archive is the example's rule recomputed here from the stored
demonstrations; (b) malformed and refused queries are skipped and counted, valid ones answered.
"""

from __future__ import annotations

import csv
import json
import math
import queue
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import msgspec
import pytest
import zenoh

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "minimal_teacher.py"
SWARM = ROOT / ".venv" / "bin" / "swarm"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def teacher(port: int, *args: str) -> subprocess.Popen:
    cmd = [sys.executable, str(EXAMPLE), "--connect", f"tcp/127.0.0.1:{port}", "--id", "far"]
    return subprocess.Popen(
        ["nice", "-n", "15", *cmd, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip


def final_counts(stderr: str) -> dict:
    """The example's last stderr line: `minimal_teacher: {json}`."""
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("minimal_teacher: {"), stderr
    return json.loads(last.removeprefix("minimal_teacher: "))


def path_length(demo: dict) -> float:
    """The documented rule, written again: mean over robots of the planar path length [m]."""
    total = 0.0
    for track in demo["tracks"]:
        steps = range(1, len(track))
        total += sum(
            math.hypot(track[i][0] - track[i - 1][0], track[i][1] - track[i - 1][1]) for i in steps
        )
    return total / len(demo["tracks"])


def expected_verdict(a: dict, b: dict) -> str:
    d_a, d_b = path_length(a), path_length(b)
    if math.isclose(d_a, d_b, rel_tol=1e-9, abs_tol=1e-12):
        return "tie"
    return "a" if d_a > d_b else "b"


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


@pytest.mark.timeout(120)
def test_swarm_taught_only_by_the_example(tmp_path: Path) -> None:
    port, out = free_port(), tmp_path / "run"
    run = subprocess.Popen(
        ["nice", "-n", "15", str(SWARM), "run", "arena", "--robots", "2", "--teachers", "",
         "--queries", "3", "--set", "horizon=30", "--learner-params", "popsize=4,generations=1",
         "--listen", f"tcp/127.0.0.1:{port}", "--out", str(out), "--rerun", "none",
         "--timeout", "60"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    proc = None
    try:
        while run.poll() is None:  # the example, a client, fails to open without its hub
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                time.sleep(0.1)
        proc = teacher(port, "--max-answers", "6")
        _, err = proc.communicate(timeout=90)  # it stops by itself after 6 answers
        run_out, run_err = run.communicate(timeout=90)
    finally:
        for p in (run, proc):
            if p is not None:
                stop(p)
    assert run.returncode == 0, (run_out, run_err, err)
    assert proc.returncode == 0, err
    assert final_counts(err) == {"answered": 6, "late": 0, "skipped": {}}
    assert "answers per teacher: far 6; 0 reassigned, 0 rejected" in run_out

    with open(out / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert sorted((r["robot"], r["query"]) for r in rows) == [
        (r, q) for r in ("r0", "r1") for q in ("1", "2", "3")
    ]
    assert {r["teacher"] for r in rows} == {"far"}

    db = sqlite3.connect(out / "archive.sqlite")
    try:
        events = db.execute(
            "SELECT teacher, verdict, a_demo, b_demo FROM events WHERE kind = 'answer'"
        ).fetchall()
    finally:
        db.close()
    assert len(events) == 6
    assert {verdict for _, verdict, _, _ in events} >= {"a", "b"}  # seed 0: the rule discriminates
    for teacher_id, verdict, a_blob, b_blob in events:
        a, b = msgspec.msgpack.decode(a_blob), msgspec.msgpack.decode(b_blob)
        assert teacher_id == "far"
        assert verdict == expected_verdict(a, b), (verdict, path_length(a), path_length(b))


def demo(*track: tuple[float, float]) -> dict:
    """A one-robot demonstration through the given (x, y) points."""
    return {"kind": "demonstration", "v": 1, "policy": "p-1", "descriptor": [0.5, 0.5],
            "dt": 0.1, "tracks": [[[x, y, 0.0] for x, y in track]]}  # fmt: skip


def query(qid: str, a: dict, b: dict, **changes: object) -> dict:
    q = {"kind": "query", "v": 1, "query_id": qid, "robot": "r1", "teacher": "far",
         "scenario": "arena", "iteration": 0, "sent_at": time.time(), "deadline_s": 30.0,
         "a": a, "b": b}  # fmt: skip
    return {**q, **changes}


@pytest.mark.timeout(60)
def test_bad_input_is_skipped_and_counted() -> None:
    port = free_port()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    hub = zenoh.open(conf)  # this test's router; it also publishes and subscribes
    answers: queue.Queue = queue.Queue()
    sub = hub.declare_subscriber(
        "swarm/s0/answer/r1/far",
        lambda s: answers.put(msgspec.msgpack.decode(s.payload.to_bytes())),
    )
    proc = teacher(port)
    try:
        while proc.poll() is None:  # its token follows its subscription
            if any(r.ok is not None for r in hub.liveliness().get("swarm/s0/alive/teacher/far")):
                break
            time.sleep(0.05)
        near, far1, far2 = demo((0, 0), (0.6, 0.8)), demo((0, 0), (1.2, 1.6)), demo((0, 0), (2, 0))
        ints = {**demo((0, 0), (3, 4)), "dt": 1}
        ints["tracks"] = [[[0, 0, 0], [3, 4, 0]]]
        # near travels 1 m, far1 and far2 2 m: q-1 is "b", q-2 "a", q-3 "tie"
        bad_row = demo((0, 0))
        bad_row["tracks"][0][0] = [0.0, 0.0]
        answer = {"kind": "answer", "v": 1, "query_id": "x", "robot": "r1", "teacher": "far",
                  "verdict": "a", "answered_at": time.time()}  # fmt: skip
        payloads = [
            b"\xc1 not msgpack",  # malformed
            msgspec.msgpack.encode(answer),  # wrong_kind
            msgspec.msgpack.encode(query("q-0", near, far1, v=2)),  # wrong_version
            msgspec.msgpack.encode(query("q-0", near, far1, teacher="bob")),  # not_for_me
            msgspec.msgpack.encode(query("q-0", near, far1, sent_at=math.nan)),  # non_finite
            msgspec.msgpack.encode(query("q-0", near, bad_row)),  # malformed
            msgspec.msgpack.encode(query("q-0", near, far1, sent_at=time.time() - 100)),  # stale
            msgspec.msgpack.encode(query("q-1", near, far1)),
            msgspec.msgpack.encode(query("q-1", near, far1)),  # duplicate
            msgspec.msgpack.encode(query("q-2", far2, near)),
            # integers where floats are expected (receivers MUST accept them): 5 m against 1 m
            msgspec.msgpack.encode(
                query("q-4", ints, near, sent_at=int(time.time()), deadline_s=30)
            ),
            msgspec.msgpack.encode(  # a batch: q-1 is left out as a duplicate
                {
                    "kind": "query_batch",
                    "v": 1,
                    "robot": "r1",
                    "teacher": "far",
                    "queries": [query("q-3", far1, far2), query("q-1", near, far1)],
                }
            ),  # fmt: skip
        ]
        hub.put("swarm/s0/query/bob/r1", payloads[-2])  # another teacher's key: never seen
        for payload in payloads:
            hub.put("swarm/s0/query/far/r1", payload)
        got = [answers.get(timeout=20) for _ in range(4)]  # in order: one sender, one link
        assert proc.poll() is None  # alive after all of it
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        stop(proc)
        sub.undeclare()
        hub.close()
    assert [(m["kind"], m.get("query_id"), m.get("verdict")) for m in got[:3]] == [
        ("answer", "q-1", "b"),
        ("answer", "q-2", "a"),
        ("answer", "q-4", "a"),
    ]
    assert got[3]["kind"] == "answer_batch"
    assert [(m["query_id"], m["verdict"]) for m in got[3]["answers"]] == [("q-3", "tie")]
    assert proc.returncode == 0, err
    assert final_counts(err) == {
        "answered": 4,
        "late": 0,
        "skipped": {"malformed": 2, "wrong_kind": 1, "wrong_version": 1, "not_for_me": 1,
                    "non_finite": 1, "stale": 1, "duplicate": 2},
    }  # fmt: skip
    assert err.count("minimal_teacher: skipped swarm/s0/query/far/r1") == 9


@pytest.mark.timeout(60)
def test_a_malformed_endpoint_is_one_line_not_a_traceback() -> None:
    cmd = [sys.executable, str(EXAMPLE), "--connect", "127.0.0.1:1", "--id", "far"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=50)
    assert done.returncode == 2
    assert done.stderr.startswith("minimal_teacher: bad --connect '127.0.0.1:1'")
    assert "Traceback" not in done.stderr
