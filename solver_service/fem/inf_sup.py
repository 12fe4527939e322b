"""Discrete inf–sup (LBB) constant of the mixed displacement–pressure pair on a mesh.

For the saddle point of ``../shared/docs/physiology.md`` §1.5 linearised at the reference
state, the pair (tricubic-Hermite u, pressure space ψ) is stable when

    β_h = inf_p sup_u  ∫ p div u dV / (|u|_H1 ‖p‖_L2)

stays bounded away from zero under refinement. With A the H1-seminorm Gram matrix of the
free displacement dofs, B the coupling ``∫ ψ_c div φ_a`` and M the pressure mass matrix,
β_h² is the smallest eigenvalue of the Schur complement ``Bᵀ A⁻¹ B`` relative to M
(the mass-matrix scaling makes it mesh-independent for a stable pair). Dense linear
algebra: meant for the small meshes of a stability check (a few thousand unknowns).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from shared.documents.mesh_document import MeshDocument

from .dofmap import U_DOFS, build_dofmap
from .space import build_space


@dataclass(frozen=True)
class InfSup:
    """Result of :func:`inf_sup`.

    Attributes
    ----------
    beta : float
        β_h (dimensionless; 0 for a spurious pressure mode).
    eigenvalues : (n_p,) ndarray
        All eigenvalues of ``Bᵀ A⁻¹ B v = λ M v``, ascending (β_h² is the first).
    n_u, n_p : int
        Free displacement dofs and pressure dofs.
    """

    beta: float
    eigenvalues: NDArray[np.float64]
    n_u: int
    n_p: int


def inf_sup(
    mesh: MeshDocument, fixed: NDArray[np.bool_], pressure: str = "continuous", order: int = 4
) -> InfSup:
    """β_h of ``mesh`` with displacement dofs ``fixed`` (3P,) removed; see the module docstring.

    ``pressure`` is a pressure interpolation of :func:`build_dofmap`; ``order``³ Gauss points.
    """
    space = build_space(mesh, order)
    dm = build_dofmap(mesh, fixed, pressure)
    E = mesh.n_elements
    npl = space.psi.shape[1]
    n = U_DOFS + npl
    Ke = np.zeros((E, n, n))
    gram = np.einsum("eq,eqaJ,eqbJ->eab", space.dV, space.G, space.G, optimize=True)  # (E, 64, 64)
    for i in range(3):
        Ke[:, i:U_DOFS:3, i:U_DOFS:3] = gram
    # div u at a point = Σ_a G_ai u_ai: B[a i, c] = ∫ ψ_c G_ai dV
    Be = np.einsum("eq,qc,eqai->eaic", space.dV, space.psi, space.G)
    Ke[:, :U_DOFS, U_DOFS:] = Be.reshape(E, U_DOFS, npl)
    Me = np.zeros((E, n, n))
    Me[:, U_DOFS:, U_DOFS:] = np.einsum("eq,qc,qd->ecd", space.dV, space.psi, space.psi)
    elements = np.arange(E)
    K = dm.matrix(dm.matrix_data(Ke, elements)).toarray()
    M = dm.matrix(dm.matrix_data(Me, elements)).toarray()
    nu = int(dm.free[: dm.n_u].sum())
    A, B, Mp = K[:nu, :nu], K[:nu, nu:], M[nu:, nu:]
    S = B.T @ sla.solve(A, B, assume_a="pos")
    w = sla.eigh(0.5 * (S + S.T), Mp, eigvals_only=True)
    return InfSup(beta=float(np.sqrt(max(w[0], 0.0))), eigenvalues=w, n_u=nu, n_p=int(Mp.shape[0]))
