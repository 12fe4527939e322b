"""0D reasoning for the Jafari 2019 reproduction: how an LV contractility loss plays out in R1 beat by beat.

``python benchmarks/jafari2019_0d.py [--beats 7] [--loss 0.25] [--circulation JSON]``

R1 (physiology.md §3.1) with elastance ventricles fitted by hand to the coarse FE heart of
``reproduce jafari2019`` (unloaded template, sigma scale 0.8, first beat): LV passive 49.7 -> 70 mL
at 8.35 mmHg and end systole near 41 mL at ~95 mmHg, taken as p = E(t)(V - 30 mL) with
Emin 0.21 and Eact 6.2 mmHg/mL; RV 48.2 -> 78 mL at 3.8 mmHg, ES ~44 mL at ~17 mmHg: Emin 0.078,
Eact 1.1. The "infarct" is a uniform LV Eact loss (a lumped proxy, not the regional FE infarct;
the FE hearts' ESPVR slopes, from beat 1 vs beat 4 of a run, fall by ~25 %: 7.8 -> 5.8 mmHg/mL).

Each circulation (R1's own and the reproduction's default, ``protocol.CIRCULATION``, or the one
given) is run to its periodic state with the healthy ventricles (40 beats); the infarct then
starts from that state (the acute experiment) and its beats are compared with the healthy
periodic beat; ``ss`` is the infarct's own periodic state (what a per-case refit, ``--fit
first-beat``, converges to). Shown: the effects are largest in beat 1 and shrink as the LV preload
rises (Frank-Starling: the LV's deficit collects in the pulmonary veins), the LV peak pressure
falls by only 2-5 %, and the RV work hardly changes because the systemic veins (C 110 mL/mmHg)
hold the RV preload. Seconds of CPU.
"""

from __future__ import annotations

import argparse
import json

from solver_service.circulation import r1
from solver_service.circulation.metrics import loop_summary
from solver_service.circulation.parameters import R1Parameters
from solver_service.reproduction.protocol import CIRCULATION

LV_FIT = {"emin": 0.21, "eact": 6.2, "v0": 30.0}  # mmHg/mL, mmHg/mL, mL
RV_FIT = {"emin": 0.078, "eact": 1.1, "v0": 30.0}
PERIODIC_BEATS = 40  # R1 with these chambers: EDV within 0.01 mL of periodic


def params(circulation: dict, lv_eact: float) -> R1Parameters:
    """R1 with ``circulation`` overrides and the fitted ventricles (LV Eact ``lv_eact``)."""
    return R1Parameters.from_dict({**circulation, "lv": {**LV_FIT, "eact": lv_eact}, "rv": RV_FIT})


def effects(h: dict, i: dict) -> dict[str, float]:
    """Relative infarct effects (%) of beat summary ``i`` against ``h`` (:func:`loop_summary`)."""

    def rel(k):
        return 100.0 * (i[k] - h[k]) / h[k]

    tot = 100.0 * (
        (i["lv_work_kpa_ml"] + i["rv_work_kpa_ml"]) / (h["lv_work_kpa_ml"] + h["rv_work_kpa_ml"]) - 1.0
    )
    return {
        "total": tot,
        "lv_peak": rel("lv_peak_pressure"),
        "rv_work": rel("rv_work_kpa_ml"),
        "lv_work": rel("lv_work_kpa_ml"),
        "lv_edv": rel("lv_edv"),
    }


def experiment(circulation: dict, loss: float, beats: int) -> tuple[dict, list[tuple[str, dict]]]:
    """(healthy periodic beat, [(beat label, effects)]) for an acute LV Eact loss ``loss``."""
    ph = params(circulation, LV_FIT["eact"])
    pi = params(circulation, LV_FIT["eact"] * (1.0 - loss))
    tr = r1.run(ph, beats=PERIODIC_BEATS, dt=1e-3, scheme="be")
    h = loop_summary(tr, PERIODIC_BEATS - 1)
    start = tr.volumes[-1]
    s0 = r1.state_from_volumes(start, 0.0, pi)
    ti = r1.run(pi, beats=PERIODIC_BEATS, dt=1e-3, scheme="be", state0=s0)
    rows = [(str(b + 1), effects(h, loop_summary(ti, b))) for b in range(beats)]
    rows.append(("ss", effects(h, loop_summary(ti, PERIODIC_BEATS - 1))))
    return h, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--beats", type=int, default=7)
    ap.add_argument("--loss", type=float, default=0.25, help="fraction of LV Eact lost (default 0.25)")
    ap.add_argument(
        "--circulation", default=None, help="R1 overrides as JSON (default: R1's own and CIRCULATION)"
    )
    a = ap.parse_args()
    cases = (
        {"given": json.loads(a.circulation)}
        if a.circulation
        else {"R1's own": {}, f"protocol.CIRCULATION {json.dumps(CIRCULATION)}": CIRCULATION}
    )
    for name, circ in cases.items():
        h, rows = experiment(circ, a.loss, a.beats)
        print(
            f"{name}: healthy LV EDV {h['lv_edv']:.1f} mL, EF {100 * h['lv_ef']:.1f} %, peak "
            f"{h['lv_peak_pressure']:.1f} mmHg, EDP {h['lv_edp']:.1f} mmHg, aortic min "
            f"{h['sa_min']:.1f} mmHg, "
            f"LV / RV work {h['lv_work_kpa_ml']:.0f} / {h['rv_work_kpa_ml']:.0f} kPa·mL"
        )
        print("  infarct beat | total work, LV peak, RV work, LV work, LV EDV (%)")
        for label, e in rows:
            print(
                f"  {label:>12} | {e['total']:+6.1f} {e['lv_peak']:+6.1f} {e['rv_work']:+6.1f} "
                f"{e['lv_work']:+6.1f} {e['lv_edv']:+6.1f}"
            )


if __name__ == "__main__":
    main()
