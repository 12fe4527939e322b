"""The LV + LA capsule of the four-chamber template: its numbering, shape, node layout and hexes.

A ``k x k`` grid cap at the LV apex, ``4 k`` columns of ``rows_v`` ventricular and ``rows_a``
atrial rows, and a ``k x k`` grid cap as the LA roof; one hex through the wall
(:mod:`.four_chamber` has the geometry). Positions in mm, angles in rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .shell_geometry import prolate_point, ring_psi, warp

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def ellipsoid(phi, theta, A, B, cz):  # type: ignore[no-untyped-def]
    """Points of the ellipsoid (A, A, B) centred at (0, 0, cz), polar angle theta from the top."""
    return np.stack(
        [A * np.sin(theta) * np.cos(phi), A * np.sin(theta) * np.sin(phi), cz + B * np.cos(theta)], -1
    )


def ellipsoid_normal(phi, theta, A, B, cz):  # type: ignore[no-untyped-def]
    """Outward unit normal of :func:`ellipsoid` at (phi, theta)."""
    p = ellipsoid(phi, theta, A, B, cz) - np.array([0.0, 0.0, cz])
    n = p / np.array([A * A, A * A, B * B])
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


@dataclass(frozen=True)
class CapsuleChart:
    """The capsule's numbering: per layer the side nodes ``(i, j)`` (``j * 4k + i``, j in 0..J,
    ``J = rows_v + rows_a``), then the apex cap's and the roof cap's ``(k - 1)^2`` interior nodes;
    the epicardial layer is offset by :attr:`n_layer`."""

    k: int
    rows_v: int
    rows_a: int

    @property
    def nc(self) -> int:
        return 4 * self.k

    @property
    def J(self) -> int:
        return self.rows_v + self.rows_a

    @property
    def n_side(self) -> int:
        return self.nc * (self.J + 1)

    @property
    def n_cap(self) -> int:
        return (self.k - 1) ** 2

    @property
    def n_layer(self) -> int:
        return self.n_side + 2 * self.n_cap

    def side_id(self, i: int, j: int) -> int:
        return j * self.nc + (i % self.nc)

    def cap_id(self, a: int, b: int, top: bool) -> int:
        """Layer-local id of node (a, b) of the apex cap (``top`` False) or the roof cap."""
        k, nc, n_cap = self.k, self.nc, self.n_cap
        j = self.J if top else 0
        if b == 0:
            return j * nc + a % nc
        if a == k:
            return j * nc + (k + b) % nc
        if b == k:
            return j * nc + (2 * k + (k - a)) % nc
        if a == 0:
            return j * nc + (3 * k + (k - b)) % nc
        return self.n_side + (n_cap if top else 0) + (a - 1) * (k - 1) + (b - 1)


@dataclass(frozen=True)
class CapsuleShape:
    """The capsule's surfaces: the LV prolate ellipsoids below the AV plane ``z = base_z``, the LA
    ellipsoid (semi-axes ``A``, ``B``, centre height ``cz``; the mitral ring at polar angle
    ``theta_b`` from the roof) above it, and the LA wall's thickness (mm)."""

    k: int
    base_z: float
    half: float  # half the septal sector's azimuth (rad)
    A: float
    B: float
    cz: float
    theta_b: float
    lv_wall_base: float  # the LV wall's radial thickness in the AV plane
    la_wall: float
    la_wall_insertion: float

    def lv_side(self, phi, psi_r, f, rs, rl):  # type: ignore[no-untyped-def]
        """LV surface (rs, rl) at azimuth phi, a fraction f from the cap ring psi_r to the base plane."""
        pb = np.arccos(-self.base_z / rl)
        return prolate_point(phi, psi_r + (pb - psi_r) * f, rs, rl)

    def la_free(self, phi, radial=1.0):  # type: ignore[no-untyped-def]
        """LA wall (mm) above the taper, at azimuth phi (``radial``: sin of the polar angle, < 1 on
        the roof): la_wall_insertion where the RA sheet stands (sector A and one column beyond),
        la_wall from 30 degrees further round, a smoothstep of cos(phi) * radial between [E].

        Next to the RA insertion the interpolatory scheme's overshoot turns a thin wall inside out
        (hermite-subdivision.md §7 item 5: 4.5 mm all round gives min scaled Jacobian 0.09, 4 mm
        inverts 12 elements there); away from it the wall can be as thin as the atria are
        (2.5 mm: min scaled Jacobian 0.258). The weight is continuous over the roof.
        """
        half, k = self.half, self.k
        gap = (2 * np.pi - 2 * half) / (3 * k)  # a column of the other sectors
        full = half + gap
        c = np.cos(np.asarray(phi)) * radial
        x = np.clip((np.cos(full) - c) / (np.cos(full) - np.cos(min(full + np.radians(30.0), np.pi))), 0, 1)
        w = x * x * (3 - 2 * x)
        return self.la_wall_insertion + (self.la_wall - self.la_wall_insertion) * w

    def la_thickness(self, u, phi, radial):  # type: ignore[no-untyped-def]
        """LA wall (mm) at atrial height u in [0, 1]: the LV's at the AV ring, la_free from halfway [E].

        An interpolatory scheme overshoots at a sudden taper (no convex hull,
        hermite-subdivision.md §7 item 5), which turns a thin wall inside out; a gradual one does not.
        """
        t = self.la_free(phi, radial)
        return t + (self.lv_wall_base - t) * np.clip(1 - 2 * u, 0, 1) ** 2

    def la_side(self, phi, psi_r, u, layer):  # type: ignore[no-untyped-def]
        """LA surface (layer 0 endocardium, 1 epicardium) at atrial height u from the mitral ring."""
        A, B, cz = self.A, self.B, self.cz
        th = psi_r + (self.theta_b - psi_r) * (1 - u)
        p = ellipsoid(phi, th, A, B, cz)
        if layer == 0:
            return p
        return p + self.la_thickness(u, phi, np.sin(th))[..., None] * ellipsoid_normal(phi, th, A, B, cz)


