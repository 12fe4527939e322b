"""``hermite-heart circulation``: the R1 closed loop alone (``../shared/docs/physiology.md`` §3.1).

Prints per-beat metrics (EDV, ESV, SV, EF, peak p, EDP, work) of the ventricles, or one JSON
object with ``--json``; ``--csv`` writes the cycle-resolved trace (every step: t, V, p of the
eight compartments, the eight flows and the four valve states); ``--png`` draws the PV loops of
the last beat. ``--params`` reads a JSON object of R1 overrides (field paths as in
:meth:`~solver_service.circulation.parameters.R1Parameters.from_dict`).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from ..circulation.metrics import chamber_metrics, loop_summary
from ..circulation.parameters import R1Parameters
from ..circulation.r1 import COMPARTMENTS, FLOWS, VALVES, Trace, run
from . import UserError


def _params(args: argparse.Namespace) -> R1Parameters:
    overrides = {}
    if args.params:
        try:
            overrides = json.loads(Path(args.params).read_text())
        except json.JSONDecodeError as exc:
            raise UserError(f"--params {args.params}: not JSON ({exc})") from None
        if not isinstance(overrides, dict):
            raise UserError(f"--params {args.params}: expected a JSON object")
    if args.hr is not None:
        overrides = {**overrides, "heart_rate": args.hr}
    return R1Parameters.from_dict(overrides)


def _per_beat(trace: Trace) -> list[dict[str, object]]:
    rows = []
    for k in range(trace.beats):
        s = trace.beat(k)
        row: dict[str, object] = {"beat": k + 1}
        for name in ("lv", "rv", "la", "ra"):
            v, p = trace.compartment(name)
            row[name] = chamber_metrics(v[s], p[s]).to_dict()
        rows.append(row)
    return rows


def write_csv(path: str, trace: Trace) -> None:
    """One row per time step: t (s), V_* (mL), p_* (mmHg), Q_* (mL/s), open_* (0/1)."""
    header = (
        ["t"]
        + [f"V_{c}" for c in COMPARTMENTS]
        + [f"p_{c}" for c in COMPARTMENTS]
        + [f"Q_{f}" for f in FLOWS]
        + [f"open_{v}" for v in VALVES]
    )
    data = np.column_stack([trace.t, trace.volumes, trace.pressures, trace.flows, trace.valves.astype(int)])
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in data:
            w.writerow([f"{x:.10g}" for x in row])


def write_png(path: str, trace: Trace, title: str) -> None:
    """PV loops (V in mL, p in mmHg) of the four chambers over the last beat."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = trace.beat(trace.beats - 1)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    for ax, names in zip(axes, (("lv", "rv"), ("la", "ra")), strict=True):
        for name in names:
            v, p = trace.compartment(name)
            m = chamber_metrics(v[s], p[s])
            ax.plot(v[s], p[s], label=f"{name.upper()}  W = {m.work_kpa_ml:.1f} kPa·mL")
        ax.set_xlabel("volume V (mL)")
        ax.set_ylabel("pressure p (mmHg)")
        ax.grid(alpha=0.3)
        ax.legend()
    axes[0].set_title("ventricles")
    axes[1].set_title("atria")
    fig.suptitle(title)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_command(args: argparse.Namespace) -> int:
    if args.beats < 1:
        raise UserError(f"--beats must be >= 1, got {args.beats}")
    if not args.dt > 0:
        raise UserError(f"--dt must be positive, got {args.dt}")
    params = _params(args)
    try:
        trace = run(params, beats=args.beats, dt=args.dt, scheme=args.scheme)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    rows = _per_beat(trace)
    last = loop_summary(trace, trace.beats - 1)
    total = trace.volumes.sum(axis=1)
    conservation = float(np.max(np.abs(total - params.total_volume)) / params.total_volume)
    if args.csv:
        write_csv(args.csv, trace)
    title = (
        f"R1 closed loop, {params.heart_rate:g} bpm, beat {trace.beats} ({args.scheme}, Δt = {args.dt:g} s)"
    )
    if args.png:
        write_png(args.png, trace, title)
    if args.json:
        out = {
            "model": "R1",
            "heart_rate": params.heart_rate,
            "dt": args.dt,
            "scheme": args.scheme,
            "beats": rows,
            "last_beat": last,
            "max_relative_volume_error": conservation,
            "parameters": params.to_dict(),
        }
        print(json.dumps(out))
        return 0
    print(title)
    print(
        f"{'beat':>4}  {'LV EDV':>7} {'ESV':>6} {'EF%':>5} {'pmax':>6} {'EDP':>5} "
        f"{'W mmHg·mL':>10} {'kPa·mL':>7}"
        f"   {'RV EDV':>7} {'ESV':>6} {'pmax':>5} {'kPa·mL':>7}"
    )
    for row in rows:
        lv, rv = row["lv"], row["rv"]
        assert isinstance(lv, dict) and isinstance(rv, dict)
        print(
            f"{row['beat']:>4}  {lv['edv']:7.1f} {lv['esv']:6.1f} {100 * lv['ef']:5.1f} "
            f"{lv['peak_pressure']:6.1f} "
            f"{lv['edp']:5.2f} {lv['work_mmhg_ml']:10.0f} {lv['work_kpa_ml']:7.1f}   "
            f"{rv['edv']:7.1f} {rv['esv']:6.1f} {rv['peak_pressure']:5.1f} {rv['work_kpa_ml']:7.1f}"
        )
    print(
        f"last beat: aorta {last['sa_min']:.1f}/{last['sa_mean']:.1f}/{last['sa_max']:.1f} mmHg, "
        f"pulmonary artery {last['pa_min']:.1f}/{last['pa_mean']:.1f}/{last['pa_max']:.1f} mmHg, "
        f"cardiac output {last['cardiac_output']:.2f} L/min; "
        f"max |ΣV − V_tot|/V_tot = {conservation:.1e}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("circulation", help="run the R1 closed-loop 0D circulation alone; per-beat PV metrics")
    p.add_argument("--beats", type=int, default=10, help="number of beats (default 10)")
    p.add_argument("--hr", type=float, default=None, help="heart rate in beats/min (default 75)")
    p.add_argument("--dt", type=float, default=1e-3, help="time step in s (default 0.001)")
    p.add_argument(
        "--scheme",
        choices=["rk4", "be"],
        default="rk4",
        help="rk4 (default; the physiology.md 3.1 reference) or be (backward Euler, the FE coupling scheme)",
    )
    p.add_argument("--params", help='JSON file of R1 parameter overrides, e.g. {"lv": {"emin": 0.08}}')
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--csv", metavar="FILE", help="write the cycle-resolved trace (every step) as CSV")
    p.add_argument("--png", metavar="FILE", help="write the PV loops of the last beat as a PNG (matplotlib)")
    p.set_defaults(func=run_command)
