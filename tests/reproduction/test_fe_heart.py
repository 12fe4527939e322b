"""The envelope's and the calibration's surrogate against stored FE beats (issue 25).

``data/fe_beats_draft.npz`` holds the last beat of four FE runs of the same draft biventricular
heart under four circulations (``extract_fe_beats.py`` says how they were made): the
uncalibrated run (R_sys 1.85, C_sa 0.71, stressed volume 1270 mL, R_pul 0.08), the old
calibration's rounds 1 and 2 (stressed volume 1845 and 2509 mL, R_sys 0.605 and 0.474), and
round 3, the circulation the Broyden space mapping proposed from those three (R_sys 0.895, C_sa
0.744, stressed volume 1969 mL, R_pul 0.557). The surrogate is fitted on the uncalibrated run
and predicts the other three.

The tolerances are the measured errors (docs/reproduction-metrics.md §2) with a margin of about
a quarter: they are the surrogate's accuracy as reported, and a law that moves with the load
fails them (R1's elastance law, fitted the same way, misses round 2's LV work by +186 %).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from solver_service.circulation.parameters import R1Parameters
from solver_service.protocols.beat import fit_elastance
from solver_service.reproduction.calibrate import periodic_row
from solver_service.reproduction.fe_heart import fe_heart_of_beat

DATA = Path(__file__).with_name("data") / "fe_beats_draft.npz"
RUNS = ("uncalibrated", "round1", "round2", "round3")
MMHG_TO_KPA = 0.133322
# measured errors of the fit on the uncalibrated run (%): its own run, rounds 1, 2, 3
#   LV work +8.1 +8.2 +9.5 +13.8; RV work +17.6 +19.4 +39.1 +10.7; LV peak +1.1 +4.5 +10.4 +1.6;
#   lowest +3.0 +0.6 +6.3 +3.9; LV EDV +2.1 +4.8 +3.8 +5.5; LV ESV +0.4 +6.0 +7.0 +4.9;
#   RV EDV -3.2 -5.9 -4.7 -5.9; RV ESV +2.3 -5.8 -4.5 -9.4
TOLERANCE_PCT = {
    "lv_work_kpa_ml": 17.0,
    "rv_work_kpa_ml": 50.0,
    "lv_peak_pressure_mmhg": 13.0,
    "min_aortic_pressure_mmhg": 8.0,
    "lv_edv_ml": 7.0,
    "lv_esv_ml": 9.0,
    "rv_edv_ml": 8.0,
    "rv_esv_ml": 12.0,
}


@pytest.fixture(scope="module")
def data():
    d = np.load(DATA)
    return d, json.loads(d["meta_json"].tobytes())


def _beat(d, run, case="healthy"):
    t = d[f"{run}/{case}/t"].astype(float)
    return t, {c: (d[f"{run}/{case}/{c}_v_ml"].astype(float), d[f"{run}/{case}/{c}_p_kpa"].astype(float))
               for c in ("lv", "rv")}  # fmt: skip


def _errors(row, fe):
    return {k: 100.0 * (row[k] / fe[k] - 1.0) for k in TOLERANCE_PCT}


@pytest.fixture(scope="module")
def predictions(data):
    """Errors (%) of the surrogate fitted on the uncalibrated run, per run, and of R1's law."""
    d, meta = data
    t, ch = _beat(d, "uncalibrated")
    heart = fe_heart_of_beat(t, ch, meta["runs"]["uncalibrated"]["circulation"])
    p0 = heart.params
    old = {
        c: fit_elastance(t, v, p / MMHG_TO_KPA, getattr(p0, c), p0.cycle_length) for c, (v, p) in ch.items()
    }
    new_err, old_err = {}, {}
    for run in RUNS:
        params = R1Parameters.from_dict(meta["runs"][run]["circulation"])
        fe = meta["runs"][run]["rows"]["healthy"]
        new_err[run] = _errors(periodic_row(params, laws=heart.laws)[0], fe)
        over = params.to_dict()
        for c, f in old.items():
            over[c] = {**over[c], **f}
        old_err[run] = _errors(periodic_row(R1Parameters.from_dict(over))[0], fe)
    return new_err, old_err


@pytest.mark.parametrize("run", RUNS)
def test_surrogate_fitted_on_one_fe_run_predicts_the_others(predictions, run):
    new_err, _ = predictions
    for k, tol in TOLERANCE_PCT.items():
        assert abs(new_err[run][k]) < tol, (run, k, new_err[run][k])


def test_surrogate_error_holds_across_loads(predictions):
    """What the space mapping needs: the LV work's error is nearly the same under all four loads
    (measured spread 5.7 points: +8.1 … +13.8 %), where R1's elastance law's moves by 198 points."""
    new_err, old_err = predictions

    def spread(err, k):
        return max(e[k] for e in err.values()) - min(e[k] for e in err.values())

    assert spread(new_err, "lv_work_kpa_ml") < 8.0
    assert spread(old_err, "lv_work_kpa_ml") > 100.0
    assert abs(old_err["round2"]["lv_work_kpa_ml"]) > 10 * abs(new_err["round2"]["lv_work_kpa_ml"])


