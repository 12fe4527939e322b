"""Thick spherical shell (full, or one octant with symmetry planes) for exact inflation tests.

``x = r(t) sin(theta) cos(v), y = r(t) sin(theta) sin(v), z = r(t) cos(theta)`` with
``r(t) = A + (B - A) t``. The full shell has collapsed poles at theta = 0 and pi; the
octant (x, y, z >= 0) one at theta = 0 and symmetry face sets ``x0``, ``y0``, ``z0``
(``../shared/docs/verification-benchmarks.md`` §6).
"""

from __future__ import annotations

import numpy as np

from ..documents.mesh_document import MeshDocument
from ..numerics import jets
from .assemble import document_from_parametric, grid_faces
from .parametric import build_parametric_mesh


def sphere_shell(
    inner: float = 7.0,
    outer: float = 10.0,
    circumferential: int = 8,
    meridional: int = 4,
    transmural: int = 1,
    octant: bool = False,
) -> MeshDocument:
    """Build a thick spherical shell.

    Parameters
    ----------
    inner, outer : float
        Radii A < B (mm).
    circumferential, meridional, transmural : int
        Element counts along v, theta and r.
    octant : bool
        Mesh only x, y, z >= 0 (v in [0, pi/2], theta in [0, pi/2]).

    Returns
    -------
    MeshDocument
        Face sets ``inner``, ``outer`` (and ``x0``, ``y0``, ``z0`` for the octant); cavity
        ``inner`` (bounded by ``inner``; for the octant it is the cavity octant closed by a
        cone to the rim centroid, not the full cavity).
    """
    if not 0 < inner < outer:
        raise ValueError(f"need 0 < inner < outer, got {inner}, {outer}")
    A, B = float(inner), float(outer)

    def mapping(v: jets.Jet, eta: jets.Jet, t: jets.Jet) -> tuple[jets.Jet, jets.Jet, jets.Jet]:
        r = A + (B - A) * t
        theta = (np.pi / 2 if octant else np.pi) * eta
        st = jets.sin(theta)
        # theta grows from the north pole and v counter-clockwise: (v, theta, r) is
        # left-handed, so v runs clockwise here.
        return r * st * jets.cos(v), -(r * st * jets.sin(v)), r * jets.cos(theta)

    if octant:
        v = np.linspace(-np.pi / 2, 0.0, circumferential + 1)  # -v in [0, pi/2]
    else:
        v = np.linspace(-np.pi, np.pi, circumferential + 1)
    eta = np.linspace(0.0, 1.0, meridional + 1)
    t = np.linspace(0.0, 1.0, transmural + 1)
    pm = build_parametric_mesh(mapping, v, eta, t, periodic_v=not octant, collapse=(True, not octant))
    face_sets = {"inner": grid_faces(pm, 2, 0, 0), "outer": grid_faces(pm, 2, transmural - 1, 1)}
    g = pm.node_grid
    node_sets = {
        "inner": np.unique(g[:, :, 0]),
        "outer": np.unique(g[:, :, -1]),
        "north_pole": np.unique(g[:, 0, :]),
    }
    if octant:
        # v = -pi/2 is the plane x = 0; v = 0 is y = 0; theta = pi/2 is z = 0.
        face_sets["x0"] = grid_faces(pm, 0, 0, 0)
        face_sets["y0"] = grid_faces(pm, 0, circumferential - 1, 1)
        face_sets["z0"] = grid_faces(pm, 1, meridional - 1, 1)
        node_sets["x0"] = np.unique(g[0])
        node_sets["y0"] = np.unique(g[-1])
        node_sets["z0"] = np.unique(g[:, -1, :])
    else:
        node_sets["south_pole"] = np.unique(g[:, -1, :])
    return document_from_parametric(
        pm,
        node_sets=node_sets,
        face_sets=face_sets,
        element_sets={"wall": np.arange(pm.elements.shape[0])},
        cavities={"inner": "inner"},
        metadata={
            "generator": "hermite-heart template sphere-shell",
            "template": {
                "name": "sphere-shell",
                "inner": A,
                "outer": B,
                "circumferential": circumferential,
                "meridional": meridional,
                "transmural": transmural,
                "octant": octant,
            },
        },
    )
