"""T20, the exchange-format half: derived meshes to the zinc/cmgui EX format and back
(:mod:`shared.formats.ex_format`), with the derivative labels mapped by name (§1.2, §5 T20)."""

import re
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from shared.documents import document_files
from shared.documents.errors import DocumentError
from shared.documents.mesh_document import LABEL_CODE, PARAMETER_LABELS, MeshDocument
from shared.formats.ex_format import LABELS, ZINC_OF, read_ex, write_ex
from shared.subdivision import control_mesh_from_heart_mesh, derive
from shared.templates import beam, template_control_mesh

ROTATE = (1, 2, 0)  # a cube rotation of the local numbering: xi1 <- xi2 <- xi3 <- xi1


def _rotated(hexes, which):
    out = hexes.copy()
    for e in which:
        for c in range(8):
            b = [(c >> i) & 1 for i in range(3)]
            out[e, b[ROTATE[0]] + 2 * b[ROTATE[1]] + 4 * b[ROTATE[2]]] = hexes[e, c]
    return out


def _bent_beam():
    """A derived curved beam whose elements do not all share the nodes' directions."""
    c = control_mesh_from_heart_mesh(beam(length=4.0, width=1.0, height=1.0, nx=4, ny=2, nz=2))
    X = c.nodes
    th, R = X[:, 0] / 4 * 1.2, 3 + X[:, 2]
    c = replace(
        c,
        nodes=np.stack([R * np.sin(th), X[:, 1] + 0.1 * X[:, 0] ** 2 / 4, R * np.cos(th)], 1),
        hexes=_rotated(c.hexes, range(0, c.n_elements, 3)),
        face_sets={},
        cavities={},
    )
    doc, report = derive(c)
    assert report.n_extraordinary == 0 and report.ok
    return doc


def _by_node_label(doc):
    key = doc.parameter_node * 8 + doc.parameter_label
    return doc.parameters[np.argsort(key)]


def test_label_table_maps_project_zinc_and_ex_names():
    # binary slot order x, d1, d2, d12, d3, d13, d23, d123 (§1.2) and zinc's VALUE_LABEL names
    assert [p for p, _, _ in LABELS] == list(PARAMETER_LABELS[:8])
    assert ZINC_OF == {
        "x": "VALUE",
        "d1": "D_DS1",
        "d2": "D_DS2",
        "d12": "D2_DS1DS2",
        "d3": "D_DS3",
        "d13": "D2_DS1DS3",
        "d23": "D2_DS2DS3",
        "d123": "D3_DS1DS2DS3",
    }
    for p, z, ex in LABELS:  # the EX text label is the zinc name spelt as a derivative
        if p != "x":
            order = len(p) - 1
            assert ex == (f"d{order}/" if order > 1 else "d/") + "".join(f"ds{i}" for i in p[1:])
            assert z == (f"D{order}_" if order > 1 else "D_") + "".join(f"DS{i}" for i in p[1:])


def test_t20_round_trip_through_ex_and_the_project_format(tmp_path):
    doc = _bent_beam()
    text = write_ex(doc)
    assert text.count("Shape. Dimension=3") > 1  # rotated elements get their own label pattern
    assert re.search(r"Value labels: value d/ds2 d/ds3", text)  # a rotated element: xi1 runs along s2
    back = read_ex(text)
    assert back.n_elements == doc.n_elements and back.n_nodes == doc.n_nodes
    assert_array_equal(back.elements, doc.elements)
    assert np.abs(_by_node_label(back) - _by_node_label(doc)).max() <= 1e-14  # measured 0 (repr)
    assert np.abs(back.element_values() - doc.element_values()).max() <= 1e-14  # measured 0
    # the project format of the re-imported mesh, and EX again: the same text
    path = document_files.save(back.to_dict(), tmp_path / "beam.json")
    again = MeshDocument.from_dict(document_files.load(path))
    assert write_ex(again) == text


