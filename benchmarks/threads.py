"""One thread against two on the four-chamber Newton matrix: element kernels and MUMPS.

The coarse idealised four-chamber ``reproduce jafari2019`` body (230 elements, n = 10 656 free unknowns),
at a random small displacement with the four cavity pressures at 1 kPa. In one process, for
1 and 2 threads alternately (best of ``--repeat``):

* the coupled body evaluation with the tangent (element kernels, cavity volumes) and without
  (a line-search residual), element-loop threads ``HERMITE_HEART_THREADS`` = 1 vs 2, and the
  largest difference between the two (residual and tangent: the colour order makes them equal);
* the MUMPS factorisation (``LinearSolver``, numerical refactorisation on a reused analysis)
  and a 5-right-hand-side back-solve with MUMPS's OpenBLAS on 1 vs 2 threads.

First, as a gauge of the cores this process really gets, a ``prange`` loop of two independent
iterations (no BLAS, no shared data) on 1 and 2 threads: on a free 2-core machine the second
takes half the wall time; on a shared one it may not.

Prints wall and process-CPU seconds; the ratio 1-thread wall / 2-thread wall is the speed-up.

Run: ``PYTHONPATH=. python benchmarks/threads.py [--repeat 3]`` (~1 min after compiling).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numba
import numpy as np
from threadpoolctl import threadpool_limits

from shared.documents.simulation_request import SimulationRequest
from solver_service.fem import kernels
from solver_service.mechanics.linear_solver import LinearSolver, preload_mumps
from solver_service.protocols.beat import build_beat
from solver_service.reproduction.jafari2019 import Options, prepare
from solver_service.reproduction.protocol import jafari_request


@numba.njit(parallel=True)
def _gauge(A, C, reps):  # pragma: no cover - compiled
    for t in numba.prange(C.shape[0]):
        for _ in range(reps):
            s = 0.0
            for i in range(A.shape[1]):
                for j in range(A.shape[2]):
                    s += A[t, i, j] * 1.0000001
            C[t] = s


def gauge() -> None:
    """Wall time of two independent iterations on 1 and on 2 threads."""
    A, C = np.random.default_rng(2).random((2, 64, 192)), np.zeros(2)
    for nt in (1, 2, 1, 2):
        numba.set_num_threads(nt)
        _gauge(A, C, 1)
        w0, c0 = time.perf_counter(), time.process_time()
        _gauge(A, C, 20000)
        print(
            f"gauge, {nt} thread(s): {time.perf_counter() - w0:.3f} s wall "
            f"{time.process_time() - c0:.3f} s CPU",
            flush=True,
        )
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


def timed(fn, repeat: int):
    best_w, best_c, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        best_w = min(best_w, time.perf_counter() - w0)
        best_c = min(best_c, time.process_time() - c0)
    return best_w, best_c, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    preload_mumps()
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as kernels.threads() sets it
    print(f"load {os.getloadavg()[0]:.2f}, cores {os.cpu_count()}", flush=True)
    gauge()
    mesh, _, _ = prepare(Options(out=Path("."), mesh="four-chamber", anatomy="idealised", quick=True))
    model = build_beat(SimulationRequest.from_dict(jafari_request(mesh, beats=1)))
    body = model.body
    n_dofs = body.problem.dofmap.n_dofs
    x = 1e-3 * np.random.default_rng(0).standard_normal(n_dofs)
    P = np.ones(len(body.loads))
    evs = {}
    runs = [(1, kernels.BATCH), (2, kernels.BATCH), (1, kernels.BATCH)]  # first pair: compile
    runs += [(2, b) for b in (2, kernels.BATCH, 32)] + [(1, kernels.BATCH)]
    for threads, batch in runs:
        os.environ["HERMITE_HEART_THREADS"] = str(threads)
        kernels.BATCH = batch
        body.problem._cache.pop("kernel", None)
        with threadpool_limits(limits=1):
            wt, ct, ev = timed(lambda: body.evaluate(x, P, True), args.repeat)
            wr, cr, _ = timed(lambda: body.evaluate(x, P, False), args.repeat)
        evs[threads] = ev
        print(
            f"element threads {threads} batch {batch:2d}: evaluation with tangent {1e3 * wt:7.1f} ms wall "
            f"{1e3 * ct:7.1f} ms CPU; residual only {1e3 * wr:6.1f} ms wall {1e3 * cr:6.1f} ms CPU",
            flush=True,
        )
    a, b = evs[1], evs[2]
    dr = np.abs(a.residual - b.residual).max() / np.abs(a.residual).max()
    dk = abs(a.tangent - b.tangent).max() / abs(a.tangent).max()
    print(f"1 vs 2 element threads: residual differs by {dr:.1e}, tangent by {dk:.1e} (relative max)")
    free = body.free
    K = a.tangent[free][:, free].tocsr() if a.tangent.shape[0] == n_dofs else a.tangent
    B = np.random.default_rng(1).standard_normal((K.shape[0], 5))
    solver = LinearSolver("mumps")
    for threads in (1, 2, 1, 2):
        with threadpool_limits(limits=threads):
            wf, cf, _ = timed(lambda: solver.factorise(K), args.repeat)
            ws, cs, X = timed(lambda: solver.back_solve(B), args.repeat)
        print(
            f"MUMPS BLAS threads {threads}: factorisation {wf:5.2f} s wall {cf:5.2f} s CPU; "
            f"5-rhs back-solve {1e3 * ws:6.1f} ms wall {1e3 * cs:6.1f} ms CPU; "
            f"residual {np.linalg.norm(K @ X - B) / np.linalg.norm(B):.1e}",
            flush=True,
        )


if __name__ == "__main__":
    main()
