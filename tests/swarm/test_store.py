"""Tests of swarm.nodes.store: the robots' SQLite (WAL) archive."""

from __future__ import annotations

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
