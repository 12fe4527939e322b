"""Scene sense (issue 13): millimetres, a camera and light framing the heart, renders out of the box."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")


@pytest.fixture
def derived(addon):
    s = bpy.context.scene.hermite_heart
    s.circumferential, s.longitudinal, s.transmural, s.resolution = 8, 4, 1, 3
    s.template_size = "land"  # the Land benchmark LV (the panel's default is the human LV)
    assert bpy.ops.heart.new_template(template="lv-ellipsoid") == {"FINISHED"}
    cage = bpy.context.active_object
    assert bpy.ops.heart.derive() == {"FINISHED"}
    return cage, bpy.data.objects[f"{cage.name}.preview"]


def test_lengths_display_in_millimetres(derived):
    units = bpy.context.scene.unit_settings
    assert units.scale_length == pytest.approx(0.001) and units.length_unit == "MILLIMETERS"
    # 1 Blender unit shows as 1 mm: the LV's ~25 mm height reads as 25 mm (Blender's formatter
    # may write "2.5 cm"), not 25 m as with the default unit scale
    cage, _ = derived
    z = [v.co.z for v in cage.data.vertices]
    text = bpy.utils.units.to_string("METRIC", "LENGTH", (max(z) - min(z)) * units.scale_length)
    metres = bpy.utils.units.to_value("METRIC", "LENGTH", text)
    assert 0.020 < metres < 0.030, text


def test_the_scene_renders_out_of_the_box_with_the_cage_hidden(derived, tmp_path):
    cage, _ = derived
    scene = bpy.context.scene
    assert scene.camera is not None and scene.camera.name == "Heart Camera"
    assert cage.hide_render and cage.display_type == "WIRE"
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 320, 240, 100
    scene.render.filepath = str(tmp_path / "frame.png")
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(str(tmp_path / "frame.png"))
    px = np.empty(320 * 240 * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    rgb = px.reshape(240, 320, 4)[..., :3]
    # the heart is in frame: myocardium-red pixels near the centre, background at the corners
    red = (rgb[..., 0] > rgb[..., 1] + 0.15) & (rgb[..., 0] > rgb[..., 2] + 0.15)
    assert red[80:160, 110:210].mean() > 0.3
    assert not red[:10, :10].any() and not red[-10:, -10:].any()
