"""Reference points located in the mesh by inverting the element map, and what is read there.

A probe is given by reference coordinates (mm). :func:`locate` finds (element, xi) with
X(element, xi) = point: first an exact node match (the apex of the LV template is a
collapsed node, where dX/dxi is singular and Newton cannot be used), otherwise a damped
Newton solve on xi in the elements nearest the point, accepting xi in [0, 1]³.

:func:`stress_at` evaluates the constitutive law at a probe exactly as the volume kernel
(:func:`solver_service.fem.assembly.volume_chunk`) does at a quadrature point: material S,
plus active S, plus the volumetric part (``../shared/docs/physiology.md`` §1.5: the mixed
``−p J C⁻¹`` with the interpolated hydrostatic pressure p and the optional stabilising
penalty, or the penalty ``(J U' − s0) C⁻¹``), and pushes it forward to the Cauchy stress
σ = F S Fᵀ / J (§1.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from shared.documents.errors import DocumentError
from shared.documents.mesh_document import MeshDocument
from shared.numerics.geometry import at_points

from .materials import Material

_CORNERS = np.array([[(n >> i) & 1 for i in range(3)] for n in range(8)], dtype=float)


def locate(
    mesh: MeshDocument, X: NDArray[np.float64], point, path: str = "probe", tol: float = 1e-9
) -> tuple[int, NDArray[np.float64]]:
    """(element, xi (3,)) of a reference point; DocumentError naming ``path`` if it is outside."""
    p = np.asarray(point, dtype=float)
    scale = float(np.ptp(mesh.node_positions, axis=0).max()) or 1.0
    nodes = mesh.node_positions
    d = np.linalg.norm(nodes - p, axis=1)
    hit = int(np.argmin(d))
    if d[hit] <= tol * scale:
        e, c = np.argwhere(mesh.elements == hit)[0]
        return int(e), _CORNERS[c].copy()
    centroids = X[:, 0::8, :].mean(axis=1)
    order = np.argsort(np.linalg.norm(centroids - p, axis=1))
    for e in order[: min(len(order), 12)]:
        xi = np.full(3, 0.5)
        for _ in range(40):
            val, grad = at_points(X, [e], xi[None, :])
            r = p - val[0]
            if np.linalg.norm(r) <= tol * scale:
                break
            try:
                step = np.linalg.solve(grad[0], r)
            except np.linalg.LinAlgError:
                break
            xi = np.clip(xi + step, -0.05, 1.05)
        val, _ = at_points(X, [e], xi[None, :])
        if np.linalg.norm(p - val[0]) <= 1e-7 * scale and np.all(xi >= -1e-8) and np.all(xi <= 1 + 1e-8):
            return int(e), np.clip(xi, 0.0, 1.0)
    raise DocumentError(path, f"point {p.tolist()} is not inside the mesh")


def deformation_at(
    X: NDArray[np.float64], x: NDArray[np.float64], element: int, xi: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Deformation gradient F (3, 3) at (element, xi) of reference/deformed element values
    ``X``, ``x`` (E, 64, 3); nudged inward off a degenerate (collapsed) corner."""
    xi = np.clip(xi, 1e-6, 1 - 1e-6)
    _, g0 = at_points(X, [element], xi[None, :])
    _, g1 = at_points(x, [element], xi[None, :])
    return g1[0] @ np.linalg.inv(g0[0])


def strain_at(
    X: NDArray[np.float64], x: NDArray[np.float64], element: int, xi: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Green–Lagrange strain (3, 3) at (element, xi); nudged inward off a degenerate corner."""
    F = deformation_at(X, x, element, xi)
    return 0.5 * (F.T @ F - np.eye(3))


@dataclass(frozen=True)
class ProbeLaw:
    """The constitutive data at one probe point.

    material : a :class:`~.materials.Material` (``stress_tangent(C, frame)``; the element's region).
    frame : (3, 3) fibre, sheet, normal columns at the probe, or None.
    active_unit : (3, 3) active S (kPa) at load fraction 1, or None.
    volumetric : ("mixed", kappa_stab) | ("penalty", kappa) | ("none", None), kappa in kPa.
    reference_pressure : S(C = I)_11 of the material (kPa), cancelled in the penalty form.
    """

    material: Material
    frame: NDArray[np.float64] | None
    active_unit: NDArray[np.float64] | None
    volumetric: tuple
    reference_pressure: float


def stress_at(
    F: NDArray[np.float64], law: ProbeLaw, lam: float, p: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(S, σ): total second Piola–Kirchhoff and Cauchy stress (3, 3), kPa.

    ``F`` (3, 3) deformation gradient, ``lam`` load fraction (scales the active part),
    ``p`` hydrostatic pressure of the mixed form at the probe (kPa; ignored otherwise).
    """
    C = F.T @ F
    J = float(np.linalg.det(F))
    frame = np.eye(3) if law.frame is None else law.frame
    S, _ = law.material.stress_tangent(C[None], frame[None])
    S = S[0].copy()
    if law.active_unit is not None:
        S += lam * law.active_unit
    kind, kappa = law.volumetric
    Ci = np.linalg.inv(C)
    if kind == "mixed":
        S -= p * J * Ci
        if kappa:
            S += kappa * (J - 1.0) * Ci  # stabilisation κ (J − 1 − ln J): J U' = κ (J − 1)
    elif kind == "penalty":
        S += (kappa * J * (J - 1.0) - law.reference_pressure) * Ci
    return S, F @ S @ F.T / J
