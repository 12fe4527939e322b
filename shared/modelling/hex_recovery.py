"""Hexahedra from a mesh's topology: what HexBlender calls "find/update hexes".

A Blender mesh has vertices, edges and polygons but no hexahedron domain. After an edit made
with Blender's own tools (extrude, loop cut, delete, merge by distance, mirror) the cells are
recovered from the **edge graph**: eight vertices ``v000 … v111`` whose twelve cube edges are
all mesh edges form a hexahedron. Edges suffice, so cells whose interior faces were never drawn
(the add-on draws only exterior and marked faces; Extrude creates the new layer's transmural
edges but no faces between neighbouring new cells) are found as well.

Search: for every vertex ``a = v000`` and every triple of its neighbours ``(b, c, d)`` (as
``v100, v010, v001``) the three face-diagonal corners are common neighbours of each pair
other than ``a``, and the far corner ``v111`` a common neighbour of those three. A cube graph
found eight times (once per corner) is kept once. In a hexahedral mesh the 4-cycles of the edge
graph are its faces, so every cube subgraph is a cell; a candidate is still rejected when one of
its six faces is a drawn polygon's *diagonal* pair or when two candidates claim the same six
faces. Orientation: a left-handed candidate (trilinear Jacobian at the centre < 0) is reflected
in ξ1, as :func:`shared.subdivision.orient.orient` does.

The loop runs once per edit over a control mesh of at most a few thousand nodes (not per
element per Newton iteration), with neighbour sets of size ≤ ~8; it is plain Python on
purpose: a vectorised triple enumeration would allocate O(N·deg³) candidates for no gain here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations, pairwise

import numpy as np
from numpy.typing import NDArray

from ..numerics.topology import FACE_LOCAL_NODES

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]
REFLECT_HEX = np.array([1, 0, 3, 2, 5, 4, 7, 6])


@dataclass(frozen=True)
class Recovery:
    """Result of :func:`recover_hexes`.

    Attributes
    ----------
    hexes : (E, 8) int
        Recovered cells, ξ1-fastest local order, right-handed.
    reflected : (k,) int
        Indices into ``hexes`` of cells that were found left-handed and reflected.
    stray_vertices : (k,) int
        Vertices that belong to no recovered cell.
    stray_polygons : (k,) int
        Indices of input polygons that are not a face of any recovered cell.
    stray_edges : (k, 2) int
        Input edges that are an edge of no recovered cell.
    """

    hexes: IntArray
    reflected: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    stray_vertices: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    stray_polygons: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    stray_edges: IntArray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))

    @property
    def complete(self) -> bool:
        """True when every vertex, polygon and edge belongs to a recovered cell."""
        return not (self.stray_vertices.size or self.stray_polygons.size or self.stray_edges.size)

    def summary(self) -> str:
        """One line for a report: counts, and what does not close into hexes."""
        parts = [f"{self.hexes.shape[0]} hexahedra"]
        if self.reflected.size:
            parts.append(f"{self.reflected.size} reflected to right-handed")
        if self.stray_vertices.size:
            parts.append(f"{self.stray_vertices.size} vertices in no hexahedron")
        if self.stray_polygons.size:
            parts.append(f"{self.stray_polygons.size} faces that close no hexahedron")
        if self.stray_edges.size:
            parts.append(f"{self.stray_edges.shape[0]} edges in no hexahedron")
        return ", ".join(parts)


def edges_of_polygons(polygons: list[list[int]] | IntArray) -> IntArray:
    """Unique sorted edges (k, 2) of polygons given as vertex cycles."""
    out: list[tuple[int, int]] = []
    for poly in polygons:
        p = list(poly)
        out.extend((p[i], p[(i + 1) % len(p)]) for i in range(len(p)))
    if not out:
        return np.zeros((0, 2), dtype=np.int64)
    e = np.sort(np.asarray(out, dtype=np.int64), axis=1)
    return np.unique(e[e[:, 0] != e[:, 1]], axis=0)


def _centre_det(nodes: FloatArray, hexes: IntArray) -> FloatArray:
    x = nodes[hexes].reshape(-1, 2, 2, 2, 3)  # [e, c3, c2, c1]
    d1 = (x[:, :, :, 1] - x[:, :, :, 0]).mean(axis=(1, 2))
    d2 = (x[:, :, 1] - x[:, :, 0]).mean(axis=(1, 2))
    d3 = (x[:, 1] - x[:, 0]).mean(axis=(1, 2))
    return np.einsum("ei,ei->e", np.cross(d1, d2), d3)


def recover_hexes(
    nodes: FloatArray,
    edges: IntArray | None = None,
    polygons: list[list[int]] | None = None,
) -> Recovery:
    """Recover hexahedra from a mesh's edges (and polygons, whose edges count too).

    Parameters
    ----------
    nodes : (N, 3) float
        Vertex positions (mm); used only to orient cells.
    edges : (k, 2) int, optional
        Mesh edges (vertex pairs).
    polygons : list of vertex cycles, optional
        Mesh polygons; their edges are added to ``edges``, and those that are not a face of
        a recovered cell are reported.

    Returns
    -------
    Recovery
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    n = nodes.shape[0]
    polygons = [list(map(int, p)) for p in (polygons or [])]
    all_edges = [np.zeros((0, 2), dtype=np.int64)]
    if edges is not None and len(edges):
        e = np.sort(np.asarray(edges, dtype=np.int64).reshape(-1, 2), axis=1)
        all_edges.append(e[e[:, 0] != e[:, 1]])
    all_edges.append(edges_of_polygons(polygons))
    E = np.unique(np.concatenate(all_edges), axis=0)
    nbr: list[set[int]] = [set() for _ in range(n)]
    for a, b in E.tolist():
        nbr[a].add(b)
        nbr[b].add(a)

    found: dict[tuple[int, ...], list[int]] = {}
    for a in range(n):
        na = nbr[a]
        if len(na) < 3:
            continue
        for b, c, d in combinations(sorted(na), 3):
            if b in nbr[c] or b in nbr[d] or c in nbr[d]:
                continue  # neighbours of one corner are never joined by a cube edge
            bc = (nbr[b] & nbr[c]) - {a}
            bd = (nbr[b] & nbr[d]) - {a}
            cd = (nbr[c] & nbr[d]) - {a}
            for v110 in bc:
                for v101 in bd:
                    for v011 in cd:
                        corners = {a, b, c, d, v110, v101, v011}
                        if len(corners) != 7:
                            continue
                        far = (nbr[v110] & nbr[v101] & nbr[v011]) - corners
                        for v111 in far:
                            cell = [a, b, c, v110, d, v101, v011, v111]
                            key = tuple(sorted(cell))
                            if len(set(key)) == 8 and key not in found:
                                found[key] = cell
    hexes = np.asarray(list(found.values()), dtype=np.int64).reshape(-1, 8)

    # Two different cube subgraphs on the same eight vertices cannot both be cells; and a cube
    # whose faces are claimed by more than two cells is spurious (a face bounds at most two).
    if hexes.shape[0]:
        faces = np.sort(hexes[:, FACE_LOCAL_NODES].reshape(-1, 4), axis=1)
        _, inv, cnt = np.unique(faces, axis=0, return_inverse=True, return_counts=True)
        bad = np.any(cnt[inv.reshape(-1)].reshape(-1, 6) > 2, axis=1)
        hexes = hexes[~bad]

    det = _centre_det(nodes, hexes) if hexes.shape[0] else np.zeros(0)
    flip = det < 0
    hexes = np.where(flip[:, None], hexes[:, REFLECT_HEX], hexes) if hexes.shape[0] else hexes
    order = np.lexsort(np.sort(hexes, axis=1).T[::-1]) if hexes.shape[0] else np.zeros(0, dtype=np.int64)
    hexes = hexes[order]
    reflected = np.flatnonzero(flip[order]) if hexes.shape[0] else np.zeros(0, dtype=np.int64)

    used = np.zeros(n, dtype=bool)
    used[hexes.reshape(-1)] = True
    cell_faces = {tuple(sorted(f)) for f in hexes[:, FACE_LOCAL_NODES].reshape(-1, 4).tolist()}
    stray_polys = [i for i, p in enumerate(polygons) if tuple(sorted(set(p))) not in cell_faces]
    cell_edges = set()
    for h in hexes.tolist():
        for i, j in _CUBE_EDGES:
            cell_edges.add((min(h[i], h[j]), max(h[i], h[j])))
    stray_edges = [e for e in E.tolist() if tuple(e) not in cell_edges]
    return Recovery(
        hexes=hexes,
        reflected=reflected.astype(np.int64),
        stray_vertices=np.flatnonzero(~used).astype(np.int64),
        stray_polygons=np.asarray(stray_polys, dtype=np.int64),
        stray_edges=np.asarray(stray_edges, dtype=np.int64).reshape(-1, 2),
    )


