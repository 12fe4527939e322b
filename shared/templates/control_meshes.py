"""Control meshes of the test geometries of ``../shared/docs/hermite-subdivision.md`` §5.

Quad surfaces (for :func:`shared.subdivision.derive_surface`) and hex shells (for
:func:`shared.subdivision.derive`), all oriented so that ``x_s x x_t`` (and xi3) point outward:

* :func:`plane_grid` — an open n x m grid in the plane z = 0 (or a height field);
* :func:`torus_grid` — a doubly periodic grid (every vertex regular);
* :func:`cube_sphere` — the equiangular cube-sphere, N x N quads per face (8 valence-3 vertices);
* :func:`ico_quad_sphere` — each icosahedron triangle split into 3 quads (20 valence-3 and 12
  valence-5 vertices), refined ``level`` times linearly and re-projected;
* :func:`hemisphere` — the upper half of a cube-sphere (N even), open at the equator;
* :func:`thick_shell` — a cube-sphere shell with 2 or more node layers through the wall;
* :func:`cube_ball` — a solid ball (cube core + one wrapping layer): not layered, for V1.

Lengths are dimensionless here (a unit sphere); scale as needed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..subdivision.control_mesh import ControlMesh
from ..subdivision.keys import quad_sides, unique_rows

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _grid_quads(ni: int, nj: int, index) -> IntArray:  # type: ignore[no-untyped-def]
    return np.array(
        [
            [index(i, j), index(i + 1, j), index(i, j + 1), index(i + 1, j + 1)]
            for j in range(nj)
            for i in range(ni)
        ],
        dtype=np.int64,
    )


def plane_grid(n: int, m: int | None = None, height=None) -> ControlMesh:  # type: ignore[no-untyped-def]
    """Open grid on [0, 1] x [0, 1] with n x m quads; ``height(x, y)`` gives z (default 0)."""
    m = n if m is None else m
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, m + 1), indexing="ij")
    x, y = x.T.reshape(-1), y.T.reshape(-1)  # node i + (n+1) j
    z = np.zeros_like(x) if height is None else height(x, y)
    quads = _grid_quads(n, m, lambda i, j: i + (n + 1) * j)
    return ControlMesh(nodes=np.stack([x, y, z], 1), quads=quads).validated()


def torus_grid(n: int, values: FloatArray | None = None) -> ControlMesh:
    """Doubly periodic n x n grid; ``values`` (n*n, 3) are the node positions (default: a torus)."""
    idx = lambda i, j: (i % n) + n * (j % n)  # noqa: E731
    quads = _grid_quads(n, n, idx)
    if values is None:
        u, v = np.meshgrid(2 * np.pi * np.arange(n) / n, 2 * np.pi * np.arange(n) / n, indexing="ij")
        u, v = u.T.reshape(-1), v.T.reshape(-1)
        values = np.stack([(2 + np.cos(v)) * np.cos(u), (2 + np.cos(v)) * np.sin(u), np.sin(v)], 1)
    return ControlMesh(nodes=np.asarray(values, dtype=np.float64), quads=quads).validated()


def _merge(points: FloatArray, quads: IntArray, keys: IntArray) -> tuple[FloatArray, IntArray]:
    first, inverse, _ = unique_rows(keys)
    return points[first], inverse[quads]


def _cube_faces(N: int, rows: range | None = None) -> tuple[FloatArray, IntArray, IntArray]:
    """Cube grid points (integer coordinates in [-N, N]) and outward quads of the six faces."""
    pts, quads, base = [], [], 0
    for a in range(3):
        for sgn in (1, -1):
            b, c = (a + 1) % 3, (a + 2) % 3
            if sgn < 0:
                b, c = c, b
            ii, jj = np.meshgrid(np.arange(N + 1), np.arange(N + 1), indexing="ij")
            ii, jj = ii.T.reshape(-1), jj.T.reshape(-1)
            P = np.zeros((ii.size, 3), dtype=np.int64)
            P[:, a] = sgn * N
            P[:, b] = 2 * ii - N
            P[:, c] = 2 * jj - N
            q = base + _grid_quads(N, N, lambda i, j: i + (N + 1) * j)
            pts.append(P)
            quads.append(q)
            base += P.shape[0]
    return np.vstack(pts).astype(float), np.vstack(quads), np.vstack(pts)


def _equiangular(P: FloatArray, N: int) -> FloatArray:
    """Integer cube coordinates (-N..N) -> equiangular points on the unit sphere.

    The face coordinate s in [-1, 1] maps to tan(pi s / 4), so the nodes are equally spaced in
    angle along the face's centre lines. A plain normalised cube grid is not (18 deg vs 27 deg
    at N = 4), and the four-point rule turns that unevenness into a 6e-3 radial error.
    """
    C = np.tan(np.pi / 4 * P / N)
    return C / np.linalg.norm(C, axis=1, keepdims=True)


def cube_sphere(N: int, radius: float = 1.0) -> ControlMesh:
    """Unit cube-sphere with N x N quads per cube face (equiangular cube grid)."""
    P, q, keys = _cube_faces(N)
    P, q = _merge(P, q, keys + N)
    P = radius * _equiangular(P, N)
    return ControlMesh(nodes=P, quads=q, metadata={"geometry": "cube-sphere", "N": N}).validated()


def hemisphere(N: int) -> ControlMesh:
    """Upper half (z >= 0) of the N x N cube-sphere (N even): open at the equator, 4N boundary nodes."""
    if N % 2:
        raise ValueError("the hemisphere needs an even N")
    P, q, keys = _cube_faces(N)
    keep = np.all(keys[q][:, :, 2] >= 0, axis=1)
    q = q[keep]
    used = np.unique(q)
    remap = np.full(P.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    P, q, keys = P[used], remap[q], keys[used]
    P, q = _merge(P, q, keys + N)
    P = _equiangular(P, N)
    return ControlMesh(nodes=P, quads=q, metadata={"geometry": "hemisphere", "N": N}).validated()


def _icosahedron() -> tuple[FloatArray, IntArray]:
    t = (1 + 5**0.5) / 2
    V = np.array(
        [
            [-1, t, 0],
            [1, t, 0],
            [-1, -t, 0],
            [1, -t, 0],
            [0, -1, t],
            [0, 1, t],
            [0, -1, -t],
            [0, 1, -t],
            [t, 0, -1],
            [t, 0, 1],
            [-t, 0, -1],
            [-t, 0, 1],
        ],
        dtype=float,
    )
    F = np.array(
        [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ],
        dtype=np.int64,
    )
    return V / np.linalg.norm(V, axis=1, keepdims=True), F


def _split_quads(P: FloatArray, q: IntArray) -> tuple[FloatArray, IntArray]:
    """Linear 1 -> 4 split of tensor-order quads (new points not projected)."""
    e = quad_sides(q)
    first, inv, _ = unique_rows(np.sort(e, axis=1))
    mids = P[e[first]].mean(axis=1)
    eid = P.shape[0] + inv.reshape(-1, 4)  # cyclic sides 01, 13, 32, 20 in tensor terms
    fid = P.shape[0] + len(first) + np.arange(q.shape[0])
    P2 = np.vstack([P, mids, P[q].mean(axis=1)])
    c00, c10, c01, c11 = q.T
    e_b, e_r, e_t, e_l = eid.T  # bottom (00-10), right (10-11), top (11-01), left (01-00)
    quads = np.concatenate(
        [
            np.stack([c00, e_b, e_l, fid], 1),
            np.stack([e_b, c10, fid, e_r], 1),
            np.stack([e_l, fid, c01, e_t], 1),
            np.stack([fid, e_r, e_t, c11], 1),
        ]
    )
    return P2, quads


def ico_quad_sphere(level: int = 0, axes: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> ControlMesh:
    """Icosahedron-derived quad sphere (60 quads at level 0), on the ellipsoid with ``axes``."""
    V, F = _icosahedron()
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    first, inv, _ = unique_rows(e)
    n_v, n_e = V.shape[0], len(first)
    mid = n_v + inv.reshape(3, -1).T  # (20, 3): edges AB, BC, CA
    cen = n_v + n_e + np.arange(F.shape[0])
    P = np.vstack([V, V[e[first]].mean(axis=1), V[F].mean(axis=1)])
    A, B, C = F.T
    ab, bc, ca = mid.T
    cyc = np.concatenate(
        [np.stack([A, ab, cen, ca], 1), np.stack([B, bc, cen, ab], 1), np.stack([C, ca, cen, bc], 1)]
    )
    q = cyc[:, [0, 1, 3, 2]]
    P = P / np.linalg.norm(P, axis=1, keepdims=True)
    for _ in range(level):
        P, q = _split_quads(P, q)
        P = P / np.linalg.norm(P, axis=1, keepdims=True)
    P = P * np.asarray(axes, dtype=float)[None, :]
    return ControlMesh(
        nodes=P, quads=q, metadata={"geometry": "ico-quad-sphere", "level": level, "axes": list(axes)}
    ).validated()


def thick_shell(N: int, layers: int = 2, inner: float = 0.8, outer: float = 1.0) -> ControlMesh:
    """Cube-sphere shell: ``layers`` node layers from radius ``inner`` to ``outer`` (hexes, xi3 outward).

    Face sets ``inner`` (xi3 = 0) and ``outer`` (xi3 = 1), cavity ``inner``.
    """
    if layers < 2:
        raise ValueError("a shell needs at least 2 node layers")
    S = cube_sphere(N)
    n = S.n_nodes
    radii = np.linspace(inner, outer, layers)
    P = np.vstack([r * S.nodes for r in radii])
    hexes = np.vstack([np.hstack([S.quads + k * n, S.quads + (k + 1) * n]) for k in range(layers - 1)])
    F = S.quads.shape[0]
    inner_f = np.stack([np.arange(F), np.full(F, 4)], 1)
    outer_f = np.stack([np.arange(F) + (layers - 2) * F, np.full(F, 5)], 1)
    return ControlMesh(
        nodes=P,
        hexes=hexes,
        face_sets={"inner": inner_f, "outer": outer_f},
        cavities={"inner": "inner"},
        metadata={"geometry": "thick-shell", "N": N, "layers": layers},
    ).validated()


def cube_ball(N: int, inner: float = 0.45, shell_layers: int = 2) -> ControlMesh:
    """Solid unit ball: an N^3 grid cube (half-width ``inner``) wrapped by one layer of hexes to the sphere.

    Not layered (the central cube has no radial direction), so it exercises the linear scheme
    V1; the inner cube's 8 corners are interior extraordinary nodes (4 hexes each).
    Face set ``outer`` (xi3 = 1 of the wrapping hexes). ``shell_layers`` > 2 makes the wrapper a
    thick shell of that many node layers (radii spaced linearly from the cube's surface to the
    sphere): a layered wall glued to a non-layered core, the test case of the hybrid scheme.
    """
    if shell_layers < 2:
        raise ValueError("the wrapping shell needs at least 2 node layers")
    ii = np.arange(N + 1)
    I, J, K = np.meshgrid(ii, ii, ii, indexing="ij")
    grid = np.stack([I.T.reshape(-1), J.T.reshape(-1), K.T.reshape(-1)], 1)  # node i + (N+1) j + (N+1)^2 k
    keys_in = 2 * grid - N
    P_in = inner * keys_in / N
    n1 = N + 1
    cube_hexes = np.array(
        [
            [
                i + n1 * j + n1 * n1 * k + o
                for o in (0, 1, n1, n1 + 1, n1 * n1, n1 * n1 + 1, n1 * n1 + n1, n1 * n1 + n1 + 1)
            ]
            for k in range(N)
            for j in range(N)
            for i in range(N)
        ],
        dtype=np.int64,
    )
    _, qc, keys_c = _cube_faces(N)
    first, inv, _ = unique_rows(keys_c + N)
    keys_out = keys_c[first]
    q_out = inv[qc]
    P_out = _equiangular(keys_out.astype(float), N)
    code_in = {tuple(k): n for n, k in enumerate(keys_in.tolist())}
    inner_of = np.array([code_in[tuple(k)] for k in keys_out.tolist()], dtype=np.int64)
    base = P_in.shape[0]
    n_out = P_out.shape[0]
    layers = [P_in[inner_of] + t * (P_out - P_in[inner_of]) for t in np.linspace(0, 1, shell_layers)[1:]]
    ids = [inner_of] + [base + k * n_out + np.arange(n_out) for k in range(shell_layers - 1)]
    shell = np.vstack([np.hstack([ids[k][q_out], ids[k + 1][q_out]]) for k in range(shell_layers - 1)])
    F = q_out.shape[0]
    hexes = np.vstack([cube_hexes, shell])
    outer_faces = np.stack([hexes.shape[0] - F + np.arange(F), np.full(F, 5)], 1)
    return ControlMesh(
        nodes=np.vstack([P_in, *layers]),
        hexes=hexes,
        face_sets={"outer": outer_faces},
        metadata={"geometry": "cube-ball", "N": N, "shell_layers": shell_layers},
    ).validated()
