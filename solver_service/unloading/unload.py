"""Unloaded reference states (``../shared/docs/physiology.md`` §4.2, §4.3).

Two methods, both on the passive model of the beat (its laws,
:func:`shared.documents.beat_request.beat_materials`: reduced Holzapfel–Ogden of Jafari 2019,
the atria twice as stiff; mixed u–p incompressibility, nodal fibres, the beat's valve plane fixed):

- **Klotz deflation** (§4.2): V0 = EDV·(0.6 − 0.006·EDP) per ventricle (:mod:`.klotz`), then
  volume-constrained passive solves from the loaded (imaged) geometry down to V0 — the bordered
  Newton of :mod:`solver_service.mechanics.coupling` with a "0D side" that prescribes the cavity
  volumes (V0D(P) = V_target, ∂V0D/∂P = 0: the cavity pressures are Lagrange multipliers,
  negative while deflating), in ``steps`` equal volume decrements. Incompressibility keeps the
  wall volume; |ΔV_wall|/V_wall is measured and reported (the mixed form holds J = 1 weakly, so
  it is small but not zero).
- **Fixed point / backward displacement** (§4.3, Sellier 2011, Bols 2013):
  X^{k+1} = x_target − u(X^k), u the displacement of the forward passive inflation of X^k to
  EDP, applied to *all* geometric parameters (positions and Hermite derivatives), until
  ‖x(X^k) − x_target‖/‖x_target‖ < tol (1e-4), at most ``max_iterations`` (10), optionally with
  Aitken relaxation.

The new reference is a MeshDocument with the deformed ``parameters`` (positions *and*
derivatives). Scale factors: the element map (its weights hold the arc-length scale factors of
the loaded mesh) is kept unchanged. The displacement lives in the same space (the solver uses
the document's own map for u), so ``X_new = X + u`` is exactly the deformed geometry element by
element and stays G1 where the loaded mesh was; only the derivative parameters no longer have
unit arc length, which changes the parameterisation, not the geometry. Recomputing scale factors
would re-fit the map and move the geometry; we do not.

Fibres: the nodal frames (``node_fields.fibre_frame``, interpolated log-Euclidean per element)
are kept, node by node, on the unloaded reference. They are a material field attached to the
nodes, so every tissue point keeps its frame; what is not done is the push-back of the frame by
F⁻¹ (the unloading deformation is mostly a wall-normal thickening and a cavity shrink, which turn
the fibres little). Recomputing them by the template rule on every iterate was tried first: the
rule's nearest-surface search makes the fixed-point map non-smooth and the iteration stalled at
a parameter error of ~1e-3 on the human LV (errors 8e-2, 2e-2, 3.9e-3, 1.5e-3, 4.0e-3, 9.5e-4,
2.6e-3, ...), whereas kept frames give a smooth map.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shared.documents.beat_request import beat_materials
from shared.documents.errors import DocumentError
from shared.documents.mesh_document import MeshDocument
from shared.documents.simulation_request import FORMAT, SimulationRequest
from shared.documents.valve_plane import valve_plane_face_set
from shared.numerics.cavity import cavity_plan, volume
from shared.numerics.geometry import element_volumes
from shared.physiology import fibres

from ..circulation.metrics import MMHG_TO_KPA
from ..mechanics import load_stepping
from ..mechanics.coupled_body import FEBody
from ..mechanics.coupling import coupled_options, solve_step
from ..mechanics.linear_solver import LinearSolver
from ..mechanics.newton import NewtonOptions
from .klotz import klotz_edpvr

ML = 1000.0  # mm^3 per mL
# The passive solves' Newton, to rtol 1e-9: the secant strategy (newton.py: modified Newton with
# a multisecant memory and cost-based refactorisation) reaches the same states as full Newton
# (volumes equal to 1e-12 mL on the draft biventricular heart's unloading check) with about half
# its CPU, since full Newton factorises the tangent in every iteration; full Newton is the
# fallback of a failed secant solve (FULL_NEWTON).
PASSIVE_NEWTON = NewtonOptions(max_iterations=80, rtol=1e-9, strategy="secant")
FULL_NEWTON = NewtonOptions(max_iterations=25, rtol=1e-9)


@dataclass
class PassiveModel:
    """The passive FE model of a reference mesh with one pressure load per cavity."""

    mesh: MeshDocument
    problem: Any
    body: FEBody
    chambers: tuple[str, ...]

    @property
    def dofmap(self):
        return self.problem.dofmap

    def deformed_parameters(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Global parameters (P, 3) of the state x (valve-plane slaves expanded)."""
        dm = self.dofmap
        return self.mesh.parameters + dm.expand(x)[: dm.n_u].reshape(-1, 3)


