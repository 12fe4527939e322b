"""End to end against a real solver service on a free loopback port (no mocks).

The headless script runs as its own process (``python tools/headless.py ...``, the bpy-wheel
path), submits a passive inflation and saves a .blend; the test reopens it and checks that each
shape key holds the solver's state at its frame, evaluated independently of the add-on's
sampler (``shared.numerics.tessellation``), to float32 precision.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = Path(__file__).resolve().parents[2]
MESH = {"circumferential": 8, "longitudinal": 3, "transmural": 1}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    port = _free_port()
    data = tmp_path_factory.mktemp("service")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "solver_service",
            "serve",
            "--port",
            str(port),
            "--data-dir",
            str(data),
            "--workers",
            "1",
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            urllib.request.urlopen(url + "/healthz", timeout=1).read()
            break
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                pytest.fail(f"service did not start: {proc.stdout.read().decode()[-2000:]}")
            time.sleep(0.2)
    yield url
    proc.terminate()
    proc.wait(10)


def _headless(*args: str) -> str:
    res = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "headless.py"), *args],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return res.stdout


def _evaluated(obj, frame):
    bpy.context.scene.frame_set(frame)
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    co = np.empty(3 * len(mesh.vertices), dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return co.reshape(-1, 3)


def test_headless_script_runs_the_whole_path(addon, service, tmp_path):
    from hermite_heart import display, document_blob
    from hermite_heart.shared.documents.solution_document import SolutionDocument
    from hermite_heart.shared.numerics.tessellation import tessellate

    blend = tmp_path / "lv.blend"
    _headless("template", "lv-ellipsoid", "--out", str(blend), *(f"--{k}={v}" for k, v in MESH.items()))
    out = _headless(
        "run",
        str(blend),
        "--url",
        service,
        "--pressure",
        "1.0",
        "--steps",
        "2",
        "--frame-step",
        "4",
        "--out",
        str(tmp_path / "beat.blend"),
    )
    assert "succeeded" in out
    doc_path = tmp_path / "exported.json"
    _headless("export", str(tmp_path / "beat.blend"), "--out", str(doc_path))
    derived_path = tmp_path / "derived.npz"
    _headless("export", str(tmp_path / "beat.blend"), "--derived", "--out", str(derived_path))
    from shared.documents import document_files
    from shared.documents.mesh_document import MeshDocument
    from shared.subdivision.control_mesh import ControlMesh

    ControlMesh.from_dict(document_files.load(doc_path))
    derived = MeshDocument.from_dict(document_files.load(derived_path))

    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "beat.blend"))
    previews = [o for o in bpy.data.objects if o.get("hermite_kind") == "preview"]
    assert len(previews) == 1
    preview = previews[0]
    sol = SolutionDocument.from_dict(document_blob.decode(preview["hermite_solution"]))
    assert sol.converged and sol.n_steps == 2
    doc = display.preview_document(preview)
    assert sol.mesh_digest == doc.digest() == derived.digest()
    keys = preview.data.shape_keys.key_blocks
    assert [k.name for k in keys] == ["Basis", "state_0000", "state_0001", "state_0002"]
    tess = tessellate(doc.element_values(), doc.elements, resolution=int(preview["hermite_resolution"]))
    states = [doc.parameters, *sol.parameters]
    for i, par in enumerate(states):
        want = tess.positions(doc.element_values(par))
        got = _evaluated(preview, 1 + 4 * i)
        np.testing.assert_allclose(got, want, rtol=0, atol=8 * np.finfo(np.float32).eps * np.abs(want).max())
    # The deformation is real: the inflated cavity is larger than the reference.
    assert sol.cavity_volumes["lv"][-1] > sol.reference_cavity_volumes["lv"] * 1.05
    assert any(img.name.startswith("PV ") for img in bpy.data.images)


def test_simulate_and_load_result_operators_in_process(addon, service, tmp_path):
    from hermite_heart import document_blob

    prefs = bpy.context.preferences.addons[addon.__name__].preferences
    prefs.service_url = service
    s = bpy.context.scene.hermite_heart
    s.circumferential, s.longitudinal, s.transmural = MESH.values()
    s.pressure_kpa, s.steps, s.frame_step, s.resolution = 1.0, 2, 4, 4
    assert bpy.ops.heart.new_template(template="lv-ellipsoid") == {"FINISHED"}
    cage = bpy.context.active_object
    assert bpy.ops.heart.derive() == {"FINISHED"}
    # Same mesh and request as the headless test: the service reuses that finished result.
    # INVOKE_DEFAULT (the UI's call) has no window headless and runs the blocking path.
    assert bpy.ops.heart.simulate("INVOKE_DEFAULT") == {"FINISHED"}
    assert s.job_state == "succeeded"
    preview = bpy.data.objects[f"{cage.name}.preview"]
    keyed = np.stack([_evaluated(preview, f) for f in (1, 5, 9)])

    # Load the same solution from a file onto a fresh preview: identical shape keys.
    path = tmp_path / "solution.npz"
    path.write_bytes(__import__("base64").b64decode(preview["hermite_solution"]))
    assert document_blob.decode(preview["hermite_solution"])["outcome"] == "converged"
    bpy.data.objects.remove(preview)
    bpy.context.view_layer.objects.active = cage
    assert bpy.ops.heart.load_result(filepath=str(path)) == {"FINISHED"}
    again = bpy.data.objects[f"{cage.name}.preview"]
    np.testing.assert_array_equal(np.stack([_evaluated(again, f) for f in (1, 5, 9)]), keyed)


def test_bad_request_is_reported_with_its_field(addon, service):
    from hermite_heart.service_client import ServiceClient, ServiceError

    client = ServiceClient(service)
    with pytest.raises(ServiceError, match="HTTP 422") as info:
        client.submit(
            {
                "format": "hermite-heart-simulation-request",
                "version": 1,
                "mesh_id": "nope",
                "materials": [{"model": "rubber"}],
            }
        )
    assert "materials[0].model" in str(info.value) or "mesh_id" in str(info.value)


def test_follower_thread_reports_and_cancels(addon, service):
    from hermite_heart import request_builder
    from hermite_heart.service_client import JobFollower, ServiceClient
    from hermite_heart.shared.templates import lv_ellipsoid

    # A long ramp (40 steps) so that the cancel lands while it runs.
    request = request_builder.passive_inflation(lv_ellipsoid(**MESH), 3.0, 40)
    follower = JobFollower(ServiceClient(service), request, poll_s=0.1)
    follower.start()
    first = follower.messages.get(timeout=30)
    assert first[0] == "status" and first[1]["state"] in ("queued", "running")
    follower.cancel()
    follower.join(120)
    last = None
    while not follower.messages.empty():
        last = follower.messages.get()
    # the steps converged before the cancel are kept: they come back to load ("partial"), or,
    # when none had converged, the reason alone ("error")
    assert last is not None and last[0] in ("partial", "error")
    if last[0] == "partial":
        solution, text = last[1]
        assert solution["outcome"] == "cancelled" and len(solution["parameters"]) >= 1 and "cancelled" in text
    else:
        assert "cancelled" in last[1]


def test_remote_url_needs_online_access(addon):
    from hermite_heart.service_client import ServiceClient, ServiceError, is_loopback

    assert (
        is_loopback("http://127.0.0.1:8000")
        and is_loopback("http://localhost:1")
        and is_loopback("http://[::1]:5")
    )
    assert not is_loopback("http://10.0.0.5:8000")
    with pytest.raises(ServiceError, match="online access is off"):
        ServiceClient("http://solver.example.org", online_access=False)
    ServiceClient("http://127.0.0.1:8000", online_access=False)  # loopback is always allowed


@pytest.mark.parametrize("separator", [[], ["--"]], ids=["python", "blender-style --"])
def test_headless_reports_bad_input_in_one_line(tmp_path, separator):
    # ``blender --background --python tools/headless.py -- CMD`` leaves Blender's own options
    # before "--" in sys.argv; the script reads only what follows it.
    missing = tmp_path / "missing.blend"
    res = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools" / "headless.py"),
            *separator,
            "export",
            str(missing),
            "--out",
            str(tmp_path / "x.json"),
        ],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode != 0
    assert f"error: no such .blend file: {missing}" in res.stderr
