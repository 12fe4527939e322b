"""Biventricular control mesh: an LV shell with an RV shell attached on its septal side.

The control mesh is derived by the existing Li–Kobbelt pipeline (:func:`shared.subdivision.derive`,
``../shared/docs/hermite-subdivision.md`` §3–§4); the derived Hermite mesh has the same nodes and
elements, so every set below keeps its meaning.

Geometry (lengths in mm; z runs from the apex to the base, x points from the LV centre to the
septum and RV, y is anterior)::

    LV surfaces (t = 0 endocardium, 1 epicardium): prolate ellipsoids
        x = r_s(t) sin psi cos phi,  y = r_s(t) sin psi sin phi,  z = -r_l(t) cos psi
    truncated by the base plane z = base_z (psi = arccos(-base_z / r_l(t))).

Topology of the LV shell [E]: a "cube cup", as on a cube-sphere: a ``k x k`` grid cap around
the apex (its four corners are valence-3 extraordinary nodes, like the grid caps of
:mod:`shared.subdivision.poles`) and four side sectors of ``k`` columns by ``rows`` rows up to
the base; one hex through the wall. Sector A (columns 0..k-1) is the septum; it spans the
azimuth ``[-rv_half_angle, +rv_half_angle]`` and the three other sectors share the rest.

The RV free wall [E] is a sheet of hexes, one thick, over the septum. Its quad topology is that
of the region R of the LV epicardium made of sector A, the column of each neighbouring sector
next to it and the row of the cap next to it (R contains the two cap corners on the septal side,
so R, and the sheet, has two interior valence-3 nodes and no boundary corner except at the base:
the RV apex corners). Each hex on the sheet's boundary ring stands on one epicardial quad of the
ring round sector A (the hex's ``xi1``/``xi2`` end face *is* that quad), so the RV cavity is
closed by faces, not pinched along a line.

The insertion (``insertion="junction"``, the default; needs ``k >= 4``) [E]: the sheet's next
chart loop inwards (its end columns' inner lines and its cap row's inner line) is glued by its
epicardial nodes onto the LV epicardium's *second* ring round sector A (columns ``-2`` and
``k + 2``, cap row 2). Every hex of the sheet's boundary ring is then glued on two LV quads (of the
first and the second ring, which share a line of the first ring), and the first ring's nodes lie
where the LV free wall, the septal region and the RV free wall meet: interior, in 6 hexes, 3 in the
short-axis section where an ordinary interior node has 4 — a Y junction, a line of extraordinary
nodes along each insertion, joined round the RV apex (node set ``rv_insertion``). They sit inside
the wall (``insertion_depth``). The second ring is the interventricular groove on the epicardium
(nodes in 7-8 hexes on the surface: extraordinary too). The sheet's endocardial nodes on that loop
are the RV cavity's horns: ``rv_wall`` from the groove, leaning towards the Y node
(``horn_angle`` above the surface) and tagged as creases; the septum's edge is a C0 ridge. The
RV endocardium's other nodes are a Coons patch of that loop and the base, on the LV epicardium,
lifted by ``rv_wall + rv_depth * sin(pi a / k)**0.6 * g(height)``; the RV epicardium is the
endocardium offset by ``rv_wall`` along its own normal in the section. The junction hexes count
as RV wall. Other extraordinary nodes: the grid-cap corners and the sheet's two RV apex corners,
where ensemble frames keep the surfaces G1.

``insertion="regular"`` is the earlier construction (any ``k >= 2``; the reproduction's coarse
meshes use it): the sheet's inner loop is free, so the insertion nodes have 6 hexes, 6 of the 8
octants of an interior node, which §2.2 finds topologically regular (ordinary nodes on ridges of
the exterior); the RV endocardium is R shrunk onto sector A lifted by
``rv_depth * sin(pi a)**0.6 * g(height)``, the RV epicardium by a further ``rv_wall``.

Sets: face sets ``lv_endocardium``, ``rv_endocardium`` (RV free wall inside plus the septum's
RV side), ``septum_rv`` (the septum's RV side alone), ``epicardium``, ``base``; node sets
``mitral_annulus`` (LV endocardial base rim),
``tricuspid_annulus`` (the RV cavity's base rim), ``base`` (every node in the base plane),
``lv_apex``, ``rv_insertion`` (junction: the Y nodes); element sets ``LV`` (free wall and
septum), ``RV`` (free wall), ``septum`` and the
AHA-like wall regions ``{basal,mid,apical}_{anterior,lateral,inferior,septal}`` plus ``apex``
(the cap) and ``rv_{basal,mid,apical}``; cavities ``lv`` and ``rv``.

The builder runs named stages: the options (:func:`_checked_options`), the LV shell's layout and
blocks (:mod:`.lv_shell`), the RV sheet's chart, cavity (regular or junction) and blocks
(:mod:`.rv_sheet`), and the sets with the AHA labels shared with the four-chamber template
(:func:`_biv_sets`, :mod:`.aha`); the cube-chart geometry is :mod:`.shell_geometry`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..documents.mesh_document import MeshDocument
from ..subdivision.control_mesh import ControlMesh
from .aha import aha_element_sets
from .lv_shell import CupChart, lv_blocks, lv_layout
from .rv_sheet import RvSheet, rv_blocks, rv_chart, rv_junction, rv_regular
from .shell_geometry import insertion_band_rad

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Human end-diastolic-ish defaults (mm): LV cavity ~ 110-120 mL, LV wall ~ 10 mm (lateral) and
# 8 mm (apex), RV free wall 4 mm (physiology.md; typical adult imaging values).
LV_ENDO = (27.0, 50.0)
LV_EPI = (37.0, 58.0)
BASE_Z = 18.0


def _checked_options(
    lv_endo: tuple[float, float],
    lv_epi: tuple[float, float],
    base_z: float,
    rv_half_angle: float,
    rv_depth: float | None,
    rv_wall: float,
    k: int,
    rows: int,
    cap_angle: float | None,
    insertion: str,
) -> tuple[float, float]:
    """Stage 1, the options: DocumentError for a bad one; (rv_depth, cap_angle) with their defaults."""
    if insertion not in ("junction", "regular"):
        raise DocumentError("template.insertion", f"must be 'junction' or 'regular', got {insertion!r}")
    if k < 2 or rows < 2:
        raise DocumentError("template.k", "need k >= 2 and rows >= 2")
    if insertion == "junction" and k < 4:
        raise DocumentError(
            "template.k",
            f"the junction insertion needs k >= 4 (its free wall spans k - 1 columns), got k = {k}; "
            "use insertion='regular' for coarser meshes",
        )
    if rv_depth is None:
        rv_depth = 30.0 if insertion == "regular" else 12.0
    if cap_angle is None:
        cap_angle = 34.0 if insertion == "regular" else 26.0
    if not (lv_epi[0] > lv_endo[0] > 0 and lv_epi[1] > lv_endo[1] > 0):
        raise DocumentError("template.lv_epi", "the epicardium must enclose the endocardium")
    if not (-lv_endo[1] < base_z < lv_endo[1]):
        raise DocumentError("template.base_z", f"base_z must lie in (-{lv_endo[1]}, {lv_endo[1]})")
    if not 20.0 <= rv_half_angle <= 100.0:
        raise DocumentError("template.rv_half_angle", "must lie in [20, 100] degrees")
    if rv_depth <= 0 or rv_wall <= 0:
        raise DocumentError("template.rv_depth", "rv_depth and rv_wall must be positive")
    return rv_depth, cap_angle


def _biv_sets(
    ch: CupChart,
    sheet: RvSheet,
    P: FloatArray,
    H: IntArray,
    lv_side_hex: dict[tuple[int, int], int],
    lv_cap_hex: dict[tuple[int, int], int],
    rv_tags: list[str],
    rv_rows: list[int],
    regular: bool,
    lv_epi: tuple[float, float],
    base_z: float,
    rv_half_angle: float,
) -> tuple[dict[str, IntArray], dict[str, IntArray], dict[str, IntArray]]:
    """Stage 7, the sets: (face sets, node sets, element sets with the AHA labels; see the module
    docstring). ``lv_apex`` and ``rv_insertion`` are added by the caller."""
    k, rows, nc, epi, side_id = ch.k, ch.rows, ch.nc, ch.n_layer, ch.side_id
    n_lv_hex = len(lv_side_hex) + len(lv_cap_hex)
    rv_hex = n_lv_hex + np.arange(H.shape[0] - n_lv_hex)
    septal = np.array([lv_side_hex[(i, j)] for j in range(rows) for i in range(k)], dtype=np.int64)
    ring_cols, cap_rows = ((nc - 1, k), (0,)) if regular else ((nc - 2, nc - 1, k, k + 1), (0, 1))
    covered = np.array(
        [lv_side_hex[(i, j)] for j in range(rows) for i in ring_cols]
        + [lv_cap_hex[(a, b)] for a in range(k) for b in cap_rows],
        dtype=np.int64,
    )
    lv_all = np.arange(n_lv_hex)

    def faces(els: IntArray, lf: int) -> IntArray:
        return np.stack([els, np.full(els.size, lf)], 1).astype(np.int64)

    lv_epi_exposed = np.setdiff1d(lv_all, np.concatenate([septal, covered]))
    # the junction's boundary-ring hexes (end columns B, D and the cap row) have their outer face
    # glued on the LV's second ring: not epicardium
    junction_hex = (
        np.zeros(0, dtype=np.int64)
        if regular
        else rv_hex[[t.split(":")[0] in ("B", "D", "cap") for t in rv_tags]]
    )
    top_lv = np.array([lv_side_hex[(i, rows - 1)] for i in range(nc)], dtype=np.int64)
    top_rv = rv_hex[np.array(rv_rows) == rows - 1]
    face_sets = {
        "lv_endocardium": faces(lv_all, 4),
        "rv_endocardium": np.vstack([faces(rv_hex, 4), faces(septal, 5)]),
        "septum_rv": faces(septal, 5),
        "epicardium": np.vstack([faces(lv_epi_exposed, 5), faces(np.setdiff1d(rv_hex, junction_hex), 5)]),
        "base": np.vstack([faces(top_lv, 3), faces(top_rv, 3)]),
    }
    mitral = np.array([side_id(i, rows) for i in range(nc)], dtype=np.int64)
    rv_top_c = [sheet.c_img[(a, rows)] for a in range(-1, k + 2)]
    tricuspid = np.unique(np.array(rv_top_c + [epi + side_id(a, rows) for a in range(k + 1)], dtype=np.int64))
    node_sets = {
        "mitral_annulus": mitral,
        "tricuspid_annulus": tricuspid,
        "base": np.flatnonzero(np.abs(P[:, 2] - base_z) < 1e-9),
    }
    element_sets: dict[str, IntArray] = {
        "LV": lv_all,
        "RV": rv_hex,
        "septum": septal,
        "apex": np.array(sorted(lv_cap_hex.values()), dtype=np.int64),
    }
    side_lv = np.array(sorted(lv_side_hex.values()), dtype=np.int64)
    element_sets |= aha_element_sets(P, H, side_lv, rv_hex, lv_epi[1], base_z, rv_half_angle)
    return face_sets, node_sets, element_sets


def biventricular_control(
    lv_endo: tuple[float, float] = LV_ENDO,
    lv_epi: tuple[float, float] = LV_EPI,
    base_z: float = BASE_Z,
    rv_half_angle: float = 65.0,
    rv_depth: float | None = None,
    rv_wall: float = 4.0,
    k: int = 4,
    rows: int = 6,
    cap_angle: float | None = None,
    insertion: str = "junction",
    insertion_depth: float = 0.7,
    horn_angle: float = 8.0,
    insertion_band: float | None = None,
) -> ControlMesh:
    """Build the biventricular control mesh (see the module docstring).

    Parameters
    ----------
    lv_endo, lv_epi : (float, float)
        Short and long semi-axes (mm) of the LV endocardial and epicardial ellipsoids.
    base_z : float
        Height (mm) of the base plane (the apex is at z = -r_l).
    rv_half_angle : float
        Half the azimuth (degrees) of the septum covered by the RV (insertion lines at +-).
    rv_depth : float, optional
        Largest gap (mm) between the septum and the RV free-wall endocardium (default 12 with
        the junction, 30 with the regular insertion: RV cavity ~129 mL either way).
    rv_wall : float
        RV free-wall thickness (mm).
    k : int
        Elements across each of the four sectors (``4 k`` around the LV) and across the cap.
    rows : int
        Element rows from the cap to the base.
    cap_angle : float, optional
        Polar angle (degrees, from the apex) of the middle of the cap's edges (default 26 with
        the junction, 34 with the regular insertion).
    insertion : {"junction", "regular"}
        ``junction`` (needs ``k >= 4``): the RV insertion lines are lines of extraordinary nodes
        (a Y junction, see the module docstring); ``regular``: the earlier construction whose
        insertion nodes are ordinary (6 of the 8 octants; any ``k >= 2``).
    insertion_depth : float
        Junction only: how far the Y's interior node sits inside the LV epicardial surface, as a
        fraction of the smaller of the wall's thickness and the column's width there.
    horn_angle : float
        Junction only: angle (degrees) above the LV surface at which the RV cavity's horn leans
        from the groove towards the Y node.
    insertion_band : float, optional
        Azimuth (degrees) of the LV column on either side of the septal sector, on which the RV's
        insertion wedges stand (regular insertion: the sheet's end columns). Default (None): one
        uniform column of its sector, ``(360 - 2 rv_half_angle) / (3 k)``, so the wedges, and the
        RV wall volume, shrink as ``k`` grows (about 40 mL at k 2, 36 at 3, 33 at 4 on the reproduction's
        unloaded geometry); a fixed band keeps them the same at every ``k``, so that a finer ``k``
        refines one geometry.
    """
    rv_depth, cap_angle = _checked_options(
        lv_endo, lv_epi, base_z, rv_half_angle, rv_depth, rv_wall, k, rows, cap_angle, insertion
    )
    half = np.radians(rv_half_angle)
    ins_band = insertion_band_rad(insertion_band, rv_half_angle)
    cap_scale = np.radians(cap_angle) / (np.pi / 4)
    ch = CupChart(k, rows)
    layers, psi_base = lv_layout(ch, lv_endo, lv_epi, base_z, half, ins_band, cap_scale)
    hexes, lv_side_hex, lv_cap_hex = lv_blocks(ch)
    regular = insertion == "regular"
    sheet = rv_chart(ch, junction=not regular)
    nodes = [*layers[0], *layers[1]]
    if regular:
        crease = rv_regular(
            ch, sheet, nodes, lv_epi, base_z, half, ins_band, cap_scale, psi_base[1], rv_depth, rv_wall
        )
    else:
        crease, insertion_nodes = rv_junction(
            ch, sheet, nodes, lv_epi, base_z, half, ins_band, psi_base[1], rv_depth, rv_wall,
            horn_angle, insertion_depth,
        )  # fmt: skip
    rv_tags, rv_rows = rv_blocks(ch, sheet, hexes)
    H = np.array(hexes, dtype=np.int64)
    P = np.array(nodes, dtype=float)
    face_sets, node_sets, element_sets = _biv_sets(
        ch, sheet, P, H, lv_side_hex, lv_cap_hex, rv_tags, rv_rows, regular, lv_epi, base_z, rv_half_angle
    )
    node_sets["lv_apex"] = np.array([ch.cap_id(k // 2, k // 2)] if k % 2 == 0 else [], dtype=np.int64)
    if not regular:
        node_sets["rv_insertion"] = insertion_nodes
    meta: dict[str, Any] = {
        "generator": "hermite-heart template biventricular --control",
        "template": {
            "name": "biventricular",
            "lv_endo": list(lv_endo),
            "lv_epi": list(lv_epi),
            "base_z": base_z,
            "rv_half_angle": rv_half_angle,
            "rv_depth": rv_depth,
            "rv_wall": rv_wall,
            "k": k,
            "rows": rows,
            "cap_angle": cap_angle,
            "insertion": insertion,
            "insertion_depth": insertion_depth,
            "horn_angle": horn_angle,
            # only when set, so that the meshes of the default (uniform) columns keep their digests
            **({} if insertion_band is None else {"insertion_band": insertion_band}),
        },
    }
    return ControlMesh(
        nodes=P,
        hexes=H,
        node_sets=node_sets,
        face_sets=face_sets,
        element_sets=element_sets,
        cavities={"lv": "lv_endocardium", "rv": "rv_endocardium"},
        crease_edges=crease,
        metadata=meta,
    ).validated()


def biventricular(
    lv_endo: tuple[float, float] = LV_ENDO,
    lv_epi: tuple[float, float] = LV_EPI,
    base_z: float = BASE_Z,
    rv_half_angle: float = 65.0,
    rv_depth: float | None = None,
    rv_wall: float = 4.0,
    k: int = 4,
    rows: int = 6,
    cap_angle: float | None = None,
    insertion: str = "junction",
    insertion_depth: float = 0.7,
    horn_angle: float = 8.0,
    insertion_band: float | None = None,
) -> MeshDocument:
    """The tricubic-Hermite biventricular mesh: :func:`biventricular_control` derived (§4.6).

    Same parameters as :func:`biventricular_control`; raises
    :class:`~shared.documents.errors.DocumentError` if the derived mesh has an inverted element.
    """
    from ..subdivision.derive import derive

    control = biventricular_control(
        lv_endo,
        lv_epi,
        base_z,
        rv_half_angle,
        rv_depth,
        rv_wall,
        k,
        rows,
        cap_angle,
        insertion,
        insertion_depth,
        horn_angle,
        insertion_band,
    )
    doc, report = derive(control)
    if not report.ok:
        raise DocumentError("template", f"biventricular: derived elements {report.inverted} are inverted")
    return doc
