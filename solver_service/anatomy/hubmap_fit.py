"""The biventricular control mesh fitted to the HuBMAP heart (:mod:`.hubmap_target`).

The scaffold fit's start (:func:`solver_service.anatomy.biventricular_fit.start_control`: our
idealised biventricular mesh, LV ellipsoids sized from the target) with the RV measured off this
target instead of the scaffold's constants: at mid-ventricle (:data:`MID_BAND_MM`) the RV
cavity's azimuth about the LV axis gives the half-angle (and a turn about z that centres the RV
on +x), its radial reach the septum-to-free-wall depth. The fit is
:func:`shared.modelling.surface_fit.fit_to_surfaces` on the three ventricular surfaces, the base
nodes held in z = 0, with the four-chamber fit's settings (local quality backtracking with
``keep_floor``, so every element ends at scaled Jacobian >= 0.2, and the sliding data term).

:func:`fit_hubmap_four_chamber` fits the four-chamber layout (:mod:`.four_chamber_fit`) to the
five surfaces, its start warped onto the mitral leaflets' ring (docs/anatomy.md: measured, it
does not reach the goal, and it is not stored).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from shared.modelling.surface_fit import FitResult, fit_to_surfaces
from shared.modelling.surface_target import SurfaceTarget, surface_distances
from shared.numerics.topology import FACE_LOCAL_NODES
from shared.subdivision.control_mesh import ControlMesh
from shared.subdivision.derive import derive
from shared.templates.biventricular import biventricular_control

from .biventricular_fit import QUALITY_FLOOR, RV_START, SURFACES
from .four_chamber_fit import (
    DOME_LAYOUT,
    FINE_SMOOTHING,
    FLOOR_MARGIN,
    HELD_BELOW,
    SLIDING,
    atrial_twist,
    fit_layout,
    layout_sized_control,
    thin_plate_warp,
)
from .four_chamber_fit import SURFACES as FOUR_CHAMBER_SURFACES

MID_BAND_MM = (-50.0, -15.0)  # the heights (mm) whose RV cross-sections size the start's RV
# the update's smoothing: on the target's build before the trabecula rule (wall_surfaces), 0.2
# fitted all samples to 1.20 mm RMS against 1.51 with the scaffold fit's 0.1 and 1.82 with 0.05
# (15, 12 and 11 updates; the four-chamber fit found the same); 0.4 gave 1.15 mm in 20 updates
# (46 s CPU against 32)
SMOOTHING = 0.2


def rv_layout(target: SurfaceTarget) -> dict[str, float]:
    """The RV's half-angle, centre azimuth (degrees) and depth (mm) about the LV axis."""
    lv, rv = target.vertices["lv_endocardium"], target.vertices["rv_endocardium"]
    epi = target.vertices["epicardium"]
    band = (rv[:, 2] > MID_BAND_MM[0]) & (rv[:, 2] < MID_BAND_MM[1])
    ang = np.degrees(np.arctan2(rv[band, 1], rv[band, 0]))
    lo, hi = np.percentile(ang, [2.0, 98.0])  # the extreme 2 % are the horns' folds
    r = np.hypot(rv[band, 0], rv[band, 1])
    lv_band = lv[(lv[:, 2] > MID_BAND_MM[0]) & (lv[:, 2] < MID_BAND_MM[1])]
    epi_band = epi[(epi[:, 2] > MID_BAND_MM[0]) & (epi[:, 2] < MID_BAND_MM[1])]
    # the septum's RV side lies about one LV wall outside the LV endocardium
    lv_r = float(np.mean(np.hypot(lv_band[:, 0], lv_band[:, 1])))
    wall = float(np.mean(np.hypot(epi_band[:, 0], epi_band[:, 1])[epi_band[:, 0] < 0])) - lv_r
    return {
        "rv_half_angle": float(0.5 * (hi - lo)),
        "rv_centre_deg": float(0.5 * (hi + lo)),
        "rv_depth": float(np.percentile(r, 90.0)) - (lv_r + wall),
    }


