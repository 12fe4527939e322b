"""Every unsupported EX construct is refused with a sentence that names it and where it is (line,
element / node, field), never a regular expression: a corpus of small hand-written snippets, each a
one-line change of a valid trilinear file that zinc and the importer both read."""

import re

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.formats.ex_reader import import_ex

CORNERS = np.array([[(c >> 0) & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)], dtype=float)
LAG = "l.Lagrange*l.Lagrange*l.Lagrange"


def base(basis: str = LAG, coord_header: str = "coordinate, rectangular cartesian, real") -> str:
    """One trilinear hexahedron (a perturbed unit cube), EX Version 3 as zinc writes it."""
    X = CORNERS + 0.05 * np.sin(np.arange(24).reshape(8, 3))
    out = [
        "EX Version: 3",
        "Region: /",
        "!#nodeset nodes",
        "Define node template: node1",
        "Shape. Dimension=0",
        "#Fields=1",
        f"1) coordinates, {coord_header}, #Components=3",
    ]
    out += [f" {c}. #Values=1 (value)" for c in "xyz"]
    out.append("Node template: node1")
    for n in range(8):
        out += [f"Node: {n + 1}"] + [f" {v:.15e}" for v in X[n]]
    out += [
        "!#mesh mesh3d, dimension=3, nodeset=nodes",
        "Define element template: element1",
        "Shape. Dimension=3, line*line*line",
        "#Scale factor sets=0",
        "#Nodes=8",
        "#Fields=1",
        f"1) coordinates, {coord_header}, #Components=3",
    ]
    for c in "xyz":
        out += [f" {c}. {basis}, no modify, standard node based.", "  #Nodes=8"]
        for n in range(8):
            out += [f"  {n + 1}. #Values=1", "   Value labels: value"]
    out += ["Element template: element1", "Element: 1", " Nodes:", " 1 2 3 4 5 6 7 8"]
    return "\n".join(out) + "\n"


def test_the_base_snippet_is_valid_for_zinc_and_for_the_import(tmp_path):
    doc, report = import_ex(base())
    assert report.elements_per_basis == {LAG: 1} and doc.n_nodes == 8
    zinc = pytest.importorskip("cmlibs.zinc.context")
    from cmlibs.zinc.result import RESULT_OK

    from shared.numerics.geometry import element_volumes

    path = tmp_path / "base.exf"
    path.write_text(base())
    context = zinc.Context("base")
    region = context.getDefaultRegion()
    assert region.readFile(str(path)) == RESULT_OK
    fm = region.getFieldmodule()
    integral = fm.createFieldMeshIntegral(
        fm.createFieldConstant([1.0]), fm.findFieldByName("coordinates"), fm.findMeshByDimension(3)
    )
    integral.setNumbersOfPoints([4])
    _, ref = integral.evaluateReal(fm.createFieldcache(), 1)
    # a trilinear det J has degree 2 per direction: both 4-point sums are exact, agree to round-off
    assert abs(element_volumes(doc.element_values()).sum() - ref) <= 1e-12 * ref


def _sub(text: str, old: str, new: str, count: int = 1) -> str:
    assert old in text, old
    return text.replace(old, new, count)


