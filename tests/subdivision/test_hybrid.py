"""The hybrid volumetric scheme (§3.5 "Hybrid"): V2 on layered sub-blocks, V1 in the junctions.

The test mesh is a solid ball: a thick spherical wall of 3 node layers (layered: radial columns)
glued to a 2 x 2 x 2 (or 3 x 3 x 3) core with no exterior face (a junction: V1), whose 8 corners
are interior extraordinary nodes. Checked: the partition, T7 (interpolation), the exterior surface
(the 2D scheme in both parts), T9 (C0), T18 (Jacobian > 0) and that the wall gets exactly what
the pure layered scheme gives the wall alone. The open bowl (the ball without the wall over one
core face) has two competing blocks and block side faces (the rim) on the exterior.
"""

import numpy as np
import pytest
from derivations import face_gap
from numpy.testing import assert_array_equal

from shared.subdivision import ControlMesh, derive, derive_hermite, subdivide
from shared.subdivision.blocks import layered_blocks
from shared.subdivision.classify import exterior
from shared.subdivision.lattice import lattice_cells
from shared.subdivision.orient import orient
from shared.templates import control_meshes as cm
from shared.templates import template_control_mesh


def _ball(N, layers=3):
    control, _ = orient(cm.cube_ball(N, shell_layers=layers))
    return control


def _bowl(N, layers=3):
    """The ball without the wall hexes over the core's +z face: the core's top is exterior."""
    c = cm.cube_ball(N, shell_layers=layers)
    P, h = c.nodes, c.hexes
    core = N**3
    lid = np.array([e >= core and bool(np.all(P[h[e], 2] > 0.45 - 1e-9)) for e in range(len(h))])
    used, local = np.unique(h[~lid], return_inverse=True)
    control, _ = orient(ControlMesh(nodes=P[used], hexes=local.reshape(-1, 8)).validated())
    return control


@pytest.mark.parametrize("N,layers", [(2, 3), (3, 3), (2, 4)])
def test_partition_finds_the_wall_and_leaves_the_core_to_v1(N, layers):
    control = _ball(N, layers)
    blocks, junction = layered_blocks(control.hexes, control.n_nodes, exterior(control.hexes).faces)
    core = N**3  # cube_ball lists the core's hexes first
    assert len(blocks) == 1
    assert_array_equal(blocks[0].elements, np.arange(core, control.n_elements))
    assert_array_equal(junction, np.arange(core))
    assert blocks[0].columns.n_layers == layers
    assert subdivide(control, 1).scheme == "hybrid"


@pytest.mark.parametrize("name", ["lv", "lv2", "shell3"])
def test_hybrid_on_a_layered_mesh_is_the_layered_scheme(name):
    # One block covering everything: the exterior substitution (the 2D scheme on the whole
    # exterior) equals V2's own rules there (layer faces, and the LV's base ring), so the points
    # agree to rounding.
    control = {
        "lv": lambda: template_control_mesh("lv-ellipsoid"),
        "lv2": lambda: template_control_mesh("lv-ellipsoid", transmural=2),
        "shell3": lambda: cm.thick_shell(2, 3),
    }[name]()
    control, _ = orient(control)
    a, b = subdivide(control, 2, "layered"), subdivide(control, 2, "hybrid")
    assert b.scheme == "hybrid" and np.all(b.region == 0) and b.in_block.all()
    assert np.abs(a.points - b.points).max() <= 1e-14 * np.abs(a.points).max()  # measured 5e-16


