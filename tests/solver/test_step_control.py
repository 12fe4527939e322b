"""The beat's adaptive time step (solver_service/mechanics/step_control.py): the local-error
estimate against the exact local error of backward Euler, the controller on a stiff ODE with a
known solution, the valve/onset rules, the request field, and a stopped-and-resumed adaptive
beat equal to an uninterrupted one."""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from solver_service.mechanics import step_control as sc

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lv_beat_fixture import beat_request
from test_beat_resume import _run, _through_npz, max_difference


def test_curvature_is_exact_on_quadratics_with_unequal_steps():
    t = np.array([0.1, 0.13, 0.135])
    y = np.stack([3.0 * t**2 - 2.0 * t + 1.0, -7.0 * t**2 + t], axis=1)
    assert sc.curvature(t, y) == pytest.approx([6.0, -14.0], rel=1e-9)


@pytest.mark.parametrize("h", [1e-2, 1e-3, 1e-4])
def test_local_error_estimate_matches_backward_euler_on_exponential_decay(h):
    # y' = -y: one BE step from the exact y(t) has error y (1/(1+h) - e^-h) = y (h²/2 - 5h³/6 + ...),
    # the estimate h²/2 |y''| = h²/2 y, so their ratio is 1 - 5h/3 + O(h²): within 2h
    t = np.array([0.0, h, 2 * h])
    y = np.exp(-t)[:, None]
    true = np.exp(-2 * h) * (1.0 / (1.0 + h) - np.exp(-h))
    est = sc.local_error(h, sc.curvature(t, y))[0] * np.exp(-h)  # y'' at the last state, y at its start
    assert abs(est / true - 1.0) < 2.0 * h


def _integrate(control: sc.StepControl, t_end: float = 2.0):
    """Backward Euler on y' = -50 (y - cos t), y(0) = 1, steps from :func:`sc.propose` (the
    quantity as a 'volume'; no valves, no onsets): (steps, max |y - exact| over the steps)."""
    lam = 50.0

    def exact(t):
        # y = A e^{-λt} + λ/(λ²+1) (λ cos t + sin t), A from y(0) = 1
        a = 1.0 - lam**2 / (lam**2 + 1.0)
        return a * np.exp(-lam * t) + lam / (lam**2 + 1.0) * (lam * np.cos(t) + np.sin(t))

    ts, ys = [0.0], [1.0]
    while ts[-1] < t_end - 1e-12:
        n = len(ts)
        dt = sc.propose(
            control,
            np.array(ts[-3:]),
            np.array(ys[-3:])[:, None],
            np.zeros((min(n, 3), 1)),
            np.zeros((min(n, 3), 1)),
            np.array([10.0]),  # an onset outside the run
            100.0,
        )
        dt = min(dt, t_end - ts[-1])
        t1 = ts[-1] + dt
        ys.append((ys[-1] + dt * lam * np.cos(t1)) / (1.0 + dt * lam))
        ts.append(t1)
    return len(ts) - 1, float(np.max(np.abs(np.array(ys) - exact(np.array(ts)))))


def test_controller_error_and_steps_follow_the_first_order_law_on_a_stiff_ode():
    # local error h²/2 |y''| = tol gives h ∝ tol^(1/2): a 4x smaller tolerance about doubles the
    # steps and halves the global error (first order); the step is bounded by [dt_min, dt_max]
    # but neither bound binds here (dt_max 1 s), so the ratios measure the controller alone
    runs = [
        _integrate(sc.StepControl(tolerance_ml=tol, tolerance_mmhg=1.0, dt_min_s=1e-5, dt_max_s=1.0))
        for tol in (1e-4, 2.5e-5)
    ]
    (n1, e1), (n2, e2) = runs
    assert 1.6 < n2 / n1 < 2.5
    assert 1.6 < e1 / e2 < 2.5
    # and the global error is of the order of the accumulated local tolerance, not above it
    assert e2 < 10 * 2.5e-5 * 2.0 / 0.02


