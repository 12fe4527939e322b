"""The fitter's quality floor as a constraint inside the update.

:func:`shared.modelling.surface_fit.fit_to_surfaces` keeps every derived element's minimum scaled
Jacobian above a floor. Its local backtracking does that *after* the update: it halves the update
round an element that falls below, then zeroes it on growing rings, so the nodes near an element
at the floor stop moving (on the human four-chamber heart 244 of 452 never moved). This module
puts the floor into the update instead (``fit_to_surfaces(quality_constraint=...)``):

1. every quadrature point of an element whose scaled Jacobian is within ``band`` of the element's
   floor gives a constraint row (the quality report's 4 × 4 × 4 Gauss points, so the constrained
   quantity is exactly what the report's minimum takes the minimum of, not a soft-min);
2. its gradient in the control nodes, ``g = d sj / d X`` (:func:`quality_gradient`), by forward
   differences of the derivation itself, over the element's own nodes (or those within ``rings``
   element rings of it: the derived element depends on nodes that far through the subdivision
   stencil, but little, :data:`INFLUENCE_RINGS`); nodes that move disjoint elements are perturbed
   together, as :mod:`.fit_jacobian` does;
3. the update is the least-squares update subject to the linearised rows
   ``sj + g·δ ≥ floor + margin`` (:func:`constrained_update`): the unconstrained update δ₀ of the
   normal equations ``A δ₀ = b`` is corrected by ``A⁻¹ Gᵀ λ`` with the multipliers λ ≥ 0 of the
   dual problem ``min ½ λᵀ (G A⁻¹ Gᵀ) λ − (h − G δ₀)ᵀ λ`` (a small, dense problem: one row per
   near-floor point), solved by an active set.

Why a constraint and not a barrier: a barrier row weighs the point however far the update is from
pushing it under, and bends every update near the floor; the active set leaves an update that does
not reach the floor as it was (so a fit whose elements stay clear of the floor is unchanged), and
where it does, moves the update the least distance (in the fit's own metric A) that keeps each
linearised point at the floor, letting the rest of the element and its neighbours move on. The
linearisation misses the derivation's curvature, which the ``margin`` absorbs; what it still misses
the backtracking catches (it stays, as the safety net).

With ``boundary`` n > 0 (``fit_to_surfaces(boundary_quality=...)``) an element's points are its
Gauss points and the n x n lattice on its faces and edges, corners excluded
(:func:`shared.subdivision.quality.boundary_points`): the rows then keep its faces unfolded too.

Shapes: N control nodes, E elements, Q = 64 quadrature points per element (64 + 6n² − 12n with
``boundary`` n: 154 for n = 5), m constraint rows.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..numerics.geometry import at_reference_points
from ..numerics.quadrature import gauss_tensor
from ..subdivision.control_mesh import ControlMesh
from ..subdivision.derive import derive_hermite
from ..subdivision.quality import QualityReport, boundary_points

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
# forward-difference step (mm) of the quality gradient: the scaled Jacobian's second derivative in
# a node is O(1 / h_e²) with h_e ≈ 5-10 mm the element size, so 1e-4 mm leaves a relative
# truncation of ~1e-5, against a round-off of ~1e-16 / 1e-4 = 1e-12 (the test measures it)
QUALITY_STEP = 1e-4
# How far an element's quality depends on the nodes round it, on the human four-chamber heart
# (elements 150 and 210 at the floor, their worst point; measured): the element's own 8 nodes hold
# 98 % of |g|², the first ring of elements round it 2 %, the second 1e-4, the third 4e-7. So the
# gradient's columns are the own nodes by default (``rings`` 0: |g| within about 14 %, 8 columns
# instead of 40-48), and a group of perturbed nodes holds no other node within ``influence`` rings
# of the element whose column it perturbs (1: what such a node adds is under 1.5 % of the largest
# column; 2 makes the columns exact to the derivation's 1e-4, which the test checks)
QUALITY_RINGS = 0
INFLUENCE_RINGS = 1


@dataclass(frozen=True)
class QualityConstraint:
    """Options of the quality constraint (``fit_to_surfaces(quality_constraint=...)``).

    Attributes
    ----------
    band : float
        A quadrature point whose scaled Jacobian is within this of its element's floor gives a
        constraint row (-).
    margin : float
        The linearised rows keep the point this far above its floor (-): it absorbs the
        linearisation's error, so that the backtracking seldom has to act.
    rings : int
        Element rings round an element whose nodes its gradient is taken over (0: its own 8).
    influence : int
        Rings beyond those in which the gradient's perturbations keep apart (:func:`quality_gradient`).
    passes : int
        After a constrained update, points that its trial derivation puts under the floor join the
        rows and the update is solved again, at most this many times in all.
    """

    band: float = 0.05
    margin: float = 0.01
    rings: int = QUALITY_RINGS
    influence: int = INFLUENCE_RINGS
    passes: int = 3


def point_scaled_jacobians(values: FloatArray, boundary: int = 0) -> FloatArray:
    """Scaled Jacobian ``det J / (|J_1| |J_2| |J_3|)`` (E, Q) at the quality report's Gauss points
    of elements with values ``values`` (E, 64, 3) (as :func:`shared.subdivision.quality.scaled_jacobians`),
    followed, with ``boundary`` n > 0, by those at :func:`~shared.subdivision.quality.boundary_points` (n)."""
    points = gauss_tensor(4).points
    if int(boundary) > 0:
        points = np.vstack([points, boundary_points(int(boundary))])
    _, J = at_reference_points(values, points)
    det = np.linalg.det(J)
    norms = np.linalg.norm(J, axis=2).prod(axis=-1)
    return det / np.where(norms > 0, norms, 1.0)


def element_reach(hexes: IntArray, n_nodes: int, elements: IntArray, rings: int) -> list[IntArray]:
    """Per element of ``elements``, the nodes (sorted) of it and ``rings`` rings of elements round it."""
    out = []
    for e in np.asarray(elements, dtype=np.int64).tolist():
        nodes = np.unique(hexes[e])
        for _ in range(rings):
            near = np.isin(hexes, nodes).any(axis=1)
            nodes = np.unique(hexes[near])
        out.append(nodes)
    return out


def _colouring(columns: list[IntArray], influence: list[IntArray], n_nodes: int) -> list[IntArray]:
    """Groups of the ``columns`` nodes such that, for every element, a group holds at most one node
    that moves it (of its ``influence``) when that group holds one of its columns (greedy): the
    element's change under a group's perturbation is then that one column's alone."""
    moving = np.zeros(n_nodes, dtype=bool)
    for nodes in columns:
        moving[nodes] = True
    conflicts: list[set[int]] = [set() for _ in range(n_nodes)]
    for cols, infl in zip(columns, influence, strict=True):
        near = set(infl[moving[infl]].tolist()) | set(cols.tolist())
        for n in cols.tolist():
            conflicts[n] |= near
        for m in near:
            conflicts[m] |= set(cols.tolist())
    colour = np.full(n_nodes, -1, dtype=np.int64)
    order = sorted(np.flatnonzero(moving).tolist(), key=lambda n: -len(conflicts[n]))
    for n in order:
        used = {int(colour[k]) for k in conflicts[n] if colour[k] >= 0}
        c = 0
        while c in used:
            c += 1
        colour[n] = c
    return [np.flatnonzero(colour == c) for c in range(int(colour.max()) + 1)] if order else []


