"""The dome layout with the aortic root between the RV's inlet and outlet (``aortic="slot"``).

In :mod:`.anatomical_four_chamber_dome` the aortic ring stands past the RV sheet's ``+``
insertion, where the LV's outside is the heart's outside; the target has it between the
tricuspid and the pulmonary ring, beside the septum's top (docs/anatomy.md, "Where the dome fit
misses"). In a one-hex wall an opening in the LV's top under the RV sheet would open the LV into
the RV. Here the RV is closed over the root first [E]:

* **The RV roof.** Over the two RV sheet columns ``m - 3`` and ``m - 2`` (``m = ra_columns``),
  between the tricuspid part (sheet columns ``-1 .. m - 4``, its ``-`` wedge included) and the
  pulmonary part (``m - 1 .. k``, its ``+`` wedge included), the sheet's top endocardial nodes
  (node columns ``m - 3 .. m - 1``) are merged onto the septum's top (the LV's epicardial nodes
  in the AV plane). The RV cavity is closed there, as the insertion wedges close it at the
  sheet's sides: its top rim splits into the tricuspid loop and the pulmonary loop.
* **The aortic slot.** Built as :func:`~.anatomical_four_chamber_rings.aortic_split` builds the
  arc: the floor (the LV's top faces over LV columns ``m - 3, m - 2`` and the roof hexes' top
  faces) gets its own copies of the middle node column's three nodes (LV endocardium, septum's
  top, RV epicardium). The ceiling (the aorto-mitral curtain, i.e. the LA's first row over those
  columns, and the crista, the RA's first row standing on the roof) keeps the old ones. The
  curtain's endocardial node is pulled towards the LV axis by ``curtain_pull`` (of its radius),
  the ceiling's other two by :data:`CEILING_SHIFT` of the shift that would put the septum's top
  node one LA insertion wall (``la_wall_insertion``) outside the curtain's; all stay in the AV
  plane. The
  aortic rim (its endocardial loop: the floor's LV edge and the curtain's) is a loop of 4 edges;
  the band of free faces round it runs out to the RV's epicardium.
* **The pulmonary orifice** is the dome's: the RV's free top faces of sheet columns ``m - 1 ..
  k`` and the crista's two bottom faces (the RA's hex over sheet column ``m - 1`` and its ``+``
  wedge, through the crista's foot node). It starts at the septum (the roof's last node).
* The RA is the dome's with ``ra_columns`` 5 .. k: it stands on the tricuspid part and on the
  roof (its septal side the LA's wall over sector A's first ``m`` columns, its ``+`` wedge on LA
  column ``m``). Its bottom rim splits as the RV's does: the tricuspid loop and, past the
  slot, the loop between the crista and the septum (3 edges); so the RA cavity has one more lid.
* The IVC stands in the RA's second row over sheet column ``ivc_column`` (the dome's is ``m - 1``,
  beside the crista, where this layout's pulmonary ring is).

The roof and the crista are flat wedges as merged; the shaping constants below make the layout
and the fit's start valid. The fit on this layout is worse than the stored dome's: the RA, which
must stand on the roof, covers the target's aortic root (docs/anatomy.md, "The aortic slot").

**The crista variant** (``aortic="crista"``, ``ra_columns`` 3 .. k - 1, the dome's): the RA
stands on the tricuspid part only and the roof lies under the crista (:func:`crista_columns`:
RV sheet columns ``m - 1`` and ``m``, under the RA's hex ``m - 1`` and its ``+`` wedge on LA
column ``m``). The crista's two free bottom faces, through its own foot node in the AV plane, are
the slot's ceiling over the roof (with the curtain), so the ceiling is not RA cavity and the RA
keeps its 3 columns. The RA's bottom rim is the tricuspid loop plus a 3-edge loop (the septum's
node under the crista's hex, the foot, the septum's next node) sharing one node with it. The
pulmonary orifice is the RV's free top past the roof only. Its shaping (:data:`CRISTA_FOOT`,
:data:`CRISTA_LIFT`, :data:`CRISTA_RA_PULL`) came from the same kind of search.

Everything else (the LV, the LA and its roof with the PV holes, the SVC, the fibre rule
"four-chamber", every set) is the dome's; ``mitral_annulus`` loses the floor's LV faces (as with
the arc), ``tricuspid_annulus`` keeps the tricuspid part only.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from .anatomical_four_chamber_dome import DomeBuild, compact, dome_holes, dome_mesh, dome_sets
from .anatomical_four_chamber_rings import face_rows, hole_sets, split_nodes
from .capsule import CapsuleChart
from .heart_sheet import HeartSheet

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Tag = tuple[str, int, int]
Pull = tuple[int, int, float]  # (node id, the node whose radius it moves towards, share of the way)
SLOT_COLUMNS = 2  # RV sheet columns under the root (and LV columns of the aortic rim)
MIN_TRICUSPID = 3  # RV sheet columns of the tricuspid part, its - wedge included
# The shaping below was chosen by a coordinate search for the largest derived minimum scaled
# Jacobian of the layout as built and of the fit's start (docs/anatomy.md, "The aortic slot"):
# merged onto the septum as they are, the roof and the crista are flat wedges (their endocardial
# side runs from the septum to the RV's full depth within one row; min scaled Jacobian -0.90).
# Share of the way (radially) to the septum's radius that the RV's top-row endocardial nodes
# under the roof are moved (node columns m - 3, m - 2, m - 1): the RV shallower under the roof
ROOF_PULL = (0.8, 0.8, 0.4)
# the same for the tricuspid rim's last free node column (m - 4) and the pulmonary's first (m),
# in the RV's top row and the AV plane: the wedges beside the roof less flat
RIM_PULL = (0.4, 0.2)
# the RA's first two rows over the roof (node columns m - 3 .. m - 1) moved this share of the
# way towards the LA's epicardium (the crista thick, the RA cavity shallow next to the root),
# and RA_EDGE times that over the node columns beside them (m - 4 and m)
RA_PULL = (0.9, 0.3)
RA_EDGE = 0.4
# node column m (the pulmonary's first free one) turned in azimuth this share of the way to the
# middle of LV node columns m - 1 and m, in the RV's rows rv - 2, rv - 1 and the AV plane: the
# sheet's chart puts it 6 degrees from the septum's node m - 1 (scaled Jacobian 0.03 there)
OUTLET_TURN = (0.5, 1.0, 1.0)
# the roof's and the crista's node columns turned this share of the way to the LV node columns'
# azimuths in the AV plane (the RV's epicardial nodes) and in the RA's first row
ALIGN = (0.5, 0.3)
# the crista's foot (the dome's, on the RV's top node beside it when ra_columns = k): put this
# share of the way from the septum (the middle of LV nodes m - 1, m) to that place
FOOT = 0.6
# the ceiling's septum-top and RV-epicardial nodes move this share of the aortic-split shift
# (the curtain's node to one LA insertion wall outside the pulled-in endocardial one)
CEILING_SHIFT = 0.3
# The crista variant (aortic="crista"), chosen by the same search for the layout as built (its
# start then at 0.217): without them the crista's hex over the roof folds (-0.30; its foot, the
# dome's, stands out past the roof's middle, so the hex is not convex in the AV plane).
# The crista's foot, endocardial then epicardial node: (azimuth share of the way from the septum's
# node m - 1 to m, resp. m to m + 1; radius share of the way from the septum's to the RV
# epicardium's): the endocardial one just outside the septum's node m, the epicardial one out
# over the roof, so the crista's hexes cover the roof as a fan
CRISTA_FOOT = ((1.0, 0.1), (0.3, 0.7))
# share of each foot node's move (in the plane) given to the RA node above it (row rows_v + 1);
# without it 0.149
CRISTA_LIFT = 0.5
# as RA_PULL, over node columns m - 2 .. m (RA_EDGE of it at m - 2 and m): the RA's first two rows
# beside the roof near the LA's epicardium, as its node m - 1 in the AV plane is the septum's
# (without it -0.28)
CRISTA_RA_PULL = (0.9, 0.7)


def slot_columns(m: int) -> list[int]:
    """The RV sheet columns (= LV columns) under the aortic root, for ``ra_columns`` ``m``."""
    return list(range(m - 1 - SLOT_COLUMNS, m - 1))


def slot_holes(ch: CapsuleChart, m: int, caval_hexes: int, ivc_column: int) -> dict[str, list[Tag]]:
    """The dome's vein holes (:func:`~.anatomical_four_chamber_dome.dome_holes`), the IVC moved
    to the RA's second row over sheet column ``ivc_column`` (with ``caval_hexes`` 2, that column
    and the next)."""
    if not -1 <= ivc_column <= m + 1 - caval_hexes:  # the RA's columns: -1 .. m (its wedges)
        raise DocumentError("template.ivc_column", f"must lie in -1..{m + 1 - caval_hexes}, got {ivc_column}")
    holes = dome_holes(ch, m, caval_hexes)
    row = ch.rows_v + 1
    holes["ivc"] = [("sheet", ivc_column + i, row) for i in range(caval_hexes)]
    return holes


def _pull(build: DomeBuild, pulls: list[Pull]) -> None:
    """Move each node ``n`` of ``pulls`` (n, ref, w) radially (about the LV axis) the share ``w`` of
    the way to the radius of node ``ref``, its z kept."""
    for n, ref, w in pulls:
        p = np.asarray(build.nodes[n])
        f = 1.0 + w * (np.hypot(*np.asarray(build.nodes[ref])[:2]) / np.hypot(p[0], p[1]) - 1.0)
        build.nodes[n] = np.array([p[0] * f, p[1] * f, p[2]])


def _azimuth(build: DomeBuild, n: int) -> float:
    return float(np.arctan2(build.nodes[n][1], build.nodes[n][0]))


def _turn_to(build: DomeBuild, n: int, phi: float, w: float) -> None:
    """Turn node ``n`` about the LV axis the share ``w`` of the way to azimuth ``phi`` (rad)."""
    p = np.asarray(build.nodes[n])
    r, ph = np.hypot(p[0], p[1]), np.arctan2(p[1], p[0])
    ph = ph + w * (phi - ph)
    build.nodes[n] = np.array([r * np.cos(ph), r * np.sin(ph), p[2]])


def _rv_roof(build: DomeBuild, sheet: HeartSheet, cols: list[int], ra_pulls: list[Pull]) -> dict[int, int]:
    """The RV roof over sheet columns ``cols`` (its pulls, then ``ra_pulls``, then the merge onto
    the septum's top, then the outlet's turn); merged old -> septum node."""
    ch = build.ch
    rv, epi = ch.rows_v, ch.n_layer
    merged = {sheet.c_img[(a, rv)]: epi + ch.side_id(a, rv) for a in range(cols[0], cols[-1] + 2)}
    pulls: list[Pull] = [
        (sheet.c_img[(a, rv - 1)], epi + ch.side_id(a, rv - 1), w)
        for a, w in zip(range(cols[0], cols[-1] + 2), ROOF_PULL, strict=True)
    ]
    for a, w in zip((cols[0] - 1, cols[-1] + 2), RIM_PULL, strict=True):
        pulls += [(sheet.c_img[(a, j)], epi + ch.side_id(a, j), w) for j in (rv - 1, rv)]
    _pull(build, pulls + ra_pulls)
    build.hexes = [[merged.get(n, n) for n in h] for h in build.hexes]
    for key, n in list(build.c.items()):
        build.c[key] = merged.get(n, n)
    outlet = cols[-1] + 2  # the pulmonary part's first free node column
    mid = 0.5 * sum(_azimuth(build, epi + ch.side_id(a, rv)) for a in (outlet - 1, outlet))
    for j, w in zip((rv - 2, rv - 1, rv), OUTLET_TURN, strict=True):
        for n in (sheet.c_img[(outlet, j)], sheet.d_img[(outlet, j)]):
            _turn_to(build, n, mid, w)
    return merged


def _open_slot(
    build: DomeBuild, sheet: HeartSheet, shape: Any, cols: list[int], curtain_pull: float
) -> tuple[dict[int, int], list[int]]:
    """The slot over LV (and roof) columns ``cols``: the floor split off the ceiling and the
    ceiling opened in the AV plane (module docstring); (old -> floor copy, the split nodes' old
    ids: LV endocardium, septum top, RV epicardium)."""
    ch = build.ch
    rv, epi = ch.rows_v, ch.n_layer
    index = {t: e for e, t in enumerate(build.tags)}
    floor = [index[("side", a, rv - 1)] for a in cols] + [index[("sheet", a, rv - 1)] for a in cols]
    mids = range(cols[0] + 1, cols[-1] + 1)
    old = [n for a in mids for n in (ch.side_id(a, rv), epi + ch.side_id(a, rv), sheet.d_img[(a, rv)])]
    new = split_nodes(build.hexes, build.nodes, floor, old)
    for i in range(0, len(old), 3):  # the ceiling opened, in the AV plane
        endo, top, out = old[i : i + 3]
        pe = np.asarray(build.nodes[endo])
        radial = np.array([pe[0], pe[1], 0.0]) / np.hypot(pe[0], pe[1])
        build.nodes[endo] = np.array([pe[0] * (1 - curtain_pull), pe[1] * (1 - curtain_pull), shape.base_z])
        shift = CEILING_SHIFT * (
            build.nodes[endo] + shape.la_wall_insertion * radial - np.asarray(build.nodes[top])
        )
        build.nodes[top] = np.asarray(build.nodes[top]) + shift
        build.nodes[out] = np.asarray(build.nodes[out]) + shift
    return new, old


def _roof_and_slot(
    build: DomeBuild, sheet: HeartSheet, shape: Any, m: int, curtain_pull: float
) -> tuple[dict[int, int], dict[int, int], list[int]]:
    """The RV roof (merges) and the slot (split, opened), the RA standing on the roof: (merged old
    -> septum node, old -> floor copy of the split nodes, the split nodes' old ids: LV
    endocardium, septum top, RV epicardium)."""
    ch = build.ch
    rv, epi = ch.rows_v, ch.n_layer
    cols = slot_columns(m)
    ra_pulls: list[Pull] = []
    for a in range(cols[0] - 1, m + 1):
        edge = RA_EDGE if a in (cols[0] - 1, m) else 1.0
        ra_pulls += [
            (build.c[(a, rv + dj)], epi + ch.side_id(a, rv + dj), edge * w)
            for dj, w in ((1, RA_PULL[0]), (2, RA_PULL[1]))
        ]
    merged = _rv_roof(build, sheet, cols, ra_pulls)
    for a in range(cols[0], m):
        phi = _azimuth(build, epi + ch.side_id(a, rv))
        _turn_to(build, build.d[(a, rv)], phi, ALIGN[0])  # the endocardial node is the septum's
        _turn_to(build, build.c[(a, rv + 1)], phi, ALIGN[1])
        _turn_to(build, build.d[(a, rv + 1)], phi, ALIGN[1])
    foot_c, foot_d = build.c[(m, rv)], build.d[(m, rv)]
    sept: FloatArray = np.mean([build.nodes[epi + ch.side_id(a, rv)] for a in (m - 1, m)], axis=0)
    wall = np.asarray(build.nodes[foot_d]) - np.asarray(build.nodes[foot_c])
    build.nodes[foot_c] = sept + FOOT * (np.asarray(build.nodes[foot_c]) - sept)
    build.nodes[foot_d] = build.nodes[foot_c] + wall
    new, old = _open_slot(build, sheet, shape, cols, curtain_pull)
    return merged, new, old


def crista_columns(m: int) -> list[int]:
    """The RV sheet columns under the aortic root in the crista variant (``ra_columns`` ``m``):
    the two under the RA's crista (its hex ``m - 1`` and its ``+`` wedge on LA column ``m``)."""
    return [m - 1, m]


