"""Issue 15 with the real bpy wheel: Blender's own edit tools, then Update Hexes, walls, fitting.

Each test edits a template with Blender's own mesh operators (Extrude, Delete, Duplicate + Merge by
Distance), runs the add-on's operators headless, and checks the recovered hexahedra derive.
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.subdivision.control_mesh import ControlMesh
from shared.subdivision.derive import derive

bpy = pytest.importorskip("bpy")


def _template(name, **settings):
    s = bpy.context.scene.hermite_heart
    if name == "lv-ellipsoid":  # these edits were sized on the Land LV (the panel's default is human)
        settings.setdefault("template_size", "land")
    for k, v in settings.items():
        setattr(s, k, v)
    assert bpy.ops.heart.new_template(template=name) == {"FINISHED"}
    return bpy.context.active_object


def _control(obj):
    from hermite_heart import mesh_bridge

    return ControlMesh.from_dict(mesh_bridge.document_from_object(obj))


def _edit(obj):
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")


def _select_faces_of_set(obj, name):
    import bmesh

    bm = bmesh.from_edit_mesh(obj.data)
    layer = bm.faces.layers.bool.get(f"face_set:{name}")
    for v in bm.verts:
        v.select = False
    for e in bm.edges:
        e.select = False
    for f in bm.faces:
        f.select = False
    n = 0
    for f in bm.faces:
        if f[layer]:
            f.select_set(True)  # selects its vertices and edges too (Extrude acts on those)
            n += 1
    bmesh.update_edit_mesh(obj.data)
    return n


def test_extruding_the_base_ring_with_blenders_extrude_adds_a_ring_of_hexes(addon):
    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    before = _control(obj)
    _edit(obj)
    n_base = _select_faces_of_set(obj, "base")
    assert n_base == before.face_sets["base"].shape[0]
    bpy.ops.mesh.extrude_region_move(TRANSFORM_OT_translate={"value": (0.0, 0.0, 3.0)})
    # Export now refuses: the vertex count changed; the message says what to do.
    from hermite_heart import mesh_bridge
    from hermite_heart.shared.documents.errors import DocumentError

    bpy.ops.object.mode_set(mode="OBJECT")
    with pytest.raises(DocumentError, match="Update Hexes"):
        mesh_bridge.document_from_object(obj)
    bpy.ops.object.mode_set(mode="EDIT")
    assert bpy.ops.heart.update_hexes() == {"FINISHED"}
    assert obj.mode == "EDIT"  # operators leave the user where they were
    bpy.ops.object.mode_set(mode="OBJECT")
    after = _control(obj)
    assert after.hexes.shape[0] == before.hexes.shape[0] + n_base
    # Blender copies face attributes onto the faces Extrude makes: the new ring's inner and outer
    # side faces join the endocardium and epicardium sets, its top faces the base set
    for name in ("endocardium", "epicardium"):
        assert after.face_sets[name].shape[0] == before.face_sets[name].shape[0] + n_base
    assert after.face_sets["base"].shape[0] == n_base
    # the base face set (copied by Extrude onto the new top faces) now marks the new top
    top_z = after.nodes[np.unique(after.hexes[after.face_sets["base"][:, 0]])][:, 2].max()
    assert top_z == pytest.approx(before.nodes[:, 2].max() + 3.0, abs=1e-5)
    _, report = derive(after)
    assert report.ok and float(np.min(report.min_scaled_jacobian)) > 0.2


def test_extruding_the_epicardial_region_with_blenders_extrude_adds_a_layer_of_hexes(addon):
    # Issue 23: E on a region of faces joins new and old vertices only along the region's
    # boundary (here the base ring), so the new layer's inner vertices were in no hexahedron
    # ("33 vertices in no hexahedron"). They are joined to the vertices they were extruded from.
    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    before = _control(obj)
    _edit(obj)
    n_epi = _select_faces_of_set(obj, "epicardium")
    bpy.ops.mesh.extrude_region_shrink_fatten(TRANSFORM_OT_shrink_fatten={"value": 2.0})
    assert bpy.ops.heart.update_hexes() == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    after = _control(obj)
    assert after.hexes.shape[0] == before.hexes.shape[0] + n_epi
    # every old epicardial node now has exactly one new neighbour 2 mm out along its normal
    old_epi = np.unique(before.hexes[before.face_sets["epicardium"][:, 0]][:, 4:])
    new_epi = np.unique(after.hexes[after.face_sets["epicardium"][:, 0]][:, 4:])
    assert new_epi.size == old_epi.size and not np.intersect1d(new_epi, old_epi).size
    d = np.linalg.norm(after.nodes[new_epi][:, None] - before.nodes[old_epi][None], axis=2).min(axis=1)
    assert d == pytest.approx(np.full(d.size, 2.0), abs=0.15)  # shrink/fatten keeps the shell's thickness
    # the epicardium face set (an attribute Extrude copies) moved onto the new outer faces, the
    # endocardium and the cavity are untouched, and the thicker wall derives with good Jacobians
    assert after.face_sets["epicardium"].shape[0] == n_epi
    assert after.face_sets["endocardium"].shape[0] == before.face_sets["endocardium"].shape[0]
    assert set(after.cavities) == set(before.cavities)
    _, report = derive(after)
    assert report.ok and float(np.min(report.min_scaled_jacobian)) > 0.2


def test_deleting_a_column_of_nodes_leaves_valid_hexes_around_the_hole(addon):
    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    before = _control(obj)
    # a mid-wall column: the endocardial and epicardial node of one corner of a mid-height hex
    # (the template's xi3 runs endocardium -> epicardium, so local corners 0 and 4 are a column)
    centre_z = before.nodes[before.hexes].mean(axis=1)[:, 2]
    h = int(np.argmin(np.abs(centre_z - np.median(centre_z))))
    doomed = {int(before.hexes[h, 0]), int(before.hexes[h, 4])}
    _edit(obj)
    import bmesh

    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    for v in bm.verts:
        v.select = v.index in doomed
    bm.select_flush(True)
    bmesh.update_edit_mesh(obj.data)
    bpy.ops.mesh.delete(type="VERT")
    assert bpy.ops.heart.update_hexes() == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    after = _control(obj)
    gone = np.any(np.isin(before.hexes, list(doomed)), axis=1).sum()
    assert after.hexes.shape[0] == before.hexes.shape[0] - gone > 0
    _, report = derive(after)
    assert report.ok


def test_duplicate_translate_and_merge_by_distance_joins_two_beams(addon):
    obj = _template("beam")
    before = _control(obj)
    _edit(obj)
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.mesh.duplicate_move(TRANSFORM_OT_translate={"value": (10.0, 0.0, 0.0)})
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.mesh.remove_doubles(threshold=1e-4)
    assert bpy.ops.heart.update_hexes() == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    after = _control(obj)
    assert after.hexes.shape[0] == 2 * before.hexes.shape[0]
    assert after.nodes[:, 0].max() == pytest.approx(20.0)
    _, report = derive(after)
    assert report.ok and float(np.min(report.min_scaled_jacobian)) > 0.5


def test_faces_that_close_no_hexahedron_are_reported_and_selected(addon):
    obj = _template("beam")
    _edit(obj)
    import bmesh

    bm = bmesh.from_edit_mesh(obj.data)
    a = bm.verts.new((30.0, 0.0, 0.0))
    b = bm.verts.new((31.0, 0.0, 0.0))
    c = bm.verts.new((31.0, 1.0, 0.0))
    d = bm.verts.new((30.0, 1.0, 0.0))
    bm.faces.new((a, b, c, d))
    bmesh.update_edit_mesh(obj.data)
    with pytest.raises(RuntimeError, match="faces that close no hexahedron"):
        bpy.ops.heart.update_hexes()
    bpy.ops.object.mode_set(mode="OBJECT")
    sel = np.zeros(len(obj.data.polygons), dtype=bool)
    obj.data.polygons.foreach_get("select", sel)
    assert sel.sum() == 1  # the lonely quad, and nothing else, is selected


def test_quad_sphere_extruded_into_two_layers_derives_with_min_jacobian_half(addon):
    bpy.ops.mesh.primitive_cube_add(size=20.0)
    cube = bpy.context.active_object
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.mesh.subdivide(number_cuts=1)
    bpy.ops.transform.tosphere(value=1.0)
    bpy.ops.object.mode_set(mode="OBJECT")
    assert bpy.ops.heart.extrude_wall(thickness=2.0, layers=2) == {"FINISHED"}
    wall = bpy.context.active_object
    assert wall.name == f"{cube.name}.wall"
    control = _control(wall)
    assert control.hexes.shape[0] == 2 * len(cube.data.polygons)
    _, report = derive(control)
    assert report.ok and float(np.min(report.min_scaled_jacobian)) >= 0.5


def test_fit_to_a_target_object_moves_the_hermite_surface_onto_it(addon):
    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    # target: a UV sphere scaled into an ellipsoid r_s 8, r_l 18 (Blender's own primitive)
    bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, radius=1.0)
    target = bpy.context.active_object
    target.scale = (8.0, 8.0, 18.0)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.heart.fit_surface(target=target.name, face_set="endocardium", iterations=3) == {"FINISHED"}
    from hermite_heart.shared.modelling.surface_fit import surface_samples

    mesh, _ = derive(_control(obj))
    p = surface_samples(mesh, "endocardium", 4)
    r = np.hypot(p[:, 0], p[:, 1])
    # on the ellipsoid (r/8)^2 + (z/18)^2 = 1 up to the UV sphere's chordal error (~0.1 mm here)
    level = np.sqrt((r / 8.0) ** 2 + (p[:, 2] / 18.0) ** 2)
    assert np.abs(level - 1).max() < 0.02


def test_fit_two_target_objects_at_once_each_surface_meets_its_own(addon):
    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    targets = {}
    for name, (rs, rl) in (("endo", (8.0, 18.0)), ("epi", (11.0, 21.0))):
        bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, radius=1.0)
        targets[name] = bpy.context.active_object
        targets[name].scale = (rs, rs, rl)
    bpy.context.view_layer.objects.active = obj
    ok = bpy.ops.heart.fit_surface(
        target=targets["endo"].name,
        face_set="endocardium",
        target_2=targets["epi"].name,
        face_set_2="epicardium",
        iterations=3,
    )
    assert ok == {"FINISHED"}
    from hermite_heart.shared.modelling.surface_fit import surface_samples

    mesh, _ = derive(_control(obj))
    for face_set, (rs, rl) in (("endocardium", (8.0, 18.0)), ("epicardium", (11.0, 21.0))):
        p = surface_samples(mesh, face_set, 4)
        level = np.sqrt((np.hypot(p[:, 0], p[:, 1]) / rs) ** 2 + (p[:, 2] / rl) ** 2)
        assert np.abs(level - 1).max() < 0.02, face_set  # the UV spheres' chordal error, as above
    with pytest.raises(RuntimeError, match="second target 'nope'"):
        bpy.ops.heart.fit_surface(target=targets["endo"].name, target_2="nope")


def test_grow_layer_on_the_epicardium(addon):
    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    n0 = _control(obj).hexes.shape[0]
    # a layer as thick as the 3 mm wall under it (much thinner ones fold in the transmural
    # four-point rule: the operator warns then, see shared/modelling tests)
    assert bpy.ops.heart.grow_layer(face_set="epicardium", thickness=3.0, layers=1) == {"FINISHED"}
    c = _control(obj)
    assert c.hexes.shape[0] == n0 + c.face_sets["epicardium"].shape[0]
    _, report = derive(c)
    assert report.ok


def test_regularise_and_quality_overlay(addon):
    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    rng = np.random.default_rng(0)
    for v in obj.data.vertices:
        v.co += __import__("mathutils").Vector(rng.normal(scale=0.2, size=3))
    assert bpy.ops.heart.quality_overlay(worst=3) == {"FINISHED"}
    assert obj.data.color_attributes.get("hermite_quality_colour") is not None
    q0 = np.array([a.value for a in obj.data.attributes["hermite_quality"].data])
    sel = np.zeros(len(obj.data.polygons), dtype=bool)
    obj.data.polygons.foreach_get("select", sel)
    el = np.array([a.value for a in obj.data.attributes["hermite_element"].data])
    assert np.unique(el[sel]).size == 3  # the three worst hexes' faces are selected
    assert bpy.ops.heart.regularise(sweeps=10) == {"FINISHED"}
    # node sets (vertex groups) survive the rebuild of the object's mesh
    assert sorted(_control(obj).node_sets) == [
        "apex",
        "apex_endo",
        "apex_epi",
        "base",
        "endocardium",
        "epicardium",
    ]
    assert bpy.ops.heart.quality_overlay(worst=0) == {"FINISHED"}
    q1 = np.array([a.value for a in obj.data.attributes["hermite_quality"].data])
    assert q1.mean() > q0.mean()
    assert bpy.ops.heart.surface_regularise(sweeps=5) == {"FINISHED"}


def _view3d_override():
    """A window, VIEW_3D area and its WINDOW region: ``mesh.loopcut`` reads the region's view
    (without one it crashes the wheel) even when the edge is given by index."""
    win = bpy.context.window_manager.windows[0]
    area = next((a for a in win.screen.areas if a.type == "VIEW_3D"), None)
    if area is None:
        area = win.screen.areas[0]
        area.type = "VIEW_3D"
    region = next(r for r in area.regions if r.type == "WINDOW")
    return bpy.context.temp_override(window=win, area=area, region=region)


def _edge_index(obj, a, b):
    import bmesh

    bm = bmesh.from_edit_mesh(obj.data)
    bm.edges.ensure_lookup_table()
    node = bm.verts.layers.int.get("hermite_node")
    return next(e.index for e in bm.edges if {v[node] for v in e.verts} == {a, b})


def _mid_epicardial_edge(control, axis):
    """Node ids of an epicardial edge of a mid-height cell along local ``axis`` (0 around, 1 up)."""
    centre_z = control.nodes[control.hexes].mean(axis=1)[:, 2]
    epi = control.face_sets["epicardium"][:, 0]
    e = epi[np.argmin(np.abs(centre_z[epi] - np.median(centre_z[epi])))]
    return int(e), int(control.hexes[e, 4]), int(control.hexes[e, 4 + (1 << axis)])


def _loop_cut(obj, a, b, slide=0.0, cuts=1):
    with _view3d_override():
        return bpy.ops.mesh.loopcut_slide(
            MESH_OT_loopcut={"number_cuts": cuts, "edge_index": _edge_index(obj, a, b), "object_index": 0},
            TRANSFORM_OT_edge_slide={"value": slide},
        )


def test_blenders_loop_cut_on_the_epicardium_is_propagated_through_the_wall(addon):
    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    before = _control(obj)
    _, a, b = _mid_epicardial_edge(before, axis=1)  # an apex-base edge: the ring runs around
    _edit(obj)
    assert _loop_cut(obj, a, b, slide=0.3) == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    n_ring = len(obj.data.vertices) - before.n_nodes
    assert n_ring == 8  # Blender cut the 8 epicardial edges of the ring, nothing else
    bpy.ops.object.mode_set(mode="EDIT")
    assert bpy.ops.heart.update_hexes() == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    after = _control(obj)
    assert after.hexes.shape[0] == before.hexes.shape[0] + 8  # the ring's cells, each split in two
    assert after.n_nodes == before.n_nodes + 8 + 8  # Blender's 8 and the 8 endocardial ones
    assert "loop cut propagated through 8 cells, 8 vertices added" in after.metadata["hexes_recovered"]
    for name in ("epicardium", "endocardium"):
        assert after.face_sets[name].shape[0] == before.face_sets[name].shape[0] + 8
    assert after.element_sets["LV"].size == after.hexes.shape[0]
    # Blender's ring vertices join the epicardium vertex group (Loop Cut interpolates weights),
    # the propagated ones the endocardium node set (both ends of their edge are members)
    for name in ("epicardium", "endocardium"):
        assert after.node_sets[name].size == before.node_sets[name].size + 8
    _, report = derive(after)
    assert report.ok and float(np.min(report.min_scaled_jacobian)) > 0.0


@pytest.mark.parametrize(
    ("axis", "cuts", "blender", "added", "base"),
    [
        # around the LV with 2 cuts: 2 x 8 epicardial vertices by Blender, 2 x 8 endocardial added
        (1, 2, 16, 16, 0),
        # apex to base: Blender's ring runs over the base faces into the endocardium and back,
        # so every vertex is Blender's (9 + 9 edges) and the base gains the 2 split faces
        (0, 1, 18, 0, 2),
    ],
)
def test_blenders_loop_cut_variants(addon, axis, cuts, blender, added, base):
    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    before = _control(obj)
    _, a, b = _mid_epicardial_edge(before, axis=axis)
    _edit(obj)
    assert _loop_cut(obj, a, b, cuts=cuts) == {"FINISHED"}
    assert bpy.ops.heart.update_hexes() == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    after = _control(obj)
    assert after.hexes.shape[0] == before.hexes.shape[0] + 8 * cuts
    assert after.n_nodes == before.n_nodes + blender + added
    assert f"8 cells, {added} vertices added" in after.metadata["hexes_recovered"]
    assert after.face_sets["base"].shape[0] == before.face_sets["base"].shape[0] + base
    _, report = derive(after)
    assert report.ok and float(np.min(report.min_scaled_jacobian)) > 0.0


def test_loop_cuts_on_both_surfaces_are_joined_through_the_wall(addon):
    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    before = _control(obj)
    e, a, b = _mid_epicardial_edge(before, axis=1)
    _edit(obj)
    assert _loop_cut(obj, a, b) == {"FINISHED"}
    assert _loop_cut(obj, int(before.hexes[e, 0]), int(before.hexes[e, 2])) == {"FINISHED"}  # endo
    assert bpy.ops.heart.update_hexes() == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    after = _control(obj)
    assert after.hexes.shape[0] == before.hexes.shape[0] + 8
    assert after.n_nodes == before.n_nodes + 16  # Blender's vertices only: none invented
    assert "8 cells, 0 vertices added" in after.metadata["hexes_recovered"]
    _, report = derive(after)
    assert report.ok and float(np.min(report.min_scaled_jacobian)) > 0.0


def test_symmetrize_mirrors_half_the_lv_into_valid_hexes(addon):
    import math

    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    before = _control(obj)
    _edit(obj)
    bpy.ops.mesh.select_all(action="SELECT")
    # The apex cap's mirror planes are at 45 degrees to x (the cap quads' diagonals lie on
    # x = 0, which Symmetrize would bisect into triangles): turn the cage, mirror, turn back.
    bpy.ops.transform.rotate(value=math.pi / 4, orient_axis="Z")
    assert bpy.ops.mesh.symmetrize(direction="POSITIVE_X", threshold=1e-4) == {"FINISHED"}
    bpy.ops.transform.rotate(value=-math.pi / 4, orient_axis="Z")
    assert bpy.ops.heart.update_hexes() == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    after = _control(obj)
    assert after.hexes.shape[0] == before.hexes.shape[0]
    assert after.n_nodes == before.n_nodes
    # the mirrored half is the mirror image of the kept half
    u = after.nodes[:, 0] + after.nodes[:, 1]  # across the mirror plane x + y = 0 ... as many on each side
    assert np.allclose(np.sort(u), np.sort(-u), atol=1e-4)
    for name in ("epicardium", "endocardium", "base"):
        assert after.face_sets[name].shape[0] == before.face_sets[name].shape[0]
    assert after.element_sets["LV"].size == after.hexes.shape[0]  # mirrored cells join their source's set
    _, report = derive(after)
    assert report.ok and float(np.min(report.min_scaled_jacobian)) > 0.2


def test_element_label_positions_are_hex_centroids_in_world_space(addon):
    from hermite_heart.index_overlay import element_label_positions
    from mathutils import Matrix, Vector

    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    obj.matrix_world = Matrix.Translation((1.0, -2.0, 3.0)) @ Matrix.Rotation(0.7, 4, "X")
    c = _control(obj)
    pos = element_label_positions(c.nodes, c.hexes, obj.matrix_world)
    for e in (0, 7, c.hexes.shape[0] - 1):
        centre = sum((Vector(c.nodes[v]) for v in c.hexes[e]), Vector()) / 8.0
        assert np.allclose(pos[e], obj.matrix_world @ centre, atol=1e-9)
    # a unit cube cell: the label sits at its centre
    cube = np.array([[i & 1, i >> 1 & 1, i >> 2] for i in range(8)], dtype=float)
    assert np.allclose(element_label_positions(cube, np.arange(8)[None]), [[0.5, 0.5, 0.5]])


def test_labels_project_as_blenders_view3d_utils_and_the_overlay_toggles(addon):
    from bpy_extras.view3d_utils import location_3d_to_region_2d
    from hermite_heart import index_overlay

    obj = _template("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=1)
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    rv3d = area.spaces.active.region_3d  # the start-up view (RegionView3D.update() crashes headless)
    labels = {int(t): (x, y) for t, x, y in index_overlay.region_labels(obj, region, rv3d)}
    c = _control(obj)
    centres = index_overlay.element_label_positions(c.nodes, c.hexes, obj.matrix_world)
    seen = {}
    for e, p in enumerate(centres):
        ref = location_3d_to_region_2d(region, rv3d, p)
        if ref is not None and 0 <= ref.x <= region.width and 0 <= ref.y <= region.height:
            seen[e] = (ref.x, ref.y)
    assert seen  # the start-up view shows (part of) the LV
    assert labels.keys() == seen.keys()
    assert np.allclose([labels[e] for e in seen], [seen[e] for e in seen], atol=1e-3)

    # identity projection: clip x, y in [-1, 1] map onto the region; w <= 0 is behind the viewer
    pts = np.array([[0.0, 0.0, 0.0], [0.5, -1.0, 0.0], [2.0, 0.0, 0.0]])
    xy, ok = index_overlay.project_to_region(pts, np.eye(4), 200, 100)
    assert np.allclose(xy, [[100, 50], [150, 0], [300, 50]]) and ok.tolist() == [True, True, False]
    behind = np.diag([1.0, 1.0, 1.0, -1.0])
    assert not index_overlay.project_to_region(pts[:1], behind, 200, 100)[1].any()

    developer = bpy.context.preferences.view.show_developer_ui
    try:
        assert bpy.ops.heart.index_overlay() == {"FINISHED"}
        assert index_overlay.enabled()
        assert bpy.context.preferences.view.show_developer_ui
        assert area.spaces.active.overlay.show_extra_indices
        assert bpy.ops.heart.index_overlay() == {"FINISHED"}
        assert not index_overlay.enabled() and not area.spaces.active.overlay.show_extra_indices
        index_overlay.remove()  # removing twice (as unregister may) is harmless
    finally:
        index_overlay.remove()
        bpy.context.preferences.view.show_developer_ui = developer
