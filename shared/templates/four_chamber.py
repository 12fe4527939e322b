"""Four-chamber control mesh: the biventricular construction closed into a capsule with two atria.

Built like :mod:`shared.templates.biventricular` (read its docstring first) and derived by the
same Li–Kobbelt pipeline (``../shared/docs/hermite-subdivision.md`` §3–§4) [E]:

* **LV + LA** are one shell, a "cube capsule": a ``k x k`` grid cap at the LV apex, ``4 k``
  columns of ``rows_v`` ventricular rows up to the atrioventricular (AV) plane ``z = base_z``,
  ``rows_a`` atrial rows above it and a ``k x k`` grid cap as the LA roof; one hex through the
  wall. Below the AV plane the surfaces are the LV prolate ellipsoids of the biventricular
  template; above it the LA ellipsoids (semi-axes ``la_axes`` for the endocardium, plus
  ``la_wall`` away from the RA insertion, ``la_wall_insertion`` where the RA sheet stands on it),
  centred on the long axis so that the LA endocardium meets the LV's endocardial
  ring in the AV plane. The first atrial row tapers from the LV wall to the LA wall (the AV groove).
* **RV + RA** are one sheet of hexes standing on the ring of epicardial quads round sector A
  (the septum) of the capsule, from the LV apex cap to the LA roof cap: the RV below the AV
  plane, the RA above it (lifted by ``rv_depth`` / ``ra_depth`` over the septa, walls
  ``rv_wall`` / ``ra_wall``). The sheet's topology is that of sector A plus its neighbouring
  columns and cap rows, so it has four interior valence-3 nodes and no corner.
* The valves are **open rims**: the wall runs through the AV plane, and each cavity is the
  face set of its own endocardium, closed by one lid per rim (:mod:`shared.cavity`): LV by the
  mitral and aortic rims, LA by the mitral rim and four pulmonary-vein holes, RV by the
  tricuspid and pulmonary rims, RA by the tricuspid rim and the SVC and IVC holes. An orifice
  other than the AV rings is one hex taken out of the wall (two rows away from the AV plane
  and from each other, so that every rim is its own loop).

Sets: face sets ``lv_endocardium``, ``rv_endocardium``, ``la_endocardium``,
``ra_endocardium``, ``epicardium``, one per orifice (``aortic_orifice``, ``pulmonary_orifice``,
``pv_1..4``, ``svc``, ``ivc``: the hole's walls), ``septum_rv`` / ``atrial_septum_ra`` (the
septa's right sides), ``mitral_annulus`` / ``tricuspid_annulus`` (the interior faces in the AV
plane of the capsule and of the sheet) and ``av_plane`` (both: the whole AV plane, the valve plane
the Jafari reproduction holds fixed); node sets of the same names (the rim nodes on the
endocardial side; for the AV rings the endocardial ring) and ``av_plane`` (every node in the AV
plane); element sets ``LV``, ``RV``, ``LA``, ``RA``, ``septum``, ``atrial_septum``, ``apex``,
the AHA-like LV regions ``{basal,mid,apical}_{anterior,lateral,inferior,septal}`` and
``rv_{basal,mid,apical}``; cavities ``lv``, ``rv``, ``la``, ``ra``.
"""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DocumentError
from ..mesh_document import MeshDocument
from ..subdivision.control_mesh import ControlMesh
from ..topology import FACE_LOCAL_NODES
from .biventricular import (
    BASE_Z,
    LV_ENDO,
    LV_EPI,
    _insertion_band_rad,
    _normal,
    _ring_psi,
    _surface,
    _warp,
    wall_regions,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _ellipsoid(phi, theta, A, B, cz):
    """Points of the ellipsoid (A, A, B) centred at (0, 0, cz), polar angle theta from the top."""
    return np.stack(
        [A * np.sin(theta) * np.cos(phi), A * np.sin(theta) * np.sin(phi), cz + B * np.cos(theta)], -1
    )


def _ellipsoid_normal(phi, theta, A, B, cz):
    p = _ellipsoid(phi, theta, A, B, cz) - np.array([0.0, 0.0, cz])
    n = p / np.array([A * A, A * A, B * B])
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def four_chamber_control(
    lv_endo: tuple[float, float] = LV_ENDO,
    lv_epi: tuple[float, float] = LV_EPI,
    base_z: float = BASE_Z,
    la_axes: tuple[float, float] = (29.0, 27.0),
    la_wall: float = 2.5,
    la_wall_insertion: float | None = 5.5,
    rv_half_angle: float = 65.0,
    rv_depth: float = 30.0,
    rv_wall: float = 4.0,
    ra_depth: float = 14.0,
    ra_wall: float = 2.0,
    k: int = 5,
    rows_v: int = 8,
    rows_a: int = 6,
    cap_angle: float = 34.0,
    orifices: tuple[str, ...] | None = None,
    insertion_band: float | None = None,
) -> ControlMesh:
    """Build the four-chamber control mesh (see the module docstring; lengths mm, angles deg).

    Parameters
    ----------
    lv_endo, lv_epi, base_z, rv_half_angle, rv_depth, rv_wall, cap_angle
        As in :func:`shared.templates.biventricular.biventricular_control` (``base_z`` is the AV plane).
    la_axes : (float, float)
        Radial and vertical semi-axes of the LA endocardial ellipsoid; the radial one must exceed
        the LV endocardium's radius in the AV plane.
    la_wall, ra_wall : float
        Atrial wall thicknesses (mm): the LA's away from the RA insertion, the RA free wall's.
    la_wall_insertion : float, optional
        LA wall (mm) where the RA sheet stands on it (the atrial septum and one column beyond);
        None: ``la_wall`` all round. Next to the RA insertion a thin wall is turned inside out
        (uniform 4.5 mm: min scaled Jacobian 0.09); the defaults (2.5 mm free wall and roof, 5.5
        mm there) give 0.258 with 30 % of the LA hexes at most 3 mm thick.
    ra_depth : float
        Largest gap between the atrial septum and the RA free-wall endocardium.
    k, rows_v, rows_a : int
        Elements across a sector and the caps; ventricular and atrial rows.
    insertion_band : float, optional
        Azimuth (degrees) of the capsule column on either side of the septal sector, on which the
        RV/RA sheet's end columns (its insertion wedges) stand, as in
        :func:`~shared.templates.biventricular.biventricular_control`. Default (None): one uniform
        column of its sector, ``(360 - 2 rv_half_angle) / (3 k)``, so the wedges, and the RV and RA
        walls, thin as ``k`` grows (RV free wall 31.8 mL at k 4, 30.1 at k 5 on the reproduction's
        unloaded geometry); a fixed band keeps them at every ``k``, so that a finer ``k`` refines
        one geometry.
    """
    if k < 4 or rows_v < 5 or rows_a < 4:
        raise DocumentError("template.k", "need k >= 4, rows_v >= 5 and rows_a >= 4 (room for the orifices)")
    if la_insertion_default := la_wall_insertion is None:
        la_wall_insertion = la_wall
    if la_wall <= 0 or la_wall_insertion <= 0:
        raise DocumentError("template.la_wall", "la_wall and la_wall_insertion must be positive")
    rs0, rl0 = lv_endo
    if not (-rl0 < base_z < rl0):
        raise DocumentError("template.base_z", f"base_z must lie in (-{rl0}, {rl0})")
    ring_r = rs0 * np.sqrt(1 - (base_z / rl0) ** 2)
    A, B = la_axes
    if A <= ring_r:
        raise DocumentError(
            "template.la_axes", f"the LA radial semi-axis must exceed the mitral ring radius {ring_r:.1f}"
        )
    h0 = B * np.sqrt(1 - (ring_r / A) ** 2)  # LA centre above the AV plane
    cz = base_z + h0
    theta_b = np.arccos(-h0 / B)  # polar angle (from the LA roof) of the mitral ring
    half = np.radians(rv_half_angle)
    ins_band = _insertion_band_rad(insertion_band, rv_half_angle)
    cap_scale = np.radians(cap_angle) / (np.pi / 4)
    nc, J = 4 * k, rows_v + rows_a
    n_side = nc * (J + 1)
    n_cap = (k - 1) ** 2
    n_layer = n_side + 2 * n_cap

    ring_i = np.arange(nc)
    s_ring = 2.0 * (ring_i % k) / k - 1.0
    phi_ring = _warp(-np.pi / 4 + np.pi / 2 * ring_i / k, half, ins_band, k)
    psi_ring = _ring_psi(s_ring, cap_scale)

    def cap_id(a: int, b: int, top: bool) -> int:
        j = J if top else 0
        if b == 0:
            return j * nc + a % nc
        if a == k:
            return j * nc + (k + b) % nc
        if b == k:
            return j * nc + (2 * k + (k - a)) % nc
        if a == 0:
            return j * nc + (3 * k + (k - b)) % nc
        return n_side + (n_cap if top else 0) + (a - 1) * (k - 1) + (b - 1)

    a_in, b_in = np.meshgrid(np.arange(1, k), np.arange(1, k), indexing="ij")
    X = np.tan(np.pi / 4 * (1 - 2 * b_in.ravel() / k))
    Y = np.tan(np.pi / 4 * (2 * a_in.ravel() / k - 1))
    phi_cap = _warp(np.arctan2(Y, X), half, ins_band, k)
    psi_cap = cap_scale * np.arctan(np.hypot(X, Y))

    def lv_side(phi, psi_r, f, rs, rl):
        pb = np.arccos(-base_z / rl)
        return _surface(phi, psi_r + (pb - psi_r) * f, rs, rl)

    lv_wall_base = float(_surface(0.0, np.arccos(-base_z / lv_epi[1]), *lv_epi)[0]) - ring_r

    def la_free(phi, radial=1.0):
        """LA wall (mm) above the taper, at azimuth phi (``radial``: sin of the polar angle, < 1 on
        the roof): la_wall_insertion where the RA sheet stands (sector A and one column beyond),
        la_wall from 30 degrees further round, a smoothstep of cos(phi) * radial between [E].

        Next to the RA insertion the interpolatory scheme's overshoot turns a thin wall inside out
        (hermite-subdivision.md §7 item 5: 4.5 mm all round gives min scaled Jacobian 0.09, 4 mm
        inverts 12 elements there); away from it the wall can be as thin as the atria are
        (2.5 mm: min scaled Jacobian 0.258). The weight is continuous over the roof.
        """
        gap = (2 * np.pi - 2 * half) / (3 * k)  # a column of the other sectors
        full = half + gap
        c = np.cos(np.asarray(phi)) * radial
        x = np.clip((np.cos(full) - c) / (np.cos(full) - np.cos(min(full + np.radians(30.0), np.pi))), 0, 1)
        w = x * x * (3 - 2 * x)
        return la_wall_insertion + (la_wall - la_wall_insertion) * w

    def la_thickness(u, phi, radial):
        """LA wall (mm) at atrial height u in [0, 1]: the LV's at the AV ring, la_free from halfway [E].

        An interpolatory scheme overshoots at a sudden taper (no convex hull,
        hermite-subdivision.md §7 item 5), which turns a thin wall inside out; a gradual one does not.
        """
        t = la_free(phi, radial)
        return t + (lv_wall_base - t) * np.clip(1 - 2 * u, 0, 1) ** 2

    def la_side(phi, psi_r, u, layer):
        th = psi_r + (theta_b - psi_r) * (1 - u)
        p = _ellipsoid(phi, th, A, B, cz)
        if layer == 0:
            return p
        return p + la_thickness(u, phi, np.sin(th))[..., None] * _ellipsoid_normal(phi, th, A, B, cz)

    layers = []
    for layer, (rs, rl) in enumerate((lv_endo, lv_epi)):
        pts = np.empty((n_layer, 3))
        for j in range(J + 1):
            if j <= rows_v:
                pts[j * nc : (j + 1) * nc] = lv_side(phi_ring, psi_ring, j / rows_v, rs, rl)
            else:
                pts[j * nc : (j + 1) * nc] = la_side(
                    phi_ring, psi_ring, np.full(nc, (j - rows_v) / rows_a), layer
                )
        pts[n_side : n_side + n_cap] = _surface(phi_cap, psi_cap, rs, rl)
        pts[n_side + n_cap :] = _ellipsoid(phi_cap, psi_cap, A, B, cz) + (
            layer * la_free(phi_cap, np.sin(psi_cap))[:, None] * _ellipsoid_normal(phi_cap, psi_cap, A, B, cz)
        )
        layers.append(pts)
    epi = n_layer

    def side_id(i: int, j: int) -> int:
        return j * nc + (i % nc)

    hexes: list[list[int]] = []
    tags: list[tuple[str, int, int]] = []  # (kind, column/a, row/j)
    for j in range(J):
        for i in range(nc):
            q = [side_id(i, j), side_id(i + 1, j), side_id(i, j + 1), side_id(i + 1, j + 1)]
            hexes.append(q + [n + n_layer for n in q])
            tags.append(("side", i, j))
    for top in (False, True):
        for b in range(k):
            for a in range(k):
                q = [
                    cap_id(a, b, top),
                    cap_id(a + 1, b, top),
                    cap_id(a, b + 1, top),
                    cap_id(a + 1, b + 1, top),
                ]
                hexes.append(q + [n + n_layer for n in q])
                tags.append(("roof" if top else "cap", a, b))

    # --- the RV + RA sheet ---------------------------------------------------------------------
    def canon(a: int, j: int) -> tuple[int, int]:
        if j == -1 and a in (0, k):
            return (-1 if a == 0 else k + 1, 0)
        if j == J + 1 and a in (0, k):
            return (-1 if a == 0 else k + 1, J)
        return (a, j)

    nodes = [*layers[0], *layers[1]]
    c_img: dict[tuple[int, int], int] = {}
    d_img: dict[tuple[int, int], int] = {}
    free: list[tuple[int, int]] = []
    for j in range(-1, J + 2):
        for a in range(-1, k + 2):
            if canon(a, j) != (a, j) or (j in (-1, J + 1) and a in (-1, k + 1)):
                continue
            if a == -1:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(0, j), epi + side_id(-1, j)
            elif a == k + 1:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(k, j), epi + side_id(k + 1, j)
            elif j == -1:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(a, 0), epi + cap_id(a, 1, False)
            elif j == J + 1:
                c_img[(a, j)], d_img[(a, j)] = epi + side_id(a, J), epi + cap_id(a, 1, True)
            else:
                free.append((a, j))
    fa = np.array([(a + 1) * k / (k + 2) for a, _ in free])
    fj = np.array(
        [
            (j + 1) * rows_v / (rows_v + 1) if j <= rows_v else rows_v + (j - rows_v) * rows_a / (rows_a + 1)
            for _, j in free
        ]
    )
    phi = _warp(-np.pi / 4 + np.pi / 2 * fa / k, half, ins_band, k)
    psi_r = _ring_psi(2 * fa / k - 1, cap_scale)
    rs1, rl1 = lv_epi
    # lift base: the capsule's epicardium over sector A (LV below the AV plane, LA from the first
    # atrial row up, blended linearly in between) and its normal
    fv = np.minimum(fj, rows_v) / rows_v
    pv = lv_side(phi, psi_r, fv, rs1, rl1)
    pb = np.arccos(-base_z / rl1)
    nv = _normal(phi, psi_r + (pb - psi_r) * fv, rs1, rl1)
    u = np.clip((fj - rows_v) / rows_a, 1.0 / rows_a, 1.0)
    pa = la_side(phi, psi_r, u, 1)
    na = _ellipsoid_normal(phi, psi_r + (theta_b - psi_r) * (1 - u), A, B, cz)
    w = np.clip(fj - rows_v, 0.0, 1.0)[:, None]  # 0 below the AV plane, 1 from the first atrial row
    ua = np.clip((fj - rows_v) / rows_a, 0.0, 1.0)
    base_pt = (1 - w) * pv + w * pa
    # lift direction: the LV normal below the AV plane; above it the LA normal, turned back towards
    # the LV's normal at the ring near the AV plane (the LA normal there points down, and a lift
    # along it would put the first RA row below the tricuspid ring)
    ring_n = _normal(phi, np.full_like(phi, pb), rs1, rl1)
    na = na + (1 - ua)[:, None] ** 2 * (ring_n - na)
    nrm = (1 - w) * nv + w * na
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    prof = np.sin(np.pi * fa / k) ** 0.6
    height = np.where(
        fj <= rows_v,
        rv_depth * np.sin(np.pi / 2 * np.minimum(1.0, fj / (0.7 * rows_v))),
        rv_depth * (1 - ua) ** 1.5 + ra_depth * np.sin(np.pi * ua),
    )
    lift = prof * height
    wall = np.where(fj <= rows_v, rv_wall, ra_wall + (rv_wall - ra_wall) * (1 - ua) ** 2)
    endo_pts = base_pt + lift[:, None] * nrm
    epi_pts = base_pt + (lift + wall)[:, None] * nrm
    on_av = np.abs(fj - rows_v) < 1e-12
    endo_pts[on_av, 2] = base_z
    epi_pts[on_av, 2] = base_z
    for idx, key in enumerate(free):
        c_img[key] = len(nodes)
        nodes.append(endo_pts[idx])
    for idx, key in enumerate(free):
        d_img[key] = len(nodes)
        nodes.append(epi_pts[idx])
    quads: list[tuple[list[tuple[int, int]], tuple[str, int, int]]] = []
    for j in range(J):
        for a in range(k):
            quads.append(([(a, j), (a + 1, j), (a, j + 1), (a + 1, j + 1)], ("sheet", a, j)))
        quads.append(([(-1, j), (0, j), (-1, j + 1), (0, j + 1)], ("sheet", -1, j)))
        quads.append(([(k, j), (k + 1, j), (k, j + 1), (k + 1, j + 1)], ("sheet", k, j)))
    for a in range(k):
        quads.append(([canon(a, -1), canon(a + 1, -1), (a, 0), (a + 1, 0)], ("sheet", a, -1)))
        quads.append(([(a, J), (a + 1, J), canon(a, J + 1), canon(a + 1, J + 1)], ("sheet", a, J)))
    for corners, tag in quads:
        hexes.append([c_img[canon(*c)] for c in corners] + [d_img[canon(*c)] for c in corners])
        tags.append(tag)

    # --- orifices: one hex out of the wall each -------------------------------------------------
    holes = {
        "aortic_orifice": ("side", k + 1, rows_v - 2),
        "pulmonary_orifice": ("sheet", k - 1, rows_v - 2),
        "pv_1": ("roof", 0, k - 1),
        "pv_2": ("roof", k - 1, k - 1),
        "pv_3": ("roof", 0, k - 3),
        "pv_4": ("roof", k - 1, k - 3),
        "svc": ("sheet", k // 2, J - 1),
        "ivc": ("sheet", 1, rows_v + 1),
    }
    if orifices is not None:
        holes = {n: t for n, t in holes.items() if n in orifices}
    H_all = np.array(hexes, dtype=np.int64)
    index = {t: e for e, t in enumerate(tags)}
    removed = {name: index[t] for name, t in holes.items()}
    keep = np.setdiff1d(np.arange(len(tags)), list(removed.values()))
    new_id = np.full(len(tags), -1, dtype=np.int64)
    new_id[keep] = np.arange(keep.size)
    H = H_all[keep]
    T = [tags[e] for e in keep]
    P = np.array(nodes, dtype=float)

    def sel(pred) -> IntArray:
        return np.array([e for e, t in enumerate(T) if pred(t)], dtype=np.int64)

    def faces(els: IntArray, lf: int) -> IntArray:
        return np.stack([els, np.full(els.size, lf)], 1).astype(np.int64)

    def ventricular(t: tuple[str, int, int]) -> bool:
        return t[0] == "cap" or (t[0] in ("side", "sheet") and t[2] < rows_v)

    lv = sel(lambda t: t[0] in ("side", "cap") and ventricular(t))
    la = sel(lambda t: t[0] in ("side", "roof") and not ventricular(t))
    rv = sel(lambda t: t[0] == "sheet" and ventricular(t))
    ra = sel(lambda t: t[0] == "sheet" and not ventricular(t))
    sector_a = sel(lambda t: t[0] == "side" and 0 <= t[1] < k)
    covered = sel(
        lambda t: (t[0] == "side" and t[1] in (nc - 1, k)) or (t[0] in ("cap", "roof") and t[2] == 0)
    )
    septum = np.intersect1d(sector_a, lv)
    atrial_septum = np.intersect1d(sector_a, la)
    capsule = np.concatenate([lv, la])
    exposed = np.setdiff1d(capsule, np.concatenate([sector_a, covered]))
    face_sets: dict[str, IntArray] = {
        "lv_endocardium": faces(lv, 4),
        "la_endocardium": faces(la, 4),
        "rv_endocardium": np.vstack([faces(rv, 4), faces(septum, 5)]),
        "ra_endocardium": np.vstack([faces(ra, 4), faces(atrial_septum, 5)]),
        "epicardium": np.vstack([faces(exposed, 5), faces(np.concatenate([rv, ra]), 5)]),
        "septum_rv": faces(septum, 5),
        "atrial_septum_ra": faces(atrial_septum, 5),
    }
    # hole walls: the neighbours' faces that touched the removed hex
    face_owner: dict[tuple[int, ...], tuple[int, int]] = {}
    for e in range(H.shape[0]):
        for lf in range(6):
            face_owner.setdefault(tuple(sorted(H[e, FACE_LOCAL_NODES[lf]].tolist())), (e, lf))
    node_sets: dict[str, IntArray] = {}
    for name, e_old in removed.items():
        h = H_all[e_old]
        walls = [face_owner[tuple(sorted(h[FACE_LOCAL_NODES[lf]].tolist()))] for lf in range(4)]
        face_sets[name] = np.array(walls, dtype=np.int64)
        node_sets[name] = np.sort(h[FACE_LOCAL_NODES[4]])  # the endocardial loop
    top_v = sel(lambda t: t[0] == "side" and t[2] == rows_v - 1)
    top_rv = sel(lambda t: t[0] == "sheet" and t[2] == rows_v - 1)
    face_sets["mitral_annulus"] = faces(top_v, 3)
    face_sets["tricuspid_annulus"] = faces(top_rv, 3)
    # the whole AV plane (the fibrous skeleton's cross-section: every interior face in z = base_z)
    face_sets["av_plane"] = np.vstack([face_sets["mitral_annulus"], face_sets["tricuspid_annulus"]])
    node_sets["mitral_annulus"] = np.array([side_id(i, rows_v) for i in range(nc)], dtype=np.int64)
    node_sets["tricuspid_annulus"] = np.unique(
        np.array(
            [c_img[(a, rows_v)] for a in range(-1, k + 2)] + [epi + side_id(a, rows_v) for a in range(k + 1)],
            dtype=np.int64,
        )
    )
    node_sets["av_plane"] = np.flatnonzero(np.abs(P[:, 2] - base_z) < 1e-9)

    band, sector = wall_regions(P, H, lv_epi[1], base_z, rv_half_angle)
    element_sets: dict[str, IntArray] = {
        "LV": lv,
        "RV": rv,
        "LA": la,
        "RA": ra,
        "septum": septum,
        "atrial_septum": atrial_septum,
        "apex": sel(lambda t: t[0] == "cap"),
    }
    lv_side_els = np.setdiff1d(lv, element_sets["apex"])
    for bname in ("basal", "mid", "apical"):
        for sname in ("anterior", "lateral", "inferior", "septal"):
            s = lv_side_els[(band[lv_side_els] == bname) & (sector[lv_side_els] == sname)]
            if s.size:
                element_sets[f"{bname}_{sname}"] = s
        s = rv[band[rv] == bname]
        if s.size:
            element_sets[f"rv_{bname}"] = s
    meta: dict[str, Any] = {
        "generator": "hermite-heart template four-chamber --control",
        "template": {
            "name": "four-chamber",
            "lv_endo": list(lv_endo),
            "lv_epi": list(lv_epi),
            "base_z": base_z,
            "la_axes": list(la_axes),
            "la_wall": la_wall,
            **({} if la_insertion_default else {"la_wall_insertion": la_wall_insertion}),
            "rv_half_angle": rv_half_angle,
            "rv_depth": rv_depth,
            "rv_wall": rv_wall,
            "ra_depth": ra_depth,
            "ra_wall": ra_wall,
            "k": k,
            "rows_v": rows_v,
            "rows_a": rows_a,
            "cap_angle": cap_angle,
            **({} if insertion_band is None else {"insertion_band": insertion_band}),
        },
    }
    return ControlMesh(
        nodes=P,
        hexes=H,
        node_sets=node_sets,
        face_sets=face_sets,
        element_sets=element_sets,
        cavities={
            "lv": "lv_endocardium",
            "rv": "rv_endocardium",
            "la": "la_endocardium",
            "ra": "ra_endocardium",
        },
        metadata=meta,
    ).validated()


def four_chamber(**options: Any) -> MeshDocument:
    """The tricubic-Hermite four-chamber mesh: :func:`four_chamber_control` derived (§4.6).

    Takes the options of :func:`four_chamber_control`; raises
    :class:`~shared.errors.DocumentError` if the derived mesh has an inverted element.
    """
    from ..subdivision.derive import derive

    doc, report = derive(four_chamber_control(**options))
    if not report.ok:
        raise DocumentError("template", f"four-chamber: derived elements {report.inverted} are inverted")
    return doc


four_chamber.__signature__ = inspect.signature(four_chamber_control).replace(  # type: ignore[attr-defined]
    return_annotation=MeshDocument
)
