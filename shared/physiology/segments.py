"""Regions of material points: the AHA 17 LV segments, the other chambers, infarct / border / remote.

**LV long axis** (:func:`lv_axis`): the base plane is fitted (least squares) to samples of the
mesh's base faces (face set ``base``, else ``mitral_annulus``, else ``av_plane``, restricted to
the LV elements where they have any); the axis ``a`` is its unit normal pointing from the apex
to the base; axial coordinate ``h = (x − c)·a`` (mm, 0 in the base plane, negative towards the
apex). The endocardial apex ``h_endo`` is the lowest ``h`` of the LV cavity's faces (sampled
on a 9 x 9 lattice per face, corners included, so a collapsed apex node is a sample). The septal
direction is the RV's volume centroid seen from the axis (perpendicular to ``a``), or, without
an RV element set, +x projected (the templates' convention: x points to the septum, y
anteriorly, z from the apex to the base); anterior is ``a x septal``.

**AHA 17 segments** (Cerqueira et al. 2002, *Standardized myocardial segmentation and
nomenclature for tomographic imaging of the heart*, Circulation 105:539-542): the LV is cut
perpendicular to the long axis into basal, mid-cavity and apical thirds of the cavity's length
(here ``h_endo ≤ h ≤ 0``: basal ``h > h_endo/3``, mid ``h > 2 h_endo/3``); the apical cap beyond
the cavity (``h < h_endo``) is segment 17 (apex). Basal (1-6) and mid (7-12) thirds have six
60° sectors, apical (13-16) four 90° sectors, counted from the anterior one round through the
septum; with θ the angle about the axis from the septal direction towards anterior
(degrees): anteroseptal 0..60, anterior 60..120, anterolateral 120..180, inferolateral
−180..−120, inferior −120..−60, inferoseptal −60..0; apical septal −45..45, anterior 45..135,
lateral ±135..180, inferior −135..−45. The statement places the boundaries by the RV
insertions; on the templates the septum (the RV's attachment, ±65° of the septal direction on
the biventricular template) covers about the two septal sectors. Only points of the ``LV``
element set (all elements if the mesh has none) are segmented; a point's segment is fixed by its
position in the reference mesh.

**Infarct, border zone, remote**: the infarct is the element set ``infarct``; the border zone
the LV elements outside it that share a face with it (the one-element ring round the scar, the
usual discrete definition of the peri-infarct zone, e.g. the models of Walker et al. 2005 and
Wenk et al. 2011 which give it its own elements); remote: the other LV elements.

numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..documents.mesh_document import MeshDocument
from ..numerics.geometry import at_points
from ..numerics.topology import face_xi

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SEGMENT_NAMES = (
    "basal anterior",
    "basal anteroseptal",
    "basal inferoseptal",
    "basal inferior",
    "basal inferolateral",
    "basal anterolateral",
    "mid anterior",
    "mid anteroseptal",
    "mid inferoseptal",
    "mid inferior",
    "mid inferolateral",
    "mid anterolateral",
    "apical anterior",
    "apical septal",
    "apical inferior",
    "apical lateral",
    "apex",
)  # segment k is SEGMENT_NAMES[k - 1]
BASE_FACE_SETS = ("base", "mitral_annulus", "av_plane")
INFARCT_SET = "infarct"
# sector centres (degrees from septal towards anterior) in segment order within a ring
_SIX = np.array([90.0, 30.0, -30.0, -90.0, -150.0, 150.0])  # anterior, anteroseptal, ...
_FOUR = np.array([90.0, 0.0, -90.0, 180.0])  # anterior, septal, inferior, lateral


@dataclass(frozen=True)
class LVAxis:
    """The LV long axis: base-plane point ``origin`` (3,) mm, unit ``axis`` (3,) apex → base,
    unit ``septal`` (3,) ⊥ axis, endocardial apex height ``h_endo`` (mm, < 0)."""

    origin: FloatArray
    axis: FloatArray
    septal: FloatArray
    h_endo: float

    @property
    def anterior(self) -> FloatArray:
        return np.cross(self.axis, self.septal)

    def height(self, points: FloatArray) -> FloatArray:
        """Axial coordinate h (mm) of points (..., 3): 0 in the base plane, < 0 towards the apex."""
        return (np.asarray(points) - self.origin) @ self.axis

    def angle(self, points: FloatArray) -> FloatArray:
        """θ (degrees, −180..180] about the axis from the septal direction towards anterior."""
        d = np.asarray(points) - self.origin
        return np.degrees(np.arctan2(d @ self.anterior, d @ self.septal))


def _face_samples(doc: MeshDocument, faces: IntArray, X: FloatArray, n: int = 5) -> FloatArray:
    """Points of the faces on an n x n lattice, edges and corners included (k n², 3)."""
    s = np.linspace(0.0, 1.0, n)
    st = np.stack(np.meshgrid(s, s, indexing="ij"), -1).reshape(-1, 2)
    el = np.repeat(faces[:, 0], st.shape[0])
    xi = np.concatenate([face_xi(int(f), st) for f in faces[:, 1]])
    return at_points(X, el, xi)[0]


def lv_elements(doc: MeshDocument) -> IntArray:
    """The ``LV`` element set, or every element when the mesh has none."""
    lv = doc.element_sets.get("LV")
    return np.arange(doc.n_elements) if lv is None else np.asarray(lv, dtype=np.int64)


def lv_axis(doc: MeshDocument, parameters: FloatArray | None = None) -> LVAxis:
    """The LV long axis of the mesh (default the reference geometry); see the module docstring.

    Raises :class:`~shared.documents.errors.DocumentError` at ``face_sets`` when the mesh has no base
    face set, or at ``cavities`` without an LV cavity (``lv``, else the only cavity).
    """
    X = doc.element_values(parameters)
    lv = lv_elements(doc)
    name = next((n for n in BASE_FACE_SETS if n in doc.face_sets and len(doc.face_sets[n])), None)
    if name is None:
        raise DocumentError(
            "face_sets", f"regional analysis needs a base face set, one of {list(BASE_FACE_SETS)}"
        )
    faces = np.asarray(doc.face_sets[name], dtype=np.int64)
    own = faces[np.isin(faces[:, 0], lv)]
    P = _face_samples(doc, own if len(own) else faces, X)
    c = P.mean(axis=0)
    normal = np.linalg.svd(P - c)[2][-1]
    centre = at_points(X, lv, np.full((lv.size, 3), 0.5))[0].mean(axis=0)
    if (centre - c) @ normal > 0:
        normal = -normal
    only = next(iter(doc.cavities.values())) if len(doc.cavities) == 1 else None
    cavity = doc.cavities.get("lv") or only
    if cavity is None or cavity not in doc.face_sets:
        raise DocumentError(
            "cavities", "regional analysis needs the LV cavity 'lv' (its endocardial face set)"
        )
    endo = np.asarray(doc.face_sets[cavity], dtype=np.int64)
    h_endo = float(np.min((_face_samples(doc, endo, X, 9) - c) @ normal))
    rv = doc.element_sets.get("RV")
    if rv is not None and len(rv):
        rv = np.asarray(rv, dtype=np.int64)
        d = at_points(X, rv, np.full((rv.size, 3), 0.5))[0].mean(axis=0) - c
    else:
        d = np.array([1.0, 0.0, 0.0])
    d = d - (d @ normal) * normal
    if np.linalg.norm(d) < 1e-9:
        raise DocumentError("element_sets.RV", "the septal direction is parallel to the long axis")
    return LVAxis(origin=c, axis=normal, septal=d / np.linalg.norm(d), h_endo=h_endo)


def aha_segments(points: FloatArray, axis: LVAxis) -> IntArray:
    """AHA segment (1..17) of LV points (k, 3) (module docstring); points above the base plane
    get their basal segment."""
    h = axis.height(points)
    theta = axis.angle(points)
    s = h / axis.h_endo  # 0 at the base plane, 1 at the endocardial apex
    out = np.empty(h.shape, dtype=np.int64)

    def sector(centres: FloatArray) -> IntArray:  # equal sectors: the nearest centre
        d = (theta[..., None] - centres + 180.0) % 360.0 - 180.0
        return np.argmin(np.abs(d), axis=-1)

    six, four = sector(_SIX), sector(_FOUR)
    out[:] = np.where(s <= 1 / 3, 1 + six, np.where(s <= 2 / 3, 7 + six, 13 + four))
    out[s > 1.0] = 17
    return out


def neighbours_of(doc: MeshDocument, elements: IntArray, within: IntArray) -> IntArray:
    """Elements of ``within`` not in ``elements`` that share a face (three or more distinct nodes,
    so a face of a collapsed element counts, an edge or the apex does not) with one of them."""
    elements = np.asarray(elements, dtype=np.int64)
    within = np.setdiff1d(np.asarray(within, dtype=np.int64), elements)
    own = [set(doc.elements[e].tolist()) for e in elements]
    keep = [w for w in within if any(len(own_e & set(doc.elements[w].tolist())) >= 3 for own_e in own)]
    return np.array(keep, dtype=np.int64)


def element_regions(doc: MeshDocument) -> dict[str, IntArray]:
    """Element regions beside the AHA segments: ``LV``, ``RV``, ``LA``, ``RA`` (those the mesh
    has) and, with an ``infarct`` set, ``infarct``, ``border_zone`` and ``remote`` (module
    docstring)."""
    out: dict[str, IntArray] = {
        n: np.asarray(doc.element_sets[n], dtype=np.int64)
        for n in ("LV", "RV", "LA", "RA")
        if n in doc.element_sets and len(doc.element_sets[n])
    }
    inf = doc.element_sets.get(INFARCT_SET)
    if inf is not None and len(inf):
        lv = lv_elements(doc)
        inf = np.asarray(inf, dtype=np.int64)
        border = neighbours_of(doc, inf, lv)
        out["infarct"] = inf
        out["border_zone"] = border
        out["remote"] = np.setdiff1d(lv, np.union1d(inf, border))
    return out
