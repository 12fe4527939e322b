"""The end of a beat and of a beat run: per-beat metrics, the circulation fit, the document.

**Beats**: metrics per beat and chamber (EDV, ESV, SV, EF, peak p, EDP, W = −∮ p dV,
:func:`beat_metrics`); the run stops after ``beats`` or when every FE chamber's EDV changed by
less than ``steady_state_ml`` from the previous beat, and with ``steady_state_pct`` its work
and peak pressure by less than that many % (:func:`end_of_beat`, :func:`steady`).

**Fit** (``circulation.fit: first-beat``; ``every-beat`` refits after each beat): the pre-run's
elastance LV is not the FE heart (R1's LV fills to 129 mL and ejects 71 mL; the human FE LV 79
and 35), so the 0D RV out-pumps the FE LV and EDV drifts beat after beat. After beat 1 each FE
ventricle's §3.1 law is fitted to its FE beat (:func:`~.circulation_seed.fit_elastance`) and R1
is re-run from the current volumes with the fitted chambers (:func:`~.circulation_seed.reseed`).

:func:`finish` writes the run's document: its outcome, the ``beat`` block's provenance and, for
a run stopped between steps, the resume block (:func:`~.beat_state.resume_block`).
"""

from __future__ import annotations

import resource
import time

import numpy as np

from shared.documents.simulation_request import SimulationRequest
from shared.documents.solution_document import SolutionDocument

from ..circulation import r1
from ..circulation.metrics import MMHG_TO_KPA, chamber_metrics
from ..mechanics.newton import NewtonOptions
from .beat_document import beat_document
from .beat_model import BeatModel, inflation_options
from .beat_state import BeatState, resume_block, start_beat
from .cardiac_phase import IN_VALVE
from .circulation_seed import RESEED_BEATS, fit_elastance, reseed


def beat_metrics(series, chambers, beat_index, T) -> dict:
    """Metrics of beat ``beat_index`` (0-based) of cycle ``T`` (s) from the recorded series: the
    FE chambers' from their FE p and V, the others' (``fe: False``) from the 0D series."""
    t = np.asarray(series["t"])
    sel = (t >= beat_index * T - 1e-9) & (t <= (beat_index + 1) * T + 1e-9)
    out = {"beat": beat_index + 1, "t_start": beat_index * T, "t_end": (beat_index + 1) * T, "chambers": {}}
    vols = np.asarray(series["volumes_ml"])[sel]
    prs = np.asarray(series["pressures_mmhg"])[sel]
    for ch in chambers:
        v = np.asarray(series[f"{ch}.v_ml"])[sel]
        p = np.asarray(series[f"{ch}.p_kpa"])[sel]
        out["chambers"][ch] = dict(chamber_metrics(v, p, "kPa").to_dict(), fe=True)
    for ch in ("lv", "rv", "la", "ra"):
        if ch not in chambers:
            j = r1.COMPARTMENTS.index(ch)
            out["chambers"][ch] = dict(chamber_metrics(vols[:, j], prs[:, j]).to_dict(), fe=False)
    return out


def end_of_beat(model: BeatModel, state: BeatState, solver) -> bool:
    """Close the beat that ``state`` (at its last step) ends: metrics, the fit and re-seed if the
    rule asks, the next beat's counters. True when the run reached a steady state (stop)."""
    chambers, T, series, beat = model.chambers, model.cycle, state.series, model.beat
    m = beat_metrics(series, chambers, state.beat_index, T)
    m.update(
        wall_s=time.perf_counter() - state.beat_wall0,
        steps=state.beat_steps,
        newton_iterations=state.beat_newton_iterations,
        newton_rescues=state.beat_newton_rescues,
        factorisations=solver.factorisations - state.beat_fact0,
        peak_memory_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,  # process peak RSS
    )
    state.beats.append(m)
    rule = beat["circulation"].get("fit", "none")
    more = len(state.beats) < beat["beats"]  # no refit after the last beat
    if more and ((rule == "first-beat" and state.beat_index == 0) or rule == "every-beat"):
        # ventricles only: an FE atrium (four-chamber mesh) keeps R1's law in the reseed, since
        # the fit's end-diastolic point (the ventricular onset) ends its atrial contraction
        # instead of resting it; its FE volume and pressure are put back
        n = m["steps"] + 1
        fits = {
            ch: fit_elastance(
                np.asarray(series["t"])[-n:],
                np.asarray(series[f"{ch}.v_ml"])[-n:],
                np.asarray(series[f"{ch}.p_kpa"])[-n:] / MMHG_TO_KPA,
                getattr(model.params, ch),
                T,
            )
            for ch in chambers
            if ch in IN_VALVE
        }
        v_ml = np.array([series[f"{ch}.v_ml"][-1] for ch in chambers])  # the last step's FE volumes
        state.circulation = reseed(
            state.circulation, model.params, fits, RESEED_BEATS, T, chambers, v_ml, state.P / MMHG_TO_KPA
        )
        state.fit = {"after_beat": state.beat_index + 1, "chambers": fits}
        state.volumes_prev = None  # a new 0D state: BDF2 (beat.time_scheme) restarts by Euler
    state.beat_index += 1
    start_beat(state, solver)
    return len(state.beats) >= 2 and steady(state.beats[-2], state.beats[-1], chambers, beat)


def steady(before: dict, last: dict, chambers, beat: dict) -> bool:
    """Whether two consecutive beats' metrics (:func:`beat_metrics`) are a periodic steady state:
    every FE chamber's EDV changed by less than ``beat["steady_state_ml"]`` (mL) and, where
    ``beat["steady_state_pct"]`` is given, its stroke work (kPa·mL) and peak pressure by less than
    that many % (the EDV settles first: the arterial compartment's time constant is about a beat,
    so the works and pressures still drift when the EDV has stopped moving)."""
    a, b = before["chambers"], last["chambers"]
    if any(abs(b[c]["edv"] - a[c]["edv"]) >= beat["steady_state_ml"] for c in chambers):
        return False
    pct = beat.get("steady_state_pct")
    if pct is None:
        return True
    return all(
        abs(b[c][k] - a[c][k]) < 0.01 * pct * abs(a[c][k])
        for c in chambers
        for k in ("work_kpa_ml", "peak_pressure")
    )


def finish(
    request: SimulationRequest,
    model: BeatModel,
    state: BeatState,
    outcome: str,
    failure: dict | None,
    solver,
    options: NewtonOptions,
    t_wall: float,
    t_loop: float,
) -> SolutionDocument:
    """The document of a run whose time loop ended with ``outcome`` (``t_loop``: its start)."""
    extra = {
        "prerun": state.prerun,
        "fit": state.fit,
        # what ran: the static parts' (inflation) and the coupled steps' Newton strategies
        "strategies": {"static": inflation_options(request.solver).strategy, "coupled": options.strategy},
        "inflation": state.inflation,
        "loop_wall_s": time.perf_counter() - t_loop,
        "steady_state": len(state.beats) < model.beat["beats"] and outcome == "converged",
        # provenance: the step each resumed segment went on from (empty for one segment)
        "resumed_at_steps": state.resumed_at_steps,
    }
    if outcome == "cancelled":  # stopped between steps: everything needed to go on exactly
        extra["resume"] = resume_block(state, solver)
    return beat_document(request, model, state, outcome, failure, t_wall, solver, extra)
