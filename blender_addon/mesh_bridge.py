"""Documents ⇄ Blender mesh objects: the only module that reads or writes bpy mesh data.

A hexahedral document (a heart-mesh document, or a control mesh) becomes a mesh object whose
vertices are the document's nodes and whose polygons are the faces :func:`.hex_faces.display_faces`
draws. What Blender has no place for is kept as object data that survives save/reload:

========================  ============================  ==========================================
what                      where                         why
========================  ============================  ==========================================
node id of each vertex    POINT int ``hermite_node``    vertex edits and reorderings keep topology
hexahedra                 mesh ID prop ``hermite_hexes``  node ids, flat (E*8,); no hex domain exists
(element, local face)     FACE int ``hermite_element``,   a face selection turns into a face set
                          ``hermite_local_face``
face sets                 FACE bool ``face_set:<name>``   marked with Blender's own selection tools
node sets                 vertex groups                   painted/assigned with Blender's tools
element sets (regions)    mesh ID prop ``hermite_element_sets``
the whole document        object ID prop ``hermite_document`` (:mod:`.document_blob`)
========================  ============================  ==========================================

Export is lossless: a vertex whose float32 coordinate still equals the stored float64 position
rounded to float32 keeps the stored value; a moved vertex contributes its new coordinate.
Lengths are mm in the object's local frame (one Blender unit = 1 mm).
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np

from . import document_blob
from .hex_faces import display_faces, hex_edges, same_pairs
from .mesh_tags import edge_vertices, read_tags, write_tags
from .shared.documents.errors import DocumentError
from .shared.documents.mesh_document import FORMAT as MESH_FORMAT
from .shared.documents.mesh_document import MeshDocument
from .shared.subdivision.control_mesh import ControlMesh

NODE_ATTR = "hermite_node"
ELEMENT_ATTR = "hermite_element"
LOCAL_FACE_ATTR = "hermite_local_face"
FACE_SET_PREFIX = "face_set:"
HEXES_PROP = "hermite_hexes"
ELEMENT_SETS_PROP = "hermite_element_sets"
DOCUMENT_PROP = "hermite_document"
KIND_PROP = "hermite_kind"  # "mesh" (heart-mesh document) or "control"


def _as_dict(doc: Any) -> dict[str, Any]:
    return doc.to_dict() if hasattr(doc, "to_dict") else dict(doc)


def _hex_view(data: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Node positions (N, 3) and hexahedra (E, 8) of either document kind (validated)."""
    if data.get("format") == MESH_FORMAT:
        doc = MeshDocument.from_dict(data)
        return doc.node_positions, doc.elements
    control = ControlMesh.from_dict(data)
    if control.dim != 3:
        raise DocumentError(
            "hexes",
            "quad-surface control meshes cannot be edited in Blender yet; give a hexahedral control mesh",
        )
    return control.nodes, control.hexes


def kind_of(data: dict[str, Any]) -> str:
    return "mesh" if data.get("format") == MESH_FORMAT else "control"


def object_from_document(
    doc: Any, name: str, collection: bpy.types.Collection | None = None
) -> bpy.types.Object:
    """Create a mesh object showing ``doc`` (a MeshDocument, control mesh or their ``to_dict()``)."""
    data = _as_dict(doc)
    positions, elements = _hex_view(data)
    polygons, pairs = display_faces(elements, data.get("face_sets", {}))
    mesh = bpy.data.meshes.new(name)
    # Every hex edge is drawn (interior ones as loose wire edges), so the mesh's edge graph holds
    # the whole hex topology: after Blender's own topology edits the cells are recovered from it
    # (Update Hexes, :mod:`.modelling`), like HexBlender's full wireframe.
    mesh.from_pydata(positions.tolist(), hex_edges(elements).tolist(), polygons)
    mesh.update()
    _set_int(mesh, NODE_ATTR, "POINT", np.arange(positions.shape[0]))
    _set_int(mesh, ELEMENT_ATTR, "FACE", pairs[:, 0])
    _set_int(mesh, LOCAL_FACE_ATTR, "FACE", pairs[:, 1])
    mesh[HEXES_PROP] = elements.reshape(-1).tolist()
    for set_name, faces in data.get("face_sets", {}).items():
        _write_face_set(mesh, set_name, pairs, np.asarray(faces).reshape(-1, 2))
    mesh[ELEMENT_SETS_PROP] = {k: np.asarray(v).tolist() for k, v in data.get("element_sets", {}).items()}
    obj = bpy.data.objects.new(name, mesh)
    for set_name, nodes in data.get("node_sets", {}).items():
        obj.vertex_groups.new(name=set_name).add(np.asarray(nodes).tolist(), 1.0, "REPLACE")
    if kind_of(data) == "control":
        write_tags(
            mesh,
            np.asarray(data.get("crease_edges", np.zeros((0, 2))), dtype=np.int64).reshape(-1, 2),
            np.asarray(data.get("corner_nodes", []), dtype=np.int64).reshape(-1),
        )
    obj[DOCUMENT_PROP] = document_blob.encode(data)
    obj[KIND_PROP] = kind_of(data)
    (collection or bpy.context.scene.collection).objects.link(obj)
    return obj


