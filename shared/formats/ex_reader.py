"""Import of EX files (``.exf``/``.ex``, Version 2 and 3) as cmlibs-zinc 4.x writes them.

Own code, written to the EX text conventions zinc uses (its writer's output, inspected on
scaffoldmaker meshes; ``../shared/docs/verification-benchmarks.md`` §5 lists what those meshes
contain) and to ``../shared/docs/hermite-subdivision.md`` §1 (basis, derivative labels, scale
factors, versions). numpy and stdlib only (``shared/`` runs inside Blender).

What is read, and how it becomes a :class:`~shared.documents.mesh_document.MeshDocument`:

* **Nodes** of the ``nodes`` nodeset carrying the coordinate field (a rectangular cartesian
  field of 3 components; ``coordinates`` if several): any subset of the value labels
  ``value, d/ds1 ... d3/ds1ds2ds3``, each with any number of versions (``d/ds1(2)``). Each
  (node, label, version) becomes one global parameter (version ``k`` in EX is ``k - 1`` here).
  Nodes without the field (scaffoldmaker's marker nodes) and nodes no 3-D element uses are
  left out, with a note.
* **3-D elements** (shape ``line*line*line``) whose coordinate field is "standard node based"
  on a tensor basis of ``c.Hermite`` and ``l.Lagrange`` factors. Each basis function is a sum
  of terms "node parameter (local node, label, version) times a product of scale factors"
  (zinc's general element field template: ``zero`` for no term, ``d/ds1+d/ds2`` for two,
  ``2*3`` for a product of scale factors, any scale-factor sets and identifiers such as
  ``global_general`` and ``node_general``; the values are read per element). A Lagrange-linear
  direction is mapped EXACTLY into the tricubic space: along it the function is linear, and a
  linear function is the cubic Hermite one whose two end derivatives equal the difference of
  the end values, so a derivative slot in that direction is (term list at the far corner) minus
  (term list at the near corner). Hence an element value may read parameters of another node of
  the element; the document allows that (``shared.documents.mesh_document``). zinc's tricubic
  ``c.HermiteSerendipity`` (value and first derivatives only, alone or with an ``l.Lagrange``
  direction) is not "tricubic Hermite with zero cross derivatives": its functions lie in the
  tricubic space with corner cross derivatives given by mixed differences
  (:func:`shared.formats.ex_basis.tricubic_terms`), which is how it is mapped, exactly.
* **Faces**: 2-D elements named in a 3-D element's ``Faces:`` list become (element, local face)
  pairs (zinc's face order xi1=0, xi1=1, xi2=0, ... equals ours, ``2 * axis + side``).
* **Groups** become sets of the same name: their nodes a node set, their 3-D elements an
  element set, their 2-D elements a face set (each 2-D element as every (3-D element, face) it
  bounds). 2-D elements that bound no 3-D element and 1-D elements are skipped with a note.

Everything else is refused with a :class:`~shared.documents.errors.DocumentError` whose path is the line
number and whose message names, in words, the construct and the element / node / field.

The reader is a table (:data:`LINE_HANDLERS`): each line that starts a construct goes, with the
scan's state (:class:`Scan`), to the handler of the first pattern it matches. The pieces live
beside this module: the line reader (:mod:`.ex_lines`), the node and element headers
(:mod:`.ex_headers`), the bases (:mod:`.ex_basis`), the report (:mod:`.ex_report`) and the
document's assembly (:mod:`.ex_build`).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..documents.mesh_document import MeshDocument
from .ex_build import build_document
from .ex_headers import ElementTemplate, NodeField, element_header, node_header, parse_label
from .ex_lines import KEYWORD, RANGE, LineReader, ranges
from .ex_report import ImportReport

__all__ = ["LINE_HANDLERS", "ImportReport", "Scan", "import_ex"]

N_FACES = {"line": 2, "line*line": 4, "line*line*line": 6}


@dataclass
class Scan:
    """What the scan of an EX file has read so far (the state the line handlers share).

    ``nodes`` maps an EX node id to (project label, 0-based version) -> value (3,); ``elems`` per
    dimension the elements as ``(id, template, nodes, scale factors, faces, line)``; ``groups`` a
    group name to its member ids (``"nodes"``, and ``"1"``/``"2"``/``"3"`` per element dimension).
    """

    r: LineReader
    node_templates: dict[str, list[NodeField]] = field(default_factory=dict)
    el_templates: dict[tuple[int, str], ElementTemplate] = field(default_factory=dict)
    nodes: dict[int, dict[tuple[str, int], np.ndarray]] = field(default_factory=dict)
    node_line: dict[int, int] = field(default_factory=dict)
    elems: dict[int, list] = field(default_factory=lambda: {1: [], 2: [], 3: []})
    groups: dict[str, dict[str, list[int]]] = field(default_factory=dict)
    nodeset: str | None = None
    mesh_dim: int = 0
    cur_nt: list[NodeField] | None = None
    cur_et: ElementTemplate | None = None
    group: str | None = None
    region_seen: bool = False
    skipped_nodes: int = 0


# A handler gets the scan, the match of its pattern and the 0-based index of the matched line (the
# reader's cursor is already on the next line); its errors name ``start + 1``, the line's number.
Handler = Callable[[Scan, "re.Match[str]", int], None]


def _version(s: Scan, m: re.Match[str], start: int) -> None:
    rep = s.r.report
    rep.ex_version = int(m.group(1))
    if rep.ex_version not in (2, 3):
        raise s.r.error(
            f"EX Version {rep.ex_version}: only Versions 2 and 3 (what zinc 4 writes) are read",
            start + 1,
        )


def _region(s: Scan, m: re.Match[str], start: int) -> None:
    rep = s.r.report
    if s.region_seen and m.group(1) != rep.region:
        raise s.r.error(
            f"a second region {m.group(1)!r} (after {rep.region!r}): child regions are not "
            "imported; write the region holding the mesh on its own",
            start + 1,
        )
    s.region_seen, rep.region = True, m.group(1)


def _group_name(s: Scan, m: re.Match[str], start: int) -> None:
    s.group = m.group(1).strip()
    s.groups.setdefault(s.group, {"nodes": [], "1": [], "2": [], "3": []})


def _nodeset(s: Scan, m: re.Match[str], start: int) -> None:
    s.nodeset, s.mesh_dim, s.cur_nt = m.group(1), 0, None
    if s.nodeset != "nodes" and s.group is None:
        s.r.report.notes.append(f"nodeset {s.nodeset!r} (line {start + 1}) skipped: only 'nodes' is imported")


def _mesh(s: Scan, m: re.Match[str], start: int) -> None:
    s.mesh_dim, s.nodeset, s.cur_et = int(m.group(1)), None, None
    if s.mesh_dim not in (1, 2, 3):
        raise s.r.error(f"a mesh of dimension {s.mesh_dim}", start + 1)


def _define_node_template(s: Scan, m: re.Match[str], start: int) -> None:
    s.r.expect(r"Shape\.\s*Dimension=0", "'Shape. Dimension=0'")
    s.node_templates[m.group(1)] = s.cur_nt = node_header(s.r, m.group(1))


def _node_template(s: Scan, m: re.Match[str], start: int) -> None:
    if m.group(1) not in s.node_templates:
        raise s.r.error(f"node template {m.group(1)!r} is used before it is defined", start + 1)
    s.cur_nt = s.node_templates[m.group(1)]


def _node_shape(s: Scan, m: re.Match[str], start: int) -> None:
    s.cur_nt = node_header(s.r, f"at line {start + 1}")


def _node(s: Scan, m: re.Match[str], start: int) -> None:
    r, nid = s.r, int(m.group(1))
    if s.group is not None and s.cur_nt is None:
        s.groups[s.group]["nodes"].append(nid)
        return
    if s.cur_nt is None:
        raise r.error(f"node {nid} comes before any node field header", start + 1)
    need = sum(f.n_tokens() for f in s.cur_nt)
    toks = r.data_tokens(need)
    if len(toks) == need and (nl := r.peek()) is not None and not KEYWORD.match(nl):
        toks += r.data_tokens(10**9)  # more data than the fields take: counted for the message
    if len(toks) != need:
        raise r.error(f"node {nid}: its fields need {need} values, found {len(toks)}", start + 1)
    if s.group is not None:
        s.groups[s.group]["nodes"].append(nid)
    if s.nodeset != "nodes":
        return
    pos = 0
    got = False
    for f in s.cur_nt:
        n = f.n_tokens()
        if f.coordinate:
            s.nodes[nid] = _node_parameters(r, f, toks[pos : pos + n], nid, start)
            s.node_line[nid], got = start + 1, True
        pos += n
    if not got:
        s.skipped_nodes += 1


def _node_parameters(
    r: LineReader, f: NodeField, toks: list[str], nid: int, start: int
) -> dict[tuple[str, int], np.ndarray]:
    """(project label, 0-based version) -> value (3,) of node ``nid``'s coordinate field ``f``."""
    if [c for c in f.components] != [f.components[0]] * 3:
        raise r.error(
            f"node {nid}, field {f.name!r}: x, y and z carry different value labels; "
            "the document needs one parameter set per node for all three",
            start + 1,
        )
    vals = np.array([float(t) for t in toks]).reshape(3, -1)
    params: dict[tuple[str, int], np.ndarray] = {}
    col = 0
    for lab, nv in f.components[0]:
        p, _ = parse_label(lab, r, f"node {nid}, field {f.name!r}")
        for v in range(nv):
            params[(p, v)] = vals[:, col]
            col += 1
    if ("x", 1) in params:
        raise r.error(
            f"node {nid}: the value has several versions; positions must be continuous (one value per node)",
            start + 1,
        )
    if ("x", 0) not in params:
        raise r.error(f"node {nid}: field {f.name!r} has no 'value'", start + 1)
    return params


