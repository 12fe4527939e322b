"""The heartbeat protocol: FE chambers coupled to the R1 closed loop, beat after beat.

Sequence (``../shared/docs/physiology.md`` §2–§3, §5.1), one module per piece:

1. **Model** (:mod:`.beat_model`): the request validated and assembled once
   (:func:`build_beat`: FE setup with its cavity loads, R1 and Lumens parameters, activation
   onsets and contractility per Gauss point).
2. **Pre-run and passive inflation** (:mod:`.inflation`): R1 alone for
   ``circulation.prerun_beats`` beats, ending at a ventricular onset (t = 0, end diastole;
   :mod:`.circulation_seed`); each FE cavity load-stepped to its chamber's end-diastolic
   pressure with the Lumens rest tension; the 0D volumes set to the FE ones (blood volume
   conserved). Its result is the first :class:`~.beat_state.BeatState`.
3. **Time steps** (:mod:`.time_step`): the bordered 3D–0D Newton with the Lumens stress and
   the backward-Euler R1 step inside, from an extrapolated start; failed steps halved up to
   ``max_cuts`` times, then a structured failure; the step-size rule (:func:`~.time_step.next_dt`,
   asked through :func:`~.time_step.choose_dt`); each chamber's phase (:mod:`.cardiac_phase`).
4. **End of beat** (:mod:`.beat_end`): metrics per beat and chamber (EDV, ESV, SV, EF, peak p,
   EDP, W = −∮ p dV); the ``circulation.fit`` rule (each FE ventricle's §3.1 law fitted to its
   FE beat, :func:`fit_elastance`, and R1 re-run with it, :func:`reseed`); the run stops
   after ``beats`` or when every FE chamber's EDV changed by less than ``steady_state_ml``.
5. **Document** (:mod:`.beat_document`): states, series, metrics; a run stopped between steps
   carries the ``beat.resume`` block (:mod:`.beat_state`, version 2; version 1 is read too),
   from which ``run_beat(..., resume_from=partial)`` goes on exactly as if it had not stopped.

Progress dicts (between Newton iterations and after every accepted step): ``beat``, ``t``,
``cycle_time``, ``phase`` (the first FE chamber's label, :func:`~.cardiac_phase.phase`:
filling, diastasis, isovolumic contraction, ejection, isovolumic relaxation; atrial for an FE
atrium), ``step``, ``newton_iteration``, ``residual``, ``volume_error``, ``cavities``
({chamber: {p_mmHg, V_mL}}), ``accepted``, ``elapsed_s``. ``should_stop`` is polled between
steps.

A run that raises inside its time loop (a numerical error the Newton does not catch: a singular
cavity Schur complement, an overflow) raises on, with its converged steps as the failed
document ``exc.partial_solution`` (so the service keeps them as the job's partial result).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from shared.documents.solution_document import SolutionDocument, check_resume
from shared.physiology.defaults import ACTIVE

from ..mechanics.linear_solver import LinearSolver
from ..mechanics.newton_options import resolve_precision
from .beat_end import end_of_beat, finish
from .beat_model import BeatModel, build_beat, circulation_parameters, coupling_options
from .beat_state import BeatState, resumed_state
from .cardiac_phase import PHASES, advance_phase, last_ejection
from .circulation_seed import fit_elastance, prerun, reseed
from .inflation import fibre_stretch_invariant, inflate, rest_law
from .time_step import next_dt, predictor_weights, time_step

Progress = Callable[[dict], None]

# the names callers and tests import from here (the pieces' own names are the ones to use)
_prerun, _advance_phase, _last_ejection = prerun, advance_phase, last_ejection
_next_dt, _predictor_weights = next_dt, predictor_weights
__all__ = [
    "PHASES",
    "BeatModel",
    "BeatState",
    "build_beat",
    "circulation_parameters",
    "fibre_stretch_invariant",
    "fit_elastance",
    "reseed",
    "rest_law",
    "run_beat",
]


def run_beat(
    request: SimulationRequest,
    *,
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
    resume_from: SolutionDocument | None = None,
) -> SolutionDocument:
    """Run a ``protocol: beat`` request; see the module docstring. Never raises for a diverging
    solve (``outcome = "failed"`` with ``failure``); raises DocumentError for a bad request."""
    resume = _resume_block(resume_from)
    t_wall = time.perf_counter()
    model = build_beat(request)
    sv = request.solver
    solver = LinearSolver(
        sv["linear_solver"], precision=resolve_precision(sv.get("factor_precision", "auto"), sv["strategy"])
    )
    options = coupling_options(request.solver)
    model.setup.problem.active_eta = model.eta
    active = model.beat["active"]
    model.setup.problem.active_transverse = active.get("transverse_directions", ACTIVE.transverse_directions)
    if resume is not None and resume_from is not None:  # a stopped run goes on from its checkpoint
        state = resumed_state(resume_from, resume, model, solver)  # (no pre-run, no inflation)
    else:
        started = inflate(request, model, solver, should_stop, t_wall)
        if isinstance(started, SolutionDocument):  # the inflation failed: no time loop
            return started
        state = started
    t_loop, t_end = time.perf_counter(), model.beat["beats"] * model.cycle
    outcome, failure = "converged", None
    try:
        while state.t < t_end - 1e-9:
            if should_stop is not None and should_stop():
                outcome = "cancelled"
                break
            accepted, failure = time_step(model, state, solver, options, progress, t_wall)
            if failure is not None:
                outcome = "failed"
                break
            if accepted and state.t >= (state.beat_index + 1) * model.cycle - 1e-9:
                if end_of_beat(model, state, solver):
                    break
    except Exception as exc:
        if len(state.series["t"]) > 1:  # converged steps to keep (state is the last accepted)
            report = {"stage": "beat", "step": state.step, "last_converged_t": state.t}
            report |= {"reason": type(exc).__name__, "message": str(exc)}
            args = (request, model, state, "failed", report, solver, options, t_wall, t_loop)
            try:
                exc.partial_solution = finish(*args)  # type: ignore[attr-defined]
            except Exception:  # the error to report is the loop's, not this one
                pass
        raise
    return finish(request, model, state, outcome, failure, solver, options, t_wall, t_loop)


def _resume_block(resume_from: SolutionDocument | None) -> dict | None:
    """The ``beat.resume`` block of a stopped beat run (None: start from scratch).

    A run stopped before its time loop (in the pre-run or the passive inflation) has no block
    and starts again; a document of another protocol cannot be resumed as a beat.
    """
    if resume_from is None:
        return None
    if resume_from.beat is None:
        raise DocumentError("resume_from", "not a beat run's solution (it has no beat block)")
    if resume_from.beat.get("resume") is None:
        return None
    # checked on parse too; a document made in memory is checked here (and its arrays copied)
    return check_resume(resume_from.beat, resume_from.n_dofs)
