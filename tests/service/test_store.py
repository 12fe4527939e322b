"""The job store on a real SQLite file: records, atomic result files, crash repair, ids."""

from __future__ import annotations

import sqlite3
import threading

import pytest

from solver_service.jobs.store import JobStore, check_id, new_id


@pytest.fixture()
def store(tmp_path):
    s = JobStore(tmp_path / "data")
    yield s
    s.close()


def test_ids_are_random_hex_and_paths_refuse_anything_else(store):
    ids = {new_id() for _ in range(1000)}
    assert len(ids) == 1000 and all(check_id(i) == i for i in ids)
    for bad in ("../etc/passwd", "a" * 31, "A" * 32, "0" * 31 + "/", "", "..", "0" * 32 + "\n"):
        with pytest.raises(ValueError):
            store.result_path(bad)


def test_lifecycle_and_wal(store, tmp_path):
    job = store.create_job(b"{}", "h1")
    assert job.state == "queued" and store.request_path(job.id).read_bytes() == b"{}"
    store.mark_running(job.id)
    store.set_progress(job.id, {"step": 2, "load_fraction": 0.5})
    got = store.get(job.id)
    assert got.state == "running" and got.progress["step"] == 2 and got.started is not None
    store.finish(job.id, "succeeded", result=b"RESULT", progress={"step": 4, "load_fraction": 1.0})
    done = store.get(job.id)
    assert done.state == "succeeded" and done.progress["step"] == 4
    assert store.result_path(job.id).read_bytes() == b"RESULT"
    # Late progress (still in flight when the job ended) never overwrites a final record.
    store.set_progress(job.id, {"step": 3})
    assert store.get(job.id).progress["step"] == 4
    # No stray temporary files; the database is in WAL mode.
    assert not [p for p in (tmp_path / "data").rglob(".*.tmp")]
    mode = sqlite3.connect(tmp_path / "data" / "jobs.sqlite3").execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"


def test_every_change_is_journaled_and_old_ones_pruned(store):
    job = store.create_job(b"{}", "h1")
    store.mark_running(job.id)
    for k in range(3):
        store.set_progress(job.id, {"step": k})
    store.finish(job.id, "succeeded", result=b"R")
    store.set_progress(job.id, {"step": 9})  # refused by the final record: no change, no journal row
    changes = store.changes(job.id, -1)
    assert [c.state for c in changes] == ["queued", "running"] + ["running"] * 3 + ["succeeded"]
    assert [c.seq for c in changes] == list(range(6))
    assert [c.progress["step"] for c in changes[2:5]] == [0, 1, 2] and changes[-1].finished is not None
    assert [c.seq for c in store.changes(job.id, 3)] == [4, 5]
    # long jobs: only the newest changes are kept
    other = store.create_job(b"{}", "h2")
    for k in range(300):
        store.set_progress(other.id, {"step": k})
    kept = store.changes(other.id, -1)
    assert len(kept) == 256 and kept[-1].progress["step"] == 299
    store.delete(job.id)
    assert store.changes(job.id, -1) == []


def test_a_database_written_before_the_journal_gains_it(tmp_path):
    root = tmp_path / "data"
    s = JobStore(root)
    job = s.create_job(b"{}", "h1")
    s.close()
    db = sqlite3.connect(root / "jobs.sqlite3")
    db.executescript(
        "DROP TRIGGER job_changes_insert; DROP TRIGGER job_changes_update; DROP TABLE job_changes"
    )
    db.close()
    s = JobStore(root)  # reopened: the journal is created, the old record is intact
    assert s.get(job.id).state == "queued" and s.changes(job.id, -1) == []
    s.mark_running(job.id)
    assert [c.state for c in s.changes(job.id, -1)] == ["running"]
    s.close()


