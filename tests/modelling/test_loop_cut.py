"""Loop Cut through a hex wall (issue 15): a cut of surface quads propagated through the cells.

A synthetic Blender loop cut (:func:`_surface_loop_cut`: walk an edge ring over the drawn quads,
put a vertex on each ring edge, replace the edge by two and each ring quad by two, join the new
vertices across each quad) is applied to the LV template's drawn surface; then
:func:`shared.modelling.loop_cut.propagate_loop_cut` and the hex recovery must give valid
cells that derive. numpy only; tests/blender_addon/test_modelling_operators.py runs Blender's own
``mesh.loopcut_slide``.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.modelling.hex_recovery import carry_sets, recover_hexes
from shared.modelling.loop_cut import propagate_loop_cut, split_edges
from shared.numerics.topology import FACE_LOCAL_NODES
from shared.subdivision.classify import element_lines
from shared.subdivision.derive import derive
from shared.subdivision.orient import hex_centre_det
from shared.templates import template_control_mesh

CYCLE = [0, 1, 3, 2]


def _lv(transmural=1):
    return template_control_mesh("lv-ellipsoid", circumferential=8, longitudinal=4, transmural=transmural)


def _quads(c, name):
    return [c.hexes[e][FACE_LOCAL_NODES[f]][CYCLE].tolist() for e, f in c.face_sets[name].tolist()]


def _surface_loop_cut(X, edges, quads, start, cuts=1, slide=0.0):
    """Blender's Loop Cut on the quad surface ``quads``, from edge ``start``: returns X, edges, quads.

    The ring is walked both ways from ``start`` until it closes or leaves the surface; each ring
    edge gets ``cuts`` vertices (at ``i / (cuts + 1)`` plus ``slide`` along the ring's direction).
    """
    X = [np.asarray(x, dtype=float) for x in X]
    E = {tuple(sorted(e)) for e in np.asarray(edges).tolist()}
    by_edge = {}
    for qi, q in enumerate(quads):
        for i in range(4):
            by_edge.setdefault(tuple(sorted((q[i], q[(i + 1) % 4]))), []).append(qi)

    def across(qi, a, b):  # the edge opposite (a, b) in quad qi, oriented a -> a', b -> b'
        q = quads[qi]
        i = q.index(a)
        return (q[(i - 1) % 4], q[(i + 2) % 4]) if q[(i + 1) % 4] == b else (q[(i + 1) % 4], q[(i + 2) % 4])

    def walk(a, b, q):  # quads and ring edges beyond (a, b) through quad q; closed?
        qs, es = [], []
        while q is not None:
            qs.append(q)
            a, b = across(q, a, b)
            if tuple(sorted((a, b))) == tuple(sorted(start)):
                return qs, es, True
            es.append((a, b))
            nxt = [k for k in by_edge[tuple(sorted((a, b)))] if k != q]
            q = nxt[0] if nxt else None
        return qs, es, False

    a, b = start
    sides = by_edge[tuple(sorted(start))]
    qs, es, closed = walk(a, b, sides[0])
    ring, ring_quads = [tuple(start), *es], qs
    if not closed and len(sides) > 1:
        qs, es, _ = walk(a, b, sides[1])
        ring, ring_quads = [*es[::-1], *ring], [*qs[::-1], *ring_quads]
    return _apply(X, E, quads, ring, ring_quads, cuts, slide)


def _apply(X, E, quads, ring, ring_quads, cuts, slide):
    new = {}
    for a, b in ring:
        ids = []
        for i in range(1, cuts + 1):
            t = i / (cuts + 1) + slide
            X.append((1 - t) * X[a] + t * X[b])
            ids.append(len(X) - 1)
        new[(a, b)], new[(b, a)] = ids, ids[::-1]
        E.discard(tuple(sorted((a, b))))
        chain = [a, *ids, b]
        E.update(tuple(sorted(p)) for p in itertools.pairwise(chain))
    out = [q for i, q in enumerate(quads) if i not in ring_quads]
    for qi in ring_quads:
        q = quads[qi]
        cut = [(q[i], q[(i + 1) % 4]) for i in range(4) if (q[i], q[(i + 1) % 4]) in new]
        (a, b), (c, d) = cut  # the two ring edges of the quad, along its cycle: a b ... c d
        p, r = new[(a, b)], new[(c, d)][::-1]  # r runs d -> c, parallel to a -> b
        rails = [[a, *p, b], [d, *r, c]]
        for i in range(cuts + 1):
            out.append([rails[0][i], rails[0][i + 1], rails[1][i + 1], rails[1][i]])
        for x, y in zip(p, r, strict=True):
            E.add(tuple(sorted((x, y))))
    return np.asarray(X), np.asarray(sorted(E)), out, ring_quads


def _drawn(c):
    return {name: _quads(c, name) for name in c.face_sets}


def _update_hexes(c, X, edges, drawn):
    """What the add-on's Update Hexes does with a loop-cut mesh, on arrays: cut, recover, carry."""
    cut = propagate_loop_cut(X, c.hexes, edges, c.face_sets, c.element_sets, c.node_sets, c.crease_edges)
    r = recover_hexes(
        cut.nodes, cut.graph_edges(edges), cut.polygons([p for qs in drawn.values() for p in qs])
    )
    assert r.complete, r.summary()
    faces, elements, _ = carry_sets(cut.hexes, r.hexes, cut.face_sets, cut.element_sets)
    control = replace(
        c,
        nodes=cut.nodes,
        hexes=r.hexes,
        face_sets=faces,
        element_sets=elements,
        node_sets=cut.node_sets,
        crease_edges=cut.crease_edges,
    ).validated()
    return cut, r, control


def _epi_start(c, axis):
    """An epicardial edge of a mid-height cell along local ``axis`` (0 around, 1 apex-base)."""
    centre_z = c.nodes[c.hexes].mean(axis=1)[:, 2]
    epi = c.face_sets["epicardium"][:, 0]
    e = epi[np.argmin(np.abs(centre_z[epi] - np.median(centre_z[epi])))]
    top = 4  # xi3 = 1 is the epicardium in the template
    return int(c.hexes[e, top]), int(c.hexes[e, top + (1 << axis)])


def _check_valid(control):
    assert np.all(hex_centre_det(control.nodes, control.hexes) > 0)
    _, report = derive(control)
    assert report.ok and float(np.min(report.min_scaled_jacobian)) > 0.0
    return report


@pytest.mark.parametrize("transmural", [1, 2])
def test_a_ring_cut_on_the_epicardium_closes_around_the_lv_through_the_wall(transmural):
    c = _lv(transmural)
    X, E, quads, ring = _surface_loop_cut(
        c.nodes, element_lines(c.hexes, c.n_nodes).edges, _quads(c, "epicardium"), _epi_start(c, 1)
    )
    assert len(ring) == 8  # a closed ring around the LV
    drawn = _drawn(c)
    drawn["epicardium"] = quads
    cut, _r, control = _update_hexes(c, X, E, drawn)
    assert cut.n_cut_cells == 8 * transmural
    assert control.hexes.shape[0] == c.hexes.shape[0] + 8 * transmural
    assert cut.n_added == 8 * transmural  # the endocardial (and mid-wall) vertices of the ring
    assert (
        cut.summary()
        == f"loop cut propagated through {8 * transmural} cells, {8 * transmural} vertices added"
    )
    # each split element and face keeps its set; both surfaces gain the ring's 8 faces
    assert control.element_sets["LV"].size == control.hexes.shape[0]
    for name in ("epicardium", "endocardium"):
        assert control.face_sets[name].shape[0] == c.face_sets[name].shape[0] + 8
    assert control.face_sets["base"].shape[0] == c.face_sets["base"].shape[0]
    # a new vertex on an edge between two members of a node set joins it (mid-wall ones do not)
    for name in ("epicardium", "endocardium"):
        assert control.node_sets[name].size == c.node_sets[name].size + 8
    assert control.node_sets["base"].size == c.node_sets["base"].size
    _check_valid(control)


def test_a_meridian_cut_ends_at_the_base_and_crosses_the_apex_cap():
    c = _lv(1)
    X, E, quads, ring = _surface_loop_cut(
        c.nodes, element_lines(c.hexes, c.n_nodes).edges, _quads(c, "epicardium"), _epi_start(c, 0)
    )
    # base to base over the apex: 3 bands on each side plus 2 cap cells, the ring is open
    assert len(ring) == 8
    drawn = _drawn(c)
    drawn["epicardium"] = quads
    cut, _r, control = _update_hexes(c, X, E, drawn)
    assert control.node_sets["base"].size == c.node_sets["base"].size + 4  # 2 ends x 2 surfaces
    assert cut.n_cut_cells == len(ring) and control.hexes.shape[0] == c.hexes.shape[0] + len(ring)
    assert cut.n_added == len(ring) + 1  # the endocardial edges: one more edge than quads
    assert control.face_sets["base"].shape[0] == c.face_sets["base"].shape[0] + 2  # cut at both ends
    _check_valid(control)


def test_cuts_on_both_surfaces_are_joined_not_duplicated_and_slide_is_kept():
    c = _lv(1)
    E0 = element_lines(c.hexes, c.n_nodes).edges
    start = _epi_start(c, 1)
    X, E, epi, _ = _surface_loop_cut(c.nodes, E0, _quads(c, "epicardium"), start, slide=0.2)
    # the endocardial edge under the epicardial one: the same cell's xi3 = 0 corners
    e = next(i for i, h in enumerate(c.hexes.tolist()) if h[4] == start[0] and h[6] == start[1])
    X, E, endo, _ = _surface_loop_cut(X, E, _quads(c, "endocardium"), (c.hexes[e, 0], c.hexes[e, 2]))
    drawn = _drawn(c)
    drawn["epicardium"], drawn["endocardium"] = epi, endo
    cut, _r, control = _update_hexes(c, X, E, drawn)
    assert cut.n_added == 0 and cut.n_cut_cells == 8
    assert control.n_nodes == c.n_nodes + 16
    # the epicardial vertices stay where the slide put them (t = 0.7 along their edge)
    a, b = start
    w = split_edges(c.hexes, E, X.shape[0])[tuple(sorted(start))][0]
    assert np.allclose(control.nodes[w], 0.3 * c.nodes[a] + 0.7 * c.nodes[b]) or np.allclose(
        control.nodes[w], 0.7 * c.nodes[a] + 0.3 * c.nodes[b]
    )
    _check_valid(control)


def test_two_cuts_at_once_and_two_crossing_rings():
    c = _lv(1)
    E0 = element_lines(c.hexes, c.n_nodes).edges
    X, E, quads, _ring = _surface_loop_cut(c.nodes, E0, _quads(c, "epicardium"), _epi_start(c, 1), cuts=2)
    drawn = _drawn(c)
    drawn["epicardium"] = quads
    cut, _, control = _update_hexes(c, X, E, drawn)
    assert control.hexes.shape[0] == c.hexes.shape[0] + 2 * 8 and cut.n_added == 2 * 8
    _check_valid(control)
    # a meridian ring over the ring-cut surface crosses it: the crossing vertices Blender made
    # on the epicardium are used (2 faces crossed), not duplicated
    X1, E1, quads1, _ = _surface_loop_cut(c.nodes, E0, _quads(c, "epicardium"), _epi_start(c, 1))
    X2, E2, quads2, _ring2 = _surface_loop_cut(X1, E1, quads1, _epi_start(c, 0))
    drawn["epicardium"] = quads2
    cut, _r, control = _update_hexes(c, X2, E2, drawn)
    used = np.zeros(control.n_nodes, dtype=bool)
    used[control.hexes.reshape(-1)] = True
    assert used.all()
    # cells: 28 -> a ring (+8) and a meridian through 8 old cells, 2 of them ring-split (+10)
    assert control.hexes.shape[0] == c.hexes.shape[0] + 8 + 10
    # added: 8 endo vertices of the ring, 9 of the meridian, 2 endocardial crossings
    assert cut.n_added == 8 + 9 + 2
    _check_valid(control)


def test_a_ring_cut_with_different_numbers_of_cuts_is_refused():
    c = _lv(1)
    E0 = element_lines(c.hexes, c.n_nodes).edges
    start = _epi_start(c, 1)
    X, E, _epi, _ = _surface_loop_cut(c.nodes, E0, _quads(c, "epicardium"), start, cuts=1)
    e = next(i for i, h in enumerate(c.hexes.tolist()) if h[4] == start[0] and h[6] == start[1])
    X, E, _, _ = _surface_loop_cut(X, E, _quads(c, "endocardium"), (c.hexes[e, 0], c.hexes[e, 2]), cuts=2)
    with pytest.raises(DocumentError, match="same ring of cells"):
        propagate_loop_cut(X, c.hexes, E)


def test_nothing_cut_passes_everything_through():
    c = _lv(1)
    E0 = element_lines(c.hexes, c.n_nodes).edges
    cut = propagate_loop_cut(c.nodes, c.hexes, E0[1:], c.face_sets)  # an edge deleted, not cut
    assert cut.n_cut_cells == 0 and np.array_equal(cut.hexes, c.hexes)
    assert split_edges(c.hexes, E0[1:], c.n_nodes) == {}


def test_an_extrude_detour_is_not_a_cut():
    # Extrude replaces edge (a, b) by a - a' - b' - b with a', b' off the edge: not a loop cut
    c = _lv(1)
    E0 = element_lines(c.hexes, c.n_nodes).edges
    a, b = (int(v) for v in E0[0])
    up = np.array([0.0, 0.0, 3.0])
    X = np.vstack([c.nodes, c.nodes[a] + up, c.nodes[b] + up])
    n = c.n_nodes
    E = np.vstack([E0[1:], [[a, n], [n, n + 1], [n + 1, b]]])
    assert split_edges(c.hexes, E, X.shape[0]) != {}  # topology alone would read it as 2 cuts
    assert split_edges(c.hexes, E, X.shape[0], nodes=X) == {}
    assert propagate_loop_cut(X, c.hexes, E).n_cut_cells == 0


def test_split_cells_inherit_their_element_sets_and_cut_creases_become_pieces():
    c = _lv(1)
    start = _epi_start(c, 1)
    e = next(i for i, h in enumerate(c.hexes.tolist()) if h[4] == start[0] and h[6] == start[1])
    c = replace(
        c,
        element_sets={**c.element_sets, "one": np.array([e])},
        crease_edges=np.array([start, (c.hexes[e, 0], c.hexes[e, 2])]),
    ).validated()
    X, E, quads, _ = _surface_loop_cut(
        c.nodes, element_lines(c.hexes, c.n_nodes).edges, _quads(c, "epicardium"), start
    )
    drawn = _drawn(c)
    drawn["epicardium"] = quads
    _cut, _, control = _update_hexes(c, X, E, drawn)
    one = control.element_sets["one"]
    assert one.size == 2 and set(np.unique(control.hexes[one]).tolist()) >= set(c.hexes[e].tolist())
    assert control.crease_edges.shape == (4, 2)  # the epicardial and endocardial crease, halved
    _check_valid(control)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_loop_cut_on_the_biventricular_epicardium_runs_through_the_septum_and_derives(seed):
    # The BiV cage has extraordinary nodes and a septum between two cavities, so the ring of
    # cells leaves the epicardium's ring (more cells are cut than the ring has quads).
    c = template_control_mesh("biventricular")
    quads = _quads(c, "epicardium")
    q = quads[[3, 40][seed]]
    X, E, cut_quads, ring = _surface_loop_cut(
        c.nodes, element_lines(c.hexes, c.n_nodes).edges, quads, (q[seed], q[seed + 1])
    )
    drawn = _drawn(c)
    drawn["epicardium"] = cut_quads
    cut, _, control = _update_hexes(c, X, E, drawn)
    assert cut.n_cut_cells >= len(ring)
    assert control.hexes.shape[0] == c.hexes.shape[0] + cut.n_cut_cells
    assert c.element_sets  # the AHA-like wall regions
    for name, members in c.element_sets.items():  # a split cell's pieces stay in its sets
        pieces = np.isin(cut.parent, members).sum()
        assert control.element_sets[name].size == pieces >= members.size
    _check_valid(control)
