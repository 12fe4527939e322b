"""The four-chamber layout for anatomical fits: valve rings side by side in the AV plane.

The idealised four-chamber control mesh (:mod:`.four_chamber`) has its aortic and pulmonary
orifices as one hex taken out of a side wall two rows below the AV plane, and every LV column
carries the LA above it. A heart has the aortic ring beside the mitral ring, both in the top of
the LV, with the aorto-mitral curtain between them, and the pulmonary ring beside the tricuspid
ring in the top of the RV. This layout builds that from the same capsule and sheet [E]:

* **Aortic ring.** ``aortic_columns`` consecutive LV columns (starting one column past the RV
  sheet's ``+`` insertion column, where the LV's outside is the heart's outside) get their own
  top nodes (the interior nodes of the arc, both wall layers, duplicated). Their top faces
  become free, and so do the bottom faces of the LA's first row above them: those LA hexes are
  the **curtain**, the LA's anterior wall coming down to the AV plane between the two rings. The
  aortic orifice's rim is the LV wall's top along the arc plus the curtain's bottom, a loop of
  ``2 aortic_columns`` edges; the mitral ring is the rest of the LV top plus the curtain, the
  same 16-edge (``4 k``) loop the LA stands on. The curtain's nodes are pulled in from the LV rim
  towards the LV axis by ``curtain_pull`` (fraction of the endocardial radius), so that the
  orifice opens; they stay in the AV plane.
* **Pulmonary ring.** The same on the RV + RA sheet: ``pulmonary_columns`` sheet columns
  (ending one column before its ``+`` insertion wedge) get their own top nodes; the RA's first
  row above them is the wall between the tricuspid and pulmonary rings, pulled down towards the
  septum by ``crista_pull`` (fraction of the RV's depth there). The pulmonary orifice is a loop
  of ``2 pulmonary_columns`` edges.
* Everything else, the PV, SVC and IVC holes, the cavities, the fibre rule
  (``metadata.template.name`` "four-chamber"), and the face, node and element sets, is the
  idealised template's (:func:`~shared.templates.four_chamber.four_chamber_control`). The face
  sets ``aortic_orifice`` / ``pulmonary_orifice`` are the new rims (the free faces: element,
  local face), and their node sets the endocardial-side nodes of those rims. ``mitral_annulus``
  and ``tricuspid_annulus`` (faces) lose the arc's faces, which are no longer interior.
* ``turn`` (degrees) rotates the whole mesh about the LV axis (z), so that the septum and the
  rings can face the target's.
* ``caval_hexes`` 2: the SVC and the IVC each two RA hexes side by side (a 6-edge rim), their rim
  nodes put on an ellipse (:func:`caval_pairs`); 1 (default): one hex each, as before.
* ``ra="dome"`` builds the RA as its own dome standing on the tricuspid part of the RV's top
  instead (:mod:`.anatomical_four_chamber_dome`; ``ra_columns`` of sector A's columns under it);
  ``ra="sheet"`` (default) is the layout above, node for node as before.
* ``aortic="slot"`` (with ``ra="dome"``, ``ra_columns`` 5 .. k) puts the aortic ring between
  the tricuspid and the pulmonary ring instead, over an RV roof
  (:mod:`.anatomical_four_chamber_slot`; ``ivc_column``: the IVC's RA column);
  ``aortic="crista"`` (``ra_columns`` 3 .. k - 1) is its variant with the roof under the RA's
  crista, so the RA keeps the dome's columns;
  ``aortic="arc"`` (default) is the arc past the sheet's insertion above.

Each cavity still has one rim per opening, so the cavity lids of :mod:`shared.numerics.cavity`
close them as before: the LV by its top loop (mitral and aortic valve planes together, in the AV
plane), the LA by the mitral loop and the PV holes, the RV by its top loop, the RA by the
tricuspid loop and the caval holes.

Extraordinary nodes: each end of an arc is a boundary edge of the hex mesh with four hexes (the
LV's two columns, the LA's column and the curtain's). :func:`shared.subdivision.derive.derive`
classifies and handles it like the template's other extraordinary nodes; the derived mesh is G1
across every ordinary edge to round-off (tests/anatomy/test_four_chamber_layout.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..documents.mesh_document import MeshDocument
from ..subdivision.control_mesh import ControlMesh
from .anatomical_four_chamber_rings import aortic_sets, aortic_split, face_rows, hole_sets, split_nodes
from .capsule import CapsuleChart, capsule_blocks, capsule_layout
from .four_chamber import _checked_shape, _four_chamber_sets, _orifices
from .heart_sheet import sheet_blocks, sheet_cavity, sheet_chart
from .shell_geometry import insertion_band_rad

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
# the holes kept from the idealised layout (the aortic and pulmonary ones are rebuilt here)
VEIN_HOLES = ("pv_1", "pv_2", "pv_3", "pv_4", "svc", "ivc")


def caval_pairs(ch: CapsuleChart) -> dict[str, list[tuple[str, int, int]]]:
    """The two-hex caval openings (``caval_hexes=2``): two RA sheet hexes side by side each, the
    SVC in the RA's top row (sheet columns 1 and 2, beside the idealised SVC hex), the IVC in its
    second row over sheet columns 1 and 2 (above the crista; columns 0 and 1 give a derived
    minimum scaled Jacobian of 0.14 against 0.25). They are a row apart, so that each rim is its
    own loop."""
    J, rv = ch.J, ch.rows_v
    return {
        "svc": [("sheet", 1, J - 1), ("sheet", 2, J - 1)],
        "ivc": [("sheet", 1, rv + 1), ("sheet", 2, rv + 1)],
    }


def _tag_ids(tags: list[tuple[str, int, int]], group: list[tuple[str, int, int]]) -> list[int]:
    index = {t: e for e, t in enumerate(tags)}
    return [index[t] for t in group]


def _drop_caval_pairs(
    H_all: IntArray,
    tags: list[tuple[str, int, int]],
    removed: dict[str, int],
    pairs: dict[str, list[tuple[str, int, int]]],
) -> tuple[IntArray, list[tuple[str, int, int]], dict[str, int]]:
    """The kept hexes and tags with every hex of ``pairs`` taken out too, and ``removed`` less the
    pairs' names (their sets are made by :func:`_hole_sets`)."""
    gone = {e for n, e in removed.items() if n not in pairs}
    gone |= {e for group in pairs.values() for e in _tag_ids(tags, group)}
    keep = np.array([e for e in range(len(tags)) if e not in gone], dtype=np.int64)
    return H_all[keep], [tags[e] for e in keep], {n: e for n, e in removed.items() if n not in pairs}


