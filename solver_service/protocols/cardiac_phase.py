"""The phase of each FE chamber along the beat (filling, ejection, ...), from its valves and onset."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..circulation import r1

IN_VALVE = {"lv": "mv", "rv": "tv"}
OUT_VALVE = {"lv": "av", "rv": "pvv"}

PHASES = ("filling", "diastasis", "isovolumic contraction", "ejection", "isovolumic relaxation", "atrial")


def phase(ch: str, valves: NDArray[np.bool_], last: str, activated: bool) -> str:
    """The phase label of FE chamber ``ch`` (one of :data:`PHASES`) after a step.

    ``valves`` (4,) bool, order :data:`~..circulation.r1.VALVES`, of the new state; ``last`` the
    chamber's label before the step; ``activated`` whether the chamber's own activation has begun
    since its last ejection (:func:`activation_begun`). Inflow valve open: "filling"; outflow
    open: "ejection"; both closed after ejection: "isovolumic relaxation"; both closed after
    filling: "isovolumic contraction" once the activation has begun, otherwise "diastasis" (the
    inflow valve shut in late diastole before the atrial kick, which a four-chamber beat shows:
    atria activated 120 ms before the ventricles) until it reopens or the onset comes. An FE
    atrium is "atrial" throughout.
    """
    if ch not in IN_VALVE:
        return "atrial"
    vi, vo = r1.VALVES.index(IN_VALVE[ch]), r1.VALVES.index(OUT_VALVE[ch])
    if valves[vi]:
        return "filling"
    if valves[vo]:
        return "ejection"
    if last == "isovolumic contraction" or (last in ("filling", "diastasis") and activated):
        return "isovolumic contraction"
    if last in ("filling", "diastasis"):
        return "diastasis"
    return "isovolumic relaxation"


def activation_begun(t: float, onset: float, cycle: float, since: float) -> bool:
    """Whether the chamber's latest activation onset before the state at ``t`` lies at or after
    ``since`` (its last ejection, or the run's start 0): onsets at ``onset`` mod ``cycle`` (s).

    An onset exactly at ``t`` has not begun: the step ending there ran with the activation of its
    start (steps end on every onset, :func:`~.time_step.next_dt`), so its state carries none of the new one.
    """
    latest = onset + cycle * np.floor((t - onset - 1e-9) / cycle)
    return bool(latest >= since - 1e-9)


def advance_phase(
    ch: str, valves: NDArray[np.bool_], t: float, last: str, ejected: float, onset: float, cycle: float
) -> tuple[str, float]:
    """(label, last ejection time) of chamber ``ch`` for its new state at ``t`` (s), from its label
    ``last`` and last ejection ``ejected`` before the step; ``onset`` its activation onset within
    the cycle (:attr:`BeatModel.chamber_onset`). The time loop's phase bookkeeping (:func:`phase`)."""
    if ch in OUT_VALVE and valves[r1.VALVES.index(OUT_VALVE[ch])]:
        ejected = t
    return phase(ch, valves, last, activation_begun(t, onset, cycle, ejected)), ejected


def last_ejection(series: dict, ch: str) -> float:
    """The time (s) of the last recorded state with the outflow valve of ``ch`` open (0: none)."""
    if ch not in OUT_VALVE or not series["t"]:
        return 0.0
    vo = r1.VALVES.index(OUT_VALVE[ch])
    open_ = np.asarray(series["valves"])[:, vo] > 0.5
    return float(np.asarray(series["t"])[open_][-1]) if open_.any() else 0.0
