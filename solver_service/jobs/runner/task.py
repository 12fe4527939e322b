"""The worker side of a job: parse the stored request, run the solver, return the result bytes.

Runs inside a worker process (local pool) or a Dask worker. A job is one self-contained call
(ecosystem.md §d, "rules whatever the engine"): its input is the request JSON with the mesh
inline, its output the solution's NPZ bytes plus a small summary, so workers need no access to
the service's data directory. Progress and cancellation travel through a :class:`Channel`.

numpy is imported only inside :func:`solve`, after :func:`limit_threads` has pinned BLAS/OpenMP
to one thread per worker (ecosystem.md §d: ``OMP_NUM_THREADS=1`` per worker).
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from ..store import check_id, write_atomic

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


class Channel(Protocol):
    """How a running job talks to the service."""

    def report(self, job_id: str, event: dict[str, Any]) -> None: ...

    def should_stop(self, job_id: str) -> bool: ...

    def checkpoint(self, job_id: str, blob: bytes) -> None: ...


def limit_threads() -> None:
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")


def _jsonable(event: dict[str, Any], depth: int = 0) -> dict[str, Any]:
    """Progress values as plain JSON numbers/strings (the solver may hand numpy scalars).

    Nested objects of such values (a beat's ``cavities`` {chamber: {p_mmHg, V_mL}}) are kept,
    two levels deep at most; anything else (arrays, lists) is dropped.
    """
    out: dict[str, Any] = {}
    for key, value in event.items():
        if hasattr(value, "item") and getattr(value, "ndim", 0) == 0:
            value = value.item()
        if isinstance(value, float) and value != value:  # NaN is not JSON
            value = None
        if isinstance(value, (int, float, str, bool)) or value is None:
            out[str(key)] = value
        elif isinstance(value, dict) and depth < 2:
            out[str(key)] = _jsonable(value, depth + 1)
    return out


def outcome_of(solution: Any) -> tuple[str, dict[str, Any] | None]:
    """Job state and failure reason from a SolutionDocument's ``outcome`` and ``failure``."""
    failure = solution.failure if isinstance(solution.failure, dict) else None
    if solution.outcome == "cancelled":
        return "cancelled", failure or {
            "reason": "cancelled",
            "message": "stopped between load steps by request",
        }
    if solution.outcome == "converged":
        return "succeeded", None
    return "failed", failure or {"reason": "not converged", "message": "the solver did not converge"}


def _segments(
    request: Any,
    resume: Any,
    progress: Callable[[dict[str, Any]], None],
    user_stop: Callable[[], bool],
    checkpoint: Callable[[Any], None] | None,
    every_s: float | None,
) -> Any:
    """Run the solve in segments of about ``every_s`` seconds, checkpointing between them.

    ``run_simulation`` stops between load steps when ``should_stop`` says so and returns every
    converged step (outcome ``cancelled``); resuming from that document continues on the same
    load-fraction grid (mechanics/load_stepping.py). So a checkpoint is: stop, store the
    partial solution, resume from it. A segment that converged no new step is not stopped
    again, so a slow step cannot loop forever. With ``every_s=None`` the solve is one segment.

    A beat run (``protocol: beat``) stops the same way between time steps; its partial
    solution carries a ``beat.resume`` block (unknowns, predictor, Lumens history, circulation
    and step-size state) from which it goes on exactly (protocols/beat.py). It is stopped for
    a checkpoint only inside its time loop (once a time-step event was seen): a pre-run or
    inflation stopped half way has nothing to resume from. Its progress is counted in
    accepted time steps (``series.t``), and its events already carry the global step number.
    """
    from solver_service.simulate import run_simulation

    cancelled = False
    allow = checkpoint is not None and every_s is not None
    beat = getattr(request, "protocol", "static") == "beat"

    def done(doc: Any) -> int:
        if doc is None:
            return 0
        if beat:  # accepted time steps, resumable only with a resume block
            ok = isinstance(doc.beat, dict) and doc.beat.get("resume") is not None
            return len(doc.series.get("t", ())) if ok else 0
        return int(doc.n_steps)

    while True:
        seg_start = time.monotonic()
        calls = 0
        done_before = done(resume)
        in_loop = [not beat]  # a beat: only once its time loop runs

        def should_stop(_start: float = seg_start, _allow: bool = allow, _loop: list = in_loop) -> bool:
            nonlocal calls, cancelled
            calls += 1
            if user_stop():
                cancelled = True
                return True
            if not _loop[0]:
                return False
            return _allow and calls > 1 and time.monotonic() - _start >= every_s  # type: ignore[operator]

        def offset(
            event: dict[str, Any], _n: int = 0 if beat else done_before, _loop: list = in_loop
        ) -> None:
            if "beat" in event:
                _loop[0] = True
            progress({**event, "step": event.get("step", 0) + _n} if "step" in event else event)

        try:
            solution = run_simulation(request, progress=offset, should_stop=should_stop, resume_from=resume)
        except Exception as exc:
            # a beat raising in its time loop hands its converged steps (this segment's too) as
            # the exception's partial_solution (protocols/beat.py); otherwise those before it
            partial = getattr(exc, "partial_solution", None)
            if partial is None and done(resume) > 0:
                partial = resume
            if partial is not None:
                raise FailedAfter(exc, partial) from exc
            raise
        if solution.outcome != "cancelled" or cancelled:
            return solution
        allow = done(solution) > done_before
        if allow:
            try:
                checkpoint(solution)  # type: ignore[misc]
            except OSError as exc:
                return _storage_failed(solution, exc)
        resume = solution


class FailedAfter(Exception):
    """A segment raised after earlier ones converged: ``partial`` holds their steps."""

    def __init__(self, error: Exception, partial: Any) -> None:
        super().__init__(str(error))
        self.error = error
        self.partial = partial


def _storage_failed(partial: Any, exc: OSError) -> Any:
    """The partial solution as a failed one: its checkpoint could not be written (issue 26).

    The job stops here rather than run on without a checkpoint: its steps so far are its
    result, kept in memory until the service can store them.
    """
    from dataclasses import replace

    from ..storage import classify

    fault = classify(exc)
    reason = "storage" if fault is None else fault.reason
    steps = len(partial.series.get("t", ())) if partial.beat is not None else int(partial.n_steps)
    return replace(
        partial,
        outcome="failed",
        failure={
            "reason": reason,
            "message": f"the job's checkpoint could not be written ({reason}: "
            f"{exc.strerror or exc}); stopped after {steps} converged steps, which are in the result",
        },
    )


def solve(
    job_id: str,
    request_json: bytes,
    resume_npz: bytes | None,
    channel: Channel,
    checkpoint_s: float | None = None,
) -> dict[str, Any]:
    """Run one job; every exception becomes a ``failed`` outcome carrying its reason."""
    start = time.monotonic()
    last: dict[str, Any] = {}
    channel.report(job_id, {"event": "started", "pid": os.getpid(), "resumed": resume_npz is not None})

    def progress(event: dict[str, Any]) -> None:
        last.clear()
        last.update(_jsonable(event))
        channel.report(job_id, dict(last))

    try:
        from shared.documents.document_files import dumps_npz, loads_npz
        from shared.documents.simulation_request import SimulationRequest
        from shared.documents.solution_document import SolutionDocument

        request = SimulationRequest.from_dict(json.loads(request_json))
        resume = None if resume_npz is None else SolutionDocument.from_dict(loads_npz(resume_npz))

        def checkpoint(partial: Any) -> None:
            channel.checkpoint(job_id, dumps_npz(partial.to_dict()))

        solution = _segments(
            request, resume, progress, lambda: channel.should_stop(job_id), checkpoint, checkpoint_s
        )
        state, failure = outcome_of(solution)
        result = dumps_npz(solution.to_dict())
    except Exception as exc:  # a solver exception is a failed job, never a dead service
        from ..incidents import new_incident, scrub

        state, result = "failed", None
        partial = None
        if isinstance(exc, FailedAfter):
            partial, exc = exc.partial, exc.error
        incident = new_incident()
        # The traceback goes to the server log (the workers share its stderr) under an id the
        # job's failure carries; the failure itself holds no traceback and no paths (issue 14).
        print(
            f"hermite-heart incident {incident} in job {job_id}:\n{traceback.format_exc()}",
            file=sys.stderr,
            flush=True,
        )
        failure = {
            "reason": type(exc).__name__,
            "message": scrub(str(exc) or type(exc).__name__),
            "incident": incident,
        }
        if hasattr(exc, "path"):
            failure["path"] = str(exc.path)
        if partial is not None:
            # A numerical failure after a checkpoint: the converged steps are the result.
            from dataclasses import replace

            from shared.documents.document_files import dumps_npz

            failure["message"] += "; the steps converged before it are in the result"
            result = dumps_npz(replace(partial, outcome="failed", failure=failure).to_dict())
    return {
        "state": state,
        "failure": failure,
        "result": result,
        "progress": last or None,
        "wall_s": time.monotonic() - start,
    }


# ---------------------------------------------------------------------- local process pool
class _LocalChannel:
    """Progress through a multiprocessing queue; cancel flags and checkpoints are files.

    Local workers share the service's disk, so they read cancel flags and write checkpoints
    in the data directory themselves (atomically), and a checkpoint survives a SIGKILL of the
    service at any moment.
    """

    def __init__(self, queue: Any, data_dir: str, min_free_bytes: int = 0) -> None:
        self.queue = queue
        self.data_dir = data_dir
        self.min_free_bytes = min_free_bytes

    def report(self, job_id: str, event: dict[str, Any]) -> None:
        self.queue.put((job_id, event))

    def should_stop(self, job_id: str) -> bool:
        return os.path.exists(os.path.join(self.data_dir, "cancel", check_id(job_id)))

    def checkpoint(self, job_id: str, blob: bytes) -> None:
        from ..storage import StorageFault, as_os_error, check

        folder = Path(self.data_dir) / "checkpoints"
        try:  # the space the service keeps free is not the checkpoints' to fill
            check(folder, self.min_free_bytes + len(blob))
        except StorageFault as fault:
            raise as_os_error(fault) from None
        write_atomic(folder / f"{check_id(job_id)}.npz", blob)
        self.queue.put((job_id, {"event": "checkpoint", "bytes": len(blob)}))


_local: dict[str, Any] = {}  # per worker process, set once by the pool initializer


def _watch_parent(parent_pid: int, exit_now: Callable[[int], None] = os._exit) -> None:
    # A SIGKILLed service cannot stop its pool; orphaned workers would keep burning cores
    # while the restarted service re-runs their jobs. So each worker leaves when its parent does.
    while os.getppid() == parent_pid:
        time.sleep(0.5)
    exit_now(1)


def watch_parent(parent_pid: int) -> None:
    """Leave when ``parent_pid`` is no longer our parent (a daemon thread polls twice a second)."""
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()


def init_helper(parent_pid: int, nice: int = 0) -> None:
    """Initializer of the service's helper processes (request validation, body decoding)."""
    limit_threads()
    if nice > 0:
        os.nice(nice)
    watch_parent(parent_pid)


def init_local_worker(
    queue: Any,
    data_dir: str,
    parent_pid: int,
    checkpoint_s: float | None,
    nice: int = 0,
    min_free_bytes: int = 0,
) -> None:
    limit_threads()
    if nice > 0:
        # Solves are batch work: on a small machine the API must stay responsive while they run.
        os.nice(nice)
    _local["channel"] = _LocalChannel(queue, data_dir, min_free_bytes)
    _local["checkpoint_s"] = checkpoint_s
    watch_parent(parent_pid)


def run_local(job_id: str, request_json: bytes, resume_npz: bytes | None = None) -> dict[str, Any]:
    return solve(job_id, request_json, resume_npz, _local["channel"], _local["checkpoint_s"])


# ---------------------------------------------------------------------- Dask workers
PROGRESS_TOPIC = "hermite-heart-progress"


def cancel_event_name(job_id: str) -> str:
    return f"hermite-heart-cancel-{job_id}"


def checkpoint_variable_name(job_id: str) -> str:
    """The scheduler ``Variable`` holding a Dask job's latest checkpoint (see :class:`_DaskChannel`)."""
    return f"hermite-heart-checkpoint-{job_id}"


def checkpoint_event_name(job_id: str) -> str:
    """The Dask ``Event`` set once the job's checkpoint Variable holds one (cheap to ask)."""
    return f"hermite-heart-has-checkpoint-{job_id}"


class _DaskChannel:
    """Progress as worker events on a topic the service subscribes to; cancel via a Dask Event."""

    def __init__(self) -> None:
        from distributed import get_worker

        self.worker = get_worker()
        self._checked = 0.0
        self._stop = False

    def report(self, job_id: str, event: dict[str, Any]) -> None:
        # The worker's address rides along, so a job's status shows where it runs.
        self.worker.log_event(PROGRESS_TOPIC, {"job": job_id, "worker": self.worker.address, **event})

    def should_stop(self, job_id: str) -> bool:
        from distributed import Event

        now = time.monotonic()
        if not self._stop and now - self._checked > 0.2:  # one scheduler round trip per 0.2 s at most
            self._checked = now
            self._stop = Event(cancel_event_name(job_id)).is_set()  # type: ignore[no-untyped-call]
        return self._stop

    def checkpoint(self, job_id: str, blob: bytes) -> None:
        """Hand the checkpoint to the service, which stores it on its own disk.

        Dask workers need not share the service's disk, so the blob goes to a named scheduler
        ``Variable`` (which keeps only the latest value: the scheduler's memory holds one
        checkpoint per running job, not a history as a pub-sub topic's event log would) and a
        ``checkpoint`` event tells the service to fetch it (dask_executor.py).
        """
        from distributed import Event, Variable

        Variable(checkpoint_variable_name(job_id)).set(blob)  # type: ignore[no-untyped-call]
        Event(checkpoint_event_name(job_id)).set()  # type: ignore[no-untyped-call]
        self.report(job_id, {"event": "checkpoint", "bytes": len(blob)})

    def latest_checkpoint(self, job_id: str) -> bytes | None:
        """The checkpoint an earlier attempt of this job left on the scheduler, if any.

        Dask re-runs a task whose worker was lost with its original arguments, i.e. from the
        start (issue 26); the attempt reads the checkpoint its predecessor left instead.
        """
        from distributed import Event, Variable

        if not Event(checkpoint_event_name(job_id)).is_set():  # type: ignore[no-untyped-call]
            return None
        try:
            blob = Variable(checkpoint_variable_name(job_id)).get(timeout=10)  # type: ignore[no-untyped-call]
        except Exception:  # gone meanwhile: run from the given state
            return None
        return blob if isinstance(blob, bytes) else None


def run_dask(
    job_id: str, request_json: bytes, resume_npz: bytes | None = None, checkpoint_s: float | None = None
) -> dict[str, Any]:
    limit_threads()
    channel = _DaskChannel()
    resume_npz = channel.latest_checkpoint(job_id) or resume_npz
    return solve(job_id, request_json, resume_npz, channel, checkpoint_s)
