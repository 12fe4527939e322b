"""Regularisation of a linearly refined hex lattice before the derivative fit (§3.5 V1 step 4).

``../shared/docs/hermite-subdivision.md`` §3.5, V1 step 4 [S: HexBlender ``regularize_elements``
for the idea, after Zhang et al.'s geometric-flow smoothing; E: the weights; own code].

V1's interior is linear plus a smoothed surface displacement, so where a wall is thin compared
with its curvature (the N = 2 shell: 45° per element, wall 0.1 thick) a middle node layer's new
points sit on chords, near the curved surface layer next to them, and squash or fold the cells
between (measured: V1 folds 672 of the 3072 level-2 cells of the 3-layer N = 2 shell). Each sweep
moves every free point a fraction ``relax`` of the way to a weighted mean of its lattice
neighbours (the 6 points one lattice step away; their mean is the centroid of the neighbouring
cells' centroids on a regular lattice):

    x_i <- x_i + relax (sum_j w_ij x_j / sum_j w_ij - x_i),   w_ij = 1 / h_ij^2,

with ``h_ij`` the length of the *control* hex's edges along the link's axis (mean of its four).
Why these weights [E]: with equal weights (or cell centroids weighted by volume, as Zhang et al.)
a point of a thin curved wall is pulled inward by the sagitta of its long tangential links as
much as it is held by its short transmural ones, and the wall collapses onto its chords
(measured: min scaled Jacobian of the N = 2 shell from 0.38 to -0.99 in 5 sweeps). Weighting
by the control metric makes every direction count per unit length, so the transmural direction
dominates where it is short, and the points of a column go to an even spacing between its
fixed surface ends (the control mesh, unlike the V1 points, is not folded, so it gives the
metric; the weights stay fixed, so each sweep is a convex combination and cannot diverge).

Where it acts [E]: only in the control hexes with a cell of poor linear quality (min corner
scaled Jacobian below 0.5) and their node-neighbour hexes, whole hexes at a time (a moving region
that ends inside a hex leaves a kink in its lattice that the fit amplifies: measured -0.95 with
a 4-point-ring region on the N = 2 shell). Run to convergence everywhere, the weighted mean also
pulls a flat V1 core (the ball's, which V1 places exactly) towards the curved sphere around it,
and the fit turns the resulting wiggles between fixed control nodes into worse elements
(measured on the 3 x 3 x 3 ball: 0.68 to 0.44 after 20 global sweeps), whereas every lattice
in the test set without a cell below 0.5 already fits well (min 0.58 linear, 0.65 Hermite).

Fixed: control nodes (interpolation, T7), points placed by the layered scheme (V2 blocks of the
hybrid) and, by default, every exterior point, so the exterior stays exactly the surface scheme's.
With ``slide_surface`` exterior points move in the tangent plane of the exterior at their initial
position (the mean normal of their exterior quads), as §3.5 step 4 says (points on feature curves
and open boundaries stay). That is off by default [E] because the fit samples the surface at
nominal xi = 0, 1/4, 3/4, 1, so sliding the samples reparametrises the surface the Hermite faces
interpolate: measured on the 3-layer N = 2 shell, the derived surface's radial error goes from
3.4e-3 to 9.6e-3 for a min scaled Jacobian of 0.961 instead of 0.941.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .keys import quad_sides, scatter_add, sorted_rows, unique_rows, unit
from .lattice import lattice_cells

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def lattice_links(P: FloatArray, lattice: IntArray) -> tuple[IntArray, FloatArray]:
    """Distinct lattice edges and their weights (see the module docstring).

    Parameters
    ----------
    P : ndarray, shape (n, 3)
        Points; only the control nodes (the lattice corners) are used.
    lattice : ndarray of int, shape (E, m, m, m)
        Every control hex's lattice, axes (e, i1, i2, i3).

    Returns
    -------
    links : ndarray of int, shape (k, 2)
        Sorted point pairs.
    weights : ndarray of float, shape (k,)
        ``1 / h**2``, ``h`` the mean length of the control hex's four edges along the link's axis,
        averaged over the hexes that share the link.
    """
    lat = np.asarray(lattice, dtype=np.int64)
    m = lat.shape[1]
    ends = (0, m - 1)
    pairs, wts = [], []
    for a in range(3):
        lo = [slice(None)] * 4
        hi = [slice(None)] * 4
        lo[a + 1], hi[a + 1] = slice(0, -1), slice(1, None)
        pairs.append(
            np.stack(
                [lat[tuple(lo)].reshape(lat.shape[0], -1), lat[tuple(hi)].reshape(lat.shape[0], -1)], axis=-1
            )
        )
        # the control hex's four edges along axis a: corners at both ends of the lattice
        c0: list[slice | list[int]] = [slice(None)] * 4
        c1: list[slice | list[int]] = [slice(None)] * 4
        for d in range(3):
            c0[d + 1] = c1[d + 1] = list(ends)
        c0[a + 1], c1[a + 1] = [0], [m - 1]
        h = np.linalg.norm(P[lat[tuple(c1)]] - P[lat[tuple(c0)]], axis=-1)
        h = h.reshape(lat.shape[0], -1).mean(axis=1)
        w = 1.0 / np.maximum(h, np.finfo(float).tiny) ** 2
        wts.append(np.broadcast_to(w[:, None], pairs[-1].shape[:2]))
    allp = sorted_rows(np.concatenate([p.reshape(-1, 2) for p in pairs]))
    allw = np.concatenate([w.reshape(-1) for w in wts])
    first, inv, cnt = unique_rows(allp)
    return allp[first], np.bincount(inv, weights=allw, minlength=first.size) / cnt


def exterior_normals(P: FloatArray, quads: IntArray) -> FloatArray:
    """Unit area-weighted vertex normals of an exterior quad surface (zero off it), shape (n, 3)."""
    q = P[quads]  # tensor order (c00, c10, c01, c11): diagonals c11 - c00 and c01 - c10
    n = np.cross(q[:, 3] - q[:, 0], q[:, 2] - q[:, 1])
    return unit(scatter_add(quads.reshape(-1), np.repeat(n, 4, axis=0), P.shape[0]))


def cell_quality(P: FloatArray, cells: IntArray) -> FloatArray:
    """Min over the 8 corners of the scaled Jacobian of each linear hex (1 for a cube), shape (C,)."""
    X = P[cells]
    q = np.full(cells.shape[0], np.inf)
    for c in range(8):
        e = []
        for a in range(3):
            v = X[:, c ^ (1 << a)] - X[:, c]
            e.append(unit(-v if (c >> a) & 1 else v))
        q = np.minimum(q, np.einsum("ij,ij->i", e[0], np.cross(e[1], e[2])))
    return q


def regularise(
    P: FloatArray,
    lattice: IntArray,
    fixed: BoolArray,
    exterior_quads: IntArray,
    curves: IntArray,
    sweeps: int = 50,
    relax: float = 0.5,
    threshold: float = 0.5,
    rings: int = 1,
    slide_surface: bool = False,
) -> FloatArray:
    """Regularised copy of the points (see the module docstring).

    Parameters
    ----------
    P : ndarray, shape (n, 3)
        Points of the refined mesh.
    lattice : ndarray of int, shape (E, m, m, m)
        Every control hex's lattice.
    fixed : ndarray of bool, shape (n,)
        Points that must not move (control nodes, V2 points).
    exterior_quads : ndarray of int, shape (k, 4)
        Exterior quads of the refined mesh, tensor order.
    curves : ndarray of int, shape (c, 2)
        Feature edges of the refined mesh; their points stay.
    sweeps : int
    relax : float
        Fraction of the step taken per sweep, in (0, 1].
    threshold, rings : float, int
        Only the points of the control hexes with a cell whose :func:`cell_quality` is below
        ``threshold``, and of the hexes up to ``rings`` node-neighbours from them, move (a lattice
        without such a cell is returned unchanged).
    slide_surface : bool
        Let exterior points move in their tangent plane (§3.5 step 4 as written). Off by default:
        it reparametrises the surface the fit samples (see the module docstring).
    """
    if not 0.0 < relax <= 1.0:
        raise ValueError(f"relax must be in (0, 1], got {relax}")
    X = np.array(P, dtype=np.float64)
    n = X.shape[0]
    move = ~np.asarray(fixed, dtype=bool).copy()
    if curves.size:
        move[curves.reshape(-1)] = False
    on_surface = np.zeros(n, dtype=bool)
    normal = np.zeros_like(X)
    if exterior_quads.size and not slide_surface:
        move[exterior_quads.reshape(-1)] = False
    elif exterior_quads.size:
        on_surface[exterior_quads.reshape(-1)] = True
        # a point on an open boundary of the exterior surface has no tangent plane to slide in
        sides = sorted_rows(quad_sides(exterior_quads))
        _, inv, cnt = unique_rows(sides)
        move[sides[cnt[inv] != 2].reshape(-1)] = False
        normal = exterior_normals(X, exterior_quads)
    if not move.any() or sweeps <= 0:
        return X
    E = lattice.shape[0]
    bad = (cell_quality(X, lattice_cells(lattice)) < threshold).reshape(E, -1).any(axis=1)
    if not bad.any():
        return X
    corners = lattice[:, [0, -1]][:, :, [0, -1]][:, :, :, [0, -1]].reshape(E, 8)
    for _ in range(rings):  # whole control hexes: the fit must see one smoothing per element
        hit = np.zeros(n, dtype=bool)
        hit[corners[bad].reshape(-1)] = True
        bad = hit[corners].any(axis=1)
    near = np.zeros(n, dtype=bool)
    near[lattice[bad].reshape(-1)] = True
    move &= near
    links, w = lattice_links(X, lattice)
    den = np.bincount(links.reshape(-1), weights=np.repeat(w, 2), minlength=n)
    ok = move & (den > 0)
    s = on_surface & ok
    for _ in range(sweeps):
        num = scatter_add(links[:, 0], w[:, None] * X[links[:, 1]], n) + scatter_add(
            links[:, 1], w[:, None] * X[links[:, 0]], n
        )
        step = np.zeros_like(X)
        step[ok] = relax * (num[ok] / den[ok, None] - X[ok])
        step[s] -= np.einsum("ij,ij->i", step[s], normal[s])[:, None] * normal[s]
        X += step
    return X
