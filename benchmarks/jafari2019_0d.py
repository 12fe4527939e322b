"""0D reasoning for the Jafari 2019 reproduction: how an LV contractility loss plays out in R1 beat by beat.

``python benchmarks/jafari2019_0d.py [--beats 30] [--loss 0.25]``

R1 (physiology.md §3.1) with elastance ventricles fitted by hand to the coarse FE heart of
``reproduce jafari2019`` (unloaded template, sigma scale 0.8, first beat): LV passive 49.7 -> 70 mL
at 8.35 mmHg and end systole near 41 mL at ~95 mmHg, taken as p = E(t)(V - 30 mL) with
Emin 0.21 and Eact 6.2 mmHg/mL; RV 48.2 -> 78 mL at 3.8 mmHg, ES ~44 mL at ~17 mmHg: Emin 0.078,
Eact 1.1. The "infarct" is a uniform LV Eact loss (a lumped proxy, not the regional FE infarct).
Prints, per beat, the healthy LV state and the relative effects on LV, RV and total work and on
the LV peak pressure: in a closed loop the effects are largest in the first beat and shrink as
the LV preload rises (Frank-Starling), and the RV work hardly changes because the systemic veins
(C 110 mL/mmHg) hold the RV preload — so one or two FE beats overstate the LV effects and no
number of beats produces the paper's RV -10 % from the loop alone. Seconds of CPU.
"""

from __future__ import annotations

import argparse

from solver_service.circulation import r1
from solver_service.circulation.metrics import loop_summary
from solver_service.circulation.parameters import R1Parameters

LV_FIT = {"emin": 0.21, "eact": 6.2, "v0": 30.0}  # mmHg/mL, mmHg/mL, mL
RV_FIT = {"emin": 0.078, "eact": 1.1, "v0": 30.0}


def run(lv_eact: float, beats: int) -> list[dict]:
    """Per-beat :func:`loop_summary` of R1 with the fitted ventricles (LV Eact ``lv_eact``)."""
    p = R1Parameters.from_dict({"lv": {**LV_FIT, "eact": lv_eact}, "rv": RV_FIT})
    tr = r1.run(p, beats=beats, dt=1e-3, scheme="be")
    return [loop_summary(tr, b) for b in range(beats)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--beats", type=int, default=30)
    ap.add_argument("--loss", type=float, default=0.25, help="fraction of LV Eact lost (default 0.25)")
    a = ap.parse_args()
    healthy = run(LV_FIT["eact"], a.beats)
    infarct = run(LV_FIT["eact"] * (1.0 - a.loss), a.beats)
    print("beat | healthy LV EDV, EF, peak, W; RV W | effects: LV W, RV W, total W, LV peak, LV EDV (%)")
    for b, (h, i) in enumerate(zip(healthy, infarct, strict=True)):

        def rel(k, h=h, i=i):
            return 100.0 * (i[k] - h[k]) / h[k]

        tot = 100.0 * (
            (i["lv_work_kpa_ml"] + i["rv_work_kpa_ml"]) / (h["lv_work_kpa_ml"] + h["rv_work_kpa_ml"]) - 1.0
        )
        print(
            f"{b + 1:4d} | {h['lv_edv']:6.1f} mL {100 * h['lv_ef']:5.1f} % {h['lv_peak_pressure']:6.1f} mmHg "
            f"{h['lv_work_kpa_ml']:6.0f}; {h['rv_work_kpa_ml']:5.0f} kPa·mL | {rel('lv_work_kpa_ml'):+6.1f} "
            f"{rel('rv_work_kpa_ml'):+6.1f} {tot:+6.1f} {rel('lv_peak_pressure'):+6.1f} {rel('lv_edv'):+6.1f}"
        )


if __name__ == "__main__":
    main()
