"""Strain at material points relative to end-diastole, in the local cardiac frame.

Definitions (the conventions of speckle-tracking echocardiography, Voigt et al. 2015, *Definitions
for a common standard for 2D speckle tracking echocardiography*, Eur Heart J Cardiovasc Imaging
16:1-11, and of cardiac mechanics models, e.g. Land et al. 2015):

* **Reference is end-diastole (ED).** With ``J_s = dx_s/dξ`` the Jacobian of state ``s`` of the
  Hermite geometry at a material point (ξ fixed), the deformation from ED to state ``t`` is
  ``F = F(t) F(ED)^-1 = J_t J_ED^-1``: the unloaded reference cancels out.
* **Local cardiac frame at ED** (columns ``[e_c, e_l, e_r]``, right-handed, orthonormal):
  ``e_r`` (radial) is the unit gradient of the element's transmural coordinate ξ_t at ED,
  oriented endocardium → epicardium (:func:`transmural_coordinates` reads which ξ is transmural
  from the cavities' and the epicardial face sets); it is the normal of the material surfaces
  parallel to the wall. ``e_c`` (circumferential) = ``a x e_r / |a x e_r|``, ``a`` the unit
  long axis (apex → base, :mod:`shared.physiology.segments`): tangent to the wall and perpendicular to the
  long axis. ``e_l`` (longitudinal) = ``e_r x e_c``: the long axis projected into the wall's
  tangent plane (apex → base). The same rule serves the LV, the RV and the atria, all with the
  heart's (LV's) long axis. Where ``a`` is normal to the wall (``|a x e_r|`` below
  :data:`AXIAL_DEGENERACY`: a point on the axis, e.g. the apex) ``a x e_r`` has no direction and
  ``e_c`` is the element's ξ₁ direction (ξ₂ where ξ₁ is transmural) projected into the plane
  normal to ``a``, then into the tangent plane.
* **Strains** along a unit ED direction ``d``: stretch ``λ = |F d|``, Green–Lagrange
  ``E_dd = (λ² − 1)/2``, engineering (Lagrangian, echo's ``(L − L_ED)/L_ED``) ``ε = λ − 1``.
  Fibre strain uses the ED fibre ``f_ED = F(ED) f₀ / |F(ED) f₀|``.
* **Wall thickening**: the change in thickness of the infinitesimal layer between material
  surfaces parallel to the wall, ``h/h_ED − 1 = 1/|F^-T e_r| − 1`` (area change ``da = J |F^-T N| dA``
  and volume change ``dv = J dV`` give ``dh = dv/da``). Unlike the radial stretch ``|F e_r| − 1``
  it is insensitive to transverse shear.

Every kernel takes stacked arrays with any leading shape ``(...)`` (typically states × elements
× Gauss points) and returns arrays of the same leading shape. numpy only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..documents.mesh_document import MeshDocument

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# |a x e_r| below this: the axis is normal to the wall (a point on the axis) and a x e_r has no
# direction; above it the cross product of unit vectors (round-off ~1e-16) keeps ~10 digits
AXIAL_DEGENERACY = 1e-6


def transmural_coordinates(doc: MeshDocument) -> IntArray:
    """The transmural ξ direction of each element, ``(E, 2)``: ``[axis, sign]``.

    ``axis`` in {0, 1, 2} is the ξ that runs through the wall; ``sign`` +1 when ξ_axis increases
    from the endocardium to the epicardium, −1 otherwise. Read from the face sets: an element with
    a face in a cavity's face set has that face's axis (side 0: +1; the first cavity of
    ``doc.cavities`` where there are several); else a face in
    ``epicardium`` (side 1: +1); else ξ₃, +1 (every template's and derived mesh's convention:
    one or more hexes through the wall, ξ₃ outwards).
    """
    out = np.tile(np.array([2, 1], dtype=np.int64), (doc.n_elements, 1))
    epi = doc.face_sets.get("epicardium")
    if epi is not None and len(epi):
        f = np.asarray(epi, dtype=np.int64)
        out[f[:, 0], 0] = f[:, 1] // 2
        out[f[:, 0], 1] = np.where(f[:, 1] % 2 == 1, 1, -1)
    # the endocardium wins over the epicardium, and the first cavity (``lv``) over the others: a
    # septal hex is in the LV's and the RV's endocardial sets, and its radial runs LV → RV
    for name in reversed(list(dict.fromkeys(doc.cavities.values()))):
        f = np.asarray(doc.face_sets.get(name, np.zeros((0, 2))), dtype=np.int64)
        if len(f):
            out[f[:, 0], 0] = f[:, 1] // 2
            out[f[:, 0], 1] = np.where(f[:, 1] % 2 == 0, 1, -1)
    return out


def _unit(v: FloatArray) -> FloatArray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def cardiac_frames(J: FloatArray, transmural: IntArray, axis: FloatArray) -> FloatArray:
    """Local cardiac frames ``[e_c, e_l, e_r]`` (columns) from the Jacobians of one state.

    Parameters
    ----------
    J : ndarray, shape (E, q, 3, 3)
        ``J[e, p, i, k] = dx_i/dξ_k`` (mm per unit ξ) at q points of each element.
    transmural : ndarray of int, shape (E, 2)
        :func:`transmural_coordinates`.
    axis : ndarray, shape (3,)
        Unit long axis, apex → base.

    Returns
    -------
    ndarray, shape (E, q, 3, 3)
        Orthonormal right-handed frames, columns circumferential, longitudinal, radial.
    """
    J = np.asarray(J, dtype=float)
    E = J.shape[0]
    a = _unit(np.asarray(axis, dtype=float))
    inv = np.linalg.inv(J)  # rows: gradients of ξ_k
    g = inv[np.arange(E), :, transmural[:, 0], :] * transmural[:, 1, None, None]  # (E, q, 3)
    e_r = _unit(g)
    c = np.cross(a, e_r)
    size = np.linalg.norm(c, axis=-1)
    bad = size < AXIAL_DEGENERACY
    if np.any(bad):
        other = np.where(transmural[:, 0] == 0, 1, 0)  # ξ₁, or ξ₂ where ξ₁ is transmural
        t = J[np.arange(E), :, :, other]  # (E, q, 3): dx/dξ_other
        t = t - (t @ a)[..., None] * a
        t = t - np.sum(t * e_r, axis=-1, keepdims=True) * e_r
        c = np.where(bad[..., None], t, c)
    e_c = _unit(c)
    e_l = np.cross(e_r, e_c)
    return np.stack([e_c, e_l, e_r], axis=-1)


def relative_deformation(J_t: FloatArray, J_ed: FloatArray) -> FloatArray:
    """``F = J_t J_ED^-1``, shape (..., 3, 3): the deformation gradient from ED to state t.

    ``J_t`` (..., 3, 3) broadcasts against ``J_ed`` (e.g. (S, E, q, 3, 3) against (E, q, 3, 3)).
    """
    return np.asarray(J_t, dtype=float) @ np.linalg.inv(np.asarray(J_ed, dtype=float))


def stretches(F: FloatArray, directions: FloatArray) -> FloatArray:
    """Stretches ``|F d|`` of unit ED directions.

    Parameters
    ----------
    F : ndarray, shape (..., 3, 3)
    directions : ndarray, shape (..., 3, k)
        Unit vectors as columns (e.g. a frame from :func:`cardiac_frames`); broadcast against F.

    Returns
    -------
    ndarray, shape (..., k)
    """
    return np.linalg.norm(F @ directions, axis=-2)


def green_lagrange(stretch: FloatArray) -> FloatArray:
    """Green–Lagrange normal strain ``(λ² − 1)/2`` (dimensionless)."""
    return 0.5 * (np.asarray(stretch) ** 2 - 1.0)


def engineering(stretch: FloatArray) -> FloatArray:
    """Engineering (Lagrangian) strain ``λ − 1`` (dimensionless; ×100 for %)."""
    return np.asarray(stretch) - 1.0


def thickening(F: FloatArray, normal: FloatArray) -> FloatArray:
    """Wall thickening ``1/|F^-T N| − 1`` of the layer with unit ED normal ``N`` (..., 3)."""
    FinvT = np.swapaxes(np.linalg.inv(F), -1, -2)
    return 1.0 / np.linalg.norm(np.einsum("...ij,...j->...i", FinvT, normal), axis=-1) - 1.0


def push_forward(F: FloatArray, f0: FloatArray) -> FloatArray:
    """Unit ``F f₀ / |F f₀|``, shape (..., 3): a reference fibre carried to a deformed state."""
    return _unit(np.einsum("...ij,...j->...i", F, f0))
