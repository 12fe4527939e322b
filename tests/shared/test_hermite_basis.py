"""The element before the solver: nodality, partition of unity and derivatives (house style habit 8)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from shared.numerics.hermite import hermite_1d
from shared.numerics.tricubic import tensor_basis, tricubic_basis

EPS = np.finfo(float).eps


def test_1d_nodality():
    # phi[2c+b] has derivative order b equal to 1 at end c and all other end DOFs zero.
    for c, xi in enumerate((0.0, 1.0)):
        for order in (0, 1):
            vals = hermite_1d([xi], order)[:, 0]
            expected = np.zeros(4)
            expected[2 * c + order] = 1.0
            assert_allclose(vals, expected, atol=10 * EPS)


@pytest.mark.parametrize("order", [0, 1, 2])
def test_1d_derivatives_match_finite_differences(order):
    xi = np.linspace(0.05, 0.95, 13)
    h = 1e-6
    fd = (hermite_1d(xi + h, order) - hermite_1d(xi - h, order)) / (2 * h)
    # Central differences on cubics: error h^2 * f''' / 6 ~ 1e-12 plus round-off eps/h ~ 1e-10.
    assert_allclose(hermite_1d(xi, order + 1), fd, atol=1e-8)


def test_third_derivative_is_constant_and_fourth_vanishes():
    xi = np.array([0.1, 0.7])
    assert_allclose(hermite_1d(xi, 3), np.repeat([[12.0], [6.0], [-12.0], [6.0]], 2, axis=1))
    assert_allclose(hermite_1d(xi, 4), 0.0)


def test_tricubic_nodality_for_every_dof():
    # d^b Psi_{c,b'} (c') = delta_cc' delta_bb' for all 64 x 64 (node, slot) pairs.
    for node in range(8):
        corner = np.array([[node & 1, (node >> 1) & 1, (node >> 2) & 1]], dtype=float)
        for slot in range(8):
            orders = (slot & 1, (slot >> 1) & 1, (slot >> 2) & 1)
            vals = tensor_basis(corner, orders)[0]
            expected = np.zeros(64)
            expected[node * 8 + slot] = 1.0
            assert_allclose(vals, expected, atol=1e-14)


def test_tricubic_partition_of_unity_and_gradient_sum():
    rng = np.random.default_rng(0)
    xi = rng.random((50, 3))
    phi, dphi = tricubic_basis(xi)
    value_slots = np.arange(8) * 8  # slot 0 of each node
    assert_allclose(phi[:, value_slots].sum(axis=1), 1.0, rtol=0, atol=1e-14)
    assert_allclose(dphi[:, value_slots].sum(axis=1), 0.0, atol=1e-13)


def test_tricubic_gradients_match_finite_differences():
    rng = np.random.default_rng(1)
    xi = 0.1 + 0.8 * rng.random((20, 3))
    _, dphi = tricubic_basis(xi)
    h = 1e-6
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        fd = (tensor_basis(xi + e) - tensor_basis(xi - e)) / (2 * h)
        assert_allclose(dphi[..., i], fd, atol=1e-8)
