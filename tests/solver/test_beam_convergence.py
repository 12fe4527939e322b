"""Land P1 (bending beam) on meshes graded towards the clamp, and the inf-sup check.

The slow convergence of P1 on uniform meshes (tip z +0.018 / +0.0097 mm at 8x2x2 / 24x6x6
against the peer's 4.1706, verification-benchmarks.md §4.4) is the clamped-end singularity,
not the pressure space: see the README, "Land problem 1 convergence", and
``benchmarks/beam_convergence.py``. These tests pin the graded mesh and the fixed result.
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.numerics.geometry import at_reference_points
from shared.templates import beam
from shared.templates.beam import graded_nodes
from solver_service import land
from solver_service.fem.inf_sup import inf_sup
from solver_service.mechanics.constraints import Constraint, dirichlet
from solver_service.simulate import run_simulation

PEER = 4.170553  # fenicsx-pulse Q2/Q1 60x6x6 (verification-benchmarks.md §4.2)
# The target: within 0.003 mm of the peer's finest value. The peer itself moved by
# -0.0029 mm between its last two meshes, and our own graded limit is ~4.1687 (16x1x4).
TARGET = 0.003


def test_graded_beam_is_affine_in_every_element():
    # The graded x nodes enter through element scale factors (Delta p): each element must
    # still be the exact box x_i + xi (x_{i+1} - x_i); a node-averaged scale would bend it.
    mesh = beam(nx=4, ny=1, nz=2, grading=3.0)
    xn = graded_nodes(4, 10.0, 3.0)
    assert xn == pytest.approx([0.0, 10 / 64, 80 / 64, 270 / 64, 10.0])
    rng = np.random.default_rng(0)
    xi = rng.random((7, 3))
    X, Jac = at_reference_points(mesh.element_values(), xi)
    grid = np.array([[e % 4, 0, e // 4] for e in range(mesh.n_elements)])  # i fastest, then k
    h = np.diff(xn)[grid[:, 0]]
    expect_x = xn[grid[:, 0]][:, None] + xi[None, :, 0] * h[:, None]
    assert np.abs(X[..., 0] - expect_x).max() < 1e-12
    assert np.abs(X[..., 2] - (0.5 * grid[:, 2][:, None] + 0.5 * xi[None, :, 2])).max() < 1e-12
    assert np.abs(Jac[..., 0, 0] - h[:, None]).max() < 1e-12
    assert np.abs(Jac[..., 0, 1:]).max() < 1e-12


def test_grading_below_one_is_refused():
    with pytest.raises(ValueError, match="grading"):
        beam(nx=2, grading=0.5)


def test_inf_sup_sees_the_spurious_constant_pressure_of_an_enclosed_element():
    # Known answer: with u = 0 on the whole boundary, ∫ div u = ∮ u·n = 0, so the constant
    # pressure is invisible to every u (β = 0, to round-off: β² ~ 1e-17); the next modes are not.
    mesh = beam(length=1.0, width=1.0, height=1.0, nx=1, ny=1, nz=1)
    fixed, _ = dirichlet(mesh, [Constraint(face_set=f) for f in ("x0", "x1", "y0", "y1", "z0", "z1")])
    r = inf_sup(mesh, fixed)
    assert (r.n_u, r.n_p) == (24, 8)  # only the eight d123 cross-derivatives stay free
    assert r.beta < 1e-6
    assert r.eigenvalues[1] > 0.1


def test_inf_sup_of_the_continuous_trilinear_pressure_on_a_clamped_cube():
    # Measured β_h = 1.050 / 0.770 / 0.744 / 0.726 at n = 1..4 (bounded: stable), while the
    # discontinuous trilinear pressure falls 1.050 / 0.514 / 0.405 / 0.326 (benchmark).
    mesh = beam(length=1.0, width=1.0, height=1.0, nx=2, ny=2, nz=2)
    fixed, _ = dirichlet(mesh, [Constraint(face_set="x0")])
    assert inf_sup(mesh, fixed, "continuous").beta == pytest.approx(0.77026, abs=1e-4)


def test_problem1_on_four_graded_elements_lands_near_the_peer():
    # 4x1x2 graded (750 DOFs, ~1-2 s): 4.16829 mm, error -0.0023 against the peer; the same
    # mesh uniform gives 4.18172 (+0.011), the old default 8x2x2 uniform 4.18835 (+0.018).
    sol = run_simulation(land.problem1(4, 1, 2))
    assert sol.converged
    z = sol.probes["tip"][-1, 2]
    assert abs(z - PEER) < TARGET
    assert z == pytest.approx(4.168292, abs=2e-5)  # regression pin (value measured here)


@pytest.mark.benchmark
def test_problem1_default_within_target_and_graded_sequence_converged():
    sol = run_simulation(land.problem1())
    assert sol.converged
    z = sol.probes["tip"][-1, 2]
    assert abs(z - PEER) < TARGET
    # x refinement at graded g = 3 no longer moves the tip (16x1x4: 4.16870, measured)
    finer = run_simulation(land.problem1(16, 1, 4)).probes["tip"][-1, 2]
    assert abs(finer - z) < 1e-3
    # the uniform mesh of the same size is the defect this fixes
    uniform = run_simulation(land.problem1(8, 1, 2, grading=1.0)).probes["tip"][-1, 2]
    assert uniform - PEER > 0.01