def test_fe_beat_with_no_late_filling_is_named(data):
    d, meta = data
    t, ch = _beat(d, "uncalibrated")
    v, p = ch["lv"]
    with pytest.raises(ValueError, match="FE chamber 'lv'"):
        fe_heart_of_beat(t[:60], {"lv": (v[:60], p[:60])}, meta["runs"]["uncalibrated"]["circulation"])


# --- the envelope's surrogate on FE hearts of another size (docs/reproduction-metrics.md §2d, §3) ---
# ``data/fe_beats_scaled.npz`` (extract_scaled_beats.py): the size calibration's FE runs, the draft
# heart scaled by 1.163, 1.093, 1.115 and 1.116 under four calibrated circulations. The surrogate
# is the uncalibrated (scale 1) run's fitted laws with every volume ×λ³ (scaled_laws). Measured
# errors (%), healthy, rounds 1 / 2 / 3 / 4: LV work +2.9 +9.7 +8.6 +8.6; RV work +7.3 +7.0 +7.2
# +7.3; LV peak +10.1 +2.9 +6.3 +5.8; lowest +2.0 +4.4 +3.9 +3.9; infarct effects (total, LV peak,
# RV, LV work, lowest) within 1.9 points of FE's. ``strict_start``: §2e's start point run to a
# strict steady state (beat 11 healthy, 13 infarct, 0.1 %; λ 1.115): +6.4 / +8.1 / +4.6 / +1.8 %,
# effects within 2.44 points (LV work). Tolerances: those plus about a quarter.
SCALED = Path(__file__).with_name("data") / "fe_beats_scaled.npz"
SCALED_TOLERANCE_PCT = {
    "lv_work_kpa_ml": 12.0,
    "rv_work_kpa_ml": 9.5,
    "lv_peak_pressure_mmhg": 13.0,
    "min_aortic_pressure_mmhg": 5.5,
}
EFFECT_TOLERANCE_POINTS = 3.0


@pytest.fixture(scope="module")
def scaled():
    from solver_service.reproduction.calibrate import effects
    from solver_service.reproduction.fe_heart import scaled_laws

    d = np.load(SCALED)
    meta = json.loads(d["meta_json"].tobytes())
    hearts = {c: fe_heart_of_beat(*_beat(d, "uncalibrated", c), meta["runs"]["uncalibrated"]["circulation"])
              for c in ("healthy", "infarct")}  # fmt: skip
    out = {}
    for run, m in meta["runs"].items():
        params = R1Parameters.from_dict(m["circulation"])
        rows = {
            c: periodic_row(params, laws=scaled_laws(h.laws, m["heart_scale"]))[0] for c, h in hearts.items()
        }
        fe = m["rows"]
        out[run] = {
            "scale": m["heart_scale"],
            "row_error_pct": {
                k: 100.0 * (rows["healthy"][k] / fe["healthy"][k] - 1.0) for k in SCALED_TOLERANCE_PCT
            },
            "effects_fe": effects(fe["healthy"], fe["infarct"]),
            "effects_surrogate": effects(rows["healthy"], rows["infarct"]),
        }
    return out


@pytest.mark.parametrize("run", ["round1", "round2", "round3", "round4", "strict_start"])
def test_envelope_surrogate_reproduces_fe_beats_of_a_scaled_heart(scaled, run):
    r = scaled[run]
    assert r["scale"] > 1.05  # a heart of another size than the one the laws were fitted on
    for k, tol in SCALED_TOLERANCE_PCT.items():
        assert abs(r["row_error_pct"][k]) < tol, (run, k, r["row_error_pct"][k])
    for k, fe in r["effects_fe"].items():
        assert abs(r["effects_surrogate"][k] - fe) < EFFECT_TOLERANCE_POINTS, (run, k)


# the envelope's FE corners (C_sv, C_pv mL/mmHg; heart scale): 1 (5, 40; 1.130), 2 (110, 5; 1.134),
# 3 (110, 40; 1.194). Measured, the surrogate without the calibration's offset: healthy row within
# 9.6 / 12.9 / 14.8 % (lowest; LV work and peak; LV work), infarct effects within 6.3 / 3.4 / 0.7
# points (corner 1 overstates every effect: total -12.8 against -8.5 %, LV work -16.9 / -10.6;
# corner 2 the RV effect, -1.5 / -4.8). The second envelope's corners (``e2cornerK``, §3 "Results,
# timed": (15, 40; 1.107), (5, 40; 1.111), (110, 5; 1.108), (110, 40; 1.156)): row within 8.3 /
# 10.6 / 14.1 / 8.5 %, effects within 5.5 / 5.6 / 3.8 / 0.7 points. The bounds: the largest plus
# about a quarter.
CORNER_ROW_PCT = 18.5
CORNER_EFFECT_POINTS = 8.0


@pytest.mark.parametrize(
    "run", ["corner1", "corner2", "corner3", "e2corner1", "e2corner2", "e2corner3", "e2corner4"]
)
def test_envelope_surrogate_at_its_fe_corners_within_the_measured_tolerance(scaled, run):
    r = scaled[run]
    assert r["scale"] > 1.1
    assert max(abs(v) for v in r["row_error_pct"].values()) < CORNER_ROW_PCT
    gaps = {k: r["effects_surrogate"][k] - fe for k, fe in r["effects_fe"].items()}
    assert max(abs(g) for g in gaps.values()) < CORNER_EFFECT_POINTS, gaps
