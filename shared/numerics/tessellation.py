"""Fixed-topology tessellation of a Hermite mesh's surface.

Each face of the chosen face list is sampled on an (n+1) x (n+1) grid of in-face points;
coincident samples (shared face edges, collapsed apex points) are welded, so adjacent
faces share vertices and shading is smooth. Every vertex records the element and xi it
was sampled at, so *any* state carried by the same local-to-global map (a deformed
configuration) is drawn on exactly the same vertices: :meth:`Tessellation.positions`.
That is what Blender shape keys need (one vertex list, many positions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .geometry import at_points
from .topology import FACE_NORMAL_SIGN, exterior_faces, face_xi


@dataclass(frozen=True)
class Tessellation:
    """Surface sample points and polygons.

    Attributes
    ----------
    element : ndarray of int64, shape (V,)
        Element each vertex is evaluated in.
    xi : ndarray, shape (V, 3)
        Reference coordinates of each vertex in its element.
    polygons : ndarray of int64, shape (F, 4)
        Vertex indices, counter-clockwise seen from outside (outward normal); a triangle
        (left where a quad touches a collapsed node) repeats no vertex and has -1 last.
    face : ndarray of int64, shape (F,)
        Index into the input face list of the face each polygon came from.
    """

    element: NDArray[np.int64]
    xi: NDArray[np.float64]
    polygons: NDArray[np.int64]
    face: NDArray[np.int64]

    @property
    def n_vertices(self) -> int:
        return int(self.element.shape[0])

    def positions(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """Vertex positions (V, c) of the state with element values ``X`` (E, 64, c)."""
        values, _ = at_points(X, self.element, self.xi)
        return values

    def triangles(self) -> NDArray[np.int64]:
        """The polygons split into triangles, shape (T, 3)."""
        quads = self.polygons[self.polygons[:, 3] >= 0]
        tris = self.polygons[self.polygons[:, 3] < 0][:, :3]
        return np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]], tris])


def _weld(points: NDArray[np.float64], tol: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Indices of unique points (within tol) and the map from each point to its representative."""
    key = np.round(points / tol).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


def tessellate(
    X: NDArray[np.float64],
    elements: NDArray[np.int64],
    faces: NDArray[np.int64] | None = None,
    resolution: int = 4,
) -> Tessellation:
    """Tessellate faces of a mesh.

    Parameters
    ----------
    X : ndarray, shape (E, 64, 3)
        Reference element values (used to weld coincident samples and orient polygons).
    elements : ndarray, shape (E, 8)
    faces : ndarray, shape (k, 2), optional
        (element, local face) pairs; default all exterior faces.
    resolution : int
        Subdivisions per face edge (n >= 1): (n+1)^2 samples and n^2 quads per face.

    Returns
    -------
    Tessellation
    """
    if resolution < 1:
        raise ValueError(f"resolution must be >= 1, got {resolution}")
    f = exterior_faces(elements) if faces is None else np.asarray(faces, dtype=np.int64)
    n = resolution
    s = np.linspace(0.0, 1.0, n + 1)
    S, T = np.meshgrid(s, s, indexing="xy")  # p fastest
    st = np.stack([S.reshape(-1), T.reshape(-1)], axis=1)
    k, m = f.shape[0], st.shape[0]
    el = np.repeat(f[:, 0], m)
    xi = np.empty((k * m, 3))
    for lf in range(6):
        sel = np.flatnonzero(f[:, 1] == lf)
        if sel.size:
            rows = (sel[:, None] * m + np.arange(m)).reshape(-1)
            xi[rows] = np.tile(face_xi(lf, st), (sel.size, 1))
    pts, _ = at_points(X, el, xi)
    extent = float(np.ptp(pts, axis=0).max()) if pts.size else 1.0
    first, inverse = _weld(pts, max(extent, 1e-300) * 1e-9)

    # grid quads per face: corners (i, j), (i+1, j), (i+1, j+1), (i, j+1) in (p, q)
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="xy")
    base = (jj * (n + 1) + ii).reshape(-1)
    local = np.stack([base, base + 1, base + n + 2, base + n + 1], axis=1)  # (n^2, 4)
    quads = (np.arange(k)[:, None, None] * m + local[None]).reshape(-1, 4)
    face_of = np.repeat(np.arange(k), n * n)
    # (p, q) order is counter-clockwise about x_p x x_q; flip where that is inward.
    inward = FACE_NORMAL_SIGN[f[face_of, 1]] < 0
    quads[inward] = quads[inward][:, ::-1]
    welded = inverse[quads]
    # A quad touching a collapsed node has two consecutive corners welded: keep it as a
    # triangle. Anything more degenerate (no area) is dropped.
    repeat = welded == np.roll(welded, 1, axis=1)  # corner i equals corner i-1
    n_rep = repeat.sum(axis=1)
    opposite = (welded[:, 0] == welded[:, 2]) | (welded[:, 1] == welded[:, 3])
    is_quad = (n_rep == 0) & ~opposite
    is_tri = (n_rep == 1) & ~opposite
    tri_rows = welded[is_tri]
    tri = tri_rows[~repeat[is_tri]].reshape(-1, 3)  # drop the repeated corner, keep order
    polys = np.full((welded.shape[0], 4), -1, dtype=np.int64)
    polys[is_quad] = welded[is_quad]
    polys[is_tri, :3] = tri
    keep = is_quad | is_tri
    # Renumber the surviving representatives 0..V-1.
    kept = polys[keep]
    used = np.unique(kept[kept >= 0])
    renum = np.full(inverse.size, -1, dtype=np.int64)
    renum[used] = np.arange(used.size)
    out = np.where(kept >= 0, renum[np.maximum(kept, 0)], -1)
    rep = first[used]
    return Tessellation(element=el[rep], xi=xi[rep], polygons=out, face=face_of[keep])
