"""A secant step that fails is tried once more by full Newton before it is cut (protocols/time_step.py).

The case is real: the human LV on the lid-held free base (``examples/beat_lv.py --base lid-held``,
6×3×1, docs/lid-load.md). On d83892b its coupled secant reached, at t = 0.031 s (isovolumic
contraction), an iterate where even a fresh tangent's direction found no decrease of the merit;
four halvings of the step did not help and the beat failed ("line search failed", worst element 2),
while the same request with ``strategy: newton`` completed the beat (EDV 87.5 mL, EF 56.4 %). The run
here goes to t = 0.04 s (the inflation and ~40 steps; ~15 s of CPU) and must not fail; the count of
rescued steps in the checkpoint shows the fallback is what carried it, so that a later change that
makes the secant pass this step on its own is seen (then this test needs a new case, not a looser
assertion).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))

T_STOP = 0.04  # s: past the step that failed (t = 0.0309 s)


@pytest.fixture(scope="module")
def stopped_run():
    from beat_lv import beat_request

    from shared.documents.simulation_request import SimulationRequest
    from solver_service.protocols.beat import run_beat

    doc = beat_request(beats=1, base="lid-held")
    request = SimulationRequest.from_dict(doc)
    seen: dict[str, float] = {"t": 0.0}

    def progress(event):
        if event.get("accepted"):
            seen["t"] = float(event["t"])

    return run_beat(request, progress=progress, should_stop=lambda: seen["t"] >= T_STOP)


def test_the_lid_held_beat_passes_the_step_where_the_secant_failed(stopped_run):
    sol = stopped_run
    assert sol.outcome == "cancelled", (sol.outcome, sol.failure)
    resume = sol.beat["resume"]
    assert resume["t"] >= T_STOP
    # the step the secant could not take was taken by full Newton (not by halving it)
    assert resume["beat_newton_rescues"] >= 1
