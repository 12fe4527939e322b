"""The edge ring of a loop cut through hexahedra: which old cell edges it split, and where.

Blender's Loop Cut on a hex wall's surface puts new vertices on the old edges of one ring of
surface quads (edge ``(a, b)`` becomes ``a - w1 - … - wk - b``, k = its "number of cuts").

* :func:`split_edges` finds those edges: an old cell edge that is no longer a mesh edge but is
  joined by a chain of *new* vertices running along it;
* :func:`ring_parameters` carries the cut through the cells: the four parallel edges of a
  cell's axis are one class, classes sharing an edge one *sheet* (the dual sheet of the hex mesh,
  "the ring of cells"); every edge of a cut sheet is cut, the same number of times, at the
  mean parameters of its already-cut parallel neighbours in a shared cell (breadth first).

Plain Python over small neighbour sets: it runs once per edit, as :mod:`.hex_recovery` does.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

MAX_CUTS = 16  # longest chain of new vertices read as one subdivided edge (Blender allows 100)


AXIS_EDGES = [[c for c in range(8) if not c & (1 << k)] for k in range(3)]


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
    for a, b in cell_edges(h):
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


def cell_edges(h: IntArray) -> list[tuple[int, int]]:
    pairs = set()
    for row in h.tolist():
        for k in range(3):
            for c in AXIS_EDGES[k]:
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


def chord_parameters(X: FloatArray, a: int, chain: list[int], b: int) -> FloatArray:
    pts = X[[a, *chain, b]]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return s[1:-1] / s[-1] if s[-1] > 0 else np.linspace(0, 1, len(chain) + 2)[1:-1]


def ring_parameters(h: IntArray, valid: NDArray[np.bool_], params: dict[tuple[int, int], FloatArray]) -> None:
    """Fill ``params`` for every edge of every cut sheet (in place), breadth first from the cuts.

    ``params[(a, b)]`` (a < b) are the cut parameters from a to b. An uncut edge takes the mean
    of its parallel, already-cut edges in the cells it shares with them (oriented by the cell).
    """
    groups: dict[tuple[int, int], list[tuple[int, int]]] = {}  # edge -> [(cell, axis)]
    for e in np.flatnonzero(valid).tolist():
        row = h[e].tolist()
        for k in range(3):
            for c in AXIS_EDGES[k]:
                a, b = row[c], row[c | (1 << k)]
                if a != b:
                    groups.setdefault((min(a, b), max(a, b)), []).append((e, k))
    queue = deque(sorted(params))
    while queue:
        wave: dict[tuple[int, int], list[FloatArray]] = {}
        for _ in range(len(queue)):
            edge = queue.popleft()
            for cell, k in groups.get(edge, []):
                oriented = oriented_edges(h[cell].tolist(), k)
                known = [
                    in_cell(params[(min(a, b), max(a, b))], a > b)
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
                        wave.setdefault(key, []).append(in_cell(mean, a > b))
        for key, vals in sorted(wave.items()):
            params[key] = np.mean(vals, axis=0)
            queue.append(key)


def oriented_edges(row: list[int], k: int) -> list[tuple[int, int]]:
    return [(row[c], row[c | (1 << k)]) for c in AXIS_EDGES[k]]


def in_cell(p: FloatArray, flip: bool) -> FloatArray:
    """Edge parameters (from the lower id) as seen from a cell edge that runs the other way, or not."""
    return (1.0 - p[::-1]) if flip else p


__all__ = [
    "AXIS_EDGES",
    "MAX_CUTS",
    "cell_edges",
    "chord_parameters",
    "in_cell",
    "oriented_edges",
    "ring_parameters",
    "split_edges",
]
