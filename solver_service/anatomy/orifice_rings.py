"""A target surface's open rims as rings, and the four-chamber target's orifices named.

The sizes and places that a four-chamber layout's rounded rings must have
(:mod:`.four_chamber_fit` puts its start on them, ``tools/four_chamber_error_map.py`` compares
a fit's orifices with them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from shared.modelling.surface_target import SurfaceTarget

FloatArray = NDArray[np.float64]
VEINS = ("pv_1", "pv_2", "pv_3", "pv_4")


@dataclass(frozen=True)
class Ring:
    """An open rim of a target surface, as a ring.

    Attributes
    ----------
    centre : (3,) float
        Mean of the rim's vertices (mm).
    radius : float
        Their mean distance from the centre (mm).
    normal : (3,) float
        Unit normal of their least-squares plane (sign arbitrary).
    points : (n, 3) float
        The rim's vertices (mm).
    """

    centre: FloatArray
    radius: float
    normal: FloatArray
    points: FloatArray


def rim_loops(triangles: NDArray[np.int64]) -> list[NDArray[np.int64]]:
    """The vertex ids of each open rim of a triangle surface: edges used by one triangle, grouped
    into connected loops."""
    T = np.asarray(triangles, dtype=np.int64)
    e = np.sort(np.vstack([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    edges = uniq[counts == 1]
    adjacency: dict[int, list[int]] = {}
    for a, b in edges.tolist():
        adjacency.setdefault(a, []).append(b)
        adjacency.setdefault(b, []).append(a)
    seen: set[int] = set()
    loops = []
    for start in sorted(adjacency):
        if start in seen:
            continue
        stack, comp = [start], []
        while stack:
            v = stack.pop()
            if v in seen:
                continue
            seen.add(v)
            comp.append(v)
            stack.extend(adjacency[v])
        loops.append(np.array(sorted(comp), dtype=np.int64))
    return loops


def ring_of(points: FloatArray) -> Ring:
    """The ring (centre, mean radius, least-squares plane normal) of rim vertices ``points`` (n, 3)."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c)
    return Ring(c, float(np.linalg.norm(points - c, axis=1).mean()), vt[2], points)


def orifice_rings(target: SurfaceTarget) -> dict[str, Ring]:
    """The target's orifices, named: on the LV endocardium the larger rim is the mitral ring and
    the other the aortic; on the RV the larger the tricuspid and the other the pulmonary; the RA's
    rims other than the tricuspid (radius under 15 mm) are the venae cavae, the higher (z) the
    SVC; the LA's four such rims are the pulmonary veins ``pv_1..4``, numbered by angle round the
    LA's centroid seen from above (from the +x axis, anticlockwise). Raises ValueError when a
    surface does not have the rims this needs."""

    def rings(name: str) -> list[Ring]:
        V, T = target.vertices[name], target.triangles[name]
        return [ring_of(V[loop]) for loop in rim_loops(T)]

    out: dict[str, Ring] = {}
    for surface, big, small in (
        ("lv_endocardium", "mitral", "aortic"),
        ("rv_endocardium", "tricuspid", "pulmonary"),
    ):
        r = sorted(rings(surface), key=lambda q: -q.radius)
        if len(r) != 2:
            raise ValueError(f"target {surface}: expected 2 rims (valve rings), found {len(r)}")
        out[big], out[small] = r
    ra = sorted((q for q in rings("ra_endocardium") if q.radius < 15.0), key=lambda q: -q.centre[2])
    if len(ra) != 2:
        raise ValueError(f"target ra_endocardium: expected 2 caval rims, found {len(ra)}")
    out["svc"], out["ivc"] = ra
    la = [q for q in rings("la_endocardium") if q.radius < 15.0]
    if len(la) != 4:
        raise ValueError(f"target la_endocardium: expected 4 pulmonary-vein rims, found {len(la)}")
    c = target.vertices["la_endocardium"].mean(axis=0)
    la.sort(key=lambda q: np.mod(np.arctan2(q.centre[1] - c[1], q.centre[0] - c[0]), 2 * np.pi))
    out.update(zip(VEINS, la, strict=True))
    return out
