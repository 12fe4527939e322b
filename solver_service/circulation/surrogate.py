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

    @njit(cache=True)
    def beat(v, t0, dt, n, T, g, v0, av, emin, eact, onset, tc, tr, out_v, out_p):  # pragma: no cover
        chamber = (0, 1, 4, 5)
        vessel = (2, 3, 6, 7)
        valve = (True, True, False, False, True, True, False, False)
        a = np.empty(8)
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
                a[chamber[c]] = emin[c] + eact[c] * phi
                a[vessel[c]] = av[c]
            for j in range(8):
                p[j] = a[j] * (y[j] - v0[j])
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
    params: R1Parameters, volumes0: NDArray[np.float64], beats: int = 1, dt: float = 1e-3
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Volumes and pressures ((beats·n + 1, 8), mL and mmHg) of classical RK4 from ``volumes0`` (8,)
    at t = 0, n = T/dt steps per beat: the same scheme as ``r1.run(scheme="rk4")``, compiled."""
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
        v = rk4_volumes(np.asarray(volumes0, dtype=float).tolist(), 0.0, dt, beats * n, params)
        p, _, _ = laws_batch(v, np.arange(beats * n + 1) * dt, params)
        return v, p
    net = network(params)
    out_v = np.empty((beats * n + 1, 8))
    out_p = np.empty((beats * n + 1, 8))
    v = np.asarray(volumes0, dtype=float).copy()
    for b in range(beats):
        s = slice(b * n, (b + 1) * n + 1)
        v = kernel(
            v, b * T, dt, n, T, net.g, net.v0, net.a_vessel, net.emin, net.eact,
            net.onset, net.contraction, net.relaxation, out_v[s], out_p[s],
        )  # fmt: skip
    return out_v, out_p


def periodic_beat(
    params: R1Parameters,
    volumes0: NDArray[np.float64] | None = None,
    tol_ml: float = 1e-7,
    max_beats: int = 400,
    dt: float = 1e-3,
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """The periodic beat of R1 by RK4 (:func:`rk4_beats`), beat after beat from ``volumes0``
    (default the §3.1 initial state) until every compartment volume at the beat boundary changes
    by less than ``tol_ml`` (mL); returns (volumes, pressures) of that beat ((n + 1, 8)) and the
    beats run. RuntimeError if ``max_beats`` pass."""
    from .r1 import initial_state

    v = initial_state(params).volumes if volumes0 is None else np.asarray(volumes0, dtype=float)
    for k in range(1, max_beats + 1):
        vol, pres = rk4_beats(params, v, 1, dt)
        if np.max(np.abs(vol[-1] - v)) < tol_ml:
            return vol, pres, k
        v = vol[-1]
    raise RuntimeError(f"R1 reached no periodic beat (boundary change < {tol_ml} mL) in {max_beats} beats")
