"""Import → edit → export is lossless; sets made with Blender's selection tools become document sets."""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents import document_files
from shared.documents.mesh_document import MeshDocument
from shared.templates import lv_ellipsoid

bpy = pytest.importorskip("bpy")


@pytest.fixture
def lv_object(addon):
    from hermite_heart import mesh_bridge

    doc = lv_ellipsoid(8, 4, 1)
    return doc, mesh_bridge.object_from_document(doc.to_dict(), "lv")


def test_unedited_round_trip_is_exact(addon, lv_object):
    from hermite_heart import mesh_bridge

    doc, obj = lv_object
    out = MeshDocument.from_dict(mesh_bridge.document_from_object(obj))
    assert out.digest() == doc.digest()
    np.testing.assert_array_equal(out.parameters, doc.parameters)  # float64 kept, not float32


def test_round_trip_survives_save_and_reload(addon, lv_object, tmp_path):
    from hermite_heart import mesh_bridge

    doc, _ = lv_object
    path = tmp_path / "lv.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    out = MeshDocument.from_dict(mesh_bridge.document_from_object(bpy.data.objects["lv"]))
    assert out.digest() == doc.digest()


def test_vertex_edit_moves_only_that_node(addon, lv_object):
    from hermite_heart import mesh_bridge

    doc, obj = lv_object
    node = int(doc.node_sets["base"][0])
    vert = int(
        np.flatnonzero(np.asarray([a.value for a in obj.data.attributes["hermite_node"].data]) == node)[0]
    )
    obj.data.vertices[vert].co.z += 1.5
    out = MeshDocument.from_dict(mesh_bridge.document_from_object(obj))
    moved = np.flatnonzero(np.any(out.parameters != doc.parameters, axis=1))
    assert moved.tolist() == [int(doc.position_parameter[node])]
    expected = np.float32(doc.node_positions[node, 2] + np.float32(1.5))
    assert out.node_positions[node, 2] == pytest.approx(float(expected), abs=1e-5)
    np.testing.assert_array_equal(out.elements, doc.elements)


def test_selection_becomes_sets(addon, lv_object):
    from hermite_heart import mesh_bridge

    doc, obj = lv_object
    mesh = obj.data
    el = np.array([a.value for a in mesh.attributes["hermite_element"].data])
    lf = np.array([a.value for a in mesh.attributes["hermite_local_face"].data])
    pick = (lf == 5) & (el < 8)  # epicardial faces of the apical ring
    mesh.polygons.foreach_set("select", pick)
    assert mesh_bridge.mark_set(obj, "face", "infarct_epi") == 8
    assert mesh_bridge.mark_set(obj, "element", "infarct") == 8
    vsel = np.zeros(len(mesh.vertices), dtype=bool)
    vsel[:3] = True
    mesh.vertices.foreach_set("select", vsel)
    assert mesh_bridge.mark_set(obj, "node", "probe") == 3
    out = MeshDocument.from_dict(mesh_bridge.document_from_object(obj))
    np.testing.assert_array_equal(
        out.face_sets["infarct_epi"], np.stack([np.arange(8), np.full(8, 5)], axis=1)
    )
    np.testing.assert_array_equal(out.element_sets["infarct"], np.arange(8))
    node_attr = np.array([a.value for a in mesh.attributes["hermite_node"].data])
    np.testing.assert_array_equal(out.node_sets["probe"], np.sort(node_attr[:3]))
    for name in doc.face_sets:  # untouched sets keep their exact arrays
        np.testing.assert_array_equal(out.face_sets[name], doc.face_sets[name])


def test_deleted_vertex_is_refused_by_name(addon, lv_object):
    import bmesh
    from hermite_heart import mesh_bridge
    from hermite_heart.shared.documents.errors import DocumentError

    _, obj = lv_object
    bm = bmesh.new()
    bm.from_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    bmesh.ops.delete(bm, geom=[bm.verts[0]], context="VERTS")
    bm.to_mesh(obj.data)
    bm.free()
    with pytest.raises(DocumentError, match="vertices were added or deleted"):
        mesh_bridge.document_from_object(obj)


def test_export_operator_writes_a_valid_file(addon, lv_object, tmp_path):
    doc, obj = lv_object
    bpy.context.view_layer.objects.active = obj
    path = tmp_path / "lv.npz"
    assert bpy.ops.heart.export_document(filepath=str(path)) == {"FINISHED"}
    assert MeshDocument.from_dict(document_files.load(path)).digest() == doc.digest()
    assert bpy.ops.heart.import_document(filepath=str(path)) == {"FINISHED"}
    from hermite_heart import mesh_bridge

    imported = bpy.context.active_object
    assert imported is not obj and imported.name.startswith("lv")
    assert MeshDocument.from_dict(mesh_bridge.document_from_object(imported)).digest() == doc.digest()


def test_control_mesh_round_trip_with_crease_and_corner_tags(addon):
    from hermite_heart import mesh_bridge
    from hermite_heart.shared.subdivision.control_mesh import ControlMesh
    from hermite_heart.shared.templates import template_control_mesh

    base = template_control_mesh("lv-ellipsoid", circumferential=8, longitudinal=4)
    ring = base.node_sets["base"]
    # The base ring's epicardial edges as creases, two of its nodes as corners (commissures).
    hexes = base.hexes
    edges = np.unique(np.sort(np.concatenate([hexes[:, [2, 3]], hexes[:, [6, 7]]]), axis=1), axis=0)
    crease = edges[np.all(np.isin(edges, ring), axis=1)][:4]
    tagged = ControlMesh.from_dict({**base.to_dict(), "crease_edges": crease, "corner_nodes": ring[:2]})
    obj = mesh_bridge.object_from_document(tagged.to_dict(), "cage")
    assert obj["hermite_kind"] == "control"
    out = ControlMesh.from_dict(mesh_bridge.document_from_object(obj))
    assert out.digest() == tagged.digest()

    # Blender's own crease layers are the tags: clear one edge crease, add a corner.
    mesh = obj.data
    ev = np.array([tuple(e.vertices) for e in mesh.edges])
    attr = mesh.attributes["crease_edge"]
    first = int(np.flatnonzero([a.value > 0.5 for a in attr.data])[0])
    attr.data[first].value = 0.0
    mesh.attributes["crease_vert"].data[int(ring[5])].value = 1.0
    out = ControlMesh.from_dict(mesh_bridge.document_from_object(obj))
    assert out.crease_edges.shape == (3, 2)
    assert tuple(sorted(ev[first])) not in {tuple(sorted(e)) for e in out.crease_edges.tolist()}
    np.testing.assert_array_equal(out.corner_nodes, np.sort(np.r_[ring[:2], ring[5]]))
