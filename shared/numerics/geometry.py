"""Evaluate a Hermite mesh (or any field interpolated like it) at points, all elements at once.

Every function takes the element values ``X`` of shape (E, 64, c) — from
:meth:`shared.documents.mesh_document.MeshDocument.element_values` for the geometry, or for any
parameter array carried by the same local-to-global map (a displacement, a deformed state).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .quadrature import Quadrature, gauss_tensor
from .tricubic import tricubic_basis


def at_reference_points(
    X: NDArray[np.float64], xi: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Field and xi-gradient at the same reference points in every element.

    Parameters
    ----------
    X : ndarray, shape (E, 64, c)
        Element values.
    xi : array_like, shape (q, 3)

    Returns
    -------
    values : ndarray, shape (E, q, c)
    gradients : ndarray, shape (E, q, c, 3)
        ``gradients[e, p, a, i] = d X_a / d xi_i``.
    """
    phi, dphi = tricubic_basis(xi)
    values = np.einsum("qa,eac->eqc", phi, X, optimize=True)
    grads = np.einsum("qai,eac->eqci", dphi, X, optimize=True)
    return values, grads


def at_points(
    X: NDArray[np.float64], elements: ArrayLike, xi: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Field and xi-gradient at one reference point per entry, in the given elements.

    Parameters
    ----------
    X : ndarray, shape (E, 64, c)
    elements : array_like of int, shape (k,)
    xi : array_like, shape (k, 3)

    Returns
    -------
    values : ndarray, shape (k, c)
    gradients : ndarray, shape (k, c, 3)
    """
    el = np.asarray(elements, dtype=np.int64).reshape(-1)
    phi, dphi = tricubic_basis(xi)
    Xe = X[el]
    return np.einsum("ka,kac->kc", phi, Xe), np.einsum("kai,kac->kci", dphi, Xe)


def jacobian_determinants(
    X: NDArray[np.float64], quadrature: Quadrature | None = None
) -> NDArray[np.float64]:
    """det(dx/dxi) at quadrature points (mm^3 per unit reference volume), shape (E, q)."""
    quad = quadrature or gauss_tensor(4)
    _, J = at_reference_points(X, quad.points)
    return np.linalg.det(J)


def element_volumes(X: NDArray[np.float64], quadrature: Quadrature | None = None) -> NDArray[np.float64]:
    """Volume of each element (mm^3), shape (E,).

    5 points per direction integrate det J of a tricubic element exactly (it has degree
    8 in each xi), so the default is exact for the Hermite geometry.
    """
    quad = quadrature or gauss_tensor(5)
    return jacobian_determinants(X, quad) @ quad.weights
