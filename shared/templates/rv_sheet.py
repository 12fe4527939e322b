"""The RV sheet of the biventricular template: its chart, cavity nodes (regular or junction
insertion) and hexes.

The sheet has the quad topology of the region R round sector A of the LV epicardium (see
:mod:`.biventricular`); each stage appends its nodes to the builder's node list (mm).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .lv_shell import CupChart
from .shell_geometry import prolate_normal, prolate_point, ring_psi, warp

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass
class RvSheet:
    """The RV sheet on the chart of R (``(a, j)``, a in -1..k+1, j in -1..rows; see the module
    docstring): the node of each chart node on the sheet's endocardial (``c``) and epicardial (``d``)
    side, and the chart nodes that are free (``free``) or on the junction's inner loop (``inner``)."""

    k: int
    c_img: dict[tuple[int, int], int] = field(default_factory=dict)
    d_img: dict[tuple[int, int], int] = field(default_factory=dict)
    free: list[tuple[int, int]] = field(default_factory=list)
    inner: list[tuple[int, int]] = field(default_factory=list)

    def canon(self, a: int, j: int) -> tuple[int, int]:
        """(0, -1) is (-1, 0) and (k, -1) is (k+1, 0): the cap corners' neighbours."""
        if j == -1 and a == 0:
            return (-1, 0)
        if j == -1 and a == self.k:
            return (self.k + 1, 0)
        return (a, j)


def second_ring(ch: CupChart, a: int, j: int) -> int:
    """The LV node of the epicardium's second ring round sector A under inner-loop node (a, j)."""
    epi = ch.n_layer
    if a == 0:
        return epi + ch.side_id(-2, j)
    if a == ch.k:
        return epi + ch.side_id(ch.k + 2, j)
    return epi + ch.cap_id(a, 2)


def rv_chart(ch: CupChart, junction: bool) -> RvSheet:
    """Stage 4, the RV sheet's chart: each chart node glued onto the LV epicardium's first ring (c
    endocardial, d epicardial images), standing on its second ring (junction: the inner loop, d
    glued), or free."""
    k, rows, epi, side_id, cap_id = ch.k, ch.rows, ch.n_layer, ch.side_id, ch.cap_id
    sheet = RvSheet(k)
    c_img, d_img = sheet.c_img, sheet.d_img
    chart = [(a, j) for j in range(-1, rows + 1) for a in range(-1, k + 2)]
    for a, j in chart:
        if (a, j) != sheet.canon(a, j) or (j == -1 and a in (-1, k + 1)):
            continue
        if a in (-1, k + 1) or j == -1:  # glued
            if a == -1:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(0, j), epi + side_id(-1, j)
            elif a == k + 1:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(k, j), epi + side_id(k + 1, j)
            else:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(a, 0), epi + cap_id(a, 1)
        elif junction and (a in (0, k) or j == 0):
            d_img[(a, j)] = second_ring(ch, a, j)
            sheet.inner.append((a, j))
        else:
            sheet.free.append((a, j))
    return sheet


def rv_regular(
    ch: CupChart,
    sheet: RvSheet,
    nodes: list,
    lv_epi: tuple[float, float],
    base_z: float,
    half: float,
    ins_band: float | None,
    cap_scale: float,
    psi_epi_base: float,
    rv_depth: float,
    rv_wall: float,
) -> IntArray:
    """Stage 5 (regular insertion), the cavity: the free nodes are R shrunk onto sector A (chart box
    [-1, k+1] x [-1, rows] -> [0, k] x [0, rows]) and lifted; appended to ``nodes``. No creases."""
    k, rows = ch.k, ch.rows
    rv_free = sheet.free
    fa = np.array([(a + 1) * k / (k + 2) for a, _ in rv_free])
    fj = np.array([(j + 1) * rows / (rows + 1) for _, j in rv_free])
    s = 2 * fa / k - 1
    phi = warp(-np.pi / 4 + np.pi / 2 * fa / k, half, ins_band, k)
    psi0 = ring_psi(s, cap_scale)
    psi = psi0 + (psi_epi_base - psi0) * fj / rows
    rs1, rl1 = lv_epi
    base_pt = prolate_point(phi, psi, rs1, rl1)
    nrm = prolate_normal(phi, psi, rs1, rl1)
    lift = rv_depth * np.sin(np.pi * fa / k) ** 0.6 * np.sin(np.pi / 2 * np.minimum(1.0, fj / (0.7 * rows)))
    endo_pts = base_pt + lift[:, None] * nrm
    epi_pts = base_pt + (lift + rv_wall)[:, None] * nrm
    top = fj >= rows - 1e-12
    endo_pts[top, 2] = base_z
    epi_pts[top, 2] = base_z
    for idx, key in enumerate(rv_free):
        sheet.c_img[key] = len(nodes)
        nodes.append(endo_pts[idx])
    for idx, key in enumerate(rv_free):
        sheet.d_img[key] = len(nodes)
        nodes.append(epi_pts[idx])
    return np.zeros((0, 2), dtype=np.int64)


