"""Regional analysis of a real (tiny, infarcted) beat: instants, the infarct's shortening, the
``hermite-heart regional`` command and ``GET /v1/simulations/{id}/regional``."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from shared.documents import document_files
from shared.documents.mesh_document import MeshDocument
from shared.documents.simulation_request import SimulationRequest
from solver_service.cli import main
from solver_service.regional import analyse

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def analysis(infarct_beat):
    req, sol = infarct_beat
    return analyse(SimulationRequest.from_dict(req).mesh, sol, req["fibres"])


def test_ed_and_es_are_the_mitral_and_aortic_closures(infarct_beat, analysis):
    _, sol = infarct_beat
    a = analysis
    ev = a.events
    assert ev["mitral_closure"] < ev["aortic_opening"] < ev["aortic_closure"] < ev["mitral_opening"]
    dt = 0.020  # states every 20 ms: the nearest is within half of that
    assert abs(a.t_ed - ev["mitral_closure"]) <= dt / 2 + 1e-9
    assert abs(a.t_es - ev["aortic_closure"]) <= dt / 2 + 1e-9
    # the series' valve column flips at those times (independent read of the series)
    t, mv = sol.series["t"], sol.series["valves"][:, sol.beat["valves"].index("mv")]
    k = np.flatnonzero(np.diff(mv) < 0) + 1
    assert ev["mitral_closure"] in t[k].tolist()


def test_the_infarct_shortens_and_thickens_less_than_the_remote_wall(infarct_beat, analysis):
    a = analysis
    es = {q: dict(zip(a.regions, 100 * c[a.i_es], strict=True)) for q, c in a.curves.items()}
    # remote fibres shorten by ~10 %, the infarct's by ~1 % (4x2x1 mesh, 8 s beat); a margin of 5
    # points is far outside what the coarse mesh could swap
    assert es["fibre"]["infarct"] > es["fibre"]["remote"] + 5
    assert es["longitudinal"]["infarct"] > es["longitudinal"]["remote"] + 5
    assert es["thickening"]["infarct"] < es["thickening"]["remote"] - 5
    assert es["thickening"]["remote"] > 0
    # per AHA segment: those mostly in the infarct (here 13, 14 and 17, 75 % of their points)
    # against those with none of it
    req, _ = infarct_beat
    mesh = SimulationRequest.from_dict(req).mesh
    inf = np.zeros(a.segment.shape, dtype=bool)
    inf[mesh.element_sets["infarct"]] = True
    share = np.array([inf[a.segment == k].mean() for k in range(1, 18)])
    infarcted, healthy = np.flatnonzero(share >= 0.7), np.flatnonzero(share == 0)
    assert infarcted.size and healthy.size
    fibre = 100 * a.curves["fibre"][a.i_es, :17]
    assert fibre[infarcted].min() > fibre[healthy].max()  # every one shortens less
    assert fibre[infarcted].mean() > fibre[healthy].mean() + 3


def test_regional_command_writes_the_table_and_pictures(infarct_beat, analysis, tmp_path, capsys):
    req, sol = infarct_beat
    rq = document_files.save(req, tmp_path / "req.json")
    sp = document_files.save(sol.to_dict(), tmp_path / "sol.npz")
    out = tmp_path / "regional"
    assert main(["regional", str(sp), "--request", str(rq), "--out", str(out)]) == 0
    assert "ES t =" in capsys.readouterr().out
    with open(out / "segments.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["segment"] for r in rows] == analysis.regions
    assert rows[0]["name"] == "basal anterior" and len(rows) == 17 + 4  # LV, infarct, border, remote
    j = analysis.regions.index("remote")
    assert float(rows[j]["es_fibre_pct"]) == pytest.approx(
        100 * analysis.curves["fibre"][analysis.i_es, j], rel=1e-5
    )
    assert float(rows[j]["work_kpa"]) == pytest.approx(analysis.work_kpa[j], rel=1e-5)
    body = json.loads((out / "regional.json").read_text())
    assert body["t_es_s"] == pytest.approx(analysis.t_es)
    for name in (
        "bullseye_es_circumferential",
        "bullseye_es_longitudinal",
        "bullseye_es_thickening",
        "bullseye_es_fibre",
        "bullseye_work",
        "bullseye_time_to_peak_circumferential",
        "strain_curves",
    ):
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000, name
    # bad input: one line, exit 2, naming what is wrong
    assert main(["regional", str(sp), "--out", str(out)]) == 2
    assert "--request REQUEST or --mesh MESH" in capsys.readouterr().err
    other = document_files.save(
        MeshDocument.from_dict(req["mesh"])
        .with_parameters(1.01 * MeshDocument.from_dict(req["mesh"]).parameters)
        .to_dict(),
        tmp_path / "other.npz",
    )
    assert main(["regional", str(sp), "--mesh", str(other), "--out", str(out)]) == 2
    assert "mesh_digest" in capsys.readouterr().err
    assert main(["regional", str(sp), "--request", str(rq), "--out", str(out), "--beat", "3"]) == 2
    assert "beat" in capsys.readouterr().err


def test_the_service_serves_the_same_analysis(infarct_beat, analysis, tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))
    from service_process import ServiceProcess, inflation_request

    req, _ = infarct_beat
    svc = ServiceProcess(tmp_path / "data").start()
    try:
        with svc.client() as c:
            job = c.submit(req, reuse=False)
            static = c.submit(inflation_request(pressure=0.3, steps=2), reuse=False)
            assert c.wait(job, timeout_s=300)["state"] == "succeeded"
            assert c.wait(static, timeout_s=120)["state"] == "succeeded"
            r = c.http.get(f"/v1/simulations/{job}/regional")
            assert r.status_code == 200
            body = r.json()
            r2 = c.http.get(f"/v1/simulations/{static}/regional")
            assert r2.status_code == 409 and "beat" in r2.text
            assert c.http.get(f"/v1/simulations/{job}/regional", params={"beat": 2}).status_code == 409
    finally:
        svc.stop()
    # the service ran the same request: the same numbers as the local run, to round-off of
    # the solver (threads may reorder sums; 1e-6 of a percent-size strain)
    local = analysis.to_dict()
    assert [s["segment"] for s in body["segments"]] == [s["segment"] for s in local["segments"]]
    for a, b in zip(body["segments"], local["segments"], strict=True):
        for k, v in b.items():
            if isinstance(v, float):
                assert a[k] == pytest.approx(v, rel=1e-6, abs=1e-9), (b["segment"], k)


def test_export_writes_the_beat_as_lagrange_cells_with_times_in_seconds(infarct_beat, tmp_path, capsys):
    import re

    import meshio

    req, sol = infarct_beat
    rq = document_files.save(req, tmp_path / "req.json")
    sp = document_files.save(sol.to_dict(), tmp_path / "sol.npz")
    out = tmp_path / "beat.pvd"
    assert (
        main(
            [
                "export",
                str(rq),
                "--solution",
                str(sp),
                "--cells",
                "lagrange",
                "--every",
                "5",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    times = [float(v) for v in re.findall(r'timestep="([^"]+)"', out.read_text())]
    assert times == pytest.approx(sol.time[::5].tolist(), abs=1e-12) and times[-1] == pytest.approx(0.8)
    m = meshio.read(tmp_path / "beat_0002.vtu")
    assert list(m.cells_dict) == ["VTK_LAGRANGE_HEXAHEDRON"]
    assert {"displacement", "active_tension", "fibre_stress"} <= set(m.point_data)
    assert {"set_infarct", "aha_segment", "element"} <= set(m.cell_data)
    # the points of file 2 are state 10 (every 5th) at the cells' nodes ξ = ijk/3
    from shared.numerics.geometry import at_points
    from solver_service.export import lagrange_ijk

    mesh = MeshDocument.from_dict(req["mesh"])
    cells = m.cells_dict["VTK_LAGRANGE_HEXAHEDRON"]
    assert cells.shape == (mesh.n_elements, 64)
    el = np.repeat(np.arange(mesh.n_elements), 64)
    xi = np.tile(lagrange_ijk() / 3.0, (mesh.n_elements, 1))
    want = at_points(mesh.element_values(sol.parameters[10]), el, xi)[0]
    np.testing.assert_allclose(m.points[cells.reshape(-1)], want, atol=1e-9)
    assert (
        main(
            [
                "export",
                str(rq),
                "--solution",
                str(sp),
                "--cells",
                "lagrange",
                "--out",
                str(tmp_path / "b.xdmf"),
            ]
        )
        == 2
    )
    assert "XDMF has no Lagrange cells" in capsys.readouterr().err


def test_regional_points_even_out_the_coarse_segments(infarct_beat, tmp_path, capsys):
    req, sol = infarct_beat
    rq = document_files.save(req, tmp_path / "req.json")
    sp = document_files.save(sol.to_dict(), tmp_path / "sol.npz")
    vols = {}
    for pts in (None, 6):
        out = tmp_path / f"r{pts}"
        extra = [] if pts is None else ["--points", str(pts)]
        assert main(["regional", str(sp), "--request", str(rq), "--out", str(out), "--no-png", *extra]) == 0
        with open(out / "segments.csv") as fh:
            vols[pts] = np.array([float(r["ed_volume_ml"]) for r in csv.DictReader(fh)][:6])
        assert not list(out.glob("*.png"))
    # 4 elements round: Gauss points give the basal sectors 2:1 volumes, 6 sub-cells 4 each
    assert vols[None].max() / vols[None].min() > 1.9
    assert vols[6].max() / vols[6].min() < 1.02
    bad = ["regional", str(sp), "--request", str(rq), "--out", str(tmp_path / "x"), "--points", "0"]
    assert main(bad) == 2
    assert "points" in capsys.readouterr().err
