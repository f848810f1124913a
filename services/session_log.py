"""The planner's durable session log: every solve request, candidate and critique, on disk before
it is acknowledged or acted on, so that a planner restarted with the same id resumes its sessions.

One SQLite database per planner (`sessions.sqlite` in its state folder) in WAL mode with
`synchronous=FULL`: each write is one transaction whose commit is fsynced before the call
returns, so a `kill -9` (or a power cut) loses nothing that was acknowledged. SQLite rather than
an append-only file of our own: its WAL already frames, checksums and truncates a torn last
write; sessions, their steps and the maps they share are indexed rows; and compaction is a
DELETE, not a rewrite of the file. Maps (problem and observation, ~0.7 MB) are stored once per
content digest and shared by the sessions on them.

A session is deterministic given its request, its world's problem and map, and the critiques it
got, so the log holds what is needed to replay it (`services.session_run`), and the candidates'
digests to check the replay against.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import sqlite3
import threading
from dataclasses import dataclass, field
from pathlib import Path

#: the database file in a planner's state folder
DATABASE = "sessions.sqlite"
#: the file a running planner holds locked, so that two cannot serve one log
LOCK = "planner.lock"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS blobs (digest TEXT PRIMARY KEY, data BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS sessions (
    sid TEXT PRIMARY KEY,
    request BLOB NOT NULL,
    problem TEXT NOT NULL REFERENCES blobs (digest),
    observation TEXT NOT NULL REFERENCES blobs (digest),
    started REAL NOT NULL,
    finished REAL,
    result BLOB
);
CREATE TABLE IF NOT EXISTS steps (
    sid TEXT NOT NULL REFERENCES sessions (sid),
    iteration INTEGER NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('candidate', 'critique')),
    digest TEXT NOT NULL,
    payload BLOB NOT NULL,
    PRIMARY KEY (sid, iteration, kind)
);
"""


class LogBusyError(RuntimeError):
    """Another process serves this planner's log."""


def blob_digest(data: bytes) -> str:
    """The content digest a blob is stored under."""
    return hashlib.sha256(data).hexdigest()


@dataclass
class LoggedSession:
    """A session as the log holds it."""

    sid: str
    #: the encoded SolveRequest (defaults filled in)
    request: bytes
    #: the encoded ProblemMsg and Observation the session was admitted with
    problem: bytes
    observation: bytes
    #: Unix time of the request, s
    started: float
    #: Unix time of the end, s, or None while unfinished
    finished: float | None = None
    #: the encoded ResultMsg, or None while unfinished
    result: bytes | None = None
    #: digest of each candidate sent, by iteration
    candidates: dict[int, str] = field(default_factory=dict)
    #: the encoded CritiqueMsg taken for each iteration
    critiques: dict[int, bytes] = field(default_factory=dict)


