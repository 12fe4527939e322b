"""The general linear local-to-global map of a Hermite mesh.

Every element value (64 per element and coordinate, index ``a = node * 8 + slot``; see
:mod:`shared.numerics.tricubic`) is a linear combination of global nodal parameters::

    X[e, a, :] = sum_{t : rows[t] == 64 e + a} weights[t] * parameters[params[t], :]

(``../shared/docs/hermite-subdivision.md`` §1.3–§2.3). One sparse matrix of triplets
expresses every case a cardiac mesh needs:

* ordinary nodes: one term per element value, the weight being the product of the
  signed scale factors of the differentiated directions, the parameter chosen by the
  direction permutation (§1.3);
* versions: different elements pick different parameter rows of the same node (§1.4);
* extraordinary nodes: each derivative slot is a sum over the three ensemble
  derivatives ``g_j`` with coefficients ``m[e, b, j]`` (§2.3);
* collapsed nodes: several local nodes of one element name the same global node.

The same map carries any field interpolated like the geometry (the solver's
displacement), which is why it lives here and not in the solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

VALUES_PER_ELEMENT = 64


@dataclass(frozen=True)
class ElementMap:
    """Sparse map from global parameters to element values (COO triplets).

    Attributes
    ----------
    rows : ndarray of int64, shape (nnz,)
        ``64 * element + local_node * 8 + slot``.
    params : ndarray of int64, shape (nnz,)
        Global parameter index.
    weights : ndarray of float64, shape (nnz,)
        Dimensionless coefficient (scale-factor product, sign, ensemble coefficient), mm per
        mm of the parameter's own units.
    """

    rows: NDArray[np.int64]
    params: NDArray[np.int64]
    weights: NDArray[np.float64]

    @property
    def nnz(self) -> int:
        return int(self.rows.shape[0])

    def element_values(self, parameters: NDArray[np.float64], n_elements: int) -> NDArray[np.float64]:
        """Gather element values from global parameters.

        Parameters
        ----------
        parameters : ndarray, shape (P, c)
            Global parameters, ``c`` components (3 for geometry).
        n_elements : int

        Returns
        -------
        ndarray, shape (E, 64, c)
        """
        par = np.asarray(parameters, dtype=np.float64)
        comps = par.reshape(par.shape[0], -1)
        size = n_elements * VALUES_PER_ELEMENT
        out = np.empty((size, comps.shape[1]))
        for c in range(comps.shape[1]):
            out[:, c] = np.bincount(self.rows, weights=self.weights * comps[self.params, c], minlength=size)
        return out.reshape(n_elements, VALUES_PER_ELEMENT, *par.shape[1:])

    def scatter(self, element_values: NDArray[np.float64], n_params: int) -> NDArray[np.float64]:
        """Apply the transpose map: accumulate element values back onto parameters.

        Parameters
        ----------
        element_values : ndarray, shape (E, 64, c)
        n_params : int

        Returns
        -------
        ndarray, shape (P, c)
            ``T^T X``: this is how a residual assembled per element becomes a global one.
        """
        vals = np.asarray(element_values, dtype=np.float64)
        flat = vals.reshape(vals.shape[0] * VALUES_PER_ELEMENT, -1)
        out = np.empty((n_params, flat.shape[1]))
        for c in range(flat.shape[1]):
            out[:, c] = np.bincount(
                self.params, weights=self.weights * flat[self.rows, c], minlength=n_params
            )
        return out.reshape(n_params, *vals.shape[2:])


def ordinary_map(slot_params: NDArray[np.int64], weights: NDArray[np.float64]) -> ElementMap:
    """Build the map of a mesh in which every element value names one parameter.

    Parameters
    ----------
    slot_params : ndarray of int, shape (E, 8, 8)
        Parameter index for each element, local node and local slot (-1: the value is zero,
        e.g. an unused cross derivative).
    weights : ndarray of float, shape (E, 8, 8)
        Scale-factor products with signs.

    Returns
    -------
    ElementMap
    """
    sp = np.asarray(slot_params, dtype=np.int64).reshape(-1)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    rows = np.arange(sp.shape[0], dtype=np.int64)
    keep = sp >= 0
    return ElementMap(rows=rows[keep], params=sp[keep], weights=w[keep])


def concatenate_maps(*maps: ElementMap) -> ElementMap:
    """Sum of several maps (their triplets simply add)."""
    return ElementMap(
        rows=np.concatenate([m.rows for m in maps]),
        params=np.concatenate([m.params for m in maps]),
        weights=np.concatenate([m.weights for m in maps]),
    )
