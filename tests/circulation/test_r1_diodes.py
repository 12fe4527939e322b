"""The R1 valves as diodes (physiology.md §3.1), checked where each law is evaluated.

The diode law Q_j = max(g_j·Δp_j, 0) is evaluated in three places: :func:`r1.flows` without valve
states (which seeds :func:`r1.state_from_volumes` and the beat's re-seeding), the batched laws of
the RK4 trace, and the active-set solve of the implicit step. Each is compared here with the law
written out from the resistances, and the two schemes' traces with the physics they must keep:
forward valve flow only, and a stroke volume equal to the integral of the aortic flow. The
implicit solve must also not depend on the valve states it is seeded with (a branch/seed choice
that changes the answer is a bug): every one of the 2⁴ seeds gives the same step.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from solver_service.circulation import r1
from solver_service.circulation.parameters import R1Parameters


def _diode_flows(p, params):
    """The §3.1 flow law written out: g = 1/R per flow, valves forward-only."""
    r = params.resistances
    g = 1.0 / np.array([r.mv, r.av, r.sys, r.sven, r.tv, r.pvv, r.pul, r.pven])
    dp = p - np.roll(p, -1)  # flow j runs from compartment j to j + 1 (mod 8)
    q = g * dp
    for j, name in enumerate(r1.FLOWS):
        if name in r1.VALVES:
            q[j] = max(q[j], 0.0)
    return q


def test_flows_without_valve_states_are_forward_only_diodes():
    params = R1Parameters()
    rng = np.random.default_rng(3)
    valve_idx = [r1.FLOWS.index(v) for v in r1.VALVES]
    opened = shut = 0
    for _ in range(50):
        p = rng.uniform(-5.0, 120.0, 8)
        q = r1.flows(p, params)
        # exact up to the round-off of one product
        np.testing.assert_allclose(q, _diode_flows(p, params), rtol=1e-14, atol=0.0)
        assert np.all(q[valve_idx] >= 0.0)
        opened += int(np.sum(q[valve_idx] > 0))
        shut += int(np.sum(q[valve_idx] == 0))
    assert opened > 20 and shut > 20  # both branches of the diode were exercised


def test_a_state_seeded_from_volumes_has_its_valves_open_exactly_where_blood_flows_forward():
    params = R1Parameters()
    trace = r1.run(params, beats=1, dt=2e-3)
    valve_idx = [r1.FLOWS.index(v) for v in r1.VALVES]
    states = set()
    for i in range(0, trace.t.size, 25):
        s = r1.state_from_volumes(trace.volumes[i], float(trace.t[i]), params)
        np.testing.assert_allclose(s.flows, _diode_flows(s.pressures, params), rtol=1e-14, atol=0.0)
        dp = (s.pressures - np.roll(s.pressures, -1))[valve_idx]
        assert np.array_equal(s.valves, dp > 0.0)
        states.add(s.valves.tobytes())
    assert len(states) >= 3  # filling, isovolumic and ejection phases were sampled


@pytest.mark.parametrize("scheme", ["be", "rk4"])
def test_traces_keep_forward_valve_flow_and_eject_their_stroke_volume(scheme):
    params = R1Parameters()
    trace, _ = r1.run_to_periodic(params, tol_ml=0.05, dt=1e-3, scheme=scheme)
    valve_idx = [r1.FLOWS.index(v) for v in r1.VALVES]
    assert np.all(trace.flows[:, valve_idx] >= 0.0)
    np.testing.assert_allclose(
        trace.flows, np.array([_diode_flows(p, params) for p in trace.pressures]), rtol=1e-12, atol=1e-9
    )
    # one periodic beat: blood leaving the LV through the aortic valve = EDV − ESV. Trapezoid rule
    # on a 1 ms grid against the max − min of the sampled volume: within 2 % (the valve opens and
    # shuts between samples, the rule's error is one or two samples' flow out of ~800 ms).
    lv = r1.COMPARTMENTS.index("lv")
    av = r1.FLOWS.index("av")
    q = trace.flows[:, av]
    ejected = float(np.sum(0.5 * (q[1:] + q[:-1]) * np.diff(trace.t)))
    sv = float(np.ptp(trace.volumes[:, lv]))
    assert sv > 30.0
    assert ejected == pytest.approx(sv, rel=2e-2)


def test_the_implicit_step_does_not_depend_on_the_valve_states_it_is_seeded_with():
    params = R1Parameters()
    trace = r1.run(params, beats=1, dt=2e-3)
    checked = 0
    for i in range(0, trace.t.size - 1, 40):
        state = trace.state(i)
        t_next = float(trace.t[i + 1])
        ref = r1.implicit_solve(state.volumes, t_next, 2e-3, params, valves_guess=state.valves).state
        for seed in itertools.product([True, False], repeat=4):
            got = r1.implicit_solve(state.volumes, t_next, 2e-3, params, valves_guess=np.array(seed)).state
            assert np.array_equal(got.valves, ref.valves), (i, seed)
            # one linear solve with the same matrix: equal to round-off
            np.testing.assert_allclose(got.pressures, ref.pressures, rtol=1e-12, atol=1e-12)
            checked += 1
        np.testing.assert_allclose(ref.volumes, trace.volumes[i + 1], rtol=1e-12, atol=1e-12)
    assert checked >= 16 * 10
