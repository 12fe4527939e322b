"""The four-chamber layout with the RA as its own dome (anatomical_four_chamber_control(ra="dome"))."""

from __future__ import annotations

import time

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.documents.mesh_summary import mesh_summary
from shared.numerics.cavity import _FACE_EDGES, rim_edges
from shared.numerics.topology import FACE_LOCAL_NODES, exterior_faces
from shared.physiology.fibres import with_template_fibres
from shared.subdivision.derive import derive
from shared.templates.anatomical_four_chamber import VEIN_HOLES, anatomical_four_chamber_control

SURFACES = ("lv_endocardium", "rv_endocardium", "la_endocardium", "ra_endocardium", "epicardium")
ORIFICES = ("aortic_orifice", "pulmonary_orifice", *VEIN_HOLES)


@pytest.fixture(scope="module", params=[(1, 4), (2, 4), (1, 5)], ids=["caval1", "caval2", "k5"])
def derived(request):
    caval, k = request.param
    control = anatomical_four_chamber_control(ra="dome", caval_hexes=caval, k=k)
    t0 = time.perf_counter()
    doc, report = derive(control)
    return control, doc, report, time.perf_counter() - t0


def _loops(control, name):
    rims = rim_edges(control.hexes, control.face_sets[name])
    return sorted(np.count_nonzero(rims[:, 2] == loop) for loop in np.unique(rims[:, 2]))


def _rim_nodes(control, name):
    """The node ids of each rim loop of a face set, largest loop first."""
    f = control.face_sets[name]
    rims = rim_edges(control.hexes, f)
    g = control.hexes[f[rims[:, 0], 0][:, None], FACE_LOCAL_NODES[f[rims[:, 0], 1]]]
    ends = np.asarray(_FACE_EDGES)[rims[:, 1]]
    pairs = np.take_along_axis(g, ends, axis=1)
    loops = [set(pairs[rims[:, 2] == lp].ravel().tolist()) for lp in np.unique(rims[:, 2])]
    return sorted(loops, key=len, reverse=True)


def _nodes(control, name):
    f = control.face_sets[name]
    return np.unique(control.hexes[f[:, 0][:, None], FACE_LOCAL_NODES[f[:, 1]]])


def test_derives_valid_and_fast(derived):
    control, _, report, seconds = derived
    caval = control.metadata["template"].get("caval_hexes", 1)
    # k 4: 238 - 16 + 15 roof hexes (3 x 5) - 28 + 23 RA hexes, less 4 PV and 2 or 4 caval hexes;
    # k 5 (FINE_DOME_LAYOUT, fitted, not stored): 303 - 25 + 21 roof hexes (3 x 7) - 33 + 23 RA
    # hexes, less 6
    want = {(1, 4): 226, (2, 4): 224, (1, 5): 283}
    assert control.n_elements == want[(caval, control.metadata["template"]["k"])]
    assert report.ok
    # the bar (measured 0.211 at k 4 both ways, 0.215 at k 5)
    assert report.min_scaled_jacobian.min() >= 0.2
    assert report.g1_ordinary_max_deg < 1e-6  # G1 across every ordinary edge (measured 8e-14 deg)
    assert seconds < 2.0
    # no node is left over from the capsule's square roof or the sheet's RA half
    assert np.unique(control.hexes).size == control.nodes.shape[0]


def test_surfaces_and_orifices_tile_the_boundary(derived):
    control, _, _, _ = derived
    fs = control.face_sets
    ext = {tuple(f) for f in exterior_faces(control.hexes).tolist()}
    union = [tuple(f) for n in (*SURFACES, *ORIFICES) for f in fs[n].tolist()]
    assert len(union) == len(set(union)) and set(union) == ext


