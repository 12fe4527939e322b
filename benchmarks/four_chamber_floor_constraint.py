"""The human four-chamber fit with and without the quality floor as a constraint, one run a call.

``fit_four_chamber(target, **options)`` (solver_service/anatomy/four_chamber_fit.py) from its
layout start; prints the fitter's RMS per update and writes a JSON of the figures of
docs/anatomy.md "The quality floor as a constraint": updates, the RMS over all samples and
per surface (surface -> target and back, as ``info --against`` measures them), the minimum scaled
Jacobian, the nodes that never moved, the cavities and CPU seconds, with the constraint's own CPU
(its calls are wrapped here to time them; the fit itself is unchanged).

Run (one at a time: 4-13 min wall each on 2 shared cores)::

    PYTHONPATH=. python benchmarks/four_chamber_floor_constraint.py stored "{}" --target human_4ch.npz
    PYTHONPATH=. python benchmarks/four_chamber_floor_constraint.py qc \\
        "{'quality_constraint': True, 'iterations': 10}" --target human_4ch.npz
    # the k 5 dome: add 'layout': 'FINE_DOME_LAYOUT' to the options

``--target``: a saved surface target (.npz); without it scaffoldmaker regenerates it.
"""

from __future__ import annotations

import argparse
import ast
import json
import time
from pathlib import Path

import numpy as np

from shared.documents import document_files
from shared.documents.mesh_summary import mesh_summary
from shared.modelling import quality_constraint as qcm
from shared.modelling import surface_fit
from shared.modelling.surface_target import SurfaceTarget, surface_distances
from solver_service.anatomy import four_chamber_fit as f


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("label")
    ap.add_argument("options", help="keywords of fit_four_chamber as a Python dict literal")
    ap.add_argument("--target", type=Path)
    ap.add_argument("--out", type=Path, default=Path("."))
    args = ap.parse_args()
    opts = ast.literal_eval(args.options)
    if isinstance(opts.get("layout"), str):
        opts["layout"] = getattr(f, opts["layout"])
    if args.target is not None:
        target = SurfaceTarget.from_dict(document_files.load(args.target))
    else:
        from solver_service.anatomy.scaffold_target import four_chamber_target

        target = four_chamber_target()
    cpu = {"constraint": 0.0, "gradient": 0.0, "constrained": 0, "gradients": 0}
    update, gradient = surface_fit.constrained_update, qcm.quality_gradient

    def timed_update(current, delta, *a, **k):
        c0 = time.process_time()
        out = update(current, delta, *a, **k)
        cpu["constraint"] += time.process_time() - c0
        cpu["constrained"] += int(out is not delta)
        return out

    def timed_gradient(control, elements, *a, **k):
        c0 = time.process_time()
        out = gradient(control, elements, *a, **k)
        cpu["gradient"] += time.process_time() - c0
        cpu["gradients"] += len(elements)
        return out

    surface_fit.constrained_update = timed_update
    qcm.quality_gradient = timed_gradient
    w0, c0 = time.time(), time.process_time()

    def progress(it, rms, mx):
        print(f"update {it}: {rms:.4f} / {mx:.3f} mm, {time.time() - w0:.0f} s wall", flush=True)

    layout, twist = opts.get("layout", f.STORED_LAYOUT), opts.get("twist", f.STORED_TWIST)
    start = f.layout_start(target, twist=twist[0], twist_height=twist[1], **layout)
    r = f.fit_four_chamber(target, progress=progress, **opts)
    seconds = time.process_time() - c0
    d = surface_distances(r.mesh, target, names=list(f.SURFACES))
    n = np.array([d[k]["points"] for k in f.SURFACES])
    overall = float(np.sqrt(np.sum(n * np.array([d[k]["rms"] ** 2 for k in f.SURFACES])) / n.sum()))
    cavities = mesh_summary(r.mesh)["cavities_mm3"]
    out = {
        "label": args.label,
        "options": args.options,
        "updates": len(r.rms) - 1,
        "all_samples_rms_mm": overall,
        "min_scaled_jacobian": float(np.min(r.quality.min_scaled_jacobian)),
        "never_moved": int((np.abs(r.control.nodes - start.nodes).max(axis=1) < 1e-4).sum()),
        "nodes": int(start.n_nodes),
        "per_surface_mm": {
            k: {m: round(v[m], 3) for m in ("rms", "max", "rms_back", "max_back")} for k, v in d.items()
        },
        "cavities_ml": {k: round(v / 1e3, 1) for k, v in cavities.items()},
        "cpu_s": round(seconds, 1),
        "wall_s": round(time.time() - w0, 1),
        "constraint": cpu,
    }
    print(json.dumps(out, indent=1))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{args.label}.json").write_text(json.dumps(out, indent=1))
    document_files.save(r.control.to_dict(), args.out / f"{args.label}_control.json")


if __name__ == "__main__":
    main()
