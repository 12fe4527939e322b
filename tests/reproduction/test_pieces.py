"""The pieces of ``reproduce jafari2019`` that need no beat: infarct region, request, metrics, Table 3."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from shared.numerics.geometry import element_volumes
from solver_service.circulation.parameters import R1Parameters
from solver_service.protocols.beat import circulation_parameters
from solver_service.reproduction import report, report_figures
from solver_service.reproduction.infarct import face_neighbours, grow_infarct
from solver_service.reproduction.jafari2019 import heart_mesh
from solver_service.reproduction.metrics import distances, material_points
from solver_service.reproduction.protocol import CIRCULATION, HO_JAFARI, jafari_request, with_element_set


@pytest.fixture(scope="module")
def biv():
    return heart_mesh("biventricular", "coarse")


def _connected(elements, region) -> bool:
    nbr = face_neighbours(elements)
    todo, seen = [int(region[0])], {int(region[0])}
    inside = set(region.tolist())
    while todo:
        e = todo.pop()
        for f in nbr[e]:
            if f in inside and f not in seen:
                seen.add(f)
                todo.append(f)
    return seen == inside


def test_infarct_region_fraction_contiguous_anterior_apical(biv):
    r = grow_infarct(biv, 0.15)
    lv = biv.element_sets["LV"]
    vol = element_volumes(biv.element_values())
    assert set(r.elements) <= set(lv.tolist())
    assert r.seed in biv.element_sets["apical_anterior"]
    # the fraction is the integral over the region's elements / over the LV wall (4^3 Gauss, exact
    # to round-off of the same sum)
    assert r.fraction == pytest.approx(vol[r.elements].sum() / vol[lv].sum(), rel=1e-12)
    # nearest achievable: within half the largest LV element's share of 15 %
    assert abs(r.fraction - 0.15) <= 0.5 * vol[lv].max() / vol[lv].sum()
    assert _connected(biv.elements, r.elements)
    # anterior (y > 0) and apical (below mid-height) on average
    X = biv.element_values().reshape(biv.n_elements, 8, 8, 3)[:, :, 0, :].mean(axis=1)
    assert X[r.elements, 1].mean() > 0
    assert X[r.elements, 2].mean() < X[lv, 2].mean()


def test_infarct_refinement_hits_fraction_closer():
    fine = heart_mesh("biventricular", "refined")
    r = grow_infarct(fine, 0.15)
    assert abs(r.fraction - 0.15) < 0.02


@pytest.mark.parametrize(
    ("resolution", "n_elements", "across"), [("draft", 63, 5), ("coarse", 108, 6), ("refined", 165, 7)]
)
def test_biventricular_resolutions_rv_wall_quality_and_infarct(resolution, n_elements, across):
    """The reproduction's meshes (jafari2019.RESOLUTIONS): draft k 3, coarse k 4, refined k 5 (rows = k).

    The RV free wall is one element through its thickness (cubic Hermite; the template's sheet) and
    k + 2 elements across, insertion to insertion; the k 2 mesh (3 across, the earlier default) moved
    RV work by 21 % under refinement and has a 0.02 min scaled Jacobian, so the floor is 0.2 here.
    """
    from shared.subdivision.quality import scaled_jacobians

    m = heart_mesh("biventricular", resolution, "unloaded")  # the reproduction's default geometry
    assert m.n_elements == n_elements
    rv = set(m.element_sets["RV"].tolist())
    endo = m.face_sets["rv_endocardium"]
    epi = m.face_sets["epicardium"]
    # one element through the wall: each RV element has its inner face on the RV endocardium and
    # its outer face on the epicardium
    assert {int(e) for e, f in endo if f == 4} == rv
    assert {int(e) for e, f in epi if int(e) in rv and f == 5} == rv
    # across the free wall: the RV elements of the base row
    assert sum(1 for e, _ in m.face_sets["base"] if int(e) in rv) == across
    smin, _ = scaled_jacobians(m.element_values())
    assert smin.min() >= 0.2  # measured 0.231 draft, 0.281 coarse, 0.282 refined
    r = grow_infarct(m, 0.15)
    assert abs(r.fraction - 0.15) <= 0.01  # measured 15.2 % (10 elements), 14.8 % (18), 15.1 % (31)


def test_biventricular_refinement_keeps_the_rv_wall_and_cavities():
    # the refinement refines one geometry (insertion band fixed): RV free wall 31.2 / 30.8 mL,
    # cavities LV 50.06 / 50.13, RV 46.75 / 46.66 mL (coarse / refined; draft 31.8, 49.76 / 47.02)
    from solver_service.unloading.unload import cavity_volumes_ml

    coarse = heart_mesh("biventricular", "coarse", "unloaded")
    fine = heart_mesh("biventricular", "refined", "unloaded")

    def rv_wall(m):
        return element_volumes(m.element_values())[m.element_sets["RV"]].sum()

    assert rv_wall(fine) / rv_wall(coarse) == pytest.approx(1.0, abs=0.03)
    vc, vf = cavity_volumes_ml(coarse), cavity_volumes_ml(fine)
    for c in ("lv", "rv"):
        assert vf[c] == pytest.approx(vc[c], rel=0.01)


def test_infarct_bad_input(biv):
    with pytest.raises(DocumentError, match="fraction"):
        grow_infarct(biv, 1.5)
    with pytest.raises(DocumentError, match="wall_set"):
        grow_infarct(biv, 0.15, wall_set="nope")
    with pytest.raises(DocumentError, match="seed"):
        grow_infarct(biv, 0.15, seed=int(biv.element_sets["RV"][0]))


def test_the_anterior_groove_seed_takes_in_the_anterior_septum(biv):
    # the LAD runs in the anterior interventricular groove: seeded on the apical_anterior element that
    # shares a face with the septum, the patch holds 3 septal elements (6.1 of the septum's 41.8 mL)
    # where the default seed's holds 1 (1.9 mL); same target, same growth rule, still contiguous
    from solver_service.reproduction.infarct import SEEDS, groove_seed

    seed = groove_seed(biv)
    assert seed in biv.element_sets["apical_anterior"]
    assert face_neighbours(biv.elements)[seed] & set(biv.element_sets["septum"].tolist())
    default = grow_infarct(biv, 0.15)
    groove = grow_infarct(biv, 0.15, seed=SEEDS["anterior-groove"](biv))
    septum = set(biv.element_sets["septum"].tolist())
    assert len(septum & set(groove.elements.tolist())) > len(septum & set(default.elements.tolist()))
    assert len(septum & set(groove.elements.tolist())) >= 3
    assert abs(groove.fraction - 0.15) < 0.01 and _connected(biv.elements, groove.elements)
    no_septum = with_element_set(biv, "x", [0])  # a mesh without the septum set refuses the seed
    no_septum = type(biv).from_dict(
        {
            **no_septum.to_dict(),
            "element_sets": {k: v for k, v in no_septum.element_sets.items() if k != "septum"},
        }
    )
    with pytest.raises(DocumentError, match="septum") as e:
        groove_seed(no_septum)
    assert e.value.path == "infarct.seed"


def test_an_infarct_given_as_an_element_set_is_measured_like_a_grown_one(biv):
    from solver_service.reproduction.infarct import region_of_set

    grown = grow_infarct(biv, 0.15)
    marked = with_element_set(biv, "my_infarct", grown.elements[::-1])  # any order, as marked
    r = region_of_set(marked, "my_infarct")
    assert np.array_equal(r.elements, grown.elements)
    assert r.fraction == pytest.approx(grown.fraction, rel=1e-12)
    assert r.volume_mm3 == pytest.approx(grown.volume_mm3, rel=1e-12)
    with pytest.raises(DocumentError, match="unknown element set 'nope'") as e:
        region_of_set(marked, "nope")
    assert e.value.path == "infarct_set"
    rv_el = int(biv.element_sets["RV"][0])
    with pytest.raises(DocumentError, match=f"element {rv_el} of set 'bad' is not in the LV wall"):
        region_of_set(with_element_set(biv, "bad", [rv_el, int(grown.elements[0])]), "bad")


def test_request_is_the_paper_setup(biv):
    mesh = with_element_set(biv, "infarct", grow_infarct(biv).elements)
    req = SimulationRequest.from_dict(jafari_request(mesh, beats=2, infarct_set="infarct"))
    assert req.materials[0]["parameters"] == HO_JAFARI
    b = req.beat
    assert b["active"]["transverse_fraction"] == 0.3
    assert b["active"]["contractility"] == [{"element_set": "infarct", "scale": 0.1}]
    assert b["fe_chambers"] == {"lv": "lv", "rv": "rv"}
    assert req.fibres["rule"] == "nodal"
    healthy = SimulationRequest.from_dict(jafari_request(mesh, beats=2))
    assert healthy.beat["active"]["contractility"] == []
    assert healthy.beat["circulation"]["fit"] == "none"
    refit = SimulationRequest.from_dict(jafari_request(mesh, beats=2, fit="first-beat"))
    assert refit.beat["circulation"]["fit"] == "first-beat"
    with pytest.raises(DocumentError, match=r"beat\.circulation\.fit"):
        jafari_request(mesh, beats=2, fit="sometimes")
    # the circulation: protocol.CIRCULATION by default (the arterial windkessel scaled to this
    # heart), R1's own with {}, a bad field named before any solve
    assert healthy.beat["circulation"]["parameters"] == CIRCULATION
    assert circulation_parameters(healthy.beat).resistances.sys == CIRCULATION["resistances"]["sys"]
    assert circulation_parameters(healthy.beat).sa.compliance == CIRCULATION["sa"]["compliance"]
    own = SimulationRequest.from_dict(jafari_request(mesh, beats=2, circulation={}))
    assert circulation_parameters(own.beat) == R1Parameters(heart_rate=75.0)
    with pytest.raises(DocumentError, match=r"beat.circulation.parameters.sa.complience"):
        jafari_request(mesh, beats=2, circulation={"sa": {"complience": 1.0}})
    # atria (element sets LA/RA) twice as stiff and activated 120 ms earlier
    la = with_element_set(mesh, "LA", mesh.element_sets["RV"][:2])
    r4 = SimulationRequest.from_dict(jafari_request(la, beats=1))
    assert r4.materials[1]["parameters"]["a"] == pytest.approx(2 * HO_JAFARI["a"])
    assert r4.materials[1]["parameters"]["b"] == HO_JAFARI["b"]
    assert {"element_set": "LA", "onset_s": -0.12} in r4.beat["activation"]
    with pytest.raises(DocumentError, match="infarct_set"):
        jafari_request(mesh, infarct_set="nope")


def test_the_infarct_keeps_the_passive_wall_only_without_rest_tension():
    """The paper's acute infarct changes contractility, not passive properties (physiology.md §2.6).

    Lumens' rest tension sigma_act * C_rest * (Ls - Lse_iso - Lsc0) acts in diastole, and the
    contractility scale multiplies it too, so with C_rest > 0 the infarct's diastolic wall would be
    softer than the healthy one's. The default C_rest 0 (protocol.C_REST) gives both cases the
    same diastolic stress at every Gauss point, exactly; Lumens' 0.02 would not.
    """
    from solver_service.protocols.beat import build_beat, rest_law

    # the 63-element draft mesh: the property holds on any mesh, and four beat models of the
    # 108-element default take ~80 s at load 6 (the draft 17-28 s)
    draft = heart_mesh("biventricular", "draft", "unloaded")
    mesh = with_element_set(draft, "infarct", grow_infarct(draft).elements)
    i4 = np.full((mesh.n_elements, 64), 1.15**2)  # an end-diastolic fibre stretch (Ls 2.3 um)
    stress = {}
    for c_rest in (None, 0.02):
        extra = {} if c_rest is None else {"c_rest": c_rest}
        for case, infarct in (("healthy", None), ("infarct", "infarct")):
            doc = jafari_request(mesh, beats=1, infarct_set=infarct, **extra)
            assert doc["beat"]["active"]["parameters"]["c_rest"] == (0.0 if c_rest is None else c_rest)
            model = build_beat(SimulationRequest.from_dict(doc))
            stress[c_rest, case] = rest_law(model.lumens, model.contractility)(i4)[0]
    assert np.array_equal(stress[None, "healthy"], stress[None, "infarct"])
    assert not stress[None, "healthy"].any()
    inside = np.isin(np.arange(mesh.n_elements), mesh.element_sets["infarct"])
    # Lumens' value: 0.02 * 120 kPa * 1.3 * (2.3 - 0.04 - 1.51) um = 2.3 kPa outside, a tenth inside
    np.testing.assert_allclose(stress[0.02, "healthy"], 0.02 * 120 * 1.3 * 0.75, rtol=1e-12)
    np.testing.assert_allclose(stress[0.02, "infarct"][inside], 0.1 * 0.02 * 120 * 1.3 * 0.75, rtol=1e-12)


def test_metrics_scale_with_a_similarity(biv):
    """Distances between material points scale exactly by s under x -> s R x + c."""
    pts = material_points(biv)
    assert {"apex_epi", "lv_septal_mid", "lv_lateral_mid", "rv_free_mid", "rv_free_basal"} <= set(pts)
    d0 = distances(biv, pts, biv.parameters)
    assert 60 < d0["apex_base"] < 100 and 40 < d0["lv_septum_lateral"] < 60
    th = 0.3
    R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1.0]])
    s = 0.9
    par = s * biv.parameters @ R.T
    par[biv.position_parameter] += np.array([3.0, -2.0, 1.0])  # translation moves positions only
    d1 = distances(biv, pts, par)
    for k in d0:
        assert d1[k] == pytest.approx(s * d0[k], rel=1e-12)


def _fake_solution(T=0.8, n=400):
    t = np.linspace(0.0, T, n + 1)
    ph = 2 * np.pi * t / T
    v = 100 + 30 * np.cos(ph)  # mL
    p = 40 + 40 * np.sin(ph)  # mmHg: counter-clockwise ellipse, W = pi * 30 * 40 mmHg mL
    comp = ("la", "lv", "sa", "sv", "ra", "rv", "pa", "pv")
    pr = np.zeros((t.size, 8))
    pr[:, 2] = 70 + 10 * np.sin(ph)
    w = np.pi * 30 * 40 * report.MMHG_TO_KPA
    ch = {"edv": 130.0, "esv": 70.0, "ef": 60 / 130, "peak_pressure": 80.0, "work_kpa_ml": w}
    return SimpleNamespace(
        beat={
            "beats": [
                {"t_start": 0.0, "t_end": T, "chambers": {"lv": dict(ch), "rv": dict(ch, work_kpa_ml=w / 4)}}
            ],
            "compartments": list(comp),
            "chambers": {"lv": "lv", "rv": "rv"},
        },
        series={
            "t": t,
            "pressures_mmhg": pr,
            "lv.v_ml": v,
            "lv.p_kpa": p * report.MMHG_TO_KPA,
            "rv.v_ml": v,
            "rv.p_kpa": p * report.MMHG_TO_KPA / 4,
        },
    )


def test_table3_rows_and_files(tmp_path):
    sol = _fake_solution()
    s = report.last_beat_summary(sol)
    assert s["total_work_kpa_ml"] == pytest.approx(1.25 * np.pi * 1200 * report.MMHG_TO_KPA)
    assert s["min_aortic_pressure_mmhg"] == pytest.approx(60.0, abs=1e-3)
    worse = dict(s, total_work_kpa_ml=0.8 * s["total_work_kpa_ml"])
    rows = report.table_rows(s, worse, {"lv_unloaded_ml": 60.0, "rv_unloaded_ml": 55.0})
    by = {r["quantity"]: r for r in rows}
    assert by["total work"]["ours_change_pct"] == pytest.approx(-20.0)
    # the paper's changes (physiology.md §0): total -19.8 %, LV -25.7 %, RV -10.4 %, LV peak -13.1 %
    assert by["total work"]["paper_change_pct"] == pytest.approx(-19.84, abs=0.01)
    assert by["LV work"]["paper_change_pct"] == pytest.approx(-25.67, abs=0.01)
    assert by["RV work"]["paper_change_pct"] == pytest.approx(-10.43, abs=0.01)
    assert by["LV peak pressure"]["paper_change_pct"] == pytest.approx(-13.13, abs=0.01)
    assert by["LV unloaded volume"]["ours_healthy"] == 60.0
    assert by["LV unloaded volume"]["paper_healthy"] == 49.0
    csv_path, md_path = report.write_table(rows, tmp_path, "caption")
    assert "| total work | kPa·mL |" in md_path.read_text()
    assert len(csv_path.read_text().splitlines()) == len(rows) + 1
    png = report_figures.write_pv_loops({"healthy": sol, "infarct": sol}, tmp_path / "pv.png", "t")
    assert png.stat().st_size > 1000


def test_unloaded_geometry_has_the_papers_unloaded_volumes():
    """The default reproduction geometry is sized as the zero-pressure state: LV 49 / RV 47 mL (paper)."""
    from solver_service.unloading.unload import cavity_volumes_ml

    for res in ("coarse", "refined"):
        m = heart_mesh("biventricular", res, "unloaded")
        v = cavity_volumes_ml(m)
        # closed-form LV ellipsoid cavity 50.2 mL (lv-ellipsoid --size human); Hermite surfaces of the
        # coarse and refined control meshes come within 1 mL of it, the RV within 1.5 mL of the paper
        assert v["lv"] == pytest.approx(49.0, abs=1.5) and v["rv"] == pytest.approx(47.0, abs=1.5)
        r = grow_infarct(m, 0.15)
        assert abs(r.fraction - 0.15) < 0.02
    with pytest.raises(DocumentError, match="geometry"):
        heart_mesh("biventricular", "coarse", "huge")


def _beat(**kw):
    base = dict.fromkeys(report.PERIODIC_KEYS, 100.0)
    return {**base, "lv_ef_pct": 50.0, "rv_ef_pct": 40.0, "total_work_kpa_ml": 200.0, **kw}


def test_periodicity_is_the_largest_last_beat_change():
    beats = [_beat(lv_edv_ml=90.0), _beat(), _beat(lv_work_kpa_ml=100.5, rv_esv_ml=99.2)]
    p = report.periodicity(beats)
    assert p["max_change_pct"] == pytest.approx(0.8)
    assert p["changes_pct"]["lv_work_kpa_ml"] == pytest.approx(0.5)
    assert p["periodic"]  # 0.8 % < PERIODIC_PCT
    assert not report.periodicity(beats[:2])["periodic"]  # 90 -> 100 mL: 11 %
    assert not report.periodicity(beats[:1])["periodic"]  # one beat says nothing


def test_convergence_rows_compare_the_same_beat(tmp_path):
    coarse = {
        "healthy": [_beat(), _beat(lv_work_kpa_ml=400.0)],
        "infarct": [_beat(), _beat(lv_work_kpa_ml=300.0)],
    }
    fine = {
        "healthy": [_beat(), _beat(lv_work_kpa_ml=420.0, lv_ef_pct=52.0)],
        "infarct": [_beat(), _beat(lv_work_kpa_ml=310.8)],
    }
    rows = {r["key"]: r for r in report.convergence_rows(coarse, fine, 2)}
    lw = rows["lv_work_kpa_ml"]
    assert lw["chosen_effect_pct"] == pytest.approx(-25.0) and lw["refined_effect_pct"] == pytest.approx(
        -26.0
    )
    assert lw["healthy_difference"] == pytest.approx(5.0)  # 400 -> 420: +5 %
    assert lw["effect_difference_points"] == pytest.approx(-1.0)
    assert rows["lv_ef_pct"]["healthy_difference"] == pytest.approx(2.0)  # points, not %
    report.write_convergence(list(rows.values()), tmp_path, "coarse", "refined", 2, {"fraction": 0.147})
    md = (tmp_path / "convergence.md").read_text()
    assert "| LV work (kPa·mL) | 400.0 | -25.0 % | 420.0 | -26.0 % | 5.0 % | -1.0 points |" in md
    report.write_beats_csv(coarse, tmp_path / "beats.csv")
    lines = (tmp_path / "beats.csv").read_text().splitlines()
    assert len(lines) == 5 and lines[2].startswith("healthy,2,")


def test_caption_names_the_circulation_overrides():
    from solver_service.reproduction.provenance import circulation_words

    assert circulation_words(CIRCULATION) == "resistances.sys 1.85, sa.compliance 0.71"
    assert circulation_words({}) == "none"
