"""The boundary scaled Jacobian: folds on an element's faces that its Gauss points miss."""

from __future__ import annotations

import numpy as np
import pytest

from shared.numerics.quadrature import gauss_tensor
from shared.subdivision.quality import boundary_points, boundary_scaled_jacobians, scaled_jacobians


def _folded_at_top(c: float) -> np.ndarray:
    """One tricubic element of x = (xi1, xi2, xi3 - c xi3^3), shape (1, 64, 3): a cubic in xi3
    alone, so the Hermite element is exact. dz/dxi3 = 1 - 3 c xi3^2, and J = diag(1, 1, dz/dxi3):
    the scaled Jacobian is the sign of dz/dxi3, +1 below xi3 = 1/sqrt(3c) and -1 above."""
    X = np.zeros((1, 64, 3))
    for node in range(8):
        c1, c2, c3 = node & 1, (node >> 1) & 1, (node >> 2) & 1
        a = node * 8
        X[0, a + 0] = (c1, c2, c3 - c * c3**3)  # values
        X[0, a + 1, 0] = 1.0  # dx/dxi1
        X[0, a + 2, 1] = 1.0  # dy/dxi2
        X[0, a + 4, 2] = 1.0 - 3.0 * c * c3**2  # dz/dxi3
    return X


def test_points_are_on_the_faces_and_not_at_the_corners():
    p = boundary_points(5)
    # 5^3 lattice points minus the 3^3 interior ones, minus the 8 corners
    assert p.shape == (125 - 27 - 8, 3)
    assert np.all(np.any((p == 0) | (p == 1), axis=1))
    assert not np.any(np.all((p == 0) | (p == 1), axis=1))


def test_a_fold_on_the_top_face_is_seen_there_and_not_at_the_gauss_points():
    # c = 0.36: the fold starts at xi3 = 1/sqrt(1.08) = 0.962, above the last 4-point Gauss
    # point (0.9306), so every Gauss point has scaled Jacobian exactly +1 and the top face -1
    X = _folded_at_top(0.36)
    assert gauss_tensor(4).points[:, 2].max() < 1 / np.sqrt(3 * 0.36)
    gmin, _ = scaled_jacobians(X)
    assert gmin[0] == pytest.approx(1.0, abs=1e-12)
    assert boundary_scaled_jacobians(X)[0] == pytest.approx(-1.0, abs=1e-12)
    # no fold (c = 0.2: dz/dxi3 >= 0.4): +1 on the boundary as well
    assert boundary_scaled_jacobians(_folded_at_top(0.2))[0] == pytest.approx(1.0, abs=1e-12)
