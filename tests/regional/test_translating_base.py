"""The translating valve plane (``BeatChoices(valve_plane="translating")``, issue 24).

The base face stays flat and perpendicular to the long axis and moves along it as one: one
axial master (``{type: valve_plane, face_set, motion: axial}``,
solver_service/mechanics/valve_rings.py), the face's nodes free in the plane, the same three
in-plane pins as the free base. Checked exactly:
- a rigid axial translation of the whole heart (the master and every position's axial
  component moved by the same w) changes no residual: it is free of stress (1e-12 of the
  residual a base-only translation of the same size causes);
- the master's equation carries the lid's resultant: with the closed valves' lid loaded at P on
  the reference heart, the lid's residual is ``−P A`` at the master, ``A`` the lid's area
  computed independently from the rim (``A = Σ w γ × γ'``, ``shared.numerics.cavity``), and zero
  on every other free unknown (the flat ring's lid pulls along the axis only);
- the request: the constraint list, the builder's need for a pericardium or base spring, bad
  input refused with its field path.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from shared.documents.beat_request import BeatChoices, build_beat_request
from shared.documents.errors import DocumentError
from shared.documents.mesh_document import LABEL_CODE
from shared.documents.simulation_request import SimulationRequest
from shared.documents.valve_plane import valve_plane_constraints
from shared.numerics.cavity import cavity_plan
from shared.templates.lv_ellipsoid import lv_ellipsoid
from solver_service.mechanics.lid_load import add_lids
from solver_service.mechanics.problem import evaluate
from solver_service.mechanics.setup import build

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))

HELD = {"pericardium_kpa_per_mm": 3.0, "pericardium_taper": (0.3, 0.7), "base_spring_kpa_per_mm": 0.3}


def _problem(mesh):
    choices = BeatChoices(valve_plane="translating", lid_load=True, **HELD)
    req = SimulationRequest.from_dict(build_beat_request(mesh, choices))
    return req.mesh, build(req).problem


def test_the_request_holds_the_face_by_one_axial_unknown_and_three_pins():
    mesh = lv_ellipsoid(4, 2, 1, size="human")
    req = build_beat_request(mesh, BeatChoices(valve_plane="translating", **HELD))
    assert req["constraints"][0] == {"type": "valve_plane", "face_set": "base", "motion": "axial"}
    assert [(c["node_set"], c["components"]) for c in req["constraints"][1:]] == [
        ("valve_plane_apex", [0, 1]),
        ("valve_plane_pin", [1]),
        ("valve_plane_pin2", [1]),
    ]
    problem = build(SimulationRequest.from_dict(req)).problem
    dm = problem.dofmap
    assert dm.n_m == 1
    # the slaves: the axial component of the face trace's parameters, nothing in the plane
    assert np.all(dm.mpc.slaves % 3 == 2)


def test_a_rigid_axial_translation_is_free_of_stress():
    mesh, problem = _problem(lv_ellipsoid(6, 3, 1, size="human"))
    problem.springs = []  # the pericardium and base spring react to any displacement
    dm = problem.dofmap
    z = 3 * np.flatnonzero(mesh.parameter_label == LABEL_CODE["x"]) + 2
    z = z[dm.free[z]]
    x = np.zeros(problem.n_dofs)
    x[z] = 3.0
    x[dm.n_u + dm.n_p :] = 3.0  # the base's master
    base_only = np.zeros(problem.n_dofs)
    base_only[dm.n_u + dm.n_p :] = 3.0
    r0 = evaluate(problem, np.zeros(problem.n_dofs), 0.0).residual.copy()
    r = evaluate(problem, x, 0.0).residual.copy()
    rb = evaluate(problem, base_only, 0.0).residual.copy()
    assert np.abs(rb - r0).max() > 1e3  # moving the base alone strains the wall
    assert np.abs(r - r0).max() <= 1e-12 * np.abs(rb - r0).max()


def test_the_master_carries_the_lids_resultant():
    mesh, problem = _problem(lv_ellipsoid(6, 3, 1, size="human"))
    dm = problem.dofmap
    P = 16.0
    R = np.zeros(problem.n_dofs)
    add_lids(problem.lids, dm, problem.space.X, np.zeros(problem.n_dofs), {"cavity.lv": P}, R, None, None)
    plan = cavity_plan(mesh.elements, mesh.face_sets["endocardium"])
    Xe = problem.space.X[plan.edge_el]
    area = np.einsum("mg,mgc->c", plan.edge_w, np.cross(plan.edge_phi @ Xe, plan.edge_dphi @ Xe))
    assert abs(area[0]) + abs(area[1]) <= 1e-10 * area[2] and 1000.0 < area[2] < 1050.0
    master = dm.n_u + dm.n_p
    assert abs(R[master] + P * area[2]) <= 1e-10 * P * area[2]
    rest = np.flatnonzero(dm.free[:master])
    assert np.abs(R[rest]).max() <= 1e-10 * P * area[2]


def test_bad_translating_choices_name_the_field():
    mesh = lv_ellipsoid(4, 2, 1)
    with pytest.raises(DocumentError) as e:
        build_beat_request(mesh, BeatChoices(valve_plane="translating"))
    assert e.value.path == "beat.valve_plane" and "pericardium or a base spring" in str(e.value)
    c, s = np.cos(np.radians(10)), np.sin(np.radians(10))
    tilted = replace(mesh, parameters=mesh.parameters @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]]).T)
    with pytest.raises(DocumentError) as e:
        valve_plane_constraints(tilted, "base", "translating")
    assert e.value.path == "beat.valve_plane" and "coordinate plane" in str(e.value)
    good = build_beat_request(mesh, BeatChoices(valve_plane="translating", **HELD))
    for bad, path in [
        ({"type": "valve_plane", "motion": "axial"}, "constraints[0].face_set"),
        (
            {"type": "valve_plane", "motion": "axial", "face_set": "base", "node_set": "base"},
            "constraints[0].face_set",
        ),
        ({"type": "valve_plane", "motion": "rigid", "face_set": "base"}, "constraints[0].face_set"),
        ({"type": "valve_plane", "motion": "axial", "face_set": "lid"}, "constraints[0].face_set"),
    ]:
        doc = {**good, "constraints": [bad, *good["constraints"][1:]]}
        with pytest.raises(DocumentError) as e:
            build(SimulationRequest.from_dict(doc))
        assert e.value.path == path, (bad, e.value.path, str(e.value))
    # a face set that is not flat: the endocardium
    doc = {**good, "constraints": [{"type": "valve_plane", "motion": "axial", "face_set": "endocardium"}]}
    with pytest.raises(DocumentError) as e:
        build(SimulationRequest.from_dict(doc))
    assert e.value.path == "constraints[0].face_set" and "flat" in str(e.value)


def test_with_the_apex_held_axially_it_is_the_sliding_base_translated():
    """With the lid loaded and the apex held along the axis, the translating base's beat is the
    sliding base's, moved along the axis so that the apex stays put (docs/lid-load.md): every
    equation of the sliding base is translation-invariant, and the one new equation, the base's
    axial balance, holds because the lid's resultant ``P A`` is exactly the sliding base's
    reaction. One beat of the 6 x 3 x 1 LV at 10-20 ms steps (about 30 s on the loaded machine),
    compared state by state: positions after removing the apex's axial displacement, and the LV
    volume, to the solver's tolerance. (On the 4 x 1 x 1 mesh the two differ by up to 2 mm: not
    understood; docs/lid-load.md.)"""
    from beat_lv import beat_request
    from threadpoolctl import threadpool_limits

    from solver_service.simulate import run_simulation

    coarse = {"mesh": (6, 3, 1), "beats": 1, "dt": 0.01, "dt_max": 0.02, "prerun_beats": 1}
    coarse["state_every_ms"] = 20.0
    sliding = SimulationRequest.from_dict(beat_request(valve_plane="sliding", **coarse))
    doc = beat_request(valve_plane="translating", base_spring=1e-9, lid_load=True, **coarse)
    for c in doc["constraints"]:
        if c.get("node_set") == "valve_plane_apex":
            c["components"] = [0, 1, 2]  # the apex held along the axis too
    translating = SimulationRequest.from_dict(doc)
    with threadpool_limits(limits=1):
        a, b = run_simulation(sliding), run_simulation(translating)
    assert a.converged and b.converged
    assert np.allclose(a.time, b.time)
    mesh = sliding.mesh
    apex = np.flatnonzero(
        (mesh.parameter_label == LABEL_CODE["x"])
        & (mesh.parameter_node == int(np.argmin(mesh.node_positions[:, 2])))
    )
    pa, pb = np.asarray(a.parameters), np.asarray(b.parameters)
    shift = pa[:, apex, 2].mean(axis=1) - mesh.parameters[apex, 2].mean()  # the sliding apex's rise
    assert np.abs(shift).max() > 1.0  # the sliding apex moves: the comparison is not trivial
    moved = pa.copy()
    is_x = mesh.parameter_label == LABEL_CODE["x"]
    moved[:, is_x, 2] -= shift[:, None]
    size = np.abs(mesh.parameters).max()
    # the coupled solve's rtol 1e-6 on each step, over the beat's ~60 steps: 2e-5 of the heart's
    # size (about 0.001 mm; measured 3.2e-4 mm at t = 0.42 s, 8.5e-6 mm at ED)
    assert np.abs(moved - pb).max() <= 2e-5 * size
    va, vb = (np.asarray(s.cavity_volumes["lv"]) for s in (a, b))
    assert np.abs(va - vb).max() <= 1e-5 * va.max()
