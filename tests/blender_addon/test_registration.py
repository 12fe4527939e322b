"""register()/unregister() round trip: every class, property, and menu entry goes, and comes back."""

from __future__ import annotations

import pytest

bpy = pytest.importorskip("bpy")


def _menu_funcs(menu) -> list:
    draw = menu.draw
    return list(getattr(draw, "_draw_funcs", []))


def _heart_types() -> set[str]:
    return {n for n in dir(bpy.types) if n.startswith("HEART_")}


def test_round_trip_leaves_nothing_behind(addon):
    names = {
        cls.__name__
        for cls in addon.CLASSES
        if not issubclass(cls, (bpy.types.PropertyGroup, bpy.types.AddonPreferences))
    }
    assert all(cls.is_registered for cls in addon.CLASSES)
    assert names <= _heart_types()
    assert hasattr(bpy.types.Scene, "hermite_heart")
    menus = (bpy.types.VIEW3D_MT_mesh_add, bpy.types.TOPBAR_MT_file_import, bpy.types.TOPBAR_MT_file_export)
    before = [len(_menu_funcs(m)) for m in menus]
    ops_before = set(dir(bpy.ops.heart))

    addon.unregister()
    try:
        assert not (names & _heart_types()), "classes left registered"
        assert not any(cls.is_registered for cls in addon.CLASSES)
        assert not hasattr(bpy.types.Scene, "hermite_heart")
        assert [len(_menu_funcs(m)) for m in menus] == [b - 1 for b in before]
        assert not any(hasattr(bpy.types, f"HEART_OT_{op}") for op in ops_before)
    finally:
        addon.register()
    assert names <= _heart_types()
    assert all(cls.is_registered for cls in addon.CLASSES)
    assert [len(_menu_funcs(m)) for m in menus] == before
    # the scene's settings are usable again (Blender keeps their stored values across the round
    # trip, so earlier tests' choices may show: any of the offered templates)
    s = bpy.context.scene.hermite_heart
    items = {i.identifier for i in s.bl_rna.properties["template"].enum_items}
    assert s.template in items and "lv-ellipsoid" in items


def test_preferences_exist_when_enabled(addon):
    prefs = bpy.context.preferences.addons[addon.__name__].preferences
    assert prefs.service_url.startswith("http://127.0.0.1")