def _define_element_template(s: Scan, m: re.Match[str], start: int) -> None:
    sm = s.r.expect(r"Shape\.\s*Dimension=(\d+),\s*(\S+)", "'Shape. Dimension=d, shape'")
    s.el_templates[(s.mesh_dim, m.group(1))] = s.cur_et = element_header(
        s.r, int(sm.group(1)), sm.group(2), m.group(1), start + 1
    )


def _element_template(s: Scan, m: re.Match[str], start: int) -> None:
    if (s.mesh_dim, m.group(1)) not in s.el_templates:
        raise s.r.error(f"element template {m.group(1)!r} is used before it is defined", start + 1)
    s.cur_et = s.el_templates[(s.mesh_dim, m.group(1))]


def _element_shape(s: Scan, m: re.Match[str], start: int) -> None:
    d = int(m.group(1))
    s.mesh_dim = s.mesh_dim or d
    s.cur_et = element_header(s.r, d, m.group(2), f"at line {start + 1}", start + 1)


def _element(s: Scan, m: re.Match[str], start: int) -> None:
    r, eid, et = s.r, int(m.group(1)), s.cur_et
    if s.group is not None and (et is None or (r.peek() or "").startswith("Element")):
        s.groups[s.group][str(s.mesh_dim)].append(eid)
        return
    if et is None:
        raise r.error(f"element {eid} comes before any element template", start + 1)
    faces = None
    if (r.peek() or "") == "Faces:":
        r.i += 1
        faces = r.numbers(N_FACES.get(et.shape, 0), int, f"the faces of element {eid}")
    enodes = sfs = None
    if et.n_nodes:
        r.expect(r"Nodes:", f"'Nodes:' of element {eid}")
        enodes = r.numbers(et.n_nodes, int, f"the nodes of element {eid}")
    if et.n_scale_factors:
        r.expect(r"Scale factors:", f"'Scale factors:' of element {eid}")
        sfs = r.numbers(et.n_scale_factors, float, f"the scale factors of element {eid}")
    if s.group is not None:
        s.groups[s.group][str(et.dim)].append(eid)
    if et.dim in s.elems:
        s.elems[et.dim].append((eid, et, enodes, sfs, faces, start + 1))


