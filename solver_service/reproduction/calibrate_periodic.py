"""The periodic 0D beat the calibration and the envelope evaluate, by Anderson-accelerated shooting.

The periodic beat is the fixed point of the beat map Φ: the eight compartment volumes at a beat
boundary → those one beat later (:func:`~solver_service.circulation.surrogate.rk4_beats`). Plain
iteration v ← Φ(v) (:func:`~solver_service.circulation.surrogate.periodic_beat`) converges at the
rate of the slowest mode, the arterial and venous pools' exchange (time constants of one or more
beats): tens of beats per trial point to reach 1e-9 mL. Anderson acceleration (type II, a memory
of a few beats; Walker & Ni 2011, SIAM J. Numer. Anal. 49:1715) combines the last beats' residuals
f = Φ(v) − v into the next boundary state and reaches the same criterion in a few beats. The
criterion is the plain iteration's: the returned beat itself starts at v and ends within
``tol_ml`` of it, so the result is a periodic beat to the same tolerance, whatever the path.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

# beats of memory: the slow modes are two or three (arterial, venous, pulmonary pools); more
# columns make the least-squares problem ill-conditioned near convergence
MEMORY = 4


def anderson_periodic_beat(
    params,
    volumes0: NDArray[np.float64] | None = None,
    tol_ml: float = 1e-9,
    max_beats: int = 2000,
    dt: float = 1e-3,
    laws=None,
    memory: int = MEMORY,
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """The periodic beat of a 0D circulation: (volumes (n + 1, 8) mL, pressures (n + 1, 8) mmHg,
    beats run), as :func:`~solver_service.circulation.surrogate.periodic_beat` (same arguments,
    same criterion: every boundary volume within ``tol_ml`` mL after one beat) with the boundary
    state updated by Anderson acceleration of depth ``memory``.

    Safeguards: a proposal with a negative or non-finite volume, a residual that grew tenfold over
    the last, or a beat from a proposal that is not finite (a chamber driven outside its fitted
    laws) clears the memory and goes on from the plain step Φ(v). RuntimeError after
    ``max_beats`` beats, or where a beat from a plain step is not finite (no periodic beat)."""
    from solver_service.circulation.r1 import initial_state
    from solver_service.circulation.surrogate import rk4_beats

    v = initial_state(params).volumes if volumes0 is None else np.asarray(volumes0, dtype=float)
    v = np.array(v, dtype=float)
    xs: list[NDArray[np.float64]] = []
    fs: list[NDArray[np.float64]] = []
    last = np.inf
    plain = v.copy()  # the last state reached by a plain step (or the start): the fallback
    accelerated = False
    for k in range(1, max_beats + 1):
        vol, pres = rk4_beats(params, v, 1, dt, laws)
        phi = vol[-1]
        if not np.all(np.isfinite(vol)):
            if not accelerated:
                raise RuntimeError("the 0D beat is not finite (a chamber outside its fitted laws)")
            v, xs, fs, last, accelerated = plain.copy(), [], [], np.inf, False  # back to the plain path
            continue
        f = phi - v
        norm = float(np.max(np.abs(f)))
        if norm < tol_ml:
            return vol, pres, k
        if norm > 10.0 * last:  # the acceleration overshot: plain steps from here
            xs, fs = [], []
        last = norm
        plain = phi.copy()
        xs.append(v.copy())
        fs.append(f)
        if len(xs) > memory + 1:
            xs.pop(0)
            fs.pop(0)
        nxt = phi
        if len(xs) >= 2:
            dx = np.diff(np.array(xs), axis=0).T  # (8, m)
            df = np.diff(np.array(fs), axis=0).T
            gamma, *_ = np.linalg.lstsq(df, f, rcond=1e-12)
            nxt = phi - (dx + df) @ gamma
            if not np.all(np.isfinite(nxt)) or np.any(nxt <= 0.0):
                nxt, xs, fs = phi, [], []
        accelerated = nxt is not phi
        v = nxt
    raise RuntimeError(f"R1 reached no periodic beat (boundary change < {tol_ml} mL) in {max_beats} beats")


__all__ = ["MEMORY", "anderson_periodic_beat"]
