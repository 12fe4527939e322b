"""``hermite-heart export PATH --out result.vtu``: a refined linear-hex mesh for ParaView."""

from __future__ import annotations

import argparse

from shared import document_files
from shared.mesh_document import MeshDocument

from . import UserError


def run(args: argparse.Namespace) -> int:
    from ..export import export_mesh

    doc = MeshDocument.from_dict(document_files.load(args.path))
    if not args.out.endswith((".vtu", ".xdmf")):
        raise UserError(f"--out must end in .vtu or .xdmf, got {args.out!r}")
    out = export_mesh(doc, args.out, resolution=args.resolution)
    print(f"wrote {out} ({doc.n_elements} elements x {args.resolution}^3 linear hexes)")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("export", help="export a heart-mesh document to VTU/XDMF (meshio) for ParaView")
    p.add_argument("path", help="heart-mesh document (.json or .npz)")
    p.add_argument("--out", required=True, help="output .vtu or .xdmf")
    p.add_argument("--resolution", type=int, default=3, help="linear sub-hexes per element edge (default 3)")
    p.set_defaults(func=run)
