"""The fibrous annulus: a hoop spring along the cavity's rim (issue 24).

Checked (solver_service/mechanics/annulus.py):
- **closed form**: a uniform in-plane scaling of the human LV's base ring by ``1 + ε`` stretches
  every rim point by exactly ``λ = 1 + ε`` (the rim is flat, so its tangent lies in the plane
  the scaling stretches), so the energy is ``½ k ε² L`` with ``L`` the reference rim length
  for ε > 0, and zero for ε < 0 (tension only: the ring is slack when contracted); the
  rim length itself is that of the 6-element Hermite circle, ``2π r`` to 2e-3;
- **rigid motions are free**: a finite rotation and translation of the whole mesh gives zero
  energy and force (to round-off, 1e-10 of the force of a 1 % stretch);
- **tangent**: the force matches central differences of the energy, and the stiffness central
  differences of the force, at a random deformed state (relative 1e-7: smooth, h = 1e-5 mm);
- **assembly**: ``evaluate`` adds the ring's residual and tangent in both kernels, through the
  DOF map (the sliding base's held dofs and the collapsed apex as for the volume terms), and the
  assembled CSR tangent matches central differences of the assembled residual;
- the request block: written only when chosen, bad input refused with its field path.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from shared.documents.beat_request import BeatChoices, build_beat_request
from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from shared.templates.lv_ellipsoid import lv_ellipsoid
from solver_service.fem.space import build_space
from solver_service.mechanics.annulus import add_annuli, annulus, hoop_force
from solver_service.mechanics.problem import evaluate
from solver_service.mechanics.setup import build

K_MN = 30_000.0  # 30 N in kPa·mm² (mN)


def _ring():
    mesh = lv_ellipsoid(6, 3, 1, size="human")
    X = build_space(mesh, 4).X
    return mesh, annulus(mesh.elements, mesh.face_sets["endocardium"], X, K_MN)


def test_a_uniform_radial_stretch_costs_half_k_eps_squared_times_the_length():
    mesh, ring = _ring()
    r = float(np.mean(np.linalg.norm(mesh.node_positions[mesh.node_sets["base"]][:, :2], axis=1)))
    base = mesh.node_positions[mesh.node_sets["base"]]
    endo_r = float(np.min(np.linalg.norm(base[:, :2], axis=1)))  # the endocardial rim's radius
    assert r > endo_r
    # the 6-element cubic Hermite circle is 1.6e-3 short of the true one (its nodal derivatives
    # are the circle's): the rim is that curve, not the circle
    assert abs(ring.length - 2 * np.pi * endo_r) <= 2e-3 * ring.length
    for eps in (0.05, 0.3):
        S = np.diag([1 + eps, 1 + eps, 1.0])
        u = ring.X @ (S - np.eye(3)).T  # the scaling's element values (a linear map: all slots)
        energy, f, _ = hoop_force(ring, u)
        want = 0.5 * K_MN * eps**2 * ring.length
        assert abs(energy - want) <= 1e-12 * want
        # the ring's virtual work along the scaling's own rate is dΠ/dε = k ε L
        assert abs(np.sum(f * (ring.X @ (S - np.eye(3)).T)) / eps - K_MN * eps * ring.length) <= (
            1e-10 * K_MN * abs(eps) * ring.length
        )


def test_a_contracting_ring_is_slack():
    """Collagen buckles in compression: a uniform contraction costs nothing, and a ring stretched
    on one side only and shortened on the other is loaded only where it is stretched."""
    _, ring = _ring()
    for eps in (-0.01, -0.2):
        u = eps * ring.X * np.array([1.0, 1.0, 0.0])
        energy, f, K = hoop_force(ring, u, tangent=True)
        assert energy == 0.0 and not f.any() and not K.any()
    u = 0.1 * ring.X * np.array([1.0, 0.0, 0.0])  # stretch along x: the rim's ends at ±y barely
    _, f, _ = hoop_force(ring, u)
    lam = np.linalg.norm(ring.dphi @ (ring.X + u), axis=-1) / ring.speed
    assert (lam > 1).any() and np.isclose(lam.min(), 1.0, atol=1e-3)
    assert np.abs(f).max() > 0.0


def test_a_rigid_motion_is_free_of_energy_and_force():
    _, ring = _ring()
    R = Rotation.from_rotvec([0.3, -0.7, 1.1]).as_matrix()
    u = ring.X @ (R - np.eye(3)).T
    u[:, 0::8, :] += np.array([4.0, -2.0, 7.0])  # slot 0 of each local node: the positions
    energy, f, _ = hoop_force(ring, u)
    _, f1, _ = hoop_force(ring, 0.01 * ring.X * np.array([1.0, 1.0, 0.0]))  # a 1 % stretch
    assert energy <= 1e-18 * K_MN * ring.length
    assert np.abs(f).max() <= 1e-10 * np.abs(f1).max()


def test_force_and_stiffness_match_central_differences():
    _, ring = _ring()
    rng = np.random.default_rng(3)
    u = 0.1 * ring.X * rng.normal(size=(1, 1, 3)) + 0.5 * rng.normal(size=ring.X.shape)
    lam = np.linalg.norm(ring.dphi @ (ring.X + u), axis=-1) / ring.speed
    # taut and slack points both, none within the differences' reach of the step at λ = 1
    assert (lam > 1.01).any() and (lam < 0.99).any() and np.abs(lam - 1).min() > 1e-3
    _, f, K = hoop_force(ring, u, tangent=True)
    h = 1e-5
    dirs = rng.normal(size=(4, *u.shape))
    for d in dirs:
        ep, fp, _ = hoop_force(ring, u + h * d)
        em, fm, _ = hoop_force(ring, u - h * d)
        assert abs((ep - em) / (2 * h) - np.sum(f * d)) <= 1e-7 * np.abs(f).max() * np.abs(d).sum()
        Kd = np.einsum("maibj,mbj->mai", K, d)
        assert np.abs((fp - fm) / (2 * h) - Kd).max() <= 1e-7 * np.abs(Kd).max()
    # symmetric (a potential's Hessian)
    m = K.shape[0]
    Kf = K.reshape(m, 192, 192)
    assert np.abs(Kf - np.swapaxes(Kf, 1, 2)).max() <= 1e-12 * np.abs(Kf).max()


def _problem(**kw):
    mesh = lv_ellipsoid(4, 2, 1, size="human")
    req = build_beat_request(mesh, BeatChoices(valve_plane="sliding", **kw))
    return build(SimulationRequest.from_dict(req)).problem


def mesh_parameters(problem):
    """The reference global parameters (P, 3) of the 4x2x1 LV of :func:`_problem`."""
    return lv_ellipsoid(4, 2, 1, size="human").parameters


def _ring_residual(problem, x):
    R = np.zeros(problem.n_dofs)
    add_annuli(problem.annuli, problem.dofmap, x, R, None)
    return R


@pytest.mark.parametrize("kernel", ["compiled", "reference"])
def test_evaluate_adds_the_ring_and_its_assembled_tangent_matches_differences(kernel):
    problem = _problem(annulus_stiffness_n=30.0)
    assert len(problem.annuli) == 1 and problem.annuli[0].stiffness == K_MN
    problem.kernel = kernel
    dm = problem.dofmap
    rng = np.random.default_rng(7)
    x = np.zeros(problem.n_dofs)
    # a mild deformed state: a random linear map of the parameters (positions and derivatives),
    # the held dofs left at zero; the wall's terms stay of the ring's size
    u_free = np.flatnonzero(dm.free[: dm.n_u])
    A = 0.05 * rng.normal(size=(3, 3))
    x[u_free] = (mesh_parameters(problem) @ A.T).reshape(-1)[u_free]
    with_ring = evaluate(problem, x, 0.0)
    R, Kt = with_ring.residual.copy(), with_ring.tangent.toarray()
    rings, problem.annuli = problem.annuli, []
    without = evaluate(problem, x, 0.0)
    problem.annuli = rings
    R -= without.residual
    Kt -= without.tangent.toarray()
    assert np.abs(R[dm.free]).max() > 0.1 * np.abs(R).max() > 0.0  # felt by the free unknowns
    # the difference is the ring's own assembled term (the residual's other terms cancel to
    # their rounding: the residual may be single precision, factor4's kernels)
    own = _ring_residual(problem, x)
    assert np.abs(R - own).max() <= 1e-6 * np.abs(with_ring.residual).max()
    # its tangent: central differences of the ring's own assembled residual (double precision)
    h = 1e-5
    free = np.flatnonzero(dm.free)
    red = dm.reduced[free]
    on_ring = u_free[np.abs(Kt[:, dm.reduced[u_free]]).max(axis=0) > 0.0]  # the rim's unknowns
    assert on_ring.size >= 6
    for j in rng.choice(on_ring, size=6, replace=False):
        e = np.zeros_like(x)
        e[j] = h
        dR = (_ring_residual(problem, x + e) - _ring_residual(problem, x - e)) / (2 * h)
        col = Kt[red, dm.reduced[j]]
        assert np.abs(dR[free] - col).max() <= 1e-6 * np.abs(col).max()


def test_the_request_block_is_written_only_when_chosen_and_checked():
    mesh = lv_ellipsoid(4, 2, 1, size="human")
    off = build_beat_request(mesh, BeatChoices())
    assert "annulus" not in off["beat"]  # older requests keep their digest
    assert build(SimulationRequest.from_dict(off)).problem.annuli == []
    on = build_beat_request(mesh, BeatChoices(annulus_stiffness_n=20.0))
    assert on["beat"]["annulus"] == {"stiffness_n": 20.0}
    for bad, path in [
        ("stiff", "beat.annulus"),
        ({}, "beat.annulus.stiffness_n"),
        ({"stiffness_n": -1.0}, "beat.annulus.stiffness_n"),
        ({"stiffness_n": 0.0}, "beat.annulus.stiffness_n"),
        ({"stiffness_n": 5000.0}, "beat.annulus.stiffness_n"),
        ({"stiffness_n": 10.0, "radius": 3}, "beat.annulus"),
    ]:
        doc = build_beat_request(mesh, BeatChoices())
        doc["beat"]["annulus"] = bad
        with pytest.raises(DocumentError) as e:
            SimulationRequest.from_dict(doc)
        assert e.value.path.startswith(path), (bad, e.value.path)
