"""The four-chamber control-mesh template (shared/templates/four_chamber.py), derived by Li–Kobbelt."""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents.mesh_summary import mesh_summary
from shared.numerics.cavity import rim_edges
from shared.numerics.topology import exterior_faces
from shared.physiology.fibres import with_template_fibres
from shared.subdivision.derive import derive
from shared.templates import TEMPLATES, template_control_mesh
from shared.templates.four_chamber import four_chamber_control

ORIFICES = ("aortic_orifice", "pulmonary_orifice", "pv_1", "pv_2", "pv_3", "pv_4", "svc", "ivc")


@pytest.fixture(scope="module")
def derived():
    control = four_chamber_control()
    doc, report = derive(control)
    return control, doc, report


def test_derives_cleanly_with_400_to_600_elements(derived):
    control, _, report = derived
    assert 400 <= control.n_elements <= 600  # 430
    assert report.ok
    assert report.min_scaled_jacobian.min() >= 0.2  # measured 0.258
    assert report.g1_ordinary_max_deg < 1e-6


def test_each_cavity_is_closed_by_one_lid_per_orifice(derived):
    _, doc, _ = derived
    want = {
        "lv": 2,
        "rv": 2,
        "la": 5,
        "ra": 3,
    }  # mitral+aortic, tricuspid+pulmonary, mitral+4 PVs, tricuspid+SVC+IVC
    for cav, n in want.items():
        rims = rim_edges(doc.elements, doc.face_sets[doc.cavities[cav]])
        assert np.unique(rims[:, 2]).size == n, cav


def test_adult_end_diastolic_volumes(derived):
    _, doc, _ = derived
    s = mesh_summary(doc)
    v = {k: x / 1e3 for k, x in s["cavities_mm3"].items()}  # mL
    # LV ~ 120, RV ~ 130, atria ~ 60-80 mL; measured 115.4 / 129.0 / 79.7 (LA) / 74.5 (RA)
    assert 100 < v["lv"] < 135 and 110 < v["rv"] < 150
    assert 55 < v["la"] < 90 and 55 < v["ra"] < 90
    walls = s["element_set_volumes_mm3"]
    assert sum(walls[c] for c in ("LV", "RV", "LA", "RA")) == pytest.approx(s["wall_volume_mm3"], rel=1e-12)
    assert s["min_jacobian"] > 0


def test_sets(derived):
    control, _, _ = derived
    es, fs, ns = control.element_sets, control.face_sets, control.node_sets
    chambers = np.concatenate([es[c] for c in ("LV", "RV", "LA", "RA")])
    assert chambers.size == np.unique(chambers).size == control.n_elements
    ext = {tuple(f) for f in exterior_faces(control.hexes).tolist()}
    surfaces = (
        "lv_endocardium",
        "rv_endocardium",
        "la_endocardium",
        "ra_endocardium",
        "epicardium",
        *ORIFICES,
    )
    union = [tuple(f) for n in surfaces for f in fs[n].tolist()]
    assert len(union) == len(set(union)) and set(union) == ext  # the surfaces tile the boundary
    for name in ORIFICES:
        assert fs[name].shape == (4, 2) and ns[name].size == 4
    base_z = control.metadata["template"]["base_z"]
    for ring in ("mitral_annulus", "tricuspid_annulus"):
        assert np.allclose(control.nodes[ns[ring], 2], base_z)
        assert np.all(np.isin(ns[ring], ns["av_plane"]))


def test_registered_and_fibres(derived):
    control, doc, _ = derived
    assert "four-chamber" in TEMPLATES
    assert template_control_mesh("four-chamber").digest() == control.digest()
    R = with_template_fibres(doc).node_fields["fibre_frame"]
    assert np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max() < 1e-12
    assert np.linalg.det(R).min() > 0


def test_finer_mesh_derives_cleanly():
    control = four_chamber_control(k=6, rows_v=9, rows_a=7)
    _, report = derive(control)
    assert control.n_elements == 588
    assert report.ok and report.min_scaled_jacobian.min() >= 0.2  # measured 0.333


