"""The durable archive of robots: SQLite in WAL mode, one file per run directory, a robot column.

Every constraint a robot learns from (an accepted teacher answer, or a gossiped constraint from a
neighbouring robot) is one row of ``events``, committed **before** the robot counts it or changes
its model. A robot process killed at any moment therefore restarts with every answer it had
acknowledged, and none twice: ``(robot, source, query_id)`` is unique, so a replayed or
duplicated answer cannot be stored twice.

Tables:

- ``incarnations(robot, n, started_at)``: one row per start of a robot; ``n`` goes into its query
  ids (``q3-7``) so that an answer to a query sent before a crash is never mistaken for an
  answer to a new query with the same number.
- ``events(robot, seq, kind, query_id, source, teacher, verdict, weight, competence,
  a_phi, b_phi, a_theta, b_theta, a_demo, b_demo, at, calibration)``: ``kind`` is ``answer``
  or ``gossip``; ``a``/``b`` are the protocol's (``a`` = the incumbent shown first, ``b`` = the challenger);
  ``verdict`` is the protocol verdict about ``(a, b)``; ``*_phi`` and ``*_theta`` are float64
  bytes (theta NULL for gossip, which carries descriptors only); ``*_demo`` the msgpack
  ``DemonstrationMsg`` (NULL for gossip). ``source`` is the robot that learned the constraint
  (the robot itself for an answer). ``calibration`` is 1 for the answer to a calibration query
  (an already answered pair re-sent to another teacher to judge its competence; the pair is
  then in the learner's order, not incumbent/challenger), else 0. The column was added after
  the first archives were written: opening an archive without it adds it (default 0).
- ``metrics(robot, query, row)``: the robot's metrics row after its ``query``-th answer, JSON.
- ``deployments(robot, n, query, theta, at)``: with a safe deployment, the robot's ``n``-th
  certified switch (1-based), made after its ``query``-th answer, to the weights ``theta``.
- ``deploy_decisions(robot, query, considered, deployed, step, lower_bound, baseline, ess,
  reason, direction, at)``: the gate's outcome after the robot's ``query``-th answer (a
  `swarm.safety.deploy.DeployRecord`; nan as NULL), stored with its switch in one transaction.
  Archives written before this table have switches without decisions.

Durability: WAL with ``synchronous=NORMAL``. A committed transaction survives the process being
killed (it is in the WAL file, which the OS holds); only a power loss can drop the last
transactions (``synchronous=FULL`` would fsync every commit and cost ~10x the throughput).
Several processes may share a file; SQLite serializes their writes (``busy_timeout``).
WAL checkpoints (copying committed pages into the database file) run on a background thread
with its own connection (``checkpoint_period_s``), not in the committing thread.
"""

from __future__ import annotations

import functools
import json
import math
import os
import sqlite3
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import msgspec
import numpy as np

