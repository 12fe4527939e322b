"""Reference geometry at quadrature points: the fixed part of every assembly.

Everything here depends only on the reference mesh and the quadrature order, so it is
computed once per simulation and reused by every Newton iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from shared.documents.mesh_document import MeshDocument
from shared.numerics.geometry import at_reference_points
from shared.numerics.quadrature import gauss_tensor
from shared.numerics.tricubic import tricubic_basis


def trilinear_basis(xi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Trilinear Lagrange basis on the element corners (local node order), shape (q, 8)."""
    out = np.ones((xi.shape[0], 8))
    for n in range(8):
        for i in range(3):
            c = (n >> i) & 1
            out[:, n] *= xi[:, i] if c else 1.0 - xi[:, i]
    return out


@dataclass(frozen=True)
class Space:
    """Quadrature data of a mesh (arrays stacked over elements E and points q).

    Attributes
    ----------
    points : (q, 3) reference xi; ``weights`` (q,) sum to 1.
    phi : (q, 64) tricubic basis; ``dphi`` (q, 64, 3) its xi-derivatives.
    psi : (q, 8) trilinear pressure basis.
    X : (E, 64, 3) reference element values (mm).
    Xq : (E, q, 3) reference positions of the quadrature points (mm).
    G : (E, q, 64, 3) reference basis gradients dN/dX (1/mm).
    dV : (E, q) quadrature weight times det(dX/dxi) (mm^3).
    detJ : (E, q) det(dX/dxi) (mm^3 per unit xi volume).
    """

    points: NDArray[np.float64]
    weights: NDArray[np.float64]
    phi: NDArray[np.float64]
    dphi: NDArray[np.float64]
    psi: NDArray[np.float64]
    X: NDArray[np.float64]
    Xq: NDArray[np.float64]
    G: NDArray[np.float64]
    dV: NDArray[np.float64]
    detJ: NDArray[np.float64]

    @property
    def n_elements(self) -> int:
        return int(self.X.shape[0])

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])


def build_space(mesh: MeshDocument, order: int = 4) -> Space:
    """Quadrature data for ``mesh`` with ``order``³ Gauss points per element.

    4 is the default of ``../shared/docs/physiology.md`` §1.5; 5 integrates the divergence
    terms of a curved (tricubic) element exactly, which the patch test on a curved mesh
    needs.
    """
    quad = gauss_tensor(order)
    phi, dphi = tricubic_basis(quad.points)
    X = mesh.element_values()
    Xq, Jac = at_reference_points(X, quad.points)  # Jac[e, q, i, k] = dX_i/dxi_k
    detJ = np.linalg.det(Jac)
    safe = np.where(np.abs(detJ) > 0, 1.0, 0.0)[..., None, None]
    inv = np.linalg.inv(np.where(safe > 0, Jac, np.eye(3)))  # inv[e, q, k, J] = dxi_k/dX_J
    G = np.einsum("qak,eqkJ->eqaJ", dphi, inv, optimize=True)
    return Space(
        points=quad.points,
        weights=quad.weights,
        phi=phi,
        dphi=dphi,
        psi=trilinear_basis(quad.points),
        X=X,
        Xq=Xq,
        G=G,
        dV=quad.weights[None, :] * detJ,
        detJ=detJ,
    )
