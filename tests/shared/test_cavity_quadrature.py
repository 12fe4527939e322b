"""The cavity-volume quadrature is exact: checked at round-off on curved meshes.

``shared/numerics/cavity.py`` claims its 5×5 face rule and 4-point rim rule integrate the discrete
divergence-theorem volume exactly (the face integrand is a polynomial of degree ≤ 9 per
direction on a tricubic geometry). Exactness means ``cavity_volume`` equals the same formula
evaluated with a much higher rule to round-off, on any tricubic geometry — the LV template
(curved, collapsed apex, one rim) and the same mesh with its parameters perturbed
(a generic deformed tricubic surface). A rule of 3 points per direction (exact to degree 5)
misses the high-degree terms by 1.4e-7 (reference) and 2.6e-5 (deformed) relative, far
above the 1e-12 tolerance (round-off of ~10⁴ quadrature terms of size ~V), which the test
also demonstrates. (Measured: 4 points are already exact to 1e-15 on both, 5 is the claim.)
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.numerics.cavity import cavity_plan, cavity_volume, volume
from shared.templates import lv_ellipsoid

TOL = 1e-12  # relative: round-off of sums of ~1e4 terms of size ~V (see the module docstring)
HIGH = 9  # Gauss points per direction: exact to degree 17, far above the integrand's 9


@pytest.fixture(scope="module")
def geometries():
    mesh = lv_ellipsoid(circumferential=8, longitudinal=4, transmural=1)
    rng = np.random.default_rng(7)
    # a generic deformed state: every nodal parameter (positions and derivatives) moved by
    # up to 0.3 mm or 0.3 mm per unit xi, with the collapsed apex and shared nodes kept shared
    par = mesh.parameters + rng.uniform(-0.3, 0.3, size=mesh.parameters.shape)
    return mesh, {"reference": mesh.element_values(), "deformed": mesh.element_values(par)}


@pytest.mark.parametrize("state", ["reference", "deformed"])
def test_default_rule_equals_a_higher_rule_to_round_off(geometries, state):
    mesh, X = geometries
    X = X[state]
    faces = mesh.face_sets["endocardium"]
    v = cavity_volume(mesh.elements, X, faces)
    v_high = volume(cavity_plan(mesh.elements, faces, order=HIGH), X)
    assert abs(v - v_high) <= TOL * abs(v_high)


@pytest.mark.parametrize("state", ["reference", "deformed"])
def test_a_lower_rule_is_visibly_inexact(geometries, state):
    """The check above can fail: 3 points per direction (exact to degree 5) is off by far
    more than TOL on these curved geometries, so a default lowered to 3 would be caught."""
    mesh, X = geometries
    X = X[state]
    faces = mesh.face_sets["endocardium"]
    v3 = volume(cavity_plan(mesh.elements, faces, order=3), X)
    v_high = volume(cavity_plan(mesh.elements, faces, order=HIGH), X)
    assert abs(v3 - v_high) > 1e3 * TOL * abs(v_high)


def test_volume_is_independent_of_rigid_motion_to_round_off(geometries):
    """A rotation plus translation of the deformed state keeps the volume to round-off (the
    reference point cancels only if the quadrature is exact and the surface closed by the lid)."""
    mesh, X = geometries
    X = X["deformed"]
    R, _ = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))
    R = R if np.linalg.det(R) > 0 else -R
    Xm = X @ R.T
    Xm[:, ::8, :] += np.array([3.0, -7.0, 11.0])  # value a = 8 n + k: k = 0 are the node positions
    faces = mesh.face_sets["endocardium"]
    v, vm = cavity_volume(mesh.elements, X, faces), cavity_volume(mesh.elements, Xm, faces)
    assert abs(vm - v) <= TOL * abs(v)


def test_tube_along_z_rims_on_t_edges_exact_volume():
    """Lateral faces x0, x1, y0, y1 of a box are a tube open at z = 0 and z = H whose rims are
    the faces' t = 0 / t = 1 edges (edge ids 0 and 1; the x-tube of test_cavity_gradient.py
    has its rims on s edges): flat lids, so V is the box volume exactly, also under an
    affine map (det A x box). Lateral normals point out of the box: minus sign."""
    from shared.numerics.cavity import rim_edges
    from shared.templates import beam

    b = beam(length=3.0, width=2.0, height=1.5, nx=2, ny=2, nz=3)
    f = np.vstack([b.face_sets[k] for k in ("x0", "x1", "y0", "y1")])
    rims = rim_edges(b.elements, f)
    assert set(rims[:, 1]) == {0, 1} and rims[:, 2].max() == 1  # two loops on t edges
    X = b.element_values()
    assert cavity_volume(b.elements, X, f) == pytest.approx(-9.0, rel=1e-13)
    A = np.array([[1.1, 0.2, 0.05], [-0.1, 0.95, 0.3], [0.2, 0.1, 1.2]])
    XA = X @ A.T
    XA[:, 0::8] += np.array([-2.0, 4.0, 1.0])
    assert cavity_volume(b.elements, XA, f) == pytest.approx(-9.0 * np.linalg.det(A), rel=1e-13)


def test_closed_surface_has_no_rim_and_zero_vector_area():
    """The full sphere's inner surface is closed: no rim edges or rim points (empty (0, 3)),
    no lid, a volume close to 4/3 π 7³ (the template's geometric error, 0.26 % measured), and
    a vector area ∮ ν dA that vanishes to round-off (the 5-point rule integrates it exactly)."""
    from shared.numerics.cavity import face_points_and_normals, rim_edges, rim_points
    from shared.templates import sphere_shell

    m = sphere_shell()
    f = m.face_sets["inner"]
    X = m.element_values()
    assert rim_edges(m.elements, f).shape == (0, 3)
    assert rim_points(m.elements, X, f).shape == (0, 3)
    assert cavity_plan(m.elements, f).n_loops == 0
    v = cavity_volume(m.elements, X, f)
    assert v == pytest.approx(4 / 3 * np.pi * 7.0**3, rel=5e-3)
    x, nda, w = face_points_and_normals(X, f)
    assert x.shape == (len(f), 25, 3) and nda.shape == (len(f), 25, 3) and w.sum() == pytest.approx(1.0)
    area = np.einsum("kqi,q->i", nda, w)
    assert np.abs(area).max() <= 1e-12 * np.einsum("kqi,q->", np.abs(nda), w)
    # the same closed volume from the face points directly (any origin: closed surface)
    assert -np.einsum("kqi,kqi,q->", x + 3.0, nda, w) / 3.0 == pytest.approx(v, rel=1e-12)
