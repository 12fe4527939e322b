"""Levels of subdivision: interpolation and EV invariance (T7), layered detection, carried sets."""

from itertools import pairwise

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from shared.subdivision import subdivide, subdivided_control_mesh
from shared.subdivision.classify import element_lines, exterior
from shared.subdivision.lattice import lattice_cells
from shared.subdivision.volume import find_columns
from shared.templates import control_meshes as cm
from shared.templates import template_control_mesh


def _surface_ev_count(cells, n_points):
    """Extraordinary vertices of the exterior quad surface (the surface mesh itself for quads)."""
    quads = exterior(cells).quads
    return int(np.count_nonzero(~element_lines(quads, n_points).ordinary[np.unique(quads)]))


MESHES = {
    "cube-sphere": lambda: cm.cube_sphere(3),
    "ico-quad": lambda: cm.ico_quad_sphere(0),
    "hemisphere": lambda: cm.hemisphere(4),
    "shell": lambda: cm.thick_shell(2, 3),
    "lv": lambda: template_control_mesh("lv-ellipsoid"),
    "ball": lambda: cm.cube_ball(2),
}


@pytest.mark.parametrize("name", sorted(MESHES))
def test_t7_interpolatory_and_extraordinary_count_invariant(name):
    control = MESHES[name]()
    subs = [subdivide(control, k) for k in range(4)]
    # every level keeps the previous level's points bitwise (old points never move)
    for lo, hi in pairwise(subs):
        assert_array_equal(hi.points[: lo.points.shape[0]], lo.points)
        dim = lo.lattice.ndim - 1
        assert_array_equal(hi.lattice[(slice(None),) + (slice(None, None, 2),) * dim], lo.lattice)
    sub = subs[-1]
    ev0 = _surface_ev_count(control.cells, control.n_nodes)
    assert ev0 > 0
    assert _surface_ev_count(sub.cells, sub.points.shape[0]) == ev0


def test_ico_quad_sphere_has_20_valence_3_and_12_valence_5_vertices():
    c = cm.ico_quad_sphere(0)
    val = np.bincount(c.quads.reshape(-1))
    assert np.count_nonzero(val == 3) == 20 and np.count_nonzero(val == 5) == 12


@pytest.mark.parametrize("name,layered", [("lv", True), ("shell", True), ("ball", False)])
def test_layered_detection(name, layered):
    control = MESHES[name]()
    cols = find_columns(control.hexes, control.n_nodes)
    assert (cols is not None) == layered
    # the ball is not layered as a whole, but its wrapper is (hybrid: V2 there, V1 in the core)
    assert subdivide(control, 1).scheme == ("layered" if layered else "hybrid")
    assert subdivide(control, 1, "linear").scheme == "linear"
    if layered:
        # every column spans the wall: its bottom and top nodes are on the exterior
        ext_nodes = np.unique(exterior(control.hexes).quads)
        assert np.isin(np.flatnonzero(cols.layer == 0), ext_nodes).all()
        assert np.isin(np.flatnonzero(cols.layer == cols.n_layers - 1), ext_nodes).all()


def test_layered_and_linear_schemes_agree_on_the_exterior_surface():
    control = cm.thick_shell(2, 2)
    a, b = subdivide(control, 2, "layered"), subdivide(control, 2, "linear")
    surf = np.unique(exterior(lattice_cells(a.lattice)).quads)
    assert np.abs(a.points[surf] - b.points[surf]).max() <= 1e-13


def test_sets_creases_and_corners_are_carried():
    control = template_control_mesh("lv-ellipsoid")
    fine = subdivided_control_mesh(control, 2).validated()
    per = 64
    assert fine.n_elements == control.n_elements * per
    # element sets: all children
    assert_array_equal(fine.element_sets["LV"], np.arange(fine.n_elements))
    # face sets: the children on the same side, hence 16 per face
    assert fine.face_sets["endocardium"].shape[0] == 16 * control.face_sets["endocardium"].shape[0]
    assert np.all(fine.face_sets["endocardium"][:, 1] == 4)
    # node sets: surface sets grow with the surface; they stay on it
    ext = exterior(fine.hexes)
    endo = ext.quads[np.isin(ext.faces[:, 0], fine.face_sets["endocardium"][:, 0]) & (ext.faces[:, 1] == 4)]
    assert_array_equal(fine.node_sets["endocardium"], np.unique(endo))
    assert set(control.node_sets["base"]) <= set(fine.node_sets["base"].tolist())


def test_creases_become_their_halves_and_corners_keep_ids():
    from dataclasses import replace

    control = cm.plane_grid(4)
    crease = np.array([[6, 7], [7, 8]])  # two edges of the row y = 1/4
    tagged = replace(control, crease_edges=crease, corner_nodes=np.array([7])).validated()
    fine = subdivided_control_mesh(tagged, 2)
    assert fine.crease_edges.shape == (8, 2)
    assert_array_equal(fine.corner_nodes, [7])
    ys = fine.nodes[fine.crease_edges.reshape(-1), 1]
    assert np.allclose(ys, 0.25)
