"""End to end against the real server and the real solver: submit, follow, fetch, cancel, sweep."""

from __future__ import annotations

import threading
import time

import meshio
import numpy as np
import pytest
from service_process import inflation_request

from shared.documents.document_files import loads_npz
from shared.documents.solution_document import SolutionDocument
from shared.service_client import ServiceError


@pytest.fixture(scope="module")
def inflated(service):
    """One small inflation, followed through its event stream."""
    with service.client() as c:
        job = c.submit(inflation_request(pressure=0.6, steps=3), reuse=False)
        events = list(c.events(job))
        return job, events


def test_events_follow_the_solve_to_the_end(inflated):
    _, events = inflated
    states = [e["state"] for e in events]
    assert states[-1] == "succeeded", events[-1]
    assert "running" in states
    fractions = [e["progress"]["load_fraction"] for e in events if e["progress"]]
    assert fractions and fractions == sorted(fractions) and fractions[-1] == pytest.approx(1.0)
    assert all(
        set(e["progress"]) >= {"step", "load_fraction", "newton_iteration", "residual", "elapsed_s"}
        for e in events
        if e["progress"]
    )


def test_a_stream_opened_after_the_end_replays_the_transitions(client, inflated):
    """A job faster than the stream's poll interval must still show every state it passed
    (the journal): opened after the job finished, the stream gives queued -> running ->
    succeeded with the final progress, and Last-Event-ID resumes after an id."""
    job, _ = inflated
    events = list(client.events(job))
    states = [e["state"] for e in events]
    assert states[0] == "queued" and "running" in states and states[-1] == "succeeded", states
    assert events[-1]["progress"]["load_fraction"] == pytest.approx(1.0)
    with client.http.stream(
        "GET", f"/v1/simulations/{job}/events", headers={"Last-Event-ID": "1"}, timeout=30
    ) as r:
        ids = [int(line[3:]) for line in r.iter_lines() if line.startswith("id:")]
    assert ids and ids[0] == 2 and ids == sorted(ids)


def test_result_in_every_format(client, inflated, tmp_path):
    job, _ = inflated
    as_json = SolutionDocument.from_dict(client.result(job))
    as_npz = SolutionDocument.from_dict(client.result(job, npz=True))
    assert as_json.outcome == as_npz.outcome == "converged" and as_json.n_steps == 3
    np.testing.assert_array_equal(as_json.parameters, as_npz.parameters)  # one document, two encodings
    # An inflation: the cavity grows monotonically with the pressure.
    vol = as_json.cavity_volumes["lv"]
    assert np.all(np.diff(vol) > 0) and vol[0] > as_json.reference_cavity_volumes["lv"]

    (tmp_path / "r.vtu").write_bytes(client.download(job, "vtu"))
    grid = meshio.read(tmp_path / "r.vtu")
    disp = grid.point_data["displacement"]
    assert grid.cells_dict["hexahedron"].shape[1] == 8 and np.abs(disp).max() > 1e-3

    (tmp_path / "r.xdmf").write_bytes(client.download(job, "xdmf"))
    with meshio.xdmf.TimeSeriesReader(tmp_path / "r.xdmf") as reader:
        points, _ = reader.read_points_cells()
        steps = [reader.read_data(k) for k in range(reader.num_steps)]
    assert [t for t, _, _ in steps] == pytest.approx(list(as_json.load_fraction))
    # The last XDMF state is the VTU state: same sampling, same displacement field.
    np.testing.assert_allclose(points + steps[-1][1]["displacement"], grid.points, atol=1e-9)

    lines = client.download(job, "csv").decode().splitlines()
    header = lines[0].split(",")
    rows = [dict(zip(header, line.split(","), strict=False)) for line in lines[1:]]
    assert len(rows) == 3
    np.testing.assert_allclose([float(r["cavity_volume.lv_mm3"]) for r in rows], vol, rtol=1e-15)
    np.testing.assert_allclose([float(r["load.endocardium_kPa"]) for r in rows], [0.2, 0.4, 0.6], rtol=1e-12)
    assert {"probe.equator_mid.x_mm", "probe.equator_mid.z_mm"} <= set(header)


def test_identical_request_reuses_the_result(client, inflated):
    job, _ = inflated
    again = client.submit(inflation_request(pressure=0.6, steps=3))
    status = client.status(again)
    assert again != job and status["state"] == "succeeded" and status["reused_from"] is not None
    assert client.download(again, "npz") == client.download(status["reused_from"], "npz")
    # Metadata is provenance, not content: it does not defeat the reuse.
    tagged = inflation_request(pressure=0.6, steps=3)
    tagged["metadata"] = {"who": "test"}
    assert client.status(client.submit(tagged))["reused_from"] is not None


def test_four_jobs_at_once_on_two_workers(client):
    pressures = [0.15, 0.3, 0.45, 0.6]
    ids: dict[float, str] = {}

    def go(p):
        ids[p] = client.submit(inflation_request(pressure=p, steps=2), reuse=False)

    threads = [threading.Thread(target=go, args=(p,)) for p in pressures]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    most_running = 0
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        states = [client.status(i)["state"] for i in ids.values()]
        most_running = max(most_running, states.count("running"))
        if all(s == "succeeded" for s in states):
            break
        assert not {"failed", "cancelled"} & set(states), states
        time.sleep(0.1)
    assert all(client.status(i)["state"] == "succeeded" for i in ids.values())
    assert 1 <= most_running <= 2  # the pool has two workers
    volumes = [client.result(ids[p])["cavity_volumes"]["lv"][-1] for p in pressures]
    assert volumes == sorted(volumes) and len(set(volumes)) == 4  # more pressure, more volume


