"""Issue 14 against the real server: de-duplication, negotiation, HEAD, HDF5 XDMF, incidents."""

from __future__ import annotations

import io
import json
import logging
import threading
import zipfile

import httpx
import meshio
import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from service_process import inflation_request

from solver_service.api import errors
from solver_service.jobs.runner import task


def test_head_healthz(service):
    r = httpx.head(service.url + "/healthz")
    assert r.status_code == 200 and r.content == b""


def test_five_identical_requests_at_once_share_one_solve(service):
    # a value no other test submits; 200 steps keep the job active until all five have arrived
    # (with 2 steps it could finish first, and a late one then reused its result under a new id)
    body = inflation_request(pressure=0.3337, steps=200)
    out: list[dict] = []

    def submit() -> None:
        r = httpx.post(service.url + "/v1/simulations", json=body, timeout=120)
        out.append({"status": r.status_code, **r.json()})

    threads = [threading.Thread(target=submit) for _ in range(5)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert [o["status"] for o in out] == [202] * 5, out
    # Issue 26: five submitters, five jobs of their own, one solve (the first one's).
    ids = [o["id"] for o in out]
    assert len(set(ids)) == 5, out
    assert sorted(o["shared"] for o in out) == [False, True, True, True, True]
    (job,) = [o["id"] for o in out if not o["shared"]]
    with service.client() as c:
        finals = {i: c.wait(i, timeout_s=180) for i in ids}
        assert {f["state"] for f in finals.values()} == {"succeeded"}
        assert {f["follows"] for i, f in finals.items() if i != job} == {job}
        assert finals[job]["follows"] is None and finals[job]["attempts"] == 0
        # the one solve's result reaches every submitter
        results = {i: c.http.get(f"/v1/simulations/{i}/result").content for i in ids}
        assert len(set(results.values())) == 1
        # Once finished, an identical request is a new record reusing the result (no solve).
        again = c.http.post("/v1/simulations", json=body).json()
        assert again["id"] not in ids and again["reused_from"] in ids and again["shared"] is False
        # reuse=false always solves again.
        fresh = c.http.post("/v1/simulations", json=body, params={"reuse": "false"}).json()
        assert fresh["id"] not in (*ids, again["id"]) and fresh["reused_from"] is None
        c.http.delete(f"/v1/simulations/{fresh['id']}")


def test_a_shared_solve_is_cancelled_only_when_no_submitter_is_left(service):
    # Issue 26: the first submitter's DELETE cancelled the second's job (they had one id), and
    # the second's metadata was never stored.
    body = inflation_request(pressure=0.3341, steps=400)
    with service.client() as c:
        first = c.http.post("/v1/simulations", json={**body, "metadata": {"who": "first"}}).json()
        second = c.http.post("/v1/simulations", json={**body, "metadata": {"who": "second"}}).json()
        assert second["shared"] and second["id"] != first["id"]
        stored = json.loads((service.data_dir / "requests" / f"{second['id']}.json").read_text())
        assert stored["metadata"] == {"who": "second"}
        gone = c.http.delete(f"/v1/simulations/{first['id']}").json()
        assert gone["state"] == "cancelled" and "goes on" in gone["failure"]["message"]
        status = c.status(second["id"])
        assert status["state"] in ("queued", "running") and not status["cancel_requested"]
        # A third identical submission joins the solve the second one still follows.
        third = c.http.post("/v1/simulations", json=body).json()
        assert third["shared"] and c.status(third["id"])["follows"] == first["id"]
        c.http.delete(f"/v1/simulations/{second['id']}")
        assert c.status(third["id"])["state"] in ("queued", "running")
        c.http.delete(f"/v1/simulations/{third['id']}")  # the last one: the solve stops
        final = c.wait(third["id"], timeout_s=120)
        assert final["state"] == "cancelled"
        partial = c.http.get(f"/v1/simulations/{third['id']}/result")
        assert partial.status_code == 200  # the steps done before the stop
        assert c.status(second["id"])["state"] == "cancelled"


@pytest.fixture(scope="module")
def finished(service):
    with service.client() as c:
        job = c.submit(inflation_request(pressure=0.41, steps=2), reuse=False)
        assert c.wait(job, timeout_s=180)["state"] == "succeeded"
        return job


@pytest.mark.parametrize(
    ("accept", "status", "media"),
    [
        ("application/x-npz;q=0", 406, None),
        ("application/x-npz;q=0, application/json", 200, "application/json"),
        ("application/x-npz;q=0, */*;q=0.1", 200, "application/json"),
        ("application/json;q=0.1, application/x-npz", 200, "application/x-npz"),
        ("*/*", 200, "application/json"),
        ("text/csv", 406, None),
    ],
)
def test_result_accept_negotiation(service, finished, accept, status, media):
    r = httpx.get(f"{service.url}/v1/simulations/{finished}/result", headers={"Accept": accept})
    assert r.status_code == status, r.text[:300]
    if media:
        assert r.headers["content-type"].startswith(media)


def test_xdmf_with_hdf5_heavy_data_matches_the_xml_one(service, finished, tmp_path):
    base = f"{service.url}/v1/simulations/{finished}/result.xdmf"
    xml = httpx.get(base, params={"resolution": 2}, timeout=120)
    hdf = httpx.get(base, params={"resolution": 2, "heavy": "hdf5"}, timeout=120)
    assert xml.status_code == hdf.status_code == 200 and hdf.headers["content-type"] == "application/zip"
    (tmp_path / "xml").mkdir()
    (tmp_path / "xml" / "r.xdmf").write_bytes(xml.content)
    with zipfile.ZipFile(io.BytesIO(hdf.content)) as zf:
        assert sorted(zf.namelist()) == [f"{finished}.h5", f"{finished}.xdmf"]
        zf.extractall(tmp_path / "hdf")

    def read(path):
        with meshio.xdmf.TimeSeriesReader(path) as reader:
            points, cells = reader.read_points_cells()
            steps = [reader.read_data(k) for k in range(reader.num_steps)]
        return points, cells, steps

    p1, c1, s1 = read(tmp_path / "xml" / "r.xdmf")
    p2, c2, s2 = read(tmp_path / "hdf" / f"{finished}.xdmf")
    # XML holds decimal text of the same float64 values; binary is exact, so compare to 1e-12.
    np.testing.assert_allclose(p2, p1, rtol=0, atol=1e-12 * np.abs(p1).max())
    np.testing.assert_array_equal(c2[0].data, c1[0].data)
    assert [t for t, _, _ in s2] == pytest.approx([t for t, _, _ in s1], abs=1e-15)
    for (_, d1, _), (_, d2, _) in zip(s1, s2, strict=True):
        np.testing.assert_allclose(d2["displacement"], d1["displacement"], rtol=0, atol=1e-12)
    bad = httpx.get(base, params={"heavy": "zip"})
    assert bad.status_code == 422 and bad.json()["detail"][0]["path"] == "query.heavy"


def test_an_unexpected_error_is_a_500_with_an_incident_id(caplog):
    app = FastAPI()
    errors.install(app)

    @app.get("/boom")
    def boom() -> None:
        raise RuntimeError("cannot open /srv/hermite/secret/results/x.npz")

    with caplog.at_level(logging.ERROR, logger="hermite_heart.incident"):
        r = TestClient(app, raise_server_exceptions=False).get("/boom")
    assert r.status_code == 500
    incident = r.json()["incident"]
    assert "/srv" not in r.text and "Traceback" not in r.text and "RuntimeError" not in r.text
    logged = "\n".join(rec.getMessage() for rec in caplog.records)
    assert incident in logged and "Traceback" in logged and "/srv/hermite/secret" in logged


class _Channel:
    def __init__(self) -> None:
        self.events: list[dict] = []

    def report(self, job_id, event):
        self.events.append(event)

    def should_stop(self, job_id):
        return False

    def checkpoint(self, job_id, blob):
        pass


def test_a_failed_job_shows_a_reason_and_an_incident_not_a_traceback(capfd):
    out = task.solve("f" * 32, b"{not json", None, _Channel())
    failure = out["failure"]
    assert out["state"] == "failed" and failure["reason"] == "JSONDecodeError" and failure["incident"]
    assert "traceback" not in failure and "Traceback" not in json.dumps(failure)
    err = capfd.readouterr().err
    assert failure["incident"] in err and "Traceback" in err  # the server log has the details


def test_a_validation_past_its_time_limit_is_stopped_and_refused():
    from shared.documents.errors import DocumentError
    from solver_service.jobs.validator import Validator

    v = Validator(workers=1, timeout_s=0.05)  # below a validation of this mesh (0.1-0.5 s)
    try:
        big = inflation_request(circumferential=12, longitudinal=8)
        with pytest.raises(DocumentError, match=r"longer than 0\.05 s") as err:
            v.run(big)
        assert err.value.path == "$"
        v.timeout_s = 120.0
        assert len(v.run(inflation_request()).request_hash) == 64  # a fresh helper took the slot
    finally:
        v.shutdown()


@pytest.mark.benchmark
def test_xdmf_hdf5_against_xml_at_resolution_8(service):
    """Size and time of the two XDMF flavours for a 72-element LV, 4 load steps, resolution 8."""
    import time

    with service.client() as c:
        job = c.submit(inflation_request(circumferential=12, longitudinal=6, steps=4), reuse=False)
        assert c.wait(job, timeout_s=600)["state"] == "succeeded"
    base = f"{service.url}/v1/simulations/{job}/result.xdmf"
    sizes, times = {}, {}
    for heavy in ("xml", "hdf5"):
        t = time.perf_counter()
        r = httpx.get(base, params={"resolution": 8, "heavy": heavy}, timeout=600)
        times[heavy] = time.perf_counter() - t
        assert r.status_code == 200
        sizes[heavy] = len(r.content)
    print(
        f"\nXDMF resolution 8: xml {sizes['xml'] / 1e6:.1f} MB in {times['xml']:.2f} s, "
        f"hdf5 zip {sizes['hdf5'] / 1e6:.1f} MB in {times['hdf5']:.2f} s "
        f"(x{sizes['xml'] / sizes['hdf5']:.1f} smaller, x{times['xml'] / times['hdf5']:.1f} faster)"
    )
    assert sizes["hdf5"] < sizes["xml"]


def test_a_small_request_overtakes_two_slow_ones_in_the_fast_lane():
    import time

    from shared.documents.document_files import to_jsonable
    from shared.templates import lv_ellipsoid
    from solver_service.jobs.validator import Validator

    v = Validator(workers=2, timeout_s=300.0, fast_lane_elements=500)
    try:
        v.run(inflation_request())  # warm every lane up (the first small one may take either)
        v.run(inflation_request(pressure=0.2))
        big = inflation_request()
        big["mesh"] = to_jsonable(lv_ellipsoid(circumferential=20, longitudinal=9, transmural=3).to_dict())
        t0 = time.perf_counter()
        v.run(big)
        slow = time.perf_counter() - t0  # one large validation alone
        threads = [threading.Thread(target=v.run, args=(big,)) for _ in range(2)]
        for t in threads:
            t.start()
        time.sleep(0.3)  # both general slots are busy now
        t0 = time.perf_counter()
        v.run(inflation_request(pressure=0.3))
        fast = time.perf_counter() - t0
        for t in threads:
            t.join()
        print(f"\nlarge validation alone {slow:.2f} s; small one behind two large: {fast:.2f} s")
        assert fast < min(1.0, 0.5 * slow), (fast, slow)
    finally:
        v.shutdown()


def test_a_job_past_its_time_limit_is_stopped_and_fails(tmp_path):
    from service_process import ServiceProcess

    from shared.documents.document_files import loads_npz
    from shared.documents.solution_document import SolutionDocument

    svc = ServiceProcess(tmp_path / "data", workers=1, env={"HERMITE_HEART_MAX_JOB_S": "6"}).start()
    try:
        with svc.client() as c:
            # 5000 steps: minutes of work even for the compiled kernels on a quiet machine (400
            # finished inside the 6 s limit once assembly was compiled)
            job = c.submit(inflation_request(pressure=0.2, steps=5000), reuse=False)
            final = c.wait(job, timeout_s=180)
            assert final["state"] == "failed" and final["failure"]["reason"] == "time limit", final
            assert final["finished"] - final["started"] < 60  # stopped at a load step soon after 6 s
            partial = SolutionDocument.from_dict(loads_npz(c.download(job, "npz")))
            # the converged steps are kept (none if the machine is so loaded that the first
            # step took the whole 6 s); never all 5000
            assert partial.outcome == "cancelled" and partial.n_steps < 5000
    finally:
        svc.stop()
