"""The reproduction's two cases (healthy, infarct) run side by side: the worker, the pool, progress
and Ctrl-C.
"""

from __future__ import annotations

import resource
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing.managers import SyncManager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from shared.documents import document_files
from shared.documents.mesh_document import MeshDocument

from . import report
from .human_heart import steady_state_pct_of
from .protocol import INFARCT_SET, jafari_request
from .stages import StageClock, case_stages

if TYPE_CHECKING:
    from .jafari2019 import Options


def log(msg: str) -> None:
    """A progress line on stderr."""
    print(msg, file=sys.stderr, flush=True)


def ignore_sigint() -> None:
    # Ctrl-C at the terminal reaches the whole process group: the main process asks the cases to
    # stop (``stop``), so the workers and the manager serving the queue must not die of it
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_case(
    case: str,
    request: dict,
    out_dir: str,
    deadline: float | None = None,
    events: Any = None,
    stop: Any = None,
    submitted: float | None = None,
) -> dict:
    """Worker: run one beat request, save its solution document, return a small summary.

    ``deadline`` (``time.time()`` seconds) or ``stop`` (an event, set on Ctrl-C): the run stops
    between time steps and keeps the beats completed by then (``outcome: cancelled``).
    ``events`` (a queue, or anything with ``put``) gets ``(case, progress event)``: every
    accepted time step, and Newton iterations at most every 0.5 s. ``submitted`` (``time.time()``
    when the case was handed to its worker): the worker's start-up is reported from it.
    """
    from shared.documents.simulation_request import SimulationRequest

    from ..mechanics.linear_solver import LinearSolver  # noqa: F401  (imports numba kernels early)
    from ..simulate import run_simulation

    t0 = time.perf_counter()
    c0 = time.process_time()
    start_delay = 0.0 if submitted is None else max(0.0, time.time() - submitted)
    req = SimulationRequest.from_dict(request)
    last = [0.0]

    def progress(p: dict) -> None:
        now = time.perf_counter()
        if events is not None and (p.get("accepted") or now - last[0] > 0.5):
            last[0] = now
            events.put((case, p))

    def should_stop() -> bool:
        return (deadline is not None and time.time() > deadline) or (stop is not None and stop.is_set())

    # through run_simulation, which holds BLAS to HERMITE_HEART_BLAS_THREADS (default 1) threads:
    # two cases on two cores with OpenBLAS's own 2 threads each made a four-chamber MUMPS
    # back-solve (5 right-hand sides) 3.6x the CPU and 4.7x the wall of one thread (89 vs 25 ms
    # CPU, 228 vs 48 ms wall at load 12)
    t_run = time.perf_counter()
    sol = run_simulation(req, progress=progress, should_stop=should_stop)
    t_save = time.perf_counter()
    path = Path(out_dir) / f"{case}.npz"
    document_files.save(sol.to_dict(), path)
    wall = time.perf_counter() - t0
    log(f"[{case}] {sol.outcome} after {wall:.0f} s, {len(sol.beat['beats'])} beat(s)")
    return {
        "case": case,
        "outcome": sol.outcome,
        "failure": sol.failure,
        "solution": str(path),
        "request_digest": req.digest(),
        "mesh_digest": sol.mesh_digest,
        "wall_s": wall,
        # the worker's start-up (from the pool's hand-over), its run, the document's saving (s)
        "start_delay_s": start_delay + (t_run - t0),
        "run_wall_s": t_save - t_run,
        "save_wall_s": time.perf_counter() - t_save,
        "cpu_s": time.process_time() - c0,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "beats": len(sol.beat["beats"]),
        "n_dofs": sol.n_dofs,
    }


def case_requests(mesh: MeshDocument, opts: Options, beats: int) -> dict[str, dict]:
    """The healthy and the infarct beat request of ``opts`` on ``mesh``
    (:func:`.protocol.jafari_request`), identical but for the infarct's contractility; their stop
    rule is :func:`.human_heart.steady_state_pct_of`'s."""
    common: dict[str, Any] = {
        "beats": beats,
        "dt_s": opts.dt_s,
        "dt_max_s": 2.0 * opts.dt_s,  # protocol.DT_MAX_S at the default step
        "prerun_beats": opts.prerun_beats,
        "fit": opts.fit,
    }
    if opts.sigma_scale is not None:
        common["sigma_scale"] = opts.sigma_scale
    if opts.c_rest is not None:
        common["c_rest"] = opts.c_rest
    if opts.circulation is not None:
        common["circulation"] = opts.circulation
    if opts.steady_state_ml is not None:  # None: the beat protocol's own criterion (1 mL)
        common["steady_state_ml"] = opts.steady_state_ml
    pct = steady_state_pct_of(opts)  # the human four-chamber heart's strict rule by default
    if pct is not None:
        common["steady_state_pct"] = pct
    return {
        "healthy": jafari_request(mesh, label="healthy", **common),
        "infarct": jafari_request(mesh, infarct_set=INFARCT_SET, label="infarct", **common),
    }


