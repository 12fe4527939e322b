"""Compiled cavity volume and its exact gradient: :func:`shared.numerics.cavity.volume` as one numba pass.

The same discrete formula as ``shared/numerics/cavity.py`` (face integral of (x − o)·ν/3 with the cone
lids of the rim loops, o the first loop's centroid; its derivative with respect to the element
values, the centroids' dependence included), evaluated face by face and edge by edge with the
64-term basis sums written out, instead of numpy's batched products, crosses and ``np.add.at``
(about 1.7 ms per cavity and evaluation on a four-chamber heart, a fifth of a coupled
iteration). ``shared/`` stays numpy-only for Blender; the solver calls this one, and the tests
pin it to the numpy reference to round-off.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from shared.numerics.cavity import CavityPlan


@njit(cache=True)
def _cavity(
    X,
    face_el,
    sign,
    phi,
    dphi_s,
    dphi_t,
    w,
    edge_el,
    edge_loop,
    edge_phi,
    edge_dphi,
    edge_w,
    sample_el,
    sample_phi,
    sample_loop,
    n_loops,
    gradient,
    grad,
):  # pragma: no cover - compiled
    c = np.zeros((max(n_loops, 1), 3))
    cnt = np.zeros(max(n_loops, 1))
    for n in range(sample_el.size):
        e, lp = sample_el[n], sample_loop[n]
        for a in range(64):
            for i in range(3):
                c[lp, i] += sample_phi[n, a] * X[e, a, i]
        cnt[lp] += 1.0
    for lp in range(n_loops):
        for i in range(3):
            c[lp, i] /= cnt[lp]
    o = np.zeros(3)
    if n_loops > 0:
        o[:] = c[0]
    V = 0.0
    x = np.empty(3)
    xs = np.empty(3)
    xt = np.empty(3)
    for k in range(face_el.size):
        e, sg = face_el[k], sign[k]
        for q in range(w.size):
            x[:] = 0.0
            xs[:] = 0.0
            xt[:] = 0.0
            for a in range(64):
                p, ps, pt = phi[k, q, a], dphi_s[k, q, a], dphi_t[k, q, a]
                for i in range(3):
                    v = X[e, a, i]
                    x[i] += p * v
                    xs[i] += ps * v
                    xt[i] += pt * v
            r0, r1, r2 = x[0] - o[0], x[1] - o[1], x[2] - o[2]
            n0 = sg * (xs[1] * xt[2] - xs[2] * xt[1])
            n1 = sg * (xs[2] * xt[0] - xs[0] * xt[2])
            n2 = sg * (xs[0] * xt[1] - xs[1] * xt[0])
            V += w[q] * (r0 * n0 + r1 * n1 + r2 * n2)
            if gradient:
                ws = w[q] * sg
                # d nu: xt x r for dx_s, r x xs for dx_t (times sign and weight)
                s0 = ws * (xt[1] * r2 - xt[2] * r1)
                s1 = ws * (xt[2] * r0 - xt[0] * r2)
                s2 = ws * (xt[0] * r1 - xt[1] * r0)
                t0 = ws * (r1 * xs[2] - r2 * xs[1])
                t1 = ws * (r2 * xs[0] - r0 * xs[2])
                t2 = ws * (r0 * xs[1] - r1 * xs[0])
                u0, u1, u2 = w[q] * n0, w[q] * n1, w[q] * n2
                for a in range(64):
                    p, ps, pt = phi[k, q, a], dphi_s[k, q, a], dphi_t[k, q, a]
                    grad[e, a, 0] += (p * u0 + ps * s0 + pt * t0) / 3.0
                    grad[e, a, 1] += (p * u1 + ps * s1 + pt * t1) / 3.0
                    grad[e, a, 2] += (p * u2 + ps * s2 + pt * t2) / 3.0
    V /= 3.0
    if n_loops == 0:
        return V
    A = np.zeros((n_loops, 3))
    xe = np.empty(3)
    dxe = np.empty(3)
    for m in range(edge_el.size):
        e, lp = edge_el[m], edge_loop[m]
        for g in range(edge_w.shape[1]):
            xe[:] = 0.0
            dxe[:] = 0.0
            for a in range(64):
                p, dp = edge_phi[m, g, a], edge_dphi[m, g, a]
                for i in range(3):
                    xe[i] += p * X[e, a, i]
                    dxe[i] += dp * X[e, a, i]
            wg = edge_w[m, g]
            A[lp, 0] += wg * (xe[1] * dxe[2] - xe[2] * dxe[1])
            A[lp, 1] += wg * (xe[2] * dxe[0] - xe[0] * dxe[2])
            A[lp, 2] += wg * (xe[0] * dxe[1] - xe[1] * dxe[0])
            if gradient:
                d0, d1, d2 = c[lp, 0] - o[0], c[lp, 1] - o[1], c[lp, 2] - o[2]
                # dA = w (dx x x' + x x dx'); (c − o)·(dx x x') = dx·(x' x d), ·(x x dx') = dx'·(d x x)
                a0 = wg * (dxe[1] * d2 - dxe[2] * d1)
                a1 = wg * (dxe[2] * d0 - dxe[0] * d2)
                a2 = wg * (dxe[0] * d1 - dxe[1] * d0)
                b0 = wg * (d1 * xe[2] - d2 * xe[1])
                b1 = wg * (d2 * xe[0] - d0 * xe[2])
                b2 = wg * (d0 * xe[1] - d1 * xe[0])
                for a in range(64):
                    p, dp = edge_phi[m, g, a], edge_dphi[m, g, a]
                    grad[e, a, 0] += (p * a0 + dp * b0) / 3.0
                    grad[e, a, 1] += (p * a1 + dp * b1) / 3.0
                    grad[e, a, 2] += (p * a2 + dp * b2) / 3.0
    for lp in range(n_loops):
        V += (
            (c[lp, 0] - o[0]) * A[lp, 0] + (c[lp, 1] - o[1]) * A[lp, 1] + (c[lp, 2] - o[2]) * A[lp, 2]
        ) / 3.0
    if gradient:
        for n in range(sample_el.size):
            e, lp = sample_el[n], sample_loop[n]
            for a in range(64):
                f = sample_phi[n, a] / (3.0 * cnt[lp])
                for i in range(3):
                    grad[e, a, i] += f * A[lp, i]
    return V


def cavity_volume(plan: CavityPlan, X: NDArray[np.float64], gradient: bool = False):
    """Cavity volume (mm³) of element values ``X`` (E, 64, 3) by ``plan``; with ``gradient`` also
    dV/dX (E, 64, 3) in mm²: :func:`shared.numerics.cavity.volume`, compiled."""
    X = np.ascontiguousarray(X, dtype=np.float64)
    grad = np.zeros(X.shape if gradient else (1, 64, 3))
    V = _cavity(
        X,
        plan.face_el,
        plan.sign,
        plan.phi,
        plan.dphi_s,
        plan.dphi_t,
        plan.w,
        plan.edge_el,
        plan.edge_loop,
        plan.edge_phi,
        plan.edge_dphi,
        plan.edge_w,
        plan.sample_el,
        plan.sample_phi,
        plan.sample_loop,
        plan.n_loops,
        gradient,
        grad,
    )
    return (V, grad) if gradient else V