# the rounding of a two-hex opening's rim (fractions of its half length and half height): the
# corners go in to 0.93 of the half length, the middle nodes out to 1.3 of the half height, so the
# 2:1 slot becomes a hexagon on an ellipse; further out (1.5) squashes the rows beside it
ROUND_LONG, ROUND_SHORT = 0.93, 1.3


def _round_caval_rims(
    nodes: list[FloatArray],
    hexes: list[list[int]],
    tags: list[tuple[str, int, int]],
    pairs: dict[str, list[tuple[str, int, int]]],
) -> None:
    """Put each two-hex opening's six endocardial rim nodes on an ellipse about their centre (its
    axes along the slot and across it) and move the epicardial ones (the hexes' local nodes 4..7)
    by the same displacement."""
    for group in pairs.values():
        h1, h2 = (hexes[e] for e in _tag_ids(tags, group))
        c_ids = [h1[0], h1[1], h2[1], h1[2], h1[3], h2[3]]  # bottom row A0 A1 A2, top row B0 B1 B2
        d_ids = [h1[4], h1[5], h2[5], h1[6], h1[7], h2[7]]
        Q = np.array([nodes[n] for n in c_ids])
        C = Q.mean(axis=0)
        u = (Q[2] + Q[5] - Q[0] - Q[3]) / 2  # along the slot (its length)
        v = Q[4] - Q[1]  # across it (its height)
        L, S = np.linalg.norm(u) / 2, np.linalg.norm(v) / 2
        u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
        for n_c, n_d, theta in zip(c_ids, d_ids, (210, 270, 330, 150, 90, 30), strict=True):
            t = np.radians(theta)
            a = (L * ROUND_LONG / np.cos(np.radians(30))) * np.cos(t)
            b = (S * ROUND_SHORT) * np.sin(t)
            new = C + a * u + b * v
            delta = new - np.asarray(nodes[n_c])
            nodes[n_c] = new
            nodes[n_d] = np.asarray(nodes[n_d]) + delta


