"""Consistent element orientation before subdivision (§4.6 step 1, HexBlender's ``harmonize_hex``).

The pipeline needs right-handed hexes (outward face normals come from the local numbering,
:mod:`shared.numerics.topology`) and, for quad surfaces, one orientation per connected piece with the
normal ``x_s x x_t`` pointing out of a closed piece. A hex whose trilinear Jacobian at its centre
is negative is reflected in xi1 (local corner c -> c ^ 1; local faces 0 and 1 swap in face sets);
a quad surface is made consistent by propagation across shared edges and a closed piece is
flipped when it encloses negative volume. Geometry is unchanged: only local numbering moves.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .keys import CYCLIC, quad_sides, sorted_rows, unique_rows

if TYPE_CHECKING:  # annotations only: control_mesh imports this module (through poles) at run time
    from .control_mesh import ControlMesh

IntArray = NDArray[np.int64]
REFLECT_HEX = np.array([1, 0, 3, 2, 5, 4, 7, 6])
REFLECT_QUAD = np.array([1, 0, 3, 2])


def hex_centre_det(nodes: NDArray[np.float64], hexes: IntArray) -> NDArray[np.float64]:
    """det of the trilinear map at the centre of each hex, shape (E,)."""
    x = nodes[hexes].reshape(-1, 2, 2, 2, 3)  # [e, c3, c2, c1]
    d1 = (x[:, :, :, 1] - x[:, :, :, 0]).mean(axis=(1, 2))
    d2 = (x[:, :, 1] - x[:, :, 0]).mean(axis=(1, 2))
    d3 = (x[:, 1] - x[:, 0]).mean(axis=(1, 2))
    return np.einsum("ei,ei->e", np.cross(d1, d2), d3)


def _quad_flips(nodes: NDArray[np.float64], quads: IntArray) -> NDArray[np.bool_]:
    F = quads.shape[0]
    sides = quad_sides(quads)
    a, b = sides[:, 0], sides[:, 1]
    _, inv, cnt = unique_rows(sorted_rows(np.stack([a, b], 1)))
    order = np.argsort(inv, kind="stable")
    st = np.searchsorted(inv[order], np.flatnonzero(cnt == 2))
    r1, r2 = order[st], order[st + 1]
    same = (a[r1] == a[r2]).tolist()  # same direction along the shared edge: orientations disagree
    nbrs: list[list[tuple[int, bool]]] = [[] for _ in range(F)]
    for f1, f2, s in zip((r1 // 4).tolist(), (r2 // 4).tolist(), same, strict=True):
        nbrs[f1].append((f2, s))
        nbrs[f2].append((f1, s))
    flip = [-1] * F
    comps = []
    for seed in range(F):
        if flip[seed] >= 0:
            continue
        flip[seed] = 0
        comp, queue = [seed], deque([seed])
        while queue:
            f = queue.popleft()
            for g, s in nbrs[f]:
                want = flip[f] ^ int(s)
                if flip[g] < 0:
                    flip[g] = want
                    comp.append(g)
                    queue.append(g)
        comps.append(comp)
    out = np.array(flip, dtype=bool)
    for comp in comps:
        c = np.array(comp)
        q = np.where(out[c][:, None], quads[c][:, REFLECT_QUAD], quads[c])
        p = nodes[q[:, CYCLIC]]
        if np.all(cnt[inv.reshape(F, 4)[c]] == 2):  # closed piece: make the enclosed volume positive
            vol = (
                np.einsum("ki,ki->k", p[:, 0], np.cross(p[:, 1], p[:, 2]))
                + np.einsum("ki,ki->k", p[:, 0], np.cross(p[:, 2], p[:, 3]))
            ).sum()
            if vol < 0:
                out[c] = ~out[c]
    return out


def orient(control: ControlMesh) -> tuple[ControlMesh, IntArray]:
    """The control mesh with consistently oriented elements, and the indices of those reflected."""
    if control.dim == 3:
        flip = hex_centre_det(control.nodes, control.hexes) < 0
        if not np.any(flip):
            return control, np.zeros(0, dtype=np.int64)
        hexes = np.where(flip[:, None], control.hexes[:, REFLECT_HEX], control.hexes)
        face_sets = {}
        for name, pairs in control.face_sets.items():
            p = pairs.copy()
            on = flip[p[:, 0]] & (p[:, 1] < 2)
            p[on, 1] = 1 - p[on, 1]
            face_sets[name] = p
        return replace(control, hexes=hexes, face_sets=face_sets), np.flatnonzero(flip)
    flip = _quad_flips(control.nodes, control.quads)
    if not np.any(flip):
        return control, np.zeros(0, dtype=np.int64)
    quads = np.where(flip[:, None], control.quads[:, REFLECT_QUAD], control.quads)
    return replace(control, quads=quads), np.flatnonzero(flip)
