"""Beat jobs through a real service: checkpoint and resume mid-beat after a SIGKILL, progress
events with beat/t/phase/cavities, partial PV results while running, the cycle CSV, VTU/XDMF
in seconds, and sweeps over beat parameters."""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
from service_process import ServiceProcess
from threadpoolctl import threadpool_limits

from shared.document_files import loads_npz
from shared.simulation_request import SimulationRequest
from shared.solution_document import SolutionDocument

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
from beat_lv import beat_request


def tiny_beat(**beat) -> dict:
    """One 0.5 s beat of the 4x1x1 human LV in about 30 steps of 10-20 ms (full Newton).

    Coarse on purpose (the service, not the physiology, is under test): ``relaxed_after_s`` 0
    lets the step double to 20 ms outside valve events, so a beat costs ~10 s on this machine.
    """
    doc = beat_request((4, 1, 1), beats=1, dt=0.01, dt_max=0.02, prerun_beats=1, state_every_ms=20.0)
    doc["solver"].pop("strategy", None)  # full Newton: no linear-solver state across steps
    doc["beat"].pop("heart_rate_bpm")
    doc["beat"].update(cycle_length_s=0.5, relaxed_after_s=0.0, **beat)
    return doc


def uninterrupted(doc: dict) -> SolutionDocument:
    from solver_service.simulate import run_simulation

    with threadpool_limits(limits=1):
        return run_simulation(SimulationRequest.from_dict(doc))


def max_difference(a: SolutionDocument, b: SolutionDocument) -> float:
    """Largest absolute difference over states, times, series and per-beat p/V metrics."""
    diffs = [0.0]
    for name in ("time", "parameters", "pressure_field"):
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.shape == y.shape, name
        diffs.append(float(np.max(np.abs(x - y), initial=0.0)))
    assert set(a.series) == set(b.series)
    for key in a.series:
        assert a.series[key].shape == b.series[key].shape, key
        diffs.append(float(np.max(np.abs(a.series[key] - b.series[key]), initial=0.0)))
    assert len(a.beat["beats"]) == len(b.beat["beats"])
    for ma, mb in zip(a.beat["beats"], b.beat["beats"], strict=True):
        assert ma["steps"] == mb["steps"] and ma["newton_iterations"] == mb["newton_iterations"]
        for ch, m in ma["chambers"].items():
            diffs += [abs(v - mb["chambers"][ch][k]) for k, v in m.items() if isinstance(v, float)]
    return max(diffs)


@pytest.mark.slow
def test_a_beat_killed_mid_beat_resumes_and_equals_an_uninterrupted_one(tmp_path):
    t_start = time.monotonic()
    doc = tiny_beat()
    svc = ServiceProcess(tmp_path / "data", env={"HERMITE_HEART_CHECKPOINT_S": "1"}).start()
    try:
        with svc.client() as c:
            job = c.submit(doc, reuse=False)
            checkpoint = tmp_path / "data" / "checkpoints" / f"{job}.npz"
            deadline = time.monotonic() + 120
            step_at_kill = 0
            # kill once a checkpoint holds some time steps of the beat (not only the first)
            while time.monotonic() < deadline:
                if checkpoint.exists():
                    try:
                        partial = SolutionDocument.from_dict(loads_npz(checkpoint.read_bytes()))
                    except Exception:  # read while replaced: try again
                        partial = None
                    if partial is not None and partial.beat["resume"]["step"] >= 5:
                        step_at_kill = partial.beat["resume"]["step"]
                        break
                time.sleep(0.05)
            assert step_at_kill >= 5, "no mid-beat checkpoint within 120 s"
            status = c.status(job)
            assert status["state"] == "running"
            # the progress of a beat carries beat, time, phase and the cavities' p
            prog = status["progress"]
            assert prog["beat"] == 1 and 0.0 < prog["t"] < 0.5 and prog["phase"]
            assert "p_mmHg" in prog["cavities"]["lv"]
            workers = psutil.Process(svc.proc.pid).children(recursive=True)
            svc.kill(signal.SIGKILL)
            _gone, alive = psutil.wait_procs(workers, timeout=10)
            assert not alive
            killed_at = time.monotonic()

            svc.start()
            assert "resumes from its last checkpoint" in c.status(job)["note"]
            events = [e for e in c.events(job) if e.get("progress")]
            final = c.status(job)
            assert final["state"] == "succeeded", final
            resumed_wall = time.monotonic() - killed_at
            # it went on from the checkpoint's step, not from the inflation (step 1)
            steps = [e["progress"]["step"] for e in events if "step" in e["progress"]]
            assert steps and min(steps) > step_at_kill - 1
            result = SolutionDocument.from_dict(c.result(job))
        assert result.outcome == "converged" and result.beat.get("resume") is None
        direct = uninterrupted(doc)
        diff = max_difference(result, direct)
        print(
            f"\nSIGKILL at step {step_at_kill}; resumed run {resumed_wall:.1f} s; whole test "
            f"{time.monotonic() - t_start:.1f} s; max |resumed - uninterrupted| = {diff:.3e}"
        )
        # the same floating-point operations from the same values: equal to round-off (issue 13: 1e-8)
        assert diff <= 1e-8
        assert len(result.series["t"]) == len(direct.series["t"])
    finally:
        svc.stop()
