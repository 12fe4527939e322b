"""Element Hermite DOFs from the twice-subdivided lattice: the 16-/64-point fit (§4.2).

Per direction, the samples at ``xi = 0, 1/4, 3/4, 1`` are interpolated by a cubic, whose
Hermite DOFs are (exact fractions, §4.2)::

    f(0) = f0,   f'(0) = -19/3 f0 + 8 f_1/4 - 8/3 f_3/4 + f1,
    f(1) = f1,   f'(1) = -f0 + 8/3 f_1/4 - 8 f_3/4 + 19/3 f1.

The element fit is the tensor product, so cross derivatives come out of it. The value rows use
end samples only and the sample set is symmetric under ``i -> 4 - i``, hence the DOFs of a face
(or an edge) depend only on that face's lattice points: elements that share a face get the
same in-face DOFs whatever their orientations (exact C0, test T9). Exact for bi/tricubics (T8).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SAMPLE_XI = np.array([0.0, 0.25, 0.75, 1.0])


def fit_matrix() -> FloatArray:
    """1D map from the samples at ``SAMPLE_XI`` to Hermite DOFs ``[c, b]`` (end c, order b), (2, 2, 4).

    The exact fractions of §4.2 (an inverse computed in floating point would add rounding);
    :func:`shared.numerics.hermite.hermite_1d` at ``SAMPLE_XI`` times this is the identity.

    >>> np.round(fit_matrix()[0, 1] * 3).tolist()
    [-19.0, 24.0, -8.0, 3.0]
    """
    return np.array(
        [
            [[1.0, 0.0, 0.0, 0.0], [-19.0 / 3.0, 8.0, -8.0 / 3.0, 1.0]],
            [[0.0, 0.0, 0.0, 1.0], [-1.0, 8.0 / 3.0, -8.0, 19.0 / 3.0]],
        ]
    )


def sample_indices(levels: int) -> IntArray:
    """Lattice indices of ``xi = 0, 1/4, 3/4, 1`` after ``levels`` (>= 2) splits."""
    q = 2 ** (levels - 2)
    return np.array([0, q, 3 * q, 4 * q])


def fit_elements(points: FloatArray, lattice: IntArray, levels: int) -> FloatArray:
    """Per-element Hermite DOFs, shape (E, 2**D nodes, 2**D slots, 3).

    Node ``n = c1 + 2 c2 (+ 4 c3)`` and slot ``k = b1 + 2 b2 (+ 4 b3)`` (binary order, as in
    :mod:`shared.numerics.tricubic`).
    """
    if levels < 2:
        raise ValueError(f"the derivative fit needs at least 2 levels of subdivision, got {levels}")
    dim = lattice.ndim - 1
    s = sample_indices(levels)
    sub = lattice[np.ix_(np.arange(lattice.shape[0]), *([s] * dim))]
    P = points[sub]  # (E, 4, 4[, 4], 3) indexed [e, s1, s2, s3]
    T = fit_matrix().reshape(4, 4)  # rows 2c + b
    if dim == 2:
        X = np.einsum("ai,bj,eijx->eabx", T, T, P)  # a = 2 c1 + b1, b = 2 c2 + b2
        X = X.reshape(-1, 2, 2, 2, 2, 3)  # e, c1, b1, c2, b2
        X = X.transpose(0, 3, 1, 4, 2, 5)  # e, c2, c1, b2, b1
        return X.reshape(-1, 4, 4, 3)
    X = np.einsum("ai,bj,ck,eijkx->eabcx", T, T, T, P, optimize=True)
    X = X.reshape(-1, 2, 2, 2, 2, 2, 2, 3)  # e, c1, b1, c2, b2, c3, b3
    X = X.transpose(0, 5, 3, 1, 6, 4, 2, 7)  # e, c3, c2, c1, b3, b2, b1
    return X.reshape(-1, 8, 8, 3)
