"""A solver process killed under the service (out of memory, an operator): the service survives.

One dead worker breaks the whole local pool, so the job it ran is re-queued once and the
pool is rebuilt; new jobs still run.
"""

from __future__ import annotations

import signal
import time

import psutil
from service_process import ServiceProcess, inflation_request


def _solver_processes(pid: int) -> list[psutil.Process]:
    # The solver workers are the niced children (worker_nice, default 10); the request
    # validator and multiprocessing's resource tracker run at normal priority.
    return [k for k in psutil.Process(pid).children(recursive=True) if k.nice() > 0]


def test_a_killed_worker_is_survived(tmp_path):
    svc = ServiceProcess(tmp_path / "data", workers=1).start()
    try:
        with svc.client() as c:
            # 400 steps: still solving when it is killed, however fast each step (8 steps could
            # finish between the first progress report and the kill on a quiet machine)
            job = c.submit(inflation_request(pressure=0.35, steps=400), reuse=False)
            deadline = time.monotonic() + 60
            while not c.status(job)["progress"] and time.monotonic() < deadline:
                time.sleep(0.05)
            (worker,) = _solver_processes(svc.proc.pid)
            worker.send_signal(signal.SIGKILL)
            final = c.wait(job, timeout_s=120)
            assert final["state"] == "succeeded", final
            assert final["attempts"] == 1 and "worker was lost" in final["note"]
            assert worker.pid not in [p.pid for p in _solver_processes(svc.proc.pid)]  # a fresh pool
            other = c.submit(inflation_request(pressure=0.3, steps=1), reuse=False)
            assert c.wait(other, timeout_s=60)["state"] == "succeeded"
    finally:
        svc.stop()


def test_a_killed_validator_is_replaced(tmp_path):
    svc = ServiceProcess(tmp_path / "data", workers=1).start()
    try:
        with svc.client() as c:
            first = c.submit(inflation_request(pressure=0.3, steps=1), reuse=False)  # the validator is up
            assert c.wait(first, timeout_s=60)["state"] == "succeeded"  # and the solver worker niced
            helpers = [
                k
                for k in psutil.Process(svc.proc.pid).children(recursive=True)
                if k.nice() == 0
                and "spawn_main" in " ".join(k.cmdline())
                and "resource_tracker" not in " ".join(k.cmdline())
            ]
            assert len(helpers) == 3  # validator_workers (default 2) + the fast lane, one process each
            for helper in helpers:  # both: the next submission surely meets a dead one
                helper.send_signal(signal.SIGKILL)
                helper.wait(10)
            for k in range(3):
                job = c.submit(inflation_request(pressure=0.31 + 0.01 * k, steps=1), reuse=False)
                assert c.wait(job, timeout_s=60)["state"] == "succeeded"
    finally:
        svc.stop()
