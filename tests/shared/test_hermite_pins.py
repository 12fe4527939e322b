"""Pins found by the mutation pass (benchmarks/mutation_pass.py) on shared/numerics/hermite.py.

The default derivative order is the value basis (callers such as the docstring example
rely on it), and a negative order is refused with a message that says what is allowed.
"""

import numpy as np
import pytest

from shared.numerics.hermite import hermite_1d


def test_default_order_is_the_value_basis():
    xi = np.linspace(0.0, 1.0, 7)
    phi = hermite_1d(xi)
    # phi0 = 1 - 3x^2 + 2x^3 and phi2 = 3x^2 - 2x^3 (module docstring) sum to one
    np.testing.assert_allclose(phi[0], 1 - 3 * xi**2 + 2 * xi**3, atol=1e-15)
    np.testing.assert_allclose(phi[0] + phi[2], 1.0, atol=1e-15)
    np.testing.assert_array_equal(phi, hermite_1d(xi, 0))


def test_negative_order_is_refused_by_name():
    with pytest.raises(ValueError, match=r"^derivative must be a non-negative integer, got -1$"):
        hermite_1d([0.5], -1)
