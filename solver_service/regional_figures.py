"""Pictures and tables of a :class:`~solver_service.regional.RegionalAnalysis`: the AHA bull's-eye,
strain–time curves per segment and ``segments.csv`` (matplotlib, Agg backend: works headless).

Bull's-eye layout (Cerqueira et al. 2002, Fig. 1): seen from the apex, anterior at the top,
septum on the left, lateral wall on the right; rings from the outside in: basal (1-6), mid
(7-12), apical (13-16), apex (17) in the centre. Pressures are drawn in mmHg.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .circulation.metrics import MMHG_TO_KPA
from .regional import QUANTITIES, RegionalAnalysis

# ring radii (outer edge) and the plot angle (deg, counter-clockwise from +x) of each segment's
# centre: 180° − θ with θ from septal towards anterior (shared.physiology.segments), so septum is on the left
_RINGS = [(1.0, 0.75, range(1, 7), 60.0), (0.75, 0.5, range(7, 13), 60.0), (0.5, 0.25, range(13, 17), 90.0)]
_CENTRE_DEG = {1: 90, 2: 150, 3: 210, 4: 270, 5: 330, 6: 30, 13: 90, 14: 180, 15: 270, 16: 0}
_CENTRE_DEG.update({k + 6: v for k, v in _CENTRE_DEG.items() if k <= 6})


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def bullseye(
    values: np.ndarray, path: Path, title: str, unit: str, *, diverging: bool = True, footer: str = ""
) -> Path:
    """One bull's-eye PNG of 17 segment values (NaN: grey), with labels and a colourbar."""
    from matplotlib.colors import Normalize
    from matplotlib.patches import Circle, Wedge

    plt = _plt()
    v = np.asarray(values, dtype=float)
    finite = v[np.isfinite(v)]
    if diverging:
        m = float(np.max(np.abs(finite))) if finite.size else 1.0
        norm, cmap = Normalize(-m or -1, m or 1), plt.get_cmap("RdBu_r")
    else:
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        norm, cmap = Normalize(lo, hi if hi > lo else lo + 1), plt.get_cmap("viridis")
    fig, ax = plt.subplots(figsize=(5.6, 5.0))

    def colour(k):
        return cmap(norm(v[k - 1])) if np.isfinite(v[k - 1]) else (0.8, 0.8, 0.8, 1)

    def text(k, r, deg):
        a = math.radians(deg)
        val = "–" if not np.isfinite(v[k - 1]) else f"{v[k - 1]:.1f}"
        rgb = np.asarray(colour(k)[:3])
        ink = "white" if rgb @ [0.299, 0.587, 0.114] < 0.45 else "black"  # luma: legible on dark fills
        ax.text(
            r * math.cos(a), r * math.sin(a), f"{k}\n{val}", ha="center", va="center", fontsize=7.5, color=ink
        )

    for outer, inner, segs, width in _RINGS:
        for k in segs:
            c = _CENTRE_DEG[k]
            ax.add_patch(
                Wedge(
                    (0, 0),
                    outer,
                    c - width / 2,
                    c + width / 2,
                    width=outer - inner,
                    facecolor=colour(k),
                    edgecolor="k",
                    lw=0.8,
                )
            )
            text(k, 0.5 * (outer + inner), c)
    ax.add_patch(Circle((0, 0), 0.25, facecolor=colour(17), edgecolor="k", lw=0.8))
    text(17, 0.0, 0.0)
    for lab, (x, y) in {
        "anterior": (0, 1.08),
        "inferior": (0, -1.1),
        "septal": (-1.12, 0),
        "lateral": (1.12, 0),
    }.items():
        ax.text(x, y, lab, ha="center", va="center", fontsize=8, rotation=90 if x else 0, color="0.3")
    ax.set_xlim(-1.25, 1.25)
    ax.set_ylim(-1.25, 1.25)
    ax.set_aspect("equal")
    ax.axis("off")
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, fraction=0.046, pad=0.04).ax.set_title(unit, fontsize=9)
    ax.set_title(title, fontsize=9)
    if footer:
        fig.text(0.5, 0.02, footer, ha="center", fontsize=7.5)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _when(a: RegionalAnalysis) -> str:
    return f"ES t = {a.t_es:.3f} s, relative to ED t = {a.t_ed:.3f} s (beat {a.beat})"


def _split(a: RegionalAnalysis, values: np.ndarray, fmt: str) -> str:
    parts = [
        f"{a.labels[a.regions.index(k)]} {fmt.format(values[a.regions.index(k)])}"
        for k in ("infarct", "border_zone", "remote", "LV")
        if k in a.regions
    ]
    return ", ".join(parts)


