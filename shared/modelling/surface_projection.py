"""Closest points on a triangle mesh (numpy only: this runs inside Blender's Python too).

Each query point is tested exactly against the ``candidates`` triangles whose centroids are
nearest to it (a brute-force centroid distance in chunks, then Ericson's closest-point-on-
triangle region test, *Real-Time Collision Detection* §5.1.5, written here from the region
conditions). With candidates ≥ 8 and triangles much smaller than the distance between two
sheets of the target, the nearest centroids always include the triangle holding the closest
point; a coarse target far from the query is a misuse this function does not guard against.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..documents.errors import DocumentError

FloatArray = NDArray[np.float64]


def closest_on_triangles(p: FloatArray, a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
    """Closest point of triangle (a, b, c) to p, all (..., 3), broadcast; returns (..., 3)."""
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("...i,...i->...", ab, ap)
    d2 = np.einsum("...i,...i->...", ac, ap)
    bp = p - b
    d3 = np.einsum("...i,...i->...", ab, bp)
    d4 = np.einsum("...i,...i->...", ac, bp)
    cp = p - c
    d5 = np.einsum("...i,...i->...", ab, cp)
    d6 = np.einsum("...i,...i->...", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v_in = np.where(denom != 0, vb / denom, 0.0)
        w_in = np.where(denom != 0, vc / denom, 0.0)
        t_ab = np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0)
        t_ac = np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0)
        t_bc = np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0)
    out = a + v_in[..., None] * ab + w_in[..., None] * ac  # interior by default
    # Voronoi regions, checked from the most specific (vertices) down; later writes win,
    # so write edges first, then vertices.
    on_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    out = np.where(on_bc[..., None], b + t_bc[..., None] * (c - b), out)
    on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    out = np.where(on_ac[..., None], a + t_ac[..., None] * ac, out)
    on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    out = np.where(on_ab[..., None], a + t_ab[..., None] * ab, out)
    at_c = (d6 >= 0) & (d5 <= d6)
    out = np.where(at_c[..., None], c, out)
    at_b = (d3 >= 0) & (d4 <= d3)
    out = np.where(at_b[..., None], b, out)
    at_a = (d1 <= 0) & (d2 <= 0)
    out = np.where(at_a[..., None], a, out)
    return out


def project_to_mesh(
    points: ArrayLike,
    vertices: ArrayLike,
    triangles: ArrayLike,
    candidates: int = 12,
    chunk: int = 256,
) -> tuple[FloatArray, FloatArray]:
    """Closest points on a triangle mesh and their distances.

    Parameters
    ----------
    points : (P, 3) float
        Query points (mm).
    vertices : (V, 3) float; triangles : (T, 3) int
        The target surface (e.g. a segmented STL/OBJ/PLY, quads split into triangles).
    candidates : int
        Triangles tested exactly per point (nearest by centroid).
    chunk : int
        Query points per batch (bounds the (chunk, T) distance matrix).

    Returns
    -------
    closest : (P, 3) float; distance : (P,) float (mm)
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    V = np.asarray(vertices, dtype=np.float64)
    T = np.asarray(triangles)
    if V.ndim != 2 or V.shape[1] != 3 or V.shape[0] < 3:
        raise DocumentError("target.vertices", f"expected a (V >= 3, 3) array, got shape {V.shape}")
    if T.ndim != 2 or T.shape[1] != 3 or T.shape[0] == 0:
        raise DocumentError("target.triangles", f"expected a non-empty (T, 3) array, got shape {T.shape}")
    T = T.astype(np.int64)
    if T.min() < 0 or T.max() >= V.shape[0]:
        raise DocumentError("target.triangles", f"vertex index out of range [0, {V.shape[0]})")
    A, B, C = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    cen = (A + B + C) / 3.0
    k = min(int(candidates), T.shape[0])
    closest = np.empty_like(P)
    cc = np.einsum("ij,ij->i", cen, cen)
    for s in range(0, P.shape[0], chunk):
        p = P[s : s + chunk]
        d2 = cc[None, :] - 2.0 * p @ cen.T + np.einsum("ij,ij->i", p, p)[:, None]
        idx = (
            np.argpartition(d2, k - 1, axis=1)[:, :k]
            if k < T.shape[0]
            else np.broadcast_to(np.arange(T.shape[0]), (p.shape[0], k))
        )
        q = closest_on_triangles(p[:, None, :], A[idx], B[idx], C[idx])  # (n, k, 3)
        dist = np.linalg.norm(q - p[:, None, :], axis=2)
        best = np.argmin(dist, axis=1)
        closest[s : s + chunk] = q[np.arange(p.shape[0]), best]
    return closest, np.linalg.norm(closest - P, axis=1)


def triangulate(polygons: list[list[int]]) -> NDArray[np.int64]:
    """Fan-triangulate polygons (vertex cycles) into (T, 3) triangles."""
    tris = [(poly[0], poly[i], poly[i + 1]) for poly in polygons for i in range(1, len(poly) - 1)]
    return np.asarray(tris, dtype=np.int64).reshape(-1, 3)
