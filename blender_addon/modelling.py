"""Control-mesh modelling on Blender objects: the bpy edge of :mod:`shared.modelling`.

Everything numerical is in ``shared/modelling`` (numpy only, tested without Blender); this module
reads a mesh object's topology and writes results back, keeping the add-on's object data
(:mod:`.mesh_bridge`: node ids, stored hexahedra, face sets, element sets, vertex groups) right.

Node identity across an edit: every vertex carries the integer attribute ``hermite_node``.
Blender copies it to vertices made by Extrude/Duplicate and interpolates it on Loop Cut, so an
id can appear on several vertices; the vertex still at the stored position keeps the old node,
the others are new nodes. Deleted or merged vertices take their node with them.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import bpy
import numpy as np

from . import mesh_bridge
from .mesh_tags import edge_vertices
from .shared.documents.errors import DocumentError
from .shared.modelling.extrusion import extrude_face_set, extrude_surface, wall_between
from .shared.modelling.hex_recovery import (
    Recovery,
    carry_sets,
    copied_cells,
    extrusion_edges,
    face_sets_from_quads,
    recover_hexes,
)
from .shared.modelling.loop_cut import propagate_loop_cut
from .shared.modelling.regularise_control import Regularised, regularise_control
from .shared.modelling.surface_fit import FitResult, fit_to_surfaces
from .shared.modelling.surface_projection import triangulate
from .shared.subdivision.control_mesh import ControlMesh
from .shared.subdivision.regularise import cell_quality

QUALITY_ATTR = "hermite_quality"  # FACE float: min corner scaled Jacobian of the face's hex
QUALITY_COLOUR = "hermite_quality_colour"  # CORNER byte colour of the same, red (bad) -> green


def _positions(mesh: bpy.types.Mesh) -> np.ndarray:
    co = np.empty(3 * len(mesh.vertices), dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def _polygons(mesh: bpy.types.Mesh) -> list[list[int]]:
    return [list(p.vertices) for p in mesh.polygons]


def _selected(mesh: bpy.types.Mesh, domain: str) -> np.ndarray:
    items = mesh.vertices if domain == "POINT" else mesh.polygons
    sel = np.zeros(len(items), dtype=bool)
    items.foreach_get("select", sel)
    return sel


def _control_of(obj: bpy.types.Object) -> ControlMesh:
    data = mesh_bridge.stored_document(obj)
    if mesh_bridge.kind_of(data) != "control":
        raise DocumentError(
            obj.name, "modelling edits need a control mesh (a template or an imported control mesh)"
        )
    return ControlMesh.from_dict(data)


def _node_ids(mesh: bpy.types.Mesh) -> np.ndarray:
    """The ``hermite_node`` attribute per vertex (-1 without one): the node it was made from."""
    attr = mesh.attributes.get(mesh_bridge.NODE_ATTR)
    ids = np.full(len(mesh.vertices), -1, dtype=np.int64)
    if attr is not None and attr.domain == "POINT":
        tmp = np.empty(len(mesh.vertices), dtype=np.int32)
        attr.data.foreach_get("value", tmp)
        ids = tmp.astype(np.int64)
    return ids


def _node_identity(obj: bpy.types.Object, stored: ControlMesh) -> np.ndarray:
    """``node_map[old node] = vertex index`` now, or -1 where the node's vertex is gone."""
    mesh = obj.data
    co = _positions(mesh).astype(np.float32)
    ids = _node_ids(mesh)
    node_map = np.full(stored.n_nodes, -1, dtype=np.int64)
    valid = (ids >= 0) & (ids < stored.n_nodes)
    at_home = valid & np.all(
        co == stored.nodes[np.clip(ids, 0, stored.n_nodes - 1)].astype(np.float32), axis=1
    )
    # vertices still at their stored position first, then any vertex with the id
    for v in np.concatenate([np.flatnonzero(at_home), np.flatnonzero(valid & ~at_home)]).tolist():
        if node_map[ids[v]] < 0:
            node_map[ids[v]] = v
    return node_map


