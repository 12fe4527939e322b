"""Tensor-product bicubic and tricubic Hermite bases.

Numbering (``../shared/docs/hermite-subdivision.md`` §1.2): local node
``n = c1 + 2 c2 (+ 4 c3)`` with ``c_i`` the end in direction ``i`` (xi1 fastest, the CMISS/zinc
order), and derivative slot ``k = b1 + 2 b2 (+ 4 b3)`` with ``b_i`` = 1 when the DOF is
differentiated along xi_i ("binary order": x, x1, x2, x12, x3, x13, x23, x123). Element
value ``a = n * 2**D + k``, so a tricubic element has 64 values per coordinate.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .hermite import hermite_1d

SLOT_NAMES_3D = ("x", "d1", "d2", "d12", "d3", "d13", "d23", "d123")
SLOT_NAMES_2D = ("x", "d1", "d2", "d12")


def _index_table(dim: int) -> NDArray[np.int64]:
    """Return, for every element value ``a``, the 1D basis index per direction, shape (2**(2D), D)."""
    n_nodes = 2**dim
    table = np.empty((n_nodes * n_nodes, dim), dtype=np.int64)
    for node in range(n_nodes):
        for slot in range(n_nodes):
            for i in range(dim):
                c = (node >> i) & 1
                b = (slot >> i) & 1
                table[node * n_nodes + slot, i] = 2 * c + b
    return table


def tensor_basis(xi: ArrayLike, derivative: Sequence[int] | None = None) -> NDArray[np.float64]:
    """Evaluate a tensor-product Hermite basis (or a partial derivative of it).

    Parameters
    ----------
    xi : array_like, shape (q, D)
        Points in the reference element, D = 2 (bicubic) or 3 (tricubic).
    derivative : sequence of int, length D, optional
        Derivative order along each xi direction; default all zero.

    Returns
    -------
    ndarray, shape (q, 4**D)
        Basis values, element value index ``a = node * 2**D + slot``.
    """
    pts = np.atleast_2d(np.asarray(xi, dtype=np.float64))
    dim = pts.shape[1]
    orders = tuple(derivative) if derivative is not None else (0,) * dim
    if len(orders) != dim:
        raise ValueError(f"derivative needs {dim} orders, got {len(orders)}")
    table = _index_table(dim)
    out = np.ones((pts.shape[0], table.shape[0]))
    for i in range(dim):
        one_d = hermite_1d(pts[:, i], orders[i])  # (4, q)
        out *= one_d[table[:, i]].T
    return out


def tricubic_basis(xi: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Tricubic basis values and first xi-derivatives.

    Parameters
    ----------
    xi : array_like, shape (q, 3)

    Returns
    -------
    values : ndarray, shape (q, 64)
    gradients : ndarray, shape (q, 64, 3)
        ``gradients[p, a, i]`` = d(basis a)/d(xi_i) at point p.
    """
    values = tensor_basis(xi)
    grads = np.stack([tensor_basis(xi, d) for d in ((1, 0, 0), (0, 1, 0), (0, 0, 1))], axis=-1)
    return values, grads


def bicubic_basis(xi: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bicubic basis values and first derivatives, shapes (q, 16) and (q, 16, 2)."""
    values = tensor_basis(xi)
    grads = np.stack([tensor_basis(xi, d) for d in ((1, 0), (0, 1))], axis=-1)
    return values, grads
