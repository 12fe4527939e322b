"""Fields through the document and its local-to-global map: exact tricubics, affine patch test."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from shared.documents.mesh_document import LABEL_CODE
from shared.numerics.geometry import at_points, at_reference_points
from shared.numerics.jets import Jet
from shared.templates.parametric import build_parametric_mesh


def _random_tricubic(rng):
    """Random polynomial map of degree <= 3 in each of (p, q, r), written with jets."""
    coef = rng.normal(size=(3, 4, 4, 4))

    def f(p, q, r):
        out = []
        for comp in range(3):
            acc = Jet.constant(0.0)
            for a in range(4):
                for b in range(4):
                    for c in range(4):
                        term = Jet.constant(coef[comp, a, b, c])
                        for _ in range(a):
                            term = term * p
                        for _ in range(b):
                            term = term * q
                        for _ in range(c):
                            term = term * r
                        acc = acc + term
            out.append(acc)
        return tuple(out)

    def plain(p, q, r):
        P = np.stack([p**a for a in range(4)])
        Q = np.stack([q**b for b in range(4)])
        R = np.stack([r**c for c in range(4)])
        return np.einsum("kabc,an,bn,cn->nk", coef, P, Q, R)

    return f, plain


def test_random_tricubic_reproduced_exactly_through_the_map():
    rng = np.random.default_rng(7)
    f, plain = _random_tricubic(rng)
    # Non-uniform spacing: element scale factors differ between neighbours.
    v = np.array([0.0, 0.3, 0.5, 1.0])
    eta = np.array([0.0, 0.4, 1.0])
    t = np.array([0.0, 0.25, 1.0])
    pm = build_parametric_mesh(f, v, eta, t, periodic_v=False)
    X = pm.element_map.element_values(pm.parameters, pm.elements.shape[0])
    xi = rng.random((200, 3))
    el = rng.integers(0, pm.elements.shape[0], 200)
    got, _ = at_points(X, el, xi)
    g = pm.element_grid[el]
    lo = np.stack([v[g[:, 0]], eta[g[:, 1]], t[g[:, 2]]], 1)
    hi = np.stack([v[g[:, 0] + 1], eta[g[:, 1] + 1], t[g[:, 2] + 1]], 1)
    p = lo + xi * (hi - lo)
    want = plain(p[:, 0], p[:, 1], p[:, 2])
    # Exact up to round-off: coefficients O(1), 64 products summed -> a few 1e-14.
    assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())


def _affine_parameters(doc, A, c):
    """Apply x -> A x + c to every global parameter: positions get c, derivatives do not."""
    par = doc.parameters @ A.T
    is_x = doc.parameter_label == LABEL_CODE["x"]
    par[is_x] += c
    return par


@pytest.mark.parametrize("mesh", ["lv_mesh", "sphere_mesh", "octant_mesh", "beam_mesh"])
def test_affine_patch_test_of_the_map(mesh, request):
    # hermite-subdivision.md §5 T16: ordinary, collapsed and ensemble parameters alike.
    doc = request.getfixturevalue(mesh)
    rng = np.random.default_rng(3)
    A = np.eye(3) + 0.3 * rng.normal(size=(3, 3))
    c = rng.normal(size=3)
    X0 = doc.element_values()
    X1 = doc.element_values(_affine_parameters(doc, A, c))
    xi = rng.random((27, 3))
    x0, g0 = at_reference_points(X0, xi)
    x1, g1 = at_reference_points(X1, xi)
    scale = np.abs(x0).max()
    assert_allclose(x1, x0 @ A.T + c, rtol=0, atol=1e-12 * scale)
    assert_allclose(g1, np.einsum("ij,eqjk->eqik", A, g0), rtol=0, atol=1e-12 * scale)


def test_lv_apex_is_collapsed_and_c0(lv_mesh):
    doc = lv_mesh
    apex = doc.node_sets["apex_endo"]
    assert apex.size == 1
    assert set(doc.collapsed_nodes.tolist()) == set(doc.node_sets["apex"].tolist())
    X = doc.element_values()
    # Every element at the apex evaluates its xi2 = 0, xi3 = 0 edge to the apex point.
    el = np.flatnonzero((doc.elements == apex[0]).any(axis=1))
    xi = np.column_stack([np.linspace(0, 1, 5), np.zeros(5), np.zeros(5)])
    pts, _ = at_points(X, np.repeat(el, 5), np.tile(xi, (el.size, 1)))
    assert_allclose(pts, np.tile([0.0, 0.0, -17.0], (pts.shape[0], 1)), atol=1e-12)
