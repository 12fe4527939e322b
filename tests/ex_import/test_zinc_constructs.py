"""Constructs built with zinc's own API, written by zinc and imported: derivative versions, general
terms (a function that is a sum of two node derivatives), element scale factors of the
global_general kind, and Lagrange-linear directions in xi1 and xi3 (l.L*c.H*c.H, c.H*c.H*l.L) —
compared with zinc's interpolation and its mesh integral."""

import numpy as np
import pytest

from shared.formats.ex_reader import import_ex
from shared.numerics.geometry import at_points, element_volumes, jacobian_determinants
from shared.numerics.quadrature import gauss_tensor

pytest.importorskip("cmlibs.zinc")


def _mesh(tmp_path):
    from cmlibs.zinc.context import Context
    from cmlibs.zinc.element import Element, Elementbasis, Elementfieldtemplate
    from cmlibs.zinc.field import Field
    from cmlibs.zinc.node import Node

    context = Context("constructs")
    region = context.getDefaultRegion()
    fm = region.getFieldmodule()
    fm.beginChange()
    coords = fm.createFieldFiniteElement(3)
    coords.setName("coordinates")
    coords.setTypeCoordinate(True)
    coords.setManaged(True)
    nodes = fm.findNodesetByFieldDomainType(Field.DOMAIN_TYPE_NODES)
    nt = nodes.createNodetemplate()
    nt.defineField(coords)
    for lab in (Node.VALUE_LABEL_D_DS1, Node.VALUE_LABEL_D_DS2, Node.VALUE_LABEL_D_DS3):
        nt.setValueNumberOfVersions(coords, -1, lab, 1)
    nt.setValueNumberOfVersions(coords, -1, Node.VALUE_LABEL_D_DS1, 2)
    cache = fm.createFieldcache()
    rng = np.random.default_rng(7)
    # 3 x 2 x 2 nodes of two Hermite elements along x, then 8 more nodes for a Lagrange-Hermite one
    grid = [(i, j, k) for k in range(2) for j in range(2) for i in range(3)]
    pts = [np.array(g, float) + 0.05 * rng.standard_normal(3) for g in grid]
    pts += [
        np.array([(c & 1) + 3.0, (c >> 1) & 1, (c >> 2) & 1]) + 0.05 * rng.standard_normal(3)
        for c in range(8)
    ]
    for n, p in enumerate(pts):
        node = nodes.createNode(n + 1, nt)
        cache.setNode(node)
        coords.setNodeParameters(cache, -1, Node.VALUE_LABEL_VALUE, 1, list(p))
        coords.setNodeParameters(cache, -1, Node.VALUE_LABEL_D_DS1, 1, [1.0, 0.1 * rng.random(), 0.0])
        coords.setNodeParameters(cache, -1, Node.VALUE_LABEL_D_DS1, 2, [1.3, 0.0, 0.1 * rng.random()])
        coords.setNodeParameters(cache, -1, Node.VALUE_LABEL_D_DS2, 1, [0.0, 1.0 + 0.1 * rng.random(), 0.0])
        coords.setNodeParameters(cache, -1, Node.VALUE_LABEL_D_DS3, 1, [0.05, 0.0, 1.0])
    mesh = fm.findMeshByDimension(3)
    hermite = fm.createElementbasis(3, Elementbasis.FUNCTION_TYPE_CUBIC_HERMITE)
    plain = mesh.createElementfieldtemplate(hermite)
    for n in range(8):  # cross derivatives zero, as scaffoldmaker writes them
        for f in (4, 6, 7, 8):
            plain.setFunctionNumberOfTerms(8 * n + f, 0)
    general = mesh.createElementfieldtemplate(hermite)
    for n in range(8):
        for f in (4, 6, 7, 8):
            general.setFunctionNumberOfTerms(8 * n + f, 0)
        general.setTermNodeParameter(8 * n + 2, 1, n + 1, Node.VALUE_LABEL_D_DS1, 2)  # version 2 of d/ds1
    general.setNumberOfLocalScaleFactors(1)
    general.setScaleFactorType(1, Elementfieldtemplate.SCALE_FACTOR_TYPE_GLOBAL_GENERAL)
    general.setScaleFactorIdentifier(1, 1)
    general.setFunctionNumberOfTerms(8 * 0 + 3, 2)  # local node 1: d/dxi2 = d/ds2 + 0.5 d/ds3
    general.setTermNodeParameter(3, 1, 1, Node.VALUE_LABEL_D_DS2, 1)
    general.setTermNodeParameter(3, 2, 1, Node.VALUE_LABEL_D_DS3, 1)
    general.setTermScaling(3, 2, [1])
    mixed_basis = fm.createElementbasis(3, Elementbasis.FUNCTION_TYPE_CUBIC_HERMITE)
    mixed_basis.setFunctionType(1, Elementbasis.FUNCTION_TYPE_LINEAR_LAGRANGE)
    mixed = mesh.createElementfieldtemplate(mixed_basis)
    for n in range(8):  # per node: value, d/dxi2, d/dxi3, d2/dxi2dxi3 -> the last zero
        mixed.setFunctionNumberOfTerms(4 * n + 4, 0)
    top_basis = fm.createElementbasis(3, Elementbasis.FUNCTION_TYPE_CUBIC_HERMITE)
    top_basis.setFunctionType(3, Elementbasis.FUNCTION_TYPE_LINEAR_LAGRANGE)
    top = mesh.createElementfieldtemplate(top_basis)  # c.Hermite*c.Hermite*l.Lagrange
    for n in range(8):  # per node: value, d/dxi1, d/dxi2, d2/dxi1dxi2 -> the last zero
        top.setFunctionNumberOfTerms(4 * n + 4, 0)
    assert plain.validate() and general.validate() and mixed.validate() and top.validate()
    for eid, eft, enodes, sfs in (
        (1, plain, [1, 2, 4, 5, 7, 8, 10, 11], None),
        (2, general, [2, 3, 5, 6, 8, 9, 11, 12], [0.5]),
        (3, mixed, list(range(13, 21)), None),
        (4, top, [1, 2, 4, 5, 7, 8, 10, 11], None),  # over element 1, linear through the wall
    ):
        et = mesh.createElementtemplate()
        et.setElementShapeType(Element.SHAPE_TYPE_CUBE)
        assert et.defineField(coords, -1, eft) == 1
        element = mesh.createElement(eid, et)
        element.setNodesByIdentifier(eft, enodes)
        if sfs:
            element.setScaleFactors(eft, sfs)
    fm.endChange()
    path = tmp_path / "constructs.exf"
    region.writeFile(str(path))
    return context, region, path.read_text()


