"""tools/headless.py ends bad input in one line (issue 13), never a Python traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("bpy")
ROOT = Path(__file__).resolve().parents[2]


def _headless(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "tools" / "headless.py"), *args],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})},
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_export_derived_before_derive_and_a_missing_fixed_face_set(tmp_path):
    blend = tmp_path / "s.blend"
    assert _headless("template", "sphere-shell", "--out", str(blend)).returncode == 0
    res = _headless("export", str(blend), "--derived", "--out", str(tmp_path / "d.json"))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: export:") and "derive" in err[0].lower()
    # a sphere shell has no valve plane (the default fixed set) and no 'base': run names what is
    # missing in one line (the service is never reached: the request is validated in the add-on)
    res = _headless("run", str(blend), "--url", "http://127.0.0.1:9")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert "no valve-plane face set (base or av_plane)" in last and last.startswith("error: run:")
    res = _headless("run", str(blend), "--url", "http://127.0.0.1:9", "--fixed-face-set", "base")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert "face set 'base' to fix is missing" in last and last.startswith("error: run:")


def test_a_headless_run_leaves_no_staged_addon_behind(tmp_path):
    # Each run stages the add-on in a temporary folder; it must go when the process ends, or the
    # folders pile up (161 of them after a day of test runs on the development machine).
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    res = _headless("template", "sphere-shell", "--out", str(tmp_path / "s.blend"), env={"TMPDIR": str(tmp)})
    assert res.returncode == 0, res.stderr[-2000:]
    assert not list(tmp.glob("hermite-heart-addon-*"))


def test_modelling_commands_run_headless(tmp_path):
    """issue 15: the modelling operators from tools/headless.py on a saved scene."""
    blend = tmp_path / "lv.blend"
    assert _headless("template", "lv-ellipsoid", "--out", str(blend)).returncode == 0
    for cmd in (["regularise", "--sweeps", "2"], ["quality", "--worst", "2"], ["update-hexes"]):
        res = _headless(cmd[0], str(blend), *cmd[1:])
        assert res.returncode == 0, res.stderr[-2000:]
    res = _headless("fit", str(blend), "--target", "nope")
    assert res.returncode == 2 and "target 'nope': no such mesh object" in res.stderr
    assert "Traceback" not in res.stderr