def passive_request(
    mesh: MeshDocument,
    chambers: tuple[str, ...] | None = None,
    *,
    fixed_face_set: str | None = None,
    materials: list[dict] | None = None,
) -> SimulationRequest:
    """The passive model's request: mixed, nodal fibres, ``fixed_face_set`` fixed (default the
    mesh's valve plane, :func:`shared.documents.valve_plane.valve_plane_face_set`), a pressure load
    ``cavity.<c>`` per chamber (default every lv/rv/la/ra cavity).

    ``materials``: the request's ``materials`` list; default the beat's own laws,
    :func:`shared.documents.beat_request.beat_materials` (HO of Jafari 2019, the atria's element
    sets LA/RA stiffened), so that what is unloaded is the heart that beats."""
    if fixed_face_set is None:
        fixed_face_set = valve_plane_face_set(mesh)
    chambers = tuple(chambers or [c for c in mesh.cavities if c in ("lv", "rv", "la", "ra")])
    for c in chambers:
        if c not in mesh.cavities:
            raise DocumentError(
                f"cavities.{c}", f"unknown cavity {c!r}; the mesh has {sorted(mesh.cavities)}"
            )
    if fixed_face_set not in mesh.face_sets:
        raise DocumentError(
            "constraints", f"face set {fixed_face_set!r} missing; the mesh has {sorted(mesh.face_sets)}"
        )
    if fibres.FIELD not in mesh.node_fields:
        raise DocumentError("node_fields.fibre_frame", "the mesh needs nodal fibre frames")
    data = {
        "format": FORMAT,
        "version": 1,
        "mesh": mesh.to_dict(),
        "materials": beat_materials(mesh) if materials is None else materials,
        "incompressibility": {"method": "mixed", "pressure": "continuous"},
        "fibres": {"rule": "nodal"},
        "loads": [
            {"type": "pressure", "face_set": mesh.cavities[c], "value": 0.0, "name": f"cavity.{c}"}
            for c in chambers
        ],
        "constraints": [{"face_set": fixed_face_set, "components": [0, 1, 2], "labels": "face"}],
        "load_steps": {"count": 4, "max_cuts": 6},
        "solver": {"max_iterations": 25, "rtol": 1e-9, "linear_solver": "auto"},
    }
    return SimulationRequest.from_dict(data)


def passive_model(mesh: MeshDocument, chambers: tuple[str, ...] | None = None, **options) -> PassiveModel:
    """Assemble the model of :func:`passive_request` (same arguments) with its cavity plans."""
    from ..simulate import build

    req = passive_request(mesh, chambers, **options)
    setup = build(req)
    problem = setup.problem
    names = [ld["name"] for ld in req.loads]
    chambers = tuple(n.split(".", 1)[1] for n in names)
    plans = [cavity_plan(mesh.elements, mesh.face_sets[mesh.cavities[c]]) for c in chambers]
    return PassiveModel(setup.mesh, problem, FEBody(problem, names, plans), chambers)


def cavity_volumes_ml(mesh: MeshDocument, parameters=None) -> dict[str, float]:
    """Cavity volumes (mL) of ``mesh`` (at ``parameters``), lids included (shared.numerics.cavity)."""
    X = mesh.element_values(parameters)
    return {
        c: volume(cavity_plan(mesh.elements, mesh.face_sets[f]), X) / ML for c, f in mesh.cavities.items()
    }


def wall_volume_mm3(mesh: MeshDocument, parameters=None) -> float:
    return float(element_volumes(mesh.element_values(parameters)).sum())


