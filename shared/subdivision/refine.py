"""Any number of levels of interpolatory subdivision of a control mesh (§3, §4.6 step 3).

:func:`subdivide` returns the refined points with every control element's lattice (the
bookkeeping of :mod:`.lattice`), which is what the derivative fit needs;
:func:`subdivided_control_mesh` turns that into a linear control mesh (for ``hermite-heart
subdivide`` and the add-on's preview) with creases, corners and sets carried:

* a new point joins a node set when every old point it was made from (its edge, face or
  cell) is in the set, so surface sets grow with the surface and single-node sets stay single;
* a face of a face set becomes the child faces on the same side; an element set its children;
* a crease edge becomes its two halves; corner nodes keep their ids (old points never move).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..numerics.topology import FACE_NORMAL_SIGN
from .blocks import layered_blocks
from .classify import Exterior, element_lines, exterior
from .control_mesh import ControlMesh
from .hybrid import BlockState, hybrid_step, initial_states
from .keys import lookup_rows, sorted_rows
from .lattice import Split, initial_lattice, lattice_cells, plane_quads, split_lattice
from .regularise import regularise
from .surface import quad_rule, quad_topology
from .volume import Columns, find_columns, layered_step, linear_step

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]
SCHEMES = ("auto", "layered", "hybrid", "linear")
REGULARISE_SWEEPS = 50


@dataclass(frozen=True)
class Subdivision:
    """A control mesh refined ``levels`` times.

    Attributes
    ----------
    points : ndarray, shape (n, 3)
        Every point of the finest level; the first ``control.n_nodes`` are the control nodes.
    lattice : ndarray of int, shape (E, m, m(, m))
        Point ids of each control element's lattice, ``m = 2**levels + 1``.
    scheme : str
        ``"surface"`` (quads), ``"layered"`` (V2), ``"hybrid"`` or ``"linear"`` (V1).
    curves : ndarray of int, shape (k, 2)
        Feature edges (ridges and creases) of the finest level.
    splits : tuple of Split
        The bookkeeping of each level (for carrying sets).
    """

    control: ControlMesh
    levels: int
    scheme: str
    points: FloatArray
    lattice: IntArray
    curves: IntArray
    splits: tuple[Split, ...]
    region: IntArray | None = None  # hybrid: block of each control hex, -1 in a junction
    in_block: NDArray[np.bool_] | None = None  # hybrid: finest points placed by V2

    @property
    def cells(self) -> IntArray:
        return lattice_cells(self.lattice)


def feature_curves(control: ControlMesh, ext: Exterior) -> IntArray:
    """Level-0 curve edges: user creases plus (hex meshes) the exterior ridges."""
    parts = [control.crease_edges.reshape(-1, 2), ext.ridges]
    cur = sorted_rows(np.vstack(parts)) if any(p.size for p in parts) else np.zeros((0, 2), dtype=np.int64)
    return np.unique(cur, axis=0) if cur.size else cur


def exterior_quads(lattice: IntArray, ext: Exterior) -> IntArray:
    """The exterior quads of a level-l hex lattice, outward tensor order, shape (k (m-1)^2, 4).

    Each exterior control face contributes its lattice plane, over the two other axes in
    increasing order (``FACE_AXES``), transposed where that order points inward.
    """
    out = []
    m = lattice.shape[1]
    for lf in range(6):
        sel = ext.faces[ext.faces[:, 1] == lf, 0]
        if sel.size == 0:
            continue
        a, s = divmod(lf, 2)
        plane = np.take(lattice[sel], 0 if s == 0 else m - 1, axis=a + 1)
        q = plane_quads(plane)
        if FACE_NORMAL_SIGN[lf] < 0:
            q = q[:, [0, 2, 1, 3]]
        out.append(q)
    return np.vstack(out) if out else np.zeros((0, 4), dtype=np.int64)


def _refine_curves(curves: IntArray, split: Split) -> IntArray:
    if curves.size == 0:
        return curves
    mid = split.n_old + lookup_rows(sorted_rows(split.edges), sorted_rows(curves))
    return sorted_rows(np.vstack([np.stack([curves[:, 0], mid], 1), np.stack([mid, curves[:, 1]], 1)]))


def subdivide(control: ControlMesh, levels: int = 2, scheme: str = "auto", min_block: int = 2) -> Subdivision:
    """Refine ``control`` ``levels`` times.

    Parameters
    ----------
    control : ControlMesh
    levels : int
        Number of 1→4 / 1→8 splits (>= 0).
    scheme : {"auto", "layered", "hybrid", "linear"}
        For hex meshes: ``auto`` uses the layered scheme V2 when the whole mesh has columns, else
        the hybrid scheme (:mod:`.hybrid`) when it has layered sub-blocks (:mod:`.blocks`), else V1.
        ``hybrid`` partitions even a layered mesh (one block: the same points as V2).
    min_block : int
        Hybrid: layered blocks of fewer hexes are refined by V1 with the junctions.

    The points are the subdivision hierarchy itself (every level keeps the previous level's
    points); the regularisation that V1 applies before the fit is :func:`regularised`.
    """
    if levels < 0:
        raise DocumentError("levels", f"must be >= 0, got {levels}")
    if scheme not in SCHEMES:
        raise DocumentError("scheme", f"must be one of {SCHEMES}, got {scheme!r}")
    dim = control.dim
    cells = control.cells
    lattice = initial_lattice(cells, dim)
    P = control.nodes.copy()
    lines = element_lines(cells, control.n_nodes)
    ext = exterior(cells, lines)
    curves = feature_curves(control, ext)
    corners = control.corner_nodes
    cols: Columns | None = None
    states: list[BlockState] = []
    region = None
    in_block = None
    if dim == 2:
        name = "surface"
    else:
        cols = find_columns(cells, control.n_nodes) if scheme in ("auto", "layered") else None
        if scheme == "layered" and cols is None:
            raise DocumentError("hexes", "the mesh is not layered (no consistent transmural columns)")
        name = "layered" if cols is not None else "linear"
        if cols is None and scheme in ("auto", "hybrid"):
            blocks, _ = layered_blocks(cells, control.n_nodes, ext.faces, min_block, control.nodes)
            if blocks:
                name = "hybrid"
                states = initial_states(blocks, lattice)
                region = np.full(control.n_elements, -1, dtype=np.int64)
                for k, b in enumerate(blocks):
                    region[b.elements] = k
    splits = []
    for _ in range(levels):
        split = split_lattice(lattice, P.shape[0])
        if dim == 2:
            quads = lattice_cells(lattice)
            rule = quad_rule(quad_topology(quads, P.shape[0], curves, corners))
            vals = rule.stencil.apply(P)
            ne = rule.edges.shape[0]
            new = np.empty((split.n_points, 3))
            new[: split.n_old] = P
            new[split.n_old + lookup_rows(sorted_rows(split.edges), rule.edges)] = vals[:ne]
            f_ids = lookup_rows(sorted_rows(split.faces), sorted_rows(quads))
            new[split.n_old + len(split.edges) + f_ids] = vals[ne:]
        elif cols is not None:
            new, cols = layered_step(P, split, cols, lattice, curves, corners)
        elif states:
            quads = exterior_quads(lattice, ext)
            new, states, in_block = hybrid_step(P, split, states, quads, curves, corners)
        else:
            new = linear_step(P, split, exterior_quads(lattice, ext), curves, corners)
        curves = _refine_curves(curves, split)
        lattice, P = split.lattice, new
        splits.append(split)
    return Subdivision(
        control=control,
        levels=levels,
        scheme=name,
        points=P,
        lattice=lattice,
        curves=curves,
        splits=tuple(splits),
        region=region,
        in_block=in_block,
    )


def regularised(sub: Subdivision, sweeps: int = REGULARISE_SWEEPS) -> Subdivision:
    """V1 step 4 before the fit (§3.5; :mod:`.regularise`): the finest level's V1 points
    regularised (all of them for ``linear``, the junctions' for ``hybrid``; V2 points, control
    nodes and the exterior stay). Other schemes, or ``sweeps`` = 0, return ``sub`` itself."""
    if sub.scheme not in ("linear", "hybrid") or not sub.levels or sweeps <= 0:
        return sub
    control = sub.control
    fixed = np.zeros(sub.points.shape[0], dtype=bool)
    fixed[: control.n_nodes] = True
    if sub.in_block is not None:
        fixed |= sub.in_block
    cells = control.cells
    ext = exterior(cells, element_lines(cells, control.n_nodes))
    P = regularise(sub.points, sub.lattice, fixed, exterior_quads(sub.lattice, ext), sub.curves, sweeps)
    return replace(sub, points=P)


def subdivided_control_mesh(control: ControlMesh, levels: int, scheme: str = "auto") -> ControlMesh:
    """The refined mesh as a linear control mesh, with creases, corners and sets carried.

    Elements are first oriented consistently (:func:`.orient.orient`), as :func:`.derive.derive` does.
    """
    from .orient import orient

    control, _ = orient(control)
    sub = subdivide(control, levels, scheme)
    dim = control.dim
    m = sub.lattice.shape[1]
    per = (m - 1) ** dim
    node_sets = {}
    for name, ids in control.node_sets.items():
        member = np.zeros(control.n_nodes, dtype=bool)
        member[ids] = True
        for sp in sub.splits:
            member = np.concatenate([member] + [member[p].all(axis=1) for p in sp.parents() if p.size])
        node_sets[name] = np.flatnonzero(member)
    element_sets = {
        name: (ids[:, None] * per + np.arange(per)[None, :]).reshape(-1)
        for name, ids in control.element_sets.items()
    }
    face_sets = {}
    if dim == 3:
        blocks = np.arange(per).reshape(m - 1, m - 1, m - 1)  # [i3, i2, i1]
        for name, pairs in control.face_sets.items():
            out = []
            for e, lf in pairs:
                a, s = divmod(int(lf), 2)
                child = np.take(blocks, 0 if s == 0 else m - 2, axis=2 - a).reshape(-1)
                out.append(np.stack([e * per + child, np.full(child.size, lf)], 1))
            face_sets[name] = np.vstack(out) if out else np.zeros((0, 2), dtype=np.int64)
    cells = sub.cells
    meta = dict(control.metadata)
    meta.update(
        {
            "generator": "hermite-heart subdivide",
            "levels": levels,
            "scheme": sub.scheme,
            "parent_digest": control.digest(),
        }
    )
    creases = sorted_rows(control.crease_edges.reshape(-1, 2))
    for sp in sub.splits:  # the user's creases only, not the ridges subdivision found itself
        creases = _refine_curves(creases, sp)
    return replace(
        control,
        nodes=sub.points,
        hexes=cells if dim == 3 else np.zeros((0, 8), np.int64),
        quads=cells if dim == 2 else np.zeros((0, 4), np.int64),
        crease_edges=creases,
        node_sets=node_sets,
        face_sets=face_sets,
        element_sets=element_sets,
        metadata=meta,
    )
