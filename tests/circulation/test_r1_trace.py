"""The R1 run's outputs as others read them: state documents, beat slices, defaults, and the two
schemes' activation laws (physiology.md §3.1).

RK4 evaluates the chambers' elastance with a scalar law, backward Euler with the vectorised
:func:`~solver_service.circulation.activation.activation`; with the default timings
(contraction 2× or 3× the relaxation) a wrong phase in the relaxation cosine is invisible (the
cosine is 2π-periodic), so the schemes are compared on timings where it is not.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_r1 import _within_half_percent

from solver_service.circulation import R1Parameters, initial_state, run
from solver_service.circulation.activation import activation
from solver_service.circulation.metrics import loop_summary
from solver_service.circulation.r1 import COMPARTMENTS, FLOWS, VALVES, run_to_periodic, stiffness

# the loop's names as documents, CSV columns and the service's results spell them (physiology.md §3.1)
NAMES = {
    "compartments": ("la", "lv", "sa", "sv", "ra", "rv", "pa", "pv"),
    "flows": ("mv", "av", "sys", "sven", "tv", "pvv", "pul", "pven"),
    "valves": ("mv", "av", "tv", "pvv"),
}


def test_a_state_document_names_every_value():
    s = initial_state(R1Parameters(), t=0.25)
    d = s.to_dict()
    assert set(d) == {"t", "volumes", "pressures", "flows", "valves"} and d["t"] == 0.25
    assert tuple(d["volumes"]) == tuple(d["pressures"]) == NAMES["compartments"] == COMPARTMENTS
    assert tuple(d["flows"]) == NAMES["flows"] == FLOWS
    assert tuple(d["valves"]) == NAMES["valves"] == VALVES
    assert list(d["flows"].values()) == s.flows.tolist()
    assert list(d["valves"].values()) == s.valves.tolist()


def test_beat_slices_close_each_loop_and_defaults_are_1_ms():
    params = R1Parameters()  # 75 bpm: 0.8 s
    trace = run(params, beats=2)  # the default dt, 1 ms
    n = trace.steps_per_beat
    assert n == 800 and trace.beats == 2 and trace.t.size == 2 * n + 1
    for k in range(2):
        t = trace.t[trace.beat(k)]
        assert t.size == n + 1  # both ends: the loop closes
        assert t[0] == pytest.approx(k * 0.8) and t[-1] == pytest.approx((k + 1) * 0.8)
    periodic, beats = run_to_periodic(params, tol_ml=1.0)  # the default dt too
    assert periodic.steps_per_beat == 800 and 1 <= beats <= 50


def test_the_elastance_law_is_the_activation_curve():
    # E(t) = emin + eact·φ(t) per chamber, φ the raised cosines of §3.1, at timings whose
    # contraction/relaxation ratio is not an integer
    params = R1Parameters.from_dict({"lv": {"contraction": 0.27, "relaxation": 0.17}})
    t = np.linspace(0.0, 0.8, 161)
    lv = COMPARTMENTS.index("lv")
    e = np.array([stiffness(float(ti), params)[lv] for ti in t])
    phi = activation(t, params.lv.onset, 0.27, 0.17, 0.8)
    np.testing.assert_allclose(e, params.lv.emin + params.lv.eact * phi, rtol=1e-14)
    # the closed form: rise 0.5(1 − cos πs/tc) to 1 at tc, fall 0.5(1 + cos π(s − tc)/tr) to 0 at tc + tr
    s = 0.27 + 0.17 / 3
    assert activation(s, 0.0, 0.27, 0.17, 0.8) == pytest.approx(0.5 * (1 + np.cos(np.pi / 3)), rel=1e-14)


def test_rk4_and_backward_euler_agree_at_non_integer_timing_ratios():
    # The two schemes share nothing but the laws: at 1 ms BE is within 0.5 % of RK4 on beat 3 for
    # the default timings (test_r1.py); the same bound holds here, while a wrong relaxation phase
    # in either scheme's law moves the relaxation by 0.09 s (2·tc − tr) and the loop by far more.
    over = {
        "lv": {"contraction": 0.27, "relaxation": 0.17},
        "rv": {"contraction": 0.27, "relaxation": 0.17},
        "la": {"contraction": 0.11, "relaxation": 0.13},
        "ra": {"contraction": 0.11, "relaxation": 0.13},
    }
    params = R1Parameters.from_dict(over)
    be = loop_summary(run(params, beats=3, dt=1e-3, scheme="be"), 2)
    rk4 = loop_summary(run(params, beats=3, dt=1e-3, scheme="rk4"), 2)
    bad = _within_half_percent(be, rk4)  # the §3.1 table's quantities and the LV EDP
    assert not bad, "\n".join(bad)
