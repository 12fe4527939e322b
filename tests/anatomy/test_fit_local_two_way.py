"""fit_to_surfaces' local quality backtracking and its two-way (target -> surface) data term."""

from __future__ import annotations

import numpy as np
import pytest
from ellipsoid_target import triangulated_ellipsoid

from shared.documents.errors import DocumentError
from shared.modelling.surface_fit import LOCAL_SLACK, fit_to_surfaces
from shared.modelling.surface_projection import project_to_mesh
from shared.modelling.surface_target import face_grid_points
from shared.subdivision.derive import derive
from shared.templates import template_control_mesh


def _disc(centre_x: float, radius: float = 3.0, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A flat disc (two rings round a centre) in the plane x = centre_x."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    V = [[centre_x, 0.0, 0.0]]
    for r in (radius / 2, radius):
        V += [[centre_x, r * np.cos(t), r * np.sin(t)] for t in a]
    i = np.arange(n)
    j = (i + 1) % n
    T = np.vstack(
        [
            np.stack([np.zeros(n, int), 1 + i, 1 + j], 1),
            np.stack([1 + i, 1 + n + i, 1 + j], 1),
            np.stack([1 + j, 1 + n + i, 1 + n + j], 1),
        ]
    )
    return np.array(V), T


def test_two_way_term_pulls_the_surface_towards_target_parts_it_does_not_cover():
    """The target is the LV endocardium's ellipsoid plus a disc 7 mm beyond its equator. The
    one-way fit projects every surface sample onto the nearer ellipsoid and leaves the disc 5.6 mm
    away; with the two-way term the disc's vertices pull the nearest samples out to it. The bound
    (mean disc distance under half the one-way one) is far from both measured values (5.64 and
    1.38 mm), so it tests the term, not round-off."""
    c = template_control_mesh("lv-ellipsoid")
    V, T = triangulated_ellipsoid(8.5, 19.0)
    D, TD = _disc(14.0)
    VV, TT = np.vstack([V, D]), np.vstack([T, TD + len(V)])
    gaps = {}
    for tw in (0.0, 1.0):
        r = fit_to_surfaces(c, [("endocardium", VV, TT)], iterations=6, two_way=tw)
        P = face_grid_points(r.mesh, r.mesh.face_sets["endocardium"], 8)
        gaps[tw] = float(np.min(np.linalg.norm(D[:, None] - P[None], axis=-1), axis=1).mean())
        if tw == 0.0:  # without the term the fit is the plain ellipsoid fit (sub-0.01 mm)
            _, d = project_to_mesh(P, V, T)
            assert np.sqrt(np.mean(d**2)) < 0.01
    assert gaps[0.0] > 5.0
    assert gaps[1.0] < 0.5 * gaps[0.0], gaps
    with pytest.raises(DocumentError) as e:
        fit_to_surfaces(c, [("endocardium", V, T)], two_way=-1.0)
    assert e.value.path == "two_way"


def test_local_backtracking_bounds_every_element():
    """With an unreachable floor (1.0) the local backtracking may not let any element fall more
    than LOCAL_SLACK below where it started, and inverts none; the elements away from the bad ones
    still move, so the fit still gets closer (the global backtracking's floor at 1.0 only lets
    through updates that lower no element at all)."""
    c = template_control_mesh("lv-ellipsoid")
    _, q0 = derive(c)
    V, T = triangulated_ellipsoid(9.5, 15.0)  # a squat target, which lowers the quality if left free
    r = fit_to_surfaces(c, [("endocardium", V, T)], iterations=3, min_scaled_jacobian=1.0, backtrack="local")
    sj0, sj = np.asarray(q0.min_scaled_jacobian), np.asarray(r.quality.min_scaled_jacobian)
    assert not r.quality.inverted
    assert np.all(sj >= np.minimum(1.0, sj0 - LOCAL_SLACK) - 1e-12), float(np.min(sj - sj0))
    assert r.rms[-1] < 0.8 * r.rms[0], r.summary()
    with pytest.raises(DocumentError) as e:
        fit_to_surfaces(c, [("endocardium", V, T)], backtrack="sideways")
    assert e.value.path == "backtrack"


def test_keep_floor_keeps_the_elements_that_start_above_the_floor_there():
    """``keep_floor``: an element that starts at or above the quality floor ends there, so a start
    that meets the floor everywhere ends meeting it. The floor is 0.005 under the start's worst
    element; the squat target above lowers the quality (left free, to 0.57 from 0.71), and the
    default rule lets an element within LOCAL_SLACK of the floor fall under it (measured 0.014
    under), which keep_floor refuses (measured 2e-4 over) while the fit still gets closer."""
    c = template_control_mesh("lv-ellipsoid")
    _, q0 = derive(c)
    floor = float(np.min(q0.min_scaled_jacobian)) - 0.005
    V, T = triangulated_ellipsoid(9.5, 15.0)
    low = {}
    for keep in (False, True):
        r = fit_to_surfaces(
            c,
            [("endocardium", V, T)],
            iterations=3,
            min_scaled_jacobian=floor,
            backtrack="local",
            keep_floor=keep,
        )
        low[keep] = float(np.min(r.quality.min_scaled_jacobian)) - floor
        assert r.rms[-1] < 0.5 * r.rms[0], r.summary()
    assert low[False] < 0.0 <= low[True], low


@pytest.mark.slow
def test_local_backtracking_widens_where_halving_stalls():
    """On the human four-chamber start an element the fit leaves at the floor depends on nodes
    more than two rings away (an extraordinary node's stencil), so halving the update near it
    never lifts it back; before the widening the fit stopped there after 8 updates (RMS 2.38 mm,
    on the start of that time). With it every one of 10 updates is taken, no element ends under
    the fit's floor, and the RMS never rises (each accepted update is a shortened Gauss-Newton
    step). On the current start (the AV plane put back flat) the RMS is 2.436 mm at update 8 and
    2.428 at 10; the bound 2.38 of the earlier start no longer applies to it."""
    pytest.importorskip("scaffoldmaker")
    from solver_service.anatomy.four_chamber_fit import (
        FLOOR_MARGIN,
        LAYOUT_TWIST,
        QUALITY_FLOOR,
        fit_layout,
        layout_start,
    )
    from solver_service.anatomy.scaffold_target import four_chamber_target

    tg = four_chamber_target()
    start = layout_start(tg, twist=LAYOUT_TWIST[0], twist_height=LAYOUT_TWIST[1])
    r = fit_layout(tg, start, iterations=10)
    assert len(r.rms) - 1 == 10, r.summary()
    assert float(np.min(r.quality.min_scaled_jacobian)) >= QUALITY_FLOOR + FLOOR_MARGIN - 1e-12
    assert np.all(np.diff(r.rms) <= 1e-9), r.rms
    assert r.rms[-1] < r.rms[8] - 1e-3, r.summary()  # it goes on past 8 (measured -0.008 mm)


def test_sliding_update_minimises_the_mixed_point_to_plane_term():
    """The sliding update is the minimiser of its objective: on a random problem (12 nodes, 40
    rows, 10 of them point-to-point two-way rows, two fixed dofs) the finite-difference gradient of
    J(d) = sum_plane [s (n.(w d - r))^2 + (1 - s)|w d - r|^2] + sum_other |w d - r|^2 + mu |L d|^2
    vanishes at the returned update on every free dof (to 1e-6 of the gradient's size at d = 0:
    central differences on a quadratic are exact up to round-off), the fixed dofs stay 0, and at
    s -> 0 it is the per-component point-to-point update."""
    from shared.modelling.surface_fit import _sliding_update

    rng = np.random.default_rng(3)
    N, S = 12, 40
    W = rng.random((S, N)) * (rng.random((S, N)) < 0.3)
    R = rng.normal(size=(S, 3))
    plane = np.arange(S) < 30
    Lm = rng.normal(size=(N, N))
    mu = 0.1
    A = W.T @ W + mu * Lm.T @ Lm
    fixed = np.zeros((N, 3), dtype=bool)
    fixed[2, 1] = fixed[7, 2] = True
    s = 0.7

    def J(d):
        E = W @ d - R
        n = R / np.linalg.norm(R, axis=1)[:, None]
        along = np.einsum("ij,ij->i", n, E)
        full = np.einsum("ij,ij->i", E, E)
        return float(
            np.sum(np.where(plane, s * along**2 + (1 - s) * full, full)) + mu * np.sum((Lm @ d) ** 2)
        )

    def grad(d, h=1e-5):
        g = np.zeros_like(d)
        for i in range(N):
            for c in range(3):
                e = np.zeros_like(d)
                e[i, c] = h
                g[i, c] = (J(d + e) - J(d - e)) / (2 * h)
        return g

    d = _sliding_update(W, R, plane, s, A, fixed)
    assert np.all(d[fixed] == 0.0)
    g0 = np.abs(grad(np.zeros((N, 3)))[~fixed]).max()
    assert np.abs(grad(d)[~fixed]).max() < 1e-6 * g0
    d0 = _sliding_update(W, R, plane, 1e-12, A, fixed)
    ref = np.zeros((N, 3))
    rhs = W.T @ R
    for c in range(3):
        free = ~fixed[:, c]
        ref[free, c] = np.linalg.solve(A[np.ix_(free, free)], rhs[free, c])
    np.testing.assert_allclose(d0, ref, atol=1e-9 * np.abs(ref).max())
