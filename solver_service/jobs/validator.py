"""Request validation in helper processes, off the API's critical path (issue 14).

``validate_request`` builds the solver's geometry (quadrature points, Jacobians, fibre frames,
constraints): tenths of a second of numpy work for a few hundred elements. Run in the API
process it would hold the GIL against every status request; here it runs in
``workers`` spawned helper processes (not niced: a client is waiting), each its own
one-process pool (a *slot*), so that:

* several submissions validate at once, and one slow validation occupies one slot only;
* a validation that runs past ``timeout_s`` is stopped by killing its process (a thread
  cannot be interrupted) and refused with a 422; a fresh helper takes the slot;
* a helper that dies (killed, out of memory) is replaced and the request tried once more;
* one more helper, the *fast lane*, validates only small requests (at most
  ``fast_lane_elements`` elements): a small request takes a general slot if one is free,
  else waits for the fast lane, so even two large (slow but valid) submissions holding both
  general slots delay it by one small validation at most.

The cheap checks (limits, declared sizes, cost) run in the API process *before* a slot is
taken (:func:`solver_service.limits.check_request`), so a hostile document never waits for a slot
and never delays a good one. ``DocumentError`` does not survive pickling (its ``__init__``
takes two arguments), so a helper returns ``("error", [(path, message), …])`` and the error
is raised again on this side; any other exception is an incident (logged with its
traceback in the helper, ``("internal", id)`` here).
"""

from __future__ import annotations

import multiprocessing
import os
import queue
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import anyio.to_thread
from anyio import CapacityLimiter

from shared.documents.errors import DocumentError
from solver_service.limits import DEFAULT_LIMITS, LimitError, Limits

from . import intake
from .incidents import record
from .runner.task import init_helper


class ValidationIncident(Exception):
    """A validation failed for a reason other than the document (a bug): the API answers 500."""

    def __init__(self, incident: str) -> None:
        super().__init__(f"validation failed unexpectedly (incident {incident})")
        self.incident = incident


def _check(data: dict[str, Any], limits: Limits) -> tuple[Any, ...]:
    try:
        return ("ok", intake.prepare_resolved(data, limits))
    except LimitError as exc:
        return ("error", exc.items)
    except DocumentError as exc:
        return ("error", [(exc.path, exc.message)])
    except Exception as exc:  # a bug: the traceback stays in this process's log
        return ("internal", record("request validation", exc))


def _warm() -> None:
    """Validate a one-element beam, so the first client request pays no imports or first calls."""
    from shared.documents.document_files import to_jsonable
    from shared.templates.beam import beam

    mesh = to_jsonable(beam(nx=1).to_dict())
    request = {
        "format": "hermite-heart-simulation-request",
        "version": 1,
        "mesh": mesh,
        "materials": [{"model": "neo_hookean", "parameters": {"mu": 1.0}}],
        "fibres": {"rule": "uniform", "fibre": [1, 0, 0], "sheet": [0, 1, 0]},
        "constraints": [{"face_set": "x0", "components": [0, 1, 2]}],
        "loads": [{"type": "pressure", "face_set": "x1", "value": 0.1}],
        "probes": [{"name": "tip", "point": [1.0, 0.5, 0.5]}],
    }
    try:
        intake.prepare_resolved(request)
    except Exception:  # warming is best effort; a real request reports its own errors
        pass


def _unpack(out: tuple[Any, ...]) -> intake.Prepared:
    if out[0] == "error":
        items = [(str(p), str(m)) for p, m in out[1]]
        if len(items) == 1:
            raise DocumentError(*items[0])
        raise LimitError(items[0][0], items[0][1], items)
    if out[0] == "internal":
        raise ValidationIncident(out[1])
    return out[1]  # type: ignore[no-any-return]


class _Slot:
    """One helper process (a one-worker pool), warmed up as soon as it exists."""

    def __init__(self, ctx: Any) -> None:
        self.pool = ProcessPoolExecutor(
            max_workers=1, mp_context=ctx, initializer=init_helper, initargs=(os.getpid(),)
        )
        self.pool.submit(_warm)

    def submit(self, data: dict[str, Any], limits: Limits) -> Future[tuple[Any, ...]]:
        return self.pool.submit(_check, data, limits)

    def kill(self) -> None:
        for proc in list(getattr(self.pool, "_processes", {}).values()):
            try:
                proc.kill()
            except (OSError, AttributeError):
                pass
        self.pool.shutdown(wait=False, cancel_futures=True)


