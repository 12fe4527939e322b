"""Fields known at the Gauss points of each element, evaluated anywhere in the element.

The solver computes some fields only at its quadrature points (the active tension of the
Lumens model, whose history lives there, and stresses, which need the constitutive law): per
element an (n³,) vector in :func:`shared.numerics.quadrature.gauss_tensor` order (ξ₁ fastest). Through
n Gauss–Legendre points per direction there is exactly one tensor-product polynomial of degree
n − 1 per direction; :func:`weights` are its Lagrange basis values at any ξ in [0, 1]³, so the
field is reproduced exactly at the Gauss points and extrapolated smoothly to the element faces
(where the Blender preview and the ParaView samples lie). A face point of two elements gets the
value of the element it is sampled in: the interpolant is continuous inside an element only.
numpy only (runs in Blender's Python).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .quadrature import gauss_1d


def lagrange_1d(nodes: NDArray[np.float64], x: ArrayLike) -> NDArray[np.float64]:
    """Lagrange basis through ``nodes`` (n,) at ``x`` (m,): (m, n), rows sum to 1."""
    nodes = np.asarray(nodes, dtype=float)
    x = np.asarray(x, dtype=float).reshape(-1)
    out = np.ones((x.size, nodes.size))
    for j, xj in enumerate(nodes):
        for k, xk in enumerate(nodes):
            if k != j:
                out[:, j] *= (x - xk) / (xj - xk)
    return out


def weights(order: int, xi: ArrayLike) -> NDArray[np.float64]:
    """(V, order³) tensor-product Lagrange weights at ``xi`` (V, 3), Gauss-point order ξ₁ fastest."""
    xi = np.asarray(xi, dtype=float).reshape(-1, 3)
    nodes = gauss_1d(int(order)).points[:, 0]
    L = [lagrange_1d(nodes, xi[:, d]) for d in range(3)]  # (V, n) each
    # index g = i + n j + n² k  (i along ξ₁): W[v, k, j, i] = L3[v, k] L2[v, j] L1[v, i]
    W = L[2][:, :, None, None] * L[1][:, None, :, None] * L[0][:, None, None, :]
    return W.reshape(xi.shape[0], -1)


def evaluate(
    values: NDArray[np.float64], order: int, element: ArrayLike, xi: ArrayLike
) -> NDArray[np.float64]:
    """Field values at points (element (V,), ξ (V, 3)) from Gauss values ``values`` (..., E, order³).

    Returns (..., V). The weights are formed once; the work is one (..., q) × (q, V_e) product
    per element over the points in that element.
    """
    values = np.asarray(values, dtype=float)
    element = np.asarray(element, dtype=np.int64).reshape(-1)
    q = int(order) ** 3
    if values.shape[-1] != q:
        raise ValueError(f"Gauss values have {values.shape[-1]} points per element; order {order} needs {q}")
    if element.size and (element.min() < 0 or element.max() >= values.shape[-2]):
        raise ValueError(
            f"element ids must lie in [0, {values.shape[-2]}), got {element.min()}..{element.max()}"
        )
    W = weights(order, xi)
    out = np.empty((*values.shape[:-2], element.size))
    order_ = np.argsort(element, kind="stable")
    bounds = np.searchsorted(element[order_], np.arange(values.shape[-2] + 1))
    for e in np.flatnonzero(np.diff(bounds)):
        idx = order_[bounds[e] : bounds[e + 1]]
        out[..., idx] = values[..., e, :] @ W[idx].T
    return out
