"""The numbers a user checks first about a mesh: counts, volumes, worst Jacobian."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..numerics.cavity import cavity_volume
from ..numerics.geometry import element_volumes, jacobian_determinants
from ..numerics.quadrature import gauss_tensor
from .mesh_document import MeshDocument


def mesh_summary(doc: MeshDocument, parameters: np.ndarray | None = None) -> dict[str, Any]:
    """Counts, wall and cavity volumes (mm^3) and the minimum det(dx/dxi) at 4x4x4 Gauss points.

    Returns
    -------
    dict
        ``nodes``, ``elements``, ``parameters``, ``extraordinary_nodes``, ``collapsed_nodes``,
        ``wall_volume_mm3``,
        ``cavity_volumes_mm3`` (cavity face-set name -> volume), ``cavities_mm3`` (cavity name ->
        volume), ``element_set_volumes_mm3`` (element-set name -> wall volume of its elements, e.g.
        per chamber), ``min_jacobian`` and ``min_jacobian_element`` (the element where it occurs).
    """
    X = doc.element_values(parameters)
    det = jacobian_determinants(X, gauss_tensor(4))
    worst = int(np.argmin(det.min(axis=1)))
    vol_e = element_volumes(X)
    by_face_set = {
        face_set: cavity_volume(doc.elements, X, doc.face_sets[face_set])
        for face_set in sorted(set(doc.cavities.values()))
    }
    return {
        "nodes": doc.n_nodes,
        "elements": doc.n_elements,
        "parameters": doc.n_parameters,
        "extraordinary_nodes": int(doc.extraordinary_nodes.size),
        "collapsed_nodes": int(doc.collapsed_nodes.size),
        "wall_volume_mm3": float(vol_e.sum()),
        "cavity_volumes_mm3": by_face_set,
        "cavities_mm3": {name: by_face_set[fs] for name, fs in sorted(doc.cavities.items())},
        "element_set_volumes_mm3": {
            name: float(vol_e[els].sum()) for name, els in sorted(doc.element_sets.items())
        },
        "min_jacobian": float(det.min()),
        "min_jacobian_element": worst,
    }
