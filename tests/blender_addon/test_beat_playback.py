"""Issue 13: a heartbeat from the panel's properties to shape keys, field colours and the PV marker.

Against a real solver service on loopback (the e2e module's fixture): the Simulate panel's
heartbeat properties build a ``protocol: beat`` request (validated in the add-on), the service
runs the beat, and the test checks, independently of the add-on's playback code where it can:

* the shape key shown at a state's frame holds the solver's state at that time (float32);
* the colour attribute at a frame is the colour of the fibre strain computed from the solution's
  states around that time (:mod:`fields`, interpolated as the frame lies between two states);
* the PV marker sits at the cavity's (V, p) at the frame's time and moves with the frame;
* heart.blend reloads with all of it (the handler follows frames after reload) and renders.

The beat is short (heart rate 120, dt 4 ms, one beat, coarse 5-element human LV) so it runs in
the default suite; the physiology of full beats is tested in tests/solver.
"""

from __future__ import annotations

import types

import numpy as np
import pytest
from test_service_e2e import service  # noqa: F401 (the real service fixture)

bpy = pytest.importorskip("bpy")
pytestmark = pytest.mark.slow


_JOB: dict[str, str] = {}


@pytest.fixture(scope="module")
def beat_scene(addon, service, tmp_path_factory):  # noqa: F811
    bpy.ops.wm.read_homefile(use_empty=True)  # a fresh scene (no conftest import: several exist)
    module = addon
    prefs = module.preferences.get(bpy.context)
    prefs.service_url, prefs.timeout_s = service, 600.0
    s = bpy.context.scene.hermite_heart
    s.circumferential, s.longitudinal, s.transmural, s.template_size, s.resolution = 4, 2, 1, "human", 3
    assert bpy.ops.heart.new_template(template="lv-ellipsoid") == {"FINISHED"}
    cage = bpy.context.active_object
    assert bpy.ops.heart.derive() == {"FINISHED"}
    s.protocol, s.heart_rate, s.beats, s.dt_ms, s.prerun_beats, s.state_every_ms = (
        "heartbeat",
        120.0,
        1,
        4.0,
        1,
        20.0,
    )
    s.playback_speed, s.field = 0.25, "fibre_strain"
    bpy.context.view_layer.objects.active = cage
    assert bpy.ops.heart.simulate() == {"FINISHED"}, s.job_message
    preview = bpy.data.objects[f"{cage.name}.preview"]
    path = tmp_path_factory.mktemp("beat") / "heart.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    _JOB.update(url=service, id=s.job_id)  # for the client test (the scene is reloaded per test)
    yield cage.name, preview.name, path
    # The tests leave heart.blend open: its scene carries this module's settings (human size,
    # heartbeat protocol, ...). Start the next module from a fresh scene with default settings.
    bpy.ops.wm.read_homefile(use_empty=True)


def _open(beat_scene):
    """Each test starts from the saved file (the suite empties the scene between tests)."""
    _, name, path = beat_scene
    bpy.ops.wm.open_mainfile(filepath=str(path))
    return bpy.data.objects[name]


