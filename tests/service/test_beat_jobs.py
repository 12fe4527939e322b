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

from shared.documents.document_files import loads_npz
from shared.documents.simulation_request import SimulationRequest
from shared.documents.solution_document import SolutionDocument

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "solver"))
from lv_beat_fixture import beat_request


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


def chain_of(checkpoint: Path) -> list[int]:
    """The steps a job went on from so far, plus where its checkpoint would go on from."""
    partial = SolutionDocument.from_dict(loads_npz(checkpoint.read_bytes()))
    return [*partial.beat["resumed_at_steps"], partial.beat["resume"]["step"]]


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
    # checkpoints every 0.25 s: on a quiet machine the whole tiny beat takes ~1-2 s, so a 1 s
    # interval could miss the beat's time loop (the first stop falls on its first step)
    svc = ServiceProcess(tmp_path / "data", env={"HERMITE_HEART_CHECKPOINT_S": "0.25"}).start()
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
            chain = chain_of(checkpoint)  # nobody writes it any more

            svc.start()
            restarted = c.status(job)
            assert "resumes from its last checkpoint" in restarted["note"]
            stale = restarted["progress"]  # the last report before the kill, still on record
            events = [e for e in c.events(job) if e.get("progress") and e["progress"] != stale]
            final = c.status(job)
            assert final["state"] == "succeeded", final
            resumed_wall = time.monotonic() - killed_at
            # it went on from the checkpoint's step, not from the inflation (step 1)
            steps = [e["progress"]["step"] for e in events if "step" in e["progress"]]
            assert steps and min(steps) > chain[-1]
            result = SolutionDocument.from_dict(c.result(job))
        assert result.outcome == "converged" and result.beat.get("resume") is None
        # the restarted job went on from the file's state (its segments continue the chain)
        assert result.beat["resumed_at_steps"][: len(chain)] == chain and chain[-1] >= step_at_kill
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


