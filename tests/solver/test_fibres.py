"""Land P3 helix fibres (verification-benchmarks.md §2 Problem 3) and the active stress."""

from __future__ import annotations

import numpy as np

from shared.templates import lv_ellipsoid
from solver_service.fem.space import build_space
from solver_service.mechanics.active_stress import active_stress_tensor
from solver_service.mechanics.fibres import ellipsoid_parameter, land_helix_frames, uniform_frames


def test_helix_frames_tangent_orthonormal_and_angle():
    mesh = lv_ellipsoid(circumferential=6, longitudinal=3, transmural=2)
    sp = build_space(mesh, 3)
    frames = land_helix_frames(sp.Xq)
    R = frames.reshape(-1, 3, 3)
    assert np.allclose(np.einsum("nji,njk->nik", R, R), np.eye(3), atol=1e-12)
    # s = f x n as the peer builds it (§2 step 5) makes (f, s, n) left-handed; the laws only
    # see squares of the s components, so the handedness does not matter
    assert np.allclose(np.abs(np.linalg.det(R)), 1.0)
    pts = sp.Xq.reshape(-1, 3)
    t = ellipsoid_parameter(pts, (7.0, 17.0), (10.0, 20.0))
    rs, rl = 7 + 3 * t, 17 + 3 * t
    normal = np.stack([2 * pts[:, 0] / rs**2, 2 * pts[:, 1] / rs**2, 2 * pts[:, 2] / rl**2], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    f = R[:, :, 0]
    assert np.abs(np.einsum("ni,ni->n", f, normal)).max() < 1e-10  # fibres lie in the t-surface
    # Signed helix angle (§2 Problem 3 steps 2–5): f = sin α ê_u + cos α ê_v, α = 90° − 180° t,
    # with x = r_s sin u cos v, y = r_s sin u sin v, z = r_l cos u and sin u <= 0 on the wall
    # (the peer's parameterisation). Then ê_v = ∂x/∂v ∝ −sin u (sin v, −cos v, 0) is the
    # counter-clockwise circumferential direction (−y, x, 0)/ρ seen from +z, and ê_u = ∂x/∂u has
    # z-component −r_l sin u ≥ 0: the meridian tangent of the t-ellipsoid pointing apex → base.
    # Both are built here from the geometry alone (surface normal and the z axis), so a flipped
    # handedness (−cos α ê_v) or a flipped angle (−sin α ê_u) fails, unlike a |sin α| check.
    rho = np.hypot(pts[:, 0], pts[:, 1])
    keep = rho > 1e-6  # ê_v is undefined on the axis (no Gauss point lies there)
    circ = np.stack([-pts[:, 1], pts[:, 0], np.zeros(len(pts))], axis=1)[keep] / rho[keep, None]
    merid = np.cross(normal[keep], circ)  # tangent to the t-surface, orthogonal to circ
    merid *= np.sign(merid[:, 2])[:, None]  # apex -> base
    merid /= np.linalg.norm(merid, axis=1, keepdims=True)
    alpha = np.deg2rad(90 - 180 * t[keep])
    fk = f[keep]
    assert np.allclose(np.einsum("ni,ni->n", fk, merid), np.sin(alpha), atol=1e-8)
    assert np.allclose(np.einsum("ni,ni->n", fk, circ), np.cos(alpha), atol=1e-8)
    # the wall spans the whole rule: endocardial fibres run up the meridian, epicardial down
    assert t[keep].min() < 0.2 and t[keep].max() > 0.8


def test_active_stress_is_fibre_tension():
    frames = uniform_frames((2, 3), [0, 0, 2], [1, 0, 0])
    S = active_stress_tensor(frames, np.full((2, 3), 60.0), 0.25)
    assert np.allclose(S[0, 0], np.diag([15.0, 15.0, 60.0]))
