"""The R1 circulation step as the coupling's 0D side (units: FE kPa, mm³ ↔ 0D mmHg, mL).

:class:`CirculationStep` wraps :func:`solver_service.circulation.r1.implicit_step` (backward
Euler) or, given the volumes of the step before, the variable-step BDF2 of
:func:`bdf2_base` through :func:`~solver_service.circulation.r1.implicit_solve`, for one
time step (state at t_n committed, t_{n+1}, Δt) as the ``zero_d`` callable of
:func:`solver_service.mechanics.coupling.solve_step`: cavity pressures P (kPa, in the order of
``chambers``) in, V0D (mm³) and dV0D/dP (mm³/kPa) out. It keeps the last 0D result so that
the caller commits the 0D state that belongs to the converged pressures.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..circulation.metrics import MMHG_TO_KPA
from ..circulation.r1 import R1State, StepResult, implicit_solve, implicit_step

ML_TO_MM3 = 1000.0


def bdf2_base(
    v_n: NDArray[np.float64], v_prev: NDArray[np.float64], dt: float, dt_prev: float
) -> tuple[NDArray[np.float64], float]:
    """(V_b, h) of the variable-step BDF2 step V_{n+1} = V_b + h·f(t_{n+1}, V_{n+1}).

    With ω = Δt/Δt_prev: V_b = ((1 + ω)²·V_n − ω²·V_{n−1})/(1 + 2ω), h = Δt·(1 + ω)/(1 + 2ω)
    (ω = 1: (4V_n − V_{n−1})/3 and 2Δt/3). Second order and A-stable; the weights of V_b sum to
    one, so Σ V is conserved as by backward Euler. ``v_n``, ``v_prev`` (8,) mL; steps in s.
    """
    w = dt / dt_prev
    return ((1.0 + w) ** 2 * v_n - w**2 * v_prev) / (1.0 + 2.0 * w), dt * (1.0 + w) / (1.0 + 2.0 * w)


class CirculationStep:
    """``zero_d(P)`` for one step of R1 with ``chambers`` as FE cavities: backward Euler, or
    BDF2 (:func:`bdf2_base`) when ``previous`` = (V_{n−1} (8,) mL, t_n − t_{n−1} s) is given."""

    def __init__(
        self,
        state_n: R1State,
        t_next: float,
        dt: float,
        params,
        chambers: Sequence[str],
        previous: tuple[NDArray[np.float64], float] | None = None,
    ):
        self.state_n, self.t_next, self.dt, self.params = state_n, t_next, dt, params
        self.chambers = tuple(chambers)
        self.base = None if previous is None else bdf2_base(state_n.volumes, previous[0], dt, previous[1])
        self.last: StepResult | None = None
        self.calls = 0

    def __call__(self, P: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        p_mmhg = {c: float(p) / MMHG_TO_KPA for c, p in zip(self.chambers, P, strict=True)}
        if self.base is None:
            res = implicit_step(self.state_n, self.t_next, self.dt, self.params, p_mmhg)
        else:
            v_b, h = self.base
            res = implicit_solve(v_b, self.t_next, h, self.params, p_mmhg, self.state_n.valves)
        self.last = res
        self.calls += 1
        order = [res.fe_chambers.index(c) for c in self.chambers]
        v = res.v0d[order] * ML_TO_MM3
        d = res.dv0d_dp[np.ix_(order, order)] * (ML_TO_MM3 / MMHG_TO_KPA)
        return v, d
