"""The add-on's numpy-only modules, without bpy (so they also run on numpy 2.x).

They are loaded from the staged extension as package ``hermite_heart_core`` (``core`` fixture),
whose bpy-importing ``__init__`` is not run.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from shared.numerics.geometry import at_points
from shared.numerics.tessellation import tessellate
from shared.templates import beam, lv_ellipsoid


def _mod(core, name):
    import importlib

    return importlib.import_module(f"{core.__name__}.{name}")


def test_sampler_reproduces_the_hermite_surface_of_any_state(core):
    sampler_mod = _mod(core, "state_sampler")
    doc = lv_ellipsoid(8, 3, 2)
    tess = tessellate(doc.element_values(), doc.elements, resolution=3)
    sampler = sampler_mod.StateSampler.build(doc.element_map, tess.element, tess.xi)
    rng = np.random.default_rng(3)
    states = doc.parameters[None] * (1 + 0.1 * rng.standard_normal((3, *doc.parameters.shape)))
    for par in states:
        want = at_points(doc.element_values(par), tess.element, tess.xi)[0]
        np.testing.assert_allclose(sampler.positions(par), want, rtol=0, atol=1e-12)
    many = sampler.positions_of_states(states)
    want = np.stack([at_points(doc.element_values(p), tess.element, tess.xi)[0] for p in states])
    np.testing.assert_allclose(many, want, rtol=0, atol=4 * np.finfo(np.float32).eps * np.abs(want).max())


def test_display_faces_of_a_beam_are_its_closed_outward_surface(core):
    hex_faces = _mod(core, "hex_faces")
    doc = beam(nx=3, ny=2, nz=1)
    polygons, pairs = hex_faces.display_faces(doc.elements)
    # 2 (3*2 + 3*1 + 2*1) = 22 exterior quads; every edge shared by exactly two of them (closed).
    assert len(polygons) == pairs.shape[0] == 22
    edges = {}
    for poly in polygons:
        for a, b in zip(poly, poly[1:] + poly[:1], strict=True):
            edges[(a, b)] = edges.get((a, b), 0) + 1
    assert all(n == 1 for n in edges.values())  # consistent winding: each directed edge once
    assert all((b, a) in edges for a, b in edges)
    # Outward: the signed volume of the closed surface (divergence theorem) is the beam's, 10 mm^3.
    x = doc.node_positions
    fans = [(p[0], p[i], p[i + 1]) for p in polygons for i in range(1, len(p) - 1)]
    vol = sum(np.dot(x[a], np.cross(x[b], x[c])) for a, b, c in fans) / 6
    assert vol == pytest.approx(10.0, rel=1e-12)


def test_collapsed_apex_faces_become_triangles(core):
    hex_faces = _mod(core, "hex_faces")
    doc = lv_ellipsoid(6, 2, 1)
    polygons, _ = hex_faces.display_faces(doc.elements, doc.face_sets)
    sizes = np.array([len(p) for p in polygons])
    assert set(sizes.tolist()) == {3, 4}
    assert all(len(set(p)) == len(p) for p in polygons)
    # The endocardial and epicardial apex rows (6 each) are the triangles.
    assert int((sizes == 3).sum()) == 12


def test_png_writer_round_trips_pixels(core, tmp_path):
    pv = _mod(core, "pv_image")
    rgba = pv.rasterise(np.array([1.0, 2.0, 4.0]), np.array([0.0, 1.0, 1.5]), width=64, height=48)
    path = pv.write_png(tmp_path / "pv.png", rgba)
    blob = path.read_bytes()
    assert blob[:8] == b"\x89PNG\r\n\x1a\n"
    w, h = struct.unpack(">II", blob[16:24])
    assert (w, h) == (64, 48)
    start = blob.index(b"IDAT") + 4
    length = struct.unpack(">I", blob[start - 8 : start - 4])[0]
    raw = zlib.decompress(blob[start : start + length])
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(h, 1 + 4 * w)
    assert np.all(rows[:, 0] == 0)
    np.testing.assert_array_equal(rows[:, 1:].reshape(h, w, 4), (rgba * 255 + 0.5).astype(np.uint8))
    with pytest.raises(ValueError, match="same non-zero length"):
        pv.rasterise(np.array([1.0, np.nan]), np.array([0.0, 1.0]))


def test_nice_ticks_cover_the_range(core):
    pv = _mod(core, "pv_image")
    t = pv.nice_ticks(2.49, 5.19)
    assert t[0] <= 2.49 and t[-1] >= 5.19
    np.testing.assert_allclose(np.diff(t), np.diff(t)[0])


def test_request_builder_makes_a_valid_land_problem_2_request(core):
    rb = _mod(core, "request_builder")
    from shared.documents.errors import DocumentError as SharedError
    from shared.documents.simulation_request import SimulationRequest

    doc = lv_ellipsoid(4, 2, 1)
    req = SimulationRequest.from_dict(rb.passive_inflation(doc, 10.0, 5))
    assert req.loads[0]["face_set"] == "endocardium" and req.loads[0]["value"] == 10.0
    assert req.constraints[0]["face_set"] == "base"
    assert req.materials[0]["parameters"] == {"C": 10.0, "bf": 1.0, "bt": 1.0, "bfs": 1.0}
    err = _mod(core, "shared.documents.errors").DocumentError
    with pytest.raises(err, match="face set 'valve' to fix is missing"):
        rb.passive_inflation(doc, 1.0, 2, fixed_face_set="valve")
    assert err is not SharedError  # the add-on carries its own copy of shared/


def test_solution_series_checks_the_mesh_and_builds_pv(core):
    ss = _mod(core, "solution_series")
    doc = lv_ellipsoid(4, 2, 1)
    par = np.stack([doc.parameters * 1.01, doc.parameters * 1.02])
    sol = {
        "format": "hermite-heart-solution",
        "version": 1,
        "mesh_digest": doc.digest(),
        "outcome": "converged",
        "n_dofs": 1,
        "load_fraction": [0.5, 1.0],
        "parameters": par,
        "newton_iterations": [3, 3],
        "pressure_field": np.zeros((2, 0)),
        "residuals": [[1.0], [1.0]],
        "loads": {"endocardium": [1.0, 2.0]},
        "cavity_volumes": {"lv": [2100.0, 2200.0]},
        "reference_cavity_volumes": {"lv": 2000.0},
    }
    series = ss.playback_series(doc, sol)
    np.testing.assert_array_equal(series.states[0], doc.parameters)
    np.testing.assert_allclose(series.volumes_ml, [2.0, 2.1, 2.2])
    np.testing.assert_allclose(series.pressures_kpa, [0.0, 1.0, 2.0])
    other = lv_ellipsoid(5, 2, 1)
    with pytest.raises(ValueError, match="another mesh"):
        ss.playback_series(other, sol)


def test_loopback_rule(core):
    sc = _mod(core, "service_client")
    assert sc.is_loopback("http://127.0.0.1:8000") and sc.is_loopback("https://localhost")
    assert not sc.is_loopback("http://192.168.1.4:8000")
    with pytest.raises(sc.ServiceError, match="online access is off"):
        sc.ServiceClient("http://192.168.1.4:8000", online_access=False)
    with pytest.raises(sc.ServiceError, match="must start with http"):
        sc.ServiceClient("ftp://127.0.0.1")
    assert sc.progress_fraction({"state": "running", "progress": {"load_fraction": 0.25}}) == 0.25
    assert sc.progress_fraction({"state": "succeeded"}) == 1.0


def test_unreachable_service_is_a_clear_error(core):
    sc = _mod(core, "service_client")
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound but not listening: connection refused
        with pytest.raises(sc.ServiceError, match="cannot reach"):
            sc.ServiceClient(f"http://127.0.0.1:{port}", timeout_s=2).health()


def test_document_blob_round_trip(core):
    blob = _mod(core, "document_blob")
    doc = lv_ellipsoid(4, 2, 1)
    back = blob.decode(blob.encode(doc.to_dict()))
    np.testing.assert_array_equal(back["parameters"], doc.parameters)
    assert isinstance(blob.encode(doc.to_dict()), str)


def test_pv_image_has_tick_labels_in_its_margins(core):
    pv = _mod(core, "pv_image")
    rgba = pv.rasterise(np.array([50.0, 60.0, 70.0]), np.array([0.0, 1.0, 2.0]), width=320, height=240)
    dark = rgba[..., :3].sum(axis=-1) < 0.5
    left = dark[:, : int(0.1 * 320) - 2]  # y tick labels sit left of the axis
    below = dark[int(0.9 * 240) + 2 :, :]  # x tick labels below it
    assert left.sum() > 20 and below.sum() > 20
    # Glyphs are stamped exactly: "1" at scale 1 is the 5 x 7 pattern of the font.
    img = np.ones((7, 5, 4), dtype=np.float32)
    pv.draw_text(img, "1", 0, 0, scale=1)
    np.testing.assert_array_equal(
        img[..., 0] == 0,
        np.array([c == "#" for c in "..#...##....#....#....#....#...###."]).reshape(7, 5),
    )


def test_pv_image_has_title_axis_names_legend_and_a_marker(core):
    pv = _mod(core, "pv_image")
    font = _mod(core, "bitmap_font")
    t = np.linspace(0.0, 1.0, 200)
    v, p = 100 + 40 * np.cos(2 * np.pi * t), 8 + 7 * np.sin(2 * np.pi * t)
    img, frame = pv.rasterise(v, p, title="LV", labels=["LV"], with_frame=True)
    # the title is the font's "LV" at scale 3, centred in the top rows
    dark = img[..., :3].sum(axis=-1) < 0.5
    mask = font.text_mask("LV", 3)
    r0 = 2 * 2  # two pixels of the base scale (2 at 800 x 600) above the title
    c0 = round(800 / 2 - mask.shape[1] / 2)
    np.testing.assert_array_equal(dark[r0 : r0 + mask.shape[0], c0 : c0 + mask.shape[1]], mask)
    # the y axis name is drawn rotated (taller than wide) left of the tick labels
    left = dark[:, :20]
    rows, cols = np.nonzero(left)
    assert np.ptp(rows) > 5 * np.ptp(cols)  # ndarray.ptp is gone in numpy 2
    # a marker at a state is a ring centred on the state's pixel
    before = img.copy()
    pv.draw_marker(img, frame, v[50], p[50], radius=8.0)
    cx, cy = frame.to_px(v[50], p[50])
    changed = np.argwhere(np.any(img != before, axis=-1))
    centre = changed.mean(axis=0)
    assert abs(centre[0] + 0.5 - cy) < 1.5 and abs(centre[1] + 0.5 - cx) < 1.5


def test_job_outcomes_read_as_one_line_not_a_raw_dict(core):
    sc = _mod(core, "service_client")
    failed = {
        "state": "failed",
        "failure": {
            "reason": "no convergence in 25 iterations",
            "step": 3,
            "load_fraction": 0.6,
            "worst_element": 17,
            "residual_element": 23,
            "residuals": [1.0, 0.5],
            "incident": "ab12",
        },
    }
    text = sc.describe_outcome("0123456789abcdef", failed)
    assert text == (
        "job 0123456789ab failed: no convergence in 25 iterations; step 3, load fraction 0.6, "
        "worst element 17, largest residual in element 23; incident ab12"
    )
    cancelled = {
        "state": "cancelled",
        "failure": None,
        "note": "cancelled by the client",
        "progress": {"load_fraction": 0.4},
    }
    text = sc.describe_outcome("j1", cancelled)
    assert text == "job j1 cancelled: cancelled by the client; stopped at load fraction 0.40"
    assert "{" not in text and "{" not in sc.describe_outcome("j2", {"state": "failed", "failure": {}})


def test_beat_progress_reads_as_beat_time_phase_and_pressure(core):
    sc = _mod(core, "service_client")
    st = {
        "state": "running",
        "progress": {
            "beat": 2,
            "t": 1.2,
            "cycle_time": 0.4,
            "phase": "ejection",
            "newton_iteration": 3,
            "cavities": {"lv": {"p_mmHg": 101.4, "V_mL": 88.2}},
        },
    }
    assert sc.progress_text(st) == "beat 2, t 0.400 s, ejection, Newton 3, LV 101 mmHg, 88 mL"
    assert sc.progress_fraction(st, total_s=2.4) == 0.5
    assert sc.progress_fraction({"state": "running", "progress": {"load_fraction": 0.3}}) == 0.3


def test_a_requeued_job_shows_as_resuming_and_a_silent_service_as_reconnecting(core):
    sc = _mod(core, "service_client")
    note = "re-queued after a server restart (it was running at step 40); it resumes from its last checkpoint"
    queued = {"state": "queued", "attempts": 1, "note": note}
    assert sc.shown_state(queued) == "resuming"
    assert sc.progress_text(queued) == f"resuming: {note}"
    running = {"state": "running", "attempts": 1, "progress": {"beat": 1, "t": 0.3, "cycle_time": 0.3}}
    assert sc.shown_state(running) == "resuming" and sc.progress_text(running) == "beat 1, t 0.300 s"
    # a first attempt is what the service says; final states are never shown as resuming
    assert sc.shown_state({"state": "running", "attempts": 0}) == "running"
    assert sc.shown_state({"state": "succeeded", "attempts": 2}) == "succeeded"
    silent = {"state": "reconnecting", "note": "cannot reach http://127.0.0.1:1"}
    assert sc.shown_state(silent) == "reconnecting" and "does not answer" in sc.progress_text(silent)
    assert sc.progress_fraction(silent) == 0.0
