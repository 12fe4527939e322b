"""Local numbering of hexahedron faces and the exterior surface of a hex mesh.

Local face ``f = 2 * axis + side`` is the face ``xi[axis] = side``. Its two in-face
directions are the other two axes in increasing order, ``(p, q)``; its outward normal is
``FACE_NORMAL_SIGN[f] * (dx/dxi_p x dx/dxi_q)`` for a right-handed element (det J > 0).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FACE_AXES = np.array([[1, 2], [1, 2], [0, 2], [0, 2], [0, 1], [0, 1]], dtype=np.int64)
# (x_p x x_q) . x_axis is +det for axis 0 and 2, -det for axis 1; side 0 flips the sign.
FACE_NORMAL_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


def face_local_nodes(face: int) -> NDArray[np.int64]:
    """Local node numbers of a face, in the face's own (p fastest, q) order, shape (4,)."""
    axis, side = divmod(face, 2)
    p, q = FACE_AXES[face]
    out = []
    for cq in (0, 1):
        for cp in (0, 1):
            c = [0, 0, 0]
            c[axis], c[p], c[q] = side, cp, cq
            out.append(c[0] + 2 * c[1] + 4 * c[2])
    return np.array(out, dtype=np.int64)


FACE_LOCAL_NODES = np.stack([face_local_nodes(f) for f in range(6)])


def face_xi(face: int, st: NDArray[np.float64]) -> NDArray[np.float64]:
    """Map in-face coordinates ``st`` (k, 2) to element xi (k, 3) on local face ``face``."""
    axis, side = divmod(face, 2)
    p, q = FACE_AXES[face]
    xi = np.empty((st.shape[0], 3))
    xi[:, axis] = side
    xi[:, p] = st[:, 0]
    xi[:, q] = st[:, 1]
    return xi


def exterior_faces(elements: NDArray[np.int64]) -> NDArray[np.int64]:
    """(element, local face) pairs of faces used by only one element, shape (k, 2).

    Faces of collapsed elements with fewer than three distinct nodes (a degenerate apex
    face) have no area and are not part of the surface.
    """
    el = np.asarray(elements)
    faces = el[:, FACE_LOCAL_NODES]  # (E, 6, 4)
    flat = np.sort(faces.reshape(-1, 4), axis=1)
    distinct = 1 + np.count_nonzero(np.diff(flat, axis=1), axis=1)
    _, inverse, counts = np.unique(flat, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    keep = (counts[inverse] == 1) & (distinct >= 3)
    idx = np.flatnonzero(keep)
    return np.stack([idx // 6, idx % 6], axis=1).astype(np.int64)
