"""User creases and corners (§3.3, §1.4): C0 creases survive derivation through versions."""

from dataclasses import replace

import numpy as np

from shared.subdivision import ControlMesh, derive, derive_hermite, subdivide
from shared.subdivision.classify import exterior
from shared.subdivision.quality import surface_points
from shared.templates import control_meshes as cm


def _roof(x, y):
    return 0.3 * np.abs(x - 0.5) + 0.1 * y


def _roof_grid(n=8):
    c = cm.plane_grid(n, height=_roof)
    crease = np.array([[n // 2 + (n + 1) * j, n // 2 + (n + 1) * (j + 1)] for j in range(n)])
    return c, crease


def test_a_crease_through_a_regular_surface_stays_sharp():
    c, crease = _roof_grid()
    plain = derive_hermite(c)
    sharp = derive_hermite(replace(c, crease_edges=crease).validated())
    for d, bound in ((plain, None), (sharp, 1e-14)):
        p = surface_points(d.element_values(), d.exterior).reshape(-1, 3)
        err = np.abs(p[:, 2] - _roof(p[:, 0], p[:, 1])).max()
        if bound is None:
            assert err > 1e-3  # without the tag the fold is rounded (measured 6.2e-3)
        else:
            assert err <= bound  # each side is exactly its plane (measured 1.4e-16)
    # the derivative across the crease has one version per side at each crease node
    crease_nodes = np.unique(crease)
    v1 = np.flatnonzero(sharp.parameter_version == 1)
    assert set(sharp.parameter_node[v1].tolist()) == set(crease_nodes.tolist())


def test_a_crease_through_a_layered_hex_plate_stays_sharp():
    c, crease = _roof_grid()
    N = c.n_nodes
    top = c.nodes + np.array([0.0, 0.0, 0.2])
    hexes = np.hstack([c.quads, c.quads + N])
    plate = ControlMesh(
        nodes=np.vstack([c.nodes, top]), hexes=hexes, crease_edges=np.vstack([crease, crease + N])
    ).validated()
    doc, report = derive(plate)
    assert report.scheme == "layered" and report.ok
    ext = exterior(plate.hexes)
    p = surface_points(doc.element_values(), ext)[np.isin(ext.faces[:, 1], [4, 5])].reshape(-1, 3)
    off = p[:, 2] - _roof(p[:, 0], p[:, 1])
    assert np.minimum(np.abs(off), np.abs(off - 0.2)).max() <= 1e-14  # measured 3.1e-16


def test_a_corner_tag_breaks_a_boundary_curve():
    h = cm.hemisphere(4)
    ring = np.flatnonzero(np.abs(h.nodes[:, 2]) < 1e-12)
    corner = ring[:1]
    a = subdivide(h, 1)
    b = subdivide(replace(h, corner_nodes=corner).validated(), 1)
    moved = np.flatnonzero(np.abs(a.points - b.points).max(axis=1) > 1e-12)
    # exactly the two new boundary points next to the corner change (the corner emits no curve
    # estimate, so each gets the one-sided rule of its other end); interior rules are untouched
    assert moved.size == 2
    assert np.all(np.abs(b.points[moved, 2]) < 1e-12)
    assert np.array_equal(a.points[: h.n_nodes], b.points[: h.n_nodes])