def test_recover_after_crash(tmp_path):
    s = JobStore(tmp_path / "d")
    running = s.create_job(b"{}", "a")
    s.set_progress(running.id, {"step": 3})
    finished_unrecorded = s.create_job(b"{}", "b")
    s.mark_running(finished_unrecorded.id)
    s.result_path(finished_unrecorded.id).write_bytes(b"R")  # renamed into place, record not yet updated
    cancelled = s.create_job(b"{}", "c")
    s.request_cancel(cancelled.id)
    queued = s.create_job(b"{}", "d")
    done = s.create_job(b"{}", "e")
    s.finish(done.id, "succeeded", result=b"E")
    s.close()  # the "crash": a new store on the same directory

    s2 = JobStore(tmp_path / "d")
    active = {j.id for j in s2.recover()}
    assert active == {running.id, queued.id}
    again = s2.get(running.id)
    assert again.state == "queued" and again.attempts == 1 and "step 3" in again.note
    assert s2.get(finished_unrecorded.id).state == "succeeded"
    assert s2.get(cancelled.id).state == "cancelled"
    assert s2.get(done.id).state == "succeeded" and s2.result_path(done.id).read_bytes() == b"E"
    s2.close()


def test_dedup_and_reuse(store):
    a = store.create_job(b'{"x":1}', "same")
    assert store.find_succeeded("same") is None
    store.finish(a.id, "succeeded", result=b"A")
    twin = store.find_succeeded("same")
    b = store.reuse_job(twin, b'{"x":1}')
    assert b.state == "succeeded" and b.reused_from == a.id
    store.delete(a.id)  # deleting the original keeps the reuser's result
    assert store.result_path(b.id).read_bytes() == b"A" and store.get(a.id) is None


def test_concurrent_writers(store):
    jobs = [store.create_job(b"{}", f"h{i}") for i in range(8)]

    def hammer(job_id):
        for k in range(200):
            store.set_progress(job_id, {"step": k})

    threads = [threading.Thread(target=hammer, args=(j.id,)) for j in jobs]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(store.get(j.id).progress["step"] == 199 for j in jobs)


def test_meshes_keep_their_id_when_identical(store):
    m1, created1 = store.add_mesh("d" * 64, b"M")
    m2, created2 = store.add_mesh("d" * 64, b"M")
    assert created1 and not created2 and m1 == m2 and store.mesh_bytes(m1) == b"M"
    assert store.mesh_bytes(new_id()) is None


def test_subscribers_of_one_solve_share_its_outcome_and_leave_alone(store):
    # Issue 26: identical submissions are subscriptions to one solve, each its own record.
    first = store.create_job(b'{"m": 1}', "same")
    second = store.join_job(first, b'{"m": 2}', parameters=None)
    third = store.join_job(second, b'{"m": 3}')
    assert second.computation == third.computation == first.id and first.computation == first.id
    assert store.request_path(second.id).read_bytes() == b'{"m": 2}'
    store.mark_running(first.id)
    store.set_progress(first.id, {"step": 3})
    assert {j.state for j in store.sharers(first.id)} == {"running"}
    assert store.get(third.id).progress == {"step": 3}
    store.leave(first.id, "cancelled by request")
    assert store.get(first.id).state == "cancelled"
    store.delete(first.id)  # its record goes; the solve's request stays for the others
    assert store.request_path(first.id).exists() and store.solves() == [first.id]
    store.finish(first.id, "succeeded", result=b"R")
    for job in (second, third):
        assert store.get(job.id).state == "succeeded"
        assert store.result_path(job.id).read_bytes() == b"R"
    assert not store.request_path(first.id).exists()  # the last record of the solve is done


def test_a_database_made_before_issue_26_gains_the_solve_column(tmp_path):
    root = tmp_path / "data"
    root.mkdir()
    db = sqlite3.connect(root / "jobs.sqlite3")
    db.execute(
        "CREATE TABLE jobs (id TEXT PRIMARY KEY, group_id TEXT, state TEXT NOT NULL, request_hash TEXT "
        "NOT NULL, created REAL NOT NULL, started REAL, finished REAL, progress TEXT, failure TEXT, "
        "attempts INTEGER NOT NULL DEFAULT 0, note TEXT, cancel_requested INTEGER NOT NULL DEFAULT 0, "
        "reused_from TEXT, parameters TEXT, seq INTEGER NOT NULL DEFAULT 0)"
    )
    db.execute(
        "INSERT INTO jobs (id, state, request_hash, created) VALUES (?, 'queued', 'h', 0)", ("a" * 32,)
    )
    db.commit()
    db.close()
    s = JobStore(root)
    try:
        job = s.get("a" * 32)
        assert job.compute_id is None and job.computation == job.id and s.solves() == [job.id]
    finally:
        s.close()
