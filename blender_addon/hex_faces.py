"""The polygons Blender draws for a hexahedral mesh: exterior faces plus every face a face set names.

numpy only (no bpy), so it is tested with plain pytest. A Blender mesh has no hexahedron
domain, so the add-on draws the faces users mark and keeps the hexahedra as object data
(:mod:`.mesh_bridge`); each polygon records its (element, local face) pair so a face
selection turns back into a face set. Local faces follow :mod:`shared.numerics.topology`
(``f = 2 * axis + side``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .shared.numerics.topology import FACE_LOCAL_NODES, FACE_NORMAL_SIGN, exterior_faces

# FACE_LOCAL_NODES lists a face's corners in (p fastest, q) grid order; 0, 1, 3, 2 walks
# them counter-clockwise about x_p x x_q.
_CYCLE = np.array([0, 1, 3, 2])


def display_faces(
    elements: NDArray[np.int64], face_sets: dict[str, NDArray[np.int64]] | None = None
) -> tuple[list[list[int]], NDArray[np.int64]]:
    """Polygons (node ids, outward winding) and their (element, local face) pairs.

    Parameters
    ----------
    elements : ndarray of int, shape (E, 8)
        Global node ids per hexahedron, xi1-fastest local order.
    face_sets : {name: ndarray (k, 2)}, optional
        Faces that must be drawn even where they are interior.

    Returns
    -------
    polygons : list of list of int
        Node ids; where a face touches a collapsed node (repeated id) the repeat is dropped,
        leaving a triangle. Faces with fewer than three distinct nodes are not drawn.
    pairs : ndarray of int64, shape (F, 2)
        (element, local face) of each polygon.
    """
    el = np.asarray(elements, dtype=np.int64)
    pairs = [exterior_faces(el)]
    pairs += [np.asarray(v, dtype=np.int64).reshape(-1, 2) for v in (face_sets or {}).values()]
    allp = np.unique(np.concatenate(pairs), axis=0)
    corners = el[allp[:, 0][:, None], FACE_LOCAL_NODES[allp[:, 1]][:, _CYCLE]]  # (F, 4)
    inward = FACE_NORMAL_SIGN[allp[:, 1]] < 0
    corners[inward] = corners[inward][:, ::-1]
    polygons: list[list[int]] = []
    keep = []
    for i, row in enumerate(corners.tolist()):
        ring = [v for j, v in enumerate(row) if v != row[j - 1]]  # drop cyclic repeats
        if len(set(ring)) >= 3:
            polygons.append(ring)
            keep.append(i)
    return polygons, allp[np.asarray(keep, dtype=np.int64)]


def same_pairs(a: NDArray[np.int64], b: NDArray[np.int64]) -> bool:
    """True when two (k, 2) pair arrays hold the same set of rows (order ignored)."""
    ua = np.unique(np.asarray(a, dtype=np.int64).reshape(-1, 2), axis=0)
    ub = np.unique(np.asarray(b, dtype=np.int64).reshape(-1, 2), axis=0)
    return ua.shape == ub.shape and bool(np.all(ua == ub))


def hex_edges(elements: NDArray[np.int64]) -> NDArray[np.int64]:
    """The distinct edges (k, 2) of hexahedra (sorted pairs; collapsed edges dropped)."""
    el = np.asarray(elements, dtype=np.int64)
    pairs = [(c, c ^ bit) for c in range(8) for bit in (1, 2, 4) if not c & bit]
    e = np.sort(np.concatenate([el[:, [a, b]] for a, b in pairs]), axis=1)
    e = e[e[:, 0] != e[:, 1]]
    return np.unique(e, axis=0) if e.size else e.reshape(0, 2)
