"""Multilinear jets: exact mixed first-order derivatives of analytic maps.

A :class:`Jet` holds, for a scalar function f(p1, p2, p3), the eight values
``d^{|b|} f / prod_i dp_i^{b_i}`` for ``b`` in {0,1}^3, in the binary slot order of
:mod:`shared.numerics.tricubic` (f, f1, f2, f12, f3, f13, f23, f123). These are exactly the DOFs
of a tricubic Hermite node, so a template written as an analytic map of its parametric
coordinates gets exact nodal derivatives (``../shared/docs/hermite-subdivision.md`` §1.2)
by evaluating it once on jets. Arithmetic is that of hyper-dual numbers with three
nilpotent units (e_i^2 = 0): no truncation error, unlike finite differences.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

# Pairs (i, j) with i | j = k and i & j = 0, for every slot k: the product rule terms.
_PRODUCT_TERMS = [[(i, k ^ i) for i in range(8) if (i & k) == i] for k in range(8)]
# Set partitions of each slot into blocks, used by the Faa di Bruno formula below.


def _partitions(mask: int) -> list[list[int]]:
    """All partitions of the bit set ``mask`` into non-empty blocks (bit masks)."""
    if mask == 0:
        return [[]]
    low = mask & -mask
    rest = mask ^ low
    out: list[list[int]] = []
    sub = rest
    while True:
        block = low | sub
        for tail in _partitions(rest ^ sub):
            out.append([block, *tail])
        if sub == 0:
            break
        sub = (sub - 1) & rest
    return out


_PARTITIONS = [_partitions(k) for k in range(8)]


class Jet:
    """A scalar (array) field with its multilinear derivatives in three parameters.

    Parameters
    ----------
    coeffs : ndarray, shape (8, ...)
        Slot-ordered derivative values.
    """

    __slots__ = ("c",)

    def __init__(self, coeffs: ArrayLike) -> None:
        self.c = np.asarray(coeffs, dtype=np.float64)

    @staticmethod
    def variable(value: ArrayLike, direction: int) -> Jet:
        """The independent parameter ``p_direction`` (0, 1, 2) at ``value``."""
        v = np.asarray(value, dtype=np.float64)
        c = np.zeros((8, *v.shape))
        c[0] = v
        c[1 << direction] = 1.0
        return Jet(c)

    @staticmethod
    def constant(value: ArrayLike) -> Jet:
        v = np.asarray(value, dtype=np.float64)
        c = np.zeros((8, *v.shape))
        c[0] = v
        return Jet(c)

    def _lift(self, other: Jet | ArrayLike) -> Jet:
        return other if isinstance(other, Jet) else Jet.constant(other)

    def _aligned(self, other: Jet | ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Coefficients of self and other with the field axes broadcastable (slot axis first)."""
        a, b = self.c, self._lift(other).c
        nd = max(a.ndim, b.ndim)
        a = a.reshape(a.shape[:1] + (1,) * (nd - a.ndim) + a.shape[1:])
        b = b.reshape(b.shape[:1] + (1,) * (nd - b.ndim) + b.shape[1:])
        return a, b

    def __add__(self, other: Jet | ArrayLike) -> Jet:
        a, b = self._aligned(other)
        return Jet(a + b)

    __radd__ = __add__

    def __neg__(self) -> Jet:
        return Jet(-self.c)

    def __sub__(self, other: Jet | ArrayLike) -> Jet:
        return self + (-self._lift(other))

    def __rsub__(self, other: Jet | ArrayLike) -> Jet:
        return self._lift(other) - self

    def __mul__(self, other: Jet | ArrayLike) -> Jet:
        a, b = self._aligned(other)
        out = np.zeros((8, *np.broadcast_shapes(a.shape[1:], b.shape[1:])))
        for k in range(8):
            for i, j in _PRODUCT_TERMS[k]:
                out[k] = out[k] + a[i] * b[j]
        return Jet(out)

    __rmul__ = __mul__

    def __truediv__(self, other: Jet | ArrayLike) -> Jet:
        return self * self._lift(other).apply(lambda x: (1 / x, -1 / x**2, 2 / x**3, -6 / x**4))

    def __rtruediv__(self, other: Jet | ArrayLike) -> Jet:
        return self._lift(other) / self

    def apply(self, derivs: Callable[[NDArray[np.float64]], tuple]) -> Jet:  # type: ignore[type-arg]
        """Compose with a scalar function given its value and first three derivatives.

        ``derivs(x) -> (f, f', f'', f''')``; the mixed derivatives follow from the
        multivariate Faa di Bruno formula over set partitions of each slot.
        """
        f = derivs(self.c[0])
        out = np.zeros_like(self.c)
        for k in range(8):
            total = np.zeros_like(self.c[0])
            for part in _PARTITIONS[k]:
                term = np.asarray(f[len(part)], dtype=np.float64) * np.ones_like(self.c[0])
                for block in part:
                    term = term * self.c[block]
                total = total + term
            out[k] = total
        return Jet(out)


def sin(x: Jet) -> Jet:
    return x.apply(lambda v: (np.sin(v), np.cos(v), -np.sin(v), -np.cos(v)))


def cos(x: Jet) -> Jet:
    return x.apply(lambda v: (np.cos(v), -np.sin(v), -np.cos(v), np.sin(v)))


def sqrt(x: Jet) -> Jet:
    return x.apply(lambda v: (np.sqrt(v), 0.5 / np.sqrt(v), -0.25 * v**-1.5, 0.375 * v**-2.5))


def arccos(x: Jet) -> Jet:
    def d(v: NDArray[np.float64]) -> tuple:  # type: ignore[type-arg]
        s = 1 - v**2
        return (np.arccos(v), -(s**-0.5), -v * s**-1.5, -(1 + 2 * v**2) * s**-2.5)

    return x.apply(d)
