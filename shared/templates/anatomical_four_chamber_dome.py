"""The valve-ring layout with the RA as its own dome on the tricuspid ring (``ra="dome"``).

In :mod:`.anatomical_four_chamber` the RA is the upper half of the RV + RA sheet: it stands on
the RV's whole top and covers the LA's whole septal sector (``k`` columns, up to the roof), so its
front lies over the pulmonary side of the RV, where the target has its aortic root. Here [E]:

* **The RA stands on the tricuspid part of the RV's top only**: the RV sheet columns
  ``-1 .. ra_columns - 2`` (with the ``-`` insertion wedge). Its septal side is the LA's wall over
  the first ``ra_columns`` columns of sector A (shared: one hex wall between the atria, as
  :func:`~shared.templates.four_chamber.four_chamber_control` has it; a septal wall of its own is
  not possible in one hex layer, docs/anatomy.md), and its ``+`` wall is an insertion wedge glued
  on LA column ``ra_columns`` from the AV plane to the roof, its wall turned towards +azimuth
  (:data:`CRISTA_TURN`). That wedge and the RA hex beside it have free bottom faces that run
  from the RV's free wall to the septum, through the wedge's own foot node in the AV plane: the
  **crista**, between the tricuspid and the pulmonary ring.
* **The pulmonary orifice is the rest of the RV's top**: the free top faces of RV sheet columns
  ``ra_columns - 1 .. k`` (its ``+`` insertion wedge included) and the crista's two bottom faces,
  a strip from the septum round to the septum. No node is split for it.
* **The LA roof** is a ``ra_columns x (2 k - ra_columns)`` grid (the capsule's is ``k x k``), so
  that its corners stand at the RA's two insertion lines, where the RA's top row turns onto the
  roof as the sheet's does at the square roof's corners (valence-3 nodes). Its interior nodes
  are a Coons patch of the ring in the azimuthal-equidistant plane of the LA's top, put on the LA
  ellipsoids. The four pulmonary-vein holes are roof hexes two rows in from the RA's edge.
* The rest (the LV, the RV, the aortic ring and curtain, the fibre rule "four-chamber", every
  face, node and element set) is as in :mod:`.anatomical_four_chamber`; LA column ``ra_columns``
  (under the RA's ``+`` wedge) is covered, the LA's other sector-A columns are epicardium.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from .aha import aha_element_sets
from .anatomical_four_chamber_rings import aortic_sets, aortic_split, hole_sets
from .capsule import CapsuleChart, capsule_blocks, capsule_layout, ellipsoid, ellipsoid_normal
from .heart_sheet import HeartSheet, sheet_blocks, sheet_cavity, sheet_chart
from .shell_geometry import prolate_normal, ring_psi, warp

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Tag = tuple[str, int, int]
# how fast the RA's chart columns leave the RV top's places with height (power of 1 - height)
BLEND_POWER = 2.0
# the RA's + column's wall direction: the radial normal plus this much of the +azimuth tangent
CRISTA_TURN = 1.0


def roof_ring(a: int, b: int, m: int, q: int, nc: int) -> int | None:
    """Ring index (0..nc-1) of boundary node (a, b) of the ``m x q`` roof grid, or None inside."""
    if b == 0:
        return a
    if a == m:
        return m + b
    if b == q:
        return m + q + (m - a)
    if a == 0:
        return (2 * m + q + (q - b)) % nc
    return None


class DomeBuild:
    """The dome layout under construction: the node list, hexes and tags, and the id maps of the
    rectangular roof and the RA chart (``(a, j)`` -> node id, endocardial ``c`` / epicardial ``d``)."""

    def __init__(self, ch: CapsuleChart, m: int) -> None:
        self.ch, self.m, self.q = ch, m, 2 * ch.k - m
        self.nodes: list[FloatArray] = []
        self.hexes: list[list[int]] = []
        self.tags: list[Tag] = []
        self.roof: list[dict[tuple[int, int], int]] = [{}, {}]
        self.c: dict[tuple[int, int], int] = {}
        self.d: dict[tuple[int, int], int] = {}

    def roof_id(self, a: int, b: int, layer: int) -> int:
        ch = self.ch
        r = roof_ring(a, b, self.m, self.q, ch.nc)
        if r is None:
            return self.roof[layer][(a, b)]
        return layer * ch.n_layer + ch.J * ch.nc + r


def _roof_nodes(build: DomeBuild, shape, phi_ring: FloatArray, psi_ring: FloatArray) -> None:  # type: ignore[no-untyped-def]
    """The roof's interior nodes (both layers) appended: a Coons patch of the ring's (phi, psi) in
    the plane w = psi (cos phi, sin phi), put on the LA endocardial ellipsoid and offset by the LA
    wall along its normal."""
    m, q, nc = build.m, build.q, build.ch.nc
    w = psi_ring[:, None] * np.stack([np.cos(phi_ring), np.sin(phi_ring)], 1)

    def W(a: int, b: int) -> FloatArray:
        r = roof_ring(a, b, m, q, nc)
        assert r is not None
        return w[r]

    keys = [(a, b) for b in range(1, q) for a in range(1, m)]
    pts = []
    for a, b in keys:
        s, t = a / m, b / q
        p = (
            (1 - t) * W(a, 0)
            + t * W(a, q)
            + (1 - s) * W(0, b)
            + s * W(m, b)
            - ((1 - s) * (1 - t) * W(0, 0) + s * (1 - t) * W(m, 0) + (1 - s) * t * W(0, q) + s * t * W(m, q))
        )
        pts.append(p)
    P = np.array(pts)
    psi = np.hypot(P[:, 0], P[:, 1])
    phi = np.arctan2(P[:, 1], P[:, 0])
    endo = ellipsoid(phi, psi, shape.A, shape.B, shape.cz)
    epi = endo + shape.la_free(phi, np.sin(psi))[:, None] * ellipsoid_normal(
        phi, psi, shape.A, shape.B, shape.cz
    )
    for layer, X in enumerate((endo, epi)):
        for key, x in zip(keys, X, strict=True):
            build.roof[layer][key] = len(build.nodes)
            build.nodes.append(np.asarray(x, dtype=float))


def _ra_nodes(
    build: DomeBuild,
    shape,  # type: ignore[no-untyped-def]
    sheet: HeartSheet,
    lv_epi: tuple[float, float],
    half: float,
    ins_band: float | None,
    cap_scale: float,
    rv_depth: float,
    rv_wall: float,
    ra_depth: float,
    ra_wall: float,
) -> None:
    """The RA chart's node ids. Its free nodes (a 0..m, rows rows_v+1..J, and the crista's foot
    (m, rows_v) in the AV plane) are lifted off the LA's epicardium by the sheet's RA profile
    (:func:`~shared.templates.heart_sheet.sheet_cavity`) over ``m`` columns instead of ``k``; the
    AV row is the RV's top for a < m; the ``-`` insertion is the sheet's, the ``+`` one stands
    on LA column ``m``, the top on the roof's row 1."""
    ch, m = build.ch, build.m
    k, rv, ra, J, epi = ch.k, ch.rows_v, ch.rows_a, ch.J, ch.n_layer
    free = [(m, rv)] + [(a, j) for j in range(rv + 1, J + 1) for a in range(m + 1)]
    fj = np.array([rv + (j - rv) * ra / (ra + 1) for _, j in free])
    # the chart column's place round the LV axis (ring units) and its lift profile: the RV top's
    # (k columns) in the AV plane, the RA's own (m columns) higher up, blended so that the RA's
    # first rows stand on the RV's top without shear (unblended: min scaled Jacobian -0.67); the
    # + column (the crista) is the RA's own from the AV plane up
    last = np.array([a == m for a, _ in free])
    w_v = np.where(last, 0.0, (1 - np.clip((fj - rv) / ra, 0.0, 1.0)) ** BLEND_POWER)
    fa_v = np.array([(a + 1) * k / (k + 2) for a, _ in free])
    fa_a = np.array([(a + 1) * m / (m + 2) for a, _ in free])
    fa = w_v * fa_v + (1 - w_v) * fa_a
    prof = w_v * np.sin(np.pi * fa_v / k) ** 0.6 + (1 - w_v) * np.sin(np.pi * fa_a / m) ** 0.6
    phi = warp(-np.pi / 4 + np.pi / 2 * fa / k, half, ins_band, k)
    psi_r = ring_psi(2 * fa / k - 1, cap_scale)
    rs1, rl1 = lv_epi
    pv = shape.lv_side(phi, psi_r, np.ones_like(fj), rs1, rl1)
    pb = np.arccos(-shape.base_z / rl1)
    u = np.clip((fj - rv) / ra, 1.0 / ra, 1.0)
    pa = shape.la_side(phi, psi_r, u, 1)
    na = ellipsoid_normal(phi, psi_r + (shape.theta_b - psi_r) * (1 - u), shape.A, shape.B, shape.cz)
    wgt = np.clip(fj - rv, 0.0, 1.0)[:, None]
    ua = np.clip((fj - rv) / ra, 0.0, 1.0)
    base_pt = (1 - wgt) * pv + wgt * pa
    ring_n = prolate_normal(phi, np.full_like(phi, pb), rs1, rl1)
    na = na + (1 - ua)[:, None] ** 2 * (ring_n - na)
    nrm = (1 - wgt) * ring_n + wgt * na
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    lift = prof * (rv_depth * (1 - ua) ** 1.5 + ra_depth * np.sin(np.pi * ua))
    wall = ra_wall + (rv_wall - ra_wall) * (1 - ua) ** 2
    # the + column's wall turned towards +azimuth: its wedge runs in from the free wall to the
    # septum, so a radial wall there would lie along the wedge (scaled Jacobian ~0)
    tangent = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], 1)
    out = np.where(last[:, None], nrm + CRISTA_TURN * tangent, nrm)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    endo = base_pt + lift[:, None] * nrm
    endo_epi = (endo, endo + wall[:, None] * out)
    for X in endo_epi:
        X[0, 2] = shape.base_z  # the crista's foot lies in the AV plane
    for layer, X in enumerate(endo_epi):
        ids = build.c if layer == 0 else build.d
        for key, x in zip(free, X, strict=True):
            ids[key] = len(build.nodes)
            build.nodes.append(np.asarray(x, dtype=float))
    for a in range(-1, m):  # the AV row: the RV's top (a = -1: the sheet's glued wedge)
        build.c[(a, rv)], build.d[(a, rv)] = sheet.c_img[(a, rv)], sheet.d_img[(a, rv)]
    for j in range(rv, J + 1):
        build.c[(-1, j)], build.d[(-1, j)] = sheet.c_img[(-1, j)], sheet.d_img[(-1, j)]
        build.c[(m + 1, j)], build.d[(m + 1, j)] = epi + ch.side_id(m, j), epi + ch.side_id(m + 1, j)
    for a in range(1, m):
        build.c[(a, J + 1)], build.d[(a, J + 1)] = epi + ch.side_id(a, J), build.roof_id(a, 1, 1)


