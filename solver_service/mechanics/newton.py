"""Newton's method with a backtracking line search and a structured failure report.

The line search rejects any trial state with det F ≤ 0 at a quadrature point
(``../shared/docs/physiology.md`` §1.6) and otherwise asks for a decrease of the residual
norm. Failure never raises: it returns the iteration history, the worst element and its
smallest det F, so the caller can cut the load step or report.

Three ways to get each correction (``NewtonOptions.strategy``, or ``auto``: Newton–Krylov
with a fixed GMRES tolerance, see :data:`AUTO`); the convergence criterion
‖R‖ ≤ max(atol, rtol · scale) is the same for all three:

``newton``
    Factorise the true tangent every iteration (quadratic convergence, one factorisation
    per iteration).
``newton-krylov``
    Solve the true tangent system by GMRES, right-preconditioned by the most recent
    factorisation (:meth:`LinearSolver.krylov`), to ``krylov_rtol`` relative residual.
    The factor lives in the :class:`LinearSolver`, so it survives across Newton iterations
    *and* load/time steps. Refactorise (with the tangent at hand) when there is no factor
    of this size, when GMRES misses ``krylov_rtol`` within ``krylov_max`` iterations, or —
    at the next correction — when it needed more than ``refactor_after``. A correction to
    1e-8 is as good as a direct one for the nonlinear iteration (still quadratic until the
    residual is 1e-8 of where it started), so the Newton iteration counts stay those of
    full Newton while factorisations become rare.
``modified-newton``
    Use the most recent factorisation as the Newton matrix itself (one back-solve per
    iteration, no tangent assembly); the tangent is assembled and refactorised only when
    the residual contracts by less than ``refactor_rate`` per iteration, when the line
    search fails with the old factor, or when there is no factor. With ``anderson = m > 0``
    the corrections are Anderson-accelerated (Walker & Ni 2011, type II, over the last m
    pairs): x_k+1 = x_k + f_k − (ΔX + ΔF) γ, γ = argmin ‖f_k − ΔF γ‖, f_k = −P⁻¹ R(x_k). On a
    linear problem this is GMRES on P⁻¹K built from residual differences, so it converges
    like Newton–Krylov with neither a tangent assembly nor a matrix product per iteration;
    the history restarts with every new factor (a new fixed-point map).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from .linear_solver import LinearSolver
from .problem import Evaluation, Problem, evaluate

STRATEGIES = ("auto", "newton", "newton-krylov", "modified-newton")
# "auto" is Newton-Krylov with the *fixed* GMRES tolerance krylov_rtol (every correction as
# accurate as a direct one): on every exact sphere (neo-Hookean n = 2 / 4 / 6, Mooney-Rivlin and
# isotropic Guccione n = 2 / 4) and on Land P1-P3 it takes the same Newton iterations per load
# step as full Newton and reaches the same errors (1.543e-4 at n = 6; the apex z of P2/P3
# equal to 1e-8 mm) with 3-10x fewer factorisations. The adaptive (Eisenstat-Walker) forcing
# stays opt-in (strategy newton-krylov, krylov_adaptive true, the request default for it):
# it did not converge on the neo-Hookean sphere at n = 6 (2.2e-2 error after 60 iterations).
AUTO = "newton-krylov"


def resolve_strategy(strategy: str, n_free: int) -> str:
    """The concrete strategy ``auto`` stands for (others unchanged); ``n_free`` is kept for
    callers that pick by size (none does today: dense LU sizes gain from reuse too, Land
    P2/P3 with n = 1082)."""
    return AUTO if strategy == "auto" else strategy


def resolve_options(options: NewtonOptions) -> NewtonOptions:
    """``options`` with ``auto`` replaced by :data:`AUTO` and its fixed GMRES forcing."""
    if options.strategy != "auto":
        return options
    return replace(options, strategy=AUTO, krylov_adaptive=False)


# A residual this many machine epsilons of the load scale is round-off: summing element
# contributions of size ~scale cannot resolve it further (a 16k-dof LV sums ~27 elements
# per row; 1e3 eps leaves a wide margin above that without accepting a real residual).
ROUNDOFF = 1e3 * np.finfo(float).eps
ETA_MAX = 1e-2  # loosest GMRES tolerance of the adaptive forcing (NewtonOptions.krylov_adaptive)


@dataclass(frozen=True)
class NewtonOptions:
    """Tolerances: converged when ‖R‖ ≤ max(atol, rtol ‖R₀‖) (kPa·mm² residual units).

    ``strategy`` picks how corrections are solved (module docstring); ``krylov_max`` is the
    longest GMRES cycle, ``krylov_rtol`` its relative true-residual target (the tightest
    one when ``krylov_adaptive``: see ``_Corrections.forcing``),
    ``refactor_after`` the Krylov count above which the next correction refactorises, and
    ``refactor_rate`` the residual contraction ‖R_k+1‖/‖R_k‖ above which modified Newton
    refactorises, ``anderson`` the depth of Anderson acceleration of modified Newton (0: plain).
    """

    max_iterations: int = 25
    rtol: float = 1e-9
    atol: float = 1e-10
    line_search: bool = True
    max_backtracks: int = 8
    growth: float = 100.0  # largest residual growth a full step may cause
    strategy: str = "newton"
    krylov_max: int = 40
    krylov_rtol: float = 1e-8
    refactor_after: int = 12
    refactor_rate: float = 0.25
    anderson: int = 0
    krylov_adaptive: bool = True

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f"unknown Newton strategy {self.strategy!r}; known: {', '.join(STRATEGIES)}")


@dataclass
class NewtonResult:
    converged: bool
    x: NDArray[np.float64]
    iterations: int
    residuals: list[float]
    reason: str = ""
    worst_element: int = -1
    worst_min_J: float = float("nan")
    timings: dict[str, float] = field(default_factory=dict)


class _Corrections:
    """Newton corrections by the chosen strategy; the factor and its staleness flag live on
    the LinearSolver (``solver.stale``) so they carry over between calls of :func:`solve`."""

    def __init__(self, problem: Problem, solver: LinearSolver, options: NewtonOptions, lam: float):
        self.problem, self.solver, self.options, self.lam = problem, solver, options, lam
        self.assembly_s = 0.0
        self.target = 0.0  # the Newton target, set by solve()
        self._prev: tuple[float, float] | None = None  # (‖R‖, η) of the previous correction

    def forcing(self, norm: float) -> float:
        """Relative GMRES tolerance η for a correction at residual norm ``norm``.

        Fixed ``krylov_rtol`` unless ``krylov_adaptive``: then Eisenstat & Walker (1996)
        choice 2, η = 0.9 (‖R_k‖/‖R_k−1‖)², safeguarded by 0.9 η²_k−1 when that exceeds 0.1,
        first η = ETA_MAX, kept in [krylov_rtol, ETA_MAX] — loose while Newton is far from the
        solution, tight once it converges quadratically — and never tighter than needed to
        land at 1e-3 of the target (the last correction still ends far below the target, so
        the end state matches full Newton's, not just the criterion).
        """
        o = self.options
        if not o.krylov_adaptive:
            return o.krylov_rtol
        if self._prev is None:
            eta = ETA_MAX
        else:
            prev_norm, prev_eta = self._prev
            eta = 0.9 * (norm / prev_norm) ** 2
            if 0.9 * prev_eta**2 > 0.1:
                eta = max(eta, 0.9 * prev_eta**2)
        eta = min(ETA_MAX, max(eta, o.krylov_rtol, 1e-3 * self.target / max(norm, 1e-300)))
        self._prev = (norm, eta)
        return eta

    def _factor_ready(self, n: int) -> bool:
        return self.solver.factor_size == n and not self.solver.stale

    def _refactorise(self, K) -> None:
        self.solver.factorise(K)
        self.solver.stale = False

    def direction(self, ev: Evaluation, x: NDArray[np.float64], r: NDArray[np.float64], fresh: bool = False):
        """Correction dx for residual r at x; returns (dx, ev, from_fresh_factor).

        ``fresh`` forces a factorisation of the true tangent at x (used after a failed line
        search with an old factor). ``ev`` comes back with a tangent when one was needed.
        """
        o, s = self.options, self.solver
        n = r.shape[0]
        if o.strategy == "newton":
            return s.solve(ev.tangent, -r), ev, True
        if o.strategy == "newton-krylov":
            if fresh or not self._factor_ready(n):
                self._refactorise(ev.tangent)
                return s.back_solve(-r), ev, True
            eta = self.forcing(float(np.linalg.norm(r)))
            res = s.krylov(ev.tangent, -r, rtol=eta, maxiter=o.krylov_max)
            if not res.converged:
                self._refactorise(ev.tangent)
                return s.back_solve(-r), ev, True
            if res.iterations > o.refactor_after:
                s.stale = True  # the next correction gets a factor of a nearer tangent
            return res.x, ev, False
        # modified Newton: the old factor is the Newton matrix
        if fresh or not self._factor_ready(n):
            if ev.tangent is None:
                ev = evaluate(self.problem, x, self.lam)
                self.assembly_s += ev.assembly_s
            self._refactorise(ev.tangent)
            return s.back_solve(-r), ev, True
        return s.back_solve(-r), ev, False

    @property
    def needs_tangent(self) -> bool:
        """Whether trial states need a tangent (modified Newton assembles one only to refactorise)."""
        return self.options.strategy != "modified-newton"


def solve(
    problem: Problem,
    x0: NDArray[np.float64],
    lam: float,
    solver: LinearSolver,
    options: NewtonOptions = NewtonOptions(),
    on_iteration: Callable[[int, float], None] | None = None,
    scale: float | None = None,
) -> NewtonResult:
    """Solve R(x; λ) = 0 on the free dofs, starting from ``x0`` (fixed dofs already set).

    ``scale`` is the residual norm the relative tolerance refers to (the load stepping
    passes the norm of the full external load, so a tiny cut step is not asked to reach
    ``rtol`` of its own tiny starting residual); default: the starting residual.
    ``timings`` reports assembly seconds and this call's factorisations, back-solves and
    Krylov iterations.
    """
    free = problem.dofmap.free
    options = resolve_options(options)
    x = problem.dofmap.expand(x0.copy())  # valve-ring slaves exactly from their masters
    corr = _Corrections(problem, solver, options, lam)
    counts0 = (solver.factorisations, solver.back_solves, solver.krylov_iterations)
    t_asm = 0.0
    ev = evaluate(problem, x, lam, with_tangent=corr.needs_tangent)
    t_asm += ev.assembly_s
    r = ev.residual[free]
    norm = float(np.linalg.norm(r))
    history = [norm]
    ref = norm if scale is None else scale
    target = max(options.atol, options.rtol * ref)
    corr.target = target

    def timings() -> dict[str, float]:
        return {
            "assembly_s": t_asm + corr.assembly_s,
            "factorisations": solver.factorisations - counts0[0],
            "back_solves": solver.back_solves - counts0[1],
            "krylov_iterations": solver.krylov_iterations - counts0[2],
        }

    def done(it: int) -> NewtonResult:
        return NewtonResult(True, x, it, history, "", timings=timings())

    def fail(reason: str, it: int, min_J: NDArray[np.float64]) -> NewtonResult:
        solver.stale = True  # the factor may belong to a diverged state: the retry refactorises
        worst = int(np.argmin(min_J))
        return NewtonResult(False, x, it, history, reason, worst, float(min_J[worst]), timings())

    if not np.all(ev.min_J > 0):
        return fail("inverted element (det F <= 0) in the starting state", 0, ev.min_J)
    fresh = False
    aa: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []  # Anderson history (x, f)
    krylov = options.strategy == "newton-krylov"  # corrections as accurate as a direct solve
    for it in range(1, options.max_iterations + 1):
        if norm <= target:
            return done(it - 1)
        try:
            dx, ev, from_fresh = corr.direction(ev, x, r, fresh)
        except RuntimeError as exc:
            return fail(f"singular tangent ({exc})", it, ev.min_J)
        fresh = False
        if not np.all(np.isfinite(dx)):
            return fail("linear solve produced non-finite values", it, ev.min_J)
        if options.anderson and options.strategy == "modified-newton":
            dx = _anderson(aa, x[free], dx, options.anderson, restart=from_fresh)
        # Line search: det F > 0 is required; then a full step is taken unless it raises ‖R‖
        # a hundredfold in the first iteration (the first full Newton step of a bending beam
        # raises ‖R‖ ~30x and then
        # converges quadratically, so a monotone test stalls it), and backtracking aims at
        # s(α) = R(x + α dx)·dx = 0 (Bonet & Wood). Load-step cutting catches the rest.
        s0 = float(r @ dx)
        alpha, accepted = 1.0, None
        for k in range(options.max_backtracks + 1):
            # x + α dx, valve-ring masters retracted (rotation composed), slaves recomputed
            trial = problem.dofmap.step(x, dx, alpha)
            # residual only: a trial that converges needs no tangent (the last one of every
            # solve used to be assembled and thrown away); an accepted, unconverged trial
            # gets its tangent below (one extra residual evaluation, ~1/9 of a tangent)
            ev_t = evaluate(problem, trial, lam, with_tangent=False)
            t_asm += ev_t.assembly_s
            if np.all(ev_t.min_J > 0) and np.all(np.isfinite(ev_t.residual)):
                r_t = ev_t.residual[free]
                n_t = float(np.linalg.norm(r_t))
                s_t = float(r_t @ dx)
                if (
                    not options.line_search
                    or n_t <= target
                    or n_t < norm
                    or abs(s_t) <= 0.5 * abs(s0)
                    or (k == 0 and it == 1 and n_t < options.growth * norm and (from_fresh or krylov))
                ):
                    accepted = (trial, ev_t, n_t)
                    break
                # secant step towards s(α) = 0, kept inside [0.1 α, 0.7 α]
                ratio = s0 / (s0 - s_t) if s0 != s_t else 0.5
                alpha *= float(np.clip(ratio, 0.1, 0.7)) if s0 * s_t < 0 else 0.5
            else:
                alpha *= 0.5
        if accepted is None and not from_fresh:
            # the direction came from an old factor: retry this iteration with a fresh one
            fresh = True
            continue
        if accepted is None and float(np.linalg.norm(dx)) <= 1e-10 * max(1.0, float(np.linalg.norm(x[free]))):
            # The update is at round-off and the residual cannot decrease further. That is
            # convergence only if the residual itself is at round-off of the load scale;
            # otherwise it is a stall (e.g. a near-singular tangent giving tiny steps).
            if norm <= max(target, ROUNDOFF * ref):
                return done(it)
            return fail(
                f"line search failed at a round-off step with residual {norm:.3g} "
                f"above the target {target:.3g}",
                it,
                ev.min_J,
            )
        if accepted is None:
            last = ev_t.min_J if not np.all(ev_t.min_J > 0) else ev.min_J
            return fail("line search failed (no decrease with det F > 0)", it, last)
        if corr.needs_tangent and accepted[1].tangent is None and accepted[2] > target:
            ev_full = evaluate(problem, accepted[0], lam)
            t_asm += ev_full.assembly_s
            accepted = (accepted[0], ev_full, accepted[2])
        if options.strategy == "modified-newton" and accepted[2] > options.refactor_rate * norm:
            solver.stale = True  # slow contraction: the factor is too far from the tangent
        x, ev, norm = accepted
        r = ev.residual[free]
        history.append(norm)
        if on_iteration is not None:
            on_iteration(it, norm)
    if norm <= target:
        return done(options.max_iterations)
    return fail(f"no convergence in {options.max_iterations} iterations", options.max_iterations, ev.min_J)


def _anderson(hist: list, x: NDArray[np.float64], f: NDArray[np.float64], depth: int, restart: bool):
    """Anderson-accelerated correction (type II) from the history of (x_k, f_k) pairs.

    ``hist`` is updated in place (cleared on ``restart``, at most depth + 1 pairs kept).
    With fewer than two pairs the plain correction ``f`` comes back.
    """
    if restart:
        hist.clear()
    hist.append((x.copy(), f.copy()))
    del hist[: max(0, len(hist) - depth - 1)]
    if len(hist) < 2:
        return f
    X = np.array([h[0] for h in hist])
    Fm = np.array([h[1] for h in hist])
    dX, dF = np.diff(X, axis=0).T, np.diff(Fm, axis=0).T  # (n, m)
    gamma = np.linalg.lstsq(dF, f, rcond=1e-12)[0]
    return f - (dX + dF) @ gamma


def elapsed(t0: float) -> float:
    return time.perf_counter() - t0
