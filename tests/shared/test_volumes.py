"""Wall and cavity volumes of the templates against closed forms, with observed convergence rates."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from shared.numerics.cavity import cavity_volume
from shared.numerics.geometry import element_volumes, jacobian_determinants
from shared.templates import beam, lv_ellipsoid, sphere_shell
from shared.templates.lv_ellipsoid import exact_cavity_volume, exact_wall_volume


def test_exact_cavity_volume_formula():
    # verification-benchmarks.md §2: V0 = 2492.1 mm^3 for the Land LV.
    assert_allclose(exact_cavity_volume(), 2492.1, atol=0.05)


def test_lv_default_cavity_within_0p1_percent(lv_mesh):
    X = lv_mesh.element_values()
    v = cavity_volume(lv_mesh.elements, X, lv_mesh.face_sets["endocardium"])
    assert abs(v / exact_cavity_volume() - 1) < 1e-3


def _rate(hs, errs):
    return np.polyfit(np.log(hs), np.log(errs), 1)[0]


def test_lv_volumes_converge_at_fourth_order():
    # Cubic Hermite interpolation of a smooth surface: O(h^4) in position, so volumes too.
    # Measured: cavity errors 1.86e-2, 1.22e-3, 7.70e-5 for 4x2, 8x4, 16x8 -> rate 3.97.
    hs, cav, wall = [], [], []
    for n in (4, 8, 16):
        doc = lv_ellipsoid(circumferential=n, longitudinal=n // 2)
        X = doc.element_values()
        hs.append(1.0 / n)
        cav.append(
            abs(cavity_volume(doc.elements, X, doc.face_sets["endocardium"]) / exact_cavity_volume() - 1)
        )
        wall.append(abs(element_volumes(X).sum() / exact_wall_volume() - 1))
    assert _rate(hs, cav) > 3.7
    assert _rate(hs, wall) > 3.7
    assert cav[-1] < 1e-4 and wall[-1] < 1e-4


def test_sphere_shell_volumes():
    for n in (8, 16):
        doc = sphere_shell(inner=7, outer=10, circumferential=n, meridional=n // 2)
        X = doc.element_values()
        assert_allclose(element_volumes(X).sum(), 4 / 3 * np.pi * (10**3 - 7**3), rtol=3e-3 * (8 / n) ** 4)
        assert_allclose(
            cavity_volume(doc.elements, X, doc.face_sets["inner"]),
            4 / 3 * np.pi * 343,
            rtol=3e-3 * (8 / n) ** 4,
        )


def test_beam_volume_and_jacobian_exact():
    doc = beam(nx=5, ny=2, nz=3)
    X = doc.element_values()
    # Affine geometry is represented exactly: det J = element volume everywhere.
    assert_allclose(element_volumes(X).sum(), 10.0, rtol=1e-13)
    assert_allclose(jacobian_determinants(X), 10.0 / 30, rtol=1e-12)


def test_cavity_volume_is_exact_for_closed_surface_of_a_cube():
    # A closed "cavity": the six inner-facing... here, the outer faces of a single box
    # element oriented inward would be a cavity of volume 10; flip the sign convention check.
    doc = beam(nx=2, ny=1, nz=1)
    X = doc.element_values()
    faces = np.vstack([doc.face_sets[k] for k in ("x0", "x1", "y0", "y1", "z0", "z1")])
    # Outward element normals point out of the box, so the "cavity" volume is -10.
    assert_allclose(cavity_volume(doc.elements, X, faces), -10.0, rtol=1e-13)


def test_lid_makes_the_open_cavity_independent_of_translation(lv_mesh):
    X = lv_mesh.element_values()
    shifted = X.copy()
    shifted[:, ::8, :] += np.array([3.0, -2.0, 40.0])  # translate positions only (slot 0)
    a = cavity_volume(lv_mesh.elements, X, lv_mesh.face_sets["endocardium"])
    b = cavity_volume(lv_mesh.elements, shifted, lv_mesh.face_sets["endocardium"])
    assert_allclose(a, b, rtol=1e-12)


@pytest.mark.parametrize("n", [4, 8])
def test_min_jacobian_positive(n):
    doc = lv_ellipsoid(circumferential=n, longitudinal=n // 2, transmural=2)
    assert jacobian_determinants(doc.element_values()).min() > 0
