"""The fitter's quality floor on the elements' faces and edges too (``boundary_quality``).

The case: the coarse LV (9 hexahedra) with its epicardium fitted to (9.7, 9.7, 19 mm) and its
endocardium to (6.8, 6.8, 16 mm) shifted 3.5 mm along x, so the wall on that side is squeezed
thin. The fitter's floor (0, i.e. 1e-3 under the local backtracking) is then reached, and what the
4 x 4 x 4 Gauss points let through folds on the faces of elements 4 and 7.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest
from ellipsoid_target import triangulated_ellipsoid

from shared.documents.errors import DocumentError
from shared.modelling.fit_backtracking import BOUNDARY_LATTICE, element_quality, take_step
from shared.modelling.quality_constraint import QualityConstraint, point_scaled_jacobians, quality_gradient
from shared.modelling.surface_fit import FitResult, fit_to_surfaces
from shared.subdivision.derive import derive, derive_hermite
from shared.subdivision.quality import boundary_scaled_jacobians
from shared.templates import template_control_mesh

# the local backtracking's floor for min_scaled_jacobian 0 (fit_backtracking.element_floors)
FLOOR = 1e-3
KW = dict(backtrack="local", keep_floor=True)


def _coarse_lv():
    return template_control_mesh("lv-ellipsoid", circumferential=4, longitudinal=3)


@cache
def _targets():
    V, T = triangulated_ellipsoid(6.8, 16.0)
    return (
        ("endocardium", V + np.array([3.5, 0.0, 0.0]), T),
        ("epicardium", *triangulated_ellipsoid(9.7, 19.0)),
    )


@cache
def _after_two() -> FitResult:
    """The fit after 2 updates (0.44 mm; Gauss and boundary minima 0.59, 0.60): the floor is not
    reached yet, so every variant below is this far the same (measured)."""
    return fit_to_surfaces(_coarse_lv(), list(_targets()), iterations=2, **KW)


@cache
def _gauss_only() -> FitResult:
    """4 updates under the backtracking, Gauss points only (folds elements 4 and 7)."""
    return fit_to_surfaces(_coarse_lv(), list(_targets()), iterations=4, **KW)


def _boundary_min(r: FitResult, n: int) -> np.ndarray:
    return boundary_scaled_jacobians(r.mesh.element_values(), n)


def _bmin(mesh) -> np.ndarray:
    return boundary_scaled_jacobians(mesh.element_values(), BOUNDARY_LATTICE)


def test_points_are_the_gauss_points_then_the_boundary_lattice():
    """With ``boundary`` the constraint's points are the report's 64 Gauss points (the same values
    to the bit) followed by the 90 of boundary_points(5), whose minimum is the lead's
    boundary_scaled_jacobians (same points, same formula: to round-off); element_quality is the
    two minima side by side (each kind keeps its own floor), and with 0 the report's own array."""
    mesh, q = derive(_coarse_lv())
    X = mesh.element_values()
    sj = point_scaled_jacobians(X, BOUNDARY_LATTICE)
    assert sj.shape == (9, 64 + 90)
    np.testing.assert_array_equal(sj[:, :64], point_scaled_jacobians(X))
    np.testing.assert_allclose(sj[:, 64:].min(axis=1), boundary_scaled_jacobians(X, 5), rtol=0, atol=1e-14)
    kinds = np.stack([sj[:, :64].min(axis=1), sj[:, 64:].min(axis=1)], axis=1)
    np.testing.assert_allclose(element_quality(mesh, q, 5), kinds, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(element_quality(mesh, q, 0), q.min_scaled_jacobian)


def test_the_backtracking_keeps_a_face_fold_out_that_the_gauss_points_let_in():
    """4 updates under the backtracking alone. Gauss points only: every Gauss point stays above the
    floor (0.0135, measured) but elements 4 and 7 fold on their faces (-0.046 on the 5 x 5 lattice,
    -0.059 on the report's 9 x 9, measured). With boundary_quality the 5 x 5 lattice keeps the floor
    (0.163, and 0.163 on 9 x 9: the fold was not between the lattice points) for 0.323 mm RMS
    against 0.292. The bounds are far from the measured values either side of 0."""
    off = _gauss_only()
    on = fit_to_surfaces(_coarse_lv(), list(_targets()), iterations=4, boundary_quality=True, **KW)
    assert float(np.min(off.quality.min_scaled_jacobian)) >= FLOOR
    b = _boundary_min(off, 5)
    assert b.min() < -0.02 and set(np.flatnonzero(b < 0).tolist()) == {4, 7}, b
    assert _boundary_min(on, 5).min() >= FLOOR and _boundary_min(on, 9).min() > 0.05
    assert on.rms[-1] < 1.2 * off.rms[-1], (on.rms, off.rms)  # the price is small
    with pytest.raises(DocumentError) as e:
        fit_to_surfaces(_coarse_lv(), list(_targets()), boundary_quality=1)
    assert e.value.path == "boundary_quality"


def test_the_gauss_point_constraint_lets_a_face_fold_in():
    """The third update under the constraint (Gauss points only) from the fit after two: the Gauss
    points keep the floor (0.065) and elements 4 and 7 fold on their faces (-0.0025 on both lattices,
    measured; a fourth update deepens it to -0.57 on 9 x 9, not run here: 2.8 s). The other half
    of the pair is the next test (each about 1.5 s CPU)."""
    r = fit_to_surfaces(
        _after_two().control,
        list(_targets()),
        iterations=1,
        quality_constraint=QualityConstraint(influence=0),
        **KW,
    )
    assert float(np.min(r.quality.min_scaled_jacobian)) > 0.03
    b = _boundary_min(r, 5)
    assert b.min() < 0 and set(np.flatnonzero(b < 0).tolist()) == {4, 7}, b


def test_the_constraint_with_boundary_rows_keeps_the_face_fold_out():
    """The same update with boundary_quality: the constraint's rows include the boundary lattice,
    which keeps the floor (0.149 on 5 x 5 and on 9 x 9, measured) at 0.287 mm RMS against 0.283
    without. ``influence=0`` as in test_quality_constraint (cheap on this coarse mesh)."""
    r = fit_to_surfaces(
        _after_two().control,
        list(_targets()),
        iterations=1,
        quality_constraint=QualityConstraint(influence=0),
        boundary_quality=True,
        **KW,
    )
    assert _boundary_min(r, 5).min() >= FLOOR and _boundary_min(r, 9).min() > 0.05
    assert r.rms[-1] < 0.7 * r.rms[0], r.rms  # it still fits (0.439 -> 0.287)


def test_quality_gradient_at_the_boundary_points_matches_central_differences():
    """As test_quality_constraint's gradient check, at all 154 points (Gauss and boundary lattice)
    of element 7 (one of the two that fold) after two updates, along a random direction on its own
    nodes (the colouring of shared nodes is checked there); ``influence=2`` makes the columns exact.
    The element is more curved than the start's: forward differences at the default 1e-4 mm err
    by 1.3e-4 of the largest |g · d| here and at 1e-5 mm by 1.3e-5 (measured; linear in the step,
    so it is their truncation, not a wrong column), so the check takes 1e-5 mm. Central ones at
    1e-3 mm err by ~1e-7 (1e-4 mm gave the same to 3 digits). So the bound is 1e-4 of the largest
    |g · d|, while a column missing or misplaced misses by 1e-2 to 1."""
    c = _after_two().control
    elements = np.array([7])
    free = np.ones((c.n_nodes, 3), dtype=bool)
    _, grad, reach = quality_gradient(c, elements, free, rings=0, influence=2, boundary=5, step=1e-5)
    assert grad.shape[:2] == (1, 154)
    rng = np.random.default_rng(11)
    eps = 1e-3

    def sj(X, e):
        return point_scaled_jacobians(derive_hermite(replace(c, nodes=X)).element_values()[[e]], 5)[0]

    for i, e in enumerate(elements.tolist()):
        d = np.zeros((c.n_nodes, 3))
        d[reach[i]] = rng.normal(size=(reach[i].size, 3))
        central = (sj(c.nodes + eps * d, e) - sj(c.nodes - eps * d, e)) / (2 * eps)
        predicted = np.einsum("prc,rc->p", grad[i, :, : reach[i].size], d[reach[i]])
        scale = float(np.abs(central).max())
        assert scale > 1e-2
        err = float(np.abs(predicted - central).max())
        assert err < 1e-4 * scale, (e, err / scale)
        assert float(np.abs(predicted[64:] - central[64:]).max()) < 1e-4 * scale  # the new rows


def test_an_element_folded_at_the_start_may_fold_no_further():
    """From the Gauss-only fit above (elements 4 and 7 folded on their faces, -0.046) the
    backtracking with boundary_quality accepts an update that leaves them no worse, instead of
    stopping at the start (before this rule the fit returned after 0 updates, measured: they could
    only pass by unfolding in one update); the constraint asks them to unfold and does (0.049 after
    2 updates, measured). On this 9-element mesh every node is within the 2 slowed rings, so the
    backtracking's update is zero there."""
    off = _gauss_only()
    start = _boundary_min(off, 5)
    assert start[[4, 7]].max() < -0.02
    r = fit_to_surfaces(off.control, list(_targets()), iterations=1, boundary_quality=True, **KW)
    assert len(r.rms) >= 2, r.rms  # an update was taken
    assert np.all(_boundary_min(r, 5) >= np.minimum(start, FLOOR) - 1e-12)


def test_each_kind_keeps_its_own_floor():
    """An element folded on a face at the start must not let its Gauss points down to the fold.
    The coarse LV with node 10 moved 3 mm along -x folds elements 5 and 6 on a face (-1.0 on the
    5 x 5 lattice: the whole edge turned over) with their Gauss points at 0.76 (measured). The
    apex node 22 moved 0.25 mm along x leaves the fold as it is and drops those Gauss points to
    0.37 (measured); under a floor of 0.5 the backtracking halves it (0.125 mm: 0.656). With one
    quality per element, the lesser of the two kinds, the fold's -1.0 was the element's floor and
    the whole update passed (0.37: the human four-chamber fit let one element's Gauss points down
    to 0.025 that way)."""
    c = _coarse_lv()
    X = c.nodes.copy()
    X[10, 0] -= 3.0
    cur = replace(c, nodes=X)
    mesh, q = derive(cur)
    sj = element_quality(mesh, q, BOUNDARY_LATTICE)
    assert sj.shape == (9, 2) and sj[[5, 6], 1].max() < -0.9 and sj[[5, 6], 0].min() > 0.7
    delta = np.zeros_like(X)
    delta[22, 0] = 0.25
    _, qt = derive(replace(cur, nodes=X + delta))
    assert float(np.min(qt.min_scaled_jacobian)) < 0.4  # the whole update would pass under 0.5
    out = take_step(cur, delta, q, sj, 0.5, "local", True, boundary=BOUNDARY_LATTICE, sj_now=sj)
    assert out is not None
    trial, t_mesh, t_quality = out
    assert float(np.min(t_quality.min_scaled_jacobian)) >= 0.5
    assert _bmin(t_mesh).min() >= sj[:, 1].min() - 1e-12  # and the fold goes no further
    assert 0 < float(np.abs(trial.nodes - X).max()) < 0.25  # shortened, not dropped