def quality_gradient(
    control: ControlMesh,
    elements: IntArray,
    free: NDArray[np.bool_],
    rings: int = QUALITY_RINGS,
    step: float = QUALITY_STEP,
    influence: int = INFLUENCE_RINGS,
    boundary: int = 0,
) -> tuple[FloatArray, FloatArray, list[IntArray]]:
    """Scaled Jacobians and their gradients in the control nodes at the Gauss points of ``elements``.

    Parameters
    ----------
    control : ControlMesh
    elements : (k,) int
        The elements whose points are wanted.
    free : (N, 3) bool
        Free dofs (fixed ones get zero gradients).
    rings : int
        The gradient is taken over the nodes within this many element rings (:func:`element_reach`).
    step : float
        Forward-difference step (mm).
    influence : int
        A perturbation that moves one of an element's columns moves no other node within
        ``rings + influence`` rings of it (:func:`_colouring`).
    boundary : int
        With n > 0, the points include the n x n face lattice (:func:`point_scaled_jacobians`).

    Returns
    -------
    sj : (k, Q) float
        The scaled Jacobians at ``control``.
    grad : (k, Q, R, 3) float
        ``grad[i, p, r, c] = d sj[i, p] / d X[reach[i][r], c]`` (1/mm), R the largest reach (padding
        zero).
    reach : list of (R_i,) int
        Each element's nodes.
    """
    elements = np.asarray(elements, dtype=np.int64)
    reach = element_reach(control.hexes, control.n_nodes, elements, rings)
    influence_nodes = element_reach(control.hexes, control.n_nodes, elements, rings + influence)
    sj0 = point_scaled_jacobians(derive_hermite(control).element_values()[elements], boundary)
    R = max((r.size for r in reach), default=0)
    grad = np.zeros((elements.size, sj0.shape[1], R, 3))
    slot = [{int(n): k for k, n in enumerate(r.tolist())} for r in reach]
    for group in _colouring(reach, influence_nodes, control.n_nodes):
        for c in range(3):
            moving = group[free[group, c]]
            if moving.size == 0:
                continue
            X = control.nodes.copy()
            X[moving, c] += step
            values = derive_hermite(replace(control, nodes=X)).element_values()[elements]
            sj = point_scaled_jacobians(values, boundary)
            d = (sj - sj0) / step
            mv = set(moving.tolist())
            for i in range(elements.size):
                hit = mv.intersection(slot[i])  # at most one column of an element per group
                for n in hit:
                    grad[i, :, slot[i][n], c] = d[i]
    return sj0, grad, reach


