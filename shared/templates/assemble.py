"""Turn a :class:`~shared.templates.parametric.ParametricMesh` into a validated document."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..documents.mesh_document import MeshDocument
from .parametric import ParametricMesh


def grid_faces(pm: ParametricMesh, axis: int, index: int, side: int) -> NDArray[np.int64]:
    """(element, local face) of the elements whose grid index along ``axis`` is ``index``."""
    el = np.flatnonzero(pm.element_grid[:, axis] == index)
    return np.stack([el, np.full(el.size, 2 * axis + side)], axis=1).astype(np.int64)


def document_from_parametric(
    pm: ParametricMesh,
    *,
    node_sets: dict[str, NDArray[np.int64]],
    face_sets: dict[str, NDArray[np.int64]],
    element_sets: dict[str, NDArray[np.int64]],
    cavities: dict[str, str],
    metadata: dict[str, Any],
) -> MeshDocument:
    doc = MeshDocument(
        n_nodes=pm.n_nodes,
        parameters=pm.parameters,
        parameter_node=pm.parameter_node,
        parameter_label=pm.parameter_label,
        parameter_version=pm.parameter_version,
        elements=pm.elements,
        element_map=pm.element_map,
        node_sets={k: np.asarray(v, dtype=np.int64) for k, v in node_sets.items()},
        face_sets=face_sets,
        element_sets=element_sets,
        cavities=cavities,
        metadata=metadata,
    )
    # Validate what we built exactly as a file would be validated.
    return MeshDocument.from_dict(doc.to_dict())
