"""Every operator, headless, on the LV template (the service-facing ones are in test_service_e2e)."""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents import document_files
from shared.documents.mesh_document import MeshDocument
from shared.subdivision.control_mesh import ControlMesh
from shared.subdivision.derive import derive
from shared.templates import template_control_mesh

bpy = pytest.importorskip("bpy")


@pytest.fixture
def lv_control(addon):
    s = bpy.context.scene.hermite_heart
    s.circumferential, s.longitudinal, s.transmural, s.resolution = 8, 4, 1, 3
    s.template_size = "land"  # the Land benchmark LV (the panel's default is the human LV)
    assert bpy.ops.heart.new_template(template="lv-ellipsoid") == {"FINISHED"}
    return bpy.context.active_object


def test_template_is_the_control_mesh(lv_control):
    from hermite_heart import mesh_bridge

    want = template_control_mesh("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    got = ControlMesh.from_dict(mesh_bridge.document_from_object(lv_control))
    assert got.digest() == want.digest()
    assert lv_control["hermite_kind"] == "control"


def test_derive_previews_and_reports_quality(lv_control):
    assert bpy.ops.heart.derive() == {"FINISHED"}
    s = bpy.context.scene.hermite_heart
    assert "min scaled Jacobian" in s.quality and "inverted 0" in s.quality
    preview = bpy.data.objects[f"{lv_control.name}.preview"]
    from hermite_heart import display

    doc = display.preview_document(preview)
    want, report = derive(template_control_mesh("lv-ellipsoid", circumferential=8, longitudinal=4))
    assert doc.digest() == want.digest()
    # Extraordinary nodes (the capped apex's valence-3 nodes) are selected and flagged.
    mesh = lv_control.data
    flag = np.array([a.value for a in mesh.attributes["hermite_extraordinary"].data])
    node = np.array([a.value for a in mesh.attributes["hermite_node"].data])
    np.testing.assert_array_equal(np.sort(node[flag]), want.extraordinary_nodes)
    assert report.n_extraordinary == flag.sum() > 0


def test_preview_refuses_a_stale_derive(lv_control):
    assert bpy.ops.heart.derive() == {"FINISHED"}
    lv_control.data.vertices[0].co.x += 2.0
    # A reported error makes bpy.ops raise in scripts: the message names what to do.
    with pytest.raises(RuntimeError, match="edited after the last Derive"):
        bpy.ops.heart.preview()
    assert bpy.ops.heart.derive() == {"FINISHED"}
    assert bpy.ops.heart.preview() == {"FINISHED"}


def test_edited_control_mesh_derives_the_edit(lv_control):
    from hermite_heart import display

    lv_control.data.vertices[0].co.z -= 1.0  # push one apex-cap node down by 1 mm
    assert bpy.ops.heart.derive() == {"FINISHED"}
    doc = display.preview_document(bpy.data.objects[f"{lv_control.name}.preview"])
    base = template_control_mesh("lv-ellipsoid", circumferential=8, longitudinal=4)
    node = int(lv_control.data.attributes["hermite_node"].data[0].value)
    want = float(np.float32(base.nodes[node, 2] - 1.0))
    assert doc.node_positions[node, 2] == pytest.approx(want, abs=1e-5)


def test_mark_export_import(lv_control, tmp_path):
    mesh = lv_control.data
    sel = np.zeros(len(mesh.polygons), dtype=bool)
    sel[:5] = True
    mesh.polygons.foreach_set("select", sel)
    assert bpy.ops.heart.mark_set(kind="element", name="infarct") == {"FINISHED"}
    assert bpy.ops.heart.mark_set(kind="face", name="patch") == {"FINISHED"}
    with pytest.raises(RuntimeError, match="non-empty"):
        bpy.ops.heart.mark_set(kind="node", name="")
    path = tmp_path / "cage.json"
    assert bpy.ops.heart.export_document(filepath=str(path)) == {"FINISHED"}
    control = ControlMesh.from_dict(document_files.load(path))
    el = np.array([a.value for a in mesh.attributes["hermite_element"].data])
    np.testing.assert_array_equal(control.element_sets["infarct"], np.unique(el[:5]))
    assert control.face_sets["patch"].shape == (5, 2)
    assert bpy.ops.heart.import_document(filepath=str(path)) == {"FINISHED"}
    assert bpy.context.active_object["hermite_kind"] == "control"


def test_import_reports_bad_documents(addon, tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"format": "hermite-heart-mesh", "version": 99}')
    with pytest.raises(RuntimeError, match="version 99 is not supported"):
        bpy.ops.heart.import_document(filepath=str(path))


def test_heart_mesh_document_previews_directly(addon, tmp_path, lv_mesh):
    path = tmp_path / "lv.npz"
    document_files.save(lv_mesh.to_dict(), path)
    assert bpy.ops.heart.import_document(filepath=str(path)) == {"FINISHED"}
    assert bpy.ops.heart.preview() == {"FINISHED"}
    from hermite_heart import display

    obj = bpy.context.active_object
    assert display.preview_document(bpy.data.objects[f"{obj.name}.preview"]).digest() == lv_mesh.digest()
    assert MeshDocument.from_dict(lv_mesh.to_dict()).digest() == lv_mesh.digest()


def test_cancel_needs_a_running_job(addon):
    s = bpy.context.scene.hermite_heart
    s.job_state = ""
    assert not bpy.ops.heart.cancel_simulation.poll()
    s.job_state = "running"
    assert bpy.ops.heart.cancel_simulation() == {"FINISHED"}
    assert s.job_cancel
    s.job_state, s.job_cancel = "", False


def test_marking_in_edit_mode_survives_leaving_it(lv_control):
    import bmesh

    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(lv_control.data)
    for f in bm.faces:
        f.select_set(f.index < 3)
    bmesh.update_edit_mesh(lv_control.data)
    assert bpy.ops.heart.mark_set(kind="face", name="scar") == {"FINISHED"}
    bm = bmesh.from_edit_mesh(lv_control.data)  # mode switches rebuild the edit-mesh
    picked = sorted(v.index for v in bm.verts if v.select)  # the 3 faces' corners
    assert bpy.ops.heart.mark_set(kind="node", name="pins") == {"FINISHED"}
    assert lv_control.mode == "EDIT"
    bpy.ops.object.mode_set(mode="OBJECT")
    from hermite_heart import mesh_bridge

    control = ControlMesh.from_dict(mesh_bridge.document_from_object(lv_control))
    assert control.face_sets["scar"].shape == (3, 2)
    node = np.array([a.value for a in lv_control.data.attributes["hermite_node"].data])
    np.testing.assert_array_equal(control.node_sets["pins"], np.sort(node[picked]))
    assert len(picked) >= 4