def test_thin_atrial_free_wall_derives_cleanly():
    """The default LA wall: 2.5 mm free wall and roof, 5.5 mm where the RA sheet stands
    (``la_wall_insertion``; uniform 4.5 mm there drops the min scaled Jacobian to 0.09)."""
    thin = four_chamber_control()
    assert thin.metadata["template"]["la_wall"] == 2.5
    doc, report = derive(thin)
    assert report.ok and report.min_scaled_jacobian.min() >= 0.2  # measured 0.258
    P, H, la = thin.nodes, thin.hexes, thin.element_sets["LA"]
    t = np.linalg.norm(P[H[la][:, 4:]] - P[H[la][:, :4]], axis=2).mean(axis=1)  # per hex, mm
    assert t.min() == pytest.approx(2.5, abs=0.05) and (t <= 3.01).mean() > 0.25  # measured 30 %
    # against the earlier uniform 5.5 mm wall: 41.3 vs 52.2 mL of LA myocardium
    thick, _ = derive(four_chamber_control(la_wall=5.5, la_wall_insertion=None))
    la_thin = mesh_summary(doc)["element_set_volumes_mm3"]["LA"]
    assert la_thin < 0.85 * mesh_summary(thick)["element_set_volumes_mm3"]["LA"]


def test_the_insertion_band_keeps_the_rv_and_ra_walls_under_refinement():
    """``insertion_band`` as on the biventricular template: the sheet's end columns stand on a
    capsule column of fixed azimuth, so k 4 -> 5 refines one geometry. Measured on the
    reproduction's unloaded geometry (k 4 rows 5/4 vs k 5 rows 7/5): uniform columns RV free wall
    31.8 -> 30.1 mL (-5.3 %), RA 12.0 -> 11.1 mL (-7.9 %); with a 15-degree band RV 30.01 / 30.00,
    RA 11.25 / 11.02 mL (the RA's 2 %: its thin free wall's interpolatory shape over the extra
    atrial row). Tolerances: 1 % on the RV, 3.5 % on the RA; the uniform RV must move > 4 %."""
    from shared.numerics.geometry import element_volumes

    geo = {
        "lv_endo": (19.0, 46.0),
        "lv_epi": (33.5, 56.0),
        "base_z": 14.0,
        "la_axes": (21.0, 20.0),
        "rv_depth": 15.0,
        "ra_depth": 10.0,
    }

    def walls_ml(**kw):
        doc, report = derive(four_chamber_control(**geo, **kw))
        assert report.ok and report.min_scaled_jacobian.min() >= 0.2
        vol = element_volumes(doc.element_values())
        return {c: vol[doc.element_sets[c]].sum() / 1e3 for c in ("RV", "RA")}

    coarse = walls_ml(k=4, rows_v=5, rows_a=4, insertion_band=15.0)
    fine = walls_ml(k=5, rows_v=7, rows_a=5, insertion_band=15.0)
    assert fine["RV"] == pytest.approx(coarse["RV"], rel=0.01)
    assert fine["RA"] == pytest.approx(coarse["RA"], rel=0.035)
    uniform_coarse, uniform_fine = walls_ml(k=4, rows_v=5, rows_a=4), walls_ml(k=5, rows_v=7, rows_a=5)
    assert uniform_fine["RV"] / uniform_coarse["RV"] - 1 < -0.04
    # the side columns span the band: ring nodes k .. k + 1 of the apical LV ring (row 0)
    control = four_chamber_control(k=4, rows_v=5, rows_a=4, insertion_band=15.0)
    phi = np.degrees(np.arctan2(control.nodes[:16, 1], control.nodes[:16, 0]))
    assert phi[5] - phi[4] == pytest.approx(15.0, abs=1e-9)
    assert phi[0] - phi[15] == pytest.approx(15.0, abs=1e-9)
    assert control.metadata["template"]["insertion_band"] == 15.0
    assert "insertion_band" not in four_chamber_control().metadata["template"]  # default unchanged


def test_the_insertion_band_must_fit_in_its_sector():
    from shared.documents.errors import DocumentError

    for bad in (0.0, -5.0, 80.0):
        with pytest.raises(DocumentError, match="insertion_band") as e:
            four_chamber_control(insertion_band=bad)
        assert e.value.path == "template.insertion_band"