def _crista_roof_and_slot(
    build: DomeBuild, sheet: HeartSheet, shape: Any, m: int, curtain_pull: float
) -> tuple[dict[int, int], dict[int, int], list[int]]:
    """The RV roof and the slot of the crista variant: the roof under the crista, the RA beside it
    (as :func:`_roof_and_slot`)."""
    ch = build.ch
    rv, epi = ch.rows_v, ch.n_layer
    cols = crista_columns(m)
    ra_pulls: list[Pull] = []
    for a in range(m - 2, m + 1):
        edge = RA_EDGE if a != m - 1 else 1.0
        ra_pulls += [
            (build.c[(a, rv + dj)], epi + ch.side_id(a, rv + dj), edge * w)
            for dj, w in ((1, CRISTA_RA_PULL[0]), (2, CRISTA_RA_PULL[1]))
        ]
    merged = _rv_roof(build, sheet, cols, ra_pulls)
    for a in range(cols[0], cols[-1] + 2):
        _turn_to(build, sheet.d_img[(a, rv)], _azimuth(build, epi + ch.side_id(a, rv)), ALIGN[0])
    sept = [np.asarray(build.nodes[epi + ch.side_id(a, rv)]) for a in (m - 1, m, m + 1)]
    r_in = np.hypot(*sept[1][:2])
    r_out = np.hypot(*np.asarray(build.nodes[sheet.d_img[(m, rv)]])[:2])
    ph = [np.arctan2(p[1], p[0]) for p in sept]
    for n, up, t, f, i in (
        (build.c[(m, rv)], build.c[(m, rv + 1)], *CRISTA_FOOT[0], 0),
        (build.d[(m, rv)], build.d[(m, rv + 1)], *CRISTA_FOOT[1], 1),
    ):
        phi = ph[i] + t * (ph[i + 1] - ph[i])
        r = r_in + f * (r_out - r_in)
        q = np.array([r * np.cos(phi), r * np.sin(phi), shape.base_z])
        move = q - np.asarray(build.nodes[n])
        build.nodes[n] = q
        build.nodes[up] = np.asarray(build.nodes[up]) + CRISTA_LIFT * np.array([move[0], move[1], 0.0])
    new, old = _open_slot(build, sheet, shape, cols, curtain_pull)
    return merged, new, old


