"""The job database's tables, indexes and triggers (SQLite), created by :class:`.store.JobStore`."""

from __future__ import annotations

SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY, group_id TEXT, state TEXT NOT NULL, request_hash TEXT NOT NULL,
    created REAL NOT NULL, started REAL, finished REAL, progress TEXT, failure TEXT,
    attempts INTEGER NOT NULL DEFAULT 0, note TEXT, cancel_requested INTEGER NOT NULL DEFAULT 0,
    reused_from TEXT, parameters TEXT, seq INTEGER NOT NULL DEFAULT 0, compute_id TEXT);
CREATE INDEX IF NOT EXISTS jobs_hash ON jobs (request_hash, state);
CREATE INDEX IF NOT EXISTS jobs_group ON jobs (group_id);
CREATE INDEX IF NOT EXISTS jobs_state ON jobs (state);
CREATE TABLE IF NOT EXISTS meshes (id TEXT PRIMARY KEY, digest TEXT UNIQUE NOT NULL, created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS sweeps (id TEXT PRIMARY KEY, created REAL NOT NULL, grid TEXT NOT NULL);
-- Every change of a job record (each seq), so that an event stream polling the database misses no
-- state: a job that runs in less than a poll interval still shows queued -> running -> succeeded.
-- Written by triggers (no update path can forget it); the last JOURNAL_KEEP changes per job kept.
CREATE TABLE IF NOT EXISTS job_changes (
    job_id TEXT NOT NULL, seq INTEGER NOT NULL, state TEXT NOT NULL, started REAL, finished REAL,
    progress TEXT, failure TEXT, attempts INTEGER NOT NULL, note TEXT, cancel_requested INTEGER NOT NULL,
    PRIMARY KEY (job_id, seq));
CREATE TRIGGER IF NOT EXISTS job_changes_insert AFTER INSERT ON jobs BEGIN
    INSERT OR REPLACE INTO job_changes VALUES (new.id, new.seq, new.state, new.started, new.finished,
        new.progress, new.failure, new.attempts, new.note, new.cancel_requested);
END;
CREATE TRIGGER IF NOT EXISTS job_changes_update AFTER UPDATE OF seq ON jobs WHEN new.seq != old.seq BEGIN
    INSERT OR REPLACE INTO job_changes VALUES (new.id, new.seq, new.state, new.started, new.finished,
        new.progress, new.failure, new.attempts, new.note, new.cancel_requested);
    DELETE FROM job_changes WHERE job_id = new.id AND seq <= new.seq - 256;
END;
CREATE TRIGGER IF NOT EXISTS job_changes_delete AFTER DELETE ON jobs BEGIN
    DELETE FROM job_changes WHERE job_id = old.id;
END;
"""

JOURNAL_KEEP = 256  # changes kept per job in job_changes (the trigger's "seq - 256")
