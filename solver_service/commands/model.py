"""``hermite-heart model …``: control-mesh modelling headless (the add-on's Modelling operators).

``model wall SURFACE --thickness T [--layers N] --out CONTROL``
    a hex wall grown from a quad surface file (OBJ/PLY/VTK/… read by meshio; quads only)
``model wall INNER --outer OUTER [--layers N] --out CONTROL``
    the wall between two quad surfaces of the same topology
``model grow CONTROL --face-set NAME --thickness T [--layers N] --out CONTROL2``
    layers grown on a face set, merged (the set moves to the new surface)
``model fit CONTROL --face-set NAME --target SEG.stl [--iterations N] --out CONTROL2``
    the derived Hermite surface fitted to a segmented surface (RMS/max printed per iteration)
``model regularise CONTROL [--sweeps N] [--surface] [--normal] --out CONTROL2``
    Laplacian regularisation with HexBlender's motion options

Each prints one line per result (and the derive quality where it matters); bad input ends in one
line naming what is wrong (exit 2). The numerics are in :mod:`shared.modelling`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from shared.documents import document_files
from shared.modelling.extrusion import extrude_face_set, extrude_surface, wall_between
from shared.modelling.regularise_control import regularise_control
from shared.modelling.surface_fit import fit_to_surfaces
from shared.subdivision import ControlMesh
from shared.subdivision.derive import derive

from . import UserError


def _read_surface(path: str, quads_only: bool) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and cells of a surface file: quads (F, 4) as cycles, or triangles (T, 3)."""
    import meshio

    if not Path(path).is_file():
        raise UserError(f"{path}: no such file")
    try:
        m = meshio.read(path)
    except Exception as exc:  # meshio raises many types for unreadable files
        raise UserError(f"{path}: cannot read it as a surface mesh ({exc})") from None
    quads = [c.data for c in m.cells if c.type == "quad"]
    tris = [c.data for c in m.cells if c.type == "triangle"]
    V = np.asarray(m.points, dtype=np.float64)[:, :3]
    if quads_only:
        if not quads or tris:
            raise UserError(
                f"{path}: a wall needs a quad surface (found {sum(map(len, quads))} quads, "
                f"{sum(map(len, tris))} triangles)"
            )
        return V, np.vstack(quads).astype(np.int64)
    T = [t for t in tris] + [q[:, [0, 1, 2]] for q in quads] + [q[:, [0, 2, 3]] for q in quads]
    if not T:
        raise UserError(f"{path}: no triangles or quads")
    return V, np.vstack(T).astype(np.int64)


def _load(path: str) -> ControlMesh:
    return ControlMesh.from_dict(document_files.load(path))


def _save(control: ControlMesh, out: str) -> None:
    path = document_files.save(control.to_dict(), out)
    _, q = derive(control)
    print(
        f"wrote {path}: {control.n_elements} hexahedra, {control.n_nodes} nodes; derive: min scaled "
        f"Jacobian {float(np.min(q.min_scaled_jacobian)):.3g}, {len(q.inverted)} inverted"
    )


def run_wall(args: argparse.Namespace) -> int:
    V, Q = _read_surface(args.surface, quads_only=True)
    if args.outer:
        V2, Q2 = _read_surface(args.outer, quads_only=True)
        if not np.array_equal(Q, Q2):
            raise UserError(f"{args.outer}: its quads differ from {args.surface}'s (same topology needed)")
        control = wall_between(V, V2, Q, args.layers)
    else:
        if args.thickness is None:
            raise UserError("give --thickness (mm) or --outer SURFACE")
        control = extrude_surface(V, Q, args.thickness, args.layers)
    _save(control, args.out)
    return 0


def run_grow(args: argparse.Namespace) -> int:
    _save(extrude_face_set(_load(args.control), args.face_set, args.thickness, args.layers), args.out)
    return 0


def run_fit(args: argparse.Namespace) -> int:
    if len(args.face_set) != len(args.target):
        raise UserError(
            f"give one --target per --face-set (got {len(args.face_set)} face sets, "
            f"{len(args.target)} targets): they pair up in order"
        )
    targets = [
        (fs, *_read_surface(path, quads_only=False))
        for fs, path in zip(args.face_set, args.target, strict=True)
    ]
    result = fit_to_surfaces(
        _load(args.control),
        targets,
        iterations=args.iterations,
        smoothing=args.smoothing,
        progress=lambda it, rms, mx: print(f"iteration {it}: RMS {rms:.4g} mm, max {mx:.4g} mm"),
    )
    print(result.summary())
    _save(result.control, args.out)
    return 0


def run_regularise(args: argparse.Namespace) -> int:
    r = regularise_control(
        _load(args.control),
        sweeps=args.sweeps,
        relax=args.relax,
        interior=not args.surface,
        tangent=True,
        normal=args.normal,
        keep_extraordinary=not args.move_extraordinary,
        keep_ridges=not args.move_ridges,
    )
    print(r.summary())
    _save(r.control, args.out)
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "model",
        help="control-mesh modelling: walls, layers, fitting, regularising",
        description=__doc__.split("\n\n")[0],
    )
    ms = p.add_subparsers(dest="model_command", required=True, metavar="ACTION")
    w = ms.add_parser("wall", help="a hex wall from a quad surface (or between two)")
    w.add_argument("surface", help="quad surface file (meshio: .obj, .ply, .vtk, .vtu, ...)")
    w.add_argument("--outer", help="second quad surface of the same topology")
    w.add_argument("--thickness", type=float, help="wall thickness along the normals (mm)")
    w.add_argument("--layers", type=int, default=1)
    w.add_argument("--out", required=True)
    w.set_defaults(func=run_wall)
    g = ms.add_parser("grow", help="grow layers on a face set of a control mesh")
    g.add_argument("control")
    g.add_argument("--face-set", required=True)
    g.add_argument("--thickness", type=float, required=True)
    g.add_argument("--layers", type=int, default=1)
    g.add_argument("--out", required=True)
    g.set_defaults(func=run_grow)
    f = ms.add_parser("fit", help="fit the derived Hermite surface of a face set to a target surface")
    f.add_argument("control")
    f.add_argument(
        "--face-set",
        required=True,
        action="append",
        help="face set to fit; repeat with --target to fit several surfaces at once",
    )
    f.add_argument(
        "--target",
        required=True,
        action="append",
        help="segmented surface (.stl, .obj, .ply, ...) for the face set in the same position",
    )
    f.add_argument("--iterations", type=int, default=8)
    f.add_argument("--smoothing", type=float, default=0.1)
    f.add_argument("--out", required=True)
    f.set_defaults(func=run_fit)
    r = ms.add_parser("regularise", help="Laplacian regularisation of the control mesh")
    r.add_argument("control")
    r.add_argument("--sweeps", type=int, default=10)
    r.add_argument("--relax", type=float, default=0.5)
    r.add_argument("--surface", action="store_true", help="only the exterior surface (tangentially)")
    r.add_argument("--normal", action="store_true", help="also move exterior nodes along the normal")
    r.add_argument("--move-extraordinary", action="store_true")
    r.add_argument("--move-ridges", action="store_true")
    r.add_argument("--out", required=True)
    r.set_defaults(func=run_regularise)
