"""One step of the Li–Ma–Bao interpolatory scheme on a quad mesh, as a sparse stencil.

``../shared/docs/hermite-subdivision.md`` §3.2–§3.3. The step is linear in the vertex
positions, so it is returned as a :class:`~.keys.Stencil` from old vertices to the new edge
points (rows ``0..n_edges-1``, in the order of :attr:`QuadRule.edges`) and face points (rows
``n_edges + f``, one per quad). Any array carried by the vertices can be refined with it: the
positions of one surface, of every node layer of a layered hex mesh at once (§3.5 V2), or the
identity (the local subdivision matrix of test T6).

Quads are given in tensor order ``(c00, c10, c01, c11)``; their orientation does not matter,
because the 1-ring of a vertex is ordered by walking across shared edges and every stencil
is mirror-symmetric. Rules, per §3.3:

* curve edges (open boundary, non-manifold, user creases, ridges) get the mean of the 1D
  estimates of their end points that are not breakpoints; the midpoint if there are none;
* other edges: mean of the edge estimates of their emitting (interior, off-curve) end points,
  else the midpoint; faces: mean of the face estimates of their emitting corners;
* a face with no emitting corner (every corner on a curve, e.g. a one-face-wide strip) gets
  the bilinear Coons point ``1/2 sum(edge points) - 1/4 sum(corners)`` [E], not HexBlender's
  centroid: with four-point curve edges on two opposite sides it equals the tensor product of
  the curve rule with the midpoint rule, the value the layered scheme gives the same face,
  and it keeps a strip's curvature that a centroid would flatten.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .keys import CYCLIC, Stencil, lookup_rows, quad_sides, sorted_rows, unique_rows
from .quad_rules import ALPHA, edge_weights, face_weights

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class QuadTopology:
    """Edges, curves and ordered 1-rings of a quad mesh.

    Attributes
    ----------
    quads : ndarray of int, shape (F, 4)
        Tensor order.
    edges : ndarray of int, shape (n_e, 2)
        Distinct edges, each sorted.
    face_edges : ndarray of int, shape (F, 4)
        Edge id of cyclic side ``i`` (corner ``cyc[i]`` to ``cyc[i+1]``).
    edge_faces : ndarray of int, shape (n_e, 2)
        The faces of each edge (-1 where an edge has one face).
    is_curve : ndarray of bool, shape (n_e,)
    on_curve, breakpoint, emitting : ndarray of bool, shape (V,)
    curve_neighbours : ndarray of int, shape (V, 2)
        The two curve neighbours of a curve vertex that is not a breakpoint (else -1).
    rings : dict
        Valence n -> (vertices (m,), e (m, n), d (m, n), faces (m, n), spokes (m, n)): the ordered
        1-ring ``F_j = (v, e_j, d_j, e_{j+1})`` of every emitting vertex.
    """

    quads: IntArray
    edges: IntArray
    face_edges: IntArray
    edge_faces: IntArray
    is_curve: NDArray[np.bool_]
    on_curve: NDArray[np.bool_]
    breakpoint: NDArray[np.bool_]
    emitting: NDArray[np.bool_]
    curve_neighbours: IntArray
    rings: dict[int, tuple[IntArray, IntArray, IntArray, IntArray, IntArray]]

    @property
    def valence(self) -> IntArray:
        """Number of faces at each vertex, shape (V,)."""
        return np.bincount(self.quads.reshape(-1), minlength=self.on_curve.shape[0])


def quad_topology(
    quads: ArrayLike, n_vertices: int, curve_edges: ArrayLike | None = None, corners: ArrayLike | None = None
) -> QuadTopology:
    """Analyse a quad mesh for the scheme.

    Parameters
    ----------
    quads : array_like of int, shape (F, 4)
        Tensor corner order.
    n_vertices : int
    curve_edges : array_like of int, shape (k, 2), optional
        Feature edges (creases, ridges) in addition to the open-boundary and non-manifold edges,
        which are always curves. Pairs that are not edges of the mesh are ignored.
    corners : array_like of int, optional
        Vertices that are breakpoints whatever their curve degree (user corners).
    """
    q = np.asarray(quads, dtype=np.int64).reshape(-1, 4)
    F = q.shape[0]
    cyc = q[:, CYCLIC]
    sides = quad_sides(q)
    first, inverse, counts = unique_rows(sorted_rows(sides))
    edges = sorted_rows(sides[first])
    face_edges = inverse.reshape(F, 4)
    n_e = edges.shape[0]
    # the (up to) two faces of each edge
    owner = np.repeat(np.arange(F), 4)
    order = np.argsort(inverse, kind="stable")
    starts = np.searchsorted(inverse[order], np.arange(n_e))
    edge_faces = np.full((n_e, 2), -1, dtype=np.int64)
    edge_faces[:, 0] = owner[order[starts]]
    two = counts >= 2
    edge_faces[two, 1] = owner[order[starts[two] + 1]]

    is_curve = counts != 2
    if curve_edges is not None and np.size(curve_edges):
        hit = lookup_rows(edges, sorted_rows(np.asarray(curve_edges).reshape(-1, 2)))
        is_curve[hit[hit >= 0]] = True
    V = int(n_vertices)
    nface = np.bincount(q.reshape(-1), minlength=V)
    cur = edges[is_curve]
    curve_deg = np.bincount(cur.reshape(-1), minlength=V)
    on_curve = curve_deg > 0
    breakpoint = on_curve & ((curve_deg != 2) | (nface == 1))
    if corners is not None and np.size(corners):
        c = np.asarray(corners, dtype=np.int64).reshape(-1)
        breakpoint[c[on_curve[c]]] = True
    # curve neighbours of the regular curve vertices
    nbr = np.full((V, 2), -1, dtype=np.int64)
    ends = np.concatenate([cur[:, 0], cur[:, 1]])
    others = np.concatenate([cur[:, 1], cur[:, 0]])
    o = np.argsort(ends, kind="stable")
    ends, others = ends[o], others[o]
    reg = (curve_deg == 2)[ends]
    e2, o2 = ends[reg], others[reg]
    nbr[e2[0::2], 0] = o2[0::2]
    nbr[e2[1::2], 1] = o2[1::2]

    used = nface > 0
    emitting = used & ~on_curve
    rings, closed = _rings(cyc, face_edges, edge_faces, np.flatnonzero(emitting), nface)
    emitting[~closed] = False  # a vertex whose faces do not close into one fan emits nothing
    return QuadTopology(
        quads=q,
        edges=edges,
        face_edges=face_edges,
        edge_faces=edge_faces,
        is_curve=is_curve,
        on_curve=on_curve,
        breakpoint=breakpoint,
        emitting=emitting,
        curve_neighbours=nbr,
        rings=rings,
    )


def _rings(
    cyc: IntArray, face_edges: IntArray, edge_faces: IntArray, verts: IntArray, nface: IntArray
) -> tuple[dict[int, tuple[IntArray, IntArray, IntArray, IntArray, IntArray]], NDArray[np.bool_]]:
    """Order the fans of interior vertices by walking across shared edges, per valence."""
    V = nface.shape[0]
    closed = np.ones(V, dtype=bool)
    # first face of every vertex
    flat = cyc.reshape(-1)
    o = np.argsort(flat, kind="stable")
    firstpos = o[np.searchsorted(flat[o], verts)]
    rings: dict[int, tuple[IntArray, IntArray, IntArray, IntArray, IntArray]] = {}
    for n in np.unique(nface[verts]):
        n = int(n)
        v = verts[nface[verts] == n]
        pos = firstpos[nface[verts] == n]
        f = pos // 4
        i = pos % 4
        m = v.shape[0]
        E = np.empty((m, n), dtype=np.int64)
        D = np.empty((m, n), dtype=np.int64)
        Fc = np.empty((m, n), dtype=np.int64)
        S = np.empty((m, n), dtype=np.int64)
        ok = np.full(m, n >= 3)
        E[:, 0] = cyc[f, (i + 1) % 4]
        D[:, 0] = cyc[f, (i + 2) % 4]
        Fc[:, 0] = f
        S[:, 0] = face_edges[f, i]
        nxt = cyc[f, (i + 3) % 4]
        spoke = face_edges[f, (i + 3) % 4]
        for j in range(1, n):
            E[:, j] = nxt
            ef = edge_faces[spoke]
            g = np.where(ef[:, 0] == f, ef[:, 1], ef[:, 0])
            ok &= g >= 0
            g = np.maximum(g, 0)
            gi = np.argmax(cyc[g] == v[:, None], axis=1)
            a, b = cyc[g, (gi + 1) % 4], cyc[g, (gi + 3) % 4]
            other = np.where(a == nxt, b, a)
            S[:, j] = spoke
            spoke = np.where(a == nxt, face_edges[g, (gi + 3) % 4], face_edges[g, gi])
            D[:, j] = cyc[g, (gi + 2) % 4]
            Fc[:, j] = g
            f, nxt = g, other
        ok &= nxt == E[:, 0]
        closed[v[~ok]] = False
        if np.any(ok):
            rings[n] = (v[ok], E[ok], D[ok], Fc[ok], S[ok])
    return rings, closed


@dataclass(frozen=True)
class QuadRule:
    """The refinement stencil of one quad mesh.

    ``stencil.apply(values)`` gives the new edge points (rows ``0..len(edges)-1``) then the new
    face points (one per quad, in the input order).
    """

    topology: QuadTopology
    stencil: Stencil

    @property
    def edges(self) -> IntArray:
        return self.topology.edges


def quad_rule(topo: QuadTopology) -> QuadRule:
    """Assemble the stencil of §3.2–§3.3 for a mesh analysed by :func:`quad_topology`."""
    n_e, F = topo.edges.shape[0], topo.quads.shape[0]
    rows, cols, wts, est_rows = [], [], [], []

    def add(r: IntArray, c: IntArray, w: ArrayLike) -> None:
        r, c, w = np.broadcast_arrays(r, c, np.asarray(w, dtype=np.float64))
        rows.append(r.reshape(-1))
        cols.append(c.reshape(-1))
        wts.append(w.reshape(-1))

    for n, (v, E, D, Fc, S) in topo.rings.items():
        idx = (np.arange(n)[:, None] + np.arange(n)[None, :]) % n  # idx[k, j] = k + j
        wv, we = edge_weights(n)
        add(S, v[:, None], wv)
        add(S[:, :, None], E[:, idx], we[None, None, :])
        est_rows.append(S.reshape(-1))
        fv, beta, gamma = face_weights(n)
        add(n_e + Fc, v[:, None], fv)
        add(n_e + Fc[:, :, None], E[:, idx], beta[None, None, :])
        add(n_e + Fc[:, :, None], D[:, idx], gamma[None, None, :])
        est_rows.append((n_e + Fc).reshape(-1))

    # 1D estimates on curve edges from their non-breakpoint ends
    ce = np.flatnonzero(topo.is_curve)
    a0, a1, a2 = ALPHA
    for me, other in ((topo.edges[ce, 0], topo.edges[ce, 1]), (topo.edges[ce, 1], topo.edges[ce, 0])):
        emit = topo.on_curve[me] & ~topo.breakpoint[me]
        r, p0, p1 = ce[emit], me[emit], other[emit]
        nb = topo.curve_neighbours[p0]
        pm = np.where(nb[:, 0] == p1, nb[:, 1], nb[:, 0])
        add(r[:, None], np.stack([pm, p0, p1], axis=1), np.array([a0, a1, a2])[None, :])
        est_rows.append(r)

    n_rows = n_e + F
    count = np.bincount(np.concatenate(est_rows) if est_rows else np.zeros(0, np.int64), minlength=n_rows)
    r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    w = np.concatenate(wts) if wts else np.zeros(0)
    keep = count[r] > 0
    r, c, w = r[keep], c[keep], w[keep] / count[r[keep]]
    parts = [(r, c, w)]
    # midpoints of edges that received no estimate
    lone = np.flatnonzero(count[:n_e] == 0)
    parts.append((lone[:, None], topo.edges[lone], 0.5))
    # Coons points of faces that received none: 1/2 (edge points) - 1/4 (corners)
    bare = np.flatnonzero(count[n_e:] == 0)
    if bare.size:
        edge_st = Stencil.concatenate(parts, n_e)
        o = np.argsort(edge_st.rows, kind="stable")
        er, ec, ew = edge_st.rows[o], edge_st.cols[o], edge_st.weights[o]
        bounds = np.searchsorted(er, np.arange(n_e + 1))
        fr, fc_, fw = [], [], []
        for side in range(4):
            eid = topo.face_edges[bare, side]
            lo, hi = bounds[eid], bounds[eid + 1]
            lens = hi - lo
            rep = np.repeat(np.arange(bare.size), lens)
            take = np.repeat(lo - np.cumsum(np.concatenate([[0], lens[:-1]])), lens) + np.arange(lens.sum())
            fr.append(n_e + bare[rep])
            fc_.append(ec[take])
            fw.append(0.5 * ew[take])
        parts.append((np.concatenate(fr), np.concatenate(fc_), np.concatenate(fw)))
        parts.append(((n_e + bare)[:, None], topo.quads[bare], -0.25))
    return QuadRule(topology=topo, stencil=Stencil.concatenate(parts, n_rows))