def _turned(target: SurfaceTarget, degrees: float) -> SurfaceTarget:
    a = np.radians(degrees)
    Rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return replace(target, vertices={n: V @ Rz.T for n, V in target.vertices.items()})


def start_control(target: SurfaceTarget, k: int = 4, rows: int = 6) -> ControlMesh:
    """The idealised mesh sized to the target's LV and RV (base plane at the target's base)."""
    axes = []
    for name in ("lv_endocardium", "epicardium"):
        V = target.vertices[name]
        depth = -float(V[:, 2].min())
        near_base = V[V[:, 2] > -0.1 * depth]
        if name == "epicardium":
            near_base = near_base[near_base[:, 0] < 0]
        axes.append((float(np.mean(np.hypot(near_base[:, 0], near_base[:, 1]))), depth))
    rv = rv_layout(target)
    options = {**RV_START, "rv_half_angle": rv["rv_half_angle"], "rv_depth": rv["rv_depth"]}
    return biventricular_control(
        lv_endo=axes[0], lv_epi=axes[1], base_z=0.0, insertion="regular", k=k, rows=rows, **options
    )


def fit_hubmap_biventricular(
    target: SurfaceTarget,
    iterations: int = 40,
    smoothing: float = SMOOTHING,
    progress=None,
    two_way: float = 0.0,
) -> FitResult:
    """Fit the biventricular control mesh to the HuBMAP target (see the module docstring).
    ``two_way``: the weight of the target -> surface data term (``fit_to_surfaces``).

    The target is turned about z by the RV's centre azimuth first (so the RV lies on +x, as the
    template's does); the fitted mesh is turned back into the target's frame. The result's
    control mesh carries the distances (mm) both ways in ``metadata['anatomy']``.
    """
    turn = rv_layout(target)["rv_centre_deg"]
    local = _turned(target, -turn)
    start = start_control(local)
    base = start.node_sets["base"]
    result = fit_to_surfaces(
        start,
        [(name, local.vertices[name], local.triangles[name]) for name in SURFACES],
        iterations=iterations,
        smoothing=smoothing,
        tol=1e-4,
        fixed_dofs=np.stack([base, np.full(base.size, 2)], axis=1),
        min_scaled_jacobian=QUALITY_FLOOR + FLOOR_MARGIN,
        backtrack="local",
        keep_floor=True,
        sliding=SLIDING,
        two_way=two_way,
        progress=progress,
    )
    a = np.radians(turn)
    Rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    control = replace(result.control, nodes=np.asarray(result.control.nodes) @ Rz.T)
    mesh, _ = derive(control)
    distances = surface_distances(mesh, target, names=list(SURFACES))
    meta = dict(control.metadata)
    meta["generator"] = "hermite-heart anatomy fit (HuBMAP target)"
    meta["template"] = {"name": "biventricular", "anatomy": "hubmap-male", "fit_start": meta["template"]}
    meta["anatomy"] = {
        "target": {
            k: target.metadata[k]
            for k in ("source", "doi", "licence", "lv_cavity_ml")
            if k in target.metadata
        },
        "rv_layout": rv_layout(target),
        "fit_iterations": len(result.rms) - 1,
        "distances_mm": {
            k: {m: round(v[m], 3) for m in ("rms", "max", "rms_back", "max_back")}
            for k, v in distances.items()
        },
    }
    control = replace(control, nodes=np.round(control.nodes, 4), metadata=meta).validated()
    mesh, quality = derive(control)
    return replace(result, control=control, mesh=mesh, quality=quality)


# --- the four-chamber layout on the HuBMAP heart (measured; not a template) -------------------

MITRAL_RADIUS_MM = 16.0  # the start's mitral ring: the leaflets (21.7 mm) spread past the annulus


