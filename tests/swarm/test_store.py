"""Tests of swarm.nodes.store: the robots' SQLite (WAL) archive."""

from __future__ import annotations

import math
import re
import sqlite3

import numpy as np
import pytest

from swarm.nodes.store import ArchiveStore, StoredEvent


def event(robot: str, qid: str, verdict: str = "a", source: str | None = None, **kw) -> StoredEvent:
    base = dict(
        robot=robot,
        kind="answer" if source is None else "gossip",
        query_id=qid,
        source=source or robot,
        teacher="alice",
        verdict=verdict,
        weight=1.0,
        competence=None,
        a_phi=np.array([0.25, 0.75]),
        b_phi=np.array([1.0, 0.0]),
    )
    base.update(kw)
    return StoredEvent(**base)


def test_journal_mode_is_wal(tmp_path):
    ArchiveStore(tmp_path / "a.sqlite").close()
    db = sqlite3.connect(tmp_path / "a.sqlite")
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    db.close()


def test_commit_assigns_sequence_numbers_and_round_trips_arrays(tmp_path):
    theta = np.array([0.1, -2.0, 3.5])
    with ArchiveStore(tmp_path / "a.sqlite") as store:
        stored = store.commit(
            [
                event("r1", "q0-0", a_theta=theta, b_theta=theta * 2, a_demo=b"xa", b_demo=b"xb"),
                event("r1", "q0-1", verdict="tie"),
                event("r2", "q0-0"),
            ]
        )
        assert [(e.robot, e.seq) for e in stored] == [("r1", 0), ("r1", 1), ("r2", 0)]
    with ArchiveStore(tmp_path / "a.sqlite") as store:  # reopened: it is on disk
        evs = store.events("r1")
        assert [e.query_id for e in evs] == ["q0-0", "q0-1"]
        assert [e.verdict for e in evs] == ["a", "tie"]
        np.testing.assert_array_equal(evs[0].a_theta, theta)
        np.testing.assert_array_equal(evs[0].b_theta, theta * 2)
        np.testing.assert_array_equal(evs[0].a_phi, [0.25, 0.75])
        assert evs[0].a_demo == b"xa" and evs[1].a_theta is None
        assert store.counts("r1") == {"answer": 2, "gossip": 0}
        # numbering continues after a reopen
        assert store.commit([event("r1", "q1-0")])[0].seq == 2


def test_duplicates_are_not_stored_twice(tmp_path):
    with ArchiveStore(tmp_path / "a.sqlite") as store:
        assert len(store.commit([event("r1", "q0-0")])) == 1
        again = store.commit([event("r1", "q0-0", verdict="b"), event("r1", "q0-1")])
        assert [e.query_id for e in again] == ["q0-1"]
        assert [e.verdict for e in store.events("r1")] == ["a", "a"]
        # the same query id from another source robot (gossip) is a different constraint
        g = store.commit([event("r1", "q0-0", source="r2", competence=0.9)])
        assert len(g) == 1 and store.counts("r1") == {"answer": 2, "gossip": 1}
        assert store.has("r1", "r2", "q0-0") and not store.has("r1", "r3", "q0-0")


def test_one_event_commits_alone_and_a_duplicate_of_it_is_left_out(tmp_path):
    with ArchiveStore(tmp_path / "a.sqlite") as store:
        assert store.commit([event("r1", "q0-0")])[0].seq == 0
        assert store.commit([event("r1", "q0-0", verdict="b")]) == []  # a duplicate
        (stored,) = store.commit([event("r1", "q0-1", verdict="tie")])
        assert (stored.query_id, stored.seq, stored.verdict) == ("q0-1", 1, "tie")
        assert [(e.query_id, e.seq, e.verdict) for e in store.events("r1")] == [
            ("q0-0", 0, "a"),
            ("q0-1", 1, "tie"),
        ]
        with pytest.raises(ValueError, match=re.escape("weight must be in (0, 1]")):
            store.commit([event("r1", "q0-2", weight=0.0)])
        assert store.commit([event("r1", "q0-2")])[0].seq == 2
    db = sqlite3.connect(tmp_path / "a.sqlite")  # committed: another connection reads it
    assert db.execute("SELECT query_id, seq FROM events ORDER BY seq").fetchall() == [
        ("q0-0", 0),
        ("q0-1", 1),
        ("q0-2", 2),
    ]
    db.close()


