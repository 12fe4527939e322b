"""Geometric metrics of ``../shared/docs/physiology.md`` §5.2 at material points.

Material points are fixed (element, ξ) locations chosen once on the reference mesh (the one the
beat runs on) and evaluated in every state, so they track the same tissue:

- ``apex_epi``: the epicardial point of lowest z (templates: z runs apex → base), from a
  ``SAMPLES x SAMPLES`` grid on every epicardial face;
- the mitral annulus centroid: the mean of the ``mitral_annulus`` nodes (nodes are material
  points);
- at the mid-ventricular level (half-way between the apex endocardium and the base) and at the
  RV basal level (``RV_BASAL_BELOW_MM`` below the tricuspid annulus): the points of the LV
  endocardium, the septum's RV side (``septum_rv``) and the RV free-wall endocardium
  (``rv_endocardium`` minus ``septum_rv``) nearest the ray from the LV axis towards the septum
  (the direction to the ``septum``/``RV`` element centres, made normal to z) or away from it
  (the LV lateral wall).

Metrics (ED = the sampled state of largest LV volume in the beat, ES = smallest):
``apex_base`` |x_apex,epi − c_MV| (ratio ES/ED, clinically 0.85–0.90), ``lv_septum_lateral``
(LV internal diameter, fractional shortening 1 − ES/ED), ``rv_septum_freewall`` (mid level),
``rv_basal`` (ratio ED/ES, clinically 1.15–1.3). The sampling grid bounds how far a chosen point
lies from the exact ray crossing (a few mm on a coarse mesh); it stays the same material point in
every state, which is what the metric needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from shared.documents.mesh_document import MeshDocument
from shared.numerics.geometry import at_points
from shared.numerics.topology import face_xi

SAMPLES = 13
RV_BASAL_BELOW_MM = 10.0


@dataclass(frozen=True)
class MaterialPoint:
    """A fixed (element, ξ) location and its reference position (mm)."""

    element: int
    xi: tuple[float, float, float]
    reference: tuple[float, float, float]


def _face_samples(mesh: MeshDocument, faces: NDArray[np.int64], X):
    g = (np.arange(SAMPLES) + 0.5) / SAMPLES
    st = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    els, xis = [], []
    for e, lf in faces:
        els.append(np.full(st.shape[0], e))
        xis.append(face_xi(int(lf), st))
    el = np.concatenate(els)
    xi = np.concatenate(xis)
    pos, _ = at_points(X, el, xi)
    return el, xi, pos


def _pick(el, xi, pos, k) -> MaterialPoint:
    return MaterialPoint(int(el[k]), tuple(float(v) for v in xi[k]), tuple(float(v) for v in pos[k]))


def _on_ray(mesh, faces, X, origin, direction) -> MaterialPoint | None:
    if len(faces) == 0:
        return None
    el, xi, pos = _face_samples(mesh, faces, X)
    rel = pos - origin
    along = rel @ direction
    ok = along > 0
    if not ok.any():
        return None
    off = np.linalg.norm(rel - along[:, None] * direction, axis=1)
    off[~ok] = np.inf
    return _pick(el, xi, pos, int(np.argmin(off)))


def _faces_minus(a: NDArray[np.int64], b: NDArray[np.int64]) -> NDArray[np.int64]:
    bs = {(int(e), int(f)) for e, f in b}
    return np.array([r for r in a.tolist() if (r[0], r[1]) not in bs], dtype=np.int64).reshape(-1, 2)


def material_points(mesh: MeshDocument) -> dict[str, MaterialPoint | tuple[int, ...]]:
    """The §5.2 material points of a heart mesh (missing sets leave their points out)."""
    X = mesh.element_values()
    fs = mesh.face_sets
    out: dict = {}
    mitral = mesh.node_sets.get("mitral_annulus")
    if mitral is None or ("lv_endocardium" not in fs and "endocardium" not in fs):
        return out
    out["mitral_nodes"] = tuple(int(n) for n in mitral)
    c_mv = mesh.node_positions[mitral].mean(axis=0)
    lv_endo = fs.get("lv_endocardium", fs.get("endocardium"))
    if "epicardium" in fs:
        el, xi, pos = _face_samples(mesh, fs["epicardium"], X)
        out["apex_epi"] = _pick(el, xi, pos, int(np.argmin(pos[:, 2])))
    el, xi, pos = _face_samples(mesh, lv_endo, X)
    z_apex_endo = float(pos[:, 2].min())
    z_mid = 0.5 * (z_apex_endo + float(c_mv[2]))
    toward = None
    for name in ("septum", "RV"):
        if name in mesh.element_sets and mesh.element_sets[name].size:
            centre = X[mesh.element_sets[name]].reshape(-1, 8, 8, 3)[:, :, 0, :].mean(axis=(0, 1))
            toward = centre - c_mv
            break
    if toward is None:
        toward = np.array([1.0, 0.0, 0.0])
    toward[2] = 0.0
    toward /= np.linalg.norm(toward)
    axis_mid = np.array([c_mv[0], c_mv[1], z_mid])
    out["lv_septal_mid"] = _on_ray(mesh, lv_endo, X, axis_mid, toward)
    out["lv_lateral_mid"] = _on_ray(mesh, lv_endo, X, axis_mid, -toward)
    if "rv_endocardium" in fs and "septum_rv" in fs:
        free = _faces_minus(fs["rv_endocardium"], fs["septum_rv"])
        out["rv_septal_mid"] = _on_ray(mesh, fs["septum_rv"], X, axis_mid, toward)
        out["rv_free_mid"] = _on_ray(mesh, free, X, axis_mid, toward)
        tri = mesh.node_sets.get("tricuspid_annulus")
        z_tri = float(mesh.node_positions[tri][:, 2].mean()) if tri is not None else float(c_mv[2])
        axis_basal = np.array([c_mv[0], c_mv[1], z_tri - RV_BASAL_BELOW_MM])
        out["rv_septal_basal"] = _on_ray(mesh, fs["septum_rv"], X, axis_basal, toward)
        out["rv_free_basal"] = _on_ray(mesh, free, X, axis_basal, toward)
    return {k: v for k, v in out.items() if v is not None}


def distances(mesh: MeshDocument, points: dict, parameters) -> dict[str, float]:
    """The §5.2 distances (mm) in the state ``parameters`` (global parameters, (P, 3))."""
    par = np.asarray(parameters, dtype=float)
    X = mesh.element_values(par)

    def at(name):
        p = points[name]
        pos, _ = at_points(X, [p.element], [p.xi])
        return pos[0]

    out = {}
    if "apex_epi" in points and "mitral_nodes" in points:
        c_mv = par[mesh.position_parameter[list(points["mitral_nodes"])]].mean(axis=0)
        out["apex_base"] = float(np.linalg.norm(at("apex_epi") - c_mv))
    pairs = {
        "lv_septum_lateral": ("lv_septal_mid", "lv_lateral_mid"),
        "rv_septum_freewall": ("rv_septal_mid", "rv_free_mid"),
        "rv_basal": ("rv_septal_basal", "rv_free_basal"),
    }
    for key, (a, b) in pairs.items():
        if a in points and b in points:
            out[key] = float(np.linalg.norm(at(a) - at(b)))
    return out


def ed_es_metrics(mesh: MeshDocument, solution, beat: int = -1) -> dict[str, dict[str, float]]:
    """ED and ES distances (mm) and ratios of one beat of a beat-protocol solution document.

    ED/ES are the playback samples of largest/smallest LV volume within the beat (sampling
    ``beat.output.state_every_ms``); ratio is ES/ED except ``rv_basal`` (ED/ES, §5.2).
    """
    points = material_points(mesh)
    b = solution.beat["beats"][beat]
    t = np.asarray(solution.time)
    sel = np.flatnonzero((t >= b["t_start"] - 1e-9) & (t <= b["t_end"] + 1e-9))
    cav = solution.beat["chambers"].get("lv", next(iter(solution.beat["chambers"].values())))
    v = np.asarray(solution.cavity_volumes[cav])[sel]
    i_ed, i_es = int(sel[np.argmax(v)]), int(sel[np.argmin(v)])
    ed = distances(mesh, points, solution.parameters[i_ed])
    es = distances(mesh, points, solution.parameters[i_es])
    out = {}
    for k in ed:
        ratio = ed[k] / es[k] if k == "rv_basal" else es[k] / ed[k]
        out[k] = {
            "ed_mm": ed[k],
            "es_mm": es[k],
            "ratio": ratio,
            "ratio_kind": "ED/ES" if k == "rv_basal" else "ES/ED",
            "t_ed_s": float(t[i_ed]),
            "t_es_s": float(t[i_es]),
        }
    return out