def test_static_job_partial_and_no_cycle_table(client, tmp_path):
    import meshio
    from service_process import inflation_request

    from shared.documents.document_files import to_jsonable
    from shared.documents.mesh_document import MeshDocument
    from shared.physiology.fibres import with_frames
    from solver_service.export import fibre_strain_point_data, sample_volume

    doc = inflation_request(pressure=0.3, steps=2)
    mesh = MeshDocument.from_dict(doc["mesh"])
    # nodal fibre frames (here the identity: fibre = x everywhere) make fibres and E_ff point data
    mesh = with_frames(mesh, np.tile(np.eye(3), (mesh.n_nodes, 1, 1)))
    doc["mesh"] = to_jsonable(mesh.to_dict())
    job = client.submit(doc, reuse=False)
    assert client.wait(job, timeout_s=120)["state"] == "succeeded"
    r = client.http.get(f"/v1/simulations/{job}/partial")
    assert r.status_code == 200
    body = r.json()
    assert body["source"] == "result" and body["load_fraction"] == [0.5, 1.0]
    assert body["cavity_volumes_mm3"]["lv"][1] > body["cavity_volumes_mm3"]["lv"][0]
    r = client.http.get(f"/v1/simulations/{job}/cycle.csv")
    assert r.status_code == 409 and "series.csv" in r.text
    r = client.http.get(f"/v1/simulations/{job}/result.vtu", params={"t": 0.1})
    assert r.status_code == 422 and "beat" in r.text
    # XDMF: time = load fraction for a static run; fibres and E_ff per state
    # (resolution 2: at resolution 1 the samples are the coarse mesh's corners, the apex and the
    # clamped base ring, where E_ff vanishes)
    r = client.http.get(f"/v1/simulations/{job}/result.xdmf", params={"resolution": 2})
    assert r.status_code == 200
    (tmp_path / "r.xdmf").write_bytes(r.content)
    sol = SolutionDocument.from_dict(client.result(job))
    with meshio.xdmf.TimeSeriesReader(tmp_path / "r.xdmf") as reader:
        reader.read_points_cells()
        steps = [reader.read_data(k) for k in range(reader.num_steps)]
    assert [t for t, _, _ in steps] == [0.5, 1.0]
    data = steps[-1][1]
    assert {"displacement", "fibre", "sheet", "sheet_normal", "fibre_strain"} <= set(data)
    np.testing.assert_allclose(data["fibre"], np.tile([1.0, 0.0, 0.0], (len(data["fibre"]), 1)), atol=1e-12)
    want = fibre_strain_point_data(mesh, sample_volume(mesh, 2), sol.parameters[-1])["fibre_strain"]
    np.testing.assert_allclose(data["fibre_strain"], want, rtol=0, atol=1e-12)
    assert np.abs(want).max() > 1e-3  # the inflation stretches the wall along x
    # the same with HDF5 heavy data: a zip of <id>.xdmf and <id>.h5, read back by meshio
    import io
    import zipfile

    r = client.http.get(f"/v1/simulations/{job}/result.xdmf", params={"resolution": 2, "heavy": "hdf5"})
    assert r.status_code == 200
    with zipfile.ZipFile(io.BytesIO(r.content)) as zf:
        zf.extractall(tmp_path / "h5")
    with meshio.xdmf.TimeSeriesReader(tmp_path / "h5" / f"{job}.xdmf") as reader:
        reader.read_points_cells()
        t_last, data5, _ = reader.read_data(reader.num_steps - 1)
    assert t_last == 1.0 and {"fibre", "sheet", "sheet_normal", "fibre_strain"} <= set(data5)
    np.testing.assert_allclose(data5["fibre_strain"], want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(data5["displacement"], data["displacement"], rtol=0, atol=1e-12)
    assert client.http.get("/v1/simulations/nosuchjob0000/partial").status_code in (404, 422)


def _time_values(xdmf: str) -> list[float]:
    import re

    return [float(v) for v in re.findall(r'<Time Value="([^"]+)"', xdmf)]


@pytest.mark.slow
def test_a_beat_sweep_over_contractility_with_partial_results_events_and_exports(tmp_path):
    import threading

    base = tiny_beat()
    base["mesh"]["element_sets"]["infarct"] = [0]  # one of the four elements
    base["beat"]["active"]["contractility"] = [{"element_set": "infarct", "scale": 1.0}]
    grid = {"beat.active.sigma_scale": [0.6], "beat.active.contractility[0].scale": [1.0, 0.1]}
    # Checkpoints every 0.2 s, polled every 0.05 s: the whole beat takes 1-3 s here (it took
    # ~10 s before the compiled kernels), so a 1 s interval could let it finish unseen.
    svc = ServiceProcess(tmp_path / "data", env={"HERMITE_HEART_CHECKPOINT_S": "0.2"}).start()
    try:
        with svc.client() as c, svc.client() as c2:
            sweep = c.sweep(base, grid, reuse=False)
            assert len(sweep["jobs"]) == 2
            healthy, infarct = (j["id"] for j in sweep["jobs"])
            assert sweep["jobs"][1]["parameters"] == {
                "beat.active.sigma_scale": 0.6,
                "beat.active.contractility.0.scale": 0.1,
            }
            events: list[dict] = []
            follower = threading.Thread(target=lambda: events.extend(c2.events(infarct)), daemon=True)
            follower.start()
            partials = []
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline and c.status(healthy)["state"] in ("queued", "running"):
                body = c.http.get(f"/v1/simulations/{healthy}/partial").json()
                if body["source"] == "checkpoint":
                    partials.append(body)
                time.sleep(0.05)
            follower.join(timeout=300)
            status = c.sweep_status(sweep["id"])
            assert status["state"] == "succeeded", status
            # SSE: per-step beat progress with time, phase and the cavity's p and V
            prog = [e["progress"] for e in events if e.get("progress") and e["progress"].get("accepted")]
            assert prog, "no accepted-step progress event seen"
            assert all(p["beat"] == 1 and 0 < p["t"] <= 0.5 + 1e-9 for p in prog)
            assert {"filling", "isovolumic contraction", "ejection"} & {p["phase"] for p in prog}
            assert all({"p_mmHg", "V_mL"} <= set(p["cavities"]["lv"]) for p in prog)
            # the healthy beat's result, its partial views while it ran, and its exports
            sol = SolutionDocument.from_dict(c.result(healthy))
            sick = SolutionDocument.from_dict(c.result(infarct))
            assert sol.beat["sigma_scale"] == 0.6
            ef = sol.beat["beats"][0]["chambers"]["lv"]["ef"]
            ef_sick = sick.beat["beats"][0]["chambers"]["lv"]["ef"]
            assert ef_sick < ef - 0.01, (ef, ef_sick)  # a quarter of the wall at 10 % contractility
            t = sol.series["t"]
            assert partials, "no checkpoint-backed partial result while running"
            for body in partials:
                n = len(body["t"])
                assert 0 < n < len(t)
                # a prefix of the final series (the resumed segments go on exactly)
                np.testing.assert_array_equal(body["t"], t[:n])
                np.testing.assert_allclose(body["chambers"]["lv"]["V_mL"], sol.series["lv.v_ml"][:n], rtol=0)
            final = c.http.get(f"/v1/simulations/{healthy}/partial").json()
            assert final["source"] == "result" and len(final["t"]) == len(t)
            assert final["beats"][0]["chambers"]["lv"]["ef"] == ef
            csv_text = c.http.get(f"/v1/simulations/{healthy}/cycle.csv").text
            rows = csv_text.strip().splitlines()
            head = rows[0].split(",")
            assert len(rows) == len(t) + 1
            for col in ("t_s", "lv_p_mmHg", "lv_V_mL", "V_sa_mL", "p_la_mmHg", "open_av"):
                assert col in head, col
            last = dict(zip(head, rows[-1].split(","), strict=True))
            assert float(last["t_s"]) == t[-1] and float(last["lv_V_mL"]) == sol.series["lv.v_ml"][-1]
            xdmf = c.http.get(f"/v1/simulations/{healthy}/result.xdmf", params={"resolution": 1}).text
            np.testing.assert_allclose(_time_values(xdmf), sol.time, rtol=1e-15)
            assert sol.time[-1] == pytest.approx(0.5)  # seconds, not load fractions
            # a VTU of the state nearest t: its points are that state's deformed positions
            import meshio

            k = int(np.argmin(np.abs(sol.time - 0.2)))
            vtus = {}
            for name, params in (("mid", {"t": 0.2, "resolution": 1}), ("last", {"resolution": 1})):
                r = c.http.get(f"/v1/simulations/{healthy}/result.vtu", params=params)
                assert r.status_code == 200
                (tmp_path / f"{name}.vtu").write_bytes(r.content)
                vtus[name] = meshio.read(tmp_path / f"{name}.vtu")
            u_mid = vtus["mid"].point_data["displacement"]
            assert np.abs(u_mid - vtus["last"].point_data["displacement"]).max() > 1e-3
            # displacement at the element corners (resolution 1) = the state's nodal positions - X
            from shared.documents.mesh_document import MeshDocument

            mesh = MeshDocument.from_dict(base["mesh"])
            corner = mesh.element_values(sol.parameters[k])[:, 0, :] - mesh.element_values()[:, 0, :]
            assert min(np.abs(u_mid - u).sum(axis=1).min() for u in corner) < 1e-9
            # the beat's Gauss-point fields ride along (kPa), each sample its element's interpolant
            from solver_service.export import sample_volume

            sampling = sample_volume(mesh, 1)
            for name in ("active_tension", "fibre_stress"):
                want = _polynomial_through_gauss_points(sol.gauss_fields[name][k], sol.gauss_order, sampling)
                np.testing.assert_allclose(vtus["mid"].point_data[name], want, rtol=1e-9, atol=1e-9)
                assert f'Name="{name}"' in xdmf
            assert vtus["mid"].point_data["active_tension"].max() > 1.0  # systole at t = 0.2 s
            summary = c.http.get(f"/v1/sweeps/{sweep['id']}/summary.csv").text.strip().splitlines()
            head = summary[0].split(",")
            rows = [dict(zip(head, r.split(","), strict=True)) for r in summary[1:]]
            assert [float(r["lv.ef"]) for r in rows] == [ef, ef_sick]
    finally:
        svc.stop()


def _polynomial_through_gauss_points(values, order, sampling):
    """The tensor polynomial of degree order − 1 through each element's Gauss values, at the
    samples: monomial coefficients by a Vandermonde solve (not shared.numerics.gauss_fields'
    Lagrange form)."""
    from shared.numerics.quadrature import gauss_tensor

    def monomials(xi):
        p = [np.asarray(xi)[:, d, None] ** np.arange(order) for d in range(3)]
        return np.einsum("vi,vj,vk->vkji", *p).reshape(len(xi), -1)

    coef = np.linalg.solve(monomials(gauss_tensor(order).points), np.asarray(values).T)  # (q, E)
    m = monomials(sampling.xi)
    return np.einsum("vq,qv->v", m, coef[:, sampling.element])


def _wait_for_mid_beat_checkpoint(checkpoint: Path, min_step: int = 5, timeout_s: float = 120) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if checkpoint.exists():
            try:
                partial = SolutionDocument.from_dict(loads_npz(checkpoint.read_bytes()))
            except Exception:  # read while replaced: try again
                partial = None
            if partial is not None and partial.beat["resume"]["step"] >= min_step:
                return int(partial.beat["resume"]["step"])
        time.sleep(0.05)
    raise AssertionError(f"no checkpoint at step >= {min_step} within {timeout_s} s")


@pytest.mark.slow
def test_a_beat_on_dask_checkpoints_to_the_service_and_resumes_after_sigkill(tmp_path):
    distributed = pytest.importorskip("distributed")
    doc = tiny_beat()
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        protocol="tcp://",
        host="127.0.0.1",
        dashboard_address=None,
    ) as lc:
        svc = ServiceProcess(
            tmp_path / "data", dask_scheduler=lc.scheduler_address, env={"HERMITE_HEART_CHECKPOINT_S": "0.25"}
        ).start()
        try:
            with svc.client() as c:
                job = c.submit(doc, reuse=False)
                # the worker shares no disk with the service: the checkpoint reached the service's
                # data folder through the scheduler
                checkpoint = tmp_path / "data" / "checkpoints" / f"{job}.npz"
                step = _wait_for_mid_beat_checkpoint(checkpoint)
                svc.kill(signal.SIGKILL)
                chain = chain_of(checkpoint)  # what the restarted service resumes from
                svc.start()
                assert "resumes from its last checkpoint" in c.status(job)["note"]
                final = c.wait(job, timeout_s=300)
                assert final["state"] == "succeeded", final
                result = SolutionDocument.from_dict(c.result(job))
        finally:
            svc.stop()
    assert result.beat["resumed_at_steps"][: len(chain)] == chain and chain[-1] >= step
    direct = uninterrupted(doc)
    diff = max_difference(result, direct)
    print(f"\nDask: SIGKILL after a checkpoint at step {step}; max |resumed - uninterrupted| = {diff:.3e}")
    assert diff <= 1e-8
