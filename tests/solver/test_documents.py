"""Simulation-request and solution documents: validation and JSON/NPZ round trips."""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents import document_files
from shared.documents.errors import DocumentError, UnsupportedVersion
from shared.documents.simulation_request import SimulationRequest
from shared.documents.solution_document import SolutionDocument
from solver_service import land


@pytest.fixture(scope="module")
def request_doc():
    return land.problem1(nx=2, ny=2, nz=1, steps=2)


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_request_round_trip(request_doc, tmp_path, suffix):
    path = document_files.save(request_doc.to_dict(), tmp_path / f"req{suffix}")
    back = SimulationRequest.from_dict(document_files.load(path))
    assert back.to_dict()["materials"] == request_doc.to_dict()["materials"]
    assert back.mesh.digest() == request_doc.mesh.digest()
    assert back.digest() == request_doc.digest()


def _base(request_doc):
    return request_doc.to_dict()


@pytest.mark.parametrize(
    "mutate, path",
    [
        (lambda d: d.update(version=7), "version"),
        (lambda d: d.update(format="x"), "format"),
        (lambda d: d["materials"][0].update(model="rubber"), "materials[0].model"),
        (lambda d: d["materials"][0]["parameters"].pop("C"), "materials[0].parameters.C"),
        (lambda d: d["loads"][0].update(value="high"), "loads[0].value"),
        (lambda d: d["loads"][0].update(type="gravity"), "loads[0].type"),
        (lambda d: d["constraints"][0].update(components=[3]), "constraints[0].components"),
        (lambda d: d["constraints"][0].update(node_set="x0"), "constraints[0]"),
        (lambda d: d.update(incompressibility={"method": "magic"}), "incompressibility.method"),
        (lambda d: d.update(fibres={"rule": "spiral"}), "fibres.rule"),
        (lambda d: d.update(solver={"tolerance": 1}), "solver.tolerance"),
        (lambda d: d.update(mesh_id="abc"), "mesh"),
        (lambda d: d["mesh"].update(n_nodes=-1), "mesh.n_nodes"),
        (lambda d: d.update(probes=[{"name": "a", "point": [0, 0]}]), "probes[0].point"),
        (lambda d: d.update(load_steps={"count": 0}), "load_steps.count"),
    ],
)
def test_request_validation_names_the_field(request_doc, mutate, path):
    d = _base(request_doc)
    mutate(d)
    with pytest.raises(DocumentError) as info:
        SimulationRequest.from_dict(d)
    assert info.value.path == path
    if path == "version":
        assert isinstance(info.value, UnsupportedVersion)


def test_request_by_mesh_id(request_doc):
    d = _base(request_doc)
    d.pop("mesh")
    d["mesh_id"] = "sha256:abc"
    req = SimulationRequest.from_dict(d)
    assert req.mesh is None and req.mesh_id == "sha256:abc"
    assert req.with_mesh(request_doc.mesh).mesh is request_doc.mesh


def _solution(S=2, P=5):
    rng = np.random.default_rng(0)
    return SolutionDocument(
        mesh_digest="d" * 64,
        outcome="converged",
        n_dofs=3 * P + 4,
        load_fraction=np.linspace(0.5, 1, S),
        parameters=rng.normal(size=(S, P, 3)),
        pressure_field=rng.normal(size=(S, 4)),
        newton_iterations=np.array([3, 4][:S]),
        residuals=[[1.0, 1e-3, 1e-9]] * S,
        loads={"endocardium": np.array([5.0, 10.0][:S])},
        cavity_volumes={"lv": np.array([1.0, 2.0][:S])},
        probes={"apex": rng.normal(size=(S, 3))},
        probe_strain={"apex": rng.normal(size=(S, 3, 3))},
        reference_cavity_volumes={"lv": 0.9},
        failure=None,
        timings={"total_s": 1.5},
    )


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_solution_round_trip(tmp_path, suffix):
    sol = _solution()
    back = SolutionDocument.from_dict(
        document_files.load(document_files.save(sol.to_dict(), tmp_path / f"s{suffix}"))
    )
    assert back.converged and back.n_steps == 2
    np.testing.assert_array_equal(back.parameters, sol.parameters)
    np.testing.assert_array_equal(back.probes["apex"], sol.probes["apex"])
    np.testing.assert_array_equal(back.probe_strain["apex"], sol.probe_strain["apex"])
    assert back.residuals == sol.residuals and back.timings == sol.timings


def test_solution_validation():
    d = _solution().to_dict()
    d["probes"] = {"apex": np.zeros((3, 3))}
    with pytest.raises(DocumentError) as info:
        SolutionDocument.from_dict(d)
    assert info.value.path == "probes.apex"
    d = _solution().to_dict()
    d["outcome"] = "maybe"
    with pytest.raises(DocumentError, match="outcome"):
        SolutionDocument.from_dict(d)
    d = _solution().to_dict()
    d["converged"] = False
    with pytest.raises(DocumentError, match="contradicts"):
        SolutionDocument.from_dict(d)
