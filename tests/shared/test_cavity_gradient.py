"""Cavity volume with several rim loops and its exact gradient (shared/numerics/cavity.py)."""

import numpy as np
import pytest

from shared.numerics.cavity import cavity_plan, cavity_volume, parameter_gradient, rim_edges, volume
from shared.templates import beam, lv_ellipsoid


def _tube(**kw):
    """Lateral faces of a box: a tube open at x = 0 and x = L (two rim loops)."""
    b = beam(**kw)
    return b, np.vstack([b.face_sets[k] for k in ("y0", "y1", "z0", "z1")])


def _perturbed(mesh, amplitude=0.3, seed=0):
    rng = np.random.default_rng(seed)
    P = mesh.parameters + amplitude * rng.standard_normal(mesh.parameters.shape)
    return P


def test_single_rim_is_the_face_set_integral_about_the_rim_centroid():
    # One loop: o = c_1, the lid term vanishes; the value is the pre-multi-rim definition
    # (face integral about the rim centroid), recomputed here independently.
    from shared.numerics.cavity import face_points_and_normals, rim_points

    m = lv_ellipsoid(8, 4, 1)
    X = m.element_values(_perturbed(m, 0.2))
    f = m.face_sets["endocardium"]
    c = rim_points(m.elements, X, f).mean(axis=0)
    x, nda, w = face_points_and_normals(X, f)
    old = -np.einsum("kqi,kqi,q->", x - c, nda, w) / 3.0
    assert rim_edges(m.elements, f)[:, 2].max() == 0
    assert cavity_volume(m.elements, X, f) == pytest.approx(old, rel=1e-14)


def test_two_rim_tube_exact_volume_under_affine_maps():
    # A box tube's two rims are planar rectangles: the cone lids are flat, so V is exactly the
    # box volume; an affine map keeps that (parallelepiped, volume det A x box). Normals of
    # the lateral faces point out of the box (away from the "cavity"), hence the minus sign.
    b, f = _tube(length=3.0, width=2.0, height=1.5, nx=3, ny=2, nz=2)
    assert rim_edges(b.elements, f)[:, 2].max() == 1
    X = b.element_values()
    assert cavity_volume(b.elements, X, f) == pytest.approx(-9.0, rel=1e-13)
    A = np.array([[1.2, 0.3, -0.1], [0.05, 0.9, 0.2], [0.1, -0.2, 1.1]])
    XA = X @ A.T
    XA[:, 0::8] += np.array([3.0, -1.0, 2.0])
    assert cavity_volume(b.elements, XA, f) == pytest.approx(-9.0 * np.linalg.det(A), rel=1e-13)


@pytest.mark.parametrize("case", ["lv", "tube"])
def test_rigid_motions_leave_the_volume_unchanged(case):
    if case == "lv":
        m = lv_ellipsoid(8, 4, 1)
        f = m.face_sets["endocardium"]
    else:
        m, f = _tube(length=3.0, width=2.0, height=1.5, nx=3, ny=2, nz=2)
    X = m.element_values(_perturbed(m, 0.1, seed=3))  # non-planar rims
    v0 = cavity_volume(m.elements, X, f)
    th = 0.7
    R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    R = R @ np.array([[1, 0, 0], [0, np.cos(0.4), -np.sin(0.4)], [0, np.sin(0.4), np.cos(0.4)]])
    Y = X @ R.T  # rotates values and derivatives alike
    Y[:, 0::8] += np.array([5.0, -3.0, 11.0])  # slot 0 of each node is the value (row = 8 node + slot)
    v1 = cavity_volume(m.elements, Y, f)
    # exact quadrature: only round-off on values of ~|x|^3 remains
    assert abs(v1 - v0) <= 1e-10 * abs(v0)


@pytest.mark.parametrize("case", ["lv", "tube"])
def test_gradient_matches_central_differences(case):
    if case == "lv":
        m = lv_ellipsoid(6, 3, 1)
        f = m.face_sets["endocardium"]
    else:
        m, f = _tube(length=3.0, width=2.0, height=1.5, nx=3, ny=2, nz=2)
    P = _perturbed(m, 0.15 if case == "lv" else 0.05, seed=1)
    plan = cavity_plan(m.elements, f)
    _v, gX = volume(plan, m.element_values(P), gradient=True)
    g = parameter_gradient(m.element_map, gX, m.n_parameters)
    rng = np.random.default_rng(7)
    idx = rng.choice(g.size, size=40, replace=False)
    h = 1e-4
    fd = []
    for k in idx:
        dP = np.zeros(P.size)
        dP[k] = h
        vp = volume(plan, m.element_values(P + dP.reshape(P.shape)))
        vm = volume(plan, m.element_values(P - dP.reshape(P.shape)))
        fd.append((vp - vm) / (2 * h))
    fd = np.array(fd)
    # V is a polynomial of degree 3 in each parameter: the central difference's error is
    # h^2/6 V''' ~ 1e-9 of |g|; round-off ~ 1e-16 |V| / h ~ 1e-11 |V|. 1e-7 of max |g| covers both.
    scale = np.abs(g).max()
    assert np.abs(g.reshape(-1)[idx] - fd).max() <= 1e-7 * scale
    # and a directional derivative along a random direction of all parameters
    d = rng.standard_normal(P.shape)
    ddv = (volume(plan, m.element_values(P + h * d)) - volume(plan, m.element_values(P - h * d))) / (2 * h)
    assert np.sum(g * d) == pytest.approx(ddv, rel=1e-7)