def inflate(
    model: PassiveModel,
    pressures_mmhg: dict[str, float],
    steps: int = 4,
    max_cuts: int = 6,
    x0: NDArray[np.float64] | None = None,
    options: NewtonOptions | None = None,
) -> tuple[NDArray[np.float64], dict]:
    """Forward passive inflation of the model's reference to the cavity pressures (mmHg).

    ``x0``: the unknowns to start the load stepping from (default zero: the unloaded reference);
    a nearby solution of the same mesh (the previous fixed-point iterate's) with ``steps`` 1
    makes it a Newton solve at the full load. Returns the full unknowns x and {outcome,
    volumes_ml, wall_s}; raises RuntimeError when the load stepping fails.
    """
    problem = model.problem
    t0 = time.perf_counter()
    base = list(problem.pressures)
    problem.pressures = [
        dataclasses.replace(ld, value=float(pressures_mmhg[ld.name.split(".", 1)[1]]) * MMHG_TO_KPA)
        if ld.name.startswith("cavity.")
        else ld
        for ld in base
    ]
    x = np.zeros(model.dofmap.n_dofs) if x0 is None else np.array(x0, dtype=float)
    if problem.prescribed is not None:
        x[~model.dofmap.free] = problem.prescribed[~model.dofmap.free]

    def stepped(opts: NewtonOptions):
        solver = LinearSolver("auto")
        return load_stepping.run(problem, x, 0.0, steps, max_cuts, solver, opts, lambda lam, res: None)

    try:
        out = stepped(options or PASSIVE_NEWTON)
        if out.outcome != "converged" and options is None:  # the default secant failed: full Newton
            out = stepped(FULL_NEWTON)
    finally:
        problem.pressures = base
    if out.outcome != "converged":
        raise RuntimeError(
            f"passive inflation {out.outcome} at load fraction {out.load_fraction:.3g}: {out.failure}"
        )
    v = model.body.volumes(out.x) / ML
    return out.x, {
        "outcome": out.outcome,
        "volumes_ml": dict(zip(model.chambers, v.tolist(), strict=True)),
        "wall_s": time.perf_counter() - t0,
    }


def _new_reference(mesh: MeshDocument, parameters: NDArray[np.float64], note: dict) -> MeshDocument:
    """The unloaded reference: deformed parameters, the same element map, the same nodal frames."""
    meta = dict(mesh.metadata)
    meta["unloading"] = {**note, "fibres": "nodal frames of the loaded mesh kept"}
    return MeshDocument.from_dict(
        replace(mesh, parameters=np.asarray(parameters, dtype=float), metadata=meta).to_dict()
    )


