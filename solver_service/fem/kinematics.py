"""Deformation gradient and strain–displacement operators at stacked quadrature points.

Shapes: ``Ec`` elements of a chunk, ``q`` quadrature points, 64 tricubic element values.
``G[e, q, a, J] = dN_a/dX_J`` (reference gradients, 1/mm); element displacement values
``ue[e, a, i]`` (mm). Displacement is interpolated exactly like the geometry, through the
document's local-to-global map (``../shared/docs/hermite-subdivision.md`` §1.3).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .voigt import PAIRS


def deformation_gradient(G: NDArray[np.float64], ue: NDArray[np.float64]) -> NDArray[np.float64]:
    """F = I + Grad u, shape (Ec, q, 3, 3) with ``F[e, q, i, J]``."""
    return np.eye(3) + np.einsum("eai,eqaJ->eqiJ", ue, G, optimize=True)


def strain_operator(F: NDArray[np.float64], G: NDArray[np.float64]) -> NDArray[np.float64]:
    """B with ``dE_voigt = B du``: shape (Ec, q, 6, 64 * 3), element dof ``a * 3 + k``.

    dE = sym(Fᵀ Grad du); for du = e_k N_a, dE_IJ = ½(F_kI G_aJ + F_kJ G_aI). Engineering
    Voigt (shear rows 2E_IJ) so that ``δE : ℂ : dE = δeᵀ D de``.
    """
    I, J = PAIRS[:, 0], PAIRS[:, 1]
    # FG[e, q, v, a, k] = F_kI(v) G_aJ(v)
    FI = F[:, :, :, I]  # (Ec, q, 3k, 6)
    FJ = F[:, :, :, J]
    GI = G[:, :, :, I]  # (Ec, q, 64, 6)
    GJ = G[:, :, :, J]
    B = np.einsum("eqkv,eqav->eqvak", FI, GJ, optimize=True)
    B += np.einsum("eqkv,eqav->eqvak", FJ, GI, optimize=True)
    B[:, :, :3] *= 0.5
    return B.reshape(F.shape[0], F.shape[1], 6, -1)


def det3(A: NDArray[np.float64]) -> NDArray[np.float64]:
    """Determinants of stacked 3x3 matrices (..., 3, 3), closed form (no LAPACK call per matrix)."""
    return (
        A[..., 0, 0] * (A[..., 1, 1] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 1])
        - A[..., 0, 1] * (A[..., 1, 0] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 0])
        + A[..., 0, 2] * (A[..., 1, 0] * A[..., 2, 1] - A[..., 1, 1] * A[..., 2, 0])
    )


def inv3(A: NDArray[np.float64], det: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Inverses of stacked 3x3 matrices by the adjugate; ``det`` may be passed if known."""
    d = det3(A) if det is None else det
    out = np.empty_like(A)
    out[..., 0, 0] = A[..., 1, 1] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 1]
    out[..., 0, 1] = A[..., 0, 2] * A[..., 2, 1] - A[..., 0, 1] * A[..., 2, 2]
    out[..., 0, 2] = A[..., 0, 1] * A[..., 1, 2] - A[..., 0, 2] * A[..., 1, 1]
    out[..., 1, 0] = A[..., 1, 2] * A[..., 2, 0] - A[..., 1, 0] * A[..., 2, 2]
    out[..., 1, 1] = A[..., 0, 0] * A[..., 2, 2] - A[..., 0, 2] * A[..., 2, 0]
    out[..., 1, 2] = A[..., 0, 2] * A[..., 1, 0] - A[..., 0, 0] * A[..., 1, 2]
    out[..., 2, 0] = A[..., 1, 0] * A[..., 2, 1] - A[..., 1, 1] * A[..., 2, 0]
    out[..., 2, 1] = A[..., 0, 1] * A[..., 2, 0] - A[..., 0, 0] * A[..., 2, 1]
    out[..., 2, 2] = A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]
    return out / np.where(d == 0, 1.0, d)[..., None, None]