def first_ring(ch: CupChart, a: int, j: int) -> int:
    """The LV node the horn at inner-loop node (a, j) leans towards (the Y's interior node)."""
    epi, k = ch.n_layer, ch.k
    if (a, j) == (0, 0):
        return epi + ch.cap_id(1, 1)
    if (a, j) == (k, 0):
        return epi + ch.cap_id(k - 1, 1)
    if a == 0:
        return epi + ch.side_id(-1, j)
    if a == k:
        return epi + ch.side_id(k + 1, j)
    return epi + ch.cap_id(a, 1)


def rv_junction(
    ch: CupChart,
    sheet: RvSheet,
    nodes: list,
    lv_epi: tuple[float, float],
    base_z: float,
    half: float,
    ins_band: float | None,
    psi_epi_base: float,
    rv_depth: float,
    rv_wall: float,
    horn_angle: float,
    insertion_depth: float,
) -> tuple[IntArray, IntArray]:
    """Stage 5 (junction), the cavity and the insertion [E]; appends the sheet's free and horn nodes
    to ``nodes`` and moves the Y nodes into the wall; (crease edges (m, 2), insertion nodes).

    The sheet's inner chart loop (a = 0, a = k, j = 0) stands on the LV epicardium's second ring
    round sector A (columns -2 and k + 2, cap row 2): its epicardial nodes d are glued there, so
    each hex of the sheet's boundary ring is glued on two LV faces (the first and the second
    ring's quads, which share a line of the first ring). The first ring's nodes (columns -1,
    k + 1, cap row 1) then lie between the LV free wall, the septum region and the RV free wall:
    interior, 3 hexes in the section (6 in all), a line of extraordinary nodes, a Y junction of
    the three walls as at a real insertion. The second ring is the interventricular groove on the
    epicardium; the sheet's inner-loop endocardial nodes c, free, are the RV cavity's horns
    (tagged creases).
    """
    k, rows, epi, side_id, cap_id = ch.k, ch.rows, ch.n_layer, ch.side_id, ch.cap_id
    c_img, d_img, canon, rv_free = sheet.c_img, sheet.d_img, sheet.canon, sheet.free
    rs1, rl1 = lv_epi
    P0 = np.array(nodes)

    def on_epi(x: FloatArray) -> FloatArray:
        """Radial projection onto the LV epicardial ellipsoid."""
        return x / np.sqrt((x[..., :1] ** 2 + x[..., 1:2] ** 2) / rs1**2 + x[..., 2:] ** 2 / rl1**2)

    def epi_normal(x: FloatArray) -> FloatArray:
        n = x / np.array([rs1 * rs1, rs1 * rs1, rl1 * rl1])
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    # free nodes: a Coons patch of the glued loop (left, right, bottom) and the base ring (top),
    # projected onto the LV epicardium, lifted by the crescent's depth profile
    fa_top = -2.0 + np.arange(k + 1) * (k + 4) / k  # ring column positions along the base
    phi_top = warp(-np.pi / 4 + np.pi / 2 * fa_top / k, half, ins_band, k)
    top_pts = prolate_point(phi_top, np.full(k + 1, psi_epi_base), rs1, rl1)
    left = np.array([P0[second_ring(ch, 0, j)] for j in range(rows + 1)])
    right = np.array([P0[second_ring(ch, k, j)] for j in range(rows + 1)])
    bottom = np.array(
        [P0[second_ring(ch, a, 0)] if 0 < a < k else (left[0] if a == 0 else right[0]) for a in range(k + 1)]
    )
    endo_pts = []
    for a, j in rv_free:
        u, v = a / k, j / rows
        x = (
            (1 - u) * left[j]
            + u * right[j]
            + (1 - v) * bottom[a]
            + v * top_pts[a]
            - (
                (1 - u) * (1 - v) * left[0]
                + u * (1 - v) * right[0]
                + (1 - u) * v * left[rows]
                + u * v * right[rows]
            )
        )
        x = on_epi(x)
        n = epi_normal(x)
        lift = rv_wall + rv_depth * np.sin(np.pi * u) ** 0.6 * np.sin(np.pi / 2 * min(1.0, j / (0.7 * rows)))
        endo_pts.append(x + lift * n)
    for idx, key in enumerate(rv_free):
        c_img[key] = len(nodes)
        pt = endo_pts[idx]
        if key[1] == rows:
            pt[2] = base_z
        nodes.append(pt)
    # the horns: rv_wall from the groove, leaning (horn_angle above the LV surface) towards the Y
    horn = np.radians(horn_angle)
    for a, j in sheet.inner:
        g = P0[d_img[(a, j)]]
        n = epi_normal(g)
        t = P0[first_ring(ch, a, j)] - g
        reach = min(rv_wall, 0.5 * np.linalg.norm(t))  # stay short of the Y node
        t -= (t @ n) * n
        t /= np.linalg.norm(t)
        # at the loop's two corners the horn lies in the tangent plane (the corner hexes,
        # whose horn has loop neighbours on both sides, came out best so: 0.23 against 0.14
        # at 5 degrees)
        h = 0.0 if (a, j) in ((0, 0), (k, 0)) else horn
        pt = g + reach * (np.cos(h) * t + np.sin(h) * n)
        if j == rows:
            pt[2] = base_z
        c_img[(a, j)] = len(nodes)
        nodes.append(pt)
    # RV epicardium of the free nodes: the endocardium offset by rv_wall along its normal in the
    # section (the LV normal less its part along the sheet's a-direction)
    cpos = {key: nodes[c_img[key]] for key in c_img}

    def c_at(a: int, j: int) -> FloatArray:
        return cpos[canon(a, j)]

    for a, j in rv_free:
        x = nodes[c_img[(a, j)]]
        n = epi_normal(on_epi(x))
        t = c_at(a + 1, j) - c_at(a - 1, j)
        t /= np.linalg.norm(t)
        n_rv = n - (n @ t) * t
        pt = x + rv_wall * n_rv / np.linalg.norm(n_rv)
        if j == rows:
            pt[2] = base_z
        d_img[(a, j)] = len(nodes)
        nodes.append(pt)
    # the Y's interior nodes (the first ring) move into the wall by insertion_depth
    first = {side_id(-1, j): side_id(-2, j) for j in range(rows + 1)}
    first |= {side_id(k + 1, j): side_id(k + 2, j) for j in range(rows + 1)}
    first |= {cap_id(a, 1): cap_id(a, 2) for a in range(k + 1)}
    for node, outer in first.items():
        x = nodes[epi + node]
        n = epi_normal(x)
        if abs(x[2] - base_z) < 1e-9:
            n = np.array([n[0], n[1], 0.0]) / np.hypot(n[0], n[1])
        # a fraction of the wall's thickness there, or of the column's width where that is less
        size = min(np.linalg.norm(x - nodes[node]), np.linalg.norm(x - nodes[epi + outer]))
        nodes[epi + node] = x - insertion_depth * size * n
    insertion_nodes = np.array(sorted(epi + n for n in first), dtype=np.int64)
    crease = np.array(
        [
            [c_img[canon(*p)], c_img[canon(*q)]]
            for p, q in [((0, j), (0, j + 1)) for j in range(rows)]
            + [((k, j), (k, j + 1)) for j in range(rows)]
            + [((a, 0), (a + 1, 0)) for a in range(k)]
        ],
        dtype=np.int64,
    )
    return crease, insertion_nodes