def _sheet_parts(
    ch: CapsuleChart,
    shape: Any,
    lv_endo: tuple[float, float],
    lv_epi: tuple[float, float],
    half: float,
    ins_band: float | None,
    cap_scale: float,
    walls: tuple[float, float, float, float],
    aortic_columns: int,
    curtain_pull: float,
    pulmonary_columns: int,
    crista_pull: float,
    caval_hexes: int,
    rv_half_angle: float,
) -> tuple[FloatArray, IntArray, dict[str, IntArray], dict[str, IntArray], dict[str, IntArray]]:
    """The RA-as-sheet layout (module docstring): (nodes, hexes, face, node and element sets)."""
    k, rows_v, base_z, epi = ch.k, ch.rows_v, shape.base_z, ch.n_layer
    layers, _, _ = capsule_layout(ch, shape, lv_endo, lv_epi, half, ins_band, cap_scale)
    hexes, tags = capsule_blocks(ch)
    sheet = sheet_chart(ch)
    nodes = [*layers[0], *layers[1]]
    sheet_cavity(ch, shape, sheet, nodes, lv_epi, half, ins_band, cap_scale, *walls)
    sheet_blocks(ch, sheet, hexes, tags)
    index = {t: e for e, t in enumerate(tags)}
    split = aortic_split(ch, shape, hexes, tags, nodes, aortic_columns, curtain_pull)
    # pulmonary ring: sheet columns ending one before the + wedge (sheet column k)
    p_cols = list(range(k - pulmonary_columns, k))
    p_inner_c = [sheet.c_img[(a, rows_v)] for a in p_cols[1:]]
    p_inner_d = [sheet.d_img[(a, rows_v)] for a in p_cols[1:]]
    p_new = split_nodes(
        hexes, nodes, [index[("sheet", a, rows_v - 1)] for a in p_cols], p_inner_c + p_inner_d
    )
    for a, c, d in zip(p_cols[1:], p_inner_c, p_inner_d, strict=True):
        base = np.asarray(nodes[epi + ch.side_id(a, rows_v)])  # the septum's top under it
        pc, pd = np.asarray(nodes[c]), np.asarray(nodes[d])
        nodes[c] = base + (pc - base) * (1.0 - crista_pull)
        nodes[d] = nodes[c] + (pd - pc)
    pairs = caval_pairs(ch) if caval_hexes == 2 else {}
    H_all, H, T, removed = _orifices(ch, hexes, tags, VEIN_HOLES)
    if pairs:
        H, T, removed = _drop_caval_pairs(H_all, tags, removed, pairs)
        _round_caval_rims(nodes, hexes, tags, pairs)
    P = np.array(nodes, dtype=float)
    face_sets, node_sets, element_sets = _four_chamber_sets(
        ch, sheet, P, H_all, H, T, removed, lv_epi, base_z, rv_half_angle
    )
    for name, group in pairs.items():
        face_sets[name], node_sets[name] = hole_sets(H, [hexes[i] for i in _tag_ids(tags, group)])
    # the new rims; the AV rings' face sets keep only their interior faces
    row = {t: e for e, t in enumerate(T)}
    rv_top = np.array([row[("sheet", a, rows_v - 1)] for a in p_cols], dtype=np.int64)
    crista = np.array([row[("sheet", a, rows_v)] for a in p_cols], dtype=np.int64)
    face_sets["pulmonary_orifice"] = np.vstack([face_rows(rv_top, 3), face_rows(crista, 2)])
    f = face_sets["tricuspid_annulus"]
    face_sets["tricuspid_annulus"] = f[~np.isin(f[:, 0], rv_top)]
    aortic_sets(ch, T, face_sets, node_sets, split)
    p_ring = [sheet.c_img[(p_cols[0], rows_v)]] + [p_new[n] for n in p_inner_c] + [sheet.c_img[(k, rows_v)]]
    node_sets["pulmonary_orifice"] = np.array(sorted(p_ring + p_inner_c), dtype=np.int64)
    return P, H, face_sets, node_sets, element_sets


