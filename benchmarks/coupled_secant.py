"""Coupled-step strategies on the coarse LV beat's systole (the figures of mechanics/coupled_secant.py).

Runs the 4x2x1 (or ``--mesh C L T``) human LV beat of ``examples/beat_lv.py`` at dt 4 ms from t = 0
to ``--until`` (0.12 s: isovolumic contraction and early ejection, 30 steps) once per strategy and
prints Newton iterations, factorisations, the time loop's wall time and the largest relative p/V
difference from the first strategy's run.

Run: ``PYTHONPATH=. nice -n 10 python benchmarks/coupled_secant.py [--mesh 8 4 2] [--until 0.12]
[--strategies newton,modified-newton,secant]`` (seconds for 4x2x1; ~30 s for 8x4x2).
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
from beat_lv import beat_request

from shared.documents.simulation_request import SimulationRequest
from solver_service.simulate import run_simulation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", nargs=3, type=int, default=[4, 2, 1])
    ap.add_argument("--until", type=float, default=0.12)
    ap.add_argument("--strategies", default="newton,modified-newton,secant")
    args = ap.parse_args()
    base = beat_request(tuple(args.mesh), beats=1, dt=0.004, prerun_beats=2, state_every_ms=20.0)
    ref = None
    for strategy in args.strategies.split(","):
        doc = copy.deepcopy(base)
        doc["solver"]["strategy"] = strategy
        seen: list[dict] = []

        def progress(p, _seen=seen):
            if p["accepted"]:
                _seen.append(p)

        def stop(_seen=seen):
            return bool(_seen) and _seen[-1]["t"] >= args.until - 1e-9

        with threadpool_limits(limits=1):
            sol = run_simulation(SimulationRequest.from_dict(doc), progress=progress, should_stop=stop)
        s = sol.series
        ref = s if ref is None else ref
        dp = np.max(np.abs(s["lv.p_kpa"] - ref["lv.p_kpa"]) / np.abs(ref["lv.p_kpa"]))
        dv = np.max(np.abs(s["lv.v_ml"] - ref["lv.v_ml"]) / np.abs(ref["lv.v_ml"]))
        print(
            f"{strategy:16s} ran {sol.beat['strategies']['coupled']:16s} steps {s['t'].size - 1:4d} "
            f"iterations {int(s['newton_iterations'].sum()):5d} "
            f"factorisations {int(s['factorisations'].sum()):4d} "
            f"loop {sol.beat['loop_wall_s']:6.2f} s  p {dp:.1e} V {dv:.1e}",
            flush=True,
        )


if __name__ == "__main__":
    main()
