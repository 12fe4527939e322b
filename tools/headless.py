"""Drive the Hermite Heart add-on without a user interface.

Usable both ways (``../shared/docs/ecosystem.md`` §(c) "Background / command line")::

    blender --background --factory-startup --python tools/headless.py --python-exit-code 1 -- COMMAND ...
    python tools/headless.py COMMAND ...            # with the bpy wheel installed

Commands (each opens/saves .blend files; lengths mm, pressures kPa):

``template NAME --out F.blend``                 new scene holding a template (control mesh where
                                                subdivision is available)
``export F.blend --out DOC.json [--derived]``   the (control) mesh document of the scene's mesh object,
                                                or the heart-mesh document derived from it
``derive F.blend [--out G.blend]``              derive the Hermite mesh and build the smooth preview
``simulate F.blend --url URL [--out G.blend]``  submit a passive inflation, wait, load the states as
                                                shape keys and the PV image, save
``load-result F.blend SOL.json [--out G.blend]``  shape keys from a solution document file
``run F.blend --url URL [--out G.blend]``       derive + simulate + save
``update-hexes | fit --target OBJ | regularise | quality F.blend``  the modelling operators (issue 15)
``extrude-wall F.blend --object OBJ --thickness T``  a control mesh from a quad surface object

The add-on is used as it ships: ``tools/build_extension.py`` stages it (with ``shared/`` inside)
in a temporary folder, which is put on ``sys.path`` and enabled through ``addon_utils``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import bpy

TOOLS = Path(__file__).resolve().parent
if str(TOOLS) not in sys.path:
    sys.path.insert(0, str(TOOLS))
import build_extension  # noqa: E402


def enable_addon():
    """Stage and enable the add-on once per process; returns its package module."""
    import addon_utils

    name = build_extension.PACKAGE
    # Inside a Blender that has the extension installed (bl_ext.<repo>.hermite_heart), use it:
    # a second, staged copy would register the same class names.
    for key in bpy.context.preferences.addons.keys():
        if key == name or key.endswith(f".{name}"):
            return sys.modules[key]
    stage = Path(tempfile.mkdtemp(prefix="hermite-heart-addon-"))
    build_extension.stage(stage)
    sys.path.insert(0, str(stage))
    module = addon_utils.enable(name, default_set=True, handle_error=None)
    if module is None:
        raise RuntimeError(f"could not enable the staged add-on in {stage}")
    return module


def _new_scene() -> None:
    bpy.ops.wm.read_homefile(use_empty=True)


def _open(path: Path) -> None:
    if not path.is_file():
        raise SystemExit(f"error: no such .blend file: {path}")
    bpy.ops.wm.open_mainfile(filepath=str(path))


def _save(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(path.resolve()))
    print(f"saved {path}")
    return path


def heart_object(name: str | None = None) -> bpy.types.Object:
    """The named object, or the scene's first control/heart mesh object."""
    if name:
        obj = bpy.data.objects.get(name)
        if obj is None:
            raise SystemExit(f"error: no object named {name!r}")
    else:
        found = [o for o in bpy.context.scene.objects if o.get("hermite_kind") in ("control", "mesh")]
        if not found:
            raise SystemExit("error: the scene has no Hermite Heart mesh object (run 'template' first)")
        obj = found[0]
    for other in bpy.context.view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    return obj


def _check(result: set[str], what: str) -> None:
    if result != {"FINISHED"}:
        raise SystemExit(f"error: {what} failed: {bpy.context.scene.hermite_heart.job_message or result}")


def cmd_template(args) -> int:
    enable_addon()
    _new_scene()
    s = bpy.context.scene.hermite_heart
    s.circumferential, s.longitudinal, s.transmural = args.circumferential, args.longitudinal, args.transmural
    _check(bpy.ops.heart.new_template(template=args.name), "template")
    _save(args.out)
    return 0


