"""Positions of fixed preview vertices for any state, as one sparse map from global parameters.

A preview vertex ``v`` sits at ``(element[v], xi[v])`` (:class:`shared.numerics.tessellation.Tessellation`).
Its position is linear in the global parameters (hermite-subdivision.md §2.3)::

    x_v = sum_a phi_a(xi_v) X[e_v, a] = sum_a phi_a(xi_v) sum_t w_t p[param_t]    (rows_t = 64 e_v + a)
        = sum_k W[v, k] p[P[v, k]]

so composing the tricubic basis with the element map once gives a (V x P) sparse matrix, and each
state then costs three ``bincount`` calls over its ~64 V triplets instead of a gather of (V, 64, 3)
element values. That is what makes loading 100 states onto a 20,000-vertex preview fast
(``benchmarks/shape_keys_bench.py``). numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .shared.numerics.local_to_global import VALUES_PER_ELEMENT, ElementMap
from .shared.numerics.tricubic import tricubic_basis


@dataclass(frozen=True)
class StateSampler:
    """COO matrix from global parameters (P, 3) to vertex positions (V, 3).

    Attributes
    ----------
    vertex, param : ndarray of int64, shape (nnz,)
    weight : ndarray of float64, shape (nnz,)
        Dimensionless (basis value times map weight).
    n_vertices : int
    element : ndarray of int64, shape (V,)
        Element each vertex is evaluated in (groups for :meth:`positions_of_states`).
    """

    vertex: NDArray[np.int64]
    param: NDArray[np.int64]
    weight: NDArray[np.float64]
    n_vertices: int
    element: NDArray[np.int64]

    @classmethod
    def build(
        cls,
        element_map: ElementMap,
        element: NDArray[np.int64],
        xi: NDArray[np.float64],
        derivative: int | None = None,
    ) -> StateSampler:
        """Compose the basis at (element, xi) of each vertex with the element map.

        With ``derivative = k`` the map gives ∂x/∂ξ_k at the vertices instead of x (for strains).
        """
        el = np.asarray(element, dtype=np.int64)
        phi, dphi = tricubic_basis(np.asarray(xi, dtype=np.float64))  # (V, 64), (V, 64, 3)
        if derivative is not None:
            phi = dphi[:, :, int(derivative)]
        t_el = element_map.rows // VALUES_PER_ELEMENT
        order = np.argsort(t_el, kind="stable")
        n_el = int(max(t_el.max(initial=-1), el.max(initial=-1))) + 1
        count = np.bincount(t_el, minlength=n_el)
        start = np.concatenate([[0], np.cumsum(count)[:-1]])
        per_v = count[el]
        v = np.repeat(np.arange(el.size), per_v)
        within = np.arange(v.size) - np.repeat(np.cumsum(per_v) - per_v, per_v)
        t = order[start[el][v] + within]
        w = phi[v, element_map.rows[t] % VALUES_PER_ELEMENT] * element_map.weights[t]
        p = element_map.params[t]
        # On a face xi_k = 0 or 1 the basis functions of the far nodes and of d/dxi_k vanish
        # exactly (1 - 3 xi^2 + 2 xi^3 and its kin are exact there), so ~3/4 of the terms drop.
        nz = w != 0.0
        v, p, w = v[nz], p[nz], w[nz]
        # Merge repeated (vertex, parameter) pairs: collapsed nodes and shared parameters.
        n_par = int(p.max(initial=-1)) + 1
        key, inv = np.unique(v * n_par + p, return_inverse=True)
        merged = np.bincount(inv.reshape(-1), weights=w, minlength=key.size)
        keep = merged != 0.0
        return cls(
            vertex=key[keep] // n_par,
            param=key[keep] % n_par,
            weight=merged[keep],
            n_vertices=int(el.size),
            element=el,
        )

    def positions(self, parameters: NDArray[np.float64]) -> NDArray[np.float64]:
        """Vertex positions (V, c) of global parameters (P, c), mm."""
        par = np.asarray(parameters, dtype=np.float64)
        out = np.empty((self.n_vertices, par.shape[1]))
        for c in range(par.shape[1]):
            out[:, c] = np.bincount(
                self.vertex, weights=self.weight * par[self.param, c], minlength=self.n_vertices
            )
        return out

    def positions_of_states(self, states: NDArray[np.float64]) -> NDArray[np.float32]:
        """Positions (S, V, c) of many states (S, P, c) at once, as float32 (what shape keys store).

        Vertices are grouped by the element they are evaluated in; all vertices of one element
        use the same few dozen parameters, so each group is one dense (vertices x parameters)
        block and all states are one batched matrix product (BLAS) over the groups — the same
        multiply-adds as the sparse sum, at matrix-multiply speed.
        """
        st = np.asarray(states, dtype=np.float64)
        n_s, n_p, n_c = st.shape
        rows, cols, block = self._blocks()
        flat = np.ascontiguousarray(st.transpose(1, 0, 2).reshape(n_p, n_s * n_c))  # (P, S*c)
        gathered = flat[cols]  # (G, K, S*c); padded columns point at parameter 0 with weight 0
        dense = np.matmul(block, gathered)  # (G, M, S*c)
        out = np.empty((self.n_vertices, n_s * n_c), dtype=np.float32)
        valid = rows >= 0
        out[rows[valid]] = dense[valid]
        return out.reshape(self.n_vertices, n_s, n_c).transpose(1, 0, 2)

    def _blocks(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """Per element group: vertex rows (G, M) (-1 pad), parameter columns (G, K), weights (G, M, K)."""
        g_ids, g_of = np.unique(self.element, return_inverse=True)
        g_of = g_of.reshape(-1)
        n_g = g_ids.size
        # rows: rank of each vertex inside its group
        order = np.argsort(g_of, kind="stable")
        count = np.bincount(g_of, minlength=n_g)
        start = np.concatenate([[0], np.cumsum(count)[:-1]])
        rank = np.empty(self.n_vertices, dtype=np.int64)
        rank[order] = np.arange(self.n_vertices) - start[g_of[order]]
        rows = np.full((n_g, int(count.max(initial=1))), -1, dtype=np.int64)
        rows[g_of, rank] = np.arange(self.n_vertices)
        # columns: distinct parameters of each group
        gt = g_of[self.vertex]
        n_par = int(self.param.max(initial=0)) + 1
        key, inv = np.unique(gt * n_par + self.param, return_inverse=True)
        inv = inv.reshape(-1)
        kg = key // n_par
        kcount = np.bincount(kg, minlength=n_g)
        kstart = np.concatenate([[0], np.cumsum(kcount)[:-1]])
        kslot = np.arange(key.size) - kstart[kg]
        cols = np.zeros((n_g, int(kcount.max(initial=1))), dtype=np.int64)
        cols[kg, kslot] = key % n_par
        block = np.zeros((n_g, rows.shape[1], cols.shape[1]))
        np.add.at(block, (gt, rank[self.vertex], kslot[inv]), self.weight)
        return rows, cols, block
