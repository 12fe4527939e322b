"""Derived bicubic surfaces: C0, G1 and shape on the §5 geometries (T9–T15, T19, T21).

Measured values (this implementation, equal to the spec's prototype where it gives them):

===================  =======================  ==========================  =====================
geometry             G1 ordinary / EV (deg)   shape error                 spec bound
===================  =======================  ==========================  =====================
cube-sphere N=2      0 / 3.89                 radial 3.38e-3              12/N deg, 0.06/N^2
cube-sphere N=4      0 / 2.29                 2.96e-3
cube-sphere N=8      0 / 1.19                 7.20e-4
cube-sphere N=16     0 / 0.60                 1.63e-4
ico-quad level 0/1/2 0 / 3.53, 1.12, 0.58     2.31e-3, 5.12e-4, 1.34e-4   4.5/1.4/0.75; 3e-3/7e-4/2e-4
ellipsoid 0/1/2      0 / 6.64, 2.12, 1.09     2.63e-3, 6.21e-4, 1.61e-4   8/2.6/1.4
hemisphere N=4/8/16  boundary 6.24e-5, 3.88e-6, 2.42e-7                   1e-4, 6e-6, 4e-7
===================  =======================  ==========================  =====================
"""

import numpy as np
import pytest
from derivations import cube, g1, hemi, ico, radial_error

from shared.subdivision.hermite_surface import evaluate_quads
from shared.subdivision.surface import quad_topology

ELLIPSOID = (1.0, 0.75, 0.5)


def _c0_gap_surface(d):
    """Max distance between the two faces' curves along every shared edge, 11 points."""
    X = d.element_values()
    topo = quad_topology(d.control.quads, d.control.n_nodes)
    s = np.linspace(0, 1, 11)
    gap = 0.0
    for e in np.flatnonzero(topo.edge_faces[:, 1] >= 0):
        a, b = topo.edges[e]
        pts = []
        for f in topo.edge_faces[e]:
            q = d.control.quads[f]
            ca, cb = int(np.flatnonzero(q == a)[0]), int(np.flatnonzero(q == b)[0])
            xa, xb = np.array([ca & 1, ca >> 1], float), np.array([cb & 1, cb >> 1], float)
            p, _ = evaluate_quads(X, np.full(s.size, f), xa * (1 - s[:, None]) + xb * s[:, None])
            pts.append(p)
        gap = max(gap, np.abs(pts[0] - pts[1]).max())
    return gap


def _mean_edge(d):
    P = d.control.nodes
    e = d.lines.edges
    return float(np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1).mean())


@pytest.mark.parametrize(
    "make", [lambda: cube(4), lambda: ico(1), lambda: hemi(8)], ids=["cube", "ico", "hemi"]
)
def test_t9_c0_along_shared_edges(make):
    d = make()
    assert _c0_gap_surface(d) <= 1e-12 * _mean_edge(d)  # measured 0


def test_t10_g1_between_ordinary_nodes_all_geometries(any_derivation):
    assert g1(any_derivation)[0] <= 1e-6  # measured <= 1.4e-13 deg


def test_t11_tangent_plane_at_extraordinary_nodes(any_derivation):
    d = any_derivation
    X = d.element_dofs
    cells = d.control.cells
    worst = 0.0
    for node, normals, spokes in zip(
        d.frames.nodes, d.frames.patch_normals, d.frames.patch_spokes, strict=True
    ):
        e_i, c_i = np.nonzero(cells == node)
        for n_p, sp in zip(normals, spokes, strict=True):
            for e, c in zip(e_i, c_i, strict=True):
                for i in range(cells.shape[1].bit_length() - 1):
                    if d.lines.spoke[e, c, i] in sp:
                        v = X[e, c, 1 << i]
                        worst = max(worst, abs(n_p @ v) / np.linalg.norm(v))
    assert worst <= 1e-12


@pytest.mark.parametrize("N", [2, 4, 8, 16])
def test_t12_t14_cube_sphere(N):
    d = cube(N)
    ordinary, ev = g1(d)
    assert ordinary <= 1e-6
    assert ev <= 12.0 / N  # measured 3.89, 2.29, 1.19, 0.60 deg
    assert radial_error(d) <= 0.06 / N**2  # measured 3.38e-3, 2.96e-3, 7.20e-4, 1.63e-4


@pytest.mark.parametrize(
    "level,g_sphere,g_ell,shape", [(0, 4.5, 8.0, 3e-3), (1, 1.4, 2.6, 7e-4), (2, 0.75, 1.4, 2e-4)]
)
def test_t13_t14_ico_quad_sphere_and_ellipsoid(level, g_sphere, g_ell, shape):
    ds, de = ico(level), ico(level, ELLIPSOID)
    assert g1(ds)[1] <= g_sphere  # measured 3.53, 1.12, 0.58 deg
    assert g1(de)[1] <= g_ell  # measured 6.64, 2.12, 1.09 deg
    assert radial_error(ds) <= shape  # measured 2.31e-3, 5.12e-4, 1.34e-4
    # the spec gives no ellipsoid shape bound; measured 2.63e-3, 6.21e-4, 1.61e-4 (scaled back)
    assert radial_error(de, ELLIPSOID) <= 1.25 * shape


@pytest.mark.parametrize("N,bound", [(4, 1e-4), (8, 6e-6), (16, 4e-7)])
def test_t15_open_hemisphere_boundary_curve_is_fourth_order(N, bound):
    d = hemi(N)
    X = d.element_values()
    topo = quad_topology(d.control.quads, d.control.n_nodes)
    s = np.linspace(0, 1, 21)
    dev = 0.0
    for e in np.flatnonzero(topo.is_curve):
        f = topo.edge_faces[e, 0]
        q = d.control.quads[f]
        a, b = topo.edges[e]
        ca, cb = int(np.flatnonzero(q == a)[0]), int(np.flatnonzero(q == b)[0])
        xa, xb = np.array([ca & 1, ca >> 1], float), np.array([cb & 1, cb >> 1], float)
        p, _ = evaluate_quads(X, np.full(s.size, f), xa * (1 - s[:, None]) + xb * s[:, None])
        dev = max(dev, np.abs(np.linalg.norm(p, axis=1) - 1).max(), np.abs(p[:, 2]).max())
    assert dev <= bound  # measured 6.24e-5, 3.88e-6, 2.42e-7
    assert g1(d)[0] <= 1e-6


def test_t19_arc_length_iteration_converges_with_positive_scale_factors(any_derivation):
    rec = any_derivation.reconciled
    assert rec.iterations <= 50  # measured 7-9
    S = rec.scale[any_derivation.lines.ordinary]
    assert np.all(S[np.isfinite(S)] > 0) and np.isfinite(S[:, :, 0]).all()


def test_t21_derived_cross_derivatives_beat_zero():
    derived, zero = cube(4), cube(4, "zero")
    assert g1(derived)[1] < g1(zero)[1]  # measured 2.29 vs 5.54 deg (spec: 2.3 vs 5.5)
    assert radial_error(derived) < radial_error(zero)  # measured 2.96e-3 vs 5.42e-3 (spec: 3.0e-3 vs 5.4e-3)