def klotz_unload(
    mesh: MeshDocument,
    edv_ml: dict[str, float],
    edp_mmhg: dict[str, float],
    *,
    steps: int = 8,
    tol: float = 1e-4,
    log: Callable[[str], None] | None = None,
) -> tuple[MeshDocument, dict]:
    """Klotz deflation of ``mesh`` (the loaded geometry) to V0 per chamber (see module docstring).

    Parameters
    ----------
    edv_ml, edp_mmhg : {chamber: float}
        The loaded state's EDV (mL; e.g. the mesh's own cavity volumes) and its assumed EDP (mmHg)
        for every chamber to deflate (the others are left free, at zero pressure).
    steps : int
        Equal volume decrements from the mesh's volumes to V0 (each halved on failure, 4 times).
    tol : float
        Required relative volume error |V − V0|/V0 at the end.

    Returns
    -------
    (MeshDocument, dict)
        The unloaded reference and a report (V0, reached volumes and errors, wall volume change,
        cavity pressures at V0 in mmHg, Newton iterations, wall time).
    """
    t0 = time.perf_counter()
    chambers = tuple(edv_ml)
    if set(edp_mmhg) != set(chambers):
        raise DocumentError("edp", f"give an EDP for exactly the chambers {sorted(chambers)}")
    curves = {c: klotz_edpvr(float(edv_ml[c]), float(edp_mmhg[c]), path=f"klotz.{c}") for c in chambers}
    model = passive_model(mesh, chambers)
    body = model.body
    x = np.zeros(model.dofmap.n_dofs)
    v_start = body.volumes(x)
    v0 = np.array([curves[c].v0 * ML for c in chambers])
    solver = LinearSolver("auto")
    opts = coupled_options(max_iterations=25, rtol=1e-9, vtol=min(1e-6, tol / 10))
    P = np.zeros(len(chambers))
    frac, incr, its, cuts = 0.0, 1.0 / steps, 0, 0
    while frac < 1.0 - 1e-12:
        nxt = min(1.0, frac + incr)
        target = v_start + nxt * (v0 - v_start)

        def zero_d(_P, _t=target):
            return _t.copy(), np.zeros((len(_t), len(_t)))

        res = solve_step(body, zero_d, x, P, solver, opts)
        if log is not None:
            log(
                f"klotz deflation: {100 * nxt:.0f} % of the way to V0 "
                f"{'converged' if res.converged else 'failed (' + res.reason + ')'}, "
                f"P = {np.round(res.P / MMHG_TO_KPA, 2).tolist()} mmHg"
            )
        if not res.converged:
            cuts += 1
            if cuts > 4:
                raise RuntimeError(
                    f"Klotz deflation failed at {100 * frac:.0f} % of the way to V0: {res.reason}"
                )
            incr *= 0.5
            continue
        x, P, frac, cuts = res.x, res.P, nxt, 0
        its += res.iterations
    par = model.deformed_parameters(x)
    wall0, wall1 = wall_volume_mm3(mesh), wall_volume_mm3(mesh, par)
    reached = body.volumes(x)
    note = {
        "method": "klotz",
        "edv_ml": {c: float(edv_ml[c]) for c in chambers},
        "edp_mmhg": {c: float(edp_mmhg[c]) for c in chambers},
        "v0_ml": {c: curves[c].v0 for c in chambers},
        "reached_ml": dict(zip(chambers, (reached / ML).tolist(), strict=True)),
        "volume_error": dict(zip(chambers, (np.abs(reached - v0) / v0).tolist(), strict=True)),
        "pressure_at_v0_mmhg": dict(zip(chambers, (P / MMHG_TO_KPA).tolist(), strict=True)),
        "wall_volume_change": (wall1 - wall0) / wall0,
        "newton_iterations": its,
        "steps": steps,
        "wall_s": time.perf_counter() - t0,
        "scale_factors": "element map (scale factors) of the loaded mesh kept; parameters deformed",
    }
    return _new_reference(mesh, par, note), note