def recover(obj: bpy.types.Object) -> tuple[Recovery, ControlMesh | None, list[str]]:
    """Recover the hexahedra of an edited control-mesh object (nothing is written).

    Returns
    -------
    recovery : Recovery
    control : ControlMesh or None
        The new control mesh (vertex index = node id), or None when something does not close
        into hexahedra (the recovery's stray lists say what).
    notes : list of str
        Sets that lost members.
    """
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    mesh = obj.data
    stored = _control_of(obj)
    X = _positions(mesh)
    node_map = _node_identity(obj, stored)
    # unmoved vertices keep their float64 stored coordinates (lossless, as mesh_bridge does)
    keep = node_map >= 0
    same = np.all(X[node_map[keep]].astype(np.float32) == stored.nodes[keep].astype(np.float32), axis=1)
    X[node_map[keep][same]] = stored.nodes[keep][same]
    node_sets = {}
    for g in obj.vertex_groups:
        members = [
            v.index for v in mesh.vertices if any(x.group == g.index and x.weight > 0 for x in v.groups)
        ]
        if members:
            node_sets[g.name] = np.asarray(members, dtype=np.int64)
    crease = stored.crease_edges
    crease = node_map[crease] if crease.size else crease
    crease = crease[np.all(crease >= 0, axis=1)] if crease.size else crease
    # A Loop Cut splits only the drawn quads of its ring: finish it through the cells first
    # (shared.modelling.loop_cut); without one, this passes the stored cells through.
    mesh_edges = edge_vertices(mesh)
    cut = propagate_loop_cut(
        X, node_map[stored.hexes], mesh_edges, stored.face_sets, stored.element_sets, node_sets, crease
    )
    X = cut.nodes
    # Blender's Extrude deletes an original face's edges that no other drawn face uses (a hex
    # wall's transmural edges at an extruded face), so the stored cells' edges between nodes that
    # survived the edit are added back to the graph (graph_edges does, less the cut ones).
    polys = _polygons(mesh)
    pieces = [cut.polygons([p]) for p in polys]
    origin = np.repeat(np.arange(len(polys)), np.asarray([len(x) for x in pieces], dtype=np.int64))
    graph = cut.graph_edges(mesh_edges)
    drawn = [q for x in pieces for q in x]
    r = recover_hexes(X, graph, drawn)
    source = np.concatenate([_node_ids(mesh), np.full(cut.n_added, -1, dtype=np.int64)])
    source[(source < 0) | (source >= stored.n_nodes)] = -1
    if r.stray_vertices.size:
        # Extrude of a face region leaves the new layer's inner vertices unjoined to the
        # vertices they came from (hex_recovery.extrusion_edges): join them and look again.
        joined = extrusion_edges(X, source, r.stray_vertices, node_map)
        if joined.size:
            r = recover_hexes(X, np.vstack([graph, joined]), drawn)
    r = replace(r, stray_polygons=np.unique(origin[r.stray_polygons]))  # back to mesh polygons
    if not r.complete or r.hexes.shape[0] == 0:
        return r, None, []
    faces, elements, notes = carry_sets(cut.hexes, r.hexes, cut.face_sets, cut.element_sets)
    # cells Duplicate / Mirror / Symmetrize copied from a member join its element sets
    for name, cells in copied_cells(stored.hexes, r.hexes, source, stored.element_sets).items():
        elements[name] = np.union1d(elements.get(name, np.zeros(0, dtype=np.int64)), cells)
        if elements[name].size >= stored.element_sets[name].size:  # copies took the lost members' place
            notes = [n for n in notes if not n.startswith(f"element set {name!r}:")]
    if cut.n_cut_cells:
        notes.insert(0, cut.summary())
    # face sets marked on the drawn polygons (Blender copies face attributes on extrude)
    flagged: dict[str, list[list[int]]] = {}
    for attr in mesh.attributes:
        if attr.name.startswith(mesh_bridge.FACE_SET_PREFIX) and attr.domain == "FACE":
            flags = np.zeros(len(mesh.polygons), dtype=bool)
            attr.data.foreach_get("value", flags)
            flagged[attr.name[len(mesh_bridge.FACE_SET_PREFIX) :]] = cut.polygons(
                [polys[i] for i in np.flatnonzero(flags)]
            )
    # Every face of a face set is drawn with the set's face attribute, so the drawn polygons are
    # the truth for sets that have one: Extrude moves "base" onto the new top faces (it copies
    # face attributes) and deletes the old ones; only sets without an attribute are carried.
    for name in flagged:
        faces.pop(name, None)
    notes = [n for n in notes if not any(n.startswith(f"face set {k!r}:") for k in flagged)]
    faces.update(face_sets_from_quads(r.hexes, flagged))
    node_sets = cut.node_sets
    crease = cut.crease_edges
    corners = node_map[stored.corner_nodes] if stored.corner_nodes.size else stored.corner_nodes
    corners = corners[corners >= 0]
    from .shared.subdivision.classify import element_lines

    if crease.size:  # keep creases that are still edges of the cells
        edges = {tuple(e) for e in element_lines(r.hexes, X.shape[0]).edges.tolist()}
        crease = np.asarray(
            [e for e in np.sort(crease, axis=1).tolist() if tuple(e) in edges], dtype=np.int64
        ).reshape(-1, 2)
    control = replace(
        stored,
        nodes=X,
        hexes=r.hexes,
        crease_edges=crease,
        corner_nodes=corners,
        node_sets=node_sets,
        face_sets=faces,
        element_sets=elements,
        cavities={k: v for k, v in stored.cavities.items() if v in faces},
        metadata={
            **stored.metadata,
            "hexes_recovered": "; ".join([r.summary(), *notes[: int(cut.n_cut_cells > 0)]]),
        },
    ).validated()
    return r, control, notes


