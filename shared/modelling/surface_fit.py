"""Fit a control mesh so that its *derived Hermite surface* matches an imaged surface.

What scaffold users do after building a scaffold: bring it onto a patient's segmented surface.
The control nodes are the unknowns, but what must fit is the smooth tricubic-Hermite surface
that :func:`shared.subdivision.derive.derive` makes from them, not the cage. Each iteration:

1. derive the Hermite mesh of the current control mesh;
2. sample its surface on the chosen face set at fixed (element, face, s, t) points;
3. project every sample onto the target triangle mesh (:mod:`.surface_projection`);
4. a regularised least-squares update of all control nodes,
   ``min_δ Σ_i |Σ_a w_ia δ_a − r_i|² + μ ‖L δ‖²``, where ``r_i`` is the sample's residual to its
   projection, ``w_ia`` the bilinear weight of face corner ``a`` at the sample (the interpolatory
   subdivision passes through the control nodes, so a corner's displacement moves the surface
   near it by about as much: a Gauss–Newton model of the subdivision-plus-fit map) and ``L`` the
   graph Laplacian of the control mesh's edges. The penalty acts on the *update*, so it damps
   and smooths each step without biasing the converged fit; it also carries the surface's motion
   into nodes off the face set (the other wall surface, interior nodes), keeping the wall whole.

It stops when the RMS distance changes by less than ``tol`` (relative) or after ``iterations``;
the history of RMS and max distances and the quality report of the final derivation come back.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..documents.errors import DocumentError
from ..documents.mesh_document import MeshDocument
from ..numerics.geometry import at_points
from ..numerics.topology import FACE_LOCAL_NODES, face_xi
from ..numerics.tricubic import tricubic_basis
from ..subdivision.classify import element_lines
from ..subdivision.control_mesh import ControlMesh
from ..subdivision.derive import derive
from ..subdivision.quality import QualityReport
from .fit_backtracking import BOUNDARY_LATTICE, LOCAL_RINGS, LOCAL_WIDEN, element_floors, element_quality
from .fit_backtracking import LOCAL_HALVINGS as LOCAL_HALVINGS
from .fit_backtracking import LOCAL_SLACK as LOCAL_SLACK
from .fit_backtracking import take_step as _step
from .fit_jacobian import (
    block_system,
    colouring,
    corner_jacobian,
    data_metrics,
    sample_jacobian,
    sliding_system,
    solve_system,
    supports,
)
from .fit_jacobian import sliding_update as _sliding_update
from .quality_constraint import QualityConstraint, constrained_update
from .surface_projection import project_to_mesh

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit_to_surface`.

    Attributes
    ----------
    control : ControlMesh
        The fitted control mesh.
    mesh : MeshDocument
        Its derived Hermite mesh.
    quality : QualityReport
        The quality report of that derivation.
    rms, max : list of float
        Distance of the surface samples to the target (mm) before each update and after the
        last one (length iterations + 1).
    """

    control: ControlMesh
    mesh: MeshDocument
    quality: QualityReport
    rms: list[float] = field(default_factory=list)
    max: list[float] = field(default_factory=list)
    per_target: dict[str, list[tuple[float, float]]] = field(default_factory=dict)

    def summary(self) -> str:
        return (
            f"fit in {len(self.rms) - 1} iterations: RMS {self.rms[0]:.3g} -> {self.rms[-1]:.3g} mm, "
            f"max {self.max[0]:.3g} -> {self.max[-1]:.3g} mm; min scaled Jacobian "
            f"{float(np.min(self.quality.min_scaled_jacobian)):.3g}"
            + (f"; {len(self.quality.inverted)} inverted" if self.quality.inverted else "")
            + (
                "".join(f"; {k} {v[-1][0]:.3g} / {v[-1][1]:.3g} mm" for k, v in self.per_target.items())
                if len(self.per_target) > 1
                else ""
            )
        )


def _samples(faces: NDArray[np.int64], n: int) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
    """Element, xi and bilinear corner weights (k, 4) of an n×n interior grid on each face."""
    g = (np.arange(n) + 0.5) / n
    s, t = np.meshgrid(g, g, indexing="ij")
    st = np.stack([s.ravel(), t.ravel()], axis=1)
    w = np.stack(
        [
            (1 - st[:, 0]) * (1 - st[:, 1]),
            st[:, 0] * (1 - st[:, 1]),
            (1 - st[:, 0]) * st[:, 1],
            st[:, 0] * st[:, 1],
        ],
        axis=1,
    )  # face grid order
    els, xis, ws = [], [], []
    for e, lf in faces.tolist():
        els.append(np.full(st.shape[0], e))
        xis.append(face_xi(lf, st))
        ws.append(w)
    return np.concatenate(els), np.vstack(xis), np.vstack(ws)


