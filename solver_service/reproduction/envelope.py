"""The envelope of infarct effects the paper's healthy row allows (``reproduce jafari2019 --envelope``).

The healthy Table-3 row does not determine the infarct's effect (``../shared/docs/
jafari-identifiability.md``): the quantities it leaves free move it. This sweeps them on the 0D
surrogate of the FE heart (:func:`~.calibrate.fe_surrogate`), holding the healthy row by
calibration (:func:`~.calibrate.calibrate`) at every point:

- ``c_sv``, ``c_pv``: systemic and pulmonary venous compliances (mL/mmHg);
- ``lv_scale``: the LV's active elastance scale (its strength against its load, hence EF);
- ``law``: the infarct as a uniform LV elastance change (eact ×, emin ×): ``Emax x0.90``,
  ``Emax x0.75``, or ``FE``, the FE infarct's own (its surrogate's eact and emin over the
  healthy surrogate's).

Each point: the calibrated healthy periodic state, then the infarct (a) at beat 7 from the healthy
periodic state (the acute experiment, the paper's count) and (b) at its own periodic state (what
the reproduction's FE cases, each with its own pre-run, compare). Points run on Dask: a
``LocalCluster`` by default, or the scheduler at an address. FE runs at the corners are not made
here (each is a full reproduction; run them with ``--circulation`` from ``envelope.csv``).
"""

from __future__ import annotations

import csv
import itertools
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..circulation.parameters import R1Parameters
from ..circulation.surrogate import rk4_beats
from .calibrate import (
    PAPER_EFFECTS,
    PAPER_HEALTHY,
    ROW,
    calibrate,
    effects,
    periodic_row,
    row_of_beat,
    with_fitted,
)

GRID = {
    "c_sv": (5.0, 15.0, 40.0, 110.0),
    "c_pv": (5.0, 15.0, 40.0),
    "lv_scale": (1.0, 0.5, 0.25),
}
LAWS = {"Emax x0.90": (0.90, 1.0), "Emax x0.75": (0.75, 1.0)}
ACUTE_BEAT = 7
# "reproduces the paper": total work, LV peak and RV work effects each within this fraction of
# the paper's (-19.8, -13.1, -10.4 %), in either the acute or the periodic reading
MATCH_FRACTION = 0.25
READINGS = {"acute": "beat 7 from the healthy periodic state", "periodic": "the infarct's own periodic state"}


@dataclass(frozen=True)
class Point:
    """One envelope point: the free quantities (mL/mmHg, dimensionless) and the infarct law."""

    c_sv: float
    c_pv: float
    lv_scale: float
    law: str
    eact_factor: float
    emin_factor: float


@dataclass(frozen=True)
class Outcome:
    """A point's calibrated healthy state and infarct effects (%; :func:`~.calibrate.effects`)."""

    point: Point
    success: bool
    calibration: dict[str, float]
    healthy: dict[str, float]
    acute: dict[str, float] = field(default_factory=dict)
    periodic: dict[str, float] = field(default_factory=dict)
    message: str = ""

    def flat(self) -> dict[str, Any]:
        """One CSV row."""
        out: dict[str, Any] = {**asdict(self.point), "success": self.success, "message": self.message}
        out.update({f"cal_{k}": v for k, v in self.calibration.items()})
        for k in ("lv_ef_pct", "lv_edv_ml", "lv_esv_ml", *ROW):
            out[f"healthy_{k}"] = self.healthy.get(k, math.nan)
        out.update({f"acute_{k}": v for k, v in self.acute.items()})
        out.update({f"periodic_{k}": v for k, v in self.periodic.items()})
        return out


def points(grid: dict | None = None, laws: dict | None = None) -> list[Point]:
    """The full factorial of ``grid`` (default :data:`GRID`) and ``laws`` (name → (eact ×, emin ×))."""
    g = {**GRID, **(grid or {})}
    laws = LAWS if laws is None else laws
    return [
        Point(c_sv, c_pv, s, name, *laws[name])
        for c_sv, c_pv, s, name in itertools.product(g["c_sv"], g["c_pv"], g["lv_scale"], laws)
    ]


