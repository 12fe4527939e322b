"""Valve rings: annuli that move rigidly, in their plane, or not at all (multi-point constraints).

A valve plane (:class:`ValvePlane`, request ``{type: valve_plane, node_set, motion}``): the
annulus, a node set, moves only as a rigid body (``rigid``), in its plane (``in_plane``: two
translations in the plane and the rotation about its normal) or not at all (``fixed``),
including its nodes' derivative parameters, which rotate with the ring. The motion is exact for
finite rotations. Each ring has a state, stored as its master unknowns ``z`` among the global
unknowns: a translation ``a`` (mm) and a rotation ``R`` — a rotation vector θ (rad, ``R =
exp([θ]×)``, |θ| < π) for a rigid ring (6 masters ``(a, θ)``), the angle θ about the best-fit
plane's normal ``n`` for an in-plane ring (3 masters ``(s1, s2, θ)``, ``a = s1 t1 + s2 t2``).
Every ring parameter follows from the state exactly (``c`` the reference centroid)::

    x_p = c + a + R (X_p − c)    for a position parameter X_p,
    d_p = R D_p                  for a derivative parameter D_p (any label, cross derivatives,
                                 versions, ensemble g: each is a vector and rotates by R),

so pairwise node distances and the lengths and angles of the derivative vectors are those of
the reference to round-off, at any angle. Newton linearises about the current state with a
spatial spin δω (``δx_p = δa + δω × (x_p − c − a)``, ``δd_p = δω × d_p``): the ring's rows of the
map ``u_ring ≈ T(z) δz`` change with the state, :class:`MultiPointConstraints` gives them
(:meth:`~MultiPointConstraints.coef_at`) and :func:`solver_service.fem.dofmap.build_dofmap`
recomposes them into the element triplets' weights per state (the CSR pattern stays). A
correction is applied by :meth:`~MultiPointConstraints.retract` (``R ← exp([δω]×) R``,
``a ← a + δa``) and the slaves are recomputed from ``(a, R)``, so nothing drifts. The derivative
of ``T(z)ᵀ r`` along the spin adds the geometric term ``Σ_p (y_p r_pᵀ − (r_p·y_p) I)`` (``y_p`` the
parameter's current vector ``x_p − c − a`` or ``d_p``, ``r_p`` its residual) to the masters' block
of the reduced tangent (:meth:`~MultiPointConstraints.geometric`), which keeps Newton quadratic.
``fixed`` is the Dirichlet constraint "all parameters, all components, zero". The ring's
parameters leave the free set and the masters join the global unknowns.

**A translating plane** (``axial``, on a *face set*: ``{type: valve_plane, face_set, motion:
axial}``): the face stays flat and perpendicular to its normal ``n`` (a coordinate axis ``k``)
and moves along it as one, while its nodes move freely in the plane. One master ``w`` (mm): the
``k`` component of every position parameter of the face's trace is ``w``, that of every
in-face derivative parameter zero (so every point of the face has ``x_k = X_k + w``), the other
components are free unknowns. The map is linear and constant (``T`` has one entry per position,
no geometric term); the master's equation is the sum of the face's ``k`` forces, so its reaction
is the plane's resultant along the axis.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from shared.documents.errors import DocumentError
from shared.documents.mesh_document import LABEL_CODE, MeshDocument
from shared.numerics.topology import FACE_LOCAL_NODES

VALVE_MOTIONS = ("rigid", "in_plane", "fixed", "axial")
#: a translating (``axial``) plane's normal must be a coordinate axis to this tolerance
AXIS_TOLERANCE = 1e-9
#: positions closer to a line than this fraction of the ring's size make the plane undefined
COLLINEAR_TOL = 1e-6
#: components of the best-fit plane's unit frame below this are SVD round-off and set to zero, so
#: a ring in a coordinate plane keeps exact zeros (its in-plane motion has zero normal part)
FRAME_ROUNDOFF = 1e-12


@dataclass(frozen=True)
class ValvePlane:
    """An annulus (node set) that moves rigidly, in its plane, or not at all."""

    node_set: str | None
    motion: str = "rigid"
    face_set: str | None = None  # ``axial`` only: the face set that translates


@dataclass(frozen=True)
class Ring:
    """One rigid or in-plane ring: what its exact motion needs (module docstring).

    Attributes
    ----------
    index, node_set, motion : the request's constraint index, the node set, ``rigid``/``in_plane``.
    m0, m : its first master among the masters and their number (6 rigid, 3 in plane).
    params : (r,) its parameters; ``is_x`` (r,) which are positions.
    ref : (r, 3) reference vectors: ``X − c`` of a position, the derivative ``D`` itself (mm).
    c : (3,) reference centroid of the ring's nodes (mm); ``frame`` (3, 3) rows t1, t2, n of the
        best-fit plane (round-off components zeroed).
    dofs : (3 r,) its displacement dofs ``3 p + i`` (row ``3 i + comp`` of its T).
    coo : slice of its entries in :class:`MultiPointConstraints` ``rows/masters/coef``;
        ``coo_row`` (k,) their row in ``dofs``, ``coo_col`` (k,) their master in [0, m).
    """

    index: int
    node_set: str
    motion: str
    m0: int
    m: int
    params: NDArray[np.int64]
    is_x: NDArray[np.bool_]
    ref: NDArray[np.float64]
    c: NDArray[np.float64]
    frame: NDArray[np.float64]
    dofs: NDArray[np.int64]
    coo: slice
    coo_row: NDArray[np.int64]
    coo_col: NDArray[np.int64]
    axis: int = -1  # ``axial``: the normal's coordinate k (its dofs are ``3 p + k`` only)

    def rotation(self, z: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Translation a (3,) mm and ``R − I`` (3, 3) of the ring's masters ``z`` (m,).

        ``R − I`` directly (not R minus I): exact zeros stay exact (an in-plane ring's normal row)
        and a small rotation keeps its relative accuracy.
        """
        if self.motion == "rigid":
            theta = z[3:6]
            phi = float(np.linalg.norm(theta))
            S = _skew(theta)
            # sin φ/φ and (1 − cos φ)/φ² = ½ (sin(φ/2)/(φ/2))², both smooth at φ = 0
            return z[:3], np.sinc(phi / np.pi) * S + 0.5 * np.sinc(phi / (2 * np.pi)) ** 2 * (S @ S)
        t1, t2, n = self.frame
        S = _skew(n)
        return z[0] * t1 + z[1] * t2, np.sin(z[2]) * S + 2.0 * np.sin(0.5 * z[2]) ** 2 * (S @ S)

    def current(self, z: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Displacements (r, 3) of the ring's parameters and their current vectors y (r, 3):
        ``x_p − c − a = R (X_p − c)`` of a position, ``d_p = R D_p`` of a derivative (mm)."""
        if self.motion == "axial":  # (r, 1): the k component only; derivatives held at zero
            return np.where(self.is_x, z[0], 0.0)[:, None], self.ref[:, self.axis : self.axis + 1]
        a, RmI = self.rotation(z)
        turn = self.ref @ RmI.T
        return np.where(self.is_x[:, None], a, 0.0) + turn, self.ref + turn

    def tangent(self, y: NDArray[np.float64]) -> NDArray[np.float64]:
        """T (3 r, m): ring displacement increments per master increment (translation, spin) at the
        current vectors y (r, 3); ``axial``: (r, 1), constant."""
        if self.motion == "axial":
            return self.is_x[:, None].astype(np.float64)
        modes = np.concatenate([np.where(self.is_x[:, None, None], np.eye(3), 0.0), _cross_rows(y)], axis=2)
        if self.motion == "in_plane":
            t1, t2, n = self.frame
            B = np.zeros((6, 3))
            B[:3, 0], B[:3, 1], B[3:, 2] = t1, t2, n
            modes = modes @ B
        return modes.reshape(-1, self.m)


@dataclass(frozen=True)
class MultiPointConstraints:
    """The valve rings' slave dofs as functions of master unknowns ``z`` (module docstring).

    Attributes
    ----------
    slaves : (s,) int, sorted unique displacement dofs ``3 p + i`` that leave the free set.
    rows, masters, coef : (k,) COO entries of the linearised map T: slave dof, master index in
        [0, n_masters), weight at the reference state z = 0 (mm per master unit: 1 for a
        translation, mm per rad for a rotation). The pattern is structural — every entry a state
        can make non-zero, zeros included — so :meth:`coef_at` of any state fills the same entries.
    n_masters : number of master unknowns (6 per rigid ring, 3 per in-plane ring).
    rings : per valve plane, (constraint index, node set, motion, first master, n masters, its
        displacement dofs (3 r,)); a slave with no entry in T is held at zero (a component the
        ring may not move, e.g. the normal one of an in-plane ring whose plane is a coordinate one).
    kinematics : the :class:`Ring` of every rigid or in-plane ring.
    """

    slaves: NDArray[np.int64]
    rows: NDArray[np.int64]
    masters: NDArray[np.int64]
    coef: NDArray[np.float64]
    n_masters: int
    rings: list[tuple[int, str, str, int, int, NDArray[np.int64]]] = field(default_factory=list)
    kinematics: list[Ring] = field(default_factory=list)

    def displacements(self, z: NDArray[np.float64], n_u: int) -> NDArray[np.float64]:
        """Exact slave displacements (n_u,), zeros elsewhere, of master values ``z`` (n_masters,)."""
        u = np.zeros(n_u)
        for ring in self.kinematics:
            u[ring.dofs] = ring.current(z[ring.m0 : ring.m0 + ring.m])[0].reshape(-1)
        return u

    def coef_at(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """Weights (k,) of T's entries linearised at state ``z``: the spin form
        ``δx = δa + δω × (x − c − a)``, ``δd = δω × d``."""
        coef = np.zeros(self.coef.shape)
        for ring in self.kinematics:
            _, y = ring.current(z[ring.m0 : ring.m0 + ring.m])
            coef[ring.coo] = ring.tangent(y)[ring.coo_row, ring.coo_col]
        return coef

    def retract(self, z: NDArray[np.float64], dz: NDArray[np.float64]) -> NDArray[np.float64]:
        """The state after the correction ``dz`` (translations, spins) from ``z``: ``a + δa`` and
        ``R ← exp([δω]×) R`` (a rigid ring's rotation vector recomposed; an in-plane ring turns
        about a fixed normal, so its angle adds)."""
        from scipy.spatial.transform import Rotation

        out = z + dz
        for ring in self.kinematics:
            if ring.motion == "rigid":
                w = slice(ring.m0 + 3, ring.m0 + 6)
                out[w] = (Rotation.from_rotvec(dz[w]) * Rotation.from_rotvec(z[w])).as_rotvec()
        return out

    def geometric(self, z: NDArray[np.float64], r_u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Values (h,) at :meth:`geometric_entries` of ∂(T(z)ᵀ r)/∂δz at fixed r: per rigid ring
        ``Σ_p (y_p r_pᵀ − (r_p·y_p) I)`` on its spin block (row: torque component, column: spin);
        ``nᵀ(·)n`` for an in-plane ring's angle. ``r_u`` (n_u,): the residual at the slave dofs.

        With ``g_ω = Σ y_p × r_p`` the ring's torque residual, ``d/dδω (y × r) = (δω × y) × r``
        gives the matrix. Its symmetric part ``½(y rᵀ + r yᵀ) − (r·y) I`` is the second variation
        of the pulled-back potential; the skew part ``½ [g_ω]×`` vanishes at equilibrium. Newton
        uses the whole (the exact Jacobian of the spin-form residual it iterates on).
        """
        out = []
        for ring in self.kinematics:
            if ring.motion == "axial":  # linear and constant: no geometric term
                continue
            _, y = ring.current(z[ring.m0 : ring.m0 + ring.m])
            r = r_u[ring.dofs].reshape(-1, 3)
            H = y.T @ r - float(np.sum(r * y)) * np.eye(3)
            if ring.motion == "rigid":
                out.append(H.reshape(-1))
            else:
                n = ring.frame[2]
                out.append(np.array([n @ H @ n]))
        return np.concatenate(out) if out else np.zeros(0)

    def geometric_entries(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(row master, column master) (h,) of :meth:`geometric`'s values."""
        rows, cols = [], []
        for ring in self.kinematics:
            if ring.motion == "axial":
                continue
            if ring.motion == "rigid":
                i, j = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
                rows.append(ring.m0 + 3 + i.reshape(-1))
                cols.append(ring.m0 + 3 + j.reshape(-1))
            else:
                rows.append(np.array([ring.m0 + 2]))
                cols.append(np.array([ring.m0 + 2]))
        return _cat(rows, np.int64), _cat(cols, np.int64)

    def fit(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Master values (n_masters,) of the rigid (in-plane) motion nearest to the ring
        displacements in ``u`` (n_u,), fitted to the ring's positions (Kabsch; 2-D Procrustes in
        the plane): exact for a rigid motion (to resume from stored nodal parameters)."""
        from scipy.spatial.transform import Rotation

        z = np.zeros(self.n_masters)
        for ring in self.kinematics:
            if ring.motion == "axial":  # the mean normal displacement of the positions
                z[ring.m0] = float(np.mean(u[ring.dofs][ring.is_x]))
                continue
            P = ring.ref[ring.is_x]
            Q = P + u[ring.dofs].reshape(-1, 3)[ring.is_x]  # current x − c
            Pc, Qc = P - P.mean(axis=0), Q - Q.mean(axis=0)
            if ring.motion == "rigid":
                U, _, Vt = np.linalg.svd(Pc.T @ Qc)
                D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
                R = Vt.T @ D @ U.T
                z[ring.m0 : ring.m0 + 3] = Q.mean(axis=0) - R @ P.mean(axis=0)
                z[ring.m0 + 3 : ring.m0 + 6] = Rotation.from_matrix(R).as_rotvec()
            else:
                t1, t2, n = ring.frame
                angle = np.arctan2(
                    np.sum(np.cross(Pc, Qc) @ n), np.sum(Pc * Qc) - np.sum((Pc @ n) * (Qc @ n))
                )
                z[ring.m0 + 2] = angle
                _, RmI = ring.rotation(z[ring.m0 : ring.m0 + 3])
                shift = Q.mean(axis=0) - P.mean(axis=0) - RmI @ P.mean(axis=0)
                z[ring.m0], z[ring.m0 + 1] = shift @ t1, shift @ t2
        return z


def _skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """[v]× (3, 3): ``[v]× w = v × w``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _cross_rows(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """(k, 3, 3) matrices M with ``M @ ω = ω × v`` (= −[v]× ω)."""
    M = np.zeros((v.shape[0], 3, 3))
    M[:, 0, 1], M[:, 0, 2] = v[:, 2], -v[:, 1]
    M[:, 1, 0], M[:, 1, 2] = -v[:, 2], v[:, 0]
    M[:, 2, 0], M[:, 2, 1] = v[:, 1], -v[:, 0]
    return M


def _ring_geometry(mesh: MeshDocument, plane: ValvePlane, path: str):
    """(params (r,), is_x (r,), c (3,), frame (3, 3) or None for ``fixed``); DocumentError naming
    ``path`` for an unknown set or motion and a degenerate ring."""
    if plane.motion not in VALVE_MOTIONS:
        raise DocumentError(
            f"{path}.motion", f"unknown motion {plane.motion!r}; known: {list(VALVE_MOTIONS)}"
        )
    if plane.motion == "axial":
        return _axial_geometry(mesh, plane, path)
    if plane.node_set not in mesh.node_sets:
        raise DocumentError(
            f"{path}.node_set", f"unknown node set {plane.node_set!r}; the mesh has {sorted(mesh.node_sets)}"
        )
    nodes = np.unique(mesh.node_sets[plane.node_set])
    params = np.flatnonzero(np.isin(mesh.parameter_node, nodes))
    is_x = mesh.parameter_label[params] == LABEL_CODE["x"]
    if plane.motion == "fixed":
        return params, is_x, None, None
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
    frame = np.where(np.abs(vt) > FRAME_ROUNDOFF, vt, 0.0)
    return params, is_x, c, frame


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


def _axial_geometry(mesh: MeshDocument, plane: ValvePlane, path: str):
    """A translating plane's face-trace parameters (r,), is_x (r,), the face nodes' centroid (3,)
    and the frame (rows t1, t2, n) of its coordinate normal; DocumentError naming ``path``."""
    if plane.face_set is None:
        raise DocumentError(f"{path}.face_set", "a translating (axial) valve plane needs its face set")
    if plane.face_set not in mesh.face_sets:
        raise DocumentError(
            f"{path}.face_set", f"unknown face set {plane.face_set!r}; the mesh has {sorted(mesh.face_sets)}"
        )
    faces = np.asarray(mesh.face_sets[plane.face_set], dtype=np.int64)
    nodes = np.unique(mesh.elements[faces[:, 0][:, None], FACE_LOCAL_NODES[faces[:, 1]]])
    X = mesh.node_positions[nodes]
    c = X.mean(axis=0)
    _, sv, vt = np.linalg.svd(X - c)
    if nodes.size < 3 or sv[1] <= COLLINEAR_TOL * sv[0]:
        raise DocumentError(f"{path}.face_set", f"the face set {plane.face_set!r} spans no plane")
    n = vt[2]
    k = int(np.argmax(np.abs(n)))
    if abs(abs(n[k]) - 1.0) > AXIS_TOLERANCE or sv[2] > AXIS_TOLERANCE * sv[0]:
        raise DocumentError(
            f"{path}.face_set",
            f"a translating valve plane needs face set {plane.face_set!r} flat in a coordinate plane; its "
            f"normal is {np.round(n, 6).tolist()} (use 'fixed')",
        )
    params = face_trace_parameters(mesh, faces)  # the same parameters a Dirichlet face holds
    is_x = mesh.parameter_label[params] == LABEL_CODE["x"]
    frame = np.zeros((3, 3))
    frame[0, (k + 1) % 3], frame[1, (k + 2) % 3], frame[2, k] = 1.0, 1.0, 1.0
    return params, is_x, c, frame


def ring_modes(
    mesh: MeshDocument, plane: ValvePlane, path: str
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The ring's parameters (r,) and its admissible displacement modes at the reference (r, 3, m):
    the tangent space of its rigid (in-plane) motions at the identity.

    ``m`` = 6 (rigid: a then ω) or 3 (in plane: s1, s2, θ); ``fixed`` gives m = 0; ``axial``
    m = 1 (the translation along the normal; its in-plane components are free, not modes).
    Raises DocumentError naming ``path`` for an unknown set or motion and a degenerate ring.
    """
    params, is_x, c, frame = _ring_geometry(mesh, plane, path)
    if plane.motion == "fixed":
        return params, np.zeros((params.size, 3, 0))
    ring = _make_ring(mesh, 0, plane, 0, params, is_x, c, frame)
    if plane.motion == "axial":
        modes = np.zeros((params.size, 3, 1))
        modes[:, ring.axis, 0] = is_x
        return params, modes
    return params, ring.tangent(ring.ref).reshape(params.size, 3, ring.m)


def _make_ring(mesh, k, plane, m0, params, is_x, c, frame, coo=slice(0, 0), row=None, col=None) -> Ring:
    ref = mesh.parameters[params] - np.where(is_x[:, None], c, 0.0)  # X - c, or the derivative itself
    empty = np.zeros(0, dtype=np.int64)
    if plane.motion == "axial":
        axis = int(np.argmax(np.abs(frame[2])))
        return Ring(
            index=k,
            node_set=plane.face_set or "",
            motion="axial",
            m0=m0,
            m=1,
            params=params,
            is_x=is_x,
            ref=ref,
            c=c,
            frame=frame,
            dofs=3 * params + axis,
            coo=coo,
            coo_row=empty if row is None else row,
            coo_col=empty if col is None else col,
            axis=axis,
        )
    return Ring(
        index=k,
        node_set=plane.node_set,
        motion=plane.motion,
        m0=m0,
        m=6 if plane.motion == "rigid" else 3,
        params=params,
        is_x=is_x,
        ref=ref,
        c=c,
        frame=frame,
        dofs=(3 * params[:, None] + np.arange(3)).reshape(-1),
        coo=coo,
        coo_row=empty if row is None else row,
        coo_col=empty if col is None else col,
    )


def _structure(ring: Ring) -> NDArray[np.bool_]:
    """(3 r, m) entries of T that some state can make non-zero (rows ``3 i + comp``)."""
    r = ring.params.size
    if ring.motion == "axial":  # one weight per position: its normal component is the master
        return ring.is_x[:, None].copy()
    comp = np.arange(3)
    spin = comp[:, None] != comp[None, :]  # (ω × y)_k has no ω_k term
    if ring.motion == "rigid":
        mask = np.zeros((r, 3, 6), dtype=bool)
        mask[:, :, :3] = ring.is_x[:, None, None] & np.eye(3, dtype=bool)
        mask[:, :, 3:] = spin
        return mask.reshape(-1, 6)
    t1, t2, n = ring.frame
    mask = np.zeros((r, 3, 3), dtype=bool)
    mask[:, :, 0] = ring.is_x[:, None] & (t1 != 0.0)
    mask[:, :, 1] = ring.is_x[:, None] & (t2 != 0.0)
    # (n × y)_k = n_k+1 y_k+2 − n_k+2 y_k+1: structurally zero only where both of n's others are
    mask[:, :, 2] = (np.abs(n[(comp + 1) % 3]) + np.abs(n[(comp + 2) % 3]) > 0.0)[None, :]
    return mask.reshape(-1, 3)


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
    rows, masters, coef, slaves, rings, kin = [], [], [], [], [], []
    m0 = n_coo = 0
    for k, plane in planes:
        where = f"{path}[{k}]"
        params, is_x, c, frame = _ring_geometry(mesh, plane, where)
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
            rings.append((k, str(plane.node_set or plane.face_set), plane.motion, m0, 0, dofs))
            continue
        ring = _make_ring(mesh, k, plane, m0, params, is_x, c, frame)
        dofs = ring.dofs  # an axial plane's slaves: the normal components only
        r, j = np.nonzero(_structure(ring))
        ring = replace(ring, coo=slice(n_coo, n_coo + r.size), coo_row=r, coo_col=j)
        rows.append(dofs[r])
        masters.append(m0 + j)
        coef.append(ring.tangent(ring.ref)[r, j])
        slaves.append(dofs)
        rings.append((k, str(plane.node_set or plane.face_set), plane.motion, m0, ring.m, dofs))
        kin.append(ring)
        m0 += ring.m
        n_coo += r.size
    mpc = MultiPointConstraints(
        slaves=np.unique(_cat(slaves, np.int64)),
        rows=_cat(rows, np.int64),
        masters=_cat(masters, np.int64),
        coef=_cat(coef, np.float64),
        n_masters=m0,
        rings=rings,
        kinematics=kin,
    )
    return mpc, fixed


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
