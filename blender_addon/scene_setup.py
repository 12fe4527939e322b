"""Scene sense: millimetres, a camera and a light framing the heart, simple materials, the cage hidden.

The documents are in millimetres and one Blender unit holds one millimetre; with the scene's
unit scale set to 0.001 Blender *displays* that unit as 1 mm (a 25 mm ventricle reads 25 mm,
not 25 m). A heart scene gets a camera and a light that frame it, so Render works out of the
box (Workbench, which renders headless without a GPU, with Eevee/Cycles materials ready), and
during playback the control cage is hidden so only the beating surface shows
(``../shared/docs/ecosystem.md`` §(c) "Scene conventions").
"""

from __future__ import annotations

import bpy
from mathutils import Vector

CAMERA_NAME = "Heart Camera"
LIGHT_NAME = "Heart Light"
MATERIAL_NAME = "Heart Myocardium"
MYOCARDIUM_RGBA = (0.72, 0.18, 0.16, 1.0)


def set_millimetres(scene: bpy.types.Scene) -> None:
    """Display lengths in mm: 1 Blender unit = 1 mm (the documents' unit)."""
    units = scene.unit_settings
    units.system = "METRIC"
    units.scale_length = 0.001
    units.length_unit = "MILLIMETERS"


def myocardium_material() -> bpy.types.Material:
    """A node material for Eevee/Cycles with the same colour as the Workbench object colour."""
    mat = bpy.data.materials.get(MATERIAL_NAME)
    if mat is None:
        mat = bpy.data.materials.new(MATERIAL_NAME)
        if bpy.app.version < (5, 0, 0):  # 5.0 materials always have a node tree
            mat.use_nodes = True
        bsdf = mat.node_tree.nodes.get("Principled BSDF") if mat.node_tree else None
        if bsdf is not None:
            bsdf.inputs["Base Color"].default_value = MYOCARDIUM_RGBA
            bsdf.inputs["Roughness"].default_value = 0.45
        mat.diffuse_color = MYOCARDIUM_RGBA
    return mat


def _bounds(objs: list[bpy.types.Object]) -> tuple[Vector, float]:
    pts = [o.matrix_world @ Vector(c) for o in objs for c in o.bound_box]
    lo = Vector((min(p.x for p in pts), min(p.y for p in pts), min(p.z for p in pts)))
    hi = Vector((max(p.x for p in pts), max(p.y for p in pts), max(p.z for p in pts)))
    return (lo + hi) / 2, max((hi - lo).length, 1e-3)


def frame_heart(scene: bpy.types.Scene, objs: list[bpy.types.Object]) -> bpy.types.Object:
    """Create or move the heart camera and light to frame ``objs``; returns the camera.

    The camera looks at the bounding-box centre from the front-right, above, at a distance
    where a 50 mm lens sees the whole box (diagonal) with a margin; its clip range is set in
    mm. The light is a sun along the view, so nothing is in shadow on a first render.
    """
    centre, size = _bounds(objs)
    cam = bpy.data.objects.get(CAMERA_NAME)
    if cam is None:
        cam = bpy.data.objects.new(CAMERA_NAME, bpy.data.cameras.new(CAMERA_NAME))
        scene.collection.objects.link(cam)
    direction = Vector((1.0, -1.0, 0.6)).normalized()
    cam.data.lens = 50.0
    distance = 1.6 * size / (2 * 0.36)  # 36 mm sensor at 50 mm: half-angle tan = 0.36
    cam.location = centre + direction * distance
    cam.rotation_euler = (centre - cam.location).to_track_quat("-Z", "Y").to_euler()
    cam.data.clip_start, cam.data.clip_end = distance / 100.0, distance * 10.0
    scene.camera = cam
    light = bpy.data.objects.get(LIGHT_NAME)
    if light is None:
        light = bpy.data.objects.new(LIGHT_NAME, bpy.data.lights.new(LIGHT_NAME, "SUN"))
        scene.collection.objects.link(light)
    light.data.energy = 3.0
    light.rotation_euler = cam.rotation_euler.copy()
    light.location = cam.location
    render = scene.render
    render.engine = "BLENDER_WORKBENCH"
    render.resolution_x, render.resolution_y = 1280, 960
    shading = scene.display.shading
    shading.light, shading.color_type = "STUDIO", "OBJECT"
    scene.world = scene.world or bpy.data.worlds.new("World")
    return cam


def dress_preview(preview: bpy.types.Object) -> None:
    """The preview surface in myocardium colour (object colour for Workbench, a material else)."""
    preview.color = MYOCARDIUM_RGBA
    mat = myocardium_material()
    if not preview.data.materials:
        preview.data.materials.append(mat)


def dress_cage(cage: bpy.types.Object) -> None:
    """The control cage as a wireframe that never renders and never hides the surface."""
    cage.display_type = "WIRE"
    cage.show_in_front = True
    cage.hide_render = True


def hide_cage_for_playback(cage: bpy.types.Object | None) -> None:
    """Hide the cage in the viewport too while a result plays (Alt+H or the outliner shows it)."""
    if cage is not None:
        cage.hide_render = True
        cage.hide_set(True)
