"""Dirichlet constraints on node sets or face sets, per component and per derivative slot.

A constraint fixes chosen components of chosen *parameters* of the displacement field:

* ``labels="face"`` on a face set: every parameter that enters the face's trace (the
  element values of its four local nodes whose slot does not differentiate across the
  face), read off the local-to-global map with non-zero weight. Fixing those fixes the
  displacement on the whole face (for a single component too, when the face's plane is a
  coordinate plane: symmetry). At collapsed/extraordinary nodes this picks the ensemble
  g-parameters that the face actually uses.
* ``labels="all"``: every parameter of the set's nodes.
* ``labels=[...]``: named parameter labels (``x``, ``d1`` …, ``g1`` …) of the set's nodes —
  e.g. the paper's valve plane "x fixed, d/dy and d/dz of y, z zero" is two constraints.

Values: the value-slot (``x``) parameters get ``displacement`` (mm, at load fraction 1),
derivative parameters 0.

**Valve planes** (:class:`ValvePlane`, request ``{type: valve_plane, node_set, motion}``): the
annulus, a node set, moves only as a rigid body (``rigid``), in its plane (``in_plane``: two
translations in the plane and the rotation about its normal) or not at all (``fixed``),
including its nodes' derivative parameters, which rotate with the ring. Linear multi-point
constraints, small-rotation linearisation about the ring centroid ``c``::

    u_p = a + ω × (X_p − c)    for a position parameter X_p,
    u_p = ω × d_p              for a derivative parameter d_p (any label, version, ensemble g),

so ``u_ring = T z`` with master unknowns ``z = (a, ω)`` (rigid, 6) or ``(s1, s2, θ)`` with
``a = s1 t1 + s2 t2, ω = θ n`` (in plane, 3; ``t1, t2, n`` from the best-fit plane of the ring's
positions). ``fixed`` is the Dirichlet constraint "all parameters, all components, zero". The
ring's parameters leave the free set and the masters join the global unknowns
(:func:`solver_service.fem.dofmap.build_dofmap` composes ``T`` into the element triplets).
The linearisation is exact for the constraint space (it is a linear space), so a finite rotation
of the ring is admissible only to first order: large ring rotations stretch the ring by O(|ω|²).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shared.errors import DocumentError
from shared.mesh_document import LABEL_CODE, MeshDocument
from shared.topology import FACE_LOCAL_NODES


@dataclass(frozen=True)
class Constraint:
    """One Dirichlet constraint; see the module docstring."""

    node_set: str | None = None
    face_set: str | None = None
    components: tuple[int, ...] = (0, 1, 2)
    labels: str | tuple[str, ...] = "face"
    displacement: tuple[float, float, float] = (0.0, 0.0, 0.0)


def face_trace_parameters(mesh: MeshDocument, faces: NDArray[np.int64]) -> NDArray[np.int64]:
    """Parameters (sorted, unique) that determine the field on the faces (k, 2)."""
    emap = mesh.element_map
    axis = faces[:, 1] // 2
    nodes = FACE_LOCAL_NODES[faces[:, 1]]  # (k, 4)
    slots = np.arange(8)
    in_face = ((slots[None, :] >> axis[:, None]) & 1) == 0  # (k, 8)
    rows = (64 * faces[:, 0])[:, None, None] + 8 * nodes[:, :, None] + slots[None, None, :]
    rows = rows[np.broadcast_to(in_face[:, None, :], rows.shape)]
    hit = np.isin(emap.rows, rows) & (np.abs(emap.weights) > 1e-12 * np.abs(emap.weights).max())
    return np.unique(emap.params[hit])


def constrained_parameters(mesh: MeshDocument, c: Constraint, path: str) -> NDArray[np.int64]:
    """Parameter indices a constraint applies to; DocumentError (naming ``path``) on bad input."""
    if (c.node_set is None) == (c.face_set is None):
        raise DocumentError(path, "give exactly one of node_set or face_set")
    if c.face_set is not None:
        if c.face_set not in mesh.face_sets:
            raise DocumentError(
                f"{path}.face_set", f"unknown face set {c.face_set!r}; the mesh has {sorted(mesh.face_sets)}"
            )
        faces = mesh.face_sets[c.face_set]
        if c.labels == "face":
            return face_trace_parameters(mesh, faces)
        nodes = np.unique(mesh.elements[faces[:, 0][:, None], FACE_LOCAL_NODES[faces[:, 1]]])
    else:
        if c.node_set not in mesh.node_sets:
            raise DocumentError(
                f"{path}.node_set", f"unknown node set {c.node_set!r}; the mesh has {sorted(mesh.node_sets)}"
            )
        if c.labels == "face":
            raise DocumentError(
                f"{path}.labels", "'face' needs a face_set; use 'all' or a list of labels on a node set"
            )
        nodes = mesh.node_sets[c.node_set]
    on = np.isin(mesh.parameter_node, nodes)
    if c.labels == "all":
        return np.flatnonzero(on)
    if isinstance(c.labels, str):
        raise DocumentError(f"{path}.labels", f"expected 'face', 'all' or a list of labels, got {c.labels!r}")
    codes = []
    for i, name in enumerate(c.labels):
        if name not in LABEL_CODE:
            raise DocumentError(
                f"{path}.labels[{i}]", f"unknown parameter label {name!r}; known: {list(LABEL_CODE)}"
            )
        codes.append(LABEL_CODE[name])
    return np.flatnonzero(on & np.isin(mesh.parameter_label, codes))


def dirichlet(
    mesh: MeshDocument, constraints: Sequence[Constraint], path: str = "constraints", first_index: int = 0
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Fixed-dof mask (3P,) and prescribed values (3P,) at load fraction 1.

    Errors name ``{path}[first_index + k]`` for the k-th constraint.
    """
    P = mesh.n_parameters
    fixed = np.zeros(3 * P, dtype=bool)
    value = np.zeros(3 * P)
    is_x = mesh.parameter_label == LABEL_CODE["x"]
    for k, c in enumerate(constraints, start=first_index):
        where = f"{path}[{k}]"
        for i, comp in enumerate(c.components):
            if comp not in (0, 1, 2):
                raise DocumentError(f"{where}.components[{i}]", f"component must be 0, 1 or 2, got {comp!r}")
        params = constrained_parameters(mesh, c, where)
        for comp in c.components:
            dof = 3 * params + comp
            fixed[dof] = True
            value[dof] = np.where(is_x[params], c.displacement[comp], 0.0)
    return fixed, value


