"""Extraordinary nodes: exact tangent planes (§2.4) and the ensemble local-to-global map (§2.3, §2.5).

At an extraordinary node N the exterior faces are grouped into smooth *patches*, separated by
curve edges (ridges, creases, open boundaries). Each patch gets the normal
``n_P = normalize(sum_f unit(x_a x x_b))`` of its faces' fitted in-surface derivatives (outward),
and every first derivative along an exterior spoke is projected: onto the patch's tangent
plane, or onto the ridge line ``n_P x n_P'`` for a spoke between two patches. A spoke is shared
by all elements that contain it and they hold the same fitted vector (up to sign), so the
projection keeps C0, and after it all patch derivatives at N are coplanar (G1 at N, T11).

The ensemble frame ``Q = [q1 q2 q3]``: ``q3 = n_P`` for a node with one patch, ``q1`` the projected
direction of the spoke to the lowest-numbered surface neighbour; the Cartesian axes otherwise.
Each element then stores ``m[e, b, j] = q_j . X^e_b`` for its slots b != 0, and maps the node's
global DOFs ``(x_N, g_1, g_2, g_3)`` (reference ``g_j = q_j``) by ``X^e_b = sum_j m[e, b, j] g_j``.
Cross derivatives are the fitted ones (``"derived"``, default) or zero (``"zero"``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..numerics.topology import FACE_AXES, FACE_NORMAL_SIGN
from .classify import Exterior, Lines
from .keys import CYCLIC, lookup_rows, sorted_rows, unit

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
# |n_P x n_P'| below which two patches' tangent planes count as one (sin of ~2e-4 degrees): far
# below any real ridge, far above the round-off of unit normals (~1e-16)
RIDGE_MIN_SINE = 1e-6
CROSS_OPTIONS = ("derived", "zero")


@dataclass(frozen=True)
class EnsembleFrames:
    """Frames and patch normals of the extraordinary nodes.

    Attributes
    ----------
    nodes : ndarray of int, shape (k,)
        The extraordinary nodes, sorted.
    frames : ndarray, shape (k, 3, 3)
        ``frames[i, :, j] = q_j``.
    patch_normals : list of ndarray
        Per node, the unit normals (p, 3) of its patches (empty for interior nodes).
    patch_spokes : list of list of ndarray
        Per node and patch, the edge ids of the spokes projected into that patch's plane or ridge.
    """

    nodes: IntArray
    frames: FloatArray
    patch_normals: list[FloatArray]
    patch_spokes: list[list[IntArray]]


def project_extraordinary(
    X: FloatArray, cells: IntArray, positions: FloatArray, lines: Lines, ext: Exterior, curves: IntArray
) -> tuple[FloatArray, EnsembleFrames]:
    """Tangent-plane projection at extraordinary nodes; returns new element DOFs and the frames."""
    dim = 2 if cells.shape[1] == 4 else 3
    Xn = X.copy()
    ev = np.flatnonzero(~lines.ordinary & (np.bincount(cells.reshape(-1), minlength=positions.shape[0]) > 0))
    frames = np.tile(np.eye(3), (ev.size, 1, 1))
    normals: list[FloatArray] = []
    spokes_of: list[list[IntArray]] = []
    # exterior faces at each extraordinary node
    on_ev = np.isin(ext.quads, ev)
    fj, fpos = np.nonzero(on_ev)
    curve_ids = lookup_rows(lines.edges, sorted_rows(curves)) if curves.size else np.zeros(0, np.int64)
    is_curve = np.zeros(lines.edges.shape[0], dtype=bool)
    is_curve[curve_ids[curve_ids >= 0]] = True
    # incidences (element, corner) at each EV
    inc_e, inc_c = np.nonzero(np.isin(cells, ev))
    for idx, n in enumerate(ev):
        mine = fj[ext.quads[fj, fpos] == n]
        pos = fpos[ext.quads[fj, fpos] == n]
        if mine.size == 0:
            normals.append(np.zeros((0, 3)))
            spokes_of.append([])
            continue
        cyc = ext.quads[mine][:, CYCLIC]
        cp = np.argmax(cyc == n, axis=1)
        nb_a = cyc[np.arange(mine.size), (cp + 1) % 4]
        nb_b = cyc[np.arange(mine.size), (cp + 3) % 4]
        sp_a = lookup_rows(lines.edges, sorted_rows(np.stack([np.full(mine.size, n), nb_a], 1)))
        sp_b = lookup_rows(lines.edges, sorted_rows(np.stack([np.full(mine.size, n), nb_b], 1)))
        # patches: faces linked through shared non-curve spokes
        label = np.arange(mine.size)
        for _ in range(mine.size):
            for s in np.unique(np.concatenate([sp_a, sp_b])):
                if is_curve[s]:
                    continue
                members = np.flatnonzero((sp_a == s) | (sp_b == s))
                label[members] = label[members].min()
            label = label[label]
        patches = np.unique(label)
        # face normals from the fitted derivatives of the owning element
        el = ext.faces[mine, 0]
        corner = ext.corner_index[mine, pos]
        if dim == 3:
            lf = ext.faces[mine, 1]
            p, q = FACE_AXES[lf, 0], FACE_AXES[lf, 1]
            xa, xb = X[el, corner, 1 << p], X[el, corner, 1 << q]
            fn = FACE_NORMAL_SIGN[lf][:, None] * np.cross(xa, xb)
        else:
            fn = np.cross(X[el, corner, 1], X[el, corner, 2])
        fn = unit(fn)
        n_p = np.stack([unit(fn[label == pl].sum(axis=0)) for pl in patches])
        normals.append(n_p)
        # projector of every exterior spoke
        spokes = np.unique(np.concatenate([sp_a, sp_b]))
        proj: dict[int, FloatArray] = {}
        per_patch: list[list[int]] = [[] for _ in patches]
        for s in spokes:
            where = np.unique(label[(sp_a == s) | (sp_b == s)])
            pis = [int(np.flatnonzero(patches == w)[0]) for w in where]
            if len(pis) == 1:
                nv = n_p[pis[0]]
                proj[int(s)] = np.eye(3) - np.outer(nv, nv)
            else:
                n1, n2 = n_p[pis[0]], n_p[pis[1]]
                c = np.cross(n1, n2)
                if np.linalg.norm(c) > RIDGE_MIN_SINE:
                    ln = unit(c)
                    proj[int(s)] = np.outer(ln, ln)
                else:
                    # the two patches' tangent planes coincide (a fin folded back on itself,
                    # n2 = -n1, or coplanar patches): the ridge line n1 x n2 is undefined, and its
                    # round-off direction would turn the spoke anywhere; the spoke lies in the
                    # common plane, so it is projected onto that plane (still coplanar: G1, T11)
                    nv = unit(n1 + np.sign(np.dot(n1, n2) or 1.0) * n2)
                    proj[int(s)] = np.eye(3) - np.outer(nv, nv)
            for pi in pis:
                per_patch[pi].append(int(s))
        spokes_of.append([np.array(v, dtype=np.int64) for v in per_patch])
        sel = inc_e[cells[inc_e, inc_c] == n], inc_c[cells[inc_e, inc_c] == n]
        for e, c in zip(*sel, strict=True):
            for i in range(dim):
                s = int(lines.spoke[e, c, i])
                if s in proj:
                    Xn[e, c, 1 << i] = proj[s] @ X[e, c, 1 << i]
        if patches.size == 1:
            q3 = n_p[0]
            nbrs = lines.edges[spokes]
            other = np.where(nbrs[:, 0] == n, nbrs[:, 1], nbrs[:, 0])
            d = positions[other[np.argmin(other)]] - positions[n]
            q1 = unit(d - np.dot(d, q3) * q3)
            frames[idx] = np.stack([q1, np.cross(q3, q1), q3], axis=1)
    return Xn, EnsembleFrames(nodes=ev, frames=frames, patch_normals=normals, patch_spokes=spokes_of)


def ensemble_coefficients(
    X: FloatArray, cells: IntArray, frames: EnsembleFrames, cross: str = "derived"
) -> tuple[FloatArray, FloatArray]:
    """Ensemble coefficients ``m`` (E, 2**D, 2**D, 3) at EV corners and the element DOFs they give.

    ``m[e, c, b, j] = q_j . X[e, c, b]`` for slots b != 0 (zero elsewhere); with ``cross="zero"`` the
    cross-derivative slots (|b| >= 2) are zeroed first (§2.5).
    """
    if cross not in CROSS_OPTIONS:
        raise ValueError(f"cross must be one of {CROSS_OPTIONS}, got {cross!r}")
    E, nc = cells.shape
    Xn = X.copy()
    m = np.zeros((E, nc, nc, 3))
    where = np.full(int(cells.max()) + 1, -1, dtype=np.int64)
    where[frames.nodes] = np.arange(frames.nodes.size)
    e_i, c_i = np.nonzero(where[cells] >= 0)
    Q = frames.frames[where[cells[e_i, c_i]]]  # (k, 3, 3)
    slots = np.arange(1, nc)
    if cross == "zero":
        multi = np.array([bin(b).count("1") >= 2 for b in range(nc)])
        Xn[e_i[:, None], c_i[:, None], np.flatnonzero(multi)[None, :]] = 0.0
    m[e_i[:, None], c_i[:, None], slots[None, :]] = np.einsum("kbx,kxj->kbj", Xn[e_i, c_i][:, slots], Q)
    Xn[e_i[:, None], c_i[:, None], slots[None, :]] = np.einsum("kbj,kxj->kbx", m[e_i, c_i][:, slots], Q)
    return m, Xn