def select_strays(obj: bpy.types.Object, r: Recovery) -> None:
    """Select what does not close into hexahedra, and nothing else (object mode; Edit Mode shows it).

    Through bmesh: selecting polygons alone would be undone by the edge selection on entering
    Edit Mode, and ``MeshEdges.foreach_set("select")`` crashes the 5.0.1 wheel.
    """
    import bmesh

    mesh = obj.data
    vsel = set(r.stray_vertices.tolist()) | set(r.stray_edges.reshape(-1).tolist())
    esel = {tuple(e) for e in np.sort(r.stray_edges, axis=1).tolist()}
    psel = set(r.stray_polygons.tolist())
    bm = bmesh.new()
    bm.from_mesh(mesh)
    for v in bm.verts:
        v.select = v.index in vsel
    for e in bm.edges:
        e.select = tuple(sorted((e.verts[0].index, e.verts[1].index))) in esel
    for f in bm.faces:
        f.select = False
    for f in bm.faces:
        if f.index in psel:
            f.select_set(True)
    bm.to_mesh(mesh)
    bm.free()
    mesh.update()


def replace_document(obj: bpy.types.Object, data: dict[str, Any] | ControlMesh) -> None:
    """Rebuild ``obj``'s mesh and object data from a document (object mode), keeping the object."""
    doc = data.to_dict() if hasattr(data, "to_dict") else data
    tmp = mesh_bridge.object_from_document(doc, f"{obj.name}.tmp")
    # Vertex group names live on the mesh (Blender >= 3.0): read the new groups before the swap,
    # and clear the old ones while the object still holds the old mesh; removing them after the
    # swap would strip the new mesh (shared with tmp) of its groups and weights.
    groups = [
        (g.name, [v.index for v in tmp.data.vertices if any(x.group == g.index for x in v.groups)])
        for g in tmp.vertex_groups
    ]
    obj.vertex_groups.clear()
    old = obj.data
    obj.data = tmp.data
    for name, members in groups:
        g = obj.vertex_groups.get(name) or obj.vertex_groups.new(name=name)
        g.add(members, 1.0, "REPLACE")
    for key in (mesh_bridge.DOCUMENT_PROP, mesh_bridge.KIND_PROP):
        obj[key] = tmp[key]
    bpy.data.objects.remove(tmp)
    if old.users == 0:
        bpy.data.meshes.remove(old)
    obj.data.name = obj.name


def thickness_of(obj: bpy.types.Object, thickness: float, group: str) -> np.ndarray:
    """Per-vertex thickness (mm): ``thickness`` times the vertex-group weight (1 without a group)."""
    n = len(obj.data.vertices)
    if not group:
        return np.full(n, float(thickness))
    g = obj.vertex_groups.get(group)
    if g is None:
        raise DocumentError("thickness_group", f"no vertex group {group!r} on {obj.name}")
    w = np.zeros(n)
    for v in obj.data.vertices:
        for x in v.groups:
            if x.group == g.index:
                w[v.index] = x.weight
    return float(thickness) * w


def extrude_selection(obj: bpy.types.Object, thickness: float, layers: int, group: str = "") -> ControlMesh:
    """A new control mesh from the selected quads of any mesh object, extruded along their normals."""
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    mesh = obj.data
    sel = _selected(mesh, "FACE")
    polys = [p for p, s in zip(_polygons(mesh), sel, strict=True) if s] or _polygons(mesh)
    if any(len(p) != 4 for p in polys):
        raise DocumentError(obj.name, "only quads can be extruded into hexahedra (select quad faces)")
    return extrude_surface(_positions(mesh), np.asarray(polys), thickness_of(obj, thickness, group), layers)


def wall_between_objects(inner: bpy.types.Object, outer: bpy.types.Object, layers: int) -> ControlMesh:
    """Hex layers between two quad-mesh objects of the same topology (vertex i faces vertex i)."""
    if len(inner.data.vertices) != len(outer.data.vertices):
        raise DocumentError(
            outer.name,
            f"has {len(outer.data.vertices)} vertices, {inner.name} "
            f"{len(inner.data.vertices)}: the two surfaces must have the same topology",
        )
    to_local = inner.matrix_world.inverted() @ outer.matrix_world
    B = _positions(outer.data)
    B = (np.asarray(to_local)[:3, :3] @ B.T).T + np.asarray(to_local)[:3, 3]
    return wall_between(_positions(inner.data), B, np.asarray(_polygons(inner.data)), layers)


