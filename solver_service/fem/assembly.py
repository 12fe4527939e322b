"""Vectorised volume kernel: residual and tangent of a chunk of elements at once.

The numpy *reference* of the compiled kernels (:mod:`.kernels`), used by the tests that pin
them (``tests/solver/test_compiled_kernels.py``) and selectable with ``Problem.kernel``.

Weak form (total Lagrangian, ``../shared/docs/physiology.md`` §1.4), per element:

* ``R_u[a, i] = Σ_q dV (F S)_iJ G_aJ``
* ``K_uu = Σ_q dV (Bᵀ D B + G S Gᵀ ⊗ I)`` (computed as G A Gᵀ, see below)
* mixed u–p (§1.5): ``S ← S − p J C⁻¹``, ``D ← D − p J (C⁻¹⊗C⁻¹ − 2𝕀_{C⁻¹})``,
  ``R_p[c] = −Σ_q dV ψ_c (J − 1)`` and ``K_up = K_puᵀ = −Σ_q dV ψ_c J F⁻ᵀ_iJ G_aJ``
  (symmetric saddle point).
* penalty ``U = κ/2 (J − 1)²``: the same terms with ``p = −U'(J)`` plus ``J² U'' C⁻¹⊗C⁻¹``.

Every contraction is a batched einsum/matmul over (element, point); there is no loop over
elements. Shapes: Ec elements, q points, n_loc = 192 (+ n_pl pressures, ``psi`` (q, n_pl)).
An active tangent ``active_D`` (Voigt, possibly not major-symmetric: physiology.md §2.5) is
added to the material one; the product below never assumes ℂ symmetric.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .kinematics import deformation_gradient, det3, inv3
from .voigt import PAIRS, stress_to_voigt, symmetric_product

_VIDX = np.empty((3, 3), dtype=np.int64)
_VIDX[PAIRS[:, 0], PAIRS[:, 1]] = np.arange(6)
_VIDX[PAIRS[:, 1], PAIRS[:, 0]] = np.arange(6)


@dataclass
class ChunkResult:
    """Element residuals (Ec, n_loc), tangents (Ec, n_loc, n_loc) or None, min det F per element (Ec,)."""

    R: NDArray[np.float64]
    K: NDArray[np.float64] | None
    min_J: NDArray[np.float64]


def volume_chunk(
    G,
    dV,
    psi,
    ue,
    pe,
    material,
    frames,
    active_S,
    vol,
    reference_pressure,
    with_tangent: bool = True,
    active_D=None,
) -> ChunkResult:
    """Residual and tangent of one chunk.

    Parameters
    ----------
    G : (Ec, q, 64, 3) reference gradients; dV : (Ec, q) mm^3; psi : (q, n_pl) pressure basis.
    ue : (Ec, 64, 3) displacement element values (mm); pe : (Ec, n_pl) element pressures (kPa) or None.
    material : object with ``stress_tangent(C, frame)``; frames : (Ec, q, 3, 3) or None.
    active_S : (Ec, q, 3, 3) active second Piola–Kirchhoff stress (kPa) or None.
    active_D : (Ec, q, 6, 6) its tangent dS_act/dE (kPa, Voigt) or None.
    vol : ("mixed", kappa_stab) or ("penalty", kappa) or ("none", None); kappa in kPa
        (kappa_stab None or 0: pure multiplier).
    reference_pressure : float
        Hydrostatic S(C = I) of the material, cancelled by ``−s0 ln J`` in penalty form
        (physiology.md §1.6 "reference residual").
    """
    Ec, q = dV.shape
    F = deformation_gradient(G, ue)
    J = det3(F)
    min_J = J.min(axis=1)
    C = np.einsum("eqkI,eqkJ->eqIJ", F, F)
    n = Ec * q
    Cf = C.reshape(n, 3, 3)
    fr = None if frames is None else frames.reshape(n, 3, 3)
    S, D = material.stress_tangent(Cf, fr)
    S = S.reshape(Ec, q, 3, 3)
    D = D.reshape(Ec, q, 6, 6)
    if active_S is not None:
        S = S + active_S
    if active_D is not None:
        D = D + active_D
    kind, kappa = vol
    Jpos = np.where(J > 0, J, 1.0)
    if kind != "none":
        Ci = inv3(C)
        ci = stress_to_voigt(Ci)
        cc = ci[..., :, None] * ci[..., None, :]
        II = symmetric_product(Ci)
        if kind == "mixed":
            p = pe @ psi.T  # (Ec, q)
            D = D - (p * J)[..., None, None] * (cc - 2.0 * II)
            S = S - (p * J)[..., None, None] * Ci
            if kappa:
                # stabilising energy U = κ (J − 1 − ln J) on top of the multiplier: zero with
                # zero slope at J = 1, so the continuum solution is unchanged; it controls the
                # volumetric modes the trilinear pressure cannot see, where laws of E alone
                # (Guccione) soften in compression and the tangent goes indefinite. Its
                # curvature at J = 1 is κ, as the earlier κ/2 (J − 1)², but it grows without
                # bound as J → 0: the quadratic's bounded energy let Gauss points of Land P3's
                # collapsed apex (12x8x2) collapse to J ~ 6e-6 under the fibres' tension,
                # where the line search (det F > 0) stalled. S_vol = J U' C⁻¹ = κ (J − 1) C⁻¹.
                hyd = kappa * (J - 1.0)
                S = S + hyd[..., None, None] * Ci
                D = D + (kappa * J)[..., None, None] * cc - 2.0 * hyd[..., None, None] * II
        else:
            # penalty plus the -s0 ln J correction: S_vol = (J U' - s0) C^-1
            hyd = kappa * J * (J - 1.0) - reference_pressure
            S = S + hyd[..., None, None] * Ci
            D = D + (kappa * J * (2.0 * J - 1.0))[..., None, None] * cc - 2.0 * hyd[..., None, None] * II
    FS = F @ S
    Ru = np.einsum("eqiJ,eqaJ,eq->eai", FS, G, dV, optimize=True).reshape(Ec, 192)
    n_loc = 192 + (psi.shape[1] if kind == "mixed" else 0)
    R = np.zeros((Ec, n_loc))
    R[:, :192] = Ru
    if kind == "mixed":
        R[:, 192:] = -np.einsum("eq,qc->ec", dV * (J - 1.0), psi)
    if not with_tangent:
        return ChunkResult(R=R, K=None, min_J=min_J)
    # K[a i, b k] = Σ_q dV G_aJ A_iJkL G_bL with A_iJkL = F_iI ℂ_IJKL F_kK + S_JL δ_ik:
    # one (64 x 3q) @ (3q x 576) product per element, half the work of Bᵀ D B.
    nq = Ec * q
    Cfull = D[..., _VIDX[:, :, None, None], _VIDX[None, None, :, :]].reshape(nq, 3, 27)  # ℂ_I(JKL)
    Fn = F.reshape(nq, 3, 3)
    T1 = (Fn @ Cfull).reshape(nq, 9, 3, 3)  # [iJ, K, L]
    A = (T1.transpose(0, 1, 3, 2) @ Fn.transpose(0, 2, 1)[:, None]).transpose(0, 1, 3, 2)  # [iJ, k, L]
    A = A.reshape(nq, 3, 3, 3, 3) + S.reshape(nq, 1, 3, 1, 3) * np.eye(3)[None, :, None, :, None]
    A *= dV.reshape(nq, 1, 1, 1, 1)
    Y = A.reshape(nq, 27, 3) @ G.reshape(nq, 64, 3).transpose(0, 2, 1)  # [(i J k), b]
    Y = Y.reshape(Ec, q, 3, 3, 3 * 64).transpose(0, 1, 3, 2, 4).reshape(Ec, q * 3, 9 * 64)
    Gt = G.transpose(0, 2, 1, 3).reshape(Ec, 64, q * 3)
    Kuu = (Gt @ Y).reshape(Ec, 64, 3, 3, 64).transpose(0, 1, 2, 4, 3)
    K = np.zeros((Ec, n_loc, n_loc))
    K[:, :192, :192] = Kuu.reshape(Ec, 192, 192)
    if kind == "mixed":
        Finv_T = inv3(F, J).transpose(0, 1, 3, 2)
        H = Finv_T * (Jpos * dV)[..., None, None]
        HG = np.einsum("eqiJ,eqaJ->eqai", H, G, optimize=True).reshape(Ec, q, 192)
        Kup = -np.einsum("eqd,qc->edc", HG, psi, optimize=True)
        K[:, :192, 192:] = Kup
        K[:, 192:, :192] = Kup.transpose(0, 2, 1)
    return ChunkResult(R=R, K=K, min_J=min_J)
