"""A bicubic-Hermite quad surface: what deriving a quad control mesh gives.

The counterpart of :class:`shared.documents.mesh_document.MeshDocument` for surfaces (16 element values
per element: local node ``n = c1 + 2 c2``, slot ``k = b1 + 2 b2``, value ``a = 4 n + k``), with the
same parameter labels (``x, d1, d2, d12`` at ordinary nodes, ``x, g1, g2, g3`` at extraordinary
ones) and the same COO local-to-global map. It has no file format of its own yet; it exists so
the surface tests of §5 (spheres, hemisphere, LV endocardium) run through the same pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..numerics.tricubic import tensor_basis

VALUES_PER_QUAD = 16


@dataclass(frozen=True)
class HermiteSurface:
    """Bicubic-Hermite surface; fields as in MeshDocument (``elements`` are (F, 4) quads)."""

    n_nodes: int
    parameters: NDArray[np.float64]
    parameter_node: NDArray[np.int64]
    parameter_label: NDArray[np.int64]
    parameter_version: NDArray[np.int64]
    elements: NDArray[np.int64]
    map_rows: NDArray[np.int64]
    map_params: NDArray[np.int64]
    map_weights: NDArray[np.float64]
    node_sets: dict[str, NDArray[np.int64]] = field(default_factory=dict)
    element_sets: dict[str, NDArray[np.int64]] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def n_elements(self) -> int:
        return int(self.elements.shape[0])

    def element_values(self, parameters: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Element values (F, 16, c) of ``parameters`` (default: the reference geometry)."""
        par = self.parameters if parameters is None else np.asarray(parameters, dtype=np.float64)
        flat = par.reshape(par.shape[0], -1)
        size = self.n_elements * VALUES_PER_QUAD
        out = np.empty((size, flat.shape[1]))
        for c in range(flat.shape[1]):
            out[:, c] = np.bincount(
                self.map_rows, weights=self.map_weights * flat[self.map_params, c], minlength=size
            )
        return out.reshape(self.n_elements, VALUES_PER_QUAD, *par.shape[1:])


def evaluate_quads(
    X: NDArray[np.float64], elements: ArrayLike, st: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position and in-surface derivatives at one point (s, t) per entry.

    Parameters
    ----------
    X : ndarray, shape (F, 16, 3)
    elements : array_like of int, shape (k,)
    st : array_like, shape (k, 2)

    Returns
    -------
    values : ndarray, shape (k, 3)
    gradients : ndarray, shape (k, 3, 2)
    """
    el = np.asarray(elements, dtype=np.int64).reshape(-1)
    pts = np.asarray(st, dtype=np.float64).reshape(-1, 2)
    phi = tensor_basis(pts)
    d1 = tensor_basis(pts, (1, 0))
    d2 = tensor_basis(pts, (0, 1))
    Xe = X[el]
    vals = np.einsum("ka,kac->kc", phi, Xe)
    grads = np.stack([np.einsum("ka,kac->kc", d1, Xe), np.einsum("ka,kac->kc", d2, Xe)], axis=-1)
    return vals, grads
