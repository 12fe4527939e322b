"""Follower (deformed-surface) pressure on a face set, with its consistent tangent.

Traction ``t = −P n`` on the current surface: the pressure pushes into the body
(``../shared/docs/verification-benchmarks.md`` §1 "follower pressure"). With the element's
current position values ``x_e`` and face coordinates (s, t) = xi_(p, q),
``n da = σ (x_,s × x_,t) ds dt`` (σ = ``FACE_NORMAL_SIGN``, outward for det J > 0), so the
residual contribution (internal minus external) is ``R[a, i] = P Σ w N_a n_i`` and its
derivative ``K[a i, b k] = P σ Σ w N_a (−[x_,t]× N_b,s + [x_,s]× N_b,t)_ik`` — not symmetric
on an open surface, which is why the linear solver is a general LU.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from shared.numerics.quadrature import gauss_tensor
from shared.numerics.topology import FACE_AXES, FACE_NORMAL_SIGN, face_xi
from shared.numerics.tricubic import tricubic_basis


def _skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """[v]× with ``[v]× w = v × w``, shape (..., 3, 3)."""
    out = np.zeros((*v.shape, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


@dataclass(frozen=True)
class FaceGroup:
    """Faces of one local face number: elements (k,), basis at face points (q, 64), (q, 64, 3)."""

    face: int
    elements: NDArray[np.int64]
    weights: NDArray[np.float64]
    phi: NDArray[np.float64]
    dphi: NDArray[np.float64]


def face_groups(faces: NDArray[np.int64], order: int = 4) -> list[FaceGroup]:
    """Split a face set (k, 2) by local face so each group is one batched evaluation."""
    quad = gauss_tensor(order, dim=2)
    out = []
    for lf in range(6):
        el = faces[faces[:, 1] == lf, 0]
        if el.size:
            phi, dphi = tricubic_basis(face_xi(lf, quad.points))
            out.append(FaceGroup(lf, el.astype(np.int64), quad.weights, phi, dphi))
    return out


def follower_pressure(
    group: FaceGroup, xe: NDArray[np.float64], pressure: float, with_tangent: bool = True
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Residual (k, 192) and tangent (k, 192, 192) of pressure ``pressure`` (kPa) on a face group.

    ``xe`` (k, 64, 3): current position element values of the group's elements (mm).
    """
    p, q = FACE_AXES[group.face]
    sign = FACE_NORMAL_SIGN[group.face]
    xs = np.einsum("qa,eai->eqi", group.dphi[:, :, p], xe)
    xt = np.einsum("qa,eai->eqi", group.dphi[:, :, q], xe)
    nda = sign * np.cross(xs, xt)
    k = xe.shape[0]
    R = pressure * np.einsum("q,qa,eqi->eai", group.weights, group.phi, nda).reshape(k, 192)
    if not with_tangent:
        return R, None
    wphi = (pressure * sign) * group.weights[:, None] * group.phi  # (q, 64)
    Ms = -_skew(xt)  # multiplies N_b,s
    Mt = _skew(xs)
    K = np.einsum("qa,eqik,qb->eaibk", wphi, Ms, group.dphi[:, :, p], optimize=True) + np.einsum(
        "qa,eqik,qb->eaibk", wphi, Mt, group.dphi[:, :, q], optimize=True
    )
    return R, K.reshape(k, 192, 192)


def pressure_load_vector(group: FaceGroup, xe: NDArray[np.float64]) -> NDArray[np.float64]:
    """∂R/∂P (k, 192): the unit-pressure load, what a cavity-pressure unknown couples through (§3.4)."""
    return follower_pressure(group, xe, 1.0, with_tangent=False)[0]
