"""Index overlay for debugging a control mesh: node indices and element indices in the 3D view.

Node indices are Blender's own: the developer overlay ``View3DOverlay.show_extra_indices``
(Edit Mode, selected vertices), which Blender shows only with Preferences › Interface ›
Developer Extras, so turning the overlay on sets that preference too. After Update Hexes or an
import the vertex index is the node id (:mod:`.mesh_bridge` writes vertices in node order).
Element indices have no Blender overlay: a ``POST_PIXEL`` draw handler writes each hexahedron's
index at its centroid with ``blf``.

The positions are pure functions (:func:`element_label_positions`, :func:`project_to_region`),
tested with the bpy wheel; only :func:`_draw` needs a GPU context, and it runs only when a
window redraws (never with ``--background``). Adding and removing the handler needs no window.
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
from numpy.typing import NDArray

from . import mesh_bridge

# The draw handler's handle must be kept to remove it; it lives in Blender's session-wide
# driver namespace rather than in this module, so an add-on reload (a new module object) still
# finds and removes the handler the previous one added instead of leaving it drawing.
_KEY = "hermite_heart.index_overlay"


def element_label_positions(
    nodes: NDArray[np.float64], hexes: NDArray[np.int64], matrix_world: Any = None
) -> NDArray[np.float64]:
    """World positions (E, 3) of element labels: each hexahedron's corner centroid.

    Parameters
    ----------
    nodes : (N, 3) float
        Node positions in the object's local frame (mm).
    hexes : (E, 8) int
        Cells (node ids).
    matrix_world : (4, 4) array-like, optional
        The object's world matrix (``Object.matrix_world``); identity when omitted.
    """
    c = np.asarray(nodes, dtype=np.float64)[np.asarray(hexes, dtype=np.int64)].mean(axis=1)
    if matrix_world is None:
        return c
    M = np.asarray(matrix_world, dtype=np.float64).reshape(4, 4)
    return c @ M[:3, :3].T + M[:3, 3]


def project_to_region(
    points: NDArray[np.float64], perspective_matrix: Any, width: int, height: int
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Region pixel coordinates of world points, as ``view3d_utils.location_3d_to_region_2d``.

    Parameters
    ----------
    points : (k, 3) float
        World positions.
    perspective_matrix : (4, 4) array-like
        ``RegionView3D.perspective_matrix`` (window x view x projection).
    width, height : int
        Region size (px).

    Returns
    -------
    xy : (k, 2) float
        Pixel position in the region (meaningful where ``visible``).
    visible : (k,) bool
        In front of the viewer (w > 0) and inside the region.
    """
    P = np.asarray(perspective_matrix, dtype=np.float64).reshape(4, 4)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    h = np.hstack([p, np.ones((p.shape[0], 1))]) @ P.T  # (k, 4) clip coordinates
    w = h[:, 3]
    front = w > 0
    ndc = h[:, :2] / np.where(front, w, 1.0)[:, None]
    half = 0.5 * np.array([width, height], dtype=np.float64)
    xy = half * (1.0 + ndc)
    inside = front & np.all((xy >= 0) & (xy <= 2 * half), axis=1)
    return xy, inside


def region_labels(obj: bpy.types.Object, region: Any, rv3d: Any) -> list[tuple[str, float, float]]:
    """The element labels of a control-mesh object visible in a region: (text, x px, y px)."""
    if obj is None or obj.get(mesh_bridge.KIND_PROP) != "control" or mesh_bridge.DOCUMENT_PROP not in obj:
        return []
    blob = obj[mesh_bridge.DOCUMENT_PROP]
    cache = bpy.app.driver_namespace.setdefault(f"{_KEY}.cache", {})
    key = (obj.name_full, len(blob), hash(blob))
    if cache.get("key") != key:  # decode the stored document once per change, not per redraw
        data = mesh_bridge.stored_document(obj)
        cache.update(
            key=key,
            nodes=np.asarray(data["nodes"], dtype=np.float64),
            hexes=np.asarray(data["hexes"], dtype=np.int64),
        )
    nodes, hexes = cache["nodes"], cache["hexes"]
    mesh = obj.data
    if obj.mode != "EDIT" and len(mesh.vertices) == nodes.shape[0]:
        # object mode: the vertices as they are now (vertex index = node id until a topology edit)
        co = np.empty(3 * len(mesh.vertices), dtype=np.float32)
        mesh.vertices.foreach_get("co", co)
        nodes = co.reshape(-1, 3).astype(np.float64)
    pos = element_label_positions(nodes, hexes, obj.matrix_world)
    xy, ok = project_to_region(pos, rv3d.perspective_matrix, region.width, region.height)
    return [(str(e), float(xy[e, 0]), float(xy[e, 1])) for e in np.flatnonzero(ok).tolist()]


def _draw() -> None:  # pragma: no cover - runs only when a window redraws (needs a GPU context)
    import blf

    context = bpy.context
    labels = region_labels(context.active_object, context.region, context.region_data)
    font = 0
    blf.size(font, 12.0 * context.preferences.system.ui_scale)
    blf.color(font, 1.0, 0.85, 0.2, 1.0)
    for text, x, y in labels:
        w, h = blf.dimensions(font, text)
        blf.position(font, x - 0.5 * w, y - 0.5 * h, 0.0)
        blf.draw(font, text)


def enabled() -> bool:
    return _KEY in bpy.app.driver_namespace


def _view3d_spaces() -> list[Any]:
    wm = bpy.context.window_manager
    if wm is None:
        return []
    return [
        s
        for w in wm.windows
        for a in w.screen.areas
        if a.type == "VIEW_3D"
        for s in a.spaces
        if s.type == "VIEW_3D"
    ]


def _redraw() -> None:
    wm = bpy.context.window_manager
    for w in wm.windows if wm is not None else []:
        for a in w.screen.areas:
            if a.type == "VIEW_3D":
                a.tag_redraw()


def add() -> None:
    """Turn the overlay on: Developer Extras and Blender's index overlay, and the element labels."""
    bpy.context.preferences.view.show_developer_ui = True
    for space in _view3d_spaces():
        space.overlay.show_extra_indices = True
    if not enabled():
        handle = bpy.types.SpaceView3D.draw_handler_add(_draw, (), "WINDOW", "POST_PIXEL")
        bpy.app.driver_namespace[_KEY] = handle
    _redraw()


def remove() -> None:
    """Turn the overlay off (safe when it is off, and with no window); Developer Extras stay on."""
    handle = bpy.app.driver_namespace.pop(_KEY, None)
    bpy.app.driver_namespace.pop(f"{_KEY}.cache", None)
    if handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(handle, "WINDOW")
    for space in _view3d_spaces():
        space.overlay.show_extra_indices = False
    _redraw()


class HEART_OT_index_overlay(bpy.types.Operator):
    """Show node indices (Blender's developer overlay, selected vertices in Edit Mode) and element
    indices at hex centroids, for debugging; run again to hide them"""

    bl_idname = "heart.index_overlay"
    bl_label = "Index Overlay"
    bl_options = {"REGISTER"}  # noqa: RUF012 (a view setting: nothing to undo)

    def execute(self, context):
        if enabled():
            remove()
            self.report({"INFO"}, "index overlay off")
        else:
            add()
            self.report(
                {"INFO"},
                "index overlay on: element indices at hex centroids; node indices of the selected "
                "vertices in Edit Mode (Developer Extras turned on)",
            )
        return {"FINISHED"}


CLASSES = (HEART_OT_index_overlay,)