def stored_document(obj: bpy.types.Object) -> dict[str, Any]:
    """The document last imported into (or derived onto) ``obj``, as a ``to_dict()`` mapping."""
    if DOCUMENT_PROP not in obj:
        raise DocumentError(
            obj.name, "this object holds no Hermite Heart document (import or create one first)"
        )
    return document_blob.decode(obj[DOCUMENT_PROP])


def document_from_object(obj: bpy.types.Object) -> dict[str, Any]:
    """The object's document with its current vertex positions and sets (``to_dict()`` mapping).

    Raises
    ------
    DocumentError
        If vertices were added or deleted (the hexahedra would no longer be consistent).
    """
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    mesh = obj.data
    data = stored_document(obj)
    positions, elements = _hex_view(data)
    n = positions.shape[0]
    node = _get_int(mesh, NODE_ATTR, "POINT", len(mesh.vertices))
    if len(mesh.vertices) != n or not np.array_equal(np.sort(node), np.arange(n)):
        raise DocumentError(
            obj.name,
            f"the mesh has {len(mesh.vertices)} vertices for {n} document nodes: "
            "vertices were added or deleted; run Hermite Heart > Update Hexes (Edit Mode: Mesh menu) "
            "to find the hexahedra again",
        )
    stored_hexes = np.asarray(mesh[HEXES_PROP], dtype=np.int64).reshape(-1, 8)
    if not np.array_equal(stored_hexes, elements):
        raise DocumentError(
            f"{obj.name}.{HEXES_PROP}", "hexahedra differ from the stored document's elements"
        )
    co = np.empty(3 * n, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    current = np.empty((n, 3), dtype=np.float32)
    current[node] = co.reshape(n, 3)
    moved = np.any(positions.astype(np.float32) != current, axis=1)
    new_positions = np.where(moved[:, None], current.astype(np.float64), positions)

    out = dict(data)
    out["node_sets"] = _merge_sets(data.get("node_sets", {}), _node_sets(obj, node))
    pairs = np.stack(
        [
            _get_int(mesh, ELEMENT_ATTR, "FACE", len(mesh.polygons)),
            _get_int(mesh, LOCAL_FACE_ATTR, "FACE", len(mesh.polygons)),
        ],
        axis=1,
    )
    out["face_sets"] = _merge_sets(data.get("face_sets", {}), _face_sets(mesh, pairs), pairs=True)
    out["element_sets"] = _merge_sets(
        data.get("element_sets", {}),
        {k: np.asarray(list(v), dtype=np.int64) for k, v in mesh.get(ELEMENT_SETS_PROP, {}).items()},
    )
    out["cavities"] = {k: v for k, v in data.get("cavities", {}).items() if v in out["face_sets"]}
    if kind_of(data) == "mesh":
        par = np.array(data["parameters"], dtype=np.float64)
        par[MeshDocument.from_dict(data).position_parameter] = new_positions
        out["parameters"] = par
    else:
        out["nodes"] = new_positions
        edges, corners = read_tags(mesh, node)
        stored_edges = np.asarray(data.get("crease_edges", np.zeros((0, 2))), dtype=np.int64).reshape(-1, 2)
        drawn = {tuple(sorted(e)) for e in node[edge_vertices(mesh)].tolist()}
        hidden = [
            e for e in stored_edges.tolist() if tuple(sorted(e)) not in drawn
        ]  # interior: kept as stored
        edges = np.concatenate([edges, np.asarray(hidden, dtype=np.int64).reshape(-1, 2)])
        out["crease_edges"] = (
            stored_edges if same_pairs(np.sort(stored_edges, axis=1), np.sort(edges, axis=1)) else edges
        )
        stored_corners = np.asarray(data.get("corner_nodes", []), dtype=np.int64).reshape(-1)
        out["corner_nodes"] = (
            stored_corners if np.array_equal(np.unique(stored_corners), corners) else corners
        )
    return out


def mark_set(obj: bpy.types.Object, kind: str, name: str) -> int:
    """Turn the current selection into a named set; returns the number of members.

    ``kind`` is ``"node"`` (selected vertices → vertex group), ``"face"`` (selected polygons →
    face attribute) or ``"element"`` (elements owning the selected polygons → element set).
    """
    if not name or "/" in name:
        raise DocumentError("name", f"set names must be non-empty and contain no '/', got {name!r}")
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    mesh = obj.data
    if kind == "node":
        sel = np.zeros(len(mesh.vertices), dtype=bool)
        mesh.vertices.foreach_get("select", sel)
        group = obj.vertex_groups.get(name) or obj.vertex_groups.new(name=name)
        group.remove(list(range(len(mesh.vertices))))
        group.add(np.flatnonzero(sel).tolist(), 1.0, "REPLACE")
        return int(sel.sum())
    sel = np.zeros(len(mesh.polygons), dtype=bool)
    mesh.polygons.foreach_get("select", sel)
    if kind == "face":
        attr = mesh.attributes.get(FACE_SET_PREFIX + name) or mesh.attributes.new(
            FACE_SET_PREFIX + name, "BOOLEAN", "FACE"
        )
        attr.data.foreach_set("value", sel)
        return int(sel.sum())
    if kind == "element":
        el = _get_int(mesh, ELEMENT_ATTR, "FACE", len(mesh.polygons))
        sets = {k: list(v) for k, v in mesh.get(ELEMENT_SETS_PROP, {}).items()}
        sets[name] = np.unique(el[sel]).tolist()
        mesh[ELEMENT_SETS_PROP] = sets
        return len(sets[name])
    raise ValueError(f"kind must be 'node', 'face' or 'element', got {kind!r}")


EXTRAORDINARY_ATTR = "hermite_extraordinary"  # POINT bool, written by Derive (not a node set)


def highlight(obj: bpy.types.Object, nodes: np.ndarray, elements: list[int] | np.ndarray) -> None:
    """Select the given nodes' vertices and the given elements' polygons (and flag the nodes).

    Derive calls this with the extraordinary nodes and the inverted/skewed elements, so Blender's
    own selection shows them (Tab into Edit Mode). The node flag is an attribute, not a vertex
    group, so it never becomes a node set on export.
    """
    mesh = obj.data
    node = _get_int(mesh, NODE_ATTR, "POINT", len(mesh.vertices))
    vsel = np.isin(node, np.asarray(nodes, dtype=np.int64))
    attr = mesh.attributes.get(EXTRAORDINARY_ATTR) or mesh.attributes.new(
        EXTRAORDINARY_ATTR, "BOOLEAN", "POINT"
    )
    attr.data.foreach_set("value", vsel)
    el = _get_int(mesh, ELEMENT_ATTR, "FACE", len(mesh.polygons))
    psel = np.isin(el, np.asarray(elements, dtype=np.int64))
    mesh.polygons.foreach_set("select", psel)
    mesh.vertices.foreach_set("select", vsel)


# ---------------------------------------------------------------------- helpers
def _set_int(mesh: bpy.types.Mesh, name: str, domain: str, values: np.ndarray) -> None:
    attr = mesh.attributes.get(name) or mesh.attributes.new(name, "INT", domain)
    attr.data.foreach_set("value", np.asarray(values, dtype=np.int32))


def _get_int(mesh: bpy.types.Mesh, name: str, domain: str, size: int) -> np.ndarray:
    attr = mesh.attributes.get(name)
    if attr is None or attr.domain != domain:
        raise DocumentError(
            f"{mesh.name}.{name}", f"missing {domain} attribute; was this mesh made by Hermite Heart?"
        )
    out = np.empty(size, dtype=np.int32)
    attr.data.foreach_get("value", out)
    return out.astype(np.int64)


def _write_face_set(mesh: bpy.types.Mesh, name: str, pairs: np.ndarray, faces: np.ndarray) -> None:
    key = pairs[:, 0] * 6 + pairs[:, 1]
    member = np.isin(key, faces[:, 0] * 6 + faces[:, 1])
    attr = mesh.attributes.new(FACE_SET_PREFIX + name, "BOOLEAN", "FACE")
    attr.data.foreach_set("value", member)


def _face_sets(mesh: bpy.types.Mesh, pairs: np.ndarray) -> dict[str, np.ndarray]:
    out = {}
    for attr in mesh.attributes:
        if attr.name.startswith(FACE_SET_PREFIX) and attr.domain == "FACE":
            flags = np.zeros(len(mesh.polygons), dtype=bool)
            attr.data.foreach_get("value", flags)
            sel = pairs[flags]
            out[attr.name[len(FACE_SET_PREFIX) :]] = sel[np.lexsort((sel[:, 1], sel[:, 0]))]
    return out


def _node_sets(obj: bpy.types.Object, node: np.ndarray) -> dict[str, np.ndarray]:
    members: dict[int, list[int]] = {g.index: [] for g in obj.vertex_groups}
    for v in obj.data.vertices:
        for g in v.groups:
            if g.weight > 0.0:
                members[g.group].append(v.index)
    return {g.name: np.unique(node[np.asarray(members[g.index], dtype=np.int64)]) for g in obj.vertex_groups}


def _merge_sets(
    stored: dict[str, Any], current: dict[str, np.ndarray], pairs: bool = False
) -> dict[str, np.ndarray]:
    """Current sets, but keeping a stored set's array (and its order) where membership is unchanged."""
    out = {}
    for name, value in current.items():
        old = stored.get(name)
        if old is not None:
            old = np.asarray(old, dtype=np.int64)
            same = same_pairs(old, value) if pairs else np.array_equal(np.unique(old), np.unique(value))
            if same:
                out[name] = old
                continue
        out[name] = np.asarray(value, dtype=np.int64)
    return out
