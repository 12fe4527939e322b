"""A loop cut through hexahedra: Blender's Loop Cut on a surface, propagated through the wall.

Blender's Loop Cut (``mesh.loopcut_slide``) on a hex wall's outer surface splits only the
surface quads of one edge ring: a new vertex lands on each old edge it crosses (the old edge is
replaced by ``a - w - b``), while the transmural and inner edges of the same cells stay whole, so
those cells no longer close into cubes. This module finishes the cut in 3-D, the way an edge
ring runs through a hex mesh (detection and propagation in :mod:`.edge_ring`, the split in
:mod:`.cell_grid`; :func:`propagate_loop_cut` composes them and carries the sets):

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

from dataclasses import dataclass, field
from itertools import pairwise, product

import numpy as np
from numpy.typing import NDArray

from ..numerics.topology import FACE_LOCAL_NODES
from .cell_grid import CellGrid, face_children_of
from .edge_ring import cell_edges, chord_parameters, ring_parameters, split_edges

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

_CYCLE = [0, 1, 3, 2]  # FACE_LOCAL_NODES grid order -> vertex cycle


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
    params = {e: chord_parameters(X, e[0], c, e[1]) for e, c in cuts.items()}
    ring_parameters(h, valid, params)
    points = _edge_points(X, cuts, params)
    nbr: list[set[int]] = [set() for _ in range(n0)]
    for a, b in np.asarray(edges, dtype=np.int64).reshape(-1, 2).tolist():
        nbr[a].add(b)
        nbr[b].add(a)
    old = np.zeros(n0, dtype=bool)
    old[h[h >= 0]] = True
    taken = {w for c in cuts.values() for w in c}
    builder = CellGrid(X, nbr, old, taken, points, params)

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
            kids = face_children_of(index, lf)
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
        rows: list[tuple[int, int]] = []
        for e, lf in v.tolist():
            cut = e in child_range
            children = face_children_of(child_range[e][2], lf).tolist() if cut else [int(e_new[e])]
            rows.extend((c, lf) for c in children)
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


def _cell_edge_array(h: IntArray) -> IntArray:
    return np.asarray(cell_edges(h), dtype=np.int64).reshape(-1, 2)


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
