"""The job table and the job files of the planning service, in its data folder.

Layout of DIR::

    jobs.sqlite            the job table and its event log (SQLite, WAL, synchronous FULL)
    packages/<id>.ppgp     each job's upload package, as uploaded
    results/<id>.json      each finished job's grasps.json, written by its worker

Every file is written atomically (a temporary file, then a rename) and before the row that
names it is committed, so a crash at any instant leaves a consistent folder: a job row always
has its package; a package without a row (a crash between the two) is removed at start.

States: ``queued`` -> ``running`` -> ``done`` | ``failed``; DELETE removes a job whatever its
state. A job found ``running`` at start (the server was killed while a worker planned it) is
queued again (:meth:`JobStore.recover`) and planned from the start; its result is recorded
once, by the attempt that finishes (:meth:`JobStore.finish` only moves a job that is running
under that attempt). The event log records ``submitted``, ``started``, ``requeued``, ``done``
and ``failed`` per job and attempt, so "every job finished exactly once" can be checked.

A job belongs to the token name that submitted it; every query here takes that owner, so one
token can neither see nor touch another's jobs.
"""

from __future__ import annotations

import json
import os
import sqlite3
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from planner.errors import PpgpError
from planner.jsonio import write_bytes_atomic

ACTIVE = ("queued", "running")
STATES = ("queued", "running", "done", "failed")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    owner TEXT NOT NULL,
    idempotency_key TEXT,
    request_sha256 TEXT NOT NULL,
    package_sha256 TEXT NOT NULL,
    request TEXT NOT NULL,
    poses_total INTEGER NOT NULL,
    state TEXT NOT NULL,
    attempts INTEGER NOT NULL DEFAULT 0,
    created REAL NOT NULL,
    started REAL,
    finished REAL,
    error TEXT,
    grasps_sha256 TEXT,
    UNIQUE (owner, idempotency_key)
);
CREATE INDEX IF NOT EXISTS jobs_state ON jobs (state, seq);
CREATE TABLE IF NOT EXISTS events (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    job TEXT NOT NULL,
    event TEXT NOT NULL,
    attempt INTEGER NOT NULL,
    time REAL NOT NULL
);
"""


@dataclass(frozen=True)
class Job:
    """One row of the job table (times are Unix seconds; ``request`` the planning request)."""

    id: str
    owner: str
    idempotency_key: str | None
    request_sha256: str
    package_sha256: str
    request: dict
    poses_total: int
    state: str
    attempts: int
    created: float
    started: float | None
    finished: float | None
    error: str | None
    grasps_sha256: str | None


class QueueFull(Exception):
    """A submission over a queue bound: ``scope`` is ``"token"`` or ``"server"``."""

    def __init__(self, scope: str, limit: int) -> None:
        super().__init__(scope)
        self.scope, self.limit = scope, limit


class KeyReused(Exception):
    """An Idempotency-Key sent again with a different upload or parameters."""


_COLUMNS = ("id, owner, idempotency_key, request_sha256, package_sha256, request, poses_total, "
            "state, attempts, created, started, finished, error, grasps_sha256")


def _job(row) -> Job:
    values = list(row)
    values[5] = json.loads(values[5])
    return Job(*values)


class JobStore:
    """The job table and job files under ``folder`` (made if missing); thread-safe."""

    def __init__(self, folder: str | os.PathLike) -> None:
        self.folder = Path(folder)
        try:
            for sub in ("packages", "results"):
                (self.folder / sub).mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(self.folder / "jobs.sqlite", check_same_thread=False,
                                       isolation_level=None, timeout=30.0)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.executescript(_SCHEMA)
        except (OSError, sqlite3.Error) as err:
            raise PpgpError(f"cannot keep jobs in {self.folder}: "
                            f"{' '.join(str(err).split())}") from None
        self._lock = threading.RLock()

    # ------------------------------------------------------------------------------ files

    def package_path(self, job_id: str) -> Path:
        return self.folder / "packages" / f"{job_id}.ppgp"

    def result_path(self, job_id: str) -> Path:
        return self.folder / "results" / f"{job_id}.json"

    # ------------------------------------------------------------------------------ rows

    def _event(self, job_id: str, event: str, attempt: int) -> None:
        self._db.execute("INSERT INTO events (job, event, attempt, time) VALUES (?, ?, ?, ?)",
                         (job_id, event, attempt, time.time()))

    def _one(self, where: str, args: tuple) -> Job | None:
        row = self._db.execute(f"SELECT {_COLUMNS} FROM jobs WHERE {where}", args).fetchone()
        return None if row is None else _job(row)

    def get(self, owner: str, job_id: str) -> Job | None:
        """The job ``job_id`` if ``owner`` submitted it, else None."""
        with self._lock:
            return self._one("id = ? AND owner = ?", (job_id, owner))

    def submit(self, owner: str, key: str | None, request_sha256: str, package: bytes,
               package_sha256: str, request: dict, poses_total: int, per_owner: int,
               total: int) -> tuple[Job, bool]:
        """Queue a job, or find the one ``key`` made: (job, created). QueueFull when
        ``owner`` has ``per_owner`` active jobs or the server ``total``; KeyReused when
        ``key`` made a job of another request."""
        with self._lock:
            if key is not None:
                found = self._one("owner = ? AND idempotency_key = ?", (owner, key))
                if found is not None:
                    if found.request_sha256 != request_sha256:
                        raise KeyReused(key)
                    return found, False
            marks = ",".join("?" * len(ACTIVE))
            mine, = self._db.execute(f"SELECT COUNT(*) FROM jobs WHERE owner = ? AND state IN "
                                     f"({marks})", (owner, *ACTIVE)).fetchone()
            if mine >= per_owner:
                raise QueueFull("token", per_owner)
            everyone, = self._db.execute(f"SELECT COUNT(*) FROM jobs WHERE state IN ({marks})",
                                         ACTIVE).fetchone()
            if everyone >= total:
                raise QueueFull("server", total)
            job_id = uuid.uuid4().hex
            write_bytes_atomic(self.package_path(job_id), package)
            with self._db:
                self._db.execute("BEGIN IMMEDIATE")
                self._db.execute(
                    "INSERT INTO jobs (id, owner, idempotency_key, request_sha256, "
                    "package_sha256, request, poses_total, state, created) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?, 'queued', ?)",
                    (job_id, owner, key, request_sha256, package_sha256,
                     json.dumps(request, allow_nan=False), poses_total, time.time()))
                self._event(job_id, "submitted", 0)
            return self._one("id = ?", (job_id,)), True

    def claim(self) -> Job | None:
        """The oldest queued job, now running under a new attempt; None if none is queued."""
        with self._lock, self._db:
            self._db.execute("BEGIN IMMEDIATE")
            row = self._db.execute("SELECT id, attempts FROM jobs WHERE state = 'queued' "
                                   "ORDER BY seq LIMIT 1").fetchone()
            if row is None:
                return None
            job_id, attempt = row[0], row[1] + 1
            self._db.execute("UPDATE jobs SET state = 'running', attempts = ?, started = ? "
                             "WHERE id = ?", (attempt, time.time(), job_id))
            self._event(job_id, "started", attempt)
            return self._one("id = ?", (job_id,))

    def _close(self, job: Job, state: str, error: str | None, sha: str | None) -> bool:
        with self._lock, self._db:
            self._db.execute("BEGIN IMMEDIATE")
            moved = self._db.execute(
                "UPDATE jobs SET state = ?, finished = ?, error = ?, grasps_sha256 = ? "
                "WHERE id = ? AND state = 'running' AND attempts = ?",
                (state, time.time(), error, sha, job.id, job.attempts)).rowcount
            if moved:
                self._event(job.id, state, job.attempts)
            return bool(moved)

    def finish(self, job: Job, grasps_sha256: str) -> bool:
        """Record attempt ``job.attempts`` as done (its result file written); False if the job
        is gone or no longer runs under that attempt."""
        return self._close(job, "done", None, grasps_sha256)

    def fail(self, job: Job, error: str) -> bool:
        """Record attempt ``job.attempts`` as failed with a one-line ``error``."""
        return self._close(job, "failed", error, None)

    def delete(self, owner: str, job_id: str) -> bool:
        """Remove ``owner``'s job ``job_id``: its row, events and files. False if not found."""
        with self._lock:
            with self._db:
                self._db.execute("BEGIN IMMEDIATE")
                gone = self._db.execute("DELETE FROM jobs WHERE id = ? AND owner = ?",
                                        (job_id, owner)).rowcount
                if gone:
                    self._db.execute("DELETE FROM events WHERE job = ?", (job_id,))
            if gone:
                self.package_path(job_id).unlink(missing_ok=True)
                self.result_path(job_id).unlink(missing_ok=True)
            return bool(gone)

    def recover(self) -> int:
        """At start: queue again every job left running, and remove files no row names
        (an upload or a result cut off by a crash). Returns the number of jobs queued again."""
        with self._lock:
            with self._db:
                self._db.execute("BEGIN IMMEDIATE")
                running = self._db.execute(
                    "SELECT id, attempts FROM jobs WHERE state = 'running'").fetchall()
                for job_id, attempt in running:
                    self._event(job_id, "requeued", attempt)
                self._db.execute("UPDATE jobs SET state = 'queued', started = NULL "
                                 "WHERE state = 'running'")
            ids = {row[0] for row in self._db.execute("SELECT id FROM jobs")}
            done = {row[0] for row in self._db.execute("SELECT id FROM jobs WHERE state = 'done'")}
            for path in (self.folder / "packages").iterdir():
                if path.suffix != ".ppgp" or path.stem not in ids:
                    path.unlink()
            for path in (self.folder / "results").iterdir():
                if path.suffix != ".json" or path.stem not in done:
                    path.unlink()
            return len(running)

    def counts(self) -> dict[str, int]:
        """Jobs per state, over every owner."""
        with self._lock:
            rows = self._db.execute("SELECT state, COUNT(*) FROM jobs GROUP BY state").fetchall()
        return {state: dict(rows).get(state, 0) for state in STATES}

    def events(self, job_id: str) -> list[tuple[str, int]]:
        """The (event, attempt) log of a job, oldest first."""
        with self._lock:
            return [tuple(r) for r in self._db.execute(
                "SELECT event, attempt FROM events WHERE job = ? ORDER BY seq", (job_id,))]

    def recent_seconds(self, count: int = 20) -> float | None:
        """Mean run time (s) of the last ``count`` finished jobs, None before the first."""
        with self._lock:
            row = self._db.execute(
                "SELECT AVG(finished - started) FROM (SELECT finished, started FROM jobs "
                "WHERE state IN ('done', 'failed') AND started IS NOT NULL "
                "ORDER BY finished DESC LIMIT ?)", (count,)).fetchone()
        return row[0]

    def close(self) -> None:
        with self._lock:
            self._db.close()
