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

from ..store import ACTIVE, JobStore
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
        orphan_grace_s: float | None = 5.0,
    ) -> None:
        self._pending_checked = 0.0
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
        # Outcomes the store could not take (a full or read-only disk, issue 26): kept here with
        # their result bytes and written again about once a second until the disk takes them.
        self._unrecorded: dict[str, dict[str, Any]] = {}
        self._finishing: set[str] = set()
        self.orphan_grace_s = orphan_grace_s
        self._orphans_checked = 0.0
        self._adopting = False
        self._stopping = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, name="progress-flush", daemon=True)
        self._flusher.start()

    def _flush_loop(self) -> None:
        while not self._stopping.wait(self._flush_s):
            self.flush()
            self.stop_overdue()
            self.record_pending()
            self.adopt_orphans()

    def _record(self, job_id: str, state: str, **outcome: Any) -> None:
        """``store.finish``; an outcome the disk refuses is kept and retried (never lost)."""
        try:
            self.store.finish(job_id, state, **outcome)
        except Exception as exc:
            from ..storage import classify

            if classify(exc) is None:
                raise
            with self._lock:
                self._unrecorded[job_id] = {"state": state, **outcome}
            log.warning("job %s: its outcome (%s) waits for the disk: %s", job_id, state, exc)

    def record_pending(self) -> None:
        """Write the outcomes the disk refused before (called about once a second)."""
        now = time.monotonic()
        if not self._unrecorded or now - self._pending_checked < 1.0:
            return
        self._pending_checked = now
        with self._lock:
            pending = dict(self._unrecorded)
        for job_id, outcome in pending.items():
            try:
                self.store.finish(job_id, **outcome)
            except Exception:  # still full or read-only: next time
                continue
            with self._lock:
                self._unrecorded.pop(job_id, None)
            log.info("job %s: its outcome (%s) is recorded", job_id, outcome["state"])

    def adopt_orphans(self) -> None:
        """Active records that no executor runs (their outcome lost, a failed hand-over): re-run.

        Checked every ``orphan_grace_s``; a record younger than that may be on its way to
        :meth:`enqueue`. Such a job is re-queued (from its checkpoint, if any) within seconds
        rather than at the next restart (issue 26).
        """
        now = time.time()
        if (
            self.orphan_grace_s is None
            or not self._adopting  # not before start() has handed every active job over
            or now - self._orphans_checked < self.orphan_grace_s
        ):
            return
        self._orphans_checked = now
        try:
            active = self.store.jobs(states=ACTIVE)
        except Exception:
            log.exception("could not look for orphaned jobs")
            return
        solves: dict[str, list[Any]] = {}
        for job in active:
            solves.setdefault(job.computation, []).append(job)
        for solve, jobs in solves.items():
            with self._lock:
                busy = solve in self._submitted or solve in self._unrecorded or solve in self._finishing
            if busy or any(now - j.created < self.orphan_grace_s for j in jobs):
                continue
            try:
                if all(j.cancel_requested for j in jobs):
                    self.store.finish(
                        solve, "cancelled", failure={"reason": "cancelled", "message": "cancelled by request"}
                    )
                elif any(self.store.result_path(j.id).exists() for j in jobs):
                    self.store.finish(solve, "succeeded")
                else:
                    self.store.requeue(solve, "re-queued: no worker was running it")
                    self._hand_over(solve)
            except Exception as exc:  # the disk again: the next round tries once more
                log.warning("could not re-queue orphaned job %s: %s", solve, exc)

    def _hand_over(self, solve: str) -> None:
        """:meth:`enqueue` an orphan; one that cannot run for a reason other than the disk fails."""
        from ..incidents import scrub
        from ..storage import classify

        try:
            self.enqueue(solve)
        except Exception as exc:
            if classify(exc) is not None:
                raise
            self.store.finish(
                solve,
                "failed",
                failure={
                    "reason": type(exc).__name__,
                    "message": scrub(f"the job could not be handed to a worker: {exc}"),
                },
            )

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
                        self._timed_out.add(job.computation)
                    self.cancel(job.id, everyone=True)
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
        self.store.recover()
        ids = self.store.solves()
        for job_id in ids:
            self.enqueue(job_id)
        self._orphans_checked = time.time()  # the first look one grace period from now
        self._adopting = True
        return ids

    def enqueue(self, job_id: str) -> None:
        with self._lock:
            if job_id in self._submitted:
                return
            self._submitted.add(job_id)
        try:
            request = self.store.request_path(job_id).read_bytes()
            ckpt = self.store.checkpoint_path(job_id)
            resume = ckpt.read_bytes() if ckpt.exists() else None
            fut = self.executor.submit(job_id, request, resume)
        except BaseException:  # not handed over: the orphan watchdog may try again
            with self._lock:
                self._submitted.discard(job_id)
            raise
        fut.add_done_callback(functools.partial(self._done, job_id))

    def cancel(self, job_id: str, *, everyone: bool = False) -> None:
        """Withdraw this submission; its solve stops when no other submission follows it.

        Stopping: the solve is flagged (seen by the worker between load steps) and dropped at
        once if it never started. A submission that shares its solve with others (identical
        requests, issue 26) is cancelled alone, at once; ``everyone`` stops the solve anyway.
        """
        job = self.store.get(job_id)
        if job is None:
            return
        solve = job.computation
        others = [j for j in self.store.sharers(solve) if j.id != job_id and not j.cancel_requested]
        if others and not everyone:
            self.store.leave(
                job_id,
                f"cancelled by request; the solve it shared goes on for {len(others)} "
                "identical submission(s)",
            )
            return
        job_id = solve
        self.store.request_cancel(job_id)
        if self.executor.cancel(job_id):
            self.store.finish(
                job_id, "cancelled", failure={"reason": "cancelled", "message": "cancelled before it started"}
            )

    def on_event(self, job_id: str, event: dict[str, Any]) -> None:
        """Progress from a worker (any thread)."""
        if event.get("event") == "started":
            self.store.mark_running(job_id)
        elif event.get("event") == "retried":  # the cluster re-ran it after losing its worker
            how = (
                "from its last checkpoint"
                if event.get("resumed")
                else "from the beginning (no checkpoint yet)"
            )
            worker = event.get("worker")
            self.store.note_attempt(
                job_id,
                f"re-run{'' if worker is None else f' on {worker}'} after its Dask worker was lost, {how}",
            )
        elif event.get("event") == "checkpoint":
            pass  # the worker wrote the file itself; nothing to record
        else:
            with self._lock:
                self._latest[job_id] = event

    def _done(self, job_id: str, fut: Future[dict[str, Any]]) -> None:
        with self._lock:
            self._finishing.add(job_id)  # not an orphan while its outcome is being written
            self._submitted.discard(job_id)
            self._latest.pop(job_id, None)
        try:
            self._outcome(job_id, fut)
        finally:
            with self._lock:
                self._finishing.discard(job_id)

    def _outcome(self, job_id: str, fut: Future[dict[str, Any]]) -> None:
        try:
            if fut.cancelled():
                self._record(job_id, "cancelled", failure={"reason": "cancelled", "message": "cancelled"})
                return
            try:
                out = fut.result()
            except CancelledError:
                self._record(job_id, "cancelled", failure={"reason": "cancelled", "message": "cancelled"})
                return
            except BaseException as exc:  # the worker itself died, or the cluster lost it
                sharers = self.store.sharers(job_id)
                job = sharers[0] if sharers else None
                wanted = any(not j.cancel_requested for j in sharers)
                if job is not None and wanted and job.attempts < self.max_lost_retries:
                    # One dead worker breaks the whole local pool, so its neighbours fail too;
                    # they are innocent, so a lost job runs again (a job that keeps killing
                    # its worker, e.g. out of memory, fails after the retries).
                    self.store.requeue(job_id, f"re-queued: its worker was lost ({type(exc).__name__})")
                    self.enqueue(job_id)
                    return
                from ..incidents import record, scrub

                self._record(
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
            sharers = self.store.sharers(job_id)
            with self._lock:
                overdue = job_id in self._timed_out
                self._timed_out.discard(job_id)
            if sharers and all(j.cancel_requested for j in sharers) and state != "succeeded":
                state = "cancelled"
                if overdue:
                    state = "failed"
                    failure = {
                        "reason": "time limit",
                        "message": f"stopped after running longer than {self.max_job_s:g} s "
                        "(HERMITE_HEART_MAX_JOB_S); the converged steps are in the result",
                    }
            self._record(job_id, state, result=out["result"], failure=failure, progress=out.get("progress"))
        except Exception:  # e.g. the job was deleted meanwhile; never kill the executor's thread
            log.exception("could not record the outcome of job %s", job_id)

    def shutdown(self) -> None:
        self._stopping.set()
        self.flush()
        self.executor.shutdown()
