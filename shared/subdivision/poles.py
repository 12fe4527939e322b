"""Replace the collapsed elements around a pole by a grid cap, so a template becomes a control mesh.

A pole (the LV apex, a sphere's poles) is a fan of n collapsed hexes: in each, one face has
shrunk to an edge of the pole line. Quad subdivision needs quads, so every layer of the fan
becomes a k x k grid of quads (k = n / 4) whose 4k boundary nodes are the fan's ring nodes;
the four grid corners become valence-3 extraordinary nodes, as on a cube-sphere [E]. Grid
node (i, j) gets polar coordinates in the fan from the elliptical square-to-disc map of its
square coordinates ``(x, y) = (2i/k - 1, 2j/k - 1)`` (:func:`_grid_polar`) and is placed on the
source mesh's own Hermite geometry at that fan position, so the cap samples the template
surface. Why the elliptical map [E]: the cap is refined with tensor-product stencils, which
read the ring nodes of a side as a straight grid row; the elliptical map puts the inner nodes
where a square grid drawn on a paraboloid would put them (inner ring at radius 0.458 for
k = 3, not 1/3), which brings the LV apex error of the 12 x 6 template from 0.096 mm down.

Bookkeeping: the pole node itself survives only as the centre node of an even grid; for an odd
grid it is removed and node sets that held it get the four centre nodes instead. A new cap
node joins a node set when every ring node of its layer is in it (e.g. ``endocardium``). Cap
hexes are ``(i, j, pole-line direction)``, right-handed; they take a face of a face set on the
pole-line sides (``endocardium`` on xi3 = 0) and an element set when every fan element had it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..documents.mesh_document import MeshDocument
from ..numerics.geometry import at_points
from ..numerics.topology import FACE_AXES, FACE_LOCAL_NODES
from .orient import hex_centre_det

IntArray = NDArray[np.int64]


def _wedge(el: IntArray) -> tuple[int, int, int, int] | None:
    """(radial axis a, pole side s, around axis p, pole-line axis q) of a collapsed hex."""
    found = None
    for lf in range(6):
        a, s = divmod(lf, 2)
        p, q = FACE_AXES[lf]
        n = el[FACE_LOCAL_NODES[lf]]  # (p0q0, p1q0, p0q1, p1q1)
        if n[0] == n[1] and n[2] == n[3] and n[0] != n[2]:
            cand = (a, s, int(p), int(q))
        elif n[0] == n[2] and n[1] == n[3] and n[0] != n[1]:
            cand = (a, s, int(q), int(p))
        else:
            continue
        if found is not None or len(np.unique(el)) != 6:
            return None
        found = cand
    return found


def _corner(a: int, s: int, p: int, q: int, bits: dict[str, int]) -> int:
    c = [0, 0, 0]
    c[a], c[p], c[q] = bits["a"], bits["p"], bits["q"]
    return c[0] + 2 * c[1] + 4 * c[2]


def _grid_polar(k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Radius (0..1) and boundary position (0..4k) of every grid node (i, j), shapes (k+1, k+1).

    The square grid is mapped to the unit disc by the elliptical map
    ``(x sqrt(1 - y^2/2), y sqrt(1 - x^2/2))``; its boundary goes onto the circle, and the angle
    of an interior node is converted to a ring position by interpolating between the angles
    of the boundary nodes (which sit on the ring nodes, at integer positions).
    """
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    x, y = 2 * i / k - 1, 2 * j / k - 1
    u, v = x * np.sqrt(1 - y**2 / 2), y * np.sqrt(1 - x**2 / 2)
    rho = np.hypot(u, v)
    phi = np.arctan2(v, u)
    # boundary nodes in ring order: (0,0) -> (k,0) -> (k,k) -> (0,k) -> back
    path = (
        [(a, 0) for a in range(k)]
        + [(k, a) for a in range(k)]
        + [(k - a, k) for a in range(k)]
        + [(0, k - a) for a in range(k)]
    )
    ang = np.unwrap(np.array([phi[a, b] for a, b in path] + [phi[0, 0]]))
    pos = np.arange(4 * k + 1, dtype=float)
    if ang[-1] < ang[0]:
        ang, pos = ang[::-1], pos[::-1]
    rel = np.mod(phi - ang[0], 2 * np.pi) + ang[0]
    b = np.interp(rel.reshape(-1), ang, pos).reshape(rho.shape)
    for n_, (a, bb) in enumerate(path):
        b[a, bb] = n_
    return rho, np.mod(b, 4 * k)


