"""The static protocol: load stepping of a request's loads from λ = 0 to 1 (moved from simulate.py).

Every converged load step is recorded (parameters, pressure field, cavity volumes, probes with
strain and stress); a failed step is cut in half up to ``load_steps.max_cuts`` times
(:mod:`solver_service.mechanics.load_stepping`). ``resume_from`` continues a solution of the same
mesh from its last step. Progress dicts: ``{"step", "load_fraction", "newton_iteration",
"residual", "elapsed_s"}``; ``should_stop`` is polled between load steps.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from shared.documents.solution_document import SolutionDocument
from shared.numerics.cavity import cavity_volume
from shared.numerics.geometry import at_points

from ..fem.space import trilinear_basis
from ..mechanics import load_stepping
from ..mechanics.linear_solver import LinearSolver
from ..mechanics.newton import NewtonOptions
from ..mechanics.probes import deformation_at, stress_at

Progress = Callable[[dict], None]


def run_static(
    request: SimulationRequest,
    *,
    progress: Progress | None,
    should_stop: Callable[[], bool] | None,
    resume_from: SolutionDocument | None,
) -> SolutionDocument:
    from ..mechanics.setup import build

    t0 = time.perf_counter()
    setup = build(request)
    mesh, problem = setup.mesh, setup.problem
    dm = problem.dofmap
    sv = request.solver
    solver = LinearSolver(sv["linear_solver"])
    options = NewtonOptions(
        max_iterations=sv["max_iterations"],
        rtol=sv["rtol"],
        line_search=sv["line_search"],
        **{
            k: sv[k]
            for k in (
                "strategy",
                "krylov_max",
                "krylov_rtol",
                "krylov_adaptive",
                "refactor_after",
                "refactor_rate",
                "anderson",
                "secant_window",
                "secant_factor_cost",
                "secant_finish",
            )
            if k in sv
        },
    )
    X = problem.space.X
    cavities = {name: mesh.face_sets[fs] for name, fs in mesh.cavities.items()}
    # the per-step record: lists per step, and per cavity / probe / load a list per step
    record: dict[str, Any] = {
        "lf": [],
        "par": [],
        "pf": [],
        "its": [],
        "res": [],
        "vol": {k: [] for k in cavities},
        "probe": {p[0]: [] for p in setup.probes},
        "strain": {p[0]: [] for p in setup.probes},
        "cauchy": {p[0]: [] for p in setup.probes},
        "pk2": {p[0]: [] for p in setup.probes},
        "loads": {},
    }
    x0 = np.zeros(dm.n_dofs)
    lam0 = 0.0
    if resume_from is not None and resume_from.n_steps:
        if resume_from.mesh_digest != mesh.digest():
            raise DocumentError("resume_from.mesh_digest", "the solution belongs to another mesh")
        x0[: dm.n_u] = (resume_from.parameters[-1] - mesh.parameters).reshape(-1)
        x0 = dm.restrict(x0)  # valve-plane masters from the stored ring displacements
        if dm.n_p and resume_from.pressure_field.shape[1] == dm.n_p:
            x0[dm.n_u : dm.n_u + dm.n_p] = resume_from.pressure_field[-1]
        lam0 = float(resume_from.load_fraction[-1])
        for s in range(resume_from.n_steps):
            _append(record, resume_from, s)

    def on_step(lam: float, result) -> None:
        x = dm.expand(result.x)  # valve-plane slaves u = T z from their masters
        par = mesh.parameters + x[: dm.n_u].reshape(-1, 3)
        xe = mesh.element_values(par)
        record["lf"].append(lam)
        record["par"].append(par)
        record["pf"].append(x[dm.n_u : dm.n_u + dm.n_p].copy())
        record["its"].append(result.iterations)
        record["res"].append(list(result.residuals))
        for name, faces in cavities.items():
            record["vol"][name].append(cavity_volume(mesh.elements, xe, faces))
        pe = dm.gather(x)[:, 192:] if dm.n_p else None
        for (name, e, xi), law in zip(setup.probes, setup.probe_laws, strict=True):
            val, _ = at_points(xe, [e], xi[None, :])
            record["probe"][name].append(val[0])
            F = deformation_at(X, xe, e, xi)
            record["strain"][name].append(0.5 * (F.T @ F - np.eye(3)))
            p = 0.0 if pe is None else float(pe[e] @ trilinear_basis(np.clip(xi, 1e-6, 1 - 1e-6)[None])[0])
            S, sigma = stress_at(F, law, lam, p)
            record["pk2"][name].append(S)
            record["cauchy"][name].append(sigma)
        for ld in request.loads:
            key = ld.get("name") or f"active_tension:{ld.get('element_set') or 'all'}"
            record["loads"].setdefault(key, []).append(lam * ld["value"])

    out = load_stepping.run(
        problem,
        x0,
        lam0,
        request.load_steps["count"],
        request.load_steps["max_cuts"],
        solver,
        options,
        on_step,
        progress,
        should_stop,
    )
    total = time.perf_counter() - t0
    n_steps = len(record["lf"])
    P = mesh.n_parameters
    ref_vol = {name: cavity_volume(mesh.elements, X, faces) for name, faces in cavities.items()}
    assembly = getattr(problem, "assembly_s", 0.0)
    return SolutionDocument(
        mesh_digest=mesh.digest(),
        request_digest=request.digest(),
        outcome=out.outcome,
        n_dofs=dm.n_dofs,
        load_fraction=np.asarray(record["lf"], dtype=float),
        parameters=np.asarray(record["par"], dtype=float).reshape(n_steps, P, 3),
        pressure_field=np.asarray(record["pf"], dtype=float).reshape(n_steps, -1)
        if n_steps
        else np.zeros((0, 0)),
        newton_iterations=np.asarray(record["its"], dtype=np.int64),
        residuals=record["res"],
        loads={k: np.asarray(v, dtype=float) for k, v in record["loads"].items()},
        cavity_volumes={k: np.asarray(v, dtype=float) for k, v in record["vol"].items()},
        probes={k: np.asarray(v, dtype=float).reshape(n_steps, 3) for k, v in record["probe"].items()},
        probe_strain={
            k: np.asarray(v, dtype=float).reshape(n_steps, 3, 3) for k, v in record["strain"].items()
        },
        probe_stress={
            k: np.asarray(v, dtype=float).reshape(n_steps, 3, 3) for k, v in record["cauchy"].items()
        },
        probe_pk2={k: np.asarray(v, dtype=float).reshape(n_steps, 3, 3) for k, v in record["pk2"].items()},
        reference_cavity_volumes=ref_vol,
        failure=out.failure,
        timings={
            "total_s": total,
            "setup_s": setup.setup_s,
            "assembly_s": assembly,
            "factorisation_s": solver.factor_s,
            "solve_s": solver.solve_s,
            "linear_solves": solver.calls,
            "factorisations": solver.factorisations,
            "back_solves": solver.back_solves,
            "krylov_iterations": solver.krylov_iterations,
            "krylov_s": solver.krylov_s,
        },
        metadata={
            "linear_solver": ",".join(sorted(solver.used)) or solver.backend,
            "n_free_dofs": dm.n_free,
            "nnz": dm.nnz,
        },
    )


def _append(record: dict, sol: SolutionDocument, s: int) -> None:
    record["lf"].append(float(sol.load_fraction[s]))
    record["par"].append(sol.parameters[s])
    record["pf"].append(sol.pressure_field[s])
    record["its"].append(int(sol.newton_iterations[s]))
    record["res"].append(list(sol.residuals[s]))
    for k in record["vol"]:
        if k in sol.cavity_volumes:
            record["vol"][k].append(float(sol.cavity_volumes[k][s]))
    for k in record["probe"]:
        if k in sol.probes:
            record["probe"][k].append(sol.probes[k][s])
            record["strain"][k].append(sol.probe_strain[k][s])
            # a solution written before probe stresses existed resumes with NaN for them
            nan = np.full((3, 3), np.nan)
            record["cauchy"][k].append(sol.probe_stress[k][s] if k in sol.probe_stress else nan)
            record["pk2"][k].append(sol.probe_pk2[k][s] if k in sol.probe_pk2 else nan)
    for k, v in sol.loads.items():
        record["loads"].setdefault(k, []).append(float(v[s]))
