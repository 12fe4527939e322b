"""Adaptive time steps of a beat: a local-error estimate on cavity volumes and pressures → next Δt.

The beat's time discretisation is first order (backward-Euler R1 step, the Lumens history
update, the quasi-static FE state at each step's end), so the local error of a step of length
h is e(h) = h²/2 · |y''| + O(h³) per observed quantity y (cavity volumes in mL, pressures in
mmHg). y'' is estimated from the last three accepted states by the second divided difference
(:func:`curvature`); the next step is the one whose estimated local error is the tolerance,
times a safety factor, limited in growth and shrinkage per step and to [dt_min, dt_max]
(:func:`next_dt`). Valve events and activation onsets are kinks of the trajectory, where the
divided difference is meaningless: the step after one is ``dt_min`` and the estimate waits for
three states on one side of it (:func:`propose`).

Pure functions on small arrays; the beat loop (``protocols/beat.py``) calls :func:`propose`
after every accepted step with its recorded series, so a stopped and resumed run proposes the
same steps (the series are part of its checkpoint).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..circulation.metrics import MMHG_TO_KPA


@dataclass(frozen=True)
class StepControl:
    """Tolerances and bounds of the adaptive step.

    Attributes
    ----------
    tolerance_ml : float
        Local error allowed per step on every FE cavity volume (mL).
    tolerance_mmhg : float
        Local error allowed per step on the FE cavity pressures (mmHg), for a chamber whose
        largest pressure so far is ``reference_mmhg``; a chamber of lower pressures gets the
        proportionally smaller tolerance (an RV at 22 mmHg peak the LV's 166 mmHg's times 22/166),
        so that each chamber's peak and work are resolved to the same relative error.
    reference_mmhg : float
        The pressure of ``tolerance_mmhg`` (mmHg).
    dt_min_s, dt_max_s : float
        Bounds of the step (s); ``dt_min_s`` is also the step after a valve event or onset.
    safety : float
        Factor on the step of exactly the tolerance (< 1: the estimate lags a step).
    grow, shrink : float
        Largest and smallest ratio of one step to the previous.
    """

    tolerance_ml: float = 0.05
    tolerance_mmhg: float = 0.25
    reference_mmhg: float = 120.0
    dt_min_s: float = 0.003
    dt_max_s: float = 0.02
    safety: float = 0.8
    grow: float = 2.0
    shrink: float = 0.25

    def __post_init__(self) -> None:
        if not (self.tolerance_ml > 0 and self.tolerance_mmhg > 0 and self.reference_mmhg > 0):
            raise ValueError("step control tolerances must be positive")
        if not 0 < self.dt_min_s <= self.dt_max_s:
            raise ValueError(f"need 0 < dt_min_s <= dt_max_s, got {self.dt_min_s!r}, {self.dt_max_s!r}")
        if not (0 < self.safety <= 1 and self.grow >= 1 and 0 < self.shrink <= 1):
            raise ValueError("need 0 < safety <= 1, grow >= 1, 0 < shrink <= 1")


def curvature(t: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Second derivative estimate y'' at the last of three states: 2 × second divided difference.

    Parameters
    ----------
    t : (3,) float
        Times (s), increasing.
    y : (3, m) float
        The m observed quantities at those times.

    Returns
    -------
    (m,) float
        y'' in units of y per s²; exact for a quadratic, O(h) off otherwise.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    h1, h2 = t[1] - t[0], t[2] - t[1]
    return 2.0 * ((y[2] - y[1]) / h2 - (y[1] - y[0]) / h1) / (h1 + h2)


def local_error(h: float, ypp: NDArray[np.float64]) -> NDArray[np.float64]:
    """Local error (units of y) of one first-order step of length ``h`` (s): h²/2 |y''|."""
    return 0.5 * h * h * np.abs(np.asarray(ypp, dtype=float))


def next_dt(control: StepControl, dt_last: float, ratio: float) -> float:
    """The next step (s) from the last ``dt_last`` and the estimated error of a step of
    ``dt_last`` over the tolerance, ``ratio`` (>= 0): dt_last · safety · ratio^(−1/2), within
    the growth/shrink limits and [dt_min_s, dt_max_s]."""
    factor = control.grow if ratio <= 0 else control.safety / np.sqrt(ratio)
    factor = min(control.grow, max(control.shrink, factor))
    return float(min(control.dt_max_s, max(control.dt_min_s, dt_last * factor)))


def propose(
    control: StepControl,
    t: NDArray[np.float64],
    volumes_ml: NDArray[np.float64],
    pressures_mmhg: NDArray[np.float64],
    valves: NDArray[np.float64],
    onsets: NDArray[np.float64],
    cycle: float,
    peak_mmhg: NDArray[np.float64] | None = None,
) -> float:
    """The next step (s) after the last of the accepted states given.

    Parameters
    ----------
    t : (n,) float
        Times of the accepted states (s), the run's start included; n >= 1.
    volumes_ml, pressures_mmhg : (n, k) float
        FE cavity volumes (mL) and pressures (mmHg) at those times.
    valves : (n, v) float
        Valve states (1 open, 0 closed) at those times.
    onsets : (o,) float
        Activation onsets within the cycle (s, [0, cycle)), the cycle start 0 included.
    cycle : float
        Cycle length (s).
    peak_mmhg : (k,) float, optional
        Each chamber's largest pressure so far (mmHg): its pressure tolerance is
        ``tolerance_mmhg · max(peak, 1 mmHg) / reference_mmhg`` (None: ``tolerance_mmhg``).

    Returns
    -------
    float
        ``dt_min_s`` when the last step moved a valve, or the last state lies on an onset, or
        there are not yet three states since the last such event (then the last step is held);
        otherwise :func:`next_dt` with the largest estimated error ratio over the quantities.
    """
    t = np.asarray(t, dtype=float)
    n = t.size
    if n < 2:
        return control.dt_min_s

    def event(i: int) -> bool:
        """Whether state i is a kink: a valve moved in the step to it, or it lies on an onset."""
        moved = bool(np.any(valves[i] != valves[i - 1]))
        phase = np.mod(t[i], cycle)
        gap = np.abs(np.mod(phase - np.asarray(onsets) + 0.5 * cycle, cycle) - 0.5 * cycle)
        return moved or bool(np.any(gap < 1e-9))

    dt_last = float(t[-1] - t[-2])
    if event(n - 1):
        return control.dt_min_s
    if n < 3 or event(n - 2):
        return float(min(control.dt_max_s, max(control.dt_min_s, dt_last)))
    tol_p = control.tolerance_mmhg
    if peak_mmhg is not None:
        tol_p = tol_p * np.maximum(np.asarray(peak_mmhg, dtype=float), 1.0) / control.reference_mmhg
    y = np.concatenate(
        [
            np.asarray(volumes_ml, dtype=float)[-3:] / control.tolerance_ml,
            np.asarray(pressures_mmhg, dtype=float)[-3:] / tol_p,
        ],
        axis=1,
    )
    ratio = float(local_error(dt_last, curvature(t[-3:], y)).max())
    return next_dt(control, dt_last, ratio)


def control_of(beat: dict) -> StepControl | None:
    """The :class:`StepControl` of a parsed ``beat`` block (None: its fixed step rule):
    ``beat.step_control``'s tolerances, steps in [``dt_s``, ``dt_max_s``]."""
    sc = beat.get("step_control")
    if sc is None:
        return None
    return StepControl(
        tolerance_ml=sc["tolerance_ml"],
        tolerance_mmhg=sc["tolerance_mmhg"],
        dt_min_s=beat["dt_s"],
        dt_max_s=beat["dt_max_s"],
    )


def propose_from_series(
    control: StepControl | None, series: dict, chambers, onsets: NDArray[np.float64], cycle: float
) -> float | None:
    """:func:`propose` on a beat run's recorded series (``t``, ``valves``, ``{ch}.v_ml``,
    ``{ch}.p_kpa`` lists of the accepted states; pressures converted to mmHg; each chamber's
    peak over the whole series); None without a control (the fixed rule)."""
    if control is None:
        return None

    last = slice(-3, None)
    v = np.array([series[f"{ch}.v_ml"][last] for ch in chambers], dtype=float).T
    p = np.array([series[f"{ch}.p_kpa"][last] for ch in chambers], dtype=float).T / MMHG_TO_KPA
    peak = np.array([max(series[f"{ch}.p_kpa"]) for ch in chambers]) / MMHG_TO_KPA
    return propose(
        control, np.array(series["t"][last]), v, p, np.array(series["valves"][last]), onsets, cycle, peak
    )
