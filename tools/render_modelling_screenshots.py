"""Render the README's modelling walkthrough headless (bpy wheel, Workbench): issue 15's operators.

Usage: ``python tools/render_modelling_screenshots.py [--out docs/images]``. Every picture is made
by the add-on's own operators on a fresh scene, exactly as the walkthrough describes:

* ``modelling_target.png``: the LV template's control cage and a "segmented" target surface
  (an ellipsoid of other radii, Blender's UV sphere scaled, as an STL import would give);
* ``modelling_fitted.png``: after Fit To Surface, the derived Hermite endocardium over the target;
* ``modelling_wall.png``: a quad sphere extruded into a two-layer wall (Wall From Surface), with
  the Quality Overlay colours (scaled Jacobian, red bad, green good);
* ``modelling_extruded.png``: the LV base ring extruded upwards with Blender's own Extrude and
  recovered by Update Hexes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import bpy
from mathutils import Vector

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import headless  # noqa: E402


def _render(path: Path, target: Vector, distance: float, color_type: str = "OBJECT") -> None:
    scene = bpy.context.scene
    cam = bpy.data.objects.get("shot") or bpy.data.objects.new("shot", bpy.data.cameras.new("shot"))
    if cam.name not in scene.collection.objects:
        scene.collection.objects.link(cam)
    cam.location = target + Vector((1.0, -1.0, 0.45)).normalized() * distance
    cam.rotation_euler = (target - cam.location).to_track_quat("-Z", "Y").to_euler()
    cam.data.clip_end = distance * 10
    scene.camera = cam
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y = 800, 600
    shading = scene.display.shading
    shading.light, shading.color_type = "STUDIO", color_type
    scene.world = scene.world or bpy.data.worlds.new("World")
    scene.world.color = (1.0, 1.0, 1.0)
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    print(f"wrote {path}")


def _wire(obj, thickness=0.25, color=(0.15, 0.15, 0.18, 1.0)) -> None:
    obj.hide_render = False
    obj.display_type = "SOLID"
    obj.color = color
    mod = obj.modifiers.new("wire", "WIREFRAME")
    mod.thickness, mod.use_replace = thickness, True


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    headless.enable_addon()

    # 1-2: fit the LV template to a target surface
    bpy.ops.wm.read_homefile(use_empty=True)
    s = bpy.context.scene.hermite_heart
    s.circumferential, s.longitudinal, s.transmural, s.resolution = 12, 6, 1, 5
    headless._check(bpy.ops.heart.new_template(template="lv-ellipsoid"), "template")
    cage = bpy.context.active_object
    bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, radius=1.0)
    target = bpy.context.active_object
    target.scale = (8.5, 8.5, 19.0)
    target.color = (0.3, 0.6, 0.9, 1.0)
    target.display_type = "WIRE"
    _wire(cage)
    tw = target.modifiers.new("wire", "WIREFRAME")
    tw.thickness, tw.use_replace = 0.08, True
    _render(args.out / "modelling_target.png", Vector((0.0, 0.0, -5.0)), 80.0)
    cage.modifiers.clear()
    bpy.context.view_layer.objects.active = cage
    fit = bpy.ops.heart.fit_surface(target=target.name, face_set="endocardium", iterations=6)
    headless._check(fit, "fit")
    print(f"fit: {s.quality}")
    headless._check(bpy.ops.heart.derive(), "derive")
    preview = bpy.data.objects[f"{cage.name}.preview"]
    preview.color = (0.80, 0.32, 0.30, 1.0)
    cage.hide_render = True
    _render(args.out / "modelling_fitted.png", Vector((0.0, 0.0, -5.0)), 80.0)

    # 3: a wall from a quad sphere, with the quality overlay
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_cube_add(size=20.0)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.mesh.subdivide(number_cuts=2)
    bpy.ops.transform.tosphere(value=1.0)
    bpy.ops.object.mode_set(mode="OBJECT")
    sphere = bpy.context.active_object
    headless._check(bpy.ops.heart.extrude_wall(thickness=3.0, layers=2), "extrude wall")
    wall = bpy.context.active_object
    sphere.hide_render = True
    headless._check(bpy.ops.heart.quality_overlay(worst=0), "quality overlay")
    wall.display_type = "SOLID"
    wall.hide_render = False
    _render(args.out / "modelling_wall.png", Vector((0.0, 0.0, 0.0)), 70.0, color_type="VERTEX")

    # 4: Blender's own Extrude on the LV base, then Update Hexes
    bpy.ops.wm.read_homefile(use_empty=True)
    s = bpy.context.scene.hermite_heart
    s.circumferential, s.longitudinal, s.transmural, s.resolution = 12, 6, 1, 5
    headless._check(bpy.ops.heart.new_template(template="lv-ellipsoid"), "template")
    cage = bpy.context.active_object
    import bmesh

    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(cage.data)
    layer = bm.faces.layers.bool.get("face_set:base")
    for f in bm.faces:
        f.select = False
    for v in bm.verts:
        v.select = False
    for e in bm.edges:
        e.select = False
    for f in bm.faces:
        if f[layer]:
            f.select_set(True)
    bmesh.update_edit_mesh(cage.data)
    bpy.ops.mesh.extrude_region_move(TRANSFORM_OT_translate={"value": (0.0, 0.0, 4.0)})
    headless._check(bpy.ops.heart.update_hexes(), "update hexes")
    bpy.ops.object.mode_set(mode="OBJECT")
    headless._check(bpy.ops.heart.derive(), "derive")
    preview = bpy.data.objects[f"{cage.name}.preview"]
    preview.color = (0.80, 0.32, 0.30, 1.0)
    _wire(cage, 0.2)
    _render(args.out / "modelling_extruded.png", Vector((0.0, 0.0, -3.0)), 80.0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
