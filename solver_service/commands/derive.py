"""``hermite-heart derive CONTROL --out MESH [--levels 2] [--json]``: control mesh → Hermite mesh.

Writes the tricubic-Hermite heart-mesh document and prints the quality report (scaled
Jacobians, inverted and skewed elements, G1 mismatch on ordinary and extraordinary edges,
time per stage). Exit code 1 when an element is inverted (the mesh is still written, so it can
be inspected), 2 for bad input.
"""

from __future__ import annotations

import argparse
import json

from shared.documents import document_files
from shared.subdivision import ControlMesh, derive

from . import UserError


def run(args: argparse.Namespace) -> int:
    control = ControlMesh.from_dict(document_files.load(args.control))
    if control.dim != 3:
        raise UserError("derive needs a hex control mesh (this one has quads only)")
    mesh, report = derive(
        control, levels=args.levels, cross_derivatives=args.cross_derivatives, scheme=args.scheme
    )
    path = document_files.save(mesh.to_dict(), args.out)
    if args.json:
        out = report.to_dict()
        out["out"] = str(path)
        print(json.dumps(out, allow_nan=False))
    else:
        print(report.format_text())
        print(f"wrote {path}")
    return 0 if report.ok else 1


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "derive",
        help="derive the cubic-Hermite mesh of a hex control mesh",
        description="Subdivide a control mesh (Li–Kobbelt), fit Hermite derivatives and "
        "write the heart-mesh document; prints the quality report.",
    )
    p.add_argument("control", help="control-mesh document (.json or .npz)")
    p.add_argument("--out", required=True, help="output heart-mesh document (.json or .npz)")
    p.add_argument(
        "--levels", type=int, default=2, help="subdivision levels before the fit (>= 2, default 2)"
    )
    p.add_argument(
        "--cross-derivatives",
        choices=("derived", "zero"),
        default="derived",
        help="cross derivatives at extraordinary nodes (default: derived)",
    )
    p.add_argument(
        "--scheme",
        choices=("auto", "layered", "hybrid", "linear"),
        default="auto",
        help="volumetric scheme (default auto: layered V2 where the whole mesh has columns, "
        "else hybrid, V2 on layered blocks and V1 in the junctions, else linear V1)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)