def _slot_sets(
    build: DomeBuild,
    sheet: HeartSheet,
    T: list[Tag],
    m: int,
    fs: dict[str, IntArray],
    ns: dict[str, IntArray],
    merged: dict[int, int],
    new: dict[int, int],
    old: list[int],
    crista: bool = False,
) -> None:
    """The rings' sets in place: the tricuspid part's, the pulmonary's (the merged node in), the
    aortic slot's; ``mitral_annulus`` and ``av_plane`` (faces) without the floor's faces. With
    ``crista`` the pulmonary orifice is the RV's free top past the roof only."""
    ch = build.ch
    k, rv, epi = ch.k, ch.rows_v, ch.n_layer
    cols = crista_columns(m) if crista else slot_columns(m)
    row = {t: e for e, t in enumerate(T)}

    def els(kind: str, j: int, columns: range | list[int]) -> IntArray:
        return np.array([row[(kind, a, j)] for a in columns], dtype=np.int64)

    lv_top, roof = els("side", rv - 1, cols), els("sheet", rv - 1, cols)
    fs["tricuspid_annulus"] = face_rows(els("sheet", rv - 1, range(-1, cols[0])), 3)
    fs["aortic_orifice"] = np.vstack(
        [face_rows(lv_top, 3), face_rows(roof, 3)]  # the floor
        + [face_rows(els(kind, rv, cols), 2) for kind in ("side", "sheet")]  # curtain, crista
    )
    f = fs["mitral_annulus"]
    fs["mitral_annulus"] = f[~np.isin(f[:, 0], lv_top)]
    fs["av_plane"] = np.vstack([fs["mitral_annulus"], fs["tricuspid_annulus"]])
    ns["tricuspid_annulus"] = np.unique(
        [build.c[(a, rv)] for a in range(-1, cols[0] + 1)]
        + [epi + ch.side_id(a, rv) for a in range(cols[0] + 1)]
    ).astype(np.int64)
    first = cols[-1] + 1  # the pulmonary part's first sheet column
    c_top = [merged.get(sheet.c_img[(a, rv)], sheet.c_img[(a, rv)]) for a in range(first, k + 2)]
    foot = [] if crista else [build.c[(m, rv)]]  # the crista's bottoms are the pulmonary's
    ns["pulmonary_orifice"] = np.unique(
        c_top + foot + [epi + ch.side_id(a, rv) for a in range(first, k + 1)]
    ).astype(np.int64)
    if crista:
        fs["pulmonary_orifice"] = face_rows(els("sheet", rv - 1, range(first, k + 1)), 3)
    endo_old = old[0::3]
    ring = [ch.side_id(cols[0], rv), *(new[n] for n in endo_old), ch.side_id(cols[-1] + 1, rv)]
    ns["aortic_orifice"] = np.array(sorted(ring + endo_old), dtype=np.int64)


