"""The fitter's quality floor as a constraint inside the update (shared/modelling/quality_constraint.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from ellipsoid_target import triangulated_ellipsoid

from shared.documents.errors import DocumentError
from shared.modelling.quality_constraint import (
    QualityConstraint,
    constrained_update,
    element_reach,
    nonnegative_qp,
    point_scaled_jacobians,
    quality_gradient,
)
from shared.modelling.surface_fit import fit_to_surfaces
from shared.subdivision.derive import derive, derive_hermite
from shared.templates import template_control_mesh


def _coarse_lv():
    """The coarse LV (4 x 3 x 1: 9 hexahedra, 24 nodes; derives in about 20 ms)."""
    return template_control_mesh("lv-ellipsoid", circumferential=4, longitudinal=3)


def test_point_scaled_jacobians_are_the_quality_reports():
    """The constrained quantity is what the quality report takes the minimum of (same points, same
    formula): their minima agree to round-off."""
    c = _coarse_lv()
    _, q = derive(c)
    sj = point_scaled_jacobians(derive_hermite(c).element_values())
    assert sj.shape == (9, 64)
    np.testing.assert_allclose(sj.min(axis=1), q.min_scaled_jacobian, rtol=0, atol=1e-14)


def test_quality_gradient_matches_central_differences_of_the_derivation():
    """g · d against the central difference (sj(X + e d) - sj(X - e d)) / 2e of the derivation, for
    three elements that share nodes (so the colouring must keep apart the nodes they share), each
    along a random d on its own nodes (``rings=0``: the gradient's columns), with two dofs fixed
    (zero columns). ``influence=2``: no perturbation moves an element through another node (on this
    mesh that is every node), so the columns are exact, not the default's model. The gradient is
    forward differences at h = 1e-4 mm: its error is O(h |d2 sj|) ~ 1e-5 of |g| per unit
    direction; the central difference at e = 1e-3 mm errs by O(e^2 |d3 sj|) ~ 1e-7 and by
    round-off 1e-16 / 1e-3. So 1e-4 of the largest |g · d| bounds both with room, while leaving
    out one node's column, giving a node another's, or a group that moves an element through two
    of its nodes, misses by the size of a column (1e-2 to 1; measured 0.10 before the colouring
    kept the other elements' nodes apart)."""
    c = _coarse_lv()
    elements = np.array([0, 1, 4])
    free = np.ones((c.n_nodes, 3), dtype=bool)
    reach = element_reach(c.hexes, c.n_nodes, elements, 0)
    shared = np.intersect1d(reach[0], reach[1])
    assert shared.size == 4  # neighbours: the colouring has work to do
    free[reach[0][0], 1] = free[reach[2][3], 2] = False
    sj0, grad, got_reach = quality_gradient(c, elements, free, rings=0, influence=2)
    for r, g in zip(reach, got_reach, strict=True):
        np.testing.assert_array_equal(r, g)
    assert np.all(grad[0, :, 0, 1] == 0.0) and np.all(grad[2, :, 3, 2] == 0.0)  # the fixed dofs
    rng = np.random.default_rng(7)
    eps = 1e-3

    def sj(X, e):
        return point_scaled_jacobians(derive_hermite(replace(c, nodes=X)).element_values()[[e]])[0]

    for i, e in enumerate(elements.tolist()):
        d = np.zeros((c.n_nodes, 3))
        d[reach[i]] = rng.normal(size=(reach[i].size, 3))
        d[~free] = 0.0
        central = (sj(c.nodes + eps * d, e) - sj(c.nodes - eps * d, e)) / (2 * eps)
        predicted = np.einsum("prc,rc->p", grad[i, :, : reach[i].size], d[reach[i]])
        np.testing.assert_allclose(sj0[i], sj(c.nodes, e), rtol=0, atol=1e-14)  # einsum order
        scale = float(np.abs(central).max())
        assert scale > 1e-2  # the direction moves the quality
        err = float(np.abs(predicted - central).max())
        assert err < 1e-4 * scale, (e, err / scale)


def test_nonnegative_qp_meets_its_optimality_conditions():
    """The dual of min |x - x0|² subject to G x >= h, with 10 rows of rank 6 (parallel rows, as
    neighbouring quadrature points give) and h feasible: x = x0 + Gᵀλ meets the KKT conditions,
    λ ≥ 0, G x >= h and λ_i (G x - h)_i = 0, to 1e-8 of |h| (the ridge is 1e-10 of the diagonal)."""
    rng = np.random.default_rng(2)
    G = rng.normal(size=(6, 8))
    G = np.vstack([G, G[:4] * rng.uniform(0.5, 2.0, size=(4, 1))])  # 4 rows parallel to others
    xf = rng.normal(size=8)
    h = G @ xf - rng.uniform(0.0, 0.3, size=10)  # xf is feasible
    x0 = rng.normal(size=8)
    lam = nonnegative_qp(G @ G.T, h - G @ x0)
    x = x0 + G.T @ lam
    slack = G @ x - h
    tol = 1e-8 * np.abs(h).max()
    assert np.all(lam >= 0)
    assert np.all(slack >= -tol), slack
    assert np.all(np.abs(lam * slack) < tol * np.abs(lam).max()), lam * slack
    assert 0 < np.count_nonzero(lam) < 10 and np.any(slack > 1e-3)  # both kinds of row occur


def test_the_constraint_fits_closer_than_the_ring_backtracking_above_the_floor():
    """The coarse LV against a slender target (7, 7, 25 mm) with the floor 0.8 (its start: 0.824;
    fitted free it falls to 0.65): the ring backtracking halts the nodes of the elements at the
    floor and the fit stalls at 0.929 mm after 3 updates (measured, and the same as the code before
    the constraint: the refactor of the backtracking left it to the digit); the constraint keeps
    those elements at the floor inside the update and lets them move on: 0.671 mm (measured), with
    no element under the floor in either. Gradients over each element's own 8 nodes (the default
    ``rings=0``) with ``influence=0`` (on this coarse mesh every node is within one ring of every
    element, so the default would perturb one node at a time) keep the test cheap (about 1 s CPU)."""
    c = _coarse_lv()
    V, T = triangulated_ellipsoid(7.0, 25.0)
    kw = dict(iterations=3, min_scaled_jacobian=0.8, backtrack="local", keep_floor=True)
    rings = fit_to_surfaces(c, [("endocardium", V, T)], **kw)
    inside = fit_to_surfaces(
        c, [("endocardium", V, T)], quality_constraint=QualityConstraint(influence=0), **kw
    )
    # the backtracking's result, pinned to the code before the constraint (c6047f7), to 1e-4:
    # numpy 2.4 gives 1.6e-5 less than 1.26 from the second update on (its round-off moves the
    # halvings' floor tests; measured in CI's numpy-2 stage), far below what the test tells
    # apart (0.929 against 0.671 mm)
    np.testing.assert_allclose(
        rings.rms,
        [1.2509847818970936, 0.9839875303466215, 0.9457213312300627, 0.9287031476950527],
        rtol=1e-4,
    )
    for r in (rings, inside):
        assert float(np.min(r.quality.min_scaled_jacobian)) >= 0.8, r.summary()
    assert inside.rms[-1] < 0.8 * rings.rms[-1], (inside.rms, rings.rms)


def test_the_constraint_leaves_an_update_that_keeps_the_floor_as_it_is():
    """Where no update reaches the floor the constraint changes nothing, to the bit: the coarse LV
    against the squat target (9.5, 9.5, 15 mm) raises its quality (0.824 -> 0.88), so with the floor
    under the start no trial derivation is below it. And a bad option is a clear error."""
    c = _coarse_lv()
    V, T = triangulated_ellipsoid(9.5, 15.0)
    kw = dict(iterations=3, min_scaled_jacobian=0.8, backtrack="local", keep_floor=True, sliding=0.9)
    off = fit_to_surfaces(c, [("endocardium", V, T)], **kw)
    on = fit_to_surfaces(c, [("endocardium", V, T)], quality_constraint=True, **kw)
    assert off.rms == on.rms
    np.testing.assert_array_equal(off.control.nodes, on.control.nodes)
    with pytest.raises(DocumentError) as e:
        fit_to_surfaces(c, [("endocardium", V, T)], quality_constraint="yes")
    assert e.value.path == "quality_constraint"


def test_the_constrained_update_keeps_its_rows_a_margin_above_the_floor():
    """The rows the update keeps are ``sj + g·delta >= floor + margin``, not the floor itself: the
    margin is what absorbs the derivation's curvature. One node of the coarse LV moved 90 % of the
    way to element 4's centroid drops elements 0, 3, 4 and 7 to 0.42, 0.49, 0.35 and 0.59; with
    the floor at 0.6 and one pass, the linear prediction (the same gradient the rows are built from,
    recomputed here) over those elements' points is at least floor + margin, and it is active
    there (equal to round-off of the QP's solve): a wrong-signed margin leaves it at 0.59."""
    c = _coarse_lv()
    _, q = derive(c)
    hexes = np.asarray(c.hexes)
    node = int(hexes[4][0])
    delta = np.zeros_like(c.nodes)
    delta[node] = 0.9 * (c.nodes[hexes[4]].mean(axis=0) - c.nodes[node])
    n3 = 3 * c.n_nodes
    opt = QualityConstraint(passes=1)
    floors = np.full(len(hexes), 0.6)
    free = np.ones((c.n_nodes, 3), dtype=bool)
    out = constrained_update(
        c, delta, lambda: (np.eye(n3), delta.ravel(), np.arange(n3)), q, floors, free, opt
    )
    assert not np.array_equal(out, delta)
    low = np.array([0, 3, 4, 7])
    sj0, grad, reach = quality_gradient(c, low, free, opt.rings, influence=opt.influence)
    pred = [sj0[i] + np.einsum("qrk,rk->q", grad[i, :, : r.size], out[r]) for i, r in enumerate(reach)]
    lowest = min(float(p.min()) for p in pred)
    assert lowest == pytest.approx(0.6 + opt.margin, abs=1e-8)