def grow_face_set(obj: bpy.types.Object, face_set: str, thickness: float, layers: int) -> ControlMesh:
    """A layer grown on a face set of the object's control mesh, merged into it."""
    control = ControlMesh.from_dict(mesh_bridge.document_from_object(obj))
    return extrude_face_set(control, face_set, thickness, layers)


def target_triangles(target: bpy.types.Object, frame: bpy.types.Object) -> tuple[np.ndarray, np.ndarray]:
    """A target mesh object's vertices in ``frame``'s local coordinates (mm) and its triangles."""
    mesh = target.data
    to_local = frame.matrix_world.inverted() @ target.matrix_world
    V = _positions(mesh)
    V = (np.asarray(to_local)[:3, :3] @ V.T).T + np.asarray(to_local)[:3, 3]
    T = triangulate(_polygons(mesh))
    if T.shape[0] == 0:
        raise DocumentError(target.name, "the target has no faces (import the segmented surface as a mesh)")
    return V, T


def fit(
    obj: bpy.types.Object,
    target: bpy.types.Object,
    face_set: str,
    iterations: int,
    smoothing: float,
    progress=None,
    more: tuple[tuple[bpy.types.Object, str], ...] = (),
) -> FitResult:
    """Fit the object's control mesh so its derived Hermite surface on ``face_set`` meets ``target``.

    ``more`` adds (target, face set) pairs fitted in the same least-squares updates (a
    segmentation's epicardium beside its endocardium: fitted one after the other, the second fit
    would drag the first surface off its target; :func:`shared.modelling.surface_fit.fit_to_surfaces`).
    """
    control = ControlMesh.from_dict(mesh_bridge.document_from_object(obj))
    targets = [(fs, *target_triangles(t, obj)) for t, fs in ((target, face_set), *more)]
    return fit_to_surfaces(control, targets, iterations=iterations, smoothing=smoothing, progress=progress)


def regularise(obj: bpy.types.Object, selected_only: bool, **options: Any) -> Regularised:
    control = ControlMesh.from_dict(mesh_bridge.document_from_object(obj))
    only = None
    if selected_only:
        node = np.empty(len(obj.data.vertices), dtype=np.int32)
        obj.data.attributes[mesh_bridge.NODE_ATTR].data.foreach_get("value", node)
        only = node[_selected(obj.data, "POINT")].astype(np.int64)
    return regularise_control(control, only=only, **options)


def set_positions(obj: bpy.types.Object, control: ControlMesh) -> None:
    """Write new node positions of the same topology into the object and its stored document."""
    replace_document(obj, control)


def quality_overlay(obj: bpy.types.Object, worst: int = 0) -> np.ndarray:
    """Colour every drawn face by its hex's min corner scaled Jacobian; select the ``worst`` hexes.

    Returns the per-hex quality (E,). The colour runs red (≤ 0) → yellow (0.5) → green (1).
    """
    control = ControlMesh.from_dict(mesh_bridge.document_from_object(obj))
    q = cell_quality(control.nodes, control.hexes)
    mesh = obj.data
    el = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.attributes[mesh_bridge.ELEMENT_ATTR].data.foreach_get("value", el)
    per_face = q[el]
    attr = mesh.attributes.get(QUALITY_ATTR) or mesh.attributes.new(QUALITY_ATTR, "FLOAT", "FACE")
    attr.data.foreach_set("value", per_face.astype(np.float32))
    t = np.clip(per_face, 0.0, 1.0)
    rgba = np.stack([np.clip(2 - 2 * t, 0, 1), np.clip(2 * t, 0, 1), np.zeros_like(t), np.ones_like(t)], 1)
    # colour attributes live on points or face corners: every corner takes its face's colour
    loop_face = np.repeat(np.arange(len(mesh.polygons)), [p.loop_total for p in mesh.polygons])
    col = mesh.color_attributes.get(QUALITY_COLOUR) or mesh.color_attributes.new(
        QUALITY_COLOUR, "BYTE_COLOR", "CORNER"
    )
    col.data.foreach_set("color", rgba[loop_face].astype(np.float32).reshape(-1))
    mesh.color_attributes.active_color = col
    if worst > 0:
        bad = np.argsort(q)[:worst]
        mesh.polygons.foreach_set("select", np.isin(el, bad))
    return q
