"""Per-beat chamber metrics from sampled (t, V, p) traces, ``../shared/docs/physiology.md`` §3.1, §5.1.

Works on any cavity trace (0D chambers or FE cavities): EDV/ESV = max/min of V over the beat,
SV = EDV − ESV, EF = SV/EDV, peak p, EDP = p at the sample of maximum V, and the work
W = −∮ p dV by the closed trapezoid W = −Σ ½(p_i + p_{i+1})(V_{i+1} − V_i) over samples spanning
exactly one cycle (first and last sample one period apart). A counter-clockwise loop in (V, p)
gives W > 0.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

MMHG_TO_KPA = 0.133322  # kPa per mmHg (physiology.md units line)


@dataclass(frozen=True)
class ChamberMetrics:
    """One beat of one chamber; volumes in mL, pressures in mmHg, work in mmHg·mL and kPa·mL."""

    edv: float
    esv: float
    sv: float
    ef: float
    peak_pressure: float
    edp: float
    work_mmhg_ml: float
    work_kpa_ml: float

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def loop_work(volume: ArrayLike, pressure: ArrayLike) -> float:
    """W = −∮ p dV (units of p × V) by the closed trapezoid over samples (n,) of exactly one cycle.

    The segment from the last sample back to the first closes the loop; when the last sample is the
    first one a period later (the usual case) that segment is zero-length up to the periodicity
    error.
    """
    v = np.asarray(volume, dtype=float)
    p = np.asarray(pressure, dtype=float)
    if v.shape != p.shape or v.ndim != 1 or v.size < 3:
        raise ValueError(f"volume and pressure must be 1-D of equal length >= 3, got {v.shape}, {p.shape}")
    vc = np.append(v, v[0])
    pc = np.append(p, p[0])
    return float(-np.sum(0.5 * (pc[1:] + pc[:-1]) * np.diff(vc)))


def chamber_metrics(volume: ArrayLike, pressure: ArrayLike, pressure_unit: str = "mmHg") -> ChamberMetrics:
    """Metrics of one beat from V (n,) in mL and p (n,) in ``pressure_unit`` ("mmHg" or "kPa").

    Pressures are reported in mmHg whatever the input unit.
    """
    if pressure_unit not in ("mmHg", "kPa"):
        raise ValueError(f"pressure_unit must be 'mmHg' or 'kPa', got {pressure_unit!r}")
    v = np.asarray(volume, dtype=float)
    p = np.asarray(pressure, dtype=float)
    if pressure_unit == "kPa":
        p = p / MMHG_TO_KPA
    w = loop_work(v, p)
    i_ed = int(np.argmax(v))
    edv, esv = float(v[i_ed]), float(v.min())
    return ChamberMetrics(
        edv=edv,
        esv=esv,
        sv=edv - esv,
        ef=(edv - esv) / edv if edv > 0 else float("nan"),
        peak_pressure=float(p.max()),
        edp=float(p[i_ed]),
        work_mmhg_ml=w,
        work_kpa_ml=w * MMHG_TO_KPA,
    )


def beat_slices(t: ArrayLike, cycle: float, t0: float | None = None) -> list[slice]:
    """Index slices of complete beats [t0 + kT, t0 + (k+1)T] (both ends included) in sorted times (n,)."""
    t = np.asarray(t, dtype=float)
    start = float(t[0]) if t0 is None else t0
    tol = 1e-9 * max(cycle, 1.0)
    out = []
    k = 0
    while True:
        a, b = start + k * cycle, start + (k + 1) * cycle
        if b > t[-1] + tol:
            break
        i0 = int(np.searchsorted(t, a - tol))
        i1 = int(np.searchsorted(t, b + tol))  # one past the last sample <= b
        out.append(slice(i0, i1))
        k += 1
    return out


def time_mean(t: ArrayLike, x: ArrayLike) -> float:
    """Time average of x over the sampled interval by the trapezoid rule."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    return float(np.sum(0.5 * (x[1:] + x[:-1]) * np.diff(t)) / (t[-1] - t[0]))


def loop_summary(trace, beat: int) -> dict[str, float]:
    """The §3.1 reference quantities of one beat of an :class:`~.r1.Trace` (mmHg, mL, L/min).

    Chamber metrics for lv, rv, la, ra (keys ``lv_edv`` …), min/mean/max of the arterial pressures
    (``sa_min`` …, ``pa_…``), time means of every compartment pressure (``<name>_mean``) and the
    cardiac output SV·HR (``cardiac_output``, L/min).
    """
    from .r1 import COMPARTMENTS

    s = trace.beat(beat)
    t = trace.t[s]
    out: dict[str, float] = {}
    for name in ("lv", "rv", "la", "ra"):
        v, p = trace.compartment(name)
        for key, value in chamber_metrics(v[s], p[s]).to_dict().items():
            out[f"{name}_{key}"] = value
    for k, name in enumerate(COMPARTMENTS):
        p = trace.pressures[s, k]
        out[f"{name}_mean"] = time_mean(t, p)
        if name in ("sa", "pa"):
            out[f"{name}_min"] = float(p.min())
            out[f"{name}_max"] = float(p.max())
    out["cardiac_output"] = out["lv_sv"] * trace.params.heart_rate / 1000.0
    return out
