"""A tiny infarcted LV beat shared by the regional tests (one run per session, ~8 s)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))


def tiny_infarct_request() -> dict:
    """One 0.8 s beat of the 4x2x1 human LV with a 16 % anterior-apical infarct (contractility
    0.1, :mod:`solver_service.reproduction.infarct`), steps of 10-20 ms, full Newton, states every
    20 ms: coarse on purpose, the cheapest beat where the infarct's shortening differs."""
    from beat_lv import beat_request

    from shared.templates.lv_ellipsoid import lv_ellipsoid
    from solver_service.reproduction.infarct import grow_infarct
    from solver_service.reproduction.protocol import with_element_set

    doc = lv_ellipsoid(4, 2, 1, size="human")
    doc = with_element_set(doc, "infarct", grow_infarct(doc, 0.15).elements)
    req = beat_request(mesh_doc=doc, beats=1, dt=0.01, dt_max=0.02, prerun_beats=1, state_every_ms=20.0)
    req["solver"].pop("strategy", None)
    req["beat"].update(relaxed_after_s=0.0)
    req["beat"]["active"]["contractility"] = [{"element_set": "infarct", "scale": 0.1}]
    return req


@pytest.fixture(scope="session")
def infarct_beat():
    """(request dict, SolutionDocument) of :func:`tiny_infarct_request`."""
    from shared.document_files import dumps_npz, loads_npz
    from shared.simulation_request import SimulationRequest
    from shared.solution_document import SolutionDocument
    from solver_service.simulate import run_simulation

    req = tiny_infarct_request()
    with threadpool_limits(limits=1):
        sol = run_simulation(SimulationRequest.from_dict(req))
    assert sol.converged
    return req, SolutionDocument.from_dict(loads_npz(dumps_npz(sol.to_dict())))
