"""Compiled cavity volume and its exact gradient: :func:`shared.numerics.cavity.volume` as one numba pass.

The same discrete formula as ``shared/numerics/cavity.py`` (face integral of (x − o)·ν/3 with the cone
lids of the rim loops, o the first loop's centroid; its derivative with respect to the element
values, the centroids' dependence included), evaluated face by face and edge by edge with the
64-term basis sums written out, instead of numpy's batched products, crosses and ``np.add.at``
(about 1.7 ms per cavity and evaluation on a four-chamber heart, a fifth of a coupled
iteration), with scalar accumulators and the volume's factor 1/3 folded into each point's
coefficients (equal to the plain formula to round-off, not bit for bit; 0.7 ms per cavity
before). The sums run over the basis functions not zero on the face, edge or sample only
(:func:`_compact`: 16 of the 64 on a face, 4 on an edge; 0.72 → 0.32 ms for the four-chamber
LV, 2.1 → 0.8 ms for its four cavities, the same bits). ``shared/`` stays numpy-only for
Blender; the solver calls this one, and the tests pin it to the numpy reference to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from shared.numerics.cavity import CavityPlan


@njit(cache=True)
def _cavity(
    X,
    face_el,
    sign,
    face_idx,
    phi,
    dphi_s,
    dphi_t,
    w,
    edge_el,
    edge_loop,
    edge_idx,
    edge_phi,
    edge_dphi,
    edge_w,
    sample_el,
    sample_idx,
    sample_phi,
    sample_loop,
    n_loops,
    gradient,
    grad,
):  # pragma: no cover - compiled
    """The tables are compact (:func:`_compact`): ``*_idx`` (·, m) the basis functions that are
    not zero on a face (16 of 64), an edge or at a sample (4), the values over them."""
    c = np.zeros((max(n_loops, 1), 3))
    cnt = np.zeros(max(n_loops, 1))
    for n in range(sample_el.size):
        e, lp = sample_el[n], sample_loop[n]
        for j in range(sample_idx.shape[1]):
            a = sample_idx[n, j]
            for i in range(3):
                c[lp, i] += sample_phi[n, j] * X[e, a, i]
        cnt[lp] += 1.0
    for lp in range(n_loops):
        for i in range(3):
            c[lp, i] /= cnt[lp]
    o = np.zeros(3)
    if n_loops > 0:
        o[:] = c[0]
    V = 0.0
    third = 1.0 / 3.0
    for k in range(face_el.size):
        e, sg = face_el[k], sign[k]
        for q in range(w.size):
            # scalar accumulators (registers, not a 3-vector in memory each term)
            x0 = x1 = x2 = s0_ = s1_ = s2_ = t0_ = t1_ = t2_ = 0.0
            for j in range(face_idx.shape[1]):
                a = face_idx[k, j]
                p, ps, pt = phi[k, q, j], dphi_s[k, q, j], dphi_t[k, q, j]
                v0, v1, v2 = X[e, a, 0], X[e, a, 1], X[e, a, 2]
                x0 += p * v0
                x1 += p * v1
                x2 += p * v2
                s0_ += ps * v0
                s1_ += ps * v1
                s2_ += ps * v2
                t0_ += pt * v0
                t1_ += pt * v1
                t2_ += pt * v2
            r0, r1, r2 = x0 - o[0], x1 - o[1], x2 - o[2]
            n0 = sg * (s1_ * t2_ - s2_ * t1_)
            n1 = sg * (s2_ * t0_ - s0_ * t2_)
            n2 = sg * (s0_ * t1_ - s1_ * t0_)
            V += w[q] * (r0 * n0 + r1 * n1 + r2 * n2)
            if gradient:
                # the factor 1/3 of the volume folded into the coefficients (one product per
                # coefficient instead of a division per basis function and component)
                ws = w[q] * sg * third
                # d nu: xt x r for dx_s, r x xs for dx_t (times sign and weight)
                c0 = ws * (t1_ * r2 - t2_ * r1)
                c1 = ws * (t2_ * r0 - t0_ * r2)
                c2 = ws * (t0_ * r1 - t1_ * r0)
                d0 = ws * (r1 * s2_ - r2 * s1_)
                d1 = ws * (r2 * s0_ - r0 * s2_)
                d2 = ws * (r0 * s1_ - r1 * s0_)
                wq = w[q] * third
                u0, u1, u2 = wq * n0, wq * n1, wq * n2
                for j in range(face_idx.shape[1]):
                    a = face_idx[k, j]
                    p, ps, pt = phi[k, q, j], dphi_s[k, q, j], dphi_t[k, q, j]
                    grad[e, a, 0] += p * u0 + ps * c0 + pt * d0
                    grad[e, a, 1] += p * u1 + ps * c1 + pt * d1
                    grad[e, a, 2] += p * u2 + ps * c2 + pt * d2
    V /= 3.0
    if n_loops == 0:
        return V
    A = np.zeros((n_loops, 3))
    for m in range(edge_el.size):
        e, lp = edge_el[m], edge_loop[m]
        for g in range(edge_w.shape[1]):
            y0 = y1 = y2 = dy0 = dy1 = dy2 = 0.0
            for j in range(edge_idx.shape[1]):
                a = edge_idx[m, j]
                p, dp = edge_phi[m, g, j], edge_dphi[m, g, j]
                v0, v1, v2 = X[e, a, 0], X[e, a, 1], X[e, a, 2]
                y0 += p * v0
                y1 += p * v1
                y2 += p * v2
                dy0 += dp * v0
                dy1 += dp * v1
                dy2 += dp * v2
            wg = edge_w[m, g]
            A[lp, 0] += wg * (y1 * dy2 - y2 * dy1)
            A[lp, 1] += wg * (y2 * dy0 - y0 * dy2)
            A[lp, 2] += wg * (y0 * dy1 - y1 * dy0)
            if gradient:
                d0, d1, d2 = c[lp, 0] - o[0], c[lp, 1] - o[1], c[lp, 2] - o[2]
                wt = wg * third
                # dA = w (dx x x' + x x dx'); (c − o)·(dx x x') = dx·(x' x d), ·(x x dx') = dx'·(d x x)
                a0 = wt * (dy1 * d2 - dy2 * d1)
                a1 = wt * (dy2 * d0 - dy0 * d2)
                a2 = wt * (dy0 * d1 - dy1 * d0)
                b0 = wt * (d1 * y2 - d2 * y1)
                b1 = wt * (d2 * y0 - d0 * y2)
                b2 = wt * (d0 * y1 - d1 * y0)
                for j in range(edge_idx.shape[1]):
                    a = edge_idx[m, j]
                    p, dp = edge_phi[m, g, j], edge_dphi[m, g, j]
                    grad[e, a, 0] += p * a0 + dp * b0
                    grad[e, a, 1] += p * a1 + dp * b1
                    grad[e, a, 2] += p * a2 + dp * b2
    for lp in range(n_loops):
        V += (
            (c[lp, 0] - o[0]) * A[lp, 0] + (c[lp, 1] - o[1]) * A[lp, 1] + (c[lp, 2] - o[2]) * A[lp, 2]
        ) / 3.0
    if gradient:
        for n in range(sample_el.size):
            e, lp = sample_el[n], sample_loop[n]
            inv = 1.0 / (3.0 * cnt[lp])
            for j in range(sample_idx.shape[1]):
                a = sample_idx[n, j]
                f = sample_phi[n, j] * inv
                grad[e, a, 0] += f * A[lp, 0]
                grad[e, a, 1] += f * A[lp, 1]
                grad[e, a, 2] += f * A[lp, 2]
    return V


def _compact(*tables: NDArray[np.float64]) -> tuple:
    """(idx (n, m), each table over idx (n, ..., m)) for tables (n, ..., 64) of one shape: the
    basis functions nonzero in any of them per row, in increasing order, padded by repeating
    the last with zero values. Only exact zeros are left out, so every sum over the basis adds
    the same nonzero terms in the same order (the same bits; a face's tricubic basis has 16
    nonzero functions and their in-face derivatives, an edge's and a sample's 4)."""
    n = tables[0].shape[0]
    if n == 0:
        return (np.zeros((0, 1), dtype=np.int64), *[np.zeros((*t.shape[:-1], 1)) for t in tables])
    nz = np.zeros((n, 64), dtype=bool)
    for t in tables:
        nz |= (t != 0.0).reshape(n, -1, 64).any(axis=1)
    m = max(int(nz.sum(axis=1).max()), 1)
    idx = np.zeros((n, m), dtype=np.int64)
    keep = np.zeros((n, m), dtype=bool)
    for r in range(n):
        own = np.flatnonzero(nz[r])
        idx[r, : own.size] = own
        idx[r, own.size :] = own[-1] if own.size else 0
        keep[r, : own.size] = True
    out = []
    for t in tables:
        flat = t.reshape(n, -1, 64)
        c = np.take_along_axis(flat, idx[:, None, :], axis=2) * keep[:, None, :]
        out.append(np.ascontiguousarray(c.reshape(*t.shape[:-1], m)))
    return (idx, *out)


@dataclass(frozen=True)
class CompactCavity:
    """A :class:`~shared.numerics.cavity.CavityPlan` with its tables cut to the nonzero basis
    functions (:func:`_compact`), built once per plan by :func:`compact_cavity` and kept by its
    owner (the FE body keeps one per cavity): compacting costs a Python pass over the rows, a
    coupled iteration's volume a few hundred microseconds.

    Attributes
    ----------
    plan : CavityPlan
        The plan the tables come from (its element indices, weights and loops are used as they are).
    face, edge, sample : tuple of arrays
        ``(idx, phi, dphi_s, dphi_t)``, ``(idx, edge_phi, edge_dphi)`` and ``(idx, sample_phi)``:
        per row the kept basis indices (n, m) and the tables (n, ..., m).
    """

    plan: CavityPlan
    face: tuple
    edge: tuple
    sample: tuple


def compact_cavity(plan: CavityPlan) -> CompactCavity:
    """The plan's compact tables (:class:`CompactCavity`)."""
    return CompactCavity(
        plan=plan,
        face=_compact(plan.phi, plan.dphi_s, plan.dphi_t),
        edge=_compact(plan.edge_phi, plan.edge_dphi),
        sample=_compact(plan.sample_phi),
    )


def cavity_volume(plan: CavityPlan | CompactCavity, X: NDArray[np.float64], gradient: bool = False):
    """Cavity volume (mm³) of element values ``X`` (E, 64, 3) by ``plan``; with ``gradient`` also
    dV/dX (E, 64, 3) in mm²: :func:`shared.numerics.cavity.volume`, compiled. ``plan`` is best a
    :class:`CompactCavity` kept by the caller; a bare plan is compacted for this call only."""
    compact = plan if isinstance(plan, CompactCavity) else compact_cavity(plan)
    plan = compact.plan
    X = np.ascontiguousarray(X, dtype=np.float64)
    grad = np.zeros(X.shape if gradient else (1, 64, 3))
    (fi, phi, ds, dt), (ei, ephi, edphi), (si, sphi) = compact.face, compact.edge, compact.sample
    V = _cavity(
        X,
        plan.face_el,
        plan.sign,
        fi,
        phi,
        ds,
        dt,
        plan.w,
        plan.edge_el,
        plan.edge_loop,
        ei,
        ephi,
        edphi,
        plan.edge_w,
        plan.sample_el,
        si,
        sphi,
        plan.sample_loop,
        plan.n_loops,
        gradient,
        grad,
    )
    return (V, grad) if gradient else V
