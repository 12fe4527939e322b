"""Nodal fibre frames: rule-based generation per chamber.

A *fibre frame* is a rotation matrix ``R = [f s n]`` (columns: fibre, sheet, sheet normal), stored
per node in the heart-mesh document's ``node_fields["fibre_frame"]``, shape (N, 3, 3). Jafari et
al. (2019) interpolate nodal frames to Gauss points with the log-Euclidean method
(``../shared/docs/physiology.md`` §1.6, "Fibre vectors"); this module generates the nodal frames
from rules, :mod:`shared.physiology.frame_interpolation` interpolates them.

Rules [E]:

* **Ventricles** (:func:`ventricular_frames`): a transmural coordinate ``t`` per node, 0 on the
  endocardial and 1 on the epicardial face sets (interior nodes: ``d_endo / (d_endo + d_epi)``
  with node-to-node distances), the transmural direction from the face normals (the endocardial
  one pointing away from the cavity), a longitudinal axis ``a`` (apex to base); circumferential
  ``e_c = a x n_w`` and longitudinal ``e_l = n_w x e_c``; helix angle
  ``alpha = alpha_endo + (alpha_epi - alpha_endo) t`` (+60 -> -60 deg by default);
  ``f = cos(alpha) e_c + sin(alpha) e_l``, ``n = e_l x e_c`` (the inward wall normal) and
  ``s = n x f`` (right-handed; the ``land-helix`` rule's ``s = f x n`` is the same axis): the
  convention of the solver's ``land-helix`` rule (verification-benchmarks.md §2 Problem 3), so
  the two can be compared.
* **Atria** (:func:`atrial_frames`): fibres circumferential around the nearest orifice (the
  main bundles encircle the veins and the valve rings): ``f`` is ``c x (x - x_o)`` projected into
  the wall's tangent plane, ``c`` the orifice's axis (the normal of the best-fit plane of its rim
  nodes, oriented by the rim's order is not needed: fibres are axes) and ``x_o`` its centroid.

numpy only (runs in Blender's Python).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..documents.errors import DocumentError
from ..documents.mesh_document import MeshDocument
from ..numerics.geometry import at_points
from ..numerics.topology import FACE_AXES, FACE_NORMAL_SIGN, face_xi

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

FIELD = "fibre_frame"


@dataclass(frozen=True)
class HelixRule:
    """Ventricular rule parameters: helix angles (degrees) at the endo- and epicardium, axis."""

    endo_deg: float = 60.0
    epi_deg: float = -60.0
    long_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)


def check_frames(nodal: FloatArray, path: str = f"node_fields.{FIELD}") -> FloatArray:
    """Validate nodal frames (N, 3, 3): orthonormal and right-handed to 1e-6."""
    R = np.asarray(nodal, dtype=float)
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise DocumentError(path, f"must have shape (n_nodes, 3, 3), got {R.shape}")
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero((err > 1e-6) | (np.linalg.det(R) < 0))
    if bad.size:
        raise DocumentError(
            f"{path}[{int(bad[0])}]", "is not a right-handed orthonormal frame (f, s, n columns)"
        )
    return R


# --- rules ----------------------------------------------------------------------------------------


def _face_corner_normals(doc: MeshDocument, X: FloatArray, faces: IntArray) -> tuple[IntArray, FloatArray]:
    """(node, unit outward element normal) at each corner of each face.

    Sampled 1e-6 inside the face (in xi), so a face that degenerates at a collapsed apex still
    has a normal there; the offset moves a smooth normal by O(1e-6).
    """
    from ..numerics.topology import FACE_LOCAL_NODES

    eps = 1e-6
    st = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], dtype=float) * (1 - 2 * eps) + eps
    nodes, normals = [], []
    for lf in range(6):
        sel = faces[faces[:, 1] == lf, 0]
        if sel.size == 0:
            continue
        xi = face_xi(lf, st)
        _, g = at_points(X, np.repeat(sel, 4), np.tile(xi, (sel.size, 1)))
        p, q = FACE_AXES[lf]
        nrm = np.cross(g[:, :, p], g[:, :, q]) * FACE_NORMAL_SIGN[lf]
        nodes.append(doc.elements[sel][:, FACE_LOCAL_NODES[lf]].reshape(-1))
        normals.append(nrm / np.linalg.norm(nrm, axis=1, keepdims=True))
    return np.concatenate(nodes), np.concatenate(normals)


def _node_normals(
    doc: MeshDocument, X: FloatArray, faces: IntArray, sign: float
) -> tuple[IntArray, FloatArray]:
    nd, nm = _face_corner_normals(doc, X, faces)
    acc = np.zeros((doc.n_nodes, 3))
    np.add.at(acc, nd, sign * nm)
    nodes = np.unique(nd)
    v = acc[nodes]
    return nodes, v / np.linalg.norm(v, axis=1, keepdims=True)


def _faces(doc: MeshDocument, names: Sequence[str], path: str) -> IntArray:
    out = []
    for i, name in enumerate(names):
        if name not in doc.face_sets:
            raise DocumentError(f"{path}[{i}]", f"unknown face set {name!r}; known: {sorted(doc.face_sets)}")
        out.append(doc.face_sets[name])
    return np.vstack(out) if out else np.zeros((0, 2), dtype=np.int64)


def transmural(
    doc: MeshDocument, endo: Sequence[str], epi: Sequence[str], nodes: IntArray | None = None
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Transmural coordinate and direction (endo -> epi) of the wall nodes.

    Returns
    -------
    nodes : (k,) the nodes (``nodes`` or every node of the mesh); ``t`` (k,) in [0, 1];
    direction : (k, 3) unit transmural direction.
    """
    X = doc.element_values()
    P = doc.node_positions
    # the element's outward normal on an endocardial face points into the cavity: flip it
    n_endo, d_endo = _node_normals(doc, X, _faces(doc, endo, "endo"), -1.0)
    n_epi, d_epi = _node_normals(doc, X, _faces(doc, epi, "epi"), 1.0)
    nodes = np.arange(doc.n_nodes) if nodes is None else np.asarray(nodes, dtype=np.int64)
    de = np.linalg.norm(P[nodes, None] - P[None, n_endo], axis=2)
    dp = np.linalg.norm(P[nodes, None] - P[None, n_epi], axis=2)
    a, b = de.min(axis=1), dp.min(axis=1)
    t = np.where(a + b > 0, a / np.where(a + b > 0, a + b, 1.0), 0.0)
    direction = np.empty((nodes.size, 3))
    # interior nodes: from the nearest endocardial node to the nearest epicardial node
    direction[:] = P[n_epi[dp.argmin(axis=1)]] - P[n_endo[de.argmin(axis=1)]]
    on_endo, on_epi = np.isin(nodes, n_endo), np.isin(nodes, n_epi)
    where = {int(n): i for i, n in enumerate(n_endo)}
    direction[on_endo] = d_endo[[where[int(n)] for n in nodes[on_endo]]]
    where = {int(n): i for i, n in enumerate(n_epi)}
    direction[on_epi] = d_epi[[where[int(n)] for n in nodes[on_epi]]]
    t[on_endo], t[on_epi & ~on_endo] = 0.0, 1.0
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return nodes, t, direction


