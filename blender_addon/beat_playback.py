"""A heartbeat on the timeline: shape keys for one beat, field colours and a PV marker that follow the frame.

:func:`load_beat` keys the chosen beat's sampled states (the last by default) at a speed the user
picks (a fraction of real time; frame ↔ time is stored on the preview and shown in the panel) as
shape keys named by their time (``t_0.123s``), marks the LV valve events on the timeline (ED at
the mitral closure, aortic opening, ES at the aortic closure, mitral opening),
stores each state's fields as point attributes (``hermite_field:<field>:<state>``), draws the
cavities' PV loops once into a base image, and :func:`on_frame` (a frame-change handler) then
interpolates the field between the two states around the frame into the colour attribute
``hermite_field_colour`` and redraws the PV image with a marker at the frame's time. The handler
only reads attributes and the base image, so scrubbing costs a few milliseconds per frame
(``benchmarks/beat_playback_bench.py``).
"""

from __future__ import annotations

import bpy
import numpy as np
from bpy.app.handlers import persistent

from . import fields, playback, pv_image
from .shared.documents.errors import DocumentError
from .shared.documents.mesh_document import MeshDocument
from .shared.documents.solution_document import SolutionDocument
from .shared.numerics.topology import exterior_faces
from .shared.physiology.cycle_events import instants, valve_events
from .solution_series import BeatSeries, beat_series

BEAT_PROP = "hermite_beat"
FIELD_PREFIX = "hermite_field:"
COLOUR_ATTR = "hermite_field_colour"
FIELDS = (
    "displacement",
    "fibre_strain",
    "active_tension",
    "fibre_stress",
    *fields.ED_FIELDS,
    *fields.REGION_FIELDS,
)
# timeline markers of the LV valve events (shared.physiology.cycle_events); ED and ES are the mitral and
# aortic closures that bound the beat's ejection (Voigt et al. 2015)
MARKER_LABELS = {
    "mitral_closure": "MV closes",
    "aortic_opening": "AV opens",
    "aortic_closure": "AV closes",
    "mitral_opening": "MV opens",
}
ED_LABEL, ES_LABEL = "ED · MV closes", "ES · AV closes"


def cycle_events(sol: SolutionDocument, times: np.ndarray, t0: float, t1: float) -> list[tuple[str, float]]:
    """(marker name, t s) of the beat's LV valve events, ED and ES named as such, in time order."""
    sel = np.flatnonzero(np.isin(np.asarray(sol.time), times))
    out = []
    try:
        _, _, flat = instants(sol, sel)
    except DocumentError:  # no LV cavity volume: the valve events without ED/ES
        flat = {}
    for kind, ts in valve_events(sol, t0, t1).items():
        for t in ts:
            name = MARKER_LABELS[kind]
            if kind == "mitral_closure" and flat.get("mitral_closure") == t:
                name = ED_LABEL
            elif kind == "aortic_closure" and flat.get("aortic_closure") == t:
                name = ES_LABEL
            out.append((name, float(t)))
    return sorted(out, key=lambda e: e[1])


def _ed_index(sol: SolutionDocument, times: np.ndarray) -> int | None:
    sel = np.flatnonzero(np.isin(np.asarray(sol.time), times))
    try:
        return instants(sol, sel)[0]
    except DocumentError:
        return None