def surface_samples(mesh: MeshDocument, face_set: str, n: int = 4) -> FloatArray:
    """Points (k, 3) of the Hermite surface on ``face_set`` (an n×n grid per face)."""
    faces = mesh.face_sets[face_set]
    el, xi, _ = _samples(faces, n)
    pts, _ = at_points(mesh.element_values(), el, xi)
    return pts


def laplacian(hexes: NDArray[np.int64], n_nodes: int) -> FloatArray:
    """Graph Laplacian (N, N) of the control mesh's edges (dense: control meshes are small)."""
    edges = element_lines(hexes, n_nodes).edges
    L = np.zeros((n_nodes, n_nodes))
    np.add.at(L, (edges[:, 0], edges[:, 1]), -1.0)
    np.add.at(L, (edges[:, 1], edges[:, 0]), -1.0)
    L[np.diag_indices(n_nodes)] = -L.sum(axis=1)
    return L


def fit_to_surface(
    control: ControlMesh,
    face_set: str,
    target_vertices: ArrayLike,
    target_triangles: ArrayLike,
    *,
    iterations: int = 8,
    smoothing: float = 0.1,
    samples: int = 4,
    tol: float = 1e-3,
    fixed_nodes: ArrayLike | None = None,
    progress=None,
) -> FitResult:
    """Move ``control``'s nodes so its derived Hermite surface on ``face_set`` fits a target.

    Parameters
    ----------
    control : ControlMesh
        Hexahedral control mesh; ``face_set`` must be one of its face sets.
    target_vertices : (V, 3) float; target_triangles : (T, 3) int
        The imaged surface (mm), e.g. a segmentation's STL/OBJ/PLY as triangles.
    iterations : int
        At most this many updates.
    smoothing : float
        μ relative to the mean diagonal of the data term: larger is smoother and slower.
    samples : int
        Surface samples per face and direction.
    tol : float
        Stop when the RMS changes by less than this fraction.
    fixed_nodes : (k,) int, optional
        Control nodes that must not move (e.g. a valve ring).
    progress : callable(iteration, rms, max), optional

    Returns
    -------
    FitResult
    """
    return fit_to_surfaces(
        control,
        [(face_set, target_vertices, target_triangles)],
        iterations=iterations,
        smoothing=smoothing,
        samples=samples,
        tol=tol,
        fixed_nodes=fixed_nodes,
        progress=progress,
    )


def _same(system: tuple[FloatArray, FloatArray, NDArray[np.int64]]):
    """``system`` itself (the update's system, already built, handed on as a callable)."""
    return system


def _nearest(queries: FloatArray, points: FloatArray, chunk: int = 512) -> NDArray[np.int64]:
    """Index (Q,) of the nearest of ``points`` (P, 3) to each of ``queries`` (Q, 3), chunked."""
    pp = np.einsum("ij,ij->i", points, points)
    out = np.empty(queries.shape[0], dtype=np.int64)
    for s in range(0, queries.shape[0], chunk):
        q = queries[s : s + chunk]
        out[s : s + chunk] = np.argmin(pp[None, :] - 2.0 * q @ points.T, axis=1)
    return out


