"""Coupled-step strategies side by side on windows of a reproduction beat (four-chamber or BiV).

From checkpoints of the healthy idealised ``reproduce jafari2019`` beat (reached with modified Newton),
each variant runs the same ``W`` steps; printed per variant: CPU and wall per step, Newton
iterations, factorisations, and the end state's difference from the first variant's (max |dx| in
mm, max relative difference of the cavity pressures). docs/records/reproduction-record.md "On the
four-chamber mesh" has the measured table.

Run: ``PYTHONPATH=. python benchmarks/coupled_strategies.py [four-chamber|biventricular] [W]
[STEP,STEP,...] [VARIANT,VARIANT,...]`` (defaults: four-chamber, 5, 2,45, all variants), under
``nice`` on a shared machine: the four-chamber run takes ~10 min of CPU.
"""

from __future__ import annotations

import copy
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from shared.documents.simulation_request import SimulationRequest
from solver_service.mechanics.linear_solver import preload_mumps
from solver_service.protocols.beat import run_beat
from solver_service.reproduction.jafari2019 import Options, prepare
from solver_service.reproduction.protocol import jafari_request

# name: (solver.strategy, solver.refactor_rate, solver.anderson)
VARIANTS = {
    "newton": ("newton", 0.25, 0),
    "mn 0.25": ("modified-newton", 0.25, 0),
    "mn 0.25 aa5": ("modified-newton", 0.25, 5),
    "mn 0.1 aa5": ("modified-newton", 0.1, 5),
}


def main() -> None:
    args = sys.argv[1:]
    mesh_name = args[0] if args else "four-chamber"
    W = int(args[1]) if len(args) > 1 else 5
    stops = [int(s) for s in (args[2] if len(args) > 2 else "2,45").split(",")]
    names = args[3].split(",") if len(args) > 3 else list(VARIANTS)
    preload_mumps()  # before the BLAS limit, or MUMPS's own OpenBLAS escapes it
    with threadpool_limits(limits=1):  # as run_simulation
        mesh, _, _ = prepare(Options(out=Path("."), mesh=mesh_name, anatomy="idealised", quick=True))
        base = jafari_request(mesh, label="healthy", beats=1, fit="first-beat")

        def request(name):
            strategy, rate, anderson = VARIANTS[name]
            d = copy.deepcopy(base)
            d["solver"].update(strategy=strategy, refactor_rate=rate, anderson=anderson)
            return SimulationRequest.from_dict(d)

        def run(name, resume, n):
            seen = {"n": 0}

            def progress(p):
                if p.get("accepted"):
                    seen.update(n=seen["n"] + 1, phase=p["phase"], t=p["t"])

            c0, w0 = time.process_time(), time.perf_counter()
            doc = run_beat(
                request(name), progress=progress, should_stop=lambda: seen["n"] >= n, resume_from=resume
            )
            return doc, time.process_time() - c0, time.perf_counter() - w0, seen

        doc, done = None, 0
        for stop in stops:
            doc, c, _, seen = run("mn 0.25", doc, stop - done)
            done = stop
            print(
                f"checkpoint step {stop}: t {seen.get('t')} s, {seen.get('phase')} (chain {c:.1f} s CPU)",
                flush=True,
            )
            ends = {}
            for name in names:
                d2, c, w, seen2 = run(name, doc, W)
                its = np.asarray(d2.series["newton_iterations"])[-W:].sum()
                fac = np.asarray(d2.series["factorisations"])[-W:].sum()
                ends[name] = d2.beat["resume"]
                print(
                    f"  {name:12s} to t {seen2['t']:.4f} ({seen2['phase']}): CPU/step {c / W:.2f} s, "
                    f"wall/step {w / W:.2f} s, iterations {its:.0f}, factorisations {fac:.0f}",
                    flush=True,
                )
            ref = ends[names[0]]
            for name, e in ends.items():
                dx = np.abs(ref["x"] - e["x"]).max()
                dp = (np.abs(ref["P"] - e["P"]) / np.abs(ref["P"])).max()
                print(f"    {name:12s} vs {names[0]}: max |dx| {dx:.2e} mm, max rel dP {dp:.2e}")


if __name__ == "__main__":
    main()
