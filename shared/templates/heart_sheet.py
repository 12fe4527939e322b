"""The RV + RA sheet of the four-chamber template: its chart, cavity nodes and hexes.

One sheet of hexes standing on the ring of epicardial quads round sector A (the septum) of the
capsule (:mod:`.capsule`), from the LV apex cap to the LA roof cap: the RV below the AV plane, the
RA above it (:mod:`.four_chamber` has the geometry). Positions in mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .capsule import CapsuleChart, CapsuleShape, ellipsoid_normal
from .shell_geometry import prolate_normal, ring_psi, warp

FloatArray = NDArray[np.float64]


@dataclass
class HeartSheet:
    """The sheet on its chart ``(a, j)``, a in -1..k+1, j in -1..J+1: the node of each chart node on
    the sheet's endocardial (``c``) and epicardial (``d``) side, and the free chart nodes."""

    k: int
    J: int
    c_img: dict[tuple[int, int], int] = field(default_factory=dict)
    d_img: dict[tuple[int, int], int] = field(default_factory=dict)
    free: list[tuple[int, int]] = field(default_factory=list)

    def canon(self, a: int, j: int) -> tuple[int, int]:
        """The chart's corner identifications round the two caps' corners."""
        k, J = self.k, self.J
        if j == -1 and a in (0, k):
            return (-1 if a == 0 else k + 1, 0)
        if j == J + 1 and a in (0, k):
            return (-1 if a == 0 else k + 1, J)
        return (a, j)


def sheet_chart(ch: CapsuleChart) -> HeartSheet:
    """The sheet's chart stage: each chart node glued onto the capsule's epicardial ring round
    sector A (its c and d images), or free."""
    k, J, epi, side_id, cap_id = ch.k, ch.J, ch.n_layer, ch.side_id, ch.cap_id
    sheet = HeartSheet(k, J)
    canon, c_img, d_img = sheet.canon, sheet.c_img, sheet.d_img
    for j in range(-1, J + 2):
        for a in range(-1, k + 2):
            if canon(a, j) != (a, j) or (j in (-1, J + 1) and a in (-1, k + 1)):
                continue
            if a == -1:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(0, j), epi + side_id(-1, j)
            elif a == k + 1:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(k, j), epi + side_id(k + 1, j)
            elif j == -1:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(a, 0), epi + cap_id(a, 1, False)
            elif j == J + 1:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(a, J), epi + cap_id(a, 1, True)
            else:
                sheet.free.append((a, j))
    return sheet


def sheet_cavity(
    ch: CapsuleChart,
    shape: CapsuleShape,
    sheet: HeartSheet,
    nodes: list,
    lv_epi: tuple[float, float],
    half: float,
    ins_band: float | None,
    cap_scale: float,
    rv_depth: float,
    rv_wall: float,
    ra_depth: float,
    ra_wall: float,
) -> None:
    """The cavity stage: the free nodes (endocardial, then epicardial) lifted off the capsule's
    epicardium over sector A by the RV and RA depth profiles; appended to ``nodes``."""
    k, rows_v, rows_a = ch.k, ch.rows_v, ch.rows_a
    base_z, free = shape.base_z, sheet.free
    fa = np.array([(a + 1) * k / (k + 2) for a, _ in free])
    fj = np.array(
        [
            (j + 1) * rows_v / (rows_v + 1) if j <= rows_v else rows_v + (j - rows_v) * rows_a / (rows_a + 1)
            for _, j in free
        ]
    )
    phi = warp(-np.pi / 4 + np.pi / 2 * fa / k, half, ins_band, k)
    psi_r = ring_psi(2 * fa / k - 1, cap_scale)
    rs1, rl1 = lv_epi
    # lift base: the capsule's epicardium over sector A (LV below the AV plane, LA from the first
    # atrial row up, blended linearly in between) and its normal
    fv = np.minimum(fj, rows_v) / rows_v
    pv = shape.lv_side(phi, psi_r, fv, rs1, rl1)
    pb = np.arccos(-base_z / rl1)
    nv = prolate_normal(phi, psi_r + (pb - psi_r) * fv, rs1, rl1)
    u = np.clip((fj - rows_v) / rows_a, 1.0 / rows_a, 1.0)
    pa = shape.la_side(phi, psi_r, u, 1)
    na = ellipsoid_normal(phi, psi_r + (shape.theta_b - psi_r) * (1 - u), shape.A, shape.B, shape.cz)
    w = np.clip(fj - rows_v, 0.0, 1.0)[:, None]  # 0 below the AV plane, 1 from the first atrial row
    ua = np.clip((fj - rows_v) / rows_a, 0.0, 1.0)
    base_pt = (1 - w) * pv + w * pa
    # lift direction: the LV normal below the AV plane; above it the LA normal, turned back towards
    # the LV's normal at the ring near the AV plane (the LA normal there points down, and a lift
    # along it would put the first RA row below the tricuspid ring)
    ring_n = prolate_normal(phi, np.full_like(phi, pb), rs1, rl1)
    na = na + (1 - ua)[:, None] ** 2 * (ring_n - na)
    nrm = (1 - w) * nv + w * na
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    prof = np.sin(np.pi * fa / k) ** 0.6
    height = np.where(
        fj <= rows_v,
        rv_depth * np.sin(np.pi / 2 * np.minimum(1.0, fj / (0.7 * rows_v))),
        rv_depth * (1 - ua) ** 1.5 + ra_depth * np.sin(np.pi * ua),
    )
    lift = prof * height
    wall = np.where(fj <= rows_v, rv_wall, ra_wall + (rv_wall - ra_wall) * (1 - ua) ** 2)
    endo_pts = base_pt + lift[:, None] * nrm
    epi_pts = base_pt + (lift + wall)[:, None] * nrm
    on_av = np.abs(fj - rows_v) < 1e-12
    endo_pts[on_av, 2] = base_z
    epi_pts[on_av, 2] = base_z
    for idx, key in enumerate(free):
        sheet.c_img[key] = len(nodes)
        nodes.append(endo_pts[idx])
    for idx, key in enumerate(free):
        sheet.d_img[key] = len(nodes)
        nodes.append(epi_pts[idx])


def sheet_blocks(
    ch: CapsuleChart, sheet: HeartSheet, hexes: list[list[int]], tags: list[tuple[str, int, int]]
) -> None:
    """The sheet's blocks stage: its quads in tensor order become hexes (appended to ``hexes``,
    tagged ``("sheet", a, j)`` in ``tags``)."""
    k, J, canon = ch.k, ch.J, sheet.canon
    quads: list[tuple[list[tuple[int, int]], tuple[str, int, int]]] = []
    for j in range(J):
        for a in range(k):
            quads.append(([(a, j), (a + 1, j), (a, j + 1), (a + 1, j + 1)], ("sheet", a, j)))
        quads.append(([(-1, j), (0, j), (-1, j + 1), (0, j + 1)], ("sheet", -1, j)))
        quads.append(([(k, j), (k + 1, j), (k, j + 1), (k + 1, j + 1)], ("sheet", k, j)))
    for a in range(k):
        quads.append(([canon(a, -1), canon(a + 1, -1), (a, 0), (a + 1, 0)], ("sheet", a, -1)))
        quads.append(([(a, J), (a + 1, J), canon(a, J + 1), canon(a + 1, J + 1)], ("sheet", a, J)))
    for corners, tag in quads:
        hexes.append([sheet.c_img[canon(*c)] for c in corners] + [sheet.d_img[canon(*c)] for c in corners])
        tags.append(tag)