def regional_rows(doc: MeshDocument, sol: SolutionDocument, bs: BeatSeries) -> list[dict]:
    """The beat's regional table at ES (:mod:`shared.physiology.regional`, the analysis of ``hermite-heart
    regional`` at the solver's Gauss points): per AHA segment and infarct / border zone / remote
    region with wall volume, its key, name, ED wall volume (mL) and the ES circumferential,
    longitudinal strain and wall thickening relative to ED (%). With the mesh's nodal fibre
    frames also the ES fibre strain (%, key ``fibre``) and, with the beat's ``fibre_stress``
    Gauss field, the regional fibre stress-strain work (kPa, key ``work_kpa``); a row lacks
    those keys where they are undefined. [] when the beat has no LV axis or instants."""
    from .shared.physiology import fibres as fib
    from .shared.physiology.frame_interpolation import interpolate_frames
    from .shared.physiology.regional import analyse_states

    fibre = None
    if fib.FIELD in doc.node_fields:
        frames, axis = np.asarray(doc.node_fields[fib.FIELD]), fib.recorded_axis(doc)

        def fibre(xi, _X):  # the reference fibre f0 (E, q, 3): the solver's nodal rule
            return interpolate_frames(frames, doc.elements, xi, axis)[..., 0]

    stress = bs.gauss.get("fibre_stress") if fibre is not None else None
    sel = np.flatnonzero(np.isin(np.asarray(sol.time), bs.times))
    try:
        i_ed, i_es, _ = instants(sol, sel)
        a = analyse_states(
            doc,
            bs.states,
            bs.times,
            i_ed,
            i_es,
            order=int(bs.gauss_order or 4),
            fibres=fibre,
            fibre_stress=stress,
        )
    except DocumentError:
        return []
    keys = ("circumferential", "longitudinal", "thickening")
    extra = {"fibre": "es_fibre_pct", "work_kpa": "work_kpa"}
    return [
        {
            "segment": r["segment"],
            "name": r["name"],
            "volume_ml": float(r["ed_volume_ml"]),
            **{k: float(r[f"es_{k}_pct"]) for k in keys},
            "t_es": a.t_es,
            **{k: float(r[c]) for k, c in extra.items() if c in r and np.isfinite(r[c])},
        }
        for r in a.rows()
        if r["ed_volume_ml"] > 0 and all(np.isfinite(r[f"es_{k}_pct"]) for k in keys)
    ]


def set_markers(
    scene: bpy.types.Scene,
    events: list[tuple[str, float]],
    times: np.ndarray,
    frame_start: int,
    frame_step: int,
) -> list[str]:
    """Replace the scene's valve-event markers by ``events`` at their frames (the state frames
    interpolated in time); returns the marker names."""
    ours = {*MARKER_LABELS.values(), ED_LABEL, ES_LABEL}
    for m in [m for m in scene.timeline_markers if m.name in ours]:
        scene.timeline_markers.remove(m)
    index = np.arange(times.size, dtype=float)
    for name, t in events:
        frame = frame_start + frame_step * float(np.interp(t, times, index))
        scene.timeline_markers.new(name, frame=round(frame))
    return [name for name, _ in events]


def pv_name(preview: bpy.types.Object) -> str:
    return f"PV {preview.name}"


def pv_base_name(preview: bpy.types.Object) -> str:
    return f"PV base {preview.name}"


def legend_name(preview: bpy.types.Object, field: str) -> str:
    return f"Legend {field} {preview.name}"


def frames_for(times: np.ndarray, fps: float, speed: float) -> int:
    """Frames per state so that the beat plays at ``speed`` × real time (at least 1)."""
    dt = float(np.median(np.diff(times))) if times.size > 1 else 0.01
    return max(1, round(fps * dt / max(speed, 1e-6)))


def time_at_frame(meta, frame: float) -> tuple[float, int, float]:
    """(t, state index i, weight w) at ``frame``: the frame shows (1 − w) state i + w state i+1."""
    times = np.asarray(meta["times"], dtype=float)
    s = (frame - meta["frame_start"]) / meta["frame_step"]
    s = float(np.clip(s, 0.0, times.size - 1))
    i = min(int(np.floor(s)), times.size - 2) if times.size > 1 else 0
    w = s - i if times.size > 1 else 0.0
    t = times[i] + w * (times[i + 1] - times[i]) if times.size > 1 else times[0]
    return float(t), i, float(w)