def bullseyes(a: RegionalAnalysis, out: Path) -> list[Path]:
    """The bull's-eye PNGs: ES strains and thickening (%), peak strains, regional work (kPa)."""
    files = []
    for q, (label, _) in QUANTITIES.items():
        if q not in a.curves:
            continue
        es = 100 * a.curves[q][a.i_es]
        files.append(
            bullseye(
                es[:17],
                out / f"bullseye_es_{q}.png",
                f"End-systolic {label}\n{_when(a)}",
                "%",
                footer=_split(a, es, "{:.1f} %"),
            )
        )
        _, t = a.peak(q)
        files.append(
            bullseye(
                1000 * t[:17],
                out / f"bullseye_time_to_peak_{q}.png",
                f"Time to peak {label} (ms after ED)\nbeat {a.beat}, ED t = {a.t_ed:.3f} s",
                "ms",
                diverging=False,
            )
        )
    if np.any(np.isfinite(a.work_kpa)):
        files.append(
            bullseye(
                a.work_kpa[:17],
                out / "bullseye_work.png",
                f"Regional work: fibre stress–strain loop area\nbeat {a.beat} "
                f"({a.time[0]:.3f}–{a.time[-1]:.3f} s)",
                "kPa = kJ/m³",
                diverging=False,
                footer=_split(a, a.work_kpa, "{:.2f} kPa"),
            )
        )
    return files


_RING_COLOURS = {"basal": "tab:blue", "mid": "tab:green", "apical": "tab:orange", "apex": "tab:red"}


def _ring(k: int) -> str:
    return "basal" if k <= 6 else "mid" if k <= 12 else "apical" if k <= 16 else "apex"


def strain_curves(
    a: RegionalAnalysis, path: Path, pressure: tuple[np.ndarray, np.ndarray] | None = None
) -> Path:
    """Strain–time curves per segment (one panel per quantity) and, if given, the LV pressure
    (``(t s, p kPa)``, drawn in mmHg) with ED, ES (aortic closure), AVO and MVO (aortic and mitral
    opening) marked."""
    plt = _plt()
    qs = [q for q in QUANTITIES if q in a.curves]
    n = len(qs) + (pressure is not None)
    cols = 2
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(10, 2.8 * rows), sharex=True, squeeze=False)
    short = {"aortic_opening": "AVO", "mitral_opening": "MVO"}
    events = {"ED": a.t_ed, "ES": a.t_es, **{short[k]: v for k, v in a.events.items() if k in short}}
    for ax, q in zip(axes.flat, qs, strict=False):
        c = 100 * a.curves[q]
        for j in range(17):
            k = j + 1
            ax.plot(
                a.time,
                c[:, j],
                color=_RING_COLOURS[_ring(k)],
                lw=0.8,
                alpha=0.8,
                label=_ring(k) if k in (1, 7, 13, 17) else None,
            )
        for key, style in (("LV", "k-"), ("infarct", "m--"), ("border_zone", "c--"), ("remote", "y--")):
            if key in a.regions:
                ax.plot(a.time, c[:, a.regions.index(key)], style, lw=2, label=key.replace("_", " "))
        ax.set_ylabel(f"{QUANTITIES[q][0]} (%)")
        ax.axhline(0, color="0.6", lw=0.5)
        ax.grid(True, alpha=0.3)
    axes.flat[0].legend(fontsize=7, ncol=2)
    if pressure is not None:
        ax = axes.flat[len(qs)]
        t, p = pressure
        ax.plot(t, np.asarray(p) / MMHG_TO_KPA, "k-")
        ax.set_ylabel("LV pressure (mmHg)")
        ax.grid(True, alpha=0.3)
    for ax in axes.flat[:n]:
        for t_ev in events.values():
            ax.axvline(t_ev, color="0.4", ls=":", lw=0.8)
        ax.set_xlim(a.time[0], a.time[-1])
    label_ax = axes.flat[n - 1]
    for name, t_ev in events.items():
        label_ax.text(
            t_ev,
            0.98,
            f" {name}",
            transform=label_ax.get_xaxis_transform(),
            fontsize=7,
            va="top",
            ha="left",
            color="0.3",
        )
    for ax in axes.flat[n:]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("time t (s)")
    fig.suptitle(f"Segment strains relative to ED (engineering, %), beat {a.beat}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_csv(a: RegionalAnalysis, path: Path) -> Path:
    """``segments.csv``: one row per region (``RegionalAnalysis.rows``), 6 significant digits,
    empty cells where a value is undefined (no points, no fibres)."""
    rows = a.rows()
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(rows[0]))
        for r in rows:
            w.writerow(
                [
                    f"{v:.6g}"
                    if isinstance(v, float) and np.isfinite(v)
                    else ""
                    if isinstance(v, float)
                    else v
                    for v in r.values()
                ]
            )
    return path
