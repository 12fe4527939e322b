"""Biventricular control mesh: an LV shell with an RV shell attached on its septal side.

The control mesh is derived by the existing Li–Kobbelt pipeline (:func:`shared.subdivision.derive`,
``../shared/docs/hermite-subdivision.md`` §3–§4); the derived Hermite mesh has the same nodes and
elements, so every set below keeps its meaning.

Geometry (lengths in mm; z runs from the apex to the base, x points from the LV centre to the
septum and RV, y is anterior)::

    LV surfaces (t = 0 endocardium, 1 epicardium): prolate ellipsoids
        x = r_s(t) sin psi cos phi,  y = r_s(t) sin psi sin phi,  z = -r_l(t) cos psi
    truncated by the base plane z = base_z (psi = arccos(-base_z / r_l(t))).

Topology of the LV shell [E]: a "cube cup", as on a cube-sphere: a ``k x k`` grid cap around
the apex (its four corners are valence-3 extraordinary nodes, like the grid caps of
:mod:`shared.subdivision.poles`) and four side sectors of ``k`` columns by ``rows`` rows up to
the base; one hex through the wall. Sector A (columns 0..k-1) is the septum; it spans the
azimuth ``[-rv_half_angle, +rv_half_angle]`` and the three other sectors share the rest.

The RV free wall [E] is a sheet of hexes, one thick, over the septum. Its quad topology is that
of the region R of the LV epicardium made of sector A, the column of each neighbouring sector
next to it and the row of the cap next to it (R contains the two cap corners on the septal side,
so R, and the sheet, has two interior valence-3 nodes and no boundary corner except at the base:
the RV apex corners). Each hex on the sheet's boundary ring stands on one epicardial quad of the
ring round sector A (the hex's ``xi1``/``xi2`` end face *is* that quad), so the RV cavity is
closed by faces, not pinched along a line.

The insertion (``insertion="junction"``, the default; needs ``k >= 4``) [E]: the sheet's next
chart loop inwards (its end columns' inner lines and its cap row's inner line) is glued by its
epicardial nodes onto the LV epicardium's *second* ring round sector A (columns ``-2`` and
``k + 2``, cap row 2). Every hex of the sheet's boundary ring is then glued on two LV quads (of the
first and the second ring, which share a line of the first ring), and the first ring's nodes lie
where the LV free wall, the septal region and the RV free wall meet: interior, in 6 hexes, 3 in the
short-axis section where an ordinary interior node has 4 — a Y junction, a line of extraordinary
nodes along each insertion, joined round the RV apex (node set ``rv_insertion``). They sit inside
the wall (``insertion_depth``). The second ring is the interventricular groove on the epicardium
(nodes in 7-8 hexes on the surface: extraordinary too). The sheet's endocardial nodes on that loop
are the RV cavity's horns: ``rv_wall`` from the groove, leaning towards the Y node
(``horn_angle`` above the surface) and tagged as creases; the septum's edge is a C0 ridge. The
RV endocardium's other nodes are a Coons patch of that loop and the base, on the LV epicardium,
lifted by ``rv_wall + rv_depth * sin(pi a / k)**0.6 * g(height)``; the RV epicardium is the
endocardium offset by ``rv_wall`` along its own normal in the section. The junction hexes count
as RV wall. Other extraordinary nodes: the grid-cap corners and the sheet's two RV apex corners,
where ensemble frames keep the surfaces G1.

``insertion="regular"`` is the earlier construction (any ``k >= 2``; the reproduction's coarse
meshes use it): the sheet's inner loop is free, so the insertion nodes have 6 hexes, 6 of the 8
octants of an interior node, which §2.2 finds topologically regular (ordinary nodes on ridges of
the exterior); the RV endocardium is R shrunk onto sector A lifted by
``rv_depth * sin(pi a)**0.6 * g(height)``, the RV epicardium by a further ``rv_wall``.

Sets: face sets ``lv_endocardium``, ``rv_endocardium`` (RV free wall inside plus the septum's
RV side), ``septum_rv`` (the septum's RV side alone), ``epicardium``, ``base``; node sets
``mitral_annulus`` (LV endocardial base rim),
``tricuspid_annulus`` (the RV cavity's base rim), ``base`` (every node in the base plane),
``lv_apex``, ``rv_insertion`` (junction: the Y nodes); element sets ``LV`` (free wall and
septum), ``RV`` (free wall), ``septum`` and the
AHA-like wall regions ``{basal,mid,apical}_{anterior,lateral,inferior,septal}`` plus ``apex``
(the cap) and ``rv_{basal,mid,apical}``; cavities ``lv`` and ``rv``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DocumentError
from ..mesh_document import MeshDocument
from ..subdivision.control_mesh import ControlMesh

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Human end-diastolic-ish defaults (mm): LV cavity ~ 110-120 mL, LV wall ~ 10 mm (lateral) and
# 8 mm (apex), RV free wall 4 mm (physiology.md; typical adult imaging values).
LV_ENDO = (27.0, 50.0)
LV_EPI = (37.0, 58.0)
BASE_Z = 18.0


def _warp(theta: FloatArray, half: float, band: float | None = None, k: int | None = None) -> FloatArray:
    """Azimuth of a cube-grid angle ``theta`` (rad): sector A [-pi/4, pi/4] -> [-half, half].

    Piecewise linear, so sector A spans ``2 half`` and the other three share the rest equally.
    With ``band`` (rad) and ``k``, the first grid column on either side of sector A (``pi / (2 k)``
    of ``theta``) spans ``band`` of azimuth whatever ``k`` is, and the columns beyond share the
    rest equally: the biventricular RV's insertion wedges stand on those two columns, so their
    width (and the RV wall's volume) is a property of the geometry, not of the resolution.
    """
    th = np.mod(np.asarray(theta, dtype=float) + np.pi / 4, 2 * np.pi) - np.pi / 4  # [-pi/4, 7pi/4)
    a = np.pi / 4
    if band is None or k is None:  # the earlier formula, kept to the bit (meshes keep their digests)
        inside = th <= a
        return np.where(inside, th * half / a, half + (th - a) * (2 * np.pi - 2 * half) / (1.5 * np.pi))
    c = np.pi / (2 * k)  # one grid column of theta
    knots_t = [-a, a, a + c, 7 * a - c, 7 * a]
    knots_p = [-half, half, half + band, 2 * np.pi - half - band, 2 * np.pi - half]
    return np.interp(th, knots_t, knots_p)


def _insertion_band_rad(insertion_band: float | None, rv_half_angle: float) -> float | None:
    """``insertion_band`` (deg) in rad for :func:`_warp`, None kept; DocumentError unless it fits
    in one non-septal sector, ``(360 - 2 rv_half_angle) / 3`` degrees."""
    if insertion_band is None:
        return None
    sector_deg = (360.0 - 2.0 * rv_half_angle) / 3.0
    if not 0.0 < insertion_band < sector_deg:
        raise DocumentError(
            "template.insertion_band",
            f"must lie in (0, {sector_deg:g}) degrees (one sector), got {insertion_band}",
        )
    return float(np.radians(insertion_band))


def _ring_psi(s: FloatArray, cap_scale: float) -> FloatArray:
    """Polar angle (rad, from the apex) of the cap's boundary at edge coordinate s in [-1, 1]."""
    return cap_scale * np.arctan(1.0 / np.cos(np.pi / 4 * s))


def _surface(phi: FloatArray | float, psi: FloatArray | float, rs: float, rl: float) -> FloatArray:
    return np.stack([rs * np.sin(psi) * np.cos(phi), rs * np.sin(psi) * np.sin(phi), -rl * np.cos(psi)], -1)


def _normal(phi: FloatArray, psi: FloatArray, rs: float, rl: float) -> FloatArray:
    """Outward unit normal of the ellipsoid (x^2 + y^2) / rs^2 + z^2 / rl^2 = 1."""
    p = _surface(phi, psi, rs, rl)
    n = p / np.array([rs * rs, rs * rs, rl * rl])
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def biventricular_control(
    lv_endo: tuple[float, float] = LV_ENDO,
    lv_epi: tuple[float, float] = LV_EPI,
    base_z: float = BASE_Z,
    rv_half_angle: float = 65.0,
    rv_depth: float | None = None,
    rv_wall: float = 4.0,
    k: int = 4,
    rows: int = 6,
    cap_angle: float | None = None,
    insertion: str = "junction",
    insertion_depth: float = 0.7,
    horn_angle: float = 8.0,
    insertion_band: float | None = None,
) -> ControlMesh:
    """Build the biventricular control mesh (see the module docstring).

    Parameters
    ----------
    lv_endo, lv_epi : (float, float)
        Short and long semi-axes (mm) of the LV endocardial and epicardial ellipsoids.
    base_z : float
        Height (mm) of the base plane (the apex is at z = -r_l).
    rv_half_angle : float
        Half the azimuth (degrees) of the septum covered by the RV (insertion lines at +-).
    rv_depth : float, optional
        Largest gap (mm) between the septum and the RV free-wall endocardium (default 12 with
        the junction, 30 with the regular insertion: RV cavity ~129 mL either way).
    rv_wall : float
        RV free-wall thickness (mm).
    k : int
        Elements across each of the four sectors (``4 k`` around the LV) and across the cap.
    rows : int
        Element rows from the cap to the base.
    cap_angle : float, optional
        Polar angle (degrees, from the apex) of the middle of the cap's edges (default 26 with
        the junction, 34 with the regular insertion).
    insertion : {"junction", "regular"}
        ``junction`` (needs ``k >= 4``): the RV insertion lines are lines of extraordinary nodes
        (a Y junction, see the module docstring); ``regular``: the earlier construction whose
        insertion nodes are ordinary (6 of the 8 octants; any ``k >= 2``).
    insertion_depth : float
        Junction only: how far the Y's interior node sits inside the LV epicardial surface, as a
        fraction of the smaller of the wall's thickness and the column's width there.
    horn_angle : float
        Junction only: angle (degrees) above the LV surface at which the RV cavity's horn leans
        from the groove towards the Y node.
    insertion_band : float, optional
        Azimuth (degrees) of the LV column on either side of the septal sector, on which the RV's
        insertion wedges stand (regular insertion: the sheet's end columns). Default (None): one
        uniform column of its sector, ``(360 - 2 rv_half_angle) / (3 k)``, so the wedges, and the
        RV wall volume, shrink as ``k`` grows (about 40 mL at k 2, 36 at 3, 33 at 4 on the reproduction's
        unloaded geometry); a fixed band keeps them the same at every ``k``, so that a finer ``k``
        refines one geometry.
    """
    if insertion not in ("junction", "regular"):
        raise DocumentError("template.insertion", f"must be 'junction' or 'regular', got {insertion!r}")
    if k < 2 or rows < 2:
        raise DocumentError("template.k", "need k >= 2 and rows >= 2")
    if insertion == "junction" and k < 4:
        raise DocumentError(
            "template.k",
            f"the junction insertion needs k >= 4 (its free wall spans k - 1 columns), got k = {k}; "
            "use insertion='regular' for coarser meshes",
        )
    if rv_depth is None:
        rv_depth = 30.0 if insertion == "regular" else 12.0
    if cap_angle is None:
        cap_angle = 34.0 if insertion == "regular" else 26.0
    if not (lv_epi[0] > lv_endo[0] > 0 and lv_epi[1] > lv_endo[1] > 0):
        raise DocumentError("template.lv_epi", "the epicardium must enclose the endocardium")
    if not (-lv_endo[1] < base_z < lv_endo[1]):
        raise DocumentError("template.base_z", f"base_z must lie in (-{lv_endo[1]}, {lv_endo[1]})")
    if not 20.0 <= rv_half_angle <= 100.0:
        raise DocumentError("template.rv_half_angle", "must lie in [20, 100] degrees")
    if rv_depth <= 0 or rv_wall <= 0:
        raise DocumentError("template.rv_depth", "rv_depth and rv_wall must be positive")
    half = np.radians(rv_half_angle)
    ins_band = _insertion_band_rad(insertion_band, rv_half_angle)
    cap_scale = np.radians(cap_angle) / (np.pi / 4)
    nc = 4 * k  # LV columns
    n_side = nc * (rows + 1)
    n_cap = (k - 1) ** 2
    n_layer = n_side + n_cap

    # --- LV: per layer, side nodes (i, j) then the cap's interior nodes -------------------------
    ring_i = np.arange(nc)
    pos = ring_i % k
    s_ring = 2.0 * pos / k - 1.0  # edge coordinate of ring node i on its cube edge
    theta_ring = -np.pi / 4 + np.pi / 2 * ring_i / k
    phi_ring = _warp(theta_ring, half, ins_band, k)
    psi_ring = _ring_psi(s_ring, cap_scale)

    def cap_id(a: int, b: int) -> int:
        """Layer-local id of cap node (a, b); (a, 0) lies on sector A's bottom edge."""
        if b == 0:
            return a % nc
        if a == k:
            return (k + b) % nc
        if b == k:
            return (2 * k + (k - a)) % nc
        if a == 0:
            return (3 * k + (k - b)) % nc
        return n_side + (a - 1) * (k - 1) + (b - 1)

    a_in, b_in = np.meshgrid(np.arange(1, k), np.arange(1, k), indexing="ij")
    X = np.tan(np.pi / 4 * (1 - 2 * b_in.ravel() / k))
    Y = np.tan(np.pi / 4 * (2 * a_in.ravel() / k - 1))
    phi_cap = _warp(np.arctan2(Y, X), half, ins_band, k)
    psi_cap = cap_scale * np.arctan(np.hypot(X, Y))

    layers = []
    psi_base = []
    for rs, rl in (lv_endo, lv_epi):
        pb = np.arccos(-base_z / rl)
        psi_base.append(pb)
        f = np.arange(rows + 1)[:, None] / rows
        psi_side = psi_ring[None, :] + (pb - psi_ring[None, :]) * f  # (rows+1, nc)
        phi_side = np.broadcast_to(phi_ring, psi_side.shape)
        pts = np.vstack(
            [_surface(phi_side, psi_side, rs, rl).reshape(-1, 3), _surface(phi_cap, psi_cap, rs, rl)]
        )
        layers.append(pts)

    def side_id(i: int, j: int) -> int:
        return j * nc + (i % nc)

    hexes: list[list[int]] = []
    region: list[str] = []  # "cap", "side:i:j", "rv:..."
    lv_side_hex: dict[tuple[int, int], int] = {}
    for j in range(rows):
        for i in range(nc):
            q = [side_id(i, j), side_id(i + 1, j), side_id(i, j + 1), side_id(i + 1, j + 1)]
            lv_side_hex[(i, j)] = len(hexes)
            hexes.append(q + [n + n_layer for n in q])
            region.append("side")
    lv_cap_hex: dict[tuple[int, int], int] = {}
    for b in range(k):
        for a in range(k):
            q = [cap_id(a, b), cap_id(a + 1, b), cap_id(a, b + 1), cap_id(a + 1, b + 1)]
            lv_cap_hex[(a, b)] = len(hexes)
            hexes.append(q + [n + n_layer for n in q])
            region.append("cap")
    n_lv_hex = len(hexes)
    epi = n_layer  # offset of the epicardial layer

    # --- RV: the sheet with the topology of R ----------------------------------------------------
    # R's nodes in the chart (a, j): a in -1..k+1, j in -1..rows; (0, -1) is (-1, 0) and
    # (k, -1) is (k+1, 0) (the cap corners' neighbours); (-1, -1), (k+1, -1) do not exist.
    def canon(a: int, j: int) -> tuple[int, int]:
        if j == -1 and a == 0:
            return (-1, 0)
        if j == -1 and a == k:
            return (k + 1, 0)
        return (a, j)

    def glued(a: int, j: int) -> bool:
        return a in (-1, k + 1) or j == -1

    junction = insertion != "regular"

    def second_ring(a: int, j: int) -> int:
        """The LV node of the epicardium's second ring round sector A under inner-loop node (a, j)."""
        if a == 0:
            return epi + side_id(-2, j)
        if a == k:
            return epi + side_id(k + 2, j)
        return epi + cap_id(a, 2)

    # the RV sheet's chart nodes: glued onto the LV epicardium's first ring (c endocardial, d
    # epicardial images), standing on its second ring (junction: the inner loop, d glued), or free
    nodes = [*layers[0], *layers[1]]
    c_img: dict[tuple[int, int], int] = {}
    d_img: dict[tuple[int, int], int] = {}
    rv_free: list[tuple[int, int]] = []
    rv_inner: list[tuple[int, int]] = []
    chart = [(a, j) for j in range(-1, rows + 1) for a in range(-1, k + 2)]
    for a, j in chart:
        if (a, j) != canon(a, j) or (j == -1 and a in (-1, k + 1)):
            continue
        if glued(a, j):
            if a == -1:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(0, j), epi + side_id(-1, j)
            elif a == k + 1:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(k, j), epi + side_id(k + 1, j)
            else:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(a, 0), epi + cap_id(a, 1)
        elif junction and (a in (0, k) or j == 0):
            d_img[(a, j)] = second_ring(a, j)
            rv_inner.append((a, j))
        else:
            rv_free.append((a, j))

    if not junction:
        # free nodes: R shrunk onto sector A (chart box [-1, k+1] x [-1, rows] -> [0, k] x [0, rows])
        fa = np.array([(a + 1) * k / (k + 2) for a, _ in rv_free])
        fj = np.array([(j + 1) * rows / (rows + 1) for _, j in rv_free])
        s = 2 * fa / k - 1
        phi = _warp(-np.pi / 4 + np.pi / 2 * fa / k, half, ins_band, k)
        psi0 = _ring_psi(s, cap_scale)
        psi = psi0 + (psi_base[1] - psi0) * fj / rows
        rs1, rl1 = lv_epi
        base_pt = _surface(phi, psi, rs1, rl1)
        nrm = _normal(phi, psi, rs1, rl1)
        lift = (
            rv_depth * np.sin(np.pi * fa / k) ** 0.6 * np.sin(np.pi / 2 * np.minimum(1.0, fj / (0.7 * rows)))
        )
        endo_pts = base_pt + lift[:, None] * nrm
        epi_pts = base_pt + (lift + rv_wall)[:, None] * nrm
        top = fj >= rows - 1e-12
        endo_pts[top, 2] = base_z
        epi_pts[top, 2] = base_z
        for idx, key in enumerate(rv_free):
            c_img[key] = len(nodes)
            nodes.append(endo_pts[idx])
        for idx, key in enumerate(rv_free):
            d_img[key] = len(nodes)
            nodes.append(epi_pts[idx])
        crease = np.zeros((0, 2), dtype=np.int64)
    else:
        # The insertion junction [E]: the sheet's inner chart loop (a = 0, a = k, j = 0) stands on the
        # LV epicardium's second ring round sector A (columns -2 and k + 2, cap row 2): its epicardial
        # nodes d are glued there, so each hex of the sheet's boundary ring is glued on two LV faces
        # (the first and the second ring's quads, which share a line of the first ring). The first
        # ring's nodes (columns -1, k + 1, cap row 1) then lie between the LV free wall, the septum
        # region and the RV free wall: interior, 3 hexes in the section (6 in all), a line of
        # extraordinary nodes, a Y junction of the three walls as at a real insertion. The second
        # ring is the interventricular groove on the epicardium; the sheet's inner-loop endocardial
        # nodes c, free, are the RV cavity's horns (tagged creases).
        def first_ring(a: int, j: int) -> int:
            """The LV node the horn at inner-loop node (a, j) leans towards (the Y's interior node)."""
            if (a, j) == (0, 0):
                return epi + cap_id(1, 1)
            if (a, j) == (k, 0):
                return epi + cap_id(k - 1, 1)
            if a == 0:
                return epi + side_id(-1, j)
            if a == k:
                return epi + side_id(k + 1, j)
            return epi + cap_id(a, 1)

        rs1, rl1 = lv_epi
        P0 = np.array(nodes)

        def on_epi(x: FloatArray) -> FloatArray:
            """Radial projection onto the LV epicardial ellipsoid."""
            return x / np.sqrt((x[..., :1] ** 2 + x[..., 1:2] ** 2) / rs1**2 + x[..., 2:] ** 2 / rl1**2)

        def epi_normal(x: FloatArray) -> FloatArray:
            n = x / np.array([rs1 * rs1, rs1 * rs1, rl1 * rl1])
            return n / np.linalg.norm(n, axis=-1, keepdims=True)

        # free nodes: a Coons patch of the glued loop (left, right, bottom) and the base ring (top),
        # projected onto the LV epicardium, lifted by the crescent's depth profile
        fa_top = -2.0 + np.arange(k + 1) * (k + 4) / k  # ring column positions along the base
        phi_top = _warp(-np.pi / 4 + np.pi / 2 * fa_top / k, half, ins_band, k)
        top_pts = _surface(phi_top, np.full(k + 1, psi_base[1]), rs1, rl1)
        left = np.array([P0[second_ring(0, j)] for j in range(rows + 1)])
        right = np.array([P0[second_ring(k, j)] for j in range(rows + 1)])
        bottom = np.array(
            [P0[second_ring(a, 0)] if 0 < a < k else (left[0] if a == 0 else right[0]) for a in range(k + 1)]
        )
        endo_pts, epi_pts = [], []
        for a, j in rv_free:
            u, v = a / k, j / rows
            x = (
                (1 - u) * left[j]
                + u * right[j]
                + (1 - v) * bottom[a]
                + v * top_pts[a]
                - (
                    (1 - u) * (1 - v) * left[0]
                    + u * (1 - v) * right[0]
                    + (1 - u) * v * left[rows]
                    + u * v * right[rows]
                )
            )
            x = on_epi(x)
            n = epi_normal(x)
            lift = rv_wall + rv_depth * np.sin(np.pi * u) ** 0.6 * np.sin(
                np.pi / 2 * min(1.0, j / (0.7 * rows))
            )
            endo_pts.append(x + lift * n)
        for idx, key in enumerate(rv_free):
            c_img[key] = len(nodes)
            pt = endo_pts[idx]
            if key[1] == rows:
                pt[2] = base_z
            nodes.append(pt)
        # the horns: rv_wall from the groove, leaning (horn_angle above the LV surface) towards the Y
        horn = np.radians(horn_angle)
        for a, j in rv_inner:
            g = P0[d_img[(a, j)]]
            n = epi_normal(g)
            t = P0[first_ring(a, j)] - g
            reach = min(rv_wall, 0.5 * np.linalg.norm(t))  # stay short of the Y node
            t -= (t @ n) * n
            t /= np.linalg.norm(t)
            # at the loop's two corners the horn lies in the tangent plane (the corner hexes,
            # whose horn has loop neighbours on both sides, came out best so: 0.23 against 0.14
            # at 5 degrees)
            h = 0.0 if (a, j) in ((0, 0), (k, 0)) else horn
            pt = g + reach * (np.cos(h) * t + np.sin(h) * n)
            if j == rows:
                pt[2] = base_z
            c_img[(a, j)] = len(nodes)
            nodes.append(pt)
        # RV epicardium of the free nodes: the endocardium offset by rv_wall along its normal in the
        # section (the LV normal less its part along the sheet's a-direction)
        cpos = {key: nodes[c_img[key]] for key in c_img}

        def c_at(a: int, j: int) -> FloatArray:
            return cpos[canon(a, j)]

        for a, j in rv_free:
            x = nodes[c_img[(a, j)]]
            n = epi_normal(on_epi(x))
            t = c_at(a + 1, j) - c_at(a - 1, j)
            t /= np.linalg.norm(t)
            n_rv = n - (n @ t) * t
            pt = x + rv_wall * n_rv / np.linalg.norm(n_rv)
            if j == rows:
                pt[2] = base_z
            d_img[(a, j)] = len(nodes)
            nodes.append(pt)
        # the Y's interior nodes (the first ring) move into the wall by insertion_depth
        first = {side_id(-1, j): side_id(-2, j) for j in range(rows + 1)}
        first |= {side_id(k + 1, j): side_id(k + 2, j) for j in range(rows + 1)}
        first |= {cap_id(a, 1): cap_id(a, 2) for a in range(k + 1)}
        for node, outer in first.items():
            x = nodes[epi + node]
            n = epi_normal(x)
            if abs(x[2] - base_z) < 1e-9:
                n = np.array([n[0], n[1], 0.0]) / np.hypot(n[0], n[1])
            # a fraction of the wall's thickness there, or of the column's width where that is less
            size = min(np.linalg.norm(x - nodes[node]), np.linalg.norm(x - nodes[epi + outer]))
            nodes[epi + node] = x - insertion_depth * size * n
        insertion_nodes = np.array(sorted(epi + n for n in first), dtype=np.int64)
        crease = np.array(
            [
                [c_img[canon(*p)], c_img[canon(*q)]]
                for p, q in [((0, j), (0, j + 1)) for j in range(rows)]
                + [((k, j), (k, j + 1)) for j in range(rows)]
                + [((a, 0), (a + 1, 0)) for a in range(k)]
            ],
            dtype=np.int64,
        )

    # R's quads in tensor order (c00, c10, c01, c11), each with the LV hex it stands on, if any
    rv_quads: list[tuple[list[tuple[int, int]], str]] = []
    for j in range(rows):
        for a in range(k):
            rv_quads.append(([(a, j), (a + 1, j), (a, j + 1), (a + 1, j + 1)], f"A:{j}"))
        rv_quads.append(([(-1, j), (0, j), (-1, j + 1), (0, j + 1)], f"B:{j}"))
        rv_quads.append(([(k, j), (k + 1, j), (k, j + 1), (k + 1, j + 1)], f"D:{j}"))
    for a in range(k):
        rv_quads.append(([canon(a, -1), canon(a + 1, -1), (a, 0), (a + 1, 0)], "cap:-1"))
    rv_rows: list[int] = []
    for corners, tag in rv_quads:
        hexes.append([c_img[canon(*c)] for c in corners] + [d_img[canon(*c)] for c in corners])
        region.append("rv")
        rv_rows.append(int(tag.split(":")[1]))
    H = np.array(hexes, dtype=np.int64)
    P = np.array(nodes, dtype=float)
    n_rv_hex = H.shape[0] - n_lv_hex
    rv_hex = n_lv_hex + np.arange(n_rv_hex)

    # --- sets ------------------------------------------------------------------------------------
    septal = np.array([lv_side_hex[(i, j)] for j in range(rows) for i in range(k)], dtype=np.int64)
    ring_cols, cap_rows = (
        ((nc - 1, k), (0,)) if insertion == "regular" else ((nc - 2, nc - 1, k, k + 1), (0, 1))
    )
    covered = np.array(
        [lv_side_hex[(i, j)] for j in range(rows) for i in ring_cols]
        + [lv_cap_hex[(a, b)] for a in range(k) for b in cap_rows],
        dtype=np.int64,
    )
    lv_all = np.arange(n_lv_hex)

    def faces(els: IntArray, lf: int) -> IntArray:
        return np.stack([els, np.full(els.size, lf)], 1).astype(np.int64)

    lv_epi_exposed = np.setdiff1d(lv_all, np.concatenate([septal, covered]))
    # the junction's boundary-ring hexes (end columns B, D and the cap row) have their outer face
    # glued on the LV's second ring: not epicardium
    junction_hex = (
        np.zeros(0, dtype=np.int64)
        if insertion == "regular"
        else rv_hex[[t.split(":")[0] in ("B", "D", "cap") for _, t in rv_quads]]
    )
    top_lv = np.array([lv_side_hex[(i, rows - 1)] for i in range(nc)], dtype=np.int64)
    top_rv = rv_hex[np.array(rv_rows) == rows - 1]
    face_sets = {
        "lv_endocardium": faces(lv_all, 4),
        "rv_endocardium": np.vstack([faces(rv_hex, 4), faces(septal, 5)]),
        "septum_rv": faces(septal, 5),
        "epicardium": np.vstack([faces(lv_epi_exposed, 5), faces(np.setdiff1d(rv_hex, junction_hex), 5)]),
        "base": np.vstack([faces(top_lv, 3), faces(top_rv, 3)]),
    }
    mitral = np.array([side_id(i, rows) for i in range(nc)], dtype=np.int64)
    rv_top_c = [c_img[(a, rows)] for a in range(-1, k + 2)]
    tricuspid = np.unique(np.array(rv_top_c + [epi + side_id(a, rows) for a in range(k + 1)], dtype=np.int64))
    base_nodes = np.flatnonzero(np.abs(P[:, 2] - base_z) < 1e-9)
    # AHA-like regions by the azimuth of each LV hex's centre and its height along the long axis
    band, sector = wall_regions(P, H, lv_epi[1], base_z, rv_half_angle)
    element_sets: dict[str, IntArray] = {
        "LV": lv_all,
        "RV": rv_hex,
        "septum": septal,
        "apex": np.array(sorted(lv_cap_hex.values()), dtype=np.int64),
    }
    side_lv = np.array(sorted(lv_side_hex.values()), dtype=np.int64)
    for bname in ("basal", "mid", "apical"):
        for sname in ("anterior", "lateral", "inferior", "septal"):
            sel = side_lv[(band[side_lv] == bname) & (sector[side_lv] == sname)]
            if sel.size:
                element_sets[f"{bname}_{sname}"] = sel
        sel = rv_hex[band[rv_hex] == bname]
        if sel.size:
            element_sets[f"rv_{bname}"] = sel
    meta: dict[str, Any] = {
        "generator": "hermite-heart template biventricular --control",
        "template": {
            "name": "biventricular",
            "lv_endo": list(lv_endo),
            "lv_epi": list(lv_epi),
            "base_z": base_z,
            "rv_half_angle": rv_half_angle,
            "rv_depth": rv_depth,
            "rv_wall": rv_wall,
            "k": k,
            "rows": rows,
            "cap_angle": cap_angle,
            "insertion": insertion,
            "insertion_depth": insertion_depth,
            "horn_angle": horn_angle,
            # only when set, so that the meshes of the default (uniform) columns keep their digests
            **({} if insertion_band is None else {"insertion_band": insertion_band}),
        },
    }
    return ControlMesh(
        nodes=P,
        hexes=H,
        node_sets={
            "mitral_annulus": mitral,
            "tricuspid_annulus": tricuspid,
            "base": base_nodes,
            "lv_apex": np.array([cap_id(k // 2, k // 2)] if k % 2 == 0 else [], dtype=np.int64),
            **({} if insertion == "regular" else {"rv_insertion": insertion_nodes}),
        },
        face_sets=face_sets,
        element_sets=element_sets,
        cavities={"lv": "lv_endocardium", "rv": "rv_endocardium"},
        crease_edges=crease,
        metadata=meta,
    ).validated()


def biventricular(
    lv_endo: tuple[float, float] = LV_ENDO,
    lv_epi: tuple[float, float] = LV_EPI,
    base_z: float = BASE_Z,
    rv_half_angle: float = 65.0,
    rv_depth: float | None = None,
    rv_wall: float = 4.0,
    k: int = 4,
    rows: int = 6,
    cap_angle: float | None = None,
    insertion: str = "junction",
    insertion_depth: float = 0.7,
    horn_angle: float = 8.0,
    insertion_band: float | None = None,
) -> MeshDocument:
    """The tricubic-Hermite biventricular mesh: :func:`biventricular_control` derived (§4.6).

    Same parameters as :func:`biventricular_control`; raises
    :class:`~shared.errors.DocumentError` if the derived mesh has an inverted element.
    """
    from ..subdivision.derive import derive

    control = biventricular_control(
        lv_endo,
        lv_epi,
        base_z,
        rv_half_angle,
        rv_depth,
        rv_wall,
        k,
        rows,
        cap_angle,
        insertion,
        insertion_depth,
        horn_angle,
        insertion_band,
    )
    doc, report = derive(control)
    if not report.ok:
        raise DocumentError("template", f"biventricular: derived elements {report.inverted} are inverted")
    return doc


def wall_regions(
    P: FloatArray, H: IntArray, epi_long: float, base_z: float, rv_half_angle: float
) -> tuple[NDArray[np.str_], NDArray[np.str_]]:
    """AHA-like band (basal/mid/apical) and sector (septal/anterior/lateral/inferior) of each hex.

    By the azimuth of the hex centre (septal within ``rv_half_angle`` of +x, where the RV sits)
    and its height from the apex (z = −``epi_long``) to the base plane in thirds; used for the
    per-region element sets of the biventricular and four-chamber templates.
    """
    cen = P[H].mean(axis=1)
    phi_c = np.degrees(np.arctan2(cen[:, 1], cen[:, 0]))
    z_rel = (cen[:, 2] + epi_long) / (base_z + epi_long)
    band = np.where(z_rel > 2 / 3, "basal", np.where(z_rel > 1 / 3, "mid", "apical"))
    sector = np.where(
        np.abs(phi_c) <= rv_half_angle,
        "septal",
        np.where(
            phi_c > 0,
            np.where(phi_c < 150, "anterior", "lateral"),
            np.where(phi_c > -150, "inferior", "lateral"),
        ),
    )
    return band, sector
