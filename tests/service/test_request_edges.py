"""Request edges against the real server (issue 26, findings 4, 8 and 9).

``Last-Event-ID`` values that are no event id, oversized and too many header fields, a client
leaving mid-upload, a malformed ``Accept`` weight, ``t=inf``, and error messages that name the
service's own URLs.
"""

from __future__ import annotations

import socket
import time

import httpx
import pytest
from service_process import inflation_request


@pytest.fixture(scope="module")
def done_job(service):
    with service.client() as c:
        job = c.submit(inflation_request(pressure=0.4213, steps=1), reuse=False)
        assert c.wait(job, timeout_s=180)["state"] == "succeeded"
        return job


@pytest.mark.parametrize("value", ["²", "٣", "1" * 19, str(2**63), "-1", "1e3", "0x10"])
def test_a_last_event_id_that_is_no_event_id_is_a_400(service, done_job, value):
    # Before: "²" passed str.isdigit and int() raised (500); 2**63 overflowed SQLite after the
    # 200 had gone out, cutting the stream.
    r = httpx.get(
        f"{service.url}/v1/simulations/{done_job}/events",
        headers={"Last-Event-ID": value.encode()},  # UTF-8 bytes on the wire
        timeout=30,
    )
    assert r.status_code == 400, (value, r.status_code, r.text[:200])
    assert "Last-Event-ID" in r.json()["detail"]


def test_a_valid_last_event_id_replays_what_came_after_it(service, done_job):
    with httpx.Client(base_url=service.url, timeout=30) as http:
        full = http.get(f"/v1/simulations/{done_job}/events").text
        ids = [int(line[4:]) for line in full.splitlines() if line.startswith("id: ")]
        assert len(ids) >= 2
        after = http.get(f"/v1/simulations/{done_job}/events", headers={"Last-Event-ID": str(ids[0])}).text
        again = [int(line[4:]) for line in after.splitlines() if line.startswith("id: ")]
        assert again and min(again) > ids[0] and "event: end" in after


def test_too_many_header_fields_are_a_431(service):
    headers = [(f"x-h{i}", "v") for i in range(200)]  # 2 KB in all: under the block limit
    r = httpx.get(service.url + "/healthz", headers=headers)
    assert r.status_code == 431 and "header fields" in r.json()["detail"]
    many = [(f"x-h{i}", "v") for i in range(10_000)]  # the 10 000 (over the block limit too)
    assert 400 <= httpx.get(service.url + "/healthz", headers=many).status_code < 500
    assert httpx.get(service.url + "/healthz").status_code == 200


def test_an_oversized_header_block_is_refused_by_the_server(service):
    # uvicorn's h11 stops reading a header block that is still incomplete past max_header_bytes
    # (64 KiB): a 400 and the connection closed, often while the client is still sending (a
    # reset); a block that arrived whole is measured by HeaderLimit (431). Before, a 50 MB
    # header was a 200.
    for size in (100 * 1024, 1 << 20):
        try:
            r = httpx.get(service.url + "/healthz", headers={"x-big": "a" * size})
        except (httpx.ReadError, httpx.WriteError, httpx.RemoteProtocolError):
            pass  # refused before it was all read
        else:
            assert r.status_code in (400, 431), (size, r.status_code)
        assert httpx.get(service.url + "/healthz").status_code == 200


def test_a_client_leaving_mid_upload_is_no_incident(service):
    before = service.log.read_text(errors="replace").count("incident")
    with socket.create_connection(("127.0.0.1", service.port)) as s:
        s.sendall(
            b"POST /v1/simulations HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b"Content-Length: 100000\r\n\r\n" + b'{"format": "hermite'
        )
        time.sleep(0.3)
    time.sleep(1.0)
    assert httpx.get(service.url + "/healthz").status_code == 200
    assert service.log.read_text(errors="replace").count("incident") == before


@pytest.mark.parametrize("accept", ["application/json;q=abc", "application/x-npz;q=2"])
def test_a_malformed_accept_weight_is_a_400_not_a_406(service, done_job, accept):
    r = httpx.get(f"{service.url}/v1/simulations/{done_job}/result", headers={"Accept": accept})
    assert r.status_code == 400 and "malformed Accept header" in r.json()["detail"]


@pytest.mark.parametrize("t", ["inf", "-inf", "nan", "1e999"])
def test_a_non_finite_time_is_a_422(service, done_job, t):
    r = httpx.get(f"{service.url}/v1/simulations/{done_job}/result.vtu", params={"t": t})
    assert r.status_code == 422 and r.json()["detail"][0]["path"] == "query.t"


def test_messages_keep_the_services_own_urls(service):
    body = {**inflation_request(pressure=0.5, steps=1), "mesh_id": "not-an-id"}
    del body["mesh"]
    r = httpx.post(service.url + "/v1/simulations", json=body, timeout=60)
    assert r.status_code == 422
    (item,) = r.json()["detail"]
    assert item["path"] == "mesh_id" and "POST /v1/meshes" in item["message"], item


def test_a_wait_on_a_job_that_never_changes_keeps_its_deadline(service):
    # Found with issue 26's orphan test: ServiceClient.wait checked its deadline only when a
    # status event came, so a job without changes (its stream sends keep-alives only) hung it.
    with service.client() as c:
        busy = [
            c.submit(inflation_request(pressure=0.4301 + 0.001 * k, steps=400), reuse=False) for k in range(2)
        ]
        queued = c.submit(inflation_request(pressure=0.4311, steps=1), reuse=False)
        try:
            assert c.status(queued)["state"] == "queued"  # both workers are busy
            t0 = time.monotonic()
            with pytest.raises(TimeoutError):
                c.wait(queued, timeout_s=1.0)
            assert time.monotonic() - t0 < 1.0 + 15.0 + 5.0  # one keep-alive interval (15 s) at most
        finally:
            for job in (*busy, queued):
                c.cancel(job)