def _id_group(s: Scan, m: re.Match[str], start: int) -> None:
    r, line = s.r, m.group(0)
    ids: list[int] = []
    while (nl := r.peek()) is not None and RANGE.match(nl):
        ids += ranges(nl)
        r.i += 1
    if s.group is None:
        raise r.error(f"{line!r} outside any 'Group name:'", start + 1)
    s.groups[s.group]["nodes" if line == "Node group:" else str(s.mesh_dim)] += ids


def _old_field_header(s: Scan, m: re.Match[str], start: int) -> None:
    raise s.r.error(
        "a field header outside any node or element template: this is an old cmgui EX file "
        "(fields declared right after 'Group name:', no 'Shape.' line); only EX Version 2/3 as "
        "zinc 4 writes it is read: read it with zinc and write it again (Region.writeFile)",
        start + 1,
    )


#: The line handlers, tried in order on each line that starts a construct (``fullmatch``, the
#: first match wins: ``Shape. Dimension=0``, a node header, comes before the element shape line).
LINE_HANDLERS: tuple[tuple[re.Pattern[str], Handler], ...] = (
    (re.compile(r"EX Version:\s*(\d+)"), _version),
    (re.compile(r"Region:\s*(\S+)"), _region),
    (re.compile(r"Group name:\s*(.+)"), _group_name),
    (re.compile(r"!#nodeset\s+(\S+)"), _nodeset),
    (re.compile(r"!#mesh\s+\S+,\s*dimension=(\d+).*"), _mesh),
    (re.compile(r"Define node template:\s*(\S+)"), _define_node_template),
    (re.compile(r"Node template:\s*(\S+)"), _node_template),
    (re.compile(r"Shape\.\s*Dimension=0"), _node_shape),
    (re.compile(r"Node:\s*(\d+)"), _node),
    (re.compile(r"Define element template:\s*(\S+)"), _define_element_template),
    (re.compile(r"Element template:\s*(\S+)"), _element_template),
    (re.compile(r"Shape\.\s*Dimension=(\d+),\s*(\S+)"), _element_shape),
    (re.compile(r"Element:\s*(\d+)(?:\s+0\s+0)?"), _element),
    (re.compile(r"Node group:|Element group:"), _id_group),
    (re.compile(r"#Fields=.*", re.DOTALL), _old_field_header),
)