def load_beat(
    context: bpy.types.Context,
    preview: bpy.types.Object,
    doc: MeshDocument,
    solution: dict | SolutionDocument,
    beat: int = -1,
    speed: float = 0.25,
    field: str = "fibre_strain",
) -> BeatSeries:
    """Key one beat on ``preview`` (see the module docstring); returns its :class:`BeatSeries`."""
    from .display import tessellation_of
    from .state_sampler import StateSampler

    sol = solution if isinstance(solution, SolutionDocument) else SolutionDocument.from_dict(solution)
    bs = beat_series(doc, sol, beat)
    scene = context.scene
    fps = scene.render.fps / scene.render.fps_base
    step = frames_for(bs.times, fps, speed)
    tess = tessellation_of(doc, int(preview["hermite_resolution"]))  # once: samplers share it
    if tess.n_vertices != len(preview.data.vertices):
        raise ValueError(f"preview {preview.name!r} does not match its document; rebuild the preview")
    sampler = StateSampler.build(doc.element_map, tess.element, tess.xi)
    positions = sampler.positions_of_states(bs.states)
    playback.load_positions(
        preview, positions, frame_start=1, frame_step=step, names=playback.time_names(bs.times)
    )
    events = cycle_events(sol, bs.times, bs.t_start, bs.t_end)
    set_markers(scene, events, bs.times, 1, step)
    # fields per state, as point attributes (they survive save/reload with the mesh)
    fs = fields.FieldSamplers.build(doc, tess.element, tess.xi, position=sampler)
    mesh = preview.data
    for attr in [a.name for a in mesh.attributes if a.name.startswith(FIELD_PREFIX)]:
        mesh.attributes.remove(mesh.attributes[attr])
    ranges = {}
    computed = [
        ("displacement", fs.displacement(bs.states, positions)),
        ("fibre_strain", fs.fibre_strain(bs.states)),
    ]
    # T_a and f·σ·f (kPa) from the solver's Gauss-point values (absent in older solutions)
    computed += [
        (name, fields.gauss_field(bs.gauss[name], bs.gauss_order, tess.element, tess.xi))
        for name in ("active_tension", "fibre_stress")
        if name in bs.gauss
    ]
    # strains relative to end-diastole in the local cardiac frame (shared.physiology.strain), ED the state
    # nearest the mitral closure before the beat's ejection (shared.physiology.cycle_events)
    i_ed = _ed_index(sol, bs.times)
    if i_ed is not None:
        computed += list(fs.ed_strains(doc, bs.states, i_ed, tess.element).items())
    # region overlays (the same at every state): AHA segments, infarct / border zone / remote
    n = bs.times.size
    computed += [
        (name, np.broadcast_to(v, (n, v.size)))
        for name, v in fields.region_fields(
            doc, tess.element, tess.xi, tess.polygons, exterior_faces(doc.elements)[tess.face, 0]
        ).items()
    ]
    for name, values in computed:
        for i in range(values.shape[0]):
            a = mesh.attributes.new(f"{FIELD_PREFIX}{name}:{i:04d}", "FLOAT", "POINT")
            a.data.foreach_set("value", values[i].astype(np.float32))
        lo, hi = fields.symmetric_range(values, signed=fields.SIGNED[name])
        if name in fields.REGION_FIELDS:  # categories: the whole scale, whatever is present
            lo, hi = 0.0, 17.0 if name == "aha_segment" else 2.0
        ranges[name] = [lo, hi]
        # the panel shows an image through its preview icon, which exists only once ensured
        playback.pv_image(legend_name(preview, name), fields.legend(name, lo, hi)).preview_ensure()
    if mesh.color_attributes.get(COLOUR_ATTR) is None:
        mesh.color_attributes.new(COLOUR_ATTR, "BYTE_COLOR", "POINT")
    mesh.color_attributes.active_color = mesh.color_attributes[COLOUR_ATTR]
    # the colour attribute renders (Workbench "Attribute" colour, and materials' default colour)
    if hasattr(mesh.attributes, "default_color_name"):
        mesh.attributes.default_color_name = COLOUR_ATTR
    # PV loops of the FE cavities: one base image, the marker drawn per frame
    chambers = sorted(bs.loops)
    if chambers:
        # pressures in mmHg in every picture (the solver's out/pv.png and the CLI too)
        curves = [(bs.loops[c][1], bs.loops[c][2] / pv_image.KPA_PER_MMHG) for c in chambers]
        plural = "s" if len(chambers) > 1 else ""
        unfinished = "" if bs.complete else ", stopped"
        title = f"PV loop{plural}, beat {bs.beat + 1} ({bs.t_start:.2f}-{bs.t_end:.2f} s{unfinished})"
        img, frame = pv_image.rasterise(
            curves[0][0],
            curves[0][1],
            curves=curves[1:],
            labels=[c.upper() for c in chambers],
            title=title,
            with_frame=True,
        )
        playback.pv_image(pv_base_name(preview), img)
        playback.pv_image(pv_name(preview), img).preview_ensure()
        frame_box = [frame.x0, frame.x1, frame.y0, frame.y1, frame.vlo, frame.vhi, frame.plo, frame.phi]
    else:
        frame_box = []
    preview[BEAT_PROP] = {
        "beat": bs.beat,
        "complete": bs.complete,  # False: the converged part of a stopped beat (no metrics)
        "t_start": bs.t_start,
        "t_end": bs.t_end,
        "times": [float(t) for t in bs.times],
        "frame_start": 1,
        "frame_step": step,
        "field": field,
        "ranges": ranges,
        "chambers": chambers,
        "loops": {
            c: {
                "t": bs.loops[c][0].tolist(),
                "v": bs.loops[c][1].tolist(),
                "p": (bs.loops[c][2] / pv_image.KPA_PER_MMHG).tolist(),
            }  # mmHg, as drawn
            for c in chambers
        },
        "pv_frame": frame_box,
        "events": [{"name": name, "t": t} for name, t in events],  # the timeline markers (s)
        "regional": regional_rows(doc, sol, bs),  # the panel's table (% at ES vs ED)
        "metrics": {
            c: {k: float(v) for k, v in m.items() if isinstance(v, (int, float))}
            for c, m in bs.metrics.items()
        },
    }
    if field in FIELDS:
        # Workbench shows the active colour attribute with the "Attribute" (VERTEX) colour type
        scene.display.shading.color_type = "VERTEX"
    _show_field_material(preview, field in FIELDS)
    scene.frame_start = 1
    scene.frame_end = 1 + step * (bs.times.size - 1)
    update(preview, scene.frame_current)
    return bs


