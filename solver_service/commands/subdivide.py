"""``hermite-heart subdivide CONTROL --levels K --out CONTROL2``: refine a control mesh K times.

The result is again a control mesh (linear hexes or quads) with creases, corners and sets
carried, for inspection and for the add-on's preview.
"""

from __future__ import annotations

import argparse

from shared.documents import document_files
from shared.subdivision import ControlMesh, subdivided_control_mesh

from . import UserError


def run(args: argparse.Namespace) -> int:
    if args.levels < 0:
        raise UserError(f"--levels must be >= 0, got {args.levels}")
    control = ControlMesh.from_dict(document_files.load(args.control))
    fine = subdivided_control_mesh(control, args.levels, scheme=args.scheme)
    path = document_files.save(fine.to_dict(), args.out)
    print(
        f"subdivided {control.n_elements} -> {fine.n_elements} elements, {fine.n_nodes} nodes "
        f"({fine.metadata.get('scheme')} scheme); wrote {path}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "subdivide",
        help="refine a control mesh by interpolatory subdivision",
        description="Apply K levels of Li–Kobbelt subdivision and write the refined control mesh.",
    )
    p.add_argument("control", help="control-mesh document (.json or .npz)")
    p.add_argument("--levels", type=int, required=True, help="number of levels K")
    p.add_argument("--out", required=True, help="output control-mesh document (.json or .npz)")
    p.add_argument(
        "--scheme",
        choices=("auto", "layered", "hybrid", "linear"),
        default="auto",
        help="volumetric scheme for hex meshes",
    )
    p.set_defaults(func=run)