def run_cases(
    mesh: MeshDocument,
    opts: Options,
    beats: int,
    out: Path,
    tag: str = "",
    limit_min: float | None = None,
    while_running=None,
    clock: StageClock | None = None,
) -> tuple[dict, dict, Any]:
    """Healthy and infarct on ``mesh`` in parallel; (results, solution documents, the value of
    ``while_running()``, called in this process while the workers run). ``clock``: gets the
    cases' stages (:mod:`.stages`)."""
    t_cases = time.perf_counter()
    deadline = None if limit_min is None else time.time() + 60.0 * limit_min
    from shared.documents.solution_document import SolutionDocument

    requests = case_requests(mesh, opts, beats)
    names = {c: f"{c}{tag}" for c in requests}
    results: dict[str, dict] = {}
    side = side_s = None
    shown = _displays(requests, names, beats, opts.progress)
    if opts.workers > 1:
        manager = SyncManager()  # the progress queue and the stop event shared with the workers
        manager.start(ignore_sigint)
        try:
            events, stop = manager.Queue(), manager.Event()
            if opts.interrupt is not None:
                opts.interrupt.on_request(stop.set)
            drain = threading.Thread(target=_drain, args=(events, shown), daemon=True)
            drain.start()
            with ProcessPoolExecutor(max_workers=min(opts.workers, 2), initializer=ignore_sigint) as pool:
                futs = {
                    c: pool.submit(run_case, names[c], r, str(out), deadline, events, stop, time.time())
                    for c, r in requests.items()
                }
                if while_running is not None:
                    t_side = time.perf_counter()
                    side = while_running(requests["healthy"])
                    side_s = time.perf_counter() - t_side
                for c, f in futs.items():
                    results[c] = f.result()
            events.put(None)
            drain.join()
        finally:
            manager.shutdown()
    else:
        if while_running is not None:
            t_side = time.perf_counter()
            side = while_running(requests["healthy"])
            side_s = time.perf_counter() - t_side
        direct = _Direct(shown)
        stop = None if opts.interrupt is None else _Requested(opts.interrupt)
        for c, r in requests.items():
            results[c] = run_case(names[c], r, str(out), deadline, direct, stop)
    for d in shown.values():
        d.close()
    t_load = time.perf_counter()
    sols = {c: SolutionDocument.from_dict(document_files.load(r["solution"])) for c, r in results.items()}
    if clock is not None:
        clock.add(f"cases{tag}: both side by side", t_load - t_cases, f"{opts.workers} worker(s)")
        clock.add(f"cases{tag}: solution documents read back", time.perf_counter() - t_load, "")
        for c, r in results.items():
            case_stages(clock, names[c], r, sols[c])
        if side_s is not None:
            clock.beside("unloading check (main process)", side_s, "Klotz and the fixed point")
    for c, r in results.items():
        r["sigma_scale"] = requests[c]["beat"]["active"]["sigma_scale"]
        r["c_rest"] = requests[c]["beat"]["active"]["parameters"]["c_rest"]
        r["circulation"] = requests[c]["beat"]["circulation"]["parameters"]
    failed = {c: r["failure"] for c, r in results.items() if not sols[c].beat["beats"]}
    if failed:
        report.write_json({"results": results}, out / "provenance.json")
        raise RuntimeError(f"no completed beat in {sorted(failed)}{tag}: {failed}")
    return results, sols, side


def _displays(requests: dict, names: dict, beats: int, on: bool) -> dict:
    """A progress display per case (bars stacked on a terminal, lines per beat in a log)."""
    from ..progress import RunProgress

    if not on:
        return {}
    out = {}
    for i, (c, r) in enumerate(requests.items()):
        b = r["beat"]
        cycle = b.get("cycle_length_s") or 60.0 / float(b["heart_rate_bpm"])
        out[names[c]] = RunProgress(beats=beats, cycle_s=float(cycle), label=f"[{names[c]}]", position=i)
    return out


def _drain(events: Any, shown: dict) -> None:
    while (item := events.get()) is not None:
        case, event = item
        if case in shown:
            shown[case].update(event)


@dataclass
class _Direct:
    """``events`` of a case run in this process: straight to its display."""

    shown: dict

    def put(self, item: tuple[str, dict]) -> None:
        case, event = item
        if case in self.shown:
            self.shown[case].update(event)


@dataclass
class _Requested:
    """``stop`` of a case run in this process: the interrupt's flag."""

    interrupt: Any

    def is_set(self) -> bool:
        return bool(self.interrupt.requested())