def test_labels_are_read_by_name_not_by_position():
    doc = _bent_beam()
    text = write_ex(doc)
    ref = read_ex(text)
    # another writer's label order in the node headers, the node values permuted to match
    perm = [0, 4, 1, 2, 3, 7, 5, 6]
    names = [LABELS[k][2] for k in perm]
    lines = text.splitlines()
    out, in_nodes = [], True
    for line in lines:
        if line.startswith("!#mesh"):
            in_nodes = False
        m = re.fullmatch(r" ([xyz])\. #Values=8 \(.*\)", line)
        if in_nodes and m:
            line = f" {m.group(1)}. #Values=8 ({','.join(names)})"
        elif in_nodes and line.startswith(" ") and not line.startswith(" x.") and len(line.split()) == 8:
            v = line.split()
            line = " " + " ".join(v[k] for k in perm)
        out.append(line)
    shuffled = read_ex("\n".join(out) + "\n")
    assert_array_equal(shuffled.parameters, ref.parameters)
    # in an element template, swapping two names swaps the parameters those slots read
    swapped = read_ex(text.replace("Value labels: value d/ds1 d/ds2", "Value labels: value d/ds2 d/ds1"))
    E = ref.n_elements
    pr, ps = ref.element_map.params.reshape(E, 8, 8), swapped.element_map.params.reshape(E, 8, 8)
    lab = ref.parameter_label[pr]
    hit = (
        (lab[:, :, 0] == LABEL_CODE["x"])
        & (lab[:, :, 1] == LABEL_CODE["d1"])
        & (lab[:, :, 2] == LABEL_CODE["d2"])
    )
    assert hit.any() and not hit.all()  # the rotated elements' nodes read other labels
    assert_array_equal(ps[:, :, 1][hit], pr[:, :, 2][hit])
    assert_array_equal(ps[:, :, 2][hit], pr[:, :, 1][hit])
    assert_array_equal(ps[~hit], pr[~hit])


def test_meshes_outside_the_subset_are_refused_by_name():
    lv, _ = derive(template_control_mesh("lv-ellipsoid", circumferential=8, longitudinal=4))
    with pytest.raises(DocumentError, match="extraordinary or collapsed"):
        write_ex(lv)
    doc = _bent_beam()
    versioned = replace(doc, parameter_version=doc.parameter_version.copy())
    versioned.parameter_version[5] = 1
    with pytest.raises(DocumentError, match="version"):
        write_ex(versioned)
    text = write_ex(doc)
    with pytest.raises(DocumentError, match="value label 'd/ds4'"):
        read_ex(text.replace("d/ds3", "d/ds4", 1))
    with pytest.raises(DocumentError, match=r"line \d+"):
        read_ex(text.replace("Scale factors:", "Scale factor:", 1))
    with pytest.raises(DocumentError, match="undefined node"):
        read_ex(text.replace("Node: 1\n", "Node: 999\n", 1))
    assert LABEL_CODE["g1"] >= len(LABELS)  # ensemble labels have no EX name here


def test_zinc_reads_the_file_and_its_rewrite_reads_back(tmp_path):
    """With the reference implementation (``pip install cmlibs.zinc``; skipped without it)."""
    zinc_context = pytest.importorskip("cmlibs.zinc.context")
    from cmlibs.zinc.field import Field
    from cmlibs.zinc.node import Node
    from cmlibs.zinc.result import RESULT_OK

    from shared.numerics.geometry import at_points

    doc = _bent_beam()
    path = tmp_path / "beam.exf"
    path.write_text(write_ex(doc))
    context = zinc_context.Context("t20")  # keep it alive: the region is only valid with it
    region = context.getDefaultRegion()
    assert region.readFile(str(path)) == RESULT_OK
    fm = region.getFieldmodule()
    coords = fm.findFieldByName("coordinates").castFiniteElement()
    mesh = fm.findMeshByDimension(3)
    nodes = fm.findNodesetByFieldDomainType(Field.DOMAIN_TYPE_NODES)
    assert mesh.getSize() == doc.n_elements and nodes.getSize() == doc.n_nodes
    cache = fm.createFieldcache()
    value = {
        (int(n), int(k)): v
        for n, k, v in zip(doc.parameter_node, doc.parameter_label, doc.parameters, strict=True)
    }
    for n in range(doc.n_nodes):  # every parameter, asked for by zinc's value label name
        cache.setNode(nodes.findNodeByIdentifier(n + 1))
        for p, z, _ in LABELS:
            r, v = coords.getNodeParameters(cache, -1, getattr(Node, f"VALUE_LABEL_{z}"), 1, 3)
            assert r == RESULT_OK
            assert np.abs(np.array(v) - value[(n, LABEL_CODE[p])]).max() <= 1e-14  # measured 0
    xi = np.random.default_rng(20).random((4, 3))
    X = doc.element_values()
    for e in range(doc.n_elements):  # zinc's interpolation equals ours (measured 6e-15)
        ours, _ = at_points(X, np.full(len(xi), e), xi)
        element = mesh.findElementByIdentifier(e + 1)
        for q in range(len(xi)):
            cache.setMeshLocation(element, list(xi[q]))
            r, v = coords.evaluateReal(cache, 3)
            assert r == RESULT_OK and np.abs(np.array(v) - ours[q]).max() <= 1e-13
    # zinc's own rewrite (EX Version 3, named templates) reads back to the same DOFs (measured
    # 4.4e-16: zinc prints 16 significant digits, one short of an exact double round trip)
    out = tmp_path / "rewritten.exf"
    assert region.writeFile(str(out)) == RESULT_OK
    back = read_ex(out.read_text())
    assert np.abs(_by_node_label(back) - _by_node_label(doc)).max() <= 1e-14
    assert np.abs(back.element_values() - doc.element_values()).max() <= 1e-14