__all__ = [
    "DECISION_FIELDS",
    "ArchiveStore",
    "StoredEvent",
    "answer_event",
    "metrics_json",
    "peek_answers",
    "peek_metrics",
]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS incarnations (
    robot TEXT NOT NULL, n INTEGER NOT NULL, started_at REAL NOT NULL, PRIMARY KEY (robot, n)
);
CREATE TABLE IF NOT EXISTS events (
    robot TEXT NOT NULL,
    seq INTEGER NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('answer', 'gossip')),
    query_id TEXT NOT NULL,
    source TEXT NOT NULL,
    teacher TEXT NOT NULL,
    verdict TEXT NOT NULL CHECK (verdict IN ('a', 'b', 'tie', 'skip')),
    weight REAL NOT NULL,
    competence REAL,
    a_phi BLOB NOT NULL,
    b_phi BLOB NOT NULL,
    a_theta BLOB,
    b_theta BLOB,
    a_demo BLOB,
    b_demo BLOB,
    at REAL NOT NULL,
    calibration INTEGER NOT NULL DEFAULT 0 CHECK (calibration IN (0, 1)),
    PRIMARY KEY (robot, seq),
    UNIQUE (robot, source, query_id)
);
CREATE TABLE IF NOT EXISTS metrics (
    robot TEXT NOT NULL, query INTEGER NOT NULL, row TEXT NOT NULL, PRIMARY KEY (robot, query)
);
CREATE TABLE IF NOT EXISTS deployments (
    robot TEXT NOT NULL, n INTEGER NOT NULL, query INTEGER NOT NULL, theta BLOB NOT NULL,
    at REAL NOT NULL, PRIMARY KEY (robot, n)
);
CREATE TABLE IF NOT EXISTS deploy_decisions (
    robot TEXT NOT NULL,
    query INTEGER NOT NULL,
    considered INTEGER NOT NULL CHECK (considered IN (0, 1)),
    deployed INTEGER NOT NULL CHECK (deployed IN (0, 1)),
    step REAL,
    lower_bound REAL,
    baseline REAL,
    ess REAL,
    reason TEXT NOT NULL,
    direction TEXT NOT NULL,
    at REAL NOT NULL,
    PRIMARY KEY (robot, query)
);
"""

DECISION_FIELDS: Final = (
    "query",
    "considered",
    "deployed",
    "step",
    "lower_bound",
    "baseline",
    "ess",
    "reason",
    "direction",
)
"""The columns of a stored safe-deployment decision (`ArchiveStore.deploy_decisions`), in
order: the fields of `swarm.safety.deploy.DeployRecord`."""

_COLUMNS = (
    "robot",
    "seq",
    "kind",
    "query_id",
    "source",
    "teacher",
    "verdict",
    "weight",
    "competence",
    "a_phi",
    "b_phi",
    "a_theta",
    "b_theta",
    "a_demo",
    "b_demo",
    "at",
    "calibration",
)


_INSERT_HEAD = f"INSERT OR IGNORE INTO events ({', '.join(_COLUMNS)})"
_INSERT = f"{_INSERT_HEAD} VALUES ({', '.join('?' * len(_COLUMNS))})"
_METRICS_HEAD = "INSERT OR REPLACE INTO metrics (robot, query, row)"
_MAX_ROWS = 256
"""Most rows per multi-row INSERT statement (a power of two)."""


@functools.lru_cache(maxsize=64)
def _multi_row_sql(head: str, width: int, rows: int) -> str:
    """``<head> VALUES (?, ...), (?, ...), ...`` for ``rows`` rows of ``width`` values."""
    one = f"({', '.join('?' * width)})"
    return f"{head} VALUES {', '.join([one] * rows)}"


class _Duplicate(Exception):
    """Raised inside a transaction to roll it back: a batch insert met a stored event."""


def _row(ev: StoredEvent, seq: int) -> tuple[Any, ...]:
    """The ``events`` row of ``ev`` at position ``seq``, in `_COLUMNS` order."""
    return (
        ev.robot,
        seq,
        ev.kind,
        ev.query_id,
        ev.source,
        ev.teacher,
        ev.verdict,
        float(ev.weight),
        None if ev.competence is None else float(ev.competence),
        _blob(ev.a_phi),
        _blob(ev.b_phi),
        _blob(ev.a_theta),
        _blob(ev.b_theta),
        ev.a_demo,
        ev.b_demo,
        float(ev.at),
        1 if ev.calibration else 0,
    )


def _blob(x: np.ndarray | None) -> bytes | None:
    return None if x is None else np.ascontiguousarray(x, dtype=np.float64).tobytes()


def _array(b: bytes | None) -> np.ndarray | None:
    return None if b is None else np.frombuffer(b, dtype=np.float64).copy()


@dataclass(frozen=True, eq=False)
class StoredEvent:
    """One constraint a robot learned from, as stored.

    Attributes:
        robot: the robot whose archive it belongs to.
        kind: ``answer`` (from a teacher) or ``gossip`` (from robot ``source``).
        query_id: the query the verdict answers.
        source: the robot that asked the query (``robot`` itself for an answer).
        teacher: the teacher who gave the verdict.
        verdict: ``a``, ``b``, ``tie`` or ``skip``, about ``(a, b)``.
        weight: the weight the robot gives the constraint, in (0, 1].
        competence: for gossip, the sender's competence estimate of ``teacher``; else None.
        a_phi: ``(d,)`` descriptor of ``a`` (the incumbent shown first).
        b_phi: ``(d,)`` descriptor of ``b`` (the challenger).
        a_theta: ``(D,)`` controller weights of ``a``, None for gossip.
        b_theta: ``(D,)`` controller weights of ``b``, None for gossip.
        a_demo: msgpack ``DemonstrationMsg`` of ``a``, None for gossip.
        b_demo: msgpack ``DemonstrationMsg`` of ``b``, None for gossip.
        at: Unix time of acceptance [s].
        calibration: the answer to a calibration query (``a``/``b`` in the learner's order of
            an already answered pair), not to a query of the robot's own search.
        seq: position in the robot's archive (set by the store; -1 before commit).
    """

    robot: str
    kind: str
    query_id: str
    source: str
    teacher: str
    verdict: str
    weight: float
    competence: float | None
    a_phi: np.ndarray
    b_phi: np.ndarray
    a_theta: np.ndarray | None = None
    b_theta: np.ndarray | None = None
    a_demo: bytes | None = None
    b_demo: bytes | None = None
    at: float = 0.0
    calibration: bool = False
    seq: int = -1


class ArchiveStore:
    """The robots' archives in one SQLite file (WAL): constraints, incarnations, metrics rows.

    Args:
        path: the database file (created with its tables when missing).
        checkpoint_period_s: how often a background thread, with its own connection, copies the
            committed WAL pages into the database file (a passive WAL checkpoint) when
            something was committed [s]. None: SQLite checkpoints itself, in the committing
            thread, whenever the WAL exceeds 1,000 pages (copying and fsyncing there took
            about a third of a robot loop's time at 20,000 answers/s). Checkpoints do not
            change durability: a transaction is durable once committed to the WAL.

    Raises:
        ValueError: the file cannot be opened as a database (e.g. a directory is there), it
            exists but is not a robot archive, or ``checkpoint_period_s`` is not a positive
            number of seconds or None.
    """

    def __init__(
        self, path: str | os.PathLike[str], *, checkpoint_period_s: float | None = 0.25
    ) -> None:
        if checkpoint_period_s is not None and not (
            isinstance(checkpoint_period_s, int | float)
            and not isinstance(checkpoint_period_s, bool)
            and 0 < checkpoint_period_s < float("inf")
        ):
            raise ValueError(
                f"checkpoint_period_s must be a positive number of seconds or None, "
                f"got {checkpoint_period_s!r}"
            )
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
        except sqlite3.Error as err:  # e.g. a directory there
            raise ValueError(f"cannot open {str(self.path)!r} as a database: {err}") from None
        try:
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(_SCHEMA)
            _add_missing_columns(self._db)
        except sqlite3.DatabaseError as err:
            self._db.close()
            raise ValueError(f"{str(self.path)!r} is not a robot archive database: {err}") from None
        self._next_seq: dict[str, int] = {}
        # rows per statement: a power of two whose values fit SQLite's variable limit
        limit = self._db.getlimit(sqlite3.SQLITE_LIMIT_VARIABLE_NUMBER) // len(_COLUMNS)
        self._max_rows = _MAX_ROWS
        while self._max_rows > max(1, limit):
            self._max_rows //= 2
        self._checkpointer: _Checkpointer | None = None
        if checkpoint_period_s is not None:
            self._db.execute("PRAGMA wal_autocheckpoint=0")
            self._checkpointer = _Checkpointer(self.path, float(checkpoint_period_s))
            self._checkpointer.start()

    # ------------------------------------------------------------------ incarnations

    def begin_incarnation(self, robot: str) -> int:
        """Record a (re)start of ``robot``; return its incarnation number (0 the first time)."""
        with self._transaction():
            row = self._db.execute(
                "SELECT COALESCE(MAX(n), -1) FROM incarnations WHERE robot = ?", (robot,)
            ).fetchone()
            n = int(row[0]) + 1
            self._db.execute(
                "INSERT INTO incarnations (robot, n, started_at) VALUES (?, ?, ?)",
                (robot, n, time.time()),
            )
        return n

    # ------------------------------------------------------------------ events

    def commit(self, events: Sequence[StoredEvent]) -> list[StoredEvent]:
        """Store events in one transaction; return those stored, with their ``seq``.

        An event whose ``(robot, source, query_id)`` is already stored is a duplicate: it is
        left out of the result (and of the archive). One event is one ``INSERT OR IGNORE`` in
        autocommit mode (its own transaction, committed when the call returns). Several: the
        common case (no duplicate) is one multi-row ``INSERT`` in one transaction; when the row
        count shows a duplicate, that transaction is rolled back and the events are inserted
        one by one.

        Multi-row statements rather than ``executemany``: one statement step (and one GIL
        release) per up to 256 rows instead of one per row; measured 12.4 rather than 14.4 us
        of CPU per event for 300-event transactions.
        """
        if not events:
            return []
        for ev in events:
            _check(ev)
        if len(events) == 1:
            return self._insert_one(events[0])
        try:
            stored = self._insert_all(events)
            if stored is None:
                stored = []
                self._insert(events, stored)
        except BaseException:
            self._next_seq.clear()  # a rolled-back transaction used some numbers
            raise
        return stored

    def _insert_one(self, ev: StoredEvent) -> list[StoredEvent]:
        """One event: a single ``INSERT OR IGNORE`` in autocommit mode, its own transaction
        (no ``BEGIN``/``COMMIT`` round trips; a duplicate inserts nothing, no rollback)."""
        seq = self._seq(ev.robot)
        try:
            inserted = self._db.execute(_INSERT, _row(ev, seq)).rowcount
        except BaseException:
            self._next_seq.clear()
            raise
        if self._checkpointer is not None:
            self._checkpointer.dirty = True
        if inserted != 1:
            return []
        self._next_seq[ev.robot] = seq + 1
        return [_with_seq(ev, seq)]

    def _insert_all(self, events: Sequence[StoredEvent]) -> list[StoredEvent] | None:
        """Insert every event in one transaction; None (rolled back) if any was a duplicate."""
        next_seq: dict[str, int] = {}
        rows = []
        for ev in events:
            seq = next_seq.get(ev.robot)
            if seq is None:
                seq = self._seq(ev.robot)
            next_seq[ev.robot] = seq + 1
            rows.append(_row(ev, seq))
        try:
            with self._transaction():
                if self._insert_many(_INSERT_HEAD, len(_COLUMNS), rows) != len(rows):
                    raise _Duplicate
        except _Duplicate:
            return None
        self._next_seq.update(next_seq)
        return [_with_seq(ev, row[1]) for ev, row in zip(events, rows, strict=True)]

    def _insert_many(self, head: str, width: int, rows: list[tuple[Any, ...]]) -> int:
        """Insert ``rows`` with few multi-row statements (sizes powers of two, so that few
        distinct statements are compiled and cached); return the number of rows inserted."""
        inserted, i, size = 0, 0, self._max_rows
        while i < len(rows):
            while size > len(rows) - i:
                size //= 2
            params = [x for row in rows[i : i + size] for x in row]
            inserted += self._db.execute(_multi_row_sql(head, width, size), params).rowcount
            i += size
        return inserted

    def _insert(self, events: Sequence[StoredEvent], stored: list[StoredEvent]) -> None:
        with self._transaction():
            for ev in events:
                seq = self._seq(ev.robot)
                cur = self._db.execute(_INSERT, _row(ev, seq))
                if cur.rowcount == 1:
                    self._next_seq[ev.robot] = seq + 1
                    stored.append(_with_seq(ev, seq))

    def _seq(self, robot: str) -> int:
        if robot not in self._next_seq:
            row = self._db.execute(
                "SELECT COALESCE(MAX(seq), -1) FROM events WHERE robot = ?", (robot,)
            ).fetchone()
            self._next_seq[robot] = int(row[0]) + 1
        return self._next_seq[robot]

    def events(self, robot: str) -> list[StoredEvent]:
        """Every stored event of ``robot``, in archive order."""
        rows = self._db.execute(
            f"SELECT {', '.join(_COLUMNS)} FROM events WHERE robot = ? ORDER BY seq", (robot,)
        ).fetchall()
        out = []
        for r in rows:
            d = dict(zip(_COLUMNS, r, strict=True))
            for name in ("a_phi", "b_phi", "a_theta", "b_theta"):
                d[name] = _array(d[name])
            d["calibration"] = bool(d["calibration"])
            out.append(StoredEvent(**d))
        return out

    def has(self, robot: str, source: str, query_id: str) -> bool:
        """Whether ``robot`` already stored the constraint of ``source``'s ``query_id``."""
        row = self._db.execute(
            "SELECT 1 FROM events WHERE robot = ? AND source = ? AND query_id = ?",
            (robot, source, query_id),
        ).fetchone()
        return row is not None

    def robots(self) -> list[str]:
        """Robots with at least one incarnation, sorted."""
        rows = self._db.execute("SELECT DISTINCT robot FROM incarnations ORDER BY robot")
        return [r[0] for r in rows]

    def counts(self, robot: str) -> dict[str, int]:
        """``{"answer": n, "gossip": m}``: stored events of ``robot`` by kind."""
        out = {"answer": 0, "gossip": 0}
        for kind, n in self._db.execute(
            "SELECT kind, COUNT(*) FROM events WHERE robot = ? GROUP BY kind", (robot,)
        ):
            out[kind] = int(n)
        return out

    # ------------------------------------------------------------------ metrics

    def add_metrics(self, rows: Iterable[tuple[str, int, dict[str, Any]]]) -> None:
        """Store metrics rows ``(robot, query, row)`` in one transaction (replacing equal keys).

        ``row`` is stored as JSON (`metrics_json`): what `metrics` reads back equals ``row``,
        NaN and infinities included.
        """
        data = [(r, int(q), metrics_json(row)) for r, q, row in rows]
        if not data:
            return
        with self._transaction():
            self._insert_many(_METRICS_HEAD, 3, data)

    def metrics(self) -> list[dict[str, Any]]:
        """Every metrics row, ordered by robot then query."""
        rows = self._db.execute("SELECT row FROM metrics ORDER BY robot, query")
        return [json.loads(r[0]) for r in rows]

    # ------------------------------------------------------------------ deployments

    def add_deployments(self, rows: Iterable[tuple[str, int, int, np.ndarray]]) -> None:
        """Store certified switches of deployed controllers ``(robot, n, query, theta)`` in one
        transaction: the ``n``-th switch (1-based) of ``robot``, made after its ``query``-th
        answer, to the weights ``theta`` (`swarm.safety.deploy.SafeDeployment`). A row whose
        ``(robot, n)`` is stored already is ignored."""
        self.add_deploy_log(rows)

    @staticmethod
    def _switch_rows(rows: Iterable[tuple[str, int, int, np.ndarray]]) -> list[tuple[Any, ...]]:
        data = []
        for robot, n, query, theta in rows:
            arr = np.asarray(theta, dtype=np.float64)
            if arr.ndim != 1 or not np.all(np.isfinite(arr)):
                raise ValueError(f"theta must be a finite vector, got shape {arr.shape}")
            data.append((robot, int(n), int(query), _blob(arr), time.time()))
        return data

    def add_deploy_log(
        self,
        switches: Iterable[tuple[str, int, int, np.ndarray]],
        decisions: Iterable[tuple[str, Any]] = (),
    ) -> None:
        """Store certified switches (as `add_deployments`) and the decisions they came from in
        one transaction, so that a stored decision never reports an unstored switch.

        ``decisions``: ``(robot, record)`` pairs, ``record`` with the attributes
        `DECISION_FIELDS` (a `swarm.safety.deploy.DeployRecord`): one per answer after which
        the robot's gate was asked. A row whose ``(robot, query)`` is stored already is ignored;
        a nan float is stored as NULL.

        Raises:
            ValueError: a switch's theta not a finite vector, or a decision whose ``query`` is
                not a positive integer, ``considered``/``deployed`` not booleans, or ``reason``
                / ``direction`` not strings; nothing of the call is stored.
        """
        switch_rows = self._switch_rows(switches)
        now = time.time()
        decision_rows = []
        for robot, rec in decisions:
            vals = [getattr(rec, f) for f in DECISION_FIELDS]
            query, considered, deployed, *floats, reason, direction = vals
            if (
                not isinstance(query, int)
                or isinstance(query, bool)
                or query < 1
                or not all(isinstance(b, (bool, np.bool_)) for b in (considered, deployed))
                or not isinstance(reason, str)
                or not isinstance(direction, str)
            ):
                raise ValueError(
                    "a deploy decision must have a positive integer query, boolean considered "
                    f"and deployed, and string reason and direction, got {dict(zip(DECISION_FIELDS, vals, strict=True))!r}"
                )
            try:
                nums = [None if math.isnan(x := float(v)) else x for v in floats]
            except (TypeError, ValueError):
                raise ValueError(
                    "a deploy decision's step, lower_bound, baseline and ess must be numbers "
                    f"(nan for none), got {floats!r}"
                ) from None
            decision_rows.append(
                (robot, query, int(considered), int(deployed), *nums, reason, direction, now)
            )
        if not switch_rows and not decision_rows:
            return
        with self._transaction():
            if switch_rows:
                self._db.executemany(
                    "INSERT OR IGNORE INTO deployments (robot, n, query, theta, at) "
                    "VALUES (?, ?, ?, ?, ?)",
                    switch_rows,
                )
            if decision_rows:
                self._db.executemany(
                    f"INSERT OR IGNORE INTO deploy_decisions (robot, {', '.join(DECISION_FIELDS)}, "
                    f"at) VALUES ({', '.join('?' * (len(DECISION_FIELDS) + 2))})",
                    decision_rows,
                )

    def deploy_decisions(self, robot: str) -> list[dict[str, Any]]:
        """``robot``'s stored safe-deployment decisions, in query order, each a dict of
        `DECISION_FIELDS` (NULL floats as nan, flags as bools)."""
        rows = self._db.execute(
            f"SELECT {', '.join(DECISION_FIELDS)} FROM deploy_decisions WHERE robot = ? "
            "ORDER BY query",
            (robot,),
        )
        out = []
        for row in rows:
            d = dict(zip(DECISION_FIELDS, row, strict=True))
            ok = (
                isinstance(d["query"], int)
                and d["considered"] in (0, 1)
                and d["deployed"] in (0, 1)
                and all(
                    d[f] is None or isinstance(d[f], (int, float))
                    for f in ("step", "lower_bound", "baseline", "ess")
                )
                and isinstance(d["reason"], str)
                and isinstance(d["direction"], str)
            )
            if not ok:  # a hand-edited or corrupt row: named
                raise ValueError(
                    f"{str(self.path)!r}: deploy decision {d['query']!r} of robot {robot!r} "
                    f"is not (integer query, 0/1 flags, numbers, text), got {d!r}"
                )
            d["considered"], d["deployed"] = bool(d["considered"]), bool(d["deployed"])
            for f in ("step", "lower_bound", "baseline", "ess"):
                d[f] = math.nan if d[f] is None else float(d[f])
            out.append(d)
        return out

    def deployments(self, robot: str) -> list[tuple[int, int, np.ndarray]]:
        """``robot``'s stored switches ``(n, query, theta)``, in order."""
        rows = self._db.execute(
            "SELECT n, query, theta FROM deployments WHERE robot = ? ORDER BY n", (robot,)
        )
        out = []
        for n, query, blob in rows:
            # a hand-edited or corrupt row: named, not a TypeError from deep inside numpy
            if (
                not isinstance(n, int)
                or not isinstance(query, int)
                or not isinstance(blob, bytes)
                or len(blob) % 8
            ):
                raise ValueError(
                    f"{str(self.path)!r}: deployment row {n!r} of robot {robot!r} is not "
                    f"(integer n, integer query, float64 bytes), got ({type(n).__name__}, "
                    f"{type(query).__name__}, {type(blob).__name__} of {len(blob) if isinstance(blob, bytes) else '?'} bytes)"
                )
            theta = _array(blob)
            assert theta is not None  # the column is NOT NULL
            out.append((n, query, theta))
        return out

    # ------------------------------------------------------------------ plumbing

    def _transaction(self) -> _Transaction:
        return _Transaction(self._db, self._checkpointer)

    def checkpoint(self) -> tuple[int, int]:
        """Copy the committed WAL pages into the database file now (a passive checkpoint).

        Returns:
            ``(wal_frames, checkpointed_frames)``: frames in the WAL, and how many of them are
            now in the database file (all of them unless another connection was reading or
            writing).
        """
        _busy, log, done = self._db.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
        return int(log), int(done)

    @property
    def background_checkpoints(self) -> int:
        """Checkpoints the background thread ran (0 without one)."""
        return 0 if self._checkpointer is None else self._checkpointer.done

    def close(self) -> None:
        """Stop the checkpoint thread and close the database (idempotent). A closed store's
        methods raise `sqlite3.ProgrammingError` ("Cannot operate on a closed database")."""
        if self._checkpointer is not None:
            self._checkpointer.stop()
            self._checkpointer = None
        self._db.close()  # closing a closed connection does nothing

    def __enter__(self) -> ArchiveStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Transaction:
    """``BEGIN IMMEDIATE`` ... ``COMMIT`` (``ROLLBACK`` on error); a commit tells the
    checkpointer there is something to copy."""

    def __init__(self, db: sqlite3.Connection, checkpointer: _Checkpointer | None) -> None:
        self._db = db
        self._checkpointer = checkpointer

    def __enter__(self) -> None:
        self._db.execute("BEGIN IMMEDIATE")

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is not None:
            self._db.execute("ROLLBACK")
            return
        self._db.execute("COMMIT")
        if self._checkpointer is not None:
            self._checkpointer.dirty = True


class _Checkpointer(threading.Thread):
    """Runs passive WAL checkpoints on its own connection, every ``period`` [s] after commits.

    The sqlite3 module releases the GIL while SQLite works, so the copying and fsyncing run
    beside the committing thread; a passive checkpoint never blocks writers (a busy database
    is left for the next period).
    """

    def __init__(self, path: Path, period: float) -> None:
        super().__init__(name=f"checkpoint:{path.name}", daemon=True)
        self._path = path
        self._period = period
        self._halt = threading.Event()
        self.dirty = False
        self.done = 0
        self.last_error = ""

    def run(self) -> None:
        db = sqlite3.connect(self._path, timeout=30.0, isolation_level=None)
        try:
            while not self._halt.wait(self._period):
                if not self.dirty:
                    continue
                self.dirty = False
                try:
                    db.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
                    self.done += 1
                except sqlite3.Error as err:  # e.g. the file went away: retried next period
                    self.last_error = str(err)
        finally:
            db.close()

    def stop(self) -> None:
        self._halt.set()
        self.join()


_JSON_ENCODER: Final = msgspec.json.Encoder()
_NAN: Final = msgspec.Raw(b"NaN")
_POS_INF: Final = msgspec.Raw(b"Infinity")
_NEG_INF: Final = msgspec.Raw(b"-Infinity")


def _peek(path: str | Path, sql: str, args: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
    """Rows of ``sql`` on the archive at ``path``, opened read-only beside the process writing
    it ([] while the file or its tables are not there yet, or it is busy)."""
    if not Path(path).exists():
        return []
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=1.0)
        try:
            return con.execute(sql, args).fetchall()
        finally:
            con.close()
    except sqlite3.Error:
        return []


def peek_answers(path: str | Path) -> dict[str, int]:
    """Answers per robot stored so far in the archive at ``path``, read without opening it as a
    store (another process may be writing it; {} while there is none)."""
    q = "SELECT robot, COUNT(*) FROM events WHERE kind = 'answer' GROUP BY robot"
    return {str(r): int(n) for r, n in _peek(path, q)}


def peek_metrics(path: str | Path, robot: str, after: int = 0) -> list[dict[str, Any]]:
    """``robot``'s metrics rows after its ``after``-th answer in the archive at ``path``, in
    query order, read as `peek_answers` reads."""
    q = "SELECT row FROM metrics WHERE robot = ? AND query > ? ORDER BY query"
    return [json.loads(row) for (row,) in _peek(path, q, (robot, int(after)))]


def metrics_json(row: dict[str, Any]) -> str:
    """JSON text of a flat metrics row, as `json.loads` reads it back (``NaN`` and ``Infinity``
    as `json.dumps` writes them).

    msgspec's encoder (about a tenth of `json.dumps`'s time) with the non-finite floats, which
    it would write as ``null``, spliced in verbatim; anything it cannot encode goes through
    `json.dumps`, which then decides.
    """
    fixed = None
    for k, v in row.items():
        if isinstance(v, float) and v - v != 0.0:  # NaN or +-inf
            if fixed is None:
                fixed = dict(row)
            fixed[k] = _NAN if v != v else (_POS_INF if v > 0 else _NEG_INF)
    try:
        return _JSON_ENCODER.encode(row if fixed is None else fixed).decode()
    except TypeError:
        return json.dumps(row)


def _add_missing_columns(db: sqlite3.Connection) -> None:
    """Bring an archive written before the ``calibration`` column up to the current schema."""
    columns = {row[1] for row in db.execute("PRAGMA table_info(events)")}
    if "calibration" not in columns:
        db.execute(
            "ALTER TABLE events ADD COLUMN calibration INTEGER NOT NULL DEFAULT 0 "
            "CHECK (calibration IN (0, 1))"
        )


def _check(ev: StoredEvent) -> None:
    if ev.kind not in ("answer", "gossip"):
        raise ValueError(f"kind must be 'answer' or 'gossip', got {ev.kind!r}")
    if ev.verdict not in ("a", "b", "tie", "skip"):
        raise ValueError(f"verdict must be one of a, b, tie, skip, got {ev.verdict!r}")
    if not 0.0 < float(ev.weight) <= 1.0:
        raise ValueError(f"weight must be in (0, 1], got {ev.weight!r}")


def answer_event(
    robot: str,
    query_id: str,
    teacher: str,
    verdict: str,
    a_phi: np.ndarray,
    b_phi: np.ndarray,
    a_theta: np.ndarray | None,
    b_theta: np.ndarray | None,
    a_demo: bytes | None,
    b_demo: bytes | None,
    at: float,
    calibration: bool = False,
) -> StoredEvent:
    """The `StoredEvent` of a teacher's answer to ``robot``'s own query (weight 1, not stored).

    Equal to ``StoredEvent(robot, "answer", query_id, robot, teacher, verdict, 1.0, None, ...)``
    without the frozen dataclass's field-by-field ``__init__`` (2.4 us; this is 0.5 us).
    """
    ev = object.__new__(StoredEvent)
    ev.__dict__.update(
        robot=robot,
        kind="answer",
        query_id=query_id,
        source=robot,
        teacher=teacher,
        verdict=verdict,
        weight=1.0,
        competence=None,
        a_phi=a_phi,
        b_phi=b_phi,
        a_theta=a_theta,
        b_theta=b_theta,
        a_demo=a_demo,
        b_demo=b_demo,
        at=at,
        calibration=calibration,
        seq=-1,
    )
    return ev


def _with_seq(ev: StoredEvent, seq: int) -> StoredEvent:
    # a copy of a frozen dataclass without re-running __init__ field by field (5 us per event)
    out = object.__new__(StoredEvent)
    out.__dict__.update(ev.__dict__)
    out.__dict__["seq"] = seq
    return out