class PlannerLog:
    """The session log of one planner, held exclusively while it is open."""

    def __init__(self, folder: Path) -> None:
        """Open (or create) the log in folder; LogBusyError if another process holds it."""
        folder.mkdir(parents=True, exist_ok=True)
        self.folder = folder
        self._lockfile = open(folder / LOCK, "a+")  # noqa: SIM115 (held while the log is open)
        try:
            fcntl.flock(self._lockfile, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lockfile.seek(0)
            holder = self._lockfile.read().strip() or "unknown"
            self._lockfile.close()
            raise LogBusyError(
                f"the session log in {folder} is held by another planner (pid {holder}); "
                "give this one another --id or --state-dir"
            ) from None
        self._lockfile.seek(0)
        self._lockfile.truncate()
        self._lockfile.write(str(os.getpid()))
        self._lockfile.flush()
        self._lock = threading.Lock()
        self._db = sqlite3.connect(folder / DATABASE, isolation_level=None, check_same_thread=False)
        self._db.execute("PRAGMA auto_vacuum = INCREMENTAL")  # takes effect on a new file only
        self._db.execute("PRAGMA journal_mode = WAL")
        self._db.execute("PRAGMA synchronous = FULL")
        self._db.execute("PRAGMA foreign_keys = ON")
        self._db.executescript(_SCHEMA)

    def close(self) -> None:
        """Checkpoint and close the database, release the folder."""
        with self._lock:
            self._db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            self._db.close()
        self._lockfile.close()

    def _write(self, *statements: tuple[str, tuple]) -> None:
        """Run statements as one transaction, committed (and fsynced) before returning."""
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                for sql, params in statements:
                    self._db.execute(sql, params)
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    def next_number(self) -> int:
        """The next session number of this planner (never reused, compaction or not)."""
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            row = self._db.execute("SELECT value FROM meta WHERE key = 'sessions'").fetchone()
            number = (row[0] if row else 0) + 1
            self._db.execute(
                "INSERT OR REPLACE INTO meta (key, value) VALUES ('sessions', ?)", (number,)
            )
            self._db.execute("COMMIT")
        return number

    def start(
        self, sid: str, request: bytes, problem: bytes, observation: bytes, started: float
    ) -> None:
        """Log an admitted session with its request and maps."""
        blob = "INSERT OR IGNORE INTO blobs (digest, data) VALUES (?, ?)"
        p, o = blob_digest(problem), blob_digest(observation)
        self._write(
            (blob, (p, problem)),
            (blob, (o, observation)),
            (
                "INSERT INTO sessions (sid, request, problem, observation, started) "
                "VALUES (?, ?, ?, ?, ?)",
                (sid, request, p, o, started),
            ),
        )

    def step(self, sid: str, iteration: int, kind: str, digest: str, payload: bytes) -> None:
        """Log a candidate about to be sent or a critique about to be acted on."""
        self._write(
            (
                "INSERT OR REPLACE INTO steps (sid, iteration, kind, digest, payload) "
                "VALUES (?, ?, ?, ?, ?)",
                (sid, iteration, kind, digest, payload),
            )
        )

    def finish(self, sid: str, result: bytes, finished: float) -> None:
        """Log a session's end with its encoded result."""
        self._write(
            ("UPDATE sessions SET finished = ?, result = ? WHERE sid = ?", (finished, result, sid))
        )

    def sessions(self) -> list[LoggedSession]:
        """Every session in the log with its steps, oldest first."""
        with self._lock:
            rows = self._db.execute(
                "SELECT sid, request, problem, observation, started, finished, result "
                "FROM sessions ORDER BY started"
            ).fetchall()
            blobs = dict(self._db.execute("SELECT digest, data FROM blobs").fetchall())
            steps = self._db.execute(
                "SELECT sid, iteration, kind, digest, payload FROM steps"
            ).fetchall()
        # sessions on one map share one copy of it
        found = {
            sid: LoggedSession(sid, request, blobs[p], blobs[o], started, finished, result)
            for sid, request, p, o, started, finished, result in rows
        }
        for sid, iteration, kind, digest, payload in steps:
            logged = found[sid]
            if kind == "candidate":
                logged.candidates[iteration] = digest
            else:
                logged.critiques[iteration] = payload
        return list(found.values())

    def compact(self, before: float) -> int:
        """Forget the sessions that finished before `before` (Unix s) and the maps no session
        uses any more; how many sessions were forgotten."""
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            old = "SELECT sid FROM sessions WHERE finished IS NOT NULL AND finished < ?"
            self._db.execute(f"DELETE FROM steps WHERE sid IN ({old})", (before,))
            gone = self._db.execute(
                "DELETE FROM sessions WHERE finished IS NOT NULL AND finished < ?", (before,)
            ).rowcount
            self._db.execute(
                "DELETE FROM blobs WHERE digest NOT IN (SELECT problem FROM sessions) "
                "AND digest NOT IN (SELECT observation FROM sessions)"
            )
            self._db.execute("COMMIT")
            if gone:
                self._db.execute("PRAGMA incremental_vacuum")
        return gone
