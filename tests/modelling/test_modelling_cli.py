"""``hermite-heart model …`` end to end on files (meshio surfaces, control-mesh documents)."""

from __future__ import annotations

import meshio
import numpy as np
import pytest
from test_modelling_core import _ellipsoid_distance, _ellipsoid_mesh

from shared.documents import document_files
from shared.modelling.surface_fit import surface_samples
from shared.subdivision import ControlMesh
from shared.subdivision.derive import derive
from shared.templates import control_meshes as cm
from shared.templates import template_control_mesh
from solver_service.cli import main


def test_wall_from_an_obj_quad_surface_then_regularise(tmp_path, capsys):
    s = cm.cube_sphere(2, radius=10.0)
    obj = tmp_path / "sphere.obj"
    meshio.write(obj, meshio.Mesh(s.nodes, [("quad", s.quads[:, [0, 1, 3, 2]])]))
    out = tmp_path / "wall.json"
    assert main(["model", "wall", str(obj), "--thickness", "2", "--layers", "2", "--out", str(out)]) == 0
    wall = ControlMesh.from_dict(document_files.load(out))
    assert wall.n_elements == 2 * s.quads.shape[0]
    assert "0 inverted" in capsys.readouterr().out
    out2 = tmp_path / "reg.json"
    assert main(["model", "regularise", str(out), "--sweeps", "3", "--out", str(out2)]) == 0
    assert "regularised" in capsys.readouterr().out


def test_fit_an_lv_to_an_stl_from_the_command_line(tmp_path, capsys):
    control = tmp_path / "lv.json"
    document_files.save(template_control_mesh("lv-ellipsoid").to_dict(), control)
    V, T = _ellipsoid_mesh(8.5, 19.0, noise=0.1)
    stl = tmp_path / "seg.stl"
    meshio.write(stl, meshio.Mesh(V, [("triangle", T)]))
    out = tmp_path / "fitted.json"
    args = [
        "model",
        "fit",
        str(control),
        "--face-set",
        "endocardium",
        "--target",
        str(stl),
        "--iterations",
        "3",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "iteration 0: RMS" in text and "iteration 3: RMS" in text
    mesh, _ = derive(ControlMesh.from_dict(document_files.load(out)))
    d = _ellipsoid_distance(surface_samples(mesh, "endocardium", 6), 8.5, 19.0)
    assert np.sqrt(np.mean(d**2)) < 0.2 and d.max() < 0.5


def test_bad_inputs_end_in_one_line(tmp_path, capsys):
    tri = tmp_path / "tri.obj"
    meshio.write(tri, meshio.Mesh(np.eye(3), [("triangle", np.array([[0, 1, 2]]))]))
    assert main(["model", "wall", str(tri), "--thickness", "1", "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert "needs a quad surface" in err and "Traceback" not in err
    assert (
        main(
            [
                "model",
                "wall",
                str(tmp_path / "none.obj"),
                "--thickness",
                "1",
                "--out",
                str(tmp_path / "x.json"),
            ]
        )
        == 2
    )
    assert "no such file" in capsys.readouterr().err
    control = tmp_path / "lv.json"
    document_files.save(template_control_mesh("lv-ellipsoid").to_dict(), control)
    assert (
        main(
            [
                "model",
                "grow",
                str(control),
                "--face-set",
                "nope",
                "--thickness",
                "1",
                "--out",
                str(tmp_path / "y.json"),
            ]
        )
        == 2
    )
    assert "unknown face set 'nope'" in capsys.readouterr().err

    V, T = _ellipsoid_mesh(8.5, 19.0, nu=12, nv=24)
    stl = tmp_path / "seg.stl"
    meshio.write(stl, meshio.Mesh(V, [("triangle", T)]))
    args = ["model", "fit", str(control), "--face-set", "endocardium", "--face-set", "epicardium"]
    assert main([*args, "--target", str(stl), "--out", str(tmp_path / "z.json")]) == 2
    err = capsys.readouterr().err
    assert "give one --target per --face-set (got 2 face sets, 1 targets)" in err and "Traceback" not in err


pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