def test_a_failed_transaction_stores_nothing(tmp_path):
    with ArchiveStore(tmp_path / "a.sqlite") as store:
        with pytest.raises(ValueError, match=re.escape("verdict must be one of a, b, tie, skip")):
            store.commit([event("r1", "q0-0"), event("r1", "q0-1", verdict="maybe")])
        assert store.events("r1") == []
        assert store.commit([event("r1", "q0-2")])[0].seq == 0


def test_incarnations_count_up_per_robot(tmp_path):
    with ArchiveStore(tmp_path / "a.sqlite") as store:
        assert [store.begin_incarnation("r1") for _ in range(3)] == [0, 1, 2]
        assert store.begin_incarnation("r2") == 0
        assert store.robots() == ["r1", "r2"]


def test_metrics_rows_round_trip_in_order(tmp_path):
    with ArchiveStore(tmp_path / "a.sqlite") as store:
        store.add_metrics([("r2", 1, {"robot": "r2", "query": 1}), ("r1", 2, {"q": 2})])
        store.add_metrics([("r1", 1, {"q": 1}), ("r1", 2, {"q": 22})])
        assert store.metrics() == [{"q": 1}, {"q": 22}, {"robot": "r2", "query": 1}]


def test_a_file_that_is_not_a_database_is_refused(tmp_path):
    bad = tmp_path / "a.sqlite"
    bad.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(ValueError, match=re.escape("is not a robot archive database")):
        ArchiveStore(bad)


def test_a_directory_where_the_archive_should_be_is_refused_with_a_value_error(tmp_path):
    (tmp_path / "archive.sqlite").mkdir()
    expected = f"cannot open {str(tmp_path / 'archive.sqlite')!r} as a database"
    with pytest.raises(ValueError, match=re.escape(expected)):
        ArchiveStore(tmp_path / "archive.sqlite")


def test_a_batch_with_a_duplicate_falls_back_without_gaps_in_the_numbering(tmp_path):
    with ArchiveStore(tmp_path / "a.sqlite") as store:
        store.commit([event("r1", "q0-1")])
        batch = [event("r1", "q0-0"), event("r1", "q0-1", verdict="b"), event("r1", "q0-0")]
        batch += [event("r1", "q0-2"), event("r2", "q0-1")]
        stored = store.commit(batch)
        # the stored copy of q0-1 and the second q0-0 are duplicates; numbers stay contiguous
        assert [(e.robot, e.query_id, e.seq) for e in stored] == [
            ("r1", "q0-0", 1),
            ("r1", "q0-2", 2),
            ("r2", "q0-1", 0),
        ]
        assert [e.seq for e in batch] == [-1] * 5  # the caller's events are not changed
        assert [(e.query_id, e.seq, e.verdict) for e in store.events("r1")] == [
            ("q0-1", 0, "a"),
            ("q0-0", 1, "a"),
            ("q0-2", 2, "a"),
        ]
        # and the next batch (no duplicate: one executemany) continues the numbering
        assert [e.seq for e in store.commit([event("r1", f"q1-{i}") for i in range(3)])] == [
            3,
            4,
            5,
        ]


def test_metrics_rows_keep_nan_and_infinities_and_read_back_like_json(tmp_path):
    import json
    import math

    from swarm.nodes.store import metrics_json

    rows = [
        {"robot": "r1", "query": 1, "true_utility": math.nan, "goal_met": 1, "x": 0.1},
        {"robot": "r1", "query": 2, "true_utility": math.inf, "e": -math.inf, "s": "null"},
        {"robot": "r2", "query": 1, "f": np.float64(2.5), "g": np.float64("nan")},  # json.dumps
    ]
    for row in rows:
        text = metrics_json(row)
        assert json.loads(text).keys() == row.keys()
        assert json.dumps(json.loads(text)) == json.dumps(row)  # NaN, Infinity as json writes
    assert metrics_json(rows[1]) == (
        '{"robot":"r1","query":2,"true_utility":Infinity,"e":-Infinity,"s":"null"}'
    )
    with pytest.raises(TypeError):
        metrics_json({"n": np.int64(3)})  # what json.dumps refuses is refused
    with ArchiveStore(tmp_path / "a.sqlite") as store:
        store.add_metrics([(r["robot"], r["query"], r) for r in rows])
        back = store.metrics()
    assert [(r["robot"], r["query"]) for r in back] == [("r1", 1), ("r1", 2), ("r2", 1)]
    assert math.isnan(back[0]["true_utility"]) and back[0]["x"] == 0.1
    assert back[1]["true_utility"] == math.inf and back[1]["e"] == -math.inf
    assert back[2]["f"] == 2.5 and math.isnan(back[2]["g"])


