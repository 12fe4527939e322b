"""Topology of a control mesh: spokes, lines, ordinary and extraordinary nodes, the exterior.

``../shared/docs/hermite-subdivision.md`` §2.2. A node is *ordinary* when its spokes (incident
edges) split into D lines (pairs of opposite spokes, or single spokes) such that every incident
element uses exactly one spoke of each line. The lines are found without any search: where
two elements share a face (an edge in 2D) through the node, the two spokes that leave that
face are opposite, so they belong to one line. A union–find over the directed spokes with
those links gives candidate lines; the node is ordinary iff there are exactly D of them, none
has more than two spokes, and no element has two spokes in one line. Everything is vectorised
over the whole mesh (min-label propagation with pointer jumping).

Cells are in tensor order (xi1 fastest): quads ``(c00, c10, c01, c11)``, hexes as in the
heart-mesh document. At local corner ``c`` the spoke along axis ``i`` goes to corner ``c ^ 2**i``;
the element derivative d/dxi_i points along that spoke when bit i of c is 0, against it otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..numerics.topology import FACE_LOCAL_NODES, FACE_NORMAL_SIGN
from .keys import lookup_rows, quad_sides, sorted_rows, unique_rows

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

# local "facets" (faces of a hex, edges of a quad) numbered 2 * axis + side, tensor-ordered corners
QUAD_SIDES = np.array([[0, 2], [1, 3], [0, 1], [2, 3]], dtype=np.int64)


def facets(dim: int) -> IntArray:
    """Local corners of each codimension-1 facet ``2 * axis + side``: (2D, 2) or (6, 4)."""
    return QUAD_SIDES if dim == 2 else FACE_LOCAL_NODES


@dataclass(frozen=True)
class Lines:
    """Spokes and lines of every (element, corner) of a mesh.

    Attributes
    ----------
    edges : ndarray of int, shape (n_e, 2)
        Distinct mesh edges, sorted pairs.
    spoke : ndarray of int, shape (E, 2**D, D)
        Edge id of the spoke of element e at corner c along local axis i.
    ordinary : ndarray of bool, shape (N,)
        False for extraordinary nodes (and nodes in no element).
    line : ndarray of int, shape (E, 2**D, D)
        Line (global direction 0..D-1) of that spoke at an ordinary node; -1 at extraordinary nodes.
    sign : ndarray of float, shape (E, 2**D, D)
        sigma: +1 when the element derivative along axis i points along +s_line, -1 otherwise.
    edge_cells : ndarray of int, shape (n_e,)
        Number of elements containing each edge.
    """

    edges: IntArray
    spoke: IntArray
    ordinary: BoolArray
    line: IntArray
    sign: NDArray[np.float64]
    edge_cells: IntArray


def element_lines(cells: IntArray, n_nodes: int) -> Lines:
    """Classify the nodes of a quad (D=2) or hex (D=3) mesh; see the module docstring."""
    c = np.asarray(cells, dtype=np.int64)
    E, nc = c.shape
    dim = 2 if nc == 4 else 3
    corner = np.arange(nc)
    nbr = corner[:, None] ^ (1 << np.arange(dim))[None, :]  # (2^D, D)
    a = np.broadcast_to(c[:, :, None], (E, nc, dim))
    b = c[:, nbr]  # (E, 2^D, D)
    pairs = np.stack([a, b], axis=-1).reshape(-1, 2)
    first, inverse, counts = unique_rows(sorted_rows(pairs))
    edges = sorted_rows(pairs[first])
    spoke = inverse.reshape(E, nc, dim)
    edge_cells = counts // 2  # each element lists each of its edges from both ends
    # directed spoke id: 2 * edge + (origin is the larger end)
    dspoke = 2 * spoke + (a > b)
    n_ds = 2 * edges.shape[0]

    # links: spokes leaving a shared facet, at each of its corners
    fl = facets(dim)
    fn = c[:, fl]  # (E, 2D, k)
    _, f_inv, f_cnt = unique_rows(sorted_rows(fn.reshape(-1, fl.shape[1])))
    order = np.argsort(f_inv, kind="stable")
    inv_sorted = f_inv[order]
    shared = np.flatnonzero(f_cnt == 2)
    starts = np.searchsorted(inv_sorted, shared)
    g1, g2 = order[starts], order[starts + 1]  # flat (element * 2D + facet) indices
    e1, l1 = g1 // (2 * dim), g1 % (2 * dim)
    e2, l2 = g2 // (2 * dim), g2 % (2 * dim)
    links = []
    for k in range(fl.shape[1]):
        c1 = fl[l1, k]
        node = c[e1, c1]
        c2 = np.argmax(c[e2] == node[:, None], axis=1)
        links.append(np.stack([dspoke[e1, c1, l1 // 2], dspoke[e2, c2, l2 // 2]], axis=1))
    link = np.vstack(links) if links else np.zeros((0, 2), dtype=np.int64)
    label = _components(n_ds, link)

    # node tests
    origin = edges[np.arange(n_ds) // 2, np.arange(n_ds) % 2]
    used = np.zeros(n_ds, dtype=bool)
    used[dspoke.reshape(-1)] = True
    size = np.bincount(label[used], minlength=n_ds)
    node_lab = np.unique(np.stack([origin[used], label[used]], axis=1), axis=0)
    n_lines = np.bincount(node_lab[:, 0], minlength=n_nodes)
    lab = label[dspoke]  # (E, 2^D, D)
    distinct = np.ones((E, nc), dtype=bool)
    for i in range(dim):
        for j in range(i + 1, dim):
            distinct &= lab[:, :, i] != lab[:, :, j]
    ok = n_lines == dim
    big = np.flatnonzero(size > 2)
    ok[origin[np.isin(label, big) & used]] = False
    bad_el = ~distinct
    ok[c[bad_el]] = False
    ok[np.bincount(c.reshape(-1), minlength=n_nodes) == 0] = False

    # line numbering and orientation from each node's reference incidence (lowest element)
    flat_nodes = c.reshape(-1)
    o = np.argsort(flat_nodes, kind="stable")
    present = np.bincount(flat_nodes, minlength=n_nodes) > 0
    ref = o[np.searchsorted(flat_nodes[o], np.arange(n_nodes))[present]]
    re, rc = ref // nc, ref % nc
    lab2k = np.full(n_ds, -1, dtype=np.int64)
    ref_spoke = np.full(n_ds, -1, dtype=np.int64)
    ref_sign = np.zeros(n_ds)
    for i in range(dim):
        lab_i = lab[re, rc, i]
        lab2k[lab_i] = i
        ref_spoke[lab_i] = dspoke[re, rc, i]
        ref_sign[lab_i] = np.where((rc >> i) & 1, -1.0, 1.0)
    line = lab2k[lab]
    orient = np.where(dspoke == ref_spoke[lab], ref_sign[lab], -ref_sign[lab])
    toward = np.where((corner[None, :, None] >> np.arange(dim)[None, None, :]) & 1, -1.0, 1.0)
    sign = orient * toward
    at_ev = ~ok[c]
    line = np.where(at_ev[:, :, None], -1, line)
    sign = np.where(at_ev[:, :, None], 0.0, sign)
    return Lines(edges=edges, spoke=spoke, ordinary=ok, line=line, sign=sign, edge_cells=edge_cells)


def _components(n: int, link: IntArray) -> IntArray:
    """Smallest member of each connected component, for every item, shape (n,)."""
    label = np.arange(n, dtype=np.int64)
    if link.size == 0:
        return label
    a, b = link[:, 0], link[:, 1]
    while True:
        m = np.minimum(label[a], label[b])
        before = label.copy()
        np.minimum.at(label, a, m)
        np.minimum.at(label, b, m)
        label = label[label]
        if np.array_equal(label, before):
            return label


@dataclass(frozen=True)
class Exterior:
    """The exterior quad surface of a hex mesh (or the quad mesh itself), oriented outward.

    Attributes
    ----------
    faces : ndarray of int, shape (k, 2)
        (element, local face) for hexes; (element, -1) for a quad mesh.
    quads : ndarray of int, shape (k, 4)
        Global nodes in tensor order with ``x_s x x_t`` outward.
    corner_index : ndarray of int, shape (k, 4)
        Local corner (in the element) of each quad corner.
    ridges : ndarray of int, shape (r, 2)
        Exterior edges used by a number of hexes other than 2 (convex or concave feature edges).
    """

    faces: IntArray
    quads: IntArray
    corner_index: IntArray
    ridges: IntArray


def exterior(cells: IntArray, lines: Lines | None = None) -> Exterior:
    """Outward exterior surface of a hex mesh, or the identity surface of a quad mesh."""
    c = np.asarray(cells, dtype=np.int64)
    if c.shape[1] == 4:
        idx = np.tile(np.arange(4), (c.shape[0], 1))
        return Exterior(
            faces=np.stack([np.arange(c.shape[0]), -np.ones(c.shape[0], np.int64)], 1),
            quads=c.copy(),
            corner_index=idx,
            ridges=np.zeros((0, 2), dtype=np.int64),
        )
    fn = c[:, FACE_LOCAL_NODES].reshape(-1, 4)
    _, inv, cnt = unique_rows(sorted_rows(fn))
    ext = np.flatnonzero(cnt[inv] == 1)
    el, lf = ext // 6, ext % 6
    local = FACE_LOCAL_NODES[lf]
    flip = FACE_NORMAL_SIGN[lf] < 0
    local = np.where(flip[:, None], local[:, [0, 2, 1, 3]], local)
    quads = c[el[:, None], local]
    ridges = np.zeros((0, 2), dtype=np.int64)
    if lines is not None:
        sides = quad_sides(quads)
        f, _, _ = unique_rows(sorted_rows(sides))
        ext_edges = sorted_rows(sides[f])
        hit = lookup_rows(lines.edges, ext_edges)
        ridges = ext_edges[lines.edge_cells[hit] != 2]
    return Exterior(
        faces=np.stack([el, lf], axis=1).astype(np.int64), quads=quads, corner_index=local, ridges=ridges
    )