def rv_blocks(ch: CupChart, sheet: RvSheet, hexes: list[list[int]]) -> tuple[list[str], list[int]]:
    """Stage 6, the RV blocks: R's quads in tensor order (c00, c10, c01, c11) become the sheet's hexes
    (appended to ``hexes``); their tags (``A:j``, ``B:j``, ``D:j``, ``cap:-1``) and rows."""
    k, rows, canon = ch.k, ch.rows, sheet.canon
    rv_quads: list[tuple[list[tuple[int, int]], str]] = []
    for j in range(rows):
        for a in range(k):
            rv_quads.append(([(a, j), (a + 1, j), (a, j + 1), (a + 1, j + 1)], f"A:{j}"))
        rv_quads.append(([(-1, j), (0, j), (-1, j + 1), (0, j + 1)], f"B:{j}"))
        rv_quads.append(([(k, j), (k + 1, j), (k, j + 1), (k + 1, j + 1)], f"D:{j}"))
    for a in range(k):
        rv_quads.append(([canon(a, -1), canon(a + 1, -1), (a, 0), (a + 1, 0)], "cap:-1"))
    rv_rows: list[int] = []
    for corners, tag in rv_quads:
        hexes.append([sheet.c_img[canon(*c)] for c in corners] + [sheet.d_img[canon(*c)] for c in corners])
        rv_rows.append(int(tag.split(":")[1]))
    return [t for _, t in rv_quads], rv_rows