def heart_at(base: R1Parameters, p: Point) -> R1Parameters:
    """The healthy 0D heart of a point: ``base`` with its venous compliances and LV strength."""
    return replace(
        base,
        sv=replace(base.sv, compliance=p.c_sv),
        pv=replace(base.pv, compliance=p.c_pv),
        lv=replace(base.lv, eact=base.lv.eact * p.lv_scale),
    )


def run_point(
    base: R1Parameters, p: Point, target: dict[str, float] | None = None, start: dict | None = None
) -> Outcome:
    """Calibrate the point's healthy heart to ``target`` (default the paper's row; first guess
    ``start``, e.g. the base heart's own calibration), then run the infarct."""
    heart = heart_at(base, p)
    cal = calibrate(heart, target or PAPER_HEALTHY, start=start)
    if not cal.success:
        return Outcome(p, False, cal.values, cal.row, message=cal.message)
    healthy = with_fitted(heart, cal.values)
    infarct = replace(
        healthy,
        lv=replace(healthy.lv, eact=healthy.lv.eact * p.eact_factor, emin=healthy.lv.emin * p.emin_factor),
    )
    # acute: the infarct from the healthy periodic state (a beat boundary), beat ACUTE_BEAT
    vol, pres = rk4_beats(infarct, np.asarray(cal.volumes), ACUTE_BEAT)
    n = round(infarct.cycle_length / 1e-3)
    acute = row_of_beat(vol[-n - 1 :], pres[-n - 1 :])
    own, _ = periodic_row(infarct, vol[-1])
    return Outcome(p, True, cal.values, cal.row, effects(cal.row, acute), effects(cal.row, own))


def _run_point_dict(base: dict, p: Point, target: dict | None, start: dict | None) -> Outcome:
    return run_point(R1Parameters.from_dict(base, path="envelope.base"), p, target, start)


def sweep(
    base: R1Parameters,
    pts: list[Point],
    scheduler: str | None = None,
    workers: int = 2,
    target: dict[str, float] | None = None,
    start: dict[str, float] | None = None,
) -> list[Outcome]:
    """Every point on Dask: the scheduler at ``scheduler``, else a ``LocalCluster`` of ``workers``
    single-threaded worker processes. Results in the order of ``pts``."""
    from dask.distributed import Client, LocalCluster

    args = ([base.to_dict()] * len(pts), pts, [target] * len(pts), [start] * len(pts))
    if scheduler is not None:
        with Client(scheduler) as client:
            return client.gather(client.map(_run_point_dict, *args, pure=False))
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with Client(cl) as client:
            return client.gather(client.map(_run_point_dict, *args, pure=False))


def matches(o: Outcome, reading: str) -> bool:
    """Whether an outcome's total, LV peak and RV work effects are each within
    :data:`MATCH_FRACTION` of the paper's, in the ``acute`` or ``periodic`` reading."""
    e = getattr(o, reading)
    keys = ("total_work_pct", "lv_peak_pressure_pct", "rv_work_pct")
    return o.success and all(
        abs(e[k] - PAPER_EFFECTS[k]) <= MATCH_FRACTION * abs(PAPER_EFFECTS[k]) for k in keys
    )


