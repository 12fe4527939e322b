"""The R1 circulation step as the coupling's 0D side (units: FE kPa, mm³ ↔ 0D mmHg, mL).

:class:`CirculationStep` wraps :func:`solver_service.circulation.r1.implicit_step` for one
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
from ..circulation.r1 import R1State, StepResult, implicit_step

ML_TO_MM3 = 1000.0


class CirculationStep:
    """``zero_d(P)`` for one backward-Euler step of R1 with ``chambers`` as FE cavities."""

    def __init__(self, state_n: R1State, t_next: float, dt: float, params, chambers: Sequence[str]):
        self.state_n, self.t_next, self.dt, self.params = state_n, t_next, dt, params
        self.chambers = tuple(chambers)
        self.last: StepResult | None = None
        self.calls = 0

    def __call__(self, P: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        p_mmhg = {c: float(p) / MMHG_TO_KPA for c, p in zip(self.chambers, P, strict=True)}
        res = implicit_step(self.state_n, self.t_next, self.dt, self.params, p_mmhg)
        self.last = res
        self.calls += 1
        order = [res.fe_chambers.index(c) for c in self.chambers]
        v = res.v0d[order] * ML_TO_MM3
        d = res.dv0d_dp[np.ix_(order, order)] * (ML_TO_MM3 / MMHG_TO_KPA)
        return v, d
