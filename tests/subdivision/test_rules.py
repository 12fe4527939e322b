"""The subdivision rules themselves: §5 tests T1–T6 (hermite-subdivision.md §3.1–§3.3)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from shared.subdivision.quad_rules import edge_weights, face_weights, face_weights_constructed
from shared.subdivision.refine import subdivide
from shared.subdivision.surface import quad_rule, quad_topology
from shared.subdivision.volume import curve_matrix
from shared.templates import control_meshes as cm

EPS = np.finfo(float).eps


# ---------------------------------------------------------------- T1: the four-point rule
@pytest.mark.parametrize("d", [0, 1, 2, 3])
def test_t1_four_point_rule_reproduces_cubics(d):
    t = np.arange(8.0)
    new = curve_matrix(8) @ t**d
    mid = (np.arange(15) / 2.0) ** d
    # interior new points (two estimates): exact; the one-sided end rule is exact for d <= 2 only
    inner = slice(3, 12)
    assert_allclose(new[inner], mid[inner], rtol=1e-12, atol=1e-12)
    if d <= 2:
        assert_allclose(new, mid, rtol=1e-12, atol=1e-12)


def test_t1_four_point_rule_fails_for_quartics():
    # (-0 + 9*0 + 9*1 - 16) / 16 = -0.5 at t = 1/2 for t**4 on t = -1..2: error 0.5625 (§6: 0.56)
    t = np.arange(-1.0, 3.0)
    new = curve_matrix(4) @ t**4
    assert abs(new[3] - 0.5**4) == pytest.approx(0.5625, abs=1e-12)


# ---------------------------------------------------------------- T2: equals Kobbelt on a regular mesh
def test_t2_regular_torus_equals_kobbelt_tensor_rule():
    n = 9
    rng = np.random.default_rng(2)
    P = rng.normal(size=(n * n, 3))
    mesh = cm.torus_grid(n, P)
    rule = quad_rule(quad_topology(mesh.quads, n * n))
    new = rule.stencil.apply(P)
    w = np.array([-1.0, 9.0, 9.0, -1.0]) / 16.0
    grid = P.reshape(n, n, 3)  # [j, i]
    err = 0.0
    for k, (a, b) in enumerate(rule.edges):
        (ja, ia), (jb, ib) = divmod(int(a), n), divmod(int(b), n)
        if ja == jb:
            i0 = ia if (ib - ia) % n == 1 else ib
            pts = grid[ja, [(i0 - 1 + s) % n for s in range(4)]]
        else:
            j0 = ja if (jb - ja) % n == 1 else jb
            pts = grid[[(j0 - 1 + s) % n for s in range(4)], ia]
        err = max(err, np.abs(new[k] - w @ pts).max())
    ne = rule.edges.shape[0]
    for f, q in enumerate(mesh.quads):
        j0, i0 = divmod(int(q[0]), n)
        block = grid[np.ix_([(j0 - 1 + s) % n for s in range(4)], [(i0 - 1 + s) % n for s in range(4)])]
        err = max(err, np.abs(new[ne + f] - np.einsum("j,i,jix->x", w, w, block)).max())
    assert err <= 1e-14


# ---------------------------------------------------------------- T3: bicubic height field
def _bicubic(x, y):
    return 1 + x - 2 * y + 3 * x * x * y - x**3 * y**3 + 2 * y**3 - 0.5 * x**2 * y**2


@pytest.mark.parametrize("levels", [1, 2])
def test_t3_bicubic_height_field_is_reproduced_away_from_the_boundary(levels):
    n = 12
    sub = subdivide(cm.plane_grid(n, height=_bicubic), levels)
    P = sub.points
    ring = 3.0 / n
    inner = np.all((P[:, :2] >= ring - 1e-12) & (P[:, :2] <= 1 - ring + 1e-12), axis=1)
    err = np.abs(P[inner, 2] - _bicubic(P[inner, 0], P[inner, 1]))
    # measured 1.6e-15 (O(1) data)
    assert err.max() <= 1e-12 * np.abs(P[:, 2]).max()


# ---------------------------------------------------------------- T4: convergence
def _smooth(x, y):
    return np.sin(2.0 * x + 0.5) * np.cos(1.5 * y - 0.3)


def _errors(n):
    sub = subdivide(cm.plane_grid(n, height=_smooth), 1)
    P = sub.points[n * 0 + (n + 1) ** 2 :]  # new points only
    err = np.abs(P[:, 2] - _smooth(P[:, 0], P[:, 1]))
    ring = 3.0 / n
    inner = np.all((P[:, :2] >= ring - 1e-12) & (P[:, :2] <= 1 - ring + 1e-12), axis=1)
    return err[inner].max(), err.max()


def test_t4_convergence_orders():
    e = np.array([_errors(n) for n in (8, 16, 32)])
    ratios = e[:-1] / e[1:]
    # O(h^4) inside (ratio 16), O(h^3) with the boundary (ratio 8); §5 bounds 12 and 6
    assert np.all(ratios[:, 0] >= 12), ratios
    assert np.all(ratios[:, 1] >= 6), ratios


# ---------------------------------------------------------------- T5: stencils
@pytest.mark.parametrize("n", range(3, 11))
def test_t5_stencils_sum_to_one_and_are_mirror_symmetric(n):
    v, we = edge_weights(n)
    assert abs(v + we.sum() - 1) <= 1e-14
    assert_allclose(we, we[(-np.arange(n)) % n], atol=1e-15)  # e_j <-> e_-j
    fv, beta, gamma = face_weights(n)
    assert abs(fv + beta.sum() + gamma.sum() - 1) <= 1e-14
    j = np.arange(n)
    assert_allclose(beta, beta[(1 - j) % n], atol=1e-15)  # mirror about the diagonal v-d_0
    assert_allclose(gamma, gamma[(-j) % n], atol=1e-15)
    cv, cbeta, cgamma = face_weights_constructed(n)
    assert cv == fv
    assert_allclose(cbeta, beta, atol=1e-15)
    assert_allclose(cgamma, gamma, atol=1e-15)


def test_t5_valence_four_equals_the_tensor_weights():
    v, we = edge_weights(4)
    assert_allclose([v, *we], [3 / 4, 3 / 8, 0, -1 / 8, 0], atol=1e-15)
    fv, beta, gamma = face_weights(4)
    assert_allclose([fv, *beta], np.array([36, 18, 18, -6, -6]) / 64, atol=1e-15)
    assert_allclose(gamma, np.array([9, -3, 1, -3]) / 64, atol=1e-15)


def test_t5_published_stencils_for_valence_3_5_6():
    # the numeric table of §3.2
    assert_allclose(edge_weights(3)[1], [0.416667, -0.083333, -0.083333], atol=1e-6)
    assert_allclose(face_weights(5)[1], [0.244506, 0.244506, 0.010255, -0.134520, 0.010255], atol=1e-6)
    assert_allclose(
        face_weights(6)[2], [0.177083, -0.052083, -0.010417, 0.010417, -0.010417, -0.052083], atol=1e-6
    )


# ---------------------------------------------------------------- T6: spectrum of the 2-ring matrix
def _two_ring(n):
    """Quads of the 2-ring of a valence-n vertex and the ids of its 1 + 6n points.

    Point ids: v = 0; sector j: e_j, d_j, f_j (2,0), g_j (2,1), h_j (1,2), k_j (2,2) = 1 + 6j + (0..5).
    """

    def pid(j, name):
        return 1 + 6 * (j % n) + "edfghk".index(name)

    quads = []
    for j in range(n):
        cyc = [
            (0, pid(j, "e"), pid(j, "d"), pid(j + 1, "e")),
            (pid(j, "e"), pid(j, "f"), pid(j, "g"), pid(j, "d")),
            (pid(j + 1, "e"), pid(j, "d"), pid(j, "h"), pid(j + 1, "f")),
            (pid(j, "d"), pid(j, "g"), pid(j, "k"), pid(j, "h")),
        ]
        quads += [[c[0], c[1], c[3], c[2]] for c in cyc]
    return np.array(quads), pid


def _local_matrix(n):
    quads, pid = _two_ring(n)
    N = 1 + 6 * n
    rule = quad_rule(quad_topology(quads, N))
    op = rule.stencil.apply(np.eye(N))  # rows: new edge points, then new face points
    edge_row = {tuple(e): k for k, e in enumerate(rule.edges.tolist())}
    ne = rule.edges.shape[0]

    def edge(a, b):
        return op[edge_row[tuple(sorted((a, b)))]]

    S = np.zeros((N, N))
    S[0, 0] = 1.0
    for j in range(n):
        e, d, e1 = pid(j, "e"), pid(j, "d"), pid(j + 1, "e")
        S[e] = edge(0, e)
        S[d] = op[ne + 4 * j]  # face point of F_j
        S[pid(j, "f"), e] = 1.0
        S[pid(j, "g")] = edge(e, d)
        S[pid(j, "h")] = edge(e1, d)
        S[pid(j, "k"), d] = 1.0
    return S, quads


@pytest.mark.parametrize("n", range(3, 11))
def test_t6_spectrum_and_characteristic_map(n):
    S, quads = _local_matrix(n)
    lam = np.linalg.eigvals(S)
    lam = lam[np.argsort(-np.abs(lam))]
    assert_allclose(lam[:3].real, [1.0, 0.5, 0.5], atol=1e-9)
    assert np.all(np.abs(lam[:3].imag) <= 1e-9)
    # Tolerance fixed (spec: 1/4 + 1e-9): for n >= 5 the eigenvalue 1/4 is defective (Jordan blocks of
    # size 2: rank(S - I/4)^2 < rank(S - I/4)), so floating-point eigenvalues split around it by
    # ~sqrt(eps); measured max |lambda| - 1/4 = 1.4e-8 (n = 8). The cluster is exactly 1/4: its size
    # equals the algebraic multiplicity N - rank((S - I/4)^3); everything else is below 1/4.
    A = S - 0.25 * np.eye(S.shape[0])
    multiplicity = S.shape[0] - np.linalg.matrix_rank(np.linalg.matrix_power(A, 3), tol=1e-9)
    near = np.abs(lam[3:] - 0.25) <= 1e-6
    assert near.sum() == multiplicity
    assert np.all(np.abs(lam[3:][~near]) < 0.25)
    assert np.all(np.abs(lam[3:]) <= 0.25 + 1e-7)
    # characteristic map: the invariant subspace of lambda = 1/2, as 2D coordinates of the points
    _, _, vt = np.linalg.svd(S - 0.5 * np.eye(S.shape[0]))
    phi = vt[-2:].T  # right null space (2 vectors)
    if np.linalg.matrix_rank(phi) < 2:
        pytest.fail("degenerate characteristic map")
    area = []
    for q in quads[: 4 * n]:
        p = phi[q[[0, 1, 3, 2]]]
        area.append(0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
    area = np.array(area)
    assert np.all(area > 0) or np.all(area < 0)
