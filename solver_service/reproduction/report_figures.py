"""The reproduction's figures of a beat: the LV and RV PV loops and the atrial pressure and volume
traces, one curve per case (healthy, infarct).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .protocol import ATRIAL_ONSET_S
from .report import MMHG_TO_KPA


def last_beat_loop(solution, chamber, beat=-1):
    """(V (mL), p (mmHg)) of ``chamber`` over one beat of a solution document: an FE cavity's
    series, else the R1 compartment's."""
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
            v, p = last_beat_loop(sol, ch, beat)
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
                v, p = last_beat_loop(sol, ch, beat)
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