def test_answer_event_equals_the_dataclass_built_event():
    import dataclasses

    from swarm.nodes.store import answer_event

    phi_a, phi_b, theta = np.array([0.5, 0.5]), np.array([1.0, 0.0]), np.array([3.0])
    fast = answer_event("r1", "q0-3", "alice", "tie", phi_a, phi_b, theta, None, b"a", b"b", 7.5)
    slow = StoredEvent(
        robot="r1",
        kind="answer",
        query_id="q0-3",
        source="r1",
        teacher="alice",
        verdict="tie",
        weight=1.0,
        competence=None,
        a_phi=phi_a,
        b_phi=phi_b,
        a_theta=theta,
        b_theta=None,
        a_demo=b"a",
        b_demo=b"b",
        at=7.5,
    )
    for f in dataclasses.fields(StoredEvent):
        assert getattr(fast, f.name) is getattr(slow, f.name) or (
            getattr(fast, f.name) == getattr(slow, f.name)
        ), f.name
    assert list(vars(fast)) == list(vars(slow))
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.verdict = "a"  # type: ignore[misc]


def test_checkpoint_copies_the_committed_wal_into_the_database(tmp_path):
    with ArchiveStore(tmp_path / "a.sqlite", checkpoint_period_s=None) as store:
        assert store._db.execute("PRAGMA wal_autocheckpoint").fetchone()[0] == 1000
        store.commit([event("r1", f"q0-{i}") for i in range(50)])
        frames, copied = store.checkpoint()
        assert frames > 0 and copied == frames
        assert store.background_checkpoints == 0
    # a fresh connection that ignores the WAL sees every row in the database file itself
    db = sqlite3.connect(f"file:{tmp_path / 'a.sqlite'}?mode=ro", uri=True)
    assert db.execute("SELECT COUNT(*) FROM events").fetchone()[0] == 50
    db.close()


def test_the_background_thread_checkpoints_after_commits_and_stops_on_close(tmp_path):
    import threading
    import time

    store = ArchiveStore(tmp_path / "a.sqlite", checkpoint_period_s=0.01)
    name = "checkpoint:a.sqlite"
    try:
        assert store._db.execute("PRAGMA wal_autocheckpoint").fetchone()[0] == 0
        assert name in [t.name for t in threading.enumerate()]
        store.commit([event("r1", f"q0-{i}") for i in range(50)])
        for _ in range(1000):  # until the thread has run once (bounded; not a timing check)
            if store.background_checkpoints:
                break
            time.sleep(0.01)
        assert store.background_checkpoints >= 1
        frames, copied = store.checkpoint()
        assert copied == frames  # nothing was left to copy
        assert [e.query_id for e in store.events("r1")] == [f"q0-{i}" for i in range(50)]
    finally:
        store.close()
    assert name not in [t.name for t in threading.enumerate()]
    store.close()  # idempotent


@pytest.mark.parametrize("period", [0, -1.0, float("nan"), float("inf"), True, "1"])
def test_checkpoint_period_is_validated(tmp_path, period):
    with pytest.raises(ValueError, match="checkpoint_period_s must be a positive number"):
        ArchiveStore(tmp_path / "a.sqlite", checkpoint_period_s=period)


def test_a_closed_store_says_so_and_closes_twice(tmp_path):
    store = ArchiveStore(tmp_path / "a.sqlite")
    store.commit([event("r0", "q1")])
    store.close()
    store.close()  # idempotent
    with pytest.raises(sqlite3.ProgrammingError, match="closed database"):
        store.commit([event("r0", "q2")])
    with pytest.raises(sqlite3.ProgrammingError, match="closed database"):
        store.events("r0")
    with ArchiveStore(tmp_path / "a.sqlite") as again:  # nothing after the close was stored
        assert [ev.query_id for ev in again.events("r0")] == ["q1"]


