"""The dome layout with the aortic root between the RV's inlet and outlet (aortic="slot")."""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_four_chamber_dome import _loops, _rim_nodes

from shared.documents.errors import DocumentError
from shared.documents.mesh_summary import mesh_summary
from shared.numerics.cavity import rim_edges
from shared.numerics.topology import exterior_faces
from shared.physiology.fibres import with_template_fibres
from shared.subdivision.derive import derive
from shared.templates.anatomical_four_chamber import VEIN_HOLES, anatomical_four_chamber_control

SURFACES = ("lv_endocardium", "rv_endocardium", "la_endocardium", "ra_endocardium", "epicardium")
ORIFICES = ("aortic_orifice", "pulmonary_orifice", *VEIN_HOLES)
# the options of the fit's SLOT_LAYOUT (solver_service/anatomy/four_chamber_fit.py) at the
# layout's default sizes, not turned
SLOT = {
    "ra": "dome",
    "aortic": "slot",
    "k": 5,
    "ra_columns": 5,
    "rv_wall": 6.0,
    "la_wall_insertion": 8.0,
    "rv_half_angle": 75.0,
    "curtain_pull": 0.2,
    "la_axes": (24.0, 24.0),
}


@pytest.fixture(scope="module")
def derived():
    control = anatomical_four_chamber_control(**SLOT)
    t0 = time.perf_counter()
    doc, report = derive(control)
    return control, doc, report, time.perf_counter() - t0


def _azimuth(P, ids):
    c = P[ids].mean(axis=0)
    return np.degrees(np.arctan2(c[1], c[0]))


def test_derives_valid_and_fast(derived):
    control, _, report, seconds = derived
    # capsule 20 x 9 side hexes + 25 apex cap, RV sheet 7 x 5 + 5 under the cap, LA roof 5 x 5,
    # RA 4 rows of 7 + a top row of 5: 303, less 4 PV and 2 caval holes
    assert control.n_elements == 297
    assert report.ok
    assert report.min_scaled_jacobian.min() >= 0.2  # the bar (measured 0.255)
    assert report.g1_ordinary_max_deg < 1e-6  # G1 across every ordinary edge (round-off)
    assert seconds < 2.0
    assert np.unique(control.hexes).size == control.nodes.shape[0]  # no merged node left over


def test_surfaces_and_orifices_tile_the_boundary(derived):
    control, _, _, _ = derived
    fs = control.face_sets
    ext = {tuple(f) for f in exterior_faces(control.hexes).tolist()}
    union = [tuple(f) for n in (*SURFACES, *ORIFICES) for f in fs[n].tolist()]
    assert len(union) == len(set(union)) and set(union) == ext
    # the slot: 2 LV top faces + 2 roof tops (floor), 2 curtain + 2 crista bottoms (ceiling)
    assert fs["aortic_orifice"].shape == (8, 2)


def test_the_roof_splits_the_rv_rim_and_the_rings_are_loops(derived):
    """The roof closes the RV over the root: its top rim is two loops, the tricuspid (5 edges: 2
    on the free wall, 3 on the septum) and the pulmonary (3 edges), not one of 2 k + 2 edges.
    Each ring's node set is its loop, in the AV plane; the aortic orifice is one band of free
    faces (two loops: its LV edge and its outer mouth) whose LV edge is the 4-node ring."""
    control, _, _, _ = derived
    t, ns, P = control.metadata["template"], control.node_sets, control.nodes
    assert _loops(control, "rv_endocardium") == [3, 5]
    assert _loops(control, "ra_endocardium") == [3, 4, 4, 5]  # + the loop beside the crista
    assert _loops(control, "la_endocardium") == [4, 4, 4, 4, 4 * t["k"]]
    assert _loops(control, "lv_endocardium") == [4 * t["k"]]  # mitral + aortic together
    for ring in ("tricuspid_annulus", "pulmonary_orifice", "aortic_orifice", "mitral_annulus"):
        assert np.allclose(P[ns[ring], 2], t["base_z"]), ring
    rv_rims = _rim_nodes(control, "rv_endocardium")
    assert rv_rims[0] == set(ns["tricuspid_annulus"].tolist())
    assert rv_rims[1] < set(ns["pulmonary_orifice"].tolist())  # and the crista's foot
    assert _rim_nodes(control, "ra_endocardium")[0] == set(ns["tricuspid_annulus"].tolist())
    assert _loops(control, "aortic_orifice") == [4, 4]
    aortic = set(ns["aortic_orifice"].tolist())
    assert len(aortic) == 4 and aortic in _rim_nodes(control, "aortic_orifice")
    # the ring shares the curtain's node and its two ends with the mitral ring (the LA's rim)
    assert len(aortic & set(ns["mitral_annulus"].tolist())) == 3
    assert not aortic & set().union(*rv_rims)  # the aortic ring does not touch the RV's cavity
    ext = {tuple(f) for f in exterior_faces(control.hexes).tolist()}
    for ring in ("mitral_annulus", "tricuspid_annulus"):
        assert not ext & {tuple(f) for f in control.face_sets[ring].tolist()}, ring
    for ring in ("aortic_orifice", "pulmonary_orifice"):
        assert {tuple(f) for f in control.face_sets[ring].tolist()} <= ext, ring


