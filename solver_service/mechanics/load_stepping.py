"""Load stepping with automatic step cutting.

The load fraction goes 0 → 1 through equal targets; a Newton failure halves the increment
(from the last converged state) up to ``max_cuts`` times in a row, and a success lets the
increment grow back (doubling, never past the next target). Every converged state is
reported through ``on_step``; cancellation is checked between steps.

A loose load path (``path_options``, e.g. the inflation's secant without its finishing
correction) is only a saving, so it may not fail a run: where it would (``max_cuts`` cuts in a
row spent), the load of that last try is solved again with the full options, the cuts start
again and the path is dropped for the rest of the run. A run whose loose path converges, with
cuts or without, is unchanged. More cuts cannot stand in for that: on the k 5 dome fit of the
human four-chamber heart the loose secant stalled at 1.4 times its target even at load fraction
1/256, where the full options converge in 5 iterations (docs/anatomy.md, "The dome at k 5").

Nor may an accelerated correction (the secant, modified Newton: they save factorisations) fail
a run: where the full options' cuts are spent too, the run goes on from the last converged
state with full Newton, the increment and the cuts afresh. On that fit's preload the secant
stalled at load fraction 0.096 (its fresh-factor retry found no decrease either) where full
Newton, from the start, converges in 108 s.

A converged step resets the cuts only if its increment is at least the smallest that the cuts
alone reach (``1 / count / 2**max_cuts``); only the full options' cuts after a loose path's
fallback go under it. On the human four-chamber fit with the boundary-quality constraint the
preload inflation stalled at load fraction 0.096 with its residual pinned at the tolerance:
after the fallback a tiny increment met the tolerance at its predictor (0 iterations), the next
failed in one (no decrease), and since every such "success" reset the cuts, the run crawled on
by such increments (25 CPU-minutes, not ended) instead of failing.

A failure names, besides the element of the smallest det F (``worst_element``), the element
whose dofs carry the largest residual (``residual_element``, :func:`residual_element`): where
a stalled solve is stuck, which the smallest det F need not be.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .linear_solver import LinearSolver
from .newton import NewtonOptions, NewtonResult, solve
from .problem import Problem, evaluate

PREDICTORS = ("secant", "best")
# corrections that save factorisations but may stall where full Newton converges
ACCELERATED = ("secant", "modified-newton")


@dataclass
class SteppingOutcome:
    outcome: str  # converged | failed | cancelled
    x: NDArray[np.float64]
    load_fraction: float
    failure: dict | None


def run(
    problem: Problem,
    x0: NDArray[np.float64],
    lam0: float,
    count: int,
    max_cuts: int,
    solver: LinearSolver,
    options: NewtonOptions,
    on_step: Callable[[float, NewtonResult], None],
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    predictor: str = "secant",
    path_options: NewtonOptions | None = None,
) -> SteppingOutcome:
    """Drive λ from ``lam0`` to 1; see the module docstring. ``predictor``: ``secant`` (the
    extrapolation from the last two converged states) or ``best`` (that extrapolation or the
    last converged state, whichever has the smaller residual at the new load: one residual
    evaluation more per step). ``path_options``: the Newton options of the steps short of the
    full load (None: ``options``), e.g. a looser tolerance where only the last state is kept;
    where it would fail the run, the run goes on with ``options`` (module docstring)."""
    if predictor not in PREDICTORS:
        raise ValueError(f"unknown predictor {predictor!r}; known: {', '.join(PREDICTORS)}")
    t0 = time.perf_counter()
    x = x0.copy()
    lam = lam0
    base = 1.0 / count
    incr = base
    smallest = base / 2.0**max_cuts * (1.0 - 1e-9)  # the cuts alone go no lower
    cuts = 0
    step = 0
    fixed = ~problem.dofmap.free
    free = problem.dofmap.free
    prescribed = problem.prescribed if problem.prescribed is not None else np.zeros_like(x)
    # Residual scale for the relative tolerance: the full load applied to the start state.
    start = x.copy()
    start[fixed] = prescribed[fixed]
    r1 = evaluate(problem, start, 1.0, with_tangent=False).residual[free]
    r0 = evaluate(problem, start, 0.0, with_tangent=False).residual[free]
    scale = max(float(np.linalg.norm(r1)), float(np.linalg.norm(r1 - r0)), 1e-30)
    history: list[tuple[float, NDArray[np.float64]]] = []  # converged (λ, x) for the predictor
    while lam < 1.0 - 1e-12:
        if should_stop is not None and should_stop():
            return SteppingOutcome("cancelled", x, lam, None)
        next_target = min(1.0, (np.floor(lam / base + 1e-9) + 1) * base)
        lam_try = min(lam + incr, next_target)
        trial = x.copy()
        if history:
            # secant predictor from the last two converged states: on the flat part of a
            # pressure-volume curve the previous state is a poor Newton start
            lam_prev, x_prev = history[-1]
            if lam - lam_prev > 0:
                # on the masters of valve rings too (translation, rotation vector): the slaves
                # are then re-derived from them, so the predicted rings stay exactly rigid
                trial[free] += (lam_try - lam) / (lam - lam_prev) * (x[free] - x_prev[free])
        trial[fixed] = lam_try * prescribed[fixed]
        trial = problem.dofmap.expand(trial)
        if predictor == "best" and history:
            # a stiffening material (the passive myocardium) makes the extrapolation overshoot
            # by orders of magnitude in the residual where the last state is a fair start
            last = x.copy()
            last[fixed] = lam_try * prescribed[fixed]
            last = problem.dofmap.expand(last)
            r_trial = evaluate(problem, trial, lam_try, with_tangent=False)
            r_last = evaluate(problem, last, lam_try, with_tangent=False)
            bad = not np.all(r_trial.min_J > 0) or not np.all(np.isfinite(r_trial.residual))
            if bad or np.linalg.norm(r_last.residual[free]) < np.linalg.norm(r_trial.residual[free]):
                trial = last
        step += 1

        def report(it: int, res: float, _s=step, _l=lam_try) -> None:
            if progress is not None:
                progress(
                    {
                        "step": _s,
                        "load_fraction": _l,
                        "newton_iteration": it,
                        "residual": res,
                        "elapsed_s": time.perf_counter() - t0,
                    }
                )

        opts = options if path_options is None or lam_try >= 1.0 - 1e-12 else path_options
        result = solve(problem, trial, lam_try, solver, opts, report, scale)
        if not result.converged and history and result.iterations == 0:
            # the predictor inverted an element: start from the last state instead
            trial = x.copy()
            trial[fixed] = lam_try * prescribed[fixed]
            result = solve(problem, trial, lam_try, solver, opts, report, scale)
        if result.converged:
            history = [(lam, x)]
            if lam_try - lam >= smallest:
                # a step under the cuts' smallest increment (the full options' after a loose
                # path's fallback) says little of the next: were it to reset the cuts, a state
                # stuck at the tolerance would crawl on by such steps for hours (docstring)
                cuts = 0
            x, lam = result.x, lam_try
            on_step(lam, result)
            report(result.iterations, result.residuals[-1])
            incr = min(base, 2.0 * incr)
            continue
        cuts += 1
        if cuts > max_cuts and opts is not options:
            # the loose path would fail the run: this load again with the full options, the
            # cuts afresh, and no loose path after (module docstring)
            path_options = None
            cuts = 0
            continue
        if cuts > max_cuts and options.strategy in ACCELERATED:
            # nor may an accelerated correction: full Newton from the last converged state,
            # the increment and the cuts afresh, for the rest of the run (module docstring)
            options = replace(options, strategy="newton")
            path_options = None
            cuts = 0
            incr = base
            continue
        if cuts > max_cuts:
            where = residual_element(problem, result.x, lam_try)
            return SteppingOutcome(
                "failed",
                x,
                lam,
                {
                    "step": step,
                    "load_fraction": lam_try,
                    "last_converged_load_fraction": lam,
                    "reason": result.reason,
                    "residuals": result.residuals,
                    "worst_element": result.worst_element,
                    "worst_min_J": result.worst_min_J,
                    "residual_element": where[0],
                    "residual_element_norm": where[1],
                    "cuts": cuts - 1,
                },
            )
        incr *= 0.5
    return SteppingOutcome("converged", x, lam, None)


def residual_element(problem: Problem, x: NDArray[np.float64], lam: float) -> tuple[int, float]:
    """The element whose free dofs (each counted once) carry the largest residual norm at the
    unknowns ``x`` (n_dofs,) and load fraction ``lam``, and that norm (kPa·mm²).

    Where a stalled solve is stuck. The smallest det F names the most compressed element, which
    near the reference state may be anywhere: on the k 5 dome fit it was the LA's element 114 at
    det F 0.992, while the residual sat on the RV's free pulmonary rim (elements 235-237).
    """
    dm = problem.dofmap
    ev = evaluate(problem, x, lam, with_tangent=False)
    R = np.zeros(dm.n_dofs)
    R[dm.free] = ev.residual[dm.free]
    g = np.sort(dm.glob, axis=1)  # (E, m) global dofs, the -1 padding first
    once = np.ones(g.shape, dtype=bool)
    once[:, 1:] = g[:, 1:] != g[:, :-1]  # a dof reached by several triplets counts once
    vals = np.where((g >= 0) & once, R[np.maximum(g, 0)], 0.0)
    norms = np.sqrt(np.einsum("em,em->e", vals, vals))
    e = int(np.argmax(norms))
    return e, float(norms[e])
