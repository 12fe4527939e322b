"""The heart-mesh document of a parsed EX file: nodes, 3-D elements, faces and groups assembled."""

from __future__ import annotations

import numpy as np

from ..documents.mesh_document import LABEL_CODE, MeshDocument
from ..numerics.local_to_global import ElementMap
from ..subdivision.quality import scaled_jacobians
from .ex_basis import EX_OF_PROJECT, HERMITE, LINEAR, SERENDIPITY, basis_factors, basis_kinds, tricubic_terms


def build_document(r, nodes, node_line, elems, groups, skipped_nodes, coord_names, source):  # type: ignore[no-untyped-def]
    """The document and the completed report of what :func:`shared.formats.ex_reader.import_ex` parsed.

    Parameters
    ----------
    r : LineReader
        The reader (its report is completed here; errors name its lines).
    nodes : dict
        EX node id -> (project label, 0-based version) -> position or derivative, shape (3,).
    node_line : dict
        EX node id -> the line (1-based) that defined it.
    elems : dict
        Per dimension 1, 2, 3: ``(id, ElementTemplate, nodes, scale factors, faces, line)``.
    groups : dict
        Group name -> ``{"nodes": ids, "1": ids, "2": ids, "3": ids}`` (EX ids per dimension).
    skipped_nodes : int
        Nodes of ``nodes`` nodesets without the coordinate field.
    coord_names : list of str
        The imported coordinate field (one name, or none).
    source : str
        Provenance for the document's metadata.
    """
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
            f for f in basis_factors(t.coord_basis) if f.split("(")[0] not in (HERMITE, LINEAR, SERENDIPITY)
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
        for a, terms in enumerate(tricubic_terms(t.coord_basis, t.functions)):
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
