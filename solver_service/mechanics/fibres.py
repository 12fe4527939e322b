"""Fibre frames (f, s, n) at quadrature points from a rule.

Rules:

* ``uniform``: the same orthonormal frame everywhere (Land Problem 1: f = x, s = y, n = z).
* ``nodal``: nodal frames stored in the mesh document (``node_fields["fibre_frame"]``, from
  :mod:`shared.physiology.fibres`), log-Euclidean interpolated to the points (Jafari 2019).
* ``land-helix``: the Land 2015 Problem 3 rule as the peer builds it
  (``../shared/docs/verification-benchmarks.md`` §2 Problem 3, steps 1–5): each reference
  point lies on the ellipsoid r_s(t) = rs_endo + (rs_epi − rs_endo) t, r_l(t) likewise; t is
  found by a scalar Newton solve per point (the ellipsoid family of the paper, not a
  Laplace solve — the §3.2 open item); α(t) = α_endo + (α_epi − α_endo) t;
  f = sin α ê_u + cos α ê_v, n = ê_u × ê_v, s = f × n.

Frames come back as (E, q, 3, 3) with f, s, n as columns. Frames are made per point, so a
later log-Euclidean interpolation of nodal frames (Jafari 2019) only has to produce the
same array.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def uniform_frames(shape: tuple[int, int], fibre, sheet) -> NDArray[np.float64]:
    f = np.asarray(fibre, dtype=float)
    f = f / np.linalg.norm(f)
    s = np.asarray(sheet, dtype=float)
    s = s - f * (f @ s)
    s = s / np.linalg.norm(s)
    frame = np.stack([f, s, np.cross(f, s)], axis=1)
    return np.broadcast_to(frame, (*shape, 3, 3)).copy()


def ellipsoid_parameter(
    points: NDArray[np.float64], endo: tuple[float, float], epi: tuple[float, float]
) -> NDArray[np.float64]:
    """Transmural t of each point (k, 3) on the confocal-free linear ellipsoid family."""
    rho2 = points[:, 0] ** 2 + points[:, 1] ** 2
    z2 = points[:, 2] ** 2
    drs, drl = epi[0] - endo[0], epi[1] - endo[1]
    t = np.full(points.shape[0], 0.5)
    for _ in range(50):
        rs, rl = endo[0] + drs * t, endo[1] + drl * t
        g = rho2 / rs**2 + z2 / rl**2 - 1.0
        dg = -2.0 * rho2 * drs / rs**3 - 2.0 * z2 * drl / rl**3
        step = g / dg
        t = t - step
        if np.max(np.abs(step)) < 1e-14:
            break
    return t


def land_helix_frames(
    Xq: NDArray[np.float64],
    endo=(7.0, 17.0),
    epi=(10.0, 20.0),
    endo_deg: float = 90.0,
    epi_deg: float = -90.0,
) -> NDArray[np.float64]:
    """Land P3 frames at reference points ``Xq`` (E, q, 3)."""
    pts = Xq.reshape(-1, 3)
    t = ellipsoid_parameter(pts, endo, epi)
    rs = endo[0] + (epi[0] - endo[0]) * t
    rl = endo[1] + (epi[1] - endo[1]) * t
    # x = r_s sin u cos v with sin u <= 0 on the wall, so (cos v, sin v) = -(x, y)/|(x, y)|
    v = np.arctan2(-pts[:, 1], -pts[:, 0])
    cu = np.clip(pts[:, 2] / rl, -1.0, 1.0)
    su = -np.sqrt(np.maximum(1.0 - cu**2, 0.0))  # u in [-pi, 0]: sin u <= 0 on the wall
    e_u = np.stack([rs * cu * np.cos(v), rs * cu * np.sin(v), -rl * su], axis=1)
    e_v = np.stack([-rs * su * np.sin(v), rs * su * np.cos(v), np.zeros_like(v)], axis=1)
    # At the apex axis e_v vanishes; any horizontal direction is as good as another there.
    deg = np.linalg.norm(e_v, axis=1) < 1e-12
    e_v[deg] = np.stack([-np.sin(v[deg]), np.cos(v[deg]), np.zeros(deg.sum())], axis=1)
    e_u /= np.linalg.norm(e_u, axis=1, keepdims=True)
    e_v /= np.linalg.norm(e_v, axis=1, keepdims=True)
    alpha = np.deg2rad(endo_deg + (epi_deg - endo_deg) * t)
    f = np.sin(alpha)[:, None] * e_u + np.cos(alpha)[:, None] * e_v
    f /= np.linalg.norm(f, axis=1, keepdims=True)
    n = np.cross(e_u, e_v)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    s = np.cross(f, n)
    return np.stack([f, s, n], axis=2).reshape((*Xq.shape[:2], 3, 3))


def nodal_frames(mesh, xi: NDArray[np.float64], field: str = "fibre_frame", axis=None) -> NDArray[np.float64]:
    """Frames (E, q, 3, 3) at reference xi (q, 3) of every element, from the mesh's nodal frames.

    Log-Euclidean interpolation of ``mesh.node_fields[field]`` (N, 3, 3) with the trilinear
    corner weights (:func:`shared.physiology.frame_interpolation.interpolate_frames`; ``axis``
    chooses the sign
    alignment; default: the axis recorded in the mesh metadata by shared.physiology.fibres.with_frames).
    Raises :class:`~shared.documents.errors.DocumentError` at ``fibres.field`` if the mesh has no such
    field or it is not a field of frames.
    """
    from shared.physiology.fibres import recorded_axis
    from shared.physiology.frame_interpolation import interpolate_frames

    axis = recorded_axis(mesh) if axis is None else axis
    return interpolate_frames(_nodal(mesh, field), mesh.elements, xi, axis)


def nodal_frames_at(mesh, elements, xi, field: str = "fibre_frame", axis=None) -> NDArray[np.float64]:
    """Frames (k, 3, 3) at one reference point per entry: ``elements`` (k,), ``xi`` (k, 3)."""
    from shared.physiology.fibres import recorded_axis
    from shared.physiology.frame_interpolation import interpolate_frames_at

    axis = recorded_axis(mesh) if axis is None else axis
    return interpolate_frames_at(_nodal(mesh, field), mesh.elements, elements, xi, axis)


def _nodal(mesh, field: str) -> NDArray[np.float64]:
    from shared.documents.errors import DocumentError
    from shared.physiology.fibres import check_frames

    if field not in mesh.node_fields:
        raise DocumentError(
            "fibres.field",
            f"the mesh has no node field {field!r} (known: {sorted(mesh.node_fields)}); generate one with "
            "shared.physiology.fibres (e.g. hermite-heart fibres) or choose another fibre rule",
        )
    return check_frames(mesh.node_fields[field], f"mesh.node_fields.{field}")
