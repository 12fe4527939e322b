"""Regularisation of V1's refined lattice before the fit (§3.5 V1 step 4).

The case that needs it: the 3-node-layer cube-sphere shell at N = 2 (45° per element, wall 0.2
from radius 0.8 to 1), where V1 puts the middle node layer's new points on chords near the inner
surface and folds 672 of the 3072 level-2 cells.
"""

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from shared.subdivision import derive, subdivide
from shared.subdivision.classify import exterior
from shared.subdivision.lattice import lattice_cells
from shared.subdivision.orient import orient
from shared.subdivision.refine import exterior_quads, regularised
from shared.subdivision.regularise import cell_quality, exterior_normals, regularise
from shared.templates import control_meshes as cm


def _shell():
    control, _ = orient(cm.thick_shell(2, 3))
    return control


def test_regularisation_raises_the_min_scaled_jacobian_of_the_thin_shell():
    control = _shell()
    _, plain = derive(control, scheme="linear", regularise_sweeps=0)
    _, reg = derive(control, scheme="linear")
    assert plain.min_scaled_jacobian.min() < 0.4  # measured 0.381
    assert reg.ok and reg.min_scaled_jacobian.min() > 0.9  # measured 0.941 (V2 on this shell: 0.949)
    # the level-2 lattice itself: folded cells before, none after
    a = subdivide(control, 2, "linear")
    b = regularised(subdivide(control, 2, "linear"))
    cells = lattice_cells(a.lattice)
    assert cell_quality(a.points, cells).min() < 0  # measured -0.995
    assert cell_quality(b.points, cells).min() > 0.5  # measured 0.83


def test_regularisation_keeps_control_nodes_and_the_exterior_exactly():
    control = _shell()
    a = subdivide(control, 2, "linear")
    b = regularised(subdivide(control, 2, "linear"))
    assert_array_equal(b.points[: control.n_nodes], control.nodes)  # interpolatory (T7), bitwise
    surf = np.unique(exterior(lattice_cells(a.lattice)).quads)
    assert_array_equal(b.points[surf], a.points[surf])  # the surface scheme's points, bitwise
    moved = np.linalg.norm(b.points - a.points, axis=1) > 0
    assert moved.sum() > 1000  # it did act on the interior (measured: all its 2676 new points)


@pytest.mark.parametrize(
    "make",
    [lambda: cm.cube_ball(3), lambda: cm.thick_shell(4, 3), lambda: cm.cube_ball(2, shell_layers=3)],
    ids=["ball3", "shell4", "ball-thick-wall"],
)
def test_lattices_without_a_poor_cell_are_left_alone(make):
    control, _ = orient(make())
    a = subdivide(control, 2, "linear")
    b = regularised(subdivide(control, 2, "linear"))
    assert cell_quality(a.points, lattice_cells(a.lattice)).min() > 0.5  # measured 0.58-0.75
    assert_array_equal(a.points, b.points)


def test_sliding_exterior_points_stay_in_their_tangent_planes_and_near_the_sphere():
    control = _shell()
    sub = subdivide(control, 2, "linear")
    ext = exterior(control.hexes)
    quads = exterior_quads(sub.lattice, ext)
    fixed = np.zeros(sub.points.shape[0], dtype=bool)
    fixed[: control.n_nodes] = True
    P0 = sub.points
    P1 = regularise(P0, sub.lattice, fixed, quads, sub.curves, slide_surface=True)
    assert_array_equal(P1[fixed], P0[fixed])
    surf = np.unique(quads)
    n = exterior_normals(P0, quads)[surf]
    d = P1[surf] - P0[surf]
    t = np.linalg.norm(d, axis=1)
    assert t.max() > 1e-3  # they did slide (measured 0.024, a sixth of the level-2 spacing)
    # every step is projected on the same initial tangent plane, so the whole move is in it
    assert np.abs(np.einsum("ij,ij->i", d, n)).max() <= 1e-12 * t.max()
    # Off the surface: a move t in a tangent plane leaves a sphere of radius R by t^2 / (2R)
    # (plus first order in the angle between the discrete normal and the radius, which is the
    # subdivision surface's own error); the points' radial error must stay within the unmoved
    # points' error plus that sagitta (measured: 1.384e-2 before, 1.368e-2 after).
    R = np.where(np.linalg.norm(P0[surf], axis=1) > 0.9, 1.0, 0.8)
    before = np.abs(np.linalg.norm(P0[surf], axis=1) - R).max()
    after = np.abs(np.linalg.norm(P1[surf], axis=1) - R).max()
    assert after <= before + (t**2 / (2 * R)).max()


def test_bad_relaxation_factor_is_refused():
    control = _shell()
    sub = subdivide(control, 1, "linear")
    with pytest.raises(ValueError, match="relax"):
        regularise(
            sub.points,
            sub.lattice,
            np.zeros(sub.points.shape[0], bool),
            np.zeros((0, 4), np.int64),
            sub.curves,
            relax=1.5,
        )
