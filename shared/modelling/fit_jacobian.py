"""The surface fitter's model: how the derived surface's samples move with the control nodes.

:func:`shared.modelling.surface_fit.fit_to_surfaces` samples the derived Hermite surface at fixed
(element, xi) points and updates the control nodes from a linear model of how those samples move.
Two models, both held as a :class:`SampleJacobian` (a 3 × 3 block per sample and control node):

* ``corner``: the bilinear weight of each face corner at the sample times the identity (the
  interpolatory subdivision passes through the nodes, so a corner's displacement moves the surface
  near it by about as much). Cheap and only a model: it ignores the nodal derivatives.
* ``exact``: the Jacobian of the derivation itself by forward differences
  (:func:`sample_jacobian`). The derivation is **not** linear in the control nodes: the
  subdivision lattice is (measured to round-off), but the Hermite DOFs are not (unit tangents and
  arc-length scale factors at ordinary nodes, tangent-plane and ridge projections at
  extraordinary ones, :mod:`shared.subdivision.reconcile`, :mod:`shared.subdivision.extraordinary`);
  it is positively homogeneous of degree 1 and, where no ridge is degenerate, translation
  equivariant. A node moves the samples within a few element rings of it, so nodes whose
  *supports* (the samples they move, :func:`supports`) are disjoint are perturbed together
  (:func:`colouring`): one derivation per colour and axis instead of one per degree of freedom.

The update solves the data terms plus the fitter's penalty as one 3N system: :func:`block_update`
for blocks (either model; :func:`data_metrics` gives each sample's metric), and
:func:`sliding_update` for the corner model's dense rows with the sliding term (the path of the
stored fits).

Shapes: S samples, N control nodes, K the most nodes one sample depends on.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..subdivision.control_mesh import ControlMesh
from ..subdivision.derive import derive_hermite

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
# forward-difference step (mm): the derivation's second-order term is about 0.15 %/mm of the
# first-order one on the human meshes (measured), so 1e-4 mm leaves ~1e-7 relative truncation,
# far above the round-off of ~1e-16 * 100 mm / 1e-4 mm = 1e-10
FD_STEP = 1e-4
# a node is in a sample's support when the sample moves by more than this per unit node motion:
# dropped sensitivities are below 1e-5 (mm/mm); on the four-chamber mesh that keeps 6 % of the
# sample-node pairs (measured: 64 colours at 1e-4, 90 at 1e-6)
SUPPORT_TOL = 1e-5


@dataclass(frozen=True)
class SampleJacobian:
    """d(sample)/d(node) as blocks: ``blocks[s, k, :, c]`` is how sample s moves (mm/mm) when
    node ``nodes[s, k]`` moves along axis c. Padding entries have node 0 and a zero block.

    Attributes
    ----------
    nodes : (S, K) int
    blocks : (S, K, 3, 3) float
    n_nodes : int
    """

    nodes: IntArray
    blocks: FloatArray
    n_nodes: int

    def apply(self, delta: FloatArray) -> FloatArray:
        """Sample displacements (S, 3) of node displacements ``delta`` (N, 3) (mm)."""
        return np.einsum("skab,skb->sa", self.blocks, np.asarray(delta)[self.nodes])

    def rows(self, which: IntArray) -> SampleJacobian:
        """The Jacobian of the samples ``which`` (a row selection, repeats allowed)."""
        return SampleJacobian(self.nodes[which], self.blocks[which], self.n_nodes)

    def scaled(self, factor: FloatArray) -> SampleJacobian:
        """Every sample's rows times ``factor`` (S,)."""
        return SampleJacobian(self.nodes, self.blocks * factor[:, None, None, None], self.n_nodes)


def corner_jacobian(corners: IntArray, weights: FloatArray, n_nodes: int) -> SampleJacobian:
    """The corner-weight model: sample s moves by ``weights[s, a]`` times corner ``corners[s, a]``'s
    displacement, the same along each axis. ``corners``/``weights`` (S, 4)."""
    blocks = weights[:, :, None, None] * np.eye(3)[None, None]
    return SampleJacobian(np.asarray(corners, dtype=np.int64), blocks, n_nodes)


def sample_points(control: ControlMesh, elements: IntArray, phi: FloatArray) -> FloatArray:
    """Points (S, 3) of the derived surface at samples with basis values ``phi`` (S, 64) in
    ``elements`` (S,) (the derivation's own, oriented, element numbering)."""
    values = derive_hermite(control).element_values()
    return np.einsum("ka,kac->kc", phi, values[elements])