def test_propose_rules_at_valve_events_onsets_and_bounds():
    c = sc.StepControl(tolerance_ml=0.1, tolerance_mmhg=0.1, dt_min_s=0.003, dt_max_s=0.02)
    t = np.array([0.3, 0.31, 0.32])
    flat_v, flat_p = np.full((3, 1), 50.0), np.full((3, 1), 8.0)
    closed = np.zeros((3, 4))
    onsets, T = np.array([0.0, 0.68]), 0.8
    # a straight line: no curvature, the step doubles
    assert sc.propose(c, t, flat_v, flat_p, closed, onsets, T) == pytest.approx(0.02)
    # ... but never above dt_max
    assert sc.propose(c, t * 2.0, flat_v, flat_p, closed, onsets, T) == pytest.approx(0.02)
    # a valve moved in the last step: dt_min
    moved = closed.copy()
    moved[2, 1] = 1.0
    assert sc.propose(c, t, flat_v, flat_p, moved, onsets, T) == pytest.approx(0.003)
    # the valve moved one step earlier: the last step is held (the estimate would straddle it)
    moved = closed.copy()
    moved[1:, 1] = 1.0
    assert sc.propose(c, t, flat_v, flat_p, moved, onsets, T) == pytest.approx(0.01)
    # the last state lies on an onset (here a beat boundary, t = T): dt_min
    at_t = np.array([0.78, 0.79, 0.8])
    assert sc.propose(c, at_t, flat_v, flat_p, closed, onsets, T) == pytest.approx(0.003)
    # curvature: 0.04 mmHg off the line over 10 ms steps
    p = np.array([[8.0], [8.0], [8.04]])  # p'' = 2 * 4/0.02 = 400 mmHg/s², error of 10 ms: 0.02 mmHg
    ratio = 0.5 * 0.01**2 * 400.0 / 0.1
    assert sc.propose(c, t, flat_v, p, closed, onsets, T) == pytest.approx(
        min(0.02, 0.01 * 0.8 / np.sqrt(ratio))
    )
    # a sharp kink shrinks the step, at most by the shrink factor, not below dt_min
    p = np.array([[8.0], [8.0], [20.0]])
    assert sc.propose(c, t, flat_v, p, closed, onsets, T) == pytest.approx(0.003)


def test_step_control_bounds_are_checked():
    with pytest.raises(ValueError, match="dt_min_s"):
        sc.StepControl(dt_min_s=0.01, dt_max_s=0.005)
    with pytest.raises(ValueError, match="positive"):
        sc.StepControl(tolerance_ml=0.0)


@pytest.fixture(scope="module")
def coarse():
    return beat_request((4, 2, 1), beats=1, dt=0.002, prerun_beats=2, state_every_ms=4.0, strategy=None)


@pytest.mark.parametrize(
    "block, path",
    [
        ({"tolerance_ml": -1.0}, "beat.step_control.tolerance_ml"),
        ({"tolerance_mmhg": "a"}, "beat.step_control.tolerance_mmhg"),
        ({"tol": 1.0}, "beat.step_control"),
        ([1.0], "beat.step_control"),
    ],
)
def test_bad_step_control_names_its_field(coarse, block, path):
    doc = copy.deepcopy(coarse)
    doc["beat"]["step_control"] = block
    with pytest.raises(DocumentError) as err:
        SimulationRequest.from_dict(doc)
    assert err.value.path.startswith(path)


def test_step_control_is_parsed_with_defaults_and_absent_keeps_the_digest(coarse):
    plain = SimulationRequest.from_dict(coarse)
    assert "step_control" not in plain.beat  # stored requests: the fixed rule and their digest
    doc = copy.deepcopy(coarse)
    doc["beat"]["step_control"] = {"tolerance_ml": 0.2}
    req = SimulationRequest.from_dict(doc)
    assert req.beat["step_control"] == {"tolerance_ml": 0.2, "tolerance_mmhg": 0.25}
    assert SimulationRequest.from_dict(req.to_dict()).beat["step_control"] == req.beat["step_control"]
    ctl = sc.control_of(req.beat)
    assert (ctl.dt_min_s, ctl.dt_max_s) == (req.beat["dt_s"], req.beat["dt_max_s"])


def test_stopped_then_resumed_adaptive_beat_equals_an_uninterrupted_one(coarse):
    # the proposal is a function of the recorded series, which the checkpoint carries: the
    # resumed run takes the same steps (bit for bit with full Newton; 1e-8 as test_beat_resume)
    doc = copy.deepcopy(coarse)
    doc["beat"]["step_control"] = {"tolerance_ml": 0.05, "tolerance_mmhg": 0.05}
    direct, _ = _run(doc, until=0.03)
    first, _ = _run(doc, until=0.014)
    second, _ = _run(doc, until=0.03, resume=_through_npz(first))
    dts = np.diff(direct.series["t"])
    assert dts.max() > 0.002 + 1e-9  # the step did adapt (steps of 2 ms alone would not test it)
    assert max_difference(direct, second) <= 1e-8
