"""The aortic slot under the RA's crista (aortic="crista"): the RA keeps the dome's 3 columns."""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_four_chamber_slot import SLOT, SURFACES, _azimuth, _loops, _rim_nodes

from shared.documents.errors import DocumentError
from shared.documents.mesh_summary import mesh_summary
from shared.numerics.cavity import rim_edges
from shared.numerics.topology import FACE_LOCAL_NODES, exterior_faces
from shared.physiology.fibres import with_template_fibres
from shared.subdivision.derive import derive
from shared.templates.anatomical_four_chamber import VEIN_HOLES, anatomical_four_chamber_control

ORIFICES = ("aortic_orifice", "pulmonary_orifice", *VEIN_HOLES)
# the options of the fit's CRISTA_LAYOUT (solver_service/anatomy/four_chamber_fit.py) at the
# layout's default sizes, not turned: the slot's with the dome's ra_columns 3
CRISTA = {**SLOT, "aortic": "crista", "ra_columns": 3}


@pytest.fixture(scope="module")
def derived():
    control = anatomical_four_chamber_control(**CRISTA)
    t0 = time.perf_counter()
    doc, report = derive(control)
    return control, doc, report, time.perf_counter() - t0


def test_derives_valid_and_fast(derived):
    control, _, report, seconds = derived
    # the k 5 dome's hexes (283): the roof and the slot merge and split nodes only
    assert control.n_elements == 283
    assert report.ok
    assert report.min_scaled_jacobian.min() >= 0.2  # the bar (measured 0.222)
    assert report.g1_ordinary_max_deg < 1e-6  # G1 across every ordinary edge (round-off)
    assert seconds < 2.0
    assert np.unique(control.hexes).size == control.nodes.shape[0]  # no merged node left over


def test_surfaces_and_orifices_tile_the_boundary(derived):
    control, _, _, _ = derived
    fs = control.face_sets
    ext = {tuple(f) for f in exterior_faces(control.hexes).tolist()}
    union = [tuple(f) for n in (*SURFACES, *ORIFICES) for f in fs[n].tolist()]
    assert len(union) == len(set(union)) and set(union) == ext
    # the slot: 2 LV top faces + 2 roof tops (floor), 2 curtain + 2 crista bottoms (ceiling);
    # the pulmonary: the RV's 2 free top faces past the roof (its + wedge included)
    assert fs["aortic_orifice"].shape == (8, 2)
    assert fs["pulmonary_orifice"].shape == (2, 2)


def test_the_rims_and_rings_are_loops(derived):
    """The roof splits the RV's top rim into the tricuspid loop (5 edges) and the pulmonary (3).
    The RA's bottom rim is the tricuspid loop plus, through the septum's node under the crista's
    hex, the 3-edge loop between the crista's two bottoms and the atrial septum (8 edges, one rim);
    its two extra nodes are the slot's, not the RV's. The aortic ring is the 4-node LV loop of
    its band, 3 nodes shared with the mitral ring, none with the RV's rims."""
    control, _, _, _ = derived
    t, ns, P = control.metadata["template"], control.node_sets, control.nodes
    assert _loops(control, "rv_endocardium") == [3, 5]
    assert _loops(control, "ra_endocardium") == [4, 4, 8]  # the cavae, the bottom
    assert _loops(control, "la_endocardium") == [4, 4, 4, 4, 4 * t["k"]]
    assert _loops(control, "lv_endocardium") == [4 * t["k"]]  # mitral + aortic together
    for ring in ("tricuspid_annulus", "pulmonary_orifice", "aortic_orifice", "mitral_annulus"):
        assert np.allclose(P[ns[ring], 2], t["base_z"]), ring
    tri = set(ns["tricuspid_annulus"].tolist())
    rv_rims = _rim_nodes(control, "rv_endocardium")
    assert rv_rims[0] == tri and rv_rims[1] == set(ns["pulmonary_orifice"].tolist())
    ra_bottom = _rim_nodes(control, "ra_endocardium")[0]
    f = control.face_sets["aortic_orifice"]
    band = set(control.hexes[f[:, 0][:, None], FACE_LOCAL_NODES[f[:, 1]]].ravel().tolist())
    extra = ra_bottom - tri
    assert ra_bottom > tri and len(extra) == 2 and extra <= band and not extra & set().union(*rv_rims)
    aortic = set(ns["aortic_orifice"].tolist())
    assert len(aortic) == 4 and aortic in _rim_nodes(control, "aortic_orifice")
    assert len(aortic & set(ns["mitral_annulus"].tolist())) == 3
    assert not aortic & set().union(*rv_rims)
    ext = {tuple(f) for f in exterior_faces(control.hexes).tolist()}
    for ring in ("mitral_annulus", "tricuspid_annulus"):
        assert not ext & {tuple(f) for f in control.face_sets[ring].tolist()}, ring
    for ring in ("aortic_orifice", "pulmonary_orifice"):
        assert {tuple(f) for f in control.face_sets[ring].tolist()} <= ext, ring


