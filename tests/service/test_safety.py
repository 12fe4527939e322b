"""Safety against a real server: the bearer token on every route, body limits, ids never paths."""

from __future__ import annotations

import time

import httpx
import pytest
from service_process import TOKEN, ServiceProcess

ROUTES = [
    "/healthz",
    "/v1/version",
    "/openapi.json",
    "/docs",
    "/v1/simulations/" + "0" * 32,
    "/v1/sweeps/" + "0" * 32,
    "/v1/meshes/" + "0" * 32,
    "/no/such/route",
]


@pytest.fixture(scope="module")
def guarded(tmp_path_factory):
    svc = ServiceProcess(
        tmp_path_factory.mktemp("guarded") / "data",
        token=TOKEN,
        workers=1,
        env={"HERMITE_HEART_MAX_BODY_BYTES": "65536"},
    ).start()
    yield svc
    svc.stop()


@pytest.mark.parametrize("path", ROUTES)
def test_every_route_checks_the_token(guarded, path):
    for headers in ({}, {"Authorization": "Bearer wrong-token-0123456789"}, {"Authorization": TOKEN}):
        r = httpx.get(guarded.url + path, headers=headers)
        assert r.status_code == 401 and "token" in r.json()["detail"]
    r = httpx.post(
        guarded.url + "/v1/simulations", content=b"{}", headers={"Content-Type": "application/json"}
    )
    assert r.status_code == 401
    ok = httpx.get(guarded.url + path, headers={"Authorization": f"Bearer {TOKEN}"})
    assert ok.status_code != 401


def test_two_authorization_headers_are_a_400(guarded):
    # Issue 26: the last one won; which one counts would depend on any proxy in front.
    good = f"Bearer {TOKEN}"
    for pair in ([good, good], ["Bearer wrong-token-0123456789", good], [good, "Bearer x"]):
        r = httpx.get(guarded.url + "/healthz", headers=[("Authorization", v) for v in pair])
        assert r.status_code == 400 and "Authorization" in r.json()["detail"], pair
    assert httpx.get(guarded.url + "/healthz", headers={"Authorization": good}).status_code == 200


def test_body_limit_by_header_and_by_stream(guarded):
    auth = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
    big = b'{"pad": "' + b"x" * 70000 + b'"}'
    r = httpx.post(guarded.url + "/v1/simulations", content=big, headers=auth)
    assert r.status_code == 413 and "limit" in r.json()["detail"]

    def chunks():  # no Content-Length: chunked transfer encoding
        for _ in range(20):
            yield b" " * 8192

    r = httpx.post(guarded.url + "/v1/meshes", content=chunks(), headers=auth)
    assert r.status_code == 413
    r = httpx.post(guarded.url + "/v1/meshes", content=iter([b'{"format": "nope"}']), headers=auth)
    assert r.status_code == 422  # a small chunked body still gets through to validation


def _outside_address() -> str:
    import socket

    psutil = pytest.importorskip("psutil")
    hosts = [
        a.address
        for addrs in psutil.net_if_addrs().values()
        for a in addrs
        if a.family == socket.AF_INET and not a.address.startswith("127.")
    ]
    if not hosts:
        pytest.skip("this machine has no non-loopback address to probe")
    return hosts[0]


def test_an_open_bind_works_only_with_the_token(tmp_path):
    host = _outside_address()
    svc = ServiceProcess(tmp_path / "data", workers=1, host="0.0.0.0", token=TOKEN).start()
    try:
        url = f"http://{host}:{svc.port}"
        assert httpx.get(f"{url}/healthz").status_code == 401
        assert httpx.get(f"{url}/v1/simulations/" + "0" * 32).status_code == 401
        ok = httpx.get(f"{url}/healthz", headers={"Authorization": f"Bearer {TOKEN}"})
        assert ok.status_code == 200 and ok.json()["status"] == "ok"
    finally:
        svc.stop()


def test_the_service_is_bound_to_loopback_only(service):
    host = _outside_address()
    with pytest.raises(httpx.ConnectError):
        httpx.get(f"http://{host}:{service.port}/healthz", timeout=2)


def test_a_full_queue_answers_429(tmp_path):
    from service_process import inflation_request

    svc = ServiceProcess(tmp_path / "data", workers=1, env={"HERMITE_HEART_MAX_QUEUED": "1"}).start()
    try:
        with svc.client() as c:
            first = c.submit(inflation_request(pressure=0.2, steps=400), reuse=False)  # runs (for seconds)
            deadline = time.monotonic() + 60
            while c.status(first)["state"] != "running" and time.monotonic() < deadline:
                time.sleep(0.05)
            c.submit(inflation_request(pressure=0.21, steps=400), reuse=False)  # waits: the queue is full
            r = c.http.post(
                "/v1/simulations", json=inflation_request(pressure=0.22), params={"reuse": "false"}
            )
            assert r.status_code == 429 and "limit" in r.json()["detail"] and r.headers["retry-after"]
            grid = {"request": inflation_request(), "grid": {"loads.0.value": [0.1, 0.2]}}
            assert c.http.post("/v1/sweeps", json=grid).status_code == 429
    finally:
        svc.stop()


@pytest.mark.parametrize("scheme", ["bearer", "BEARER", "Bearer  ", "bEaReR"])
def test_the_bearer_scheme_is_case_insensitive(guarded, scheme):
    # RFC 7235 §2.1: the auth-scheme is case-insensitive (and 1*SP may separate it).
    sep = "" if scheme.endswith(" ") else " "
    r = httpx.get(guarded.url + "/healthz", headers={"Authorization": f"{scheme}{sep}{TOKEN}"})
    assert r.status_code == 200
    for wrong in (f"Basic {TOKEN}", f"Bearer{TOKEN}", f"Bearer {TOKEN}x", f"Bearer {TOKEN[:-1]}"):
        assert httpx.get(guarded.url + "/healthz", headers={"Authorization": wrong}).status_code == 401
