"""Instants of a beat: the LV valve events, end-diastole and end-systole.

Voigt et al. 2015 (*Definitions for a common standard for 2D speckle tracking echocardiography*,
Eur Heart J Cardiovasc Imaging 16:1-11) time end-diastole at mitral valve closure and
end-systole at aortic valve closure; :func:`instants` picks the stored states nearest those
events of a beat solution (:mod:`shared.documents.solution_document`: ``series.t``, ``series.valves`` with
the names ``beat.valves``), with a volume rule for runs without the LV valves. Used by the
regional analysis and by the add-on's timeline markers. numpy only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..documents.solution_document import SolutionDocument


def lv_cavity(solution: SolutionDocument) -> str:
    """The LV cavity's name in ``cavity_volumes`` (the FE chamber ``lv``, else the first)."""
    chambers = solution.beat.get("chambers", {}) if solution.beat else {}
    cav = (
        chambers.get("lv") or next(iter(chambers.values()), None) or next(iter(solution.cavity_volumes), None)
    )
    if cav is None or cav not in solution.cavity_volumes:
        raise DocumentError("cavity_volumes", "the solution has no LV cavity volume")
    return cav


VALVE_EVENTS = {"mv": ("mitral_closure", "mitral_opening"), "av": ("aortic_opening", "aortic_closure")}


def valve_events(solution: SolutionDocument, t0: float, t1: float) -> dict[str, list[float]]:
    """Times (s) in [t0, t1] at which the LV valves open and close: ``mitral_closure``,
    ``mitral_opening``, ``aortic_opening``, ``aortic_closure`` (the first accepted time step with
    the new state; empty lists for a valve the run does not have)."""
    out: dict[str, list[float]] = {k: [] for pair in VALVE_EVENTS.values() for k in pair}
    names = list((solution.beat or {}).get("valves", []))
    if "t" not in solution.series or "valves" not in solution.series:
        return out
    t = np.asarray(solution.series["t"])
    va = np.asarray(solution.series["valves"]) > 0.5
    for valve in VALVE_EVENTS:
        if valve not in names:
            continue
        x = va[:, names.index(valve)]
        k = np.flatnonzero(x[1:] != x[:-1]) + 1
        for i in k:
            if t0 - 1e-9 <= t[i] <= t1 + 1e-9:
                opened = bool(x[i])
                if valve == "mv":
                    out["mitral_opening" if opened else "mitral_closure"].append(float(t[i]))
                else:
                    out["aortic_opening" if opened else "aortic_closure"].append(float(t[i]))
    return out


def instants(solution: SolutionDocument, sel: NDArray[np.int64]) -> tuple[int, int, dict[str, float]]:
    """ED and ES as indices into ``sel`` (the beat's states) and the LV valve events (s).

    ED is the mitral closure that precedes the beat's first aortic opening and ES the aortic
    closure after it (Voigt et al. 2015: ED at mitral valve closure, ES at aortic valve
    closure), each the nearest stored state. A run without those valves falls back on volumes:
    ES the state of least LV volume, ED the first state before it within 1 % of the stroke
    volume of the largest (the volume is flat to round-off through isovolumic contraction, so
    its argmax is arbitrary there).
    """
    t = np.asarray(solution.time)[sel]
    ev = valve_events(solution, float(t[0]), float(t[-1]))
    flat: dict[str, float] = {}
    avo = ev["aortic_opening"][:1]
    if avo:
        flat["aortic_opening"] = avo[0]
        mvc = [x for x in ev["mitral_closure"] if x <= avo[0]]
        avc = [x for x in ev["aortic_closure"] if x > avo[0]]
        mvo = [x for x in ev["mitral_opening"] if avc and x > avc[0]]
        t_ed = mvc[-1] if mvc else float(t[0])
        flat["mitral_closure"] = t_ed
        if avc:
            flat["aortic_closure"] = avc[0]
            if mvo:
                flat["mitral_opening"] = mvo[0]
            i_ed = int(np.argmin(np.abs(t - t_ed)))
            i_es = int(np.argmin(np.abs(t - avc[0])))
            if i_es > i_ed:
                return i_ed, i_es, flat
    v = np.asarray(solution.cavity_volumes[lv_cavity(solution)])[sel]
    i_es = int(np.argmin(v))
    top = v[: i_es + 1].max()
    i_ed = int(np.flatnonzero(v[: i_es + 1] >= top - 0.01 * (top - v[i_es]))[0])
    return i_ed, i_es, flat
