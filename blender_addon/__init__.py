"""Hermite Heart: shape cubic-Hermite heart meshes in Blender and simulate them through the solver service.

A Blender extension (4.2 LTS to 5.x; ``../shared/docs/ecosystem.md`` §(c)). ``shared/`` is copied
into this package as ``shared`` by ``tools/build_extension.py``, so the add-on displays exactly the
fields the solver computes. This module only registers the classes of the UI modules, in order,
and unregisters them in reverse (house style habit 12).
"""

from __future__ import annotations

import bpy

from . import (
    beat_playback,
    index_overlay,
    modelling_operators,
    operators,
    panels,
    preferences,
    properties,
    regional_panel,
    render_operators,
    sim_operators,
)

# Properties first (operators and panels refer to them), preferences last-but-not-least.
CLASSES = (
    *properties.CLASSES,
    *preferences.CLASSES,
    *operators.CLASSES,
    *sim_operators.CLASSES,
    *render_operators.CLASSES,
    *modelling_operators.CLASSES,
    *index_overlay.CLASSES,
    *panels.CLASSES,
    *regional_panel.CLASSES,  # a sub-panel of panels' Simulate
)


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    properties.attach()
    operators.add_menus()
    modelling_operators.add_menus()
    beat_playback.register_handler()


def unregister() -> None:
    index_overlay.remove()
    beat_playback.unregister_handler()
    modelling_operators.remove_menus()
    operators.remove_menus()
    properties.detach()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
