"""The CLI round: anatomy target -> template --anatomy human -> info --against (real files)."""

from __future__ import annotations

import json
import subprocess
import sys

import meshio
import numpy as np
import pytest


def cli(*args, check=True):
    proc = subprocess.run(
        [sys.executable, "-m", "solver_service", *args], capture_output=True, text=True, timeout=300
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}")
    return proc


@pytest.mark.slow
def test_target_template_and_info_against(tmp_path):
    pytest.importorskip("scaffoldmaker")
    target = tmp_path / "human.npz"
    out = cli("anatomy", "target", "--out", str(target), "--stl-dir", str(tmp_path / "stl")).stdout
    assert "LV cavity 146.0 mL" in out
    stl = meshio.read(tmp_path / "stl" / "rv_endocardium.stl")
    assert stl.cells[0].type == "triangle" and stl.points[:, 0].min() > 20.0
    mesh, control = tmp_path / "bv.json", tmp_path / "bv_control.json"
    assert (
        "human anatomy" in cli("template", "biventricular", "--anatomy", "human", "--out", str(mesh)).stdout
    )
    cli("template", "biventricular", "--anatomy", "human", "--control", "--out", str(control))
    text = cli("info", str(control), "--against", str(target)).stdout
    for name in ("lv_endocardium", "rv_endocardium", "epicardium"):
        assert name in text
    assert "target lv cavity 146.0 mL" in text
    info = json.loads(cli("info", str(mesh), "--json", "--against", str(target)).stdout)
    d = info["against"]["surfaces"]
    assert set(d) == {"lv_endocardium", "rv_endocardium", "epicardium"}
    for v in d.values():  # the goal at human size
        assert v["rms"] <= 1.0 and v["max"] <= 3.0
    lv = info["cavity_volumes_mm3"]["lv_endocardium"] / 1000.0
    assert abs(lv - 146.0) < 0.02 * 146.0
    # the control mesh and its derived mesh measure the same
    d2 = json.loads(cli("info", str(control), "--json", "--against", str(target)).stdout)["against"][
        "surfaces"
    ]
    for name in d:
        assert np.isclose(d[name]["rms"], d2[name]["rms"], rtol=1e-9)


def test_bad_input_is_one_line(tmp_path):
    p = cli("template", "lv-ellipsoid", "--anatomy", "human", "--out", str(tmp_path / "x.json"), check=False)
    assert p.returncode == 2 and "has none" in p.stderr and "Traceback" not in p.stderr
    p = cli(
        "template",
        "biventricular",
        "--anatomy",
        "human",
        "-o",
        "k=5",
        "--out",
        str(tmp_path / "x.json"),
        check=False,
    )
    assert p.returncode == 2 and "fixed resolution" in p.stderr
    bad = tmp_path / "t.json"
    bad.write_text(json.dumps({"format": "hermite-heart-surface-target", "version": 1, "vertices": {}}))
    cli("template", "biventricular", "--anatomy", "human", "--out", str(tmp_path / "bv.json"))
    p = cli("info", str(tmp_path / "bv.json"), "--against", str(bad), check=False)
    assert p.returncode == 2 and "vertices" in p.stderr and "Traceback" not in p.stderr
    p = cli("anatomy", "target", "--lv-edv", "5", "--out", str(tmp_path / "t.npz"), check=False)
    assert p.returncode == 2 and "--lv-edv" in p.stderr
