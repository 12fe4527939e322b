"""SIGKILL the server mid-solve, restart it: nothing finished is lost and the job resumes."""

from __future__ import annotations

import signal
import time

import numpy as np
import psutil
from service_process import ServiceProcess, inflation_request

from shared.documents.solution_document import SolutionDocument

STEPS = 400


def test_sigkill_mid_solve_then_restart(tmp_path):
    svc = ServiceProcess(tmp_path / "data", env={"HERMITE_HEART_CHECKPOINT_S": "1"}).start()
    try:
        with svc.client() as c:
            finished = c.submit(inflation_request(pressure=0.3, steps=1), reuse=False)
            assert c.wait(finished, timeout_s=60)["state"] == "succeeded"
            before = c.download(finished, "npz")

            # Enough steps that it is still solving when its first checkpoint (about 1 s in)
            # appears, however fast the compiled kernels make each step.
            job = c.submit(inflation_request(pressure=0.5, steps=STEPS), reuse=False)
            # Kill once the job has saved a checkpoint and is still solving.
            checkpoint = tmp_path / "data" / "checkpoints" / f"{job}.npz"
            deadline = time.monotonic() + 60
            while not checkpoint.exists() and time.monotonic() < deadline:
                time.sleep(0.02)
            assert c.status(job)["state"] == "running"
            workers = psutil.Process(svc.proc.pid).children(recursive=True)
            assert workers
            svc.kill(signal.SIGKILL)
            # The orphaned workers notice and leave (they would otherwise keep solving unseen).
            _gone, alive = psutil.wait_procs(workers, timeout=10)
            assert not alive
            checkpoints = list((tmp_path / "data" / "checkpoints").glob("*.npz"))
            assert [p.stem for p in checkpoints] == [job]
            from shared.documents.document_files import loads_npz

            saved = SolutionDocument.from_dict(loads_npz(checkpoints[0].read_bytes())).n_steps
            assert saved >= 1

            svc.start()
            status = c.status(job)
            assert status["attempts"] == 1 and "re-queued after a server restart" in status["note"]
            assert "resumes from its last checkpoint" in status["note"]
            resumed_steps = [e["progress"]["step"] for e in c.events(job) if e["progress"]]
            final = c.status(job)
            assert final["state"] == "succeeded", final
            # It went on from the checkpoint instead of starting again at step 1: every step
            # reported after the replayed record is past the checkpoint's. (The first events replay
            # the progress kept on record from before the kill, which may be older than the
            # checkpoint: progress reports are throttled, the checkpoint is written later.)
            fresh = [k for k in resumed_steps if k != resumed_steps[0]]
            assert fresh and min(fresh) > saved, (resumed_steps[:5], saved)
            solution = SolutionDocument.from_dict(c.result(job))
            assert solution.n_steps == STEPS
            np.testing.assert_allclose(solution.load_fraction, np.arange(1, STEPS + 1) / STEPS, rtol=1e-12)
            # Resuming continues on the same load grid from the same state. Hyperelastic
            # equilibrium at full load does not depend on the path, so an uninterrupted solve in
            # 4 steps must land on the same state, to the Newton tolerance (rtol 1e-9).
            from shared.documents.simulation_request import SimulationRequest
            from solver_service.simulate import run_simulation

            direct = run_simulation(SimulationRequest.from_dict(inflation_request(pressure=0.5, steps=4)))
            np.testing.assert_allclose(solution.parameters[-1], direct.parameters[-1], rtol=0, atol=1e-7)
            # The result finished before the crash is intact, byte for byte.
            assert c.download(finished, "npz") == before
            assert c.status(finished)["state"] == "succeeded"
    finally:
        svc.stop()


def test_an_active_job_no_worker_runs_is_adopted_within_seconds(tmp_path):
    # Issue 26: a job whose hand-over was lost (its outcome unrecorded, a failed enqueue) stayed
    # "running" with no worker until the next restart (640 s in the fault run). Here such a
    # record is made the way a lost hand-over leaves it: written to the live database behind
    # the service's back, with its request file; the watchdog finds it and runs it.
    import json
    import sqlite3

    from solver_service.jobs.store import new_id

    svc = ServiceProcess(tmp_path / "data").start()
    try:
        with svc.client() as c:
            job = new_id()
            body = json.loads(json.dumps(inflation_request(pressure=0.302, steps=1)))
            # the stored form of a request is the validated one: validate it through the service
            ok = c.submit(body, reuse=False)
            assert c.wait(ok, timeout_s=60)["state"] == "succeeded"
            request = (tmp_path / "data" / "requests" / f"{ok}.json").read_bytes()
            (tmp_path / "data" / "requests" / f"{job}.json").write_bytes(request)
            db = sqlite3.connect(tmp_path / "data" / "jobs.sqlite3", isolation_level=None)
            db.execute(
                "INSERT INTO jobs (id, state, request_hash, created, started) VALUES (?, 'running', ?, ?, ?)",
                (job, "orphan", time.time() - 60, time.time() - 60),
            )
            db.close()
            t0 = time.monotonic()
            final = c.status(job)
            while final["state"] in ("queued", "running") and time.monotonic() - t0 < 60:
                time.sleep(0.2)
                final = c.status(job)
            assert final["state"] == "succeeded", final
            assert "no worker was running it" in final["note"] and final["attempts"] == 1
            assert time.monotonic() - t0 < 30
    finally:
        svc.stop()
