"""Render the idealised and the human biventricular heart side by side (bpy wheel, Workbench).

Usage: ``python tools/render_anatomy.py [--out docs/images]``. Writes

* ``anatomy_front.png``: seen from the front (+y, anterior of the idealised template), the
  idealised biventricular template (left) beside the human one (right), bases aligned at z = 0;
* ``anatomy_back.png``: the same from behind (-y);
* ``anatomy_cut.png``: the front half removed (elements whose centre has y > 0), showing the LV
  and the RV cavity wrapping the septum;
* ``anatomy_target.png``: the human template (red) with the scaffoldmaker target's epicardium as
  a grey wireframe (needs scaffoldmaker; skipped without it).

The Hermite surfaces are tessellated (:func:`shared.numerics.tessellation.tessellate`, 6 x 6 per face); the
scaffold frame is mirror-symmetric about y = 0, so its front and back views mirror each other.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shared.numerics.geometry import at_points  # noqa: E402
from shared.numerics.tessellation import tessellate  # noqa: E402
from shared.numerics.topology import exterior_faces  # noqa: E402
from shared.templates import biventricular  # noqa: E402
from shared.templates.anatomical import anatomical  # noqa: E402

GAP = 150.0  # mm between the two hearts


def _object(name: str, verts: np.ndarray, tris: np.ndarray, color) -> bpy.types.Object:
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts.tolist(), [], tris.tolist())
    me.update()
    for p in me.polygons:
        p.use_smooth = True
    obj = bpy.data.objects.new(name, me)
    obj.color = color
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _surface(mesh, keep: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Exterior surface of the (kept) elements: vertices (mm) and triangles."""
    X = mesh.element_values()
    els = np.arange(mesh.n_elements) if keep is None else np.flatnonzero(keep)
    faces = exterior_faces(mesh.elements[els])
    faces = np.stack([els[faces[:, 0]], faces[:, 1]], axis=1)
    t = tessellate(X, mesh.elements, faces, 6)
    v, _ = at_points(X, t.element, t.xi)
    return v, t.triangles()


def _label(text: str, at: np.ndarray, camera: bpy.types.Object, size: float = 9.0) -> None:
    """A text object at ``at`` (mm), ``size`` mm high, turned to face the camera."""
    curve = bpy.data.curves.new(text, "FONT")
    curve.body, curve.size, curve.align_x = text, size, "CENTER"
    obj = bpy.data.objects.new(text, curve)
    obj.location = Vector(at.tolist())
    obj.rotation_euler = camera.rotation_euler
    obj.color = (0.1, 0.1, 0.12, 1.0)
    bpy.context.scene.collection.objects.link(obj)


def _labels(scene, shifts, toward: Vector) -> None:
    """Labels below each heart's apex, brought towards the camera so no wall hides them."""
    front = np.array([toward.x, toward.y, 0.0]) / np.hypot(toward.x, toward.y)
    for name, shift in zip(("idealised", "human (fitted to scaffoldmaker)"), shifts, strict=True):
        _label(name, shift + np.array([0.0, 0.0, -100.0]) + 30.0 * front, scene.camera)


def _camera(scene, target: Vector, direction: Vector, distance: float) -> None:
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    cam.location = target + direction.normalized() * distance
    cam.rotation_euler = (target - cam.location).to_track_quat("-Z", "Y").to_euler()
    cam.data.lens = 50
    scene.camera = cam


def _setup(scene) -> None:
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y = 1000, 600
    scene.render.image_settings.compression = 90  # smaller PNGs for the docs
    shading = scene.display.shading
    shading.light, shading.color_type = "STUDIO", "OBJECT"
    shading.show_cavity = True
    scene.world = scene.world or bpy.data.worlds.new("World")
    scene.world.color = (1.0, 1.0, 1.0)


def _clear(scene) -> None:
    for obj in list(scene.objects):
        bpy.data.objects.remove(obj, do_unlink=True)


def _render(scene, path: Path) -> None:
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    print(f"wrote {path}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    ideal = biventricular()
    human = anatomical("biventricular", "human")
    shift_ideal = np.array([-GAP / 2, 0.0, -float(ideal.metadata["template"]["base_z"])])
    shift_human = np.array([GAP / 2, 0.0, 0.0])
    scene = bpy.context.scene
    _setup(scene)
    target = Vector((0.0, 0.0, -45.0))
    red, pink = (0.80, 0.32, 0.30, 1.0), (0.86, 0.55, 0.52, 1.0)
    for view, direction in (("front", Vector((0.0, 1.0, 0.3))), ("back", Vector((0.0, -1.0, 0.3)))):
        _clear(scene)
        for mesh, shift, color in ((ideal, shift_ideal, pink), (human, shift_human, red)):
            v, t = _surface(mesh)
            _object(f"{view}", v + shift, t, color)
        _camera(scene, target, direction, 500.0)
        _labels(scene, (shift_ideal, shift_human), direction)
        _render(scene, args.out / f"anatomy_{view}.png")
    _clear(scene)
    for mesh, shift, color in ((ideal, shift_ideal, pink), (human, shift_human, red)):
        keep = mesh.node_positions[mesh.elements].mean(axis=1)[:, 1] <= 0.0  # element centres
        v, t = _surface(mesh, keep)
        _object("cut", v + shift, t, color)
    _camera(scene, target, Vector((0.0, 1.0, 0.55)), 500.0)
    _labels(scene, (shift_ideal, shift_human), Vector((0.0, 1.0, 0.55)))
    _render(scene, args.out / "anatomy_cut.png")
    try:
        from solver_service.anatomy.scaffold_target import biventricular_target
    except ImportError:
        return 0
    _clear(scene)
    tg = biventricular_target(resolution=3)
    v, t = _surface(human)
    _object("human", v, t, red)
    wire = _object("target", tg.vertices["epicardium"], tg.triangles["epicardium"], (0.2, 0.2, 0.22, 1.0))
    mod = wire.modifiers.new("wire", "WIREFRAME")
    mod.thickness, mod.use_replace = 0.25, True
    _camera(scene, Vector((10.0, 0.0, -45.0)), Vector((0.6, 1.0, 0.3)), 260.0)
    _render(scene, args.out / "anatomy_target.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
