"""The hybrid volumetric scheme: V2 on layered sub-blocks, V1 in the junctions (§3.5 "Hybrid" [E]).

``../shared/docs/hermite-subdivision.md`` §3.5. One split of the whole mesh places its points in
this order of precedence:

1. old points never move (interpolatory, T7);
2. new points on the exterior take the 2D scheme on the *whole* exterior surface (ridges and
   creases as curves), as in V1, so the exterior is one surface across seams (§3.5: "surfaces
   are the same as in V1");
3. every layered block (:mod:`.blocks`) is refined by V2 on its own (its layers, its columns),
   with the points fixed so far (exterior, and seams with earlier blocks) substituted on its
   refined node layers before its column rule (:func:`.volume.layered_step` ``known``); it then
   writes all its points that are not fixed yet, its seam faces with junctions included;
4. the remaining points (junction interiors) are linear plus the displacement of everything
   fixed so far carried in by the Laplacian sweeps of :func:`.volume.carry` (V1).

So each point has one position: C0 is never at stake (the Hermite mesh shares nodes anyway), the
exterior is interpolatory in both parts and the same surface as V1's, and a block's refinement
is exactly V2 away from its seams and its exterior side faces. On a block's layer faces (endo-
and epicardium) the 2D scheme on the exterior is V2's own layer rule, so a mesh that is one block
without exterior side faces gives exactly the pure V2 points (tested on shells); exterior side
faces (an LV base ring) differ from V2's layer-boundary x column rule. Why not keep V2's there
[E]: on an open bowl (``test_hybrid``) the wall's rim is a block side face continuing the core's
top into one smooth exterior patch, and V2's rim points left a kink at the seam: max normal angle
at extraordinary edges 16.5° against 7.7° with the exterior scheme everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .blocks import Block
from .keys import lookup_rows, sorted_rows
from .lattice import Split, split_lattice
from .volume import Columns, carry, layered_step, linear_points, surface_points

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class BlockState:
    """A layered block at the current level, in its own point numbering.

    Attributes
    ----------
    elements : ndarray of int, shape (k,)
        Its control hexes.
    lattice : ndarray of int, shape (k, m, m, m)
        Their lattices in block-local point ids.
    points : ndarray of int, shape (n,)
        Global id of every block-local point.
    columns : Columns
        Block-local columns at this level.
    """

    elements: IntArray
    lattice: IntArray
    points: IntArray
    columns: Columns


def initial_states(blocks: list[Block], lattice: IntArray) -> list[BlockState]:
    """Level-0 states of the blocks from the global level-0 lattice."""
    out = []
    for b in blocks:
        g = lattice[b.elements]
        local = np.searchsorted(b.nodes, g)
        out.append(BlockState(elements=b.elements, lattice=local, points=b.nodes, columns=b.columns))
    return out


def hybrid_step(
    P: FloatArray,
    split: Split,
    states: list[BlockState],
    exterior_quads: IntArray,
    curves: IntArray,
    corners: IntArray,
    sweeps: int = 8,
) -> tuple[FloatArray, list[BlockState], BoolArray]:
    """Positions of all points after one hybrid split (see the module docstring).

    Parameters
    ----------
    P : ndarray, shape (n_old, 3)
    split : Split
        The global split of this level.
    states : list of BlockState
    exterior_quads : ndarray of int, shape (k, 4)
        Exterior quads of the current (unsplit) level.
    curves, corners : ndarray of int
        Feature edges of the current level and corner nodes.

    Returns
    -------
    points : ndarray, shape (n_new, 3)
    states : list of BlockState
        The blocks at the new level.
    in_block : ndarray of bool, shape (n_new,)
        Points placed by a block (V2).
    """
    linear = linear_points(P, split)
    new = linear.copy()
    s_ids, s_vals = surface_points(P, split, exterior_quads, curves, corners)
    new[s_ids] = s_vals
    on_surface = np.zeros(new.shape[0], dtype=bool)
    on_surface[s_ids] = True
    done = np.zeros(new.shape[0], dtype=bool)
    corner_mask = np.zeros(P.shape[0], dtype=bool)
    corner_mask[corners] = True
    out_states = []
    for st in states:
        sp = split_lattice(st.lattice, st.points.size)
        g = np.empty(sp.n_points, dtype=np.int64)
        g[sp.lattice] = split.lattice[st.elements]
        g2l = np.full(new.shape[0], -1, dtype=np.int64)
        g2l[g] = np.arange(g.size)
        # the block's curves: global feature edges that are edges of its lattice
        cb = g2l[curves] if curves.size else np.zeros((0, 2), dtype=np.int64)
        cb = cb[(cb >= 0).all(axis=1)] if cb.size else cb
        if cb.size:
            cb = sorted_rows(cb)
            cb = cb[lookup_rows(sorted_rows(sp.edges), cb) >= 0]
        cor = g2l[np.flatnonzero(corner_mask)]
        cor = cor[cor >= 0]
        known_g = np.flatnonzero(done | on_surface)
        known_g = known_g[g2l[known_g] >= 0]
        vals, cols = layered_step(
            new[g[: st.points.size]], sp, st.columns, st.lattice, cb, cor, known=(g2l[known_g], new[known_g])
        )
        write = ~(done[g] | on_surface[g])
        new[g[write]] = vals[write]
        done[g] = True
        out_states.append(BlockState(elements=st.elements, lattice=sp.lattice, points=g, columns=cols))
    fixed = done | on_surface
    fixed[: split.n_old] = True
    return carry(new, linear, fixed, split.lattice, sweeps), out_states, done
