"""tools/four_chamber_error_map.py: the per-face distances and the layout tags it reports."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from shared.modelling.surface_target import SurfaceTarget
from shared.numerics.geometry import at_points
from shared.numerics.tessellation import tessellate
from shared.subdivision.derive import derive
from shared.templates.anatomical_four_chamber import anatomical_four_chamber_control
from solver_service.anatomy.four_chamber_fit import DOME_LAYOUT

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from four_chamber_error_map import face_map, layout_tags, mesh_rings, nearest_place, paired_veins, ring_lines

from solver_service.anatomy.four_chamber_fit import VEINS, Ring


@pytest.fixture(scope="module")
def dome():
    control = anatomical_four_chamber_control(**DOME_LAYOUT)
    return control, derive(control)[0]


def test_layout_tags_follow_the_element_sets(dome):
    """The tags rebuilt from the metadata must name each chamber's hexes as the layout's sets do:
    the RV is the sheet below row rows_v (5), the RA the sheet above, the LA the capsule's upper
    side and the roof, the LV's apex the cap (an off-by-one in the hole removal would shift them)."""
    control, _ = dome
    tags = layout_tags(control)
    assert tags is not None and len(tags) == control.n_elements
    kind = [(t.split()[0], int(t.split()[2])) for t in tags]
    assert {kind[e][0] for e in control.element_sets["apex"]} == {"cap"}
    assert all(kind[e][0] == "sheet" and kind[e][1] < 5 for e in control.element_sets["RV"])
    assert all(kind[e][0] == "sheet" and kind[e][1] >= 5 for e in control.element_sets["RA"])
    la = control.element_sets["LA"]
    assert all(kind[e][0] == "roof" or (kind[e][0] == "side" and kind[e][1] >= 5) for e in la)
    assert layout_tags(anatomical_four_chamber_control()) is None  # the sheet layout: no tags


def test_a_target_made_of_the_mesh_itself_is_at_zero_and_a_moved_face_is_found(dome):
    """Exact case: the target is the derived mesh's own RV endocardium (tessellated 6 x 6 a face,
    so the face samples lie within the chordal error, < 0.3 mm on these ~20 mm faces, of it;
    one surface keeps the test under 2 s). Then one
    face's target vertices are moved 5 mm along the face's normal: that face's largest distance
    must be near 5 mm (less where its edge vertices, welded to a neighbour's, stay) and be the
    worst of its surface."""
    _, mesh = dome
    X = mesh.element_values()
    V, T, owner = {}, {}, {}
    for name in ("rv_endocardium",):
        t = tessellate(X, mesh.elements, mesh.face_sets[name], 6)
        V[name], _ = at_points(X, t.element, t.xi)
        T[name] = t.triangles()
        owner[name] = t.element
    rows = face_map(mesh, SurfaceTarget(V, T), names=("rv_endocardium",))
    assert max(r["max"] for r in rows) < 0.3
    e = int(mesh.face_sets["rv_endocardium"][3, 0])
    moved = dict(V)
    own = owner["rv_endocardium"] == e
    P, tri = V["rv_endocardium"], T["rv_endocardium"]
    inside = tri[own[tri].all(axis=1)]
    n = np.cross(P[inside[:, 1]] - P[inside[:, 0]], P[inside[:, 2]] - P[inside[:, 0]]).sum(axis=0)
    moved["rv_endocardium"] = P + 5.0 * own[:, None] * (n / np.linalg.norm(n))
    rows = face_map(mesh, SurfaceTarget(moved, T), names=("rv_endocardium",))
    worst = max(rows, key=lambda r: r["max"])
    assert worst["element"] == e and 4.0 < worst["max"] <= 5.3


def test_nearest_place():
    places = {"a": np.array([[1.0, 0, 0]]), "b": np.array([[10.0, 0, 0], [8, 0, 0]])}
    names, d = nearest_place(np.array([[0.0, 0, 0], [9, 0, 0]]), places)
    assert names == ["a", "b"] and np.allclose(d, [1.0, 1.0])


HOLES = ("mitral_annulus", "aortic_orifice", "tricuspid_annulus", "pulmonary_orifice", "svc", "ivc", *VEINS)
RING_OF = dict(zip(("mitral", "aortic", "tricuspid", "pulmonary", "svc", "ivc", *VEINS), HOLES, strict=True))