# The twelve cube edges in local corner numbers (corner c = c1 + 2 c2 + 4 c3).
_CUBE_EDGES = [(c, c ^ bit) for c in range(8) for bit in (1, 2, 4) if not c & bit]


def extrusion_edges(nodes: FloatArray, source: IntArray, stray: IntArray, home: IntArray) -> IntArray:
    """The transmural edges Blender's Extrude of a face region does not draw.

    Extrude (E) on a region of faces makes a copy of every vertex of the region and joins copy and
    original by an edge only along the region's boundary; inside the region the new layer hangs
    free, so its vertices are in no hexahedron. Blender copies a vertex's attributes to the
    vertices it makes from it, so the add-on's ``hermite_node`` attribute (``source``) names the
    node each copy came from: every stray copy is joined to the vertex it was extruded from.
    Repeated extrusions without an Update Hexes between them make chains (original, first copy,
    second copy, …), all with one source; they are joined in order of distance from the original,
    the order in which an extrusion along the normal lays them.

    Parameters
    ----------
    nodes : (N, 3) float
        Vertex positions (mm).
    source : (N,) int
        Node id each vertex was made from (-1: none).
    stray : (k,) int
        Vertices in no recovered hexahedron: the only ones given new edges, so that copies that
        already close into cells (Duplicate, Mirror) are never joined to their originals.
    home : (n_nodes,) int
        ``home[node id]`` = the vertex that still is that node (at its stored position), -1 if none.

    Returns
    -------
    (k, 2) int
        New edges, sorted vertex pairs.
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    source = np.asarray(source, dtype=np.int64)
    home = np.asarray(home, dtype=np.int64)
    stray = np.asarray(stray, dtype=np.int64)
    stray = stray[(source[stray] >= 0) & (source[stray] < home.size)]
    stray_set = set(stray.tolist())
    out: list[tuple[int, int]] = []
    for s in np.unique(source[stray]).tolist():
        anchor = int(home[s])
        if anchor < 0 or anchor in stray_set:
            continue  # no original left in a cell to grow from
        copies = stray[(source[stray] == s) & (stray != anchor)]
        order = copies[np.argsort(np.linalg.norm(nodes[copies] - nodes[anchor], axis=1), kind="stable")]
        chain = [anchor, *order.tolist()]
        out.extend(pairwise(chain))
    if not out:
        return np.zeros((0, 2), dtype=np.int64)
    return np.sort(np.asarray(out, dtype=np.int64), axis=1)


def carry_sets(
    old_hexes: IntArray,
    new_hexes: IntArray,
    face_sets: dict[str, IntArray],
    element_sets: dict[str, IntArray],
    node_map: IntArray | None = None,
) -> tuple[dict[str, IntArray], dict[str, IntArray], list[str]]:
    """Carry face and element sets from old cells to recovered cells by their vertex sets.

    Parameters
    ----------
    old_hexes, new_hexes : (E_old, 8), (E_new, 8) int
        Cells before and after the edit, in the NEW vertex numbering (apply ``node_map`` first
        or pass it: ``node_map[old_vertex] = new_vertex`` or -1 where deleted).
    face_sets : {name: (k, 2) (old element, local face)}
    element_sets : {name: (k,) old element}

    Returns
    -------
    face_sets, element_sets : the sets in terms of the new cells (members whose cell is gone are
        dropped; a set that loses every member is dropped)
    notes : list of str, one per set that lost members, for the report
    """
    old = np.asarray(old_hexes, dtype=np.int64)
    if node_map is not None:
        old = np.asarray(node_map, dtype=np.int64)[old]
    new = np.asarray(new_hexes, dtype=np.int64)
    cell_index = {tuple(sorted(h)): i for i, h in enumerate(new.tolist())}
    face_index: dict[tuple[int, ...], tuple[int, int]] = {}
    for e, h in enumerate(new.tolist()):
        for lf in range(6):
            face_index.setdefault(tuple(sorted(h[k] for k in FACE_LOCAL_NODES[lf])), (e, lf))
    notes: list[str] = []
    out_el: dict[str, IntArray] = {}
    for name, members in element_sets.items():
        keep = []
        for e in np.asarray(members, dtype=np.int64).tolist():
            key = tuple(sorted(old[e].tolist()))
            if -1 not in key and key in cell_index:
                keep.append(cell_index[key])
        if len(keep) < len(members):
            notes.append(f"element set {name!r}: {len(members) - len(keep)} of {len(members)} members gone")
        if keep:
            out_el[name] = np.unique(np.asarray(keep, dtype=np.int64))
    out_faces: dict[str, IntArray] = {}
    for name, pairs in face_sets.items():
        kept: list[tuple[int, int]] = []
        p = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        for e, lf in p.tolist():
            key = tuple(sorted(old[e][FACE_LOCAL_NODES[lf]].tolist()))
            if -1 not in key and key in face_index:
                kept.append(face_index[key])
        if len(kept) < p.shape[0]:
            notes.append(f"face set {name!r}: {p.shape[0] - len(kept)} of {p.shape[0]} faces gone")
        if kept:
            arr = np.unique(np.asarray(kept, dtype=np.int64), axis=0)
            out_faces[name] = arr
    return out_faces, out_el, notes


def copied_cells(
    old_hexes: IntArray, new_hexes: IntArray, source: IntArray, element_sets: dict[str, IntArray]
) -> dict[str, IntArray]:
    """Element sets of the cells that Duplicate, Mirror or Symmetrize copied from a member.

    Blender copies a vertex's attributes to the vertices it makes from it, so ``source[v]`` (the
    add-on's ``hermite_node`` attribute) names the old node each vertex came from; a new cell
    whose eight sources are the nodes of an old cell is that cell or a copy of it.

    Parameters
    ----------
    old_hexes : (E_old, 8) int
        Cells before the edit, in OLD node ids.
    new_hexes : (E_new, 8) int
        Recovered cells (vertex indices).
    source : (N,) int
        Old node id each vertex was made from (-1: none).
    element_sets : {name: (k,) old element}

    Returns
    -------
    {name: (k,) new cells}
    """
    src = np.asarray(source, dtype=np.int64)[np.asarray(new_hexes, dtype=np.int64).reshape(-1, 8)]
    by_key: dict[tuple[int, ...], list[int]] = {}
    for c, row in enumerate(np.sort(src, axis=1).tolist()):
        by_key.setdefault(tuple(row), []).append(c)
    old = np.sort(np.asarray(old_hexes, dtype=np.int64).reshape(-1, 8), axis=1).tolist()
    out = {}
    for name, members in element_sets.items():
        cells = [
            c for e in np.asarray(members, dtype=np.int64).tolist() for c in by_key.get(tuple(old[e]), [])
        ]
        if cells:
            out[name] = np.unique(np.asarray(cells, dtype=np.int64))
    return out


def face_sets_from_quads(new_hexes: IntArray, quads: dict[str, list[list[int]]]) -> dict[str, IntArray]:
    """Face sets given as vertex quads (e.g. Blender polygons flagged by a face attribute)."""
    face_index: dict[tuple[int, ...], tuple[int, int]] = {}
    for e, h in enumerate(np.asarray(new_hexes, dtype=np.int64).tolist()):
        for lf in range(6):
            face_index.setdefault(tuple(sorted(h[k] for k in FACE_LOCAL_NODES[lf])), (e, lf))
    out = {}
    for name, polys in quads.items():
        hits = [face_index[k] for k in (tuple(sorted(set(p))) for p in polys) if k in face_index]
        if hits:
            out[name] = np.unique(np.asarray(hits, dtype=np.int64), axis=0)
    return out


__all__ = [
    "Recovery",
    "carry_sets",
    "copied_cells",
    "edges_of_polygons",
    "extrusion_edges",
    "face_sets_from_quads",
    "recover_hexes",
]