def _probe(free: NDArray[np.bool_]) -> FloatArray:
    """A fixed generic direction per node (N, 3), zero on fixed dofs."""
    d = np.array([0.6, 0.48, 0.64])
    return np.where(free, d[None, :], 0.0)


def supports(
    control: ControlMesh,
    elements: IntArray,
    phi: FloatArray,
    free: NDArray[np.bool_],
    step: float = FD_STEP,
    tol: float = SUPPORT_TOL,
) -> list[IntArray]:
    """Per node, the samples (sorted ids) that move by more than ``tol`` per mm when the node
    moves along a generic direction of its free axes (``free`` (N, 3) bool). One derivation per
    node; the result depends on the topology and only weakly on the geometry, so a fit computes it
    once."""
    P0 = sample_points(control, elements, phi)
    probe = _probe(free)
    out = []
    for n in range(control.n_nodes):
        if not probe[n].any():
            out.append(np.zeros(0, dtype=np.int64))
            continue
        X = control.nodes.copy()
        X[n] += step * probe[n]
        moved = np.linalg.norm(sample_points(replace(control, nodes=X), elements, phi) - P0, axis=1)
        out.append(np.flatnonzero(moved > tol * step))
    return out


def colouring(support: list[IntArray], n_samples: int) -> IntArray:
    """A colour per node (N,) such that no two nodes of one colour share a sample (greedy, the
    largest supports first)."""
    N = len(support)
    colour = np.full(N, -1, dtype=np.int64)
    taken: list[NDArray[np.bool_]] = []  # per colour, the samples its nodes cover
    for n in sorted(range(N), key=lambda i: -support[i].size):
        s = support[n]
        for k, mask in enumerate(taken):
            if not mask[s].any():
                colour[n] = k
                mask[s] = True
                break
        else:
            mask = np.zeros(n_samples, dtype=bool)
            mask[s] = True
            taken.append(mask)
            colour[n] = len(taken) - 1
    return colour


def sample_jacobian(
    control: ControlMesh,
    elements: IntArray,
    phi: FloatArray,
    free: NDArray[np.bool_],
    support: list[IntArray],
    colour: IntArray,
    step: float = FD_STEP,
) -> SampleJacobian:
    """The derivation's Jacobian at ``control`` by forward differences of step ``step`` (mm):
    one derivation per colour and free axis, each moving every node of that colour together; a
    sample's motion is the one node's of that colour whose support holds it. Fixed dofs (``free``
    False) get zero columns."""
    N = control.n_nodes
    S = phi.shape[0]
    P0 = sample_points(control, elements, phi)
    # the (sample, slot) of each (node, supported sample)
    count = np.zeros(S, dtype=np.int64)
    slot_of = []
    for n in range(N):
        s = support[n]
        slot_of.append(count[s].copy())
        count[s] += 1
    K = max(int(count.max()), 1)
    nodes = np.zeros((S, K), dtype=np.int64)
    blocks = np.zeros((S, K, 3, 3))
    for n in range(N):
        nodes[support[n], slot_of[n]] = n
    for k in range(int(colour.max()) + 1 if N else 0):
        members = np.flatnonzero(colour == k)
        for c in range(3):
            moving = members[free[members, c]]
            if moving.size == 0:
                continue
            X = control.nodes.copy()
            X[moving, c] += step
            D = (sample_points(replace(control, nodes=X), elements, phi) - P0) / step
            for n in moving.tolist():
                s = support[n]
                blocks[s, slot_of[n], :, c] = D[s]
    return SampleJacobian(nodes, blocks, N)


def normal_matrix(jac: SampleJacobian, metric: FloatArray, chunk: int = 64) -> FloatArray:
    """``Σ_s B_sᵀ M_s B_s`` (3N, 3N), node-major (row 3 n + c), of blocks ``B_s`` (3, 3N) and
    per-sample metrics ``metric`` (S, 3, 3) (symmetric)."""
    N = jac.n_nodes
    out = np.zeros(9 * N * N)
    S = jac.nodes.shape[0]
    for a in range(0, S, chunk):
        B = jac.blocks[a : a + chunk]  # (c, K, 3, 3)
        MB = np.einsum("sab,skbc->skac", metric[a : a + chunk], B)
        G = np.einsum("skab,slac->sklbc", B, MB)  # (c, K, K, 3, 3): B_kᵀ M B_l
        nd = jac.nodes[a : a + chunk]
        row = (3 * nd[:, :, None, None, None] + np.arange(3)[None, None, None, :, None]) * (3 * N)
        col = 3 * nd[:, None, :, None, None] + np.arange(3)[None, None, None, None, :]
        out += np.bincount((row + col).ravel(), weights=G.ravel(), minlength=9 * N * N)
    return out.reshape(3 * N, 3 * N)


