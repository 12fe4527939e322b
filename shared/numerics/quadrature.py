"""Gauss–Legendre rules on [0, 1] and their tensor products on the unit square and cube."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray


class Quadrature(NamedTuple):
    """Points ``(q, D)`` in the reference element and weights ``(q,)`` summing to 1."""

    points: NDArray[np.float64]
    weights: NDArray[np.float64]


def gauss_1d(n: int) -> Quadrature:
    """n-point Gauss–Legendre on [0, 1], exact for polynomials of degree 2n - 1."""
    if n < 1:
        raise ValueError(f"need at least one point, got {n}")
    x, w = np.polynomial.legendre.leggauss(n)
    return Quadrature(points=(0.5 * (x + 1.0))[:, None], weights=0.5 * w)


def gauss_tensor(n: int | tuple[int, ...], dim: int = 3) -> Quadrature:
    """Tensor-product Gauss rule, xi1 varying fastest (the local node order).

    Parameters
    ----------
    n : int or tuple of int
        Points per direction (4 default in the solver: 4x4x4 integrates the tricubic
        mass and stiffness-like terms of an affine element exactly).
    dim : int
        2 or 3.
    """
    counts = (n,) * dim if isinstance(n, int) else tuple(n)
    rules = [gauss_1d(c) for c in counts]
    grids = np.meshgrid(*[r.points[:, 0] for r in reversed(rules)], indexing="ij")
    pts = np.stack([g.reshape(-1) for g in reversed(grids)], axis=1)
    wgrids = np.meshgrid(*[r.weights for r in reversed(rules)], indexing="ij")
    w = np.prod(np.stack([g.reshape(-1) for g in wgrids]), axis=0)
    return Quadrature(points=pts, weights=w)
