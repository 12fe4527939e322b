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

**Transverse directions** (``beat.active.transverse_directions``, :func:`transverse_tensor`):
``sheet_and_normal`` (the default, above) puts η on both cross-fibre directions; ``sheet`` only
on the sheet s, ``A = f⊗f + η s⊗s``. In this project's frames n is the wall normal and s the
cross-fibre direction in the wall's plane (:mod:`shared.physiology.fibres`, the ``land-helix`` rule), so
``sheet`` is the in-plane cross-fibre active stress found in biaxial tests of active
myocardium (Lin & Yin 1998, J Biomech Eng 120:504–517), with no active stress through the wall,
which would oppose its thickening (docs/regional.md "On the human LV beat"). A stays
independent of the deformation, so the tangent keeps its form.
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


TRANSVERSE_DIRECTIONS = ("sheet_and_normal", "sheet")


def transverse_tensor(
    frames: NDArray[np.float64], eta: float | NDArray[np.float64], transverse: str = "sheet_and_normal"
) -> NDArray[np.float64]:
    """A (..., 3, 3), the direction tensor of the active stress ``S = sigma A`` (module docstring).

    ``frames`` (..., 3, 3) columns f, s, n; ``eta`` scalar or (...) transverse fraction;
    ``transverse`` one of :data:`TRANSVERSE_DIRECTIONS`.
    """
    if transverse not in TRANSVERSE_DIRECTIONS:
        raise ValueError(f"transverse must be one of {TRANSVERSE_DIRECTIONS}, got {transverse!r}")
    f = frames[..., 0]
    eta = np.asarray(eta, dtype=float)
    M = f[..., :, None] * f[..., None, :]
    if transverse == "sheet":
        s = frames[..., 1]
        return M + eta[..., None, None] * (s[..., :, None] * s[..., None, :])
    return (1.0 - eta)[..., None, None] * M + eta[..., None, None] * np.eye(3)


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
    transverse: str = "sheet_and_normal",
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Active S (..., 3, 3) and Voigt tangent dS/dE (..., 6, 6) (kPa); see the module docstring.

    ``frames`` (..., 3, 3) columns f, s, n; ``sigma``, ``dsigma_dI4`` (...) in kPa; ``eta``
    scalar or (...) transverse fraction on the ``transverse`` directions
    (:func:`transverse_tensor`). The tangent row index is the stress component,
    the column the engineering strain: ``D[v, w] = 2 dsigma a_v m_w`` (M : dE = m · e).
    """
    f = frames[..., 0]
    M = f[..., :, None] * f[..., None, :]
    A = transverse_tensor(frames, eta, transverse)
    S = np.asarray(sigma)[..., None, None] * A
    if not with_tangent:
        return S, None
    a, m = stress_to_voigt(A), stress_to_voigt(M)
    D = (2.0 * np.asarray(dsigma_dI4))[..., None, None] * a[..., :, None] * m[..., None, :]
    return S, D
