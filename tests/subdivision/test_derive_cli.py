"""``hermite-heart derive`` and ``hermite-heart subdivide`` on real files."""

import json

import numpy as np
import pytest

from shared.documents import document_files
from shared.documents.mesh_document import MeshDocument
from shared.subdivision import ControlMesh
from shared.templates import control_meshes as cm
from solver_service.cli import main


@pytest.fixture()
def lv_control_file(tmp_path, capsys):
    path = tmp_path / "lv-control.json"
    assert main(["template", "lv-ellipsoid", "--control", "--out", str(path)]) == 0
    capsys.readouterr()
    return path


def test_derive_writes_the_mesh_and_prints_the_report(lv_control_file, tmp_path, capsys):
    out = tmp_path / "lv.npz"
    assert main(["derive", str(lv_control_file), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "scaled Jacobian" in text and "G1 mismatch, extraordinary edges" in text
    doc = MeshDocument.from_dict(document_files.load(out))
    control = ControlMesh.from_dict(document_files.load(lv_control_file))
    np.testing.assert_array_equal(doc.elements, control.hexes)
    assert doc.metadata["control_digest"] == control.digest()
    assert doc.extraordinary_nodes.size == 8


def test_derive_json_report(lv_control_file, tmp_path, capsys):
    assert (
        main(
            [
                "derive",
                str(lv_control_file),
                "--out",
                str(tmp_path / "lv.json"),
                "--json",
                "--levels",
                "3",
                "--cross-derivatives",
                "zero",
            ]
        )
        == 0
    )
    report = json.loads(capsys.readouterr().out)
    assert report["levels"] == 3 and report["scheme"] == "layered"
    assert report["inverted"] == [] and report["g1_mismatch_deg"]["ordinary"]["max"] < 1e-6
    assert set(report["timings_s"]) >= {"subdivide", "fit", "reconcile", "quality"}


def test_subdivide_writes_a_finer_control_mesh(lv_control_file, tmp_path, capsys):
    out = tmp_path / "fine.npz"
    assert main(["subdivide", str(lv_control_file), "--levels", "1", "--out", str(out)]) == 0
    fine = ControlMesh.from_dict(document_files.load(out))
    coarse = ControlMesh.from_dict(document_files.load(lv_control_file))
    assert fine.n_elements == 8 * coarse.n_elements
    np.testing.assert_array_equal(fine.nodes[: coarse.n_nodes], coarse.nodes)
    assert "subdivided" in capsys.readouterr().out


def test_bad_inputs_are_one_line_errors(tmp_path, capsys):
    quads = tmp_path / "sphere.json"
    document_files.save(cm.cube_sphere(2).to_dict(), quads)
    assert main(["derive", str(quads), "--out", str(tmp_path / "x.json")]) == 2
    assert "hex control mesh" in capsys.readouterr().err
    assert main(["derive", str(tmp_path / "missing.json"), "--out", str(tmp_path / "x.json")]) == 2
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "hermite-heart-control-mesh", "version": 1, "nodes": [[0, 0, 0]]}))
    assert main(["subdivide", str(bad), "--levels", "1", "--out", str(tmp_path / "y.json")]) == 2
    assert "exactly one of 'hexes' and 'quads'" in capsys.readouterr().err
    assert main(["derive", str(bad), "--out", str(tmp_path / "x.json"), "--levels", "1"]) == 2
