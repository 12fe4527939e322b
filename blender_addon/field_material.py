"""The field material: EEVEE and Cycles show a beat's field colours like Workbench does.

A node material whose Base Color is the colour attribute that the beat playback writes, put on a
preview while a field is shown (the myocardium material back for "none"). Its own module, below
both :mod:`.beat_playback` (which switches it) and :mod:`.beat_render` (which renders with it), so
neither imports the other in a circle; the attribute's name is passed in.
"""

from __future__ import annotations

import bpy

from . import scene_setup

FIELD_MATERIAL = "Heart Field Colour"


def field_material(colour_attr: str) -> bpy.types.Material:
    """The node material "Heart Field Colour": Color Attribute (``colour_attr``) → Base Color."""
    mat = bpy.data.materials.get(FIELD_MATERIAL)
    if mat is None:
        mat = bpy.data.materials.new(FIELD_MATERIAL)
        if bpy.app.version < (5, 0, 0):  # 5.0 materials always have a node tree
            mat.use_nodes = True
        mat.diffuse_color = (1.0, 1.0, 1.0, 1.0)
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    bsdf = next((n for n in nodes if n.type == "BSDF_PRINCIPLED"), None)
    if bsdf is None:
        bsdf = nodes.new("ShaderNodeBsdfPrincipled")
        out = next((n for n in nodes if n.type == "OUTPUT_MATERIAL"), None)
        out = out or nodes.new("ShaderNodeOutputMaterial")
        links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    attr = next((n for n in nodes if n.type == "VERTEX_COLOR"), None) or nodes.new("ShaderNodeVertexColor")
    attr.layer_name = colour_attr
    links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = 0.6
    return mat


def show_field(preview: bpy.types.Object, on: bool, colour_attr: str) -> None:
    """Material slot 0 of ``preview``: the field material when ``on``, else the myocardium one."""
    mat = field_material(colour_attr) if on else scene_setup.myocardium_material()
    mats = preview.data.materials
    if len(mats) == 0:
        mats.append(mat)
    else:
        mats[0] = mat
