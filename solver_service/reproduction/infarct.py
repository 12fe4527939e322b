"""The acute infarct region: a contiguous anterior-apical patch of the LV wall (physiology.md §2.6).

The region is grown from a seed element by face adjacency (two hexes sharing at least three
distinct nodes, so a collapsed apex face counts too), always adding the frontier element whose
centre is nearest the seed's (a compact patch), inside the LV element set, until its volume —
the integral of det(dx/dξ) over its elements, 4x4x4 Gauss points — reaches the target fraction of
the LV wall volume. The last element is kept only if that brings the fraction closer to the
target, so on a coarse mesh the fraction is the nearest achievable, and it is reported.

Seed: the most apical element of ``apical_anterior`` if the mesh has that set (the
biventricular/four-chamber templates, AHA-like regions), else the LV element maximising
``y − z`` of its centre relative to the LV's extent (templates: z apex → base, y anterior).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from shared.errors import DocumentError
from shared.geometry import element_volumes
from shared.mesh_document import MeshDocument

TARGET_FRACTION = 0.15  # of the LV wall volume (Jafari 2019, physiology.md §2.6)


@dataclass(frozen=True)
class InfarctRegion:
    """The grown region: ``elements`` (sorted), its volume fraction of ``wall_set`` and volumes (mm^3)."""

    elements: NDArray[np.int64]
    fraction: float
    volume_mm3: float
    wall_volume_mm3: float
    seed: int
    wall_set: str

    def to_dict(self) -> dict:
        return {
            "elements": self.elements.tolist(),
            "fraction": self.fraction,
            "volume_mm3": self.volume_mm3,
            "wall_volume_mm3": self.wall_volume_mm3,
            "seed": self.seed,
            "wall_set": self.wall_set,
        }


def face_neighbours(elements: NDArray[np.int64]) -> list[set[int]]:
    """Face-adjacent elements of each hex (shared distinct nodes >= 3), list of sets."""
    by_node: dict[int, list[int]] = {}
    for e, nodes in enumerate(elements):
        for n in set(nodes.tolist()):
            by_node.setdefault(n, []).append(e)
    out: list[set[int]] = []
    for e, nodes in enumerate(elements):
        count: dict[int, int] = {}
        for n in set(nodes.tolist()):
            for f in by_node[n]:
                if f != e:
                    count[f] = count.get(f, 0) + 1
        out.append({f for f, c in count.items() if c >= 3})
    return out


def element_centres(mesh: MeshDocument) -> NDArray[np.float64]:
    """Mean of each element's eight corner positions (mm), shape (E, 3).

    Element values are 8 local nodes x 8 (value, 7 derivatives), so value k*8 is corner k.
    """
    X = mesh.element_values()
    return X.reshape(X.shape[0], 8, 8, 3)[:, :, 0, :].mean(axis=1)


def default_seed(mesh: MeshDocument, wall_set: str = "LV") -> int:
    """Apical-anterior seed element (see the module docstring)."""
    centre = element_centres(mesh)
    if "apical_anterior" in mesh.element_sets and mesh.element_sets["apical_anterior"].size:
        cand = mesh.element_sets["apical_anterior"]
        return int(cand[np.argmin(centre[cand, 2])])
    lv = mesh.element_sets[wall_set]
    c = centre[lv]
    span = np.maximum(c.max(axis=0) - c.min(axis=0), 1e-12)
    rel = (c - c.min(axis=0)) / span
    return int(lv[np.argmax(rel[:, 1] - rel[:, 2])])


def grow_infarct(
    mesh: MeshDocument,
    fraction: float = TARGET_FRACTION,
    *,
    seed: int | None = None,
    wall_set: str = "LV",
) -> InfarctRegion:
    """Grow the infarct element set (see the module docstring).

    Parameters
    ----------
    mesh : MeshDocument
        Needs the element set ``wall_set`` (the LV wall, septum included).
    fraction : float
        Target volume fraction of the LV wall, in (0, 1).
    seed : int, optional
        Seed element (must be in ``wall_set``); default :func:`default_seed`.
    """
    if not 0.0 < fraction < 1.0:
        raise DocumentError("infarct.fraction", f"must lie in (0, 1), got {fraction!r}")
    if wall_set not in mesh.element_sets:
        raise DocumentError(
            "infarct.wall_set", f"unknown element set {wall_set!r}; the mesh has {sorted(mesh.element_sets)}"
        )
    lv = set(mesh.element_sets[wall_set].tolist())
    if seed is None:
        seed = default_seed(mesh, wall_set)
    if seed not in lv:
        raise DocumentError("infarct.seed", f"element {seed} is not in the element set {wall_set!r}")
    X = mesh.element_values()
    vol = element_volumes(X)
    wall = float(vol[sorted(lv)].sum())
    centre = element_centres(mesh)
    nbr = face_neighbours(mesh.elements)
    region = [seed]
    inside = {seed}
    acc = float(vol[seed])
    while acc / wall < fraction:
        frontier = {f for e in region for f in nbr[e] if f in lv and f not in inside}
        if not frontier:
            break
        nxt = min(frontier, key=lambda f: (float(np.linalg.norm(centre[f] - centre[seed])), f))
        new = acc + float(vol[nxt])
        if abs(new / wall - fraction) > abs(acc / wall - fraction):
            break  # adding it overshoots by more than we fall short: the nearest fraction is reached
        region.append(nxt)
        inside.add(nxt)
        acc = new
    els = np.array(sorted(region), dtype=np.int64)
    return InfarctRegion(els, acc / wall, acc, wall, int(seed), wall_set)
