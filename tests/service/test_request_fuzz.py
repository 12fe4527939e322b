"""Property-based fuzz of the simulation-request document against the real server (hypothesis).

Each example takes the small valid inflation request (mesh inline, or by ``mesh_id``) and
applies a few mutations at paths drawn from the document itself: replace a value by an
arbitrary JSON value (huge integers, NaN/inf tokens, unicode, nesting up to 1500 deep),
delete a field, add an unknown one, wrap a value in a list. The property: the answer is never
a 5xx and never carries a traceback or a server path; a 422 names at least one field.
Accepted jobs are cancelled at once (the fuzz is about the request path, not the solver).

Bounded in time (``FUZZ_SECONDS``, 20 s by default) and derandomised, so CI is reproducible;
``FUZZ_RANDOM=1 FUZZ_SECONDS=300`` explores further.
"""

from __future__ import annotations

import json
import os
import re
import time

import httpx
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from service_process import ROOT, inflation_request

FUZZ_SECONDS = float(os.environ.get("FUZZ_SECONDS", "20"))
LEAKS = ("Traceback", 'File "', str(ROOT), "site-packages", '.py"', ".py'")
BASE = inflation_request()


def _paths(doc, prefix=(), out=None):
    """Every (nested) key/index path of the document, the mesh arrays only down to one row."""
    out = [] if out is None else out
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append((*prefix, k))
            _paths(v, (*prefix, k), out)
    elif isinstance(doc, list) and doc:
        out.append((*prefix, 0))
        out.append((*prefix, len(doc) - 1))
        if not isinstance(doc[0], (int, float)):
            _paths(doc[0], (*prefix, 0), out)
    return out


PATHS = sorted(set(_paths(BASE)), key=repr)

leaves = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**25), max_value=10**25)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=40)
    | st.sampled_from(["endocardium", "base", "mixed", "penalty", "uniform", "land-helix", "x", "d1"])
)
json_values = st.recursive(
    leaves,
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=12,
)
deep = st.integers(min_value=1, max_value=1500).map(lambda n: f"__deep__{n}__")
mutation = st.tuples(
    st.sampled_from(["replace", "replace", "replace", "delete", "extra", "wrap"]),
    st.sampled_from(PATHS),
    json_values | deep,
)


def _apply(doc, op, path, value):
    node = doc
    for part in path[:-1]:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return
    last = path[-1]
    try:
        if op == "replace":
            node[last] = value
        elif op == "delete":
            del node[last]
        elif op == "extra" and isinstance(node, dict):
            node[f"unknown_{len(node)}"] = value
        elif op == "wrap":
            node[last] = [node[last]]
    except (KeyError, IndexError, TypeError):
        pass


def _encode(doc) -> bytes:
    text = json.dumps(doc, allow_nan=True)
    # "__deep__N__" stands for N nested lists (cheap to draw, hostile to send)
    return re.sub(r'"__deep__(\d+)__"', lambda m: "[" * int(m[1]) + "1" + "]" * int(m[1]), text).encode()


@pytest.fixture(scope="module")
def mesh_id(service):
    r = httpx.post(service.url + "/v1/meshes", json=BASE["mesh"], timeout=120)
    assert r.status_code in (200, 201), r.text
    return r.json()["id"]


def test_fuzzed_requests_never_get_a_server_error(service, mesh_id):
    deadline = time.monotonic() + FUZZ_SECONDS
    seen: dict[int, int] = {}
    http = httpx.Client(base_url=service.url, timeout=120)

    @settings(
        max_examples=int(os.environ.get("FUZZ_EXAMPLES", "1000")),  # after the deadline: no-ops
        phases=[Phase.generate],  # no shrinking against a live server: the failure shows the mutations
        deadline=None,
        derandomize=not os.environ.get("FUZZ_RANDOM"),  # FUZZ_RANDOM=1: new examples each run
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(st.lists(mutation, min_size=1, max_size=3), st.booleans())
    def one(mutations, by_reference):
        if time.monotonic() > deadline:
            return
        doc = json.loads(json.dumps(BASE))
        if by_reference:
            doc.pop("mesh")
            doc["mesh_id"] = mesh_id
        for op, path, value in mutations:
            if by_reference and path[0] == "mesh":
                path = ("mesh_id",)
            _apply(doc, op, path, value)
        r = http.post("/v1/simulations", content=_encode(doc), headers={"Content-Type": "application/json"})
        seen[r.status_code] = seen.get(r.status_code, 0) + 1
        assert r.status_code < 500, (mutations, r.text[:500])
        for leak in LEAKS:
            assert leak not in r.text, (leak, r.text[:500])
        if r.status_code == 422:
            detail = r.json()["detail"]
            assert isinstance(detail, list) and all(d["path"] and d["message"] for d in detail), detail
        elif r.status_code == 202:
            http.delete(f"/v1/simulations/{r.json()['id']}")

    try:
        one()
    finally:
        http.close()
    total = sum(seen.values())
    print(f"\nfuzz: {total} requests in {FUZZ_SECONDS:g} s, statuses {dict(sorted(seen.items()))}")
    assert total >= 50, seen  # the fuzz really ran
    assert seen.get(422, 0) > 0
