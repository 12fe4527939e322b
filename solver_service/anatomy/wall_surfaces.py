"""The sides of a segmented wall: a closed triangle solid split into its inner and outer surface.

A segmentation's chamber wall (the HuBMAP heart's ventricles and atria) is a closed solid: its
surface is the endocardium (facing the cavity) and the epicardium (facing out) joined at the
orifices, and pieces lying against a neighbouring wall. :func:`wall_sides` labels each face

* ``CONTACT`` where its centroid lies within ``contact_mm`` of another solid's surface (a
  wall-to-wall interface: neither cavity nor outside),
* otherwise ``OUTER`` where its outward normal points the same way as the outward normal of the
  nearest plane of the solid's convex hull (the side a face looks to: an epicardial face looks
  out of the hull, an endocardial face across the cavity into the hull), else ``INNER``;
* an OUTER face more than ``see_depth_mm`` inside the hull whose outward ray meets the solid
  itself is INNER (a trabecula's side that faces the septum looks across the cavity);
* an OUTER face inside (or within ``contact_mm`` of) a ``covers`` solid is CONTACT too;
* then every edge-connected patch of one label smaller than ``min_patch`` of that label's faces
  takes the other label (trabeculae and small folds the hull test gets wrong are islands).

Exact on a thick spherical shell or cup (inner and outer faces; the test in
``tests/anatomy/test_hubmap_target.py``). The rest are the triangle tools the target needs: welding
(:func:`weld`), distances to a surface (:func:`surface_distance`), a vertex-clustering
decimation (:func:`cluster_decimate`) and a cavity volume (:func:`open_cavity_ml`).
Shapes: ``V`` (n, 3) float mm, ``T`` (m, 3) int, outward (counter-clockwise) triangles.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, cKDTree

from shared.modelling.surface_projection import closest_on_triangles

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
INNER, OUTER, CONTACT = 0, 1, 2


def weld(V: FloatArray, T: IntArray) -> tuple[FloatArray, IntArray]:
    """One vertex per position (glTF duplicates them at normal seams); degenerate faces dropped."""
    U, inverse = np.unique(V, axis=0, return_inverse=True)
    W = inverse.reshape(-1)[T]
    keep = (W[:, 0] != W[:, 1]) & (W[:, 1] != W[:, 2]) & (W[:, 0] != W[:, 2])
    return U, W[keep]


def face_frames(V: FloatArray, T: IntArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Centroids (m, 3), unit normals (m, 3) and areas (m,) of the triangles."""
    n = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    a = np.linalg.norm(n, axis=1)
    return V[T].mean(axis=1), n / np.maximum(a, 1e-300)[:, None], 0.5 * a


def surface_distance(
    P: FloatArray, V: FloatArray, T: IntArray, candidates: int = 8, signed: bool = False
) -> FloatArray:
    """Distance (p,) from each point to the surface, exact on the ``candidates`` triangles with the
    nearest centroids (enough where the triangles are small against the point's distance to
    other sheets of the surface, as in :mod:`shared.modelling.surface_projection`). ``signed``:
    negative where the point lies behind the closest triangle (inside a closed outward solid)."""
    k = min(candidates, T.shape[0])
    _, idx = cKDTree(V[T].mean(axis=1)).query(P, k)
    idx = idx.reshape(P.shape[0], k)
    q = closest_on_triangles(P[:, None, :], V[T[idx, 0]], V[T[idx, 1]], V[T[idx, 2]])
    d = np.linalg.norm(q - P[:, None, :], axis=2)
    j = np.argmin(d, axis=1)
    rows = np.arange(P.shape[0])
    if not signed:
        return d[rows, j]
    _, n, _ = face_frames(V, T)
    behind = np.einsum("ij,ij->i", P - q[rows, j], n[idx[rows, j]]) < 0
    return np.where(behind, -d[rows, j], d[rows, j])