def nonnegative_qp(Q: FloatArray, c: FloatArray, tol: float = 1e-12) -> FloatArray:
    """``argmin_{λ ≥ 0} ½ λᵀ Q λ − cᵀ λ`` (m,) for a positive semi-definite ``Q`` (m, m): the
    active-set method of Lawson and Hanson's NNLS, on the quadratic form. A ridge of 1e-10 of the
    mean diagonal makes near-parallel rows (neighbouring quadrature points) solvable."""
    m = c.size
    if m == 0:
        return np.zeros(0)
    Q = Q + 1e-10 * max(float(np.mean(np.diag(Q))), 1e-300) * np.eye(m)
    lam = np.zeros(m)
    active = np.zeros(m, dtype=bool)
    scale = max(float(np.abs(c).max()), 1e-300)
    for _ in range(3 * m + 10):
        w = c - Q @ lam  # minus the gradient: a positive entry off the active set wants in
        w[active] = -np.inf
        j = int(np.argmax(w))
        if w[j] <= tol * scale:
            break
        active[j] = True
        while True:
            z = np.zeros(m)
            idx = np.flatnonzero(active)
            z[idx] = np.linalg.solve(Q[np.ix_(idx, idx)], c[idx])
            if np.all(z[idx] > 0):
                lam = z
                break
            neg = idx[z[idx] <= 0]
            alpha = float(np.min(lam[neg] / (lam[neg] - z[neg])))
            lam = lam + alpha * (z - lam)
            active &= lam > 0
            lam[~active] = 0.0
    return lam


def _point_floors(floors: FloatArray, n_points: int) -> FloatArray:
    """Per-point floors (E, Q) from per-element ones: (E,) for every point, or (E, 2) for the 64
    Gauss points and the boundary lattice after them (:func:`point_scaled_jacobians`)."""
    if floors.ndim == 1:
        return np.repeat(floors[:, None], n_points, axis=1)
    n_gauss = gauss_tensor(4).points.shape[0]
    return np.concatenate(
        [np.repeat(floors[:, :1], n_gauss, axis=1), np.repeat(floors[:, 1:], n_points - n_gauss, axis=1)],
        axis=1,
    )


def _element_mins(control: ControlMesh, boundary: int = 0) -> tuple[FloatArray, FloatArray]:
    """Per-point (E, Q) and per-element minimum (E,) scaled Jacobians of ``control``'s derivation."""
    sj = point_scaled_jacobians(derive_hermite(control).element_values(), boundary)
    return sj, sj.min(axis=1)