def test_the_ra_stands_on_the_tricuspid_ring_only(derived):
    """The RA cavity's bottom rim is a loop of its own (8 edges: 3 on the RV's free wall, 2 along
    the crista, 3 on the septum), not the RV's whole top (10 edges), and the RV's top beyond the
    crista is the pulmonary orifice: a strip of free faces (the RV's top faces from the crista to
    its + wedge, and the crista's two bottom faces) running from the septum round to the septum,
    in the AV plane. The two rings share the crista's nodes (its foot, its ends on the free wall
    and the septum), and together they are the RV's rim plus the crista's foot."""
    control, _, _, _ = derived
    t, ns, P = control.metadata["template"], control.node_sets, control.nodes
    k, m = t["k"], t["ra_columns"]
    caval = 6 if t.get("caval_hexes", 1) == 2 else 4
    assert _loops(control, "rv_endocardium") == [2 * k + 2]
    assert _loops(control, "ra_endocardium") == [caval, caval, 2 * m + 2]
    assert _loops(control, "la_endocardium") == [4, 4, 4, 4, 4 * k]
    assert _loops(control, "pulmonary_orifice") == [2 * (k - m + 4) + 2]  # one strip, not a ring
    for ring in ("tricuspid_annulus", "pulmonary_orifice", "aortic_orifice"):
        assert np.allclose(P[ns[ring], 2], t["base_z"]), ring
    assert np.intersect1d(ns["tricuspid_annulus"], ns["pulmonary_orifice"]).size == 3
    rv_rim = _rim_nodes(control, "rv_endocardium")[0]
    both = set(ns["tricuspid_annulus"].tolist()) | set(ns["pulmonary_orifice"].tolist())
    assert rv_rim < both and len(both - rv_rim) == 1  # the crista's foot
    assert _rim_nodes(control, "ra_endocardium")[0] == set(ns["tricuspid_annulus"].tolist())
    # the tricuspid faces are interior (the RA stands on them), the pulmonary ones free
    ext = {tuple(f) for f in exterior_faces(control.hexes).tolist()}
    assert not ext & {tuple(f) for f in control.face_sets["tricuspid_annulus"].tolist()}
    assert {tuple(f) for f in control.face_sets["pulmonary_orifice"].tolist()} <= ext


def test_the_ra_covers_less_of_the_la_than_the_sheet():
    """The RA's septal side is the LA's wall over ``ra_columns`` of sector A's ``k`` columns, and
    its nodes stay further round from the +y side (the target's aortic root) than the sheet's."""
    dome = anatomical_four_chamber_control(ra="dome")
    sheet = anatomical_four_chamber_control()
    t = dome.metadata["template"]
    assert dome.element_sets["atrial_septum"].size == t["ra_columns"] * t["rows_a"]
    assert sheet.element_sets["atrial_septum"].size == t["k"] * t["rows_a"]

    def front(c):  # largest azimuth (deg) of an RA node above the AV plane's first row
        X = c.nodes[np.unique(c.hexes[c.element_sets["RA"]])]
        X = X[X[:, 2] > 8.0]
        return np.degrees(np.arctan2(X[:, 1], X[:, 0])).max()

    assert front(dome) < front(sheet) - 10.0  # measured 45.0 against 67.5 deg (one LA column less)


def test_cavities_closed_by_one_lid_per_rim(derived):
    _, doc, _, _ = derived
    want = {"lv": 1, "rv": 1, "la": 5, "ra": 3}
    for cav, n in want.items():
        rims = rim_edges(doc.elements, doc.face_sets[doc.cavities[cav]])
        assert np.unique(rims[:, 2]).size == n, cav
    s = mesh_summary(doc)
    v = {c: x / 1e3 for c, x in s["cavities_mm3"].items()}
    assert all(20.0 < v[c] < 250.0 for c in ("lv", "rv", "la", "ra")), v
    walls = s["element_set_volumes_mm3"]
    assert sum(walls[c] for c in ("LV", "RV", "LA", "RA")) == pytest.approx(s["wall_volume_mm3"], rel=1e-12)


def test_chambers_fibres_and_sets(derived):
    control, doc, _, _ = derived
    es, fs = control.element_sets, control.face_sets
    chambers = np.concatenate([es[c] for c in ("LV", "RV", "LA", "RA")])
    assert chambers.size == np.unique(chambers).size == control.n_elements
    assert np.all(np.isin(fs["atrial_septum_ra"][:, 0], es["LA"]))
    assert np.all(np.isin(fs["septum_rv"][:, 0], es["LV"]))
    # every caval and PV node set is its hole's endocardial rim
    for name in VEIN_HOLES:
        cav = "ra_endocardium" if name in ("svc", "ivc") else "la_endocardium"
        rims = _rim_nodes(control, cav)
        assert set(control.node_sets[name].tolist()) in rims, name
        assert set(control.node_sets[name].tolist()) <= set(_nodes(control, name).tolist()), name
    R = with_template_fibres(doc).node_fields["fibre_frame"]
    assert np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max() < 1e-12
    assert np.linalg.det(R).min() > 0


@pytest.mark.parametrize(
    ("option", "value", "field"),
    [
        ("ra", "bubble", "template.ra"),
        ("ra_columns", 4, "template.ra_columns"),
        ("ra_columns", 2, "template.ra_columns"),
        ("caval_hexes", 3, "template.caval_hexes"),
    ],
)
def test_bad_options_name_their_field(option, value, field):
    with pytest.raises(DocumentError) as e:
        anatomical_four_chamber_control(**{"ra": "dome", option: value})
    assert e.value.path == field