def fixed_point_unload(
    mesh: MeshDocument,
    edp_mmhg: dict[str, float],
    *,
    tol: float = 1e-4,
    max_iterations: int = 10,
    aitken: bool = False,
    steps: int = 4,
    log: Callable[[str], None] | None = None,
) -> tuple[MeshDocument, dict]:
    """Backward-displacement unloading of ``mesh`` (the target loaded at ``edp_mmhg``), §4.3.

    X^{k+1} = x_target − u(X^k) on all parameters; error ‖x(X^k) − x_target‖/‖x_target‖ over all
    parameters (positions and derivatives, mm); Aitken's Δ² relaxation of the update if
    ``aitken``. Raises RuntimeError when a forward solve fails; the report says whether ``tol``
    was met within ``max_iterations``.
    """
    t0 = time.perf_counter()
    chambers = tuple(edp_mmhg)
    target = mesh.parameters.copy()
    norm_t = float(np.linalg.norm(target))
    X = target.copy()
    history: list[float] = []
    omega, r_prev = 1.0, None
    converged = False
    inflations = []
    xk = None
    for k in range(max_iterations + 1):
        ref = _new_reference(mesh, X, {"method": "fixed-point", "iteration": k})
        model = passive_model(ref, chambers)
        xk, info = _warm_inflation(model, edp_mmhg, steps, xk)
        inflations.append(info)
        loaded = model.deformed_parameters(xk)
        r = target - loaded  # residual of the fixed point
        err = float(np.linalg.norm(r)) / norm_t
        history.append(err)
        if log is not None:
            log(f"fixed point: iteration {k}, error {err:.3e} (tol {tol:g}), V {info['volumes_ml']} mL")
        if err < tol:
            converged = True
            break
        if k == max_iterations:
            break
        if aitken and r_prev is not None:
            dr = (r - r_prev).ravel()
            den = float(dr @ dr)
            if den > 0:
                omega = -omega * float(r_prev.ravel() @ dr) / den
                omega = float(np.clip(omega, 0.1, 2.0))
        X = X + omega * r  # = x_target − u(X) when omega = 1
        r_prev = r
    unloaded = ref
    note = {
        "method": "fixed-point",
        "edp_mmhg": {c: float(edp_mmhg[c]) for c in chambers},
        "iterations": len(history) - 1,
        "errors": history,
        "converged": converged,
        "tol": tol,
        "aitken": aitken,
        "volumes_ml": {c: v for c, v in cavity_volumes_ml(unloaded).items() if c in chambers},
        "reinflated_ml": inflations[-1]["volumes_ml"],
        "target_ml": {c: v for c, v in cavity_volumes_ml(mesh).items() if c in chambers},
        "wall_volume_change": (wall_volume_mm3(unloaded) - wall_volume_mm3(mesh)) / wall_volume_mm3(mesh),
        "wall_s": time.perf_counter() - t0,
        "scale_factors": "element map (scale factors) of the loaded mesh kept; parameters updated",
    }
    unloaded = MeshDocument.from_dict(
        replace(unloaded, metadata={**unloaded.metadata, "unloading": note}).to_dict()
    )
    return unloaded, note


def _warm_inflation(model: PassiveModel, edp_mmhg: dict[str, float], steps: int, x_prev):
    """:func:`inflate` of a fixed-point iterate, started from the previous iterate's solution.

    X^{k+1} + u(X^k) = x_target, so that start puts the deformed geometry on the target: the
    residual left is the change of the reference, which shrinks with the fixed point's error,
    and one Newton solve at the full load replaces the ``steps`` load steps from zero. The
    converged state is the same (the passive solve's own tolerance); where that solve fails,
    the load stepping from zero runs as before.
    """
    if x_prev is not None:
        try:
            x, info = inflate(model, edp_mmhg, steps=1, max_cuts=0, x0=x_prev)
            return x, {**info, "warm_start": True}
        except RuntimeError:
            pass
    return inflate(model, edp_mmhg, steps=steps)


# Assumed end-diastolic pressures of the imaged (template) geometry, physiology.md §4.2 step 1:
# LV 8-10 mmHg, RV 4-6 mmHg; we take the middle.
DEFAULT_EDP_MMHG = {"lv": 9.0, "rv": 5.0}
# At end diastole the mitral and tricuspid valves are open (no transvalvular gradient to speak of),
# so an FE atrium's end-diastolic pressure is its ventricle's: the fixed point unloads the atria at
# the pressure of the ventricle on their side. Klotz's law is a ventricle's, so Klotz deflates the
# ventricles alone.
ATRIUM_OF_VENTRICLE = {"la": "lv", "ra": "rv"}


def reproduction_edp_mmhg(mesh: MeshDocument, method: str) -> dict[str, float]:
    """The assumed end-diastolic pressure (mmHg) of each chamber of ``mesh`` the ``method`` unloads.

    The ventricles :data:`DEFAULT_EDP_MMHG`; with ``method`` "fixed-point", FE atria (cavities
    ``la``/``ra`` beside their ventricle) too, at their ventricle's (:data:`ATRIUM_OF_VENTRICLE`).
    """
    edp: dict[str, float] = {c: DEFAULT_EDP_MMHG[c] for c in ("lv", "rv") if c in mesh.cavities}
    if method == "fixed-point":
        for atrium, ventricle in ATRIUM_OF_VENTRICLE.items():
            if atrium in mesh.cavities and ventricle in edp:
                edp[atrium] = edp[ventricle]
    return edp


