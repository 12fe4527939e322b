"""The human four-chamber fit: its target's orifices, a start placed on them, and the fit.

The fit behind ``shared/templates/data/four_chamber_human.json`` (``template four-chamber
--anatomy human``). It does not reach the issue's distance bounds (docs/anatomy.md, "The
four-chamber fit"). What is here:

* :func:`orifice_rings` (:mod:`.orifice_rings`): every open rim of the target's surfaces
  (scaffoldmaker "3D Heart 1", Human 1,
  :func:`~solver_service.anatomy.scaffold_target.four_chamber_target`) as a ring,
  named by the rule in its docstring: the centre, mean radius and plane normal of the mitral,
  aortic, tricuspid and pulmonary rings, the four pulmonary veins and the two venae cavae. These
  are the sizes and places a four-chamber layout's rounded rings must have.
* :func:`layout_start`: the valve-ring layout of
  :mod:`shared.templates.anatomical_four_chamber` (aortic ring beside the mitral, pulmonary
  beside the tricuspid, both in the AV plane; coarse: k 4, rows 5/4, 232 hexahedra, or 226 with
  the RA as its own dome, :data:`DOME_LAYOUT`, the stored fit's, or 283 with that at k 5,
  :data:`FINE_DOME_LAYOUT`; RV half-angle 45 degrees) sized
  to the target's LV, its atria turned about the LV axis
  (:func:`atrial_twist`), then warped by a thin-plate spline (:func:`thin_plate_warp`) that puts
  its mitral ring on the target's, moves the atria's tops by the shift of the target's atrial
  centroids and holds every node more than 20 mm below the AV plane. Every derived element has
  scaled Jacobian >= 0.2.
* :func:`fit_four_chamber` / :func:`fit_layout`:
  :func:`shared.modelling.surface_fit.fit_to_surfaces` on all five surfaces together (LV, RV,
  LA, RA endocardia and the epicardium), the AV plane's nodes held in z = 0, with the local
  quality backtracking and ``keep_floor`` (so the fit ends with every element at >= 0.2), the
  sliding (mostly point-to-plane) data term :data:`SLIDING`, and a second stage with the
  lighter smoothing :data:`FINE_SMOOTHING` once the first stops.
* :func:`start_control`: the earlier start, the idealised capsule warped the same way (the
  third attempt in docs/anatomy.md), kept for comparison.

The stored layout cannot put the aortic ring between the tricuspid and pulmonary rings, where
the target has it: in a one-hex wall an opening in the LV's top under the RV sheet would open the
LV into the RV, so the aortic arc stands just past the sheet's anterior insertion. The largest
misfits remain there. :data:`SLOT_LAYOUT` closes the RV under the root with a roof and puts the
aortic ring there, but fits worse (docs/anatomy.md, "The aortic slot").
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shared.modelling.surface_fit import FitResult, fit_to_surfaces
from shared.modelling.surface_target import SurfaceTarget, surface_distances
from shared.numerics.topology import FACE_LOCAL_NODES
from shared.subdivision.control_mesh import ControlMesh
from shared.templates.four_chamber import four_chamber_control

from .orifice_rings import VEINS, Ring, orifice_rings, rim_loops  # noqa: F401  (re-exported)

FloatArray = NDArray[np.float64]
SURFACES = ("lv_endocardium", "rv_endocardium", "la_endocardium", "ra_endocardium", "epicardium")
QUALITY_FLOOR = 0.2  # the bar for the derived mesh
# the fit's floor stands this far above the bar: an element the fit leaves at its floor falls by
# up to 2e-5 when the nodes are rounded to 0.1 um for storage
FLOOR_MARGIN = 1e-3
# the coarse idealised four-chamber resolution; the RV spans about +-45 degrees round the LV axis
# in the target (tricuspid centre at -39, pulmonary at +60 degrees)
START: dict[str, Any] = {"k": 4, "rows_v": 5, "rows_a": 4, "rv_half_angle": 45.0, "la_axes": (24.0, 24.0)}
HELD_BELOW = 20.0  # mm below the AV plane: the start's warp leaves these nodes where they are


def thin_plate_warp(sources: FloatArray, displacements: FloatArray, points: FloatArray) -> FloatArray:
    """Displacement (P, 3) at ``points`` of the 3-D thin-plate spline (kernel r, plus an affine
    part) that moves each of ``sources`` (n, 3) by its row of ``displacements`` (n, 3), exactly.

    The kernel |x - y| is the biharmonic Green's function in 3-D, so the warp is the smoothest
    (least bending energy) one through the landmarks; the affine part carries a global shift,
    turn or stretch without bending.
    """
    S = np.asarray(sources, dtype=np.float64)
    n = S.shape[0]
    K = np.linalg.norm(S[:, None] - S[None], axis=-1)
    P = np.hstack([np.ones((n, 1)), S])
    A = np.block([[K, P], [P.T, np.zeros((4, 4))]])
    w = np.linalg.solve(A, np.vstack([displacements, np.zeros((4, 3))]))
    X = np.asarray(points, dtype=np.float64)
    return (
        np.linalg.norm(X[:, None] - S[None], axis=-1) @ w[:n] + np.hstack([np.ones((len(X), 1)), X]) @ w[n:]
    )


def _face_nodes(control: ControlMesh, face_set: str) -> NDArray[np.int64]:
    f = control.face_sets[face_set]
    return np.unique(control.hexes[f[:, 0][:, None], FACE_LOCAL_NODES[f[:, 1]]])


def sized_control(target: SurfaceTarget) -> ControlMesh:
    """The idealised coarse four-chamber control mesh with its LV sized to the target's (the AV
    plane z = 0; semi-axes from the endo- and epicardial apex depths and the LV endocardium's
    mean radius near the base, the epicardium's on the LV's free-wall side, x < 0)."""
    axes = []
    for name in ("lv_endocardium", "epicardium"):
        V = target.vertices[name]
        V = V[V[:, 2] < 0.0]  # the ventricles (the atria are above the AV plane)
        depth = -float(V[:, 2].min())
        near_base = V[V[:, 2] > -0.1 * depth]
        if name == "epicardium":
            near_base = near_base[near_base[:, 0] < 0]
        axes.append((float(np.mean(np.hypot(near_base[:, 0], near_base[:, 1]))), depth))
    return four_chamber_control(lv_endo=axes[0], lv_epi=axes[1], base_z=0.0, **START)


def start_landmarks(control: ControlMesh, target: SurfaceTarget) -> tuple[FloatArray, FloatArray]:
    """Landmarks (sources (n, 3), their displacements (n, 3)) of the start's warp (module docstring).

    The mitral ring's nodes go onto the target's mitral ring (its centre, their mean radius made
    the ring's); the three highest nodes of each atrium's endocardium move by the shift of the
    target's atrial centroid; every node more than :data:`HELD_BELOW` mm below the AV plane stays
    (the sized LV already fits the target's ventricles, and a warp reaching them lowered the
    start's quality from 0.19 to 0.08 and the LV's fit from 5.8 to 6.8 mm RMS).
    """
    rings = orifice_rings(target)
    src, dst = [], []
    mitral = rings["mitral"]
    Q = control.nodes[control.node_sets["mitral_annulus"]]
    cq = Q.mean(axis=0)
    rq = float(np.linalg.norm(Q - cq, axis=1).mean())
    src.append(Q)
    dst.append(mitral.centre + (mitral.radius / rq) * (Q - cq))
    return _with_atria_and_held(control, target, src, dst)


def _with_atria_and_held(control: ControlMesh, target: SurfaceTarget, src: list, dst: list):
    """The warp's landmarks (S, D − S) (n, 3): ``src``/``dst`` so far, each atrium's top three
    nodes moved by its centroid's offset from the target's, the nodes below the held level kept."""
    for name in ("la_endocardium", "ra_endocardium"):
        ids = _face_nodes(control, name)
        Q = control.nodes[ids]
        shift = target.vertices[name].mean(axis=0) - Q.mean(axis=0)
        pick = ids[np.argsort(-Q[:, 2])[:3]]  # the atrium's top
        src.append(control.nodes[pick])
        dst.append(control.nodes[pick] + shift)
    held = control.nodes[control.nodes[:, 2] < -HELD_BELOW]
    src.append(held)
    dst.append(held)
    S = np.vstack(src)
    return S, np.vstack(dst) - S


def start_control(target: SurfaceTarget) -> ControlMesh:
    """:func:`sized_control` warped onto the target's mitral ring and chamber centroids."""
    control = sized_control(target)
    S, D = start_landmarks(control, target)
    return replace(control, nodes=control.nodes + thin_plate_warp(S, D, control.nodes)).validated()


# --- the valve-ring layout (shared.templates.anatomical_four_chamber) -------------------------

LAYOUT_START: dict[str, Any] = {
    "k": 4,
    "rows_v": 5,
    "rows_a": 4,
    "rv_half_angle": 45.0,
    "la_axes": (24.0, 24.0),
    "curtain_pull": 0.2,
}
# the atria's turn against the ventricles in the start (degrees, and the height in mm over which
# it grows): the target's RA centroid is 38 degrees round from its RV's. With the AV plane put back
# flat after the warp, -40 over 60 mm keeps every start element at scaled Jacobian >= 0.2 (0.256)
# and fits closer on every surface than -25 (docs/anatomy.md); -55 fits no closer
LAYOUT_TWIST = (-40.0, 60.0)
# the share of the one-way data term that acts only along each residual (point-to-plane, so the
# surface slides along the target; ``fit_to_surfaces(sliding=...)``): 0.9 fitted 2 % closer
# overall than 0 (point-to-point) and 6 % closer than 1 (pure point-to-plane, which leaves the
# tangential motion to the smoothing alone)
SLIDING = 0.9
# the second stage's smoothing: once the first (0.1) stops, the fit goes on with a lighter
# penalty on the update (2 % closer overall); from the start 0.03 fits worse (2.64 against 2.38
# mm at update 9), as the large first updates need the damping
FINE_SMOOTHING = 0.03
# the RA-as-dome variant (``anatomical_four_chamber_control(ra="dome")``, docs/anatomy.md "The RA
# as its own dome"): its start options and atrial turn. At the sheet's options (RV wall 4, LA wall
# 5.5 mm at the insertion) the sized start has min scaled Jacobian 0.054 (the RV's + wedge, whose
# top is now the pulmonary orifice, folds); these give 0.218, and -20 degrees fits the RA closer
# than -40 (3.10 against 4.09 mm RMS)
DOME_LAYOUT: dict[str, Any] = {"ra": "dome", "rv_wall": 6.0, "la_wall_insertion": 8.0}
DOME_TWIST = (-20.0, 60.0)
# the dome at k 5 (five RV sheet columns over the septum instead of four: 283 hexahedra against
# 226). Built, its minimum scaled Jacobian is 0.215, its start's 0.239; it fits to 1.38 mm RMS over
# all samples against k 4's 1.62, the RV most (1.52 against 2.15 mm), but its RA cavity is 27 %
# under the target's, so it is not the stored fit (docs/anatomy.md, "The dome at k 5"). Its beat
# failed in the preload inflation until the loose load path could give way to the full options
# (mechanics/load_stepping.py); with the RV's half-angle 56.25 (k 4's column width) it fits worse
FINE_DOME_LAYOUT: dict[str, Any] = {**DOME_LAYOUT, "k": 5}
# the aortic root between the RV's inlet and outlet (``aortic="slot"``, docs/anatomy.md "The
# aortic slot"): the k 5 dome with the RA over the whole septal sector (ra_columns 5: the
# tricuspid part, the RV roof and the crista), the RV's half-angle 75 degrees, the mesh turned by
# 15 degrees, the atria by -30, and the start's warp putting the aortic ring on the target's as
# well as the mitral (a node on both goes to the mean of its places). A coordinate search over
# these (and the slot's shaping, shared.templates.anatomical_four_chamber_slot) for the largest
# minimum scaled Jacobian gave 0.255 as built and 0.236 for the start (RV half-angle 56.25:
# 0.03, 65: 0.18; not turned: 0.17). It fits worse than the stored fit (4.77 against 1.52 mm
# RMS over all samples): the RA, standing on the roof, covers the target's aortic root
SLOT_LAYOUT: dict[str, Any] = {
    **DOME_LAYOUT,
    "aortic": "slot",
    "k": 5,
    "ra_columns": 5,
    "rv_half_angle": 75.0,
    "curtain_pull": 0.2,
    "turn": 15.0,
    "rings": ("mitral", "aortic"),
}
SLOT_TWIST = (-30.0, 60.0)
# the slot under the RA's crista (``aortic="crista"``; the RA keeps the dome's 3 columns), started as the slot
CRISTA_LAYOUT: dict[str, Any] = {**SLOT_LAYOUT, "aortic": "crista", "ra_columns": 3}
# the stored fit's (``fit_four_chamber``'s defaults): the RA as its own dome, its atria turned by
# DOME_TWIST, first-stage smoothing 0.2. On the dome 0.2 fits to 1.62 mm RMS over all samples
# against 2.38 with 0.1 (the smoother updates leave fewer elements at the quality floor, so the
# fit runs 29 updates instead of 13); on the sheet layout 0.2 was at 2.27 mm after 14 updates
# (docs/anatomy.md, "The RA as its own dome")
STORED_LAYOUT: dict[str, Any] = DOME_LAYOUT
STORED_TWIST = DOME_TWIST
STORED_SMOOTHING = 0.2
# the stored fit's local backtracking (``fit_to_surfaces(local_rings=..., local_widen=...)``):
# halve the update on 1 ring round an element at the quality floor (not 2), then zero it on 2..7
# rings (not 3..5). Fewer nodes are frozen, so the fit goes on: 1.51 mm RMS over all samples
# against 1.62 with 2 and 3, the RV's target -> surface 2.48 against 4.27 mm (docs/anatomy.md)
# Since session 12 also the quality floor as a constraint inside the update, on the Gauss points
# and, with floors of their own, on every face's 5 x 5 lattice (``quality_constraint``,
# ``boundary_quality``): 0.84 mm RMS over all samples against 1.52, every Gauss point >= 0.201
# and no fold on a face or an edge but the insertion-line ends' (-0.004), where the constraint
# on the Gauss points alone folded faces to -0.32 and its inflation with valve planes failed
# (docs/anatomy.md, "The quality floor as a constraint")
STORED_FIT_OPTIONS: dict[str, Any] = {
    "local_rings": 1,
    "local_widen": 6,
    "quality_constraint": True,
    "boundary_quality": True,
}
# updates per stage: the constrained updates cost 15-25 s each (their gradients), and the second
# stage gains 0.0003 mm an update after its fifth (0.8260 -> 0.8243 mm on the fitter's samples)
STORED_ITERATIONS = 10
# rings whose control nodes the layout's start warp puts on the target's (centre and mean radius)
LAYOUT_RINGS = {"mitral": "mitral_annulus", "aortic": "aortic_orifice", "pulmonary": "pulmonary_orifice"}


def layout_sized_control(target: SurfaceTarget, turn: float = 0.0, **options: Any) -> ControlMesh:
    """The valve-ring layout with its LV sized to the target's as :func:`sized_control` sizes the
    capsule, turned by ``turn`` degrees about the LV axis."""
    from shared.templates.anatomical_four_chamber import anatomical_four_chamber_control

    axes = []
    for name in ("lv_endocardium", "epicardium"):
        V = target.vertices[name]
        V = V[V[:, 2] < 0.0]
        depth = -float(V[:, 2].min())
        near_base = V[V[:, 2] > -0.1 * depth]
        if name == "epicardium":
            near_base = near_base[near_base[:, 0] < 0]
        axes.append((float(np.mean(np.hypot(near_base[:, 0], near_base[:, 1]))), depth))
    return anatomical_four_chamber_control(
        lv_endo=axes[0], lv_epi=axes[1], base_z=0.0, turn=turn, **{**LAYOUT_START, **options}
    )


def layout_landmarks(
    control: ControlMesh, target: SurfaceTarget, rings: tuple[str, ...] = ("mitral", "aortic", "pulmonary")
) -> tuple[FloatArray, FloatArray]:
    """Landmarks of the layout's start warp: each of ``rings``' control nodes onto the target's
    ring (its centre, their mean radius made the ring's, kept in the AV plane z = 0), the atria's
    tops moved by the shift of the target's atrial centroids, and every node more than
    :data:`HELD_BELOW` mm below the AV plane held (as :func:`start_landmarks`)."""
    found = orifice_rings(target)
    ids, dst = [], []
    for ring in rings:
        nodes = control.node_sets[LAYOUT_RINGS[ring]]
        Q = control.nodes[nodes]
        cq = Q.mean(axis=0)
        rq = float(np.linalg.norm((Q - cq)[:, :2], axis=1).mean())
        c = found[ring].centre.copy()
        c[2] = 0.0
        D = c + (found[ring].radius / rq) * (Q - cq)
        D[:, 2] = Q[:, 2]
        ids.append(nodes)
        dst.append(D)
    # a node on two rings (the slot layout's aortic ring shares the curtain's with the mitral) goes
    # to the mean of its places: the spline needs one displacement per landmark
    all_ids = np.concatenate(ids)
    if np.unique(all_ids).size == all_ids.size:  # the landmarks in ring order, as before
        return _with_atria_and_held(control, target, [control.nodes[all_ids]], [np.vstack(dst)])
    uniq, inverse = np.unique(all_ids, return_inverse=True)
    D = np.zeros((uniq.size, 3))
    np.add.at(D, inverse, np.vstack(dst))
    D /= np.bincount(inverse)[:, None]
    return _with_atria_and_held(control, target, [control.nodes[uniq]], [D])


def atrial_twist(nodes: FloatArray, twist: float, height: float) -> FloatArray:
    """``nodes`` (N, 3) with those above the AV plane z = 0 turned about the LV axis by
    ``twist`` degrees times a smoothstep of z / ``height`` (mm): the atria turned against the
    ventricles (the target's RA centroid is 38 degrees round from its RV's), the AV plane kept."""
    P = np.array(nodes, dtype=np.float64)
    x = np.clip(P[:, 2] / height, 0.0, 1.0)
    a = np.radians(twist) * x * x * (3 - 2 * x)
    c, s = np.cos(a), np.sin(a)
    P[:, 0], P[:, 1] = c * P[:, 0] - s * P[:, 1], s * P[:, 0] + c * P[:, 1]
    return P


def layout_start(
    target: SurfaceTarget,
    turn: float = 0.0,
    rings: tuple[str, ...] = ("mitral",),
    twist: float = 0.0,
    twist_height: float = 20.0,
    **options: Any,
) -> ControlMesh:
    """:func:`layout_sized_control`, its atria turned by :func:`atrial_twist`, warped by
    :func:`layout_landmarks` (thin-plate spline), its AV-plane nodes put back in z = base_z."""
    control = layout_sized_control(target, turn, **options)
    if twist:
        control = replace(control, nodes=atrial_twist(control.nodes, twist, twist_height))
    S, D = layout_landmarks(control, target, rings)
    nodes = control.nodes + thin_plate_warp(S, D, control.nodes)
    # the warp lifts the tricuspid side of the AV plane by up to 0.9 mm; the valve planes need it
    # flat, and the fit then holds it there
    nodes[control.node_sets["av_plane"], 2] = control.metadata["template"]["base_z"]
    return replace(control, nodes=nodes).validated()


def fit_layout(
    target: SurfaceTarget,
    start: ControlMesh,
    iterations: int = 40,
    smoothing: float = 0.1,
    two_way: float = 0.0,
    progress=None,
    sliding: float = 0.0,
    **fit_options: Any,
) -> FitResult:
    """Fit ``start`` (e.g. :func:`layout_start`) to the target's five surfaces as
    :func:`fit_four_chamber` fits the capsule: the AV plane's nodes held in z = 0, the quality
    floor 0.2 with the local backtracking. ``fit_options``: more keywords of
    :func:`~shared.modelling.surface_fit.fit_to_surfaces` (``model``, ``data_power``, ``hinge``,
    ``jacobian_every``; docs/anatomy.md, "The fitter's model")."""
    av = start.node_sets["av_plane"]
    return fit_to_surfaces(
        start,
        [(name, target.vertices[name], target.triangles[name]) for name in SURFACES],
        iterations=iterations,
        smoothing=smoothing,
        tol=1e-4,
        fixed_dofs=np.stack([av, np.full(av.size, 2)], axis=1),
        min_scaled_jacobian=QUALITY_FLOOR + FLOOR_MARGIN,
        backtrack="local",
        two_way=two_way,
        keep_floor=True,
        sliding=sliding,
        progress=progress,
        **fit_options,
    )


def fit_four_chamber(
    target: SurfaceTarget,
    iterations: int | None = None,
    smoothing: float | None = None,
    two_way: float = 0.0,
    progress=None,
    layout: dict[str, Any] | None = None,
    twist: tuple[float, float] | None = None,
    **fit_options: Any,
) -> FitResult:
    """The human four-chamber fit: :func:`layout_start` (the valve-ring layout, by default
    :data:`STORED_LAYOUT` turned by :data:`STORED_TWIST`) fitted by :func:`fit_layout` with
    ``smoothing`` (default :data:`STORED_SMOOTHING`), then again from
    there with :data:`FINE_SMOOTHING` (at most ``iterations`` updates each, by default
    :data:`STORED_ITERATIONS`, both with
    :data:`SLIDING`); the result's nodes rounded to 0.1 µm and
    its metadata carrying the target's provenance and the distances (``metadata.anatomy``), as
    the biventricular fit's. ``layout``: options of the layout
    (:func:`~shared.templates.anatomical_four_chamber.anatomical_four_chamber_control`, e.g.
    ``{"caval_hexes": 2}``, or :data:`DOME_LAYOUT`) over :data:`LAYOUT_START`; ``twist``: the
    atria's turn (degrees, height mm; :func:`atrial_twist`); ``fit_options``: as
    :func:`fit_layout`'s, for both stages, over :data:`STORED_FIT_OPTIONS` (the stored fit's
    corner model with its backtracking rings).

    BLAS runs on one thread during the fit, so that its result does not hang on the machine's
    thread count: the constraint's active set follows the round-off of its products. With
    OpenBLAS's two threads on the 2-core machine the stored fit's run was still in the
    constraint's QP after 26 CPU-minutes (whether on another path or slowed by the threads was
    not told apart), where one thread gives the stored file in 5.5 min
    (tests/anatomy/test_human_four_chamber.py)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _fit_four_chamber(
            target, iterations, smoothing, two_way, progress, layout, twist, **fit_options
        )


def _fit_four_chamber(
    target: SurfaceTarget,
    iterations: int | None,
    smoothing: float | None,
    two_way: float,
    progress,
    layout: dict[str, Any] | None,
    twist: tuple[float, float] | None,
    **fit_options: Any,
) -> FitResult:
    """:func:`fit_four_chamber`'s body (its thread limit apart)."""
    layout = STORED_LAYOUT if layout is None else layout
    twist = STORED_TWIST if twist is None else twist
    smoothing = STORED_SMOOTHING if smoothing is None else smoothing
    iterations = STORED_ITERATIONS if iterations is None else iterations
    fit_options = {**STORED_FIT_OPTIONS, **fit_options}
    start = layout_start(target, twist=twist[0], twist_height=twist[1], **layout)
    first = fit_layout(
        target, start, iterations, smoothing, two_way, progress, sliding=SLIDING, **fit_options
    )
    result = fit_layout(
        target, first.control, iterations, FINE_SMOOTHING, two_way, progress, sliding=SLIDING, **fit_options
    )
    result = replace(
        result,
        rms=first.rms + result.rms[1:],
        max=first.max + result.max[1:],
        per_target={k: v + result.per_target[k][1:] for k, v in first.per_target.items()},
    )
    distances = surface_distances(result.mesh, target, names=list(SURFACES))
    meta = dict(result.control.metadata)
    meta["generator"] = "hermite-heart anatomy fit --heart four-chamber"
    meta["template"] = {
        **meta["template"],
        "anatomy": "human",
        "fit_start": {"twist": twist[0], "twist_height": twist[1], "layout": dict(layout)},
        "fit": {
            "smoothing": [smoothing, FINE_SMOOTHING],
            "two_way": two_way,
            "sliding": SLIDING,
            **{k: v for k, v in fit_options.items() if isinstance(v, (int, float, str))},
        },
    }
    meta["anatomy"] = {
        "target": {k: v for k, v in target.metadata.items() if k != "groups"},
        "fit_iterations": len(result.rms) - 1,
        "min_scaled_jacobian": float(np.min(result.quality.min_scaled_jacobian)),
        "distances_mm": {
            k: {m: round(v[m], 3) for m in ("rms", "max", "rms_back", "max_back")}
            for k, v in distances.items()
        },
    }
    control = replace(result.control, nodes=np.round(result.control.nodes, 4), metadata=meta).validated()
    return replace(result, control=control)