def _ra_blocks(build: DomeBuild) -> None:
    """The RA's hexes (tags ``("sheet", a, j)``, j >= rows_v): rows rows_v..J-1 of m + 2 columns
    (both wedges), and the top row of m columns onto the roof, its corners turned as the sheet's."""
    ch, m = build.ch, build.m
    rv, J = ch.rows_v, ch.J

    def canon(a: int, j: int) -> tuple[int, int]:
        if j == J + 1 and a in (0, m):
            return (-1 if a == 0 else m + 1, J)
        return (a, j)

    quads = []
    for j in range(rv, J):
        for a in range(-1, m + 1):
            quads.append(([(a, j), (a + 1, j), (a, j + 1), (a + 1, j + 1)], ("sheet", a, j)))
    for a in range(m):
        quads.append(([(a, J), (a + 1, J), canon(a, J + 1), canon(a + 1, J + 1)], ("sheet", a, J)))
    for corners, tag in quads:
        build.hexes.append([build.c[c] for c in corners] + [build.d[c] for c in corners])
        build.tags.append(tag)


def _roof_blocks(build: DomeBuild) -> None:
    for b in range(build.q):
        for a in range(build.m):
            q4 = [(a, b), (a + 1, b), (a, b + 1), (a + 1, b + 1)]
            build.hexes.append(
                [build.roof_id(x, y, 0) for x, y in q4] + [build.roof_id(x, y, 1) for x, y in q4]
            )
            build.tags.append(("roof", a, b))