def cmd_export(args) -> int:
    enable_addon()
    _open(args.blend)
    obj = heart_object(args.object)
    if args.derived:  # the heart-mesh document of the last Derive (what the solver gets)
        from hermite_heart import derive_step, mesh_bridge
        from hermite_heart.shared import document_files

        doc = derive_step.derived_document(obj, mesh_bridge.document_from_object(obj))
        document_files.save(doc.to_dict(), args.out)
    else:
        _check(bpy.ops.heart.export_document(filepath=str(args.out.resolve())), "export")
    print(f"wrote {args.out}")
    return 0


def _derive(name: str | None) -> None:
    obj = heart_object(name)
    if obj.get("hermite_kind") == "control":
        _check(bpy.ops.heart.derive(), "derive")
        print(f"quality: {bpy.context.scene.hermite_heart.quality}")
    _check(bpy.ops.heart.preview(), "preview")


def cmd_derive(args) -> int:
    enable_addon()
    _open(args.blend)
    bpy.context.scene.hermite_heart.resolution = args.resolution
    heart_object(args.object)
    _derive(args.object)
    _save(args.out or args.blend)
    return 0


def _simulate(args) -> None:
    module = enable_addon()
    prefs = module.preferences.get(bpy.context)
    prefs.service_url, prefs.token, prefs.timeout_s = args.url, args.token or "", args.timeout
    s = bpy.context.scene.hermite_heart
    s.pressure_kpa, s.steps, s.frame_step = args.pressure, args.steps, args.frame_step
    s.fixed_face_set = args.fixed_face_set
    heart_object(args.object)
    _check(bpy.ops.heart.simulate(), "simulate")
    print(
        f"job {s.job_id}: {s.job_state}; states keyed from frame {bpy.context.scene.frame_start} "
        f"to {bpy.context.scene.frame_end}"
    )


def cmd_simulate(args) -> int:
    enable_addon()
    _open(args.blend)
    _simulate(args)
    _save(args.out or args.blend)
    return 0


def cmd_load_result(args) -> int:
    enable_addon()
    _open(args.blend)
    heart_object(args.object)
    _check(bpy.ops.heart.load_result(filepath=str(args.solution.resolve())), "load-result")
    _save(args.out or args.blend)
    return 0


def cmd_run(args) -> int:
    enable_addon()
    _open(args.blend)
    bpy.context.scene.hermite_heart.resolution = args.resolution
    heart_object(args.object)
    _derive(args.object)
    _simulate(args)
    _save(args.out or args.blend)
    return 0