def write_envelope(outcomes: list[Outcome], out: Path, title: str) -> str:
    """``envelope.csv`` (one row per point), ``envelope.png`` and ``envelope.md`` (returned)."""
    out = Path(out)
    rows = [o.flat() for o in outcomes]
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with (out / "envelope.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    ok = [o for o in outcomes if o.success]
    lines = [f"# Envelope of the infarct effects with the healthy row held: {title}", ""]
    lines.append(f"{len(ok)} of {len(outcomes)} points calibrated to the healthy row.")
    for reading in ("acute", "periodic"):
        lines += [
            "",
            f"## {reading} ({READINGS[reading]})",
            "",
        ]
        lines += [
            "| law | points | total (%) | LV peak (%) | RV work (%) | lowest (%) | match the paper |",
            "|---|---|---|---|---|---|---|",
        ]
        for law in dict.fromkeys(o.point.law for o in outcomes):
            sel = [o for o in ok if o.point.law == law]
            if not sel:
                continue

            def rng(k, sel=sel, reading=reading):
                v = [getattr(o, reading)[k] for o in sel]
                return f"{min(v):+.1f} … {max(v):+.1f}"

            n_match = sum(matches(o, reading) for o in sel)
            lines.append(
                f"| {law} | {len(sel)} | {rng('total_work_pct')} | {rng('lv_peak_pressure_pct')} | "
                f"{rng('rv_work_pct')} | {rng('min_aortic_pressure_pct')} | {n_match} |"
            )
        hits = [o for o in ok if matches(o, reading)]
        lines.append("")
        if hits:
            lines.append("Points that reproduce the paper (each effect within 25 % of its value):")
            for o in hits:
                p, e = o.point, getattr(o, reading)
                lines.append(
                    f"- {p.law}, C_sv {p.c_sv:g}, C_pv {p.c_pv:g}, LV x{p.lv_scale:g} (healthy EF "
                    f"{o.healthy['lv_ef_pct']:.0f} %): total {e['total_work_pct']:+.1f}, LV peak "
                    f"{e['lv_peak_pressure_pct']:+.1f}, RV {e['rv_work_pct']:+.1f}, "
                    f"lowest {e['min_aortic_pressure_pct']:+.1f} %"
                )
        else:
            lines.append("No point reproduces the paper (each effect within 25 % of its value).")
    lines += [
        "",
        f"Paper: total {PAPER_EFFECTS['total_work_pct']}, LV peak {PAPER_EFFECTS['lv_peak_pressure_pct']}, "
        f"RV {PAPER_EFFECTS['rv_work_pct']}, lowest {PAPER_EFFECTS['min_aortic_pressure_pct']} %.",
    ]
    text = "\n".join(lines) + "\n"
    (out / "envelope.md").write_text(text)
    _figure(ok, out / "envelope.png", title)
    return text


def _figure(ok: list[Outcome], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = (
        ("total_work_pct", "total work"),
        ("lv_peak_pressure_pct", "LV peak pressure"),
        ("rv_work_pct", "RV work"),
    )
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5), sharex=True)
    laws = list(dict.fromkeys(o.point.law for o in ok))
    colors = dict(zip(laws, ("tab:blue", "tab:orange", "tab:red", "tab:green", "tab:purple"), strict=False))
    markers = dict(zip(GRID["c_sv"], ("v", "s", "o", "^"), strict=False))
    for r, reading in enumerate(("acute", "periodic")):
        for c, (k, name) in enumerate(keys):
            ax = axes[r, c]
            for o in ok:
                ax.scatter(
                    o.healthy["lv_ef_pct"],
                    getattr(o, reading)[k],
                    s=18,
                    color=colors.get(o.point.law, "k"),
                    marker=markers.get(o.point.c_sv, "o"),
                    alpha=0.7,
                )
            ax.axhline(PAPER_EFFECTS[k], color="k", ls="--", lw=1)
            ax.axhspan(
                PAPER_EFFECTS[k] * (1 + MATCH_FRACTION),
                PAPER_EFFECTS[k] * (1 - MATCH_FRACTION),
                color="k",
                alpha=0.08,
            )
            ax.set_title(f"{name}, {reading}", fontsize=10)
            ax.set_ylabel("infarct effect (%)")
            ax.grid(True, alpha=0.3)
            if r == 1:
                ax.set_xlabel("healthy LV EF (%) with the row held")
    handles = [plt.Line2D([], [], color=colors[law], marker="o", ls="", label=law) for law in laws]
    handles += [
        plt.Line2D([], [], color="gray", marker=m, ls="", label=f"C_sv {c:g}") for c, m in markers.items()
    ]
    handles.append(plt.Line2D([], [], color="k", ls="--", label="paper (band ±25 %)"))
    axes[0, 0].legend(handles=handles, fontsize=7)
    import textwrap

    fig.suptitle(textwrap.fill(title, 140), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fe_law(healthy: R1Parameters, infarct: R1Parameters) -> tuple[float, float]:
    """The FE infarct's law as surrogate ratios (eact ×, emin ×) of the LV."""
    return infarct.lv.eact / healthy.lv.eact, infarct.lv.emin / healthy.lv.emin


def envelope_reproduction(
    opts, source: Path | None = None, scheduler: str | None = None, workers: int = 2, grid: dict | None = None
) -> dict:
    """``reproduce jafari2019 --envelope``: the surrogates of an FE reproduction (``source``, a
    previous run's output folder; else the reproduction ``opts`` is run first), the sweep on Dask,
    ``envelope.csv|md|png`` in ``opts.out``. Returns {"outcomes", "surrogate_vs_fe_pct", "text"}."""
    import json
    import time

    from shared.documents import document_files
    from shared.documents.solution_document import SolutionDocument

    from . import jafari2019
    from .calibrate import _table_row, fe_surrogate

    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    if source is None:
        jafari2019.reproduce(opts)
        source = out
    source = Path(source)
    try:
        prov = json.loads((source / "provenance.json").read_text())
        sols = {
            c: SolutionDocument.from_dict(document_files.load(source / f"{c}.npz"))
            for c in ("healthy", "infarct")
        }
    except (OSError, ValueError, KeyError) as exc:
        raise RuntimeError(
            f"{source} holds no reproduction outputs (provenance.json, healthy.npz, infarct.npz): {exc}"
        ) from None
    circ = prov["results"]["healthy"].get("circulation", {})
    sur = {c: fe_surrogate(sols[c], circ) for c in sols}
    fe = {c: _table_row(prov["summaries"][c]) for c in sols}
    gap = {c: {k: 100.0 * (periodic_row(sur[c])[0][k] / fe[c][k] - 1.0) for k in ROW} for c in sols}
    laws = {**LAWS, "FE": fe_law(sur["healthy"], sur["infarct"])}
    start = calibrate(sur["healthy"]).values
    pts = points(grid, laws)
    t0 = time.perf_counter()
    outcomes = sweep(sur["healthy"], pts, scheduler=scheduler, workers=workers, start=start)
    wall = time.perf_counter() - t0
    title = (
        f"0D surrogates of {source} (LV eact {sur['healthy'].lv.eact:.3g}, emin {sur['healthy'].lv.emin:.3g} "
        f"mmHg/mL; FE infarct law eact x{laws['FE'][0]:.3f}, emin x{laws['FE'][1]:.3f}); {len(pts)} points "
        f"in {wall:.0f} s on {'scheduler ' + scheduler if scheduler else f'a {workers}-worker LocalCluster'}"
    )
    text = write_envelope(outcomes, out, title)
    worst = max(abs(v) for g in gap.values() for v in g.values())
    extra = (
        "\nSurrogate vs FE (the source run's last beat; periodic 0D beat of each surrogate under the run's "
        "circulation): "
        + "; ".join(f"{c} " + ", ".join(f"{k} {v:+.1f} %" for k, v in g.items()) for c, g in gap.items())
        + f". Largest {worst:.1f} %: the envelope's effects carry this surrogate error. No FE corner runs "
        "were made here (each is a full reproduction: run one with --circulation from envelope.csv).\n"
    )
    (out / "envelope.md").write_text(text + extra)
    return {"outcomes": outcomes, "surrogate_vs_fe_pct": gap, "text": text + extra, "wall_s": wall}


__all__ = [
    "GRID",
    "LAWS",
    "Outcome",
    "Point",
    "envelope_reproduction",
    "fe_law",
    "heart_at",
    "matches",
    "points",
    "run_point",
    "sweep",
    "write_envelope",
]
