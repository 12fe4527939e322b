"""Layered sub-blocks of a hex mesh that is not layered as a whole (the hybrid scheme of §3.5).

``../shared/docs/hermite-subdivision.md`` §3.5 "Hybrid" [E]: V2 on layered sub-blocks, V1 in the
non-layered junctions between them (septal insertion, valve rings). A *layered block* is a set of
control hexes, connected across shared faces, whose nodes form transmural columns with the same
number of nodes, each hex spanning two adjacent layers (what :func:`.volume.find_columns`
requires of a whole mesh, here of the block alone).

Detection is greedy and topological [E]:

1. seeds are the hexes with an exterior face, their column axis normal to that face (a hex at a
   ridge tries each of its exterior faces' axes): columns are *transmural*, they start on an
   exterior surface (§3.5 V2). A core with no exterior face (the inside of a ball) is a junction
   even when it is a grid, because nothing but the numbering would choose its column direction,
   and T17 wants the result independent of the numbering;
2. a block grows as a stack of *sheets* (element layers): the seed's sheet is grown breadth first
   across side faces (faces along the column axis), a neighbour joining with the axis and
   orientation the shared face implies (the propagation rule of :func:`.volume._propagate`) only
   if that agrees with *every* neighbour already in the block; then the next sheet below and
   above is the set of hexes across *all* of the current sheet's lower (upper) layer faces, taken
   only when those are distinct, free and agree, so columns end together on an exterior surface
   or a seam and never wander into a core;
3. the grown block must pass the column test of :func:`.volume._build_columns` on its own nodes,
   and have at least ``min_elements`` hexes;
4. of all the seeds' blocks, the one whose column ends (its boundary faces normal to the column
   axis) are most often exterior rather than seams is taken, ties going to the *thinnest* (the
   largest sum over its hexes of mean edge length across the column axis over mean edge length
   along it, when node positions are given), then to the larger; the rest is seeded again
   without it, until no seed grows a block. What is left is junction.

Step 4 matters where blocks compete. On the LV control mesh (``scheme="hybrid"``) a base-ring
seed grows columns apex to base, 12 nodes long, that end on the base and on seams, against the
wall's transmural columns that all end on endo- or epicardium (fraction 1); thinness alone would
pick the former (the control elements are shorter apex to base than around). In an open bowl (a
ball's wall with one face removed, ``test_hybrid``) the core's top face grows vertical columns
through the side walls which, like the radial wall's, end half on the exterior; thinness then
picks the radial wall (min scaled Jacobian 0.685 with 3 node layers; the vertical block gave
0.24). Exact ties go to the first seed in element order.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..numerics.topology import FACE_LOCAL_NODES
from .keys import sorted_rows, unique_rows
from .volume import Columns, _build_columns, wanted_orientation

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Block:
    """One layered sub-block.

    Attributes
    ----------
    elements : ndarray of int, shape (k,)
        Control hexes of the block (ascending).
    nodes : ndarray of int, shape (n,)
        Global ids of its nodes; block-local node ``i`` is ``nodes[i]``.
    columns : Columns
        Its columns in block-local node ids (``axis`` per block element, in ``elements`` order).
    """

    elements: IntArray
    nodes: IntArray
    columns: Columns


def face_partners(hexes: IntArray) -> IntArray:
    """For every (hex, local face) ``6 e + f``: the ``6 e' + f'`` sharing it, or -1, shape (6E,)."""
    h = np.asarray(hexes, dtype=np.int64)
    E = h.shape[0]
    fn = h[:, FACE_LOCAL_NODES].reshape(-1, 4)
    _, inv, cnt = unique_rows(sorted_rows(fn))
    order = np.argsort(inv, kind="stable")
    partner = np.full(6 * E, -1, dtype=np.int64)
    st = np.searchsorted(inv[order], np.flatnonzero(cnt == 2))
    partner[order[st]], partner[order[st + 1]] = order[st + 1], order[st]
    return partner


def layered_blocks(
    hexes: IntArray,
    n_nodes: int,
    exterior_faces: IntArray,
    min_elements: int = 2,
    points: FloatArray | None = None,
) -> tuple[list[Block], IntArray]:
    """Partition into layered blocks and junction hexes (see the module docstring).

    Parameters
    ----------
    hexes : ndarray of int, shape (E, 8)
    n_nodes : int
    exterior_faces : ndarray of int, shape (k, 2)
        (hex, local face) of the exterior, for the seeds.
    min_elements : int
        Smallest block kept.
    points : ndarray, shape (N, 3), optional
        Node positions, for the thinness score of step 4 (without them: exterior column ends).

    Returns
    -------
    blocks : list of Block
    junction : ndarray of int
        Hexes in no block (refined by V1).
    """
    h = np.asarray(hexes, dtype=np.int64)
    E = h.shape[0]
    partner = face_partners(h).tolist()
    hl, fln = h.tolist(), FACE_LOCAL_NODES.tolist()
    state = [0] * E  # 0 free, 1 in a block
    seeds = {e: sorted({lf // 2 for lf in lfs}) for e, lfs in _faces_of(exterior_faces).items()}
    aspect = None if points is None else _aspect(np.asarray(points, dtype=np.float64), h)
    blocks: list[Block] = []
    while True:  # one block per round: the best candidate among all seeds
        best: tuple[tuple[float, float, int], Block] | None = None  # (score, block)
        tried: set[tuple[int, int]] = set()
        for seed, seed_axes in seeds.items():
            for seed_axis in seed_axes:
                if state[seed] or (seed, seed_axis) in tried:
                    continue
                block, axis = _grow_block(h, hl, fln, partner, state, seed, seed_axis, min_elements)
                tried.update(axis.items())  # its other hexes would grow the same stack
                if block is None:
                    continue
                score = (_exterior_ends(partner, axis), _thinness(aspect, block), block.elements.size)
                if best is None or score > best[0]:
                    best = (score, block)
        if best is None:
            break
        for e in best[1].elements.tolist():
            state[e] = 1
        blocks.append(best[1])
    junction = np.array([e for e in range(E) if state[e] != 1], dtype=np.int64)
    return blocks, junction


def _aspect(P: FloatArray, h: IntArray) -> FloatArray:
    """Per hex and axis: mean edge length across the axis over mean edge length along it, (E, 3)."""
    X = P[h]
    length = np.empty((h.shape[0], 3))
    for a in range(3):
        lo = [c for c in range(8) if not (c >> a) & 1]
        length[:, a] = np.linalg.norm(X[:, [c | (1 << a) for c in lo]] - X[:, lo], axis=2).mean(axis=1)
    length = np.maximum(length, np.finfo(float).tiny)
    return (length.sum(axis=1, keepdims=True) - length) / (2 * length)


def _exterior_ends(partner: list[int], axis: dict[int, int]) -> float:
    """Fraction of a block's column-end faces (boundary faces normal to the column axis) that
    are exterior rather than seams: 1 for a wall whose columns all run endo- to epicardium."""
    ext = total = 0
    for e, a in axis.items():
        for lf in (2 * a, 2 * a + 1):
            g = partner[6 * e + lf]
            if g < 0:
                ext += 1
                total += 1
            elif g // 6 not in axis:
                total += 1
    return ext / total if total else 0.0


def _thinness(aspect: FloatArray | None, block: Block) -> float:
    return float(aspect[block.elements, block.columns.axis].sum()) if aspect is not None else 0.0


def _faces_of(exterior_faces: IntArray) -> dict[int, list[int]]:
    out: dict[int, list[int]] = {}
    for e, lf in np.asarray(exterior_faces, dtype=np.int64).reshape(-1, 2).tolist():
        out.setdefault(e, []).append(lf)
    return out


def _grow_block(
    h: IntArray,
    hl: list[list[int]],
    fln: list[list[int]],
    partner: list[int],
    state: list[int],
    seed: int,
    seed_axis: int,
    min_elements: int,
) -> tuple[Block | None, dict[int, int]]:
    """The stack of sheets around ``seed`` (steps 2-4 of the module docstring) or None, and the
    column axis of every hex it reached."""
    axis: dict[int, int] = {}
    flip: dict[int, int] = {}
    sheet = _grow_sheet(hl, fln, partner, state, axis, flip, seed, seed_axis)
    for direction in (0, 1):  # stack whole sheets below and above the seed's
        cur = sheet
        while cur:
            cur = _next_sheet(hl, fln, partner, state, axis, flip, cur, direction)
    els = np.array(sorted(axis), dtype=np.int64)
    return (_as_block(h, els, axis, flip) if els.size >= min_elements else None), axis


def _grow_sheet(
    hl: list[list[int]],
    fln: list[list[int]],
    partner: list[int],
    state: list[int],
    axis: dict[int, int],
    flip: dict[int, int],
    seed: int,
    seed_axis: int,
) -> list[int]:
    """One element layer: the seed and everything reached across side faces (faces along the
    column axis) consistently; entered into ``axis``/``flip``."""
    axis[seed], flip[seed] = seed_axis, 0
    sheet = [seed]
    queue = deque([seed])
    while queue:
        e = queue.popleft()
        for lf in range(6):
            g = partner[6 * e + lf]
            if g < 0 or lf // 2 == axis[e]:
                continue
            e2, lf2 = divmod(g, 6)
            if state[e2] or e2 in axis:
                continue
            want = wanted_orientation(hl, fln, e, axis[e], flip[e], lf, e2, lf2)
            if want is None or not _agrees(hl, fln, partner, axis, flip, e2, want):
                continue
            axis[e2], flip[e2] = want
            sheet.append(e2)
            queue.append(e2)
    return sheet


def _next_sheet(
    hl: list[list[int]],
    fln: list[list[int]],
    partner: list[int],
    state: list[int],
    axis: dict[int, int],
    flip: dict[int, int],
    sheet: list[int],
    direction: int,
) -> list[int]:
    """The element layer across the lower (0) or upper (1) layer faces of ``sheet``, or [] when
    those faces are not all shared with distinct free hexes that agree with the block: columns
    then end on this sheet (exterior, or a seam with a junction)."""
    nxt: dict[int, tuple[int, int]] = {}
    for e in sheet:
        lf = 2 * axis[e] + (direction ^ flip[e])
        g = partner[6 * e + lf]
        if g < 0:
            return []
        e2, lf2 = divmod(g, 6)
        if state[e2] or e2 in axis or e2 in nxt:
            return []
        want = wanted_orientation(hl, fln, e, axis[e], flip[e], lf, e2, lf2)
        if want is None:
            return []
        nxt[e2] = want
    for e2, (a2, f2) in nxt.items():
        axis[e2], flip[e2] = a2, f2
    if not all(_agrees(hl, fln, partner, axis, flip, e2, nxt[e2]) for e2 in nxt):
        for e2 in nxt:
            del axis[e2], flip[e2]
        return []
    return list(nxt)


def _agrees(
    hl: list[list[int]],
    fln: list[list[int]],
    partner: list[int],
    axis: dict[int, int],
    flip: dict[int, int],
    e2: int,
    want: tuple[int, int],
) -> bool:
    """Whether ``want`` for ``e2`` is what every block neighbour of ``e2`` implies."""
    a2, f2 = want
    for lf2 in range(6):
        g = partner[6 * e2 + lf2]
        if g < 0:
            continue
        e3, lf3 = divmod(g, 6)
        if e3 not in axis:
            continue
        if wanted_orientation(hl, fln, e2, a2, f2, lf2, e3, lf3) != (axis[e3], flip[e3]):
            return False
    return True


def _as_block(h: IntArray, els: IntArray, axis: dict[int, int], flip: dict[int, int]) -> Block | None:
    sub = h[els]
    nodes, local = np.unique(sub, return_inverse=True)
    local = local.reshape(sub.shape)
    ax = np.array([axis[e] for e in els.tolist()], dtype=np.int64)
    fl = np.array([flip[e] for e in els.tolist()], dtype=np.int64)
    cols = _build_columns(local, nodes.size, ax, fl)
    if cols is None:
        return None
    return Block(elements=els, nodes=nodes, columns=cols)
