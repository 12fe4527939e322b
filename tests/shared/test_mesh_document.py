"""The heart-mesh document: JSON/NPZ round trip and validation errors that name the field path."""

import copy
import json

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from shared.documents import document_files
from shared.documents.errors import DocumentError, UnsupportedVersion
from shared.documents.mesh_document import MeshDocument


def _assert_same(a: MeshDocument, b: MeshDocument):
    assert a.n_nodes == b.n_nodes
    for f in ("parameters", "parameter_node", "parameter_label", "parameter_version", "elements"):
        assert_array_equal(getattr(a, f), getattr(b, f))
    for f in ("rows", "params", "weights"):
        assert_array_equal(getattr(a.element_map, f), getattr(b.element_map, f))
    for f in ("node_sets", "face_sets", "element_sets", "node_fields"):
        da, db = getattr(a, f), getattr(b, f)
        assert sorted(da) == sorted(db)
        for k in da:
            assert_array_equal(da[k], db[k])
    assert a.cavities == b.cavities and a.metadata == b.metadata
    assert a.digest() == b.digest()


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_round_trip(lv_mesh, tmp_path, suffix):
    doc = MeshDocument.from_dict(
        {**lv_mesh.to_dict(), "node_fields": {"fibre_angle": np.linspace(0, 1, lv_mesh.n_nodes)}}
    )
    before = copy.deepcopy(doc.to_dict())
    path = document_files.save(doc.to_dict(), tmp_path / f"lv{suffix}")
    back = MeshDocument.from_dict(document_files.load(path))
    _assert_same(doc, back)
    # Encoding did not mutate the source (meshio's write_read habit).
    assert_array_equal(doc.to_dict()["parameters"], before["parameters"])


def test_json_is_plain_json(lv_mesh, tmp_path):
    p = document_files.save(lv_mesh.to_dict(), tmp_path / "m.json")
    data = json.loads(p.read_text())
    assert data["format"] == "hermite-heart-mesh" and data["version"] == 1
    # Labels are stored by name (the apex node comes first: x, g1, g2, g3).
    assert data["parameter_label"][:4] == ["x", "g1", "g2", "g3"]
    assert set(data["parameter_label"]) == {
        "x",
        "d1",
        "d2",
        "d12",
        "d3",
        "d13",
        "d23",
        "d123",
        "g1",
        "g2",
        "g3",
    }


def _bad(base, mutate):
    d = json.loads(document_files.dumps_json(base))
    mutate(d)
    return d


CASES = [
    ("format", lambda d: d.update(format="something-else")),
    ("format", lambda d: d.pop("format")),
    ("version", lambda d: d.update(version=99)),
    ("version", lambda d: d.update(version="1")),
    ("units.length", lambda d: d.update(units={"length": "m"})),
    ("n_nodes", lambda d: d.update(n_nodes=-3)),
    ("parameters", lambda d: d.pop("parameters")),
    ("parameters", lambda d: d.update(parameters=[[0.0, 1.0]] * 3)),
    ("parameters[5][1]", lambda d: d["parameters"][5].__setitem__(1, float("nan"))),
    ("parameters", lambda d: d["parameters"][0].__setitem__(0, "a")),
    ("elements", lambda d: d.update(elements=[[0, 1, 2]])),
    ("elements[3][2]", lambda d: d["elements"][3].__setitem__(2, 10**6)),
    ("elements", lambda d: d["elements"][0].__setitem__(0, 1.5)),
    ("parameter_label[4]", lambda d: d["parameter_label"].__setitem__(4, "d4")),
    ("parameter_node", lambda d: d["parameter_node"].pop()),
    ("map_rows[0]", lambda d: d["map_rows"].__setitem__(0, -1)),
    ("map_params", lambda d: d["map_params"].pop()),
    ("map_weights[2]", lambda d: d["map_weights"].__setitem__(2, float("inf"))),
    ("face_sets.endocardium[0][1]", lambda d: d["face_sets"]["endocardium"][0].__setitem__(1, 6)),
    ("face_sets.base", lambda d: d["face_sets"].update(base=[1, 2, 3])),
    ("node_sets.base[0]", lambda d: d["node_sets"]["base"].__setitem__(0, 10**6)),
    ("element_sets.LV[0]", lambda d: d["element_sets"]["LV"].__setitem__(0, -2)),
    ("cavities.lv", lambda d: d["cavities"].update(lv="nope")),
    ("node_fields.f", lambda d: d["node_fields"].update(f=[1.0, 2.0])),
]


@pytest.mark.parametrize(("path", "mutate"), CASES)
def test_malformed_documents_name_the_field(lv_mesh, path, mutate):
    # json.dumps would refuse NaN: build via Python objects (allow NaN in the dict itself).
    d = _bad(lv_mesh.to_dict(), mutate)
    with pytest.raises(DocumentError) as info:
        MeshDocument.from_dict(d)
    assert info.value.path == path, str(info.value)
    assert info.value.message


def test_map_must_stay_within_the_element_nodes(lv_mesh):
    d = _bad(lv_mesh.to_dict(), lambda d: None)
    # Point a derivative row at a parameter of a node that is not in that element.
    row = d["map_rows"].index(1)  # element 0, local node 0, slot 1
    d["map_params"][row] = len(d["parameters"]) - 1
    with pytest.raises(DocumentError, match="belongs to node"):
        MeshDocument.from_dict(d)


def test_version_error_type(lv_mesh):
    d = _bad(lv_mesh.to_dict(), lambda d: d.update(version=2))
    with pytest.raises(UnsupportedVersion):
        MeshDocument.from_dict(d)


def test_not_json_and_not_npz(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{not json")
    with pytest.raises(DocumentError, match="not valid JSON"):
        document_files.load(p)
    q = tmp_path / "x.npz"
    q.write_bytes(b"garbage")
    with pytest.raises(DocumentError, match="NPZ"):
        document_files.load(q)
