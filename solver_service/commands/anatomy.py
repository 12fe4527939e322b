"""``hermite-heart anatomy …``: the human targets and the fit behind the anatomical templates.

``anatomy target --out TARGET.npz [--heart biventricular|four-chamber] [--lv-edv ML] [--stl-dir DIR]``
    scaffoldmaker's human biventricular (or four-chamber) scaffold as target surfaces (mm), LV
    cavity scaled to a normal adult EDV; ``--stl-dir`` also writes each surface as an STL file
    (for ``model fit``)
``anatomy target --source hubmap --glb VH_M_Heart.glb --out TARGET.npz [--heart ...]``
    the HuBMAP segmented human heart (CC BY 4.0) as target surfaces, real size
    (:mod:`solver_service.anatomy.hubmap_target`)
``anatomy fit [--target TARGET.npz] [--heart biventricular|four-chamber] --out CONTROL.json``
    the biventricular control mesh fitted to it (what ``shared/templates/data/`` stores; a HuBMAP
    target gets the start of :mod:`solver_service.anatomy.hubmap_fit`); with
    ``--heart four-chamber`` the four-chamber valve-ring layout's fit
    (:mod:`solver_service.anatomy.four_chamber_fit`, stored as ``four_chamber_human.json``), which
    does not reach the issue's distance bounds yet (docs/anatomy.md)

Needs ``scaffoldmaker`` (installed with the service); the numerics are in
:mod:`solver_service.anatomy` and :mod:`shared.modelling`.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from shared.documents import document_files
from shared.modelling.surface_target import SurfaceTarget
from shared.subdivision.derive import derive

from . import UserError


def _target(path: str | None, lv_edv: float = 146.0, heart: str = "biventricular") -> SurfaceTarget:
    if path is None:
        from ..anatomy.scaffold_target import biventricular_target, four_chamber_target

        build = four_chamber_target if heart == "four-chamber" else biventricular_target
        return build(lv_edv_ml=lv_edv)
    if not Path(path).is_file():
        raise UserError(f"{path}: no such file")
    return SurfaceTarget.from_dict(document_files.load(path))


def _hubmap(glb: str | None, heart: str) -> SurfaceTarget:
    from ..anatomy.glb_reader import GlbError
    from ..anatomy.hubmap_target import HubmapError, hubmap_target

    if glb is None:
        raise UserError("--glb: --source hubmap needs the GLB file (VH_M_Heart.glb, docs/anatomy.md)")
    if not Path(glb).is_file():
        raise UserError(f"--glb: {glb}: no such file")
    try:
        return hubmap_target(glb, heart=heart)
    except (GlbError, HubmapError) as exc:
        raise UserError(f"--glb: {exc}") from None


def run_target(args: argparse.Namespace) -> int:
    if not 20.0 <= args.lv_edv <= 400.0:
        raise UserError(f"--lv-edv: {args.lv_edv} mL is not an adult LV (20..400)")
    if args.source == "hubmap":
        target = _hubmap(args.glb, args.heart)
    else:
        target = _target(None, args.lv_edv, args.heart)
    path = document_files.save(target.to_dict(), args.out)
    m = target.metadata
    cavities = ", ".join(
        f"{c.upper()} cavity {m[f'{c}_cavity_ml']:.1f} mL"
        for c in ("lv", "rv", "la", "ra")
        if f"{c}_cavity_ml" in m
    )
    print(
        f"wrote {path}: {', '.join(f'{n} {target.triangles[n].shape[0]} triangles' for n in target.names)}; "
        f"scale {m['scale_mm']:.4g} mm per scaffold unit; {cavities}, wall {m['wall_ml']:.1f} mL"
    )
    if args.stl_dir:
        import meshio

        out = Path(args.stl_dir)
        out.mkdir(parents=True, exist_ok=True)
        for n in target.names:
            meshio.write(
                out / f"{n}.stl", meshio.Mesh(target.vertices[n], [("triangle", target.triangles[n])])
            )
        print(f"wrote {len(target.names)} STL surfaces to {out}")
    return 0


def run_fit(args: argparse.Namespace) -> int:
    from ..anatomy.biventricular_fit import fit_biventricular
    from ..anatomy.four_chamber_fit import fit_four_chamber

    if args.iterations is not None and not 1 <= args.iterations <= 100:
        raise UserError(f"--iterations: must be in 1..100, got {args.iterations}")
    target = _target(args.target, heart=args.heart)
    needed = {"four-chamber": ("la_endocardium", "ra_endocardium")}.get(args.heart, ())
    missing = [
        n for n in ("lv_endocardium", "rv_endocardium", "epicardium", *needed) if n not in target.names
    ]
    if missing:
        raise UserError(
            f"--target: the {args.heart} fit needs the surfaces {missing}; the target has {target.names}"
        )
    fit: Callable[..., Any] = fit_four_chamber if args.heart == "four-chamber" else fit_biventricular
    if args.heart == "biventricular" and str(target.metadata.get("source", "")).startswith("HuBMAP"):
        from ..anatomy.hubmap_fit import fit_hubmap_biventricular

        fit = fit_hubmap_biventricular  # its own start
    if args.heart == "four-chamber" and str(target.metadata.get("source", "")).startswith("HuBMAP"):
        from ..anatomy.hubmap_fit import fit_hubmap_four_chamber

        fit = fit_hubmap_four_chamber  # the mitral ring from the leaflets
    result = fit(
        target,
        **({} if args.iterations is None else {"iterations": args.iterations}),  # else the fit's own
        progress=lambda it, rms, mx: print(f"iteration {it}: RMS {rms:.4g} mm, max {mx:.4g} mm", flush=True),
    )
    print(result.summary())
    for name, d in result.control.metadata["anatomy"]["distances_mm"].items():
        print(
            f"  {name:15s} to target RMS {d['rms']:.3g} max {d['max']:.3g} mm; "
            f"target to it RMS {d['rms_back']:.3g} max {d['max_back']:.3g} mm"
        )
    path = document_files.save(result.control.to_dict(), args.out)
    _, q = derive(result.control)
    print(f"wrote {path}: min scaled Jacobian {float(np.min(q.min_scaled_jacobian)):.3g}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "anatomy",
        help="human target surfaces (scaffoldmaker) and the fit behind the anatomical templates",
        description=__doc__.split("\n\n")[0],
    )
    a = p.add_subparsers(dest="anatomy_command", required=True, metavar="ACTION")
    t = a.add_parser("target", help="write the human biventricular target surfaces (mm)")
    t.add_argument("--out", required=True, help="target document, .npz or .json")
    t.add_argument("--lv-edv", type=float, default=146.0, help="LV cavity volume to scale to (mL)")
    t.add_argument(
        "--heart",
        choices=("biventricular", "four-chamber"),
        default="biventricular",
        help="scaffold: '3D Heart Ventricles 1' or '3D Heart 1' (both 'Human 1')",
    )
    t.add_argument(
        "--source",
        choices=("scaffold", "hubmap"),
        default="scaffold",
        help="scaffoldmaker (generated now) or the HuBMAP segmented heart read from --glb",
    )
    t.add_argument("--glb", help="with --source hubmap: the HuBMAP heart GLB (VH_M_Heart.glb)")
    t.add_argument("--stl-dir", help="also write each surface as DIR/NAME.stl")
    t.set_defaults(func=run_target)
    f = a.add_parser("fit", help="fit the biventricular (or four-chamber) control mesh to a target")
    f.add_argument("--target", help="target document (default: generate the human one now)")
    f.add_argument(
        "--heart",
        choices=("biventricular", "four-chamber"),
        default="biventricular",
        help="which control mesh (and, without --target, which scaffold) to fit",
    )
    f.add_argument(
        "--iterations",
        type=int,
        default=None,
        help="updates per stage (default: the fit's own, 40 biventricular, 10 four-chamber)",
    )
    f.add_argument("--out", required=True, help="control-mesh document, .json or .npz")
    f.set_defaults(func=run_fit)