def _elements(data: dict[str, Any]) -> int:
    mesh = data.get("mesh")
    elements = mesh.get("elements") if isinstance(mesh, dict) else None
    if isinstance(elements, list):
        return len(elements)
    shape = getattr(elements, "shape", None)  # an NPZ document's array
    return int(shape[0]) if shape else 0


class Validator:
    """``workers`` helper processes (+ the fast lane); :meth:`prepare` validates one request
    within ``timeout_s``."""

    def __init__(
        self,
        workers: int = 2,
        timeout_s: float = 30.0,
        limits: Limits = DEFAULT_LIMITS,
        fast_lane_elements: int = 500,
    ) -> None:
        self._ctx = multiprocessing.get_context("spawn")
        self.timeout_s = timeout_s
        self.limits = limits
        self.workers = workers
        self.fast_lane_elements = fast_lane_elements
        self._free: queue.Queue[_Slot] = queue.Queue()
        self._fast: queue.Queue[_Slot] = queue.Queue()
        self._all: list[_Slot] = []
        self._waiters: CapacityLimiter | None = None  # made on the event loop, at first use
        for lane, count in ((self._free, workers), (self._fast, 1 if fast_lane_elements > 0 else 0)):
            for _ in range(count):
                slot = _Slot(self._ctx)
                self._all.append(slot)
                lane.put(slot)

    def _acquire(self, data: dict[str, Any]) -> tuple[_Slot, queue.Queue[_Slot]]:
        """A free general slot; for a small request, the fast lane if none is free."""
        if self.fast_lane_elements > 0 and _elements(data) <= self.fast_lane_elements:
            try:
                return self._free.get_nowait(), self._free
            except queue.Empty:
                return self._fast.get(), self._fast
        return self._free.get(), self._free

    def _replace(self, slot: _Slot) -> _Slot:
        slot.kill()
        fresh = _Slot(self._ctx)
        self._all = [fresh if s is slot else s for s in self._all]
        return fresh

    def run(self, data: dict[str, Any]) -> intake.Prepared:
        """Validate in a free slot (waiting for one), within the time limit; blocking."""
        slot, lane = self._acquire(data)
        try:
            for attempt in (1, 2):
                try:
                    out = slot.submit(data, self.limits).result(timeout=self.timeout_s)
                    return _unpack(out)
                except FutureTimeout:
                    slot = self._replace(slot)
                    raise DocumentError(
                        "$",
                        f"validation took longer than {self.timeout_s:g} s and was stopped; the "
                        "request is too large for this service (see its limits)",
                    ) from None
                except (BrokenProcessPool, RuntimeError):
                    # The helper died under this request (or the pool was shut down): once more.
                    slot = self._replace(slot)
                    if attempt == 2:
                        raise
            raise AssertionError("unreachable")
        finally:
            lane.put(slot)

    async def prepare(self, data: dict[str, Any]) -> intake.Prepared:
        """Validate one resolved request without blocking the event loop."""
        return await self.in_thread(self.run, data)

    async def in_thread(self, fn: Any, *args: Any) -> Any:
        """``fn(*args)``, which waits for validations, in a thread of the validator's own.

        A thread waiting for a helper process holds no GIL but would hold one of the API's
        few pool threads (``api_threads``) for the whole validation; these threads are apart
        (up to 64 at once), so waiting submissions never delay the service's short work.
        """
        if self._waiters is None:
            self._waiters = CapacityLimiter(64)
        return await anyio.to_thread.run_sync(fn, *args, limiter=self._waiters)

    def prepare_many(self, items: list[dict[str, Any]]) -> list[intake.Prepared | DocumentError]:
        """Validate several (a sweep's grid points) across the slots; each a Prepared or its error."""

        def one(data: dict[str, Any]) -> intake.Prepared | DocumentError:
            try:
                return self.run(data)
            except DocumentError as exc:
                return exc

        with ThreadPoolExecutor(max_workers=self.workers) as pool:
            return list(pool.map(one, items))

    def shutdown(self) -> None:
        for slot in self._all:
            slot.pool.shutdown(wait=False, cancel_futures=True)
