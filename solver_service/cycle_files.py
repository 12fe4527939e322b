"""The cycle-resolved files of a beat solution: the per-step CSV table and the PV-loop figure.

Written by ``hermite-heart solve --csv/--png``, the service's ``cycle.csv`` result and the main
job; kept out of :mod:`solver_service.commands` so that the web layer does not import the CLI.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


def write_cycle_csv(sol, path: Path) -> Path:
    """Every accepted time step of a beat solution as one CSV row (units in the column names)."""
    s, b = sol.series, sol.beat
    cols: list[tuple[str, np.ndarray]] = [("t_s", s["t"]), ("dt_s", s["dt"])]
    for ch in b["chambers"]:
        cols += [
            (f"{ch}_p_kPa", s[f"{ch}.p_kpa"]),
            (f"{ch}_p_mmHg", s[f"{ch}.p_kpa"] / 0.133322),
            (f"{ch}_V_mL", s[f"{ch}.v_ml"]),
            (f"{ch}_V0D_mL", s[f"{ch}.v0d_ml"]),
        ]
    for j, name in enumerate(b["compartments"]):
        cols += [(f"V_{name}_mL", s["volumes_ml"][:, j]), (f"p_{name}_mmHg", s["pressures_mmhg"][:, j])]
    for j, name in enumerate(b["flows"]):
        cols.append((f"Q_{name}_mL_s", s["flows_ml_s"][:, j]))
    for j, name in enumerate(b["valves"]):
        cols.append((f"open_{name}", s["valves"][:, j]))
    cols += [("newton_iterations", s["newton_iterations"]), ("volume_error", s["volume_error"])]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([c for c, _ in cols])
        for i in range(len(s["t"])):
            w.writerow([repr(float(v[i])) for _, v in cols])
    return path


def write_pv_png(sol, path: Path) -> Path:
    """PV loops (V in mL, p in mmHg) of every FE chamber, one line per beat."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, b = sol.series, sol.beat
    T = b["cycle_length_s"]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    t = s["t"]
    for ch in b["chambers"]:
        v, p = s[f"{ch}.v_ml"], s[f"{ch}.p_kpa"] / 0.133322
        n_beats = max(1, int(np.ceil(t[-1] / T - 1e-9)))
        for k in range(n_beats):
            sel = (t >= k * T - 1e-9) & (t <= (k + 1) * T + 1e-9)
            ax.plot(v[sel], p[sel], label=f"{ch.upper()} beat {k + 1}")
    ax.set_xlabel("cavity volume V (mL)")
    ax.set_ylabel("cavity pressure p (mmHg)")
    works = ", ".join(
        f"{ch.upper()} W = {m['chambers'][ch]['work_kpa_ml']:.0f} kPa·mL"
        for m in b["beats"][-1:]
        for ch in b["chambers"]
    )
    ax.set_title(f"PV loops (counter-clockwise){': ' + works if works else ''}", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
