"""``beat.time_scheme`` bdf2: the second-order steps of the states that carry time error.

The 3D body is quasi-static, so a beat's time error lives in its ODE states: the R1 loop's
volumes (protocols/zero_d.py :func:`bdf2_base`, variable-step BDF2) and the Lumens
contractile-element length Lsc (mechanics/lumens.py ``update(ls_n=...)``, integrated exactly
for Ls linear over the step). Each is checked here against an exact or converged solution by
its observed order, and the scheme's beat by a stopped-and-resumed run.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from solver_service.circulation import r1
from solver_service.circulation.parameters import R1Parameters
from solver_service.mechanics.lumens import LumensParameters, LumensState, active_fibre_stress, update
from solver_service.protocols.zero_d import CirculationStep, bdf2_base


def _orders(errors):
    return [float(np.log2(a / b)) for a, b in itertools.pairwise(errors)]


def test_bdf2_base_is_second_order_on_an_exact_ode_with_variable_steps():
    # y' = −λ (y − sin t), exact y = A e^{−λt} + λ (λ sin t − cos t)/(1 + λ²); the implicit
    # update y_{n+1} = y_b + h f(t_{n+1}, y_{n+1}) solved in closed form. Steps alternate
    # Δt and 1.6 Δt (ω = 1.6 and 1/1.6), the first by backward Euler as after a valve event.
    lam = 20.0
    a0 = 1.0

    def exact(t):
        return (a0 + lam / (1 + lam**2)) * np.exp(-lam * t) + lam * (lam * np.sin(t) - np.cos(t)) / (
            1 + lam**2
        )

    def run(h0, second):
        t, y, prev = 0.0, exact(0.0), None
        k = 0
        while t < 1.0 - 1e-12:
            dt = min(h0 * (1.6 if k % 2 else 1.0), 1.0 - t)
            if second and prev is not None:
                (yb,), h = bdf2_base(np.array([y]), np.array([prev[0]]), dt, prev[1])
            else:
                yb, h = y, dt
            y_new = (yb + h * lam * np.sin(t + dt)) / (1 + h * lam)
            prev, y, t, k = (y, dt), y_new, t + dt, k + 1
        return abs(y - exact(1.0))

    hs = [0.02, 0.01, 0.005, 0.0025]
    be = _orders([run(h, False) for h in hs])
    bdf = _orders([run(h, True) for h in hs])
    # the observed orders approach 1 and 2; ±0.15 covers the pre-asymptotic drift at these h
    assert all(abs(o - 1.0) < 0.15 for o in be), be
    assert all(abs(o - 2.0) < 0.15 for o in bdf), bdf
    # the weights of V_b sum to one: Σ V is conserved as by backward Euler
    vb, _ = bdf2_base(np.ones(3), np.ones(3), 0.003, 0.007)
    np.testing.assert_allclose(vb, 1.0, rtol=1e-15)


def test_bdf2_r1_loop_converges_at_second_order_against_rk4():
    # The R1 loop alone through one periodic beat (four valve events), through the coupling's
    # CirculationStep with no FE chamber, Euler restarted after each valve event as the beat
    # does; reference RK4 at 10 µs (its own error ~1e-9 mL). Measured max volume errors:
    # backward Euler 0.80 / 0.42 / 0.21 mL at 4 / 2 / 1 ms (order 0.95-0.98), BDF2 0.39 / 0.15 /
    # 0.047 mL (order 1.4 -> 1.7: each valve event's kink costs a local O(Δt²) that the
    # pre-asymptotic range shows). Bounds: BDF2 order > 1.5 at the finest pair and every error
    # below half of Euler's at the same step.
    p = R1Parameters()
    trace, _ = r1.run_to_periodic(p, tol_ml=1e-3, max_beats=60, dt=1e-4, scheme="rk4")
    s0 = trace.state(-1)
    T = p.cycle_length
    ref = r1.run(p, beats=1, dt=1e-5, scheme="rk4", state0=s0)

    def run(dt, second):
        s, prev, out = s0, None, [s0.volumes]
        for _ in range(round(T / dt)):
            zd = CirculationStep(s, s.t + dt, dt, p, (), prev if second else None)
            zd(np.zeros(0))
            new = zd.last.state
            prev = None if np.any(new.valves != s.valves) else (s.volumes, dt)
            s = new
            out.append(s.volumes)
        return float(np.abs(np.array(out) - ref.volumes[:: round(dt / 1e-5)]).max())

    hs = [4e-3, 2e-3, 1e-3]
    be = [run(h, False) for h in hs]
    bdf = [run(h, True) for h in hs]
    assert _orders(be)[-1] == pytest.approx(1.0, abs=0.1)
    assert _orders(bdf)[-1] > 1.5, bdf
    assert all(b < 0.5 * e for b, e in zip(bdf, be, strict=True)), (bdf, be)


def _lsc_reference(ls_of_t, lsc0, t_end, params):
    k = params.v_max / params.lse_iso
    sol = solve_ivp(
        lambda t, y: k * (ls_of_t(t) - y - params.lse_iso), (0.0, t_end), [lsc0], rtol=1e-12, atol=1e-14
    )
    return float(sol.y[0, -1])


def test_lsc_with_ls_linear_over_the_step_is_exact_for_a_linear_ls():
    # dLsc/dt = (v_max/Lse_iso)(Ls − Lsc − Lse_iso) with Ls linear in t: the ls_n update is its
    # exact solution for any step (to the ODE solver's 1e-12); the frozen-Ls update is not.
    params = LumensParameters()
    ls0, ls1, lsc0 = 2.20, 2.05, 2.13
    for dt in (1e-3, 5e-3, 2e-2):
        ref = _lsc_reference(lambda t, dt=dt: ls0 + (ls1 - ls0) * t / dt, lsc0, dt, params)
        lin = update(
            np.array([lsc0]), np.array([1.0]), 0.1, dt, np.array([ls1]), params, ls_n=np.array([ls0])
        )[0]
        frozen = update(np.array([lsc0]), np.array([1.0]), 0.1, dt, np.array([ls1]), params)[0]
        assert lin[0] == pytest.approx(ref, abs=1e-11)
        assert abs(frozen[0] - ref) > 1e-4  # a 0.15 µm shortening: the frozen step's lag shows


def test_lsc_with_ls_linear_is_second_order_for_a_smooth_ls():
    # Ls(t) = 2.1 + 0.1 sin(2π t/0.4) over 0.2 s (the speed of ejection's shortening): the
    # observed order of Lsc(0.2 s) is 1 with Ls frozen over a step and 2 with Ls linear.
    params = LumensParameters()

    def ls(t):
        return 2.1 + 0.1 * np.sin(2 * np.pi * t / 0.4)

    ref = _lsc_reference(ls, 2.06, 0.2, params)

    def run(dt, linear):
        lsc, t = np.array([2.06]), 0.0
        for _ in range(round(0.2 / dt)):
            lsc = update(
                lsc,
                np.array([1.0]),
                t,
                dt,
                np.array([ls(t + dt)]),
                params,
                ls_n=np.array([ls(t)]) if linear else None,
            )[0]
            t += dt
        return abs(lsc[0] - ref)

    hs = [4e-3, 2e-3, 1e-3, 5e-4]
    frozen = _orders([run(h, False) for h in hs])
    linear = _orders([run(h, True) for h in hs])
    print("observed orders: frozen", frozen, "linear", linear)
    # k Δt = 0.7 at 4 ms: the orders approach 1 and 2 from below; ±0.1 at the finest pair
    assert abs(frozen[-1] - 1.0) < 0.1 and abs(linear[-1] - 2.0) < 0.1, (frozen, linear)
    assert all(1.7 < o < 2.1 for o in linear), linear


def test_the_whole_lumens_step_is_second_order_with_ls_linear_and_the_exact_c():
    # The sarcomere's two ODEs (Lsc and C, physiology.md §2.1) under a prescribed Ls(t) through
    # a twitch (rise, plateau, decay: t from 0.02 to 0.42 s after onset); reference solve_ivp
    # at 1e-11. beat.time_scheme bdf2's step (Ls linear, C exact with C_L and T at the midpoint
    # Lsc) is second order in both states and in σ_f; the default's (Ls frozen, explicit C) first.
    params = LumensParameters(c_update="exact")
    euler = LumensParameters()
    from solver_service.mechanics.lumens import contractility_rate

    def ls(t):
        return 2.15 - 0.12 * np.sin(np.pi * (t - 0.02) / 0.4)

    t0, t1 = 0.02, 0.42
    k = params.v_max / params.lse_iso

    def rhs(t, y):
        return [k * (ls(t) - y[0] - params.lse_iso), float(contractility_rate(y[0], y[1], t, params))]

    y0 = [ls(t0) - params.lse_iso, 0.05]
    ref = solve_ivp(rhs, (t0, t1), y0, method="Radau", rtol=1e-11, atol=1e-13).y[:, -1]

    def run(dt, second):
        lsc, c, t = np.array([y0[0]]), np.array([y0[1]]), t0
        for _ in range(round((t1 - t0) / dt)):
            lsc, c, _, _ = update(
                lsc,
                c,
                t,
                dt,
                np.array([ls(t + dt)]),
                params if second else euler,
                ls_n=np.array([ls(t)]) if second else None,
            )
            t += dt
        return max(abs(lsc[0] - ref[0]), abs(c[0] - ref[1]) / 2.0)

    hs = [4e-3, 2e-3, 1e-3, 5e-4]
    first = _orders([run(h, False) for h in hs])
    second = _orders([run(h, True) for h in hs])
    print("observed orders: default", first, "bdf2", second)
    assert abs(first[-1] - 1.0) < 0.15, first
    assert abs(second[-1] - 2.0) < 0.15, second


@pytest.mark.parametrize("mode", ["euler", "exact"])
@pytest.mark.parametrize("dt", [1e-3, 6e-3])
def test_the_linear_ls_tangent_matches_finite_differences(dt, mode):
    rng = np.random.default_rng(7)
    n = 30
    params = LumensParameters(sigma_scale=0.8, c_update=mode)
    i4_n = rng.uniform(0.9, 1.35, n)
    i4 = i4_n * rng.uniform(0.97, 1.03, n)
    ls_n = params.ls_ref * np.sqrt(i4_n)
    state = LumensState(ls_n - rng.uniform(0.0, 0.06, n), rng.uniform(0.5, 2.2, n))
    t = rng.uniform(0.05, 0.5, n)
    new, _s, d = active_fibre_stress(i4, state, t, dt, params, i4_n=i4_n)
    h = 1e-7
    sp = active_fibre_stress(i4 + h, state, t, dt, params, i4_n=i4_n)[1]
    sm = active_fibre_stress(i4 - h, state, t, dt, params, i4_n=i4_n)[1]
    # σ is quadratic in Ls at fixed history and Ls = Ls_ref √I4 is smooth: central differences
    # at h = 1e-7 are good to ~1e-8 relative, so 1e-6 is a strict check
    assert np.all(new.lsc > params.lsc0)  # every point on the active branch
    np.testing.assert_allclose(d, (sp - sm) / (2 * h), rtol=1e-6)
    if mode == "exact":  # its C_L and T at the midpoint Lsc: not the frozen step's C
        return
    # without motion over the step (I4_n = I4) the stress differs from the frozen step's only by
    # the Lsc update's weights: equal Ls at both ends is the same ODE
    same = active_fibre_stress(i4, state, t, dt, params, i4_n=i4)[1]
    np.testing.assert_allclose(same, active_fibre_stress(i4, state, t, dt, params)[1], rtol=1e-12)


def test_a_resumed_bdf2_beat_is_the_uninterrupted_one_bit_for_bit():
    # The scheme's two-step history (the 0D volumes at t − Δt and the Lumens I4 at t) travels in
    # the resume block (beat_state.py ``volumes_prev``, ``i4``; the factor's origin carries the
    # I4 of its active law): stopped in the loop after step 4, through the service's NPZ and
    # resumed, the run is the uninterrupted one to the bit. The beat has a valve event inside the
    # window (the mitral valve closes), so a BDF2 restart by Euler is exercised too.
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from lv_beat_fixture import beat_request
    from test_beat_resume import _run, _through_npz, max_difference

    doc = beat_request((4, 2, 1), beats=1, dt=0.002, prerun_beats=2, state_every_ms=4.0, strategy="secant")
    doc["solver"]["rtol"] = 1e-5
    doc["beat"]["time_scheme"] = "bdf2"
    direct, _seen = _run(doc, until=0.016)
    valves = np.asarray(direct.series["valves"])
    assert np.any(valves[1:] != valves[:-1]), "no valve event in the window"
    first, _ = _run(doc, until=0.008)
    partial = _through_npz(first)
    r = partial.beat["resume"]
    assert r["volumes_prev"] is not None and r["i4"] is not None
    second, _ = _run(doc, until=0.016, resume=partial)
    assert max_difference(direct, second) == 0.0
    # and the scheme is not the default's: the same request by Euler differs
    del doc["beat"]["time_scheme"]
    euler, _ = _run(doc, until=0.016)
    assert max_difference(direct, euler) > 1e-6


def test_a_bad_time_scheme_names_its_field():
    from shared.documents.errors import DocumentError
    from shared.documents.request_beat import beat_block

    with pytest.raises(DocumentError) as err:
        beat_block({"time_scheme": "rk4"})
    assert err.value.path == "beat.time_scheme" and "bdf2" in str(err.value)
    assert "time_scheme" not in beat_block({})  # the default leaves stored requests' digests alone
    assert beat_block({"time_scheme": "bdf2"})["time_scheme"] == "bdf2"
