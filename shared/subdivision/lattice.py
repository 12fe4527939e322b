"""The 1→4 / 1→8 split as bookkeeping on per-element lattices (§3.5 "Bookkeeping").

After l levels every control element ``e`` owns a lattice ``L[e]`` of ``m = 2**l + 1`` point ids
per direction (``L[e, i1, i2(, i3)]``, index ``i_d`` along xi_d, nominal ``xi = i / 2**l``), and the
level-l cells are its unit blocks. One split doubles the resolution: the even positions keep
the old ids (the scheme is interpolatory), and every lattice edge, face and cell gets a new
point, numbered after the old points in the order edges, faces, cells. Points shared between
control elements get one id because edges and faces are identified by their sorted node ids.
The positions of the new points are the business of :mod:`.surface` and :mod:`.volume`.

The cell of element ``e`` at block ``(i1, i2, i3)`` of a level-l lattice is cell number
``e * (m-1)**D + i1 + (m-1) i2 + (m-1)**2 i3`` (xi1 fastest) and keeps the parent's local
orientation, so two levels give each element its 5 x 5 (x 5) lattice without any search.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np
from numpy.typing import NDArray

from .keys import sorted_rows, unique_rows

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Split:
    """One level of the split.

    Attributes
    ----------
    lattice : ndarray of int, shape (E, m', m'(, m'))
        The refined lattice, ``m' = 2 m - 1``.
    n_old : int
        Points before the split; they keep their ids.
    edges : ndarray of int, shape (n_e, 2)
        Old end points of each new edge point (id ``n_old + k``).
    faces : ndarray of int, shape (n_f, 4)
        Old corners of each new face point, tensor order (id ``n_old + n_e + k``).
    cells : ndarray of int, shape (n_c, 8)
        Old corners of each new cell point (3D only), tensor order.
    """

    lattice: IntArray
    n_old: int
    edges: IntArray
    faces: IntArray
    cells: IntArray

    @property
    def n_points(self) -> int:
        return self.n_old + len(self.edges) + len(self.faces) + len(self.cells)

    @property
    def edge_ids(self) -> IntArray:
        return self.n_old + np.arange(len(self.edges))

    @property
    def face_ids(self) -> IntArray:
        return self.n_old + len(self.edges) + np.arange(len(self.faces))

    @property
    def cell_ids(self) -> IntArray:
        return self.n_old + len(self.edges) + len(self.faces) + np.arange(len(self.cells))

    def parents(self) -> list[IntArray]:
        """Generating old points of the new points, per kind: [edges, faces, cells]."""
        return [self.edges, self.faces, self.cells]


def _block(lat: IntArray, offsets: tuple[int, ...]) -> IntArray:
    """The sub-array of ``lat`` (E, m, ...) of size m-1 per direction, shifted by ``offsets``."""
    dim = lat.ndim - 1
    idx: list[slice] = [slice(None)]
    for d in range(dim):
        idx.append(slice(offsets[d], lat.shape[d + 1] - 1 + offsets[d]))
    return lat[tuple(idx)]


def split_lattice(lattice: IntArray, n_old: int) -> Split:
    """Refine every element lattice once.

    Parameters
    ----------
    lattice : ndarray of int, shape (E, m, m) or (E, m, m, m)
    n_old : int
        Number of existing points (all ids in ``lattice`` are below it).
    """
    lat = np.asarray(lattice, dtype=np.int64)
    dim = lat.ndim - 1
    E, m = lat.shape[0], lat.shape[1]
    m2 = 2 * m - 1
    new = np.full((E,) + (m2,) * dim, -1, dtype=np.int64)
    new[(slice(None),) + (slice(None, None, 2),) * dim] = lat

    # Entities of the lattice: for each subset of directions that "open" (edge: 1 direction,
    # face: 2, cell: 3), the corners of each entity in tensor order and its place in `new`.
    kinds: dict[int, list[tuple[IntArray, tuple[slice, ...]]]] = {1: [], 2: [], 3: []}
    for mask in range(1, 2**dim):
        axes = [d for d in range(dim) if (mask >> d) & 1]
        corners = []
        for bits in product((0, 1), repeat=len(axes)):
            off = [0] * dim
            for a, b in zip(axes, bits, strict=True):
                off[a] = b
            corners.append(off)
        # tensor order: first open axis fastest
        corners.sort(key=lambda off: tuple(off[a] for a in reversed(axes)))
        shape_sl = []
        for d in range(dim):
            shape_sl.append(slice(0, m - 1) if d in axes else slice(0, m))
        stacks = []
        for off in corners:
            sl = [slice(None)]
            for d in range(dim):
                lo = off[d]
                hi = (m - 1 + off[d]) if d in axes else m
                sl.append(slice(lo, hi))
            stacks.append(lat[tuple(sl)])
        nodes = np.stack(stacks, axis=-1).reshape(-1, len(corners))
        place = tuple([slice(None)] + [slice(1, m2, 2) if d in axes else slice(0, m2, 2) for d in range(dim)])
        kinds[len(axes)].append((nodes, place))

    next_id = n_old
    tables: dict[int, IntArray] = {}
    for k in (1, 2, 3):
        if not kinds[k]:
            tables[k] = np.zeros((0, 2**k), dtype=np.int64)
            continue
        allnodes = np.vstack([nodes for nodes, _ in kinds[k]])
        if k == dim:  # cells (3D) or faces (2D) are never shared: one point per block
            first = np.arange(allnodes.shape[0])
            inverse = first
        else:
            first, inverse, _ = unique_rows(sorted_rows(allnodes))
        tables[k] = allnodes[first]
        ids = next_id + inverse
        next_id += len(first)
        start = 0
        for nodes, place in kinds[k]:
            count = nodes.shape[0]
            target_shape = new[place].shape
            new[place] = ids[start : start + count].reshape(target_shape)
            start += count
    return Split(
        lattice=new,
        n_old=n_old,
        edges=tables[1],
        faces=tables[2],
        cells=tables[3] if dim == 3 else np.zeros((0, 8), dtype=np.int64),
    )


def plane_quads(plane: IntArray) -> IntArray:
    """Quads (tensor order) of 2D point lattices (k, m, m), shape (k (m-1)^2, 4)."""
    q = np.stack([plane[:, :-1, :-1], plane[:, 1:, :-1], plane[:, :-1, 1:], plane[:, 1:, 1:]], axis=-1)
    return q.reshape(-1, 4)


def lattice_cells(lattice: IntArray) -> IntArray:
    """Unit blocks of every element lattice as cells, shape (E (m-1)^D, 2^D), tensor corner order."""
    lat = np.asarray(lattice)
    dim = lat.ndim - 1
    corners = []
    for c in range(2**dim):
        corners.append(_block(lat, tuple((c >> d) & 1 for d in range(dim))))
    # Block (i1, i2, i3) of element e is cell e (m-1)^D + i1 + (m-1) i2 + ...: move xi1 last for C order.
    stacked = np.stack(corners, axis=-1)  # (E, m-1, m-1[, m-1], 2^D), axes (e, i1, i2, i3)
    perm = (0, *range(dim, 0, -1), dim + 1)
    return np.transpose(stacked, perm).reshape(-1, 2**dim)


def initial_lattice(cells: IntArray, dim: int) -> IntArray:
    """Level-0 lattice (E, 2, 2(, 2)) of control cells given in tensor order (xi1 fastest)."""
    c = np.asarray(cells, dtype=np.int64)
    # node n = c1 + 2 c2 + 4 c3: a C-order reshape gives axes (c3, c2, c1); reverse them.
    return c.reshape((c.shape[0],) + (2,) * dim).transpose((0, *range(dim, 0, -1)))