def test_versions_general_terms_scale_factors_and_a_lagrange_direction(tmp_path):
    _context, region, text = _mesh(tmp_path)
    assert "d/ds1(2)" in text and "d/ds2+d/ds3" in text and "l.Lagrange*c.Hermite*c.Hermite" in text
    assert "global_general" in text
    doc, report = import_ex(text)
    assert report.elements_per_basis == {
        "c.Hermite*c.Hermite*c.Hermite": 2,
        "l.Lagrange*c.Hermite*c.Hermite": 1,
        "c.Hermite*c.Hermite*l.Lagrange": 1,
    }
    assert int(doc.parameter_version.max()) == 1  # the second version of d/ds1 is its own parameter
    fm = region.getFieldmodule()
    coords = fm.findFieldByName("coordinates")
    mesh = fm.findMeshByDimension(3)
    cache = fm.createFieldcache()
    X = doc.element_values()
    xi = np.random.default_rng(1).random((6, 3))
    for e, eid in enumerate(doc.metadata["element_ids"]):
        ours, _dours = at_points(X, np.full(len(xi), e), xi)
        for k in range(len(xi)):
            cache.setMeshLocation(mesh.findElementByIdentifier(eid), list(xi[k]))
            _, v = coords.evaluateReal(cache, 3)
            assert np.abs(np.array(v) - ours[k]).max() <= 1e-13  # measured ~1e-16
    # the Lagrange direction is still exactly linear in the tricubic space: x along xi1 at fixed
    # xi2, xi3 is a straight segment (the second xi1-derivative vanishes up to round-off)
    t = np.linspace(0, 1, 5)
    for e, axis in ((2, 0), (3, 2)):  # element 3 linear in xi1, element 4 in xi3
        pts = np.tile([0.3, 0.7, 0.4], (5, 1))
        pts[:, axis] = t
        line, _ = at_points(X, np.full(5, e), pts)
        assert np.abs(line[2] - 0.5 * (line[0] + line[4])).max() <= 1e-14
        assert np.abs(line[1] - 0.75 * line[0] - 0.25 * line[4]).max() <= 1e-14
    # volume against zinc's integral with the same rule
    from cmlibs.zinc.result import RESULT_OK

    for n in (2, 4):
        integral = fm.createFieldMeshIntegral(fm.createFieldConstant([1.0]), coords, mesh)
        integral.setNumbersOfPoints([n])
        r, ref = integral.evaluateReal(fm.createFieldcache(), 1)  # a fresh cache: no mesh location
        assert r == RESULT_OK
        q = gauss_tensor(n)
        ours = float((np.abs(jacobian_determinants(X, q)) @ q.weights).sum())
        assert abs(ours - ref) <= 1e-6 * ref  # measured ~1e-16 relative
    assert element_volumes(X).sum() > 0