def _evaluated(obj, frame):
    bpy.context.scene.frame_set(frame)
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    co = np.empty(3 * len(mesh.vertices), dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return co.reshape(-1, 3)


def _solution(preview):
    from hermite_heart import document_blob

    return document_blob.decode(preview["hermite_solution"])


def test_shape_keys_hold_the_solver_states_at_their_times(beat_scene):
    from hermite_heart import display
    from hermite_heart.shared.documents.solution_document import SolutionDocument
    from hermite_heart.shared.numerics.tessellation import tessellate

    preview = _open(beat_scene)
    meta = preview["hermite_beat"]
    sol = SolutionDocument.from_dict(_solution(preview))
    doc = display.preview_document(preview)
    tess = tessellate(doc.element_values(), doc.elements, resolution=int(preview["hermite_resolution"]))
    times = np.asarray(meta["times"])
    assert times.size >= 10 and meta["beat"] == len(sol.beat["beats"]) - 1  # the last beat by default
    for k in (0, times.size // 2, times.size - 1):
        frame = meta["frame_start"] + k * meta["frame_step"]
        s = int(np.flatnonzero(np.isclose(sol.time, times[k]))[0])
        want = tess.positions(doc.element_values(sol.parameters[s]))  # independent of the sampler
        np.testing.assert_allclose(_evaluated(preview, frame), want, atol=2e-5 * np.abs(want).max())


def test_field_colour_at_a_frame_is_the_fibre_strain_of_the_solution(beat_scene):
    from hermite_heart import beat_playback, display, fields
    from hermite_heart.request_builder import with_beat_fibres
    from hermite_heart.shared.documents.solution_document import SolutionDocument
    from hermite_heart.shared.numerics.tessellation import tessellate

    preview = _open(beat_scene)
    meta = preview["hermite_beat"]
    sol = SolutionDocument.from_dict(_solution(preview))
    doc = with_beat_fibres(display.preview_document(preview))
    assert doc.digest() == sol.mesh_digest
    tess = tessellate(doc.element_values(), doc.elements, resolution=int(preview["hermite_resolution"]))
    fs = fields.FieldSamplers.build(doc, tess.element, tess.xi)
    times = np.asarray(meta["times"])
    k = times.size // 2
    frame = meta["frame_start"] + k * meta["frame_step"] + meta["frame_step"] // 2  # between two states
    _, i, w = beat_playback.time_at_frame(meta, frame)
    s = [int(np.flatnonzero(np.isclose(sol.time, times[j]))[0]) for j in (i, i + 1)]
    E = fs.fibre_strain(sol.parameters[s])
    assert np.abs(E).max() > 0.01  # the beat strains the fibres
    lo, hi = meta["ranges"]["fibre_strain"]
    want = fields.colour_map((1 - w) * E[0] + w * E[1], lo, hi)
    bpy.context.scene.frame_set(frame)
    col = preview.data.color_attributes["hermite_field_colour"]
    got = np.empty(len(preview.data.vertices) * 4, dtype=np.float32)
    col.data.foreach_get("color_srgb", got)  # written as sRGB, like the legend
    np.testing.assert_allclose(got.reshape(-1, 4), want, atol=1.5 / 255)  # byte colours


def _polynomial_through_gauss_points(values, order, element, xi):
    """Each element's tensor polynomial of degree order − 1 through its Gauss values (..., E, q) at
    (element, xi): monomial coefficients by a Vandermonde solve, not the add-on's Lagrange form."""
    from hermite_heart.shared.numerics.quadrature import gauss_tensor

    def monomials(x):
        p = [np.asarray(x)[:, d, None] ** np.arange(order) for d in range(3)]
        return np.einsum("vi,vj,vk->vkji", *p).reshape(len(x), -1)

    V = monomials(gauss_tensor(order).points)  # (q, q): V[g, m] = monomial m at Gauss point g
    coef = np.linalg.solve(V, np.moveaxis(values, -1, 0).reshape(V.shape[0], -1))
    coef = coef.reshape(V.shape[0], *values.shape[:-1])  # (q, ..., E)
    return np.einsum("vq,q...v->...v", monomials(xi), coef[..., element])


@pytest.mark.parametrize("field", ["active_tension", "fibre_stress"])
def test_field_colour_at_a_frame_is_the_solvers_active_tension_and_fibre_stress(beat_scene, field):
    from hermite_heart import beat_playback, display, fields
    from hermite_heart.shared.documents.solution_document import SolutionDocument
    from hermite_heart.shared.numerics.quadrature import gauss_tensor

    preview = _open(beat_scene)
    meta = preview["hermite_beat"]
    sol = SolutionDocument.from_dict(_solution(preview))
    order, gauss = sol.gauss_order, sol.gauss_fields[field]
    doc = display.preview_document(preview)
    tess = display.tessellation_of(doc, int(preview["hermite_resolution"]))
    # at the Gauss points the add-on's interpolant gives the solver's own values
    pts = gauss_tensor(order).points
    el = np.repeat(np.arange(doc.n_elements), pts.shape[0])
    at_gauss = fields.gauss_field(gauss, order, el, np.tile(pts, (doc.n_elements, 1)))
    np.testing.assert_allclose(at_gauss, gauss.reshape(gauss.shape[0], -1), atol=1e-9 * np.abs(gauss).max())
    # the panel's choice recolours the beat; the colour at a frame between two states is the
    # interpolated field of the solution at that time
    bpy.context.scene.hermite_heart.field = field
    assert preview["hermite_beat"]["field"] == field
    times = np.asarray(meta["times"])
    k = int(np.argmax([np.abs(gauss[np.isclose(sol.time, t)]).max() for t in times]))  # peak systole
    k = min(k, times.size - 2)
    frame = meta["frame_start"] + k * meta["frame_step"] + meta["frame_step"] // 2
    _, i, w = beat_playback.time_at_frame(meta, frame)
    s = [int(np.flatnonzero(np.isclose(sol.time, times[j]))[0]) for j in (i, i + 1)]
    want_field = _polynomial_through_gauss_points(gauss[s], order, tess.element, tess.xi)  # (2, V) kPa
    if field == "active_tension":
        assert want_field.max() > 5.0  # systole: several kPa of active tension
    stored = np.empty(len(preview.data.vertices), dtype=np.float32)
    preview.data.attributes[f"hermite_field:{field}:{i:04d}"].data.foreach_get("value", stored)
    np.testing.assert_allclose(stored, want_field[0], rtol=1e-6, atol=1e-6 * np.abs(want_field).max())
    lo, hi = meta["ranges"][field]
    want = fields.colour_map((1 - w) * want_field[0] + w * want_field[1], lo, hi)
    bpy.context.scene.frame_set(frame)
    col = preview.data.color_attributes["hermite_field_colour"]
    got = np.empty(len(preview.data.vertices) * 4, dtype=np.float32)
    col.data.foreach_get("color_srgb", got)
    np.testing.assert_allclose(got.reshape(-1, 4), want, atol=1.5 / 255)  # byte colours
    assert bpy.data.images.get(f"Legend {field} {preview.name}") is not None
    assert fields.UNITS[field] == "kPa"


def test_the_client_reads_partial_results_and_the_cycle_table_through_the_links(beat_scene):
    from hermite_heart import service_client
    from hermite_heart.shared.documents.solution_document import SolutionDocument

    preview = _open(beat_scene)
    url, job = _JOB["url"], _JOB["id"]
    client = service_client.ServiceClient(url)
    status = client.status(job)
    assert status["links"]["partial"] == f"/v1/simulations/{job}/partial"
    assert status["links"]["cycle_csv"] == f"/v1/simulations/{job}/cycle.csv"
    sol = SolutionDocument.from_dict(_solution(preview))
    part = client.partial(job)
    assert part["source"] == "result" and part["t"] == sol.series["t"].tolist()
    np.testing.assert_allclose(part["chambers"]["lv"]["V_mL"], sol.series["lv.v_ml"], rtol=0)
    assert [b["chambers"]["lv"]["ef"] for b in part["beats"]] == [
        b["chambers"]["lv"]["ef"] for b in sol.beat["beats"]
    ]
    rows = client.cycle_csv(job).strip().splitlines()
    head = rows[0].split(",")
    assert len(rows) == sol.series["t"].size + 1 and "lv_V_mL" in head
    last = dict(zip(head, rows[-1].split(","), strict=True))
    assert float(last["lv_V_mL"]) == sol.series["lv.v_ml"][-1]


class _Layout:
    """Records what a panel draws (headless Blender has no UI to draw into)."""

    def __init__(self, log):
        self.log = log

    def __getattr__(self, name):  # column, row, box, prop, operator, separator, ...
        def record(*args, **kw):
            self.log.append((name, kw.get("text", kw.get("icon_value"))))
            return self if name in ("column", "row", "box") else types.SimpleNamespace()

        return record


def test_the_panel_shows_the_beat_while_the_hidden_cage_is_active(beat_scene):
    # After Simulate the cage is the active object and is hidden for playback; the 3-D view's
    # context then has no active object (Blender's view3d context returns None for a hidden one,
    # seen in a desktop Blender by tools/panel_screenshot.py): the panel still shows the beat.
    from hermite_heart import panels

    preview = _open(beat_scene)
    cage = bpy.data.objects[beat_scene[0]]
    assert not cage.visible_get()
    bpy.context.view_layer.objects.active = cage
    scene = bpy.context.scene
    scene.hermite_heart.field = "active_tension"
    context = types.SimpleNamespace(scene=scene, view_layer=bpy.context.view_layer, active_object=None)
    log = []
    panels.HEART_PT_simulate.draw(types.SimpleNamespace(layout=_Layout(log)), context)
    labels = [t for kind, t in log if kind == "label"]
    assert any(t and t.startswith(f"frame {scene.frame_current} = t ") for t in labels), labels
    icons = [v for kind, v in log if kind == "template_icon"]
    pv = bpy.data.images[f"PV {preview.name}"]
    legend = bpy.data.images[f"Legend active_tension {preview.name}"]
    assert icons == [pv.preview.icon_id, legend.preview.icon_id]


def test_the_pv_marker_follows_the_frame(beat_scene):
    from hermite_heart import pv_image

    preview = _open(beat_scene)
    meta = preview["hermite_beat"]
    frame_map = pv_image.PlotFrame(*meta["pv_frame"])
    img = bpy.data.images[f"PV {preview.name}"]
    base = bpy.data.images[f"PV base {preview.name}"]
    w, h = img.size
    centres = []
    for k in (2, len(meta["times"]) // 2):
        frame = meta["frame_start"] + k * meta["frame_step"]
        bpy.context.scene.frame_set(frame)
        a = np.empty(w * h * 4, dtype=np.float32)
        b = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(a)
        base.pixels.foreach_get(b)
        diff = np.argwhere(np.any(a.reshape(h, w, 4)[::-1] != b.reshape(h, w, 4)[::-1], axis=-1))
        assert diff.size, "a marker is drawn"
        t = meta["times"][k]
        loop = meta["loops"]["lv"]
        cx, cy = frame_map.to_px(np.interp(t, loop["t"], loop["v"]), np.interp(t, loop["t"], loop["p"]))
        centre = diff.mean(axis=0)
        assert abs(centre[0] + 0.5 - cy) < 2.0 and abs(centre[1] + 0.5 - cx) < 2.0
        centres.append(centre)
    assert np.linalg.norm(centres[0] - centres[1]) > 5  # it moved


def test_heart_blend_reloads_and_renders_a_frame(beat_scene, tmp_path):
    prev = _open(beat_scene)
    name = prev.name
    assert "hermite_beat" in prev and bpy.data.images.get(f"PV {name}") is not None
    for field in ("fibre_strain", "active_tension", "fibre_stress"):  # shown in the panel as icons
        assert bpy.data.images[f"Legend {field} {name}"].preview is not None
    scene = bpy.context.scene
    assert scene.camera is not None and scene.unit_settings.length_unit == "MILLIMETERS"
    col = prev.data.color_attributes["hermite_field_colour"]
    before = np.empty(len(prev.data.vertices) * 4, dtype=np.float32)
    col.data.foreach_get("color", before)
    meta = prev["hermite_beat"]
    scene.frame_set(meta["frame_start"] + meta["frame_step"] * (len(meta["times"]) // 3))
    after = np.empty_like(before)
    col.data.foreach_get("color", after)
    assert np.any(before != after), "the frame handler runs after reload"
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 320, 240, 100
    scene.render.filepath = str(tmp_path / "beat.png")
    bpy.ops.render.render(write_still=True)
    assert (tmp_path / "beat.png").stat().st_size > 1000


def test_fibre_overlay_toggles_lines_along_the_fibres(beat_scene):
    preview = _open(beat_scene)
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    bpy.context.view_layer.objects.active = preview
    assert bpy.ops.heart.fibre_overlay() == {"FINISHED"}
    overlay = bpy.data.objects[f"{preview.name}.fibres"]
    co = np.array([v.co[:] for v in overlay.data.vertices])
    e = np.array([ed.vertices[:] for ed in overlay.data.edges])
    seg = co[e[:, 1]] - co[e[:, 0]]
    np.testing.assert_allclose(np.linalg.norm(seg, axis=1), 3.0, rtol=1e-5)  # 3 mm unit fibres
    # each segment lies along the log-Euclidean interpolated fibre at its surface vertex
    from hermite_heart import display, fields
    from hermite_heart.request_builder import with_beat_fibres

    doc = with_beat_fibres(display.preview_document(preview))
    tess = display.tessellation_of(doc, int(preview["hermite_resolution"]))
    fs = fields.FieldSamplers.build(doc, tess.element, tess.xi)
    sel = np.arange(0, fs.reference.shape[0], 2)
    np.testing.assert_allclose(seg / 3.0, fs.fibre[sel], atol=1e-5)
    np.testing.assert_allclose(0.5 * (co[e[:, 0]] + co[e[:, 1]]), fs.reference[sel], atol=1e-4)
    assert overlay.hide_render and overlay.parent == preview
    assert bpy.ops.heart.fibre_overlay() == {"FINISHED"}
    assert bpy.data.objects.get(f"{preview.name}.fibres") is None
