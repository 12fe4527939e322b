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
from four_chamber_error_map import face_map, layout_tags, nearest_place

SLOT_OPTIONS = {"aortic": "slot", "k": 5, "ra_columns": 5, "rv_half_angle": 75.0, "curtain_pull": 0.2}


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


def test_layout_tags_of_the_slot_layout():
    """The slot layout (297 hexes, its IVC in the dome's place or moved) and its crista variant
    (283): the tags are rebuilt
    with its holes, the aortic orifice's owners are the LV and RV top rows (the floor: LV columns
    and roof columns 2, 3) and the LA and RA first rows above them (the ceiling)."""
    # the crista variant (ra_columns 3) has its slot over the same columns
    for extra in ({}, {"ivc_column": 0}, {"aortic": "crista", "ra_columns": 3}):
        control = anatomical_four_chamber_control(**{**DOME_LAYOUT, **SLOT_OPTIONS, **extra})
        tags = layout_tags(control)
        assert tags is not None and len(tags) == control.n_elements
        owners = sorted(tags[e] for e in control.face_sets["aortic_orifice"][:, 0])
        assert owners == sorted(f"{k} {a} {j}" for k in ("side", "sheet") for a in (2, 3) for j in (4, 5))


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
