"""Phase labels of the beat's FE ventricles (protocols/beat.py ``_phase``): diastasis or contraction."""

import numpy as np
import pytest

from solver_service.circulation import r1
from solver_service.circulation.parameters import R1Parameters
from solver_service.protocols.beat import PHASES, _advance_phase

MV, AV = r1.VALVES.index("mv"), r1.VALVES.index("av")


def _labels(t, valves, onset, cycle, phase="filling", ejected=0.0):
    # the time loop's bookkeeping for the states after t[0], from its label and last ejection
    # there (default: the run's start, t = 0, the ventricular onset, "filling")
    out = []
    for tk, vk in zip(t[1:], valves[1:], strict=True):
        phase, ejected = _advance_phase("lv", vk, float(tk), phase, ejected, onset, cycle)
        out.append(phase)
    return np.array(out)


def _r1_with_diastatic_closure(dt):
    """R1's own two beats at ``dt`` (s) with the mitral valve shut from 0.655 s to 0.690 s of each
    cycle: (T, t, valves (n, 4) bool, shut (n,) bool)."""
    params = R1Parameters.from_dict({})
    T = params.cycle_length
    tr = r1.run(params, beats=2, dt=dt, scheme="be")
    t = np.asarray(tr.t)
    valves = np.array(tr.valves, dtype=bool)
    c = np.mod(t + 1e-9, T)
    shut = (c >= 0.655) & (c < 0.690)
    assert valves[shut, MV].all(), "R1 alone fills through the whole window"
    valves[shut, MV] = False
    return T, t, valves, shut


def test_inflow_valve_shut_in_diastasis_is_not_isovolumic_contraction():
    # A realistic valve sequence: R1's own two beats (1 ms, atria at T - 0.12 s), with the mitral
    # valve shut from 0.655 s to 0.690 s of each cycle, as the four-chamber FE beat shows it (LV
    # pressure above a passive LA in diastasis until the atrial kick, 0.68 s, reopens it). The
    # old rule (closed after filling = isovolumic contraction) labelled that window isovolumic
    # contraction with the ventricle relaxed; it is diastasis, and the contraction comes with the
    # ventricular onset at 0.8 s.
    T, t, valves, shut = _r1_with_diastatic_closure(1e-3)
    c = np.mod(t + 1e-9, T)
    labels = _labels(t, valves, 0.0, T)
    assert set(labels) <= set(PHASES)
    c1, s1 = c[1:], shut[1:]
    assert np.all(labels[s1] == "diastasis")
    # isovolumic contraction only right after each ventricular onset, before the aortic valve opens
    iso = labels == "isovolumic contraction"
    assert iso.any() and np.all(c1[iso] < 0.1)
    assert np.all(labels[(c1 > 0.1) & (c1 < 0.3)] == "ejection")
    assert "isovolumic relaxation" in set(labels[(c1 > 0.3) & (c1 < 0.45)])
    # the second beat's contraction follows its diastasis and filling
    second = (t[1:] > T + 1e-9) & iso
    assert second.any() and labels[np.argmax(t[1:] > T + 1e-9) - 1] == "filling"


def test_diastasis_becomes_isovolumic_contraction_at_the_onset():
    # both valves shut from 0.70 s on through the onset at 0.8 s: diastasis before, contraction
    # after (an onset exactly at a state's time has not begun: that step ran without it)
    T, dt = 0.8, 0.005
    t = np.arange(0.0, 0.85 + 1e-12, dt)
    valves = np.zeros((t.size, 4), dtype=bool)
    valves[(t > 0.05) & (t < 0.30), AV] = True
    valves[(t > 0.45) & (t < 0.70), MV] = True
    valves[t < 0.004, MV] = True
    labels = _labels(t, valves, 0.0, T)
    tt = t[1:]
    assert np.all(labels[(tt > 0.70) & (tt < 0.8 - 1e-9)] == "diastasis")
    assert labels[np.isclose(tt, 0.8)][0] == "diastasis"
    assert np.all(labels[tt > 0.8 + 1e-9] == "isovolumic contraction")
    assert np.all(labels[(tt > 0.004) & (tt <= 0.05)] == "isovolumic contraction")


def test_chamber_onsets_of_the_four_chamber_beat():
    # each FE chamber's onset is its wall's: ventricles 0, atria 120 ms before (T − 0.12 s)
    from shared.documents.simulation_request import SimulationRequest
    from solver_service.protocols.beat import build_beat
    from solver_service.reproduction.jafari2019 import heart_mesh
    from solver_service.reproduction.protocol import jafari_request

    req = SimulationRequest.from_dict(jafari_request(heart_mesh("four-chamber", "coarse"), beats=1))
    model = build_beat(req)
    T = model.cycle
    assert model.chamber_onset == pytest.approx({"lv": 0.0, "rv": 0.0, "la": T - 0.12, "ra": T - 0.12})


def test_resumed_labels_equal_uninterrupted_ones():
    # A resumed run rebuilds each chamber's last ejection from the recorded series
    # (_last_ejection); stopped anywhere in the cycle, its labels go on as the uninterrupted ones.
    from solver_service.protocols.beat import _last_ejection

    T, t, valves, _ = _r1_with_diastatic_closure(2e-3)
    direct = _labels(t, valves, 0.0, T)
    for stop in (30, 150, 340, 420):  # contraction, ejection, diastasis, the next beat
        series = {"t": list(t[: stop + 1]), "valves": list(valves[: stop + 1].astype(float))}
        rest = _labels(t[stop:], valves[stop:], 0.0, T, direct[stop - 1], _last_ejection(series, "lv"))
        assert list(rest) == list(direct[stop:]), stop