def ray_hits(O: FloatArray, D: FloatArray, V: FloatArray, T: IntArray, t_min: float) -> NDArray[np.bool_]:
    """Whether the ray from each O along D (r, 3) meets a triangle at a distance > ``t_min``
    (Moller-Trumbore, every ray against every triangle, in chunks)."""
    A = V[T[:, 0]]
    E1, E2 = V[T[:, 1]] - A, V[T[:, 2]] - A
    hit = np.zeros(O.shape[0], dtype=bool)
    step = max(1, 2_000_000 // max(T.shape[0], 1))
    for s in range(0, O.shape[0], step):
        o, d = O[s : s + step, None, :], D[s : s + step, None, :]
        P = np.cross(d, E2[None])
        det = np.einsum("ijk,jk->ij", P, E1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            S = o - A[None]
            u = np.einsum("ijk,ijk->ij", S, P) * inv
            Q = np.cross(S, E1[None])
            v = np.einsum("ijk,ijk->ij", d, Q) * inv
            t = np.einsum("jk,ijk->ij", E2, Q) * inv
            ok = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > t_min)
        hit[s : s + step] = ok.any(axis=1)
    return hit


def face_patches(T: IntArray, mask: NDArray[np.bool_]) -> IntArray:
    """Edge-connected patch number (m,) of each masked face (-1 for the others)."""
    faces = np.flatnonzero(mask)
    edges = np.sort(np.concatenate([T[faces][:, [0, 1]], T[faces][:, [1, 2]], T[faces][:, [2, 0]]]), axis=1)
    owner = np.tile(np.arange(faces.size), 3)
    key = edges[:, 0] * (int(T.max()) + 1) + edges[:, 1]
    order = np.argsort(key, kind="stable")
    same = key[order][1:] == key[order][:-1]
    a, b = owner[order][:-1][same], owner[order][1:][same]
    graph = coo_matrix((np.ones(a.size), (a, b)), shape=(faces.size, faces.size))
    _, comp = connected_components(graph, directed=False)
    out = np.full(T.shape[0], -1, dtype=np.int64)
    out[faces] = comp
    return out


def wall_sides(
    V: FloatArray,
    T: IntArray,
    others: list[tuple[FloatArray, IntArray]] | None = None,
    contact_mm: float = 1.0,
    min_patch: float = 0.02,
    covers: list[tuple[FloatArray, IntArray]] | None = None,
    see_depth_mm: float = 3.0,
) -> IntArray:
    """Label each face of a closed wall solid INNER, OUTER or CONTACT (see the module docstring).

    Parameters
    ----------
    V, T : (n, 3) float mm, (m, 3) int
        The wall solid, outward triangles.
    others : list of (V, T)
        Neighbouring solids; a face within ``contact_mm`` of one is CONTACT.
    contact_mm : float
        Interface distance (mm): below the thinnest wall, above the segmentation's gaps.
    min_patch : float
        Patches of INNER (OUTER) faces smaller than this fraction of all INNER (OUTER) faces flip.
    see_depth_mm : float
        An OUTER face more than this (mm) inside the hull whose outward ray meets the solid
        itself is INNER (it looks across a cavity, not out).
    covers : list of (V, T)
        Solids that overlap the wall (the HuBMAP septum lies across both ventricles' septal
        parts): an OUTER face inside one, or within ``contact_mm`` of it, is CONTACT. Only OUTER
        faces: a cavity side lying on a cover's surface stays a cavity side.

    Returns
    -------
    (m,) int
    """
    c, n, _ = face_frames(V, T)
    hull = ConvexHull(V).equations  # rows (normal, offset): normal . x + offset <= 0 inside
    side = np.empty(T.shape[0])
    for s in range(0, T.shape[0], 4096):
        nearest = np.argmax(c[s : s + 4096] @ hull[:, :3].T + hull[:, 3], axis=1)
        side[s : s + 4096] = np.einsum("ij,ij->i", n[s : s + 4096], hull[nearest, :3])
    labels = np.where(side > 0, OUTER, INNER)
    # an OUTER face deep inside the hull that looks at the solid itself looks across a cavity (a
    # trabecula's or a papillary bulge's side facing the septum): INNER
    depth = -np.max(c @ hull[:, :3].T + hull[:, 3], axis=1) if T.shape[0] else np.zeros(0)
    deep = np.flatnonzero((labels == OUTER) & (depth > see_depth_mm))
    if deep.size:
        seen = ray_hits(c[deep], n[deep], V, T, t_min=0.5 * contact_mm)
        labels[deep[seen]] = INNER
    for Vo, To in others or []:
        labels[surface_distance(c, Vo, To) < contact_mm] = CONTACT
    for Vc, Tc in covers or []:
        near = surface_distance(c, Vc, Tc, signed=True) < contact_mm
        labels[near & (labels == OUTER)] = CONTACT
    for label, flip in ((INNER, OUTER), (OUTER, INNER)):
        patches = face_patches(T, labels == label)
        sizes = np.bincount(patches[patches >= 0])
        small = np.flatnonzero(sizes < min_patch * max(int(sizes.sum()), 1))
        labels[np.isin(patches, small) & (patches >= 0)] = flip
    return labels


def submesh(V: FloatArray, T: IntArray, mask: NDArray[np.bool_]) -> tuple[FloatArray, IntArray]:
    """The masked faces with only the vertices they use."""
    used, inverse = np.unique(T[mask], return_inverse=True)
    return V[used], inverse.reshape(-1, 3).astype(np.int64)


def cluster_decimate(V: FloatArray, T: IntArray, cell_mm: float) -> tuple[FloatArray, IntArray]:
    """Vertex clustering: one vertex (the mean) per ``cell_mm`` grid cell, collapsed and repeated
    triangles dropped, orientation kept. Vertices move by at most a cell diagonal; meant for
    one sheet at a time (two sheets closer than a cell would merge)."""
    key = np.floor(V / cell_mm).astype(np.int64)
    _, cell, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    cell = cell.reshape(-1)
    W = np.zeros((counts.size, 3))
    np.add.at(W, cell, V)
    W /= counts[:, None]
    R = cell[T]
    R = R[(R[:, 0] != R[:, 1]) & (R[:, 1] != R[:, 2]) & (R[:, 0] != R[:, 2])]
    _, first = np.unique(np.sort(R, axis=1), axis=0, return_index=True)
    return submesh(W, R[np.sort(first)], np.ones(first.size, dtype=bool))


def rim_vertices(T: IntArray) -> IntArray:
    """Indices of the vertices on an open rim (an edge used by one triangle)."""
    e = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    return np.unique(uniq[counts == 1])


def open_cavity_ml(V: FloatArray, T: IntArray) -> float:
    """Volume (mL) enclosed by a cavity surface closed by cones from its rims' centroid.

    The divergence theorem over the triangles and the lids; exact for a surface whose rims are
    planar loops around that centroid, an approximation (the cones' error) otherwise.
    """
    rim = rim_vertices(T)
    c = V[rim].mean(axis=0) if rim.size else V.mean(axis=0)
    a, b, d = V[T[:, 0]] - c, V[T[:, 1]] - c, V[T[:, 2]] - c
    return abs(float(np.einsum("ij,ij->i", a, np.cross(b, d)).sum())) / 6.0 / 1000.0
