"""Four-chamber control mesh: the biventricular construction closed into a capsule with two atria.

Built like :mod:`shared.templates.biventricular` (read its docstring first) and derived by the
same Li–Kobbelt pipeline (``../shared/docs/hermite-subdivision.md`` §3–§4) [E]:

* **LV + LA** are one shell, a "cube capsule": a ``k x k`` grid cap at the LV apex, ``4 k``
  columns of ``rows_v`` ventricular rows up to the atrioventricular (AV) plane ``z = base_z``,
  ``rows_a`` atrial rows above it and a ``k x k`` grid cap as the LA roof; one hex through the
  wall. Below the AV plane the surfaces are the LV prolate ellipsoids of the biventricular
  template; above it the LA ellipsoids (semi-axes ``la_axes`` for the endocardium, plus
  ``la_wall`` away from the RA insertion, ``la_wall_insertion`` where the RA sheet stands on it),
  centred on the long axis so that the LA endocardium meets the LV's endocardial
  ring in the AV plane. The first atrial row tapers from the LV wall to the LA wall (the AV groove).
* **RV + RA** are one sheet of hexes standing on the ring of epicardial quads round sector A
  (the septum) of the capsule, from the LV apex cap to the LA roof cap: the RV below the AV
  plane, the RA above it (lifted by ``rv_depth`` / ``ra_depth`` over the septa, walls
  ``rv_wall`` / ``ra_wall``). The sheet's topology is that of sector A plus its neighbouring
  columns and cap rows, so it has four interior valence-3 nodes and no corner.
* The valves are **open rims**: the wall runs through the AV plane, and each cavity is the
  face set of its own endocardium, closed by one lid per rim (:mod:`shared.numerics.cavity`): LV by the
  mitral and aortic rims, LA by the mitral rim and four pulmonary-vein holes, RV by the
  tricuspid and pulmonary rims, RA by the tricuspid rim and the SVC and IVC holes. An orifice
  other than the AV rings is one hex taken out of the wall (two rows away from the AV plane
  and from each other, so that every rim is its own loop).

Sets: face sets ``lv_endocardium``, ``rv_endocardium``, ``la_endocardium``,
``ra_endocardium``, ``epicardium``, one per orifice (``aortic_orifice``, ``pulmonary_orifice``,
``pv_1..4``, ``svc``, ``ivc``: the hole's walls), ``septum_rv`` / ``atrial_septum_ra`` (the
septa's right sides), ``mitral_annulus`` / ``tricuspid_annulus`` (the interior faces in the AV
plane of the capsule and of the sheet) and ``av_plane`` (both: the whole AV plane, the valve plane
the Jafari reproduction holds fixed); node sets of the same names (the rim nodes on the
endocardial side; for the AV rings the endocardial ring) and ``av_plane`` (every node in the AV
plane); element sets ``LV``, ``RV``, ``LA``, ``RA``, ``septum``, ``atrial_septum``, ``apex``,
the AHA-like LV regions ``{basal,mid,apical}_{anterior,lateral,inferior,septal}`` and
``rv_{basal,mid,apical}``; cavities ``lv``, ``rv``, ``la``, ``ra``.

The builder runs named stages, as the biventricular one does: the options and the capsule's shape
(:func:`_checked_shape`), the capsule's layout and blocks (:mod:`.capsule`), the RV + RA sheet's
chart, cavity and blocks (:mod:`.heart_sheet`), the valve rings' orifices (:func:`_orifices`) and
the sets with the AHA labels shared with the biventricular template (:func:`_four_chamber_sets`,
:mod:`.aha`).
"""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..documents.mesh_document import MeshDocument
from ..numerics.topology import FACE_LOCAL_NODES
from ..subdivision.control_mesh import ControlMesh
from .aha import aha_element_sets
from .biventricular import BASE_Z, LV_ENDO, LV_EPI
from .capsule import CapsuleChart, CapsuleShape, capsule_blocks, capsule_layout
from .heart_sheet import HeartSheet, sheet_blocks, sheet_cavity, sheet_chart
from .shell_geometry import insertion_band_rad, prolate_point

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _checked_shape(
    lv_endo: tuple[float, float],
    lv_epi: tuple[float, float],
    base_z: float,
    la_axes: tuple[float, float],
    la_wall: float,
    la_wall_insertion: float | None,
    rv_half_angle: float,
    k: int,
    rows_v: int,
    rows_a: int,
) -> CapsuleShape:
    """The options stage: DocumentError for a bad option; the capsule's shape (the LA ellipsoid
    placed so that its endocardium meets the LV's endocardial ring in the AV plane)."""
    if k < 4 or rows_v < 5 or rows_a < 4:
        raise DocumentError("template.k", "need k >= 4, rows_v >= 5 and rows_a >= 4 (room for the orifices)")
    if la_wall_insertion is None:
        la_wall_insertion = la_wall
    if la_wall <= 0 or la_wall_insertion <= 0:
        raise DocumentError("template.la_wall", "la_wall and la_wall_insertion must be positive")
    rs0, rl0 = lv_endo
    if not (-rl0 < base_z < rl0):
        raise DocumentError("template.base_z", f"base_z must lie in (-{rl0}, {rl0})")
    ring_r = rs0 * np.sqrt(1 - (base_z / rl0) ** 2)
    A, B = la_axes
    if A <= ring_r:
        raise DocumentError(
            "template.la_axes", f"the LA radial semi-axis must exceed the mitral ring radius {ring_r:.1f}"
        )
    h0 = B * np.sqrt(1 - (ring_r / A) ** 2)  # LA centre above the AV plane
    lv_wall_base = float(prolate_point(0.0, np.arccos(-base_z / lv_epi[1]), *lv_epi)[0]) - ring_r
    return CapsuleShape(
        k=k,
        base_z=base_z,
        half=np.radians(rv_half_angle),
        A=A,
        B=B,
        cz=base_z + h0,
        theta_b=np.arccos(-h0 / B),  # polar angle (from the LA roof) of the mitral ring
        lv_wall_base=lv_wall_base,
        la_wall=la_wall,
        la_wall_insertion=la_wall_insertion,
    )


