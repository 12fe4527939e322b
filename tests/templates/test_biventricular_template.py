"""The biventricular control-mesh template, derived by the Li–Kobbelt pipeline (§4.6)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.documents.mesh_summary import mesh_summary
from shared.numerics.topology import FACE_LOCAL_NODES, exterior_faces
from shared.subdivision.derive import derive
from shared.templates import TEMPLATES, template_control_mesh
from shared.templates.biventricular import biventricular_control


@pytest.fixture(scope="module")
def derived():
    control = biventricular_control()
    doc, report = derive(control)
    return control, doc, report


def test_derives_without_inverted_or_skewed_elements(derived):
    control, doc, report = derived
    assert report.ok
    # the bar: min scaled Jacobian >= 0.2 at the 4x4x4 Gauss points (measured 0.230)
    assert report.min_scaled_jacobian.min() >= 0.2
    assert doc.n_elements == control.n_elements == 152
    # G1 between ordinary nodes is exact by construction (§4.4): round-off only
    assert report.g1_ordinary_max_deg < 1e-6
    # the grid-cap corners, the RV apex corners, the two insertion lines and the groove (measured)
    assert report.n_extraordinary == 44


def test_the_rv_insertion_lines_are_lines_of_extraordinary_nodes(derived):
    """Issue 11: the septum / free-wall junctions are Y junctions of the LV free wall, the septal
    region and the RV free wall: each insertion node is interior, in 6 hexes (3 in the short-axis
    section, where an ordinary interior node has 4) and extraordinary in the derived mesh."""
    control, doc, _ = derived
    line = control.node_sets["rv_insertion"]
    k, rows = 4, 6
    assert line.size == 2 * (rows + 1) + (k - 1)  # two lines base to apex, joined round the RV apex
    exterior_nodes = np.unique(
        control.hexes[
            exterior_faces(control.hexes)[:, 0][:, None],
            FACE_LOCAL_NODES[exterior_faces(control.hexes)[:, 1]],
        ]
    )
    base = set(control.node_sets["base"].tolist())
    inside = [n for n in line.tolist() if n not in base]  # the lines' top nodes lie on the base
    assert not np.isin(inside, exterior_nodes).any()
    valence = np.bincount(control.hexes.ravel(), minlength=control.n_nodes)
    assert set(valence[inside].tolist()) == {6}
    assert np.isin(line, doc.extraordinary_nodes).all()
    # the same construction with the earlier, regular insertion: ordinary insertion nodes
    _, report = derive(biventricular_control(insertion="regular"))
    assert report.ok and report.n_extraordinary == 12 and report.min_scaled_jacobian.min() >= 0.2


def test_cavity_and_wall_volumes_are_adult_end_diastolic(derived):
    _, doc, _ = derived
    s = mesh_summary(doc)
    lv, rv = s["cavities_mm3"]["lv"], s["cavities_mm3"]["rv"]
    # adult ED: LV ~ 120 mL, RV ~ 130 mL (physiology.md); the defaults give 115.6 / 128.8 mL
    assert 100e3 < lv < 135e3
    assert 110e3 < rv < 150e3
    walls = s["element_set_volumes_mm3"]
    assert 100e3 < walls["LV"] < 160e3  # LV myocardium ~ 130 mL (~ 140 g)
    # the RV set includes the junction hexes over two LV columns each side (79.4 mL measured)
    assert 25e3 < walls["RV"] < 90e3
    assert walls["LV"] + walls["RV"] == pytest.approx(s["wall_volume_mm3"], rel=1e-12)
    assert s["min_jacobian"] > 0


def test_surfaces_partition_the_exterior(derived):
    control, _, _ = derived
    ext = {tuple(f) for f in exterior_faces(control.hexes).tolist()}
    parts = [control.face_sets[n] for n in ("lv_endocardium", "rv_endocardium", "epicardium", "base")]
    union = [tuple(f) for p in parts for f in p.tolist()]
    assert len(union) == len(set(union))  # disjoint
    assert set(union) == ext  # and together the whole boundary


def test_cavities_are_closed_by_their_base_rims(derived):
    control, doc, _ = derived
    from shared.numerics.cavity import _FACE_EDGES, rim_edges
    from shared.numerics.topology import FACE_LOCAL_NODES

    for cav, rim_set in (("lv", "mitral_annulus"), ("rv", "tricuspid_annulus")):
        faces = doc.face_sets[doc.cavities[cav]]
        rim = rim_edges(doc.elements, faces)
        assert np.unique(rim[:, 2]).size == 1  # one rim loop: the base
        corners = np.array(_FACE_EDGES)[rim[:, 1]]  # face-local corner pairs
        local = FACE_LOCAL_NODES[faces[rim[:, 0], 1][:, None], corners]
        rim_nodes = np.unique(doc.elements[faces[rim[:, 0], 0][:, None], local])
        assert set(rim_nodes.tolist()) == set(control.node_sets[rim_set].tolist())
        assert np.allclose(control.nodes[rim_nodes, 2], control.metadata["template"]["base_z"])


def test_element_sets(derived):
    control, _, _ = derived
    es = control.element_sets
    E = control.n_elements
    assert np.intersect1d(es["LV"], es["RV"]).size == 0
    assert np.union1d(es["LV"], es["RV"]).size == E
    assert np.all(np.isin(es["septum"], es["LV"]))
    regions = [n for n in es if n.split("_")[0] in ("basal", "mid", "apical")] + ["apex"]
    allr = np.concatenate([es[n] for n in regions])
    assert allr.size == np.unique(allr).size == es["LV"].size  # the LV regions tile the LV
    # septal regions are the septum
    sept = np.concatenate([es[n] for n in regions if n.endswith("septal")])
    assert set(sept.tolist()) == set(es["septum"].tolist())


def test_registered_and_control_path(derived):
    control, _, _ = derived
    assert "biventricular" in TEMPLATES
    assert template_control_mesh("biventricular").digest() == control.digest()
    with pytest.raises(DocumentError, match="rv_half_angle"):
        biventricular_control(rv_half_angle=5.0)


def test_cli_template_and_info(tmp_path):
    out = tmp_path / "biv.json"
    run = [sys.executable, "-m", "solver_service"]
    subprocess.run(
        [*run, "template", "biventricular", "--out", str(out)], check=True, capture_output=True, timeout=120
    )
    info = json.loads(
        subprocess.run(
            [*run, "info", str(out), "--json"], check=True, capture_output=True, text=True, timeout=120
        ).stdout
    )
    assert set(info["cavities_mm3"]) == {"lv", "rv"}
    assert all(v > 0 for v in info["cavities_mm3"].values())
    assert {"LV", "RV", "septum"} <= set(info["element_set_volumes_mm3"])
    assert info["min_jacobian"] > 0


@pytest.mark.parametrize(
    "opts",
    [
        {"k": 6, "rows": 8},
        {"k": 5, "rows": 6},
        {"rv_depth": 20.0},
        {"k": 3, "rows": 4, "insertion": "regular"},
    ],
)
def test_other_resolutions_and_shapes_derive_cleanly(opts):
    # measured min scaled Jacobian 0.207 / 0.210 / 0.230 / 0.325
    _, report = derive(biventricular_control(**opts))
    assert report.ok and report.min_scaled_jacobian.min() >= 0.2


def test_the_junction_needs_four_columns_per_sector():
    with pytest.raises(DocumentError, match="insertion='regular'") as e:
        biventricular_control(k=3)
    assert e.value.path == "template.k"
    with pytest.raises(DocumentError) as e:
        biventricular_control(insertion="y")
    assert e.value.path == "template.insertion"


def _ring_azimuths_deg(control, k):
    """Azimuths (deg, in [-180, 180)) of the LV endocardial ring nodes of row 0 (apical ring), (4k,)."""
    p = control.nodes[: 4 * k]  # side nodes (i, j = 0) come first, i = 0 .. 4k - 1
    return np.degrees(np.arctan2(p[:, 1], p[:, 0]))


@pytest.mark.parametrize("k", [2, 3, 4, 5])
def test_the_insertion_band_fixes_the_columns_beside_the_septum(k):
    # the RV's insertion wedges stand on the LV column either side of the septal sector (ring nodes
    # k .. k + 1 and 4k - 1 .. 0); with insertion_band they span that azimuth at every k, the septal
    # sector keeps +-rv_half_angle and the other columns of the three sectors share the rest equally
    control = biventricular_control(k=k, rows=3, insertion="regular", insertion_band=15.0)
    phi = _ring_azimuths_deg(control, k)
    assert phi[0] == pytest.approx(-65.0, abs=1e-9) and phi[k] == pytest.approx(65.0, abs=1e-9)
    assert phi[k + 1] - phi[k] == pytest.approx(15.0, abs=1e-9)
    assert phi[0] - phi[4 * k - 1] == pytest.approx(15.0, abs=1e-9)
    rest = np.diff(np.unwrap(np.radians(phi[k + 1 : 4 * k])))
    assert np.degrees(rest) == pytest.approx((360.0 - 130.0 - 30.0) / (3 * k - 2), abs=1e-9)
    # without it, one uniform column of its sector (the template's earlier construction)
    phi0 = _ring_azimuths_deg(biventricular_control(k=k, rows=3, insertion="regular"), k)
    assert phi0[k + 1] - phi0[k] == pytest.approx(230.0 / (3 * k), abs=1e-9)


def test_the_insertion_band_keeps_the_rv_wall_volume_under_refinement():
    # the regular insertion's RV free wall (unloaded reproduction size) measured on the derived
    # meshes: uniform columns 39.7 / 36.3 / 33.1 mL at k 2 / 3 / 4 (rows 3 / 3 / 4; the wedges shrink
    # as 1/k, so a finer k is another geometry); with a 15-degree band 31.8 / 31.2 mL at k 3 / 4
    # (1.9 %; the cap row's wedges still narrow with k: 5.3 -> 4.2 mL)
    from shared.numerics.geometry import element_volumes

    geo = {"lv_endo": (19.0, 46.0), "lv_epi": (33.5, 56.0), "base_z": 14.0, "rv_depth": 15.0}

    def rv_wall_ml(**kw):
        doc, report = derive(biventricular_control(insertion="regular", **geo, **kw))
        assert report.ok and report.min_scaled_jacobian.min() >= 0.2
        return element_volumes(doc.element_values())[doc.element_sets["RV"]].sum() / 1e3

    coarse, fine = rv_wall_ml(k=3, rows=3, insertion_band=15.0), rv_wall_ml(k=4, rows=4, insertion_band=15.0)
    assert abs(fine / coarse - 1) < 0.03
    uniform3, uniform4 = rv_wall_ml(k=3, rows=3), rv_wall_ml(k=4, rows=4)
    assert uniform4 / uniform3 - 1 < -0.06  # -8.8 %


def test_the_insertion_band_must_fit_in_its_sector():
    for bad in (0.0, -5.0, 80.0):
        with pytest.raises(DocumentError, match="insertion_band") as e:
            biventricular_control(k=3, insertion="regular", insertion_band=bad)
        assert e.value.path == "template.insertion_band"
