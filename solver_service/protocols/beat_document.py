"""The solution document of a beat run, from its model and its state (protocols/beat.py)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from shared.documents.simulation_request import SimulationRequest
from shared.documents.solution_document import SolutionDocument
from shared.numerics.cavity import volume

from ..circulation import r1
from .beat_model import BeatModel
from .beat_state import GAUSS, BeatState


def beat_document(
    request: SimulationRequest,
    model: BeatModel,
    state: BeatState | None,
    outcome: str,
    failure: dict | None,
    t_wall: float,
    solver,
    extra: dict,
) -> SolutionDocument:
    """The run's :class:`SolutionDocument`: ``state``'s record (None: a run stopped before its
    time loop, no states), ``outcome`` and ``failure``, the timings since ``t_wall``
    (perf_counter) plus those of the earlier segments of a resumed run, and ``extra`` in the
    ``beat`` block (pre-run, inflation, fit, strategies, resume, ...)."""
    samples = [] if state is None else state.samples
    series = {} if state is None else state.series
    beats_out = [] if state is None else state.beats
    setup = model.setup
    X = setup.problem.space.X
    ref_vol = {c: volume(p, X) for c, p in zip(model.chambers, model.body.plans, strict=True)}
    mesh, dm = setup.mesh, setup.problem.dofmap
    S = len(samples)
    P = mesh.n_parameters
    times = np.array([s["t"] for s in samples], dtype=float)
    t_total = max(model.beat["beats"] * model.cycle, 1e-30)
    arrays = {}
    for key, vals in series.items():
        arrays[key] = np.asarray(vals, dtype=float)
    gauss = {}
    if S and all(key in s for s in samples for key in GAUSS):
        gauss = {name: np.asarray([s[key] for s in samples], dtype=float) for key, name in GAUSS.items()}
    beat_info = {
        "version": 1,
        "cycle_length_s": model.cycle,
        "chambers": dict(model.cavities),
        "compartments": list(r1.COMPARTMENTS),
        "flows": list(r1.FLOWS),
        "valves": list(r1.VALVES),
        "beats": beats_out,
        "sigma_scale": None if model.lumens is None else model.lumens.sigma_scale,
        "circulation_parameters": model.params.to_dict(),
        **extra,
    }
    doc = SolutionDocument(
        mesh_digest=mesh.digest(),
        request_digest=request.digest(),
        outcome=outcome,
        n_dofs=dm.n_dofs,
        load_fraction=times / t_total,
        parameters=np.asarray([s["par"] for s in samples], dtype=float).reshape(S, P, 3),
        pressure_field=np.asarray([s["pf"] for s in samples], dtype=float).reshape(S, -1)
        if S
        else np.zeros((0, 0)),
        newton_iterations=np.asarray([s["its"] for s in samples], dtype=np.int64),
        residuals=[s["res"] for s in samples],
        cavity_volumes={
            model.cavities[c]: np.asarray([s["vol"][model.cavities[c]] for s in samples], dtype=float)
            for c in model.chambers
        },
        reference_cavity_volumes={model.cavities[c]: float(v) for c, v in ref_vol.items()},
        failure=failure,
        timings={
            "total_s": time.perf_counter() - t_wall,
            "setup_s": setup.setup_s,
            "assembly_s": getattr(setup.problem, "assembly_s", 0.0),
            "factorisation_s": solver.factor_s,
            "solve_s": solver.solve_s,
            "factorisations": solver.factorisations,
            "back_solves": solver.back_solves,
            "krylov_iterations": solver.krylov_iterations,
        },
        metadata={
            "protocol": "beat",
            "linear_solver": ",".join(sorted(solver.used)) or solver.backend,
            "n_free_dofs": dm.n_free,
        },
        time=times,
        series=arrays,
        beat=beat_info,
        gauss_order=request.quadrature["order"] if gauss else 0,
        gauss_fields=gauss,
    )
    before = {} if state is None else state.timings_before
    if before:  # a resumed run: the work of the earlier segments counts too
        doc = dataclasses.replace(
            doc, timings={k: v + before.get(k, 0.0) if k != "setup_s" else v for k, v in doc.timings.items()}
        )
    return doc