def _orifices(
    ch: CapsuleChart,
    hexes: list[list[int]],
    tags: list[tuple[str, int, int]],
    orifices: tuple[str, ...] | None,
) -> tuple[IntArray, IntArray, list[tuple[str, int, int]], dict[str, int]]:
    """The valve rings' stage: each orifice but the AV rings is one hex taken out of the wall;
    (all hexes, the kept ones, their tags, orifice name -> the removed hex in all hexes)."""
    k, rows_v, J = ch.k, ch.rows_v, ch.J
    holes = {
        "aortic_orifice": ("side", k + 1, rows_v - 2),
        "pulmonary_orifice": ("sheet", k - 1, rows_v - 2),
        "pv_1": ("roof", 0, k - 1),
        "pv_2": ("roof", k - 1, k - 1),
        "pv_3": ("roof", 0, k - 3),
        "pv_4": ("roof", k - 1, k - 3),
        "svc": ("sheet", k // 2, J - 1),
        "ivc": ("sheet", 1, rows_v + 1),
    }
    if orifices is not None:
        holes = {n: t for n, t in holes.items() if n in orifices}
    H_all = np.array(hexes, dtype=np.int64)
    index = {t: e for e, t in enumerate(tags)}
    removed = {name: index[t] for name, t in holes.items()}
    keep = np.setdiff1d(np.arange(len(tags)), list(removed.values()))
    H = H_all[keep]
    T = [tags[e] for e in keep]
    return H_all, H, T, removed


def _four_chamber_sets(
    ch: CapsuleChart,
    sheet: HeartSheet,
    P: FloatArray,
    H_all: IntArray,
    H: IntArray,
    T: list[tuple[str, int, int]],
    removed: dict[str, int],
    lv_epi: tuple[float, float],
    base_z: float,
    rv_half_angle: float,
) -> tuple[dict[str, IntArray], dict[str, IntArray], dict[str, IntArray]]:
    """The sets stage: (face sets, node sets, element sets with the AHA labels; see the module
    docstring)."""
    k, nc, rows_v, epi, side_id, c_img = ch.k, ch.nc, ch.rows_v, ch.n_layer, ch.side_id, sheet.c_img

    def sel(pred) -> IntArray:
        return np.array([e for e, t in enumerate(T) if pred(t)], dtype=np.int64)

    def faces(els: IntArray, lf: int) -> IntArray:
        return np.stack([els, np.full(els.size, lf)], 1).astype(np.int64)

    def ventricular(t: tuple[str, int, int]) -> bool:
        return t[0] == "cap" or (t[0] in ("side", "sheet") and t[2] < rows_v)

    lv = sel(lambda t: t[0] in ("side", "cap") and ventricular(t))
    la = sel(lambda t: t[0] in ("side", "roof") and not ventricular(t))
    rv = sel(lambda t: t[0] == "sheet" and ventricular(t))
    ra = sel(lambda t: t[0] == "sheet" and not ventricular(t))
    sector_a = sel(lambda t: t[0] == "side" and 0 <= t[1] < k)
    covered = sel(
        lambda t: (t[0] == "side" and t[1] in (nc - 1, k)) or (t[0] in ("cap", "roof") and t[2] == 0)
    )
    septum = np.intersect1d(sector_a, lv)
    atrial_septum = np.intersect1d(sector_a, la)
    capsule = np.concatenate([lv, la])
    exposed = np.setdiff1d(capsule, np.concatenate([sector_a, covered]))
    face_sets: dict[str, IntArray] = {
        "lv_endocardium": faces(lv, 4),
        "la_endocardium": faces(la, 4),
        "rv_endocardium": np.vstack([faces(rv, 4), faces(septum, 5)]),
        "ra_endocardium": np.vstack([faces(ra, 4), faces(atrial_septum, 5)]),
        "epicardium": np.vstack([faces(exposed, 5), faces(np.concatenate([rv, ra]), 5)]),
        "septum_rv": faces(septum, 5),
        "atrial_septum_ra": faces(atrial_septum, 5),
    }
    # hole walls: the neighbours' faces that touched the removed hex
    face_owner: dict[tuple[int, ...], tuple[int, int]] = {}
    for e in range(H.shape[0]):
        for lf in range(6):
            face_owner.setdefault(tuple(sorted(H[e, FACE_LOCAL_NODES[lf]].tolist())), (e, lf))
    node_sets: dict[str, IntArray] = {}
    for name, e_old in removed.items():
        h = H_all[e_old]
        walls = [face_owner[tuple(sorted(h[FACE_LOCAL_NODES[lf]].tolist()))] for lf in range(4)]
        face_sets[name] = np.array(walls, dtype=np.int64)
        node_sets[name] = np.sort(h[FACE_LOCAL_NODES[4]])  # the endocardial loop
    top_v = sel(lambda t: t[0] == "side" and t[2] == rows_v - 1)
    top_rv = sel(lambda t: t[0] == "sheet" and t[2] == rows_v - 1)
    face_sets["mitral_annulus"] = faces(top_v, 3)
    face_sets["tricuspid_annulus"] = faces(top_rv, 3)
    # the whole AV plane (the fibrous skeleton's cross-section: every interior face in z = base_z)
    face_sets["av_plane"] = np.vstack([face_sets["mitral_annulus"], face_sets["tricuspid_annulus"]])
    node_sets["mitral_annulus"] = np.array([side_id(i, rows_v) for i in range(nc)], dtype=np.int64)
    node_sets["tricuspid_annulus"] = np.unique(
        np.array(
            [c_img[(a, rows_v)] for a in range(-1, k + 2)] + [epi + side_id(a, rows_v) for a in range(k + 1)],
            dtype=np.int64,
        )
    )
    node_sets["av_plane"] = np.flatnonzero(np.abs(P[:, 2] - base_z) < 1e-9)

    element_sets: dict[str, IntArray] = {
        "LV": lv,
        "RV": rv,
        "LA": la,
        "RA": ra,
        "septum": septum,
        "atrial_septum": atrial_septum,
        "apex": sel(lambda t: t[0] == "cap"),
    }
    lv_side_els = np.setdiff1d(lv, element_sets["apex"])
    element_sets |= aha_element_sets(P, H, lv_side_els, rv, lv_epi[1], base_z, rv_half_angle)
    return face_sets, node_sets, element_sets


def four_chamber_control(
    lv_endo: tuple[float, float] = LV_ENDO,
    lv_epi: tuple[float, float] = LV_EPI,
    base_z: float = BASE_Z,
    la_axes: tuple[float, float] = (29.0, 27.0),
    la_wall: float = 2.5,
    la_wall_insertion: float | None = 5.5,
    rv_half_angle: float = 65.0,
    rv_depth: float = 30.0,
    rv_wall: float = 4.0,
    ra_depth: float = 14.0,
    ra_wall: float = 2.0,
    k: int = 5,
    rows_v: int = 8,
    rows_a: int = 6,
    cap_angle: float = 34.0,
    orifices: tuple[str, ...] | None = None,
    insertion_band: float | None = None,
) -> ControlMesh:
    """Build the four-chamber control mesh (see the module docstring; lengths mm, angles deg).

    Parameters
    ----------
    lv_endo, lv_epi, base_z, rv_half_angle, rv_depth, rv_wall, cap_angle
        As in :func:`shared.templates.biventricular.biventricular_control` (``base_z`` is the AV plane).
    la_axes : (float, float)
        Radial and vertical semi-axes of the LA endocardial ellipsoid; the radial one must exceed
        the LV endocardium's radius in the AV plane.
    la_wall, ra_wall : float
        Atrial wall thicknesses (mm): the LA's away from the RA insertion, the RA free wall's.
    la_wall_insertion : float, optional
        LA wall (mm) where the RA sheet stands on it (the atrial septum and one column beyond);
        None: ``la_wall`` all round. Next to the RA insertion a thin wall is turned inside out
        (uniform 4.5 mm: min scaled Jacobian 0.09); the defaults (2.5 mm free wall and roof, 5.5
        mm there) give 0.258 with 30 % of the LA hexes at most 3 mm thick.
    ra_depth : float
        Largest gap between the atrial septum and the RA free-wall endocardium.
    k, rows_v, rows_a : int
        Elements across a sector and the caps; ventricular and atrial rows.
    insertion_band : float, optional
        Azimuth (degrees) of the capsule column on either side of the septal sector, on which the
        RV/RA sheet's end columns (its insertion wedges) stand, as in
        :func:`~shared.templates.biventricular.biventricular_control`. Default (None): one uniform
        column of its sector, ``(360 - 2 rv_half_angle) / (3 k)``, so the wedges, and the RV and RA
        walls, thin as ``k`` grows (RV free wall 31.8 mL at k 4, 30.1 at k 5 on the reproduction's
        unloaded geometry); a fixed band keeps them at every ``k``, so that a finer ``k`` refines
        one geometry.
    """
    shape = _checked_shape(
        lv_endo, lv_epi, base_z, la_axes, la_wall, la_wall_insertion, rv_half_angle, k, rows_v, rows_a
    )
    la_insertion_default = la_wall_insertion is None
    la_wall_insertion = shape.la_wall_insertion
    half = np.radians(rv_half_angle)
    ins_band = insertion_band_rad(insertion_band, rv_half_angle)
    cap_scale = np.radians(cap_angle) / (np.pi / 4)
    ch = CapsuleChart(k, rows_v, rows_a)
    layers, _, _ = capsule_layout(ch, shape, lv_endo, lv_epi, half, ins_band, cap_scale)
    hexes, tags = capsule_blocks(ch)
    sheet = sheet_chart(ch)
    nodes = [*layers[0], *layers[1]]
    sheet_cavity(
        ch, shape, sheet, nodes, lv_epi, half, ins_band, cap_scale, rv_depth, rv_wall, ra_depth, ra_wall
    )
    sheet_blocks(ch, sheet, hexes, tags)
    H_all, H, T, removed = _orifices(ch, hexes, tags, orifices)
    P = np.array(nodes, dtype=float)
    face_sets, node_sets, element_sets = _four_chamber_sets(
        ch, sheet, P, H_all, H, T, removed, lv_epi, base_z, rv_half_angle
    )
    meta: dict[str, Any] = {
        "generator": "hermite-heart template four-chamber --control",
        "template": {
            "name": "four-chamber",
            "lv_endo": list(lv_endo),
            "lv_epi": list(lv_epi),
            "base_z": base_z,
            "la_axes": list(la_axes),
            "la_wall": la_wall,
            **({} if la_insertion_default else {"la_wall_insertion": la_wall_insertion}),
            "rv_half_angle": rv_half_angle,
            "rv_depth": rv_depth,
            "rv_wall": rv_wall,
            "ra_depth": ra_depth,
            "ra_wall": ra_wall,
            "k": k,
            "rows_v": rows_v,
            "rows_a": rows_a,
            "cap_angle": cap_angle,
            **({} if insertion_band is None else {"insertion_band": insertion_band}),
        },
    }
    return ControlMesh(
        nodes=P,
        hexes=H,
        node_sets=node_sets,
        face_sets=face_sets,
        element_sets=element_sets,
        cavities={
            "lv": "lv_endocardium",
            "rv": "rv_endocardium",
            "la": "la_endocardium",
            "ra": "ra_endocardium",
        },
        metadata=meta,
    ).validated()


def four_chamber(**options: Any) -> MeshDocument:
    """The tricubic-Hermite four-chamber mesh: :func:`four_chamber_control` derived (§4.6).

    Takes the options of :func:`four_chamber_control`; raises
    :class:`~shared.documents.errors.DocumentError` if the derived mesh has an inverted element.
    """
    from ..subdivision.derive import derive

    doc, report = derive(four_chamber_control(**options))
    if not report.ok:
        raise DocumentError("template", f"four-chamber: derived elements {report.inverted} are inverted")
    return doc


four_chamber.__signature__ = inspect.signature(four_chamber_control).replace(  # type: ignore[attr-defined]
    return_annotation=MeshDocument
)