def cmd_model(args) -> int:
    """The modelling operators on a saved scene (issue 15), each saved back."""
    enable_addon()
    _open(args.blend)
    if args.command == "extrude-wall":  # any mesh object with quads: a new control-mesh object
        src = bpy.data.objects.get(args.object or "")
        if src is None or src.type != "MESH":
            raise SystemExit(
                f"error: extrude-wall: give --object, a mesh object with quads (got {args.object!r})"
            )
        for other in bpy.context.view_layer.objects:
            other.select_set(False)
        src.select_set(True)
        bpy.context.view_layer.objects.active = src
        _check(bpy.ops.heart.extrude_wall(thickness=args.thickness, layers=args.layers), "extrude-wall")
    else:
        heart_object(args.object)
        if args.command == "update-hexes":
            _check(bpy.ops.heart.update_hexes(), "update-hexes")
        elif args.command == "fit":
            _check(
                bpy.ops.heart.fit_surface(
                    target=args.target,
                    face_set=args.face_set,
                    target_2=args.target_2 or "",
                    face_set_2=args.face_set_2,
                    iterations=args.iterations,
                ),
                "fit",
            )
            print(f"fit: {bpy.context.scene.hermite_heart.quality}")
        elif args.command == "regularise":
            _check(bpy.ops.heart.regularise(sweeps=args.sweeps), "regularise")
        elif args.command == "quality":
            _check(bpy.ops.heart.quality_overlay(worst=args.worst), "quality")
    _save(args.out or args.blend)
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="headless.py", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("template", help="new scene with a template mesh")
    t.add_argument("name", choices=["lv-ellipsoid", "sphere-shell", "beam"])
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--circumferential", type=int, default=8)
    t.add_argument("--longitudinal", type=int, default=4)
    t.add_argument("--transmural", type=int, default=1)
    t.set_defaults(func=cmd_template)
    e = sub.add_parser("export", help="write the scene's mesh document")
    e.add_argument("blend", type=Path)
    e.add_argument("--out", type=Path, required=True, help=".json or .npz")
    e.add_argument("--derived", action="store_true", help="write the derived heart-mesh document instead")
    e.set_defaults(func=cmd_export)
    for name, func, help_ in (
        ("derive", cmd_derive, "derive and preview"),
        ("simulate", cmd_simulate, "submit, wait, load shape keys"),
        ("run", cmd_run, "derive, simulate and save"),
    ):
        c = sub.add_parser(name, help=help_)
        c.add_argument("blend", type=Path)
        c.add_argument("--out", type=Path)
        c.add_argument("--resolution", type=int, default=4)
        if name != "derive":
            c.add_argument("--url", required=True, help="service base URL, e.g. http://127.0.0.1:8000")
            c.add_argument("--token", default="")
            c.add_argument("--timeout", type=float, default=60.0, help="per-request timeout (s)")
            c.add_argument("--pressure", type=float, default=2.0, help="end pressure (kPa)")
            c.add_argument("--steps", type=int, default=4)
            c.add_argument("--frame-step", type=int, default=5)
            c.add_argument("--fixed-face-set", default="base", help="face set held fixed (default base)")
        c.set_defaults(func=func)
    r = sub.add_parser("load-result", help="shape keys from a solution document file")
    r.add_argument("blend", type=Path)
    r.add_argument("solution", type=Path)
    r.add_argument("--out", type=Path)
    r.set_defaults(func=cmd_load_result)
    for name, help_ in (
        ("update-hexes", "recover the hexahedra after edits made with Blender's own tools"),
        ("extrude-wall", "a hex wall from the quads of --object (a new control mesh)"),
        ("fit", "fit the derived Hermite surface of a face set to a target object"),
        ("regularise", "Laplacian regularisation of the control mesh"),
        ("quality", "scaled-Jacobian colours per hex, the worst selected"),
    ):
        m = sub.add_parser(name, help=help_)
        m.add_argument("blend", type=Path)
        m.add_argument("--out", type=Path)
        m.set_defaults(func=cmd_model)
        if name == "extrude-wall":
            m.add_argument("--thickness", type=float, default=3.0)
            m.add_argument("--layers", type=int, default=1)
        if name == "fit":
            m.add_argument("--target", required=True, help="name of the target mesh object")
            m.add_argument("--face-set", default="endocardium")
            m.add_argument("--target-2", help="a second target object, fitted together (e.g. the epicardium)")
            m.add_argument("--face-set-2", default="epicardium")
            m.add_argument("--iterations", type=int, default=6)
        if name == "regularise":
            m.add_argument("--sweeps", type=int, default=10)
        if name == "quality":
            m.add_argument("--worst", type=int, default=5)
    for c in sub.choices.values():
        c.add_argument("--object", help="object to use (default: the scene's first Hermite Heart mesh)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one command; bad input and failed operators end in one line on stderr (exit 2)."""
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except RuntimeError as exc:
        # bpy.ops raises RuntimeError("Error: <the operator's report>") when an operator reports
        # an error: that report is already the one-line reason
        print(f"error: {args.command}: {str(exc).removeprefix('Error: ').strip()}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        print(f"error: {args.command}: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        from hermite_heart.shared.errors import DocumentError

        if isinstance(exc, DocumentError):
            print(f"error: {args.command}: {exc}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