def dome_mesh(
    ch: CapsuleChart,
    shape,  # type: ignore[no-untyped-def]
    m: int,
    lv_endo: tuple[float, float],
    lv_epi: tuple[float, float],
    half: float,
    ins_band: float | None,
    cap_scale: float,
    rv_depth: float,
    rv_wall: float,
    ra_depth: float,
    ra_wall: float,
    m_range: tuple[int, int] | None = None,
) -> tuple[DomeBuild, HeartSheet]:
    """The dome layout's nodes (unused ones included: the capsule's square roof and the sheet's
    upper half, dropped by :func:`compact`), hexes and tags, before any orifice; ``m_range``: the
    ``ra_columns`` allowed (default 3 .. k - 1)."""
    # 3: room for two PV holes a hex apart across the roof's m columns
    lo, hi = (3, ch.k - 1) if m_range is None else m_range
    if not lo <= m <= hi:
        raise DocumentError("template.ra_columns", f"must lie in {lo}..{hi}, got {m}")
    build = DomeBuild(ch, m)
    layers, phi_ring, psi_ring = capsule_layout(ch, shape, lv_endo, lv_epi, half, ins_band, cap_scale)
    hexes, tags = capsule_blocks(ch)
    sheet = sheet_chart(ch)
    build.nodes = [*layers[0], *layers[1]]
    sheet_cavity(
        ch, shape, sheet, build.nodes, lv_epi, half, ins_band, cap_scale, rv_depth, rv_wall, ra_depth, ra_wall
    )
    sheet_blocks(ch, sheet, hexes, tags)
    for h, t in zip(hexes, tags, strict=True):  # the LV, LA sides, apex cap and the RV
        if t[0] == "roof" or (t[0] == "sheet" and t[2] >= ch.rows_v):
            continue
        build.hexes.append(h)
        build.tags.append(t)
    _roof_nodes(build, shape, phi_ring, psi_ring)
    _roof_blocks(build)
    _ra_nodes(build, shape, sheet, lv_epi, half, ins_band, cap_scale, rv_depth, rv_wall, ra_depth, ra_wall)
    _ra_blocks(build)
    return build, sheet