def helix_frames(t: FloatArray, wall_normal: FloatArray, rule: HelixRule = HelixRule()) -> FloatArray:
    """Frames (k, 3, 3) of the helix rule from t (k,) and the transmural direction (k, 3)."""
    axis = np.asarray(rule.long_axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    e_c = np.cross(axis, wall_normal)
    length = np.linalg.norm(e_c, axis=1)
    # on the long axis (an apex) e_c is undefined: any direction normal to the wall will do
    fallback = np.cross(wall_normal, np.where(np.abs(wall_normal[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    e_c = np.where(length[:, None] > 1e-8, e_c, fallback)
    e_c /= np.linalg.norm(e_c, axis=1, keepdims=True)
    e_l = np.cross(wall_normal, e_c)
    alpha = np.radians(rule.endo_deg + (rule.epi_deg - rule.endo_deg) * t)
    f = np.cos(alpha)[:, None] * e_c + np.sin(alpha)[:, None] * e_l
    n = np.cross(e_l, e_c)
    s = np.cross(n, f)  # right-handed (the land-helix rule's s = f x n is its negative: an axis)
    return np.stack([f, s, n], axis=2)


def ventricular_frames(
    doc: MeshDocument,
    endo: Sequence[str],
    epi: Sequence[str],
    nodes: IntArray | None = None,
    rule: HelixRule = HelixRule(),
) -> tuple[IntArray, FloatArray]:
    """Helix-rule frames of a ventricle's wall nodes: (nodes (k,), frames (k, 3, 3))."""
    nodes, t, d = transmural(doc, endo, epi, nodes)
    return nodes, helix_frames(t, d, rule)


def atrial_frames(
    doc: MeshDocument, orifices: Sequence[str], nodes: IntArray, surface: Sequence[str]
) -> FloatArray:
    """Circumferential frames round the nearest orifice (node sets of rim nodes), shape (k, 3, 3).

    ``surface`` names the face sets whose normals give the wall's tangent plane (e.g. the
    atrial endocardium).
    """
    P = doc.node_positions
    X = doc.element_values()
    sn, sd = _node_normals(doc, X, _faces(doc, surface, "surface"), 1.0)
    normal = np.zeros((doc.n_nodes, 3))
    normal[sn] = sd
    cen, ax = [], []
    for i, name in enumerate(orifices):
        if name not in doc.node_sets:
            raise DocumentError(f"orifices[{i}]", f"unknown node set {name!r}")
        rim = P[doc.node_sets[name]]
        c = rim.mean(axis=0)
        _, _, vt = np.linalg.svd(rim - c)
        cen.append(c)
        ax.append(vt[-1])
    cen_a, ax_a = np.array(cen), np.array(ax)
    x = P[nodes]
    which = np.linalg.norm(x[:, None] - cen_a[None], axis=2).argmin(axis=1)
    f = np.cross(ax_a[which], x - cen_a[which])
    nw = normal[nodes]
    missing = np.linalg.norm(nw, axis=1) < 0.5
    nw[missing] = ax_a[which][missing]  # nodes off the surface: the orifice axis stands in
    f = f - nw * np.einsum("ki,ki->k", f, nw)[:, None]
    f /= np.linalg.norm(f, axis=1, keepdims=True)
    n = -nw
    s = np.cross(n, f)
    return np.stack([f, s, n], axis=2)


def with_frames(
    doc: MeshDocument, frames: FloatArray, axis: ArrayLike | None = None, rule: dict | None = None
) -> MeshDocument:
    """A copy of the document with ``node_fields["fibre_frame"] = frames`` (N, 3, 3).

    ``axis`` (the sign alignment to interpolate with, see
    :func:`shared.physiology.frame_interpolation.interpolate_frames`) and ``rule`` (provenance) are recorded
    in ``metadata["fibres"]``.
    """
    from dataclasses import replace

    fields = dict(doc.node_fields)
    fields[FIELD] = check_frames(frames)
    meta = dict(doc.metadata)
    meta["fibres"] = {
        "field": FIELD,
        "axis": None if axis is None else [float(v) for v in np.ravel(axis)],
        "rule": dict(rule or {}),
    }
    return MeshDocument.from_dict(replace(doc, node_fields=fields, metadata=meta).to_dict())


def recorded_axis(doc: MeshDocument) -> FloatArray | None:
    """The alignment axis recorded by :func:`with_frames`, or None."""
    axis = (
        doc.metadata.get("fibres", {}).get("axis") if isinstance(doc.metadata.get("fibres"), dict) else None
    )
    return None if axis is None else np.asarray(axis, dtype=float)


@dataclass(frozen=True)
class Chamber:
    """One chamber's rule: ``kind`` "ventricle" (helix rule, face sets ``endo``/``epi``) or
    "atrium" (circumferential round the ``orifices`` node sets, tangent to ``endo``), applied to
    the nodes of ``element_set``."""

    kind: str
    element_set: str
    endo: tuple[str, ...]
    epi: tuple[str, ...] = ()
    orifices: tuple[str, ...] = ()


# per template (metadata.template.name): chambers in order; a later chamber's frames win at shared
# nodes (see heart_frames)
TEMPLATE_CHAMBERS: dict[str, tuple[Chamber, ...]] = {
    "lv-ellipsoid": (Chamber("ventricle", "LV", ("endocardium",), ("epicardium",)),),
    "biventricular": (
        Chamber("ventricle", "RV", ("rv_endocardium",), ("epicardium",)),
        Chamber("ventricle", "LV", ("lv_endocardium",), ("epicardium", "septum_rv")),
    ),
    "four-chamber": (
        Chamber(
            "atrium", "LA", ("la_endocardium",), orifices=("mitral_annulus", "pv_1", "pv_2", "pv_3", "pv_4")
        ),
        Chamber("atrium", "RA", ("ra_endocardium",), orifices=("tricuspid_annulus", "svc", "ivc")),
        Chamber("ventricle", "RV", ("rv_endocardium",), ("epicardium",)),
        Chamber("ventricle", "LV", ("lv_endocardium",), ("epicardium", "septum_rv")),
    ),
}


def heart_frames(doc: MeshDocument, chambers: Sequence[Chamber], rule: HelixRule = HelixRule()) -> FloatArray:
    """Nodal frames (N, 3, 3) of every chamber's nodes (nodes in no chamber: the identity).

    One frame per node: where chambers share nodes, the frame of the chamber listed last wins
    (:data:`TEMPLATE_CHAMBERS` lists atria before ventricles and the RV before the LV). So the
    nodes where the RV sheet stands on the LV (51 of the biventricular template's 295 nodes: the
    insertion lines, the septum's RV side, the junction's glued rings) carry the LV's helix frame,
    and in the four-chamber template the AV-ring nodes the ventricles share with the atria
    (LV & LA 40, RV & RA 16, LV & RA 4, RV & LA 4 of 844) carry the ventricles' frames and the 36
    LA & RA nodes the RA's. The log-Euclidean interpolation then blends the two chambers' frames
    across the elements next to such a line instead of keeping each chamber's own frame up to
    it; a per-element (versioned) frame field would be needed for a discontinuous fibre field.
    """
    out = np.broadcast_to(np.eye(3), (doc.n_nodes, 3, 3)).copy()
    for i, ch in enumerate(chambers):
        if ch.element_set not in doc.element_sets:
            raise DocumentError(f"chambers[{i}].element_set", f"unknown element set {ch.element_set!r}")
        nodes = np.unique(doc.elements[doc.element_sets[ch.element_set]])
        if ch.kind == "ventricle":
            _, R = ventricular_frames(doc, ch.endo, ch.epi, nodes, rule)
        elif ch.kind == "atrium":
            R = atrial_frames(doc, ch.orifices, nodes, ch.endo)
        else:
            raise DocumentError(f"chambers[{i}].kind", f"must be 'ventricle' or 'atrium', got {ch.kind!r}")
        out[nodes] = R
    return out


def with_template_fibres(doc: MeshDocument, rule: HelixRule = HelixRule()) -> MeshDocument:
    """The template mesh with its rule-based nodal frames (:data:`TEMPLATE_CHAMBERS`)."""
    name = (
        doc.metadata.get("template", {}).get("name")
        if isinstance(doc.metadata.get("template"), dict)
        else None
    )
    if name not in TEMPLATE_CHAMBERS:
        raise DocumentError(
            "metadata.template", f"no fibre rule for template {name!r}; known: {sorted(TEMPLATE_CHAMBERS)}"
        )
    R = heart_frames(doc, TEMPLATE_CHAMBERS[name], rule)
    return with_frames(
        doc,
        R,
        rule.long_axis,
        {
            "helix_endo_deg": rule.endo_deg,
            "helix_epi_deg": rule.epi_deg,
            "chambers": [c.element_set for c in TEMPLATE_CHAMBERS[name]],
        },
    )
