"""Surrogate ventricle: the §3.1 elastance law pushed through the FE coupling interface (§3.4, §6 test 2).

A chamber listed in ``chambers`` is treated exactly like an FE cavity: its pressure p is the
unknown, the 0D step :func:`~.r1.implicit_step` is called with ``fe_pressures`` and returns
V_0D(p) and ∂V_0D/∂p, and the "FE" side is the chamber's own elastance volume
V_FE(p) = V0 + p/E(t_{n+1}). Newton on r(p) = V_FE(p) − V_0D(p) with r' = diag(1/E) − ∂V_0D/∂p
is what the FE beat does with the bordered tangent; a run through it must reproduce the
monolithic backward-Euler run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .activation import elastance
from .chamber_law import CAP_ML, ChamberLaw, law_arrays
from .parameters import R1Parameters
from .r1 import COMPARTMENTS, R1State, StepResult, Trace, implicit_step, run


def surrogate_step(
    state_n: R1State,
    t_next: float,
    dt: float,
    params: R1Parameters,
    chambers: Sequence[str] = ("lv",),
    rtol: float = 1e-12,
    max_iter: int = 25,
) -> tuple[StepResult, int]:
    """Solve p of the surrogate chambers so that V_FE(p) = V_0D(p); returns (step, Newton iterations).

    Converged when max |V_FE − V_0D| / V_FE < ``rtol`` (the FE beat uses 1e-4, §3.4).
    """
    names = tuple(c for c in ("la", "lv", "ra", "rv") if c in chambers)
    blocks = [getattr(params, c) for c in names]
    e = np.array([float(elastance(b, t_next, params.cycle_length)) for b in blocks])
    v0 = np.array([b.v0 for b in blocks])
    p = np.array([state_n.pressures[COMPARTMENTS.index(c)] for c in names])
    for it in range(1, max_iter + 1):
        res = implicit_step(state_n, t_next, dt, params, dict(zip(names, p, strict=True)))
        v_fe = v0 + p / e
        r = v_fe - res.v0d
        if np.max(np.abs(r) / np.abs(v_fe)) < rtol:
            return res, it
        p = p - np.linalg.solve(np.diag(1.0 / e) - res.dv0d_dp, r)
    raise RuntimeError(f"surrogate coupling did not converge at t = {t_next} s")


def run_surrogate(
    params: R1Parameters, beats: int, dt: float, chambers: Sequence[str] = ("lv",), rtol: float = 1e-12
) -> tuple[Trace, int]:
    """A 0D run with ``chambers`` going through the coupling interface; returns (trace, Newton iterations)."""
    count = [0]

    def step(state: R1State, t_next: float, dt_: float, p: R1Parameters) -> R1State:
        res, it = surrogate_step(state, t_next, dt_, p, chambers, rtol)
        count[0] += it
        return res.state

    return run(params, beats=beats, dt=dt, step=step), count[0]


# --------------------------------------------------------------------------- fast periodic beats
# The calibration and the envelope run R1 (an FE heart's 0D surrogate: chambers replaced by their
# fitted elastance laws) to its periodic beat thousands of times; compiled, an RK4 beat is ~40x
# faster than r1.run's Python-float RK4 (1.5 vs 62 ms for 3 beats at 1 ms)


def _rk4_kernel():
    from numba import njit

    cap = CAP_ML

    @njit(cache=True)
    def beat(  # pragma: no cover
        v, t0, dt, n, T, g, v0, av, emin, eact, pc, pk, pb, vref, ves, onset, tc, tr, out_v, out_p
    ):
        chamber = (0, 1, 4, 5)
        vessel = (2, 3, 6, 7)
        valve = (True, True, False, False, True, True, False, False)
        p = np.empty(8)
        q = np.empty(8)
        k = np.empty((4, 8))
        x = np.empty(8)

        def rhs(t, y, dy):
            for c in range(4):
                s = (t - onset[c]) % T
                if s < tc[c]:
                    phi = 0.5 * (1.0 - np.cos(np.pi * s / tc[c]))
                elif s < tc[c] + tr[c]:
                    phi = 0.5 * (1.0 + np.cos(np.pi * (s - tc[c]) / tr[c]))
                else:
                    phi = 0.0
                j = chamber[c]  # the chamber law (chamber_law.py; R1's when pc = pk = 0, ves = v0)
                p[j] = emin[c] * (y[j] - v0[j]) + pc[c] + phi * eact[c] * (y[j] - ves[c])
                if pk[c] != 0.0:  # C1 linear beyond vref + CAP_ML (outside every fitted beat)
                    u = y[j] - vref[c]
                    if u <= cap:
                        p[j] += pk[c] * np.exp(pb[c] * u)
                    else:
                        p[j] += pk[c] * np.exp(pb[c] * cap) * (1.0 + pb[c] * (u - cap))
                j = vessel[c]
                p[j] = av[c] * (y[j] - v0[j])
            for j in range(8):
                f = g[j] * (p[j] - p[(j + 1) % 8])
                q[j] = f if (f > 0.0 or not valve[j]) else 0.0
            for j in range(8):
                dy[j] = q[j - 1] - q[j]

        y = v.copy()
        out_v[0] = y
        for i in range(1, n + 1):
            t = t0 + (i - 1) * dt
            rhs(t, y, k[0])
            for j in range(8):
                x[j] = y[j] + 0.5 * dt * k[0, j]
            rhs(t + 0.5 * dt, x, k[1])
            for j in range(8):
                x[j] = y[j] + 0.5 * dt * k[1, j]
            rhs(t + 0.5 * dt, x, k[2])
            for j in range(8):
                x[j] = y[j] + dt * k[2, j]
            rhs(t + dt, x, k[3])
            for j in range(8):
                y[j] += dt / 6.0 * (k[0, j] + 2.0 * k[1, j] + 2.0 * k[2, j] + k[3, j])
            out_v[i] = y
        for i in range(n + 1):  # the laws at the stored volumes (pressures for the metrics)
            rhs(t0 + i * dt, out_v[i], x)
            out_p[i] = p
        return y

    return beat


_KERNELS: dict[str, Callable[..., Any] | None] = {}  # None: numba missing


def rk4_beats(
    params: R1Parameters,
    volumes0: NDArray[np.float64],
    beats: int = 1,
    dt: float = 1e-3,
    laws: dict[str, ChamberLaw] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Volumes and pressures ((beats·n + 1, 8), mL and mmHg) of classical RK4 from ``volumes0`` (8,)
    at t = 0, n = T/dt steps per beat: the same scheme as ``r1.run(scheme="rk4")``, compiled.

    ``laws``: chambers whose R1 law is replaced by a fitted :class:`~.chamber_law.ChamberLaw`
    (the FE heart's surrogate); these need the compiled kernel (numba)."""
    from .network import network
    from .r1_rk4 import laws_batch, rk4_volumes

    T = params.cycle_length
    n = round(T / dt)
    if n < 1 or abs(n * dt - T) > 1e-9 * T:
        raise ValueError(f"dt = {dt} s must divide the cycle length {T} s")
    if "beat" not in _KERNELS:
        try:
            _KERNELS["beat"] = _rk4_kernel()
        except ImportError:  # no numba: r1's Python-float RK4, the same scheme (~40x slower)
            _KERNELS["beat"] = None
    kernel = _KERNELS["beat"]
    if kernel is None:
        if laws:
            raise RuntimeError("fitted chamber laws need numba (the compiled RK4 kernel)")
        v = rk4_volumes(np.asarray(volumes0, dtype=float).tolist(), 0.0, dt, beats * n, params)
        p, _, _ = laws_batch(v, np.arange(beats * n + 1) * dt, params)
        return v, p
    net = network(params)
    emin, eact, pc, pk, pb, vref, ves = law_arrays(params, laws)
    out_v = np.empty((beats * n + 1, 8))
    out_p = np.empty((beats * n + 1, 8))
    v = np.asarray(volumes0, dtype=float).copy()
    for b in range(beats):
        s = slice(b * n, (b + 1) * n + 1)
        v = kernel(
            v, b * T, dt, n, T, net.g, net.v0, net.a_vessel, emin, eact, pc, pk, pb, vref, ves,
            net.onset, net.contraction, net.relaxation, out_v[s], out_p[s],
        )  # fmt: skip
    return out_v, out_p


