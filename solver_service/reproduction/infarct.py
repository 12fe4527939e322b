"""The acute infarct region: a contiguous anterior-apical patch of the LV wall (physiology.md §2.6).

The region is grown from a seed element by face adjacency (two hexes sharing at least three
distinct nodes, so a collapsed apex face counts too), always adding the frontier element whose
centre is nearest the seed's (a compact patch), inside the LV element set, until its volume —
the integral of det(dx/dξ) over its elements, 4x4x4 Gauss points — reaches the target fraction of
the LV wall volume. The last element is kept only if that brings the fraction closer to the
target, so on a coarse mesh the fraction is the nearest achievable, and it is reported.

Seed (:data:`SEEDS`): ``apical-anterior`` (the default) is the most apical element of
``apical_anterior`` if the mesh has that set (the biventricular/four-chamber templates, AHA-like
regions), else the LV element maximising ``y − z`` of its centre relative to the LV's extent
(templates: z apex → base, y anterior). ``anterior-groove`` is the most apical ``apical_anterior``
element that shares a face with the ``septum`` set: the anterior interventricular groove, where
the LAD runs, so the patch takes in the anterior septum (3 septal elements instead of 1 on the
coarse biventricular mesh; docs/records/reproduction-record.md, 2026-12-15 fourth session).

A region can also be given as an element set of the mesh (marked in the add-on, or by hand):
:func:`region_of_set` measures it the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from shared.documents.errors import DocumentError
from shared.documents.mesh_document import MeshDocument
from shared.numerics.geometry import element_volumes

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


def groove_seed(mesh: MeshDocument, wall_set: str = "LV") -> int:
    """Anterior-interventricular-groove seed (see the module docstring); needs the sets
    ``apical_anterior`` and ``septum`` (DocumentError naming the missing one)."""
    for name in ("apical_anterior", "septum"):
        if name not in mesh.element_sets or not mesh.element_sets[name].size:
            raise DocumentError(
                "infarct.seed", f"the anterior-groove seed needs the element set {name!r}; the mesh has none"
            )
    centre = element_centres(mesh)
    nbr = face_neighbours(mesh.elements)
    septum = set(mesh.element_sets["septum"].tolist())
    lv = set(mesh.element_sets[wall_set].tolist())
    cand = [int(e) for e in mesh.element_sets["apical_anterior"] if nbr[int(e)] & septum and int(e) in lv]
    if not cand:
        raise DocumentError("infarct.seed", "no apical_anterior element shares a face with the septum")
    return min(cand, key=lambda e: (float(centre[e, 2]), e))


SEEDS = {"apical-anterior": default_seed, "anterior-groove": groove_seed}


def _wall(mesh: MeshDocument, wall_set: str) -> tuple[set[int], NDArray[np.float64], float]:
    """(the ``wall_set`` elements, every element's volume (E,) mm³, the wall's volume mm³);
    DocumentError naming ``infarct.wall_set`` if the mesh has no such set."""
    if wall_set not in mesh.element_sets:
        raise DocumentError(
            "infarct.wall_set", f"unknown element set {wall_set!r}; the mesh has {sorted(mesh.element_sets)}"
        )
    lv = set(mesh.element_sets[wall_set].tolist())
    vol = element_volumes(mesh.element_values())
    return lv, vol, float(vol[sorted(lv)].sum())


def region_of_set(mesh: MeshDocument, name: str, wall_set: str = "LV") -> InfarctRegion:
    """An infarct given as the mesh's element set ``name``, measured like a grown one.

    The fraction is the integral of det(dx/dξ) over the set's elements (4x4x4 Gauss points) over
    the ``wall_set`` volume; every element must lie in ``wall_set`` (DocumentError naming the
    first that does not) and the set must not be empty. ``seed`` is its most apical element.
    """
    if name not in mesh.element_sets:
        raise DocumentError(
            "infarct_set", f"unknown element set {name!r}; the mesh has {sorted(mesh.element_sets)}"
        )
    lv, vol, wall = _wall(mesh, wall_set)
    els = np.array(sorted(set(mesh.element_sets[name].tolist())), dtype=np.int64)
    if els.size == 0:
        raise DocumentError("infarct_set", f"element set {name!r} is empty")
    outside = [int(e) for e in els if int(e) not in lv]
    if outside:
        raise DocumentError(
            "infarct_set",
            f"element {outside[0]} of set {name!r} is not in the {wall_set} wall "
            f"({len(outside)} of {els.size} elements outside)",
        )
    acc = float(vol[els].sum())
    centre = element_centres(mesh)
    return InfarctRegion(els, acc / wall, acc, wall, int(els[np.argmin(centre[els, 2])]), wall_set)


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
    lv, vol, wall = _wall(mesh, wall_set)
    if seed is None:
        seed = default_seed(mesh, wall_set)
    if seed not in lv:
        raise DocumentError("infarct.seed", f"element {seed} is not in the element set {wall_set!r}")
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
