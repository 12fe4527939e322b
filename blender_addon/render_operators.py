"""The "Render Beat" operator: the loaded beat as an annotated MP4 (or PNG frames without FFmpeg).

Thin: it finds the beat preview of the active object and calls :func:`.beat_render.render_beat`
(which renders with the scene's camera, burns in the legend, unit, time, phase and the PV image
beside the heart, and encodes the movie).
"""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty

from . import beat_render
from .beat_playback import BEAT_PROP

ENGINES = (
    ("BLENDER_WORKBENCH", "Workbench", "Fast, flat field colours; renders headless without a GPU"),
    ("BLENDER_EEVEE", "EEVEE", "Lit field colours through the field material"),
    ("SCENE", "Scene's engine", "Keep the scene's render engine and its settings"),
)


def beat_preview(context: bpy.types.Context) -> bpy.types.Object | None:
    """The object with a loaded beat: the active object or its ``.preview``, else the scene's first."""
    obj = context.active_object or context.view_layer.objects.active
    for cand in (obj, None if obj is None else bpy.data.objects.get(f"{obj.name}.preview")):
        if cand is not None and cand.get(BEAT_PROP) is not None:
            return cand
    return next((o for o in context.scene.objects if o.get(BEAT_PROP) is not None), None)


class HEART_OT_render_beat(bpy.types.Operator):
    """Render the loaded beat as an MP4 with the field legend, time, phase and PV loop burned in"""

    bl_idname = "heart.render_beat"
    bl_label = "Render Beat"
    bl_options = {"REGISTER"}  # noqa: RUF012 (Blender reads a class-level set)

    filepath: StringProperty(name="Movie", subtype="FILE_PATH", default="//beat.mp4")
    engine: EnumProperty(name="Engine", items=ENGINES, default="BLENDER_WORKBENCH")
    frame_step: IntProperty(name="Frame step", description="Render every n-th frame", default=1, min=1)

    @classmethod
    def poll(cls, context):
        return beat_preview(context) is not None

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)  # choose the movie's path first
        return {"RUNNING_MODAL"}

    def execute(self, context):
        preview = beat_preview(context)
        if preview is None:
            self.report({"ERROR"}, "no beat is loaded: simulate a heartbeat, then play it back")
            return {"CANCELLED"}
        path = bpy.path.abspath(self.filepath)
        engine = None if self.engine == "SCENE" else self.engine
        try:
            done = beat_render.render_beat(context, preview, path, frame_step=self.frame_step, engine=engine)
        except (ValueError, RuntimeError, OSError) as exc:
            self.report({"ERROR"}, f"Render Beat: {exc}")
            return {"CANCELLED"}
        self.report({"INFO"} if done.movie is not None else {"WARNING"}, done.message)
        return {"FINISHED"}


CLASSES = (HEART_OT_render_beat,)
