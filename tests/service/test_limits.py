"""Limits, physical checks, content negotiation and incident scrubbing, without a server (fast)."""

from __future__ import annotations

import copy
import json
import time

import numpy as np
import pytest
from service_process import inflation_request

from shared.documents.errors import DocumentError
from solver_service.api.negotiation import choose
from solver_service.jobs import checks, intake
from solver_service.jobs.incidents import scrub
from solver_service.json_text import parse_json, scan_json
from solver_service.limits import (
    DEFAULT_LIMITS,
    LimitError,
    Limits,
    check_request,
    estimate_cost,
)


# ---------------------------------------------------------------------- parse time
@pytest.mark.parametrize(
    ("text", "depth", "digits"),
    [
        (b"[]", 1, 0),
        (b'{"a": "[[[[{{{{"}', 1, 0),  # brackets inside strings do not nest
        (b'["\\"[[[", [1]]', 2, 0),  # an escaped quote does not end the string
        (b'["a\\\\", [[1]]]', 3, 0),  # an escaped backslash does not escape the quote
        (b"[" + b"9" * 25 + b"]", 1, 25),
        (b"[-" + b"9" * 25 + b"]", 1, 25),
        (b"[0." + b"1" * 40 + b", 1e" + b"2" * 30 + b"]", 1, 0),  # float digits are no integer
        (b'["' + b"1" * 40 + b'"]', 1, 0),  # nor are digits in a string
    ],
)
def test_scan_json_finds_depth_and_long_integers(text, depth, digits):
    assert scan_json(text, 18) == (depth, digits)
    json.loads(text)  # every sample is valid JSON


def test_scan_json_is_fast_on_hostile_text():
    # Unterminated escaped quotes made a regular-expression scan quadratic; this is linear.
    t = time.perf_counter()
    scan_json(b'"' + b'\\"' * 2_000_000)
    scan_json(b"[" * 4_000_000)
    assert time.perf_counter() - t < 5.0  # generous: a loaded 2-core machine; quadratic would be hours


@pytest.mark.parametrize(
    ("raw", "fragment"),
    [
        (b"[" * 100 + b"]" * 100, "nested 100 levels"),
        (b'{"n": ' + b"7" * 5000 + b"}", "5000 digits"),
        (b'{"x": NaN}', "NaN"),
        ('{"é": 1}'.encode("utf-16"), "UTF-8"),
        (b"\xef\xbb\xbf{}", "byte order mark"),
        (b'{"a": 1', "not valid JSON"),
    ],
)
def test_parse_json_refuses_before_building(raw, fragment):
    with pytest.raises(DocumentError, match=fragment) as err:
        parse_json(raw)
    assert err.value.path == "$"


def test_parse_json_keeps_what_is_within_the_limits():
    text = json.dumps({"a": [[[1, -2, 3.5e300]]], "n": 10**17, "s": "x" * 100})
    assert parse_json(text.encode()) == json.loads(text)


# ---------------------------------------------------------------------- dict checks
def test_overrides_are_checked():
    assert Limits().with_overrides({"max_nodes": 7}).max_nodes == 7
    with pytest.raises(ValueError, match="unknown limit"):
        Limits().with_overrides({"max_noodles": 7})
    with pytest.raises(ValueError, match="positive"):
        Limits().with_overrides({"max_nodes": 0})


def test_cost_estimate_names_every_factor():
    d = inflation_request()
    cost, _ = estimate_cost(d)
    n_par = len(d["mesh"]["parameters"])
    # penalty: no pressure unknowns; 2 load steps; min(25 iterations, estimate 8)
    assert cost == 3 * n_par * 2 * 8
    tight = DEFAULT_LIMITS.with_overrides({"max_cost": cost - 1})
    with pytest.raises(LimitError) as err:
        check_request(d, tight)
    paths = [p for p, _ in err.value.items]
    assert paths == ["mesh.parameters", "load_steps.count", "solver.max_iterations"]
    check_request(d, DEFAULT_LIMITS.with_overrides({"max_cost": cost}))  # the bound is inclusive


def test_beat_protocol_steps_count_in_the_cost():
    d = inflation_request()
    d["protocol"] = "beat"
    d["beat"] = {"beats": 3, "cycle_length_s": 0.8, "dt_s": 0.001, "inflation_steps": 4}
    cost, parts = estimate_cost(d)
    assert cost == 3 * len(d["mesh"]["parameters"]) * (3 * 800 + 4) * 8
    assert [p for p, _ in parts][1:3] == ["beat.beats", "beat.dt_s"]
    d["beat"]["dt_s"] = 1e-9  # 8e8 steps per beat
    with pytest.raises(LimitError) as err:
        check_request(d)
    assert err.value.path == "beat.dt_s"
    d["beat"] = {"beats": 10**6}
    with pytest.raises(LimitError) as err:
        check_request(d)
    assert err.value.path == "beat.beats"


