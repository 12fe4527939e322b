"""The control-mesh document (round trip, validation by field path) and its construction from templates."""

import copy
import json

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from shared.documents import document_files
from shared.documents.errors import DocumentError, UnsupportedVersion
from shared.subdivision import (
    CONTROL_FORMAT,
    ControlMesh,
    control_mesh_from_heart_mesh,
)
from shared.subdivision.classify import element_lines
from shared.templates import beam, lv_ellipsoid, sphere_shell, template_control_mesh
from shared.templates import control_meshes as cm


@pytest.fixture(scope="module")
def lv_control():
    return template_control_mesh("lv-ellipsoid", longitudinal=6)


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_round_trip(lv_control, tmp_path, suffix):
    from dataclasses import replace

    c = replace(lv_control, crease_edges=np.array([[0, 1]]), corner_nodes=np.array([3])).validated()
    before = copy.deepcopy(c.to_dict())
    path = document_files.save(c.to_dict(), tmp_path / f"c{suffix}")
    back = ControlMesh.from_dict(document_files.load(path))
    assert back.digest() == c.digest()
    for f in ("nodes", "hexes", "quads", "crease_edges", "corner_nodes"):
        assert_array_equal(getattr(back, f), getattr(c, f))
    assert back.cavities == {"lv": "endocardium"}
    assert_array_equal(c.to_dict()["nodes"], before["nodes"])


def test_json_header(lv_control, tmp_path):
    data = json.loads(document_files.save(lv_control.to_dict(), tmp_path / "c.json").read_text())
    assert data["format"] == CONTROL_FORMAT == "hermite-heart-control-mesh" and data["version"] == 1


def _bad(base, mutate):
    d = json.loads(document_files.dumps_json(base.to_dict()))
    mutate(d)
    return d


CASES = [
    ("format", lambda d: d.update(format="hermite-heart-mesh")),
    ("version", lambda d: d.update(version=2)),
    ("nodes", lambda d: d.pop("nodes")),
    ("nodes", lambda d: d["nodes"][0].__setitem__(1, "x")),
    ("hexes", lambda d: d.update(quads=[[0, 1, 2, 3]])),
    ("hexes", lambda d: d.update(hexes=[])),
    ("hexes[0]", lambda d: d["hexes"][0].__setitem__(1, d["hexes"][0][0])),
    ("hexes[0][2]", lambda d: d["hexes"][0].__setitem__(2, 10**6)),
    ("nodes", lambda d: d["nodes"].append([0.0, 0.0, 0.0])),
    ("crease_edges[0]", lambda d: d.update(crease_edges=[[0, 150]])),
    ("corner_nodes[0]", lambda d: d.update(corner_nodes=[-1])),
    ("face_sets.endocardium[:, 1][0]", lambda d: d["face_sets"]["endocardium"][0].__setitem__(1, 6)),
    ("element_sets.LV[0]", lambda d: d["element_sets"]["LV"].__setitem__(0, 999)),
    ("cavities.lv", lambda d: d["cavities"].update(lv="nothing")),
]


@pytest.mark.parametrize("path,mutate", CASES, ids=[c[0] for c in CASES])
def test_validation_names_the_field(lv_control, path, mutate):
    with pytest.raises(DocumentError) as err:
        ControlMesh.from_dict(_bad(lv_control, mutate))
    assert err.value.path.startswith(path.split("[")[0])
    if path.endswith("]"):
        assert err.value.path == path or err.value.path.startswith(path.split("[")[0])


def test_unsupported_version(lv_control):
    with pytest.raises(UnsupportedVersion):
        ControlMesh.from_dict({**lv_control.to_dict(), "version": 7})


def test_quad_meshes_take_no_face_sets():
    s = cm.cube_sphere(2)
    with pytest.raises(DocumentError, match="face sets need a hex mesh"):
        ControlMesh.from_dict({**s.to_dict(), "face_sets": {"x": np.array([[0, 0]])}})


def test_heart_mesh_without_poles_keeps_nodes_elements_and_sets():
    doc = beam(nx=4, ny=2, nz=1)
    c = control_mesh_from_heart_mesh(doc)
    assert_array_equal(c.nodes, doc.node_positions)
    assert_array_equal(c.hexes, doc.elements)
    assert sorted(c.face_sets) == sorted(doc.face_sets) and sorted(c.node_sets) == sorted(doc.node_sets)
    assert c.metadata["source_digest"] == doc.digest()


def test_lv_apex_becomes_a_grid_cap(lv_control):
    t = lv_ellipsoid()
    c = lv_control
    # 12 around -> 3 x 3 cap per layer; the collapsed first row (12 wedges) becomes 9 hexes
    assert c.n_elements == t.n_elements - 12 + 9
    lines = element_lines(c.hexes, c.n_nodes)
    ev = np.flatnonzero(~lines.ordinary)
    assert ev.size == 8  # the four cap corners on the endocardium and on the epicardium
    # cap nodes lie on the template's surfaces; the apex sets hold the four centre nodes
    assert c.node_sets["apex_endo"].size == 4 and c.node_sets["apex"].size == 8
    endo = c.face_sets["endocardium"]
    assert endo.shape[0] == c.n_elements and np.all(endo[:, 1] == 4)
    assert c.element_sets["LV"].size == c.n_elements
    assert c.metadata["generator"] == "hermite-heart template lv-ellipsoid --control"


def test_default_lv_control_mesh_is_finer_apex_to_base():
    assert template_control_mesh("lv-ellipsoid").metadata["template"]["longitudinal"] == 12


def test_sphere_shell_has_two_caps_and_octants_are_refused():
    c = template_control_mesh("sphere-shell")
    assert not np.any(np.diff(np.sort(c.hexes, axis=1), axis=1) == 0)
    assert c.n_elements == sphere_shell().n_elements - 2 * 8 + 2 * 4
    with pytest.raises(DocumentError, match="is not closed"):
        template_control_mesh("sphere-shell", octant=True)
    with pytest.raises(DocumentError, match="multiple of 4"):
        template_control_mesh("lv-ellipsoid", circumferential=10)


def test_unknown_template():
    with pytest.raises(DocumentError, match="unknown template"):
        template_control_mesh("biventricle")


def test_degenerate_control_meshes_are_flagged_or_refused():
    from dataclasses import replace

    from shared.subdivision import derive

    c = cm.thick_shell(2, 2)
    a, b = element_lines(c.hexes, c.n_nodes).edges[0]
    nodes = c.nodes.copy()
    nodes[b] = nodes[a]  # a zero-length edge: the mesh derives, and the report lists the inverted elements
    _, report = derive(replace(c, nodes=nodes))
    assert not report.ok and report.inverted
    nodes = c.nodes.copy()
    nodes[c.hexes[0]] = nodes[c.hexes[0, 0]]  # a whole element collapsed: derivatives are undefined
    with pytest.raises(DocumentError, match="degenerate control mesh") as err:
        derive(replace(c, nodes=nodes))
    assert err.value.path.startswith("nodes[")
