"""The 16-/64-point Hermite fit (§4.2): exact on bi/tricubic data (T8)."""

import numpy as np
from numpy.testing import assert_allclose

from shared.numerics.hermite import hermite_1d
from shared.numerics.tricubic import tensor_basis
from shared.subdivision.fit import SAMPLE_XI, fit_elements, fit_matrix, sample_indices


def _poly(coef, xi, order):
    """Value (order all 0) or mixed derivative of sum c[a,b,c] x^a y^b z^c at points xi (q, D)."""
    dim = xi.shape[1]
    out = np.zeros(xi.shape[0])
    for idx in np.ndindex(*coef.shape):
        term = np.full(xi.shape[0], float(coef[idx]))
        for d in range(dim):
            p, k = idx[d], order[d]
            if k > p:
                term[:] = 0.0
                break
            term *= np.prod(np.arange(p - k + 1, p + 1)) * xi[:, d] ** (p - k)
        out += term
    return out


def test_fit_matrix_inverts_the_hermite_basis_at_the_samples():
    assert_allclose(fit_matrix().reshape(4, 4) @ hermite_1d(SAMPLE_XI).T, np.eye(4), atol=1e-15)
    assert sample_indices(2).tolist() == [0, 1, 3, 4] and sample_indices(3).tolist() == [0, 2, 6, 8]


def test_t8_fit_is_exact_on_bicubic_and_tricubic_data():
    rng = np.random.default_rng(8)
    for dim in (2, 3):
        # small integer coefficients: samples at dyadic xi are exact, so only the fit rounds
        coef = rng.integers(-3, 4, size=(4,) * dim)
        g = np.linspace(0, 1, 5)
        xi = np.stack([a.reshape(-1) for a in np.meshgrid(*[g] * dim, indexing="ij")], 1)
        vals = np.stack([_poly(coef, xi, (0,) * dim)] * 3, axis=1)
        lattice = np.arange(5**dim).reshape((1,) + (5,) * dim)
        X = fit_elements(vals, lattice, 2)[0]  # (2^D nodes, 2^D slots, 3)
        scale = np.abs(vals).max()
        for node in range(2**dim):
            corner = np.array([[(node >> d) & 1 for d in range(dim)]], dtype=float)
            for slot in range(2**dim):
                order = tuple((slot >> d) & 1 for d in range(dim))
                assert abs(X[node, slot, 0] - _poly(coef, corner, order)[0]) <= 1e-13 * scale
        # interior values of the fitted element equal the polynomial
        pts = rng.random((50, dim))
        fitted = tensor_basis(pts) @ X.reshape(-1, 3)[:, 0]
        assert_allclose(fitted, _poly(coef, pts, (0,) * dim), rtol=0, atol=1e-13 * scale)
