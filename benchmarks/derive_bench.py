"""Time per stage of ``derive`` on a ~500-element, ~1000-node control mesh (issue 3: < 1 s, one core).

The mesh is the LV template's control mesh at 24 x 20 x 1 elements (492 hexes, 1010 nodes,
grid-capped apex; layered scheme V2). ``--geometry ball`` times the hybrid scheme instead: the
solid ball ``cube_ball(5, shell_layers=3)`` (425 hexes, 520 nodes; V2 in the 3-layer wall, V1 in
the 5 x 5 x 5 core). Run from the repository root::

    .venv/bin/python benchmarks/derive_bench.py [--repeat 5] [--geometry lv|ball] [--json]

Pin one core for the figure the issue asks for, e.g. ``taskset -c 0`` (and
``OMP_NUM_THREADS=1``; numpy here does no threaded work, but BLAS could).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from shared.subdivision import derive_hermite, quality_report
from shared.templates import template_control_mesh
from shared.templates.control_meshes import cube_ball


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs after one warm-up (default 5)")
    parser.add_argument("--circumferential", type=int, default=24)
    parser.add_argument("--longitudinal", type=int, default=20)
    parser.add_argument("--transmural", type=int, default=1)
    parser.add_argument(
        "--geometry",
        choices=("lv", "ball"),
        default="lv",
        help="lv: the LV control mesh (layered); ball: the hybrid-scheme ball",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    if args.geometry == "ball":
        control = cube_ball(5, shell_layers=3)
        name = "cube-ball 5 (3-layer wall)"
    else:
        control = template_control_mesh(
            "lv-ellipsoid",
            circumferential=args.circumferential,
            longitudinal=args.longitudinal,
            transmural=args.transmural,
        )
        name = f"lv-ellipsoid control {args.circumferential}x{args.longitudinal}x{args.transmural}"
    runs: list[dict[str, float]] = []
    for i in range(args.repeat + 1):
        t0, c0 = time.perf_counter(), time.process_time()
        d = derive_hermite(control)
        report = quality_report(d)
        total, cpu = time.perf_counter() - t0, time.process_time() - c0
        if i:
            runs.append({**report.timings_s, "total": total, "cpu": cpu})
    stages = list(runs[0])
    median = {k: statistics.median(r[k] for r in runs) for k in stages}
    best = {k: min(r[k] for r in runs) for k in stages}
    out = {
        "mesh": name,
        "elements": control.n_elements,
        "nodes": control.n_nodes,
        "extraordinary": report.n_extraordinary,
        "scheme": report.scheme,
        "median_s": median,
        "min_s": best,
        "repeat": args.repeat,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
        f"affinity {len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else '?'}",
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{out['mesh']}: {out['elements']} elements, {out['nodes']} nodes, "
            f"{out['extraordinary']} extraordinary, scheme {out['scheme']} ({out['machine']})"
        )
        print(f"  {'stage':<10} {'median':>9} {'min':>9}")
        for k in stages:
            print(f"  {k:<10} {median[k] * 1e3:6.1f} ms {best[k] * 1e3:6.1f} ms")
        print(
            f"{args.repeat} runs after a warm-up; goal: total < 1000 ms on one core. Stages are wall "
            "clock; 'cpu' is the process's CPU time, the figure to trust on a shared machine."
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
