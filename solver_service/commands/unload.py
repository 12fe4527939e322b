"""``hermite-heart unload MESH --edv lv=..,rv=.. --edp lv=..,rv=.. --method klotz|fixed-point --out OUT``.

Computes an unloaded (zero-pressure) reference of a loaded heart mesh
(``../shared/docs/physiology.md`` §4.2/§4.3, :mod:`solver_service.unloading.unload`) and writes it
as a heart-mesh document (deformed positions and Hermite derivatives, the same element map,
fibres recomputed by the template rule). ``--edv`` defaults to the mesh's own cavity volumes
(the mesh *is* the end-diastolic geometry); ``--edp`` is required. The fixed-point method uses
only ``--edp``. The passive model is the beat's (:func:`solver_service.unloading.unload.passive_request`:
the beat's laws, HO of Jafari 2019 with the atria twice as stiff; mixed incompressibility, nodal
fibres, the valve plane fixed).
"""

from __future__ import annotations

import argparse
import json

from shared.documents import document_files
from shared.documents.mesh_document import MeshDocument
from shared.physiology import fibres

from . import UserError


def _pairs(text: str | None, flag: str) -> dict[str, float]:
    if not text:
        return {}
    out = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        if not sep:
            raise UserError(f"{flag}: expected chamber=value pairs like lv=120,rv=130, got {item!r}")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise UserError(f"{flag}: {value!r} is not a number (chamber {name!r})") from None
    return out


def run(args: argparse.Namespace) -> int:
    from ..unloading.unload import cavity_volumes_ml, fixed_point_unload, klotz_unload

    mesh = MeshDocument.from_dict(document_files.load(args.mesh))
    edp = _pairs(args.edp, "--edp")
    if not edp:
        raise UserError("--edp is required, e.g. --edp lv=9,rv=5 (mmHg)")
    for c in edp:
        if c not in mesh.cavities:
            raise UserError(f"--edp: the mesh has no cavity {c!r}; it has {sorted(mesh.cavities)}")
    if fibres.FIELD not in mesh.node_fields:
        try:
            mesh = fibres.with_template_fibres(mesh)
        except Exception as exc:
            raise UserError(f"the mesh has no nodal fibre frames and no template rule: {exc}") from None
    vols = cavity_volumes_ml(mesh)
    if args.method == "klotz":
        edv = _pairs(args.edv, "--edv") or {c: vols[c] for c in edp}
        if set(edv) != set(edp):
            raise UserError(f"--edv and --edp must name the same chambers ({sorted(edv)} vs {sorted(edp)})")
        ref, note = klotz_unload(mesh, edv, edp, steps=args.steps)
    else:
        if args.edv:
            raise UserError("--edv is for --method klotz; the fixed point unloads the mesh itself at --edp")
        ref, note = fixed_point_unload(
            mesh, edp, tol=args.tol, max_iterations=args.max_iterations, steps=args.steps
        )
    document_files.save(ref.to_dict(), args.out)
    if args.json:
        print(json.dumps(note))
    else:
        after = cavity_volumes_ml(ref)
        print(
            f"{args.method}: unloaded volumes "
            + ", ".join(f"{c.upper()} {after[c]:.2f} mL (loaded {vols[c]:.2f})" for c in edp)
            + f"; wall volume change {100 * note['wall_volume_change']:+.3f} %;"
            + f" {note['wall_s']:.0f} s -> {args.out}"
        )
        if args.method == "fixed-point":
            print(
                f"fixed point: {note['iterations']} iterations, errors {[f'{e:.2e}' for e in note['errors']]}"
            )
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("unload", help="unloaded reference of a loaded heart mesh (Klotz or fixed point)")
    p.add_argument("mesh", help="heart-mesh document (.json/.npz): the loaded (end-diastolic) geometry")
    p.add_argument("--edv", help="klotz: EDV per chamber in mL, e.g. lv=120,rv=130 (default: the mesh's)")
    p.add_argument("--edp", help="EDP per chamber in mmHg, e.g. lv=9,rv=5")
    p.add_argument("--method", choices=["klotz", "fixed-point"], default="klotz")
    p.add_argument("--out", required=True, help="unloaded heart-mesh document (.json/.npz)")
    p.add_argument("--steps", type=int, default=8, help="volume (klotz) or pressure (fixed point) steps")
    p.add_argument("--tol", type=float, default=1e-4, help="fixed point: relative tolerance (1e-4)")
    p.add_argument("--max-iterations", type=int, default=10, help="fixed point: iterations (10)")
    p.add_argument("--json", action="store_true", help="print the unloading report as JSON")
    p.set_defaults(func=run)