@pytest.mark.parametrize("N", [2, 3])
def test_t7_hybrid_is_interpolatory_and_its_exterior_is_the_surface_scheme(N):
    control = _ball(N)
    for levels in (1, 2, 3):
        sub = subdivide(control, levels)
        assert_array_equal(sub.points[: control.n_nodes], control.nodes)  # bitwise
    # the exterior (all on the wall's layer faces here) is the 2D scheme on the whole exterior,
    # which is what V1 puts there too
    h, v = subdivide(control, 2), subdivide(control, 2, "linear")
    surf = np.unique(exterior(lattice_cells(h.lattice)).quads)
    assert np.abs(h.points[surf] - v.points[surf]).max() <= 1e-15  # measured 0
    # the core's interior points are V1's (not placed by a block), the wall's all by V2
    core = N**3
    wall_pts = np.unique(h.lattice[core:])
    assert h.in_block[wall_pts].all()
    inner = np.setdiff1d(np.unique(h.lattice[:core]), wall_pts)
    assert inner.size and not h.in_block[inner].any()


@pytest.mark.parametrize("N,layers", [(2, 3), (3, 3), (2, 4)])
def test_wall_block_reproduces_the_pure_layered_scheme_of_the_wall(N, layers):
    control = _ball(N, layers)
    core = N**3
    h = subdivide(control, 2)
    wall_hexes = control.hexes[core:]
    nodes, local = np.unique(wall_hexes, return_inverse=True)
    wall = ControlMesh(nodes=control.nodes[nodes], hexes=local.reshape(-1, 8)).validated()
    v2 = subdivide(wall, 2, "layered")
    assert v2.scheme == "layered"
    # every point of every wall element's 5 x 5 x 5 lattice, the seam with the core included: the
    # wall is the first block, its seam layer is refined by its own layer rule, and its exterior
    # substitution is the same 2D scheme on the same closed surface
    a = h.points[h.lattice[core:]]
    b = v2.points[v2.lattice]
    assert np.abs(a - b).max() <= 1e-14  # measured 2e-16


@pytest.mark.parametrize("N,layers", [(2, 3), (3, 3)])
def test_t9_t18_derived_hybrid_mesh_is_c0_with_positive_jacobians(N, layers):
    control = cm.cube_ball(N, shell_layers=layers)
    d = derive_hermite(control)
    assert d.subdivision.scheme == "hybrid"
    P = d.control.nodes
    e = d.lines.edges
    hbar = np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1).mean()
    assert face_gap(d) <= 1e-12 * hbar  # measured 0 (to rounding)
    _, report = derive(control)
    assert report.ok and not report.inverted
    # measured min scaled Jacobian 0.674 (N=2) and 0.677 (N=3); all-V1 gives 0.647 and 0.639
    assert report.min_scaled_jacobian.min() > 0.5


@pytest.mark.parametrize("N,layers", [(2, 3), (2, 4), (3, 4)])
def test_open_bowl_takes_the_radial_wall_and_keeps_v1s_exterior(N, layers):
    control = _bowl(N, layers)
    core = N**3
    d = derive_hermite(control)
    sub = d.subdivision
    # the radial wall first (its columns end half on the exterior, like the vertical columns the
    # core's top face would grow through the side walls, but it is the thinner), then the core,
    # a grid with an exterior face, as a second block
    assert sub.scheme == "hybrid"
    assert np.all(sub.region[core:] == 0) and np.all(sub.region[:core] == 1)
    assert_array_equal(sub.points[: control.n_nodes], control.nodes)  # T7
    v1 = subdivide(control, 2, "linear")
    surf = np.unique(exterior(lattice_cells(sub.lattice)).quads)
    assert_array_equal(sub.points[surf], v1.points[surf])  # the rim (block side faces) included
    P, e = d.control.nodes, d.lines.edges
    assert face_gap(d) <= 1e-12 * np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1).mean()  # T9
    _, report = derive(control)
    _, linear = derive(control, scheme="linear")
    # measured min scaled Jacobian 0.685 / 0.522 / 0.598 (V1: 0.665 / 0.473 / 0.579); the same
    # exterior gives the same G1 figures as V1 (max EV-edge angle 7.7 / 8.4 / 7.9 degrees)
    assert report.ok and report.min_scaled_jacobian.min() >= linear.min_scaled_jacobian.min()
    assert report.g1_extraordinary_max_deg == pytest.approx(linear.g1_extraordinary_max_deg, abs=1e-9)
