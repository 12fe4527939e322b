"""Render the HuBMAP heart target and the biventricular fit to it (bpy wheel, Workbench).

Usage::

    python tools/render_hubmap.py tests/data/anatomy/hubmap_male_heart.npz \\
        [--fit hubmap_bv.json --ventricles tests/data/anatomy/hubmap_male_ventricles.npz] [--out docs/images]

Writes ``hubmap_target_front.png`` (the five surfaces seen from -y, the epicardium as a grey
wireframe over the four endocardia: LV red, RV blue, LA orange, RA cyan),
``hubmap_target_cut.png`` (every triangle whose centre has y > 0 removed, seen from +y: the
cavity sides inside the epicardium) and, with ``--fit``, ``hubmap_bv_fit_cut.png`` (the fitted
biventricular mesh's elements with centre y <= 0 in red, seen from +y, over the ventricles
target's wireframe cut the same way). The drawing helpers are ``tools/render_anatomy.py``'s.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import bpy
from mathutils import Vector

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from render_anatomy import _camera, _clear, _object, _render, _setup, _surface  # noqa: E402

from shared.documents import document_files  # noqa: E402
from shared.modelling.surface_target import SurfaceTarget  # noqa: E402
from shared.subdivision.control_mesh import ControlMesh  # noqa: E402
from shared.subdivision.derive import derive  # noqa: E402

COLOURS = {
    "lv_endocardium": (0.80, 0.25, 0.22, 1.0),
    "rv_endocardium": (0.25, 0.40, 0.80, 1.0),
    "la_endocardium": (0.92, 0.60, 0.20, 1.0),
    "ra_endocardium": (0.25, 0.72, 0.75, 1.0),
}
RED, GREY = (0.80, 0.32, 0.30, 1.0), (0.2, 0.2, 0.22, 1.0)
CENTRE = Vector((15.0, 0.0, -12.0))  # mm, about the heart's middle in the target frame


def _wire(name, V, T, thickness: float = 0.2) -> None:
    obj = _object(name, V, T, GREY)
    mod = obj.modifiers.new("wire", "WIREFRAME")
    mod.thickness, mod.use_replace = thickness, True


def _cut(V, T, keep_y: float | None):
    return T if keep_y is None else T[V[T].mean(axis=1)[:, 1] <= keep_y]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "target", type=Path, help="the four-chamber HuBMAP target (anatomy target --source hubmap)"
    )
    p.add_argument("--fit", type=Path, help="a biventricular control mesh fitted to --ventricles")
    p.add_argument("--ventricles", type=Path, help="the biventricular HuBMAP target")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    target = SurfaceTarget.from_dict(document_files.load(args.target))
    scene = bpy.context.scene
    _setup(scene)
    for view, keep_y, direction in (
        ("front", None, Vector((0.0, -1.0, 0.35))),
        ("cut", 0.0, Vector((0.0, 1.0, 0.35))),
    ):
        _clear(scene)
        for name, colour in COLOURS.items():
            V, T = target.vertices[name], target.triangles[name]
            _object(name, V, _cut(V, T, keep_y), colour)
        V, T = target.vertices["epicardium"], target.triangles["epicardium"]
        _wire("epicardium", V, _cut(V, T, keep_y))
        _camera(scene, CENTRE, direction, 370.0)
        _render(scene, args.out / f"hubmap_target_{view}.png")
    if args.fit is not None:
        if args.ventricles is None:
            print("--fit needs --ventricles (the target it was fitted to)", file=sys.stderr)
            return 2
        mesh, report = derive(ControlMesh.from_dict(document_files.load(args.fit)))
        if not report.ok:
            print(f"{args.fit}: derived elements {report.inverted} are inverted", file=sys.stderr)
            return 2
        ventricles = SurfaceTarget.from_dict(document_files.load(args.ventricles))
        _clear(scene)
        keep = mesh.node_positions[mesh.elements].mean(axis=1)[:, 1] <= 0.0  # element centres
        v, t = _surface(mesh, keep)
        _object("fit cut", v, t, RED)
        for name in ventricles.names:
            V, T = ventricles.vertices[name], ventricles.triangles[name]
            _wire(f"target {name}", V, _cut(V, T, 0.0))
        _camera(scene, Vector((15.0, 0.0, -40.0)), Vector((0.0, 1.0, 0.35)), 300.0)
        _render(scene, args.out / "hubmap_bv_fit_cut.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