B = base()
NODES_8 = " 1 2 3 4 5 6 7 8"
CORPUS = [  # (what, bad text, words the message must contain, text of the line it names or None)
    (
        "EX version",
        _sub(B, "EX Version: 3", "EX Version: 1"),
        ["EX Version 1", "Versions 2 and 3"],
        "EX Version",
    ),
    (
        "unknown value label",
        _sub(B, " x. #Values=1 (value)", " x. #Values=1 (d/ds4)"),
        ["value label 'd/ds4'", "node template node1", "'coordinates'"],
        "d/ds4",
    ),
    (
        "versions of the value",
        B.replace("#Values=1 (value)", "#Values=2 (value(2))")
        .replace("e+00\n", "e+00 0.0\n")
        .replace("e-01\n", "e-01 0.0\n")
        .replace("e-02\n", "e-02 0.0\n")
        .replace("e-03\n", "e-03 0.0\n"),
        ["node 1", "value has several versions"],
        "Node: 1",
    ),
    (
        "non-cartesian coordinates",
        base(coord_header="coordinate, prolate spheroidal, focus=1.0, real"),
        ["prolate spheroidal", "'coordinates'", "only rectangular cartesian"],
        None,
    ),
    (
        "quadratic Lagrange basis",
        base(basis="q.Lagrange*l.Lagrange*l.Lagrange"),
        ["element 1", "q.Lagrange", "cannot be mapped into the tricubic-Hermite space"],
        "Element: 1",
    ),
    (
        "simplex shape",
        _sub(B, "Shape. Dimension=3, line*line*line", "Shape. Dimension=3, simplex(2;3)*simplex*simplex"),
        ["element 1", "simplex", "only hexahedra"],
        "Element: 1",
    ),
    (
        "grid based field",
        _sub(
            B,
            " x. l.Lagrange*l.Lagrange*l.Lagrange, no modify, standard node based.",
            " x. l.Lagrange*l.Lagrange*l.Lagrange, no modify, grid based.",
        ),
        ["element template element1", "'coordinates'", "'grid based'", "standard node based"],
        "grid based",
    ),
    (
        "modify mode",
        _sub(
            B,
            " y. l.Lagrange*l.Lagrange*l.Lagrange, no modify,",
            " y. l.Lagrange*l.Lagrange*l.Lagrange, increasing in xi1,",
        ),
        ["modify mode 'increasing in xi1'", "element template element1"],
        "increasing in xi1",
    ),
    (
        "value indices",
        _sub(B, "   Value labels: value", "   Value indices: 1"),
        ["'Value indices'", "element template element1", "'coordinates'"],
        "Value indices",
    ),
    (
        "child region",
        B + "Region: /heart\n",
        ["second region '/heart'", "child regions are not imported"],
        "Region: /heart",
    ),
    ("no 3-D elements", B[: B.index("!#mesh")], ["no 3-D elements", "hexahedral meshes only"], None),
    (
        "undefined node",
        _sub(B, NODES_8, " 1 2 3 4 5 6 7 99"),
        ["element 1 uses undefined node 99"],
        "Element: 1",
    ),
    (
        "label the node lacks",
        _sub(B, "  8. #Values=1\n   Value labels: value", "  8. #Values=1\n   Value labels: d/ds1", 3),
        ["element 1 reads d/ds1 version 1 of node 8", "does not carry"],
        "Element: 1",
    ),
    (
        "position not a node value",
        _sub(
            B, "  8. #Values=1\n   Value labels: value", "  8+7. #Values=1\n   Value labels: value+value", 3
        ),
        ["element 1, local corner 8", "position is not exactly one node's value"],
        "Element: 1",
    ),
    (
        "template before definition",
        _sub(B, "Element template: element1", "Element template: element9"),
        ["element template 'element9' is used before it is defined"],
        "element9",
    ),
    ("unknown line", _sub(B, "Element: 1", "Cell: 1"), ["unexpected line 'Cell: 1'"], "Cell: 1"),
    (
        "components differ",
        _sub(B, "  8. #Values=1\n   Value labels: value", "  8. #Values=1\n   Value labels: zero"),
        ["x, y and z components use different", "element template element1"],
        None,
    ),
    ("too few node numbers", _sub(B, NODES_8, " 1 2 3 4 5 6 7"), ["8 numbers", "element 1"], None),
    (
        "scale factor index beyond the set",
        _sub(B, "#Scale factor sets=0", "#Scale factor sets=1\n  s1, #Scale factors=1")
        .replace("   Value labels: value\n", "   Value labels: value\n   Scale factor indices: 0\n")
        .replace(
            "  #Nodes=8\n  1. #Values=1\n   Value labels: value\n   Scale factor indices: 0",
            "  #Nodes=8\n  1. #Values=1\n   Value labels: value\n   Scale factor indices: 0",
            1,
        )
        .replace(
            " x. l.Lagrange*l.Lagrange*l.Lagrange, no modify, standard node based.",
            " x. l.Lagrange*l.Lagrange*l.Lagrange, no modify, standard node based. scale factor set=s2",
        ),
        ["scale factor set 's2' is not one of the template's sets"],
        "scale factor set=s2",
    ),
    (
        "old cmgui file",
        "Group name: heart\n#Fields=1\n1) coordinates, coordinate, rectangular cartesian, #Components=3\n"
        " x.  Value index= 1, #Derivatives= 0\n",
        ["old cmgui EX file", "Region.writeFile"],
        "#Fields",
    ),
    (
        "node data count",
        _sub(B, "Node: 2\n", "Node: 2\n 7.0\n"),
        ["node 2", "need 3 values, found 4"],
        "Node: 2",
    ),
]


@pytest.mark.parametrize("what,text,words,line_has", CORPUS, ids=[c[0] for c in CORPUS])
def test_each_unsupported_construct_is_named_in_words(what, text, words, line_has):
    with pytest.raises(DocumentError) as info:
        import_ex(text)
    err = info.value
    m = re.fullmatch(r"line (\d+)", err.path)
    assert m, err.path
    for w in words:
        assert w in err.message, (what, err.message)
    # a sentence, not a pattern: no regex syntax leaks into the message
    assert not re.search(r"\\[.(\[dsS]|\(\.\*\)|\\\(", err.message), err.message
    if line_has is not None:  # the line named is the offending one (or the element/node it belongs to)
        n = int(m.group(1))
        assert 1 <= n <= len(text.splitlines())
        assert line_has in text.splitlines()[n - 1], (what, n, text.splitlines()[n - 1])


def test_the_coordinate_field_is_chosen_by_name_and_others_are_skipped():
    """Two coordinate fields (as scaffoldfitter writes 'fitted coordinates' beside 'coordinates'):
    'coordinates' by default, the other when asked for; the other is noted, not an error."""
    second = "2) fitted coordinates, coordinate, rectangular cartesian, real, #Components=3"
    lines = B.splitlines()
    out = []
    i = 0
    while i < len(lines):
        line = lines[i]
        out.append("#Fields=2" if line == "#Fields=1" else line)
        if line == " z. #Values=1 (value)":  # the node field header gets the second field
            out += [second] + [f" {c}. #Values=1 (value)" for c in "xyz"]
        if line.startswith("Node: "):  # the node's values: X, then 2 X
            vals = [float(v) for v in lines[i + 1 : i + 4]]
            out += lines[i + 1 : i + 4] + [f" {2 * v:.15e}" for v in vals]
            i += 3
        i += 1
    text = "\n".join(out) + "\n"
    tmpl = text[text.index(" x. l.Lagrange") : text.index("Element template: element1")]
    text = text.replace("Element template: element1", second + "\n" + tmpl + "Element template: element1")
    doc, report = import_ex(text)
    assert report.coordinate_field == "coordinates"
    assert any("fitted coordinates" in n for n in report.notes)
    fitted, rep2 = import_ex(text, field="fitted coordinates")
    assert rep2.coordinate_field == "fitted coordinates"
    assert np.allclose(fitted.node_positions, 2 * doc.node_positions, rtol=0, atol=1e-14)
    with pytest.raises(DocumentError, match="coordinate field 'geometry' asked for"):
        import_ex(text, field="geometry")
