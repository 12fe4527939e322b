"""THE solver entry point: a :class:`SimulationRequest` in, a :class:`SolutionDocument` out.

It dispatches by ``request.protocol``: ``static`` (below: load stepping) or ``beat``
(:mod:`solver_service.protocols.beat`, the heartbeat coupled to the circulation).

``run_simulation`` never raises for a diverging solve (it returns ``outcome="failed"`` with a
structured ``failure``); it raises :class:`~shared.errors.DocumentError` only for a request
that :func:`validate_request` rejects. Progress dicts: ``{"step", "load_fraction",
"newton_iteration", "residual", "elapsed_s"}``; ``should_stop`` is polled between load steps.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from shared.cavity import cavity_volume
from shared.errors import DocumentError
from shared.geometry import at_points
from shared.mesh_document import MeshDocument
from shared.simulation_request import SimulationRequest
from shared.solution_document import SolutionDocument

from .fem.dofmap import build_dofmap
from .fem.faces import face_groups
from .fem.space import Space, build_space, trilinear_basis
from .mechanics import load_stepping
from .mechanics.active_stress import active_stress_tensor
from .mechanics.constraints import request_constraints
from .mechanics.fibres import land_helix_frames, nodal_frames, nodal_frames_at, uniform_frames
from .mechanics.linear_solver import LinearSolver, check_backend
from .mechanics.materials import MATERIALS
from .mechanics.newton import NewtonOptions
from .mechanics.probes import ProbeLaw, deformation_at, locate, stress_at
from .mechanics.problem import MaterialRegion, PressureLoad, Problem

Progress = Callable[[dict], None]


@dataclass
class Setup:
    mesh: MeshDocument
    problem: Problem
    probes: list[tuple[str, int, np.ndarray]]
    setup_s: float
    probe_laws: list[ProbeLaw] = field(default_factory=list)


def _mesh(request: SimulationRequest) -> MeshDocument:
    if request.mesh is None:
        raise DocumentError(
            "mesh_id",
            f"mesh {request.mesh_id!r} is not resolved; the service must inline it "
            "(SimulationRequest.with_mesh) before solving",
        )
    return request.mesh


def _element_set(mesh: MeshDocument, name: str | None, path: str) -> np.ndarray:
    if name is None:
        return np.arange(mesh.n_elements)
    if name not in mesh.element_sets:
        raise DocumentError(path, f"unknown element set {name!r}; the mesh has {sorted(mesh.element_sets)}")
    return mesh.element_sets[name]


def _regions(mesh: MeshDocument, request: SimulationRequest) -> list[MaterialRegion]:
    owner = np.full(mesh.n_elements, -1)
    for i, m in enumerate(request.materials):
        owner[_element_set(mesh, m["element_set"], f"materials[{i}].element_set")] = i
    if np.any(owner < 0):
        e = int(np.flatnonzero(owner < 0)[0])
        raise DocumentError("materials", f"element {e} has no material (no entry covers it)")
    regions = []
    for i, m in enumerate(request.materials):
        els = np.flatnonzero(owner == i)
        if els.size == 0:
            continue
        mat = MATERIALS[m["model"]](**m["parameters"])
        if m["model"] == "holzapfel_ogden" or (m["model"] == "guccione" and not mat.isotropic):
            if request.fibres["rule"] == "none":
                raise DocumentError(
                    f"materials[{i}].model",
                    f"{m['model']} with these parameters needs fibres; set fibres.rule",
                )
        S0, _ = mat.stress_tangent(np.eye(3)[None], np.eye(3)[None])
        regions.append(MaterialRegion(els, mat, float(S0[0, 0, 0])))
    return regions


def _frames(space: Space, request: SimulationRequest, mesh=None):
    if request.fibres["rule"] == "nodal":
        return nodal_frames(mesh, space.points, request.fibres["field"], request.fibres.get("axis"))
    return _frames_at(space.Xq, request)


def _frames_at(Xq: np.ndarray, request: SimulationRequest, mesh=None, element=None, xi=None):
    """Fibre frames (E, q, 3, 3) of the request's rule at reference points Xq (E, q, 3), or None.

    The ``nodal`` rule reads the mesh's frames at ``element`` (k,) and ``xi`` (k, 3) instead (E = k, q = 1).
    """
    f = request.fibres
    shape = Xq.shape[:2]
    if f["rule"] == "none":
        return None
    if f["rule"] == "nodal":
        return nodal_frames_at(mesh, element, xi, f["field"], f.get("axis"))[:, None]
    if f["rule"] == "uniform":
        return uniform_frames(shape, f["fibre"], f["sheet"])
    return land_helix_frames(Xq, tuple(f["endo"]), tuple(f["epi"]), f["endo_deg"], f["epi_deg"])


def _probe_laws(mesh, space, request, regions, vol, probes) -> list[ProbeLaw]:
    """The constitutive data at each probe (its element's material, fibre frame, active part)."""
    laws = []
    for _, e, xi in probes:
        region = next(r for r in regions if e in r.elements)
        Xp, _ = at_points(space.X, [e], xi[None, :])
        frames = _frames_at(Xp[None], request, mesh, [e], xi[None, :])
        frame = None if frames is None else frames[0, 0]
        active = None
        for i, ld in enumerate(request.loads):
            if ld["type"] != "pressure" and e in _element_set(
                mesh, ld["element_set"], f"loads[{i}].element_set"
            ):
                term = active_stress_tensor(frames, ld["value"], ld["transverse_fraction"])[0, 0]
                active = term if active is None else active + term
        laws.append(ProbeLaw(region.material, frame, active, vol, region.reference_pressure))
    return laws


def build(request: SimulationRequest) -> Setup:
    """Validate and assemble the fixed parts of a simulation (raises DocumentError)."""
    t0 = time.perf_counter()
    mesh = _mesh(request)
    try:  # a named backend must be installed here; only "auto" chooses among the installed
        check_backend(request.solver["linear_solver"])
    except ValueError as exc:
        raise DocumentError("solver.linear_solver", str(exc)) from None
    space = build_space(mesh, request.quadrature["order"])
    bad = space.detJ <= 0
    if np.any(bad):
        e, q = np.argwhere(bad)[0]
        raise DocumentError(
            "mesh.parameters",
            f"element {int(e)} is inverted or degenerate: det(dX/dxi) = "
            f"{space.detJ[e, q]:.3g} <= 0 at Gauss point {int(q)}",
        )
    regions = _regions(mesh, request)
    frames = _frames(space, request, mesh)
    # Dirichlet entries and valve planes (multi-point constraints), errors name constraints[k]
    fixed, value, mpc = request_constraints(mesh, request.constraints)
    mixed = request.incompressibility["method"] == "mixed"
    vol = (
        ("mixed", request.incompressibility.get("stabilisation", 0.0))
        if mixed
        else ("penalty", request.incompressibility["bulk_modulus"])
    )
    pressures, active = [], None
    for i, ld in enumerate(request.loads):
        if ld["type"] == "pressure":
            if ld["face_set"] not in mesh.face_sets:
                raise DocumentError(
                    f"loads[{i}].face_set",
                    f"unknown face set {ld['face_set']!r}; the mesh has {sorted(mesh.face_sets)}",
                )
            pressures.append(
                PressureLoad(
                    ld["name"],
                    face_groups(mesh.face_sets[ld["face_set"]], request.quadrature["order"]),
                    ld["value"],
                )
            )
        else:
            if frames is None:
                raise DocumentError(f"loads[{i}]", "active tension acts along fibres; set fibres.rule")
            els = _element_set(mesh, ld["element_set"], f"loads[{i}].element_set")
            tension = np.zeros(space.dV.shape)
            tension[els] = ld["value"]
            term = active_stress_tensor(frames, tension, ld["transverse_fraction"])
            active = term if active is None else active + term
    dofmap = build_dofmap(
        mesh,
        fixed,
        pressure=request.incompressibility.get("pressure", "continuous") if mixed else False,
        mpc=mpc,
    )
    prescribed = np.zeros(dofmap.n_dofs)
    prescribed[: dofmap.n_u] = value
    problem = Problem(
        space=space,
        dofmap=dofmap,
        regions=regions,
        volumetric=vol,
        frames=frames,
        active_unit=active,
        pressures=pressures,
        prescribed=prescribed,
        n_parameters=mesh.n_parameters,
    )
    probes = [
        (p["name"], *locate(mesh, space.X, p["point"], f"probes[{i}].point"))
        for i, p in enumerate(request.probes)
    ]
    laws = _probe_laws(mesh, space, request, regions, vol, probes)
    return Setup(mesh, problem, probes, time.perf_counter() - t0, laws)


def validate_request(request: SimulationRequest) -> None:
    """Raise DocumentError(path, message) for anything that would stop a solve before it starts."""
    if request.protocol == "beat":
        from .protocols.beat import build_beat

        build_beat(request)
        return
    build(request)


def run_simulation(
    request: SimulationRequest,
    *,
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
    resume_from: SolutionDocument | None = None,
) -> SolutionDocument:
    """Solve a request; see the module docstring.

    BLAS runs with ``HERMITE_HEART_BLAS_THREADS`` threads (default 1) during the solve: the
    kernels are many small batched products, where OpenBLAS threads cost more than they give,
    and the service runs one solve per worker process anyway. Measured on the 2-core machine,
    Land P2 (6x4x1): 8.7 s with OpenBLAS's default threads, 5.0 s with one.
    """
    from threadpoolctl import threadpool_limits

    threads = int(os.environ.get("HERMITE_HEART_BLAS_THREADS", "1"))
    with threadpool_limits(limits=threads):
        if request.protocol == "beat":
            from .protocols.beat import run_beat

            return run_beat(request, progress=progress, should_stop=should_stop, resume_from=resume_from)
        return _run_simulation(request, progress=progress, should_stop=should_stop, resume_from=resume_from)


def _run_simulation(
    request: SimulationRequest,
    *,
    progress: Progress | None,
    should_stop: Callable[[], bool] | None,
    resume_from: SolutionDocument | None,
) -> SolutionDocument:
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
            for k in ("strategy", "krylov_max", "krylov_rtol", "refactor_after", "refactor_rate")
            if k in sv
        },
    )
    X = problem.space.X
    cavities = {name: mesh.face_sets[fs] for name, fs in mesh.cavities.items()}
    record = {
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
