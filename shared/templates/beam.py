"""Rectangular beam (Land et al. 2015 Problem 1: 10 x 1 x 1 mm) as tricubic-Hermite hexes."""

from __future__ import annotations

import numpy as np

from ..documents.mesh_document import MeshDocument
from ..numerics import jets
from .assemble import document_from_parametric, grid_faces
from .parametric import build_parametric_mesh


def graded_nodes(n: int, length: float, grading: float = 1.0) -> np.ndarray:
    """Node coordinates (n + 1,) on [0, length], power-graded towards 0: ``L (i / n)^grading``.

    ``grading`` 1 is uniform. Power ("radical") grading is the classical mesh for a corner
    singularity (Babuska et al.): element sizes grow from ``L n^-g`` at 0 to about ``g L / n``
    at the far end, so a clamped end is resolved without refining the whole beam. Element
    sizes enter the Hermite map through the element scale factors (``Delta p``,
    ``parametric.py``), so a graded grid stays affine-exact.
    """
    if not grading >= 1.0:
        raise ValueError(f"grading must be >= 1 (1 = uniform), got {grading!r}")
    return length * (np.arange(n + 1) / n) ** grading


def beam(
    length: float = 10.0,
    width: float = 1.0,
    height: float = 1.0,
    nx: int = 10,
    ny: int = 1,
    nz: int = 1,
    grading: float = 1.0,
) -> MeshDocument:
    """Box [0, length] x [0, width] x [0, height] (mm) with nx x ny x nz elements.

    Face sets ``x0``, ``x1``, ``y0``, ``y1``, ``z0``, ``z1`` (the planes x = 0, x = L, ...);
    node sets of the same names, plus ``tip`` (the node at (L, W/2, H) when ny is even).
    ``grading`` > 1 power-grades the x nodes towards x = 0 (:func:`graded_nodes`): the
    clamped end of the Land et al. (2015) Problem 1 beam carries a stress singularity
    that uniform meshes resolve only at a low algebraic rate (see the README, "Land problem
    1 convergence").
    """
    if min(nx, ny, nz) < 1 or min(length, width, height) <= 0:
        raise ValueError("need positive sizes and at least one element per direction")

    def mapping(p: jets.Jet, q: jets.Jet, r: jets.Jet) -> tuple[jets.Jet, jets.Jet, jets.Jet]:
        return p, q, r

    pm = build_parametric_mesh(
        mapping,
        graded_nodes(nx, length, grading),
        np.linspace(0, width, ny + 1),
        np.linspace(0, height, nz + 1),
        periodic_v=False,
    )
    counts = (nx, ny, nz)
    face_sets, node_sets = {}, {}
    g = pm.node_grid
    for axis, name in enumerate("xyz"):
        face_sets[f"{name}0"] = grid_faces(pm, axis, 0, 0)
        face_sets[f"{name}1"] = grid_faces(pm, axis, counts[axis] - 1, 1)
        node_sets[f"{name}0"] = np.unique(np.take(g, 0, axis=axis))
        node_sets[f"{name}1"] = np.unique(np.take(g, -1, axis=axis))
    if ny % 2 == 0:
        node_sets["tip"] = np.array([g[-1, ny // 2, -1]])
    return document_from_parametric(
        pm,
        node_sets=node_sets,
        face_sets=face_sets,
        element_sets={"beam": np.arange(pm.elements.shape[0])},
        cavities={},
        metadata={
            "generator": "hermite-heart template beam",
            "template": {
                "name": "beam",
                "length": length,
                "width": width,
                "height": height,
                "nx": nx,
                "ny": ny,
                "nz": nz,
                # only when graded, so a uniform beam's document (and digest) is as before
                **({"grading": grading} if grading != 1.0 else {}),
            },
        },
    )