def test_the_aortic_ring_lies_between_the_tricuspid_and_the_pulmonary(derived):
    """As in the slot layout: measured -44, +15 and +60 degrees round the LV axis (the septum at
    0, not turned; the target's -39, +34, +59); margins 20 degrees, under half the gaps (59, 45)."""
    control, _, _, _ = derived
    P, ns = control.nodes, control.node_sets
    tri, aortic, pulm = (
        _azimuth(P, ns[r]) for r in ("tricuspid_annulus", "aortic_orifice", "pulmonary_orifice")
    )
    assert tri + 20.0 < aortic < pulm - 20.0, (tri, aortic, pulm)


def test_the_ra_keeps_the_domes_columns_and_cavities_close(derived):
    """The point of the variant: the RA is the dome's at ra_columns 3 (the same RA hexes and
    atrial septum as the arc dome built with the same options), not the slot's 5 columns over the
    whole septal sector. One lid per rim (RA 3: the bottom's two loops share a node, so they are
    one rim); the volumes are finite and positive (measured LV 80.7, RV 107.8, LA 45.0, RA 27.0
    mL; the arc dome's RA 40.4: the crista's pull makes the RA shallow next to the root)."""
    control, doc, _, _ = derived
    dome = anatomical_four_chamber_control(**{**CRISTA, "aortic": "arc"})
    slot = anatomical_four_chamber_control(**SLOT)
    es = control.element_sets
    for name in ("RA", "atrial_septum"):
        assert es[name].size == dome.element_sets[name].size < slot.element_sets[name].size, name
    for cav, n in {"lv": 1, "rv": 2, "la": 5, "ra": 3}.items():
        rims = rim_edges(doc.elements, doc.face_sets[doc.cavities[cav]])
        assert np.unique(rims[:, 2]).size == n, cav
    s = mesh_summary(doc)
    v = {c: x / 1e3 for c, x in s["cavities_mm3"].items()}
    assert all(np.isfinite(v[c]) and 20.0 < v[c] < 250.0 for c in ("lv", "rv", "la", "ra")), v


def test_every_set_of_the_dome_and_valid_fibres(derived):
    control, doc, _, _ = derived
    dome = anatomical_four_chamber_control(ra="dome", k=5)
    for kind in ("face_sets", "node_sets", "element_sets"):
        assert set(getattr(dome, kind)) <= set(getattr(control, kind)), kind
    es = control.element_sets
    # the floor belongs to the LV and the RV (the roof), the ceiling to the LA and the RA (crista)
    owners = control.face_sets["aortic_orifice"][:, 0]
    assert [int(np.isin(owners, es[c]).sum()) for c in ("LV", "RV", "LA", "RA")] == [2, 2, 2, 2]
    assert np.isin(control.face_sets["pulmonary_orifice"][:, 0], es["RV"]).all()
    R = with_template_fibres(doc).node_fields["fibre_frame"]
    assert np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max() < 1e-12
    assert np.linalg.det(R).min() > 0
    assert control.metadata["template"]["aortic"] == "crista"


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"ra": "sheet"}, "template.aortic"),
        ({"ra_columns": 2}, "template.ra_columns"),
        ({"ra_columns": 5}, "template.ra_columns"),  # k - 1 at most: room for the pulmonary
        ({"ivc_column": 6}, "template.ivc_column"),
    ],
)
def test_bad_options_name_their_field(options, field):
    with pytest.raises(DocumentError) as e:
        anatomical_four_chamber_control(**{**CRISTA, **options})
    assert e.value.path == field
