"""The HuBMAP segmented human heart (Visible Human Male, CC BY 4.0) as target surfaces (mm).

The HuBMAP Human Reference Atlas 3D reference organ "Heart, Male" v1.2 (Kristen Browne, Heidi
Schlehlein, 2022, doi:10.48539/HBM373.VSTV.568, from the NLM's Visible Human Male; file
``v1.2/models/VH_M_Heart.glb`` of github.com/hubmapconsortium/ccf-releases) is one closed
triangle solid per structure, in metres. The walls are solids: the LV's is the whole ring round
its cavity (free wall and the septum's LV side, 121.6 mL), the RV's wraps the septum from the RV
side (74.0 mL), the atria are 3-5 mm shells; the file's interventricular septum (28.1 mL) lies
across both ventricles' septal parts (it overlaps them), so it gives no surface here.
:func:`hubmap_target` turns the file into a :class:`~shared.modelling.surface_target.SurfaceTarget`:

1. each wall solid's faces are split (:func:`~solver_service.anatomy.wall_surfaces.wall_sides`)
   into its cavity side, its outer side and its interfaces (dropped): faces against the other
   three walls, and outer faces inside the septum solid (its ``covers``);
2. the frame is ours (as :mod:`solver_service.anatomy.scaffold_target`): z along the LV
   cavity side's principal (long) axis, through its area centroid, pointing from the apex to
   the valves; z = 0 at the mean height of the four valves' centroids (the AV plane); x
   towards the RV endocardium's centroid; mm, real size (no scaling: the LV cavity it gives is
   in ``metadata['lv_cavity_ml']``, beside the normal range). ``axis="valves"`` takes z along
   the valve centroids' plane normal instead (the LV then leans about 26 degrees off z);
3. the surfaces: ``lv_endocardium``, ``rv_endocardium`` (free wall and septum), ``la_endocardium``,
   ``ra_endocardium`` (the cavity sides) and ``epicardium`` (the four walls' outer sides; the
   ventricles' only for ``heart="biventricular"``, where the three ventricular surfaces are also
   cut at the AV plane, z <= 0, the biventricular template's base), each decimated by vertex
   clustering (``cell_mm``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from shared.modelling.surface_target import SurfaceTarget

from .glb_reader import read_glb
from .scaffold_target import LA_MAX_RANGE_ML, LV_EDV_RANGE_ML, RV_EDV_RANGE_ML
from .wall_surfaces import (
    CONTACT,
    INNER,
    OUTER,
    cluster_decimate,
    face_frames,
    open_cavity_ml,
    submesh,
    wall_sides,
    weld,
)

# node-name endings (the male file's names are VH_M_heart_left_ventricle, ..., the female's
# VH_F_left_ventricle, ...)
WALLS = {
    "lv": "left_ventricle",
    "rv": "right_ventricle",
    "la": "left_cardiac_atrium",
    "ra": "right_cardiac_atrium",
}
VALVES = ("mitral_valve", "tricuspid_valve", "aortic_valve", "pulmonary_valve")
BASE_BAND_MM = 20.0
CELL_MM = 2.5  # decimation cell: ~1-3 thousand vertices per endocardium, chord error < 0.1 mm
ATTRIBUTION = {
    "title": "3D Reference Organ for Heart, Male v1.2",
    "creators": "Kristen Browne; Heidi Schlehlein (HuBMAP, project lead Katy Borner)",
    "doi": "https://doi.org/10.48539/HBM373.VSTV.568",
    "hubmap_id": "HBM373.VSTV.568",
    "licence": "CC BY 4.0 (https://creativecommons.org/licenses/by/4.0/)",
    "data": "https://cdn.humanatlas.io/hra-releases/v1.2/models/VH_M_Heart.glb",
    "origin": "Visible Human Male, National Library of Medicine",
}


class HubmapError(ValueError):
    """A GLB that lacks a structure the target needs (the message names it)."""


def _structure(
    meshes: dict[str, tuple[np.ndarray, np.ndarray]], ending: str
) -> tuple[np.ndarray, np.ndarray]:
    names = [n for n in meshes if n.endswith(ending)]
    if len(names) != 1:
        raise HubmapError(f"the GLB has {len(names)} meshes named '*{ending}' (need one): {sorted(meshes)}")
    V, T = weld(*meshes[names[0]])
    return V * 1000.0, T  # metres -> mm


def heart_frame(
    valves: list[tuple[np.ndarray, np.ndarray]],
    lv_inner: tuple[np.ndarray, np.ndarray],
    rv_centroid: np.ndarray,
    axis: str = "lv",
) -> tuple[np.ndarray, np.ndarray]:
    """Our frame: origin (3,) and rotation R (3, 3), rows x, y, z (see the module docstring).

    ``axis="lv"``: z along the LV cavity side's principal (long) axis, through its area
    centroid, pointing to the valves. ``axis="valves"``: z along the normal of the
    valve centroids' least-squares plane, through the LV base's centre. Either way z = 0 at the
    four valve centroids' mean height and x towards the RV.
    """
    centres = np.array([_area_centroid(V, T) for V, T in valves])
    m = centres.mean(axis=0)
    V, T = lv_inner
    if axis == "lv":
        c, _, a = face_frames(V, T)
        g = (c * a[:, None]).sum(axis=0) / a.sum()
        # the principal axis of the cavity side (area-weighted), pointing to the valves
        z = np.linalg.eigh(((c - g) * a[:, None]).T @ (c - g))[1][:, 2]
        if (m - g) @ z < 0:
            z = -z
        origin = g + ((m - g) @ z) * z
    else:
        z = np.linalg.svd(centres - m)[2][2]
        if (_area_centroid(V, T) - m) @ z > 0:  # the LV lies below the AV plane
            z = -z
        # the axis through the centre of the LV's base (its cavity side within BASE_BAND_MM of
        # the plane): what the biventricular start measures its base radii about
        c, _, a = face_frames(V, T)
        band = (c - m) @ z > -BASE_BAND_MM
        g = (c[band] * a[band, None]).sum(axis=0) / a[band].sum()
        origin = g - ((g - m) @ z) * z
    x = rv_centroid - origin
    x -= (x @ z) * z
    x /= np.linalg.norm(x)
    return origin, np.stack([x, np.cross(z, x), z])


def _valve_ring(V: np.ndarray, T: np.ndarray) -> dict[str, Any]:
    """A valve's ring (mm, our frame): its leaflets' area centroid, the normal of their
    least-squares plane (sign: +z) and the 95th percentile of their distance from the centre
    in that plane (the annulus radius, within the leaflets' spread)."""
    c = _area_centroid(V, T)
    n = np.linalg.svd(V - c, full_matrices=False)[2][2]
    n = n if n[2] >= 0 else -n
    d = V - c
    r = np.linalg.norm(d - (d @ n)[:, None] * n, axis=1)
    return {
        "centre": c.round(2).tolist(),
        "normal": n.round(4).tolist(),
        "radius": float(np.percentile(r, 95)),
    }


def _area_centroid(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    c, _, a = face_frames(V, T)
    return (c * a[:, None]).sum(axis=0) / a.sum()


def hubmap_target(
    path: str | Path, heart: str = "four-chamber", cell_mm: float = CELL_MM, axis: str = "lv"
) -> SurfaceTarget:
    """The HuBMAP heart's target surfaces (mm, our frame; see the module docstring).

    Parameters
    ----------
    path : str or Path
        The GLB (``VH_M_Heart.glb``; the female ``VH_F_Heart.glb`` names the same structures).
    heart : {"four-chamber", "biventricular"}
        Five surfaces, or the three ventricular ones cut at the AV plane.
    cell_mm : float
        Decimation cell (mm); 0 keeps the segmentation's triangles.
    axis : {"lv", "valves"}
        The z axis: the LV's long axis, or the normal of the valves' plane (:func:`heart_frame`).
    """
    if axis not in ("lv", "valves"):
        raise HubmapError(f"axis: expected 'lv' or 'valves', got {axis!r}")
    if heart not in ("four-chamber", "biventricular"):
        raise HubmapError(f"heart: expected 'four-chamber' or 'biventricular', got {heart!r}")
    meshes = read_glb(path)
    walls = {k: _structure(meshes, ending) for k, ending in WALLS.items()}
    valves = [_structure(meshes, v) for v in VALVES]
    septum = _structure(meshes, "interventricular_septum")
    labels = {
        k: wall_sides(*walls[k], others=[walls[o] for o in walls if o != k], covers=[septum]) for k in walls
    }
    inner = {k: submesh(*walls[k], labels[k] == INNER) for k in walls}
    outer = {k: submesh(*walls[k], labels[k] == OUTER) for k in walls}
    origin, R = heart_frame(valves, inner["lv"], _area_centroid(*inner["rv"]), axis)

    def place(VT: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        return (VT[0] - origin) @ R.T, VT[1]

    inner = {k: place(v) for k, v in inner.items()}
    outer = {k: place(v) for k, v in outer.items()}
    volumes = {f"{k}_cavity_ml": open_cavity_ml(*inner[k]) for k in walls}
    chambers = ("lv", "rv") if heart == "biventricular" else ("lv", "rv", "la", "ra")
    surfaces = {f"{k}_endocardium": inner[k] for k in chambers}
    epi = [outer[k] for k in chambers]
    n = np.cumsum([0] + [len(V) for V, _ in epi])
    surfaces["epicardium"] = (
        np.vstack([V for V, _ in epi]),
        np.vstack([T + n[i] for i, (_, T) in enumerate(epi)]),
    )
    if heart == "biventricular":
        for name, (V, T) in surfaces.items():
            surfaces[name] = submesh(V, T, V[T].mean(axis=1)[:, 2] <= 0.0)
    if cell_mm > 0:
        surfaces = {name: cluster_decimate(V, T, cell_mm) for name, (V, T) in surfaces.items()}
    apex = inner["lv"][0][np.argmin(inner["lv"][0][:, 2])]
    valve_rings = {v: _valve_ring(place(VT)[0], VT[1]) for v, VT in zip(VALVES, valves, strict=True)}
    face_counts = {
        k: {
            s: int(np.sum(labels[k] == c))
            for s, c in (("inner", INNER), ("outer", OUTER), ("contact", CONTACT))
        }
        for k in walls
    }
    meta: dict[str, Any] = {
        "source": f"HuBMAP {ATTRIBUTION['title']} ({Path(path).name}), {ATTRIBUTION['doi']}",
        **ATTRIBUTION,
        "changes": (
            "wall solids split into cavity and outer sides (interfaces dropped), turned into the "
            f"hermite-heart frame, metres to mm (no scaling), decimated to {cell_mm:g} mm cells"
            + ("; ventricles cut at the AV plane" if heart == "biventricular" else "")
        ),
        "scale_mm": 1000.0,
        "reference": (
            "real size (no scaling); normal adult LV EDV by CMR SSFP 160 +- 27 mL (men), "
            "132 +- 23 mL (women), Kawel-Boehm et al. 2015 JCMR 17:29"
        ),
        **volumes,
        "wall_ml": float(sum(open_cavity_ml(*walls[k]) for k in chambers)),
        "wall_ml_by_chamber": {k: open_cavity_ml(*walls[k]) for k in walls},
        "normal_ranges_ml": {"lv_edv": LV_EDV_RANGE_ML, "rv_edv": RV_EDV_RANGE_ML, "la_max": LA_MAX_RANGE_ML},
        "base_z_mm": 0.0,
        "lv_apex_mm": apex.tolist(),
        "valve_rings_mm": valve_rings,
        "origin_glb_mm": origin.tolist(),
        "rotation": R.tolist(),
        "face_labels": face_counts,
        "heart": heart,
        "axis": axis,
    }
    return SurfaceTarget(
        vertices={k: v for k, (v, _) in surfaces.items()},
        triangles={k: t for k, (_, t) in surfaces.items()},
        metadata=meta,
    )
