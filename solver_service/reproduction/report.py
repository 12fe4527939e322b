"""Table 3 of Jafari 2019 side by side with ours, the PV loops, metrics.csv and the provenance.

The paper's numbers are ``../shared/docs/physiology.md`` §0 (Table 3; "lowest pressure" read as
the minimum systemic arterial pressure, §0 interpretation notes). Ours come from the last beat of
each run: the solution document's ``beat.beats[-1].chambers`` (W = −∮ p dV, §5.1) and the
``series.pressures_mmhg`` column of the R1 compartment ``sa`` over that beat.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from .protocol import ATRIAL_ONSET_S
from .validation_report import validation_references

MMHG_TO_KPA = 0.133322

# physiology.md §0 (Jafari 2019 Table 3): (healthy, infarct); pressures in mmHg, work kPa·mL.
PAPER = {
    "lv_work_kpa_ml": (557.0, 414.0),
    "rv_work_kpa_ml": (345.0, 309.0),
    "total_work_kpa_ml": (902.0, 723.0),
    "lv_peak_pressure_mmhg": (11.04 / MMHG_TO_KPA, 9.59 / MMHG_TO_KPA),
    "min_aortic_pressure_mmhg": (5.58 / MMHG_TO_KPA, 5.47 / MMHG_TO_KPA),
    "lv_unloaded_ml": (49.0, None),
    "rv_unloaded_ml": (47.0, None),
}

ROWS = (
    ("lv_work_kpa_ml", "LV work", "kPa·mL"),
    ("rv_work_kpa_ml", "RV work", "kPa·mL"),
    ("total_work_kpa_ml", "total work", "kPa·mL"),
    ("lv_peak_pressure_mmhg", "LV peak pressure", "mmHg"),
    ("min_aortic_pressure_mmhg", "minimum aortic pressure", "mmHg"),
    ("lv_edv_ml", "LV EDV", "mL"),
    ("lv_esv_ml", "LV ESV", "mL"),
    ("lv_ef_pct", "LV EF", "%"),
    ("rv_edv_ml", "RV EDV", "mL"),
    ("rv_esv_ml", "RV ESV", "mL"),
    ("rv_ef_pct", "RV EF", "%"),
    ("rv_peak_pressure_mmhg", "RV peak pressure", "mmHg"),
    ("lv_unloaded_ml", "LV unloaded volume", "mL"),
    ("rv_unloaded_ml", "RV unloaded volume", "mL"),
)
# rows of the FE atria (four-chamber mesh), shown when the healthy case has them
ATRIAL_ROWS = (
    ("la_max_volume_ml", "LA max volume", "mL"),
    ("la_min_volume_ml", "LA min volume", "mL"),
    ("la_peak_pressure_mmhg", "LA peak pressure", "mmHg"),
    ("la_before_ventricle_ms", "LA pressure peak before the ventricular onset", "ms"),
    ("la_kick_ml", "LA volume expelled from its onset to the ventricles'", "mL"),
    ("ra_max_volume_ml", "RA max volume", "mL"),
    ("ra_min_volume_ml", "RA min volume", "mL"),
    ("ra_peak_pressure_mmhg", "RA peak pressure", "mmHg"),
    ("ra_before_ventricle_ms", "RA pressure peak before the ventricular onset", "ms"),
    ("ra_kick_ml", "RA volume expelled from its onset to the ventricles'", "mL"),
    ("la_unloaded_ml", "LA unloaded volume", "mL"),
    ("ra_unloaded_ml", "RA unloaded volume", "mL"),
)


def last_beat_summary(solution, beat: int = -1) -> dict[str, float]:
    """Table-3 quantities of one completed beat (default the last) of a beat-protocol solution."""
    b = solution.beat
    if not b["beats"]:
        raise ValueError("the run completed no beat")
    last = b["beats"][beat]
    ch = last["chambers"]
    out: dict[str, float] = {}
    for c in ("lv", "rv"):
        if c in ch:
            m = ch[c]
            out[f"{c}_work_kpa_ml"] = float(m["work_kpa_ml"])
            out[f"{c}_edv_ml"] = float(m["edv"])
            out[f"{c}_esv_ml"] = float(m["esv"])
            out[f"{c}_ef_pct"] = 100.0 * float(m["ef"])
            out[f"{c}_peak_pressure_mmhg"] = float(m["peak_pressure"])
            out[f"{c}_edp_mmhg"] = float(m.get("edp", float("nan")))
            out[f"{c}_fe"] = bool(m.get("fe", False))
    out["total_work_kpa_ml"] = out.get("lv_work_kpa_ml", 0.0) + out.get("rv_work_kpa_ml", 0.0)
    out["lv_peak_pressure_mmhg"] = out.get("lv_peak_pressure_mmhg", float("nan"))
    t = np.asarray(solution.series["t"])
    sel = (t >= last["t_start"] - 1e-9) & (t <= last["t_end"] + 1e-9)
    for c in ("la", "ra"):  # FE atria (four-chamber mesh): volume range, peak pressure and its time
        if c in ch and ch[c].get("fe"):
            m = ch[c]
            out[f"{c}_max_volume_ml"] = float(m["edv"])
            out[f"{c}_min_volume_ml"] = float(m["esv"])
            out[f"{c}_peak_pressure_mmhg"] = float(m["peak_pressure"])
            out[f"{c}_work_kpa_ml"] = float(m["work_kpa_ml"])
            out.update(_atrial_timing(solution, c, sel, last))
    j = list(b["compartments"]).index("sa")
    out["min_aortic_pressure_mmhg"] = float(np.asarray(solution.series["pressures_mmhg"])[sel, j].min())
    out["beat"] = int(last.get("beat", len(b["beats"]) if beat == -1 else beat + 1))
    out["beats_run"] = len(b["beats"])
    return out


def _atrial_timing(solution, c: str, sel, last: dict) -> dict[str, float]:
    """When an FE atrium contracts within a beat (s from the beat's ventricular onset t_start):
    its peak pressure and its minimum volume in the late part of the cycle (cycle time > T/2,
    where the atrial activation, 120 ms before the next ventricular onset, lies).
    ``…_kick_ml``: the volume it expels between its onset (:data:`~.protocol.ATRIAL_ONSET_S`
    before the next ventricular onset) and that onset. ``…_before_ventricle_ms``: how long the atrial
    pressure peak precedes the next ventricular onset t_end (ms; > 0: atria first)."""
    t = np.asarray(solution.series["t"])[sel] - last["t_start"]
    T = last["t_end"] - last["t_start"]
    p = np.asarray(solution.series[f"{c}.p_kpa"])[sel] / MMHG_TO_KPA
    v = np.asarray(solution.series[f"{c}.v_ml"])[sel]
    late = t > 0.5 * T
    if not late.any():
        return {}
    i_p = np.flatnonzero(late)[np.argmax(p[late])]
    i_v = np.flatnonzero(late)[np.argmin(v[late])]
    return {
        f"{c}_peak_pressure_late_mmhg": float(p[i_p]),
        f"{c}_peak_pressure_time_s": float(t[i_p]),
        f"{c}_min_volume_late_time_s": float(t[i_v]),
        f"{c}_before_ventricle_ms": 1e3 * float(T - t[i_p]),
        # the atrial kick: what the atrium expels between its onset and the ventricles'
        f"{c}_kick_ml": float(np.interp(T + ATRIAL_ONSET_S, t, v) - v[-1]),
    }


def beat_summaries(solution) -> list[dict[str, float]]:
    """:func:`last_beat_summary` of every completed beat, in order."""
    return [last_beat_summary(solution, i) for i in range(len(solution.beat["beats"]))]


# quantities whose beat-to-beat change decides periodicity; PERIODIC_PCT: the largest relative
# change between the last two beats that counts as a periodic steady state
PERIODIC_KEYS = (
    "lv_edv_ml",
    "lv_esv_ml",
    "rv_edv_ml",
    "rv_esv_ml",
    "lv_work_kpa_ml",
    "rv_work_kpa_ml",
    "lv_peak_pressure_mmhg",
)
PERIODIC_PCT = 1.0


def periodicity(beats: list[dict]) -> dict:
    """Relative change (%) of :data:`PERIODIC_KEYS` from the second-last to the last beat."""
    if len(beats) < 2:
        return {"periodic": False, "max_change_pct": float("nan"), "changes_pct": {}}
    a, b = beats[-2], beats[-1]
    ch = {k: 100.0 * (b[k] - a[k]) / a[k] for k in PERIODIC_KEYS if a.get(k)}
    worst = max(abs(v) for v in ch.values())
    return {"periodic": bool(worst < PERIODIC_PCT), "max_change_pct": worst, "changes_pct": ch}


BEAT_COLUMNS = (
    "lv_edv_ml",
    "lv_esv_ml",
    "lv_ef_pct",
    "lv_edp_mmhg",
    "lv_peak_pressure_mmhg",
    "lv_work_kpa_ml",
    "rv_edv_ml",
    "rv_esv_ml",
    "rv_ef_pct",
    "rv_edp_mmhg",
    "rv_peak_pressure_mmhg",
    "rv_work_kpa_ml",
    "total_work_kpa_ml",
    "min_aortic_pressure_mmhg",
)
# FE atria (four-chamber mesh), appended to beats.csv when a case has them
ATRIAL_COLUMNS = tuple(
    f"{c}_{k}"
    for c in ("la", "ra")
    for k in (
        "max_volume_ml",
        "min_volume_ml",
        "peak_pressure_mmhg",
        "work_kpa_ml",
        "before_ventricle_ms",
        "kick_ml",
    )
)


def write_beats_csv(per_beat: dict[str, list[dict]], path: Path) -> Path:
    """DIR/beats.csv: one row per case and beat (:data:`BEAT_COLUMNS`)."""
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        atria = any("la_max_volume_ml" in s for beats in per_beat.values() for s in beats)
        cols = BEAT_COLUMNS + (ATRIAL_COLUMNS if atria else ())
        w.writerow(["case", "beat", *cols])
        for case, beats in per_beat.items():
            for i, s in enumerate(beats):
                w.writerow([case, i + 1, *(repr(float(s.get(k, float("nan")))) for k in cols)])
    return Path(path)


# headline numbers of the mesh-convergence comparison: (key, label, kind) with kind "rel" (relative
# difference of the values, %) or "abs" (difference in points, for percentages)
CONVERGENCE_KEYS = (
    ("lv_work_kpa_ml", "LV work (kPa·mL)", "rel"),
    ("rv_work_kpa_ml", "RV work (kPa·mL)", "rel"),
    ("total_work_kpa_ml", "total work (kPa·mL)", "rel"),
    ("lv_peak_pressure_mmhg", "LV peak pressure (mmHg)", "rel"),
    ("lv_ef_pct", "LV EF (%)", "abs"),
    ("rv_ef_pct", "RV EF (%)", "abs"),
)


def convergence_rows(coarse: dict[str, list[dict]], fine: dict[str, list[dict]], beat: int) -> list[dict]:
    """Healthy values and infarct effects at ``beat`` (1-based) on the chosen mesh and its refinement."""
    rows = []
    for key, label, kind in CONVERGENCE_KEYS:
        hc, ic = coarse["healthy"][beat - 1][key], coarse["infarct"][beat - 1][key]
        hf, i_f = fine["healthy"][beat - 1][key], fine["infarct"][beat - 1][key]
        eff_c, eff_f = _rel(hc, ic), _rel(hf, i_f)
        rows.append(
            {
                "quantity": label,
                "key": key,
                "chosen_healthy": hc,
                "chosen_infarct": ic,
                "chosen_effect_pct": eff_c,
                "refined_healthy": hf,
                "refined_infarct": i_f,
                "refined_effect_pct": eff_f,
                "healthy_difference": (hf - hc) if kind == "abs" else _rel(hc, hf),
                "healthy_difference_unit": "points" if kind == "abs" else "%",
                "effect_difference_points": None if eff_c is None or eff_f is None else eff_f - eff_c,
            }
        )
    return rows


def _write_rows_csv(rows: list[dict], path: Path) -> None:
    """One CSV row per dict (the first dict's keys as the header): floats at full precision, None empty."""
    keys = list(rows[0])
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for r in rows:
            w.writerow(
                ["" if r[k] is None else (repr(r[k]) if isinstance(r[k], float) else r[k]) for k in keys]
            )


def write_convergence(
    rows: list[dict], out_dir: Path, chosen: str, finer: str, beat: int, region: dict
) -> None:
    """DIR/convergence.csv (full precision) and DIR/convergence.md."""
    out_dir = Path(out_dir)
    _write_rows_csv(rows, out_dir / "convergence.csv")
    lines = [
        f"Mesh convergence at beat {beat}: the chosen mesh ({chosen}) against one refinement ({finer}, "
        f"infarct {100 * region['fraction']:.1f} % of the LV wall); same settings, same beat.",
        "",
        f"| quantity | {chosen} healthy | {chosen} infarct effect | {finer} healthy | {finer} infarct effect "
        "| healthy difference | effect difference |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        unit = " points" if r["healthy_difference_unit"] == "points" else " %"
        lines.append(
            f"| {r['quantity']} | {_fmt(r['chosen_healthy'])} | {_fmt(r['chosen_effect_pct'])} % | "
            f"{_fmt(r['refined_healthy'])} | {_fmt(r['refined_effect_pct'])} % | "
            f"{_fmt(r['healthy_difference'])}{unit} | {_fmt(r['effect_difference_points'])} points |"
        )
    (out_dir / "convergence.md").write_text("\n".join(lines) + "\n")


def write_unloading_md(check: dict, path: Path) -> Path:
    """DIR/unloading.md: Klotz and fixed-point V0 of the healthy ED state beside the truth and the paper."""
    fp = check["fixed_point"]
    lines = [
        "Unloaded volumes (mL): the reference the beat ran on (known), Klotz's V0 = EDV (0.6 - 0.006 EDP) "
        "from the healthy compared beat's EDV/EDP and from the passive inflation to the pre-run EDP, the "
        f"fixed-point (backward displacement) unloading of that passive ED geometry ({fp['iterations']} "
        f"iterations, error {fp['errors'][-1]:.1e}), and the paper's.",
        "",
        "| chamber | beat EDV / EDP | pre-run EDP | passive EDV | reference | Klotz (beat) | Klotz (passive) "
        "| fixed point | paper |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c, r in check["chambers"].items():
        lines.append(
            f"| {c.upper()} | {_fmt(r['beat_edv_ml'])} / {_fmt(r.get('beat_edp_mmhg'))} | "
            f"{_fmt(r['edp_mmhg'])} | {_fmt(r['passive_edv_ml'])} | "
            f"{_fmt(r['reference_ml'])} | {_fmt(r['klotz_beat_ml'])} | {_fmt(r['klotz_passive_ml'])} | "
            f"{_fmt(r['fixed_point_ml'])} | {_fmt(r['paper_ml'], 0)} |"
        )
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


def _rel(a, b):
    if a is None or b is None or not np.isfinite(a) or not np.isfinite(b) or a == 0:
        return None
    return 100.0 * (b - a) / a


def table_rows(healthy: dict, infarct: dict, unloaded: dict | None = None) -> list[dict]:
    """One dict per Table-3 row: ours (healthy, infarct, change %) and the paper's."""
    rows = []
    atria = ATRIAL_ROWS if "la_max_volume_ml" in healthy else ()
    for key, name, unit in ROWS + atria:
        h = healthy.get(key)
        i = infarct.get(key)
        if key.endswith("_unloaded_ml") and unloaded:
            h = unloaded.get(key)
            i = None
        ph, pi = PAPER.get(key, (None, None))
        rows.append(
            {
                "quantity": name,
                "unit": unit,
                "ours_healthy": h,
                "ours_infarct": i,
                "ours_change_pct": _rel(h, i),
                "paper_healthy": ph,
                "paper_infarct": pi,
                "paper_change_pct": _rel(ph, pi),
            }
        )
    return rows


def _fmt(v, digits=1):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "—"
    return f"{v:.{digits}f}"


def write_table(rows: list[dict], out_dir: Path, caption: str) -> tuple[Path, Path]:
    """DIR/table3.csv (full precision) and DIR/table3.md (rounded, with ``caption``)."""
    out_dir = Path(out_dir)
    csv_path, md_path = out_dir / "table3.csv", out_dir / "table3.md"
    _write_rows_csv(rows, csv_path)
    lines = [
        caption,
        "",
        "| quantity | unit | ours healthy | ours infarct | ours change "
        "| paper healthy | paper infarct | paper change |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ch = _fmt(r["ours_change_pct"])
        pc = _fmt(r["paper_change_pct"])
        lines.append(
            f"| {r['quantity']} | {r['unit']} | {_fmt(r['ours_healthy'])} | {_fmt(r['ours_infarct'])} | "
            f"{ch if ch == '—' else ch + ' %'} | {_fmt(r['paper_healthy'])} | {_fmt(r['paper_infarct'])} | "
            f"{pc if pc == '—' else pc + ' %'} |"
        )
    md_path.write_text("\n".join(lines) + "\n")
    return csv_path, md_path


def write_metrics_csv(metrics: dict[str, dict], path: Path, validation: dict | None = None) -> Path:
    """DIR/metrics.csv: case, metric, ED (mm), ES (mm), ratio and its kind, ED/ES sample times.

    ``validation`` (case → :func:`~.validation_metrics.summary`) adds the paper's metrics (rows of
    distances §5.2 lacks, e.g. ``atrium_apex``) and the columns ``min_normalised``,
    ``rms_vs_reference_pct``, ``normal_adult`` and ``paper``
    (:func:`.validation_report.validation_references`).
    """
    validation = validation or {}
    refs = validation_references()
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                *("case", "metric", "ed_mm", "es_mm", "ratio", "ratio_kind", "t_ed_s", "t_es_s"),
                *("min_normalised", "rms_vs_reference_pct", "normal_adult", "paper"),
            ]
        )
        for case in dict.fromkeys([*metrics, *validation]):
            ms, vs = metrics.get(case, {}), validation.get(case, {})
            for k in dict.fromkeys([*ms, *vs]):
                m, v = ms.get(k, {}), vs.get(k, {})
                base = {**v, **m}
                normal, paper = refs.get(k, ("", ""))
                w.writerow(
                    [
                        case,
                        k,
                        repr(base["ed_mm"]),
                        repr(base["es_mm"]),
                        repr(base["ratio"]),
                        base["ratio_kind"],
                        m.get("t_ed_s", ""),
                        m.get("t_es_s", ""),
                        repr(v["min_normalised"]) if "min_normalised" in v else "",
                        repr(v["rms_vs_reference_pct"]) if "rms_vs_reference_pct" in v else "",
                        normal,
                        paper,
                    ]
                )
    return Path(path)


def write_json(obj, path: Path) -> Path:
    Path(path).write_text(json.dumps(obj, indent=1, default=_plain))
    return Path(path)


def _plain(a):
    if isinstance(a, np.ndarray):
        return a.tolist()
    if isinstance(a, np.generic):
        return a.item()
    if isinstance(a, Path):
        return str(a)
    raise TypeError(type(a))
