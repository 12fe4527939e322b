"""``hermite-heart solve REQUEST --out SOLUTION [--json] [--csv] [--png]``: run a request locally.

Static requests: a tqdm bar over the load fraction on stderr; ``--json`` prints one object
(converged, steps, newton_iterations, wall_s, dofs, probes, cavity_volumes_mm3) on stdout.

Beat requests (``protocol: beat``): a tqdm bar over the run's cycle time (ms) with the beat,
phase and cavity p/V; ``--json`` adds ``beats`` (per-beat metrics per chamber) to the object.
``--csv`` writes the cycle-resolved series next to the output (``<out>.cycle.csv``: t, dt,
each FE cavity's p and V, every 0D compartment's V and p, every flow and valve state) and
``--png`` the PV loops (``<out>.pv.png``: one curve per beat and FE chamber, mL vs mmHg).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from shared import document_files
from shared.simulation_request import SimulationRequest

from ..cycle_files import write_cycle_csv, write_pv_png


def summary(sol, wall_s: float) -> dict:
    """The ``--json`` object of a solution."""
    out = {
        "converged": sol.converged,
        "outcome": sol.outcome,
        "steps": sol.n_steps,
        "newton_iterations": int(sol.newton_iterations.sum()),
        "wall_s": round(wall_s, 3),
        "dofs": int(sol.n_dofs),
        "probes": {k: [float(c) for c in v[-1]] for k, v in sol.probes.items()} if sol.n_steps else {},
        "cavity_volumes_mm3": {k: float(v[-1]) for k, v in sol.cavity_volumes.items()} if sol.n_steps else {},
        "failure": None
        if sol.failure is None
        else {k: v for k, v in sol.failure.items() if k not in ("residuals", "volume_errors")},
    }
    if sol.beat is not None:
        out["time_steps"] = len(sol.series.get("t", []))
        out["newton_iterations"] = int(np.sum(sol.series.get("newton_iterations", 0)))
        out["beats"] = sol.beat["beats"]
    return out


def _sidecar(out: Path, suffix: str) -> Path:
    return out.with_name(out.name.rsplit(".", 1)[0] + suffix)


def _run_beat(request, args):
    from tqdm import tqdm

    from ..simulate import run_simulation

    b = request.beat
    total_ms = round(1000 * b["beats"] * b["cycle_length_s"])
    bar = tqdm(total=total_ms, file=sys.stderr, unit="ms", desc="beat", disable=args.quiet)
    done = [0]

    def progress(p: dict) -> None:
        cav = ", ".join(
            f"{c} {v['p_mmHg']:.0f} mmHg" + (f" {v['V_mL']:.1f} mL" if "V_mL" in v else "")
            for c, v in p["cavities"].items()
        )
        bar.set_description(f"beat {p['beat']}/{b['beats']}")
        bar.set_postfix_str(
            f"t={1000 * p['cycle_time']:.0f} ms {p['phase']}, it {p['newton_iteration']}, {cav}"
        )
        now = round(1000 * p["t"])
        if p["accepted"] and now > done[0]:
            bar.update(now - done[0])
            done[0] = now

    sol = run_simulation(request, progress=progress)
    bar.close()
    return sol


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..simulate import run_simulation

    request = SimulationRequest.from_dict(document_files.load(args.request))
    t0 = time.perf_counter()
    out = Path(args.out)
    if request.protocol == "beat":
        sol = _run_beat(request, args)
    else:
        if args.csv or args.png:
            print("--csv and --png need a beat request (protocol: beat)", file=sys.stderr)
            return 2
        bar = tqdm(
            total=1000,
            file=sys.stderr,
            unit="‰",
            desc="load",
            disable=args.quiet,
            bar_format="{l_bar}{bar}| {postfix}",
        )
        done = [0]

        def progress(p: dict) -> None:
            now = (
                round(1000 * p["load_fraction"])
                if p["newton_iteration"] == 0 or p["residual"] == 0
                else done[0]
            )
            bar.set_postfix_str(
                f"step {p['step']} λ={p['load_fraction']:.3f} it {p['newton_iteration']} "
                f"|R|={p['residual']:.2e}"
            )
            if now > done[0]:
                bar.update(now - done[0])
                done[0] = now

        sol = run_simulation(request, progress=progress)
        if sol.n_steps:
            final = round(1000 * sol.load_fraction[-1])
            if final > done[0]:
                bar.update(final - done[0])
        bar.close()
    wall = time.perf_counter() - t0
    document_files.save(sol.to_dict(), out)
    extra = []
    if sol.beat is not None and sol.series:
        if args.csv:
            extra.append(write_cycle_csv(sol, _sidecar(out, ".cycle.csv")))
        if args.png:
            extra.append(write_pv_png(sol, _sidecar(out, ".pv.png")))
    if args.json:
        print(json.dumps(summary(sol, wall)))
        return 0 if sol.converged else 1
    if sol.beat is not None:
        print(
            f"{sol.outcome}: {len(sol.series.get('t', []))} time steps, "
            f"{int(np.sum(sol.series.get('newton_iterations', 0)))} Newton iterations, "
            f"{sol.n_dofs} dofs, {wall:.2f} s -> {out}"
        )
        for m in sol.beat["beats"]:
            for ch, c in m["chambers"].items():
                if c.get("fe"):
                    print(
                        f"  beat {m['beat']} {ch}: EDV {c['edv']:.1f} mL, ESV {c['esv']:.1f} mL, EF "
                        f"{100 * c['ef']:.1f} %, peak p {c['peak_pressure']:.1f} mmHg, "
                        f"EDP {c['edp']:.1f} mmHg, "
                        f"W {c['work_kpa_ml']:.1f} kPa·mL ({c['work_mmhg_ml']:.0f} mmHg·mL), "
                        f"{m['wall_s']:.1f} s, {m['steps']} steps"
                    )
    else:
        print(
            f"{sol.outcome}: {sol.n_steps} steps, {int(sol.newton_iterations.sum())} Newton iterations, "
            f"{sol.n_dofs} dofs, {wall:.2f} s -> {out}"
        )
        for k, v in sol.probes.items() if sol.n_steps else []:
            print(f"  probe {k}: {v[-1].round(5).tolist()}")
        for k, v in sol.cavity_volumes.items() if sol.n_steps else []:
            print(f"  cavity {k}: {v[-1]:.3f} mm^3")
    for p in extra:
        print(f"  wrote {p}")
    if sol.failure:
        f = sol.failure
        where = (
            f"t = {f['t']:.4f} s" if "t" in f else f"load fraction {f.get('load_fraction', float('nan')):.4g}"
        )
        print(
            f"  failure: {f['reason']} at {where} "
            f"(worst element {f['worst_element']}, min det F {f['worst_min_J']:.3g})"
        )
    return 0 if sol.converged else 1


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("solve", help="solve a simulation request locally and write the solution document")
    p.add_argument("request", help="simulation-request document (.json or .npz)")
    p.add_argument("--out", required=True, help="solution document to write (.json or .npz)")
    p.add_argument("--json", action="store_true", help="print one JSON summary object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--csv", action="store_true", help="beat runs: write <out>.cycle.csv (every time step)")
    p.add_argument("--png", action="store_true", help="beat runs: write <out>.pv.png (PV loops)")
    p.set_defaults(func=run)
