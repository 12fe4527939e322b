"""The job census behind ``/healthz``: counts from a real SQLite store, kept fresh by its thread."""

from __future__ import annotations

import time

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from solver_service.api import health
from solver_service.jobs.census import JobCensus
from solver_service.jobs.runner.executor import make_executor
from solver_service.jobs.runner.runner import JobRunner
from solver_service.jobs.store import JobStore


@pytest.fixture()
def store(tmp_path):
    s = JobStore(tmp_path / "data")
    yield s
    s.close()


def test_census_counts_queued_and_running_jobs(store):
    a = store.create_job(b"{}", "h1")
    store.create_job(b"{}", "h2")
    store.mark_running(a.id)
    census = JobCensus(store, interval_s=0.05).start()
    try:
        first = census.latest()
        assert (first.queued, first.running) == (1, 1)
        store.create_job(b"{}", "h3")
        deadline = time.monotonic() + 5
        while census.latest().queued != 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert (census.latest().queued, census.latest().running) == (2, 1)  # seen by the thread
    finally:
        census.stop()


def test_a_stale_census_makes_healthz_503(store):
    # A census whose thread never counts again (stuck on the database) goes stale after stale_s:
    # /healthz must then say the database does not answer, not repeat old counts as healthy.
    census = JobCensus(store, interval_s=3600, stale_s=0.2).start()
    runner = JobRunner(store)
    runner.attach(make_executor(1, None, store.root, runner.on_event))  # a real pool, never used
    app = FastAPI()
    app.include_router(health.router)
    app.state.census, app.state.runner = census, runner
    try:
        with TestClient(app) as http:
            assert census.latest() is not None
            time.sleep(0.3)
            r = http.get("/healthz")
            assert r.status_code == 503
            assert r.json()["detail"].startswith("the job database has not answered for 0 s")
            store.create_job(b"{}", "h1")
            census.count()  # the database answers again
            r = http.get("/healthz")
            assert r.status_code == 200
            assert r.json() == {
                "status": "ok",
                "executor": "local process pool (1 workers)",
                "queued": 1,
                "running": 0,
            }
    finally:
        census.stop()
        runner.shutdown()
