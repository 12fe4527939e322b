"""Voigt notation shared by the kinematics, the kernels and every material.

Strain-like quantities use *engineering* Voigt vectors ``[E11, E22, E33, 2E23, 2E13, 2E12]``,
stress-like ones tensor components ``[S11, S22, S33, S23, S13, S12]``, so ``S : dE = s . e``
and a material tangent ``D = dS/dE`` is the 6x6 matrix with ``ds = D de``
(``../shared/docs/physiology.md`` §1.4: ``ℂ = 2 dS/dC = dS/dE``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

PAIRS = np.array([[0, 0], [1, 1], [2, 2], [1, 2], [0, 2], [0, 1]], dtype=np.int64)
SHEAR = np.array([False, False, False, True, True, True])
ONE = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])


def stress_to_voigt(S: NDArray[np.float64]) -> NDArray[np.float64]:
    """Symmetric tensors (..., 3, 3) to tensor-component Voigt vectors (..., 6)."""
    return S[..., PAIRS[:, 0], PAIRS[:, 1]]


def strain_to_voigt(E: NDArray[np.float64]) -> NDArray[np.float64]:
    """Symmetric strain tensors (..., 3, 3) to engineering Voigt vectors (..., 6)."""
    return stress_to_voigt(E) * np.where(SHEAR, 2.0, 1.0)


def voigt_to_tensor(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Tensor-component Voigt (..., 6) back to symmetric tensors (..., 3, 3)."""
    out = np.empty((*s.shape[:-1], 3, 3))
    for a, (i, j) in enumerate(PAIRS):
        out[..., i, j] = s[..., a]
        out[..., j, i] = s[..., a]
    return out


def symmetric_product(A: NDArray[np.float64]) -> NDArray[np.float64]:
    """Voigt matrix (..., 6, 6) of the tensor ``½(A_ik A_jl + A_il A_jk)`` for symmetric A.

    This is ``𝕀_A`` of ``../shared/docs/physiology.md`` §1.4 (used with A = C⁻¹); applied to an
    engineering strain vector it returns the tensor components of ``A dE A``.
    """
    i, j = PAIRS[:, 0], PAIRS[:, 1]
    k, l = PAIRS[:, 0], PAIRS[:, 1]
    t1 = A[..., i[:, None], k[None, :]] * A[..., j[:, None], l[None, :]]
    t2 = A[..., i[:, None], l[None, :]] * A[..., j[:, None], k[None, :]]
    return 0.5 * (t1 + t2)


def frame_transform(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Matrix ``T`` (..., 6, 6) with ``e' = T e`` for engineering strains in the frame R.

    ``R`` (..., 3, 3) has the local unit axes (f, s, n) as columns; ``E' = Rᵀ E R``. Stresses
    and tangents go back with ``s = Tᵀ s'`` and ``D = Tᵀ D' T`` (energy conjugacy).

    Closed form: the engineering strain e_w (w = (p, q)) is the tensor ½(e_p⊗e_q + e_q⊗e_p)
    (e_p⊗e_p for p = q), so ``E'_IJ = Σ_w e_w ½(R_pI R_qJ + R_qI R_pJ)`` and row v = (I, J)
    of T is that times 2 for a shear row. Gathered in one fancy-index product (the Guccione
    law calls this at every point of every evaluation).
    """
    I, J = PAIRS[:, 0][:, None], PAIRS[:, 1][:, None]
    p, q = PAIRS[:, 0][None, :], PAIRS[:, 1][None, :]
    mult = np.where(SHEAR, 1.0, 0.5)[:, None]  # ½ of the symmetrised pair, doubled on shear rows
    return mult * (R[..., p, I] * R[..., q, J] + R[..., q, I] * R[..., p, J])
