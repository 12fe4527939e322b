"""Physical bounds of the beat parameters at submission (issue 26, finding 5).

Before issue 26 each of these requests was accepted (202) and died in the worker with an
internal error (an overflow, a JSON float error, a singular cavity Schur complement); now
:func:`shared.physiology.bounds.check_beat` refuses them with the field path when the request
is parsed, before anything is queued.
"""

from __future__ import annotations

import copy
import sys
from dataclasses import asdict
from pathlib import Path

import httpx
import pytest

from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from shared.physiology.bounds import BEAT_BOUNDS, bound_of
from solver_service.circulation.parameters import R1Parameters
from solver_service.mechanics.lumens import LumensParameters

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
from beat_lv import beat_request


@pytest.fixture(scope="module")
def beat_doc() -> dict:
    return beat_request((4, 1, 1), beats=1, prerun_beats=1)


def _with(doc: dict, path: str, value: object) -> dict:
    out = copy.deepcopy(doc)
    node = out
    *parents, last = path.split(".")
    for part in parents:
        node = node.setdefault(part, {})
    node[last] = value
    return out


# The six values of the issue, each with the path its 422 must name.
EXTREMES = [
    ("beat.circulation.initial_state.p_sa", -1e6),
    ("beat.circulation.parameters.resistances.sys", 1e-300),
    ("beat.circulation.parameters.total_volume", 1e300),
    ("beat.active.sigma_scale", 1e300),
    ("beat.circulation.parameters.lv.eact", 1e300),
    ("beat.active.parameters.tau_r", 1e6),
]


@pytest.mark.parametrize(("path", "value"), EXTREMES, ids=[p for p, _ in EXTREMES])
def test_an_extreme_beat_value_is_refused_with_its_path(beat_doc, path, value):
    with pytest.raises(DocumentError) as err:
        SimulationRequest.from_dict(_with(beat_doc, path, value))
    assert err.value.path == path and "physical range" in err.value.message


def test_two_chambers_on_one_cavity_are_refused(beat_doc):
    doc = copy.deepcopy(beat_doc)
    doc["beat"]["fe_chambers"] = {"lv": "lv", "rv": "lv"}
    with pytest.raises(DocumentError) as err:
        SimulationRequest.from_dict(doc)
    assert err.value.path == "beat.fe_chambers.rv" and "own cavity" in err.value.message


def test_the_example_and_every_default_lie_inside_the_bounds(beat_doc):
    SimulationRequest.from_dict(beat_doc)  # the shipped example is accepted
    # Every default of the R1 circulation (physiology.md §3.1) and of Lumens (§2.1) is inside
    # its bound: a bound that refused a default would refuse every plain beat request.
    r1 = asdict(R1Parameters())
    checked = 0

    def walk(value: object, path: str) -> None:
        nonlocal checked
        if isinstance(value, dict):
            for k, v in value.items():
                walk(v, f"{path}.{k}")
            return
        bound = bound_of(path[len("beat.") :])
        if bound is not None:
            bound.check(float(value), path)  # type: ignore[arg-type]
            checked += 1

    for key, value in r1.items():
        if key == "initial":  # the request names the R1 initial state "initial_state"
            walk(value, "beat.circulation.initial_state")
        else:
            walk(value, f"beat.circulation.parameters.{key}")
    for key, value in asdict(LumensParameters()).items():
        walk(value, "beat.active.sigma_scale" if key == "sigma_scale" else f"beat.active.parameters.{key}")
    assert checked >= 40, checked  # every chamber, vessel, resistance, initial value, Lumens
    assert all(b.low < b.high for b in BEAT_BOUNDS.values())


@pytest.mark.parametrize(("path", "value"), EXTREMES[:5], ids=[p for p, _ in EXTREMES[:5]])
def test_the_service_refuses_them_before_queuing(service, beat_doc, path, value):
    r = httpx.post(service.url + "/v1/simulations", json=_with(beat_doc, path, value), timeout=120)
    assert r.status_code == 422, r.text[:300]
    assert [d["path"] for d in r.json()["detail"]] == [path]
