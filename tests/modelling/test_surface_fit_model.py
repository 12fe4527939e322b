"""The surface fitter's model (shared.modelling.fit_jacobian): the derivation's own Jacobian,
the corner-weight model, the block update and the far-sample terms."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.modelling.fit_jacobian import (
    block_update,
    colouring,
    corner_jacobian,
    data_metrics,
    sample_jacobian,
    sample_points,
    supports,
)
from shared.modelling.surface_fit import _samples, _sliding_update, fit_to_surfaces, laplacian
from shared.numerics.topology import FACE_LOCAL_NODES
from shared.numerics.tricubic import tricubic_basis
from shared.subdivision.derive import derive, derive_hermite
from shared.subdivision.refine import regularised, subdivide
from shared.templates import template_control_mesh


def _small():
    """A coarse LV (4 x 3 x 1: 9 hexahedra, 24 nodes) and its endocardial samples (4 x 4 a face)."""
    c = template_control_mesh("lv-ellipsoid", circumferential=4, longitudinal=3)
    oc = derive_hermite(c).control  # the derivation's element numbering (oriented)
    faces = oc.face_sets["endocardium"]
    el, xi, w = _samples(faces, 4)
    corners = oc.hexes[el[:, None], FACE_LOCAL_NODES[faces[:, 1].repeat(16)]]
    return c, el, tricubic_basis(xi)[0], w, corners


def test_the_lattice_is_linear_in_the_nodes_but_the_derived_surface_is_not():
    """The subdivision (with its regularisation) is linear: an affine combination of two node sets
    gives the same combination of lattices to round-off. The derived surface is not (unit tangents,
    arc lengths, tangent-plane projections): the same combination misses by far more than
    round-off. It is positively homogeneous, so doubling the nodes doubles the surface exactly."""
    c, el, phi, _, _ = _small()
    rng = np.random.default_rng(0)
    X1, X2 = c.nodes, c.nodes + rng.normal(scale=1.0, size=c.nodes.shape)

    def lattice(X):
        return regularised(subdivide(replace(c, nodes=X), 2)).points

    mix = lattice(0.3 * X1 + 0.7 * X2) - (0.3 * lattice(X1) + 0.7 * lattice(X2))
    assert np.abs(mix).max() < 1e-12 * np.abs(X1).max()  # round-off of ~30 mm coordinates
    P = [sample_points(replace(c, nodes=X), el, phi) for X in (X1, X2, 0.3 * X1 + 0.7 * X2, 2 * X1)]
    assert np.abs(P[2] - (0.3 * P[0] + 0.7 * P[1])).max() > 1e-3  # mm: far above round-off
    np.testing.assert_allclose(P[3], 2 * P[0], rtol=0, atol=1e-12)


def test_exact_jacobian_predicts_the_samples_motion_and_the_corner_model_does_not():
    """J δ against the derived samples' displacement under h δ. A forward-difference Jacobian of
    a smooth map misses by O(h²) (the map's second-order term): the relative error falls tenfold
    from h = 1e-2 to 1e-3 and is below 1e-4 there (measured 2.4e-5). The corner weights miss the
    nodal derivatives' part of the motion: 25 % at every h."""
    c, el, phi, w, corners = _small()
    free = np.ones((c.n_nodes, 3), dtype=bool)
    sup = supports(c, el, phi, free)
    colour = colouring(sup, el.size)
    for a in range(c.n_nodes):  # one colour's supports are disjoint
        same = np.flatnonzero((colour == colour[a]) & (np.arange(c.n_nodes) != a))
        assert not any(np.intersect1d(sup[a], sup[b]).size for b in same)
    J = sample_jacobian(c, el, phi, free, sup, colour)
    Jc = corner_jacobian(corners, w, c.n_nodes)
    dX = np.random.default_rng(3).normal(size=c.nodes.shape)
    P0 = sample_points(c, el, phi)
    err = {}
    for h in (1e-2, 1e-3):
        D = sample_points(replace(c, nodes=c.nodes + h * dX), el, phi) - P0
        scale = np.abs(D).max()
        err[h] = np.abs(D - h * J.apply(dX)).max() / scale
        assert np.abs(D - h * Jc.apply(dX)).max() / scale > 0.2
    assert err[1e-3] < 1e-4 and 7 < err[1e-2] / err[1e-3] < 13, err


def test_block_update_of_the_corner_model_is_the_sliding_update():
    """The same corner-weight data term solved by the block path (:func:`block_update` with
    :func:`data_metrics`) and by :func:`_sliding_update`: the same 3N system, so the same update
    to round-off."""
    c, el, _, w, corners = _small()
    N = c.n_nodes
    rng = np.random.default_rng(5)
    R = rng.normal(size=(el.size, 3))
    Jc = corner_jacobian(corners, w, N)
    W = np.zeros((el.size, N))
    np.add.at(W, (np.repeat(np.arange(el.size), 4), corners.ravel()), w.ravel())
    LtL = laplacian(c.hexes, N).T @ laplacian(c.hexes, N)
    fixed = np.zeros((N, 3), dtype=bool)
    fixed[c.node_sets["base"], 2] = True
    A = W.T @ W
    mu = 0.1 * float(np.mean(np.diag(A)[np.diag(A) > 0]))
    A = A + mu * LtL + 1e-9 * mu * np.eye(N)
    ref = _sliding_update(W, R, np.ones(el.size, dtype=bool), 0.9, A, fixed)
    metric, vec, wpp = data_metrics(R, sliding=0.9)
    got = block_update([(Jc, metric, vec, wpp)], LtL, 0.1, fixed)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def test_far_sample_terms_give_the_gradient_of_their_objective():
    """With B = I (each sample its own node), ``Σ Bᵀ M r`` is minus half the gradient at δ = 0 of
    ``Σ w ((1 − σ)|r − δ|² + σ (n·(r − δ))²) + β Σ max(0, |r − δ| − τ)²`` (w the IRLS weights,
    held fixed): checked by central differences (step 1e-6 mm; the objective is smooth there, no
    distance sits at τ)."""
    rng = np.random.default_rng(7)
    R = rng.normal(size=(12, 3)) * rng.uniform(0.2, 3.0, size=(12, 1))
    sigma, p, tau, beta = 0.6, 4.0, 1.5, 2.0
    metric, vec, w = data_metrics(R, sliding=sigma, power=p, hinge=(tau, beta))
    d = np.linalg.norm(R, axis=1)
    np.testing.assert_allclose(w, np.maximum(1.0, d / np.sqrt(np.mean(d**2))) ** (p - 2))
    n = R / d[:, None]

    def objective(delta):
        e = R - delta
        dist = np.linalg.norm(e, axis=1)
        return float(
            np.sum(w * ((1 - sigma) * np.sum(e * e, axis=1) + sigma * np.sum(n * e, axis=1) ** 2))
            + beta * np.sum(np.maximum(0.0, dist - tau) ** 2)
        )

    h = 1e-6
    grad = np.zeros_like(R)
    for i in range(R.shape[0]):
        for c in range(3):
            e = np.zeros_like(R)
            e[i, c] = h
            grad[i, c] = (objective(e) - objective(-e)) / (2 * h)
    np.testing.assert_allclose(-0.5 * grad, vec, rtol=0, atol=1e-6)
    # the metric is the Gauss-Newton Hessian (half): symmetric, n nᵀ-weighted along each residual
    np.testing.assert_allclose(metric, np.transpose(metric, (0, 2, 1)))
    hinge_on = d > tau
    along = np.einsum("sa,sab,sb->s", n, metric, n)
    np.testing.assert_allclose(along, w + beta * hinge_on)


def test_model_options_are_checked():
    c = template_control_mesh("lv-ellipsoid", circumferential=4, longitudinal=3)
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    T = np.array([[0, 1, 2]])
    for kwargs, path in (
        ({"model": "tangent"}, "model"),
        ({"data_power": 1.5}, "data_power"),
        ({"hinge": (-1.0, 1.0)}, "hinge"),
        ({"jacobian_every": 0}, "jacobian_every"),
    ):
        with pytest.raises(DocumentError) as e:
            fit_to_surfaces(c, [("endocardium", V, T)], **kwargs)
        assert e.value.path == path


def _sphere(r: float, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A triangulated UV sphere of radius r (mm) about the origin."""
    u = np.linspace(0, np.pi, n + 1)[1:-1]
    v = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    U, W = np.meshgrid(u, v, indexing="ij")
    P = np.stack([np.sin(U) * np.cos(W), np.sin(U) * np.sin(W), np.cos(U)], -1).reshape(-1, 3)
    m, k = n - 1, 2 * n
    i, j = np.meshgrid(np.arange(m - 1), np.arange(k), indexing="ij")
    a, b = i * k + j, i * k + (j + 1) % k
    T = [np.stack([a, a + k, b], -1).reshape(-1, 3), np.stack([b, a + k, b + k], -1).reshape(-1, 3)]
    jj = np.arange(k)
    T += [np.stack([np.full(k, m * k), jj, (jj + 1) % k], 1)]
    T += [np.stack([np.full(k, m * k + 1), (m - 1) * k + (jj + 1) % k, (m - 1) * k + jj], 1)]
    return r * np.vstack([P, [[0, 0, 1], [0, 0, -1]]]), np.vstack(T)


def test_exact_model_and_hinge_updates_move_the_surface_onto_the_target():
    """One update of each new path on the coarse LV against a sphere 3 mm outside most of its
    endocardium (3.5 mm RMS): the corner model's update, the exact model's (supports, colouring,
    J, the 3N solve) and the corner model's with a hinge at 1 mm each at least halve the RMS
    (measured: to 0.34, 0.37 and 0.16 of it; 1.7 s CPU in all, 1.5 of it the exact model's J)."""
    c = _small()[0]
    V, T = _sphere(12.0)
    out = {}
    for name, kw in (
        ("corner", {}),
        ("exact", {"model": "exact"}),
        ("hinge", {"hinge": (1.0, 5.0)}),
    ):
        r = fit_to_surfaces(c, [("endocardium", V, T)], iterations=1, samples=2, **kw)
        assert r.rms[1] < 0.5 * r.rms[0], (name, r.rms)
        out[name] = r.rms[1]
    assert out["hinge"] < 0.7 * out["corner"]  # the far samples pulled harder (0.55 against 1.20 mm)


def test_local_backtracking_rings_are_options_and_keep_the_floor():
    """``local_rings`` / ``local_widen`` change which nodes the local backtracking slows and
    zeroes, not the bound: with a floor 0.005 under the coarse LV's worst element (0.824) and
    ``keep_floor``, a fit pulled onto a squat spheroid (which, left free, lowers the quality to
    0.587) ends at or above the floor with the defaults (2, 3) and with (1, 6) (measured 0.8216
    for both: on 9 hexahedra the rings cover the mesh either way), and both get closer."""
    c = _small()[0]
    V, T = _sphere(12.0)
    V = V * np.array([1.0, 1.0, 0.6])
    _, q0 = derive(c)
    floor = float(np.min(q0.min_scaled_jacobian)) - 0.005
    for rings in ((2, 3), (1, 6)):
        r = fit_to_surfaces(
            c,
            [("endocardium", V, T)],
            iterations=2,
            samples=2,
            min_scaled_jacobian=floor,
            backtrack="local",
            keep_floor=True,
            local_rings=rings[0],
            local_widen=rings[1],
        )
        assert float(np.min(r.quality.min_scaled_jacobian)) >= floor - 1e-12, rings
        assert r.rms[-1] < 0.8 * r.rms[0], (rings, r.rms)
    with pytest.raises(DocumentError) as e:
        fit_to_surfaces(c, [("endocardium", V, T)], local_rings=-1)
    assert e.value.path == "local_rings"


def test_colouring_keeps_each_colours_supports_disjoint_and_shares_colours():
    """The colouring on supports that overlap in part (a chain: node i moves samples i and i+1),
    where the coarse LV's supports (every node moves every sample) cannot tell: no two nodes of
    one colour share a sample, and the greedy rule needs two colours, not one per node."""
    n = 9
    sup = [np.array([i, i + 1]) for i in range(n)]
    colour = colouring(sup, n + 1)
    for a in range(n):
        for b in range(a + 1, n):
            if colour[a] == colour[b]:
                assert np.intersect1d(sup[a], sup[b]).size == 0, (a, b)
    assert int(colour.max()) + 1 == 2