def anatomical_four_chamber_control(
    lv_endo: tuple[float, float] = (22.0, 80.0),
    lv_epi: tuple[float, float] = (32.0, 90.0),
    base_z: float = 0.0,
    la_axes: tuple[float, float] = (24.0, 24.0),
    la_wall: float = 2.5,
    la_wall_insertion: float | None = 5.5,
    rv_half_angle: float = 45.0,
    rv_depth: float = 30.0,
    rv_wall: float = 4.0,
    ra_depth: float = 14.0,
    ra_wall: float = 2.0,
    k: int = 4,
    rows_v: int = 5,
    rows_a: int = 4,
    cap_angle: float = 34.0,
    aortic_columns: int = 3,
    pulmonary_columns: int = 2,
    curtain_pull: float = 0.25,
    crista_pull: float = 0.3,
    turn: float = 0.0,
    caval_hexes: int = 1,
    ra: str = "sheet",
    ra_columns: int = 3,
    aortic: str = "arc",
    ivc_column: int | None = None,
) -> ControlMesh:
    """Build the layout (module docstring; lengths mm, angles degrees; other options as in
    :func:`~shared.templates.four_chamber.four_chamber_control`).

    Raises
    ------
    DocumentError
        For an option out of range (naming it).
    """
    shape = _checked_shape(
        lv_endo, lv_epi, base_z, la_axes, la_wall, la_wall_insertion, rv_half_angle, k, rows_v, rows_a
    )
    if not 2 <= aortic_columns <= 3 * k - 3:
        raise DocumentError("template.aortic_columns", f"must lie in 2..{3 * k - 3}, got {aortic_columns}")
    if not 2 <= pulmonary_columns <= k - 2:  # clear of the IVC hole over sheet column 1
        raise DocumentError(
            "template.pulmonary_columns",
            f"must lie in 2..{k - 2} (the IVC hole stands over sheet column 1), got {pulmonary_columns}",
        )
    if caval_hexes not in (1, 2):
        raise DocumentError("template.caval_hexes", f"must be 1 or 2, got {caval_hexes}")
    for name, v in (("curtain_pull", curtain_pull), ("crista_pull", crista_pull)):
        if not 0.0 <= v < 1.0:
            raise DocumentError(f"template.{name}", f"must lie in [0, 1), got {v}")
    half = np.radians(rv_half_angle)
    ins_band = insertion_band_rad(None, rv_half_angle)
    cap_scale = np.radians(cap_angle) / (np.pi / 4)
    if ra not in ("sheet", "dome"):
        raise DocumentError("template.ra", f"must be 'sheet' or 'dome', got {ra!r}")
    ch = CapsuleChart(k, rows_v, rows_a)
    if aortic not in ("arc", "slot", "crista") or (aortic != "arc" and ra != "dome"):
        raise DocumentError(
            "template.aortic", f"must be 'arc', or 'slot' or 'crista' with ra 'dome', got {aortic!r}"
        )
    if ivc_column is not None and aortic == "arc":
        raise DocumentError(
            "template.ivc_column", "only the slot layouts (aortic 'slot', 'crista') place the IVC"
        )
    if aortic != "arc":
        from .anatomical_four_chamber_slot import slot_control_parts

        P, H, face_sets, node_sets, element_sets = slot_control_parts(
            ch, shape, ra_columns, lv_endo, lv_epi, half, ins_band, cap_scale,
            (rv_depth, rv_wall, ra_depth, ra_wall), curtain_pull, caval_hexes, rv_half_angle,
            ra_columns - 1 if ivc_column is None else ivc_column, aortic == "crista",
        )  # fmt: skip
    elif ra == "dome":
        from .anatomical_four_chamber_dome import dome_control_parts

        P, H, face_sets, node_sets, element_sets = dome_control_parts(
            ch, shape, ra_columns, lv_endo, lv_epi, half, ins_band, cap_scale,
            (rv_depth, rv_wall, ra_depth, ra_wall), aortic_columns, curtain_pull, caval_hexes, rv_half_angle,
        )  # fmt: skip
    else:
        P, H, face_sets, node_sets, element_sets = _sheet_parts(
            ch, shape, lv_endo, lv_epi, half, ins_band, cap_scale,
            (rv_depth, rv_wall, ra_depth, ra_wall), aortic_columns, curtain_pull, pulmonary_columns,
            crista_pull, caval_hexes, rv_half_angle,
        )  # fmt: skip
    if turn:
        c, s = np.cos(np.radians(turn)), np.sin(np.radians(turn))
        P = P @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    meta: dict[str, Any] = {
        "generator": "shared.templates.anatomical_four_chamber",
        "template": {
            "name": "four-chamber",
            "layout": "valve rings in the AV plane",
            "lv_endo": list(lv_endo),
            "lv_epi": list(lv_epi),
            "base_z": base_z,
            "la_axes": list(la_axes),
            "la_wall": la_wall,
            "rv_half_angle": rv_half_angle,
            "rv_depth": rv_depth,
            "rv_wall": rv_wall,
            "ra_depth": ra_depth,
            "ra_wall": ra_wall,
            "k": k,
            "rows_v": rows_v,
            "rows_a": rows_a,
            "cap_angle": cap_angle,
            "aortic_columns": aortic_columns,
            "pulmonary_columns": pulmonary_columns,
            "curtain_pull": curtain_pull,
            "crista_pull": crista_pull,
            "turn": turn,
            **({"caval_hexes": caval_hexes} if caval_hexes != 1 else {}),
            **({"ra": ra, "ra_columns": ra_columns} if ra != "sheet" else {}),
            **({"aortic": aortic} if aortic != "arc" else {}),
            **({"ivc_column": ivc_column} if ivc_column is not None else {}),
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


def anatomical_four_chamber(**options: Any) -> MeshDocument:
    """:func:`anatomical_four_chamber_control` derived; DocumentError if an element inverts."""
    from ..subdivision.derive import derive

    doc, report = derive(anatomical_four_chamber_control(**options))
    if not report.ok:
        raise DocumentError(
            "template", f"four-chamber layout: derived elements {report.inverted} are inverted"
        )
    return doc
