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


def _last_beat_loop(solution, chamber, beat=-1):
    b = solution.beat
    last = b["beats"][beat]
    t = np.asarray(solution.series["t"])
    sel = (t >= last["t_start"] - 1e-9) & (t <= last["t_end"] + 1e-9)
    if chamber in b["chambers"]:
        v = np.asarray(solution.series[f"{chamber}.v_ml"])[sel]
        p = np.asarray(solution.series[f"{chamber}.p_kpa"])[sel] / MMHG_TO_KPA
    else:  # a 0D chamber of R1
        j = list(b["compartments"]).index(chamber)
        v = np.asarray(solution.series["volumes_ml"])[sel, j]
        p = np.asarray(solution.series["pressures_mmhg"])[sel, j]
    return v, p


def write_pv_loops(solutions: dict, path: Path, title: str, beat: int = -1) -> Path:
    """LV and RV PV loops of one beat (default the last), one panel per ventricle, one curve per case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.3))
    styles = {"healthy": ("tab:blue", "-"), "infarct": ("tab:red", "--")}
    for ax, ch in zip(axes, ("lv", "rv"), strict=True):
        for case, sol in solutions.items():
            v, p = _last_beat_loop(sol, ch, beat)
            w = sol.beat["beats"][beat]["chambers"][ch]["work_kpa_ml"]
            color, ls = styles.get(case, ("k", "-"))
            ax.plot(v, p, ls, color=color, label=f"{case}: W = {w:.0f} kPa·mL")
        ax.set_xlabel(f"{ch.upper()} cavity volume V (mL)")
        ax.set_ylabel(f"{ch.upper()} pressure p (mmHg)")
        n = len(next(iter(solutions.values())).beat["beats"]) if beat == -1 else beat + 1
        ax.set_title(f"{ch.upper()}, beat {n}", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    import textwrap

    fig.suptitle(textwrap.fill(title, 120), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def write_atrial_traces(solutions: dict, path: Path, title: str, beat: int = -1) -> Path:
    """Pressure and volume of the FE atria beside their ventricles over one beat (t from its
    ventricular onset): left heart (LA, LV) and right heart (RA, RV), one line style per case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    styles = {"healthy": "-", "infarct": "--"}
    colours = {"la": "tab:orange", "lv": "tab:blue", "ra": "tab:green", "rv": "tab:purple"}
    for col, pair in enumerate((("la", "lv"), ("ra", "rv"))):
        for case, sol in solutions.items():
            b = sol.beat
            last = b["beats"][beat]
            t = np.asarray(sol.series["t"])
            sel = (t >= last["t_start"] - 1e-9) & (t <= last["t_end"] + 1e-9)
            tt = t[sel] - last["t_start"]
            for ch in pair:
                v, p = _last_beat_loop(sol, ch, beat)
                kw = {"color": colours[ch], "ls": styles.get(case, "-")}
                axes[0, col].plot(tt, p, label=f"{ch.upper()} {case}", **kw)
                axes[1, col].plot(tt, v, label=f"{ch.upper()} {case}", **kw)
        T = last["t_end"] - last["t_start"]
        for row in (0, 1):
            ax = axes[row, col]
            ax.axvline(T + ATRIAL_ONSET_S, color="0.5", lw=0.8, ls=":")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        axes[0, col].set_ylabel("pressure p (mmHg)")
        axes[1, col].set_ylabel("cavity volume V (mL)")
        axes[1, col].set_xlabel("time from the ventricular onset t (s); dotted: atrial onset")
        axes[0, col].set_title(f"{pair[0].upper()} and {pair[1].upper()}", fontsize=10)
    import textwrap

    fig.suptitle(textwrap.fill(title, 120), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def write_metrics_csv(metrics: dict[str, dict], path: Path, validation: dict | None = None) -> Path:
    """DIR/metrics.csv: case, metric, ED (mm), ES (mm), ratio and its kind, ED/ES sample times.

    ``validation`` (case → :func:`~.validation_metrics.summary`) adds the paper's metrics (rows of
    distances §5.2 lacks, e.g. ``atrium_apex``) and the columns ``min_normalised``,
    ``rms_vs_reference_pct``, ``normal_adult`` and ``paper`` (:func:`validation_references`).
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


def validation_references() -> dict[str, tuple[str, str]]:
    """Per metric: (normal-adult value and source, the paper's figure), as printed."""
    from .validation_metrics import NORMAL_APEX_BASE_ES_ED, NORMAL_RV_BASAL_ED_ES, PAPER

    m, sd = NORMAL_RV_BASAL_ED_ES
    return {
        "apex_base": (
            f"ES/ED {NORMAL_APEX_BASE_ES_ED:.3f} (Stoylen 2019, HUNT3)",
            f"RMS {PAPER['apex_base_rms_pct']} % vs Kaggle MRI",
        ),
        "atrium_apex": ("not cited", f"RMS {PAPER['atrium_apex_rms_pct']} % vs Kaggle MRI"),
        "rv_basal": (f"ED/ES {m} +- {sd} (Kou 2014)", f"ED/ES {PAPER['rv_basal_ed_es']}"),
        "lv_septum_lateral": ("FS 25-40 % (physiology.md 5.2)", "Fig. 5b history"),
        "rv_septum_freewall": ("", "Fig. 5b history"),
    }


def write_validation(histories: dict, path_md: Path, path_csv: Path, path_png: Path, title: str) -> str:
    """The paper's validation metrics (:mod:`.validation_metrics`) of each case.

    ``histories``: case → :class:`~.validation_metrics.Histories`. Writes ``validation.md`` (ours
    beside the paper's and the normal-adult figures; returned as text), ``metric_histories.csv``
    (case, t, LV volume, every distance and its normalised value per sample) and a figure: the
    normalised apex–base curves with the normal-adult reference, the atrium–apex curves, and the
    LV–septum and RV–septum distance histories, healthy vs infarct (the paper's Fig. 4–5b).
    """
    from .validation_metrics import (
        NORMAL_APEX_BASE_ES_ED,
        NORMAL_RV_BASAL_ED_ES,
        PAPER,
        reference_apex_base,
        summary,
    )

    sums = {c: summary(h) for c, h in histories.items()}
    lines = [
        f"The paper's validation metrics (Jafari 2019 3.1, Fig. 4-5): {title}",
        "",
        "| metric | " + " | ".join(sums) + " | normal adult | paper |",
        "|---|" + "---|" * len(sums) + "---|---|",
    ]

    def cell(c, k, f):
        return f(sums[c][k]) if k in sums[c] else "n/a"

    rv_m, rv_sd = NORMAL_RV_BASAL_ED_ES
    rows = [
        ("apex-base ES/ED", "apex_base", lambda r: f"{r['ratio']:.3f}", f"{NORMAL_APEX_BASE_ES_ED:.3f}", ""),
        (
            "apex-base RMS vs the normal-adult curve (%)",
            "apex_base",
            lambda r: f"{r['rms_vs_reference_pct']:.1f}",
            "0",
            f"{PAPER['apex_base_rms_pct']} (vs Kaggle MRI)",
        ),
        ("atrium-apex ES/ED", "atrium_apex", lambda r: f"{r['ratio']:.3f}", "not cited", ""),
        (
            "atrium-apex min / ED",
            "atrium_apex",
            lambda r: f"{r['min_normalised']:.3f}",
            "not cited",
            f"RMS {PAPER['atrium_apex_rms_pct']} % vs Kaggle MRI",
        ),
        (
            "RV basal ED/ES",
            "rv_basal",
            lambda r: f"{r['ratio']:.2f}",
            f"{rv_m} +- {rv_sd}",
            f"{PAPER['rv_basal_ed_es']}",
        ),
        (
            "LV-septum ED / ES (mm)",
            "lv_septum_lateral",
            lambda r: f"{r['ed_mm']:.1f} / {r['es_mm']:.1f}",
            "",
            "Fig. 5b",
        ),
        (
            "LV fractional shortening (%)",
            "lv_septum_lateral",
            lambda r: f"{100 * (1 - r['ratio']):.1f}",
            "25-40",
            "",
        ),
        (
            "RV-septum ED / ES (mm)",
            "rv_septum_freewall",
            lambda r: f"{r['ed_mm']:.1f} / {r['es_mm']:.1f}",
            "",
            "Fig. 5b",
        ),
    ]
    for label, k, f, normal, paper in rows:
        lines.append(f"| {label} | " + " | ".join(cell(c, k, f) for c in sums) + f" | {normal} | {paper} |")
    lines += [
        "",
        "Normal adult: apex-base ES/ED from the HUNT3 longitudinal strain -16.3 % (Stoylen 2019), its curve "
        "timed by our LV volume; RV basal from Kou 2014. The paper's RMS figures are against Kaggle MRI "
        "curves we do not have (docs/reproduction-metrics.md).",
    ]
    text = "\n".join(lines) + "\n"
    Path(path_md).write_text(text)
    with Path(path_csv).open("w", newline="") as fh:
        w = csv.writer(fh)
        names = sorted({k for h in histories.values() for k in h.distances_mm})
        w.writerow(
            ["case", "t_s", "lv_volume_ml", *[f"{k}_mm" for k in names], *[f"{k}_norm" for k in names]]
        )
        for c, h in histories.items():
            for i in range(len(h.t_s)):
                d = [repr(float(h.distances_mm[k][i])) if k in h.distances_mm else "" for k in names]
                n = [repr(float(h.normalised(k)[i])) if k in h.distances_mm else "" for k in names]
                w.writerow([c, repr(float(h.t_s[i])), repr(float(h.lv_volume_ml[i])), *d, *n])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    styles = {"healthy": ("tab:blue", "-"), "infarct": ("tab:red", "--")}
    for c, h in histories.items():
        color, ls = styles.get(c, ("k", "-"))
        if "apex_base" in h.distances_mm:
            axes[0].plot(h.t_s, h.normalised("apex_base"), ls, color=color, label=f"{c}: apex-base")
        if "atrium_apex" in h.distances_mm:
            axes[0].plot(
                h.t_s, h.normalised("atrium_apex"), ls, color=color, alpha=0.5, label=f"{c}: atrium-apex"
            )
        for k, ax in (("lv_septum_lateral", axes[1]), ("rv_septum_freewall", axes[2])):
            if k in h.distances_mm:
                ax.plot(h.t_s, h.distances_mm[k], ls, color=color, label=c)
    if "healthy" in histories and "apex_base" in histories["healthy"].distances_mm:
        h = histories["healthy"]
        axes[0].plot(h.t_s, reference_apex_base(h.lv_volume_ml), ":", color="k", label="normal adult (HUNT3)")
    axes[0].set_ylabel("d(t) / d(ED)")
    axes[0].set_title("normalised apex-base and atrium-apex", fontsize=10)
    axes[1].set_ylabel("LV septum - lateral wall (mm)")
    axes[1].set_title("LV-septum distance (mid level)", fontsize=10)
    axes[2].set_ylabel("RV septum - free wall (mm)")
    axes[2].set_title("RV-septum distance (mid level)", fontsize=10)
    for ax in axes:
        ax.set_xlabel("time from the ventricular onset (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    import textwrap

    fig.suptitle(textwrap.fill(title, 140), fontsize=9)
    fig.tight_layout()
    fig.savefig(path_png, dpi=110)
    plt.close(fig)
    return text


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