def slot_control_parts(
    ch: CapsuleChart,
    shape: Any,
    m: int,
    lv_endo: tuple[float, float],
    lv_epi: tuple[float, float],
    half: float,
    ins_band: float | None,
    cap_scale: float,
    walls: tuple[float, float, float, float],
    curtain_pull: float,
    caval_hexes: int,
    rv_half_angle: float,
    ivc_column: int,
    crista: bool = False,
) -> tuple[FloatArray, IntArray, dict[str, IntArray], dict[str, IntArray], dict[str, IntArray]]:
    """The slot layout (module docstring): (nodes, hexes, face, node and element sets), the unused
    nodes dropped; ``crista``: the crista variant (``aortic="crista"``, ``ra_columns`` 3 .. k - 1)."""
    if crista:  # -1 .. m - 2 tricuspid, then the roof under the crista, then the pulmonary
        build, sheet = dome_mesh(ch, shape, m, lv_endo, lv_epi, half, ins_band, cap_scale, *walls)
        merged, new, old = _crista_roof_and_slot(build, sheet, shape, m, curtain_pull)
    else:
        lo = MIN_TRICUSPID + SLOT_COLUMNS  # -1 .. 1 tricuspid, then the roof, then the crista
        build, sheet = dome_mesh(
            ch, shape, m, lv_endo, lv_epi, half, ins_band, cap_scale, *walls, m_range=(lo, ch.k)
        )
        merged, new, old = _roof_and_slot(build, sheet, shape, m, curtain_pull)
    holes = slot_holes(ch, m, caval_hexes, ivc_column)
    index = {t: e for e, t in enumerate(build.tags)}
    gone = {index[t] for group in holes.values() for t in group}
    keep = [e for e in range(len(build.tags)) if e not in gone]
    H = np.array([build.hexes[e] for e in keep], dtype=np.int64)
    T = [build.tags[e] for e in keep]
    P = np.array(build.nodes, dtype=float)
    fs, ns, es = dome_sets(build, sheet, P, H, T, lv_epi, shape.base_z, rv_half_angle)
    for name, group in holes.items():
        fs[name], ns[name] = hole_sets(H, [build.hexes[index[t]] for t in group], f"template.{name}")
    _slot_sets(build, sheet, T, m, fs, ns, merged, new, old, crista)
    P, H, ns = compact(P, H, ns)
    return P, H, fs, ns, es
