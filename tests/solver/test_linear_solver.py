"""Linear-solver backends on real Newton tangents, and reuse of the symbolic analysis."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from solver_service import land
from solver_service.mechanics.linear_solver import LinearSolver, available_backends
from solver_service.mechanics.problem import evaluate
from solver_service.simulate import build

SPARSE = [b for b in ("superlu", "pardiso", "mumps", "umfpack") if b in available_backends()]
REUSING = [b for b in ("mumps", "umfpack") if b in available_backends()]


@pytest.fixture(scope="module")
def tangents():
    """Two tangents of one pattern (reference state and one damped Newton update further)
    of a small Land P1 beam (mixed u–p, follower pressure: non-symmetric, indefinite)."""
    pr = build(land.problem1(nx=2, ny=1, nz=1)).problem
    ev0 = evaluate(pr, np.zeros(pr.n_dofs), 1.0)
    K0, b0 = ev0.tangent, -ev0.residual[pr.dofmap.free]
    x1 = np.zeros(pr.n_dofs)
    x1[pr.dofmap.free] = 0.5 * np.linalg.solve(K0.toarray(), b0)
    ev1 = evaluate(pr, x1, 1.0)
    K1, b1 = ev1.tangent, -ev1.residual[pr.dofmap.free]
    assert K1.indptr is K0.indptr  # the dofmap's one pattern, as Newton sees it
    assert abs(K1 - K0).max() > 1e-3 * abs(K0).max()  # genuinely different values
    return K0, b0, K1, b1


@pytest.mark.parametrize("backend", ["dense", *SPARSE, "auto"])
def test_backends_agree_with_dense_lapack(tangents, backend):
    _, _, K, b = tangents
    ref = np.linalg.solve(K.toarray(), b)
    x = LinearSolver(backend).solve(K, b)
    # cond(K) ~ 1e6 here; every backend pivots, so agreement is ~cond·eps
    assert np.linalg.norm(x - ref) <= 1e-8 * np.linalg.norm(ref)


@pytest.mark.parametrize("backend", REUSING)
def test_reused_analysis_gives_the_fresh_solution(tangents, backend):
    K0, b0, K1, b1 = tangents
    s = LinearSolver(backend)
    s.solve(K0, b0)
    x_reused = s.solve(K1, b1)
    x_fresh = LinearSolver(backend, reuse=False).solve(K1, b1)
    assert (s.calls, s.analyses) == (2, 1)
    assert np.linalg.norm(x_reused - x_fresh) <= 1e-10 * np.linalg.norm(x_fresh)
    # a different pattern (an extra entry) must start a new analysis, not reuse a wrong one
    K2 = (K1 + sp.csr_matrix(([1e-3], ([0], [K1.shape[0] - 1])), shape=K1.shape)).tocsr()
    x2 = s.solve(K2, b1)
    assert s.analyses == 2
    assert np.linalg.norm(K2 @ x2 - b1) <= 1e-9 * np.linalg.norm(b1)


@pytest.mark.parametrize("backend", ["dense", *SPARSE])
def test_singular_matrix_raises_runtime_error(backend):
    K = sp.csr_matrix(np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0], [0.0, 0.0, 1.0]]))
    with pytest.raises(RuntimeError):
        LinearSolver(backend).solve(K, np.ones(3))


def test_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="unknown linear solver"):
        LinearSolver("cholmod")


@pytest.mark.parametrize("backend", ["dense", *SPARSE])
def test_one_factor_many_right_hand_sides(tangents, backend):
    """factorise once, back_solve a block (n, 3) and a vector: the API the 3D-0D coupling uses."""
    K0, b0, _, b1 = tangents
    s = LinearSolver(backend)
    s.factorise(K0)
    B = np.column_stack([b0, b1, K0 @ np.ones(K0.shape[0])])
    X = s.back_solve(B)
    x = s.back_solve(b1)
    ref = np.linalg.solve(K0.toarray(), B)
    # cond(K) ~ 1e6 (see above): agreement ~cond·eps per column
    assert np.linalg.norm(X - ref) <= 1e-8 * np.linalg.norm(ref)
    assert np.linalg.norm(x - ref[:, 1]) <= 1e-8 * np.linalg.norm(ref[:, 1])
    assert X.shape == B.shape and x.shape == b1.shape
    assert (s.factorisations, s.back_solves, s.calls) == (1, 4, 0)


def test_back_solve_without_factor_raises():
    with pytest.raises(RuntimeError, match="factorise"):
        LinearSolver("dense").back_solve(np.ones(3))


@pytest.mark.parametrize("backend", ["dense", *SPARSE])
def test_krylov_with_an_old_factor_solves_the_new_matrix(tangents, backend):
    """GMRES on K1 preconditioned by the factor of K0 reaches the true-residual tolerance
    in a few iterations; a factor of K1 itself needs at most 2 (round-off only)."""
    K0, _, K1, b1 = tangents
    s = LinearSolver(backend)
    s.factorise(K0)
    res = s.krylov(K1, b1, rtol=1e-10, maxiter=40)
    assert res.converged and res.relative_residual <= 2e-10
    assert np.linalg.norm(K1 @ res.x - b1) <= 1e-10 * np.linalg.norm(b1)
    assert 1 <= res.iterations <= 40 and s.krylov_iterations == res.iterations
    assert s.factorisations == 1  # Krylov never refactorises by itself
    s.factorise(K1)
    assert s.krylov(K1, b1, rtol=1e-10).iterations <= 2


def test_krylov_reports_failure_when_the_cycle_is_too_short(tangents):
    """maxiter=1 with the factor of another matrix cannot reach 1e-12: converged is False
    (judged on the true residual), which is what tells Newton to refactorise."""
    K0, _, K1, b1 = tangents
    s = LinearSolver("dense")
    s.factorise(K0)
    res = s.krylov(K1, b1, rtol=1e-12, maxiter=1)
    assert not res.converged and res.relative_residual > 1e-12


def test_named_backend_that_is_not_installed_is_an_error(monkeypatch):
    import solver_service.mechanics.linear_solver as ls

    monkeypatch.setattr(ls, "available_backends", lambda only=None: ["dense", "superlu"])
    with pytest.raises(ls.BackendUnavailable, match=r"'mumps' is not installed here; installed: dense, s"):
        LinearSolver("mumps")
    assert LinearSolver("auto")._pick(5000) == "superlu"  # auto still falls back


def test_request_naming_a_missing_backend_fails_validation(monkeypatch):
    import solver_service.mechanics.linear_solver as ls
    from shared.documents.errors import DocumentError
    from shared.documents.simulation_request import SimulationRequest
    from solver_service.simulate import validate_request

    monkeypatch.setattr(ls, "available_backends", lambda: ["dense", "superlu"])
    d = land.problem1(nx=1, ny=1, nz=1).to_dict()
    d["solver"] = {"linear_solver": "pardiso"}
    with pytest.raises(DocumentError) as err:
        validate_request(SimulationRequest.from_dict(d))
    assert err.value.path == "solver.linear_solver" and "installed: dense, superlu" in str(err.value)
