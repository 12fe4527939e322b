"""``tools/headless.py beat``: a heartbeat through the add-on's operators, as the panel runs it,
in its own process with its own loopback service (issue 22, "headless parity and progress").

The saved scene is reopened here and checked against the solution it holds: the shape keys are
the played beat's states (>= 20), the custom properties and the side files ``F.metrics.json`` /
``.csv`` hold the solver's per-beat EF and work for the LV and the RV. The log (stderr is a pipe,
not a terminal) gets one line when the time loop starts and one per beat. Ctrl-C cancels the job,
loads its converged part, saves and exits 130 without a traceback.

The default variants beat the coarse lv-ellipsoid (28 elements) shortened (heart rate 120,
dt 4 ms, one 0D pre-run beat); the ``benchmark`` ones run each template at coarse resolution
on the panel's own defaults (one beat).
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
SHORT = ["--heart-rate", "120", "--dt-ms", "4", "--prerun-beats", "1", "--state-every-ms", "20"]


def _command(*args: str) -> list[str]:
    return [sys.executable, str(ROOT / "tools" / "headless.py"), "beat", *args]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}


def _check_scene(blend: Path, chambers=("lv", "rv")) -> dict:
    """Reopen ``blend``: its preview's shape keys, custom properties and side files agree with the
    solution stored on it; returns the played beat's metrics."""
    from hermite_heart import document_blob

    bpy.ops.wm.open_mainfile(filepath=str(blend))
    preview = next(o for o in bpy.data.objects if o.get("hermite_kind") == "preview")
    meta = preview["hermite_beat"]
    keys = preview.data.shape_keys.key_blocks
    assert len(keys) - 1 == len(meta["times"]) >= 20
    solution = document_blob.decode(preview["hermite_solution"])
    played = solution["beat"]["beats"][meta["beat"]]["chambers"]
    side = json.loads(blend.with_name(blend.stem + ".metrics.json").read_text())
    rows = list(csv.DictReader(blend.with_name(blend.stem + ".metrics.csv").open()))
    for chamber in chambers:
        m = played[chamber]
        assert 0.0 < m["ef"] < 1.0 and m["work_kpa_ml"] > 0.0  # counter-clockwise loop: positive work
        assert preview[f"hermite_{chamber}_ef"] == pytest.approx(m["ef"], rel=1e-12)
        assert preview[f"hermite_{chamber}_work_kpa_ml"] == pytest.approx(m["work_kpa_ml"], rel=1e-12)
        row = next(r for r in side["beats"] if r["chamber"] == chamber and r["beat"] == meta["beat"] + 1)
        assert row["ef"] == m["ef"] and row["work_kpa_ml"] == m["work_kpa_ml"]
        line = next(r for r in rows if r["chamber"] == chamber and int(r["beat"]) == meta["beat"] + 1)
        assert float(line["ef"]) == pytest.approx(m["ef"], rel=1e-12)
    assert side["played_complete"] is True
    return played


def test_headless_beat_writes_shape_keys_and_lv_rv_metrics(addon, tmp_path):
    blend = tmp_path / "lv.blend"
    t0 = time.monotonic()
    res = subprocess.run(
        _command(
            "--template",
            "lv-ellipsoid",
            "--resolution",
            "coarse",
            "--beats",
            "1",
            *SHORT,
            "--out",
            str(blend),
        ),
        cwd=ROOT,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=1200,
    )
    wall = time.monotonic() - t0
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert "Traceback" not in res.stderr
    # a log gets plain lines: the start of the time loop and the end of the beat
    assert "beat 1/1 started" in res.stderr and "beat 1/1 done at t 0.500 s" in res.stderr
    assert "\r" not in res.stderr
    played = _check_scene(blend)
    assert played["lv"]["fe"] and not played["rv"]["fe"]  # the LV template: the RV is 0D
    print(f"\nheadless beat lv-ellipsoid coarse (short): {wall:.0f} s wall")


def test_ctrl_c_cancels_the_job_loads_its_converged_part_and_exits_130(addon, tmp_path):
    from hermite_heart import document_blob
    from hermite_heart.service_client import ServiceClient

    blend = tmp_path / "stopped.blend"
    proc = subprocess.Popen(
        _command(
            "--template",
            "lv-ellipsoid",
            "--resolution",
            "coarse",
            "--beats",
            "2",
            *SHORT,
            "--out",
            str(blend),
        ),
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        url = ""
        while not url and (line := proc.stdout.readline()):  # "... on http://127.0.0.1:PORT"
            url = line.rsplit(" on ", 1)[-1].strip() if " on http://" in line else ""
        job, seen = "", []
        while not job and (line := proc.stderr.readline()):  # "job <id>"
            seen.append(line)
            job = line.split()[1] if line.startswith("job ") else ""
        assert url and job, "".join(seen)[-3000:]
        client = ServiceClient(url)
        # Ctrl-C once a few states are sampled (every 20 ms): there is a converged part to load
        deadline = time.monotonic() + 600
        while (client.status(job).get("progress") or {}).get("t", 0.0) < 0.1:
            assert time.monotonic() < deadline and proc.poll() is None, "".join(seen)[-3000:]
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    stderr = "".join(seen) + stderr
    assert proc.returncode == 130, stdout[-2000:] + stderr[-3000:]
    assert "Traceback" not in stderr and "cancelling the job" in stderr
    assert ": cancelled" in stderr and "loaded its converged part" in stdout + stderr
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    preview = next(o for o in bpy.data.objects if o.get("hermite_kind") == "preview")
    solution = document_blob.decode(preview["hermite_solution"])
    assert solution["outcome"] == "cancelled"
    meta = preview["hermite_beat"]
    assert meta["complete"] is False and len(preview.data.shape_keys.key_blocks) == 1 + len(meta["times"])
    side = json.loads(blend.with_name(blend.stem + ".metrics.json").read_text())
    assert side["outcome"] == "cancelled" and side["played_complete"] is False


@pytest.mark.benchmark
@pytest.mark.parametrize("template", ["lv-ellipsoid", "biventricular", "four-chamber"])
def test_headless_beat_of_each_template_at_coarse_on_the_panel_defaults(addon, tmp_path, template):
    blend = tmp_path / f"{template}.blend"
    t0 = time.monotonic()
    res = subprocess.run(
        _command("--template", template, "--resolution", "coarse", "--beats", "1", "--out", str(blend)),
        cwd=ROOT,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=4 * 3600,
    )
    wall = time.monotonic() - t0
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    played = _check_scene(blend)
    fe = {c for c, m in played.items() if m.get("fe")}
    assert fe == {"lv"} if template == "lv-ellipsoid" else fe >= {"lv", "rv"}
    if template == "four-chamber":
        assert fe == {"lv", "rv", "la", "ra"}
    print(f"\nheadless beat {template} coarse (panel defaults, 1 beat): {wall:.0f} s wall")