def unload_for_reproduction(
    mesh: MeshDocument, method: str, log: Callable[[str], None] | None = None
) -> tuple[MeshDocument, dict]:
    """Unload a template heart taken as the ED geometry (EDV = its cavities, EDP
    :func:`reproduction_edp_mmhg`: the ventricles :data:`DEFAULT_EDP_MMHG`, FE atria their
    ventricle's under the fixed point)."""
    if method not in ("klotz", "fixed-point"):
        raise DocumentError("unload", f"must be 'klotz' or 'fixed-point', got {method!r}")
    edp = reproduction_edp_mmhg(mesh, method)
    chambers = list(edp)
    vols = cavity_volumes_ml(mesh)
    if method == "klotz":
        ref, note = klotz_unload(mesh, {c: vols[c] for c in chambers}, edp, log=log)
    else:
        ref, note = fixed_point_unload(mesh, edp, log=log)
    # every cavity of the new reference (an atrium Klotz leaves free has one too: its stored shape
    # as the ventricles' deflation left it)
    after = cavity_volumes_ml(ref)
    note = {
        **note,
        "volumes_ml": {f"{c}_unloaded_ml": v for c, v in after.items() if c in ("lv", "rv", "la", "ra")},
    }
    return ref, note


PAPER_UNLOADED_ML = {"lv": 49.0, "rv": 47.0}  # Jafari 2019 Table 3 (physiology.md §0)


def unloading_check(
    reference: MeshDocument,
    edp_mmhg: dict[str, float],
    *,
    beat_edv_ml: dict[str, float] | None = None,
    tol: float = 1e-4,
    max_iterations: int = 10,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Both unloading methods applied to the ED state of a heart whose zero-pressure reference is known.

    The reference is inflated passively to ``edp_mmhg`` (the loaded, "imaged" geometry); Klotz's
    V0 = EDV (0.6 − 0.006 EDP) is taken from that passive EDV and from ``beat_edv_ml`` (a beat's
    EDV at the same EDP), and the fixed-point method unloads the passive ED geometry. The fixed
    point must return the reference (the same passive law both ways); Klotz's empirical V0 says
    how the FE heart's EDPVR compares with the human EDPVR it was fitted to.

    Returns
    -------
    dict
        ``chambers: {c: {edp_mmhg, beat_edv_ml, passive_edv_ml, reference_ml, klotz_beat_ml,
        klotz_passive_ml, fixed_point_ml, paper_ml}}`` (mL, mmHg) and the fixed point's report
        (``fixed_point``: iterations, errors, wall time).
    """
    t0 = time.perf_counter()
    chambers = tuple(edp_mmhg)
    model = passive_model(reference, chambers)
    x, info = inflate(model, edp_mmhg)
    loaded = _new_reference(
        reference,
        model.deformed_parameters(x),
        {"method": "passive inflation of the reference", "edp_mmhg": dict(edp_mmhg)},
    )
    if log is not None:
        log(f"unloading check: passive ED state {info['volumes_ml']} mL at {edp_mmhg} mmHg")
    fp_ref, fp = fixed_point_unload(loaded, edp_mmhg, tol=tol, max_iterations=max_iterations, log=log)
    truth = cavity_volumes_ml(reference)
    back = cavity_volumes_ml(fp_ref)
    rows = {}
    for c in chambers:
        edp = float(edp_mmhg[c])
        passive = float(info["volumes_ml"][c])
        beat = None if beat_edv_ml is None else float(beat_edv_ml[c])
        rows[c] = {
            "edp_mmhg": edp,
            "beat_edv_ml": beat,
            "passive_edv_ml": passive,
            "reference_ml": float(truth[c]),
            "klotz_beat_ml": None if beat is None else klotz_edpvr(beat, edp, path=f"klotz.{c}").v0,
            "klotz_passive_ml": klotz_edpvr(passive, edp, path=f"klotz.{c}").v0,
            "fixed_point_ml": float(back[c]),
            "paper_ml": PAPER_UNLOADED_ML.get(c),
        }
    return {
        "chambers": rows,
        "fixed_point": {k: fp[k] for k in ("iterations", "errors", "converged", "tol", "wall_s")},
        "wall_s": time.perf_counter() - t0,
    }
