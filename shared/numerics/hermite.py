"""One-dimensional cubic Hermite basis on xi in [0, 1].

The four functions, in the order used everywhere in this project (see
``../shared/docs/hermite-subdivision.md`` §1.1), are indexed by ``2*c + b`` where
``c`` is the end (0 at xi = 0, 1 at xi = 1) and ``b`` the derivative order that the
function interpolates (0 value, 1 first derivative)::

    phi[0] = 1 - 3 xi^2 + 2 xi^3     value at 0
    phi[1] = xi (xi - 1)^2           d/dxi at 0
    phi[2] = 3 xi^2 - 2 xi^3         value at 1
    phi[3] = xi^2 (xi - 1)           d/dxi at 1
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def hermite_1d(xi: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
    """Evaluate the cubic Hermite basis or one of its derivatives.

    Parameters
    ----------
    xi : array_like, shape (n,)
        Element coordinates (dimensionless), usually in [0, 1].
    derivative : {0, 1, 2, 3}
        Order of the derivative with respect to xi.

    Returns
    -------
    ndarray, shape (4, n)
        ``out[2*c + b, i]`` is the ``derivative``-th xi-derivative of the function that
        interpolates derivative order ``b`` at end ``c``, evaluated at ``xi[i]``.

    Examples
    --------
    >>> hermite_1d([0.0, 1.0]).round(12).tolist()
    [[1.0, 0.0], [0.0, 0.0], [0.0, 1.0], [0.0, 0.0]]
    """
    x = np.asarray(xi, dtype=np.float64).reshape(-1)
    one = np.ones_like(x)
    zero = np.zeros_like(x)
    rows: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    if derivative == 0:
        rows = (1 - 3 * x**2 + 2 * x**3, x - 2 * x**2 + x**3, 3 * x**2 - 2 * x**3, x**3 - x**2)
    elif derivative == 1:
        rows = (-6 * x + 6 * x**2, 1 - 4 * x + 3 * x**2, 6 * x - 6 * x**2, 3 * x**2 - 2 * x)
    elif derivative == 2:
        rows = (-6 + 12 * x, -4 + 6 * x, 6 - 12 * x, 6 * x - 2)
    elif derivative == 3:
        rows = (12 * one, 6 * one, -12 * one, 6 * one)
    elif derivative > 3:
        rows = (zero, zero, zero, zero)
    else:
        raise ValueError(f"derivative must be a non-negative integer, got {derivative}")
    return np.stack(rows)
