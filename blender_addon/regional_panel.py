"""The "Regional" sub-panel of Simulate: the loaded beat's segment table at end-systole.

The rows are computed once, when the beat is loaded (:func:`.beat_playback.regional_rows`, the
same analysis as ``hermite-heart regional``), and stored on the preview; ``draw`` only lays them
out: per AHA segment and infarct / border zone / remote region, the circumferential,
longitudinal and fibre strain and the wall thickening at ES relative to ED, in %, and the
regional fibre stress-strain work in kPa (kJ/m³). Fibre strain and work need the mesh's nodal
fibre frames (and the beat's fibre stress); without them the columns show a dash.
"""

from __future__ import annotations

import bpy

from .beat_playback import BEAT_PROP
from .panels import _HeartPanel

HEADER = ("Region", "Circ.", "Long.", "Thick.", "Fibre", "Work")
MISSING = "-"


def table_lines(rows: list) -> list[tuple[str, ...]]:
    """(region, circumferential, longitudinal, thickening, fibre (%), work (kPa)) label texts of
    the table rows; :data:`MISSING` where a row has no fibre strain or work."""

    def num(r, key, fmt):
        return format(r[key], fmt) if key in r else MISSING

    return [
        (
            f"{r['segment']} {r['name']}" if str(r["segment"]).isdigit() else str(r["name"]),
            f"{r['circumferential']:+.1f}",
            f"{r['longitudinal']:+.1f}",
            f"{r['thickening']:+.1f}",
            num(r, "fibre", "+.1f"),
            num(r, "work_kpa", ".2f"),
        )
        for r in rows
    ]


class HEART_PT_regional(_HeartPanel, bpy.types.Panel):
    bl_idname = "HEART_PT_regional"
    bl_label = "Regional (ES vs ED)"
    bl_parent_id = "HEART_PT_simulate"
    bl_options = {"DEFAULT_CLOSED"}  # noqa: RUF012 (Blender reads a class-level set)

    def draw(self, context):
        col = self.layout.column()
        obj = context.active_object or context.view_layer.objects.active
        preview = None if obj is None else bpy.data.objects.get(f"{obj.name}.preview", obj)
        meta = None if preview is None else preview.get(BEAT_PROP)
        rows = [] if meta is None else list(meta.get("regional", []))
        if not rows:
            col.label(text="Load a heartbeat with an LV to see its segments")
            return
        col.label(text=f"Beat {meta['beat'] + 1}, ES at t {rows[0]['t_es']:.3f} s; strains in %, work in kPa")
        for line in [HEADER, *table_lines(rows)]:
            row = col.row()
            row.label(text=line[0])
            for text in line[1:]:
                row.label(text=text)


CLASSES = (HEART_PT_regional,)
