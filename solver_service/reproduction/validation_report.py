"""The paper's validation metrics of the reproduction as a report: the table beside the paper's and
the normal-adult figures, the metric histories (CSV) and their figure (Jafari 2019 §3.1, Fig. 4-5).
"""

from __future__ import annotations

import csv
from pathlib import Path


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
