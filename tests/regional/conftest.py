"""A tiny infarcted LV beat shared by the regional tests (one run per session, ~8 s)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from regional_beats import tiny_infarct_request


@pytest.fixture(scope="session")
def infarct_beat():
    """(request dict, SolutionDocument) of :func:`regional_beats.tiny_infarct_request`."""
    from shared.documents.document_files import dumps_npz, loads_npz
    from shared.documents.simulation_request import SimulationRequest
    from shared.documents.solution_document import SolutionDocument
    from solver_service.simulate import run_simulation

    req = tiny_infarct_request()
    with threadpool_limits(limits=1):
        sol = run_simulation(SimulationRequest.from_dict(req))
    assert sol.converged
    return req, SolutionDocument.from_dict(loads_npz(dumps_npz(sol.to_dict())))
