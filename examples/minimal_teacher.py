"""A minimal swarm-tutor teacher, written from docs/protocol.md alone (documentation by example).

It needs only the standard library, ``zenoh`` (1.x) and a msgpack codec (``msgspec.msgpack``,
used on plain dicts and lists). It opens a Zenoh client session, subscribes to
``swarm/<swarm_id>/query/<id>/*``, declares ``swarm/<swarm_id>/alive/teacher/<id>``, validates
every ``query`` and ``query_batch`` (protocol.md sections 3-7) and answers each accepted query on
``swarm/<swarm_id>/answer/<robot>/<id>`` with a rule that needs no simulator:

    distance(demo) = mean over the demo's robots of sum_t hypot(x[t+1] - x[t], y[t+1] - y[t]) [m]
    verdict = "tie" if math.isclose(d_a, d_b, rel_tol=1e-9, abs_tol=1e-12) else the farther one

Bad input is skipped and counted, never answered. It stops on SIGINT/SIGTERM, or once it has sent
``--max-answers N`` answers, and prints one last stderr line ``minimal_teacher: {json counts}``.

Run a swarm whose only teacher is this one, then the teacher, from the repository root:

    swarm run arena --robots 2 --teachers '' --queries 3 --listen tcp/127.0.0.1:7447 --rerun none
    python examples/minimal_teacher.py --connect tcp/127.0.0.1:7447 --id far
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import queue
import re
import signal
import sys
import threading
import time
from itertools import pairwise

import msgspec
import zenoh

IDENT, LABEL = re.compile(r"[A-Za-z0-9_-]{1,64}"), re.compile(r"[A-Za-z0-9_.:-]{1,128}")
MAX_PAYLOAD, MAX_BATCH, INT_MAX, REMEMBER = 4 * 1024 * 1024, 256, 2**63 - 1, 1_000_000
LINGER_S = 0.5  # keep the token this long after the last answer (see the end of main)
DEMONSTRATION = {"policy", "descriptor", "dt", "tracks"}
QUERY = {"query_id", "robot", "teacher", "scenario", "iteration", "sent_at", "deadline_s", "a", "b"}


class Skip(Exception):
    """A refused message: ``args`` is (reason counted, detail logged)."""


def check(ok: object, detail: str, reason: str = "malformed") -> None:
    if not ok:
        raise Skip(reason, detail)


def envelope(m: object, detail: str) -> dict:
    """``m`` itself once it is a map with ``kind`` and ``v`` (msgpack maps decode to dicts)."""
    if not (isinstance(m, dict) and "v" in m and "kind" in m):
        raise Skip("malformed", detail)
    return m


def message(m: object, kind: str, required: set[str], optional: frozenset = frozenset()) -> dict:
    """Checks a (nested) message map: ``v`` is the int 1, ``kind`` and the field names."""
    m = envelope(m, f"{kind}: not a map with kind and v")
    check(type(m["v"]) is int and m["v"] == 1, f"{kind}: v={m['v']!r}", "wrong_version")
    check(m["kind"] == kind, f"expected kind {kind!r}, got {m['kind']!r}")
    names = set(m) - {"kind", "v"}
    check(required <= names <= required | optional, f"{kind}: fields {sorted(map(str, names))}")
    return m


def name(x: object, what: str, pattern: re.Pattern = IDENT) -> None:
    check(isinstance(x, str) and pattern.fullmatch(x), f"{what}={x!r}", "invalid_identifier")


def number(x: object, what: str, positive: bool = False) -> None:
    if isinstance(x, bool) or not isinstance(x, int | float):  # a bool is an int too
        raise Skip("malformed", f"{what}: not a number")
    check(math.isfinite(x), f"{what}={x!r}", "non_finite")
    check(x > 0 or not positive, f"{what}={x!r}, expected > 0")


def demonstration(d: object, what: str) -> int:
    """Validates a demonstration (section 5.1); returns its descriptor length."""
    d = message(d, "demonstration", DEMONSTRATION, frozenset({"summary"}))
    name(d["policy"], f"{what}.policy", LABEL)
    desc, tracks, summary = d["descriptor"], d["tracks"], d.get("summary", {})
    check(isinstance(desc, list) and desc, f"{what}.descriptor: expected a non-empty array")
    for x in desc:
        number(x, f"{what}.descriptor")
    number(d["dt"], f"{what}.dt", positive=True)
    check(isinstance(tracks, list) and tracks, f"{what}.tracks: expected >= 1 robot")
    check(all(isinstance(t, list) and t for t in tracks), f"{what}.tracks: expected >= 1 row")
    check(len({len(t) for t in tracks}) == 1, f"{what}.tracks: robots with different row counts")
    for row in (row for t in tracks for row in t):
        check(isinstance(row, list) and len(row) == 3, f"{what}.tracks: a row is not [x, y, h]")
        for x in row:
            number(x, f"{what}.tracks")
    check(isinstance(summary, dict), f"{what}.summary: not a map")
    for key, x in summary.items():
        name(key, f"{what}.summary key", LABEL)
        number(x, f"{what}.summary[{key}]")
    return len(desc)


def query(q: object) -> dict:
    """Validates a query (section 5.2)."""
    q = message(q, "query", QUERY)
    for field in ("query_id", "robot", "teacher", "scenario"):
        name(q[field], field)
    check(type(q["iteration"]) is int and 0 <= q["iteration"] <= INT_MAX, "iteration")
    number(q["sent_at"], "sent_at")
    number(q["deadline_s"], "deadline_s", positive=True)
    check(demonstration(q["a"], "a") == demonstration(q["b"], "b"), "descriptor lengths differ")
    return q


def decode(key: str, payload: bytes, prefix: str, me: str) -> tuple[str, dict, list[dict]]:
    """Checks key and payload (sections 3-6, rules 1-3 of 7); returns (robot, message, queries)."""
    chunks = key[len(prefix) :].split("/") if key.startswith(prefix) else []
    check(len(chunks) == 3 and chunks[:2] == ["query", me], f"key {key}", "invalid_key")
    name(robot := chunks[2], "key robot")
    check(len(payload) <= MAX_PAYLOAD, f"{len(payload)} bytes", "oversized")
    try:
        m = msgspec.msgpack.decode(payload)
    except Exception as e:  # not msgpack, trailing bytes, nested too deeply
        raise Skip("malformed", f"not one msgpack value: {e}") from None
    m = envelope(m, "not a map with kind and v")
    check(type(m["v"]) is int and m["v"] == 1, f"v={m['v']!r}", "wrong_version")
    check(m["kind"] in ("query", "query_batch"), f"kind={m['kind']!r}", "wrong_kind")
    if m["kind"] == "query":
        queries = [query(m)]
    else:  # section 5.6: refused whole if any part is bad
        message(m, "query_batch", {"robot", "teacher", "queries"})
        for field in ("robot", "teacher"):
            name(m[field], field)
        queries = m["queries"]
        check(isinstance(queries, list) and 1 <= len(queries) <= MAX_BATCH, "queries: 1 to 256")
        for q in queries:
            query(q)
            check((q["robot"], q["teacher"]) == (m["robot"], m["teacher"]), "mixed batch")
        check(len({q["query_id"] for q in queries}) == len(queries), "repeated query_id")
    check(m["teacher"] == me and m["robot"] == robot, "message/key disagree", "not_for_me")
    return robot, m, queries


def distance(demo: dict) -> float:
    """Mean planar path length of the demonstration's robots [m]; tracks (robots, rows, 3)."""
    paths = [
        sum(math.hypot(q[0] - p[0], q[1] - p[1]) for p, q in pairwise(t)) for t in demo["tracks"]
    ]
    return sum(paths) / len(paths)


