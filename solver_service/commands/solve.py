"""``hermite-heart solve REQUEST --out SOLUTION [--json] [--csv] [--png]``: run a request locally.

Progress on stderr (:mod:`solver_service.progress`): on a terminal a tqdm bar over the load
fraction (static) or the run's simulated time (beat: beat, time in the cycle, phase, Newton
iteration, cavity p/V, ETA); in a log one line per beat. Ctrl-C stops after the current step,
writes the converged part (outcome ``cancelled``) and exits 130 (:mod:`solver_service.interrupt`).

``--json`` prints one object (converged, steps, newton_iterations, wall_s, dofs, probes,
cavity_volumes_mm3; for a beat also ``beats``, per-beat metrics per chamber) on stdout.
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

from shared.documents import document_files
from shared.documents.simulation_request import SimulationRequest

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


def run(args: argparse.Namespace) -> int:
    from ..interrupt import EXIT_INTERRUPTED, StopOnInterrupt
    from ..progress import RunProgress
    from ..simulate import run_simulation

    request = SimulationRequest.from_dict(document_files.load(args.request))
    t0 = time.perf_counter()
    out = Path(args.out)
    beat = request.beat if request.protocol == "beat" else None
    if beat is None and (args.csv or args.png):
        print("--csv and --png need a beat request (protocol: beat)", file=sys.stderr)
        return 2
    shown = None
    if not args.quiet:
        shown = RunProgress(beats=beat["beats"], cycle_s=beat["cycle_length_s"]) if beat else RunProgress()
    # Ctrl-C: the solve stops after its current step and its converged part is written (exit 130)
    try:
        with StopOnInterrupt() as stop:
            sol = run_simulation(
                request, progress=None if shown is None else shown.update, should_stop=stop.requested
            )
    finally:
        if shown is not None:
            shown.close()
    code = EXIT_INTERRUPTED if stop.requested() else 0 if sol.converged else 1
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
        return code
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
        stuck = f"; largest residual in element {f['residual_element']}" if "residual_element" in f else ""
        print(
            f"  failure: {f['reason']} at {where} "
            f"(worst element {f['worst_element']}, min det F {f['worst_min_J']:.3g}{stuck})"
        )
    if code == EXIT_INTERRUPTED:
        print(f"interrupted: the converged part ({sol.outcome}) is in {out}", file=sys.stderr)
    return code


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("solve", help="solve a simulation request locally and write the solution document")
    p.add_argument("request", help="simulation-request document (.json or .npz)")
    p.add_argument("--out", required=True, help="solution document to write (.json or .npz)")
    p.add_argument("--json", action="store_true", help="print one JSON summary object")
    p.add_argument(
        "--quiet", action="store_true", help="no progress (a bar on a terminal, one line per beat in logs)"
    )
    p.add_argument("--csv", action="store_true", help="beat runs: write <out>.cycle.csv (every time step)")
    p.add_argument("--png", action="store_true", help="beat runs: write <out>.pv.png (PV loops)")
    p.set_defaults(func=run)
