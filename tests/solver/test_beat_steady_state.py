"""The beat's periodic steady state: the EDV criterion (``beat.steady_state_ml``) and the strict one
(``beat.steady_state_pct``: stroke work and peak pressure too), :func:`solver_service.protocols.
beat_end.steady`.

BEATS are the LV metrics of eight beats of the coarse human LV (tests/solver/lv_beat_fixture.py,
4x2x1, dt 4 ms, dt_max 8 ms, two 0D pre-run beats; 762 s wall at load average 18, 2026-12-24):
its EDV settles before its work and peak pressure do (beat 3: EDV +0.43 mL but work +1.56 %), which
is what the strict criterion is for (docs/reproduction-metrics.md §2e).
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import pytest

from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from solver_service.protocols.beat_end import steady

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lv_beat_fixture import beat_request

# (EDV mL, stroke work kPa·mL, peak pressure mmHg) of beats 1-8
BEATS = [
    (79.0024, 370.3941, 103.2153),
    (83.4997, 369.1716, 89.2853),
    (83.9280, 374.9325, 84.7644),
    (84.2873, 365.2504, 82.7017),
    (84.5878, 361.2981, 81.8713),
    (84.8380, 359.9527, 81.6221),
    (85.0491, 359.8991, 81.6356),
    (85.2267, 360.3947, 81.7582),
]


def _metrics(edv, work, peak):
    return {"chambers": {"lv": {"edv": edv, "work_kpa_ml": work, "peak_pressure": peak}}}


def _stop(beat: dict) -> int:
    """The beat (1-based) after which a run with this criterion stops."""
    for k in range(1, len(BEATS)):
        if steady(_metrics(*BEATS[k - 1]), _metrics(*BEATS[k]), ["lv"], beat):
            return k + 1
    return len(BEATS)


def _change_pct(k: int) -> float:
    """The largest relative change (%) of work and peak pressure into beat k (1-based)."""
    a, b = BEATS[k - 2], BEATS[k - 1]
    return max(abs(100.0 * (b[i] / a[i] - 1.0)) for i in (1, 2))


def test_strict_criterion_stops_later_and_at_a_smaller_change():
    by_edv = _stop({"steady_state_ml": 0.5})
    strict = _stop({"steady_state_ml": 0.5, "steady_state_pct": 0.5})
    assert by_edv == 3  # EDV +0.43 mL: steady by volume while the work still moves 1.56 %
    assert strict == 6 > by_edv
    assert _change_pct(strict) < 0.5 < _change_pct(by_edv)
    assert _stop({"steady_state_ml": 0.5, "steady_state_pct": 0.2}) == 7  # stricter: later still
    # the EDV criterion still holds under the strict one: a large pct is the EDV rule alone
    assert _stop({"steady_state_ml": 0.5, "steady_state_pct": 100.0}) == by_edv
    assert _stop({"steady_state_ml": 0.1, "steady_state_pct": 100.0}) == 8


def test_steady_state_pct_is_parsed_optional_and_checked():
    doc = beat_request((4, 2, 1), beats=1, dt=0.002, prerun_beats=2, state_every_ms=20.0)
    plain = SimulationRequest.from_dict(doc)
    assert "steady_state_pct" not in plain.beat and plain.beat["steady_state_ml"] == 1.0
    strict = copy.deepcopy(doc)
    strict["beat"]["steady_state_pct"] = 0.1
    r = SimulationRequest.from_dict(strict)
    assert r.beat["steady_state_pct"] == 0.1 and r.digest() != plain.digest()
    for bad in (0.0, -1.0, 1000.0, "x"):
        strict["beat"]["steady_state_pct"] = bad
        with pytest.raises(DocumentError, match=r"beat\.steady_state_pct"):
            SimulationRequest.from_dict(strict)


@pytest.mark.parametrize("moving", ["edv", "work_kpa_ml", "peak_pressure"])
@pytest.mark.parametrize("chamber", ["lv", "rv"])
def test_each_quantity_of_each_chamber_can_hold_the_run_back(moving, chamber):
    # two chambers settled except one quantity of one of them, which moved 1 % (1 mL for the
    # EDV): the strict criterion at 0.5 % / 0.5 mL is not met; with that quantity settled it is
    settled = {"edv": 100.0, "work_kpa_ml": 500.0, "peak_pressure": 120.0}
    before = {"chambers": {"lv": dict(settled), "rv": dict(settled)}}
    after = copy.deepcopy(before)
    after["chambers"][chamber][moving] *= 1.01
    beat = {"steady_state_ml": 0.5, "steady_state_pct": 0.5}
    assert not steady(before, after, ["lv", "rv"], beat)
    after["chambers"][chamber][moving] = settled[moving] * 1.001
    assert steady(before, after, ["lv", "rv"], beat)