def import_ex(text: str, source: str = "EX", field: str | None = None) -> tuple[MeshDocument, ImportReport]:
    """Read EX text into a mesh document; see the module docstring for what is read.

    Parameters
    ----------
    text : str
        The EX file's content.
    source : str
        Provenance for the document's metadata.
    field : str, optional
        The coordinate field to import (default ``coordinates``, else the first coordinate field;
        others, e.g. scaffoldfitter's ``fitted coordinates``, are skipped with a note).

    Returns
    -------
    (MeshDocument, ImportReport)

    Raises
    ------
    DocumentError
        Path ``line N``; the message names the unsupported construct and where it is.
    """
    s = Scan(LineReader(text, field))
    r = s.r
    while (line := r.peek()) is not None:
        start = r.i
        r.i += 1
        for pattern, handle in LINE_HANDLERS:
            if m := pattern.fullmatch(line):
                handle(s, m, start)
                break
        else:
            raise r.error(
                f"unexpected line {line!r}: not part of the EX format read here (nodes, node and "
                "element templates, elements, groups)",
                start + 1,
            )
    if r.field is not None and not s.nodes:
        raise r.error(f"no node carries the coordinate field {r.field!r} asked for", len(r.lines))
    if r.others:
        r.report.notes.append(
            f"other coordinate field(s) {sorted(r.others)} not imported (only {r.chosen!r})"
        )
    coord_names = [r.chosen] if r.chosen else []
    return build_document(r, s.nodes, s.node_line, s.elems, s.groups, s.skipped_nodes, coord_names, source)
