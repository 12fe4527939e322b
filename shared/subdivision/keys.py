"""Row identities and sparse stencils: the bookkeeping kernels of the subdivision package.

Topology here is always "rows of node ids" (edges, quads, hexes). :func:`row_codes` turns
rows into one integer each, equal exactly when the rows are equal, without the overflow
of packing several 1e5-sized ids into one int64: columns are folded in one at a time and
re-ranked after each fold. :class:`Stencil` is a sparse linear map in COO form applied with
``bincount`` (numpy only: no scipy inside Blender).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


def row_codes(rows: ArrayLike) -> IntArray:
    """One int64 per row, equal iff the rows are equal, shape (k,).

    Parameters
    ----------
    rows : array_like of int, shape (k, w)
        Non-negative ids.

    Examples
    --------
    >>> c = row_codes([[1, 2], [2, 1], [1, 2]])
    >>> bool(c[0] == c[2]) and bool(c[0] != c[1])
    True
    """
    r = np.asarray(rows, dtype=np.int64)
    if r.ndim != 2 or r.shape[0] == 0:
        return np.zeros(r.shape[0] if r.ndim else 0, dtype=np.int64)
    base = int(r.max()) + 1
    code = r[:, 0].copy()
    for c in range(1, r.shape[1]):
        _, rank = np.unique(code, return_inverse=True)
        code = rank.reshape(-1).astype(np.int64) * base + r[:, c]
    return code


def unique_rows(rows: ArrayLike) -> tuple[IntArray, IntArray, IntArray]:
    """Distinct rows in order of first appearance.

    Returns
    -------
    first : ndarray of int, shape (u,)
        Index of the first occurrence of each distinct row (so ``rows[first]`` is the table).
    inverse : ndarray of int, shape (k,)
        Distinct-row index of every input row.
    counts : ndarray of int, shape (u,)
    """
    code = row_codes(rows)
    _, first, inverse, counts = np.unique(code, return_index=True, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    # Renumber by first appearance, so ids do not depend on the sort order of codes.
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return first[order].astype(np.int64), rank[inverse].astype(np.int64), counts[order].astype(np.int64)


def lookup_rows(table: ArrayLike, query: ArrayLike) -> IntArray:
    """Index of each query row in ``table`` (rows distinct), -1 where absent, shape (q,)."""
    t = np.asarray(table, dtype=np.int64)
    q = np.asarray(query, dtype=np.int64)
    if q.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    if t.shape[0] == 0:
        return np.full(q.shape[0], -1, dtype=np.int64)
    code = row_codes(np.vstack([t, q]))
    tc, qc = code[: t.shape[0]], code[t.shape[0] :]
    order = np.argsort(tc, kind="stable")
    pos = np.searchsorted(tc[order], qc)
    pos = np.minimum(pos, order.size - 1)
    hit = tc[order][pos] == qc
    return np.where(hit, order[pos], -1).astype(np.int64)


CYCLIC = np.array([0, 1, 3, 2])  # tensor corner order (c00, c10, c01, c11) <-> cyclic order; self-inverse


def quad_sides(quads: ArrayLike) -> IntArray:
    """The four sides of every quad, in cyclic order, shape (4F, 2).

    ``quads`` (F, 4) in tensor order (any per-corner array: node ids, local corners); side i of
    quad f (row ``4 f + i``) runs from cyclic corner i to cyclic corner i + 1.
    """
    cyc = np.asarray(quads)[:, CYCLIC]
    return np.stack([cyc, np.roll(cyc, -1, axis=1)], axis=-1).reshape(-1, 2)


def scatter_add(index: ArrayLike, values: ArrayLike, n: int) -> FloatArray:
    """``out[index[t]] += values[t]`` for vector values (k, c) -> (n, c); ``bincount``, not ``np.add.at``."""
    idx = np.asarray(index).reshape(-1)
    v = np.asarray(values, dtype=np.float64).reshape(idx.size, -1)
    return np.stack([np.bincount(idx, weights=v[:, c], minlength=n) for c in range(v.shape[1])], axis=1)


def unit(v: ArrayLike) -> FloatArray:
    """Vectors along the last axis scaled to length 1 (zero vectors stay zero)."""
    a = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return a / np.where(n > 0, n, 1.0)


def sorted_rows(rows: ArrayLike) -> IntArray:
    """Rows sorted within themselves: the key of an unordered edge or face."""
    return np.sort(np.asarray(rows, dtype=np.int64), axis=1)


@dataclass(frozen=True)
class Stencil:
    """Sparse linear map ``out[r] = sum_t w[t] * x[cols[t]]`` over ``rows[t] == r``.

    Attributes
    ----------
    rows, cols : ndarray of int, shape (nnz,)
    weights : ndarray of float, shape (nnz,)
    n_rows : int
    """

    rows: IntArray
    cols: IntArray
    weights: FloatArray
    n_rows: int

    def apply(self, values: ArrayLike) -> FloatArray:
        """Apply to ``values`` of shape (n, ...); returns (n_rows, ...)."""
        v = np.asarray(values, dtype=np.float64)
        flat = v.reshape(v.shape[0], -1)
        out = np.empty((self.n_rows, flat.shape[1]))
        for c in range(flat.shape[1]):
            out[:, c] = np.bincount(
                self.rows, weights=self.weights * flat[self.cols, c], minlength=self.n_rows
            )
        return out.reshape(self.n_rows, *v.shape[1:])

    @staticmethod
    def concatenate(parts: list[tuple[ArrayLike, ArrayLike, ArrayLike]], n_rows: int) -> Stencil:
        """Stencil from several (rows, cols, weights) triplet blocks of any (broadcast) shape."""
        rows, cols, wts = [], [], []
        for r, c, w in parts:
            r, c, w = np.broadcast_arrays(np.asarray(r), np.asarray(c), np.asarray(w, dtype=np.float64))
            rows.append(r.reshape(-1))
            cols.append(c.reshape(-1))
            wts.append(w.reshape(-1))
        if not rows:
            return Stencil(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), n_rows)
        return Stencil(
            np.concatenate(rows).astype(np.int64),
            np.concatenate(cols).astype(np.int64),
            np.concatenate(wts),
            n_rows,
        )
