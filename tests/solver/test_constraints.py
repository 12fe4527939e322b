"""Dirichlet constraints by face set (trace parameters), node set and derivative label."""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.documents.mesh_document import LABEL_CODE
from shared.templates import beam, lv_ellipsoid
from solver_service.mechanics.constraints import Constraint, dirichlet, face_trace_parameters


def test_face_trace_of_a_beam_end_is_value_and_in_face_derivatives():
    mesh = beam(nx=2, ny=2, nz=1)
    params = face_trace_parameters(mesh, mesh.face_sets["x0"])
    nodes = mesh.node_sets["x0"]
    assert set(mesh.parameter_node[params]) == set(nodes)
    labels = {mesh.parameter_label[p] for p in params}
    # the face x = 0 is spanned by xi2, xi3: x, d2, d3, d23 and nothing differentiated along x
    assert labels == {LABEL_CODE[k] for k in ("x", "d2", "d3", "d23")}
    assert len(params) == 4 * nodes.size


def test_labels_and_components_and_values():
    mesh = beam(nx=2, ny=1, nz=1)
    fixed, value = dirichlet(
        mesh, [Constraint(node_set="x1", components=(0,), labels=("x",), displacement=(0.5, 0.0, 0.0))]
    )
    dofs = np.flatnonzero(fixed)
    params = dofs // 3
    assert np.all(dofs % 3 == 0)
    assert set(mesh.parameter_label[params]) == {LABEL_CODE["x"]}
    assert np.allclose(value[dofs], 0.5)
    assert len(dofs) == mesh.node_sets["x1"].size


def test_collapsed_apex_trace_uses_ensemble_parameters():
    mesh = lv_ellipsoid(circumferential=6, longitudinal=3, transmural=1)
    params = face_trace_parameters(mesh, mesh.face_sets["endocardium"])
    apex = mesh.node_sets["apex_endo"][0]
    at_apex = params[mesh.parameter_node[params] == apex]
    names = {mesh.parameter_label[p] for p in at_apex}
    assert LABEL_CODE["x"] in names and names & {LABEL_CODE["g1"], LABEL_CODE["g2"], LABEL_CODE["g3"]}


def test_bad_constraints_name_the_field():
    mesh = beam(nx=2, ny=1, nz=1)
    with pytest.raises(DocumentError) as info:
        dirichlet(mesh, [Constraint(node_set="x0", labels=("x", "d9"))])
    assert info.value.path == "constraints[0].labels[1]"
    with pytest.raises(DocumentError) as info:
        dirichlet(mesh, [Constraint(node_set="x0", labels="face")])
    assert info.value.path == "constraints[0].labels"
