"""Issue 22, "work is never lost", in the bpy wheel against a real service (uvicorn, SQLite, the
process pool and the real solver; ``tests/service/service_process.py``):

* a cancelled beat loads its converged part (the unfinished beat, marked stopped) and the shape
  key at its last frame holds the solver's last converged state (evaluated independently of the
  add-on's sampler, with ``shared.numerics.tessellation``);
* Simulate on an object whose job still runs follows that job instead of submitting another;
* after the service is killed and restarted mid-beat, the follower reports ``reconnecting``,
  then ``resuming`` (never ``failed``), and the blocking Simulate loads the finished beat.

The beat is the e2e suite's short one (a 4 x 2 x 1 human LV, heart rate 120, dt 4 ms).
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))
from service_process import ServiceProcess  # noqa: E402

pytestmark = pytest.mark.slow


def _beat_scene(addon, url: str, beats: int = 1):
    """A fresh scene with the short heartbeat set on the Simulate panel; returns the cage."""
    bpy.ops.wm.read_homefile(use_empty=True)
    prefs = addon.preferences.get(bpy.context)
    prefs.service_url, prefs.timeout_s = url, 120.0
    s = bpy.context.scene.hermite_heart
    s.circumferential, s.longitudinal, s.transmural, s.template_size, s.resolution = 4, 2, 1, "human", 3
    assert bpy.ops.heart.new_template(template="lv-ellipsoid") == {"FINISHED"}
    cage = bpy.context.active_object
    assert bpy.ops.heart.derive() == {"FINISHED"}
    s.protocol, s.heart_rate, s.beats, s.dt_ms, s.prerun_beats, s.state_every_ms = (
        "heartbeat",
        120.0,
        beats,
        4.0,
        1,
        20.0,
    )
    bpy.context.view_layer.objects.active = cage
    return cage


def _wait_for(client, job: str, predicate, timeout_s: float = 240.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        st = client.status(job)
        if predicate(st):
            return st
        assert st["state"] in ("queued", "running"), st
        time.sleep(0.2)
    raise AssertionError(f"job {job} did not get there in {timeout_s} s: {st}")


def _evaluated(obj, frame):
    bpy.context.scene.frame_set(frame)
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    co = np.empty(3 * len(mesh.vertices), dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return co.reshape(-1, 3)


def test_a_cancelled_beat_loads_its_converged_part_and_simulate_reattaches(addon, tmp_path):
    import httpx
    from hermite_heart import display, document_blob
    from hermite_heart.service_client import ServiceClient
    from hermite_heart.shared.documents.solution_document import SolutionDocument
    from hermite_heart.shared.numerics.tessellation import tessellate
    from hermite_heart.sim_operators import JOB_PROP

    svc = ServiceProcess(tmp_path / "data", workers=1).start()
    try:
        cage = _beat_scene(addon, svc.url, beats=2)
        s = bpy.context.scene.hermite_heart
        assert bpy.ops.heart.simulate(wait=False) == {"FINISHED"}, s.job_message
        job = s.job_id
        assert cage[JOB_PROP] == job
        client = ServiceClient(svc.url)
        _wait_for(client, job, lambda st: (st.get("progress") or {}).get("t", 0) > 0.1)

        # Simulate again while it runs: the same job is followed, no second one is queued
        assert bpy.ops.heart.simulate(wait=False) == {"FINISHED"}
        assert s.job_id == job and "already running" in s.job_message
        listed = httpx.get(f"{svc.url}/v1/simulations", timeout=10).json()
        items = listed["items"] if isinstance(listed, dict) else listed
        assert [j["id"] for j in items] == [job]

        client.cancel(job)
        final = client.wait(job, timeout_s=120)
        assert final["state"] == "cancelled"
        assert bpy.ops.heart.load_job() == {"FINISHED"}
        assert "loaded its converged part" in s.job_message and s.job_state == "cancelled"
    finally:
        svc.stop()

    preview = bpy.data.objects[f"{cage.name}.preview"]
    sol = SolutionDocument.from_dict(document_blob.decode(preview["hermite_solution"]))
    assert sol.outcome == "cancelled" and len(sol.beat["beats"]) < 2
    meta = preview["hermite_beat"]
    assert meta["complete"] is False and meta["beat"] == len(sol.beat["beats"])
    # the played beat runs to the last converged state, and each state has its shape key
    times = np.asarray(meta["times"])
    assert times[-1] == pytest.approx(sol.time[-1]) and times.size >= 3
    keys = preview.data.shape_keys.key_blocks
    assert len(keys) == 1 + times.size
    doc = display.preview_document(preview)
    solved = doc if sol.mesh_digest == doc.digest() else None
    if solved is None:  # the beat's fibres were added to the document it was solved on
        from hermite_heart.request_builder import with_beat_fibres

        solved = with_beat_fibres(doc, s.helix_endo, s.helix_epi)
    assert solved.digest() == sol.mesh_digest
    tess = tessellate(solved.element_values(), solved.elements, resolution=int(preview["hermite_resolution"]))
    want = tess.positions(solved.element_values(sol.parameters[-1]))
    got = _evaluated(preview, meta["frame_start"] + meta["frame_step"] * (times.size - 1))
    np.testing.assert_allclose(got, want, rtol=0, atol=8 * np.finfo(np.float32).eps * np.abs(want).max())


def _kill_and_restart_mid_beat(svc, checkpoint_dir: Path, log: list) -> None:
    """Once a checkpoint of the time loop exists: SIGKILL the service, wait, start it again."""
    from shared.documents.document_files import loads_npz
    from shared.documents.solution_document import SolutionDocument

    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:
        for path in checkpoint_dir.glob("*.npz"):
            try:
                partial = SolutionDocument.from_dict(loads_npz(path.read_bytes()))
            except Exception:  # read while replaced: try again
                continue
            if partial.beat and partial.beat.get("resume") and partial.beat["resume"]["step"] >= 5:
                svc.kill(signal.SIGKILL)
                log.append("killed")
                time.sleep(2.0)  # the client sees a silent service for a while
                svc.start()
                log.append("restarted")
                return
        time.sleep(0.05)
    log.append("no checkpoint")


def test_after_a_service_restart_the_job_shows_resuming_and_its_beat_loads(addon, tmp_path):
    from hermite_heart.service_client import JobFollower, ServiceClient, progress_text, shown_state
    from hermite_heart.sim_operators import request_for

    data = tmp_path / "data"
    svc = ServiceProcess(data, workers=1, env={"HERMITE_HEART_CHECKPOINT_S": "0.25"}).start()
    try:
        # the panel's follower (the modal Simulate): statuses, then the result
        cage = _beat_scene(addon, svc.url)
        request = request_for(bpy.context, cage)
        follower = JobFollower(ServiceClient(svc.url), request, poll_s=0.1)
        follower.start()
        log: list[str] = []
        _kill_and_restart_mid_beat(svc, data / "checkpoints", log)
        assert log == ["killed", "restarted"], log
        follower.join(300)
        messages = []
        while not follower.messages.empty():
            messages.append(follower.messages.get())
        shown = [shown_state(m) for kind, m in messages if kind == "status"]
        assert "reconnecting" in shown and "resuming" in shown and "failed" not in shown
        assert shown.index("reconnecting") < shown.index("resuming")
        resuming = next(m for kind, m in messages if kind == "status" and shown_state(m) == "resuming")
        assert progress_text(resuming).startswith("resuming") or "beat" in progress_text(resuming)
        assert messages[-1][0] == "result" and messages[-1][1]["outcome"] == "converged"

        # the blocking Simulate (scripts, --background) rides out the same restart
        s = bpy.context.scene.hermite_heart
        s.heart_rate = 110.0  # another request: a new job, not the finished one reused
        log.clear()
        killer = threading.Thread(target=_kill_and_restart_mid_beat, args=(svc, data / "checkpoints", log))
        for old in (data / "checkpoints").glob("*.npz"):
            old.unlink()
        killer.start()
        assert bpy.ops.heart.simulate() == {"FINISHED"}, s.job_message
        killer.join(60)
        assert log == ["killed", "restarted"], log
        assert s.job_state == "succeeded" and s.job_message == "loaded"
        assert ServiceClient(svc.url).status(s.job_id)["attempts"] >= 1
        preview = bpy.data.objects[f"{cage.name}.preview"]
        assert preview["hermite_beat"]["complete"] is True
    finally:
        svc.stop()
