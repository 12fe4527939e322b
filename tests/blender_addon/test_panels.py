"""Panels draw only existing properties and operators.

Headless Blender has no UI to draw into, so each panel's ``draw`` runs against a recording
layout that checks every ``prop(data, name)`` exists on ``data`` and every operator id is a
registered operator: what a typo would break at draw time in the real UI.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")


class RecordingLayout:
    def __init__(self, log):
        self.log = log

    def column(self, **_):
        return self

    def row(self, **_):
        return self

    def box(self, **_):
        return self

    def separator(self, **_):
        self.log.append(("separator", ""))

    def progress(self, factor=0.0, type="BAR", text=""):
        assert 0.0 <= factor <= 1.0
        self.log.append(("progress", text))

    def label(self, text="", **_):
        self.log.append(("label", text))

    def prop(self, data, name, **_):
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name!r}"
        self.log.append(("prop", name))

    def operator(self, idname, text="", **_):
        module, name = idname.split(".")
        assert (
            hasattr(getattr(bpy.ops, module), name) and getattr(getattr(bpy.ops, module), name).get_rna_type()
        )
        self.log.append(("operator", idname))
        return types.SimpleNamespace()

    def template_icon(self, icon_value, scale=1.0):
        assert isinstance(icon_value, int)
        self.log.append(("icon", icon_value))


def test_every_panel_draws(addon):
    from hermite_heart import display, panels, playback
    from hermite_heart.shared.templates import lv_ellipsoid

    s = bpy.context.scene.hermite_heart
    s.quality, s.job_state, s.job_message = "a; b", "running", "hello"
    obj = display.preview_object(lv_ellipsoid(4, 2, 1), "lv.preview", 2)
    playback.pv_image(f"PV {obj.name}", np.ones((8, 8, 4), dtype=np.float32)).preview_ensure()
    bpy.context.view_layer.objects.active = obj
    obj.vertex_groups.new(name="apex")
    obj.data.attributes.new("face_set:endocardium", "BOOLEAN", "FACE")
    obj.data["hermite_element_sets"] = {"infarct": [0, 1]}
    s.job_progress = 0.4
    from hermite_heart import modelling_operators

    logs = {}
    for cls in (*panels.CLASSES, modelling_operators.HEART_PT_modelling):
        logs[cls.__name__] = log = []
        cls.draw(types.SimpleNamespace(layout=RecordingLayout(log)), bpy.context)
    assert ("operator", "heart.mark_set") in logs["HEART_PT_sets"]
    # the sets already marked are listed
    assert ("label", "Node sets: apex") in logs["HEART_PT_sets"]
    assert ("label", "Face sets: endocardium") in logs["HEART_PT_sets"]
    assert ("label", "Regions: infarct") in logs["HEART_PT_sets"]
    # the Derive panel has its Derive button; progress is a read-only bar, not a slider
    assert ("operator", "heart.derive") in logs["HEART_PT_derive"]
    assert any(k == "progress" and "40 %" in t for k, t in logs["HEART_PT_simulate"])
    assert not any(k == "prop" and n == "job_progress" for k, n in logs["HEART_PT_simulate"])
    assert ("operator", "heart.update_hexes") in logs["HEART_PT_modelling"]
    assert ("label", "a") in logs["HEART_PT_derive"] and ("label", "b") in logs["HEART_PT_derive"]
    sim = logs["HEART_PT_simulate"]
    assert ("operator", "heart.simulate") in sim and ("operator", "heart.cancel_simulation") in sim
    assert any(kind == "icon" for kind, _ in sim), "the PV image is shown once it exists"
    s.quality = s.job_state = s.job_message = ""