@pytest.mark.parametrize("lagrange_xi3", [False, True], ids=["serendipity(2;3)", "serendipity(2)*l.Lagrange"])
def test_hermite_serendipity_maps_exactly_into_the_tricubic_space(tmp_path, lagrange_xi3):
    """zinc's c.HermiteSerendipity (value and first derivatives per node, no cross derivatives) is
    NOT tricubic Hermite with zero cross derivatives (they differ by 5e-2 here), but its functions
    lie in the tricubic space: the import's corner cross derivatives (mixed differences, see
    shared.formats.ex_basis.tricubic_terms) reproduce zinc's field at random points of a random element."""
    from cmlibs.zinc.context import Context
    from cmlibs.zinc.element import Element, Elementbasis
    from cmlibs.zinc.field import Field
    from cmlibs.zinc.node import Node

    from shared.numerics.tricubic import tensor_basis

    context = Context("serendipity")
    region = context.getDefaultRegion()
    fm = region.getFieldmodule()
    fm.beginChange()
    coords = fm.createFieldFiniteElement(3)
    coords.setName("coordinates")
    coords.setTypeCoordinate(True)
    coords.setManaged(True)
    nodes = fm.findNodesetByFieldDomainType(Field.DOMAIN_TYPE_NODES)
    nt = nodes.createNodetemplate()
    nt.defineField(coords)
    labels = [Node.VALUE_LABEL_VALUE, Node.VALUE_LABEL_D_DS1, Node.VALUE_LABEL_D_DS2, Node.VALUE_LABEL_D_DS3]
    for lab in labels[1:]:
        nt.setValueNumberOfVersions(coords, -1, lab, 1)
    cache = fm.createFieldcache()
    rng = np.random.default_rng(11)
    for n in range(8):
        node = nodes.createNode(n + 1, nt)
        cache.setNode(node)
        corner = np.array([n & 1, (n >> 1) & 1, (n >> 2) & 1], float)
        coords.setNodeParameters(cache, -1, labels[0], 1, list(corner + 0.1 * rng.standard_normal(3)))
        for k in range(3):
            coords.setNodeParameters(
                cache, -1, labels[k + 1], 1, list(np.eye(3)[k] + 0.3 * rng.standard_normal(3))
            )
    basis = fm.createElementbasis(3, Elementbasis.FUNCTION_TYPE_CUBIC_HERMITE_SERENDIPITY)
    if lagrange_xi3:
        basis.setFunctionType(3, Elementbasis.FUNCTION_TYPE_LINEAR_LAGRANGE)
    mesh = fm.findMeshByDimension(3)
    eft = mesh.createElementfieldtemplate(basis)
    et = mesh.createElementtemplate()
    et.setElementShapeType(Element.SHAPE_TYPE_CUBE)
    assert et.defineField(coords, -1, eft) == 1
    element = mesh.createElement(1, et)
    element.setNodesByIdentifier(eft, list(range(1, 9)))
    fm.endChange()
    path = tmp_path / "serendipity.exf"
    region.writeFile(str(path))
    text = path.read_text()
    doc, report = import_ex(text)
    (name,) = report.elements_per_basis
    assert name.startswith("c.HermiteSerendipity(2") and name.endswith("l.Lagrange") == lagrange_xi3
    X = doc.element_values()
    xi = rng.random((30, 3))
    ours, _ = at_points(X, np.zeros(len(xi), dtype=np.int64), xi)
    ref = []
    for p in xi:
        cache.setMeshLocation(element, list(p))
        ref.append(coords.evaluateReal(cache, 3)[1])
    assert np.abs(ours - np.array(ref)).max() <= 1e-13  # measured ~4e-16
    # the naive reading (cross derivatives zero) is a different surface: the mapping matters
    if not lagrange_xi3:
        naive = X[0].copy()
        naive[[8 * n + k for n in range(8) for k in (3, 5, 6, 7)]] = 0.0  # every cross-derivative slot
        assert np.abs(tensor_basis(xi) @ naive - np.array(ref)).max() > 1e-3
    q = gauss_tensor(4)
    integral = fm.createFieldMeshIntegral(fm.createFieldConstant([1.0]), coords, mesh)
    integral.setNumbersOfPoints([4])
    _, vol = integral.evaluateReal(fm.createFieldcache(), 1)
    assert abs(float((np.abs(jacobian_determinants(X, q)) @ q.weights).sum()) - vol) <= 1e-12 * vol
