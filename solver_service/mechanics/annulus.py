"""The fibrous annulus: a tension-only hoop spring along a cavity's rim, so the orifice cannot flare.

The mitral annulus is a ring of dense collagen that the valve leaflets hang from. Its
circumference stays near its size all through the cycle: Ormiston et al. 1981 (*Size and motion
of the mitral valve annulus in man*, Circulation 64:113–120) measured its area falling by
26 ± 3 % from late diastole to mid-systole (about 13 % of circumference), and 3-D echo of normal
controls gives a circumference of 10.2–11.6 cm over systole (Kwan et al. 2009, J Korean Med Sci
24:203–208, found it enlarging from early to late systole). The human LV template's endocardial
rim is 11.35 cm round, that size; but a free or sliding base of this model has no ring, and
under the filling pressure its rim flares from 18.1 to 25.7 mm radius (+42 %; docs/lid-load.md).
Collagen fibres carry tension and buckle in compression, and the annulus narrows in systole with
the myocardium around it (the ring deepens its saddle), so the ring here resists stretching only.
The rim curve ``γ(s)`` of each loop of an FE cavity's face set gets the energy of an elastic
string of axial stiffness ``k`` (``EA``, N) that is slack when shorter than its reference::

    Π = ½ k ∫ (λ − 1)₊² dS,     λ = |γ'| / |Γ'|,   (a)₊ = max(a, 0),

with ``Γ`` the reference rim and ``dS = |Γ'| dξ`` its reference length element. With the basis
derivatives ``φ'_a`` along the edge at the rim points ``g``, ``t = γ'/|γ'|`` and
``S_g = |Γ'_g|``, the force on the element value ``a`` (residual, internal minus external) and
its derivative are::

    f_a = k Σ_g w_g (λ_g − 1)₊ φ'_ga t_g,
    K_ab = k Σ_g w_g φ'_ga φ'_gb [ H(λ_g − 1) t tᵀ / S_g + (λ_g − 1)₊ /|γ'_g| (I − t tᵀ) ],

``w_g`` the Gauss line weights in the edge parameter, ``H`` the unit step. In tension both terms
are positive semi-definite (the string's geometric stiffness holds it against buckling out of
plane); a string that also resisted shortening would have a negative geometric stiffness in
compression, which a real collagen ring does not offer either. ``Π`` is C¹ in ``λ``; its Hessian steps at
``λ = 1``, which Newton meets only where a rim point passes exactly through its reference
length. The rim points lie on one element's edge, so the term couples only that element's
values: its tangent lies in the element pattern (unlike the lid's centroid, no clique).

A rigid motion of the rim is free of force, a uniform radial growth ``ρ → ρ (1 + ε)`` costs
``½ k ε² L`` for ε > 0 and nothing for ε < 0 (tested); the ring resists neither bending nor
twist.

Units: mm; ``k`` in kPa·mm² = mN (the request gives N).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from shared.numerics.cavity import cavity_plan

from ..fem.dofmap import U_DOFS, DofMap

#: Gauss points per rim edge: the stretch is not polynomial; 5 integrate a cubic edge's
#: length to 1e-6 relative and match the lid's rim points
EDGE_ORDER = 5


@dataclass(frozen=True)
class Annulus:
    """The hoop spring of one FE cavity's rim, stacked over its rim edges.

    Attributes
    ----------
    elements : (m,) the element of each rim edge.
    dphi : (m, g, 64) tricubic basis derivatives along the edge parameter at its rim points.
    w : (m, g) Gauss line weights in the edge parameter (positive, sum 1 per edge).
    X : (m, 64, 3) the elements' reference values (mm).
    speed : (m, g) reference ``|Γ'|`` (mm per unit edge parameter).
    stiffness : ``k`` (kPa·mm² = mN).
    """

    elements: NDArray[np.int64]
    dphi: NDArray[np.float64]
    w: NDArray[np.float64]
    X: NDArray[np.float64]
    speed: NDArray[np.float64]
    stiffness: float

    @property
    def length(self) -> float:
        """The reference rim length ``∫ dS`` (mm), all loops together."""
        return float(np.sum(self.w * self.speed))


def annulus(
    elements: NDArray[np.int64], faces: NDArray[np.int64], X: NDArray[np.float64], stiffness: float
) -> Annulus:
    """The hoop spring on every rim loop of the face set ``faces`` (k, 2) of a mesh with
    ``elements`` (E, 8) and reference element values ``X`` (E, 64, 3) mm; ``stiffness`` kPa·mm².

    Raises ValueError for a closed face set (no rim) or a degenerate rim point (zero speed).
    """
    plan = cavity_plan(elements, faces, edge_order=EDGE_ORDER)
    if plan.edge_el.size == 0:
        raise ValueError("the face set has no rim: an annulus needs an open cavity surface")
    # |edge_w| is half the Gauss weight (the lid's area factor -1/2 sign orient, cavity.py)
    w = 2.0 * np.abs(plan.edge_w)
    Xe = X[plan.edge_el]
    speed = np.linalg.norm(plan.edge_dphi @ Xe, axis=-1)
    if np.any(speed <= 0.0):
        raise ValueError("a rim point has zero speed: the rim edge is degenerate")
    return Annulus(plan.edge_el.astype(np.int64), plan.edge_dphi, w, Xe, speed, float(stiffness))


def hoop_force(
    ring: Annulus, u: NDArray[np.float64], tangent: bool = False
) -> tuple[float, NDArray[np.float64], NDArray[np.float64] | None]:
    """The ring's energy, force and stiffness at element displacements ``u`` (m, 64, 3) mm.

    Returns
    -------
    energy : float, kPa·mm³ = µJ.
    f : (m, 64, 3) mN, ``∂Π/∂u`` per rim edge (module docstring).
    K : (m, 64, 3, 64, 3) mN/mm or None, ``∂f/∂u``.
    """
    gp = ring.dphi @ (ring.X + u)  # (m, g, 3) current γ'
    s = np.linalg.norm(gp, axis=-1)
    t = gp / s[..., None]
    lam = s / ring.speed
    stretch = np.maximum(lam - 1.0, 0.0)  # slack in compression
    energy = 0.5 * ring.stiffness * float(np.sum(ring.w * ring.speed * stretch**2))
    c = ring.stiffness * ring.w * stretch  # (m, g)
    f = np.einsum("mg,mga,mgi->mai", c, ring.dphi, t, optimize=True)
    if not tangent:
        return energy, f, None
    tt = t[..., :, None] * t[..., None, :]
    taut = (lam > 1.0) * ring.stiffness * ring.w / ring.speed
    B = taut[..., None, None] * tt + (c / s)[..., None, None] * (np.eye(3) - tt)
    K = np.einsum("mga,mgij,mgb->maibj", ring.dphi, B, ring.dphi, optimize=True)
    return energy, f, K


def add_annuli(
    rings: list[Annulus],
    dofmap: DofMap,
    x: NDArray[np.float64],
    residual: NDArray[np.float64],
    data: NDArray[np.float64] | None,
) -> None:
    """Add the rings' force to ``residual`` (n_dofs,) and their stiffness to the CSR ``data``
    (nnz + 1,; None: residual only) in place, at the unknowns ``x`` (n_dofs,).

    Scattered through the DOF map like the volume terms and the springs (``Tᵀ K_e T``), so fixed
    dofs, collapsed nodes and valve-ring slaves are handled as there.
    """
    if not rings:
        return
    loc = dofmap.gather(x)
    for ring in rings:
        m = ring.elements.size
        u = loc[ring.elements, :U_DOFS].reshape(m, 64, 3)
        _, f, K = hoop_force(ring, u, tangent=data is not None)
        Ku = None if K is None else K.reshape(m, U_DOFS, U_DOFS)
        dofmap.add_displacement_terms(ring.elements, f.reshape(m, U_DOFS), Ku, residual, data)
