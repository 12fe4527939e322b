"""Where solves run: a local process pool by default, a Dask cluster behind the same interface.

Solves never run on the event loop or in FastAPI ``BackgroundTasks`` (they would die with the
API process; ecosystem.md §d). Both executors take an ``on_event(job_id, event)`` callback for
progress and return ``concurrent.futures.Future`` objects whose result is the dict made by
:func:`.task.solve`, so :class:`~.runner.JobRunner` never knows which one it drives.
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import threading
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, Protocol

from . import task

OnEvent = Callable[[str, dict[str, Any]], None]


class SolveExecutor(Protocol):
    """The interface the runner drives."""

    description: str

    def submit(
        self, job_id: str, request_json: bytes, resume_npz: bytes | None = None
    ) -> Future[dict[str, Any]]:
        """Start (or queue) a job; the future's result is :func:`.task.solve`'s dict."""
        ...

    def cancel(self, job_id: str) -> bool:
        """Ask a job to stop at its next load step; True if it had not started (dropped at once)."""
        ...

    def shutdown(self) -> None: ...


class LocalExecutor:
    """A ``ProcessPoolExecutor`` of ``workers`` spawned processes (one BLAS thread each).

    ``spawn`` rather than ``fork``: the service process has threads (uvicorn, the progress
    listener), and forking a threaded process can copy a held lock into the child.
    """

    def __init__(
        self,
        workers: int,
        data_dir: Path,
        on_event: OnEvent,
        *,
        checkpoint_s: float | None = None,
        nice: int = 10,
        min_free_bytes: int = 0,
    ) -> None:
        self.description = f"local process pool ({workers} workers)"
        self._min_free_bytes = min_free_bytes
        self._workers = workers
        self._data_dir = str(data_dir)
        self._checkpoint_s = checkpoint_s
        self._nice = nice
        self._on_event = on_event
        self._ctx = multiprocessing.get_context("spawn")
        self._queue = self._ctx.Queue()
        self._futures: dict[str, Future[dict[str, Any]]] = {}
        self._pending: deque[tuple[str, bytes, bytes | None, Future[dict[str, Any]]]] = deque()
        self._running = 0
        self._lock = threading.Lock()
        self._pool = self._new_pool()
        self._listener = threading.Thread(target=self._listen, name="progress-listener", daemon=True)
        self._listener.start()

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self._workers,
            mp_context=self._ctx,
            initializer=task.init_local_worker,
            initargs=(
                self._queue,
                self._data_dir,
                os.getpid(),
                self._checkpoint_s,
                self._nice,
                self._min_free_bytes,
            ),
        )

    def _listen(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            job_id, event = item
            try:
                self._on_event(job_id, event)
            except Exception:  # a bad event must not end progress for every other job
                pass

    def submit(
        self, job_id: str, request_json: bytes, resume_npz: bytes | None = None
    ) -> Future[dict[str, Any]]:
        """Queue a job here; it goes to the pool only when a worker is free.

        The pool's own queue cannot cancel a call it has already moved to its workers' pipe,
        so jobs wait in :attr:`_pending` instead, where a cancel drops them at once.
        """
        out: Future[dict[str, Any]] = Future()
        with self._lock:
            self._pending.append((job_id, request_json, resume_npz, out))
            self._futures[job_id] = out
        self._dispatch()
        return out

    def _dispatch(self) -> None:
        with self._lock:
            while self._pending and self._running < self._workers:
                job_id, request_json, resume_npz, out = self._pending.popleft()
                if not out.set_running_or_notify_cancel():
                    continue
                try:
                    fut = self._pool.submit(task.run_local, job_id, request_json, resume_npz)
                except BrokenProcessPool:
                    # A worker died (killed, out of memory): the pool refuses work from then on.
                    # Start a fresh pool; the jobs of the broken one fail with that reason.
                    self._pool.shutdown(wait=False, cancel_futures=True)
                    self._pool = self._new_pool()
                    fut = self._pool.submit(task.run_local, job_id, request_json, resume_npz)
                self._running += 1
                fut.add_done_callback(functools.partial(self._finished, job_id, out=out))

    def _finished(self, job_id: str, fut: Future[dict[str, Any]], *, out: Future[dict[str, Any]]) -> None:
        with self._lock:
            self._running -= 1
            self._futures.pop(job_id, None)
        try:
            out.set_result(fut.result())
        except BaseException as exc:  # BrokenProcessPool, CancelledError at shutdown
            out.set_exception(exc)
        self._dispatch()

    def cancel(self, job_id: str) -> bool:
        with self._lock:
            for item in self._pending:
                if item[0] == job_id:
                    self._pending.remove(item)
                    self._futures.pop(job_id, None)
                    break
            else:
                return False
        return item[3].cancel()

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._queue.put(None)
        self._listener.join(timeout=5)


def make_executor(
    workers: int,
    dask_scheduler: str | None,
    data_dir: Path,
    on_event: OnEvent,
    *,
    checkpoint_s: float | None = None,
    nice: int = 10,
    min_free_bytes: int = 0,
) -> SolveExecutor:
    """The executor the settings ask for: Dask if a scheduler address is given, else local."""
    if dask_scheduler:
        from .dask_executor import DaskExecutor

        return DaskExecutor(
            dask_scheduler, on_event, checkpoint_dir=Path(data_dir) / "checkpoints", checkpoint_s=checkpoint_s
        )
    return LocalExecutor(
        workers, data_dir, on_event, checkpoint_s=checkpoint_s, nice=nice, min_free_bytes=min_free_bytes
    )
