"""Surface tessellation: closed, outward, fixed topology across states."""

import numpy as np
from numpy.testing import assert_allclose

from shared.documents.mesh_document import LABEL_CODE
from shared.numerics.cavity import cavity_volume
from shared.numerics.tessellation import tessellate
from shared.numerics.topology import exterior_faces


def _closed_surface_volume(P, tri):
    a, b, c = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    return np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0


def test_lv_surface_is_closed_and_outward(lv_mesh):
    X = lv_mesh.element_values()
    t = tessellate(X, lv_mesh.elements, resolution=4)
    tri = t.triangles()
    edges = np.sort(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 2).all()  # watertight, manifold
    assert t.n_vertices - counts.size + tri.shape[0] == 2  # sphere topology (Euler)
    P = t.positions(X)
    # Polyhedral volume of the outward surface approaches the wall volume (3234 mm^3).
    vol = _closed_surface_volume(P, tri)
    assert 0.99 * 3233.97 < vol < 3233.97


def test_exterior_faces_of_lv(lv_mesh):
    f = exterior_faces(lv_mesh.elements)
    # endo + epi + base; the degenerate apex faces are not surface.
    expected = sum(len(lv_mesh.face_sets[k]) for k in ("endocardium", "epicardium", "base"))
    assert f.shape[0] == expected


def test_same_vertices_for_a_deformed_state(lv_mesh):
    X = lv_mesh.element_values()
    t = tessellate(X, lv_mesh.elements, faces=lv_mesh.face_sets["endocardium"], resolution=3)
    par = lv_mesh.parameters.copy()
    par[lv_mesh.parameter_label == LABEL_CODE["x"]] *= 1.1  # scale positions only
    par[lv_mesh.parameter_label != LABEL_CODE["x"]] *= 1.1  # and derivatives: a uniform dilation
    P0, P1 = t.positions(X), t.positions(lv_mesh.element_values(par))
    assert_allclose(P1, 1.1 * P0, rtol=1e-12, atol=1e-12)


def test_tessellated_cavity_converges_to_exact_cavity(lv_mesh):
    X = lv_mesh.element_values()
    exact = cavity_volume(lv_mesh.elements, X, lv_mesh.face_sets["endocardium"])
    errs = []
    for n in (2, 4, 8):
        t = tessellate(X, lv_mesh.elements, faces=lv_mesh.face_sets["endocardium"], resolution=n)
        P = t.positions(X)
        tri = t.triangles()
        rim = P[np.isclose(P[:, 2], 5.0)].mean(axis=0)
        # cavity faces are oriented outward from the wall = into the cavity: negate.
        errs.append(abs(-_closed_surface_volume(P - rim, tri) - exact))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.01 * exact
