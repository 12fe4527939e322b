"""``hermite-heart regional SOLUTION --request REQUEST --out DIR``: regional strain and work of a beat.

Writes into DIR: ``segments.csv`` (per AHA segment and region: ED wall volume, ES and peak
strains relative to ED, times to peak, thickening, work), ``regional.json`` (the same plus the
curves), bull's-eye PNGs (``bullseye_es_<quantity>.png``, ``bullseye_time_to_peak_<quantity>.png``,
``bullseye_work.png``) and ``strain_curves.png``. Definitions: :mod:`solver_service.regional`,
``docs/regional.md``. The solution document holds no mesh: ``--request`` is the request it was
computed from (its mesh and fibre rule), or ``--mesh`` a mesh document (fibres: its nodal frames).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from shared.documents import document_files
from shared.documents.mesh_document import MeshDocument
from shared.documents.solution_document import SolutionDocument

from . import UserError


def _inputs(args: argparse.Namespace):
    if (args.request is None) == (args.mesh is None):
        raise UserError("give the mesh the solution was computed on: --request REQUEST or --mesh MESH")
    if args.request is not None:
        from shared.documents.simulation_request import SimulationRequest

        request = SimulationRequest.from_dict(document_files.load(args.request))
        if request.mesh is None:
            raise UserError(f"{args.request}: the request names a stored mesh (mesh_id); give --mesh MESH")
        return request.mesh, request.fibres
    return MeshDocument.from_dict(document_files.load(args.mesh)), None


def run(args: argparse.Namespace) -> int:
    from ..regional import analyse
    from ..regional_figures import bullseyes, strain_curves, write_csv

    mesh, fibres = _inputs(args)
    solution = SolutionDocument.from_dict(document_files.load(args.solution))
    beat = args.beat - 1 if args.beat > 0 else args.beat
    a = analyse(mesh, solution, fibres, beat=beat, points=args.points)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files = [write_csv(a, out / "segments.csv")]
    (out / "regional.json").write_text(json.dumps(a.to_dict(), allow_nan=False))
    files.append(out / "regional.json")
    if not args.no_png:
        files += bullseyes(a, out)
        cav = (solution.beat or {}).get("chambers", {})
        key = "lv.p_kpa" if "lv" in cav else None
        pressure = None
        if key and key in solution.series:
            t = solution.series["t"]
            sel = (t >= a.time[0] - 1e-9) & (t <= a.time[-1] + 1e-9)
            pressure = (t[sel], solution.series[key][sel])
        files.append(strain_curves(a, out / "strain_curves.png", pressure))
    lv = a.regions.index("LV") if "LV" in a.regions else None
    print(f"beat {a.beat}: ED t = {a.t_ed:.3f} s, ES t = {a.t_es:.3f} s")
    if lv is not None:
        es = {q: 100 * c[a.i_es, lv] for q, c in a.curves.items()}
        print(
            "  LV mean at ES: "
            + ", ".join(f"{q} {v:.1f} %" for q, v in es.items())
            + (f", work {a.work_kpa[lv]:.2f} kPa" if a.work_kpa[lv] == a.work_kpa[lv] else "")
        )
    for note in a.notes:
        print(f"  note: {note}")
    print(f"wrote {len(files)} files to {out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "regional",
        help="regional strain, thickening and work of a beat (AHA segments)",
        description="Strains relative to end-diastole per AHA segment and region, "
        "bull's-eye PNGs and strain-time curves of a beat solution.",
    )
    p.add_argument("solution", help="beat solution document (.npz or .json)")
    p.add_argument("--request", help="the simulation request the solution was computed from")
    p.add_argument("--mesh", help="the mesh document instead of --request (fibres: its nodal frames)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--beat", type=int, default=-1, help="completed beat, 1-based (default: the last)")
    p.add_argument(
        "--points",
        type=int,
        help="analyse at the centres of N^3 sub-cells per element "
        "(default: the solver's Gauss points); resolves segment boundaries on coarse meshes",
    )
    p.add_argument("--no-png", action="store_true", help="only segments.csv and regional.json")
    p.set_defaults(func=run)