VALVE_MOTIONS = ("rigid", "in_plane", "fixed")
#: positions closer to a line than this fraction of the ring's size make the plane undefined
COLLINEAR_TOL = 1e-6


@dataclass(frozen=True)
class ValvePlane:
    """An annulus (node set) that moves rigidly, in its plane, or not at all."""

    node_set: str
    motion: str = "rigid"


@dataclass(frozen=True)
class MultiPointConstraints:
    """``u[slaves] = T z``: displacement dofs expressed through master unknowns.

    Attributes
    ----------
    slaves : (s,) int, sorted unique displacement dofs ``3 p + i`` that leave the free set.
    rows, masters, coef : (k,) COO entries of T: slave dof, master index in [0, n_masters), weight
        (mm per master unit: 1 for a translation, mm per rad for a rotation).
    n_masters : number of master unknowns (6 per rigid ring, 3 per in-plane ring).
    rings : per valve plane, (constraint index, node set, motion, first master, n masters, its
        displacement dofs (3 r,)); a slave with no entry in T is held at zero (a component the
        ring may not move, e.g. the normal one of an in-plane ring).
    """

    slaves: NDArray[np.int64]
    rows: NDArray[np.int64]
    masters: NDArray[np.int64]
    coef: NDArray[np.float64]
    n_masters: int
    rings: list[tuple[int, str, str, int, int, NDArray[np.int64]]] = field(default_factory=list)

    def expand(self, z: NDArray[np.float64], n_u: int) -> NDArray[np.float64]:
        """Slave displacements (n_u,) with zeros elsewhere, of master values ``z`` (n_masters,)."""
        return np.bincount(self.rows, weights=self.coef * z[self.masters], minlength=n_u)


