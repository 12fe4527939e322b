"""``hermite-heart export PATH --out FILE``: a mesh, or every state of a solution, for ParaView.

``PATH`` is a heart-mesh document or a simulation request (its mesh). ``--cells linear`` (the
default) writes ``--resolution``³ linear hexes per element; ``--cells lagrange`` one order-3 VTK
Lagrange hexahedron per element, the exact Hermite geometry (:mod:`solver_service.export`).
``--solution SOLUTION`` writes every state of that solution as a series (``--out`` ``.pvd``, or
``.xdmf`` for linear cells), times in seconds for a beat (else the load fraction), with the
displacement, fibres, fibre strain and a beat's Gauss-point fields as point data and the element
sets and AHA segments as cell data.
"""

from __future__ import annotations

import argparse

from shared.documents import document_files
from shared.documents.mesh_document import MeshDocument

from . import UserError


def _mesh(path: str) -> MeshDocument:
    data = document_files.load(path)
    if isinstance(data, dict) and data.get("format") == "hermite-heart-simulation-request":
        from shared.documents.simulation_request import SimulationRequest

        request = SimulationRequest.from_dict(data)
        if request.mesh is None:
            raise UserError(f"{path}: the request names a stored mesh (mesh_id); give the mesh document")
        return request.mesh
    return MeshDocument.from_dict(data)


def run(args: argparse.Namespace) -> int:
    from ..export import export_mesh, export_series

    doc = _mesh(args.path)
    what = (
        f"{doc.n_elements} order-3 Lagrange hexes"
        if args.cells == "lagrange"
        else f"{doc.n_elements} elements x {args.resolution}^3 linear hexes"
    )
    if args.solution is None:
        if not args.out.endswith((".vtu", ".xdmf")):
            raise UserError(f"--out must end in .vtu or .xdmf, got {args.out!r}")
        if args.cells == "lagrange" and args.out.endswith(".xdmf"):
            raise UserError("XDMF has no Lagrange cells: --out must end in .vtu with --cells lagrange")
        out = export_mesh(doc, args.out, resolution=args.resolution, cells=args.cells)
        print(f"wrote {out} ({what})")
        return 0
    from shared.documents.solution_document import SolutionDocument

    sol = SolutionDocument.from_dict(document_files.load(args.solution))
    if sol.mesh_digest and sol.mesh_digest != doc.digest():
        raise UserError(f"{args.solution} was computed on another mesh than {args.path} (mesh_digest)")
    if not args.out.endswith((".pvd", ".xdmf")):
        raise UserError(f"--out must end in .pvd or .xdmf with --solution, got {args.out!r}")
    if args.cells == "lagrange" and args.out.endswith(".xdmf"):
        raise UserError("XDMF has no Lagrange cells: --out must end in .pvd with --cells lagrange")
    if sol.n_steps == 0:
        raise UserError(f"{args.solution} has no converged state to export")
    idx = list(range(0, sol.n_steps, max(1, args.every)))
    times = sol.time if sol.time is not None else sol.load_fraction
    files = export_series(
        doc,
        [sol.parameters[k] for k in idx],
        args.out,
        times=[float(times[k]) for k in idx],
        resolution=args.resolution,
        solution=sol,
        indices=idx,
        cells=args.cells,
    )
    unit = "s" if sol.time is not None else "load fraction"
    print(f"wrote {files[0]} ({len(idx)} states, times in {unit}; {what}) and {len(files) - 1} more files")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("export", help="export a mesh or a solution's states to VTU/PVD/XDMF for ParaView")
    p.add_argument("path", help="heart-mesh document or simulation request (.json or .npz)")
    p.add_argument("--out", required=True, help="output .vtu or .xdmf; with --solution .pvd or .xdmf")
    p.add_argument("--resolution", type=int, default=3, help="linear sub-hexes per element edge (default 3)")
    p.add_argument(
        "--cells",
        choices=("linear", "lagrange"),
        default="linear",
        help="linear hexes (default) or one order-3 Lagrange hex per element (exact geometry)",
    )
    p.add_argument("--solution", help="solution document computed on this mesh: write its states as a series")
    p.add_argument("--every", type=int, default=1, help="with --solution: every k-th state (default 1)")
    p.set_defaults(func=run)
