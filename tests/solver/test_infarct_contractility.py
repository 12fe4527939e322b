"""The infarct's contractility scale reaches the beat (physiology.md §2.6), in the default suite.

The scale (0.1 in the infarct's element set) travels from the request through
:func:`build_beat` into the Lumens stress of every Newton iteration and into the stored Gauss
fields. Thirty 2 ms steps of isovolumic contraction on the coarsest human LV, run twice — healthy,
and with a quarter of the elements infarcted — check each leg: the model's per-point scale; the
stored active tension against the §2.1 closed form with the scale, from the committed history;
and the mechanics itself, where the weaker wall raises the LV pressure less.
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from shared.documents.simulation_request import SimulationRequest
from shared.numerics.quadrature import gauss_tensor
from solver_service.mechanics import lumens as lm
from solver_service.mechanics.probes import deformation_at
from solver_service.protocols.beat import build_beat
from solver_service.simulate import build, run_simulation

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
from beat_lv import beat_request

T_STOP = 0.06  # s: 30 steps of 2 ms, isovolumic contraction (the LV pressure rises with T_a)
INFARCT = [0, 1]  # two of the 4x2x1 LV's eight elements
SCALE = 0.1


def _request(infarct: bool) -> dict:
    doc = beat_request((4, 2, 1), beats=1, dt=0.002, prerun_beats=2, state_every_ms=4.0, strategy=None)
    if infarct:
        doc["mesh"]["element_sets"]["infarct"] = INFARCT
        doc["beat"]["active"]["contractility"] = [{"element_set": "infarct", "scale": SCALE}]
    return doc


def _stopped(doc):
    seen = []

    def progress(event):
        if event.get("accepted"):
            seen.append(event)

    with threadpool_limits(limits=1):
        return run_simulation(
            SimulationRequest.from_dict(doc),
            progress=progress,
            should_stop=lambda: bool(seen) and seen[-1]["t"] >= T_STOP - 1e-9,
        )


@pytest.fixture(scope="module")
def runs():
    healthy, sick = _request(False), _request(True)
    return {"healthy": (healthy, _stopped(healthy)), "infarct": (sick, _stopped(copy.deepcopy(sick)))}


def test_the_model_carries_the_scale_per_point():
    model = build_beat(SimulationRequest.from_dict(_request(True)))
    c = model.contractility
    assert c.shape == (8, 64)
    np.testing.assert_array_equal(c[INFARCT], SCALE)
    np.testing.assert_array_equal(np.delete(c, INFARCT, axis=0), 1.0)


def test_the_stored_active_tension_is_scaled_in_the_infarct(runs):
    doc, sol = runs["infarct"]
    assert sol.outcome == "cancelled" and sol.time[-1] == pytest.approx(T_STOP)
    act = doc["beat"]["active"]
    lp = lm.LumensParameters(**act.get("parameters", {}))
    setup = build(SimulationRequest.from_dict(doc))
    mesh, frames = setup.mesh, setup.problem.frames
    X, x = mesh.element_values(), mesh.element_values(sol.parameters[-1])
    pts = gauss_tensor(4).points
    E, q = frames.shape[:2]
    ls = np.array(
        [
            [
                lp.ls_ref * np.linalg.norm(deformation_at(X, x, e, pts[g]) @ frames[e, g, :, 0])
                for g in range(q)
            ]
            for e in range(E)
        ]
    )
    lsc, c = sol.beat["resume"]["lumens"]["lsc"], sol.beat["resume"]["lumens"]["c"]
    scale = np.ones((E, q))
    scale[INFARCT] = SCALE
    want = np.where(
        lsc > lp.lsc0,
        lp.sigma_act * act["sigma_scale"] * scale * c * (lsc - lp.lsc0) * (ls - lsc) / lp.lse_iso,
        0.0,
    )
    got = sol.gauss_fields["active_tension"][-1]
    assert want[INFARCT].max() > 0.5  # kPa: contraction has begun in the infarct too
    # the solver's Gauss-point gradients and shared.numerics.geometry's differ by round-off only
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_the_infarcted_wall_raises_the_lv_pressure_less(runs):
    p = {k: sol.series["lv.p_kpa"] for k, (_, sol) in runs.items()}
    rise = {k: v[-1] - v[1] for k, v in p.items()}
    # the same end-diastolic state (the scale acts through C, which is ~C_rest before contraction)
    assert p["infarct"][1] == pytest.approx(p["healthy"][1], rel=1e-3)
    assert rise["healthy"] > 2.0  # kPa (~25 mmHg measured) in 60 ms of isovolumic contraction
    # a quarter of the wall at 10 % contraction: measured 0.92 of the healthy rise (the remote wall,
    # stretched more, pulls harder); with the scale ignored the two runs are identical to round-off
    assert rise["infarct"] < 0.97 * rise["healthy"], rise
