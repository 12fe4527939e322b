"""Derive time of the heart templates' control meshes (issue 11: four-chamber < 1 s).

Times :func:`shared.subdivision.derive_hermite` (the whole pipeline of hermite-subdivision.md §4.6,
without the quality report) on the ``biventricular`` and ``four-chamber`` control meshes, one warm-up
then ``--repeat`` runs; prints the median and best per template as one JSON object. Run from the
repository root (pin one core for a clean figure: ``taskset -c 0``)::

    .venv/bin/python benchmarks/template_derive_bench.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from shared.subdivision import derive_hermite, quality_report
from shared.templates import CONTROL_TEMPLATES


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    out = {}
    for name, build in CONTROL_TEMPLATES.items():
        control = build()
        times = []
        for i in range(args.repeat + 1):
            t0 = time.perf_counter()
            d = derive_hermite(control)
            if i:
                times.append(time.perf_counter() - t0)
        rep = quality_report(d)
        out[name] = {
            "elements": control.n_elements,
            "nodes": control.n_nodes,
            "extraordinary": rep.n_extraordinary,
            "min_scaled_jacobian": float(rep.min_scaled_jacobian.min()),
            "derive_s_median": round(statistics.median(times), 3),
            "derive_s_best": round(min(times), 3),
        }
    out["machine"] = "2-core shared machine, loaded by parallel work"
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
