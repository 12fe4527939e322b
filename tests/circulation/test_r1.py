"""R1 closed loop against physiology.md §3.1 (reference table), conservation and the coupling API (§3.4)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from solver_service.circulation import R1Parameters, implicit_step, initial_state, run
from solver_service.circulation.metrics import MMHG_TO_KPA, loop_summary
from solver_service.circulation.r1 import COMPARTMENTS, VALVES, state_from_volumes
from solver_service.circulation.surrogate import run_surrogate, surrogate_step

# physiology.md §3.1 "Reference outputs of R1" (25th beat): (key, 75 bpm, 60 bpm, printed resolution).
# The tolerance is 0.5 % (the doc's suggestion for an independent implementation) or half the
# printed resolution where that is larger (RA mean 3.9 is printed to 0.1: ±0.05, as the doc says).
REFERENCE = [
    ("lv_edv", 128.9, 140.2, 0.1),
    ("lv_esv", 58.3, 57.8, 0.1),
    ("lv_sv", 70.6, 82.3, 0.1),
    ("lv_ef", 0.548, 0.587, 0.001),
    ("lv_peak_pressure", 124.3, 123.2, 0.1),
    ("sa_min", 77.7, 67.6, 0.1),
    ("sa_mean", 99.2, 92.8, 0.1),
    ("sa_max", 119.3, 118.2, 0.1),
    ("lv_work_mmhg_ml", 7710.0, 8663.0, 1.0),
    ("lv_work_kpa_ml", 1027.9, 1154.9, 0.1),
    ("rv_edv", 128.0, 142.8, 0.1),
    ("rv_esv", 57.5, 60.5, 0.1),
    ("rv_peak_pressure", 24.7, 26.8, 0.1),
    ("rv_work_mmhg_ml", 1337.0, 1654.0, 1.0),
    ("rv_work_kpa_ml", 178.3, 220.5, 0.1),
    ("pa_min", 10.6, 10.0, 0.1),
    ("pa_mean", 15.8, 15.6, 0.1),
    ("pa_max", 22.5, 24.3, 0.1),
    ("pv_mean", 8.8, 9.0, 0.1),
    ("la_mean", 7.9, 8.2, 0.1),
    ("ra_mean", 3.9, 3.9, 0.1),
    ("sv_mean", 6.6, 6.4, 0.1),
    ("cardiac_output", 5.29, 4.94, 0.01),
]
# LVEDP is "sampling-sensitive" (§3.1: 8.33 at 0.05 ms output, 8.35 at 1 ms, printed 8.3): compare
# with the printed digit ±0.06 mmHg (rounding 0.05 + the 0.02 sampling spread the doc reports).
LVEDP = {75: 8.3, 60: 9.1}


def _check_table(summary, hr):
    column = 1 if hr == 75 else 2
    bad = []
    for row in REFERENCE:
        key, ref, res = row[0], row[column], row[3]
        tol = max(0.005 * abs(ref), 0.5 * res)
        if abs(summary[key] - ref) > tol:
            bad.append(f"{key}: {summary[key]:.4f} vs {ref} (tol {tol:.3g})")
    if abs(summary["lv_edp"] - LVEDP[hr]) > 0.06:
        bad.append(f"lv_edp: {summary['lv_edp']:.3f} vs {LVEDP[hr]}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("hr", [75, 60])
def test_r1_reproduces_reference_table_rk4_1ms(hr):
    # RK4 at 1 ms is what §3.1 states agrees with LSODA to 0.01 mL.
    trace = run(R1Parameters.from_dict({"heart_rate": hr}), beats=25, dt=1e-3, scheme="rk4")
    _check_table(loop_summary(trace, 24), hr)


def _within_half_percent(a, b):
    keys = [row[0] for row in REFERENCE] + ["lv_edp"]
    return [f"{k}: {a[k]:.4f} vs {b[k]:.4f}" for k in keys if abs(a[k] - b[k]) > 5e-3 * abs(b[k])]


@pytest.mark.parametrize("hr", [75, 60])
def test_backward_euler_1ms_within_half_percent_of_rk4_on_beat_3(hr):
    # Backward Euler (the coupling scheme) is first order. Its error per beat is what matters, so
    # compare beat 3 of both schemes from the same initial state (cheap) on the table's quantities.
    p = R1Parameters.from_dict({"heart_rate": hr})
    be = loop_summary(run(p, beats=3, dt=1e-3, scheme="be"), 2)
    rk4 = loop_summary(run(p, beats=3, dt=1e-3, scheme="rk4"), 2)
    bad = _within_half_percent(be, rk4)
    assert not bad, "\n".join(bad)


@pytest.mark.benchmark
@pytest.mark.parametrize("hr", [75, 60])
def test_backward_euler_1ms_beat_25_within_half_percent_of_rk4(hr):
    # At 1 ms BE's largest deviation is the work, −0.19 % (7695.7 vs 7710.3 mmHg·mL at 75 bpm).
    # Compared with RK4 rather than the printed table: the table's RA mean (3.9, i.e. < 3.95) sits
    # 0.0017 mmHg from RK4's 3.9483 at 60 bpm and BE's 3.9501 crosses that rounding boundary.
    p = R1Parameters.from_dict({"heart_rate": hr})
    be = loop_summary(run(p, beats=25, dt=1e-3, scheme="be"), 24)
    rk4 = loop_summary(run(p, beats=25, dt=1e-3, scheme="rk4"), 24)
    bad = _within_half_percent(be, rk4)
    assert not bad, "\n".join(bad)


def test_work_units_and_sign():
    trace = run(R1Parameters(), beats=2, dt=1e-3, scheme="be")
    s = loop_summary(trace, 1)
    # Counter-clockwise loops (§5.1): positive work in both ventricles.
    assert s["lv_work_mmhg_ml"] > 0 and s["rv_work_mmhg_ml"] > 0
    assert s["lv_work_kpa_ml"] == pytest.approx(s["lv_work_mmhg_ml"] * MMHG_TO_KPA, rel=1e-14)


@pytest.mark.parametrize("scheme", ["be", "rk4"])
def test_total_volume_conserved_every_step(scheme):
    p = R1Parameters()
    trace = run(p, beats=2, dt=1e-3, scheme=scheme)
    total = trace.volumes.sum(axis=1)
    # Each update adds N·(flows) and 1ᵀN = 0, so only round-off (~1e-15 relative) remains.
    assert np.max(np.abs(total - p.total_volume)) / p.total_volume < 1e-10


@pytest.mark.parametrize(
    ("chambers", "beats"), [(("lv",), 2), (("lv", "rv"), 1), (("la", "lv", "ra", "rv"), 1)]
)
def test_surrogate_through_coupling_reproduces_monolithic(chambers, beats):
    # LV alone over two beats (beat 2 starts from a state the coupling produced); the others one.
    p = R1Parameters()
    mono = run(p, beats=beats, dt=1e-3, scheme="be")
    sur, newton = run_surrogate(p, beats=beats, dt=1e-3, chambers=chambers)
    # Same backward-Euler equations solved through p_FE: agreement to the Newton tolerance (1e-12),
    # far inside the 0.5 % of issue 10; the system is piecewise linear so Newton takes 1 correction.
    scale = np.abs(mono.volumes).max()
    assert np.max(np.abs(sur.volumes - mono.volumes)) / scale < 1e-9
    assert np.max(np.abs(sur.pressures - mono.pressures)) < 1e-8
    assert np.array_equal(sur.valves, mono.valves)
    assert newton <= 2.2 * (len(sur.t) - 1)
    # Conservation holds when the FE chambers provide their (V_0D) volumes.
    total = sur.volumes.sum(axis=1)
    assert np.max(np.abs(total - p.total_volume)) / p.total_volume < 1e-10
    s_m, s_s = loop_summary(mono, beats - 1), loop_summary(sur, beats - 1)
    for key in ("lv_edv", "lv_esv", "lv_peak_pressure", "lv_work_mmhg_ml", "rv_work_mmhg_ml"):
        assert s_s[key] == pytest.approx(s_m[key], rel=5e-3)


def _states_over_a_beat():
    p = R1Parameters()
    trace = run(p, beats=1, dt=1e-3, scheme="be")
    return p, [state_from_volumes(trace.volumes[i], float(trace.t[i]), p) for i in range(0, 800, 37)]


@pytest.mark.parametrize("chambers", [("lv",), ("lv", "rv"), ("la", "lv", "ra", "rv")])
def test_jacobian_matches_finite_differences(chambers):
    p, states = _states_over_a_beat()
    dt = 1e-3
    checked = 0
    for st in states:
        fe = {c: st.pressure(c) + 0.37 for c in chambers}
        res = implicit_step(st, st.t + dt, dt, p, fe)
        J = res.dv0d_dp
        assert np.allclose(J, J.T, atol=1e-15)  # Schur complement of a symmetric system
        h = 1e-4
        fd = np.empty_like(J)
        same = True
        for j, c in enumerate(res.fe_chambers):
            plus, minus = dict(fe), dict(fe)
            plus[c] += h
            minus[c] -= h
            rp = implicit_step(st, st.t + dt, dt, p, plus)
            rm = implicit_step(st, st.t + dt, dt, p, minus)
            same &= np.array_equal(rp.state.valves, res.state.valves)
            same &= np.array_equal(rm.state.valves, res.state.valves)
            fd[:, j] = (rp.v0d - rm.v0d) / (2 * h)
        if not same:  # a valve switches inside ±h: the law has a kink there
            continue
        # V_0D is linear in p_FE at fixed valve states, so central differences are exact up to
        # round-off (≈ 1e-12 mL / 1e-4 mmHg).
        assert np.allclose(fd, J, rtol=1e-6, atol=1e-7), (st.t, fd, J)
        checked += 1
    assert checked >= len(states) - 2


def test_isovolumic_step_has_zero_jacobian_and_unchanged_volume():
    p = R1Parameters()
    st = initial_state(p)
    # LV pressure between LA and SA pressures: both LV valves shut, V_0D = V_n exactly.
    mid = 0.5 * (st.pressure("la") + st.pressure("sa"))
    res = implicit_step(st, 1e-3, 1e-3, p, {"lv": mid})
    v = dict(zip(VALVES, res.state.valves, strict=True))
    assert not v["mv"] and not v["av"]
    assert res.v0d[0] == st.volume("lv")
    assert res.dv0d_dp[0, 0] == 0.0


def test_implicit_step_reports_valves_and_fe_pressure():
    p = R1Parameters()
    st = initial_state(p)
    res = implicit_step(st, 1e-3, 1e-3, p, {"rv": 5.0, "lv": 3.0})
    assert res.fe_chambers == ("lv", "rv")
    k_lv, k_rv = COMPARTMENTS.index("lv"), COMPARTMENTS.index("rv")
    assert res.state.pressures[k_lv] == 3.0 and res.state.pressures[k_rv] == 5.0
    assert res.state.volumes[k_lv] == res.v0d[0]
    # LV at 3 mmHg below the LA: the mitral valve is open and fills it.
    assert res.state.valves[VALVES.index("mv")] and res.v0d[0] > st.volume("lv")


def test_bad_fe_chamber_name_and_parameters():
    p = R1Parameters()
    st = initial_state(p)
    with pytest.raises(DocumentError, match=r"fe_pressures\.aorta"):
        implicit_step(st, 1e-3, 1e-3, p, {"aorta": 10.0})
    with pytest.raises(DocumentError, match=r"circulation\.lv\.emax"):
        R1Parameters.from_dict({"lv": {"emax": 1.0}})
    with pytest.raises(DocumentError, match=r"circulation\.resistances\.sys"):
        R1Parameters.from_dict({"resistances": {"sys": -1.0}})
    with pytest.raises(DocumentError, match=r"circulation\.heart_rate"):
        R1Parameters.from_dict({"heart_rate": "fast"})
    with pytest.raises(DocumentError, match=r"circulation\.total_volume"):
        R1Parameters.from_dict({"total_volume": 1500.0})
    with pytest.raises(DocumentError, match=r"circulation\.lv\.relaxation"):
        R1Parameters.from_dict({"heart_rate": 150})  # 0.3 + 0.15 s pulse > 0.4 s cycle
    with pytest.raises(DocumentError, match=r"circulation\.initial"):
        R1Parameters.from_dict({"initial": 3})
    q = R1Parameters.from_dict({"heart_rate": 60, "lv": {"emin": 0.08}, "initial": {"v_lv": 110}})
    assert q.cycle_length == 1.0 and q.lv.emin == 0.08 and q.lv.eact == 2.4 and q.initial.v_lv == 110.0


def test_surrogate_step_converges_in_one_correction():
    p = R1Parameters()
    st = initial_state(p)
    res, it = surrogate_step(st, 1e-3, 1e-3, p, ("lv", "rv"))
    assert it <= 3
    mono = implicit_step(st, 1e-3, 1e-3, p)
    assert np.allclose(res.state.volumes, mono.state.volumes, rtol=1e-12)


def test_active_set_finds_the_unique_consistent_valve_states():
    # Brute force over all 2⁴ valve sets: exactly the consistent set(s) give one pressure vector,
    # and the active-set iteration lands on it from any starting guess.
    from solver_service.circulation.r1 import _violations, implicit_solve

    p = R1Parameters()
    rng = np.random.default_rng(11)
    trace = run(p, beats=1, dt=1e-3, scheme="be")
    for i in rng.integers(0, 800, 25):
        st = state_from_volumes(trace.volumes[i], float(trace.t[i]), p)
        fe = {"lv": float(rng.uniform(0, 130)), "ra": float(rng.uniform(0, 12))} if i % 2 else None
        consistent = []
        for guess in itertools.product([True, False], repeat=4):
            res = implicit_solve(st.volumes, st.t + 1e-3, 1e-3, p, fe, np.array(guess))
            assert not _violations(res.state.pressures, res.state.valves).any()
            consistent.append(res.state.pressures)
            # The fallback enumeration (entered at once with max_iter=1) finds the same solution.
            alt = implicit_solve(st.volumes, st.t + 1e-3, 1e-3, p, fe, np.array(guess), max_iter=1)
            assert not _violations(alt.state.pressures, alt.state.valves).any()
            consistent.append(alt.state.pressures)
        got = np.array(consistent)
        np.testing.assert_allclose(got, np.broadcast_to(got[0], got.shape), rtol=1e-12, atol=1e-10)


def test_conservation_with_arbitrary_fe_pressures():
    # The FE side may send any pressures while iterating; every returned state conserves Σ V,
    # because the FE chambers carry V_0D = V_n + Δt·(Q_in − Q_out).
    p = R1Parameters()
    rng = np.random.default_rng(2)
    st = initial_state(p)
    for i in range(400):
        fe = {
            "lv": float(rng.uniform(0, 140)),
            "rv": float(rng.uniform(0, 30)),
            "la": float(rng.uniform(0, 15)),
        }
        st = implicit_step(st, (i + 1) * 1e-3, 1e-3, p, fe).state
        assert abs(st.volumes.sum() - p.total_volume) / p.total_volume < 1e-10


def test_run_to_periodic_and_restart_from_a_trace_state():
    from solver_service.circulation.r1 import run_to_periodic

    p = R1Parameters()
    last, beats = run_to_periodic(p, tol_ml=1.0, dt=1e-3, scheme="be")
    # §3.1 transient: EDV changes −4.9, −5.3, −3.7, −2.4, −1.6, −1.0, −0.6 … mL per beat, so the
    # first change below 1 mL is between beats 7 and 8 or 8 and 9.
    assert 7 <= beats <= 9
    assert last.t[0] == pytest.approx((beats - 1) * p.cycle_length)
    again = run(p, beats=1, dt=1e-3, scheme="be", state0=last.state(0))
    np.testing.assert_allclose(again.volumes, last.volumes, rtol=1e-12)


def test_parameters_round_trip():
    p = R1Parameters.from_dict({"heart_rate": 70, "rv": {"eact": 0.6}})
    assert R1Parameters.from_dict(p.to_dict()) == p