def transpose_apply(jac: SampleJacobian, vectors: FloatArray) -> FloatArray:
    """``Σ_s B_sᵀ v_s`` (N, 3) of per-sample vectors ``vectors`` (S, 3)."""
    contrib = np.einsum("skab,sa->skb", jac.blocks, vectors)  # (S, K, 3)
    out = np.zeros((jac.n_nodes, 3))
    for c in range(3):
        out[:, c] = np.bincount(jac.nodes.ravel(), weights=contrib[:, :, c].ravel(), minlength=jac.n_nodes)
    return out


def block_system(
    groups: list[tuple[SampleJacobian, FloatArray, FloatArray, FloatArray]],
    LtL: FloatArray,
    smoothing: float,
    fixed: NDArray[np.bool_],
    scale_groups: list[tuple[SampleJacobian, FloatArray]] | None = None,
) -> tuple[FloatArray, FloatArray, IntArray]:
    """The regularised Gauss–Newton system of data terms given as blocks: ``(matrix, rhs, dofs)``
    over the free dofs (:func:`solve_system`), what :func:`block_update` solves.

    Each group ``(jac, metric, vec, w)`` adds ``Σ_s (B_s δ − r_s)ᵀ M_s (B_s δ − r_s)`` through its
    metric (S, 3, 3) and ``vec`` (S, 3) = ``M_s r_s``; ``w`` (S,) is its point-to-point weight,
    which sets the penalty as :func:`~.surface_fit.fit_to_surfaces` does for the corner model: μ =
    ``smoothing`` times the mean positive diagonal of ``Σ w_s B_sᵀ B_s``. The penalty is
    ``μ ‖L δ‖²`` on each axis (``LtL`` (N, N) = LᵀL). ``fixed`` (N, 3): dofs that stay.
    ``scale_groups`` ((jac, w) pairs), if given, set μ instead of the groups' own Jacobians: the
    exact model passes the corner model's, so that both penalise an update alike.
    """
    N = LtL.shape[0]
    A = np.zeros((3 * N, 3 * N))
    rhs = np.zeros((N, 3))
    diag = np.zeros(3 * N)
    for jac, metric, vec, _ in groups:
        A += normal_matrix(jac, metric)
        rhs += transpose_apply(jac, vec)
    for jac, w in scale_groups if scale_groups is not None else [(g[0], g[3]) for g in groups]:
        sq = np.einsum("skac,skac->skc", jac.blocks, jac.blocks) * w[:, None, None]  # (S, K, 3)
        for c in range(3):
            diag[c::3] += np.bincount(jac.nodes.ravel(), weights=sq[:, :, c].ravel(), minlength=N)
    mu = smoothing * float(np.mean(diag[diag > 0])) if (diag > 0).any() else smoothing
    A += np.kron(mu * LtL + 1e-9 * mu * np.eye(N), np.eye(3))
    free = ~np.asarray(fixed, dtype=bool).ravel()
    return A[np.ix_(free, free)], rhs.ravel()[free], np.flatnonzero(free)


def solve_system(system: tuple[FloatArray, FloatArray, IntArray], n_nodes: int) -> FloatArray:
    """The update (N, 3) of a ``(matrix, rhs, dofs)`` system (:func:`block_system`,
    :func:`sliding_system`): ``dofs`` are the free unknowns' node-major indices ``3 n + c``."""
    M, rhs, dofs = system
    x = np.zeros(3 * n_nodes)
    x[dofs] = np.linalg.solve(M, rhs)
    return x.reshape(n_nodes, 3)


def block_update(
    groups: list[tuple[SampleJacobian, FloatArray, FloatArray, FloatArray]],
    LtL: FloatArray,
    smoothing: float,
    fixed: NDArray[np.bool_],
    scale_groups: list[tuple[SampleJacobian, FloatArray]] | None = None,
) -> FloatArray:
    """The update (N, 3) of :func:`block_system` (its parameters)."""
    return solve_system(block_system(groups, LtL, smoothing, fixed, scale_groups), LtL.shape[0])


