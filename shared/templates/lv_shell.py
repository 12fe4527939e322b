"""The LV shell of the biventricular template: its "cube cup" numbering, node layout and hexes.

A ``k x k`` grid cap around the apex and four sectors of ``k`` columns by ``rows`` rows up to the
base, one hex through the wall (:mod:`.biventricular` has the geometry); positions in mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .shell_geometry import prolate_point, ring_psi, warp

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CupChart:
    """The LV shell's "cube cup" numbering: ``4 k`` columns of ``rows`` rows and a ``k x k`` cap.

    Per layer (endocardium, epicardium) the side nodes ``(i, j)`` come first (``j * 4k + i``), then
    the cap's ``(k - 1)^2`` interior nodes; the epicardial layer is offset by :attr:`n_layer`.
    """

    k: int
    rows: int

    @property
    def nc(self) -> int:
        return 4 * self.k

    @property
    def n_side(self) -> int:
        return self.nc * (self.rows + 1)

    @property
    def n_layer(self) -> int:
        return self.n_side + (self.k - 1) ** 2

    def side_id(self, i: int, j: int) -> int:
        return j * self.nc + (i % self.nc)

    def cap_id(self, a: int, b: int) -> int:
        """Layer-local id of cap node (a, b); (a, 0) lies on sector A's bottom edge."""
        k, nc = self.k, self.nc
        if b == 0:
            return a % nc
        if a == k:
            return (k + b) % nc
        if b == k:
            return (2 * k + (k - a)) % nc
        if a == 0:
            return (3 * k + (k - b)) % nc
        return self.n_side + (a - 1) * (k - 1) + (b - 1)


def lv_layout(
    ch: CupChart,
    lv_endo: tuple[float, float],
    lv_epi: tuple[float, float],
    base_z: float,
    half: float,
    ins_band: float | None,
    cap_scale: float,
) -> tuple[list[FloatArray], list[float]]:
    """Stage 2, the layout: the LV shell's node positions per layer (endo, epi; (n_layer, 3) mm) and
    the polar angle of the base plane on each."""
    k, rows, nc = ch.k, ch.rows, ch.nc
    ring_i = np.arange(nc)
    pos = ring_i % k
    s_ring = 2.0 * pos / k - 1.0  # edge coordinate of ring node i on its cube edge
    theta_ring = -np.pi / 4 + np.pi / 2 * ring_i / k
    phi_ring = warp(theta_ring, half, ins_band, k)
    psi_ring = ring_psi(s_ring, cap_scale)
    a_in, b_in = np.meshgrid(np.arange(1, k), np.arange(1, k), indexing="ij")
    X = np.tan(np.pi / 4 * (1 - 2 * b_in.ravel() / k))
    Y = np.tan(np.pi / 4 * (2 * a_in.ravel() / k - 1))
    phi_cap = warp(np.arctan2(Y, X), half, ins_band, k)
    psi_cap = cap_scale * np.arctan(np.hypot(X, Y))
    layers = []
    psi_base = []
    for rs, rl in (lv_endo, lv_epi):
        pb = np.arccos(-base_z / rl)
        psi_base.append(pb)
        f = np.arange(rows + 1)[:, None] / rows
        psi_side = psi_ring[None, :] + (pb - psi_ring[None, :]) * f  # (rows+1, nc)
        phi_side = np.broadcast_to(phi_ring, psi_side.shape)
        pts = np.vstack(
            [
                prolate_point(phi_side, psi_side, rs, rl).reshape(-1, 3),
                prolate_point(phi_cap, psi_cap, rs, rl),
            ]
        )
        layers.append(pts)
    return layers, psi_base


def lv_blocks(
    ch: CupChart,
) -> tuple[list[list[int]], dict[tuple[int, int], int], dict[tuple[int, int], int]]:
    """Stage 3, the blocks: the LV shell's hexes (side rows, then the cap), one through the wall, and
    the hex of each side (i, j) and cap (a, b) quad."""
    hexes: list[list[int]] = []
    lv_side_hex: dict[tuple[int, int], int] = {}
    side_id, cap_id, n_layer = ch.side_id, ch.cap_id, ch.n_layer
    for j in range(ch.rows):
        for i in range(ch.nc):
            q = [side_id(i, j), side_id(i + 1, j), side_id(i, j + 1), side_id(i + 1, j + 1)]
            lv_side_hex[(i, j)] = len(hexes)
            hexes.append(q + [n + n_layer for n in q])
    lv_cap_hex: dict[tuple[int, int], int] = {}
    for b in range(ch.k):
        for a in range(ch.k):
            q = [cap_id(a, b), cap_id(a + 1, b), cap_id(a, b + 1), cap_id(a + 1, b + 1)]
            lv_cap_hex[(a, b)] = len(hexes)
            hexes.append(q + [n + n_layer for n in q])
    return hexes, lv_side_hex, lv_cap_hex
