"""Shared nodal derivatives at ordinary nodes: unit tangents, arithmetic-mean arc-length scale
factors and averaged cross derivatives (§4.4, §1.3), with versions across user creases (§1.4).

For every ordinary node N and line k (a global direction s_k, §2.2):

1. ``t_k = normalize(sum sigma X^e_xi / |X^e_xi|)`` over the element derivatives along the line;
2. ``S_{N,k}`` = mean arc length of the (one or two) mesh edges of the line, each edge being the
   cubic Hermite curve with end derivatives ``S t`` at ordinary ends and the (projected) fitted
   derivative at extraordinary ends; a fixed-point iteration from chord lengths, 8-point
   Gauss–Legendre, stopped when ``max |dS| < 1e-12 h`` (T19);
3. ``x_{,s_a s_b} = mean_e[sigma_a sigma_b X^e_ab / (S_a S_b)]`` (and the triple one likewise);
4. element DOFs written back as ``X^e_b = (prod sigma_i S_i) x_{,s_pi(b)}``.

Node-based (shared) scale factors make the mesh C1 in xi between ordinary nodes, hence exactly
G1 along every edge whose two ends are ordinary (T10).

**Versions [E, §1.4].** A user crease through a topologically regular region must stay C0. At a
node on a crease the elements fall into *sides* (connected through shared facets that do not
contain a crease spoke). A line whose two spokes are used by different sides (the direction
that crosses the crease) is *split*: each spoke gets its own version of the tangent, of the
scale factor (its edge's arc length alone) and of every cross derivative involving that line.
Lines along the crease and through the wall stay shared, so the crease keeps C0 and nothing more.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..numerics.hermite import hermite_1d
from ..numerics.quadrature import gauss_1d
from .classify import Lines
from .keys import scatter_add, unique_rows, unit

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Reconciled:
    """Global DOFs of the ordinary nodes.

    Attributes
    ----------
    param_node, param_label, param_version : ndarray of int, shape (P,)
        One row per global parameter (labels in binary slot order ``x, d1, d2, d12, d3, ...``).
    values : ndarray, shape (P, 3)
    index : ndarray of int, shape (E, 2**D, 2**D)
        Parameter row of element slot b at corner c (ordinary corners; -1 at extraordinary ones).
    weight : ndarray, shape (E, 2**D, 2**D)
        ``prod sigma_i S_i`` of that slot.
    scale : ndarray, shape (N, D, 2)
        Scale factor of each (node, line, version); NaN where unused (versions 1 of unsplit lines,
        extraordinary nodes).
    iterations : int
        Arc-length iterations used.
    """

    param_node: IntArray
    param_label: IntArray
    param_version: IntArray
    values: FloatArray
    index: IntArray
    weight: FloatArray
    scale: FloatArray
    iterations: int


def crease_versions(cells: IntArray, lines: Lines, creases: IntArray) -> IntArray:
    """Version (0 or 1) of every (element, corner, axis) at ordinary nodes; see the module docstring.

    Parameters
    ----------
    creases : ndarray of int, shape (k,)
        Edge ids (into ``lines.edges``) of the user creases.
    """
    E, nc = cells.shape
    dim = lines.spoke.shape[2]
    version = np.zeros((E, nc, dim), dtype=np.int64)
    if creases.size == 0:
        return version
    is_crease = np.zeros(lines.edges.shape[0], dtype=bool)
    is_crease[creases] = True
    nodes = np.unique(lines.edges[creases])
    nodes = nodes[lines.ordinary[nodes]]
    orient = lines.sign * np.where((np.arange(nc)[None, :, None] >> np.arange(dim)[None, None, :]) & 1, -1, 1)
    for n in nodes:
        e_i, c_i = np.nonzero(cells == n)
        sp = lines.spoke[e_i, c_i]  # (m, D)
        m = e_i.size
        side = np.arange(m)
        for _ in range(m):
            for a in range(m):
                for b in range(a + 1, m):
                    common = np.intersect1d(sp[a], sp[b])
                    if common.size == dim - 1 and not is_crease[common].any():
                        side[a] = side[b] = min(side[a], side[b])
            side = side[side]
        for k in range(dim):
            rows, axes = np.nonzero(lines.line[e_i, c_i] == k)
            pos = orient[e_i[rows], c_i[rows], axes] > 0
            used_pos, used_neg = set(side[rows[pos]].tolist()), set(side[rows[~pos]].tolist())
            if used_pos and used_neg and not (used_pos & used_neg):
                version[e_i[rows], c_i[rows], axes] = np.where(pos, 0, 1)
    return version


def reconcile(
    X: FloatArray,
    cells: IntArray,
    positions: FloatArray,
    lines: Lines,
    version: IntArray | None = None,
    tol: float = 1e-12,
    max_iter: int = 200,
) -> tuple[FloatArray, Reconciled]:
    """Reconcile element DOFs ``X`` (E, 2**D, 2**D, 3) at ordinary nodes; EV corners are untouched.

    ``version`` (E, 2**D, D) comes from :func:`crease_versions` (default: no creases). Returns the
    new element DOFs and the global ordinary DOFs.
    """
    E, nc = cells.shape
    dim = 2 if nc == 4 else 3
    N = positions.shape[0]
    ver = np.zeros((E, nc, dim), dtype=np.int64) if version is None else version
    ordc = lines.ordinary[cells]  # (E, nc)
    D1 = X[:, :, 1 << np.arange(dim), :]  # (E, nc, D, 3) first derivatives
    n_slot = N * dim * 2
    slot = (cells[:, :, None] * dim + np.maximum(lines.line, 0)) * 2 + ver  # (E, nc, D)

    # 1. unit tangents per (node, line, version)
    e_i, c_i = np.nonzero(ordc)
    node = cells[e_i, c_i]
    contrib = lines.sign[e_i, c_i][:, :, None] * unit(D1[e_i, c_i])  # (k, D, 3)
    T = unit(scatter_add(slot[e_i, c_i], contrib, n_slot))

    # 2. arc-length scale factors on the edges through ordinary nodes
    edges = lines.edges
    n_e = edges.shape[0]
    flat_sp = lines.spoke.reshape(-1)
    ee, cc, ii = np.unravel_index(np.arange(flat_sp.size), lines.spoke.shape)
    at_end1 = cells[ee, cc] == edges[flat_sp, 1]
    rep = np.full((n_e, 2), -1, dtype=np.int64)
    rep[flat_sp[~at_end1], 0] = np.flatnonzero(~at_end1)
    rep[flat_sp[at_end1], 1] = np.flatnonzero(at_end1)
    re, rc, ri = ee[rep], cc[rep], ii[rep]  # (n_e, 2)
    toward = np.where((rc >> ri) & 1, -1.0, 1.0)  # element derivative * toward points to the other end
    end_ord = lines.ordinary[edges]
    end_slot = np.where(end_ord, slot[re, rc, ri], -1)
    s_end = np.where(end_ord, lines.sign[re, rc, ri] * toward, 0.0)
    fixed = toward[:, :, None] * D1[re, rc, ri]  # (n_e, 2, 3): fitted "toward the other end" vectors
    tdir = np.where(end_ord[:, :, None], s_end[:, :, None] * T[np.maximum(end_slot, 0)], 0.0)
    xa, xb = positions[edges[:, 0]], positions[edges[:, 1]]
    chord = np.linalg.norm(xb - xa, axis=1)
    h = float(chord.mean()) if chord.size else 1.0
    counts = np.bincount(end_slot[end_ord], minlength=n_slot).astype(float)

    def mean_per_slot(length: FloatArray) -> FloatArray:
        total = np.bincount(
            end_slot[end_ord], weights=np.repeat(length[:, None], 2, 1)[end_ord], minlength=n_slot
        )
        return total / np.where(counts > 0, counts, 1.0)

    S = mean_per_slot(chord)
    quad = gauss_1d(8)
    phi = hermite_1d(quad.points[:, 0], 1)  # (4, q) derivative of the basis
    sel = np.flatnonzero(end_ord.any(axis=1))
    iterations = 0
    for _ in range(max_iter):
        iterations += 1
        Sa = np.where(end_ord[sel, 0], S[np.maximum(end_slot[sel, 0], 0)], 1.0)
        Sb = np.where(end_ord[sel, 1], S[np.maximum(end_slot[sel, 1], 0)], 1.0)
        da = np.where(end_ord[sel, 0, None], Sa[:, None] * tdir[sel, 0], fixed[sel, 0])
        db = -np.where(end_ord[sel, 1, None], Sb[:, None] * tdir[sel, 1], fixed[sel, 1])
        dx = (
            phi[0][None, :, None] * xa[sel, None]
            + phi[1][None, :, None] * da[:, None]
            + phi[2][None, :, None] * xb[sel, None]
            + phi[3][None, :, None] * db[:, None]
        )
        L = np.zeros(n_e)
        L[sel] = np.linalg.norm(dx, axis=2) @ quad.weights
        S_new = mean_per_slot(L)
        delta = np.abs(S_new - S).max() if S.size else 0.0
        S = S_new
        if delta < tol * h:
            break
    scale = np.where(counts > 0, S, np.nan).reshape(N, dim, 2)

    # 3. labels, versions and weights of every element slot at ordinary corners
    bits = (np.arange(nc)[:, None] >> np.arange(dim)[None, :]) & 1  # (nc slots, D)
    lab = np.zeros((e_i.size, nc), dtype=np.int64)
    vraw = np.zeros((e_i.size, nc), dtype=np.int64)
    wgt = np.ones((e_i.size, nc))
    for i in range(dim):
        k = lines.line[e_i, c_i, i]
        on = bits[:, i][None, :] == 1
        lab += np.where(on, (1 << k)[:, None], 0)
        vraw += np.where(on, (ver[e_i, c_i, i] << k)[:, None], 0)
        wgt *= np.where(on, (lines.sign[e_i, c_i, i] * S[slot[e_i, c_i, i]])[:, None], 1.0)
    first, inv, _ = unique_rows(np.stack([np.repeat(node, nc), lab.reshape(-1), vraw.reshape(-1)], 1))
    inv = inv.reshape(e_i.size, nc)
    P = first.size
    with np.errstate(divide="ignore", invalid="ignore"):  # S = 0 only on degenerate meshes (derive refuses)
        values = scatter_add(inv, X[e_i, c_i] / wgt[:, :, None], P)
    values /= np.bincount(inv.reshape(-1), minlength=P)[:, None]
    p_node = np.repeat(node, nc)[first]
    p_label = lab.reshape(-1)[first]
    p_vraw = vraw.reshape(-1)[first]
    values[p_label == 0] = positions[p_node[p_label == 0]]
    for i in range(dim):  # first derivatives are the unit tangents of their (line, version) slot
        values[inv[:, 1 << i]] = T[slot[e_i, c_i, i]]
    # versions numbered 0, 1, ... per (node, label), in order of their raw codes
    order = np.lexsort((p_vraw, p_label, p_node))
    p_version = np.zeros(P, dtype=np.int64)
    same = np.zeros(P, dtype=bool)
    same[1:] = (p_node[order][1:] == p_node[order][:-1]) & (p_label[order][1:] == p_label[order][:-1])
    run = np.cumsum(~same) - 1
    start = np.flatnonzero(~same)
    p_version[order] = np.arange(P) - start[run]

    # 4. write back
    Xn = X.copy()
    with np.errstate(invalid="ignore"):
        Xn[e_i, c_i] = wgt[:, :, None] * values[inv]
    index = np.full((E, nc, nc), -1, dtype=np.int64)
    weight = np.zeros((E, nc, nc))
    index[e_i, c_i] = inv
    weight[e_i, c_i] = wgt
    return Xn, Reconciled(
        param_node=p_node,
        param_label=p_label,
        param_version=p_version,
        values=values,
        index=index,
        weight=weight,
        scale=scale,
        iterations=iterations,
    )
