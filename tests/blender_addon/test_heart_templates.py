"""Add > Mesh > Hermite Heart offers the biventricular and four-chamber control meshes (bpy wheel)."""

from __future__ import annotations

import pytest

from shared.subdivision.control_mesh import ControlMesh
from shared.subdivision.derive import derive
from shared.templates import template_control_mesh

bpy = pytest.importorskip("bpy")


@pytest.mark.parametrize("name", ["biventricular", "four-chamber"])
def test_heart_template_is_its_control_mesh(addon, name):
    from hermite_heart import mesh_bridge

    assert bpy.ops.heart.new_template(template=name) == {"FINISHED"}
    obj = bpy.context.active_object
    got = ControlMesh.from_dict(mesh_bridge.document_from_object(obj))
    want = template_control_mesh(name)
    assert got.n_nodes == want.n_nodes and got.n_elements == want.n_elements
    assert set(got.face_sets) >= {"lv_endocardium", "rv_endocardium", "epicardium"}
    assert set(got.cavities) == set(want.cavities)
    _, report = derive(got)
    assert report.ok and report.min_scaled_jacobian.min() >= 0.2