def capsule_layout(
    ch: CapsuleChart,
    shape: CapsuleShape,
    lv_endo: tuple[float, float],
    lv_epi: tuple[float, float],
    half: float,
    ins_band: float | None,
    cap_scale: float,
) -> tuple[list[FloatArray], FloatArray, FloatArray]:
    """The layout stage: the capsule's node positions per layer (endo, epi; (n_layer, 3) mm), and
    the azimuth and cap-ring polar angle of the ring columns (rad)."""
    k, nc, J, rows_v, rows_a = ch.k, ch.nc, ch.J, ch.rows_v, ch.rows_a
    n_side, n_cap, n_layer = ch.n_side, ch.n_cap, ch.n_layer
    A, B, cz = shape.A, shape.B, shape.cz
    ring_i = np.arange(nc)
    s_ring = 2.0 * (ring_i % k) / k - 1.0
    phi_ring = warp(-np.pi / 4 + np.pi / 2 * ring_i / k, half, ins_band, k)
    psi_ring = ring_psi(s_ring, cap_scale)
    a_in, b_in = np.meshgrid(np.arange(1, k), np.arange(1, k), indexing="ij")
    X = np.tan(np.pi / 4 * (1 - 2 * b_in.ravel() / k))
    Y = np.tan(np.pi / 4 * (2 * a_in.ravel() / k - 1))
    phi_cap = warp(np.arctan2(Y, X), half, ins_band, k)
    psi_cap = cap_scale * np.arctan(np.hypot(X, Y))
    layers = []
    for layer, (rs, rl) in enumerate((lv_endo, lv_epi)):
        pts = np.empty((n_layer, 3))
        for j in range(J + 1):
            if j <= rows_v:
                pts[j * nc : (j + 1) * nc] = shape.lv_side(phi_ring, psi_ring, j / rows_v, rs, rl)
            else:
                pts[j * nc : (j + 1) * nc] = shape.la_side(
                    phi_ring, psi_ring, np.full(nc, (j - rows_v) / rows_a), layer
                )
        pts[n_side : n_side + n_cap] = prolate_point(phi_cap, psi_cap, rs, rl)
        pts[n_side + n_cap :] = ellipsoid(phi_cap, psi_cap, A, B, cz) + (
            layer
            * shape.la_free(phi_cap, np.sin(psi_cap))[:, None]
            * ellipsoid_normal(phi_cap, psi_cap, A, B, cz)
        )
        layers.append(pts)
    return layers, phi_ring, psi_ring


def capsule_blocks(ch: CapsuleChart) -> tuple[list[list[int]], list[tuple[str, int, int]]]:
    """The blocks stage: the capsule's hexes (side rows, the apex cap, the roof cap) and their tags
    ``(kind, column or a, row or b)``, kind ``side``, ``cap`` or ``roof``."""
    k, nc, n_layer, side_id, cap_id = ch.k, ch.nc, ch.n_layer, ch.side_id, ch.cap_id
    hexes: list[list[int]] = []
    tags: list[tuple[str, int, int]] = []  # (kind, column/a, row/j)
    for j in range(ch.J):
        for i in range(nc):
            q = [side_id(i, j), side_id(i + 1, j), side_id(i, j + 1), side_id(i + 1, j + 1)]
            hexes.append(q + [n + n_layer for n in q])
            tags.append(("side", i, j))
    for top in (False, True):
        for b in range(k):
            for a in range(k):
                q = [
                    cap_id(a, b, top),
                    cap_id(a + 1, b, top),
                    cap_id(a, b + 1, top),
                    cap_id(a + 1, b + 1, top),
                ]
                hexes.append(q + [n + n_layer for n in q])
                tags.append(("roof" if top else "cap", a, b))
    return hexes, tags
