"""Bordered implicit 3D–0D coupling, scheme C of ``../shared/docs/physiology.md`` §3.4.

Unknowns of one time step: the body's free unknowns ``y`` (displacement parameters and the
hydrostatic pressure field of the FE model) and one pressure ``P_k`` (kPa) per coupled cavity.
Equations::

    R(y, P) = 0                      body equilibrium, P_k a follower pressure on cavity k
    g_k(y, P) = V_k(y) − V0D_k(P) = 0  cavity volume equals the 0D model's, whose implicit
                                     (backward-Euler) step with the FE pressures is inside V0D

Newton matrix (bordered tangent) and its block elimination (one factorisation of K, one
back-substitution for the residual and one per cavity)::

    [ K   B ] [dy]     [R]        B = ∂R/∂P (load vectors), G = ∂V/∂y (volume gradients),
    [ Gᵀ −D ] [dP] = − [g]        D = ∂V0D/∂P (k x k, from the 0D step)

    a = −K⁻¹R,  Z = −K⁻¹B,  (GᵀZ − D) dP = −g − Gᵀa,  dy = a + Z dP

With every valve of a chamber closed, D's row vanishes and the cavity equation is the pure
volume constraint V(y) = V_n (isovolumic phases, the cavity pressure a Lagrange multiplier).
The 0D step resolves its valve states for the given pressures (an exact active-set solve), so
a valve opening or closing during the iteration re-solves the step with the new states and D
is the Jacobian at those states.

Two bodies share this interface (:class:`~.coupled_body.Body`, in :mod:`.coupled_body`):
:class:`~.coupled_body.FEBody`, the FE model with its cavities, and
:class:`~.coupled_body.ElastanceBody`, the §3.1 elastance law as a surrogate "FE" chamber
(unknown: its volume), the test that the coupling reproduces a monolithic 0D run.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .coupled_body import Body
from .coupled_secant import CoupledSecant
from .linear_solver import LinearSolver
from .newton import mark_stale

# 0D step for given cavity pressures (kPa, (k,)): V0D (mm³, (k,)) and dV0D/dP (mm³/kPa, (k, k))
ZeroD = Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]


STRATEGIES = ("newton", "newton-krylov", "modified-newton", "secant")


@dataclass(frozen=True)
class CouplingOptions:
    """Tolerances of the bordered Newton.

    Converged when ‖R‖ ≤ max(atol, rtol · scale) and every |V_k − V0D_k| ≤ vtol · V_k.
    ``vtol`` 1e-6 is well inside the 1e-4 volume criterion of Kerckhoffs/Jafari (§3.4), so
    that criterion holds at every accepted step with margin. ``strategy`` "newton" factorises
    every iteration; "newton-krylov" first solves the k + 1 systems by GMRES preconditioned by
    the previous factor (the factor of an earlier iteration or time step) and refactorises
    only when GMRES misses ``krylov_rtol`` within ``krylov_max`` iterations; "modified-newton"
    uses the current factor (of an earlier iteration or time step) as K itself, with the
    exact B, G and D of the iterate in the bordered elimination, and assembles and refactorises
    the tangent only when the merit's square root contracts by less than ``refactor_rate`` in
    an iteration, when the line search fails with an old factor, or when there is none
    (:func:`solve_step`); ``anderson`` m > 0 accelerates its corrections over the last m;
    "secant" is modified Newton with a multisecant memory kept across time steps and cost-based
    refactorisation (:mod:`.coupled_secant`: ``secant_window`` pairs, a tangent +
    factorisation counted as ``secant_factor_cost`` corrections). ``reuse_load_solves``: the
    modified strategies keep Z = K⁻¹B of the iteration that factorised K for the later
    iterations on that factor and back-solve the residual alone (an approximate Jacobian like
    the old factor itself: the converged state is the residual's; the biventricular beat to
    0.2 s: 374 instead of 382 iterations, 703 instead of 1 463 back-solves, 10 % less CPU, the
    same cavity volumes and pressures to 1e-5).
    """

    max_iterations: int = 25
    rtol: float = 1e-9
    atol: float = 1e-10
    vtol: float = 1e-6
    max_backtracks: int = 8
    growth: float = 100.0
    strategy: str = "newton"
    krylov_max: int = 30
    krylov_rtol: float = 1e-10
    refactor_rate: float = 0.25
    anderson: int = 0
    secant_window: int = 20
    secant_factor_cost: int = 48
    reuse_load_solves: bool = True

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f"unknown coupling strategy {self.strategy!r}; known: {', '.join(STRATEGIES)}")


@dataclass
class CoupledResult:
    """Outcome of :func:`solve_step` (never raises for a diverging solve)."""

    converged: bool
    x: NDArray[np.float64]
    P: NDArray[np.float64]
    iterations: int
    residuals: list[float]
    volume_errors: list[float]  # max_k |V_k − V0D_k| / V_k per iteration
    V: NDArray[np.float64] | None = None
    V0D: NDArray[np.float64] | None = None
    reason: str = ""
    worst_element: int = -1
    worst_min_J: float = float("nan")
    factorisations: int = 0
    krylov_iterations: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    refactor_reasons: list[str] = field(default_factory=list)  # secant: why each factorisation


def _directions(solver: LinearSolver, K, rhs: NDArray[np.float64], options: CouplingOptions):
    """K⁻¹ rhs (n, m); by GMRES on the old factor first when the strategy allows."""
    n = K.shape[0]
    if options.strategy == "newton-krylov" and solver.factor_size == n:
        cols, ok = [], True
        for j in range(rhs.shape[1]):
            res = solver.krylov(K, rhs[:, j], rtol=options.krylov_rtol, maxiter=options.krylov_max)
            if not res.converged:
                ok = False
                break
            cols.append(res.x)
        if ok:
            return np.column_stack(cols)
    solver.factorise(K)
    return solver.back_solve(rhs)


def solve_step(
    body: Body,
    zero_d: ZeroD,
    x0: NDArray[np.float64],
    P0: NDArray[np.float64],
    solver: LinearSolver,
    options: CouplingOptions = CouplingOptions(),
    scale: float | None = None,
    on_iteration: Callable[[int, float, float], None] | None = None,
) -> CoupledResult:
    """Solve one coupled step from (x0, P0); see the module docstring.

    ``scale``: the residual norm ``rtol`` refers to (default: ‖B‖ times max(|P|, 1 kPa) at the
    start, the size of the pressure load). ``on_iteration(it, ‖R‖, volume error)``.

    With ``options.strategy`` "modified-newton" the factor in ``solver`` (any earlier
    iteration's or time step's, of the same size) is K of the elimination while the merit's
    square root contracts by at least ``refactor_rate`` per iteration; only the residual, B,
    V and G are evaluated then (no tangent assembly). With ``options.anderson`` m > 0 the
    corrections f = (dy, dP) are Anderson-accelerated (Walker & Ni 2011, type II, as
    newton.py's): d = f − (ΔU + ΔF) γ, γ = argmin ‖f − ΔF γ‖ over the last m applied
    increments ΔU and correction differences ΔF, the history restarting with every new factor
    and after an accelerated step the line search rejects. The converged state meets the same
    tolerances as full Newton's; it differs from it within them.
    """
    t0 = time.perf_counter()
    f0, k0 = solver.factorisations, solver.krylov_iterations
    x = x0.copy()
    P = np.array(P0, dtype=float)
    modified = options.strategy in ("modified-newton", "secant")
    # modified Newton assembles a tangent only to refactorise: none while the old factor serves
    refactor = not modified or solver.stale
    ev = body.evaluate(x, P, not modified)
    if modified and solver.factor_size != ev.residual.size:
        refactor = True
    # Anderson acceleration of modified Newton (options.anderson > 0): the last applied
    # increments dU and correction differences dF (columns over (y, P)), f_prev the last correction
    dU: list[NDArray[np.float64]] = []
    dF: list[NDArray[np.float64]] = []
    f_prev = s_prev = None
    V0, D = zero_d(P)
    if scale is None:
        scale = float(np.linalg.norm(ev.B, axis=0).max() * max(np.abs(P).max(), 1.0))
    target = max(options.atol, options.rtol * scale)
    sec = None
    if options.strategy == "secant":
        # the merit's square root at the tolerance: the contraction rule's goal
        level = float(np.hypot(target / scale, options.vtol))
        sec = CoupledSecant(
            solver, options.secant_window, options.secant_factor_cost, options.max_iterations, level
        )
    n_free = ev.residual.size

    def z_of(x_, P_):
        return np.concatenate([x_[body.free], P_])

    def measures(ev_, V0_):
        r = float(np.linalg.norm(ev_.residual))
        gv = float(np.max(np.abs(ev_.V - V0_) / np.maximum(np.abs(ev_.V), 1e-30)))
        return r, gv

    norm, gerr = measures(ev, V0)
    history, verr = [norm], [gerr]

    def result(ok: bool, it: int, reason: str = "", min_J=None) -> CoupledResult:
        worst = -1 if min_J is None else int(np.argmin(min_J))
        if sec is not None and not ok:
            sec.failed()
        return CoupledResult(
            ok,
            x,
            P,
            it,
            history,
            verr,
            ev.V.copy(),
            V0.copy(),
            reason,
            worst,
            float("nan") if min_J is None else float(min_J[worst]),
            solver.factorisations - f0,
            solver.krylov_iterations - k0,
            {"total_s": time.perf_counter() - t0},
            [] if sec is None else sec.reasons,
        )

    if not np.all(ev.min_J > 0):
        return result(False, 0, "inverted element (det F <= 0) in the starting state", ev.min_J)

    def merit(n_, g_):
        # both parts relative: force imbalance per unit pressure load, volume mismatch per volume
        # (dividing by the two tolerances instead weighted them 1e4 apart and stalled the search)
        return (n_ / scale) ** 2 + g_**2

    def eliminate(Y, ev_, V0_, D_):
        """(dy, dP) of the bordered system from Y = K⁻¹[−R, −B]; raises LinAlgError."""
        a, Z = Y[:, 0], Y[:, 1:]
        dP_ = np.linalg.solve(ev_.G.T @ Z - D_, -(ev_.V - V0_) - ev_.G.T @ a)
        return a + Z @ dP_, dP_

    def converged(it_):
        if sec is not None and sec.memory.active(solver) and not solver.stale:
            # the last pair, so the next step starts with it (one back-solve, no factorisation)
            Y_ = solver.back_solve(np.column_stack([-ev.residual, -ev.B]))
            try:
                f_ = np.concatenate(eliminate(Y_, ev, V0, D))
            except np.linalg.LinAlgError:
                f_ = None
            sec.converged(z_of(x, P), f_ if f_ is not None and np.all(np.isfinite(f_)) else None)
        return result(True, it_)

    forced = ""  # secant: why this iteration must refactorise (a failed line search)
    for it in range(1, options.max_iterations + 1):
        if norm <= target and gerr <= options.vtol:
            return converged(it - 1)
        rhs = np.column_stack([-ev.residual, -ev.B])
        m0 = merit(norm, gerr)
        if sec is not None:
            why = forced or sec.refactor_reason(n_free)
            refactor, forced = bool(why), ""
        fresh = True
        try:
            if not modified:
                Y = _directions(solver, ev.tangent, rhs, options)
            else:
                if refactor:
                    if ev.tangent is None:  # the same state again, now with its tangent
                        ev = body.evaluate(x, P, True)
                    solver.factorise(ev.tangent)
                    if sec is not None:
                        sec.refactorised(why, float(np.sqrt(m0)))
                fresh = refactor
                kept = solver.load_solves
                if (
                    options.reuse_load_solves
                    and kept is not None
                    and kept[0] == solver.factorisations
                    and kept[1].shape == ev.B.shape
                ):
                    # Z = K⁻¹B of the factor's own iteration: an approximate Jacobian like the
                    # old factor itself (the converged state is the residual's), one column
                    Y = np.column_stack([solver.back_solve(rhs[:, :1]), kept[1]])
                else:
                    Y = solver.back_solve(rhs)
                    solver.load_solves = (solver.factorisations, Y[:, 1:].copy())
        except RuntimeError as exc:
            return result(False, it, f"singular tangent ({exc})", ev.min_J)
        try:
            dy, dP = eliminate(Y, ev, V0, D)
        except np.linalg.LinAlgError:
            return result(False, it, "singular cavity Schur complement", ev.min_J)
        if not (np.all(np.isfinite(dy)) and np.all(np.isfinite(dP))):
            return result(False, it, "linear solve produced non-finite values", ev.min_J)

        def search(dy_, dP_, x_=x, P_=P, m0_=m0, first=it == 1):
            """Backtracking on the merit from (x_, P_) along (dy_, dP_): (accepted, alpha) or (None, 0)."""
            alpha = 1.0
            for k in range(options.max_backtracks + 1):
                xt = body.step(x_, dy_, alpha)
                Pt = P_ + alpha * dP_
                ev_t = body.evaluate(xt, Pt, not modified)
                if np.all(ev_t.min_J > 0) and np.all(np.isfinite(ev_t.residual)):
                    V0t, Dt = zero_d(Pt)
                    n_t, g_t = measures(ev_t, V0t)
                    m_t = merit(n_t, g_t)
                    if (
                        m_t < m0_
                        or (n_t <= target and g_t <= options.vtol)
                        or (k == 0 and first and m_t < options.growth * m0_)
                    ):
                        return (xt, Pt, ev_t, V0t, Dt, n_t, g_t), alpha
                alpha *= 0.5
            return None, 0.0

        f = np.concatenate([dy, dP])
        d = f
        if sec is not None:
            z = z_of(x, P)
            d = sec.correct(z, f)
        elif modified and options.anderson > 0:
            if refactor or f_prev is None:  # a new factor is a new fixed-point map: new history
                dU.clear()
                dF.clear()
            else:
                dF.append(f - f_prev)
                dU.append(s_prev)
                del dF[: -options.anderson], dU[: -options.anderson]
            if dF:
                Fm, Um = np.column_stack(dF), np.column_stack(dU)
                gamma = np.linalg.lstsq(Fm, f, rcond=None)[0]
                d = f - (Um + Fm) @ gamma
        nf = dy.size
        accepted, alpha = search(d[:nf], d[nf:])
        if accepted is None and d is not f:  # the accelerated step failed: the plain one, new history
            dU.clear()
            dF.clear()
            if sec is not None:
                sec.forget(z, f)
            d = f
            accepted, alpha = search(dy, dP)
        f_prev, s_prev = f, alpha * d
        if accepted is None:
            if not fresh:  # an old factor's direction: retry from here with the tangent of here
                refactor = True
                forced = "line search failed with the old factor"
                f_prev = None
                continue
            return result(False, it, "line search failed (no decrease with det F > 0)", ev.min_J)
        if sec is not None:
            why_stale = sec.verdict(float(np.sqrt(merit(accepted[5], accepted[6]))), it)
            if why_stale:
                mark_stale(solver, why_stale)
        elif modified:
            m_new = merit(accepted[5], accepted[6])
            refactor = not (m_new <= options.refactor_rate**2 * m0)
        x, P, ev, V0, D, norm, gerr = accepted
        history.append(norm)
        verr.append(gerr)
        if on_iteration is not None:
            on_iteration(it, norm, gerr)
    if norm <= target and gerr <= options.vtol:
        return converged(options.max_iterations)
    return result(
        False, options.max_iterations, f"no convergence in {options.max_iterations} iterations", ev.min_J
    )