def _show_field_material(preview: bpy.types.Object, on: bool) -> None:
    # EEVEE/Cycles read the field through a material (Base Color from the colour attribute)
    from .field_material import show_field

    show_field(preview, on, COLOUR_ATTR)


def set_field(scene: bpy.types.Scene, field: str) -> None:
    """Show ``field`` (one of :data:`FIELDS`, or "none") on every beat preview of the scene."""
    for obj in scene.objects:
        meta = obj.get(BEAT_PROP) if obj.type == "MESH" else None
        if meta is not None:
            meta["field"] = field
            col = obj.data.color_attributes.get(COLOUR_ATTR)
            if col is not None and field not in FIELDS:  # "none": plain white (material colour)
                col.data.foreach_set("color", np.ones(4 * len(obj.data.vertices), dtype=np.float32))
                obj.data.update()
            _show_field_material(obj, field in FIELDS)
            update(obj, scene.frame_current)


def _field_values(mesh, field: str, i: int) -> np.ndarray | None:
    a = mesh.attributes.get(f"{FIELD_PREFIX}{field}:{i:04d}")
    if a is None:
        return None
    out = np.empty(len(mesh.vertices), dtype=np.float32)
    a.data.foreach_get("value", out)
    return out


def update(preview: bpy.types.Object, frame: float) -> float:
    """Colour and PV marker of ``preview`` at ``frame``; returns the frame's time (s)."""
    meta = preview.get(BEAT_PROP)
    if meta is None:
        return float("nan")
    t, i, w = time_at_frame(meta, frame)
    mesh = preview.data
    field = str(meta.get("field", "fibre_strain"))
    col = mesh.color_attributes.get(COLOUR_ATTR)
    if col is not None and field in FIELDS:
        a = _field_values(mesh, field, i)
        b = _field_values(mesh, field, min(i + 1, len(meta["times"]) - 1))
        if a is not None and b is not None:
            lo, hi = meta["ranges"][field]
            rgba = fields.colours(field, (1 - w) * a + w * b, lo, hi)
            # the map's colours are sRGB, as the legend draws them: renders then match the legend
            col.data.foreach_set("color_srgb", rgba.reshape(-1))
            mesh.update()
    base = bpy.data.images.get(pv_base_name(preview))
    shown = bpy.data.images.get(pv_name(preview))
    box = list(meta.get("pv_frame", []))
    if base is not None and shown is not None and len(box) == 8:
        w_, h_ = base.size
        px = np.empty(w_ * h_ * 4, dtype=np.float32)
        base.pixels.foreach_get(px)
        img = px.reshape(h_, w_, 4)[::-1].copy()  # row 0 on top, as rasterise draws
        frame_map = pv_image.PlotFrame(*box)
        for c in meta["chambers"]:
            loop = meta["loops"][c]
            v = float(np.interp(t, loop["t"], loop["v"]))
            p = float(np.interp(t, loop["t"], loop["p"]))
            pv_image.draw_marker(img, frame_map, v, p, radius=9.0)
        shown.pixels.foreach_set(np.ascontiguousarray(img[::-1]).reshape(-1))
        shown.update()
    return t


