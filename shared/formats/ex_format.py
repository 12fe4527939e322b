"""OpenCMISS-Zinc / cmgui EX text format (``.exf``, EX Version 2) for tricubic-Hermite meshes.

``../shared/docs/hermite-subdivision.md`` §1.3 (nodal DOFs and scale factors), §1.2 ("convert
only at I/O, by name") and §5 T20 (round trip, derivative labels checked by name). Own code,
written to the documented EX conventions (cmgui EX format guide; zinc's value labels); numpy
and stdlib only, because ``shared/`` also runs inside Blender.

What is written (one file, nodes then elements, one region ``/``):

* a nodeset ``nodes`` with one field ``coordinates`` (rectangular cartesian, 3 components,
  x/y/z), 8 values per component per node in the order of the header's value labels;
* a 3D mesh ``mesh3d`` of ``line*line*line`` elements with the basis
  ``c.Hermite*c.Hermite*c.Hermite``, "standard node based" with one scale-factor set of 64
  per element: element value (local node n, slot k) = node parameter of the template's label
  for (n, k) times scale factor ``8 n + k + 1``. The label may differ from the slot (a node
  whose s1 runs along the element's xi2) and the scale factor carries the sign and the product
  of arc-length scale factors, so each distinct label pattern gets its own element header.

Derivative labels are mapped by NAME, never by position: project label (``x``, ``d1`` ...) ↔
zinc value label (``VALUE``, ``D_DS1`` ...) ↔ EX text (``value``, ``d/ds1`` ...), see
:data:`LABELS`; a file may list them in any order.

The subset, stated honestly: only ordinary nodes (every element value is exactly one node
parameter times one scale factor). Meshes with extraordinary or collapsed nodes (ensemble
parameters ``g1..g3``, an element value combining several parameters), with more than one
version of a derivative, or with a node lacking one of the 8 labels are refused with a
:class:`~shared.documents.errors.DocumentError` naming the element/node. Sets, cavities, node fields and
metadata are not carried (EX groups are not written). Reading is :mod:`shared.formats.ex_reader`'s
general importer (zinc 4.x / scaffoldmaker files: fewer labels, ``zero``, general scale factors,
versions, mixed Hermite-Lagrange bases, groups), of which this writer's output is a special
case. Checked against zinc (``cmlibs.zinc`` 4.2.1, an optional test): it reads the written file
with the same node parameters by value label and the same geometry, and its rewrite reads back
here exactly.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..documents.mesh_document import PARAMETER_LABELS, MeshDocument
from .ex_reader import import_ex

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

#: (project label, zinc Node.VALUE_LABEL_* name, EX text label), in binary slot order (§1.2)
LABELS = (
    ("x", "VALUE", "value"),
    ("d1", "D_DS1", "d/ds1"),
    ("d2", "D_DS2", "d/ds2"),
    ("d12", "D2_DS1DS2", "d2/ds1ds2"),
    ("d3", "D_DS3", "d/ds3"),
    ("d13", "D2_DS1DS3", "d2/ds1ds3"),
    ("d23", "D2_DS2DS3", "d2/ds2ds3"),
    ("d123", "D3_DS1DS2DS3", "d3/ds1ds2ds3"),
)
EX_OF = {p: ex for p, _, ex in LABELS}
PROJECT_OF_EX = {ex: p for p, _, ex in LABELS}
ZINC_OF = {p: z for p, z, _ in LABELS}
BASIS = "c.Hermite*c.Hermite*c.Hermite"
COMPONENTS = ("x", "y", "z")


def _fmt(v: float) -> str:
    return repr(float(v))  # shortest round-tripping decimal: re-import is exact


def _element_table(doc: MeshDocument) -> tuple[IntArray, FloatArray]:
    """Per element, local node and slot: the parameter and its scale factor, (E, 8, 8) each."""
    E = doc.n_elements
    em = doc.element_map
    nz = em.weights != 0.0
    rows, params, w = em.rows[nz], em.params[nz], em.weights[nz]
    count = np.bincount(rows, minlength=64 * E)
    if np.any(count > 1):
        r = int(np.flatnonzero(count > 1)[0])
        raise DocumentError(
            f"element_map (element {r // 64}, local node {r % 64 // 8}, slot {r % 8})",
            "this element value combines several parameters (an extraordinary or collapsed "
            "node's ensemble map); the EX subset written here supports only ordinary nodes",
        )
    if np.any(count == 0):
        r = int(np.flatnonzero(count == 0)[0])
        raise DocumentError(
            f"element_map (element {r // 64}, local node {r % 64 // 8}, slot {r % 8})",
            "this element value has no parameter; EX 'standard node based' needs one",
        )
    param = np.empty(64 * E, dtype=np.int64)
    scale = np.empty(64 * E)
    param[rows], scale[rows] = params, w
    param, scale = param.reshape(E, 8, 8), scale.reshape(E, 8, 8)
    owner = doc.parameter_node[param]
    bad = owner != doc.elements[:, :, None]
    if bad.any():
        e, n, k = (int(i[0]) for i in np.nonzero(bad))
        raise DocumentError(
            f"element_map (element {e}, local node {n}, slot {k})",
            f"maps a parameter of node {int(owner[e, n, k])}, not of the element's node "
            f"{int(doc.elements[e, n])}",
        )
    return param, scale


def write_ex(doc: MeshDocument, region: str = "/") -> str:
    """The mesh as EX text (see the module docstring).

    Raises
    ------
    DocumentError
        For what the subset does not cover (extraordinary/collapsed nodes, versions, missing labels).
    """
    lab = doc.parameter_label
    if np.any(lab >= len(LABELS)):
        p = int(np.flatnonzero(lab >= len(LABELS))[0])
        name = PARAMETER_LABELS[lab[p]]
        raise DocumentError(
            f"parameter_label[{p}]",
            f"node {int(doc.parameter_node[p])} has ensemble parameter {name!r} "
            "(extraordinary or collapsed node): not in the EX subset",
        )
    if np.any(doc.parameter_version != 0):
        p = int(np.flatnonzero(doc.parameter_version != 0)[0])
        raise DocumentError(
            f"parameter_version[{p}]",
            f"node {int(doc.parameter_node[p])} has a second version of a derivative: "
            "versions are not in the EX subset written here",
        )
    table = np.full((doc.n_nodes, 8), -1, dtype=np.int64)
    table[doc.parameter_node, lab] = np.arange(lab.size)
    used = np.unique(doc.elements)
    missing = table[used] < 0
    if missing.any():
        i, k = (int(a[0]) for a in np.nonzero(missing))
        raise DocumentError(
            f"nodes[{int(used[i])}]", f"has no {LABELS[k][0]!r} parameter; EX nodes here carry all 8"
        )
    param, scale = _element_table(doc)
    slot_label = lab[param]  # (E, 8, 8) project label code of each element value

    header = f"({','.join(ex for _, _, ex in LABELS)})"
    out = [
        "EX Version: 2",
        f"Region: {region}",
        "!#nodeset nodes",
        "Shape. Dimension=0",
        "#Fields=1",
        "1) coordinates, coordinate, rectangular cartesian, real, #Components=3",
    ]
    out += [f" {c}. #Values=8 {header}" for c in COMPONENTS]
    P = doc.parameters
    for node in used.tolist():
        out.append(f"Node: {node + 1}")
        vals = P[table[node]]  # (8, 3) in binary label order
        out += [" " + " ".join(_fmt(v) for v in vals[:, c]) for c in range(3)]
    out += ["!#mesh mesh3d, dimension=3, nodeset=nodes"]
    patterns, which = np.unique(slot_label.reshape(doc.n_elements, 64), axis=0, return_inverse=True)
    which = np.asarray(which).reshape(-1)
    for t in range(patterns.shape[0]):
        pat = patterns[t].reshape(8, 8)
        out += [
            "Shape. Dimension=3, line*line*line",
            "#Scale factor sets=1",
            f" {BASIS}, #Scale factors=64",
            "#Nodes=8",
            "#Fields=1",
            "1) coordinates, coordinate, rectangular cartesian, real, #Components=3",
        ]
        for c in COMPONENTS:
            out += [f" {c}. {BASIS}, no modify, standard node based. scale factor set={BASIS}", "  #Nodes=8"]
            for n in range(8):
                out += [
                    f"  {n + 1}. #Values=8",
                    "   Value labels: " + " ".join(LABELS[k][2] for k in pat[n]),
                    "   Scale factor indices: " + " ".join(str(8 * n + k + 1) for k in range(8)),
                ]
        for e in np.flatnonzero(which == t).tolist():
            out += [
                f"Element: {e + 1}",
                " Nodes:",
                " " + " ".join(str(v + 1) for v in doc.elements[e].tolist()),
                " Scale factors:",
            ]
            s = scale[e].reshape(-1)
            out += [" " + " ".join(_fmt(v) for v in s[i : i + 8]) for i in range(0, 64, 8)]
    return "\n".join(out) + "\n"


def read_ex(text: str) -> MeshDocument:
    """A :class:`MeshDocument` from EX text: this module's own output, zinc's rewrite of it, and
    the general zinc 4.x / scaffoldmaker files that :func:`shared.formats.ex_reader.import_ex` reads
    (which also returns a report: elements per basis, what was left out)."""
    return import_ex(text)[0]
