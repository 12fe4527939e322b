"""``reproduce jafari2019 --anatomy idealised``: the idealised four-chamber mesh, its valve plane,
four FE chambers, the infarct.

No beat here (a four-chamber beat takes many minutes on 2 cores: the benchmark-marked test at
the end); these check what the run is built from.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.documents.mesh_document import LABEL_CODE
from shared.documents.simulation_request import SimulationRequest
from shared.numerics.geometry import element_volumes
from shared.numerics.topology import FACE_LOCAL_NODES
from shared.subdivision.quality import scaled_jacobians
from solver_service.reproduction import report, report_figures
from solver_service.reproduction.infarct import face_neighbours, grow_infarct
from solver_service.reproduction.jafari2019 import heart_mesh, template_options
from solver_service.reproduction.protocol import (
    ATRIAL_ONSET_S,
    HO_JAFARI,
    jafari_request,
    valve_plane_face_set,
    with_element_set,
)
from solver_service.unloading.unload import cavity_volumes_ml


@pytest.fixture(scope="module")
def heart():
    return heart_mesh("four-chamber", "coarse", "unloaded")


def test_coarse_unloaded_four_chamber_mesh_is_sound_and_sized_as_the_paper(heart):
    assert heart.n_elements == 230
    # the coarse variant keeps every element well shaped (4^3 Gauss points)
    assert scaled_jacobians(heart.element_values())[0].min() >= 0.2
    vols = cavity_volumes_ml(heart)
    # the zero-pressure ventricles of the paper (LV 49 / RV 47 mL) within 2 mL
    assert vols["lv"] == pytest.approx(49.0, abs=2.0)
    assert vols["rv"] == pytest.approx(47.0, abs=2.0)
    # atria smaller than R1's 70 mL at 4-8 mmHg (they fill to it under pressure), not collapsed
    assert 15.0 < vols["la"] < 50.0 and 15.0 < vols["ra"] < 50.0
    # the refined variant is a finer control mesh of the same geometry
    fine = heart_mesh("four-chamber", "refined", "unloaded")
    assert fine.n_elements > heart.n_elements
    assert scaled_jacobians(fine.element_values())[0].min() >= 0.2
    for c, v in cavity_volumes_ml(fine).items():
        assert v == pytest.approx(vols[c], rel=0.03), c
    with pytest.raises(DocumentError, match="resolution"):
        template_options("four-chamber", "huge")


def test_the_av_plane_is_the_valve_plane_and_holds_exactly_the_av_nodes(heart):
    assert valve_plane_face_set(heart) == "av_plane"
    assert valve_plane_face_set(heart_mesh("biventricular", "coarse", "unloaded")) == "base"
    req = SimulationRequest.from_dict(jafari_request(heart, beats=1))
    (c,) = req.constraints
    assert c["face_set"] == "av_plane" and c["labels"] == "face"
    from solver_service.simulate import build

    dm = build(req).problem.dofmap
    fixed = ~dm.free[: 3 * heart.n_parameters].reshape(-1, 3).all(axis=1)
    nodes = np.unique(heart.parameter_node[fixed])
    z = heart.node_positions[:, 2]
    base_z = template_options("four-chamber", "coarse", "unloaded")["base_z"]
    # every AV-plane node (both walls and the RV sheet) and nothing else is held ...
    assert set(nodes.tolist()) == set(heart.node_sets["av_plane"].tolist())
    assert np.allclose(z[nodes], base_z)
    # ... by its position and in-plane derivatives: the slopes across the plane stay free, so the
    # ventricles below and the atria above can turn about it (not clamped)
    is_x = heart.parameter_label == LABEL_CODE["x"]
    on = np.isin(heart.parameter_node, nodes)
    assert fixed[on & is_x].all()
    assert (~fixed[on & ~is_x]).any() and fixed[on & ~is_x].any()
    # atria and ventricles both touch the plane: neither floats free
    faces = heart.face_sets["av_plane"]
    ring = set(heart.elements[faces[:, 0][:, None], FACE_LOCAL_NODES[faces[:, 1]]].ravel().tolist())
    for s in ("LV", "RV", "LA", "RA"):
        assert set(heart.elements[heart.element_sets[s]].ravel().tolist()) & ring, s


def test_four_chamber_request_has_four_fe_chambers_stiff_early_atria_and_the_infarct(heart):
    region = grow_infarct(heart)
    lv = heart.element_sets["LV"]
    vol = element_volumes(heart.element_values())
    assert set(region.elements.tolist()) <= set(lv.tolist())
    assert region.fraction == pytest.approx(vol[region.elements].sum() / vol[lv].sum(), rel=1e-12)
    assert abs(region.fraction - 0.15) <= 0.5 * vol[lv].max() / vol[lv].sum()  # nearest achievable
    assert region.seed in heart.element_sets["apical_anterior"]
    nbr = face_neighbours(heart.elements)
    todo, seen = [int(region.elements[0])], {int(region.elements[0])}
    while todo:
        for f in nbr[todo.pop()]:
            if f in set(region.elements.tolist()) and f not in seen:
                seen.add(f)
                todo.append(f)
    assert seen == set(region.elements.tolist())  # contiguous
    centre = heart.element_values().reshape(heart.n_elements, 8, 8, 3)[:, :, 0, :].mean(axis=1)
    assert centre[region.elements, 1].mean() > 0  # anterior
    assert centre[region.elements, 2].mean() < centre[lv, 2].mean()  # apical
    mesh = with_element_set(heart, "infarct", region.elements)
    req = SimulationRequest.from_dict(jafari_request(mesh, beats=1, infarct_set="infarct"))
    b = req.beat
    assert b["fe_chambers"] == {"lv": "lv", "rv": "rv", "la": "la", "ra": "ra"}
    mats = {m["element_set"]: m["parameters"] for m in req.materials}
    for atrium in ("LA", "RA"):
        assert mats[atrium] == {**HO_JAFARI, "a": 2 * HO_JAFARI["a"], "af": 2 * HO_JAFARI["af"]}
    assert {a["element_set"]: a["onset_s"] for a in b["activation"]} == {
        None: 0.0,
        "LA": ATRIAL_ONSET_S,
        "RA": ATRIAL_ONSET_S,
    }
    from solver_service.protocols.beat import build_beat

    model = build_beat(req)
    assert model.chambers == ("lv", "rv", "la", "ra")
    # the atrial Gauss points start 120 ms early, the ventricles' at 0; the infarct at 0.1
    assert np.all(model.onset[heart.element_sets["LA"]] == ATRIAL_ONSET_S)
    assert np.all(model.onset[lv] == 0.0)
    assert np.all(model.contractility[region.elements] == 0.1)
    assert np.all(model.contractility[heart.element_sets["RV"]] == 1.0)


def test_atrial_timing_finds_the_late_atrial_peak():
    # one 0.8 s beat: the atrium peaks at 0.75 s (50 ms before the next ventricular onset) and
    # has a bigger early (passive, ventricular-systole) pressure at 0.3 s that must not count
    t = np.linspace(0.0, 0.8, 161)
    p = 8.0 + 2.0 * np.exp(-(((t - 0.75) / 0.02) ** 2)) + 4.0 * np.exp(-(((t - 0.3) / 0.05) ** 2))
    v = 40.0 - 5.0 * np.exp(-(((t - 0.77) / 0.02) ** 2))
    sol = SimpleNamespace(series={"t": t, "la.p_kpa": p * report.MMHG_TO_KPA, "la.v_ml": v})
    out = report._atrial_timing(sol, "la", np.ones(t.size, bool), {"t_start": 0.0, "t_end": 0.8})
    assert out["la_peak_pressure_time_s"] == pytest.approx(0.75)
    assert out["la_before_ventricle_ms"] == pytest.approx(50.0)
    assert out["la_min_volume_late_time_s"] == pytest.approx(0.77)
    assert out["la_peak_pressure_late_mmhg"] == pytest.approx(10.0, abs=1e-3)
    # the kick: V(0.68 s) - V(0.8 s) = 5 (exp(-(0.03/0.02)^2) - exp(-(0.09/0.02)^2))
    assert out["la_kick_ml"] == pytest.approx(5.0 * (np.exp(-2.25) - np.exp(-20.25)), rel=1e-6)


def _four_chamber_solution(T=0.8, n=400):
    """A synthetic four-FE-chamber beat: ventricular ellipse loops, atria peaking at 0.74 s."""
    t = np.linspace(0.0, T, n + 1)
    ph = 2 * np.pi * t / T
    v, p = 100 + 30 * np.cos(ph), 40 + 40 * np.sin(ph)
    pa = 8.0 + 4.0 * np.exp(-(((t - 0.74) / 0.03) ** 2))
    va = 40.0 - 10.0 * np.exp(-(((t - 0.76) / 0.03) ** 2))
    pr = np.zeros((t.size, 8))
    pr[:, 2] = 70 + 10 * np.sin(ph)
    w = np.pi * 30 * 40 * report.MMHG_TO_KPA
    ch = {"edv": 130.0, "esv": 70.0, "ef": 60 / 130, "peak_pressure": 80.0, "work_kpa_ml": w, "fe": True}
    at = {"edv": 40.0, "esv": 30.0, "ef": 0.25, "peak_pressure": 12.0, "work_kpa_ml": 0.1, "fe": True}
    series = {"t": t, "pressures_mmhg": pr}
    for c, (vv, pp) in {"lv": (v, p), "rv": (v, p / 4), "la": (va, pa), "ra": (va, pa / 2)}.items():
        series[f"{c}.v_ml"], series[f"{c}.p_kpa"] = vv, pp * report.MMHG_TO_KPA
    return SimpleNamespace(
        beat={
            "beats": [
                {
                    "t_start": 0.0,
                    "t_end": T,
                    "chambers": {"lv": dict(ch), "rv": dict(ch, work_kpa_ml=w / 4), "la": at, "ra": dict(at)},
                }
            ],
            "compartments": ["la", "lv", "sa", "sv", "ra", "rv", "pa", "pv"],
            "chambers": {c: c for c in ("lv", "rv", "la", "ra")},
        },
        series=series,
    )


def test_four_chamber_tables_and_figures_carry_the_atria(tmp_path):
    sol = _four_chamber_solution()
    s = report.last_beat_summary(sol)
    assert s["la_max_volume_ml"] == 40.0 and s["la_min_volume_ml"] == 30.0
    assert s["la_before_ventricle_ms"] == pytest.approx(60.0)  # peak at 0.74 s, next onset 0.8 s
    assert s["ra_peak_pressure_late_mmhg"] == pytest.approx(6.0, abs=1e-3)
    kick = 10.0 * (np.exp(-((0.04 / 0.03) ** 2)) - np.exp(-((0.08 / 0.03) ** 2)))
    assert s["la_kick_ml"] == pytest.approx(kick, rel=1e-3)
    # total work stays the ventricles' (the paper's Table 3)
    assert s["total_work_kpa_ml"] == pytest.approx(1.25 * np.pi * 1200 * report.MMHG_TO_KPA)
    rows = report.table_rows(s, s, {"lv_unloaded_ml": 49.8, "la_unloaded_ml": 31.0})
    by = {r["quantity"]: r for r in rows}
    assert by["LA max volume"]["ours_healthy"] == 40.0
    assert by["LA unloaded volume"]["ours_healthy"] == 31.0
    assert by["RA pressure peak before the ventricular onset"]["unit"] == "ms"
    _, md = report.write_table(rows, tmp_path, "caption")
    assert "| LA min volume | mL | 30.0 |" in md.read_text()
    per_beat = {"healthy": [s], "infarct": [s]}
    report.write_beats_csv(per_beat, tmp_path / "beats.csv")
    header = (tmp_path / "beats.csv").read_text().splitlines()[0].split(",")
    assert "la_max_volume_ml" in header and "ra_before_ventricle_ms" in header
    png = report_figures.write_atrial_traces({"healthy": sol, "infarct": sol}, tmp_path / "atria.png", "t")
    assert png.stat().st_size > 1000
    # a biventricular summary has no atrial rows or columns
    biv = dict(s)
    for k in [k for k in biv if k.startswith(("la_", "ra_"))]:
        del biv[k]
    assert "LA max volume" not in {r["quantity"] for r in report.table_rows(biv, biv)}
