"""A loop cut through hexahedra: Blender's Loop Cut on a surface, propagated through the wall.

Blender's Loop Cut (``mesh.loopcut_slide``) on a hex wall's outer surface splits only the
surface quads of one edge ring: a new vertex lands on each old edge it crosses (the old edge is
replaced by ``a - w - b``), while the transmural and inner edges of the same cells stay whole, so
those cells no longer close into cubes. This module finishes the cut in 3-D, the way an edge
ring runs through a hex mesh:

* **detect** — an old cell edge ``(a, b)`` that is no longer a mesh edge but is joined by a chain
  of *new* vertices ``a - w1 - … - wk - b`` (k = the loop cut's "number of cuts") is cut at the
  chain's vertices, at chord-length parameters ``t`` along the chain;
* **propagate** — the four parallel edges of a cell's axis are one class; classes that share an
  edge are one *sheet* (the dual sheet of the hex mesh, "the ring of cells"). A sheet with a
  cut edge is cut everywhere, on every edge of the sheet, with the same number of cuts; where
  an edge has no cut vertex its parameters are the mean of those of its already-cut parallel
  neighbours in a shared cell (breadth first from the cut edges), and its new vertices are
  interpolated on the straight edge;
* **split** — each cell is refined into the tensor grid of its axes' cuts (one cut on one axis:
  two cells). Face and volume grid points are found among the mesh's new vertices (two crossing
  loop cuts on a drawn face meet in a vertex Blender made) or interpolated.

Where the user cut both surfaces (epicardium and endocardium), both ends of the transmural
edge of the split are Blender's vertices: they are joined and nothing is invented.

Sets: split elements inherit their element sets, split faces their face sets (each sub-face of
a face in the set), an added vertex joins a node set when every corner of the old edge, face or
cell it lies on is a member, and a cut crease edge becomes its pieces.

The loop runs once per edit over a control mesh (hundreds to a few thousand cells) and touches
each cell of a cut sheet a few times; plain Python over small sets, as in :mod:`.hex_recovery`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from itertools import pairwise, product

import numpy as np
from numpy.typing import NDArray

from ..errors import DocumentError
from ..topology import FACE_LOCAL_NODES

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

MAX_CUTS = 16  # longest chain of new vertices read as one subdivided edge (Blender allows 100)


@dataclass(frozen=True)
class LoopCut:
    """Result of :func:`propagate_loop_cut` (everything in the current vertex numbering).

    Attributes
    ----------
    nodes : (N + M, 3) float
        Vertex positions (mm): the input's, then the M interpolated vertices.
    hexes : (E', 8) int
        Cells after the cut: uncut cells as given, each cut cell replaced by its pieces.
    parent : (E',) int
        Input cell each output cell came from.
    face_sets, element_sets, node_sets : dict
        The sets carried onto the output cells and vertices.
    crease_edges : (k, 2) int
        Crease edges, cut ones replaced by their pieces.
    face_children : {sorted old face corners: [piece corners (4,) in face cycle order]}
        The old quads that were split, and what replaces them (to read the drawn polygons).
    cut_edges : (k, 2) int
        Every old cell edge the cut runs through (sorted pairs), Blender's and propagated.
    n_cut_cells : int
        Input cells that were split.
    """

    nodes: FloatArray
    hexes: IntArray
    parent: IntArray
    face_sets: dict[str, IntArray] = field(default_factory=dict)
    element_sets: dict[str, IntArray] = field(default_factory=dict)
    node_sets: dict[str, IntArray] = field(default_factory=dict)
    crease_edges: IntArray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    face_children: dict[tuple[int, ...], list[list[int]]] = field(default_factory=dict)
    cut_edges: IntArray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    n_cut_cells: int = 0
    n_input_nodes: int = 0

    @property
    def n_added(self) -> int:
        """Vertices interpolated by the propagation (not made by Blender)."""
        return self.nodes.shape[0] - self.n_input_nodes

    def summary(self) -> str:
        return f"loop cut propagated through {self.n_cut_cells} cells, {self.n_added} vertices added"

    def graph_edges(self, mesh_edges: IntArray) -> IntArray:
        """The edge graph to recover cells from: the mesh's edges less the cut ones, plus the
        pieces' edges (so the transmural edges of the split join Blender's vertices)."""
        e = np.sort(np.asarray(mesh_edges, dtype=np.int64).reshape(-1, 2), axis=1)
        if self.cut_edges.size:
            gone = (e[:, :1] == self.cut_edges[:, 0]) & (e[:, 1:] == self.cut_edges[:, 1])
            e = e[~gone.any(axis=1)]
        return np.vstack([e, _cell_edge_array(self.hexes)])

    def polygons(self, polygons: list[list[int]]) -> list[list[int]]:
        """Drawn polygons with every quad the propagation split replaced by its pieces."""
        return [q for p in polygons for q in self.face_children.get(tuple(sorted(p)), [list(p)])]


# Per axis k (bit 1 << k), the four corners with bit k clear: edge c -> c | bit.
_AXIS_EDGES = [[c for c in range(8) if not c & (1 << k)] for k in range(3)]
_CYCLE = [0, 1, 3, 2]  # FACE_LOCAL_NODES grid order -> vertex cycle


def split_edges(
    hexes: IntArray,
    edges: IntArray,
    n_vertices: int,
    max_cuts: int = MAX_CUTS,
    nodes: FloatArray | None = None,
) -> dict[tuple[int, int], list[int]]:
    """Old cell edges that the mesh now subdivides by a chain of new vertices.

    With ``nodes``, a chain counts only where it runs along the old edge (:func:`_along`): an
    Extrude also joins ``a`` and ``b`` through two new vertices (``a - a' - b' - b``), away from it.

    Parameters
    ----------
    hexes : (E, 8) int
        Cells before the edit, in the current vertex numbering (-1 where a vertex is gone).
    edges : (k, 2) int
        The mesh's edges now.
    n_vertices : int
        Number of vertices now.
    nodes : (n_vertices, 3) float, optional
        Vertex positions (mm).

    Returns
    -------
    {(a, b) with a < b: [w1, …, wk] ordered from a to b}
    """
    h = np.asarray(hexes, dtype=np.int64).reshape(-1, 8)
    X = None if nodes is None else np.asarray(nodes, dtype=np.float64).reshape(-1, 3)
    old = np.zeros(n_vertices, dtype=bool)
    old[h[h >= 0]] = True
    nbr: list[set[int]] = [set() for _ in range(n_vertices)]
    for a, b in np.asarray(edges, dtype=np.int64).reshape(-1, 2).tolist():
        if a != b:
            nbr[a].add(b)
            nbr[b].add(a)
    out: dict[tuple[int, int], list[int]] = {}
    claimed: dict[int, tuple[int, int]] = {}
    for a, b in _cell_edges(h):
        if b in nbr[a]:
            continue
        chain = _chain(nbr, old, a, b, max_cuts)
        if chain is None or (X is not None and not _along(X, a, chain, b)):
            continue  # an edge deleted without a cut (e.g. by Extrude): not a loop cut
        for w in chain:
            if w in claimed:
                raise DocumentError(
                    "edges", f"vertex {w} splits both edge {claimed[w]} and edge {(a, b)}: not a loop cut"
                )
            claimed[w] = (a, b)
        out[(a, b)] = chain
    return out


def _cell_edge_array(h: IntArray) -> IntArray:
    return np.asarray(_cell_edges(h), dtype=np.int64).reshape(-1, 2)


def _cell_edges(h: IntArray) -> list[tuple[int, int]]:
    pairs = set()
    for row in h.tolist():
        for k in range(3):
            for c in _AXIS_EDGES[k]:
                a, b = row[c], row[c | (1 << k)]
                if a >= 0 and b >= 0 and a != b:
                    pairs.add((min(a, b), max(a, b)))
    return sorted(pairs)


def _chain(nbr: list[set[int]], old: NDArray[np.bool_], a: int, b: int, max_cuts: int) -> list[int] | None:
    """Shortest path a -> b whose inner vertices are all new (breadth first, ≤ max_cuts inner)."""
    prev = {a: -1}
    frontier = [a]
    for _ in range(max_cuts + 1):
        nxt = []
        for u in frontier:
            for v in sorted(nbr[u]):
                if v == b and u != a:
                    path = [u]
                    while prev[path[-1]] != a:
                        path.append(prev[path[-1]])
                    return path[::-1]
                if v not in prev and not old[v]:
                    prev[v] = u
                    nxt.append(v)
        frontier = nxt
        if not frontier:
            return None
    return None


def _along(X: FloatArray, a: int, chain: list[int], b: int) -> bool:
    """True when the chain's vertices lie inside the old edge, in order: projections strictly
    increasing within (0.01, 0.99) of its length and off it by at most a fifth of its length
    (Loop Cut and Edge Slide keep them on the edge; its smoothing bulges them a little)."""
    d = X[b] - X[a]
    L2 = float(d @ d)
    if L2 == 0.0:
        return False
    rel = X[chain] - X[a]
    t = rel @ d / L2
    off = np.linalg.norm(rel - t[:, None] * d, axis=1)
    return bool(np.all(np.diff(t) > 0) and t[0] > 0.01 and t[-1] < 0.99 and np.all(off <= 0.2 * np.sqrt(L2)))


def _chord_parameters(X: FloatArray, a: int, chain: list[int], b: int) -> FloatArray:
    pts = X[[a, *chain, b]]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return s[1:-1] / s[-1] if s[-1] > 0 else np.linspace(0, 1, len(chain) + 2)[1:-1]


def propagate_loop_cut(
    nodes: FloatArray,
    hexes: IntArray,
    edges: IntArray,
    face_sets: dict[str, IntArray] | None = None,
    element_sets: dict[str, IntArray] | None = None,
    node_sets: dict[str, IntArray] | None = None,
    crease_edges: IntArray | None = None,
) -> LoopCut:
    """Propagate the loop cuts found by :func:`split_edges` through the cells, and split them.

    Parameters
    ----------
    nodes : (N, 3) float
        Vertex positions now (mm).
    hexes : (E, 8) int
        Cells before the edit in the current vertex numbering; a cell with a vertex gone (-1)
        is passed through untouched (the caller drops it).
    edges : (k, 2) int
        Mesh edges now (polygon edges included).
    face_sets : {name: (k, 2) (cell, local face)}, element_sets : {name: (k,) cell},
    node_sets : {name: (k,) vertex}, crease_edges : (k, 2) vertex pairs — all optional.

    Returns
    -------
    LoopCut
        With ``n_cut_cells == 0`` (and everything as given) when nothing was cut.

    Raises
    ------
    DocumentError
        When two edges of one ring of cells are cut a different number of times.
    """
    X = np.asarray(nodes, dtype=np.float64).reshape(-1, 3)
    h = np.asarray(hexes, dtype=np.int64).reshape(-1, 8)
    n0 = X.shape[0]
    face_sets = {k: np.asarray(v, dtype=np.int64).reshape(-1, 2) for k, v in (face_sets or {}).items()}
    element_sets = {k: np.asarray(v, dtype=np.int64).reshape(-1) for k, v in (element_sets or {}).items()}
    node_sets = {k: np.asarray(v, dtype=np.int64).reshape(-1) for k, v in (node_sets or {}).items()}
    crease = (
        np.zeros((0, 2), dtype=np.int64) if crease_edges is None else np.asarray(crease_edges, dtype=np.int64)
    )
    cuts = split_edges(h, edges, n0, nodes=X)
    if not cuts:
        return LoopCut(
            X,
            h,
            np.arange(h.shape[0]),
            face_sets,
            element_sets,
            node_sets,
            crease.reshape(-1, 2),
            n_input_nodes=n0,
        )

    valid = np.all(h >= 0, axis=1)
    params = {e: _chord_parameters(X, e[0], c, e[1]) for e, c in cuts.items()}
    _propagate_parameters(h, valid, params)
    points = _edge_points(X, cuts, params)
    nbr: list[set[int]] = [set() for _ in range(n0)]
    for a, b in np.asarray(edges, dtype=np.int64).reshape(-1, 2).tolist():
        nbr[a].add(b)
        nbr[b].add(a)
    old = np.zeros(n0, dtype=bool)
    old[h[h >= 0]] = True
    taken = {w for c in cuts.values() for w in c}
    builder = _Grid(X, nbr, old, taken, points, params)

    out_cells: list[list[int]] = []
    parent: list[int] = []
    child_range: dict[int, tuple[int, int, NDArray[np.int64]]] = {}
    face_children: dict[tuple[int, ...], list[list[int]]] = {}
    n_cut = 0
    for e, row in enumerate(h.tolist()):
        counts = [builder.count(row, k) for k in range(3)] if valid[e] else [0, 0, 0]
        if not any(counts):
            out_cells.append(row)
            parent.append(e)
            continue
        n_cut += 1
        G = builder.cell_grid(row, counts, e)
        start = len(out_cells)
        index = np.zeros((counts[0] + 1, counts[1] + 1, counts[2] + 1), dtype=np.int64)
        for i3, i2, i1 in product(range(counts[2] + 1), range(counts[1] + 1), range(counts[0] + 1)):
            index[i1, i2, i3] = len(out_cells)
            out_cells.append([int(G[i1 + (c & 1), i2 + (c >> 1 & 1), i3 + (c >> 2)]) for c in range(8)])
            parent.append(e)
        child_range[e] = (start, len(out_cells), index)
        for lf in range(6):
            kids = _face_children(index, lf)
            if kids.size > 1:
                key = tuple(sorted(row[i] for i in FACE_LOCAL_NODES[lf]))
                face_children[key] = [
                    [out_cells[c][FACE_LOCAL_NODES[lf][j]] for j in _CYCLE] for c in kids.tolist()
                ]
    e_new = np.full(h.shape[0], -1, dtype=np.int64)  # output index of each uncut cell
    for i, p in enumerate(parent):
        if p not in child_range:
            e_new[p] = i

    def cells_of(e: int) -> list[int]:
        return list(range(*child_range[e][:2])) if e in child_range else [int(e_new[e])]

    new_el = {
        k: np.unique(np.asarray([c for e in v.tolist() for c in cells_of(e)], dtype=np.int64))
        for k, v in element_sets.items()
    }
    new_faces = {}
    for k, v in face_sets.items():
        rows = []
        for e, lf in v.tolist():
            kids = _face_children(child_range[e][2], lf).tolist() if e in child_range else [int(e_new[e])]
            rows.extend((c, lf) for c in kids)
        new_faces[k] = np.unique(np.asarray(rows, dtype=np.int64).reshape(-1, 2), axis=0)
    X2 = np.vstack([X, np.asarray(builder.added, dtype=np.float64).reshape(-1, 3)])
    return LoopCut(
        nodes=X2,
        hexes=np.asarray(out_cells, dtype=np.int64).reshape(-1, 8),
        parent=np.asarray(parent, dtype=np.int64),
        face_sets=new_faces,
        element_sets=new_el,
        node_sets=_carry_node_sets(node_sets, builder.support),
        crease_edges=_cut_creases(crease, builder.edge_ids),
        face_children=face_children,
        cut_edges=np.asarray(sorted(params), dtype=np.int64).reshape(-1, 2),
        n_cut_cells=n_cut,
        n_input_nodes=n0,
    )


def _face_children(index: NDArray[np.int64], lf: int) -> NDArray[np.int64]:
    """Output cells (in face-grid order, p fastest) whose face ``lf`` lies on the parent's face."""
    axis, side = divmod(lf, 2)
    sl: list[slice | int] = [slice(None)] * 3
    sl[axis] = 0 if side == 0 else index.shape[axis] - 1
    return index[tuple(sl)].T.reshape(-1)


def _propagate_parameters(
    h: IntArray, valid: NDArray[np.bool_], params: dict[tuple[int, int], FloatArray]
) -> None:
    """Fill ``params`` for every edge of every cut sheet (in place), breadth first from the cuts.

    ``params[(a, b)]`` (a < b) are the cut parameters from a to b. An uncut edge takes the mean
    of its parallel, already-cut edges in the cells it shares with them (oriented by the cell).
    """
    groups: dict[tuple[int, int], list[tuple[int, int]]] = {}  # edge -> [(cell, axis)]
    for e in np.flatnonzero(valid).tolist():
        row = h[e].tolist()
        for k in range(3):
            for c in _AXIS_EDGES[k]:
                a, b = row[c], row[c | (1 << k)]
                if a != b:
                    groups.setdefault((min(a, b), max(a, b)), []).append((e, k))
    queue = deque(sorted(params))
    while queue:
        wave: dict[tuple[int, int], list[FloatArray]] = {}
        for _ in range(len(queue)):
            edge = queue.popleft()
            for cell, k in groups.get(edge, []):
                oriented = _oriented_edges(h[cell].tolist(), k)
                known = [
                    _in_cell(params[(min(a, b), max(a, b))], a > b)
                    for a, b in oriented
                    if (min(a, b), max(a, b)) in params
                ]
                mean = np.mean(known, axis=0) if len({x.size for x in known}) == 1 else None
                for a, b in oriented:
                    key = (min(a, b), max(a, b))
                    if a == b:
                        continue
                    if key in params:
                        if params[key].size != params[edge].size:
                            raise DocumentError(
                                "edges",
                                f"edge {edge} is cut {params[edge].size} times but edge {key} of the "
                                f"same ring of cells (element {cell}) {params[key].size} times: "
                                "use one number of cuts per ring",
                            )
                        continue
                    if mean is not None:
                        wave.setdefault(key, []).append(_in_cell(mean, a > b))
        for key, vals in sorted(wave.items()):
            params[key] = np.mean(vals, axis=0)
            queue.append(key)


def _oriented_edges(row: list[int], k: int) -> list[tuple[int, int]]:
    return [(row[c], row[c | (1 << k)]) for c in _AXIS_EDGES[k]]


def _in_cell(p: FloatArray, flip: bool) -> FloatArray:
    """Edge parameters (from the lower id) as seen from a cell edge that runs the other way, or not."""
    return (1.0 - p[::-1]) if flip else p


def _edge_points(
    X: FloatArray, cuts: dict[tuple[int, int], list[int]], params: dict[tuple[int, int], FloatArray]
) -> dict[tuple[int, int], list[int | FloatArray]]:
    """Per cut edge (a < b), its cut points from a to b: a vertex id, or a position to add."""
    out: dict[tuple[int, int], list[int | FloatArray]] = {}
    for (a, b), t in params.items():
        if (a, b) in cuts:
            out[(a, b)] = list(cuts[(a, b)])
        else:
            out[(a, b)] = [X[a] + s * (X[b] - X[a]) for s in t.tolist()]
    return out


class _Grid:
    """Builds each cut cell's tensor grid of vertex ids, adding interpolated vertices once."""

    def __init__(self, X, nbr, old, taken, points, params):  # type: ignore[no-untyped-def]
        self.X, self.nbr, self.old, self.taken, self.params = X, nbr, old, taken, params
        self.n0 = X.shape[0]
        self.added: list[FloatArray] = []
        # per new vertex (Blender's or added): the old corners of the edge, face or cell it is in
        self.support: dict[int, tuple[int, ...]] = {}
        self.edge_ids: dict[tuple[int, int], list[int]] = {}
        for key, pts in points.items():
            self.edge_ids[key] = [p if isinstance(p, int) else self._add(p, key) for p in pts]
            self.support.update((p, key) for p in self.edge_ids[key])
        self.face_ids: dict[frozenset, int] = {}

    def _add(self, x: FloatArray, support: tuple[int, ...]) -> int:
        self.added.append(np.asarray(x, dtype=np.float64))
        self.support[self.n0 + len(self.added) - 1] = tuple(support)
        return self.n0 + len(self.added) - 1

    def pos(self, v: int) -> FloatArray:
        return self.X[v] if v < self.n0 else self.added[v - self.n0]

    def count(self, row: list[int], k: int) -> int:
        for a, b in _oriented_edges(row, k):
            key = (min(a, b), max(a, b))
            if key in self.params:
                return int(self.params[key].size)
        return 0

    def _edge(self, a: int, b: int, n: int) -> list[int]:
        if a == b:
            return [a] * n  # a collapsed edge stays collapsed
        ids = self.edge_ids[(min(a, b), max(a, b))]
        return ids if a < b else ids[::-1]

    def _axis_t(self, row: list[int], k: int) -> FloatArray:
        ts = [
            _in_cell(self.params[(min(a, b), max(a, b))], a > b) for a, b in _oriented_edges(row, k) if a != b
        ]
        return np.mean(ts, axis=0)

    def cell_grid(self, row: list[int], n: list[int], cell: int) -> NDArray[np.int64]:
        G = np.full((n[0] + 2, n[1] + 2, n[2] + 2), -1, dtype=np.int64)
        last = [m + 1 for m in n]
        for c in range(8):
            G[(c & 1) * last[0], (c >> 1 & 1) * last[1], (c >> 2) * last[2]] = row[c]
        t = [self._axis_t(row, k) if n[k] else np.zeros(0) for k in range(3)]
        for k in range(3):
            if not n[k]:
                continue
            for c in _AXIS_EDGES[k]:
                idx = [(c & 1) * last[0], (c >> 1 & 1) * last[1], (c >> 2) * last[2]]
                ids = self._edge(row[c], row[c | (1 << k)], n[k])
                for i, v in enumerate(ids, start=1):
                    idx[k] = i
                    G[tuple(idx)] = v
        for axis in range(3):  # face points: two in-face axes cut
            p, q = [k for k in range(3) if k != axis]
            if not (n[p] and n[q]):
                continue
            for side in (0, last[axis]):
                self._fill_face(G, axis, side, p, q, n, t, row)
        if all(n):  # volume points: interpolated between opposite face points
            for i1, i2, i3 in product(*(range(1, m + 1) for m in n)):
                ijk = (i1, i2, i3)
                x = np.zeros(3)
                for k in range(3):
                    lo, hi = list(ijk), list(ijk)
                    lo[k], hi[k] = 0, last[k]
                    s = t[k][ijk[k] - 1]
                    x += (1 - s) * self.pos(int(G[tuple(lo)])) + s * self.pos(int(G[tuple(hi)]))
                G[ijk] = self._add(x / 3.0, tuple(row))
        return G

    def _fill_face(self, G, axis, side, p, q, n, t, row):  # type: ignore[no-untyped-def]
        def at(i: int, j: int) -> tuple[int, int, int]:
            idx = [0, 0, 0]
            idx[axis], idx[p], idx[q] = side, i, j
            return tuple(idx)  # type: ignore[return-value]

        lp, lq = n[p] + 1, n[q] + 1
        corners = tuple(int(G[at(i, j)]) for i in (0, lp) for j in (0, lq))
        for j in range(1, n[q] + 1):
            for i in range(1, n[p] + 1):
                A, B = int(G[at(i, 0)]), int(G[at(i, lq)])  # on the p-edges, q = 0 and 1
                C, D = int(G[at(0, j)]), int(G[at(lp, j)])  # on the q-edges, p = 0 and 1
                key = frozenset((frozenset((A, B)), frozenset((C, D))))
                if key not in self.face_ids:
                    self.face_ids[key] = self._face_vertex(
                        int(G[at(i - 1, j)]),
                        int(G[at(i, j - 1)]),
                        int(G[at(i - 1, j - 1)]),
                        A,
                        B,
                        C,
                        D,
                        t[p][i - 1],
                        t[q][j - 1],
                        corners,
                    )
                G[at(i, j)] = self.face_ids[key]

    def _face_vertex(self, left, below, diag, A, B, C, D, u, v, corners):  # type: ignore[no-untyped-def]
        """A new vertex Blender made where two loop cuts cross on a drawn face, or a blend."""
        if left < self.n0 and below < self.n0:
            common = {w for w in (self.nbr[left] & self.nbr[below]) - {diag} - self.taken if not self.old[w]}
            if len(common) == 1:
                w = common.pop()
                self.taken.add(w)
                self.support[w] = corners
                return w
        x = 0.5 * ((1 - v) * self.pos(A) + v * self.pos(B) + (1 - u) * self.pos(C) + u * self.pos(D))
        return self._add(x, corners)


def _carry_node_sets(
    node_sets: dict[str, IntArray], support: dict[int, tuple[int, ...]]
) -> dict[str, IntArray]:
    out = {}
    for name, members in node_sets.items():
        s = set(members.tolist())
        extra = [w for w, sup in support.items() if all(v in s for v in sup)]
        out[name] = np.unique(np.asarray([*members.tolist(), *extra], dtype=np.int64))
    return out


def _cut_creases(crease: IntArray, edge_ids: dict[tuple[int, int], list[int]]) -> IntArray:
    out = []
    for a, b in crease.reshape(-1, 2).tolist():
        ids = edge_ids.get((min(a, b), max(a, b)))
        if ids is None:
            out.append((a, b))
        else:
            chain = [a, *(ids if a < b else ids[::-1]), b]
            out.extend(pairwise(chain))
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)


__all__ = ["LoopCut", "propagate_loop_cut", "split_edges"]