def data_metrics(
    residuals: FloatArray,
    sliding: float = 0.0,
    power: float = 2.0,
    hinge: tuple[float, float] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Metric (S, 3, 3), ``M r`` (S, 3) and point-to-point weight (S,) of one-way residuals
    ``residuals`` (S, 3) (sample → its projection, mm).

    * ``sliding`` σ: ``M = (1 − σ) I + σ n nᵀ`` with n the unit residual (point-to-plane share);
    * ``power`` p ≥ 2: an IRLS weight ``max(1, d / d_rms)^(p − 2)`` on each sample (d its
      distance, d_rms the RMS of all): samples farther than the RMS weigh more, towards an L^p
      data term above the RMS (L² below it);
    * ``hinge`` (τ mm, β): a second term ``β Σ max(0, d − τ)²``, linearised along n: it adds
      ``β n nᵀ`` to the metric and ``β (d − τ) n`` to ``M r`` of every sample farther than τ.
    """
    R = np.asarray(residuals, dtype=np.float64)
    d = np.linalg.norm(R, axis=1)
    n = np.where((d > 1e-12)[:, None], R / np.maximum(d, 1e-300)[:, None], 0.0)
    nn = n[:, :, None] * n[:, None, :]
    w = np.ones(d.size)
    if power != 2.0:
        rms = float(np.sqrt(np.mean(d**2)))
        w = np.maximum(1.0, d / max(rms, 1e-12)) ** (power - 2.0)
    metric = w[:, None, None] * ((1.0 - sliding) * np.eye(3)[None] + sliding * nn)
    vec = w[:, None] * R
    if hinge is not None:
        tau, beta = hinge
        h = np.where(d > tau, beta, 0.0)
        metric = metric + h[:, None, None] * nn
        vec = vec + (h * np.maximum(d - tau, 0.0))[:, None] * n
    return metric, vec, w


def sliding_update(
    W: FloatArray,
    R: FloatArray,
    plane: NDArray[np.bool_],
    sliding: float,
    A: FloatArray,
    fixed_c: NDArray[np.bool_],
) -> FloatArray:
    """The update (N, 3) of :func:`sliding_system` (its parameters)."""
    return solve_system(sliding_system(W, R, plane, sliding, A, fixed_c), W.shape[1])


def sliding_system(
    W: FloatArray,
    R: FloatArray,
    plane: NDArray[np.bool_],
    sliding: float,
    A: FloatArray,
    fixed_c: NDArray[np.bool_],
) -> tuple[FloatArray, FloatArray, IntArray]:
    """The system ``(matrix, rhs, dofs)`` (:func:`solve_system`) of the update with the rows
    ``plane`` (S,) point-to-plane by the share ``sliding``.

    Rows (S, N) ``W`` and residuals (S, 3) ``R``; ``A`` (N, N) is the point-to-point normal
    matrix plus the penalty (what the point-to-point update solves, per component), ``fixed_c``
    (N, 3) the fixed dofs. Along the unit residual n of a plane row the data term is kept whole;
    across it, only ``1 - sliding`` of it, so the normal matrix loses
    ``sliding (I - n n^T)`` of each such row's ``w w^T`` (coupling the components) and the
    right-hand side nothing (the residual has no part across itself).
    """
    N = W.shape[1]
    norm = np.linalg.norm(R, axis=1)
    n = np.where((norm > 1e-12)[:, None], R / np.maximum(norm, 1e-300)[:, None], 0.0)
    Wp = W[plane] * np.sqrt(sliding)
    n_p = n[plane]
    big = np.zeros((3 * N, 3 * N))
    WtW = Wp.T @ Wp
    for c in range(3):
        big[c * N : (c + 1) * N, c * N : (c + 1) * N] = A - WtW
        for d in range(3):
            blk = (Wp * (n_p[:, c] * n_p[:, d])[:, None]).T @ Wp
            big[c * N : (c + 1) * N, d * N : (d + 1) * N] += blk
    rhs = (W.T @ R).T.ravel()  # component-major, as ``big``
    free = ~fixed_c.T.ravel()
    k = np.flatnonzero(free)
    return big[np.ix_(free, free)], rhs[free], 3 * (k % N) + k // N  # node-major dofs
