"""The sliding valve plane of the beat builder (``BeatChoices(valve_plane="sliding")``).

The base keeps only its normal component: it stays a flat plane in place, while its ring may
contract, expand and twist in it. The three in-plane rigid motions are removed by a statically
determinate support (the apex laterally, one base node tangentially), whose reactions carry only
the net in-plane load, zero for a pressure in a closed cavity. So another choice of pinned base
node gives the same deformation. A static passive inflation of the tiny LV checks both.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from shared.documents.beat_request import BeatChoices, build_beat_request
from shared.documents.errors import DocumentError
from shared.documents.mesh_document import LABEL_CODE
from shared.documents.simulation_request import SimulationRequest
from shared.documents.valve_plane import valve_plane_constraints
from shared.physiology import defaults
from shared.templates.lv_ellipsoid import lv_ellipsoid


@pytest.fixture(scope="module")
def tiny():
    return lv_ellipsoid(4, 2, 1)


def test_fixed_is_the_old_constraint_and_sliding_holds_the_normal_and_three_pins(tiny):
    old = [{"face_set": "base", "components": [0, 1, 2], "labels": "face", "displacement": [0.0, 0.0, 0.0]}]
    assert build_beat_request(tiny)["constraints"] == old  # the default keeps its request (digest)
    req = build_beat_request(tiny, BeatChoices(valve_plane="sliding"))
    assert [(c.get("face_set") or c["node_set"], c["components"]) for c in req["constraints"]] == [
        ("base", [2]),
        ("valve_plane_apex", [0, 1]),
        ("valve_plane_pin", [1]),
    ]
    X = tiny.node_positions
    apex = req["mesh"]["node_sets"]["valve_plane_apex"][0]
    pin = req["mesh"]["node_sets"]["valve_plane_pin"][0]
    assert X[apex, 2] == X[:, 2].min()  # the apex: furthest from the base plane (z = const)
    assert np.isclose(X[pin, 2], X[:, 2].max()) and np.isclose(X[pin, 1], 0.0) and X[pin, 0] > 0
    SimulationRequest.from_dict(req)  # a valid request


def test_bad_valve_plane_choices_name_the_field(tiny):
    with pytest.raises(DocumentError) as e:
        build_beat_request(tiny, BeatChoices(valve_plane="hinged"))
    assert e.value.path == "beat.valve_plane" and "known: ['fixed', 'sliding', 'free', 'translating']" in str(
        e.value
    )
    # a base plane that is not a coordinate plane: tilted 10 degrees about x
    c, s = np.cos(np.radians(10)), np.sin(np.radians(10))
    R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    tilted = replace(tiny, parameters=tiny.parameters @ R.T)
    assert build_beat_request(tilted)["constraints"][0]["components"] == [0, 1, 2]  # fixed still works
    with pytest.raises(DocumentError) as e:
        valve_plane_constraints(tilted, "base", "sliding")
    assert e.value.path == "beat.valve_plane" and "coordinate plane" in str(e.value)


def _inflate(mesh, constraints):
    from solver_service.simulate import run_simulation

    ho = defaults.HO_JAFARI.parameters()
    sol = run_simulation(
        SimulationRequest.from_dict(
            {
                "format": "hermite-heart-simulation-request",
                "version": 1,
                "mesh": mesh.to_dict(),
                "materials": [{"element_set": None, "model": "holzapfel_ogden", "parameters": ho}],
                "incompressibility": {"method": "mixed"},
                "fibres": {"rule": "nodal"},
                "loads": [{"type": "pressure", "face_set": "endocardium", "value": 1.0}],
                "constraints": constraints,
                "load_steps": {"count": 2, "max_cuts": 4},
            }
        )
    )
    assert sol.converged
    return np.asarray(sol.parameters[-1]) - mesh.parameters


def test_a_sliding_base_stays_in_its_plane_widens_and_does_not_depend_on_the_pins(tiny):
    req = build_beat_request(tiny, BeatChoices(valve_plane="sliding"))
    mesh = SimulationRequest.from_dict(req).mesh
    u = _inflate(mesh, req["constraints"])  # (P, 3) mm at 1 kPa
    from solver_service.mechanics.constraints import face_trace_parameters

    base = face_trace_parameters(mesh, mesh.face_sets["base"])
    assert np.abs(u[base, 2]).max() == 0.0  # the plane stays flat and in place
    on = np.flatnonzero(
        np.isin(mesh.parameter_node, mesh.node_sets["base"]) & (mesh.parameter_label == LABEL_CODE["x"])
    )
    X = mesh.parameters[on]
    radial = np.sum(u[on, :2] * X[:, :2], axis=1) / np.linalg.norm(X[:, :2], axis=1)
    # the ring widens under the cavity pressure (a fixed base would hold it at exactly 0)
    assert radial.min() > 0.05, radial
    # another pinned node (the base node on +y, held along x): the same deformation up to a rigid
    # turn about the axis (the helix fibres twist the wall, and each pin fixes that turn at its own
    # node). The support is statically determinate and the pressure of a cavity closed by a flat
    # lid has no in-plane force or torque, so the pins carry no load and every distance between
    # two nodes agrees. Not to round-off: the 4-point face quadrature integrates the pressure's
    # torque x × n da (degree 8 per face coordinate) inexactly, so the pins take a small twist.
    # Measured 2.0e-5 mm (9.6e-6 of the largest displacement, 2.1 mm; the same with Newton's rtol
    # at 1e-11, so not the solver's tolerance); the bound is 1e-4 of it.
    nodes = mesh.node_sets["base"]
    other = int(nodes[np.argmax(mesh.node_positions[nodes, 1])])
    moved = [dict(c) for c in req["constraints"]]
    mesh2 = replace(mesh, node_sets={**mesh.node_sets, "valve_plane_pin": np.array([other])})
    moved[2] = {**moved[2], "components": [0]}
    u2 = _inflate(mesh2, moved)
    assert np.abs(u2 - u).max() > 1e-3  # the two pins really turn the heart differently
    pos = np.flatnonzero(mesh.parameter_label == LABEL_CODE["x"])

    def distances(v):
        x = mesh.parameters[pos] + v[pos]
        return np.linalg.norm(x[:, None] - x[None], axis=-1)

    assert np.abs(distances(u2) - distances(u)).max() < 1e-4 * np.abs(u).max()
