"""``hermite-heart info PATH [--json] [--against TARGET]``: counts, volumes and the worst Jacobian
of a mesh; with ``--against``, the distances from its surfaces to a target's of the same names
(:func:`shared.modelling.surface_target.surface_distances`, e.g. a target written by
``hermite-heart anatomy target``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from shared.documents import document_files
from shared.documents.mesh_document import MeshDocument
from shared.documents.mesh_summary import mesh_summary
from shared.formats.ex_reader import import_ex
from shared.numerics.geometry import jacobian_determinants
from shared.numerics.quadrature import gauss_tensor
from shared.subdivision.control_mesh import CONTROL_FORMAT, ControlMesh
from shared.subdivision.derive import derive
from shared.subdivision.quality import boundary_scaled_jacobians


def run(args: argparse.Namespace) -> int:
    ex_report = None
    control_info: dict[str, Any] | None = None
    if str(args.path).lower().endswith((".exf", ".ex")):  # zinc / scaffoldmaker EX (shared.formats.ex_reader)
        doc, ex_report = import_ex(Path(args.path).read_text(), source=f"EX file {Path(args.path).name}")
    else:
        data = document_files.load(args.path)
        if isinstance(data, dict) and data.get("format") == CONTROL_FORMAT:
            # a control mesh (what `template --control`, `model ...` and the add-on write): report the
            # Hermite mesh it derives to, the thing that gets simulated, and the derive quality
            control = ControlMesh.from_dict(data)
            doc, quality = derive(control)
            control_info = {
                "hexahedra": control.n_elements,
                "nodes": control.n_nodes,
                "min_scaled_jacobian": float(np.min(quality.min_scaled_jacobian)),
                "inverted": [int(e) for e in quality.inverted],
            }
        else:
            doc = MeshDocument.from_dict(data)
    s = mesh_summary(doc)
    if control_info is not None:
        s["control_mesh"] = control_info
    # elements with det(dx/dxi) <= 0 at a 4x4x4 Gauss point: reported, never refused
    det = jacobian_determinants(doc.element_values(), gauss_tensor(4))
    s["inverted_elements"] = np.flatnonzero(det.min(axis=1) <= 0).tolist()
    # the same on the elements' faces and edges (corners excluded: shared.subdivision.quality),
    # where a fit can fold a sliver that no Gauss point sees
    bsj = boundary_scaled_jacobians(doc.element_values())
    s["boundary_min_scaled_jacobian"] = float(bsj.min()) if bsj.size else None
    s["boundary_min_scaled_jacobian_element"] = int(bsj.argmin()) if bsj.size else None
    s["boundary_folded_elements"] = np.flatnonzero(bsj <= 0).tolist()
    if ex_report is not None:
        s["ex_import"] = ex_report.to_dict()
    against = None
    if args.against:
        from shared.modelling.surface_target import SurfaceTarget, surface_distances

        target = SurfaceTarget.from_dict(document_files.load(args.against))
        against = {
            "target": args.against,
            "metadata": {k: v for k, v in target.metadata.items() if isinstance(v, (str, int, float))},
            "surfaces": surface_distances(doc, target),
        }
        s["against"] = against
    if args.json:
        print(json.dumps(s))
        return 0
    if ex_report is not None:
        print(ex_report.format_text())
    print(f"{args.path}")
    if control_info is not None:
        print(
            f"  control mesh         {control_info['hexahedra']} hexahedra, {control_info['nodes']} nodes; "
            f"derived here (min scaled Jacobian {control_info['min_scaled_jacobian']:.3g}, "
            f"{len(control_info['inverted'])} inverted); the figures below are the derived mesh's"
        )
    print(f"  nodes                {s['nodes']}")
    print(f"  elements             {s['elements']}")
    print(f"  global parameters    {s['parameters']}")
    print(f"  extraordinary nodes  {s['extraordinary_nodes']}")
    print(f"  collapsed nodes      {s['collapsed_nodes']}")
    print(f"  wall volume          {s['wall_volume_mm3']:.3f} mm^3")
    for name, vol in s["cavity_volumes_mm3"].items():
        print(f"  cavity ({name})  {vol:.3f} mm^3")
    for name, vol in s["element_set_volumes_mm3"].items():
        print(f"  wall volume of element set {name}  {vol:.3f} mm^3")
    print(f"  min det(dx/dxi)      {s['min_jacobian']:.6g} (element {s['min_jacobian_element']})")
    if s["min_jacobian"] <= 0:
        inv = s["inverted_elements"]
        print(
            f"  WARNING: {len(inv)} inverted element(s): det(dx/dxi) <= 0 at a Gauss point "
            f"(element indices {inv[:20]}{' ...' if len(inv) > 20 else ''})"
        )
    if s["boundary_min_scaled_jacobian"] is not None:
        folded = s["boundary_folded_elements"]
        where = f"elements {folded[:20]}{' ...' if len(folded) > 20 else ''}" if folded else "none"
        print(
            f"  on faces and edges   min scaled Jacobian {s['boundary_min_scaled_jacobian']:.3g} "
            f"(element {s['boundary_min_scaled_jacobian_element']}; corners excluded); "
            f"folded there: {where}"
        )
    if against is not None:
        print(f"  against {args.against} ({against['metadata'].get('source', 'no source recorded')}):")
        for name, d in against["surfaces"].items():
            print(
                f"    {name:18s} surface to target RMS {d['rms']:.3f} mm, max {d['max']:.3f} mm; "
                f"target to surface RMS {d['rms_back']:.3f} mm, max {d['max_back']:.3f} mm"
            )
        for key in ("lv_cavity_ml", "rv_cavity_ml", "wall_ml"):
            if key in against["metadata"]:
                print(f"    target {key[:-3].replace('_', ' ')} {against['metadata'][key]:.1f} mL")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("info", help="print counts, wall/cavity volumes and the minimum Jacobian of a mesh")
    p.add_argument("path", help="heart-mesh or control-mesh document (.json or .npz) or EX file (.exf/.ex)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--against",
        metavar="TARGET",
        help="surface-target document (.npz/.json, e.g. from `anatomy target`): distances per surface",
    )
    p.set_defaults(func=run)
