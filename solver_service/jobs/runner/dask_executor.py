"""The Dask distributed executor: same interface as :class:`.executor.LocalExecutor`.

Jobs are ``client.submit(task.run_dask, ...)`` calls with ``pure=False`` (every attempt runs),
so a sweep spreads over the cluster's workers. Progress comes back as worker events on
:data:`.task.PROGRESS_TOPIC` (``Worker.log_event`` → ``Client.subscribe_topic``), cancellation
goes out as a named ``distributed.Event`` the task polls between load steps (ecosystem.md §d).

Checkpoints (every ``checkpoint_s``, static and beat jobs alike, see :func:`.task._segments`):
the task puts the partial solution into a named scheduler ``Variable`` and logs a
``checkpoint`` event; a thread here fetches the Variable and writes it atomically into the
service's checkpoint folder, from where a restarted service resumes the job exactly as on the
local pool. A task that Dask re-runs after losing its worker reads the Variable first and
resumes from it (an ``Event`` says whether one was set); the service sees its second
``started`` event and counts the attempt in the job's status. The Variable is deleted when the
job ends. (A task orphaned by a killed service runs on in its worker thread, which Dask cannot
interrupt; its result is dropped, and any checkpoint it still sends is a state of the same
deterministic run, so equally valid.)
"""

from __future__ import annotations

import queue
import threading
from concurrent.futures import Future
from pathlib import Path
from typing import TYPE_CHECKING, Any

from distributed import Client, Event, Variable

from ..store import check_id, write_atomic
from . import task

if TYPE_CHECKING:  # an annotation only: executor.make_executor imports this module
    from .executor import OnEvent


class DaskExecutor:
    def __init__(
        self,
        scheduler: str,
        on_event: OnEvent,
        *,
        timeout_s: float = 20.0,
        checkpoint_dir: Path | None = None,
        checkpoint_s: float | None = None,
    ) -> None:
        self.description = f"dask cluster at {scheduler}"
        self._client = Client(scheduler, timeout=timeout_s, set_as_default=False)  # type: ignore[no-untyped-call]
        self._on_event = on_event
        self._futures: dict[str, Any] = {}
        self._started: set[str] = set()
        self._lock = threading.Lock()
        self._checkpoint_dir = checkpoint_dir
        self._checkpoint_s = checkpoint_s if checkpoint_dir is not None else None
        # Variable get/delete are blocking client calls: never on the client's event loop
        # (where topic handlers and future callbacks run), so one thread does them in order.
        self._io: queue.Queue[tuple[str, str] | None] = queue.Queue()
        self._io_thread = threading.Thread(target=self._io_loop, name="dask-checkpoints", daemon=True)
        self._io_thread.start()
        self._client.subscribe_topic(task.PROGRESS_TOPIC, self._event)  # type: ignore[no-untyped-call]

    def _io_loop(self) -> None:
        while True:
            item = self._io.get()
            if item is None:
                return
            op, job_id = item
            try:
                var = Variable(task.checkpoint_variable_name(job_id), client=self._client)  # type: ignore[no-untyped-call]
                if op == "delete":
                    Event(task.checkpoint_event_name(job_id), client=self._client).clear()  # type: ignore[no-untyped-call]
                    var.delete()  # type: ignore[no-untyped-call]
                    continue
                with self._lock:
                    active = job_id in self._futures
                if not active or self._checkpoint_dir is None:
                    continue
                blob = var.get(timeout=10)  # type: ignore[no-untyped-call]
                with self._lock:
                    active = job_id in self._futures
                if active and isinstance(blob, bytes):
                    write_atomic(self._checkpoint_dir / f"{check_id(job_id)}.npz", blob)
            except Exception:  # best effort: a lost checkpoint costs only recomputation
                pass

    def _event(self, item: Any) -> None:
        # The handler receives (timestamp, message); the message is the dict the task logged.
        msg = item[1] if isinstance(item, tuple) and len(item) == 2 else item
        if isinstance(msg, dict) and isinstance(msg.get("job"), str):
            event = {k: v for k, v in msg.items() if k != "job"}
            if event.get("event") == "started":
                with self._lock:
                    again = msg["job"] in self._started and msg["job"] in self._futures
                    self._started.add(msg["job"])
                if again:  # Dask re-ran the task after losing its worker (issue 26: show it)
                    event = {**event, "event": "retried"}
            elif event.get("event") == "checkpoint":
                self._io.put(("fetch", msg["job"]))
            try:
                self._on_event(msg["job"], event)
            except Exception:  # progress is best effort; the job's outcome is still its result
                pass

    def submit(
        self, job_id: str, request_json: bytes, resume_npz: bytes | None = None
    ) -> Future[dict[str, Any]]:
        out: Future[dict[str, Any]] = Future()
        dfut = self._client.submit(
            task.run_dask,
            job_id,
            request_json,
            resume_npz,
            self._checkpoint_s,
            pure=False,
            key=f"hermite-heart-solve-{job_id}-{id(out):x}",
        )
        with self._lock:
            self._futures[job_id] = dfut

        def bridge(f: Any) -> None:
            with self._lock:
                self._futures.pop(job_id, None)
                self._started.discard(job_id)
            self._io.put(("delete", job_id))
            if f.cancelled():
                out.cancel()
                out.set_running_or_notify_cancel()
                return
            out.set_running_or_notify_cancel()
            try:
                out.set_result(f.result())
            except BaseException as exc:  # a lost worker, a killed task: the job fails with it
                out.set_exception(exc)

        dfut.add_done_callback(bridge)  # type: ignore[no-untyped-call]
        return out

    def cancel(self, job_id: str) -> bool:
        with self._lock:
            dfut = self._futures.get(job_id)
            started = job_id in self._started
        if dfut is None:
            return False
        # Set the event first: a task that started just now (its 'started' event still in
        # flight) then stops at its first load step instead of running on unseen.
        Event(task.cancel_event_name(job_id), client=self._client).set()  # type: ignore[no-untyped-call]
        if not started:
            dfut.cancel()
            return True
        return False

    def shutdown(self) -> None:
        self._io.put(None)
        self._io_thread.join(timeout=5)
        self._client.close()  # type: ignore[no-untyped-call]
