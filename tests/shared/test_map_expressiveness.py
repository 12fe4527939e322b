"""The local-to-global map expresses signs/permutations (re-oriented elements) and versions."""

import numpy as np
from numpy.testing import assert_allclose

from shared.documents.mesh_document import LABEL_CODE, MeshDocument
from shared.numerics.geometry import at_points
from shared.numerics.local_to_global import ElementMap
from shared.templates import beam


def _mirror_xi1(doc: MeshDocument, e: int) -> MeshDocument:
    """Renumber element e with xi1 reversed: local node c1 -> 1 - c1, d/dxi1 slots change sign."""
    m = doc.element_map
    rows = m.rows.copy()
    w = m.weights.copy()
    sel = rows // 64 == e
    local = rows[sel] % 64
    node, slot = local // 8, local % 8
    rows[sel] = e * 64 + (node ^ 1) * 8 + slot
    w[sel] *= np.where(slot & 1, -1.0, 1.0)
    elements = doc.elements.copy()
    elements[e] = doc.elements[e][np.arange(8) ^ 1]
    d = doc.to_dict()
    d.update(elements=elements, map_rows=rows, map_weights=w)
    return MeshDocument.from_dict(d)


def test_reoriented_element_gives_the_same_geometry():
    doc = beam(nx=3, ny=1, nz=1)
    flipped = _mirror_xi1(doc, 1)
    rng = np.random.default_rng(5)
    xi = rng.random((30, 3))
    a, ga = at_points(doc.element_values(), np.full(30, 1), xi)
    xi2 = xi.copy()
    xi2[:, 0] = 1 - xi2[:, 0]
    b, gb = at_points(flipped.element_values(), np.full(30, 1), xi2)
    assert_allclose(b, a, atol=1e-13)
    assert_allclose(gb[:, :, 0], -ga[:, :, 0], atol=1e-13)  # d/dxi1 reversed
    # and the same holds for any state, e.g. a shear of the parameters
    A = np.array([[1.0, 0.2, 0.0], [0.0, 1.1, 0.3], [0.1, 0.0, 0.9]])
    a2, _ = at_points(doc.element_values(doc.parameters @ A.T), np.full(30, 1), xi)
    b2, _ = at_points(flipped.element_values(flipped.parameters @ A.T), np.full(30, 1), xi2)
    assert_allclose(b2, a2, atol=1e-13)


def test_versions_keep_c0_and_allow_a_derivative_jump():
    doc = beam(nx=2, ny=1, nz=1)
    shared_nodes = np.intersect1d(doc.elements[0], doc.elements[1])
    d1 = LABEL_CODE["d1"]
    par, pnode, plabel = list(doc.parameters), list(doc.parameter_node), list(doc.parameter_label)
    pver = list(doc.parameter_version)
    m = doc.element_map
    params = m.params.copy()
    for node in shared_nodes:
        old = int(np.flatnonzero((doc.parameter_node == node) & (doc.parameter_label == d1))[0])
        par.append(doc.parameters[old] * np.array([1.0, 0.0, 0.0]) + np.array([0.0, 0.5, 0.0]))  # a kink
        pnode.append(node)
        plabel.append(d1)
        pver.append(1)
        new = len(par) - 1
        use = (m.rows // 64 == 1) & (params == old)  # element 1 switches to version 1
        params[use] = new
    d = doc.to_dict()
    d.update(
        parameters=np.array(par),
        parameter_node=np.array(pnode),
        parameter_label=np.array(["x", "d1", "d2", "d12", "d3", "d13", "d23", "d123", "g1", "g2", "g3"])[
            plabel
        ],
        parameter_version=np.array(pver),
        map_params=params,
    )
    doc2 = MeshDocument.from_dict(d)
    X = doc2.element_values()
    st = np.random.default_rng(2).random((10, 2))
    left = np.column_stack([np.ones(10), st])
    right = np.column_stack([np.zeros(10), st])
    xa, ga = at_points(X, np.zeros(10, int), left)
    xb, gb = at_points(X, np.ones(10, int), right)
    assert_allclose(xa, xb, atol=1e-13)  # C0 across the shared face
    assert np.abs(ga[:, 1, 0] - gb[:, 1, 0]).max() > 0.1  # d y / d xi1 jumps: a crease


def test_element_map_scatter_is_the_transpose():
    doc = beam(nx=2, ny=2, nz=1)
    m: ElementMap = doc.element_map
    rng = np.random.default_rng(0)
    P = rng.normal(size=(doc.n_parameters, 3))
    Y = rng.normal(size=(doc.n_elements, 64, 3))
    lhs = np.sum(m.element_values(P, doc.n_elements) * Y)
    rhs = np.sum(P * m.scatter(Y, doc.n_parameters))
    assert_allclose(lhs, rhs, rtol=1e-12)
