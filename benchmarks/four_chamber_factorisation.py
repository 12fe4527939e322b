"""MUMPS on the four-chamber reproduction tangent: size, fill-in, flops and options side by side.

The reduced tangent of the coarse idealised four-chamber ``reproduce jafari2019`` body (230 elements,
n = 10 656 free unknowns, the four cavity pressures at 1 kPa, zero displacement: the pattern of
every Newton matrix of the beat; at this state it is nearly symmetric and ill-conditioned, so the
GMRES counts are not the beat's), factorised by python-mumps with each ordering, as LDLᵀ of its
symmetric part (MUMPS sym = 2) with GMRES on the true matrix, with block low-rank (ICNTL 35) and
with 1 vs 2 BLAS threads for the back-solves. Prints CPU seconds (best of 2), the factor's entries,
MUMPS's flop count (RINFOG 3) and the relative residual. docs/records/reproduction-record.md "On the
four-chamber mesh" has the measured numbers (taken on the beat's own tangents).

Run: ``PYTHONPATH=. python benchmarks/four_chamber_factorisation.py`` (~1 min).
"""

from __future__ import annotations

import time
from pathlib import Path

import mumps
import numpy as np
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

from shared.documents.simulation_request import SimulationRequest
from solver_service.mechanics.linear_solver import LinearSolver
from solver_service.protocols.beat import build_beat
from solver_service.reproduction.jafari2019 import Options, prepare
from solver_service.reproduction.protocol import jafari_request


def tangent() -> sp.csr_matrix:
    mesh, _, _ = prepare(Options(out=Path("."), mesh="four-chamber", anatomy="idealised", quick=True))
    model = build_beat(SimulationRequest.from_dict(jafari_request(mesh, beats=1)))
    x = np.zeros(model.body.problem.dofmap.n_dofs)
    return model.body.evaluate(x, np.ones(len(model.body.loads)), True).tangent


def factor(K, b, label, ordering="auto", sym=False, icntl=None, cntl=None):
    n = K.shape[0]
    ctx = mumps.Context()
    ctx.set_matrix(sp.triu(K).tocoo() if sym else K.tocoo())
    if sym:  # python-mumps makes sym = 2 instances only through set_matrix(symmetric=True) on triu
        ctx.mumps_instance = mumps._mumps.dmumps(False, 2)
        ctx.mumps_instance.set_assembled_matrix(n, ctx.row, ctx.col, ctx.data)
    for k, v in (icntl or {}).items():
        ctx.mumps_instance.icntl[k] = v
    for k, v in (cntl or {}).items():
        ctx.mumps_instance.cntl[k] = v
    c0 = time.process_time()
    ctx.analyze(ordering=ordering)
    analysis = time.process_time() - c0
    times = []
    for _ in range(2):
        c0 = time.process_time()
        ctx.factor(reuse_analysis=True)
        times.append(time.process_time() - c0)
    x = np.asarray(ctx.solve(b)).real
    st = ctx.factor_stats
    res = np.linalg.norm(K @ x - b) / np.linalg.norm(b)
    print(
        f"{label:26s} {ctx.analysis_stats.ordering:6s} analysis {analysis:5.2f} s  "
        f"factor {min(times):5.2f} s CPU  "
        f"entries {st.nonzeros:.3g}  flops {st.flops:.3g}  residual {res:.1e}",
        flush=True,
    )
    return ctx


def main() -> None:
    with threadpool_limits(limits=1):
        K = tangent()
    n = K.shape[0]
    rows = np.diff(K.indptr)
    asym = sp.linalg.norm(K - K.T) / sp.linalg.norm(K)
    print(
        f"n {n}, non-zeros {K.nnz} ({100 * K.nnz / n**2:.2f} %), "
        f"per row max {rows.max()} mean {rows.mean():.0f}"
    )
    print(f"asymmetry |K - K^T| / |K| = {asym:.2e}")
    b = np.random.default_rng(0).standard_normal(n)
    with threadpool_limits(limits=1):
        base = factor(K, b, "unsymmetric (LinearSolver)")
        for o in ("amd", "amf", "qamd", "scotch", "pord", "metis"):
            factor(K, b, f"ordering {o}", ordering=o)
        factor(K, b, "BLR 1e-10 (ICNTL 35)", icntl={35: 2}, cntl={7: 1e-10})
        Ks = ((K + K.T) * 0.5).tocsr()
        for o in ("metis", "qamd"):
            ctx = factor(Ks, b, f"LDL^T of sym part {o}", ordering=o, sym=True)
        s = LinearSolver("mumps")
        s._factor = ("mumps", ctx, Ks)  # the symmetric part's factor preconditions the true K
        for rtol in (1e-8, 1e-10):
            c0 = time.process_time()
            r = s.krylov(K, b, rtol=rtol, maxiter=60)
            print(
                f"  GMRES on K, rtol {rtol:g}: {r.iterations} iterations, "
                f"{time.process_time() - c0:.2f} s CPU"
            )
    B = np.random.default_rng(1).standard_normal((n, 5))
    for threads in (1, 2):
        with threadpool_limits(limits=threads):
            c0, w0 = time.process_time(), time.perf_counter()
            for _ in range(10):
                base.solve(B)
            print(
                f"5-rhs back-solve, {threads} BLAS thread(s): {100 * (time.process_time() - c0):.1f} ms CPU, "
                f"{100 * (time.perf_counter() - w0):.1f} ms wall"
            )


if __name__ == "__main__":
    main()
