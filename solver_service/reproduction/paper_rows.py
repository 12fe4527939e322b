"""Jafari 2019 Table 3: the healthy and infarct rows the calibration aims at, and their effects."""

MMHG_TO_KPA = 0.133322
ROW = ("lv_work_kpa_ml", "rv_work_kpa_ml", "lv_peak_pressure_mmhg", "min_aortic_pressure_mmhg")
# Jafari 2019 Table 3 (physiology.md §0), pressures converted to mmHg
PAPER_HEALTHY = {
    "lv_work_kpa_ml": 557.0,
    "rv_work_kpa_ml": 345.0,
    "lv_peak_pressure_mmhg": 11.04 / MMHG_TO_KPA,
    "min_aortic_pressure_mmhg": 5.58 / MMHG_TO_KPA,
}
PAPER_INFARCT = {
    "lv_work_kpa_ml": 414.0,
    "rv_work_kpa_ml": 309.0,
    "lv_peak_pressure_mmhg": 9.59 / MMHG_TO_KPA,
    "min_aortic_pressure_mmhg": 5.47 / MMHG_TO_KPA,
}

PAPER_EFFECTS = {
    "total_work_pct": -19.8,
    "lv_peak_pressure_pct": -13.1,
    "rv_work_pct": -10.4,
    "lv_work_pct": -25.7,
    "min_aortic_pressure_pct": -2.0,
}


__all__ = ["MMHG_TO_KPA", "PAPER_EFFECTS", "PAPER_HEALTHY", "PAPER_INFARCT", "ROW"]
