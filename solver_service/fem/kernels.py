"""Compiled (numba) element kernels: kinematics, volume and follower-pressure residual and
tangent, written straight into the CSR data of a :class:`~.dofmap.DofMap` scatter plan.

The same weak form as the numpy reference :func:`.assembly.volume_chunk` (its docstring has
the formulas; ``../shared/docs/physiology.md`` §1.4–1.5), split so that each part runs where
it is cheapest:

* :func:`deformation` (numba): ``F``, ``J = det F`` and ``C = FᵀF`` at every point (E, q);
* the constitutive law ``S``, ``D`` (numpy, vectorised over all points; the mechanics layer
  calls the materials, this module never sees them);
* :func:`volume` (numba): per element the volumetric terms (mixed u–p, penalty, the
  stabilised mixed form), ``R_u``, ``R_p``, ``K_uu = Gᵀ Y`` as BLAS products of 4 × 4
  blocks (16 × 3q) @ (3q × 144) (the upper 10 when the tangent is symmetric), ``K_up``,
  then the scatter ``Tᵀ K_e T`` through the plan's
  (local, glob, weight, slot) triplets into the reduced CSR data and the full residual
  (symmetric: the upper triangle only, then copied down by the plan's mirror map);
* :func:`follower` (numba): pressure on deformed faces, its non-symmetric tangent, the
  unit-pressure load vector ∂R/∂P, scattered the same way.

No (E, n_loc, n_loc) array exists: each thread owns one element's buffers
(:class:`Buffers`, allocated in numpy so the memory is visible to ``tracemalloc``).
Shapes: E elements, q points, 64 tricubic values (192 displacement dofs), ``n_pl`` pressure
basis functions per element (``psi`` (q, n_pl), any number), m triplets per element.

Threads: ``HERMITE_HEART_THREADS`` > 1 runs the element loop with ``numba.prange`` over
element colours (:func:`colour_elements`: elements of one colour share no global dof, so
their scatters never touch the same entry); the default (1) is the serial loop.

Where the time goes (LV 16×10×3, Land P3 loads, Guccione, 4³ points, process CPU per element on
the shared 2-core machine at load 7.5; ``benchmarks/assembly.py``): :func:`volume` with the tangent
0.46 ms — the 10 block products ≈ 0.17 (BLAS at ~52 GFLOP/s), the upper-triangle scatter (memory-
bound: it streams the plan's (E, m, m) slot array into the 8M-entry CSR data; the full one cost
0.09 ms more) and its mirror copy 0.04, building Y ≈ 0.07 (the previous split) — then
:func:`deformation` 0.019, the numba point law 0.012, :func:`follower` 0.009, of ~0.55–0.62 ms per
evaluation.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from .voigt import PAIRS

U_DOFS = 192

VIDX = np.empty((3, 3), dtype=np.int64)
VIDX[PAIRS[:, 0], PAIRS[:, 1]] = np.arange(6)
VIDX[PAIRS[:, 1], PAIRS[:, 0]] = np.arange(6)

MODES = {"none": 0, "mixed": 1, "penalty": 2}


_CONTROLLER = None


def blas_single_thread():
    """Context: BLAS on ``HERMITE_HEART_BLAS_THREADS`` threads (default 1) while the kernels run.

    Each element's products are small ((16 × 3q) @ (3q × 144)); with OpenBLAS's own threads
    on this 2-core machine one assembly of the 32-element test ball took 0.25–0.9 s against
    0.075 s single-threaded (benchmarks/assembly.py times both). Parallelism, if wanted, is
    the element loop's (:func:`threads`). The controller is made once (``threadpool_limits``
    re-scans the loaded libraries, ~2 ms a call).
    """
    global _CONTROLLER
    if _CONTROLLER is None:
        import scipy.linalg.cython_blas  # noqa: F401  (the BLAS numba's np.dot calls)
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=_env_int("HERMITE_HEART_BLAS_THREADS", 1), user_api="blas")


def _env_int(name: str, default: int) -> int:
    raw = os.environ.get(name, str(default))
    try:
        return max(1, int(raw))
    except ValueError as exc:
        raise ValueError(f"{name} must be an integer, got {raw!r}") from exc


def threads() -> int:
    """Element-loop threads from ``HERMITE_HEART_THREADS`` (default 1 = serial loop)."""
    return min(_env_int("HERMITE_HEART_THREADS", 1), numba.config.NUMBA_NUM_THREADS)


# --------------------------------------------------------------------------- kinematics


@njit(cache=True)
def _deformation(G, ue, F, J, C):  # pragma: no cover - compiled
    E, nq = G.shape[0], G.shape[1]
    for e in range(E):
        for q in range(nq):
            # scalar accumulators: no per-point temporary array
            f00 = f01 = f02 = f10 = f11 = f12 = f20 = f21 = f22 = 0.0
            for a in range(64):
                u0, u1, u2 = ue[e, a, 0], ue[e, a, 1], ue[e, a, 2]
                g0, g1, g2 = G[e, q, a, 0], G[e, q, a, 1], G[e, q, a, 2]
                f00 += u0 * g0
                f01 += u0 * g1
                f02 += u0 * g2
                f10 += u1 * g0
                f11 += u1 * g1
                f12 += u1 * g2
                f20 += u2 * g0
                f21 += u2 * g1
                f22 += u2 * g2
            f00 += 1.0
            f11 += 1.0
            f22 += 1.0
            F[e, q, 0, 0], F[e, q, 0, 1], F[e, q, 0, 2] = f00, f01, f02
            F[e, q, 1, 0], F[e, q, 1, 1], F[e, q, 1, 2] = f10, f11, f12
            F[e, q, 2, 0], F[e, q, 2, 1], F[e, q, 2, 2] = f20, f21, f22
            J[e, q] = (
                f00 * (f11 * f22 - f12 * f21) - f01 * (f10 * f22 - f12 * f20) + f02 * (f10 * f21 - f11 * f20)
            )
            c00 = f00 * f00 + f10 * f10 + f20 * f20
            c11 = f01 * f01 + f11 * f11 + f21 * f21
            c22 = f02 * f02 + f12 * f12 + f22 * f22
            c01 = f00 * f01 + f10 * f11 + f20 * f21
            c02 = f00 * f02 + f10 * f12 + f20 * f22
            c12 = f01 * f02 + f11 * f12 + f21 * f22
            C[e, q, 0, 0], C[e, q, 1, 1], C[e, q, 2, 2] = c00, c11, c22
            C[e, q, 0, 1], C[e, q, 1, 0] = c01, c01
            C[e, q, 0, 2], C[e, q, 2, 0] = c02, c02
            C[e, q, 1, 2], C[e, q, 2, 1] = c12, c12


def deformation(G: NDArray[np.float64], ue: NDArray[np.float64]):
    """``F`` (E, q, 3, 3), ``J`` (E, q), ``C`` (E, q, 3, 3) from gradients G (E, q, 64, 3) (1/mm)
    and element displacement values ue (E, 64, 3) (mm)."""
    E, nq = G.shape[:2]
    F = np.empty((E, nq, 3, 3))
    J = np.empty((E, nq))
    C = np.empty((E, nq, 3, 3))
    _deformation(np.ascontiguousarray(G), np.ascontiguousarray(ue), F, J, C)
    return F, J, C


@njit(cache=True)
def element_slots(r, counts, indptr, indices, sink, slot):  # pragma: no cover - compiled
    """slot[e, t1, t2] = CSR position of (r[e, t1], r[e, t2]), ``sink`` where either is < 0
    or t1/t2 is padding (setup of :func:`.dofmap.build_dofmap`). r's valid entries increase
    along each element (ties adjacent), so each row is one forward merge with the row's
    sorted indices."""
    E, m = r.shape
    for e in range(E):
        n = counts[e]
        for t1 in range(m):
            r1 = r[e, t1] if t1 < n else -1
            if r1 < 0:
                for t2 in range(m):
                    slot[e, t1, t2] = sink
                continue
            k = indptr[r1]
            for t2 in range(m):
                r2 = r[e, t2] if t2 < n else -1
                if r2 < 0:
                    slot[e, t1, t2] = sink
                    continue
                while indices[k] < r2:
                    k += 1
                slot[e, t1, t2] = k


# --------------------------------------------------------------------------- buffers


@dataclass(frozen=True)
class Buffers:
    """One element's work arrays per thread (leading axis: thread).

    Re (n_loc,), Ke (n_loc, n_loc), Y (4, 3q, 144), Gt (4, 16, 3q), GT (3q, 64),
    Kb (4, 4, 16, 144), HGt (192, q), Kup (192, n_pl) (the face kernel makes its own small
    compact buffers per call). Exact shapes: numba's
    ``np.dot(a, b, out)`` needs contiguous operands.
    """

    Re: NDArray[np.float64]
    Ke: NDArray[np.float64]
    Y: NDArray[np.float64]
    Gt: NDArray[np.float64]
    GT: NDArray[np.float64]
    Kb: NDArray[np.float64]
    HGt: NDArray[np.float64]
    Kup: NDArray[np.float64]


def buffers(n_threads: int, nq: int, n_pl: int) -> Buffers:
    n_loc = U_DOFS + n_pl
    return Buffers(
        Re=np.zeros((n_threads, n_loc)),
        Ke=np.zeros((n_threads, n_loc, n_loc)),
        Y=np.zeros((n_threads, 4, 3 * nq, 144)),
        Gt=np.zeros((n_threads, 4, 16, 3 * nq)),
        GT=np.zeros((n_threads, 3 * nq, 64)),
        Kb=np.zeros((n_threads, 4, 4, 16, 144)),
        HGt=np.zeros((n_threads, U_DOFS, nq)),
        Kup=np.zeros((n_threads, U_DOFS, n_pl)),
    )


# --------------------------------------------------------------------------- volume


@njit(cache=True)
def _element(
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
    Re,
    Ke,
    Y,
    Gt,
    GT,
    Kb,
    HGt,
    Kup,
):  # pragma: no cover - compiled
    """Element residual Re (n_loc,) and, if ``tangent``, matrix Ke (n_loc, n_loc) of element e.

    K_uu is assembled in 4 × 4 blocks of 16 basis functions, ``Kb[A, B] = Gt[A] @ Y[B]``
    ((16 × 3q) @ (3q × 144), column (3i + k) 16 + b'); ``sym`` (ℂ major-symmetric: no active
    slope) computes the 10 blocks A ≤ B and mirrors the rest.
    """
    nq = dV.shape[1]
    npl = psi.shape[1]
    mixed = mode == 1
    nloc = U_DOFS + (npl if mixed else 0)
    Sq = np.empty((3, 3))
    Dq = np.empty((6, 6))
    P = np.empty((3, 3))
    Ci = np.empty((3, 3))
    ci = np.empty(6)
    T1 = np.empty((3, 3, 3, 3))
    A = np.empty((3, 3, 3, 3))
    adj = np.empty((3, 3))
    for l in range(nloc):
        Re[l] = 0.0
    # gradients with the basis index last (contiguous inner loops): GT[3q + L, b] = G_bL,
    # and the left factor of the block products Gt[A, a', 3q + J] = G_(16A + a')J
    for q in range(nq):
        for b in range(64):
            for L in range(3):
                GT[3 * q + L, b] = G[e, q, b, L]
        if tangent:
            for b in range(64):
                for L in range(3):
                    Gt[b // 16, b % 16, 3 * q + L] = G[e, q, b, L]
    for q in range(nq):
        w = dV[e, q]
        Jq = Jd[e, q]
        for i in range(3):
            for j in range(3):
                Sq[i, j] = S[e, q, i, j]
        if tangent:
            for i in range(6):
                for j in range(6):
                    Dq[i, j] = D[e, q, i, j]
        if mode != 0:
            # C⁻¹ by the adjugate, as fem.kinematics.inv3 does (det 0 -> divide by 1)
            c00 = (
                F[e, q, 0, 0] * F[e, q, 0, 0] + F[e, q, 1, 0] * F[e, q, 1, 0] + F[e, q, 2, 0] * F[e, q, 2, 0]
            )
            c11 = (
                F[e, q, 0, 1] * F[e, q, 0, 1] + F[e, q, 1, 1] * F[e, q, 1, 1] + F[e, q, 2, 1] * F[e, q, 2, 1]
            )
            c22 = (
                F[e, q, 0, 2] * F[e, q, 0, 2] + F[e, q, 1, 2] * F[e, q, 1, 2] + F[e, q, 2, 2] * F[e, q, 2, 2]
            )
            c01 = (
                F[e, q, 0, 0] * F[e, q, 0, 1] + F[e, q, 1, 0] * F[e, q, 1, 1] + F[e, q, 2, 0] * F[e, q, 2, 1]
            )
            c02 = (
                F[e, q, 0, 0] * F[e, q, 0, 2] + F[e, q, 1, 0] * F[e, q, 1, 2] + F[e, q, 2, 0] * F[e, q, 2, 2]
            )
            c12 = (
                F[e, q, 0, 1] * F[e, q, 0, 2] + F[e, q, 1, 1] * F[e, q, 1, 2] + F[e, q, 2, 1] * F[e, q, 2, 2]
            )
            a00 = c11 * c22 - c12 * c12
            a01 = c02 * c12 - c01 * c22
            a02 = c01 * c12 - c02 * c11
            a11 = c00 * c22 - c02 * c02
            a12 = c02 * c01 - c00 * c12
            a22 = c00 * c11 - c01 * c01
            det = c00 * a00 + c01 * a01 + c02 * a02
            if det == 0.0:
                det = 1.0
            Ci[0, 0] = a00 / det
            Ci[0, 1] = a01 / det
            Ci[1, 0] = a01 / det
            Ci[0, 2] = a02 / det
            Ci[2, 0] = a02 / det
            Ci[1, 1] = a11 / det
            Ci[1, 2] = a12 / det
            Ci[2, 1] = a12 / det
            Ci[2, 2] = a22 / det
            for v in range(6):
                ci[v] = Ci[pairs[v, 0], pairs[v, 1]]
            # volumetric part: S += h C⁻¹, D += a C⁻¹⊗C⁻¹ + b 𝕀_{C⁻¹}
            h = 0.0
            ac = 0.0
            bi = 0.0
            if mixed:
                p = 0.0
                for c in range(npl):
                    p += pe[e, c] * psi[q, c]
                h = -p * Jq
                ac = -p * Jq
                bi = 2.0 * p * Jq
                if kappa != 0.0:
                    # stabilisation κ (J − 1 − ln J): J U' = κ (J − 1), J (U' + J U'') = κ J
                    hyd = kappa * (Jq - 1.0)
                    h += hyd
                    ac += kappa * Jq
                    bi += -2.0 * hyd
            else:
                hyd = kappa * Jq * (Jq - 1.0) - s0[e]
                h = hyd
                ac = kappa * Jq * (2.0 * Jq - 1.0)
                bi = -2.0 * hyd
            for i in range(3):
                for j in range(3):
                    Sq[i, j] += h * Ci[i, j]
            if tangent:
                for v in range(6):
                    i, j = pairs[v, 0], pairs[v, 1]
                    for u in range(6):
                        k, l = pairs[u, 0], pairs[u, 1]
                        II = 0.5 * (Ci[i, k] * Ci[j, l] + Ci[i, l] * Ci[j, k])
                        Dq[v, u] += ac * ci[v] * ci[u] + bi * II
        # residual R_u[a, i] = Σ_q dV (F S)_iJ G_aJ
        for i in range(3):
            for j in range(3):
                P[i, j] = w * (F[e, q, i, 0] * Sq[0, j] + F[e, q, i, 1] * Sq[1, j] + F[e, q, i, 2] * Sq[2, j])
        g0, g1, g2 = GT[3 * q], GT[3 * q + 1], GT[3 * q + 2]
        for a in range(64):
            for i in range(3):
                Re[3 * a + i] += P[i, 0] * g0[a] + P[i, 1] * g1[a] + P[i, 2] * g2[a]
        if mixed:
            for c in range(npl):
                Re[U_DOFS + c] -= w * (Jq - 1.0) * psi[q, c]
        if not tangent:
            continue
        # A_iJkL = dV (F_iI ℂ_IJKL F_kK + S_JL δ_ik)
        for i in range(3):
            for J in range(3):
                for K in range(3):
                    for L in range(3):
                        s = 0.0
                        for I in range(3):
                            s += F[e, q, i, I] * Dq[vidx[I, J], vidx[K, L]]
                        T1[i, J, K, L] = s
        for i in range(3):
            for J in range(3):
                for k in range(3):
                    for L in range(3):
                        s = (
                            T1[i, J, 0, L] * F[e, q, k, 0]
                            + T1[i, J, 1, L] * F[e, q, k, 1]
                            + T1[i, J, 2, L] * F[e, q, k, 2]
                        )
                        if i == k:
                            s += Sq[J, L]
                        A[i, J, k, L] = w * s
        # Y[B, 3q + J, (3i + k) 16 + b'] = Σ_L A_iJkL G_bL, b = 16 B + b'
        for J in range(3):
            row = 3 * q + J
            for i in range(3):
                for k in range(3):
                    x0, x1, x2 = A[i, J, k, 0], A[i, J, k, 1], A[i, J, k, 2]
                    base = (3 * i + k) * 16
                    for B in range(4):
                        y = Y[B, row]
                        for bb in range(16):
                            b = 16 * B + bb
                            y[base + bb] = x0 * g0[b] + x1 * g1[b] + x2 * g2[b]
        if mixed:
            # H = J F⁻ᵀ dV (J > 0; as the reference, F⁻¹ with det 0 -> 1 and J ≤ 0 -> factor 1)
            f = F[e, q]
            adj[0, 0] = f[1, 1] * f[2, 2] - f[1, 2] * f[2, 1]
            adj[0, 1] = f[0, 2] * f[2, 1] - f[0, 1] * f[2, 2]
            adj[0, 2] = f[0, 1] * f[1, 2] - f[0, 2] * f[1, 1]
            adj[1, 0] = f[1, 2] * f[2, 0] - f[1, 0] * f[2, 2]
            adj[1, 1] = f[0, 0] * f[2, 2] - f[0, 2] * f[2, 0]
            adj[1, 2] = f[0, 2] * f[1, 0] - f[0, 0] * f[1, 2]
            adj[2, 0] = f[1, 0] * f[2, 1] - f[1, 1] * f[2, 0]
            adj[2, 1] = f[0, 1] * f[2, 0] - f[0, 0] * f[2, 1]
            adj[2, 2] = f[0, 0] * f[1, 1] - f[0, 1] * f[1, 0]
            dd = Jq if Jq != 0.0 else 1.0
            jp = Jq if Jq > 0.0 else 1.0
            fac = jp * w / dd
            for a in range(64):
                for i in range(3):
                    # F⁻ᵀ[i, J] = F⁻¹[J, i] = adj[J, i] / det
                    HGt[3 * a + i, q] = fac * (adj[0, i] * g0[a] + adj[1, i] * g1[a] + adj[2, i] * g2[a])
    if not tangent:
        return
    for Ab in range(4):
        for Bb in range(Ab if sym else 0, 4):
            np.dot(Gt[Ab], Y[Bb], Kb[Ab, Bb])
            blk = Kb[Ab, Bb]
            for aa in range(16):
                for i in range(3):
                    r = 3 * (16 * Ab + aa) + i
                    for k in range(3):
                        col = (3 * i + k) * 16
                        for bb in range(16):
                            Ke[r, 3 * (16 * Bb + bb) + k] = blk[aa, col + bb]
    if sym:
        for r in range(16 * 3, U_DOFS):
            for c in range(0, 48 * (r // 48)):
                Ke[r, c] = Ke[c, r]
    if mixed:
        np.dot(HGt, psi, Kup)
        for r in range(U_DOFS):
            for c in range(npl):
                Ke[r, U_DOFS + c] = -Kup[r, c]
                Ke[U_DOFS + c, r] = -Kup[r, c]
        for c in range(npl):
            for d in range(npl):
                Ke[U_DOFS + c, U_DOFS + d] = 0.0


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


@njit(cache=True)
def _follower(
    elements,
    X,
    ue,
    wts,
    phi,
    dps,
    dqs,
    fb,
    sign,
    pressure,
    tangent,
    want_unit,
    local,
    glob,
    weight,
    slot,
    counts,
    R,
    data,
    unit,
    Re,
    Ke,
    Z,
    Wt,
    Kuu,
):  # pragma: no cover - compiled
    """Follower pressure on the faces of one group, over the face's basis functions ``fb``
    (nf,) only: the others (and their derivatives along the face) vanish on it exactly, so
    their rows and columns of the face tangent are zero. Re (3 nf,), Ke (3 nf, 3 nf) and
    the scatter are in the compact numbering 3 j + i of basis fb[j]; Z (q_f, 9 nf),
    Wt (nf, q_f), Kuu (nf, 9 nf)."""
    nqf = wts.shape[0]
    nf = fb.shape[0]
    xe = np.empty((nf, 3))
    xs = np.empty(3)
    xt = np.empty(3)
    nda = np.empty(3)
    Ms = np.empty((3, 3))
    Mt = np.empty((3, 3))
    compact = np.full(U_DOFS, -1, dtype=np.int64)  # element u dof -> compact dof (or -1)
    for j in range(nf):
        for i in range(3):
            compact[3 * fb[j] + i] = 3 * j + i
    tl = np.empty(local.shape[1], dtype=np.int64)  # the element's face triplets
    for idx in range(elements.shape[0]):
        e = elements[idx]
        for j in range(nf):
            a = fb[j]
            for i in range(3):
                xe[j, i] = X[e, a, i] + ue[e, a, i]
        for l in range(3 * nf):
            Re[l] = 0.0
        for q in range(nqf):
            for i in range(3):
                s0 = 0.0
                s1 = 0.0
                for j in range(nf):
                    s0 += dps[q, fb[j]] * xe[j, i]
                    s1 += dqs[q, fb[j]] * xe[j, i]
                xs[i] = s0
                xt[i] = s1
            nda[0] = sign * (xs[1] * xt[2] - xs[2] * xt[1])
            nda[1] = sign * (xs[2] * xt[0] - xs[0] * xt[2])
            nda[2] = sign * (xs[0] * xt[1] - xs[1] * xt[0])
            for j in range(nf):
                c = wts[q] * phi[q, fb[j]]
                for i in range(3):
                    Re[3 * j + i] += c * nda[i]  # unit pressure
            if tangent:
                # Ms = −[x_,t]×, Mt = [x_,s]× (see faces.py); Z[q, (3i + k) nf + j]
                Ms[0, 0], Ms[0, 1], Ms[0, 2] = 0.0, xt[2], -xt[1]
                Ms[1, 0], Ms[1, 1], Ms[1, 2] = -xt[2], 0.0, xt[0]
                Ms[2, 0], Ms[2, 1], Ms[2, 2] = xt[1], -xt[0], 0.0
                Mt[0, 0], Mt[0, 1], Mt[0, 2] = 0.0, -xs[2], xs[1]
                Mt[1, 0], Mt[1, 1], Mt[1, 2] = xs[2], 0.0, -xs[0]
                Mt[2, 0], Mt[2, 1], Mt[2, 2] = -xs[1], xs[0], 0.0
                for i in range(3):
                    for k in range(3):
                        base = (3 * i + k) * nf
                        ms, mt = Ms[i, k], Mt[i, k]
                        for j in range(nf):
                            b = fb[j]
                            Z[q, base + j] = ms * dps[q, b] + mt * dqs[q, b]
                c = pressure * sign * wts[q]
                for j in range(nf):
                    Wt[j, q] = c * phi[q, fb[j]]
        nt = 0
        for t in range(counts[e]):
            l = local[e, t]
            if l < U_DOFS and compact[l] >= 0:
                tl[nt] = t
                nt += 1
        for a1 in range(nt):
            t1 = tl[a1]
            g1 = glob[e, t1]
            if g1 < 0:
                continue
            v = weight[e, t1] * Re[compact[local[e, t1]]]
            R[g1] += pressure * v
            if want_unit:
                unit[g1] += v
        if tangent:
            np.dot(Wt, Z, Kuu)
            for j in range(nf):
                for i in range(3):
                    r = 3 * j + i
                    for jb in range(nf):
                        for k in range(3):
                            Ke[r, 3 * jb + k] = Kuu[j, (3 * i + k) * nf + jb]
            for a1 in range(nt):
                t1 = tl[a1]
                if glob[e, t1] < 0:
                    continue
                w1 = weight[e, t1]
                r = compact[local[e, t1]]
                for a2 in range(nt):
                    t2 = tl[a2]
                    data[slot[e, t1, t2]] += w1 * weight[e, t2] * Ke[r, compact[local[e, t2]]]


def follower(
    plan,
    group,
    X,
    ue,
    pressure: float,
    R,
    data,
    tangent: bool,
    bufs: Buffers,
    unit=None,
) -> None:
    """Add pressure ``pressure`` (kPa) on a :class:`~.faces.FaceGroup` to ``R`` and ``data``.

    ``X``, ``ue`` (E, 64, 3): reference positions and displacements (mm). ``unit`` (n_dofs,)
    or None: receives the unit-pressure load ∂R/∂P (mm²). Serial (faces of one group share
    dofs and are few). Only the basis functions that are nonzero on the face (32 of 64 for
    tricubic Hermite: :func:`face_basis`) enter, a quarter of the scatter of the full element.
    """
    from shared.topology import FACE_AXES, FACE_NORMAL_SIGN

    p, q = FACE_AXES[group.face]
    dps = np.ascontiguousarray(group.dphi[:, :, p])
    dqs = np.ascontiguousarray(group.dphi[:, :, q])
    fb = face_basis(group.phi, dps, dqs)
    nqf, nf = group.weights.shape[0], fb.size
    want_unit = unit is not None
    with blas_single_thread():
        _follower(
            group.elements,
            X,
            ue,
            group.weights,
            group.phi,
            dps,
            dqs,
            fb,
            float(FACE_NORMAL_SIGN[group.face]),
            float(pressure),
            tangent,
            want_unit,
            plan.local,
            plan.glob,
            plan.weight,
            plan.slot,
            plan.counts,
            R,
            data,
            unit if want_unit else np.zeros(1),
            np.zeros(3 * nf),
            np.zeros((3 * nf, 3 * nf)),
            np.zeros((nqf, 9 * nf)),
            np.zeros((nf, nqf)),
            np.zeros((nf, 9 * nf)),
        )


def face_basis(phi, dps, dqs) -> NDArray[np.int64]:
    """Basis functions (nf,) with a nonzero value or face-tangential derivative at some face
    point: phi, dps, dqs (q_f, 64). The rest contribute exact zeros to the follower load."""
    nz = (phi != 0.0) | (dps != 0.0) | (dqs != 0.0)
    return np.flatnonzero(nz.any(axis=0)).astype(np.int64)
