"""Walls from quad surfaces: extrude N hexahedral layers, or fill between two surfaces.

Both give **node columns** (one node per layer above every surface vertex), the structure the
layered subdivision scheme prefers (``../shared/docs/hermite-subdivision.md`` §3.5, V2), and
both return a validated :class:`~shared.subdivision.control_mesh.ControlMesh` with face sets
``inner`` (the input surface, local face ξ3 = 0 of the first layer), ``outer`` (ξ3 = 1 of the
last layer), ``rim`` (the side faces along the surface boundary, if it has one), node sets of
the same names (``rim`` = the boundary columns) and element sets ``layer_1 … layer_N``.

Quads are given as vertex **cycles** (Blender's polygon loops, counter-clockwise seen from the
side the normal points to). The extrusion direction is the area-weighted vertex normal of that
winding, so a surface whose normals point out of the cavity grows outwards.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..documents.errors import DocumentError
from ..subdivision.control_mesh import ControlMesh
from ..subdivision.orient import REFLECT_HEX, hex_centre_det

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
_TENSOR = np.array([0, 1, 3, 2])  # cycle (c00, c10, c11, c01) -> tensor (c00, c10, c01, c11)


def vertex_normals(nodes: FloatArray, quads: IntArray) -> FloatArray:
    """Unit area-weighted vertex normals (N, 3) of quads given as cycles (F, 4).

    The quad normal is ``(p2 − p0) × (p3 − p1)`` (twice the vector area of a planar quad);
    vertices of no quad get a zero vector.
    """
    p = nodes[quads]
    n_face = np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1])
    acc = np.zeros_like(nodes)
    for k in range(4):
        np.add.at(acc, quads[:, k], n_face)
    norm = np.linalg.norm(acc, axis=1)
    out = np.zeros_like(nodes)
    ok = norm > 0
    out[ok] = acc[ok] / norm[ok, None]
    return out


def _check_quads(nodes: FloatArray, quads: ArrayLike, path: str) -> IntArray:
    q = np.asarray(quads)
    if q.ndim != 2 or q.shape[1] != 4 or q.shape[0] == 0:
        raise DocumentError(
            path, f"expected a non-empty (F, 4) array of quad vertex cycles, got shape {q.shape}"
        )
    q = q.astype(np.int64)
    if q.min() < 0 or q.max() >= nodes.shape[0]:
        bad = int(np.flatnonzero((q < 0).any(1) | (q >= nodes.shape[0]).any(1))[0])
        raise DocumentError(f"{path}[{bad}]", f"vertex index out of range [0, {nodes.shape[0]})")
    srt = np.sort(q, axis=1)
    dup = np.flatnonzero(np.any(np.diff(srt, axis=1) == 0, axis=1))
    if dup.size:
        raise DocumentError(f"{path}[{int(dup[0])}]", "repeats a vertex (only quads can be extruded)")
    return q


def _boundary_edges(quads: IntArray) -> IntArray:
    e = np.concatenate([quads[:, [k, (k + 1) % 4]] for k in range(4)])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return e[cnt[inv.reshape(-1)] == 1]


def _layered(columns: FloatArray, quads: IntArray, used: IntArray, metadata: dict) -> ControlMesh:
    """Hexes between consecutive layers of ``columns`` (L+1, n_used, 3) over ``quads`` (F, 4)."""
    L = columns.shape[0] - 1
    n_used = used.size
    local = np.full(int(used.max()) + 1, -1, dtype=np.int64)
    local[used] = np.arange(n_used)
    qt = local[quads][:, _TENSOR]  # tensor order on the used vertices
    nodes = columns.reshape(-1, 3)
    hexes = np.concatenate(
        [np.concatenate([qt + k * n_used, qt + (k + 1) * n_used], axis=1) for k in range(L)]
    )
    F = quads.shape[0]
    det = hex_centre_det(nodes, hexes)
    if np.any(det <= 0) and not np.all(det < 0):
        if np.any(det == 0):
            worst = int(np.argmin(np.abs(det)))
        else:  # the minority sign folds
            minority = det < 0 if np.count_nonzero(det < 0) <= det.size // 2 else det > 0
            worst = int(np.flatnonzero(minority)[0])
        raise DocumentError(
            f"quads[{worst % F}]",
            f"the wall folds over itself at layer {worst // F + 1} (centre Jacobian {det[worst]:.3g}): "
            "reduce the thickness there or smooth the surface",
        )
    flip = det < 0
    hexes = np.where(flip[:, None], hexes[:, REFLECT_HEX], hexes)
    # local faces: xi3 = 0 is face 4, xi3 = 1 face 5; reflection in xi1 keeps them.
    elements = np.arange(hexes.shape[0])
    face_sets = {
        "inner": np.stack([elements[:F], np.full(F, 4)], axis=1),
        "outer": np.stack([elements[-F:], np.full(F, 5)], axis=1),
    }
    node_sets = {"inner": np.arange(n_used), "outer": L * n_used + np.arange(n_used)}
    bnd = _boundary_edges(quads)
    if bnd.shape[0]:
        rim_pairs = []
        edge_key = {tuple(sorted(e)) for e in bnd.tolist()}
        qt_global = quads[:, _TENSOR]
        # a side face of a hex is the one whose two surface vertices form a boundary edge
        side_faces = {0: (0, 2), 1: (1, 3), 2: (0, 1), 3: (2, 3)}  # local face -> tensor corners
        for f in range(F):
            for lf, (a, b) in side_faces.items():
                if tuple(sorted((int(qt_global[f, a]), int(qt_global[f, b])))) in edge_key:
                    for k in range(L):
                        e = k * F + f
                        lf_e = lf if not flip[e] or lf > 1 else 1 - lf
                        rim_pairs.append((e, lf_e))
        face_sets["rim"] = np.asarray(sorted(rim_pairs), dtype=np.int64).reshape(-1, 2)
        rim_v = local[np.unique(bnd)]
        node_sets["rim"] = np.concatenate([rim_v + k * n_used for k in range(L + 1)])
    element_sets = {f"layer_{k + 1}": np.arange(k * F, (k + 1) * F) for k in range(L)}
    return ControlMesh(
        nodes=nodes,
        hexes=hexes,
        node_sets=node_sets,
        face_sets=face_sets,
        element_sets=element_sets,
        metadata=metadata,
    ).validated()


def extrude_surface(
    nodes: ArrayLike, quads: ArrayLike, thickness: float | ArrayLike, layers: int = 1
) -> ControlMesh:
    """Extrude a quad surface into ``layers`` hex layers along its vertex normals.

    Parameters
    ----------
    nodes : (N, 3) float
        Surface vertex positions (mm).
    quads : (F, 4) int
        Quads as vertex cycles; their winding sets the normal direction.
    thickness : float or (N,) float
        Wall thickness (mm) along the normal, per vertex if an array (e.g. a vertex-group
        weight times a maximum); negative grows against the normal.
    layers : int
        Number of hex layers (≥ 1), equally spaced through the thickness.

    Returns
    -------
    ControlMesh
        Only the vertices used by ``quads`` appear, in increasing order, layer by layer.
    """
    X = np.asarray(nodes, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 3:
        raise DocumentError("nodes", f"expected an (N, 3) array, got shape {X.shape}")
    q = _check_quads(X, quads, "quads")
    if int(layers) < 1:
        raise DocumentError("layers", f"need at least one layer, got {layers}")
    t = np.broadcast_to(np.asarray(thickness, dtype=np.float64), (X.shape[0],))
    if not np.all(np.isfinite(t)):
        raise DocumentError("thickness", "must be finite")
    used = np.unique(q)
    if np.any(t[used] == 0):
        v = int(used[np.flatnonzero(t[used] == 0)[0]])
        raise DocumentError(f"thickness[{v}]", "is zero: the wall would be degenerate there")
    n = vertex_normals(X, q)[used]
    frac = np.arange(int(layers) + 1) / int(layers)
    columns = X[used][None] + frac[:, None, None] * (t[used][:, None] * n)[None]
    meta = {"generator": "hermite-heart extrude_surface", "layers": int(layers)}
    return _layered(columns, q, used, meta)


def wall_between(inner: ArrayLike, outer: ArrayLike, quads: ArrayLike, layers: int = 1) -> ControlMesh:
    """Hex layers between two quad surfaces of the same topology (e.g. endo- and epicardium).

    Parameters
    ----------
    inner, outer : (N, 3) float
        Vertex positions of the two surfaces; vertex i of one faces vertex i of the other.
    quads : (F, 4) int
        Shared quad cycles.
    layers : int
        Number of layers; intermediate nodes lie on the straight segment inner → outer.
    """
    A = np.asarray(inner, dtype=np.float64)
    B = np.asarray(outer, dtype=np.float64)
    if A.shape != B.shape or A.ndim != 2 or A.shape[1] != 3:
        raise DocumentError("outer", f"shape {B.shape} differs from the inner surface's {A.shape}")
    q = _check_quads(A, quads, "quads")
    if int(layers) < 1:
        raise DocumentError("layers", f"need at least one layer, got {layers}")
    used = np.unique(q)
    gap = np.linalg.norm(B[used] - A[used], axis=1)
    if np.any(gap == 0):
        v = int(used[np.flatnonzero(gap == 0)[0]])
        raise DocumentError(f"outer[{v}]", "coincides with the inner surface: zero wall thickness")
    frac = np.arange(int(layers) + 1) / int(layers)
    columns = A[used][None] + frac[:, None, None] * (B[used] - A[used])[None]
    meta = {"generator": "hermite-heart wall_between", "layers": int(layers)}
    return _layered(columns, q, used, meta)


def extrude_face_set(
    control: ControlMesh,
    face_set: str,
    thickness: float | ArrayLike,
    layers: int = 1,
    *,
    move_set: bool = True,
    element_set: str = "extruded",
) -> ControlMesh:
    """Grow new hex layers on a face set of a control mesh, merged into it.

    Parameters
    ----------
    control : ControlMesh
        A hexahedral control mesh.
    face_set : str
        The faces to extrude; they grow along their outward normals.
    thickness : float or (N,) float
        Per control node if an array (mm).
    layers : int
    move_set : bool
        Move ``face_set`` (and a node set of the same name) to the new outer surface, so an
        ``epicardium`` stays the epicardium after a layer is added outside it.
    element_set : str
        Name of the element set holding the new hexes (layer sets ``<name>_1 …`` too).

    Returns
    -------
    ControlMesh
        Old nodes and hexes first, unchanged; every other set kept.
    """
    if control.dim != 3:
        raise DocumentError("hexes", "face sets can only be extruded on a hexahedral control mesh")
    if face_set not in control.face_sets:
        raise DocumentError(
            "face_set", f"unknown face set {face_set!r}; the mesh has {sorted(control.face_sets)}"
        )
    from ..numerics.topology import FACE_LOCAL_NODES, FACE_NORMAL_SIGN

    faces = control.face_sets[face_set]
    grid = control.hexes[faces[:, 0][:, None], FACE_LOCAL_NODES[faces[:, 1]]]  # (k, 4) tensor order
    cyc = grid[:, _TENSOR]  # cycle with normal x_p x x_q
    inward = FACE_NORMAL_SIGN[faces[:, 1]] < 0
    cyc[inward] = cyc[inward][:, ::-1]
    # left-handed hexes flip the face normal too; orient() would have reflected them, so do the same
    det = hex_centre_det(control.nodes, control.hexes[faces[:, 0]])
    cyc[det < 0] = cyc[det < 0][:, ::-1]
    t = np.broadcast_to(np.asarray(thickness, dtype=np.float64), (control.n_nodes,))
    wall = extrude_surface(control.nodes, cyc, t, layers)
    used = np.unique(cyc)
    n, nu, L = control.n_nodes, used.size, int(layers)
    to_merged = np.concatenate([used, n + np.arange(L * nu)])
    hexes = np.vstack([control.hexes, to_merged[wall.hexes]])
    nodes = np.vstack([control.nodes, wall.nodes[nu:]])
    E0, F = control.hexes.shape[0], cyc.shape[0]
    face_sets = dict(control.face_sets)
    node_sets = dict(control.node_sets)
    if move_set:
        outer = wall.face_sets["outer"].copy()
        outer[:, 0] += E0
        face_sets[face_set] = outer
        if face_set in node_sets:
            node_sets[face_set] = to_merged[wall.node_sets["outer"]]
    element_sets = dict(control.element_sets)
    element_sets[element_set] = E0 + np.arange(L * F)
    for k in range(L):
        element_sets[f"{element_set}_{k + 1}"] = E0 + k * F + np.arange(F)
    meta = dict(control.metadata)
    meta["extruded"] = [*meta.get("extruded", []), {"face_set": face_set, "layers": L}]
    return replace(
        control,
        nodes=nodes,
        hexes=hexes,
        face_sets=face_sets,
        node_sets=node_sets,
        element_sets=element_sets,
        metadata=meta,
    ).validated()
