"""Cached derivations of the §5 test geometries and measures on them (shared by the test modules)."""

from __future__ import annotations

from functools import cache

import numpy as np

from shared.numerics.geometry import at_points
from shared.numerics.topology import FACE_LOCAL_NODES, face_xi
from shared.subdivision import derive_hermite
from shared.subdivision.quality import g1_summary, surface_points
from shared.templates import control_meshes as cm
from shared.templates import template_control_mesh


@cache
def cube(N: int, cross: str = "derived"):
    return derive_hermite(cm.cube_sphere(N), cross_derivatives=cross)


@cache
def ico(level: int, axes: tuple[float, float, float] = (1.0, 1.0, 1.0)):
    return derive_hermite(cm.ico_quad_sphere(level, axes))


@cache
def hemi(N: int):
    return derive_hermite(cm.hemisphere(N))


@cache
def shell(N: int, layers: int, scheme: str):
    return derive_hermite(cm.thick_shell(N, layers), scheme=scheme)


@cache
def lv(**options):
    return derive_hermite(template_control_mesh("lv-ellipsoid", **options))


def g1(d):
    """(ordinary max, EV max) normal angle in degrees."""
    s = g1_summary(d.element_values(), d.exterior, d.curves, d.lines.ordinary)
    return s[0], s[3]


def radial_error(d, axes=(1.0, 1.0, 1.0), radius=1.0, faces=None):
    """max | |x / axes| / radius - 1 | over a 9 x 9 grid on every (or the given) exterior face."""
    p = surface_points(d.element_values(), d.exterior)
    if faces is not None:
        p = p[faces]
    q = p / np.asarray(axes)
    return float(np.abs(np.linalg.norm(q, axis=-1) / radius - 1).max())


def ellipsoid_distance(p, rs, rl):
    """Signed distance of points (k, 3) to the ellipsoid of revolution (rs, rs, rl) about z."""
    r, z = np.hypot(p[:, 0], p[:, 1]), p[:, 2]
    t = np.arctan2(z / rl, r / rs)
    for _ in range(30):  # Newton on the ellipse parameter of the closest point
        c, s = np.cos(t), np.sin(t)
        f = (rs * c - r) * (-rs * s) + (rl * s - z) * (rl * c)
        df = (rs * s) ** 2 + (rl * c) ** 2 + (rs * c - r) * (-rs * c) + (rl * s - z) * (-rl * s)
        t -= f / df
    d = np.hypot(rs * np.cos(t) - r, rl * np.sin(t) - z)
    return np.sign((r / rs) ** 2 + (z / rl) ** 2 - 1) * d


def face_gap(d):
    """Max distance between the two elements' surfaces on every shared face (5 x 5 points)."""
    X = d.element_values()
    hexes = d.control.hexes
    fn = np.sort(hexes[:, FACE_LOCAL_NODES], axis=2).reshape(-1, 4)
    _, inv, cnt = np.unique(fn, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    g = np.linspace(0, 1, 5)
    st = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    gap = 0.0
    for k in np.flatnonzero(cnt == 2):
        (a, b) = np.flatnonzero(inv == k)
        pts = []
        for flat in (a, b):
            e, lf = divmod(int(flat), 6)
            p, _ = at_points(X, np.full(len(st), e), face_xi(lf, st))
            pts.append(p)
        # match the two samplings by position (their face coordinates may be permuted)
        dist = np.linalg.norm(pts[0][:, None] - pts[1][None], axis=2)
        gap = max(gap, dist.min(axis=1).max())
    return gap
