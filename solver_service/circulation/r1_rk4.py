"""The explicit RK4 reference run of the R1 loop on Python floats, and its laws on a whole trace.

The §3.1 reference check of :func:`.r1.run` (``scheme="rk4"``) and of :mod:`.surrogate`; the same
laws as :func:`.r1.pressures` and :func:`.r1.flows`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from .activation import activation
from .network import CHAMBER_IDX, DOWN, UP, VALVE_IDX, VESSEL_IDX, network
from .parameters import R1Parameters


def scalar_rhs(params: R1Parameters) -> Callable[[float, list[float]], list[float]]:
    """dV/dt(t, V) on Python floats: the same laws as :func:`pressures`/:func:`flows`, ~10x faster
    than 8-element numpy calls, which matters for the 4 evaluations per RK4 step."""
    net = network(params)
    g = net.g.tolist()
    v0 = net.v0.tolist()
    av = net.a_vessel.tolist()
    blocks = list(
        zip(
            net.emin.tolist(),
            net.eact.tolist(),
            net.onset.tolist(),
            net.contraction.tolist(),
            net.relaxation.tolist(),
            strict=True,
        )
    )
    T = params.cycle_length
    pi = math.pi
    valve = (True, True, False, False, True, True, False, False)

    def e(t: float, b: tuple[float, float, float, float, float]) -> float:
        emin, eact, onset, tc, tr = b
        s = (t - onset) % T
        if s < tc:
            return emin + eact * 0.5 * (1.0 - math.cos(pi * s / tc))
        if s < tc + tr:
            return emin + eact * 0.5 * (1.0 + math.cos(pi * (s - tc) / tr))
        return emin

    def f(t: float, v: list[float]) -> list[float]:
        ela, elv, era, erv = (e(t, b) for b in blocks)
        a = (ela, elv, av[0], av[1], era, erv, av[2], av[3])
        p = [a[k] * (v[k] - v0[k]) for k in range(8)]
        q = []
        for j in range(8):
            x = g[j] * (p[j] - p[(j + 1) % 8])
            q.append(x if (x > 0.0 or not valve[j]) else 0.0)
        return [q[k - 1] - q[k] for k in range(8)]

    return f


def rk4_volumes(
    v: list[float], t0: float, dt: float, steps: int, params: R1Parameters
) -> NDArray[np.float64]:
    """Volumes (steps + 1, 8) of classical RK4 from volumes ``v`` at t0 (Python floats: fast)."""
    f = scalar_rhs(params)
    out = np.empty((steps + 1, 8))
    out[0] = v
    h2, h6 = dt / 2.0, dt / 6.0
    for i in range(1, steps + 1):
        t = t0 + (i - 1) * dt
        k1 = f(t, v)
        k2 = f(t + h2, [x + h2 * k for x, k in zip(v, k1, strict=True)])
        k3 = f(t + h2, [x + h2 * k for x, k in zip(v, k2, strict=True)])
        k4 = f(t + dt, [x + dt * k for x, k in zip(v, k3, strict=True)])
        v = [x + h6 * (a + 2.0 * b + 2.0 * c + d) for x, a, b, c, d in zip(v, k1, k2, k3, k4, strict=True)]
        out[i] = v
    return out


def laws_batch(
    volumes: NDArray[np.float64], t: NDArray[np.float64], params: R1Parameters
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Pressures (n, 8), diode flows (n, 8) and valve states (n, 4) for volumes (n, 8) at times (n,)."""
    net = network(params)
    a = np.empty_like(volumes)
    phi = activation(t[:, None], net.onset, net.contraction, net.relaxation, params.cycle_length)
    a[:, CHAMBER_IDX] = net.emin + net.eact * phi
    a[:, VESSEL_IDX] = net.a_vessel
    p = a * (volumes - net.v0)
    q = net.g * (p[:, UP] - p[:, DOWN])
    q[:, VALVE_IDX] = np.maximum(q[:, VALVE_IDX], 0.0)
    return p, q, q[:, VALVE_IDX] > 0.0
