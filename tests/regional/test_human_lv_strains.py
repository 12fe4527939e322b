"""The human LV beat's regional strains against the normal echo ranges (issue 24).

``examples/beat_lv.py`` on its defaults (6x3x1 human LV, the transverse active stress in the
wall's plane, base fixed, 3 beats at 1 ms): beat 3 at ES, engineering strain relative to ED,
full-wall volume means (docs/regional.md "On the human LV beat"). The ranges are the issue's
(−15 to −25 % circumferential, −12 to −22 % longitudinal; Yingchoncharoen et al. 2013's
meta-analysis gives GLS −15.9 to −22.1 %, GCS −20.9 to −27.8 %, radial +35.1 to +59.0 %).

What is checked is what the beat meets (measured: LV −17.1 / −14.1 / +49.1 % radial, mid ring
−20.8 / −15.7 %, apical −17.8 / −12.0 %), and the one deficit it still has is pinned as such, so
that a change that fixes or worsens it shows: the basal ring's circumferential strain −12.8 %.
About 4-6 min on 2 shared cores: a benchmark.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

pytestmark = pytest.mark.benchmark

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))


def check_human_lv(a, lv_metrics) -> None:
    """The assertions on an analysis ``a`` of the beat and its LV metrics (``edv`` mL, ``ef``)."""
    es = {q: dict(zip(a.regions, 100 * c[a.i_es], strict=True)) for q, c in a.curves.items()}
    circ, long_ = es["circumferential"], es["longitudinal"]
    assert -25 <= circ["LV"] <= -15 and -22 <= long_["LV"] <= -12, (circ["LV"], long_["LV"])
    assert 35 <= es["radial"]["LV"] <= 59  # inside the echo range
    for k in map(str, range(1, 17)):
        assert es["thickening"][k] > 20, k  # positive radial thickening everywhere
    for k in map(str, range(7, 13)):  # the mid ring: in range in both
        assert -25 <= circ[k] <= -15 and -22 <= long_[k] <= -12, (k, circ[k], long_[k])
    for k in map(str, range(13, 17)):  # apical: circumferential in range, longitudinal at its edge
        assert -25 <= circ[k] <= -15 and -22 <= long_[k] <= -11, (k, circ[k], long_[k])
    for k in map(str, range(1, 7)):  # basal: longitudinal in range, circumferential short (fixed base)
        assert -22 <= long_[k] <= -12 and -15 < circ[k] < -10, (k, circ[k], long_[k])
    # physiological pump: EF within the normal 52-72 %, EDV that of this small template
    assert 0.52 <= lv_metrics["ef"] <= 0.72 and 70 < lv_metrics["edv"] < 110, lv_metrics


def test_the_human_lv_reaches_the_normal_strains():
    from beat_lv import beat_request

    from shared.documents.simulation_request import SimulationRequest
    from solver_service.regional import analyse
    from solver_service.simulate import run_simulation

    req = SimulationRequest.from_dict(beat_request())
    with threadpool_limits(limits=1):
        sol = run_simulation(req)
    assert sol.converged
    a = analyse(req.mesh, sol, req.fibres)
    assert a.beat == 3
    check_human_lv(a, sol.beat["beats"][-1]["chambers"]["lv"])
    assert np.isfinite(a.work_kpa).all()
