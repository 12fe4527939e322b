"""The cube-chart geometry the ventricular templates share: azimuth warp, cap ring and ellipsoids.

The LV shell of :mod:`.biventricular` and the capsule of :mod:`.four_chamber` lay a cube-sphere
grid (a ``k x k`` cap and four sectors of ``k`` columns) on prolate ellipsoids (mm, rad):
:func:`warp` maps the grid's angle to the azimuth (sector A, the septum, spans ``2 half``),
:func:`ring_psi` gives the polar angle of the cap's boundary, :func:`prolate_point` and
:func:`prolate_normal` the ellipsoid ``(x^2 + y^2) / rs^2 + z^2 / rl^2 = 1``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..documents.errors import DocumentError

FloatArray = NDArray[np.float64]


def warp(theta: FloatArray, half: float, band: float | None = None, k: int | None = None) -> FloatArray:
    """Azimuth of a cube-grid angle ``theta`` (rad): sector A [-pi/4, pi/4] -> [-half, half].

    Piecewise linear, so sector A spans ``2 half`` and the other three share the rest equally.
    With ``band`` (rad) and ``k``, the first grid column on either side of sector A (``pi / (2 k)``
    of ``theta``) spans ``band`` of azimuth whatever ``k`` is, and the columns beyond share the
    rest equally: the biventricular RV's insertion wedges stand on those two columns, so their
    width (and the RV wall's volume) is a property of the geometry, not of the resolution.
    """
    th = np.mod(np.asarray(theta, dtype=float) + np.pi / 4, 2 * np.pi) - np.pi / 4  # [-pi/4, 7pi/4)
    a = np.pi / 4
    if band is None or k is None:  # the earlier formula, kept to the bit (meshes keep their digests)
        inside = th <= a
        return np.where(inside, th * half / a, half + (th - a) * (2 * np.pi - 2 * half) / (1.5 * np.pi))
    c = np.pi / (2 * k)  # one grid column of theta
    knots_t = [-a, a, a + c, 7 * a - c, 7 * a]
    knots_p = [-half, half, half + band, 2 * np.pi - half - band, 2 * np.pi - half]
    return np.interp(th, knots_t, knots_p)


def insertion_band_rad(insertion_band: float | None, rv_half_angle: float) -> float | None:
    """``insertion_band`` (deg) in rad for :func:`warp`, None kept; DocumentError unless it fits
    in one non-septal sector, ``(360 - 2 rv_half_angle) / 3`` degrees."""
    if insertion_band is None:
        return None
    sector_deg = (360.0 - 2.0 * rv_half_angle) / 3.0
    if not 0.0 < insertion_band < sector_deg:
        raise DocumentError(
            "template.insertion_band",
            f"must lie in (0, {sector_deg:g}) degrees (one sector), got {insertion_band}",
        )
    return float(np.radians(insertion_band))


def ring_psi(s: FloatArray, cap_scale: float) -> FloatArray:
    """Polar angle (rad, from the apex) of the cap's boundary at edge coordinate s in [-1, 1]."""
    return cap_scale * np.arctan(1.0 / np.cos(np.pi / 4 * s))


def prolate_point(phi: ArrayLike, psi: ArrayLike, rs: float, rl: float) -> FloatArray:
    """Points (..., 3) of the ellipsoid at azimuth ``phi`` and polar angle ``psi`` from the apex (rad)."""
    return np.stack([rs * np.sin(psi) * np.cos(phi), rs * np.sin(psi) * np.sin(phi), -rl * np.cos(psi)], -1)


def prolate_normal(phi: FloatArray, psi: FloatArray, rs: float, rl: float) -> FloatArray:
    """Outward unit normal of the ellipsoid (x^2 + y^2) / rs^2 + z^2 / rl^2 = 1."""
    p = prolate_point(phi, psi, rs, rl)
    n = p / np.array([rs * rs, rs * rs, rl * rl])
    return n / np.linalg.norm(n, axis=-1, keepdims=True)
