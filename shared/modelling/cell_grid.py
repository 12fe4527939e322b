"""Cells refined into the tensor grid of their axes' cuts (the split step of a loop cut).

A cell whose axes are cut ``(n1, n2, n3)`` times (:mod:`.edge_ring`) becomes
``(n1 + 1)(n2 + 1)(n3 + 1)`` cells over a grid of vertex ids: its corners, its edges' cut points
(Blender's vertices or interpolated ones), face points where two axes are cut (a vertex Blender
made where two loop cuts cross on a drawn face, else a blend of the four edge points) and, with
all three cut, volume points. Face points are keyed by the edge points that define them, so the
two cells sharing a face share its points.
"""

from __future__ import annotations

from itertools import product

import numpy as np
from numpy.typing import NDArray

from .edge_ring import AXIS_EDGES, in_cell, oriented_edges

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


class CellGrid:
    """Builds each cut cell's tensor grid of vertex ids, adding interpolated vertices once.

    Parameters
    ----------
    X : (N, 3) float
        Vertex positions now (mm).
    nbr : list of N sets
        Mesh adjacency now (to find the vertices Blender made inside faces).
    old : (N,) bool
        Vertices of the cells before the edit.
    taken : set of int
        New vertices already used (the cut edges' chains); grows as face points are found.
    points : {(a, b) a < b: [vertex id or (3,) position, …] from a to b}
        Cut points of every cut edge.
    params : {(a, b) a < b: (k,) float}
        Their parameters along the edge (:func:`.edge_ring.ring_parameters`).

    Attributes
    ----------
    added : list of (3,) float
        Interpolated vertices, ids ``N, N + 1, …`` in order.
    support : {vertex: old corners}
        For every new vertex placed in a grid, the corners of the old edge, face or cell it lies
        on (node sets are carried by it).
    edge_ids : {(a, b): [vertex id, …]}
        The cut points of each cut edge as vertex ids.
    """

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
        for a, b in oriented_edges(row, k):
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
            in_cell(self.params[(min(a, b), max(a, b))], a > b) for a, b in oriented_edges(row, k) if a != b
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
            for c in AXIS_EDGES[k]:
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


def face_children_of(index: NDArray[np.int64], lf: int) -> NDArray[np.int64]:
    """Output cells (in face-grid order, p fastest) whose face ``lf`` lies on the parent's face."""
    axis, side = divmod(lf, 2)
    sl: list[slice | int] = [slice(None)] * 3
    sl[axis] = 0 if side == 0 else index.shape[axis] - 1
    return index[tuple(sl)].T.reshape(-1)


__all__ = ["CellGrid", "face_children_of"]
