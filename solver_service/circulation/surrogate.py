"""Surrogate ventricle: the §3.1 elastance law pushed through the FE coupling interface (§3.4, §6 test 2).

A chamber listed in ``chambers`` is treated exactly like an FE cavity: its pressure p is the
unknown, the 0D step :func:`~.r1.implicit_step` is called with ``fe_pressures`` and returns
V_0D(p) and ∂V_0D/∂p, and the "FE" side is the chamber's own elastance volume
V_FE(p) = V0 + p/E(t_{n+1}). Newton on r(p) = V_FE(p) − V_0D(p) with r' = diag(1/E) − ∂V_0D/∂p
is what the FE beat does with the bordered tangent; a run through it must reproduce the
monolithic backward-Euler run.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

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
