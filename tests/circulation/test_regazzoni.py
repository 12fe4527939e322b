"""Regazzoni 2020 closed loop: our implementation vs physiology.md §3.2 and vs PyPI ``circulation`` 0.4.0."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from solver_service.circulation.metrics import chamber_metrics, time_mean
from solver_service.circulation.regazzoni import (
    STATES,
    RegazzoniParameters,
    chamber_pressures,
    run_regazzoni,
    total_volume,
)

N_BEAT = 8000  # 0.8 s at Δt = 1e-4 s, the package's forward Euler step in §3.2


@pytest.fixture(scope="module")
def ours():
    params = RegazzoniParameters()
    t, y = run_regazzoni(params, beats=2, dt=1e-4)
    return params, t, y


def _summary(t, y, p_chambers, beat=1):
    # Beat 2 by default; the default state is already on the limit cycle (§3.2), so beat 1 is the same.
    s = slice(beat * N_BEAT, (beat + 1) * N_BEAT + 1)
    lv = chamber_metrics(y[s, 1], p_chambers[s, 1])
    rv = chamber_metrics(y[s, 3], p_chambers[s, 3])
    return {
        "lv_edv": lv.edv,
        "lv_esv": lv.esv,
        "lv_ef": lv.ef,
        "lv_pmax": lv.peak_pressure,
        "lv_pmin": float(p_chambers[s, 1].min()),
        "lv_work_mmhg_ml": lv.work_mmhg_ml,
        "lv_work_kpa_ml": lv.work_kpa_ml,
        "rv_edv": rv.edv,
        "rv_esv": rv.esv,
        "rv_pmax": rv.peak_pressure,
        "rv_work_kpa_ml": rv.work_kpa_ml,
        "sa_min": float(y[s, 4].min()),
        "sa_mean": time_mean(t[s], y[s, 4]),
        "sa_max": float(y[s, 4].max()),
        "sv_mean": time_mean(t[s], y[s, 5]),
        "pa_min": float(y[s, 6].min()),
        "pa_mean": time_mean(t[s], y[s, 6]),
        "pa_max": float(y[s, 6].max()),
        "pv_min": float(y[s, 7].min()),
        "pv_mean": time_mean(t[s], y[s, 7]),
        "pv_max": float(y[s, 7].max()),
        "cardiac_output": lv.sv * 75 / 1000.0,
    }


# §3.2 "Output of the package as installed here" (printed values; LV work 6612 pairs each step's
# pressure with the volume before it, the plain closed trapezoid on samples at equal times, which
# is what chamber_metrics does, lies between 6608.6 and 6612: both are inside 0.5 %).
TABLE_32 = {
    "lv_edv": 136.8,
    "lv_esv": 67.0,
    "lv_ef": 0.510,
    "lv_pmax": 119.7,
    "lv_pmin": 9.95,
    "lv_work_mmhg_ml": 6612.0,
    "lv_work_kpa_ml": 881.5,
    "rv_edv": 181.6,
    "rv_esv": 111.8,
    "rv_pmax": 25.1,
    "rv_work_kpa_ml": 178.8,
    "sa_min": 79.8,
    "sa_mean": 99.8,
    "sa_max": 118.7,
    "sv_mean": 35.9,
    "pa_min": 18.5,
    "pa_mean": 20.0,
    "pa_max": 21.4,
    "pv_min": 13.9,
    "pv_mean": 16.0,
    "pv_max": 17.4,
    "cardiac_output": 5.23,
}


def test_our_regazzoni_reproduces_the_32_table(ours):
    params, t, y = ours
    got = _summary(t, y, chamber_pressures(y, t, params))
    # 0.5 % (the tolerance) or half the printed unit where that is larger.
    bad = [
        f"{k}: {got[k]:.4f} vs {ref}"
        for k, ref in TABLE_32.items()
        if abs(got[k] - ref) > max(5e-3 * abs(ref), 0.05 if k != "lv_ef" else 5e-4)
    ]
    assert not bad, "\n".join(bad)
    # Forward Euler conserves Σ V exactly in exact arithmetic (each flow leaves one compartment and
    # enters another); total 1617.9 mL (§3.2).
    vol = total_volume(y, params)
    assert vol[0] == pytest.approx(1617.9, abs=0.05)
    assert np.max(np.abs(vol - vol[0])) / vol[0] < 1e-10


def test_against_the_circulation_package(ours, tmp_path):
    pkg = pytest.importorskip("circulation.regazzoni2020")
    logging.getLogger("circulation").setLevel(logging.WARNING)
    model = pkg.Regazzoni2020(outdir=tmp_path / "regazzoni")
    history = model.solve(num_beats=1, dt=1e-4)  # one beat: the package takes ~1.5 s per beat
    ref = np.column_stack([history[name] for name in STATES])
    params, t, y = ours
    y, t = y[: N_BEAT + 1], t[: N_BEAT + 1]
    assert ref.shape == y.shape
    # Same equations, same forward Euler, same Δt: the trajectories agree to round-off; 1e-9 of
    # each state's range leaves room for a different order of floating-point operations.
    scale = np.ptp(ref, axis=0) + np.abs(ref).max(axis=0)
    assert np.all(np.max(np.abs(y - ref), axis=0) / scale < 1e-9)
    # The criterion (0.5 %) on the derived quantities, with the package's own chamber
    # pressures (its p_LV, p_RV are stored from the state at the start of each step).
    p_pkg = np.column_stack([history[k] for k in ("p_LA", "p_LV", "p_RA", "p_RV")])
    theirs = _summary(history["time"], ref, p_pkg, beat=0)
    mine = _summary(t, y, chamber_pressures(y, t, params), beat=0)
    bad = [
        f"{k}: {mine[k]:.4f} vs {theirs[k]:.4f}"
        for k in mine
        if abs(mine[k] - theirs[k]) > 5e-3 * abs(theirs[k])
    ]
    assert not bad, "\n".join(bad)
