"""shared.numerics.gauss_fields: the tensor Lagrange interpolant through the Gauss points of each element.

Exact solution: a polynomial of degree ≤ n − 1 in each ξ_d is reproduced everywhere in the
element (faces and corners included) from its n³ Gauss values; any field is reproduced at the
Gauss points themselves.
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.numerics import gauss_fields
from shared.numerics.quadrature import gauss_tensor


@pytest.mark.parametrize("order", [2, 3, 4])
def test_tensor_polynomials_of_degree_n_minus_1_are_reproduced_anywhere(order):
    rng = np.random.default_rng(order)
    E, n = 3, order
    coef = rng.normal(size=(E, n, n, n))  # coefficient of xi1^i xi2^j xi3^k per element

    def field(e, xi):
        p = [xi[:, d, None] ** np.arange(n) for d in range(3)]
        return np.einsum("vi,vj,vk,ijk->v", p[0], p[1], p[2], coef[e])

    pts = gauss_tensor(order).points
    values = np.stack([field(e, pts) for e in range(E)])  # (E, q)
    corners = np.array([[(c >> d) & 1 for d in range(3)] for c in range(8)], dtype=float)
    xi = np.concatenate([rng.random((20, 3)), corners])
    element = rng.integers(0, E, xi.shape[0])
    got = gauss_fields.evaluate(values[None], order, element, xi)[0]
    want = np.concatenate([field(int(element[i]), xi[i : i + 1]) for i in range(xi.shape[0])])
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11 * np.abs(want).max())


def test_gauss_values_are_reproduced_and_weights_sum_to_one():
    rng = np.random.default_rng(0)
    values = rng.normal(size=(2, 5, 27))  # (S, E, q)
    pts = gauss_tensor(3).points
    element = np.repeat(np.arange(5), 27)
    got = gauss_fields.evaluate(values, 3, element, np.tile(pts, (5, 1)))
    np.testing.assert_allclose(got, values.reshape(2, -1), atol=1e-12)
    np.testing.assert_allclose(gauss_fields.weights(3, rng.random((7, 3))).sum(axis=1), 1.0, atol=1e-12)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="order 3 needs 27"):
        gauss_fields.evaluate(np.zeros((2, 8)), 3, [0], [[0.5, 0.5, 0.5]])
    with pytest.raises(ValueError, match="element ids"):
        gauss_fields.evaluate(np.zeros((2, 8)), 2, [2], [[0.5, 0.5, 0.5]])