def test_cancel_running_and_queued_jobs_then_delete(client):
    long_jobs = [
        client.submit(inflation_request(pressure=0.2 + 0.01 * k, steps=600), reuse=False) for k in range(3)
    ]
    running = long_jobs[0]
    deadline = time.monotonic() + 60
    while client.status(running)["progress"] is None and time.monotonic() < deadline:
        time.sleep(0.05)
    queued = long_jobs[2]  # two workers: the third waits
    assert client.status(queued)["state"] == "queued"
    assert client.cancel(queued)["cancel_requested"]
    assert client.wait(queued, timeout_s=10)["state"] == "cancelled"
    assert client.status(queued)["started"] is None, client.status(queued)  # it never ran

    after = client.cancel(running)
    assert after["cancel_requested"] and after["state"] in ("queued", "running")
    final = client.wait(running, timeout_s=60)
    assert final["state"] == "cancelled"
    partial = SolutionDocument.from_dict(client.result(running))
    assert partial.outcome == "cancelled" and 0 <= partial.n_steps < 600  # it stopped between steps
    client.cancel(long_jobs[1])
    assert client.wait(long_jobs[1], timeout_s=60)["state"] == "cancelled"

    assert client.cancel(running) is None  # finished now: DELETE removes it
    with pytest.raises(ServiceError) as err:
        client.status(running)
    assert err.value.status == 404


def test_a_diverging_solve_is_a_failed_job_with_its_reason(client, service):
    bad = inflation_request(pressure=400.0, steps=1)
    bad["load_steps"]["max_cuts"] = 0
    bad["solver"] = {"max_iterations": 2}
    job = client.submit(bad, reuse=False)
    final = client.wait(job, timeout_s=60)
    assert final["state"] == "failed"
    assert final["failure"]["reason"] and final["failure"]["step"] == 1
    assert client.http.get("/healthz").status_code == 200  # and the service stays up


def test_sweep_runs_a_grid_as_a_group(client):
    grid = {"loads.0.value": [0.2, 0.5], "materials.0.parameters.mu": [10.0, 20.0]}
    group = client.sweep(inflation_request(steps=1), grid, reuse=False)
    assert len(group["jobs"]) == 4 and group["state"] in ("queued", "running")
    deadline = time.monotonic() + 120
    while group["state"] in ("queued", "running") and time.monotonic() < deadline:
        time.sleep(0.2)
        group = client.sweep_status(group["id"])
    assert group["state"] == "succeeded" and group["counts"] == {"succeeded": 4}
    vol = {
        (j["parameters"]["loads.0.value"], j["parameters"]["materials.0.parameters.mu"]): client.result(
            j["id"]
        )["cavity_volumes"]["lv"][-1]
        for j in group["jobs"]
    }
    assert vol[(0.5, 10.0)] > vol[(0.2, 10.0)] and vol[(0.5, 10.0)] > vol[(0.5, 20.0)]
    table = client.http.get(f"/v1/sweeps/{group['id']}/summary.csv").text.splitlines()
    header = table[0].split(",")
    assert header[:3] == ["job", "loads.0.value", "materials.0.parameters.mu"] and len(table) == 5
    for line in table[1:]:
        row = dict(zip(header, line.split(","), strict=True))
        key = (float(row["loads.0.value"]), float(row["materials.0.parameters.mu"]))
        assert row["state"] == "succeeded" and float(row["cavity_volume.lv_mm3"]) == vol[key]


def test_mesh_upload_then_refer_by_id(client, inflated):
    req = inflation_request(pressure=0.6, steps=3)
    mesh_id = client.upload_mesh(req.pop("mesh"))
    assert client.upload_mesh(inflation_request()["mesh"]) == mesh_id  # same content, same id
    req["mesh_id"] = mesh_id
    job = client.submit(req)
    # The stored request inlines the mesh, so it is the same content as the inline original.
    assert client.status(job)["reused_from"] is not None
    assert SolutionDocument.from_dict(loads_npz(client.download(job, "npz"))).converged


def test_list_recent_jobs_by_state(client, inflated):
    job, _ = inflated
    done = client.http.get("/v1/simulations", params={"state": "succeeded", "limit": 1000}).json()
    assert job in [j["id"] for j in done] and all(j["state"] == "succeeded" for j in done)
    created = [j["created"] for j in done]
    assert created == sorted(created, reverse=True)
    assert len(client.http.get("/v1/simulations", params={"limit": 2}).json()) == 2
    assert client.http.get("/v1/simulations", params={"state": "bogus"}).status_code == 422


def test_version_and_health(client):
    v = client.http.get("/v1/version").json()
    assert v["api"] == "v1" and v["name"] == "hermite-heart"
    assert {"hermite-heart-mesh", "hermite-heart-simulation-request", "hermite-heart-solution"} <= set(
        v["formats"]
    )
    h = client.http.get("/healthz").json()
    assert h["status"] == "ok" and "local process pool (2 workers)" == h["executor"]
