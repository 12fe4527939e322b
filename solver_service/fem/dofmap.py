"""Global unknowns and the scatter plan from element matrices to a reduced CSR matrix.

Unknowns: displacement parameters ``u`` (P, 3), dof ``3 p + i``, then (mixed form) one
trilinear pressure per mesh node, dof ``3 P + node``. Element dofs: ``3 a + i`` for the 64
tricubic values, then ``192 + c`` for the 8 corner pressures.

The global tangent is ``K = Tᵀ K_e T`` with T the local-to-global map (weights included).
Every element row is a short list of (global dof, weight) triplets, so each entry of
``K_e`` lands on a few global entries. The plan pads every element to the same number of
triplets, precomputes the CSR slot of every (triplet, triplet) pair once — pairs touching a
constrained dof go to a sink slot — and each assembly is then one gather and one bincount.

Multi-point constraints (valve rings, :mod:`solver_service.mechanics.constraints`) are
nonlinear: the slave dofs are functions ``u_s(z)`` of master unknowns ``z`` (a ring's exact
rigid motion), linearised per state as ``δu_s = T(z) δz``. The plan keeps two kinds of triplet
for a slave: its own (element value, slave dof, weight) — read by :meth:`DofMap.gather` with
the exact slave values and scattering the slave's residual (not free, like a Dirichlet dof) —
and the composed ones (element value, master, weight · T), whose weights
:meth:`DofMap.set_state` recomposes for the current state: the Newton tangent and the masters'
residual ``T(z)ᵀ r_s``. Their pattern is structural, so the CSR pattern never changes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from shared.documents.mesh_document import MeshDocument

U_DOFS = 192


@dataclass(frozen=True)
class DofMap:
    """Scatter plan; see the module docstring.

    Attributes
    ----------
    n_u, n_p : numbers of displacement and pressure dofs (n_p = 0 without a pressure field).
    local : (E, m) element dof of each padded triplet; ``glob`` (E, m) its global dof (-1 pad);
    weight : (E, m) — the composed multi-point triplets' entries change with the state
        (:meth:`set_state`, called by :meth:`gather` and the problem's evaluation); ``free``
        (n,) bool; ``reduced`` (n,) index among free dofs or -1.
    slot : (E, m, m) int CSR slot (sink = nnz); ``indptr``, ``indices`` the reduced pattern.
    Elements are padded to the largest triplet count m; ``counts`` lets a chunk of elements
    with fewer triplets (ordinary ones) skip the padding of the collapsed-apex ones.
    """

    n_u: int
    n_p: int
    local: NDArray[np.int64]
    glob: NDArray[np.int64]
    weight: NDArray[np.float64]
    free: NDArray[np.bool_]
    reduced: NDArray[np.int64]
    slot: NDArray[np.int64]
    indptr: NDArray[np.int32]
    indices: NDArray[np.int32]
    counts: NDArray[np.int64]  # (E,) real triplets per element (the rest is padding)
    #: master unknowns of multi-point constraints (valve planes), dofs n_u + n_p + j; the slave
    #: dofs (not free) are recovered by :meth:`expand`
    n_m: int = 0
    mpc_slaves: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: the constraints object (state-dependent T, exact slaves, retraction, geometric term)
    mpc: Any = None
    #: flat positions (n_c,) in ``weight`` of the composed (master) triplets, and their
    #: contributions: composed triplet (k,), element-map weight (k,), entry of the mpc's T (k,)
    mpc_pos: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    mpc_contrib: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    mpc_weight: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    mpc_entry: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: ``weight`` with the composed triplets zeroed: what :meth:`gather` reads
    gather_weight: NDArray[np.float64] | None = None
    #: CSR positions (h,) of the geometric term's entries (mpc.geometric_entries)
    geometric_slots: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    _state: dict = field(default_factory=dict, repr=False, compare=False)

    @cached_property
    def mirror(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """CSR positions (k,) of the strictly lower entries of the (structurally symmetric)
        pattern and of their transposes: the compiled kernels scatter the upper triangle of
        symmetric element matrices and copy it down (computed once per plan)."""
        n, nnz = self.n_free, self.nnz
        A = sp.csr_matrix((np.arange(nnz, dtype=np.float64), self.indices, self.indptr), shape=(n, n))
        At = A.T.tocsr()
        At.sort_indices()
        if not (np.array_equal(At.indptr, self.indptr) and np.array_equal(At.indices, self.indices)):
            raise ValueError("the tangent pattern is not structurally symmetric")
        rows = np.repeat(np.arange(n), np.diff(self.indptr))
        lower = np.flatnonzero(rows > self.indices)
        return lower.astype(np.int64), At.data[lower].astype(np.int64)

    @property
    def count_groups(self) -> list[NDArray[np.int64]]:
        """Elements grouped by their number of map triplets (ordinary vs collapsed ones)."""
        return [np.flatnonzero(self.counts == c) for c in np.unique(self.counts)]

    @property
    def n_dofs(self) -> int:
        return self.n_u + self.n_p + self.n_m

    def masters(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """The master values (n_m,) of ``x`` (a view)."""
        return x[self.n_u + self.n_p :]

    def expand(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``x`` (n_dofs,) with the multi-point slave dofs set exactly from the masters ``z``
        (a ring's rigid motion at any angle; :meth:`MultiPointConstraints.displacements`).

        The nodal displacement parameters are ``expand(x)[:n_u]`` (Newton's x may hold anything
        at the slaves: :meth:`gather` expands it first).
        """
        if not self.mpc_slaves.size:
            return x
        out = np.array(x, dtype=np.float64, copy=True)
        u = self.mpc.displacements(self.masters(out), self.n_u)
        out[self.mpc_slaves] = u[self.mpc_slaves]  # every slave, those with no T entry at zero
        return out

    def restrict(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``x`` with the masters fitted to its slave displacements (the nearest rigid motion
        of each ring, exact for a rigid one; to resume from stored nodal parameters), the slaves
        then expanded from them."""
        if not self.n_m:
            return x
        out = np.array(x, dtype=np.float64, copy=True)
        out[self.n_u + self.n_p :] = self.mpc.fit(out[: self.n_u])
        return self.expand(out)

    def step(
        self, x: NDArray[np.float64], dx: NDArray[np.float64], alpha: float = 1.0
    ) -> NDArray[np.float64]:
        """The state after the correction ``alpha dx`` (dx on the free dofs, (n_free,)) from
        ``x``: added to every free dof except the masters, which are retracted (a ring's
        rotation composed, :meth:`MultiPointConstraints.retract`); slaves recomputed."""
        out = np.array(x, dtype=np.float64, copy=True)
        out[self.free] += alpha * dx
        if not self.n_m:
            return out
        z = self.masters(x)
        out[self.n_u + self.n_p :] = self.mpc.retract(z, self.masters(out) - z)
        return self.expand(out)

    def set_state(self, x: NDArray[np.float64]) -> None:
        """Recompose the masters' triplet weights for the ring states of ``x`` (a no-op when
        they are those of the last call): ``T(z)`` of the spin linearisation."""
        if not self.n_m:
            return
        z = np.array(self.masters(x), dtype=np.float64)
        last = self._state.get("z")
        if last is not None and np.array_equal(last, z):
            return
        coef = self.mpc.coef_at(z)
        w = np.bincount(
            self.mpc_contrib, weights=self.mpc_weight * coef[self.mpc_entry], minlength=self.mpc_pos.size
        )
        self.weight.reshape(-1)[self.mpc_pos] = w
        self._state["z"] = z

    def add_geometric(
        self, x: NDArray[np.float64], residual: NDArray[np.float64], data: NDArray[np.float64]
    ) -> None:
        """Add the rings' geometric tangent (∂T/∂δz contracted with the slaves' residual, from
        the full ``residual`` (n_dofs,)) to CSR ``data`` (nnz + 1,) in place."""
        if not self.n_m:
            return
        vals = self.mpc.geometric(np.array(self.masters(x), dtype=np.float64), residual[: self.n_u])
        np.add.at(data, self.geometric_slots, vals)

    @property
    def n_free(self) -> int:
        return int(self.indptr.shape[0] - 1)

    @property
    def nnz(self) -> int:
        return int(self.indices.shape[0])

    def matrix_data(self, Ke: NDArray[np.float64], elements: NDArray[np.int64]) -> NDArray[np.float64]:
        """CSR data (nnz + 1,) of ``Tᵀ K_e T`` for element matrices ``Ke`` (k, n_loc, n_loc)."""
        m = int(self.counts[elements].max())  # callers group elements of similar counts
        loc = self.local[elements, :m]
        w = self.weight[elements, :m]
        n = Ke.shape[1]
        flat = np.arange(loc.shape[0])[:, None, None] * (n * n) + loc[:, :, None] * n + loc[:, None, :]
        gathered = Ke.reshape(-1).take(flat) * (w[:, :, None] * w[:, None, :])
        data = np.bincount(
            self.slot[elements, :m, :m].reshape(-1), weights=gathered.reshape(-1), minlength=self.nnz + 1
        )
        return np.asarray(data, dtype=np.float64)  # float64 already (weighted): no copy

    def add_displacement_terms(
        self,
        elements: NDArray[np.int64],
        f: NDArray[np.float64],
        K: NDArray[np.float64] | None,
        residual: NDArray[np.float64],
        data: NDArray[np.float64] | None,
    ) -> None:
        """Add element forces ``f`` (k, U_DOFS) to ``residual`` (n_dofs,) and, when both are
        given, element stiffnesses ``K`` (k, U_DOFS, U_DOFS) to the CSR ``data`` (nnz + 1,), in
        place: terms on the displacement parameters only (springs, hoops), padded to the
        local size and scattered as ``Tᵀ R_e``, ``Tᵀ K_e T``."""
        k, n_loc = elements.size, U_DOFS + (8 if self.n_p else 0)  # as gather's element vectors
        Re = np.zeros((k, n_loc))
        Re[:, :U_DOFS] = f
        residual += self.vector(Re, elements)
        if data is None or K is None:
            return
        Ke = np.zeros((k, n_loc, n_loc))
        Ke[:, :U_DOFS, :U_DOFS] = K
        counts = self.counts[elements]
        for c in np.unique(counts):  # matrix_data pads to the group's largest triplet count
            sel = np.flatnonzero(counts == c)
            data += self.matrix_data(Ke[sel], elements[sel])

    def matrix(self, data: NDArray[np.float64]) -> sp.csr_matrix:
        """The reduced CSR matrix of summed :meth:`matrix_data` (the sink entry dropped)."""
        return sp.csr_matrix((data[: self.nnz], self.indices, self.indptr), shape=(self.n_free, self.n_free))

    def vector(self, Re: NDArray[np.float64], elements: NDArray[np.int64]) -> NDArray[np.float64]:
        """Full global vector (n_dofs,) of ``Tᵀ R_e`` for element vectors ``Re`` (k, n_loc)
        (compiled, :func:`.gather_kernel.scatter`; :meth:`vector_numpy` the same sums)."""
        from .gather_kernel import scatter

        return scatter(Re, elements, self.local, self.glob, self.weight, self.n_dofs)

    def vector_numpy(self, Re: NDArray[np.float64], elements: NDArray[np.int64]) -> NDArray[np.float64]:
        """:meth:`vector` in numpy (the reference the compiled scatter is tested against)."""
        vals = np.take_along_axis(Re, self.local[elements], axis=1) * self.weight[elements]
        g = self.glob[elements]
        ok = g >= 0
        return np.asarray(np.bincount(g[ok], weights=vals[ok], minlength=self.n_dofs), dtype=np.float64)

    def gather(self, x: NDArray[np.float64], compiled: bool = True) -> NDArray[np.float64]:
        """Element dof values (E, n_local) of a full global vector (the map T itself; with
        multi-point constraints the slaves are first set from the masters, :meth:`expand`).
        ``compiled``: by :func:`.gather_kernel.gather` (numba), else in numpy (the same sums
        in the same order, equal bit for bit)."""
        E = self.local.shape[0]
        n_local = U_DOFS + (8 if self.n_p else 0)
        weight = self.weight
        if self.n_m:  # exact slaves through their own triplets; the composed ones only scatter
            self.set_state(x)
            x = self.expand(x)
            weight = self.weight if self.gather_weight is None else self.gather_weight
        if compiled:
            from .gather_kernel import gather

            return gather(x, self.local, self.glob, weight, n_local)
        out = np.zeros((E, n_local))
        vals = np.where(self.glob >= 0, x[np.maximum(self.glob, 0)], 0.0) * weight
        rows = np.repeat(np.arange(E), self.local.shape[1])
        np.add.at(out, (rows, self.local.reshape(-1)), vals.reshape(-1))
        return out


def build_dofmap(
    mesh: MeshDocument,
    fixed: NDArray[np.bool_],
    pressure: bool | str,
    mpc: Any = None,
    couple: Sequence[tuple[NDArray[np.int64], NDArray[np.int64]]] = (),
) -> DofMap:
    """Scatter plan for ``mesh`` with displacement dofs ``fixed`` (3P,) removed.

    Parameters
    ----------
    mesh : MeshDocument
    fixed : ndarray of bool, shape (3 P,)
        Constrained displacement dofs (Dirichlet), their values are set outside Newton.
    pressure : bool or str
        Mixed u–p (``../shared/docs/physiology.md`` §1.5) with a trilinear pressure:
        ``"continuous"`` (or True): one per mesh node, shared by the elements around it;
        ``"discontinuous"``: eight per element (its corners), not shared. False: no pressure.
    mpc : optional, duck-typed (``slaves, rows, masters, coef, n_masters`` and the methods
        ``displacements, coef_at, retract, geometric, geometric_entries, fit``; built by
        :class:`solver_service.mechanics.constraints.MultiPointConstraints`, which fem may not
        import). Slaves ``u_s(z)`` of master unknowns z (valve rings): every triplet (local,
        slave, w) is kept (gathered with the exact slave value, scattering the slave's residual;
        the slave is not free) and also becomes the triplets (local, master j, w T_sj) over T's
        structural entries, merged per (element, local, global) — the element map composed with
        T, so the assembly's single (local, glob, weight, slot) scatter is unchanged. T depends
        on the state: :meth:`DofMap.set_state` recomposes those weights. Masters are dofs
        n_u + n_p + j, free.
    couple : groups of element values, each ``(elements (k,), local dofs (k,))``, whose global
        dofs the tangent couples all to all although no one element holds them all (a valve lid's
        rim, :mod:`solver_service.mechanics.lid_load`): the pattern gets their clique.
    """
    emap = mesh.element_map
    E, P = mesh.n_elements, mesh.n_parameters
    n_u = 3 * P
    if pressure is True:
        pressure = "continuous"
    if pressure not in (False, "continuous", "discontinuous"):
        raise ValueError(f"unknown pressure interpolation {pressure!r}")
    n_p = {False: 0, "continuous": mesh.n_nodes, "discontinuous": 8 * E}[pressure]
    keep = np.abs(emap.weights) > 0
    el = emap.rows[keep] // 64
    a = emap.rows[keep] % 64
    w = emap.weights[keep]
    par = emap.params[keep]
    comp = np.arange(3)
    t_el = np.repeat(el, 3)
    t_loc = (3 * a[:, None] + comp).reshape(-1)
    t_glob = (3 * par[:, None] + comp).reshape(-1)
    t_w = np.repeat(w, 3)
    if pressure:
        pe = np.repeat(np.arange(E), 8)
        t_el = np.concatenate([t_el, pe])
        t_loc = np.concatenate([t_loc, U_DOFS + np.tile(np.arange(8), E)])
        pglob = mesh.elements.reshape(-1) if pressure == "continuous" else np.arange(8 * E)
        t_glob = np.concatenate([t_glob, n_u + pglob])
        t_w = np.concatenate([t_w, np.ones(8 * E)])
    n_m = 0 if mpc is None else int(mpc.n_masters)
    slave = np.zeros(n_u, dtype=bool)
    t_tag = np.full(t_el.size, -1, dtype=np.int64)  # composed triplet index, -1 for the others
    contrib = (np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0, dtype=np.int64))
    if mpc is not None and mpc.slaves.size:
        slave[mpc.slaves] = True
        t_el, t_loc, t_glob, t_w, t_tag, contrib = _compose(t_el, t_loc, t_glob, t_w, slave, mpc, n_u + n_p)
    # triplets of an element in increasing global dof: the scatter then walks each CSR row of
    # the element forwards (prefetch-friendly; the 64 MB data array of the LV does not fit in L2)
    order = np.lexsort((t_glob, t_el))
    t_el, t_loc, t_glob, t_w, t_tag = t_el[order], t_loc[order], t_glob[order], t_w[order], t_tag[order]
    counts = np.bincount(t_el, minlength=E)
    m = int(counts.max())
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pos = np.arange(t_el.size) - start[t_el]
    local = np.zeros((E, m), dtype=np.int64)
    glob = np.full((E, m), -1, dtype=np.int64)
    weight = np.zeros((E, m))
    local[t_el, pos], glob[t_el, pos], weight[t_el, pos] = t_loc, t_glob, t_w
    composed = t_tag >= 0
    mpc_pos = np.zeros(int(composed.sum()), dtype=np.int64)
    mpc_pos[t_tag[composed]] = (t_el * m + pos)[composed]
    gather_weight = None
    if n_m:
        gather_weight = weight.copy()
        gather_weight.reshape(-1)[mpc_pos] = 0.0

    free = np.ones(n_u + n_p + n_m, dtype=bool)
    free[:n_u] = ~np.asarray(fixed, dtype=bool) & ~slave
    reduced = np.full(n_u + n_p + n_m, -1, dtype=np.int64)
    reduced[free] = np.arange(int(free.sum()))
    n_free = int(free.sum())
    r = np.where(glob >= 0, reduced[np.maximum(glob, 0)], -1)
    cliques: list[NDArray[np.int64]] = []
    for els, locs in couple:
        hit = (local[els] == np.asarray(locs)[:, None]) & (np.arange(m)[None, :] < counts[els][:, None])
        dofs = r[els][hit]
        cliques.append(np.unique(dofs[dofs >= 0]))
    indptr, indices, slot = _pattern_and_slots(r, counts, n_free, cliques=cliques)
    geometric_slots = np.zeros(0, dtype=np.int64)
    if n_m:
        hr, hc = mpc.geometric_entries()
        geometric_slots = _csr_positions(indptr, indices, reduced[n_u + n_p + hr], reduced[n_u + n_p + hc])
    return DofMap(
        n_u=n_u,
        n_p=n_p,
        local=local,
        glob=glob,
        weight=weight,
        free=free,
        reduced=reduced,
        slot=slot,
        indptr=indptr,
        indices=indices,
        counts=counts,
        n_m=n_m,
        mpc_slaves=np.zeros(0, dtype=np.int64) if mpc is None else mpc.slaves,
        mpc=mpc,
        mpc_pos=mpc_pos,
        mpc_contrib=contrib[0],
        mpc_weight=contrib[1],
        mpc_entry=contrib[2],
        gather_weight=gather_weight,
        geometric_slots=geometric_slots,
    )


def _csr_positions(indptr, indices, rows, cols) -> NDArray[np.int64]:  # type: ignore[no-untyped-def]
    """Positions (k,) of entries (rows, cols) in a CSR pattern with sorted indices; ValueError if
    one is missing."""
    out = np.empty(rows.size, dtype=np.int64)
    for k, (i, j) in enumerate(zip(rows, cols, strict=True)):
        a, b = int(indptr[i]), int(indptr[i + 1])
        p = a + int(np.searchsorted(indices[a:b], j))
        if p >= b or indices[p] != j:
            raise ValueError(f"entry ({i}, {j}) of the rings' geometric tangent is not in the pattern")
        out[k] = p
    return out


def _pattern_and_slots(
    r: NDArray[np.int64],
    counts: NDArray[np.int64],
    n_free: int,
    compiled: bool = True,
    cliques: Sequence[NDArray[np.int64]] = (),
):
    """Reduced CSR pattern (sorted indices) and the slot (E, m, m) of every triplet pair.

    ``r`` (E, m): reduced dof of each triplet (-1: constrained or padding), increasing along
    each element's real triplets where >= 0 (the triplets are sorted by global dof). The
    pattern is the union of the elements' dof cliques: Incᵀ Inc of the element–dof incidence
    (sparse product); the slots then come from merging each element's sorted dofs with each
    of its rows (numba, :func:`.kernels.element_slots`), or, without numba, from one
    ``np.unique`` over every pair's key (the same numbers; ~15x slower on the LV 8×6×2;
    ``compiled=False`` forces it, for the test that holds the two equal). ``cliques``: further
    rows of the incidence (reduced dofs coupled all to all), which only widen the pattern.
    """
    E, m = r.shape
    ok = (r >= 0) & (np.arange(m)[None, :] < counts[:, None])
    rows = np.repeat(np.arange(E), m)[ok.reshape(-1)]
    cols = r[ok]
    if len(cliques):
        rows = np.concatenate([rows, *[np.full(c.size, E + k) for k, c in enumerate(cliques)]])
        cols = np.concatenate([cols, *cliques])
    inc = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(E + len(cliques), n_free))
    inc.data[:] = 1.0  # duplicates (two triplets, one dof) summed: only the structure matters
    pattern = (inc.T @ inc).tocsr()
    pattern.sort_indices()
    indptr = pattern.indptr.astype(np.int32)
    indices = pattern.indices.astype(np.int32)
    nnz = indices.size
    dtype = np.int32 if nnz < 2**31 - 1 else np.int64
    element_slots: Callable[..., Any] | None = None
    if compiled:
        try:
            from .kernels import element_slots
        except ImportError:  # pragma: no cover - numba missing: the reference path still runs
            pass
    if element_slots is not None:
        slot = np.empty((E, m, m), dtype=dtype)
        element_slots(r, counts, indptr.astype(np.int64), indices.astype(np.int64), nnz, slot)
        return indptr, indices, slot
    valid = (r[:, :, None] >= 0) & (r[:, None, :] >= 0)
    key = r[:, :, None] * n_free + r[:, None, :]
    # each pair's position among the pattern's (row, column) keys, which CSR keeps sorted
    pattern_key = np.repeat(np.arange(n_free, dtype=np.int64), np.diff(indptr)) * n_free + indices
    slot = np.full(key.shape, nnz, dtype=dtype)
    slot[valid] = np.searchsorted(pattern_key, key[valid])
    return indptr, indices, slot


def _compose(t_el, t_loc, t_glob, t_w, slave, mpc, master0):  # type: ignore[no-untyped-def]
    """Triplets plus, for every slave triplet, its composition with the masters.

    The slave triplets stay (gathered with the exact slave values; their residual is the
    slave's). Each (local, slave s, w) also gives (local, master j, w T_sj) for every
    structural entry of T, merged per (element, local, global) — several slaves of one element
    value (a collapsed or extraordinary node's ensemble map) reach the same master — and kept
    when the sum is zero at the reference (another state need not cancel). Returns the
    triplets, the composed index of each (-1 for the element map's own) and the contributions
    (composed index, element-map weight, T entry) from which :meth:`DofMap.set_state`
    recomposes the weights.
    """
    hit = (t_glob < slave.size) & slave[np.minimum(t_glob, slave.size - 1)]
    order = np.argsort(mpc.rows, kind="stable")
    rows, masters = mpc.rows[order], mpc.masters[order]
    count = np.bincount(rows, minlength=slave.size)
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    g = t_glob[hit]
    k = count[g]
    first = np.repeat(start[g], k)
    offset = np.arange(int(k.sum())) - np.repeat(np.cumsum(k) - k, k)
    idx = first + offset
    el = np.repeat(t_el[hit], k)
    loc = np.repeat(t_loc[hit], k)
    glob = master0 + masters[idx]
    key = np.stack([el, loc, glob], axis=1)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    contrib = (inv.astype(np.int64), np.repeat(t_w[hit], k), order[idx].astype(np.int64))
    wsum = np.bincount(inv, weights=contrib[1] * mpc.coef[contrib[2]], minlength=uniq.shape[0])
    n_own = t_el.size
    tag = np.concatenate([np.full(n_own, -1, dtype=np.int64), np.arange(uniq.shape[0], dtype=np.int64)])
    return (
        np.concatenate([t_el, uniq[:, 0]]),
        np.concatenate([t_loc, uniq[:, 1]]),
        np.concatenate([t_glob, uniq[:, 2]]),
        np.concatenate([t_w, wsum]),
        tag,
        contrib,
    )