def stable_dt(params: R1Parameters, laws: dict[str, ChamberLaw] | None, dt: float = 1e-3) -> float:
    """The largest step T/n ≤ ``dt`` (s) at which RK4 stays stable with the fitted ``laws``.

    A chamber's stiffest eigenvalue is about (g_in + g_out)·∂p/∂V, ∂p/∂V of its EDPVR at
    its largest (vref + CAP_ML, beyond which the law is linear) plus its ees; RK4's real-axis
    limit is λΔt < 2.78, and 2 is asked. R1's own laws (no ``laws``) keep ``dt``.
    """
    from .network import CHAMBERS, network

    T = params.cycle_length
    g = network(params).g
    lam = 0.0
    for c, law in (laws or {}).items():
        j = (0, 1, 4, 5)[CHAMBERS.index(c)]
        dpdv = law.pk * law.pb * np.exp(law.pb * CAP_ML) + law.ees
        lam = max(lam, (g[j - 1] + g[j]) * dpdv)
    n = max(round(T / dt), int(np.ceil(T * lam / 2.0)))
    return T / n


def periodic_beat(
    params: R1Parameters,
    volumes0: NDArray[np.float64] | None = None,
    tol_ml: float = 1e-7,
    max_beats: int = 400,
    dt: float = 1e-3,
    laws: dict[str, ChamberLaw] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """The periodic beat of R1 by RK4 (:func:`rk4_beats`), beat after beat from ``volumes0``
    (default the §3.1 initial state) until every compartment volume at the beat boundary changes
    by less than ``tol_ml`` (mL); returns (volumes, pressures) of that beat ((n + 1, 8)) and the
    beats run. RuntimeError if ``max_beats`` pass. ``laws``: as in :func:`rk4_beats`."""
    from .r1 import initial_state

    v = initial_state(params).volumes if volumes0 is None else np.asarray(volumes0, dtype=float)
    for k in range(1, max_beats + 1):
        vol, pres = rk4_beats(params, v, 1, dt, laws)
        if np.max(np.abs(vol[-1] - v)) < tol_ml:
            return vol, pres, k
        v = vol[-1]
    raise RuntimeError(f"R1 reached no periodic beat (boundary change < {tol_ml} mL) in {max_beats} beats")
