"""Active stress along fibres: S_a = T_a (f⊗f + η (s⊗s + n⊗n)).

The second Piola–Kirchhoff form with no stretch scaling, as the Land 2015 Problem 3
requires (``../shared/docs/verification-benchmarks.md`` §2 Problem 3); η is the optional
transverse fraction. :func:`active_stress_tensor` is the static form (no tangent).

A tension model with state per quadrature point (physiology.md §2.4–2.5, the Lumens
model of the heartbeat) gives ``sigma(I4)`` and ``dsigma/dI4`` at the current fibre stretch
``I4 = f·C f``; :func:`active_terms` turns them into the stress and its tangent:
``S_act = sigma A`` with ``A = (1 − η) f⊗f + η I`` (= f⊗f + η(s⊗s + n⊗n) in terms of
``1 − η`` on the fibre: for an orthonormal frame ``I = f⊗f + s⊗s + n⊗n``, so
``(1 − η) f⊗f + η I = f⊗f + η (s⊗s + n⊗n)``, the same tensor), and
``ℂ_act = 2 dS_act/dC = 2 (dsigma/dI4) A ⊗ M``, ``M = f⊗f`` — not major-symmetric
(physiology.md §2.5), so the assembled tangent is not symmetric.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..fem.voigt import stress_to_voigt


def active_stress_tensor(
    frames: NDArray[np.float64], tension: NDArray[np.float64] | float, transverse_fraction: float = 0.0
) -> NDArray[np.float64]:
    """S_a (E, q, 3, 3) in kPa for frames (E, q, 3, 3) and tension (E, q) or scalar (kPa)."""
    f, s, n = frames[..., 0], frames[..., 1], frames[..., 2]
    out = f[..., :, None] * f[..., None, :]
    if transverse_fraction:
        out = out + transverse_fraction * (
            s[..., :, None] * s[..., None, :] + n[..., :, None] * n[..., None, :]
        )
    return np.asarray(tension)[..., None, None] * out if np.ndim(tension) else tension * out


def fibre_invariant(frames: NDArray[np.float64], C: NDArray[np.float64]) -> NDArray[np.float64]:
    """I4 = f·C f (...,) for frames (..., 3, 3) (fibre = column 0) and C (..., 3, 3)."""
    f = frames[..., 0]
    return np.einsum("...i,...ij,...j->...", f, C, f)


def active_terms(
    frames: NDArray[np.float64],
    sigma: NDArray[np.float64],
    dsigma_dI4: NDArray[np.float64],
    eta: float | NDArray[np.float64] = 0.0,
    with_tangent: bool = True,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Active S (..., 3, 3) and Voigt tangent dS/dE (..., 6, 6) (kPa); see the module docstring.

    ``frames`` (..., 3, 3) columns f, s, n; ``sigma``, ``dsigma_dI4`` (...) in kPa; ``eta``
    scalar or (...) transverse fraction. The tangent row index is the stress component,
    the column the engineering strain: ``D[v, w] = 2 dsigma a_v m_w`` (M : dE = m · e).
    """
    f = frames[..., 0]
    M = f[..., :, None] * f[..., None, :]
    eta = np.asarray(eta, dtype=float)
    A = (1.0 - eta)[..., None, None] * M + eta[..., None, None] * np.eye(3)
    S = np.asarray(sigma)[..., None, None] * A
    if not with_tangent:
        return S, None
    a, m = stress_to_voigt(A), stress_to_voigt(M)
    D = (2.0 * np.asarray(dsigma_dI4))[..., None, None] * a[..., :, None] * m[..., None, :]
    return S, D