def dome_holes(ch: CapsuleChart, m: int, caval_hexes: int) -> dict[str, list[Tag]]:
    """The vein holes of the dome layout (tags of the hexes taken out): the PVs in the roof (two
    rows in from the RA's edge, one hex apart), the SVC in the RA's top row, the IVC in its second
    row beside the crista; with ``caval_hexes`` 2 each cava is two hexes side by side (the SVC at
    the RA's ``-`` side, the IVC with the ``+`` wedge). Other places measured (derived minimum
    scaled Jacobian at the defaults): the IVC over RA column 0 or 1, -0.35 and -0.14 (the first
    row's hexes under it fold), in the ``-`` wedge 0.211 but -0.007 once sized to the target; two
    IVC hexes over columns -1 and 0, -0.81, over 1 and 2, 0.15."""
    q, J, rv = 2 * ch.k - m, ch.J, ch.rows_v
    holes: dict[str, list[Tag]] = {
        "pv_1": [("roof", 0, q - 1)],
        "pv_2": [("roof", m - 1, q - 1)],
        "pv_3": [("roof", 0, q - 3)],
        "pv_4": [("roof", m - 1, q - 3)],
        "svc": [("sheet", m // 2, J - 1)],
        "ivc": [("sheet", m - 1, rv + 1)],
    }
    if caval_hexes == 2:
        holes["svc"] = [("sheet", 0, J - 1), ("sheet", 1, J - 1)]
        holes["ivc"] = [("sheet", m - 1, rv + 1), ("sheet", m, rv + 1)]
    return holes


def dome_sets(
    build: DomeBuild,
    sheet: HeartSheet,
    P: FloatArray,
    H: IntArray,
    T: list[Tag],
    lv_epi: tuple[float, float],
    base_z: float,
    rv_half_angle: float,
) -> tuple[dict[str, IntArray], dict[str, IntArray], dict[str, IntArray]]:
    """(face sets, node sets, element sets) of the dome layout, named as
    :func:`~shared.templates.four_chamber._four_chamber_sets` names them (the holes' sets and the
    aortic ring are the caller's); the pulmonary orifice's sets are made here."""
    ch, m = build.ch, build.m
    k, nc, rv, epi, side_id = ch.k, ch.nc, ch.rows_v, ch.n_layer, ch.side_id

    def sel(pred) -> IntArray:  # type: ignore[no-untyped-def]
        return np.array([e for e, t in enumerate(T) if pred(t)], dtype=np.int64)

    def faces(els: IntArray, lf: int) -> IntArray:
        return np.stack([els, np.full(els.size, lf)], 1).astype(np.int64)

    def ventricular(t: Tag) -> bool:
        return t[0] == "cap" or (t[0] in ("side", "sheet") and t[2] < rv)

    lv = sel(lambda t: t[0] in ("side", "cap") and ventricular(t))
    la = sel(lambda t: t[0] in ("side", "roof") and not ventricular(t))
    rv_els = sel(lambda t: t[0] == "sheet" and ventricular(t))
    ra = sel(lambda t: t[0] == "sheet" and not ventricular(t))
    septum = sel(lambda t: t[0] == "side" and 0 <= t[1] < k and t[2] < rv)
    atrial_septum = sel(lambda t: t[0] == "side" and 0 <= t[1] < m and t[2] >= rv)
    covered = sel(
        lambda t: (
            (t[0] == "side" and t[1] in (nc - 1, k) and t[2] < rv)
            or (t[0] == "side" and t[1] in (nc - 1, m) and t[2] >= rv)
            or (t[0] in ("cap", "roof") and t[2] == 0)
        )
    )
    capsule = np.concatenate([lv, la])
    exposed = np.setdiff1d(capsule, np.concatenate([septum, atrial_septum, covered]))
    fs: dict[str, IntArray] = {
        "lv_endocardium": faces(lv, 4),
        "la_endocardium": faces(la, 4),
        "rv_endocardium": np.vstack([faces(rv_els, 4), faces(septum, 5)]),
        "ra_endocardium": np.vstack([faces(ra, 4), faces(atrial_septum, 5)]),
        "epicardium": np.vstack([faces(exposed, 5), faces(np.concatenate([rv_els, ra]), 5)]),
        "septum_rv": faces(septum, 5),
        "atrial_septum_ra": faces(atrial_septum, 5),
    }
    row = {t: e for e, t in enumerate(T)}
    top_v = sel(lambda t: t[0] == "side" and t[2] == rv - 1)
    tricuspid = np.array([row[("sheet", a, rv - 1)] for a in range(-1, m - 1)], dtype=np.int64)
    outflow = np.array([row[("sheet", a, rv - 1)] for a in range(m - 1, k + 1)], dtype=np.int64)
    crista = np.array([row[("sheet", a, rv)] for a in (m - 1, m)], dtype=np.int64)
    fs["mitral_annulus"] = faces(top_v, 3)
    fs["tricuspid_annulus"] = faces(tricuspid, 3)
    fs["pulmonary_orifice"] = np.vstack([faces(outflow, 3), faces(crista, 2)])
    fs["av_plane"] = np.vstack([fs["mitral_annulus"], fs["tricuspid_annulus"]])
    ns: dict[str, IntArray] = {
        "mitral_annulus": np.array([side_id(i, rv) for i in range(nc)], dtype=np.int64),
        "tricuspid_annulus": np.unique(
            [build.c[(a, rv)] for a in range(-1, m + 1)] + [epi + side_id(a, rv) for a in range(m + 1)]
        ).astype(np.int64),
        "pulmonary_orifice": np.unique(
            [sheet.c_img[(a, rv)] for a in range(m - 1, k + 2)]
            + [build.c[(m, rv)]]
            + [epi + side_id(a, rv) for a in range(m, k + 1)]
        ).astype(np.int64),
        "av_plane": np.flatnonzero(np.abs(P[:, 2] - base_z) < 1e-9),
    }
    es: dict[str, IntArray] = {
        "LV": lv,
        "RV": rv_els,
        "LA": la,
        "RA": ra,
        "septum": septum,
        "atrial_septum": atrial_septum,
        "apex": sel(lambda t: t[0] == "cap"),
    }
    es |= aha_element_sets(P, H, np.setdiff1d(lv, es["apex"]), rv_els, lv_epi[1], base_z, rv_half_angle)
    return fs, ns, es


def compact(
    P: FloatArray, H: IntArray, node_sets: dict[str, IntArray]
) -> tuple[FloatArray, IntArray, dict[str, IntArray]]:
    """The nodes no hex uses dropped, the hexes and node sets renumbered (node sets keep only used
    nodes)."""
    used = np.unique(H)
    new = np.full(P.shape[0], -1, dtype=np.int64)
    new[used] = np.arange(used.size)
    sets = {n: np.sort(new[v[new[v] >= 0]]) for n, v in node_sets.items()}
    return P[used], new[H], sets


def dome_control_parts(
    ch: CapsuleChart,
    shape: Any,
    m: int,
    lv_endo: tuple[float, float],
    lv_epi: tuple[float, float],
    half: float,
    ins_band: float | None,
    cap_scale: float,
    walls: tuple[float, float, float, float],
    aortic_columns: int,
    curtain_pull: float,
    caval_hexes: int,
    rv_half_angle: float,
) -> tuple[FloatArray, IntArray, dict[str, IntArray], dict[str, IntArray], dict[str, IntArray]]:
    """The dome layout (module docstring): (nodes, hexes, face, node and element sets), the
    unused nodes dropped."""
    build, sheet = dome_mesh(ch, shape, m, lv_endo, lv_epi, half, ins_band, cap_scale, *walls)
    split = aortic_split(ch, shape, build.hexes, build.tags, build.nodes, aortic_columns, curtain_pull)
    holes = dome_holes(ch, m, caval_hexes)
    index = {t: e for e, t in enumerate(build.tags)}
    gone = {index[t] for group in holes.values() for t in group}
    keep = [e for e in range(len(build.tags)) if e not in gone]
    H = np.array([build.hexes[e] for e in keep], dtype=np.int64)
    T = [build.tags[e] for e in keep]
    P = np.array(build.nodes, dtype=float)
    fs, ns, es = dome_sets(build, sheet, P, H, T, lv_epi, shape.base_z, rv_half_angle)
    for name, group in holes.items():
        fs[name], ns[name] = hole_sets(H, [build.hexes[index[t]] for t in group], f"template.{name}")
    aortic_sets(ch, T, fs, ns, split)
    P, H, ns = compact(P, H, ns)
    return P, H, fs, ns, es
