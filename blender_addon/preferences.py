"""Add-on preferences: where the solver service is and the token it wants.

``bl_idname = __package__`` (the package is ``bl_ext.<repo>.hermite_heart`` once installed as an
extension; ``../shared/docs/ecosystem.md`` §(c)).
"""

from __future__ import annotations

import bpy
from bpy.props import FloatProperty, StringProperty

DEFAULT_URL = "http://127.0.0.1:8000"


class HEART_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    service_url: StringProperty(
        name="Service URL", default=DEFAULT_URL, description="Base URL of the Hermite Heart solver service"
    )
    token: StringProperty(
        name="API token",
        default="",
        subtype="PASSWORD",
        description="Bearer token; needed when the service binds a non-loopback address",
    )
    timeout_s: FloatProperty(name="Request timeout (s)", default=30.0, min=1.0, max=600.0)
    job_timeout_min: FloatProperty(
        name="Job timeout (min)",
        default=120.0,
        min=1.0,
        max=24 * 60.0,
        description="How long a blocking (script) Simulate waits for its job; heartbeats take minutes",
    )

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        layout.prop(self, "service_url")
        layout.prop(self, "token")
        layout.prop(self, "timeout_s")
        layout.prop(self, "job_timeout_min")
        layout.label(text="A loopback URL (127.0.0.1, localhost) needs no online access;")
        layout.label(text="any other URL needs Preferences > System > Network > Allow Online Access.")


CLASSES = (HEART_AP_preferences,)


def get(context: bpy.types.Context) -> HEART_AP_preferences:
    """This add-on's preferences; raises if the add-on is registered but not enabled."""
    addon = context.preferences.addons.get(__package__)
    if addon is None:
        raise RuntimeError(f"add-on {__package__!r} is not enabled; enable it to read its preferences")
    return addon.preferences