def four_chamber_start(target: SurfaceTarget, twist: float = 0.0) -> ControlMesh:
    """The four-chamber valve-ring layout (the RA as a dome) sized to the target's LV and warped
    as :func:`~solver_service.anatomy.four_chamber_fit.layout_start` warps it, with the mitral
    ring taken from the target's mitral leaflets (``metadata['valve_rings_mm']``) instead of an
    endocardial rim: the HuBMAP LV has one base opening for the mitral and the aortic valve, so
    ``orifice_rings`` finds no mitral rim. ``twist``: the atria's turn (degrees over 60 mm)."""
    control = layout_sized_control(target, 0.0, **DOME_LAYOUT)
    if twist:
        control = replace(control, nodes=atrial_twist(control.nodes, twist, 60.0))
    ring = target.metadata["valve_rings_mm"]["mitral_valve"]
    Q = control.nodes[control.node_sets["mitral_annulus"]]
    cq = Q.mean(axis=0)
    rq = float(np.linalg.norm((Q - cq)[:, :2], axis=1).mean())
    centre = np.array([ring["centre"][0], ring["centre"][1], 0.0])
    D = centre + (min(float(ring["radius"]), MITRAL_RADIUS_MM) / rq) * (Q - cq)
    D[:, 2] = Q[:, 2]
    src, dst = [Q], [D]
    for name in ("la_endocardium", "ra_endocardium"):  # each atrium's top moved by its centroid's shift
        f = control.face_sets[name]
        ids = np.unique(control.hexes[f[:, 0][:, None], FACE_LOCAL_NODES[f[:, 1]]])
        top = ids[np.argsort(-control.nodes[ids, 2])[:3]]
        shift = target.vertices[name].mean(axis=0) - control.nodes[ids].mean(axis=0)
        src.append(control.nodes[top])
        dst.append(control.nodes[top] + shift)
    held = control.nodes[control.nodes[:, 2] < -HELD_BELOW]
    S, E = np.vstack([*src, held]), np.vstack([*dst, held])
    nodes = control.nodes + thin_plate_warp(S, E - S, control.nodes)
    nodes[control.node_sets["av_plane"], 2] = control.metadata["template"]["base_z"]
    return replace(control, nodes=nodes).validated()


def fit_hubmap_four_chamber(
    target: SurfaceTarget, iterations: int = 40, smoothing: float = SMOOTHING, progress=None
) -> FitResult:
    """The four-chamber layout fitted to the HuBMAP heart's five surfaces: :func:`four_chamber_start`,
    then :func:`~solver_service.anatomy.four_chamber_fit.fit_layout` with ``smoothing`` and again
    with its fine smoothing (the stored four-chamber fit's two stages); distances in
    ``metadata['anatomy']`` as the biventricular fit's."""
    start = four_chamber_start(target)
    first = fit_layout(target, start, iterations, smoothing, 0.0, progress, sliding=SLIDING)
    result = fit_layout(target, first.control, iterations, FINE_SMOOTHING, 0.0, progress, sliding=SLIDING)
    result = replace(result, rms=first.rms + result.rms[1:], max=first.max + result.max[1:])
    distances = surface_distances(result.mesh, target, names=list(FOUR_CHAMBER_SURFACES))
    meta = dict(result.control.metadata)
    meta["generator"] = "hermite-heart anatomy fit --heart four-chamber (HuBMAP target)"
    meta["template"] = {**meta["template"], "anatomy": "hubmap-male"}
    meta["anatomy"] = {
        "target": {k: target.metadata[k] for k in ("source", "doi", "licence") if k in target.metadata},
        "fit_iterations": len(result.rms) - 1,
        "distances_mm": {
            k: {m: round(v[m], 3) for m in ("rms", "max", "rms_back", "max_back")}
            for k, v in distances.items()
        },
    }
    control = replace(result.control, nodes=np.round(result.control.nodes, 4), metadata=meta).validated()
    mesh, quality = derive(control)
    return replace(result, control=control, mesh=mesh, quality=quality)
