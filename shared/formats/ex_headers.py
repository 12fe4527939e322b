"""EX node and element field headers: the templates of nodes and elements (``#Fields=`` blocks).

A node template lists each field's components with their value labels and versions; an element
template lists its scale-factor sets and, per field component, the basis and the terms of each basis
function. Both are parsed from a :class:`~shared.formats.ex_lines.LineReader` at its cursor.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from .ex_basis import EX_LABELS, Term, basis_kinds, n_functions
from .ex_lines import LineReader


@dataclass
class NodeField:
    name: str
    kind: str  # real / integer / string / element_xi
    #: per component: (ex label, n_versions) in the header's order
    components: list[list[tuple[str, int]]]
    host_dim: int = 0
    coordinate: bool = False

    def n_tokens(self) -> int:
        per_value = {"string": 1, "element_xi": 1 + self.host_dim}.get(self.kind, 1)
        return per_value * sum(v for comp in self.components for _, v in comp)


@dataclass
class ElementTemplate:
    dim: int
    shape: str
    n_nodes: int
    n_scale_factors: int
    line: int  # where it was defined
    coord_basis: str | None = None  # None: the coordinate field is not defined on it
    #: per basis function (of the element's own basis), its terms (coordinate field)
    functions: list[list[Term]] | None = None


def parse_label(name: str, r: LineReader, where: str) -> tuple[str, int]:
    """(project label, 0-based version) of an EX label such as ``d/ds1(2)``."""
    m = re.fullmatch(r"([^()]+)(?:\((\d+)\))?", name)
    if m is None or m.group(1) not in EX_LABELS:
        raise r.error(
            f"{where}: value label {name!r} is not one of the tricubic-Hermite labels "
            f"{list(EX_LABELS)} (optionally with a version, e.g. 'd/ds1(2)')"
        )
    return EX_LABELS[m.group(1)], int(m.group(2) or 1) - 1


def _field_header(r: LineReader, where: str) -> tuple[str, str, str, str, int, str]:
    line = r.next(f"a field header in {where}")
    m = re.fullmatch(r"\d+\)\s*([^,]+),\s*(.*)#Components=(\d+)(.*)", line)
    if m is None:
        raise r.error(
            f"expected a field header like '1) coordinates, coordinate, rectangular cartesian, "
            f"real, #Components=3' in {where}, found {line!r}"
        )
    name = m.group(1).strip()
    words = [w.strip() for w in m.group(2).split(",") if w.strip()]
    ftype = words[0] if words else ""
    vtype = words[-1] if len(words) >= 2 else "real"
    csys = words[1] if len(words) >= 3 else ""
    return name, ftype, csys, vtype, int(m.group(3)), m.group(4)


def _is_coordinate(ftype: str, csys: str, vtype: str, ncomp: int) -> bool:
    return ftype == "coordinate" and vtype == "real" and ncomp == 3 and csys in ("rectangular cartesian", "")


def node_header(r: LineReader, template: str) -> list[NodeField]:
    start0 = r.i
    n = int(r.expect(r"#Fields=(\d+)", f"'#Fields=' in node template {template}").group(1))
    fields = []
    heads = []
    for _ in range(n):
        heads.append(_field_header(r, f"node template {template}"))
        while (nl := r.peek()) is not None and re.fullmatch(r".+?\.\s*#Values=.*", nl):
            r.i += 1  # its component lines: read below once the imported field is known
    r.choose([h[0] for h in heads if h[1] == "coordinate"])
    r.i = start0
    r.expect(r"#Fields=(\d+)", "'#Fields='")
    for _ in range(n):
        name, ftype, csys, vtype, ncomp, rest = _field_header(r, f"node template {template}")
        coord = ftype == "coordinate" and name == r.chosen
        if ftype != "coordinate" and not name.startswith("marker"):
            r.other_fields.add(name)
        if coord and not _is_coordinate(ftype, csys, vtype, ncomp):
            raise r.error(
                f"node template {template}: coordinate field {name!r} is {csys or 'untyped'} {vtype} "
                f"with {ncomp} components; only rectangular cartesian real fields of 3 components "
                "are imported (prolate spheroidal, cylindrical etc. are not)"
            )
        host = re.search(r"host mesh dimension=(\d+)", rest)
        comps = []
        for _c in range(ncomp):
            line = r.next(f"a component of field {name!r}")
            m = re.fullmatch(r".+?\.\s*#Values=(\d+)\s*(?:\((.*)\))?", line)
            if m is None:
                raise r.error(
                    f"node template {template}, field {name!r}: expected a component line like "
                    f"'x. #Values=4 (value,d/ds1,d/ds2,d/ds3)', found {line!r} (the old "
                    "'Value index=, #Derivatives=' form of EX Version 1/2 is not read)"
                )
            labs = []
            for tok in [t for t in re.split(r"\s*,\s*", m.group(2) or "value") if t]:
                mm = re.fullmatch(r"([^()]+)(?:\((\d+)\))?", tok)
                labs.append((mm.group(1) if mm else tok, int(mm.group(2) or 1) if mm else 1))
            if sum(v for _, v in labs) != int(m.group(1)):
                raise r.error(
                    f"node template {template}, field {name!r}: #Values={m.group(1)} but the labels "
                    f"and versions {m.group(2)!r} give {sum(v for _, v in labs)}"
                )
            if coord:
                for lab, _v in labs:
                    parse_label(lab, r, f"node template {template}, field {name!r}")
            comps.append(labs)
        fields.append(NodeField(name, vtype, comps, int(host.group(1)) if host else 0, coord))
    return fields


def element_header(r: LineReader, dim: int, shape: str, template: str, start: int) -> ElementTemplate:
    ns = int(
        r.expect(r"#Scale factor sets=(\d+)", f"'#Scale factor sets=' in element template {template}").group(
            1
        )
    )
    offsets: dict[str, int] = {}
    total = 0
    for _ in range(ns):
        m = r.expect(
            r"(.+?),\s*#Scale factors=(\d+).*", f"a scale factor set line in element template {template}"
        )
        offsets[m.group(1).strip()] = total
        total += int(m.group(2))
    n_nodes = int(r.expect(r"#Nodes=(\d+)", f"'#Nodes=' in element template {template}").group(1))
    nf = int(r.expect(r"#Fields=(\d+)", f"'#Fields=' in element template {template}").group(1))
    t = ElementTemplate(dim, shape, n_nodes, total, start + 1)
    for _ in range(nf):
        name, ftype, csys, vtype, ncomp, _rest = _field_header(r, f"element template {template}")
        per_comp = []
        bases = []
        for _c in range(ncomp):
            line = r.next(f"a component of field {name!r}")
            cm = re.fullmatch(r"(.+?)\.\s+([^,]+),\s*([^,]+),\s*(.*?)\.?(?:\s*scale factor set=(\S+))?", line)
            if cm is None:
                raise r.error(
                    f"element template {template}, field {name!r}: cannot read component line {line!r}"
                )
            basis, mode, sfset = cm.group(2).strip(), cm.group(4).strip().rstrip("."), cm.group(5)
            bases.append(basis)
            if mode != "standard node based":
                raise r.error(
                    f"element template {template}, field {name!r}: the parameters are {mode!r}; only "
                    "'standard node based' fields are imported (grid/element based and constant "
                    "fields are not)"
                )
            if cm.group(3).strip() != "no modify":
                raise r.error(
                    f"element template {template}, field {name!r}: modify mode {cm.group(3).strip()!r} "
                    "(for angular coordinates) is not imported; only 'no modify'"
                )
            if sfset is not None and sfset not in offsets:
                raise r.error(
                    f"element template {template}, field {name!r}: scale factor set {sfset!r} is not "
                    f"one of the template's sets {list(offsets)}"
                )
            per_comp.append(_functions(r, basis, offsets.get(sfset or "", 0), template, name))
        if ftype == "coordinate":
            r.choose([name])
        is_coord = _is_coordinate(ftype, csys, vtype, ncomp) and name == r.chosen
        if ftype == "coordinate" and name == r.chosen and not is_coord:
            raise r.error(
                f"element template {template}: coordinate field {name!r} is {csys} {vtype} with "
                f"{ncomp} components; only rectangular cartesian real fields of 3 components are imported"
            )
        if is_coord and dim == 3:
            if len(set(bases)) != 1 or any(_key(p) != _key(per_comp[0]) for p in per_comp):
                raise r.error(
                    f"element template {template}, field {name!r}: the x, y and z components use "
                    "different bases or parameter maps; the document shares one map for all three"
                )
            t.coord_basis, t.functions = bases[0], per_comp[0]
    return t


def _key(funcs: list[list[Term]] | None) -> list:
    return [[(x.node, x.label, x.version, x.factors) for x in f] for f in funcs or []]


def _functions(r: LineReader, basis: str, sf0: int, template: str, fname: str) -> list[list[Term]] | None:
    """The basis functions' terms of one component (``#Nodes=`` then blocks of functions)."""
    r.expect(r"#Nodes=(\d+)", f"'#Nodes=' of field {fname!r}")
    kinds = basis_kinds(basis)
    known = kinds is not None
    out: list[list[Term]] = []
    want = n_functions(kinds) if kinds is not None else None
    while want is None or len(out) < want:
        line = r.peek() or ""
        m = re.fullmatch(r"(\d+(?:\+\d+)*)\.\s*#Values=(\d+)", line)
        if m is None:
            if want is None:
                break  # an unknown basis: its blocks are skipped; refused where an element uses it
            raise r.error(
                f"element template {template}, field {fname!r}: expected {want} basis functions for "
                f"basis {basis}, found {len(out)} before {line!r}"
            )
        r.i += 1
        nodes = [int(v) for v in m.group(1).split("+")]
        count = int(m.group(2))
        lab_line = r.next("'Value labels:'")
        if lab_line.startswith("Value indices:"):
            raise r.error(
                f"element template {template}, field {fname!r}: 'Value indices' (EX Version 1 style, "
                "parameters by position in the node) are not imported; zinc writes 'Value labels'"
            )
        ml = re.fullmatch(r"Value labels:(.*)", lab_line)
        if ml is None:
            raise r.error(
                f"element template {template}, field {fname!r}: expected 'Value labels:', found {lab_line!r}"
            )
        labels = ml.group(1).split()
        sfl = r.peek() or ""
        if sfl.startswith("Scale factor indices:"):
            r.i += 1
            sfs = sfl.split(":", 1)[1].split()
        else:
            sfs = ["0"] * count
        if len(labels) != count or len(sfs) != count:
            raise r.error(
                f"element template {template}, field {fname!r}: #Values={count} but {len(labels)} "
                f"labels and {len(sfs)} scale factor index groups"
            )
        for lab, sf in zip(labels, sfs, strict=True):
            if lab == "zero":
                out.append([])
                continue
            terms = lab.split("+")
            facs = sf.split("+")
            if facs == ["0"]:  # zinc writes a lone 0 for "no term is scaled"
                facs = ["0"] * len(nodes)
            if len(terms) != len(nodes) or len(facs) != len(nodes):
                raise r.error(
                    f"element template {template}, field {fname!r}: labels {lab!r} / scale factor "
                    f"indices {sf!r} do not have one term per node of {m.group(1)!r}"
                )
            fn = []
            for nd, tl, fc in zip(nodes, terms, facs, strict=True):
                p, v = parse_label(tl, r, f"element template {template}, field {fname!r}")
                idx = tuple(sf0 + int(k) - 1 for k in fc.split("*") if int(k) != 0)
                fn.append(Term(nd, p, v, idx))
            out.append(fn)
    return out if known else None
