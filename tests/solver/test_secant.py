"""The secant strategy (newton.py): its multisecant memory, kept across solves, on exact
linear problems, and its refactorisation rules.

A linear residual R(x) = K x − b with a "factor" of another matrix P stands for a tangent
that drifted from the one factorised: every correction is exact arithmetic on small dense
matrices, so the secant equations and the GMRES-like termination can be checked to
round-off (newton.evaluate replaced, as in test_newton.py).
"""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp

from solver_service.mechanics import newton
from solver_service.mechanics.linear_solver import LinearSolver
from solver_service.mechanics.problem import Evaluation

N = 12


def _matrices(seed: int = 0):
    """K symmetric positive definite (cond ~ 10), P = K plus a diagonal drift of 30 %."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((N, N))
    K = A @ A.T / N + np.eye(N)
    P = K + 0.3 * np.diag(rng.random(N)) * np.abs(np.diag(K))
    return K, P, rng


def _linear_problem(monkeypatch, K, P, b_of):
    """R(x; λ) = K x − b_of(λ); its tangent is reported as P (the drifted factor)."""

    def evaluate(problem, x, lam, with_tangent=True):
        return Evaluation(K @ x - b_of(lam), sp.csr_matrix(P) if with_tangent else None, np.ones(1), 0.0)

    monkeypatch.setattr(newton, "evaluate", evaluate)
    dofmap = SimpleNamespace(
        free=np.ones(N, dtype=bool), expand=lambda x: x, step=lambda x, dx, alpha=1.0: x + alpha * dx
    )
    return SimpleNamespace(dofmap=dofmap)


def test_corrected_inverse_satisfies_the_secant_equations():
    """H ΔR_j = ΔX_j for every stored pair, to round-off, and H = P⁻¹ with no pairs."""
    K, P, rng = _matrices()
    s = LinearSolver("dense")
    s.factorise(sp.csr_matrix(P))
    mem = newton.SecantMemory(window=20)
    mem.reset(s.factorisations)
    b = rng.standard_normal(N)
    v = rng.standard_normal(N)
    assert np.allclose(mem.apply_inverse(v, s.back_solve), np.linalg.solve(P, v), rtol=1e-13, atol=0)
    xs = [rng.standard_normal(N) for _ in range(7)]
    for x in xs:
        mem.add(x, s.back_solve(-(K @ x - b)))
    assert mem.size == 6
    for x0, x1 in itertools.pairwise(xs):
        dX, dR = x1 - x0, K @ (x1 - x0)
        err = np.abs(mem.apply_inverse(dR, s.back_solve) - dX).max()
        assert err < 1e-13 * np.abs(dX).max()
    # a full memory (N independent pairs) is the exact inverse of K
    mem = newton.SecantMemory(window=N)
    mem.reset(s.factorisations)
    for x in [rng.standard_normal(N) for _ in range(N + 1)]:
        mem.add(x, s.back_solve(-(K @ x - b)))
    assert mem.size == N
    assert np.allclose(mem.apply_inverse(v, s.back_solve), np.linalg.solve(K, v), rtol=1e-9, atol=0)


def test_window_drops_the_oldest_pairs():
    K, P, rng = _matrices(1)
    s = LinearSolver("dense")
    s.factorise(sp.csr_matrix(P))
    mem = newton.SecantMemory(window=3)
    mem.reset(s.factorisations)
    xs = [rng.standard_normal(N) for _ in range(6)]
    for x in xs:
        mem.add(x, s.back_solve(-(K @ x)))
    assert mem.size == 3
    dX, dR = xs[-1] - xs[-2], K @ (xs[-1] - xs[-2])  # the newest pair is kept ...
    assert np.abs(mem.apply_inverse(dR, s.back_solve) - dX).max() < 1e-13 * np.abs(dX).max()
    dX, dR = xs[1] - xs[0], K @ (xs[1] - xs[0])  # ... the oldest is gone
    assert np.abs(mem.apply_inverse(dR, s.back_solve) - dX).max() > 1e-3 * np.abs(dX).max()


@pytest.mark.parametrize("finish", [0.0, 1e3])
def test_secant_solves_a_linear_problem_like_gmres_with_one_factor(monkeypatch, finish):
    """With every pair kept, the secant iteration on a linear problem ends in at most N + 1
    corrections (Anderson type II is GMRES on P⁻¹K, Walker & Ni 2011), far fewer than
    modified Newton with the same factor; the solution is K⁻¹ b to the tolerance."""
    K, P, rng = _matrices(2)
    b = rng.standard_normal(N)
    problem = _linear_problem(monkeypatch, K, P, lambda lam: lam * b)
    exact = np.linalg.solve(K, b)
    iterations = {}
    for strategy in ("modified-newton", "secant"):
        s = LinearSolver("dense")
        opts = newton.NewtonOptions(
            strategy=strategy,
            rtol=1e-12,
            atol=1e-14,
            max_iterations=200,
            refactor_rate=0.999,
            secant_window=50,
            secant_finish=finish,
        )
        res = newton.solve(problem, np.zeros(N), 1.0, s, opts, scale=float(np.linalg.norm(b)))
        assert res.converged, (strategy, res.reason)
        assert s.factorisations == 1 and res.refactor_reasons == ["no factor of this size"]
        # ‖x − x*‖ ≤ ‖K⁻¹‖ ‖R‖ ≤ ‖K⁻¹‖ rtol ‖b‖ (‖K⁻¹‖ ≤ 1 here: K = A Aᵀ/N + I)
        assert np.abs(res.x - exact).max() <= 1e-12 * np.linalg.norm(b)
        iterations[strategy] = res.iterations
    assert iterations["secant"] <= N + 1 < iterations["modified-newton"]


def test_memory_kept_across_solves_shortens_the_next_solve(monkeypatch):
    """Pairs of one load (b₁) are valid for the next (b₂): the Jacobian is the same, so the
    second solve with the kept memory needs fewer corrections than one restarted."""
    K, P, rng = _matrices(3)
    b1, b2 = rng.standard_normal(N), rng.standard_normal(N)
    problem = _linear_problem(monkeypatch, K, P, lambda lam: b1 if lam == 1.0 else b2)
    counts = {}
    for keep in (True, False):
        s = LinearSolver("dense")
        opts = newton.NewtonOptions(
            strategy="secant",
            rtol=1e-10,
            atol=1e-14,
            max_iterations=100,
            secant_window=50,
            secant_finish=0.0,
            secant_keep=keep,
        )
        first = newton.solve(problem, np.zeros(N), 1.0, s, opts, scale=1.0)
        second = newton.solve(problem, first.x, 2.0, s, opts, scale=1.0)
        assert first.converged and second.converged
        assert np.abs(second.x - np.linalg.solve(K, b2)).max() < 1e-9
        assert s.factorisations == 1  # the factor (and, kept, the memory) carried over
        counts[keep] = second.iterations
    assert counts[True] < counts[False]


def test_finishing_correction_lands_far_below_the_target(monkeypatch):
    """The finishing Newton-Krylov correction (GMRES with the true tangent to 1e-3 of the
    target) ends a linear solve ~1e3 below the target, where the plain secant iteration
    stops just under it."""
    K, P, rng = _matrices(4)
    b = rng.standard_normal(N)
    problem = _linear_problem(monkeypatch, K, P, lambda lam: b)

    # the true tangent K for the Krylov solve; the factor of P is made before the solve
    def evaluate(pr, x, lam, with_tangent=True):
        return Evaluation(K @ x - b, sp.csr_matrix(K) if with_tangent else None, np.ones(1), 0.0)

    monkeypatch.setattr(newton, "evaluate", evaluate)
    ends = {}
    for finish in (0.0, 1e3):
        s = LinearSolver("dense")
        s.factorise(sp.csr_matrix(P))
        opts = newton.NewtonOptions(strategy="secant", rtol=1e-8, max_iterations=100, secant_finish=finish)
        res = newton.solve(problem, np.zeros(N), 1.0, s, opts, scale=1.0)
        assert res.converged and s.factorisations == 1
        ends[finish] = res.residuals[-1] / 1e-8
    assert 1e-3 < ends[0.0] <= 1.0
    assert ends[1e3] <= 2e-3


def test_renewal_refactorises_when_the_tangent_drifts(monkeypatch):
    """A sequence of solves whose Jacobian drifts from the factor (K_k = K + k D): the
    iteration counts grow until one solve costs more than the average since the
    factorisation, and the next solve refactorises ('renewal'), not every solve."""
    K, P, rng = _matrices(5)
    D = 0.15 * np.diag(rng.random(N)) * np.abs(np.diag(K))
    b = rng.standard_normal(N)
    state = {"k": 0}

    def evaluate(pr, x, lam, with_tangent=True):
        Kk = K + state["k"] * D
        return Evaluation(Kk @ x - lam * b, sp.csr_matrix(Kk) if with_tangent else None, np.ones(1), 0.0)

    problem = _linear_problem(monkeypatch, K, P, lambda lam: lam * b)
    monkeypatch.setattr(newton, "evaluate", evaluate)
    s = LinearSolver("dense")
    opts = newton.NewtonOptions(
        strategy="secant",
        rtol=1e-10,
        max_iterations=100,
        secant_window=4,
        secant_finish=0.0,
        secant_factor_cost=20,
    )
    x = np.zeros(N)
    reasons = []
    for k in range(12):
        state["k"] = k
        res = newton.solve(problem, x, 1.0 + 0.1 * k, s, opts, scale=1.0)
        assert res.converged
        assert np.abs(res.x - np.linalg.solve(K + k * D, (1.0 + 0.1 * k) * b)).max() < 1e-8
        x = res.x
        reasons += res.refactor_reasons
    assert reasons[0] == "no factor of this size"
    assert any("renewal" in why for why in reasons)
    assert 2 <= s.factorisations <= 4  # measured: 2 (the first, and one renewal after 6 solves)


def test_the_memorys_correction_is_the_least_squares_one_and_truncates_parallel_pairs():
    """SecantMemory.correct by the Gram matrix of ΔF: dx = f − (ΔX + ΔF) γ with γ the
    least-squares solution of ΔF γ ≈ f (numpy's lstsq by SVD: equal to 1e-10 relative for
    singular values down to 1e-3 of the largest, where the normal equations lose
    κ² eps ≈ 1e-10); a pair parallel to another to 1e-9 (a singular value ~1e-9 of the
    largest, below RCOND 1e-6) is truncated: the correction stays the size of the well-posed one."""
    rng = np.random.default_rng(5)
    n, m = 400, 8
    mem = newton.SecantMemory(window=m)
    mem.reset(0)
    for _ in range(m + 1):
        mem.add(rng.standard_normal(n), rng.standard_normal(n))
    dF, dX = np.array(mem.dF).T, np.array(mem.dX).T
    sv = np.linalg.svd(dF, compute_uv=False)
    assert sv[-1] / sv[0] > 1e-3
    f = rng.standard_normal(n)
    gamma = np.linalg.lstsq(dF, f, rcond=None)[0]
    want = f - (dX + dF) @ gamma
    assert np.linalg.norm(mem.correct(f) - want) <= 1e-10 * np.linalg.norm(want)
    # a duplicate pair, off by 1e-9: without truncation γ would carry a 1e9-amplified component
    mem.dF.append(mem.dF[-1] + 1e-9 * rng.standard_normal(n))
    mem.dX.append(mem.dX[-1] + rng.standard_normal(n))
    mem._op = None
    sv = np.linalg.svd(np.array(mem.dF).T, compute_uv=False)
    assert sv[-1] / sv[0] < 1e-8
    got = mem.correct(f)
    assert np.all(np.isfinite(got)) and np.linalg.norm(got) <= 10.0 * np.linalg.norm(want)
    # off by 1e-7 instead: σ/σ₀ ~ 1e-7 is below RCOND but its Gram eigenvalue (~1e-14 λ_max)
    # stands clear of the eigensolver's noise (~m eps λ_max ≈ 2e-15), so only the threshold,
    # not the sign of round-off, decides that it is dropped
    mem.dF[-1] = mem.dF[-2] + 1e-7 * rng.standard_normal(n)
    mem._op = None
    sv = np.linalg.svd(np.array(mem.dF).T, compute_uv=False)
    assert 1e-8 < sv[-1] / sv[0] < 1e-6
    got = mem.correct(f)
    assert np.all(np.isfinite(got)) and np.linalg.norm(got) <= 10.0 * np.linalg.norm(want)
