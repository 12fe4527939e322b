"""The fit that made the human biventricular template (``shared/templates/data/``).

Start: our idealised biventricular control mesh (:func:`shared.templates.biventricular_control`)
with the regular insertion (its RV sheet stands on the LV cap's edge row, so the RV ends above the
LV apex as the scaffold's does, instead of wrapping the apex as the junction's does) and its LV
ellipsoids sized from the target (base plane z = 0 at the equator, semi-axes from the
endocardial and epicardial apex depths and mean base radii). Then
:func:`shared.modelling.surface_fit.fit_to_surfaces` on the LV endocardium, the RV endocardium
(free wall and septum) and the epicardium together, the base nodes held in the base plane (z
fixed, so the valve planes stay planes) and each update shortened while the derived mesh's minimum
scaled Jacobian would fall below :data:`QUALITY_FLOOR`.

``hermite-heart anatomy fit --out shared/templates/data/biventricular_human.json`` reruns it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from shared.modelling.surface_fit import FitResult, fit_to_surfaces
from shared.modelling.surface_target import SurfaceTarget, surface_distances
from shared.subdivision.control_mesh import ControlMesh
from shared.templates.biventricular import biventricular_control

SURFACES = ("lv_endocardium", "rv_endocardium", "epicardium")
QUALITY_FLOOR = 0.2  # the bar for the derived mesh; the fit ends above it
# RV start, measured off the scaffold's mid-ventricular sections (mm, degrees): the RV cavity
# spans about +-45 deg seen from the LV axis, 30 mm from the septum to the free wall, wall 5 mm
RV_START = {"rv_half_angle": 45.0, "rv_depth": 30.0, "rv_wall": 5.0, "cap_angle": 34.0}


def start_control(target: SurfaceTarget, k: int = 4, rows: int = 6) -> ControlMesh:
    """The idealised control mesh sized to the target's LV (base plane at the target's base)."""
    base_z = float(target.metadata.get("base_z_mm", 0.0))
    axes = []
    for name in ("lv_endocardium", "epicardium"):
        V = target.vertices[name]
        depth = base_z - float(V[:, 2].min())
        near_base = V[V[:, 2] > base_z - 0.1 * depth]
        if name == "epicardium":  # the LV's free-wall side only (the RV lies towards +x)
            near_base = near_base[near_base[:, 0] < 0]
        axes.append((float(np.mean(np.hypot(near_base[:, 0], near_base[:, 1]))), depth))
    return biventricular_control(
        lv_endo=axes[0], lv_epi=axes[1], base_z=base_z, insertion="regular", k=k, rows=rows, **RV_START
    )


def fit_biventricular(
    target: SurfaceTarget, iterations: int = 40, progress=None, **fit_options: Any
) -> FitResult:
    """Fit the biventricular control mesh to the target's three surfaces (see the module docstring).
    ``fit_options``: more keywords of :func:`~shared.modelling.surface_fit.fit_to_surfaces` (e.g.
    ``model="exact"``; none by default, the stored fit's corner model)."""
    start = start_control(target)
    base = start.node_sets["base"]
    result = fit_to_surfaces(
        start,
        [(name, target.vertices[name], target.triangles[name]) for name in SURFACES],
        iterations=iterations,
        smoothing=0.1,
        fixed_dofs=np.stack([base, np.full(base.size, 2)], axis=1),
        min_scaled_jacobian=QUALITY_FLOOR,
        progress=progress,
        **fit_options,
    )
    distances = surface_distances(result.mesh, target, names=list(SURFACES))
    meta = dict(result.control.metadata)
    meta["generator"] = "hermite-heart anatomy fit"
    # the name keeps the template's fibre rule (shared.physiology.fibres.TEMPLATE_CHAMBERS); the idealised
    # parameters are only where the fit started
    meta["template"] = {"name": "biventricular", "anatomy": "human", "fit_start": meta["template"]}
    meta["anatomy"] = {
        "target": {k: v for k, v in target.metadata.items() if k != "groups"},
        "fit_iterations": len(result.rms) - 1,
        "distances_mm": {
            k: {m: round(v[m], 3) for m in ("rms", "max", "rms_back", "max_back")}
            for k, v in distances.items()
        },
    }
    control = replace(result.control, nodes=np.round(result.control.nodes, 4), metadata=meta).validated()
    return replace(result, control=control)
