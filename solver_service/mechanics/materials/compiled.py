"""Numba point loops of the material laws the compiled element path calls.

Each is the closed form of its material's numpy ``stress_tangent`` (the reference, in the
material's own module, whose docstring has the formulas), looped over points without the
numpy version's (n, 6, 6) temporaries: C, R (n, 3, 3) in, S (n, 3, 3) and, when ``tangent``,
D (n, 6, 6) written in place (kPa). Kept apart from the materials so the numpy reference
imports without numba (pyproject: numba is the compiled kernels' dependency).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .exponent_caps import GUCCIONE_Q_MAX as Q_MAX
from .exponent_caps import HO_EXP_MAX as EXP_MAX


@njit(cache=True)
def guccione_points(C, R, c, bf, bt, bfs, tangent, pairs, S, D):  # pragma: no cover - compiled
    """Point loop of :meth:`Guccione.compiled`; R (n, 3, 3) columns f, s, n."""
    B = np.empty((3, 3))
    B[0, 0] = bf
    B[1, 1] = B[2, 2] = B[1, 2] = B[2, 1] = bt
    B[0, 1] = B[1, 0] = B[0, 2] = B[2, 0] = bfs
    E = np.empty((3, 3))
    El = np.empty((3, 3))
    T = np.empty((6, 6))
    be = np.empty(6)
    u = np.empty(6)
    d = np.empty(6)
    for n in range(C.shape[0]):
        for i in range(3):
            for j in range(3):
                E[i, j] = 0.5 * (C[n, i, j] - (1.0 if i == j else 0.0))
        # local strain E' = Rᵀ E R and Q = Σ_ab B_ab E'_ab²
        Q = 0.0
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for i in range(3):
                    ri = R[n, i, a]
                    for j in range(3):
                        acc += ri * E[i, j] * R[n, j, b]
                El[a, b] = acc
                Q += B[a, b] * acc * acc
        sc = c * np.exp(min(Q, Q_MAX))
        # T[w, v] (frame_transform): local engineering strain w from global v
        for w in range(6):
            I, J = pairs[w, 0], pairs[w, 1]
            mult = 0.5 if I == J else 1.0
            for v in range(6):
                p, q = pairs[v, 0], pairs[v, 1]
                T[w, v] = mult * (R[n, p, I] * R[n, q, J] + R[n, q, I] * R[n, p, J])
            be[w] = B[I, J] * El[I, J]
            d[w] = B[I, J] * (1.0 if I == J else 0.5)
        for v in range(6):
            acc = 0.0
            for w in range(6):
                acc += T[w, v] * be[w]
            u[v] = acc  # Tᵀ (B∘E'): the global stress per unit scale
        for v in range(6):
            S[n, pairs[v, 0], pairs[v, 1]] = sc * u[v]
            S[n, pairs[v, 1], pairs[v, 0]] = sc * u[v]
        if not tangent:
            continue
        for v in range(6):
            for x in range(v, 6):
                acc = 2.0 * u[v] * u[x]
                for w in range(6):
                    acc += d[w] * T[w, v] * T[w, x]
                D[n, v, x] = sc * acc
                D[n, x, v] = sc * acc


@njit(cache=True)
def ho_points(C, R, a, b, af, bf, tangent, pairs, S, D):  # pragma: no cover - compiled
    """Point loop of :meth:`HolzapfelOgden.compiled`; the fibre is R[:, :, 0]."""
    m = np.empty(6)
    for n in range(C.shape[0]):
        f0, f1, f2 = R[n, 0, 0], R[n, 1, 0], R[n, 2, 0]
        i1 = C[n, 0, 0] + C[n, 1, 1] + C[n, 2, 2]
        i4 = 0.0
        for i in range(3):
            fi = R[n, i, 0]
            i4 += fi * (C[n, i, 0] * f0 + C[n, i, 1] * f1 + C[n, i, 2] * f2)
        e1 = np.exp(min(b * (i1 - 3.0), EXP_MAX))
        dd = max(i4 - 1.0, 0.0)
        e4 = np.exp(min(bf * dd * dd, EXP_MAX))
        psi1 = 0.5 * a * e1
        psi4 = af * dd * e4
        for i in range(3):
            for j in range(3):
                S[n, i, j] = 2.0 * psi4 * (R[n, i, 0] * R[n, j, 0]) + (2.0 * psi1 if i == j else 0.0)
        if not tangent:
            continue
        psi11 = 0.5 * a * b * e1
        psi44 = af * (1.0 + 2.0 * bf * dd * dd) * e4 if i4 > 1.0 else 0.0
        for v in range(6):
            m[v] = R[n, pairs[v, 0], 0] * R[n, pairs[v, 1], 0]
        for v in range(6):
            for x in range(6):
                one = 1.0 if (v < 3 and x < 3) else 0.0
                D[n, v, x] = 4.0 * psi11 * one + 4.0 * psi44 * m[v] * m[x]