@persistent
def on_frame(scene, depsgraph=None) -> None:
    """Frame-change handler: every beat preview of the scene follows the frame."""
    for obj in scene.objects:
        if obj.type == "MESH" and BEAT_PROP in obj:
            update(obj, scene.frame_current)


def _ours(handler) -> bool:
    # by name and module: a reloaded add-on has a new function object for the same handler
    return getattr(handler, "__name__", "") == "on_frame" and str(
        getattr(handler, "__module__", "")
    ).endswith("beat_playback")


def register_handler() -> None:
    unregister_handler()
    bpy.app.handlers.frame_change_post.append(on_frame)


def unregister_handler() -> None:
    for h in [h for h in bpy.app.handlers.frame_change_post if _ours(h)]:
        bpy.app.handlers.frame_change_post.remove(h)


def fibre_overlay(
    preview: bpy.types.Object, doc: MeshDocument, length_mm: float = 3.0, every: int = 2
) -> bpy.types.Object | None:
    """Toggle short line segments along the reference fibre direction at surface vertices.

    Creates ``<preview>.fibres`` (a wire mesh parented to the preview) or removes it when it
    exists; returns the new object, or None when it was removed. Needs nodal fibre frames.
    """
    from .display import tessellation_of

    name = f"{preview.name}.fibres"
    old = bpy.data.objects.get(name)
    if old is not None:
        mesh = old.data
        bpy.data.objects.remove(old)
        if mesh.users == 0:
            bpy.data.meshes.remove(mesh)
        return None
    tess = tessellation_of(doc, int(preview["hermite_resolution"]))
    fs = fields.FieldSamplers.build(doc, tess.element, tess.xi)
    if fs.fibre is None:
        from .shared.documents.errors import DocumentError

        raise DocumentError("fibres", "the mesh has no nodal fibre frames (simulate a heartbeat first)")
    sel = np.arange(0, fs.reference.shape[0], max(1, int(every)))
    centre, f = fs.reference[sel], fs.fibre[sel]
    pts = np.concatenate([centre - 0.5 * length_mm * f, centre + 0.5 * length_mm * f])
    n = sel.size
    edges = np.stack([np.arange(n), n + np.arange(n)], axis=1)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(pts.tolist(), edges.tolist(), [])
    obj = bpy.data.objects.new(name, mesh)
    for coll in preview.users_collection:
        coll.objects.link(obj)
    obj.parent = preview
    obj.color = (0.1, 0.1, 0.1, 1.0)
    obj.hide_render = True
    return obj
