"""The same service on a Dask cluster (a LocalCluster here) through the same executor interface."""

from __future__ import annotations

import os
import signal
import time

import pytest
from service_process import ServiceProcess, inflation_request

from shared.documents.document_files import loads_npz
from shared.documents.solution_document import SolutionDocument
from solver_service.jobs.runner.task import PROGRESS_TOPIC

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    # Two single-thread workers in this process (small), reachable over TCP by the service.
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=False,
            protocol="tcp://",
            host="127.0.0.1",
            dashboard_address=None,
        ) as lc,
        distributed.Client(lc) as client,
    ):
        yield lc, client


@pytest.fixture(scope="module")
def dask_service(cluster, tmp_path_factory):
    lc, _ = cluster
    svc = ServiceProcess(
        tmp_path_factory.mktemp("dask") / "data", dask_scheduler=lc.scheduler_address
    ).start()
    yield svc
    svc.stop()


def test_solves_and_sweeps_run_on_the_cluster(cluster, dask_service):
    _, dclient = cluster
    with dask_service.client() as c:
        assert "dask cluster" in c.http.get("/healthz").json()["executor"]
        job = c.submit(inflation_request(pressure=0.4, steps=2), reuse=False)
        seen = [s for s in c.events(job)]
        assert seen[-1]["state"] == "succeeded" and any(s["progress"] for s in seen)
        assert SolutionDocument.from_dict(c.result(job)).converged

        group = c.sweep(inflation_request(steps=1), {"loads.0.value": [0.2, 0.3, 0.4]}, reuse=False)
        deadline = time.monotonic() + 120
        while group["state"] in ("queued", "running") and time.monotonic() < deadline:
            time.sleep(0.2)
            group = c.sweep_status(group["id"])
        assert group["state"] == "succeeded" and group["counts"] == {"succeeded": 3}
    # The scheduler holds the workers' progress events of every job: they ran on the cluster.
    events = [msg for _, msg in dclient.get_events(PROGRESS_TOPIC)]
    assert {job, *(j["id"] for j in group["jobs"])} <= {m["job"] for m in events}
    # ... and the sweep spread over both workers.
    sweep_ids = {j["id"] for j in group["jobs"]}
    assert len({m["worker"] for m in events if m["job"] in sweep_ids}) == 2
    shown = {s["progress"].get("worker") for s in seen if s["progress"]} - {None}
    # Where the status names a worker, it is one that ran the job. (Worker events travel by
    # pub-sub and may arrive after the result, so a fast job's stream can end before any of
    # them: requiring one made this test flaky in CI.)
    assert shown <= {m["worker"] for m in events}


def test_cancel_reaches_a_dask_worker(dask_service):
    with dask_service.client() as c:
        job = c.submit(inflation_request(pressure=0.25, steps=600), reuse=False)  # still running at step 2
        deadline = time.monotonic() + 60
        while (c.status(job)["progress"] or {}).get("step", 0) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        c.cancel(job)
        final = c.wait(job, timeout_s=60)
        assert final["state"] == "cancelled"
        partial = SolutionDocument.from_dict(c.result(job))
        assert partial.outcome == "cancelled" and 2 <= partial.n_steps < 600


@pytest.mark.slow
@pytest.mark.parametrize("steps", [40, pytest.param(300, marks=pytest.mark.benchmark)], ids=["short", "long"])
def test_a_dask_job_resumes_from_its_checkpoint_after_its_worker_is_killed(tmp_path, steps):
    # Issue 26: Dask re-ran a task whose worker died with its original arguments, i.e. from
    # step 0, and the job's status showed no attempt. Worker *processes* here, so that one can
    # be SIGKILLed; the scheduler then re-runs the task on the other worker.
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        protocol="tcp://",
        host="127.0.0.1",
        dashboard_address=None,
    ) as lc:
        svc = ServiceProcess(
            tmp_path / "data",
            dask_scheduler=lc.scheduler_address,
            env={"HERMITE_HEART_CHECKPOINT_S": "0.3"},
        ).start()
        try:
            with svc.client() as c:
                job = c.submit(inflation_request(pressure=0.362, steps=steps), reuse=False)
                checkpoint = svc.data_dir / "checkpoints" / f"{job}.npz"
                deadline = time.monotonic() + 120
                steps_at_kill = 0
                while time.monotonic() < deadline:
                    status = c.status(job)
                    worker = (status["progress"] or {}).get("worker")
                    if worker and checkpoint.exists():
                        steps_at_kill = SolutionDocument.from_dict(loads_npz(checkpoint.read_bytes())).n_steps
                        if steps_at_kill >= 3:
                            break
                    time.sleep(0.1)
                assert steps_at_kill >= 3, "no checkpoint of the running job within 120 s"
                (nanny,) = [n for n in lc.workers.values() if n.worker_address == worker]
                os.kill(nanny.pid, signal.SIGKILL)
                final = c.wait(job, timeout_s=300)
                assert final["state"] == "succeeded", final
                assert final["attempts"] == 1, final
                assert "Dask worker was lost" in final["note"] and "from its last checkpoint" in final["note"]
                result = SolutionDocument.from_dict(c.result(job))
                assert result.converged and result.load_fraction[-1] == pytest.approx(1.0)
        finally:
            svc.stop()
