"""Durable job records (SQLite, WAL) and result files (written atomically) in one data directory.

Layout of ``data_dir``::

    jobs.sqlite3              job / mesh / sweep records, and each job's recent changes
    requests/<id>.json        the validated request of a job, canonical JSON
    results/<id>.npz          the solution document (shared.documents.document_files NPZ encoding)
    meshes/<id>.npz           uploaded mesh documents
    cancel/<id>               a cancel flag seen by local workers between load steps
    checkpoints/<id>.npz      the partial solution of a running job (resumed after a crash)

Every file name is a server-made id checked by :func:`check_id`; no client-supplied text ever
becomes a path (issue 5, "Safety"). A result file is renamed into place *before* the record says
``succeeded``, so a crash (even SIGKILL) can leave a finished file with a stale record, which
:meth:`JobStore.recover` repairs, but never a ``succeeded`` record without its file.
"""

from __future__ import annotations

import json
import os
import sqlite3
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from .files import check_id, new_id, write_atomic
from .job import ACTIVE, STATES, Job, job_of
from .schema import JOURNAL_KEEP, SCHEMA

__all__ = ["ACTIVE", "JOURNAL_KEEP", "STATES", "Job", "JobStore", "check_id", "new_id", "write_atomic"]


class JobStore:
    """Job records in ``data_dir/jobs.sqlite3`` plus the files beside it; thread-safe.

    Writes go through one connection guarded by a lock (the service is the only writer);
    reads use a connection per thread, so in WAL mode a status request never waits for a
    write. ``synchronous=NORMAL`` with WAL: a commit survives a crash or SIGKILL of the
    process (the WAL is in the OS), only a power cut may lose the last commits; a fsync per
    progress report would make status requests wait on the disk.
    """

    def __init__(self, data_dir: str | Path) -> None:
        self.root = Path(data_dir)
        for sub in ("requests", "results", "meshes", "cancel", "checkpoints"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        # Held by intake.submit across "find an identical job, else create one" (de-duplication).
        self.submit_lock = threading.Lock()
        self._readers = threading.local()
        self._all: list[sqlite3.Connection] = []
        self._db = self._connect()
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.executescript(SCHEMA)
        columns = {r["name"] for r in self._db.execute("PRAGMA table_info(jobs)")}
        if "compute_id" not in columns:  # a database made before issue 26
            self._db.execute("ALTER TABLE jobs ADD COLUMN compute_id TEXT")
        # the solve a record follows, as every "coalesce(compute_id, id)=?" query spells it
        self._db.execute("CREATE INDEX IF NOT EXISTS jobs_solve ON jobs (coalesce(compute_id, id))")

    def _connect(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.root / "jobs.sqlite3", check_same_thread=False, isolation_level=None)
        db.row_factory = sqlite3.Row
        db.execute("PRAGMA busy_timeout=10000")
        db.execute("PRAGMA synchronous=NORMAL")
        self._all.append(db)
        return db

    def _read(self, sql: str, args: tuple[Any, ...] = ()) -> sqlite3.Cursor:
        db = getattr(self._readers, "db", None)
        if db is None:
            with self._lock:
                db = self._readers.db = self._connect()
        return db.execute(sql, args)

    def close(self) -> None:
        with self._lock:
            for db in self._all:
                db.close()

    # ------------------------------------------------------------------ paths (ids only)
    def request_path(self, job_id: str) -> Path:
        return self.root / "requests" / f"{check_id(job_id)}.json"

    def result_path(self, job_id: str) -> Path:
        return self.root / "results" / f"{check_id(job_id)}.npz"

    def mesh_path(self, mesh_id: str) -> Path:
        return self.root / "meshes" / f"{check_id(mesh_id)}.npz"

    def cancel_path(self, job_id: str) -> Path:
        return self.root / "cancel" / check_id(job_id)

    def checkpoint_path(self, job_id: str) -> Path:
        return self.root / "checkpoints" / f"{check_id(job_id)}.npz"

    # ------------------------------------------------------------------ jobs
    def _exec(self, sql: str, args: tuple[Any, ...] = ()) -> sqlite3.Cursor:
        with self._lock:
            return self._db.execute(sql, args)

    def create_job(
        self,
        request_json: bytes,
        request_hash: str,
        *,
        group_id: str | None = None,
        parameters: dict[str, Any] | None = None,
    ) -> Job:
        """Store the request file, then a ``queued`` record (file first: a record never dangles)."""
        job_id = new_id()
        write_atomic(self.request_path(job_id), request_json)
        self._exec(
            "INSERT INTO jobs (id, group_id, state, request_hash, created, parameters) VALUES (?,?,?,?,?,?)",
            (
                job_id,
                group_id,
                "queued",
                request_hash,
                time.time(),
                None if parameters is None else json.dumps(parameters),
            ),
        )
        return self.get(job_id)  # type: ignore[return-value]

    def reuse_job(
        self,
        source: Job,
        request_json: bytes,
        *,
        group_id: str | None = None,
        parameters: dict[str, Any] | None = None,
    ) -> Job:
        """A new ``succeeded`` job sharing ``source``'s result (hard link, or a copy)."""
        job_id = new_id()
        write_atomic(self.request_path(job_id), request_json)
        target = self.result_path(job_id)
        try:
            os.link(self.result_path(source.id), target)
        except OSError:
            write_atomic(target, self.result_path(source.id).read_bytes())
        now = time.time()
        self._exec(
            "INSERT INTO jobs (id, group_id, state, request_hash, created, started, finished, progress,"
            " reused_from, parameters, note) VALUES (?,?,?,?,?,?,?,?,?,?,?)",
            (
                job_id,
                group_id,
                "succeeded",
                source.request_hash,
                now,
                now,
                now,
                None if source.progress is None else json.dumps(source.progress),
                source.id,
                None if parameters is None else json.dumps(parameters),
                f"identical request: reused the result of job {source.id}",
            ),
        )
        return self.get(job_id)  # type: ignore[return-value]

    def join_job(self, source: Job, request_json: bytes, *, parameters: dict[str, Any] | None = None) -> Job:
        """A new record following ``source``'s active solve: its own id, request and metadata.

        Issue 26: an identical submission used to get the first one's id, so either client's
        DELETE cancelled both. Now each submission is a subscription to one computation
        (:attr:`Job.computation`); progress and the outcome reach every subscriber.
        """
        job_id = new_id()
        write_atomic(self.request_path(job_id), request_json)
        self._exec(
            "INSERT INTO jobs (id, state, request_hash, created, started, progress, attempts, parameters,"
            " note, compute_id) VALUES (?,?,?,?,?,?,?,?,?,?)",
            (
                job_id,
                source.state,
                source.request_hash,
                time.time(),
                source.started,
                None if source.progress is None else json.dumps(source.progress),
                source.attempts,
                None if parameters is None else json.dumps(parameters),
                f"identical request: shares the solve of job {source.computation}",
                source.computation,
            ),
        )
        return self.get(job_id)  # type: ignore[return-value]

    def sharers(self, computation: str) -> list[Job]:
        """The active records following the solve ``computation`` (oldest first)."""
        rows = self._read(
            "SELECT * FROM jobs WHERE coalesce(compute_id, id)=? AND state IN ('queued','running')"
            " ORDER BY created, id",
            (check_id(computation),),
        ).fetchall()
        return [job_of(r) for r in rows]

    def get(self, job_id: str) -> Job | None:
        row = self._read("SELECT * FROM jobs WHERE id=?", (check_id(job_id),)).fetchone()
        return None if row is None else job_of(row)

    def changes(self, job_id: str, after_seq: int) -> list[Job]:
        """The job's recorded states after ``after_seq`` (oldest first), as :class:`Job` records.

        Fields that the journal does not keep (request hash, parameters, ...) are the current
        record's; at most the last :data:`JOURNAL_KEEP` changes are kept.
        """
        current = self.get(job_id)
        if current is None:
            return []
        rows = self._read(
            "SELECT * FROM job_changes WHERE job_id=? AND seq>? ORDER BY seq", (job_id, int(after_seq))
        ).fetchall()
        out = []
        for r in rows:
            d = dict(r)
            out.append(
                replace(
                    current,
                    seq=d["seq"],
                    state=d["state"],
                    started=d["started"],
                    finished=d["finished"],
                    progress=None if d["progress"] is None else json.loads(d["progress"]),
                    failure=None if d["failure"] is None else json.loads(d["failure"]),
                    attempts=d["attempts"],
                    note=d["note"],
                    cancel_requested=bool(d["cancel_requested"]),
                )
            )
        return out

    def jobs(self, *, states: tuple[str, ...] = STATES, group_id: str | None = None) -> list[Job]:
        marks = ",".join("?" * len(states))
        sql = f"SELECT * FROM jobs WHERE state IN ({marks})"
        args: tuple[Any, ...] = tuple(states)
        if group_id is not None:
            sql += " AND group_id=?"
            args += (group_id,)
        return [job_of(r) for r in self._read(sql + " ORDER BY created, id", args).fetchall()]

    def recent(self, states: tuple[str, ...], limit: int) -> list[Job]:
        """The ``limit`` most recently created jobs in ``states``, newest first."""
        marks = ",".join("?" * len(states))
        rows = self._read(
            f"SELECT * FROM jobs WHERE state IN ({marks}) ORDER BY created DESC, id LIMIT ?", (*states, limit)
        ).fetchall()
        return [job_of(r) for r in rows]

    def count(self, state: str) -> int:
        return int(self._read("SELECT count(*) FROM jobs WHERE state=?", (state,)).fetchone()[0])

    def find_succeeded(self, request_hash: str) -> Job | None:
        row = self._read(
            "SELECT * FROM jobs WHERE request_hash=? AND state='succeeded' ORDER BY finished LIMIT 1",
            (request_hash,),
        ).fetchone()
        if row is None or not self.result_path(row["id"]).exists():
            return None
        return job_of(row)

    def find_active(self, request_hash: str) -> Job | None:
        """The oldest queued or running job with this request hash, not asked to cancel."""
        row = self._read(
            "SELECT * FROM jobs WHERE request_hash=? AND state IN ('queued','running') "
            "AND cancel_requested=0 AND group_id IS NULL ORDER BY created LIMIT 1",
            (request_hash,),
        ).fetchone()
        return None if row is None else job_of(row)

    def mark_running(self, job_id: str) -> None:
        self._exec(
            "UPDATE jobs SET state='running', started=coalesce(started, ?), seq=seq+1 "
            "WHERE coalesce(compute_id, id)=? AND state='queued'",
            (time.time(), job_id),
        )

    def set_progress(self, job_id: str, progress: dict[str, Any]) -> None:
        """Record progress of an active job (terminal records are never overwritten)."""
        self.set_progress_many({job_id: progress})

    def set_progress_many(self, updates: dict[str, dict[str, Any]]) -> None:
        """Several jobs' progress in one transaction (the runner batches reports)."""
        now = time.time()
        rows = [(json.dumps(p), now, j) for j, p in updates.items()]
        with self._lock:
            self._db.execute("BEGIN")
            try:
                self._db.executemany(
                    "UPDATE jobs SET progress=?, state='running', started=coalesce(started, ?), "
                    "seq=seq+1 WHERE coalesce(compute_id, id)=? AND state IN ('queued','running')",
                    rows,
                )
            finally:
                self._db.execute("COMMIT")

    def finish(
        self,
        job_id: str,
        state: str,
        *,
        result: bytes | None = None,
        failure: dict[str, Any] | None = None,
        progress: dict[str, Any] | None = None,
    ) -> None:
        """End the solve ``job_id``: every record following it gets the terminal state.

        The result file (if any) is written atomically for the first active record and hard
        linked for the others, then the states are set in one transaction; a record already
        final (a subscriber that cancelled) keeps its state. Without ``result``, a
        ``succeeded`` solve links the result file a record already has (after a crash).
        """
        if state not in ("succeeded", "failed", "cancelled"):
            raise ValueError(f"not a terminal state: {state!r}")
        sharers = self.sharers(job_id)
        if result is None and state == "succeeded":
            have = [j for j in sharers if self.result_path(j.id).exists()]
            source = self.result_path(have[0].id) if have else None
        else:
            source = None
        for job in sharers:
            target = self.result_path(job.id)
            if result is not None and source is None:
                write_atomic(target, result)
                source = target
            elif source is not None and source != target:
                self._link(source, target)
        with self._lock:
            self._db.execute("BEGIN")
            try:
                self._db.execute(
                    "UPDATE jobs SET state=?, failure=?, finished=?, progress=coalesce(?, progress),"
                    " seq=seq+1 WHERE coalesce(compute_id, id)=? AND state IN ('queued','running')",
                    (
                        state,
                        None if failure is None else json.dumps(failure),
                        time.time(),
                        None if progress is None else json.dumps(progress),
                        job_id,
                    ),
                )
            finally:
                self._db.execute("COMMIT")
        self.cancel_path(job_id).unlink(missing_ok=True)
        self.checkpoint_path(job_id).unlink(missing_ok=True)
        if self.get(job_id) is None:  # the first subscriber's record was deleted meanwhile
            self.request_path(job_id).unlink(missing_ok=True)

    def leave(self, job_id: str, message: str) -> None:
        """Cancel one subscriber's record (others still follow its solve, which goes on)."""
        self._exec(
            "UPDATE jobs SET state='cancelled', cancel_requested=1, failure=?, finished=?, seq=seq+1"
            " WHERE id=? AND state IN ('queued','running')",
            (json.dumps({"reason": "cancelled", "message": message}), time.time(), job_id),
        )

    def _link(self, source: Path, target: Path) -> None:
        try:
            os.link(source, target)
        except FileExistsError:
            pass
        except OSError:
            write_atomic(target, source.read_bytes())

    def requeue(self, job_id: str, note: str) -> None:
        """Put an active job back to ``queued`` for another attempt (its checkpoint is kept)."""
        self._exec(
            "UPDATE jobs SET state='queued', attempts=attempts+1, note=?, seq=seq+1"
            " WHERE coalesce(compute_id, id)=? AND state IN ('queued','running')",
            (note, job_id),
        )

    def note_attempt(self, job_id: str, note: str) -> None:
        """Count another attempt of the active solve ``job_id`` (the cluster re-ran it)."""
        self._exec(
            "UPDATE jobs SET attempts=attempts+1, note=?, seq=seq+1"
            " WHERE coalesce(compute_id, id)=? AND state IN ('queued','running')",
            (note, job_id),
        )

    def request_cancel(self, job_id: str) -> None:
        """Flag every record of the solve ``job_id`` and raise its cancel flag for the worker."""
        self.cancel_path(job_id).touch()
        self._exec(
            "UPDATE jobs SET cancel_requested=1, seq=seq+1 WHERE coalesce(compute_id, id)=?"
            " AND (state IN ('queued','running') OR id=?)",
            (job_id, job_id),
        )

    def delete(self, job_id: str) -> None:
        """Remove a finished job's record and files (a solve others still follow keeps its own)."""
        self._exec("DELETE FROM jobs WHERE id=?", (job_id,))
        paths = [self.result_path(job_id)]
        if not self.sharers(job_id):
            paths += [self.request_path(job_id), self.cancel_path(job_id), self.checkpoint_path(job_id)]
        for path in paths:
            path.unlink(missing_ok=True)

    def recover(self) -> list[Job]:
        """After a restart: repair records, re-queue jobs that were running, return the jobs to run.

        A job whose result file exists but whose record is still active finished just before
        the crash; it becomes ``succeeded``. A cancel requested before the crash is honoured.
        """
        solves: dict[str, list[Job]] = {}
        for job in self.jobs(states=ACTIVE):
            solves.setdefault(job.computation, []).append(job)
        for solve, jobs in solves.items():
            if all(j.cancel_requested for j in jobs):
                self.finish(
                    solve, "cancelled", failure={"reason": "cancelled", "message": "cancelled by request"}
                )
            elif any(self.result_path(j.id).exists() for j in jobs):
                self.finish(solve, "succeeded")
            elif any(j.state == "running" for j in jobs):
                steps = [(j.progress or {}).get("step") for j in jobs]
                step = max((k for k in steps if k is not None), default=None)
                how = (
                    "; it resumes from its last checkpoint"
                    if self.checkpoint_path(solve).exists()
                    else "; it starts again from the beginning"
                )
                self.requeue(
                    solve,
                    f"re-queued after a server restart (it was running"
                    f"{'' if step is None else f' at step {step}'}){how}",
                )
        return self.jobs(states=ACTIVE)

    def solves(self) -> list[str]:
        """The ids of the active solves (one per computation, oldest first)."""
        out: dict[str, None] = {}
        for job in self.jobs(states=ACTIVE):
            out.setdefault(job.computation, None)
        return list(out)

    def runs_itself(self, job: Job) -> bool:
        """True for a job that is its own solve (not a subscriber to another's)."""
        return job.compute_id is None or job.compute_id == job.id

    # ------------------------------------------------------------------ meshes and sweeps
    def add_mesh(self, digest: str, npz: bytes) -> tuple[str, bool]:
        """Store a mesh; returns (id, created). An identical mesh (same digest) keeps its id."""
        row = self._exec("SELECT id FROM meshes WHERE digest=?", (digest,)).fetchone()
        if row is not None and self.mesh_path(row["id"]).exists():
            return row["id"], False
        mesh_id = new_id()
        write_atomic(self.mesh_path(mesh_id), npz)
        self._exec(
            "INSERT OR REPLACE INTO meshes (id, digest, created) VALUES (?,?,?)",
            (mesh_id, digest, time.time()),
        )
        return mesh_id, True

    def mesh_bytes(self, mesh_id: str) -> bytes | None:
        path = self.mesh_path(mesh_id)
        return path.read_bytes() if path.exists() else None

    def add_sweep(self, grid: dict[str, Any]) -> str:
        sweep_id = new_id()
        self._exec(
            "INSERT INTO sweeps (id, created, grid) VALUES (?,?,?)", (sweep_id, time.time(), json.dumps(grid))
        )
        return sweep_id

    def sweep(self, sweep_id: str) -> tuple[dict[str, Any], list[Job]] | None:
        row = self._read("SELECT grid FROM sweeps WHERE id=?", (check_id(sweep_id),)).fetchone()
        if row is None:
            return None
        return json.loads(row["grid"]), self.jobs(group_id=sweep_id)
