"""The volume element loop (numba): every element through :func:`.element_kernel._element`,
scattered into the CSR data of a :class:`~.dofmap.DofMap` plan, serially or over element
colours with ``numba.prange`` (:func:`colour_elements`)."""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from .element_kernel import VIDX, Buffers, _element
from .kernel_threads import blas_single_thread
from .voigt import PAIRS


@njit(cache=True)
def _scatter(e, Re, Ke, tangent, half, local, glob, weight, slot, counts, R, data):  # pragma: no cover
    """R[glob] += w Re[local]; data[slot] += w w' Ke[local, local'] (the sink slot = len(data) - 1).

    ``half`` (Ke symmetric): only the pairs with glob' ≥ glob, the upper triangle of the
    reduced matrix (the plan sorts an element's triplets by global dof, so these are the t2
    from the first triplet of t1's dof on); :func:`mirror` copies it to the lower one.
    """
    m = counts[e]
    t1s = 0
    for t1 in range(m):
        l1 = local[e, t1]
        g1 = glob[e, t1]
        if g1 < 0:
            continue
        if t1 == 0 or glob[e, t1 - 1] != g1:
            t1s = t1  # first triplet of this global dof (ties are adjacent)
        w1 = weight[e, t1]
        R[g1] += w1 * Re[l1]
        if tangent:
            for t2 in range(t1s if half else 0, m):
                data[slot[e, t1, t2]] += w1 * weight[e, t2] * Ke[l1, local[e, t2]]


@njit(cache=True)
def _mirror(lower, upper, data):  # pragma: no cover - compiled
    for j in range(lower.shape[0]):
        data[lower[j]] = data[upper[j]]


@njit(cache=True)
def _volume_serial(
    order,
    cstart,
    sym,
    GT,
    Kb,
    G,
    dV,
    psi,
    F,
    Jd,
    S,
    D,
    pe,
    mode,
    kappa,
    s0,
    tangent,
    vidx,
    pairs,
    local,
    glob,
    weight,
    slot,
    counts,
    R,
    data,
    Re,
    Ke,
    Y,
    Gt,
    HGt,
    Kup,
):  # pragma: no cover
    for k in range(order.shape[0]):
        e = order[k]
        _element(
            e,
            G,
            dV,
            psi,
            F,
            Jd,
            S,
            D,
            pe,
            mode,
            kappa,
            s0,
            tangent,
            sym,
            vidx,
            pairs,
            Re[0],
            Ke[0],
            Y[0],
            Gt[0],
            GT[0],
            Kb[0],
            HGt[0],
            Kup[0],
        )
        _scatter(e, Re[0], Ke[0], tangent, sym, local, glob, weight, slot, counts, R, data)


@njit(cache=True, parallel=True)
def _volume_parallel(
    order,
    cstart,
    sym,
    GT,
    Kb,
    G,
    dV,
    psi,
    F,
    Jd,
    S,
    D,
    pe,
    mode,
    kappa,
    s0,
    tangent,
    vidx,
    pairs,
    local,
    glob,
    weight,
    slot,
    counts,
    R,
    data,
    Re,
    Ke,
    Y,
    Gt,
    HGt,
    Kup,
):  # pragma: no cover
    nt = Re.shape[0]
    for c in range(cstart.shape[0] - 1):
        lo, hi = cstart[c], cstart[c + 1]
        # elements of one colour share no global dof: their scatters are disjoint
        for t in prange(nt):
            for k in range(lo + t, hi, nt):
                e = order[k]
                _element(
                    e,
                    G,
                    dV,
                    psi,
                    F,
                    Jd,
                    S,
                    D,
                    pe,
                    mode,
                    kappa,
                    s0,
                    tangent,
                    sym,
                    vidx,
                    pairs,
                    Re[t],
                    Ke[t],
                    Y[t],
                    Gt[t],
                    GT[t],
                    Kb[t],
                    HGt[t],
                    Kup[t],
                )
                _scatter(e, Re[t], Ke[t], tangent, sym, local, glob, weight, slot, counts, R, data)


def colour_elements(
    glob: NDArray[np.int64], counts: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Greedy colouring: elements of one colour share no global dof (setup, once per mesh).

    Returns ``order`` (E,) elements sorted by colour and ``cstart`` (n_colours + 1,) the
    colour boundaries in ``order``.
    """
    import scipy.sparse as sp

    E, m = glob.shape
    ok = (glob >= 0) & (np.arange(m)[None, :] < counts[:, None])
    rows = np.repeat(np.arange(E), m)[ok.reshape(-1)]
    B = sp.csr_matrix((np.ones(rows.size), (rows, glob[ok])), shape=(E, int(glob.max()) + 1))
    adj = (B @ B.T).tocsr()
    colour = np.full(E, -1, dtype=np.int64)
    for e in range(E):  # setup only: once per mesh, never per Newton iteration
        taken = set(colour[adj.indices[adj.indptr[e] : adj.indptr[e + 1]]].tolist())
        c = 0
        while c in taken:
            c += 1
        colour[e] = c
    order = np.argsort(colour, kind="stable")
    cstart = np.concatenate([[0], np.cumsum(np.bincount(colour))]).astype(np.int64)
    return order.astype(np.int64), cstart


def volume(
    plan,
    G,
    dV,
    psi,
    F,
    J,
    S,
    D,
    pe,
    mode: int,
    kappa: float,
    s0,
    R,
    data,
    tangent: bool,
    bufs: Buffers,
    order,
    cstart,
    symmetric: bool = False,
) -> None:
    """Add the volume residual to ``R`` (n_dofs,) and tangent to ``data`` (nnz + 1,) in place.

    ``plan`` is the :class:`~.dofmap.DofMap`; ``S`` (E, q, 3, 3), ``D`` (E, q, 6, 6) the
    constitutive stress and tangent (kPa, active part included, volumetric part not);
    ``pe`` (E, n_pl) element pressures (kPa; (E, 0) without); ``mode`` :data:`MODES`;
    ``kappa`` (kPa) the penalty or the mixed form's stabilisation; ``s0`` (E,) the
    reference pressure cancelled in penalty form; ``order``/``cstart`` the element order
    and colour boundaries (serial: any order, one colour). ``bufs`` has one row per thread.
    ``symmetric``: D is major-symmetric at every point (no active slope), so K_uu is built
    from its upper block triangle (10 of 16 block products) and only the upper triangle of
    the reduced matrix is scattered, then mirrored (:attr:`DofMap.mirror`): call this before
    adding any non-symmetric part (the follower pressure) to ``data``.
    """
    run = _volume_parallel if bufs.Re.shape[0] > 1 else _volume_serial
    with blas_single_thread():
        run(
            order,
            cstart,
            bool(symmetric),
            bufs.GT,
            bufs.Kb,
            G,
            dV,
            psi,
            F,
            J,
            S,
            D,
            pe,
            mode,
            float(kappa),
            s0,
            tangent,
            VIDX,
            PAIRS,
            plan.local,
            plan.glob,
            plan.weight,
            plan.slot,
            plan.counts,
            R,
            data,
            bufs.Re,
            bufs.Ke,
            bufs.Y,
            bufs.Gt,
            bufs.HGt,
            bufs.Kup,
        )
    if tangent and symmetric:
        lower, upper = plan.mirror
        _mirror(lower, upper, data)


# --------------------------------------------------------------------------- follower pressure