def cap_poles(doc: MeshDocument) -> tuple[NDArray[np.float64], IntArray, dict, dict, dict]:
    """Nodes, hexes, node sets, face sets and element sets of ``doc`` with its poles capped."""
    el = doc.elements
    X = doc.element_values()
    pos = [p for p in doc.node_positions]
    collapsed = np.flatnonzero(np.any(np.diff(np.sort(el, axis=1), axis=1) == 0, axis=1))
    info = {}
    for e in collapsed:
        w = _wedge(el[e])
        if w is None:
            raise DocumentError(f"elements[{int(e)}]", "collapsed, but not a wedge around a pole line")
        info[int(e)] = w
    # fans: collapsed elements grouped by pole segment
    segments: dict[tuple[int, int], list[int]] = {}
    for e, (a, s, p, q) in info.items():
        lo = el[e, _corner(a, s, p, q, {"a": s, "p": 0, "q": 0})]
        hi = el[e, _corner(a, s, p, q, {"a": s, "p": 0, "q": 1})]
        segments.setdefault((int(lo), int(hi)), []).append(e)

    grids: dict[int, NDArray[np.int64]] = {}  # pole node -> (k+1, k+1) node ids
    rings: dict[int, list[int]] = {}  # pole node -> ring sequence
    new_hexes: list[NDArray[np.int64]] = []
    cap_of_segment: list[tuple[list[int], int, int]] = []  # (fan elements, first cap hex, count)
    removed_poles: list[int] = []
    center_of: dict[int, list[int]] = {}

    def ring_node(e: int, pbit: int, qbit: int) -> int:
        a, s, p, q = info[e]
        return int(el[e, _corner(a, s, p, q, {"a": 1 - s, "p": pbit, "q": qbit})])

    for (pole0, pole1), fan in segments.items():
        n = len(fan)
        if n < 4 or n % 4:
            raise DocumentError(
                "elements",
                f"the fan around pole node {pole0} has {n} elements; a grid cap "
                "needs a multiple of 4 (and a closed fan)",
            )
        k = n // 4
        # walk the fan at the q = 0 layer, or follow the ring already fixed for pole0 / pole1
        by_node: dict[int, list[int]] = {}
        for e in fan:
            for pb in (0, 1):
                by_node.setdefault(ring_node(e, pb, 0), []).append(e)
        if any(len(v) != 2 for v in by_node.values()):
            raise DocumentError("elements", f"the fan around pole node {pole0} is not closed")
        if pole0 in rings:
            seq0 = rings[pole0]
        else:
            start = fan[0]
            seq0 = [ring_node(start, 0, 0), ring_node(start, 1, 0)]
            while len(seq0) < n:
                cur = seq0[-1]
                prev = seq0[-2]
                e_next = next(e for e in by_node[cur] if prev not in (ring_node(e, 0, 0), ring_node(e, 1, 0)))
                nxt = ring_node(e_next, 1, 0) if ring_node(e_next, 0, 0) == cur else ring_node(e_next, 0, 0)
                seq0.append(nxt)
        order, forward = [], []
        for m in range(n):
            r0, r1 = seq0[m], seq0[(m + 1) % n]
            e = next(e for e in by_node[r0] if e in by_node[r1])
            order.append(e)
            forward.append(ring_node(e, 0, 0) == r0)
        seq1 = [ring_node(order[m], 0 if forward[m] else 1, 1) for m in range(n)]
        rho, bpos = _grid_polar(k)
        for pole, seq, qbit in ((pole0, seq0, 0), (pole1, seq1, 1)):
            if pole in grids:
                if rings[pole] != seq:
                    raise DocumentError("elements", f"inconsistent fans at pole node {pole}")
                continue
            rings[pole] = seq
            g = np.full((k + 1, k + 1), -1, dtype=np.int64)
            interior = rho < 1 - 1e-12
            g[~interior] = np.array(seq)[np.rint(bpos[~interior]).astype(int) % n]
            need = np.argwhere(interior & (rho > 1e-12))
            m_idx = np.floor(bpos[need[:, 0], need[:, 1]]).astype(int) % n
            t = bpos[need[:, 0], need[:, 1]] - np.floor(bpos[need[:, 0], need[:, 1]])
            r = rho[need[:, 0], need[:, 1]]
            xi = np.zeros((len(need), 3))
            els = np.array([order[m] for m in m_idx], dtype=np.int64)
            for row, (m, tt, rr) in enumerate(zip(m_idx, t, r, strict=True)):
                a, s, p, q = info[order[m]]
                xi[row, p] = tt if forward[m] else 1 - tt
                xi[row, a] = s + (1 - 2 * s) * rr
                xi[row, q] = qbit
            if len(need):
                pts, _ = at_points(X, els, xi)
                for (i, j), pt in zip(need, pts, strict=True):
                    g[i, j] = len(pos)
                    pos.append(pt)
            if k % 2 == 0:
                g[k // 2, k // 2] = pole
                center_of[pole] = [pole]
            else:
                removed_poles.append(pole)
                c = (k - 1) // 2
                center_of[pole] = [int(g[c, c]), int(g[c + 1, c]), int(g[c, c + 1]), int(g[c + 1, c + 1])]
            grids[pole] = g
        g0, g1 = grids[pole0], grids[pole1]
        cap_rows = []
        for j in range(k):
            for i in range(k):
                lo = [g0[i, j], g0[i + 1, j], g0[i, j + 1], g0[i + 1, j + 1]]
                hi = [g1[i, j], g1[i + 1, j], g1[i, j + 1], g1[i + 1, j + 1]]
                cap_rows.append(lo + hi)
        hx = np.array(cap_rows, dtype=np.int64)
        P = np.array(pos)
        if hex_centre_det(P, hx[:1])[0] < 0:
            hx = hx[:, [0, 2, 1, 3, 4, 6, 5, 7]]
        cap_of_segment.append((fan, sum(len(h) for h in new_hexes), len(hx)))
        new_hexes.append(hx)

    keep_el = np.setdiff1d(np.arange(el.shape[0]), collapsed)
    n_keep = keep_el.size
    cap = np.vstack(new_hexes)
    hexes = np.vstack([el[keep_el], cap])
    P = np.array(pos)
    # renumber nodes without the removed poles
    alive = np.ones(P.shape[0], dtype=bool)
    alive[removed_poles] = False
    new_id = np.cumsum(alive) - 1
    new_id[~alive] = -1
    hexes = new_id[hexes]
    el_map = np.full(el.shape[0], -1, dtype=np.int64)
    el_map[keep_el] = np.arange(n_keep)

    node_sets = {}
    for name, ids in doc.node_sets.items():
        members = set(int(i) for i in ids)
        grown = set(members)
        for pole, g in grids.items():
            if pole in members:
                grown.update(center_of[pole])
            if all(r in members for r in rings[pole]):
                grown.update(int(v) for v in g.reshape(-1))
        renumbered = {int(new_id[i]) for i in grown if alive[i]}
        node_sets[name] = np.array(sorted(renumbered), dtype=np.int64)
    element_sets = {}
    for name, ids in doc.element_sets.items():
        element_members = set(int(i) for i in ids)
        kept = [int(el_map[i]) for i in ids if el_map[i] >= 0]
        for fan, first, count in cap_of_segment:
            if all(e in element_members for e in fan):
                kept.extend(range(n_keep + first, n_keep + first + count))
        element_sets[name] = np.array(sorted(kept), dtype=np.int64)
    face_sets = {}
    for name, pairs in doc.face_sets.items():
        face_members = {(int(a), int(b)) for a, b in pairs}
        faces = [(int(el_map[a]), int(b)) for a, b in pairs if el_map[a] >= 0]
        for fan, first, count in cap_of_segment:
            for side in (0, 1):
                if all((e, 2 * info[e][3] + side) in face_members for e in fan):
                    faces.extend((h, 4 + side) for h in range(n_keep + first, n_keep + first + count))
        face_sets[name] = np.array(faces, dtype=np.int64).reshape(-1, 2)
    return P[alive], hexes, node_sets, face_sets, element_sets
