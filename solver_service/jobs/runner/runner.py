"""The runner: hands stored jobs to an executor and writes what comes back into the store.

Routes call :meth:`JobRunner.enqueue` and :meth:`JobRunner.cancel` and return at once
(house-style.md habit 13). The runner owns no state a crash could lose: the queue *is* the
set of ``queued``/``running`` records, which :meth:`start` re-submits after a restart.
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from concurrent.futures import CancelledError, Future
from typing import Any

from ..store import JobStore
from .executor import SolveExecutor

log = logging.getLogger("hermite_heart.runner")


class JobRunner:
    def __init__(
        self,
        store: JobStore,
        executor: SolveExecutor | None = None,
        *,
        flush_s: float = 0.2,
        max_lost_retries: int = 1,
        max_job_s: float | None = None,
    ) -> None:
        self.max_lost_retries = max_lost_retries
        # Wall-clock bound of a running job (issue 14: every job has a bounded cost; step
        # cutting can multiply the estimated steps). Past it the job is stopped at its next
        # load step like a cancel, and fails with reason "time limit" (its steps are kept).
        self.max_job_s = max_job_s
        self._timed_out: set[str] = set()
        self._checked = 0.0
        self.store = store
        self.executor: SolveExecutor = executor  # type: ignore[assignment]  # or attach() it
        self._lock = threading.Lock()
        self._submitted: set[str] = set()
        # Progress arrives per Newton iteration; only the latest per job is written, every
        # flush_s seconds in one transaction, so reports never queue up behind the disk.
        self._latest: dict[str, dict[str, Any]] = {}
        self._flush_s = flush_s
        self._stopping = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, name="progress-flush", daemon=True)
        self._flusher.start()

    def _flush_loop(self) -> None:
        while not self._stopping.wait(self._flush_s):
            self.flush()
            self.stop_overdue()

    def stop_overdue(self) -> None:
        """Stop running jobs past ``max_job_s`` (checked about once a second)."""
        now = time.time()
        if self.max_job_s is None or now - self._checked < 1.0:
            return
        self._checked = now
        try:
            for job in self.store.jobs(states=("running",)):
                if (
                    job.started is not None
                    and now - job.started > self.max_job_s
                    and not job.cancel_requested
                ):
                    with self._lock:
                        self._timed_out.add(job.id)
                    self.cancel(job.id)
        except Exception:  # the watchdog must never die
            log.exception("could not check job time limits")

    def flush(self) -> None:
        with self._lock:
            batch, self._latest = self._latest, {}
        if batch:
            try:
                self.store.set_progress_many(batch)
            except Exception:  # progress is best effort; never let the flusher die
                log.exception("could not record progress")

    def attach(self, executor: SolveExecutor) -> None:
        """Set the executor (made after the runner, since it calls back :meth:`on_event`)."""
        self.executor = executor

    def start(self) -> list[str]:
        """Recover after a restart and submit every active job, oldest first; returns their ids."""
        ids = [job.id for job in self.store.recover()]
        for job_id in ids:
            self.enqueue(job_id)
        return ids

    def enqueue(self, job_id: str) -> None:
        with self._lock:
            if job_id in self._submitted:
                return
            self._submitted.add(job_id)
        request = self.store.request_path(job_id).read_bytes()
        ckpt = self.store.checkpoint_path(job_id)
        resume = ckpt.read_bytes() if ckpt.exists() else None
        fut = self.executor.submit(job_id, request, resume)
        fut.add_done_callback(functools.partial(self._done, job_id))

    def cancel(self, job_id: str) -> None:
        """Flag the job (seen by the worker between load steps); drop it now if it never started."""
        self.store.request_cancel(job_id)
        if self.executor.cancel(job_id):
            self.store.finish(
                job_id, "cancelled", failure={"reason": "cancelled", "message": "cancelled before it started"}
            )

    def on_event(self, job_id: str, event: dict[str, Any]) -> None:
        """Progress from a worker (any thread)."""
        if event.get("event") == "started":
            self.store.mark_running(job_id)
        elif event.get("event") == "checkpoint":
            pass  # the worker wrote the file itself; nothing to record
        else:
            with self._lock:
                self._latest[job_id] = event

    def _done(self, job_id: str, fut: Future[dict[str, Any]]) -> None:
        with self._lock:
            self._submitted.discard(job_id)
            self._latest.pop(job_id, None)
        try:
            if fut.cancelled():
                self.store.finish(
                    job_id, "cancelled", failure={"reason": "cancelled", "message": "cancelled"}
                )
                return
            try:
                out = fut.result()
            except CancelledError:
                self.store.finish(
                    job_id, "cancelled", failure={"reason": "cancelled", "message": "cancelled"}
                )
                return
            except BaseException as exc:  # the worker itself died, or the cluster lost it
                job = self.store.get(job_id)
                if job is not None and not job.cancel_requested and job.attempts < self.max_lost_retries:
                    # One dead worker breaks the whole local pool, so its neighbours fail too;
                    # they are innocent, so a lost job runs again (a job that keeps killing
                    # its worker, e.g. out of memory, fails after the retries).
                    self.store.requeue(job_id, f"re-queued: its worker was lost ({type(exc).__name__})")
                    self.enqueue(job_id)
                    return
                from ..incidents import record, scrub

                self.store.finish(
                    job_id,
                    "failed",
                    failure={
                        "reason": type(exc).__name__,
                        "message": scrub(f"the worker running this job was lost: {exc}"),
                        "incident": record(f"job {job_id}", exc),
                    },
                )
                return
            state, failure = out["state"], out["failure"]
            job = self.store.get(job_id)
            with self._lock:
                overdue = job_id in self._timed_out
                self._timed_out.discard(job_id)
            if job is not None and job.cancel_requested and state != "succeeded":
                state = "cancelled"
                if overdue:
                    state = "failed"
                    failure = {
                        "reason": "time limit",
                        "message": f"stopped after running longer than {self.max_job_s:g} s "
                        "(HERMITE_HEART_MAX_JOB_S); the converged steps are in the result",
                    }
            self.store.finish(
                job_id, state, result=out["result"], failure=failure, progress=out.get("progress")
            )
        except Exception:  # e.g. the job was deleted meanwhile; never kill the executor's thread
            log.exception("could not record the outcome of job %s", job_id)

    def shutdown(self) -> None:
        self._stopping.set()
        self.flush()
        self.executor.shutdown()
