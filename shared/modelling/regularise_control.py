"""Regularise a control mesh's hexes (and its surface), as HexBlender's "regularize" does.

Each sweep moves every free node a fraction ``relax`` of the way to the mean of its edge
neighbours — Laplacian smoothing, the same convex-combination update as the lattice
regularisation of :mod:`shared.subdivision.regularise` (which acts on the subdivided lattice
inside Derive; this module acts on the cage the user edits). What may move is chosen the way
HexBlender's options do:

* ``interior``: nodes inside the volume move freely;
* ``tangent``: exterior nodes slide in their tangent plane (the area-weighted normal of their
  exterior quads at the start), so the surface keeps its shape to first order;
* ``normal``: exterior nodes may also move along the normal (smooths bumps of the surface);
* ``keep_extraordinary``: extraordinary nodes stay put (their valence makes the mean a poor
  target, and Derive's ensemble frames are built there);
* ``keep_ridges``: nodes on ridges (exterior edges used by other than two hexes), user creases,
  corners and open surface boundaries stay put.

A sweep that would invert a hex (centre Jacobian ≤ 0) is halved for the offending nodes until
it does not, so regularising never makes a valid mesh invalid. Returned with the per-hex minimum
corner scaled Jacobian before and after (:func:`shared.subdivision.regularise.cell_quality`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..subdivision.classify import element_lines, exterior
from ..subdivision.control_mesh import ControlMesh
from ..subdivision.keys import quad_sides, sorted_rows, unique_rows
from ..subdivision.orient import hex_centre_det
from ..subdivision.regularise import cell_quality, exterior_normals

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Regularised:
    """A regularised control mesh, its moved node count and quality before/after (per hex)."""

    control: ControlMesh
    moved: int
    quality_before: FloatArray
    quality_after: FloatArray

    def summary(self) -> str:
        return (
            f"regularised {self.moved} nodes: min scaled Jacobian {self.quality_before.min():.3g} -> "
            f"{self.quality_after.min():.3g}, mean {self.quality_before.mean():.3g} -> "
            f"{self.quality_after.mean():.3g}"
        )


def regularise_control(
    control: ControlMesh,
    *,
    sweeps: int = 10,
    relax: float = 0.5,
    interior: bool = True,
    tangent: bool = True,
    normal: bool = False,
    keep_extraordinary: bool = True,
    keep_ridges: bool = True,
    only: NDArray[np.int64] | None = None,
) -> Regularised:
    """Laplacian regularisation of a hex control mesh (see the module docstring).

    Parameters
    ----------
    control : ControlMesh
    sweeps : int
        Smoothing sweeps (1..1000).
    relax : float
        Fraction of the step per sweep, in (0, 1].
    interior, tangent, normal, keep_extraordinary, keep_ridges : bool
        Which motions are allowed (module docstring).
    only : (k,) int, optional
        Restrict the motion to these nodes (e.g. the user's selection).
    """
    if control.dim != 3:
        raise DocumentError("hexes", "regularisation needs a hexahedral control mesh")
    if not 1 <= int(sweeps) <= 1000:
        raise DocumentError("sweeps", f"must be in 1..1000, got {sweeps}")
    if not 0.0 < relax <= 1.0:
        raise DocumentError("relax", f"must be in (0, 1], got {relax}")
    X = control.nodes.copy()
    n = control.n_nodes
    lines = element_lines(control.hexes, n)
    ext = exterior(control.hexes, lines)
    on_surface = np.zeros(n, dtype=bool)
    on_surface[ext.quads.reshape(-1)] = True
    move = np.where(on_surface, tangent or normal, interior)
    if keep_extraordinary:
        move &= lines.ordinary
    if keep_ridges:
        if ext.ridges.size:
            move[ext.ridges.reshape(-1)] = False
        if control.crease_edges.size:
            move[control.crease_edges.reshape(-1)] = False
        move[control.corner_nodes] = False
        sides = sorted_rows(quad_sides(ext.quads))
        _, inv, cnt = unique_rows(sides)
        move[sides[cnt[inv] != 2].reshape(-1)] = False
    if only is not None:
        sel = np.zeros(n, dtype=bool)
        sel[np.asarray(only, dtype=np.int64)] = True
        move &= sel
    nrm = exterior_normals(X, ext.quads)
    slide = on_surface & move & (not normal)
    edges = lines.edges
    deg = np.bincount(edges.reshape(-1), minlength=n).astype(float)
    before = cell_quality(X, control.hexes)
    for _ in range(int(sweeps)):
        acc = np.zeros_like(X)
        np.add.at(acc, edges[:, 0], X[edges[:, 1]])
        np.add.at(acc, edges[:, 1], X[edges[:, 0]])
        step = np.zeros_like(X)
        ok = move & (deg > 0)
        step[ok] = relax * (acc[ok] / deg[ok, None] - X[ok])
        step[slide] -= np.einsum("ij,ij->i", step[slide], nrm[slide])[:, None] * nrm[slide]
        scale = np.ones(n)
        for _halving in range(8):
            trial = X + scale[:, None] * step
            bad = hex_centre_det(trial, control.hexes) <= 0
            if not bad.any():
                break
            scale[np.unique(control.hexes[bad])] *= 0.5
        else:
            trial = X  # could not take a valid step: stop here
        X = trial
    after = cell_quality(X, control.hexes)
    moved = int(np.count_nonzero(np.any(X != control.nodes, axis=1)))
    return Regularised(replace(control, nodes=X).validated(), moved, before, after)