def verdict(q: dict) -> str:
    d_a, d_b = distance(q["a"]), distance(q["b"])
    return "tie" if math.isclose(d_a, d_b, rel_tol=1e-9, abs_tol=1e-12) else "ab"[d_b > d_a]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True, help="the hub, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--id", required=True, help="this teacher's id (and user name)")
    p.add_argument("--swarm-id", default="s0")
    p.add_argument("--scenario", help="judge only this scenario (default: any)")
    p.add_argument("--max-answers", type=int, help="stop after sending N answers")
    p.add_argument("--user")
    p.add_argument("--password")
    a = p.parse_args(argv)
    if not (IDENT.fullmatch(a.id) and IDENT.fullmatch(a.swarm_id)):
        p.error("--id and --swarm-id must match [A-Za-z0-9_-]{1,64}")
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    if a.user is not None:
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(a.user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(a.password or ""))
    try:  # Zenoh checks the endpoint's form here (e.g. 127.0.0.1:7447 lacks "tcp/")
        conf.insert_json5("connect/endpoints", json.dumps([a.connect]))
    except zenoh.ZError as e:
        print(
            f"minimal_teacher: bad --connect {a.connect!r} (e.g. tcp/127.0.0.1:7447): {e}",
            file=sys.stderr,
        )
        return 2
    stop = threading.Event()
    inbox: queue.Queue[tuple[str, bytes, float]] = queue.Queue()  # (key, payload, arrival)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    prefix, me = f"swarm/{a.swarm_id}/", a.id
    seen: collections.OrderedDict = collections.OrderedDict()  # accepted (robot, query_id)
    skipped: collections.Counter[str] = collections.Counter()  # refusals by reason
    answered, late, last_log, last_answer = 0, 0, 0.0, -1e9

    def count(s: Skip) -> None:  # count every refusal; log without flooding
        nonlocal last_log
        skipped[s.args[0]] += 1
        if sum(skipped.values()) <= 20 or time.monotonic() - last_log >= 1.0:
            last_log = time.monotonic()
            print(f"minimal_teacher: skipped {key}: {s.args[0]}: {s.args[1]}", file=sys.stderr)

    try:
        session = zenoh.open(conf)
    except zenoh.ZError as e:  # no hub there, or wrong credentials
        print(f"minimal_teacher: cannot open a session on {a.connect}: {e}", file=sys.stderr)
        return 1

    def on_sample(s: zenoh.Sample) -> None:  # a Zenoh thread: only record (key, bytes, arrival)
        if s.kind == zenoh.SampleKind.PUT:  # every message is a put; a DELETE carries none
            inbox.put((str(s.key_expr), s.payload.to_bytes(), time.time()))

    # Subscribe before the token: robots send queries as soon as they see the token.
    sub = session.declare_subscriber(f"{prefix}query/{me}/*", on_sample)
    token = session.liveliness().declare_token(f"{prefix}alive/teacher/{me}")
    print(f"minimal_teacher: ready as {me} in swarm {a.swarm_id}", file=sys.stderr, flush=True)
    try:
        while not stop.is_set() and (a.max_answers is None or answered < a.max_answers):
            try:
                key, payload, arrival = inbox.get(timeout=0.1)
                robot, m, queries = decode(key, payload, prefix, me)
            except queue.Empty:
                continue
            except Skip as s:
                count(s)
                continue
            except Exception as e:  # a bug here must not stop the teacher either (section 6)
                count(Skip("error", f"{type(e).__name__}: {e}"))
                continue
            answers = []
            for q in queries:  # section 7, rules 4-6, each query of a batch on its own
                qid, end = q["query_id"], q["sent_at"] + q["deadline_s"]
                if a.scenario is not None and q["scenario"] != a.scenario:
                    count(Skip("scenario", f"{qid}: cannot judge {q['scenario']!r}"))
                elif (robot, qid) in seen:
                    count(Skip("duplicate", f"{qid}: already accepted"))
                elif arrival > end:
                    count(Skip("stale", f"{qid}: arrived after sent_at + deadline_s"))
                else:
                    seen[(robot, qid)] = None
                    if len(seen) > REMEMBER:
                        seen.popitem(last=False)
                    v = verdict(q)
                    if time.time() > end:  # judged too late: drop it, the robot has given up
                        late += 1
                        continue
                    answer = {"kind": "answer", "v": 1, "query_id": qid, "robot": robot}
                    answers.append(
                        {**answer, "teacher": me, "verdict": v, "answered_at": time.time()}
                    )
            if answers:  # a batch is answered in kind, with the accepted queries only
                batch = {"kind": "answer_batch", "v": 1, "robot": robot, "teacher": me}
                out = answers[0] if m["kind"] == "query" else {**batch, "answers": answers}
                session.put(f"{prefix}answer/{robot}/{me}", msgspec.msgpack.encode(out))
                answered += len(answers)
                last_answer = time.monotonic()
    finally:
        # Robots SHOULD keep a leaving teacher's queries open for a grace period, but not all do,
        # and the withdrawal can overtake the last answer: keep the token a moment longer
        # (protocol.md section 3).
        time.sleep(max(0.0, last_answer + LINGER_S - time.monotonic()))
        token.undeclare()
        sub.undeclare()
        session.close()
        counts = {"answered": answered, "late": late, "skipped": dict(skipped)}
        print(f"minimal_teacher: {json.dumps(counts, sort_keys=True)}", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
