"""A beat job that fails with an exception mid-run keeps every converged step (issue 26's leftover).

The failure is a real one: the circulation's LV block has v0 = 150 mL, so after beat 1 the
``first-beat`` fit (protocols/circulation_seed.py ``fit_elastance``) finds the FE end-diastolic
volume (about 66 mL) below v0 and raises ValueError inside the time loop, after a whole beat of
converged steps. Before issue 27 the job's result held only its last checkpoint's steps (or
nothing, 404, before the first checkpoint); now run_beat hands its converged steps with the
exception (``exc.partial_solution``) and the worker stores them as the failed job's result.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest
from service_process import ServiceProcess
from threadpoolctl import threadpool_limits

from shared.documents.simulation_request import SimulationRequest
from shared.documents.solution_document import SolutionDocument

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_beat_jobs import tiny_beat


def failing_beat() -> dict:
    doc = tiny_beat(beats=2)
    doc["beat"]["circulation"]["parameters"] = {"lv": {"v0": 150.0}}
    return doc


def in_process(doc: dict) -> tuple[Exception, SolutionDocument]:
    from solver_service.simulate import run_simulation

    with threadpool_limits(limits=1), pytest.raises(ValueError, match="not above v0") as err:
        run_simulation(SimulationRequest.from_dict(doc))
    return err.value, err.value.partial_solution


def test_a_beat_that_raises_mid_run_hands_over_its_converged_steps():
    exc, partial = in_process(failing_beat())
    assert partial.outcome == "failed" and partial.beat.get("resume") is None
    f = partial.failure
    assert f["stage"] == "beat" and f["reason"] == "ValueError" and "v0 = 150" in f["message"]
    # the whole first beat converged: its last state is t = 0.5 s, its metrics are there
    assert partial.series["t"][-1] == pytest.approx(0.5) and f["last_converged_t"] == pytest.approx(0.5)
    assert len(partial.beat["beats"]) == 1 and partial.n_steps >= 2
    assert "v0 = 150" in str(exc)


@pytest.mark.slow
def test_a_failed_beat_job_keeps_every_converged_step(tmp_path):
    doc = failing_beat()
    _, direct = in_process(doc)
    # checkpoints every 0.2 s: the beat (~30 steps, seconds here) is checkpointed several times
    # before it fails, so a result of the last checkpoint would miss the steps after it
    svc = ServiceProcess(tmp_path / "data", env={"HERMITE_HEART_CHECKPOINT_S": "0.2"}).start()
    try:
        with svc.client() as c:
            job = c.submit(doc, reuse=False)
            deadline = time.monotonic() + 240
            while c.status(job)["state"] in ("queued", "running") and time.monotonic() < deadline:
                time.sleep(0.1)
            status = c.status(job)
            assert status["state"] == "failed", status
            assert "not above v0" in status["failure"]["message"]
            assert "converged before it are in the result" in status["failure"]["message"]
            result = SolutionDocument.from_dict(c.result(job))
    finally:
        svc.stop()
    assert result.outcome == "failed"
    # every converged step, the same as the run in this process (full Newton: resumed segments
    # repeat the same operations, so the series agree to round-off, 1e-8 as the resume tests)
    assert len(result.series["t"]) == len(direct.series["t"])
    assert result.series["t"][-1] == pytest.approx(0.5)
    for key in ("t", "lv.v_ml", "lv.p_kpa", "volumes_ml"):
        np.testing.assert_allclose(result.series[key], direct.series[key], rtol=0, atol=1e-8)
    assert result.n_steps == direct.n_steps and len(result.beat["beats"]) == 1
    # it ran in segments (stopped for checkpoints and resumed): the steps after the last
    # checkpoint are the ones a result of that checkpoint would have lost
    segments = result.beat["resumed_at_steps"]
    assert segments and segments[-1] < len(result.series["t"]) - 1
    print(f"\n{len(result.series['t']) - 1} converged steps kept; checkpoints at steps {segments}")
