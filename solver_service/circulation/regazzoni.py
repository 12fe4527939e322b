"""Regazzoni et al. 2022 closed loop, our implementation, ``../shared/docs/physiology.md`` §3.2.

The cross-check of this package against a public implementation (PyPI ``circulation`` 0.4.0,
``Regazzoni2020``): same equations, same defaults, the same forward Euler at Δt = 1e-4 s.

States (12, this order): V_LA, V_LV, V_RA, V_RV (mL); p_AR_SYS, p_VEN_SYS, p_AR_PUL, p_VEN_PUL
(mmHg; p = V/C, no unstressed volume); Q_AR_SYS, Q_VEN_SYS, Q_AR_PUL, Q_VEN_PUL (mL/s, inductive).

- Chambers p = (EB + EA·φ(t))·(V − V0) with the cosine pulse of :mod:`.activation`.
- Valves Q = Δp/R(Δp), log10 R = log10 Rmin + (log10 Rmax − log10 Rmin)·H(p_down − p_up),
  H(x) = ½ + arctan(100π·x)/π (a smoothed step of steepness 200/mmHg).
- R–L–C beds: C_AR·dp_AR/dt = Q_in − Q_AR, L_AR·dQ_AR/dt = p_AR − p_VEN − R_AR·Q_AR; the venous
  units likewise, draining into the atria (systemic → RA, pulmonary → LA).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .activation import activation
from .parameters import Elastance

STATES = (
    "V_LA",
    "V_LV",
    "V_RA",
    "V_RV",
    "p_AR_SYS",
    "p_VEN_SYS",
    "p_AR_PUL",
    "p_VEN_PUL",
    "Q_AR_SYS",
    "Q_VEN_SYS",
    "Q_AR_PUL",
    "Q_VEN_PUL",
)


@dataclass(frozen=True)
class Bed:
    """One R–L–C circuit (arterial + venous): R mmHg·s/mL, C mL/mmHg, L mmHg·s²/mL."""

    r_ar: float
    c_ar: float
    r_ven: float
    c_ven: float
    l_ar: float
    l_ven: float


@dataclass(frozen=True)
class RegazzoniParameters:
    """Defaults of ``circulation`` 0.4.0 (§3.2 table); chambers as :class:`~.parameters.Elastance`
    (emin = EB, eact = EA, onset = tC, contraction = TC, relaxation = TR)."""

    heart_rate: float = 75.0
    la: Elastance = field(default_factory=lambda: Elastance(0.18, 0.07, 4.0, 0.9, 0.17, 0.17))
    lv: Elastance = field(default_factory=lambda: Elastance(0.170, 4.482, 42.0, 0.1, 0.25, 0.40))
    ra: Elastance = field(default_factory=lambda: Elastance(0.07, 0.06, 4.0, 0.9, 0.17, 0.17))
    rv: Elastance = field(default_factory=lambda: Elastance(0.029, 0.200, 16.0, 0.1, 0.25, 0.40))
    r_min: float = 0.0075
    r_max: float = 75006.2
    sys: Bed = field(default_factory=lambda: Bed(0.733, 1.372, 0.32, 11.363, 0.005, 0.0005))
    pul: Bed = field(default_factory=lambda: Bed(0.046, 20.0, 0.0015, 16.0, 0.0005, 0.0005))
    # The package's default initial state (on its limit cycle, §3.2 "steady state").
    initial: tuple[float, ...] = (
        87.183,
        118.520,
        86.833,
        166.177,
        87.675,
        35.898,
        19.545,
        15.004,
        71.104,
        94.039,
        94.084,
        473.279,
    )

    @property
    def cycle_length(self) -> float:
        return 60.0 / self.heart_rate


def valve_flow(p_up: float, p_down: float, r_min: float, r_max: float) -> float:
    """Q = Δp/R(Δp) (mL/s) of the smoothed-diode valve for pressures in mmHg."""
    h = math.atan(math.pi / 2.0 * (p_down - p_up) * 200.0) / math.pi + 0.5
    lo = math.log10(r_min)
    return (p_up - p_down) / 10.0 ** (lo + (math.log10(r_max) - lo) * h)


def chamber_pressures(
    states: NDArray[np.float64], t: NDArray[np.float64], params: RegazzoniParameters
) -> NDArray[np.float64]:
    """p_LA, p_LV, p_RA, p_RV (n, 4) in mmHg from states (n, 12) at times t (n,)."""
    out = np.empty((len(t), 4))
    for k, name in enumerate(("la", "lv", "ra", "rv")):
        e: Elastance = getattr(params, name)
        phi = activation(t, e.onset, e.contraction, e.relaxation, params.cycle_length)
        out[:, k] = (e.emin + e.eact * phi) * (states[:, k] - e.v0)
    return out


def run_regazzoni(
    params: RegazzoniParameters | None = None, beats: int = 1, dt: float = 1e-4
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Forward Euler over ``beats`` cycles from ``params.initial``: (t (n+1,), states (n+1, 12)).

    Python floats in the loop (12 states, ~10⁴ steps per beat): an 8-element numpy call per
    step would cost more than the arithmetic.
    """
    p = RegazzoniParameters() if params is None else params
    T = p.cycle_length
    n_beat = round(T / dt)
    if abs(n_beat * dt - T) > 1e-9 * T:
        raise ValueError(f"dt = {dt} s must divide the cycle length {T} s")
    blocks = [getattr(p, c) for c in ("la", "lv", "ra", "rv")]
    s_, q_ = p.sys, p.pul
    rmin, rmax = p.r_min, p.r_max
    pi = math.pi

    def elastance(e: Elastance, t: float) -> float:
        s = (t - e.onset) % T
        if s < e.contraction:
            return e.emin + e.eact * 0.5 * (1.0 - math.cos(pi * s / e.contraction))
        if s < e.contraction + e.relaxation:
            return e.emin + e.eact * 0.5 * (1.0 + math.cos(pi * (s - e.contraction) / e.relaxation))
        return e.emin

    total = beats * n_beat
    out = np.empty((total + 1, 12))
    y = list(p.initial)
    out[0] = y
    for i in range(total):
        t = i * dt
        par_s, pven_s, par_p, pven_p, qar_s, qven_s, qar_p, qven_p = y[4:]
        pla, plv, pra, prv = (elastance(e, t) * (v - e.v0) for e, v in zip(blocks, y[:4], strict=True))
        qmv = valve_flow(pla, plv, rmin, rmax)
        qav = valve_flow(plv, par_s, rmin, rmax)
        qtv = valve_flow(pra, prv, rmin, rmax)
        qpv = valve_flow(prv, par_p, rmin, rmax)
        dy = (
            qven_p - qmv,
            qmv - qav,
            qven_s - qtv,
            qtv - qpv,
            (qav - qar_s) / s_.c_ar,
            (qar_s - qven_s) / s_.c_ven,
            (qpv - qar_p) / q_.c_ar,
            (qar_p - qven_p) / q_.c_ven,
            (par_s - pven_s - s_.r_ar * qar_s) / s_.l_ar,
            (pven_s - pra - s_.r_ven * qven_s) / s_.l_ven,
            (par_p - pven_p - q_.r_ar * qar_p) / q_.l_ar,
            (pven_p - pla - q_.r_ven * qven_p) / q_.l_ven,
        )
        y = [a + dt * b for a, b in zip(y, dy, strict=True)]
        out[i + 1] = y
    return np.arange(total + 1) * dt, out


def total_volume(states: NDArray[np.float64], params: RegazzoniParameters) -> NDArray[np.float64]:
    """Σ V (n,) in mL: chambers plus C·p of the four vessels (the stressed volume)."""
    c = np.array([params.sys.c_ar, params.sys.c_ven, params.pul.c_ar, params.pul.c_ven])
    return states[:, :4].sum(axis=1) + states[:, 4:8] @ c