def constrained_update(
    current: ControlMesh,
    delta: FloatArray,
    system: Callable[[], tuple[FloatArray, FloatArray, IntArray]],
    quality: QualityReport,
    floors: FloatArray,
    free: NDArray[np.bool_],
    options: QualityConstraint,
    boundary: int = 0,
) -> FloatArray:
    """The update ``delta`` (N, 3) (the minimiser of the fit's quadratic model) made to keep the
    linearised quality rows (module docstring).

    Parameters
    ----------
    current : ControlMesh
        The control mesh the update starts from.
    delta : (N, 3) float
        Its unconstrained update (mm): the solution of ``system``.
    system : callable () -> (matrix, rhs, dofs)
        The update's normal equations over the free dofs (node-major ``dofs``,
        :func:`~.fit_jacobian.solve_system`); called only when a row is needed.
    quality : QualityReport
        ``current``'s derivation's report.
    floors : (E,) or (E, 2) float
        The scaled Jacobian each element must keep (:func:`~.fit_backtracking.element_floors`);
        with ``boundary``, its Gauss points' and its boundary lattice's, side by side.
    free : (N, 3) bool
        The free dofs.
    options : QualityConstraint
    boundary : int
        With n > 0 the rows include the n x n face lattice's points, and ``floors`` must be
        measured over them too (:func:`~.fit_backtracking.element_quality`).

    Returns
    -------
    (N, 3) float
        ``delta`` itself when its trial derivation puts no element under its floor; else the
        constrained update (its backtracking is the caller's, as for any update).
    """
    N = current.n_nodes
    sj_trial, _ = _element_mins(replace(current, nodes=current.nodes + delta), boundary)
    floors = _point_floors(np.asarray(floors, dtype=np.float64), sj_trial.shape[1])  # (E, Q)
    low = np.flatnonzero((sj_trial < floors).any(axis=1))
    if low.size == 0:
        return delta
    if boundary:
        near = (_element_mins(current, boundary)[0] < floors + options.band).any(axis=1)
    else:
        near = np.asarray(quality.min_scaled_jacobian, dtype=np.float64) < floors[:, 0] + options.band
    cand = set(np.flatnonzero(near).tolist()) | set(low.tolist())
    M, _, dofs = system()
    Minv = np.linalg.inv(M)
    where = np.full(3 * N, -1, dtype=np.int64)
    where[dofs] = np.arange(dofs.size)
    x0 = np.asarray(delta, dtype=np.float64).ravel()[dofs]
    cache: dict[int, tuple[FloatArray, FloatArray, IntArray]] = {}
    extra: dict[tuple[int, int], float] = {}  # per row: the linearisation's measured overshoot
    out = delta
    for _ in range(max(1, int(options.passes))):
        new = np.array(sorted(set(cand) - set(cache)), dtype=np.int64)
        if new.size:
            sj0, grad, reach = quality_gradient(
                current, new, free, options.rings, influence=options.influence, boundary=boundary
            )
            for i, e in enumerate(new.tolist()):
                cache[e] = (sj0[i], grad[i, :, : reach[i].size], reach[i])
        keys, G_rows, h = [], [], []
        for e in sorted(cand):
            sj_e, grad_e, nodes_e = cache[e]
            pts = np.flatnonzero(
                (sj_e < floors[e] + options.band) | (sj_trial[e] < floors[e] + options.margin)
            )
            worst = [int(np.argmin(sj_e - floors[e])), int(np.argmin(sj_trial[e] - floors[e]))]
            pts = np.union1d(pts, worst)
            cols = where[3 * nodes_e[:, None] + np.arange(3)[None, :]]  # (R, 3)
            for p in pts.tolist():
                row = np.zeros(dofs.size)
                ok = cols >= 0
                row[cols[ok]] = grad_e[p][ok]
                keys.append((e, p))
                G_rows.append(row)
                h.append(floors[e, p] + options.margin - sj_e[p] + extra.get((e, p), 0.0))
        G = np.array(G_rows)
        AG = Minv @ G.T
        lam = nonnegative_qp(G @ AG, np.array(h) - G @ x0)
        x = x0 + AG @ lam
        flat = np.zeros(3 * N)
        flat[dofs] = x
        out = flat.reshape(N, 3)
        predicted = G @ x
        sj_trial, _ = _element_mins(replace(current, nodes=current.nodes + out), boundary)
        for k, (e, p) in enumerate(keys):  # second-order correction: demand more where it fell short
            short = cache[e][0][p] + predicted[k] - sj_trial[e, p]
            if sj_trial[e, p] < floors[e, p] + 0.5 * options.margin and short > 0:
                extra[(e, p)] = extra.get((e, p), 0.0) + short
        low = np.flatnonzero((sj_trial < floors).any(axis=1))
        if low.size == 0:
            break
        cand |= set(low.tolist())
    return out
