"""Import of EX files (``.exf``/``.ex``, Version 2 and 3) as cmlibs-zinc 4.x writes them.

Own code, written to the EX text conventions zinc uses (its writer's output, inspected on
scaffoldmaker meshes; ``../shared/docs/verification-benchmarks.md`` §5 lists what those meshes
contain) and to ``../shared/docs/hermite-subdivision.md`` §1 (basis, derivative labels, scale
factors, versions). numpy and stdlib only (``shared/`` runs inside Blender).

What is read, and how it becomes a :class:`~shared.mesh_document.MeshDocument`:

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
  the element; the document allows that (``shared.mesh_document``). zinc's tricubic
  ``c.HermiteSerendipity`` (value and first derivatives only, alone or with an ``l.Lagrange``
  direction) is not "tricubic Hermite with zero cross derivatives": its functions lie in the
  tricubic space with corner cross derivatives given by mixed differences
  (:func:`_tricubic_terms`), which is how it is mapped, exactly.
* **Faces**: 2-D elements named in a 3-D element's ``Faces:`` list become (element, local face)
  pairs (zinc's face order xi1=0, xi1=1, xi2=0, ... equals ours, ``2 * axis + side``).
* **Groups** become sets of the same name: their nodes a node set, their 3-D elements an
  element set, their 2-D elements a face set (each 2-D element as every (3-D element, face) it
  bounds). 2-D elements that bound no 3-D element and 1-D elements are skipped with a note.

Everything else is refused with a :class:`~shared.errors.DocumentError` whose path is the line
number and whose message names, in words, the construct and the element / node / field.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass, field

import numpy as np

from .errors import DocumentError
from .local_to_global import ElementMap
from .mesh_document import LABEL_CODE, MeshDocument
from .subdivision.quality import scaled_jacobians

#: EX value label -> project label (binary slot order, §1.2)
EX_LABELS = {
    "value": "x",
    "d/ds1": "d1",
    "d/ds2": "d2",
    "d2/ds1ds2": "d12",
    "d/ds3": "d3",
    "d2/ds1ds3": "d13",
    "d2/ds2ds3": "d23",
    "d3/ds1ds2ds3": "d123",
}
EX_OF_PROJECT = {p: ex for ex, p in EX_LABELS.items()}
#: per-direction basis names this importer maps into the tricubic-Hermite space
HERMITE, LINEAR, SERENDIPITY = "c.Hermite", "l.Lagrange", "c.HermiteSerendipity"
_KEYWORD = re.compile(r"(Node:|Element:|Define |Node template:|Element template:|Group name:|!#|Shape\.|#)")
N_FACES = {"line": 2, "line*line": 4, "line*line*line": 6}


@dataclass
class ImportReport:
    """What the import did: elements per basis, what was left out and why, element quality.

    ``inverted`` lists the EX identifiers of elements whose det(dx/dxi) is <= 0 at one of the
    4 x 4 x 4 Gauss points (real scaffolds have a few); they are imported, not refused.
    """

    elements_per_basis: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    region: str = "/"
    coordinate_field: str = ""
    ex_version: int = 0
    n_nodes: int = 0
    n_elements: int = 0
    min_scaled_jacobian: float = float("nan")
    inverted: list[int] = field(default_factory=list)
    sets: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        return {
            "ex_version": self.ex_version,
            "region": self.region,
            "coordinate_field": self.coordinate_field,
            "nodes": self.n_nodes,
            "elements": self.n_elements,
            "elements_per_basis": dict(self.elements_per_basis),
            "sets": dict(self.sets),
            "min_scaled_jacobian": self.min_scaled_jacobian,
            "inverted_elements": list(self.inverted),
            "notes": list(self.notes),
        }

    def format_text(self) -> str:
        lines = [
            f"EX Version {self.ex_version}, region {self.region}, field {self.coordinate_field!r}:",
            f"  {self.n_nodes} nodes, {self.n_elements} 3-D elements",
        ]
        lines += [f"  {n:6d} elements  {b}" for b, n in sorted(self.elements_per_basis.items())]
        lines.append("  sets: " + ", ".join(f"{k} {v}" for k, v in self.sets.items()))
        lines.append(f"  min scaled Jacobian {self.min_scaled_jacobian:.4g}")
        if self.inverted:
            lines.append(
                f"  WARNING: {len(self.inverted)} element(s) with det(dx/dxi) <= 0 at a Gauss point "
                f"(EX ids {self.inverted[:20]}{' ...' if len(self.inverted) > 20 else ''})"
            )
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


# ----------------------------------------------------------------------------- parsed pieces
@dataclass
class _NodeField:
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
class _Term:
    node: int  # local node, 1-based
    label: str  # project label
    version: int  # 0-based
    factors: tuple[int, ...]  # 0-based indices into the element's concatenated scale factors


@dataclass
class _ElementTemplate:
    dim: int
    shape: str
    n_nodes: int
    n_scale_factors: int
    line: int  # where it was defined
    coord_basis: str | None = None  # None: the coordinate field is not defined on it
    #: per basis function (of the element's own basis), its terms (coordinate field)
    functions: list[list[_Term]] | None = None


_RANGE = re.compile(r"^[\d.,\s]+$")


class _Reader:
    def __init__(self, text: str, field: str | None = None) -> None:
        self.lines = text.splitlines()
        self.i = 0
        self.report = ImportReport()
        self.field = field  # the coordinate field asked for, or None: 'coordinates', else the first
        self.chosen: str | None = field
        self.others: set[str] = set()  # other coordinate fields seen (skipped)
        self.other_fields: set[str] = set()  # non-coordinate fields (fibres, markers ...), skipped

    def choose(self, names: list[str]) -> None:
        """Fix the imported coordinate field at the first template that has coordinate fields."""
        if self.chosen is None and names:
            self.chosen = "coordinates" if "coordinates" in names else names[0]
        self.others.update(n for n in names if n != self.chosen)

    # -- low level
    def error(self, msg: str, line: int | None = None) -> DocumentError:
        return DocumentError(f"line {self.i if line is None else line}", msg)

    def peek(self) -> str | None:
        while self.i < len(self.lines) and not self.lines[self.i].strip():
            self.i += 1
        return self.lines[self.i].strip() if self.i < len(self.lines) else None

    def next(self, what: str) -> str:
        line = self.peek()
        if line is None:
            raise self.error(f"the file ends where {what} was expected")
        self.i += 1
        return line

    def expect(self, pattern: str, what: str) -> re.Match[str]:
        line = self.next(what)
        m = re.fullmatch(pattern, line)
        if m is None:
            raise self.error(f"expected {what}, found {line!r}")
        return m

    def numbers(self, n: int, kind: type, what: str) -> list:
        vals: list = []
        while len(vals) < n:
            line = self.next(f"{n} numbers for {what}")
            try:
                vals += [kind(t) for t in line.split()]
            except ValueError as exc:
                raise self.error(f"{what}: expected {n} numbers, found {line!r}") from exc
        if len(vals) != n:
            raise self.error(f"{what}: expected {n} numbers, found {len(vals)}")
        return vals

    def data_tokens(self, need: int) -> list[str]:
        """``need`` tokens of the data lines that follow (numbers, quoted or bare strings)."""
        out: list[str] = []
        while len(out) < need and (line := self.peek()) is not None and not _KEYWORD.match(line):
            out += shlex.split(line) if '"' in line else line.split()
            self.i += 1
        return out


def _ranges(text: str) -> list[int]:
    out: list[int] = []
    for tok in re.split(r"[,\s]+", text.strip()):
        if not tok:
            continue
        if ".." in tok:
            a, b = tok.split("..")
            out += range(int(a), int(b) + 1)
        else:
            out.append(int(tok))
    return out


def _label(name: str, r: _Reader, where: str) -> tuple[str, int]:
    """(project label, 0-based version) of an EX label such as ``d/ds1(2)``."""
    m = re.fullmatch(r"([^()]+)(?:\((\d+)\))?", name)
    if m is None or m.group(1) not in EX_LABELS:
        raise r.error(
            f"{where}: value label {name!r} is not one of the tricubic-Hermite labels "
            f"{list(EX_LABELS)} (optionally with a version, e.g. 'd/ds1(2)')"
        )
    return EX_LABELS[m.group(1)], int(m.group(2) or 1) - 1


def _field_header(r: _Reader, where: str) -> tuple[str, str, str, str, int, str]:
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


# ----------------------------------------------------------------------------- nodes
def _node_header(r: _Reader, template: str) -> list[_NodeField]:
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
                    _label(lab, r, f"node template {template}, field {name!r}")
            comps.append(labs)
        fields.append(_NodeField(name, vtype, comps, int(host.group(1)) if host else 0, coord))
    return fields


# ----------------------------------------------------------------------------- elements
def _basis_factors(basis: str) -> list[str]:
    return basis.split("*")


def basis_kinds(basis: str) -> list[str] | None:
    """Per direction ``H`` (c.Hermite), ``L`` (l.Lagrange) or ``S`` (c.HermiteSerendipity), or
    None for a basis not mapped here: other factors (quadratic/cubic Lagrange, simplex), a
    serendipity group mixed with tensor Hermite directions, or a serendipity link list (the
    ``(2;3)`` on the group's first factor) that does not name exactly the other S directions."""
    facs = _basis_factors(basis)
    if len(facs) != 3:
        return None
    kinds = [{HERMITE: "H", LINEAR: "L", SERENDIPITY: "S"}.get(f.split("(")[0]) for f in facs]
    if None in kinds:
        return None
    ser = [j for j in range(3) if kinds[j] == "S"]
    if ser:
        link = re.search(r"\(([\d;]+)\)", facs[ser[0]])
        linked = sorted(int(v) - 1 for v in link.group(1).split(";")) if link else []
        if len(ser) < 2 or "H" in kinds or linked != ser[1:]:
            return None
    return kinds  # type: ignore[return-value]


def _n_functions(kinds: list[str]) -> int:
    """Basis functions of the element: per node 2^h (tensor Hermite) or 1 + s (serendipity)."""
    s = kinds.count("S")
    return 8 * (1 + s if s else 2 ** kinds.count("H"))


def _element_header(r: _Reader, dim: int, shape: str, template: str, start: int) -> _ElementTemplate:
    ns = int(
        r.expect(r"#Scale factor sets=(\d+)", f"'#Scale factor sets=' in element template {template}").group(
            1
        )
    )
    offsets: dict[str, int] = {}
    total = 0
    for _ in range(ns):
        sf = r.expect(
            r"(.+?),\s*#Scale factors=(\d+).*", f"a scale factor set line in element template {template}"
        )
        offsets[sf.group(1).strip()] = total
        total += int(sf.group(2))
    n_nodes = int(r.expect(r"#Nodes=(\d+)", f"'#Nodes=' in element template {template}").group(1))
    nf = int(r.expect(r"#Fields=(\d+)", f"'#Fields=' in element template {template}").group(1))
    t = _ElementTemplate(dim, shape, n_nodes, total, start + 1)
    for _ in range(nf):
        name, ftype, csys, vtype, ncomp, _rest = _field_header(r, f"element template {template}")
        per_comp = []
        bases = []
        for _c in range(ncomp):
            line = r.next(f"a component of field {name!r}")
            m = re.fullmatch(r"(.+?)\.\s+([^,]+),\s*([^,]+),\s*(.*?)\.?(?:\s*scale factor set=(\S+))?", line)
            if m is None:
                raise r.error(
                    f"element template {template}, field {name!r}: cannot read component line {line!r}"
                )
            basis, mode, sfset = m.group(2).strip(), m.group(4).strip().rstrip("."), m.group(5)
            bases.append(basis)
            if mode != "standard node based":
                raise r.error(
                    f"element template {template}, field {name!r}: the parameters are {mode!r}; only "
                    "'standard node based' fields are imported (grid/element based and constant "
                    "fields are not)"
                )
            if m.group(3).strip() != "no modify":
                raise r.error(
                    f"element template {template}, field {name!r}: modify mode {m.group(3).strip()!r} "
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


def _key(funcs: list[list[_Term]] | None) -> list:
    return [[(x.node, x.label, x.version, x.factors) for x in f] for f in funcs or []]


def _functions(r: _Reader, basis: str, sf0: int, template: str, fname: str) -> list[list[_Term]] | None:
    """The basis functions' terms of one component (``#Nodes=`` then blocks of functions)."""
    r.expect(r"#Nodes=(\d+)", f"'#Nodes=' of field {fname!r}")
    kinds = basis_kinds(basis)
    known = kinds is not None
    out: list[list[_Term]] = []
    want = _n_functions(kinds) if kinds is not None else None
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
                p, v = _label(tl, r, f"element template {template}, field {fname!r}")
                idx = tuple(sf0 + int(k) - 1 for k in fc.split("*") if int(k) != 0)
                fn.append(_Term(nd, p, v, idx))
            out.append(fn)
    return out if known else None


def _tricubic_terms(basis: str, funcs: list[list[_Term]]) -> list[list[tuple[_Term, float]]]:
    """The 64 tricubic element values (corner-major, binary slot) as signed term lists.

    * A tensor Hermite direction carries its own derivative functions (zinc orders a node's
      functions xi1-fastest over the Hermite directions' derivative flags, like our slots).
    * A Lagrange-linear direction j: derivative slot = (slot without the j flag at the corner
      with bit j = 1) minus (the same at bit j = 0), the exact cubic-Hermite form of a linear
      function.
    * A serendipity group G (zinc's c.HermiteSerendipity: per node the value and d/dxi_j, j in G):
      its basis functions lie in the tricubic space (checked against zinc, tests/ex_import), with
      the cross derivatives at every corner ``d_K = Σ_{i∈K} D_{K∖i}(d_i) − (|K| − 1) D_K(x)`` for
      K ⊆ G, |K| ≥ 2, where ``D_T`` is the mixed difference over the directions T of the face
      through the corner (``D_1 g = g(ξ1 = 1) − g(ξ1 = 0)``, ``D_12 g = g11 − g10 − g01 + g00``).
    """
    kinds = basis_kinds(basis)
    assert kinds is not None
    herm = [j for j in range(3) if kinds[j] == "H"]
    ser = [j for j in range(3) if kinds[j] == "S"]
    per_node = (1 + len(ser)) if ser else 2 ** len(herm)
    Terms = list[tuple[_Term, float]]

    def diff(g, c: int, dirs: list[int]) -> Terms:  # mixed difference D_dirs of g(corner) at c
        out: Terms = []
        for sub in range(1 << len(dirs)):
            corner, sign = c, 1.0
            for b, j in enumerate(dirs):
                if (sub >> b) & 1:
                    corner |= 1 << j
                else:
                    corner &= ~(1 << j)
                    sign = -sign
            out += [(t, sign * w) for t, w in g(corner)]
        return out

    def own(c: int, k: int) -> Terms:
        if not ser:
            f = sum(((k >> j) & 1) << h for h, j in enumerate(herm))
            return [(t, 1.0) for t in funcs[c * per_node + f]]
        K = [j for j in ser if (k >> j) & 1]
        if len(K) <= 1:
            f = 0 if not K else 1 + ser.index(K[0])
            return [(t, 1.0) for t in funcs[c * per_node + f]]
        out: Terms = []
        for i in K:
            rest = [j for j in K if j != i]
            out += diff(lambda cc, i=i: own(cc, 1 << i), c, rest)
        out += [(t, -(len(K) - 1) * w) for t, w in diff(lambda cc: own(cc, 0), c, K)]
        return out

    def val(c: int, k: int) -> Terms:
        for j in range(3):
            if kinds[j] == "L" and (k >> j) & 1:
                hi = val(c | (1 << j), k & ~(1 << j))
                lo = val(c & ~(1 << j), k & ~(1 << j))
                return hi + [(t, -w) for t, w in lo]
        return own(c, k)

    return [val(c, k) for c in range(8) for k in range(8)]


# ----------------------------------------------------------------------------- the reader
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
    r = _Reader(text, field)
    rep = r.report
    node_templates: dict[str, list[_NodeField]] = {}
    el_templates: dict[tuple[int, str], _ElementTemplate] = {}
    nodes: dict[int, dict[tuple[str, int], np.ndarray]] = {}  # EX id -> (label, version) -> xyz
    node_line: dict[int, int] = {}
    elems: dict[int, list] = {1: [], 2: [], 3: []}  # per dim: (id, template, nodes, sfs, faces, line)
    groups: dict[str, dict[str, list[int]]] = {}
    nodeset = None
    mesh_dim = 0
    cur_nt: list[_NodeField] | None = None
    cur_et: _ElementTemplate | None = None
    group: str | None = None
    region_seen = False
    skipped_nodes = 0
    while (line := r.peek()) is not None:
        start = r.i
        r.i += 1
        if m := re.fullmatch(r"EX Version:\s*(\d+)", line):
            rep.ex_version = int(m.group(1))
            if rep.ex_version not in (2, 3):
                raise r.error(
                    f"EX Version {rep.ex_version}: only Versions 2 and 3 (what zinc 4 writes) are read",
                    start + 1,
                )
        elif m := re.fullmatch(r"Region:\s*(\S+)", line):
            if region_seen and m.group(1) != rep.region:
                raise r.error(
                    f"a second region {m.group(1)!r} (after {rep.region!r}): child regions are not "
                    "imported; write the region holding the mesh on its own",
                    start + 1,
                )
            region_seen, rep.region = True, m.group(1)
        elif m := re.fullmatch(r"Group name:\s*(.+)", line):
            group = m.group(1).strip()
            groups.setdefault(group, {"nodes": [], "1": [], "2": [], "3": []})
        elif m := re.fullmatch(r"!#nodeset\s+(\S+)", line):
            nodeset, mesh_dim, cur_nt = m.group(1), 0, None
            if nodeset != "nodes" and group is None:
                rep.notes.append(f"nodeset {nodeset!r} (line {start + 1}) skipped: only 'nodes' is imported")
        elif m := re.fullmatch(r"!#mesh\s+\S+,\s*dimension=(\d+).*", line):
            mesh_dim, nodeset, cur_et = int(m.group(1)), None, None
            if mesh_dim not in (1, 2, 3):
                raise r.error(f"a mesh of dimension {mesh_dim}", start + 1)
        elif m := re.fullmatch(r"Define node template:\s*(\S+)", line):
            r.expect(r"Shape\.\s*Dimension=0", "'Shape. Dimension=0'")
            node_templates[m.group(1)] = cur_nt = _node_header(r, m.group(1))
        elif m := re.fullmatch(r"Node template:\s*(\S+)", line):
            if m.group(1) not in node_templates:
                raise r.error(f"node template {m.group(1)!r} is used before it is defined", start + 1)
            cur_nt = node_templates[m.group(1)]
        elif re.fullmatch(r"Shape\.\s*Dimension=0", line):
            cur_nt = _node_header(r, f"at line {start + 1}")
        elif m := re.fullmatch(r"Node:\s*(\d+)", line):
            nid = int(m.group(1))
            if group is not None and cur_nt is None:
                groups[group]["nodes"].append(nid)
                continue
            if cur_nt is None:
                raise r.error(f"node {nid} comes before any node field header", start + 1)
            need = sum(f.n_tokens() for f in cur_nt)
            toks = r.data_tokens(need)
            if len(toks) == need and (nl := r.peek()) is not None and not _KEYWORD.match(nl):
                toks += r.data_tokens(10**9)  # more data than the fields take: counted for the message
            if len(toks) != need:
                raise r.error(f"node {nid}: its fields need {need} values, found {len(toks)}", start + 1)
            if group is not None:
                groups[group]["nodes"].append(nid)
            if nodeset != "nodes":
                continue
            pos = 0
            got = False
            for f in cur_nt:
                n = f.n_tokens()
                if f.coordinate:
                    if [c for c in f.components] != [f.components[0]] * 3:
                        raise r.error(
                            f"node {nid}, field {f.name!r}: x, y and z carry different value labels; "
                            "the document needs one parameter set per node for all three",
                            start + 1,
                        )
                    vals = np.array([float(t) for t in toks[pos : pos + n]]).reshape(3, -1)
                    params: dict[tuple[str, int], np.ndarray] = {}
                    col = 0
                    for lab, nv in f.components[0]:
                        p, _ = _label(lab, r, f"node {nid}, field {f.name!r}")
                        for v in range(nv):
                            params[(p, v)] = vals[:, col]
                            col += 1
                    if ("x", 1) in params:
                        raise r.error(
                            f"node {nid}: the value has several versions; positions must be "
                            "continuous (one value per node)",
                            start + 1,
                        )
                    if ("x", 0) not in params:
                        raise r.error(f"node {nid}: field {f.name!r} has no 'value'", start + 1)
                    nodes[nid], node_line[nid], got = params, start + 1, True
                pos += n
            if not got:
                skipped_nodes += 1
        elif m := re.fullmatch(r"Define element template:\s*(\S+)", line):
            shape = r.expect(r"Shape\.\s*Dimension=(\d+),\s*(\S+)", "'Shape. Dimension=d, shape'")
            el_templates[(mesh_dim, m.group(1))] = cur_et = _element_header(
                r, int(shape.group(1)), shape.group(2), m.group(1), start + 1
            )
        elif m := re.fullmatch(r"Element template:\s*(\S+)", line):
            if (mesh_dim, m.group(1)) not in el_templates:
                raise r.error(f"element template {m.group(1)!r} is used before it is defined", start + 1)
            cur_et = el_templates[(mesh_dim, m.group(1))]
        elif sm := re.fullmatch(r"Shape\.\s*Dimension=(\d+),\s*(\S+)", line):
            d = int(sm.group(1))
            mesh_dim = mesh_dim or d
            cur_et = _element_header(r, d, sm.group(2), f"at line {start + 1}", start + 1)
        elif m := re.fullmatch(r"Element:\s*(\d+)(?:\s+0\s+0)?", line):
            eid = int(m.group(1))
            if group is not None and (cur_et is None or (r.peek() or "").startswith("Element")):
                groups[group][str(mesh_dim)].append(eid)
                continue
            if cur_et is None:
                raise r.error(f"element {eid} comes before any element template", start + 1)
            faces = None
            if (r.peek() or "") == "Faces:":
                r.i += 1
                faces = r.numbers(N_FACES.get(cur_et.shape, 0), int, f"the faces of element {eid}")
            enodes = sfs = None
            if cur_et.n_nodes:
                r.expect(r"Nodes:", f"'Nodes:' of element {eid}")
                enodes = r.numbers(cur_et.n_nodes, int, f"the nodes of element {eid}")
            if cur_et.n_scale_factors:
                r.expect(r"Scale factors:", f"'Scale factors:' of element {eid}")
                sfs = r.numbers(cur_et.n_scale_factors, float, f"the scale factors of element {eid}")
            if group is not None:
                groups[group][str(cur_et.dim)].append(eid)
            if cur_et.dim in elems:
                elems[cur_et.dim].append((eid, cur_et, enodes, sfs, faces, start + 1))
        elif line in ("Node group:", "Element group:"):
            ids: list[int] = []
            while (nl := r.peek()) is not None and _RANGE.match(nl):
                ids += _ranges(nl)
                r.i += 1
            if group is None:
                raise r.error(f"{line!r} outside any 'Group name:'", start + 1)
            groups[group]["nodes" if line == "Node group:" else str(mesh_dim)] += ids
        elif line.startswith("#Fields="):
            raise r.error(
                "a field header outside any node or element template: this is an old cmgui EX file "
                "(fields declared right after 'Group name:', no 'Shape.' line); only EX Version 2/3 as "
                "zinc 4 writes it is read: read it with zinc and write it again (Region.writeFile)",
                start + 1,
            )
        else:
            raise r.error(
                f"unexpected line {line!r}: not part of the EX format read here (nodes, node and "
                "element templates, elements, groups)",
                start + 1,
            )
    if r.field is not None and not nodes:
        raise r.error(f"no node carries the coordinate field {r.field!r} asked for", len(r.lines))
    if r.others:
        rep.notes.append(f"other coordinate field(s) {sorted(r.others)} not imported (only {r.chosen!r})")
    return _build(r, nodes, node_line, elems, groups, skipped_nodes, [r.chosen] if r.chosen else [], source)


def _build(r, nodes, node_line, elems, groups, skipped_nodes, coord_names, source):  # type: ignore[no-untyped-def]
    rep = r.report
    rep.coordinate_field = coord_names[0] if coord_names else ""
    if skipped_nodes:
        rep.notes.append(f"{skipped_nodes} node(s) without the coordinate field (e.g. markers) left out")
    e3 = sorted(elems[3], key=lambda t: t[0])
    if not e3:
        raise r.error(
            "no 3-D elements: the heart-mesh document holds hexahedral meshes only "
            f"(the file has {len(elems[2])} 2-D and {len(elems[1])} 1-D elements)",
            len(r.lines),
        )
    used = [t for t in e3 if t[1].coord_basis is not None]
    if len(used) < len(e3):
        rep.notes.append(
            f"{len(e3) - len(used)} 3-D element(s) without the coordinate field skipped "
            f"(first: element {next(t[0] for t in e3 if t[1].coord_basis is None)})"
        )
    if not used:
        raise r.error("no 3-D element carries the coordinate field", len(r.lines))
    rows: list[int] = []
    cols: list[tuple[int, str, int]] = []
    wts: list[float] = []
    corner = np.zeros((len(used), 8), dtype=np.int64)
    for e, (eid, t, enodes, sfs, _faces, line) in enumerate(used):
        if t.shape != "line*line*line":
            raise r.error(
                f"element {eid}: shape {t.shape!r}; only hexahedra (line*line*line) are imported "
                "(simplex/wedge shapes are not; zinc collapses hexahedra by repeating nodes instead)",
                line,
            )
        bad = [
            f for f in _basis_factors(t.coord_basis) if f.split("(")[0] not in (HERMITE, LINEAR, SERENDIPITY)
        ]
        if basis_kinds(t.coord_basis) is None:
            raise r.error(
                f"element {eid}, field {rep.coordinate_field!r}: basis {t.coord_basis!r} is not one "
                "mapped here: three factors c.Hermite / l.Lagrange, or a c.HermiteSerendipity group with "
                f"l.Lagrange (unsupported: {bad or 'this combination'}); quadratic/cubic Lagrange and "
                "simplex bases cannot be mapped into the tricubic-Hermite space exactly, and a serendipity "
                "group beside tensor Hermite directions is not read",
                line,
            )
        rep.elements_per_basis[t.coord_basis] = rep.elements_per_basis.get(t.coord_basis, 0) + 1
        sf = np.asarray(sfs or [], dtype=np.float64)
        for a, terms in enumerate(_tricubic_terms(t.coord_basis, t.functions)):
            for term, sign in terms:
                if not 1 <= term.node <= len(enodes or []):
                    raise r.error(
                        f"element {eid}: a term reads local node {term.node}, but the element has "
                        f"{len(enodes or [])} nodes",
                        line,
                    )
                gid = enodes[term.node - 1]
                if gid not in nodes:
                    raise r.error(
                        f"element {eid} uses undefined node {gid} (or a node without the coordinate field)",
                        line,
                    )
                if (term.label, term.version) not in nodes[gid]:
                    raise r.error(
                        f"element {eid} reads {EX_OF_PROJECT[term.label]} version {term.version + 1} "
                        f"of node {gid}, "
                        f"which node {gid} does not carry (line {node_line[gid]})",
                        line,
                    )
                if any(k >= sf.size for k in term.factors):
                    raise r.error(
                        f"element {eid}: a scale factor index exceeds the element's {sf.size} scale factors",
                        line,
                    )
                w = sign * float(np.prod(sf[list(term.factors)])) if term.factors else sign
                rows.append(64 * e + a)
                cols.append((gid, term.label, term.version))
                wts.append(w)
            if a % 8 == 0:
                if len(terms) != 1 or terms[0][0].label != "x" or wts[-1] != 1.0:
                    raise r.error(
                        f"element {eid}, local corner {a // 8 + 1}: the position is not exactly one "
                        "node's value (it is a combination of parameters or scaled); positions must be "
                        "continuous node values",
                        line,
                    )
                corner[e, a // 8] = enodes[terms[0][0].node - 1]
    # global nodes: those the 3-D elements use, in EX id order
    ids = sorted({c[0] for c in cols})
    index = {nid: k for k, nid in enumerate(ids)}
    pkeys: list[tuple[int, str, int]] = []
    for nid in ids:
        pkeys += [(nid, lab, v) for lab, v in sorted(nodes[nid], key=lambda lv: (LABEL_CODE[lv[0]], lv[1]))]
    pidx = {k: i for i, k in enumerate(pkeys)}
    parameters = np.array([nodes[n][(lab, v)] for n, lab, v in pkeys], dtype=np.float64).reshape(-1, 3)
    left = len(nodes) - len(ids)
    if left:
        rep.notes.append(f"{left} node(s) with coordinates but in no 3-D element left out")
    # merge repeated (row, param) terms: a sum like d3 = x5 - x1 never repeats, but be exact anyway
    rr = np.asarray(rows, dtype=np.int64)
    cc = np.asarray([pidx[c] for c in cols], dtype=np.int64)
    ww = np.asarray(wts, dtype=np.float64)
    key = rr * len(pkeys) + cc
    uk, inv = np.unique(key, return_inverse=True)
    wsum = np.bincount(inv.reshape(-1), weights=ww, minlength=uk.size)
    keep = wsum != 0.0
    emap = ElementMap(rows=(uk // len(pkeys))[keep], params=(uk % len(pkeys))[keep], weights=wsum[keep])
    elements = np.vectorize(index.__getitem__, otypes=[np.int64])(corner)
    eids = [t[0] for t in used]
    eindex = {eid: k for k, eid in enumerate(eids)}
    # faces: 2-D element id -> [(element, local face)]
    face_of: dict[int, list[tuple[int, int]]] = {}
    for e, t in enumerate(used):
        for f, fid in enumerate(t[4] or []):
            if fid:
                face_of.setdefault(fid, []).append((e, f))
    node_sets, face_sets, element_sets = {}, {}, {}
    n1 = 0
    for name, g in groups.items():
        ns = sorted({index[n] for n in g["nodes"] if n in index})
        if ns:
            node_sets[name] = np.asarray(ns, dtype=np.int64)
        es = sorted({eindex[x] for x in g["3"] if x in eindex})
        if es:
            element_sets[name] = np.asarray(es, dtype=np.int64)
        fs = sorted({p for x in g["2"] for p in face_of.get(x, [])})
        lone = sum(1 for x in g["2"] if x not in face_of)
        if fs:
            face_sets[name] = np.asarray(fs, dtype=np.int64).reshape(-1, 2)
        if lone:
            rep.notes.append(
                f"group {name!r}: {lone} 2-D element(s) bounding no imported 3-D element skipped"
            )
        n1 += len(g["1"])
    if n1:
        rep.notes.append(f"{n1} 1-D group member(s) skipped (the document has no line sets)")
    pn = np.asarray([index[n] for n, _, _ in pkeys], dtype=np.int64)
    pl = np.asarray([LABEL_CODE[lab] for _, lab, _ in pkeys], dtype=np.int64)
    pv = np.asarray([v for _, _, v in pkeys], dtype=np.int64)
    doc = MeshDocument(
        n_nodes=len(ids),
        parameters=parameters,
        parameter_node=pn,
        parameter_label=pl,
        parameter_version=pv,
        elements=elements,
        element_map=emap,
        node_sets=node_sets,
        face_sets=face_sets,
        element_sets=element_sets,
        metadata={
            "source": source,
            "node_ids": ids,
            "element_ids": eids,
            "ex_region": rep.region,
            "ex_coordinate_field": rep.coordinate_field,
            "ex_elements_per_basis": dict(rep.elements_per_basis),
        },
    )
    # the document's own validation (every map term within its element, positions C0 ...)
    doc = MeshDocument.from_dict(doc.to_dict())
    sj, _ = scaled_jacobians(doc.element_values())
    rep.n_nodes, rep.n_elements = doc.n_nodes, doc.n_elements
    rep.min_scaled_jacobian = float(sj.min())
    rep.inverted = [eids[e] for e in np.flatnonzero(sj <= 0.0).tolist()]
    if len(rep.inverted) == len(eids):
        rep.notes.append(
            "every element has det(dx/dxi) <= 0 somewhere: probably a left-handed xi frame "
            "throughout (zinc integrates |det J|); the solver needs right-handed elements"
        )
    if r.other_fields:
        rep.notes.append(
            f"node/element field(s) {sorted(r.other_fields)} not imported (only the coordinates)"
        )
    rep.sets = {"node sets": len(node_sets), "face sets": len(face_sets), "element sets": len(element_sets)}
    return doc, rep
