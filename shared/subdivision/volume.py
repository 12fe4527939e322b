"""Interpolatory refinement of hex meshes: the layered tensor scheme (V2) and the linear one (V1).

``../shared/docs/hermite-subdivision.md`` §3.5.

* **V2, layered** [E, recommended]: when the nodes form transmural columns of equal length and
  every node layer is the same quad mesh (extruded walls: the LV, shells), refine every layer
  with the 2D scheme of :mod:`.surface` (one stencil for all layers) and then every column with
  the 1D curve rule (four-point inside, one-sided quadratic at the ends, midpoint for two
  nodes). Interpolatory, reproduces tricubics away from boundaries and extraordinary edges.
* **V1, linear + surface** [S: HexBlender, simplified]: split every hex linearly, overwrite the
  points on the exterior with the 2D scheme on the exterior surface (ridges are curves), and
  carry the surface's displacement (interpolatory minus linear) into the new interior points
  by a few Jacobi sweeps of a graph Laplacian [E, in place of HexBlender's thin-plate warp].

Layer detection (:func:`find_columns`) needs nothing but topology: a column axis per hex is
propagated across shared faces (a layer face stays a layer face, a side face carries its
column edges across), with one orientation per hex; the mesh is layered when that is
consistent and every column has the same number of nodes. Meshes that are layered only in
parts use both schemes (:mod:`.blocks`, :mod:`.hybrid`), from the pieces here.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..numerics.topology import FACE_LOCAL_NODES
from .keys import lookup_rows, sorted_rows, unique_rows
from .lattice import Split, plane_quads
from .quad_rules import ALPHA
from .surface import quad_rule, quad_topology

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


def curve_matrix(n: int) -> FloatArray:
    """Refinement of an open polyline of n points by the §3.3 curve rule, shape (2n - 1, n).

    Interior new points: four-point rule; next to an end: one-sided quadratic; n = 2: midpoint.
    """
    a0, a1, a2 = ALPHA
    M = np.zeros((2 * n - 1, n))
    M[0::2] = np.eye(n)
    for i in range(n - 1):
        est = []
        if i > 0:
            w = np.zeros(n)
            w[[i - 1, i, i + 1]] = a0, a1, a2
            est.append(w)
        if i + 2 < n:
            w = np.zeros(n)
            w[[i + 2, i + 1, i]] = a0, a1, a2
            est.append(w)
        if est:
            M[2 * i + 1] = np.mean(est, axis=0)
        else:
            M[2 * i + 1, [i, i + 1]] = 0.5
    return M


@dataclass(frozen=True)
class Columns:
    """Transmural columns of a layered hex mesh.

    Attributes
    ----------
    column, layer : ndarray of int, shape (N,)
        Column id and layer index (0..n_layers-1) of every node.
    axis : ndarray of int, shape (E,)
        Local axis of each control hex along its column.
    n_columns, n_layers : int
    """

    column: IntArray
    layer: IntArray
    axis: IntArray
    n_columns: int
    n_layers: int


def find_columns(hexes: IntArray, n_nodes: int) -> Columns | None:
    """Columns of a layered mesh (see the module docstring), or None when it is not layered."""
    h = np.asarray(hexes, dtype=np.int64)
    E = h.shape[0]
    fn = h[:, FACE_LOCAL_NODES].reshape(-1, 4)
    _, inv, cnt = unique_rows(sorted_rows(fn))
    order = np.argsort(inv, kind="stable")
    partner = np.full(6 * E, -1, dtype=np.int64)
    st = np.searchsorted(inv[order], np.flatnonzero(cnt == 2))
    partner[order[st]], partner[order[st + 1]] = order[st + 1], order[st]
    for start_axis in (2, 0, 1):
        res = _propagate(h, partner, start_axis)
        if res is not None:
            cols = _build_columns(h, n_nodes, *res)
            if cols is not None:
                return cols
    return None


def wanted_orientation(
    hl: list[list[int]], fln: list[list[int]], e: int, ae: int, fe: int, lf: int, e2: int, lf2: int
) -> tuple[int, int] | None:
    """Column axis and flip that hex ``e2`` must have, seen from hex ``e`` (axis ``ae``, flip ``fe``)
    across its face ``lf`` (``e2``'s face ``lf2``); None when no consistent layering exists."""
    ax, side = divmod(lf, 2)
    if ax == ae:
        up = (side == 1) == (fe == 0)
        return lf2 // 2, (0 if up == (lf2 % 2 == 0) else 1)
    lo_c = next(c for c in fln[lf] if not (c >> ae) & 1)
    n_lo, n_hi = hl[e][lo_c], hl[e][lo_c | (1 << ae)]
    if fe:
        n_lo, n_hi = n_hi, n_lo
    c_lo, c_hi = hl[e2].index(n_lo), hl[e2].index(n_hi)
    diff = c_lo ^ c_hi
    if diff & (diff - 1):
        return None
    a2 = diff.bit_length() - 1
    return a2, (c_lo >> a2) & 1


def _propagate(h: IntArray, partner: IntArray, start_axis: int) -> tuple[IntArray, IntArray] | None:
    """Column axis and orientation of every hex by breadth-first propagation (plain Python ints:
    this walk is scalar work, which numpy indexing would make ten times slower)."""
    E = h.shape[0]
    hl = h.tolist()
    pl = partner.tolist()
    fln = FACE_LOCAL_NODES.tolist()
    axis = [-1] * E
    flip = [0] * E  # 0: layer grows with xi_axis, 1: against
    for seed in range(E):
        if axis[seed] >= 0:
            continue
        axis[seed] = start_axis
        queue = deque([seed])
        while queue:
            e = queue.popleft()
            ae, fe = axis[e], flip[e]
            for lf in range(6):
                g = pl[6 * e + lf]
                if g < 0:
                    continue
                e2, lf2 = divmod(g, 6)
                want = wanted_orientation(hl, fln, e, ae, fe, lf, e2, lf2)
                if want is None:
                    return None
                want_axis, want_flip = want
                if axis[e2] < 0:
                    axis[e2], flip[e2] = want_axis, want_flip
                    queue.append(e2)
                elif axis[e2] != want_axis or flip[e2] != want_flip:
                    return None
    return np.array(axis, dtype=np.int64), np.array(flip, dtype=np.int64)


def _build_columns(h: IntArray, n_nodes: int, axis: IntArray, flip: IntArray) -> Columns | None:
    E = h.shape[0]
    lo_list, hi_list = [], []
    for c in range(8):
        e = np.flatnonzero(((c >> axis) & 1) == 0)
        a, b = h[e, c], h[e, c | (1 << axis[e])]
        f = flip[e] == 1
        lo_list.append(np.where(f, b, a))
        hi_list.append(np.where(f, a, b))
    lo, hi = np.concatenate(lo_list), np.concatenate(hi_list)
    pairs = np.unique(np.stack([lo, hi], axis=1), axis=0)
    nxt = np.full(n_nodes, -1, dtype=np.int64)
    prv = np.full(n_nodes, -1, dtype=np.int64)
    fan_out = np.bincount(pairs[:, 0], minlength=n_nodes).max()
    fan_in = np.bincount(pairs[:, 1], minlength=n_nodes).max()
    if max(fan_out, fan_in) > 1:
        return None
    nxt[pairs[:, 0]] = pairs[:, 1]
    prv[pairs[:, 1]] = pairs[:, 0]
    bottoms = np.flatnonzero(prv < 0)
    layer = np.full(n_nodes, -1, dtype=np.int64)
    column = np.full(n_nodes, -1, dtype=np.int64)
    cur = bottoms.copy()
    depth = 0
    while cur.size:
        if np.any(layer[cur] >= 0):
            return None  # a cycle
        layer[cur] = depth
        column[cur] = np.arange(bottoms.size)[: cur.size] if depth == 0 else column[prv[cur]]
        cur = nxt[cur]
        cur = cur[cur >= 0]
        depth += 1
    if np.any(layer < 0):
        return None
    n_layers = int(layer.max()) + 1
    if np.any(np.bincount(column, minlength=bottoms.size) != n_layers):
        return None
    # every hex spans two adjacent layers: its lower face on one layer, its upper face on the next
    bits = (np.arange(8)[None, :] >> axis[:, None]) & 1
    is_low = (bits == 0) == (flip[:, None] == 0)
    lay = layer[h]
    base = lay[np.arange(E), np.argmax(is_low, axis=1)]
    if np.any(lay != base[:, None] + np.where(is_low, 0, 1)):
        return None
    return Columns(column=column, layer=layer, axis=axis, n_columns=int(bottoms.size), n_layers=n_layers)


def layered_step(
    P: FloatArray,
    split: Split,
    cols: Columns,
    lattice: IntArray,
    curves: IntArray,
    corners: IntArray,
    known: tuple[IntArray, FloatArray] | None = None,
) -> tuple[FloatArray, Columns]:
    """Positions of all points after one V2 split, and the columns of the refined mesh.

    ``known`` (ids, positions) of new points on refined node layers (even new layer index) replace
    the layer rule's values before the column rule: the hybrid scheme passes the exterior surface
    and its seams that way (:mod:`.hybrid`); other ids in it are ignored.
    """
    nc, L = cols.n_columns, cols.n_layers
    # layer quads: per control hex, the lattice plane at the start of its column axis
    planes = []
    for a in range(3):
        sel = np.flatnonzero(cols.axis == a)
        if sel.size == 0:
            continue
        plane = np.take(lattice[sel], 0, axis=a + 1)  # (k, m, m) over the other two axes, ascending
        planes.append(plane_quads(plane))
    layer_quads = cols.column[np.vstack(planes)]
    first, _, _ = unique_rows(sorted_rows(layer_quads))
    layer_quads = layer_quads[first]
    cc = cols.column[curves] if curves.size else np.zeros((0, 2), dtype=np.int64)
    cc = cc[cc[:, 0] != cc[:, 1]] if cc.size else cc
    rule = quad_rule(quad_topology(layer_quads, nc, cc, cols.column[corners] if corners.size else None))
    ne2 = rule.edges.shape[0]
    Pc = np.zeros((nc, L, 3))
    Pc[cols.column, cols.layer] = P
    Pall = np.concatenate([Pc, rule.stencil.apply(Pc)], axis=0)  # (nc + ne2 + nq, L, 3)

    col, lay = cols.column, cols.layer
    n_new = split.n_points
    new_col = np.empty(n_new, dtype=np.int64)
    new_lay = np.empty(n_new, dtype=np.int64)
    new_col[: split.n_old], new_lay[: split.n_old] = col, 2 * lay
    # edges
    ea, eb = split.edges[:, 0], split.edges[:, 1]
    same = col[ea] == col[eb]
    ec = np.where(same, col[ea], 0)
    el = np.where(same, 2 * np.minimum(lay[ea], lay[eb]) + 1, 2 * lay[ea])
    k = lookup_rows(rule.edges, sorted_rows(np.stack([col[ea], col[eb]], 1)[~same]))
    ec[~same] = nc + k
    # faces
    fcols, flays = col[split.faces], lay[split.faces]
    flat = np.all(flays == flays[:, :1], axis=1)
    fc = np.empty(len(split.faces), dtype=np.int64)
    fl = np.where(flat, 2 * flays[:, 0], 2 * flays.min(axis=1) + 1)
    fc[flat] = nc + ne2 + lookup_rows(sorted_rows(layer_quads), sorted_rows(fcols[flat]))
    side = fcols[~flat]
    low = flays[~flat] == flays[~flat].min(axis=1, keepdims=True)
    pair = np.sort(np.where(low, side, -1), axis=1)[:, -2:]
    fc[~flat] = nc + lookup_rows(rule.edges, sorted_rows(pair))
    # cells
    ccols, clays = col[split.cells], lay[split.cells]
    lowc = clays == clays.min(axis=1, keepdims=True)
    quad = np.sort(np.where(lowc, ccols, -1), axis=1)[:, -4:]
    cell_c = nc + ne2 + lookup_rows(sorted_rows(layer_quads), quad)
    cell_l = 2 * clays.min(axis=1) + 1
    new_col[split.n_old :] = np.concatenate([ec, fc, cell_c])
    new_lay[split.n_old :] = np.concatenate([el, fl, cell_l])
    if np.any(new_col < 0):
        raise RuntimeError("layered refinement lost track of a column")
    if known is not None and len(known[0]):
        ids, vals = known
        even = new_lay[ids] % 2 == 0
        Pall[new_col[ids[even]], new_lay[ids[even]] // 2] = vals[even]
    Pref = np.einsum("ml,clx->cmx", curve_matrix(L), Pall)
    P_new = Pref[new_col, new_lay]
    return P_new, Columns(
        column=new_col, layer=new_lay, axis=cols.axis, n_columns=Pall.shape[0], n_layers=2 * L - 1
    )


def linear_points(P: FloatArray, split: Split) -> FloatArray:
    """Every point of one split placed linearly (edge midpoints, face and cell centroids), (n, 3)."""
    return np.concatenate(
        [P, P[split.edges].mean(axis=1), P[split.faces].mean(axis=1), P[split.cells].mean(axis=1)], axis=0
    )


def surface_points(
    P: FloatArray, split: Split, exterior_quads: IntArray, curves: IntArray, corners: IntArray
) -> tuple[IntArray, FloatArray]:
    """Ids and positions of the new exterior points by the 2D scheme on the exterior surface."""
    rule = quad_rule(quad_topology(exterior_quads, P.shape[0], curves, corners))
    vals = rule.stencil.apply(P)  # the rule's edges first, then its faces (the quads)
    e_ids = split.n_old + lookup_rows(sorted_rows(split.edges), rule.edges)
    f_ids = lookup_rows(sorted_rows(split.faces), sorted_rows(exterior_quads))
    return np.concatenate([e_ids, split.n_old + len(split.edges) + f_ids]), vals


def carry(
    new: FloatArray, linear: FloatArray, fixed: NDArray[np.bool_], lattice: IntArray, sweeps: int = 8
) -> FloatArray:
    """Carry the displacement ``new - linear`` of the ``fixed`` points into the free ones.

    A few Jacobi sweeps of the graph Laplacian of the lattice edges on the displacement (free
    points start at zero displacement, i.e. linear) [E, in place of HexBlender's thin-plate warp].
    """
    if not sweeps or np.all(fixed):
        return new
    d = new - linear
    lat = lattice
    links = []
    for a in range(3):
        s0 = [slice(None)] * 4
        s1 = [slice(None)] * 4
        s0[a + 1] = slice(0, -1)
        s1[a + 1] = slice(1, None)
        links.append(np.stack([lat[tuple(s0)].reshape(-1), lat[tuple(s1)].reshape(-1)], 1))
    lk = sorted_rows(np.vstack(links))
    n = new.shape[0]
    code = np.unique(lk[:, 0] * n + lk[:, 1])  # one int per link (n^2 < 2^63 for any real mesh)
    lk = np.stack([code // n, code % n], axis=1)
    deg = np.bincount(lk.reshape(-1), minlength=n).astype(float)
    free = ~fixed
    d[free] = 0.0
    # directed links into free points only, the free points numbered 0..F-1 (the hybrid has few)
    src = np.concatenate([lk[:, 1], lk[:, 0]])
    dst = np.concatenate([lk[:, 0], lk[:, 1]])
    into = free[dst]
    src, dst = src[into], dst[into]
    ids = np.flatnonzero(free)
    local = np.full(n, -1, dtype=np.int64)
    local[ids] = np.arange(ids.size)
    dl = local[dst]
    inv_deg = 1.0 / deg[ids]
    for _ in range(sweeps):
        for c in range(3):
            d[ids, c] = np.bincount(dl, d[src, c], minlength=ids.size) * inv_deg
    out = new.copy()
    out[free] = linear[free] + d[free]
    return out


def linear_step(
    P: FloatArray,
    split: Split,
    exterior_quads: IntArray,
    curves: IntArray,
    corners: IntArray,
    sweeps: int = 8,
) -> FloatArray:
    """Positions of all points after one V1 split (see the module docstring)."""
    linear = linear_points(P, split)
    new = linear.copy()
    ids, vals = surface_points(P, split, exterior_quads, curves, corners)
    new[ids] = vals
    fixed = np.zeros(new.shape[0], dtype=bool)
    fixed[: split.n_old] = True
    fixed[ids] = True
    return carry(new, linear, fixed, split.lattice, sweeps)
