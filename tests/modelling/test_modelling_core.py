"""Control-mesh modelling on the numpy core (issue 15): hex recovery, walls, projection, fitting.

These run without bpy; tests/blender_addon/test_modelling_operators.py drives the same functions
through Blender's own edit operators.
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.modelling.extrusion import extrude_surface, vertex_normals, wall_between
from shared.modelling.hex_recovery import carry_sets, edges_of_polygons, extrusion_edges, recover_hexes
from shared.modelling.surface_fit import fit_to_surface, fit_to_surfaces, surface_samples
from shared.modelling.surface_projection import closest_on_triangles, project_to_mesh
from shared.numerics.topology import FACE_LOCAL_NODES, exterior_faces
from shared.subdivision.classify import element_lines
from shared.subdivision.derive import derive
from shared.subdivision.orient import hex_centre_det
from shared.templates import control_meshes as cm
from shared.templates import template_control_mesh

CYCLE = [0, 1, 3, 2]  # tensor (c00, c10, c01, c11) -> vertex cycle


def _cells(h):
    return {tuple(sorted(r)) for r in np.asarray(h).tolist()}


# ------------------------------------------------------------------ hex recovery
@pytest.mark.parametrize("name", ["lv-ellipsoid", "sphere-shell", "beam"])
def test_recovery_from_edges_alone_finds_exactly_the_template_cells(name):
    c = template_control_mesh(name)
    edges = element_lines(c.hexes, c.n_nodes).edges  # interior edges included, no faces at all
    r = recover_hexes(c.nodes, edges)
    assert _cells(r.hexes) == _cells(c.hexes)
    assert r.complete, r.summary()
    assert np.all(hex_centre_det(c.nodes, r.hexes) > 0)  # right-handed after recovery


def test_recovery_with_only_exterior_faces_drawn_finds_the_interior_cells_of_a_ball():
    # A 3 x 3 x 3 block of hexes: the centre cell has no drawn face at all, only edges.
    g = np.stack(np.meshgrid(*[np.arange(4.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    idx = np.arange(64).reshape(4, 4, 4)
    hexes = np.array(
        [
            [idx[i + a, j + b, k + c] for c in (0, 1) for b in (0, 1) for a in (0, 1)]
            for i in range(3)
            for j in range(3)
            for k in range(3)
        ]
    )
    ext = exterior_faces(hexes)
    polys = [hexes[e][FACE_LOCAL_NODES[f]][CYCLE].tolist() for e, f in ext.tolist()]
    edges = element_lines(hexes, 64).edges
    r = recover_hexes(g, edges, polys)
    assert _cells(r.hexes) == _cells(hexes) and r.complete


def test_stray_faces_and_vertices_are_reported_not_guessed():
    c = template_control_mesh("beam")
    edges = element_lines(c.hexes, c.n_nodes).edges
    n = c.n_nodes
    nodes = np.vstack([c.nodes, [[50.0, 0, 0], [51, 0, 0], [51, 1, 0], [50, 1, 0]]])
    lonely_quad = [n, n + 1, n + 2, n + 3]  # a face that closes no cell
    dangling = np.array([[0, n]])  # an edge from the mesh to the lonely quad
    r = recover_hexes(nodes, np.vstack([edges, dangling]), [lonely_quad])
    assert _cells(r.hexes) == _cells(c.hexes)
    assert r.stray_polygons.tolist() == [0]
    assert sorted(r.stray_vertices.tolist()) == [n, n + 1, n + 2, n + 3]
    assert [0, n] in r.stray_edges.tolist()
    assert "1 faces that close no hexahedron" in r.summary() and not r.complete


def test_left_handed_cells_are_reflected():
    c = template_control_mesh("beam")
    mirrored = c.nodes * np.array([-1.0, 1.0, 1.0])
    r = recover_hexes(mirrored, element_lines(c.hexes, c.n_nodes).edges)
    assert np.all(hex_centre_det(mirrored, r.hexes) > 0)


def test_extruding_a_face_loop_adds_a_ring_of_hexes_and_sets_are_carried():
    c = template_control_mesh("lv-ellipsoid")
    # "Extrude" the base ring upwards by 3 mm: new vertices above every base node.
    base = c.face_sets["base"]
    quads = np.array([c.hexes[e][FACE_LOCAL_NODES[f]] for e, f in base.tolist()])  # grid order
    ring = np.unique(quads)
    new_id = {v: c.n_nodes + i for i, v in enumerate(ring.tolist())}
    nodes = np.vstack([c.nodes, c.nodes[ring] + [0.0, 0.0, 3.0]])
    edges = element_lines(c.hexes, c.n_nodes).edges.tolist()
    edges += [[v, new_id[v]] for v in ring.tolist()]
    for q in quads.tolist():
        cyc = [q[k] for k in CYCLE]
        edges += [[new_id[cyc[k]], new_id[cyc[(k + 1) % 4]]] for k in range(4)]
    r = recover_hexes(nodes, np.array(edges))
    assert r.hexes.shape[0] == c.hexes.shape[0] + base.shape[0] and r.complete
    faces, els, notes = carry_sets(c.hexes, r.hexes, c.face_sets, {"LV": np.arange(c.hexes.shape[0])})
    assert faces["endocardium"].shape == c.face_sets["endocardium"].shape
    assert els["LV"].size == c.hexes.shape[0] and not notes
    # the old base faces are now interior: still carried (they exist), and the new cells derive
    from dataclasses import replace

    new = replace(c, nodes=nodes, hexes=r.hexes, face_sets=faces, element_sets=els).validated()
    _, q = derive(new)
    assert q.ok and float(np.min(q.min_scaled_jacobian)) > 0.2


def test_a_region_extruded_twice_hangs_free_until_joined_to_its_sources():
    # Blender's Extrude of a face region twice (no Update Hexes between): two new layers whose
    # vertices carry their original's node id and are joined to nothing inside the region.
    c = template_control_mesh("lv-ellipsoid")
    epi = c.face_sets["epicardium"]
    quads = np.array([c.hexes[e][FACE_LOCAL_NODES[f]] for e, f in epi.tolist()])
    ring = np.unique(quads)
    normal = vertex_normals(c.nodes, quads[:, CYCLE])[ring]
    nodes, source = c.nodes.copy(), np.arange(c.n_nodes)
    edges = element_lines(c.hexes, c.n_nodes).edges.tolist()
    for layer in (1, 2):
        first = nodes.shape[0]
        ids = {v: first + i for i, v in enumerate(ring.tolist())}
        nodes = np.vstack([nodes, c.nodes[ring] + 1.5 * layer * normal])
        source = np.concatenate([source, ring])
        for q in quads.tolist():
            cyc = [ids[q[k]] for k in CYCLE]
            edges += [[cyc[k], cyc[(k + 1) % 4]] for k in range(4)]
    r = recover_hexes(nodes, np.array(edges))
    assert r.hexes.shape[0] == c.hexes.shape[0] and r.stray_vertices.size == 2 * ring.size
    home = np.arange(c.n_nodes)
    joined = extrusion_edges(nodes, source, r.stray_vertices, home)
    # each chain original -> first copy -> second copy, in order of distance
    assert joined.shape == (2 * ring.size, 2)
    pairs = {tuple(e) for e in joined.tolist()}
    for i, v in enumerate(ring.tolist()):
        assert (v, c.n_nodes + i) in pairs and (c.n_nodes + i, c.n_nodes + ring.size + i) in pairs
    r2 = recover_hexes(nodes, np.vstack([np.array(edges), joined]))
    assert r2.complete and r2.hexes.shape[0] == c.hexes.shape[0] + 2 * epi.shape[0]
    # a copy that already closes into cells (Duplicate) is never joined: only strays are
    assert extrusion_edges(nodes, source, np.zeros(0, dtype=np.int64), home).shape == (0, 2)
    # a stray whose original is gone (home -1) or itself stray is left alone, not guessed
    gone = home.copy()
    gone[ring] = -1
    assert extrusion_edges(nodes, source, r.stray_vertices, gone).shape == (0, 2)


def test_deleting_a_column_drops_its_members_and_reports_it():
    c = template_control_mesh("beam")
    keep = np.ones(c.hexes.shape[0], dtype=bool)
    keep[0] = False
    hexes = c.hexes[keep]
    used = np.unique(hexes)
    node_map = -np.ones(c.n_nodes, dtype=np.int64)
    node_map[used] = np.arange(used.size)
    new_nodes = c.nodes[used]
    r = recover_hexes(new_nodes, element_lines(node_map[hexes], used.size).edges)
    assert r.hexes.shape[0] == hexes.shape[0]
    _, els, notes = carry_sets(
        c.hexes, r.hexes, c.face_sets, {"all": np.arange(c.hexes.shape[0])}, node_map=node_map
    )
    assert els["all"].size == hexes.shape[0]
    assert any("element set 'all': 1 of" in n for n in notes)


# ------------------------------------------------------------------ walls
def test_quad_sphere_extruded_into_two_layers_derives_with_good_jacobians():
    s = cm.cube_sphere(2, radius=10.0)
    wall = extrude_surface(s.nodes, s.quads[:, CYCLE], 2.0, layers=2)
    assert wall.hexes.shape[0] == 2 * s.quads.shape[0]
    assert set(wall.face_sets) == {"inner", "outer"}  # closed surface: no rim
    mesh, q = derive(wall)
    assert q.ok and float(np.min(q.min_scaled_jacobian)) >= 0.5
    # the wall volume is the shell between r = 10 and r = 12, up to the surface scheme's error
    from shared.numerics.geometry import element_volumes

    vol = element_volumes(mesh.element_values()).sum()
    exact = 4 / 3 * np.pi * (12.0**3 - 10.0**3)
    assert abs(vol / exact - 1) < 0.03  # N = 2 cube-sphere: radial error ~3e-3 per surface (T12)


def test_extrusion_follows_the_winding_and_per_vertex_thickness():
    s = cm.hemisphere(4)
    cyc = s.quads[:, CYCLE]
    n = vertex_normals(s.nodes, cyc)
    t = 1.0 + 0.5 * s.nodes[:, 2]  # thickness varies with height
    wall = extrude_surface(s.nodes, cyc, t, layers=3)
    used = np.unique(cyc)
    outer = wall.nodes[wall.node_sets["outer"]]
    expected = s.nodes[used] + (t[used, None] * n[used])
    np.testing.assert_allclose(outer, expected, atol=1e-12)
    assert "rim" in wall.face_sets and wall.face_sets["rim"].shape[0] == 3 * 4 * 4  # 16 rim edges x 3 layers
    _, q = derive(wall)
    assert q.ok


def test_wall_between_two_surfaces_and_errors_name_the_field():
    s = cm.cube_sphere(2, radius=10.0)
    cyc = s.quads[:, CYCLE]
    w = wall_between(s.nodes, s.nodes * 1.3, cyc, layers=2)
    np.testing.assert_allclose(w.nodes[w.node_sets["outer"]], s.nodes[np.unique(cyc)] * 1.3)
    with pytest.raises(DocumentError) as e:
        wall_between(s.nodes, s.nodes[:-1], cyc)
    assert e.value.path == "outer"
    with pytest.raises(DocumentError) as e:
        extrude_surface(s.nodes, cyc, 0.0)
    assert e.value.path.startswith("thickness[")
    with pytest.raises(DocumentError) as e:
        # half of the sphere grows inwards through its centre, the other half outwards
        extrude_surface(s.nodes, cyc, np.where(s.nodes[:, 2] > 0, -30.0, 1.0))
    assert "folds" in str(e.value) and e.value.path.startswith("quads[")


# ------------------------------------------------------------------ projection
def test_closest_point_on_triangle_matches_dense_sampling():
    rng = np.random.default_rng(1)
    a, b, c = rng.normal(size=(3, 3))
    u, v = np.meshgrid(np.linspace(0, 1, 401), np.linspace(0, 1, 401))
    keep = u + v <= 1
    dense = a + u[keep, None] * (b - a) + v[keep, None] * (c - a)
    for p in rng.normal(scale=2.0, size=(50, 3)):
        q = closest_on_triangles(p, a, b, c)
        best = np.linalg.norm(dense - p, axis=1).min()
        # the dense grid's spacing (1/400 of an edge) bounds how much closer it can be
        assert np.linalg.norm(q - p) <= best + 1e-12
        assert np.linalg.norm(q - p) >= best - 0.01


def _ellipsoid_mesh(rs, rl, nu=48, nv=96, noise=0.0, seed=0):
    u = np.linspace(0, np.pi, nu + 1)[1:-1]
    v = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    U, W = np.meshgrid(u, v, indexing="ij")
    pts = np.stack([rs * np.sin(U) * np.cos(W), rs * np.sin(U) * np.sin(W), rl * np.cos(U)], -1)
    pts = np.vstack([pts.reshape(-1, 3), [[0, 0, rl], [0, 0, -rl]]])
    n = nu - 1
    i, j = np.meshgrid(np.arange(n - 1), np.arange(nv), indexing="ij")
    a, b = i * nv + j, i * nv + (j + 1) % nv
    c, d = a + nv, b + nv
    tris = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    top, bot = n * nv, n * nv + 1
    jj = np.arange(nv)
    caps = np.concatenate(
        [
            np.stack([np.full(nv, top), jj, (jj + 1) % nv], 1),
            np.stack([np.full(nv, bot), (n - 1) * nv + (jj + 1) % nv, (n - 1) * nv + jj], 1),
        ]
    )
    pts = pts + noise * np.random.default_rng(seed).standard_normal(pts.shape)
    return pts, np.concatenate([tris, caps])


def _ellipsoid_distance(p, rs, rl):
    r, z = np.hypot(p[:, 0], p[:, 1]), p[:, 2]
    t = np.arctan2(z / rl, r / rs)
    for _ in range(30):  # Newton on the parameter of the closest point of the meridian ellipse
        c, s = np.cos(t), np.sin(t)
        f = (rs * c - r) * (-rs * s) + (rl * s - z) * (rl * c)
        df = (rs * s) ** 2 + (rl * c) ** 2 + (rs * c - r) * (-rs * c) + (rl * s - z) * (-rl * s)
        t -= f / df
    return np.hypot(rs * np.cos(t) - r, rl * np.sin(t) - z)


def test_projection_onto_a_fine_ellipsoid_is_within_the_chordal_error():
    V, T = _ellipsoid_mesh(8.0, 18.0)
    rng = np.random.default_rng(2)
    p = rng.normal(scale=10.0, size=(200, 3))
    q, d = project_to_mesh(p, V, T)
    # the closest point lies on the tessellation, which is within its chordal error (~0.03 mm
    # for these 48 x 96 facets) of the exact surface; and no mesh vertex is closer than it
    assert _ellipsoid_distance(q, 8.0, 18.0).max() < 0.05
    vd = np.linalg.norm(p[:, None] - V[None], axis=2).min(axis=1)
    assert np.all(d <= vd + 1e-12)


# ------------------------------------------------------------------ fitting
def test_lv_control_mesh_fitted_to_a_noisy_ellipsoid_reaches_the_exact_surface():
    """Issue 15 done-when: within 0.2 mm RMS and 0.5 mm max of the exact ellipsoid."""
    c = template_control_mesh("lv-ellipsoid")  # endocardium r_s 7, r_l 17 (Land)
    rs, rl = 8.5, 19.0  # the "patient": different radii
    V, T = _ellipsoid_mesh(rs, rl, noise=0.1)
    r = fit_to_surface(c, "endocardium", V, T, iterations=4)
    d = _ellipsoid_distance(surface_samples(r.mesh, "endocardium", 8), rs, rl)
    rms, mx = float(np.sqrt(np.mean(d**2))), float(d.max())
    assert rms < 0.2 and mx < 0.5, (rms, mx, r.summary())
    assert r.rms[-1] < 0.2 * r.rms[0]  # the fit did the work (it starts ~1.5 mm away)
    assert r.quality.ok and float(np.min(r.quality.min_scaled_jacobian)) > 0.5
    # the epicardium followed (the wall stays whole): its nodes moved outwards too
    epi = c.node_sets["epicardium"]
    grown = np.linalg.norm(r.control.nodes[epi, :2], axis=1) - np.linalg.norm(c.nodes[epi, :2], axis=1)
    assert np.all(grown >= -1e-9)


def test_fit_refuses_unknown_face_sets_and_keeps_fixed_nodes():
    c = template_control_mesh("lv-ellipsoid")
    V, T = _ellipsoid_mesh(8.0, 18.0, nu=24, nv=48)
    with pytest.raises(DocumentError) as e:
        fit_to_surface(c, "nope", V, T)
    assert e.value.path == "face_set"
    base = c.node_sets["base"]
    r = fit_to_surface(c, "endocardium", V, T, iterations=1, fixed_nodes=base)
    np.testing.assert_array_equal(r.control.nodes[base], c.nodes[base])


@pytest.mark.slow
def test_endo_and_epicardium_fitted_together_each_reach_their_own_surface():
    """A segmentation gives both wall surfaces. Fitted one after the other, the second fit drags the
    first surface off its target (the update's Laplacian penalty carries motion across the wall);
    fitted together, each surface ends within the issue's 0.2 mm RMS / 0.5 mm max of its exact
    ellipsoid (the noise, 0.1 mm, is averaged out by the fit)."""
    c = template_control_mesh("lv-ellipsoid")  # Land LV: endo 7/17, epi 10/20 mm
    endo, epi = (8.0, 18.5), (10.8, 21.5)  # the "patient"
    Ve, Te = _ellipsoid_mesh(*endo, noise=0.1, seed=1)
    Vp, Tp = _ellipsoid_mesh(*epi, noise=0.1, seed=2)
    r = fit_to_surfaces(c, [("endocardium", Ve, Te), ("epicardium", Vp, Tp)], iterations=5)

    def err(mesh, face_set, radii):
        d = _ellipsoid_distance(surface_samples(mesh, face_set, 8), *radii)
        return float(np.sqrt(np.mean(d**2))), float(d.max())

    for face_set, radii in (("endocardium", endo), ("epicardium", epi)):
        rms, mx = err(r.mesh, face_set, radii)
        assert rms < 0.2 and mx < 0.5, (face_set, rms, mx, r.summary())
        assert len(r.per_target[face_set]) == len(r.rms)
    assert r.quality.ok and float(np.min(r.quality.min_scaled_jacobian)) > 0.5
    # the sequential fit, for contrast: the endocardium is pulled away by the epicardium's fit
    first = fit_to_surface(c, "endocardium", Ve, Te, iterations=5)
    second = fit_to_surface(first.control, "epicardium", Vp, Tp, iterations=5)
    assert err(second.mesh, "endocardium", endo)[0] > 2 * err(r.mesh, "endocardium", endo)[0]
    with pytest.raises(DocumentError) as e:
        fit_to_surfaces(c, [("endocardium", Ve, Te), ("endocardium", Vp, Tp)])
    assert e.value.path == "targets"
    with pytest.raises(DocumentError) as e:
        fit_to_surfaces(c, [("endocardium", Ve, Te), ("nope", Vp, Tp)])
    assert e.value.path == "targets[1].face_set"


def test_edges_of_polygons_dedups():
    assert edges_of_polygons([[0, 1, 2, 3], [1, 4, 5, 2]]).tolist() == [
        [0, 1],
        [0, 3],
        [1, 2],
        [1, 4],
        [2, 3],
        [2, 5],
        [4, 5],
    ]


# ------------------------------------------------------------------ merged layers, regularisation
def test_a_layer_grown_on_the_epicardium_is_merged_and_the_set_moves_outwards():
    from shared.modelling.extrusion import extrude_face_set
    from shared.numerics.geometry import element_volumes

    c = template_control_mesh("lv-ellipsoid")
    e = extrude_face_set(c, "epicardium", 1.5, layers=2)
    k = c.face_sets["epicardium"].shape[0]
    assert e.hexes.shape[0] == c.hexes.shape[0] + 2 * k
    np.testing.assert_array_equal(e.nodes[: c.n_nodes], c.nodes)  # old nodes untouched
    assert e.face_sets["epicardium"][:, 0].min() >= c.hexes.shape[0]  # the set is on the new layer
    assert e.element_sets["extruded"].size == 2 * k
    m0, _ = derive(c)
    m1, q = derive(e)
    assert q.ok and float(np.min(q.min_scaled_jacobian)) > 0.4
    # A shell grown along the normals of a convex surface has a volume between (inner area) x t
    # and (outer area) x t (Steiner: V = ∫ t (1 + H t + K t²/3) dA with H, K > 0 here).
    from shared.numerics.cavity import face_points_and_normals

    def area(mesh):
        _, nda, w = face_points_and_normals(mesh.element_values(), mesh.face_sets["epicardium"])
        return float((np.linalg.norm(nda, axis=2) * w).sum())

    grown = element_volumes(m1.element_values()).sum() - element_volumes(m0.element_values()).sum()
    assert 1.5 * area(m0) < grown < 1.5 * area(m1)  # 1.5 mm in total, in two layers


def test_regularisation_improves_a_jittered_cage_and_keeps_ridges_and_evs():
    from dataclasses import replace

    from shared.modelling.regularise_control import regularise_control
    from shared.subdivision.classify import element_lines, exterior

    c = template_control_mesh("lv-ellipsoid")
    rng = np.random.default_rng(0)
    jitter = replace(c, nodes=c.nodes + 0.25 * rng.standard_normal(c.nodes.shape))
    r = regularise_control(jitter, sweeps=10)
    assert r.quality_after.mean() > r.quality_before.mean() + 0.1
    lines = element_lines(c.hexes, c.n_nodes)
    ext = exterior(c.hexes, lines)
    still = np.unique(np.concatenate([np.flatnonzero(~lines.ordinary), ext.ridges.reshape(-1)]))
    np.testing.assert_array_equal(r.control.nodes[still], jitter.nodes[still])
    # tangential only: exterior nodes did not move along their normals (to first order)
    from shared.subdivision.regularise import exterior_normals

    nrm = exterior_normals(jitter.nodes, ext.quads)
    on = np.unique(ext.quads)
    moved_normal = np.abs(np.einsum("ij,ij->i", r.control.nodes[on] - jitter.nodes[on], nrm[on]))
    assert (
        moved_normal.max() < 0.2 * np.linalg.norm(r.control.nodes[on] - jitter.nodes[on], axis=1).max() + 1e-9
    )
    with pytest.raises(DocumentError) as e:
        regularise_control(c, relax=2.0)
    assert e.value.path == "relax"


@pytest.mark.slow
def test_biventricular_control_mesh_fitted_to_another_noisy_biventricular_surface():
    """Issue 15 done-when, biventricular: the epicardium of a BiV of other proportions (its derived
    Hermite surface, finely tessellated) with 0.1 mm noise; 0.2 mm RMS and 0.5 mm max required."""
    from shared.numerics.geometry import at_points
    from shared.numerics.topology import face_xi
    from shared.templates.biventricular import LV_EPI, biventricular_control

    control = biventricular_control()
    target_mesh, _ = derive(biventricular_control(lv_epi=(LV_EPI[0] + 2.0, LV_EPI[1] + 3.0), rv_depth=14.0))
    n = 10
    g = np.linspace(0, 1, n + 1)
    st = np.stack([a.ravel() for a in np.meshgrid(g, g, indexing="ij")], 1)
    X = target_mesh.element_values()
    V, T = [], []
    for e, lf in target_mesh.face_sets["epicardium"].tolist():
        pts, _ = at_points(X, np.full(st.shape[0], e), face_xi(lf, st))
        idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1) + sum(len(v) for v in V)
        V.append(pts)
        a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[:-1, 1:], idx[1:, 1:]
        T += [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]
    V, T = np.vstack(V), np.vstack(T)
    noisy = V + 0.1 * np.random.default_rng(0).standard_normal(V.shape)
    r = fit_to_surface(control, "epicardium", noisy, T, iterations=8, samples=6)
    # distance of the fitted Hermite epicardium (8 x 8 per face, finer than the fit's samples) to
    # the noise-free target: its tessellation's chordal error is < 0.01 mm at 10 x 10 per face
    _, d = project_to_mesh(surface_samples(r.mesh, "epicardium", 8), V, T)
    rms, mx = float(np.sqrt(np.mean(d**2))), float(d.max())
    assert rms < 0.2 and mx < 0.5, (rms, mx, r.summary())
    assert r.rms[0] > 2.0 and r.quality.ok  # it started ~3 mm away; nothing inverted