# ---------------------------------------------------------------------- physical checks
def _prepare(**changes):
    d = copy.deepcopy(inflation_request())
    d.update(changes)
    return intake.prepare_resolved(d)


def test_valid_request_passes_every_check():
    assert len(_prepare().request_hash) == 64


@pytest.mark.parametrize(
    ("constraints", "free"),
    [
        ([], 6),
        ([{"face_set": "base", "components": [2]}], 3),  # in-plane translations and the twist
        ([{"face_set": "base", "components": [0, 2]}], 1),
        ([{"node_set": "apex", "components": [0, 1, 2], "labels": ["x"]}], 1),  # spin about the axis
    ],
)
def test_constraints_that_leave_rigid_motions_are_refused(constraints, free):
    with pytest.raises(DocumentError) as err:
        _prepare(constraints=constraints)
    assert err.value.path == "constraints" and f"leave {free} rigid-body" in err.value.message


def test_rigid_modes_are_exact_motions_of_the_mesh():
    # A rigid motion of the parameters moves every element value rigidly: check the rotation
    # mode against the element map (derivatives rotate with the positions).
    from shared.documents.mesh_document import MeshDocument

    mesh = MeshDocument.from_dict(inflation_request()["mesh"])
    modes = checks.rigid_modes(mesh)
    Xe = mesh.element_values()
    for k in range(6):
        du = modes[:, k].reshape(-1, 3)
        dXe = mesh.element_values(mesh.parameters + du) - Xe
        if k < 3:
            # translation: position slots (every 8th value) move alike, derivative slots stay
            derivative = np.arange(64) % 8 != 0
            assert np.allclose(dXe[:, ~derivative], dXe[0, 0]) and np.allclose(dXe[:, derivative], 0.0)
        else:
            # rotation: every element value v moves by s * (w x v), one scale s for all
            rot = np.cross(np.eye(3)[k - 3], Xe)
            s = np.vdot(dXe, rot) / np.vdot(rot, rot)
            assert np.allclose(dXe, s * rot, atol=1e-12 * np.abs(Xe).max())


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the degenerate helix divides by zero (refused)
def test_fibre_frames_and_cavities():
    with pytest.raises(DocumentError) as err:
        _prepare(fibres={"rule": "uniform", "fibre": [0, 0, 2], "sheet": [0, 0, -1e-3]})
    assert err.value.path == "fibres.sheet"
    _prepare(fibres={"rule": "uniform", "fibre": [0, 0, 2], "sheet": [0, 1e-3, 1]})  # slanted: fine
    with pytest.raises(DocumentError) as err:
        _prepare(fibres={"rule": "land-helix", "endo": [7, 17], "epi": [7, 17]})
    assert err.value.path == "fibres"
    d = inflation_request()
    d["mesh"]["cavities"] = {"lv": "base"}
    with pytest.raises(DocumentError) as err:
        intake.prepare_resolved(d)
    assert err.value.path == "mesh.cavities.lv"


# ---------------------------------------------------------------------- negotiation, incidents
@pytest.mark.parametrize(
    ("accept", "chosen"),
    [
        (None, "application/json"),
        ("*/*", "application/json"),
        ("application/x-npz", "application/x-npz"),
        ("application/x-npz;q=0", None),
        ("application/x-npz;q=0, */*", "application/json"),
        ("application/json;q=0.2, application/x-npz;q=0.8", "application/x-npz"),
        ("application/json;q=0, application/*", "application/x-npz"),
        ("text/html, application/xhtml+xml, */*;q=0.8", "application/json"),
        ("text/csv", None),
    ],
)
def test_accept_q_values(accept, chosen):
    offers = ["application/json", "application/x-npz", "application/npz", "application/octet-stream"]
    assert choose(accept, offers) == chosen


@pytest.mark.parametrize(
    "accept",
    [
        "application/json;q=abc",
        "application/x-npz;q=oops, application/json",
        "*/*;q=1.5",
        "application/json;q=-0",
        "application/json;q=0.1234",
    ],
)
def test_a_malformed_q_value_is_an_error_not_a_406(accept):
    # Issue 26: q=abc counted as q=0, so "application/json;q=abc" got a 406 blaming the offers.
    offers = ["application/json", "application/x-npz"]
    with pytest.raises(ValueError, match="malformed Accept header"):
        choose(accept, offers)


def test_scrub_removes_paths():
    text = 'Traceback:\n  File "/work/main/solver_service/x.py", line 3\nOSError: /srv/data/results/a.npz'
    out = scrub(text)
    assert "/work" not in out and "/srv" not in out and "x.py" not in out
    assert scrub("ratio 1/2 of a/b") == "ratio 1/2 of a/b"
