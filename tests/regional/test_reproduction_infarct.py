"""The reproduction's infarcted heart (issue 24): on the coarse biventricular mesh of
``reproduce jafari2019`` with its grown infarct, the infarct shortens and thickens less than the
remote wall. One beat, ~9 min on 2 shared cores (docs/regional.md): a benchmark; the default
suite checks the same on a tiny LV (test_regional_beat.py)."""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_limits

pytestmark = pytest.mark.benchmark


def test_the_reproductions_infarct_shortens_less_than_the_remote_wall(tmp_path):
    from shared.documents.simulation_request import SimulationRequest
    from solver_service.regional import analyse
    from solver_service.reproduction.jafari2019 import Options, prepare
    from solver_service.reproduction.protocol import jafari_request
    from solver_service.simulate import run_simulation

    mesh, _, _ = prepare(
        Options(out=tmp_path, mesh="biventricular", resolution="coarse", unloading_check=False)
    )
    req = jafari_request(mesh, beats=1, infarct_set="infarct", fit="first-beat")
    with threadpool_limits(limits=1):
        sol = run_simulation(SimulationRequest.from_dict(req))
    assert sol.converged
    a = analyse(mesh, sol, req["fibres"])
    es = {q: dict(zip(a.regions, 100 * c[a.i_es], strict=True)) for q, c in a.curves.items()}
    # measured (2026-12-24): fibre −1.4 % infarct vs −13.0 % remote, thickening +3.1 vs +24.3 %,
    # work 1.34 vs 3.84 kPa; the margins leave room for solver changes, not for a swap
    assert es["fibre"]["infarct"] > es["fibre"]["remote"] + 5
    assert es["circumferential"]["infarct"] > es["circumferential"]["remote"] + 5
    assert es["thickening"]["infarct"] < es["thickening"]["remote"] - 10
    j, k = a.regions.index("infarct"), a.regions.index("remote")
    assert a.work_kpa[j] < 0.6 * a.work_kpa[k]
    assert "RV" in a.regions and es["fibre"]["RV"] < -5  # the RV contracts too
