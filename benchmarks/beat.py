"""Heartbeat benchmark: the human LV (examples/beat_lv.py) for N beats, per-beat figures.

``python benchmarks/beat.py [--mesh C L T] [--beats N] [--dt S] [--sigma-scale S]
[--strategy newton|newton-krylov] [--refine] [--json OUT]``

Prints per beat: wall time, time steps, Newton iterations, factorisations, peak memory
(process peak RSS), and the LV EDV, ESV, EF, peak pressure, EDP and work W. ``--refine`` also
runs the mesh with twice the circumferential and longitudinal elements and prints the
relative differences of EDV, ESV and W on the last common beat (the 3 % criterion of issue 10).
BLAS is single-threaded as in the service (``run_simulation``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "examples"))

from beat_lv import SIGMA_SCALE, beat_request  # noqa: E402

from shared.documents.simulation_request import SimulationRequest  # noqa: E402


def run_one(mesh, beats, dt, sigma_scale, strategy, prerun, quiet=False, fit="first-beat") -> dict:
    from solver_service.simulate import run_simulation

    req = SimulationRequest.from_dict(
        beat_request(
            tuple(mesh),
            beats=beats,
            dt=dt,
            sigma_scale=sigma_scale,
            prerun_beats=prerun,
            fit=fit,
            **({} if strategy is None else {"strategy": strategy}),
        )
    )
    t0 = time.perf_counter()
    last = [0.0]

    def progress(p):
        if p["accepted"] and not quiet and p["t"] >= last[0] + 0.05:
            last[0] = p["t"]
            c = p["cavities"]["lv"]
            print(
                f"    t={p['t']:.3f} s {p['phase']:<23} p={c['p_mmHg']:6.1f} mmHg V={c['V_mL']:6.1f} mL "
                f"({time.perf_counter() - t0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )

    c0 = time.process_time()
    sol = run_simulation(req, progress=progress)
    cpu = time.process_time() - c0  # CPU seconds of this process: less load-dependent than wall
    return {
        "mesh": list(mesh),
        "dofs": sol.n_dofs,
        "outcome": sol.outcome,
        "failure": None
        if sol.failure is None
        else {k: v for k, v in sol.failure.items() if k != "residuals"},
        "wall_s": time.perf_counter() - t0,
        "cpu_s": cpu,
        "inflation": sol.beat["inflation"],
        "prerun_edp_mmHg": sol.beat["prerun"]["edp_mmHg"],
        "fit": sol.beat.get("fit"),
        "beats": sol.beat["beats"],
        "max_volume_error": float(sol.series["volume_error"].max()),
        "timings": sol.timings,
    }


def print_run(r: dict) -> None:
    print(
        f"mesh {'x'.join(map(str, r['mesh']))} ({r['dofs']} dofs): {r['outcome']}, {r['wall_s']:.1f} s wall, "
        f"{r['cpu_s']:.1f} s CPU, "
        f"inflation {r['inflation']['wall_s']:.1f} s to {r['prerun_edp_mmHg'][0]:.2f} mmHg -> "
        f"{r['inflation'].get('volume_ml', [float('nan')])[0]:.1f} mL, "
        f"max |V_FE - V_0D|/V {r['max_volume_error']:.1e}"
    )
    print(
        "  beat  wall_s  steps  newton  factor.  mem_MB   EDV_mL  ESV_mL  EF_%  peak_mmHg  EDP_mmHg  "
        "W_kPa.mL  W_mmHg.mL  dEDV_mL"
    )
    prev = None
    for b in r["beats"]:
        c = b["chambers"]["lv"]
        dedv = "" if prev is None else f"{c['edv'] - prev:+8.2f}"
        prev = c["edv"]
        print(
            f"  {b['beat']:4d}  {b['wall_s']:6.1f}  {b['steps']:5d}  {b['newton_iterations']:6d}  "
            f"{b['factorisations']:7d}  {b['peak_memory_mb']:6.0f}   {c['edv']:6.2f}  {c['esv']:6.2f}  "
            f"{100 * c['ef']:4.1f}  {c['peak_pressure']:9.1f}  {c['edp']:8.2f}  {c['work_kpa_ml']:8.1f}  "
            f"{c['work_mmhg_ml']:9.0f}  {dedv}"
        )
    if r.get("fit"):
        print(f"  circulation refitted after beat {r['fit']['after_beat']}: {r['fit']['chambers']}")
    if r["failure"]:
        print(f"  failure: {r['failure']}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", nargs=3, type=int, default=[6, 3, 1], metavar=("C", "L", "T"))
    ap.add_argument("--beats", type=int, default=3)
    ap.add_argument("--dt", type=float, default=0.001)
    ap.add_argument("--sigma-scale", type=float, default=SIGMA_SCALE)
    ap.add_argument(
        "--strategy",
        default=None,
        choices=["newton", "newton-krylov"],
        help="default: the example's (newton-krylov)",
    )
    ap.add_argument("--prerun", type=int, default=10, help="0D pre-run beats")
    ap.add_argument(
        "--fit",
        default="first-beat",
        choices=["none", "first-beat", "every-beat"],
        help="beat.circulation.fit (default: the example's first-beat)",
    )
    ap.add_argument("--refine", action="store_true", help="also run the 2x circumferential/longitudinal mesh")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--json", help="write the figures to this JSON file")
    a = ap.parse_args(argv)
    from threadpoolctl import threadpool_limits

    print("2-core shared machine, loaded by parallel work (figures are wall-clock)")
    runs = []
    meshes = [a.mesh] + ([[2 * a.mesh[0], 2 * a.mesh[1], a.mesh[2]]] if a.refine else [])
    with threadpool_limits(limits=1):
        for mesh in meshes:
            r = run_one(mesh, a.beats, a.dt, a.sigma_scale, a.strategy, a.prerun, a.quiet, a.fit)
            print_run(r)
            runs.append(r)
    if a.refine and all(r["beats"] for r in runs):
        k = min(len(r["beats"]) for r in runs) - 1
        c0, c1 = (r["beats"][k]["chambers"]["lv"] for r in runs)
        diff = {key: abs(c0[key] / c1[key] - 1) for key in ("edv", "esv", "work_kpa_ml")}
        print(
            f"refinement, beat {k + 1}: |dEDV| {100 * diff['edv']:.2f} %, |dESV| {100 * diff['esv']:.2f} %, "
            f"|dW| {100 * diff['work_kpa_ml']:.2f} % (criterion 3 %)"
        )
    if a.json:
        Path(a.json).write_text(json.dumps(runs, indent=1, default=float))
    return 0 if all(r["outcome"] == "converged" for r in runs) else 1


if __name__ == "__main__":
    raise SystemExit(main())