def fit_to_surfaces(
    control: ControlMesh,
    targets: Sequence[tuple[str, ArrayLike, ArrayLike]],
    *,
    iterations: int = 8,
    smoothing: float = 0.1,
    samples: int = 4,
    tol: float = 1e-3,
    fixed_nodes: ArrayLike | None = None,
    fixed_dofs: ArrayLike | None = None,
    min_scaled_jacobian: float = 0.0,
    backtrack: str = "global",
    two_way: float = 0.0,
    keep_floor: bool = False,
    sliding: float = 0.0,
    model: str = "corner",
    jacobian_every: int = 1,
    data_power: float = 2.0,
    hinge: tuple[float, float] | None = None,
    local_rings: int = LOCAL_RINGS,
    local_widen: int = LOCAL_WIDEN,
    quality_constraint: QualityConstraint | bool | None = None,
    boundary_quality: bool | int = False,
    progress=None,
) -> FitResult:
    """Fit several face sets at once, each to its own target (e.g. a segmentation's endo- and
    epicardium).

    Fitting the surfaces one after the other undoes the first: the Laplacian penalty carries each
    update across the wall (that is what keeps a one-surface fit's wall whole). Here the data terms
    of every ``(face_set, vertices, triangles)`` are summed in one least-squares update, so each
    surface is pulled onto its own target and the wall between them follows both. Parameters as
    :func:`fit_to_surface`; ``rms``/``max`` in the result are over all samples, ``per_target``
    gives each face set's history. ``fixed_dofs`` (k, 2) int: (node, axis) pairs that must not
    move along that axis, e.g. ``(n, 2)`` for every base node keeps a base plane z = const planar
    (what the valve planes need) while the rim slides in it. ``min_scaled_jacobian``: an update
    is shortened (halved, at most four times) until the derived mesh's minimum scaled Jacobian is
    at least this or the current one, whichever is less; 0 only refuses inverted elements.
    ``backtrack``: ``"global"`` shortens the whole update as just said; ``"local"`` instead halves
    the update only at the nodes of the elements that fall below the floor (and of two rings of
    elements round them), up to twenty times, so that a few bad elements near a fold do not
    stop the rest of the mesh from moving; if an element is still below after that, the update
    is set to zero on a region round it that grows by one ring a try (:data:`LOCAL_WIDEN` tries),
    and only then does the fit stop. An element already below the floor when the fit starts
    may lose at most :data:`LOCAL_SLACK` of its scaled Jacobian over the whole fit, and so may one
    that starts less than that above the floor; with ``keep_floor`` an element that starts at or
    above the floor stays there, so a start that meets the floor everywhere ends meeting it.
    ``two_way`` (>= 0): weight of a second data term, target -> surface: every target vertex pulls
    the nearest surface sample towards it (``two_way`` times the samples-to-vertices ratio per row,
    so 1 weighs both directions alike). The one-way term only pulls the surface onto the nearest
    target; it never moves the surface towards a part of the target that it does not yet cover
    (a chamber's far wall, an outflow tract), which the second term does. The reported RMS and
    max stay the one-way surface -> target distances.
    ``sliding`` (0..1): the share of each one-way residual's data term that only acts along the
    residual (point-to-plane: the sample's distance to the target's tangent plane at its
    projection, which lets the surface slide along the target); 0 is the point-to-point term
    above, 1 drops the tangential part altogether. The update then couples x, y and z (a 3N
    system instead of three N ones).
    ``model``: how a sample moves with the control nodes (:mod:`.fit_jacobian`): ``"corner"``
    (the bilinear corner weights above) or ``"exact"`` (the derivation's own Jacobian by forward
    differences, recomputed every ``jacobian_every`` updates; its first computation also finds
    each node's support, one derivation per node). ``data_power`` (>= 2) and ``hinge`` ((τ mm,
    β) or None) weigh the samples far from the target more
    (:func:`.fit_jacobian.data_metrics`); they and ``model="exact"`` solve the update as one 3N
    system, as ``sliding`` does. ``local_rings`` / ``local_widen``: the local backtracking's
    rings (:data:`LOCAL_RINGS`, :data:`LOCAL_WIDEN`); the update is zeroed on
    ``local_rings + 1 .. local_rings + local_widen`` rings in turn (1 and 6 fit the human
    four-chamber heart closer than the defaults 2 and 3: docs/anatomy.md, "The fitter's model").
    ``quality_constraint`` (a :class:`~.quality_constraint.QualityConstraint`, or True for its
    defaults): an update that would put an element under its floor is solved again with the
    linearised scaled Jacobians of the points near the floor as constraints
    (:func:`~.quality_constraint.constrained_update`); the backtracking then acts as before.
    ``boundary_quality`` (True, or the lattice n >= 2): an element's quality is its minimum over
    its Gauss points and, beside it with a floor of its own, over an n x n lattice on each face
    (:data:`BOUNDARY_LATTICE` for True; :func:`.fit_backtracking.element_quality`), in the
    backtracking's floors and the constraint's rows alike, so a fold on a face or an edge is
    refused too; False (default): Gauss points only.
    """
    if control.dim != 3:
        raise DocumentError("hexes", "fitting needs a hexahedral control mesh")
    if len(targets) == 0:
        raise DocumentError("targets", "give at least one (face set, target surface)")
    names = [str(t[0]) for t in targets]
    for i, name in enumerate(names):
        if name not in control.face_sets:
            raise DocumentError(
                f"targets[{i}].face_set" if len(targets) > 1 else "face_set",
                f"unknown face set {name!r}; the mesh has {sorted(control.face_sets)}",
            )
    if len(set(names)) != len(names):
        raise DocumentError("targets", f"each face set may have one target, got {names}")
    if not (0 < int(iterations) <= 100):
        raise DocumentError("iterations", f"must be in 1..100, got {iterations}")
    if not smoothing >= 0:
        raise DocumentError("smoothing", f"must be >= 0, got {smoothing}")
    if not two_way >= 0:
        raise DocumentError("two_way", f"must be >= 0, got {two_way}")
    if not 0.0 <= sliding <= 1.0:
        raise DocumentError("sliding", f"must lie in [0, 1], got {sliding}")
    if model not in ("corner", "exact"):
        raise DocumentError("model", f"must be 'corner' or 'exact', got {model!r}")
    if not (1 <= int(jacobian_every) <= 100):
        raise DocumentError("jacobian_every", f"must be in 1..100, got {jacobian_every}")
    if not data_power >= 2.0:
        raise DocumentError("data_power", f"must be >= 2, got {data_power}")
    if hinge is not None and not (len(hinge) == 2 and hinge[0] >= 0 and hinge[1] >= 0):
        raise DocumentError("hinge", f"expected (threshold mm >= 0, weight >= 0), got {hinge!r}")
    if not (0 <= int(local_rings) <= 10 and 0 <= int(local_widen) <= 10):
        raise DocumentError("local_rings", f"rings must be in 0..10, got {local_rings}, {local_widen}")
    rings = (int(local_rings), int(local_widen))
    if quality_constraint is True:
        quality_constraint = QualityConstraint()
    if not (quality_constraint in (None, False) or isinstance(quality_constraint, QualityConstraint)):
        raise DocumentError(
            "quality_constraint", f"expected QualityConstraint, True or None, got {quality_constraint!r}"
        )
    qc = quality_constraint if isinstance(quality_constraint, QualityConstraint) else None
    nb = BOUNDARY_LATTICE if boundary_quality is True else boundary_quality
    if not isinstance(nb, int) or nb == 1 or not 0 <= nb <= 20:
        raise DocumentError("boundary_quality", f"expected True, False or 2..20, got {boundary_quality!r}")
    blocks = model == "exact" or data_power != 2.0 or hinge is not None
    if backtrack not in ("global", "local"):
        raise DocumentError("backtrack", f"must be 'global' or 'local', got {backtrack!r}")
    surfaces = [(name, np.asarray(V, dtype=np.float64), np.asarray(T)) for name, V, T in targets]
    N = control.n_nodes
    L = laplacian(control.hexes, N)
    LtL = L.T @ L
    fixed = np.zeros(N, dtype=bool)
    if fixed_nodes is not None:
        fixed[np.asarray(fixed_nodes, dtype=np.int64)] = True
    fixed_c = np.repeat(fixed[:, None], 3, axis=1)
    if fixed_dofs is not None:
        fd = np.asarray(fixed_dofs, dtype=np.int64).reshape(-1, 2)
        if fd.size and (fd.min() < 0 or fd[:, 0].max() >= N or fd[:, 1].max() > 2):
            raise DocumentError("fixed_dofs", f"expected (node < {N}, axis 0..2) pairs")
        fixed_c[fd[:, 0], fd[:, 1]] = True
    rms_hist: list[float] = []
    max_hist: list[float] = []
    per_target: dict[str, list[tuple[float, float]]] = {name: [] for name in names}
    current = control
    mesh, quality = derive(current)
    sj_start = sj_now = element_quality(mesh, quality, nb)
    exact: dict = {}  # the exact model's samples, supports, colours and its last Jacobian
    for it in range(int(iterations) + 1):
        dist_all, res_all, W_rows, plane_rows = [], [], [], []
        corner_rows: list[tuple[NDArray[np.int64], FloatArray]] = []
        near_rows: list[tuple[NDArray[np.int64], float, FloatArray]] = []
        el_rows: list[NDArray[np.int64]] = []
        xi_rows: list[FloatArray] = []
        values = mesh.element_values()  # once per derivation, shared by every fitted face set
        for name, V, T in surfaces:
            faces = mesh.face_sets[name]
            el, xi, w = _samples(faces, samples)
            pts, _ = at_points(values, el, xi)
            proj, dist = project_to_mesh(pts, V, T)
            per_target[name].append((float(np.sqrt(np.mean(dist**2))), float(dist.max())))
            corners = mesh.elements[el[:, None], FACE_LOCAL_NODES[faces[:, 1].repeat(samples * samples)]]
            if blocks:
                offset = int(sum(r.size for r in el_rows))
                corner_rows.append((corners, w))
                el_rows.append(el)
                xi_rows.append(xi)
            else:
                W = np.zeros((pts.shape[0], N))
                np.add.at(W, (np.repeat(np.arange(pts.shape[0]), 4), corners.ravel()), w.ravel())
                W_rows.append(W)
            dist_all.append(dist)
            res_all.append(proj - pts)
            plane_rows.append(np.ones(pts.shape[0], dtype=bool))
            if two_way > 0:
                near = _nearest(V, pts)
                wt = np.sqrt(two_way * pts.shape[0] / V.shape[0])
                if blocks:
                    near_rows.append((offset + near, wt * wt, V - pts[near]))
                else:
                    res_all.append(wt * (V - pts[near]))
                    W_rows.append(wt * W[near])
                    plane_rows.append(np.zeros(V.shape[0], dtype=bool))
        dist = np.concatenate(dist_all)  # the one-way distances only
        rms_hist.append(float(np.sqrt(np.mean(dist**2))))
        max_hist.append(float(dist.max()))
        if progress is not None:
            progress(it, rms_hist[-1], max_hist[-1])
        if it == int(iterations) or (
            it > 0 and abs(rms_hist[-2] - rms_hist[-1]) <= tol * max(rms_hist[-2], 1e-12)
        ):
            break
        if blocks:
            if model == "exact":
                if "support" not in exact:
                    exact["el"] = np.concatenate(el_rows)
                    exact["phi"] = tricubic_basis(np.vstack(xi_rows))[0]
                    exact["support"] = supports(current, exact["el"], exact["phi"], ~fixed_c)
                    exact["colour"] = colouring(exact["support"], exact["el"].size)
                if it - exact.get("at", -(10**9)) >= int(jacobian_every):
                    exact["jac"] = sample_jacobian(
                        current, exact["el"], exact["phi"], ~fixed_c, exact["support"], exact["colour"]
                    )
                    exact["at"] = it
            corner = corner_jacobian(
                np.vstack([c for c, _ in corner_rows]), np.vstack([w for _, w in corner_rows]), N
            )
            jac = exact["jac"] if model == "exact" else corner
            metric, vec, wpp = data_metrics(np.vstack(res_all), sliding, data_power, hinge)
            groups = [(jac, metric, vec, wpp)]
            scale = [(corner, wpp)]  # μ from the corner model's diagonal, whichever model
            for rows, wt2, res in near_rows:
                ones = np.full(rows.size, wt2)
                groups.append((jac.rows(rows), ones[:, None, None] * np.eye(3)[None], wt2 * res, ones))
                scale.append((corner.rows(rows), ones))
            system = block_system(groups, LtL, smoothing, fixed_c, scale)
            delta = solve_system(system, N)
            if qc is not None:
                floors = element_floors(sj_start, sj_now, min_scaled_jacobian, backtrack, keep_floor)
                delta = constrained_update(
                    current, delta, partial(_same, system), quality, floors, ~fixed_c, qc, nb
                )
            stepped = _step(
                current,
                delta,
                quality,
                sj_start,
                min_scaled_jacobian,
                backtrack,
                keep_floor,
                rings,
                nb,
                sj_now,
            )
            if stepped is None:
                break
            current, mesh, quality = stepped
            sj_now = element_quality(mesh, quality, nb)
            continue
        W = np.vstack(W_rows)
        A = W.T @ W
        mu = smoothing * float(np.mean(np.diag(A)[np.diag(A) > 0]))
        A = A + mu * LtL + 1e-9 * mu * np.eye(N)
        R = np.vstack(res_all)
        delta = np.zeros((N, 3))
        if sliding > 0:
            delta = _sliding_update(W, R, np.concatenate(plane_rows), sliding, A, fixed_c)
        else:
            rhs = W.T @ R
            for c in range(3):
                free = ~fixed_c[:, c]
                delta[free, c] = np.linalg.solve(A[np.ix_(free, free)], rhs[free, c])
        if qc is not None:  # the same system as a 3N one (sliding 0: the three blocks of A)
            floors = element_floors(sj_start, sj_now, min_scaled_jacobian, backtrack, keep_floor)
            planes = np.concatenate(plane_rows)
            ask = partial(sliding_system, W, R, planes, sliding, A, fixed_c)
            delta = constrained_update(current, delta, ask, quality, floors, ~fixed_c, qc, nb)
        stepped = _step(
            current, delta, quality, sj_start, min_scaled_jacobian, backtrack, keep_floor, rings, nb, sj_now
        )
        if stepped is None:
            break
        current, mesh, quality = stepped
        sj_now = element_quality(mesh, quality, nb)
    return FitResult(
        control=current, mesh=mesh, quality=quality, rms=rms_hist, max=max_hist, per_target=per_target
    )