def test_the_aortic_ring_lies_between_the_tricuspid_and_the_pulmonary(derived):
    """The point of the layout: round the LV axis the aortic ring's centre lies between the
    tricuspid and pulmonary rings' (measured -44, +15 and +59 degrees, the septum at 0, not
    turned; the target's -39, +34 and +59), and it is on the LV's rim, not past the RV's
    insertion (the arc layout's stands at +110). The margins (20 degrees) are under half the
    measured gaps (59, 44)."""
    control, _, _, _ = derived
    P, ns = control.nodes, control.node_sets
    tri, aortic, pulm = (
        _azimuth(P, ns[r]) for r in ("tricuspid_annulus", "aortic_orifice", "pulmonary_orifice")
    )
    assert tri + 20.0 < aortic < pulm - 20.0, (tri, aortic, pulm)
    arc = anatomical_four_chamber_control(**{**SLOT, "aortic": "arc", "ra_columns": 3})
    assert _azimuth(arc.nodes, arc.node_sets["aortic_orifice"]) > pulm  # the arc: past the RV
    r = np.hypot(P[ns["aortic_orifice"], 0], P[ns["aortic_orifice"], 1])
    lv_r = SLOT.get("lv_endo", (22.0, 80.0))[0]
    assert np.all(r <= lv_r + 1e-9) and np.all(r >= (1 - SLOT["curtain_pull"]) * lv_r - 1e-9)


def test_cavities_closed_by_one_lid_per_rim(derived):
    _, doc, _, _ = derived
    want = {"lv": 1, "rv": 2, "la": 5, "ra": 4}
    for cav, n in want.items():
        rims = rim_edges(doc.elements, doc.face_sets[doc.cavities[cav]])
        assert np.unique(rims[:, 2]).size == n, cav
    s = mesh_summary(doc)
    v = {c: x / 1e3 for c, x in s["cavities_mm3"].items()}
    # measured LV 80.7, RV 105.8, LA 45.0, RA 47.7 mL at the layout's default size
    assert all(np.isfinite(v[c]) and 20.0 < v[c] < 250.0 for c in ("lv", "rv", "la", "ra")), v
    walls = s["element_set_volumes_mm3"]
    assert sum(walls[c] for c in ("LV", "RV", "LA", "RA")) == pytest.approx(s["wall_volume_mm3"], rel=1e-12)


def test_every_set_of_the_dome_and_valid_fibres(derived):
    control, doc, _, _ = derived
    dome = anatomical_four_chamber_control(ra="dome", k=5)
    for kind in ("face_sets", "node_sets", "element_sets"):
        assert set(getattr(dome, kind)) <= set(getattr(control, kind)), kind
    es = control.element_sets
    chambers = np.concatenate([es[c] for c in ("LV", "RV", "LA", "RA")])
    assert chambers.size == np.unique(chambers).size == control.n_elements
    # the floor belongs to the LV and the RV (the roof), the ceiling to the LA and the RA
    owners = control.face_sets["aortic_orifice"][:, 0]
    assert np.isin(owners, es["LV"]).sum() == np.isin(owners, es["RV"]).sum() == 2
    assert np.isin(owners, es["LA"]).sum() == np.isin(owners, es["RA"]).sum() == 2
    for name in VEIN_HOLES:
        cav = "ra_endocardium" if name in ("svc", "ivc") else "la_endocardium"
        assert set(control.node_sets[name].tolist()) in _rim_nodes(control, cav), name
    R = with_template_fibres(doc).node_fields["fibre_frame"]
    assert np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max() < 1e-12
    assert np.linalg.det(R).min() > 0


def test_the_other_layouts_are_unchanged():
    """The option leaves the arc layouts node for node: the k 5 dome as the fit's FINE_DOME_LAYOUT
    builds it has the node count it had (566) and no 'aortic' in its metadata."""
    dome = anatomical_four_chamber_control(ra="dome", k=5)
    assert dome.nodes.shape[0] == 566 and "aortic" not in dome.metadata["template"]


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"aortic": "bubble"}, "template.aortic"),
        ({"ra": "sheet"}, "template.aortic"),
        ({"ra_columns": 4}, "template.ra_columns"),
        ({"k": 4, "ra_columns": 5}, "template.ra_columns"),
        ({"ivc_column": 6}, "template.ivc_column"),
        ({"aortic": "arc", "ivc_column": 0}, "template.ivc_column"),
    ],
)
def test_bad_options_name_their_field(options, field):
    with pytest.raises(DocumentError) as e:
        anatomical_four_chamber_control(**{**SLOT, **options})
    assert e.value.path == field