def test_mesh_rings_are_the_layouts_openings(dome):
    """Each ring split off the derived endocardia's rims must be the layout's own opening: its
    centre nearer the centroid of that opening's node set than of any other's (the sets are the
    openings' nodes, built apart from the rims; a wrong split of a ventricle's top, or the SVC
    and IVC swapped by the height rule, puts a centre nearer another set). The veins are named by
    angle, not by the layout, so only the four together are checked against the four sets. The
    aortic and pulmonary rings lie in the AV plane z = 0, where the layout builds them, and are
    their slots' two lips, found again from the slots' own face sets (a valve ring that keeps the
    slot's lip, or a slot ring that loses one lip, fails here)."""
    _, mesh = dome
    rings = mesh_rings(mesh)
    assert sorted(rings) == sorted(RING_OF)
    centroid = {h: mesh.node_positions[mesh.node_sets[h]].mean(axis=0) for h in HOLES}
    for name, hole in RING_OF.items():
        d = {h: np.linalg.norm(rings[name].centre - c) for h, c in centroid.items()}
        nearest = min(d, key=d.get)
        assert nearest == hole or (name in VEINS and nearest in VEINS), (name, nearest)
    assert {min(centroid, key=lambda h: np.linalg.norm(rings[v].centre - centroid[h])) for v in VEINS} == set(
        VEINS
    )
    for name in ("aortic", "pulmonary"):  # the slots' lips: faces of the AV plane
        assert np.abs(rings[name].points[:, 2]).max() < 1e-9, name
    # the slots' lips are edges of the slots' own faces (the layout's orifice face sets), sampled
    # alike (6 a face edge), so each lip point is one of their points; the valve ring shares
    # with its slot at most the slot's two ends
    X = mesh.element_values()
    for ring, slot, faces in (
        ("mitral", "aortic", "aortic_orifice"),
        ("tricuspid", "pulmonary", "pulmonary_orifice"),
    ):
        t = tessellate(X, mesh.elements, mesh.face_sets[faces], 6)
        F = at_points(X, t.element, t.xi)[0]
        near = [np.linalg.norm(rings[n].points[:, None] - F[None], axis=2).min(axis=1) for n in (slot, ring)]
        assert near[0].max() < 1e-6 and np.count_nonzero(near[1] < 1e-6) <= 2, (slot, ring)
        # and both lips are in the slot's ring: every endocardial-edge point (xi3 = 0) of those
        # faces but the two ends
        lips = F[t.xi[:, 2] == 0.0]
        missed = np.linalg.norm(lips[:, None] - rings[slot].points[None], axis=2).min(axis=1) > 1e-6
        assert lips.size and np.count_nonzero(missed) <= 2, slot
    # the valve rings: only their nodes are held in z = 0; the Hermite curve between two of them
    # leaves the plane by 0.05 mm on the mitral, 0.005 on the tricuspid (measured)
    for name in ("mitral", "tricuspid"):
        assert np.abs(rings[name].points[:, 2]).max() < 0.1, name


def test_ring_lines_give_the_shift_and_pair_renumbered_veins():
    """Exact: the target's rings are ours moved by (3, 4, 0) mm with the veins renumbered; every
    offset must be 5.0, and the pairing must undo the renumbering (else a vein's offset is the
    ~25 mm between rings). The rings stand 36 degrees apart on a 40 mm circle, 24.7 mm from each
    other, so any other pairing has two terms over 19.7 mm: the right one (sum 20) is the least."""
    a = np.radians(36.0 * np.arange(len(RING_OF)))
    ours = {n: Ring(np.array([40 * np.cos(t), 40 * np.sin(t), 0.0]), 5.0 + i, np.array([0.0, 0, 1]),
                    np.zeros((0, 3))) for i, (n, t) in enumerate(zip(RING_OF, a, strict=True))}  # fmt: skip
    shift = np.array([3.0, 4.0, 0.0])
    moved = {n: Ring(r.centre + shift, r.radius, r.normal, r.points) for n, r in ours.items()}
    theirs = {
        **moved,
        "pv_1": moved["pv_3"],
        "pv_2": moved["pv_1"],
        "pv_3": moved["pv_4"],
        "pv_4": moved["pv_2"],
    }
    paired = paired_veins(ours, theirs)
    assert all(paired[v] is ours[w] for v, w in zip(VEINS, ("pv_3", "pv_1", "pv_4", "pv_2"), strict=True))
    rows = [line.split() for line in ring_lines(ours, theirs)[2:]]
    assert [r[0] for r in rows] == list(RING_OF)
    assert all(float(r[1]) == 5.0 and r[6] == r[7] for r in rows)