def test_deployments_round_trip_exactly_and_a_stored_switch_is_not_stored_twice(tmp_path):
    theta = np.array([0.1, -2.5e-300, 3.0, np.pi])
    with ArchiveStore(tmp_path / "a.sqlite") as store:
        assert store.deployments("r1") == []
        store.add_deployments([("r1", 1, 3, theta), ("r2", 1, 2, -theta)])
        store.add_deployments([("r1", 1, 9, np.zeros(4)), ("r1", 2, 5, 2 * theta)])  # (r1, 1) kept
        got = store.deployments("r1")
        assert [(n, q) for n, q, _ in got] == [(1, 3), (2, 5)]
        assert (
            got[0][2].tobytes() == theta.tobytes() and got[1][2].tobytes() == (2 * theta).tobytes()
        )
        with pytest.raises(ValueError, match=r"theta must be a finite vector, got shape \(4,\)"):
            store.add_deployments([("r1", 3, 6, np.array([0.0, np.nan, 1.0, 2.0]))])
        assert len(store.deployments("r1")) == 2  # nothing of a refused call is stored
    with ArchiveStore(tmp_path / "a.sqlite") as store:  # durable across a reopen
        assert [q for _, q, _ in store.deployments("r2")] == [2]


def test_corrupt_deployment_and_decision_rows_are_named_not_numpy_errors(tmp_path):
    path = tmp_path / "a.sqlite"
    ArchiveStore(path).close()
    db = sqlite3.connect(path)
    db.execute("INSERT INTO deployments VALUES ('r1', 1, 2, 'not bytes', 0.0)")
    db.execute("INSERT INTO deployments VALUES ('r2', 1, 2, x'00112233445566', 0.0)")
    db.execute("INSERT INTO deploy_decisions VALUES ('r1', 1, 1, 0, 'x', 0, 0, 0, 'r', 't', 0)")
    db.commit()
    db.close()
    with ArchiveStore(path) as store:
        with pytest.raises(ValueError, match=r"deployment row 1 of robot 'r1' is not .*str"):
            store.deployments("r1")
        with pytest.raises(ValueError, match="bytes of 7 bytes"):
            store.deployments("r2")
        with pytest.raises(
            ValueError, match=r"deploy decision 1 of robot 'r1' is not .*'step': 'x'"
        ):
            store.deploy_decisions("r1")


def _decision(query, considered=True, deployed=False, step=0.25, lower=-math.inf, **kw):
    from swarm.safety.deploy import DeployRecord

    return DeployRecord(
        query, considered, deployed, step, lower, 0.5, 12.0, kw.get("reason", "r"), "target"
    )


def test_deploy_decisions_round_trip_with_their_switch_in_one_transaction(tmp_path):
    theta = np.array([0.5, -1.0])
    with ArchiveStore(tmp_path / "a.sqlite") as store:
        assert store.deploy_decisions("r1") == []
        store.add_deploy_log(
            [("r1", 1, 2, theta)],
            [
                ("r1", _decision(1, considered=False, step=math.nan, lower=math.nan)),
                ("r1", _decision(2, deployed=True, lower=0.75)),
                ("r2", _decision(1)),
            ],
        )
        store.add_deploy_log([], [("r1", _decision(2, reason="again"))])  # (r1, 2) kept
        # a bad decision refuses the whole call: its switch is not stored either
        for bad, why in (
            (_decision(0), "positive integer query"),
            (_decision(True), "positive integer query"),
            (_decision(4, considered=1), "boolean considered"),
            (_decision(4, reason=None), "string reason"),
        ):
            with pytest.raises(ValueError, match=why):
                store.add_deploy_log([("r1", 2, 4, theta)], [("r1", bad)])
        assert len(store.deployments("r1")) == 1
    with ArchiveStore(tmp_path / "a.sqlite") as store:  # durable across a reopen
        got = store.deploy_decisions("r1")
        assert [d["query"] for d in got] == [1, 2]
        assert got[0]["considered"] is False and math.isnan(got[0]["step"])
        assert math.isnan(got[0]["lower_bound"])
        assert got[1] == {
            "query": 2,
            "considered": True,
            "deployed": True,
            "step": 0.25,
            "lower_bound": 0.75,
            "baseline": 0.5,
            "ess": 12.0,
            "reason": "r",
            "direction": "target",
        }
        assert store.deploy_decisions("r2")[0]["lower_bound"] == -math.inf
        assert [q for _, q, _ in store.deployments("r1")] == [2]


def test_the_stored_decision_columns_are_the_deploy_records_fields(tmp_path):
    from dataclasses import fields

    from swarm.nodes.store import DECISION_FIELDS
    from swarm.safety.deploy import DeployRecord

    assert DECISION_FIELDS == tuple(f.name for f in fields(DeployRecord))
    with ArchiveStore(tmp_path / "a.sqlite") as store:
        with pytest.raises(ValueError, match=r"must be numbers \(nan for none\), got \[None"):
            store.add_deploy_log([], [("r1", _decision(1, step=None))])
        assert store.deploy_decisions("r1") == []
