"""The CLI on real files: template -> info -> export, and one-line errors on bad input."""

import json
import subprocess
import sys

import meshio
import pytest

from shared.templates.lv_ellipsoid import exact_cavity_volume


def cli(*args, check=True):
    proc = subprocess.run(
        [sys.executable, "-m", "solver_service", *args], capture_output=True, text=True, timeout=120
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}")
    return proc


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_template_info_reports_lv_cavity_within_0p1_percent(tmp_path, suffix):
    out = tmp_path / f"lv{suffix}"
    cli("template", "lv-ellipsoid", "--out", str(out))
    info = json.loads(cli("info", str(out), "--json").stdout)
    for key in (
        "nodes",
        "elements",
        "extraordinary_nodes",
        "wall_volume_mm3",
        "cavity_volumes_mm3",
        "min_jacobian",
    ):
        assert key in info
    cav = info["cavity_volumes_mm3"]["endocardium"]
    assert abs(cav / 2492.1 - 1) < 1e-3
    assert abs(cav / exact_cavity_volume() - 1) < 1e-3
    assert info["min_jacobian"] > 0


def test_info_on_a_control_mesh_reports_the_mesh_it_derives_to(tmp_path):
    # what `template --control` and `model ...` write: info derives it instead of refusing the format
    control, derived = tmp_path / "c.json", tmp_path / "d.json"
    cli("template", "lv-ellipsoid", "--control", "--out", str(control))
    cli("derive", str(control), "--out", str(derived))
    a = json.loads(cli("info", str(control), "--json").stdout)
    b = json.loads(cli("info", str(derived), "--json").stdout)
    assert a["control_mesh"]["hexahedra"] == b["elements"] and a["control_mesh"]["inverted"] == []
    assert a["cavity_volumes_mm3"] == pytest.approx(b["cavity_volumes_mm3"], rel=1e-12)
    assert "derived here" in cli("info", str(control)).stdout


def test_info_reports_folds_on_faces_and_edges_that_gauss_points_miss(tmp_path, capsys):
    # The idealised four-chamber heart passes at every Gauss point, but where the RV sheet's
    # insertion lines end on the LV (two septal elements at the bottom, two at the top of the RA's)
    # the wall element's corner lies on a straight surface line: two nodal derivatives collinear,
    # and det J dips just below 0 along the edge beside that corner (-0.003 scaled). In-process
    # (solver_service.cli.main): two subprocesses would cost 10 s.
    from solver_service.cli import main

    control = tmp_path / "c.json"
    assert main(["template", "four-chamber", "--control", "--out", str(control)]) == 0
    capsys.readouterr()
    assert main(["info", str(control), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["inverted_elements"] == [] and info["control_mesh"]["min_scaled_jacobian"] > 0.2
    assert info["boundary_folded_elements"] == [0, 4, 259, 263]
    assert -0.01 < info["boundary_min_scaled_jacobian"] < 0
    assert main(["info", str(control)]) == 0
    assert "on faces and edges" in capsys.readouterr().out


def test_template_options_and_export(tmp_path):
    out = tmp_path / "s.npz"
    cli(
        "template",
        "sphere-shell",
        "--out",
        str(out),
        "-o",
        "inner=5",
        "-o",
        "octant=true",
        "--circumferential",
        "4",
    )
    text = cli("info", str(out)).stdout
    assert "wall volume" in text
    vtu = tmp_path / "s.vtu"
    cli("export", str(out), "--out", str(vtu), "--resolution", "2")
    mesh = meshio.read(vtu)
    assert mesh.cells_dict["hexahedron"].shape[0] == 4 * 4 * 1 * 8
    assert "displacement" in mesh.point_data


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["template", "no-such", "--out", "x.json"], "unknown template"),
        (["template", "beam", "--out", "x.json", "-o", "wings=2"], "no option"),
        (["template", "beam", "--out", "x.txt"], "unknown suffix"),
        (["info", "does-not-exist.json"], "no such file"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path, args, message):
    proc = cli(*args, check=False)
    assert proc.returncode == 2
    assert message in proc.stderr and "Traceback" not in proc.stderr


def test_malformed_document_names_the_field(tmp_path):
    out = tmp_path / "lv.json"
    cli("template", "lv-ellipsoid", "--out", str(out))
    data = json.loads(out.read_text())
    data["elements"][2][3] = 99999
    out.write_text(json.dumps(data))
    proc = cli("info", str(out), check=False)
    assert proc.returncode == 2
    assert "elements[2][3]" in proc.stderr
