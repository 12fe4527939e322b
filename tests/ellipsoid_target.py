"""A triangulated ellipsoid as a fitting target, shared by the fitter's tests (tests/ is on the
path through its conftest)."""

from __future__ import annotations

import numpy as np


def triangulated_ellipsoid(rs, rl, nu=40, nv=80):
    """A closed triangulated ellipsoid (rs, rs, rl) (mm) about the origin: vertices (V, 3) and
    triangles (T, 3), ``nu`` latitude bands by ``nv`` meridians, a fan at each pole."""
    u = np.linspace(0, np.pi, nu + 1)[1:-1]
    v = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    U, W = np.meshgrid(u, v, indexing="ij")
    pts = np.stack([rs * np.sin(U) * np.cos(W), rs * np.sin(U) * np.sin(W), rl * np.cos(U)], -1).reshape(
        -1, 3
    )
    n = nu - 1
    i, j = np.meshgrid(np.arange(n - 1), np.arange(nv), indexing="ij")
    a, b = i * nv + j, i * nv + (j + 1) % nv
    tris = np.concatenate(
        [np.stack([a, a + nv, b], -1).reshape(-1, 3), np.stack([b, a + nv, b + nv], -1).reshape(-1, 3)]
    )
    pts = np.vstack([pts, [[0, 0, rl], [0, 0, -rl]]])
    jj = np.arange(nv)
    caps = [
        np.stack([np.full(nv, n * nv), jj, (jj + 1) % nv], 1),
        np.stack([np.full(nv, n * nv + 1), (n - 1) * nv + (jj + 1) % nv, (n - 1) * nv + jj], 1),
    ]
    return pts, np.vstack([tris, *caps])