def _cross_rows(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """(k, 3, 3) matrices M with ``M @ ω = ω × v`` (= −[v]× ω)."""
    M = np.zeros((v.shape[0], 3, 3))
    M[:, 0, 1], M[:, 0, 2] = v[:, 2], -v[:, 1]
    M[:, 1, 0], M[:, 1, 2] = -v[:, 2], v[:, 0]
    M[:, 2, 0], M[:, 2, 1] = v[:, 1], -v[:, 0]
    return M


def ring_modes(
    mesh: MeshDocument, plane: ValvePlane, path: str
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The ring's parameters (r,) and its admissible displacement modes (r, 3, m).

    ``m`` = 6 (rigid: a then ω) or 3 (in plane: s1, s2, θ); ``fixed`` gives m = 0.
    Raises DocumentError naming ``path`` for an unknown set or motion and a degenerate ring.
    """
    if plane.motion not in VALVE_MOTIONS:
        raise DocumentError(
            f"{path}.motion", f"unknown motion {plane.motion!r}; known: {list(VALVE_MOTIONS)}"
        )
    if plane.node_set not in mesh.node_sets:
        raise DocumentError(
            f"{path}.node_set", f"unknown node set {plane.node_set!r}; the mesh has {sorted(mesh.node_sets)}"
        )
    nodes = np.unique(mesh.node_sets[plane.node_set])
    params = np.flatnonzero(np.isin(mesh.parameter_node, nodes))
    if plane.motion == "fixed":
        return params, np.zeros((params.size, 3, 0))
    if nodes.size < 3:
        raise DocumentError(
            f"{path}.node_set",
            f"node set {plane.node_set!r} has {nodes.size} node(s); a valve plane needs 3 or more",
        )
    X = mesh.node_positions[nodes]
    c = X.mean(axis=0)
    _, sv, vt = np.linalg.svd(X - c)
    if sv[1] <= COLLINEAR_TOL * sv[0]:
        raise DocumentError(
            f"{path}.node_set",
            f"the nodes of {plane.node_set!r} are collinear (or coincide): the ring has no plane, so its "
            "rotation and normal are undefined",
        )
    is_x = mesh.parameter_label[params] == LABEL_CODE["x"]
    v = mesh.parameters[params] - np.where(is_x[:, None], c, 0.0)  # X - c, or the derivative itself
    modes = np.concatenate([np.where(is_x[:, None, None], np.eye(3), 0.0), _cross_rows(v)], axis=2)
    if plane.motion == "in_plane":
        t1, t2, n = vt
        B = np.zeros((6, 3))
        B[:3, 0], B[:3, 1], B[3:, 2] = t1, t2, n
        modes = modes @ B
    return params, modes


def _cat(parts: list[NDArray], dtype: type) -> NDArray:
    return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype=dtype)


def valve_planes(
    mesh: MeshDocument, planes: Sequence[tuple[int, ValvePlane]], path: str = "constraints"
) -> tuple[MultiPointConstraints, NDArray[np.bool_]]:
    """Multi-point constraints of rigid / in-plane rings, and the Dirichlet mask of fixed ones.

    ``planes``: (index in the request's constraint list, plane), for the error paths.
    """
    P = mesh.n_parameters
    fixed = np.zeros(3 * P, dtype=bool)
    owner = np.full(P, -1)
    rows, masters, coef, slaves, rings = [], [], [], [], []
    m0 = 0
    for k, plane in planes:
        where = f"{path}[{k}]"
        params, modes = ring_modes(mesh, plane, where)
        clash = owner[params] >= 0
        if clash.any():
            node = int(mesh.parameter_node[params[clash][0]])
            raise DocumentError(
                f"{where}.node_set",
                f"node {node} is also in the valve plane of {path}[{int(owner[params[clash][0]])}]; "
                "rings must not share nodes",
            )
        owner[params] = k
        dofs = (3 * params[:, None] + np.arange(3)).reshape(-1)
        if plane.motion == "fixed":
            fixed[dofs] = True
            rings.append((k, plane.node_set, plane.motion, m0, 0, dofs))
            continue
        m = modes.shape[2]
        T = modes.reshape(-1, m)  # (3 r, m), row 3 i + comp
        # round-off of the plane's frame (1e-17 normal parts of t1, t2) is dropped: exact zeros keep
        # the in-plane ring's normal displacement exactly zero and the triplets few
        T = np.where(np.abs(T) > 1e-13 * np.abs(T).max(axis=0), T, 0.0)
        r, j = np.nonzero(T)
        rows.append(dofs[r])
        masters.append(m0 + j)
        coef.append(T[r, j])
        slaves.append(dofs)
        rings.append((k, plane.node_set, plane.motion, m0, m, dofs))
        m0 += m
    mpc = MultiPointConstraints(
        slaves=np.unique(_cat(slaves, np.int64)),
        rows=_cat(rows, np.int64),
        masters=_cat(masters, np.int64),
        coef=_cat(coef, np.float64),
        n_masters=m0,
        rings=rings,
    )
    return mpc, fixed


def request_constraints(
    mesh: MeshDocument, constraints: Sequence[dict[str, Any]], path: str = "constraints"
) -> tuple[NDArray[np.bool_], NDArray[np.float64], MultiPointConstraints]:
    """Dirichlet mask and values (3P,) and the multi-point constraints of a request's list.

    Plain entries are :class:`Constraint` (Dirichlet); ``type: valve_plane`` ones
    :class:`ValvePlane`. A valve ring's dofs may not also be Dirichlet-constrained.
    """
    P = mesh.n_parameters
    fixed = np.zeros(3 * P, dtype=bool)
    value = np.zeros(3 * P)
    owner = np.full(3 * P, -1)
    planes = []
    for k, c in enumerate(constraints):
        if c.get("type") == "valve_plane":
            planes.append((k, ValvePlane(node_set=c["node_set"], motion=c["motion"])))
            continue
        labels = c.get("labels", "face" if c.get("face_set") is not None else "all")  # the parser's defaults
        one = Constraint(
            node_set=c.get("node_set"),
            face_set=c.get("face_set"),
            components=tuple(c.get("components", (0, 1, 2))),
            labels=labels if isinstance(labels, str) else tuple(labels),
            displacement=tuple(c.get("displacement", (0.0, 0.0, 0.0))),
        )
        f, v = dirichlet(mesh, [one], path, first_index=k)
        fixed |= f
        value[f] = v[f]
        owner[f] = k
    mpc, ring_fixed = valve_planes(mesh, planes, path)
    for k, plane in planes:
        params, _ = ring_modes(mesh, plane, f"{path}[{k}]")
        dofs = (3 * params[:, None] + np.arange(3)).reshape(-1)
        hit = owner[dofs] >= 0
        if hit.any():
            node = int(mesh.parameter_node[dofs[hit][0] // 3])
            raise DocumentError(
                f"{path}[{k}].node_set",
                f"node {node} of the valve plane is also fixed by {path}[{int(owner[dofs[hit][0]])}]; "
                "a ring's "
                "parameters are either Dirichlet-constrained or move with the ring, not both",
            )
    return fixed | ring_fixed, value, mpc


def ring_blocked_modes(mpc: MultiPointConstraints, modes: NDArray[np.float64]) -> NDArray[np.float64]:
    """The part of given global modes (3P, k) that the valve rings forbid, rows (·, k).

    For each ring with masters, ``M - T T⁺ M`` with ``M`` the modes on the ring's dofs: zero
    rows for a mode the ring allows (every rigid motion for a rigid ring; the in-plane ones for an
    in-plane ring). A mode ``c`` (k,) passes every ring iff ``rows @ c = 0``. Fixed rings are
    Dirichlet dofs and appear in the fixed mask instead.
    """
    out = [np.zeros((0, modes.shape[1]))]
    for _k, _name, _motion, m0, m, dofs in mpc.rings:
        if m == 0:
            continue
        sel = (mpc.masters >= m0) & (mpc.masters < m0 + m)
        T = np.zeros((dofs.size, m))
        T[np.searchsorted(dofs, mpc.rows[sel]), mpc.masters[sel] - m0] = mpc.coef[sel]
        M = modes[dofs]
        out.append(M - T @ np.linalg.lstsq(T, M, rcond=None)[0])
    return np.vstack(out)
