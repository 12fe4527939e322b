"""A fitting target: named triangle surfaces (an endocardium per chamber, the epicardium).

What :func:`shared.modelling.surface_fit.fit_to_surfaces` fits a control mesh to, and what
``hermite-heart info --against TARGET`` measures a mesh against. Each surface is named after the
mesh face set it belongs to (``lv_endocardium``, ``rv_endocardium``, ``epicardium``, ...), so a
target pairs with any mesh that has those face sets. Stored as a document (``.npz`` or ``.json``
through :mod:`shared.documents.document_files`) with its provenance in ``metadata`` (source, licence,
scale and the reference it was scaled to).

:func:`surface_distances` is the figure of merit: for every surface the RMS and max distance
(mm) from the mesh's derived Hermite surface (an n×n grid of points per face) to the target's
triangles, and the reverse (target vertices to the mesh's tessellated surface), so that a mesh
covering only part of its target does not look like a good fit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..documents.mesh_document import MeshDocument
from ..documents.validation import check_header
from ..numerics.geometry import at_points
from ..numerics.tessellation import tessellate
from ..numerics.topology import face_xi
from .surface_projection import project_to_mesh

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

TARGET_FORMAT = "hermite-heart-surface-target"
TARGET_VERSIONS = (1,)


@dataclass(frozen=True)
class SurfaceTarget:
    """Named triangle surfaces.

    Attributes
    ----------
    vertices : dict of str -> (V, 3) float
        Vertex positions (mm) of each surface.
    triangles : dict of str -> (T, 3) int
        Vertex indices of each surface's triangles.
    metadata : dict
        Provenance: ``source``, ``licence``, ``scale_mm``, ``reference``, volumes, ...
    """

    vertices: dict[str, FloatArray]
    triangles: dict[str, IntArray]
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return sorted(self.vertices)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": TARGET_FORMAT,
            "version": 1,
            "vertices": {k: np.asarray(v, dtype=np.float64) for k, v in self.vertices.items()},
            "triangles": {k: np.asarray(t, dtype=np.int64) for k, t in self.triangles.items()},
            "metadata": dict(self.metadata),
        }

    @classmethod
    def from_dict(cls, data: Any) -> SurfaceTarget:
        if not isinstance(data, dict):
            raise DocumentError("$", "a surface target must be an object")
        check_header(data, TARGET_FORMAT, TARGET_VERSIONS)
        V, T = data.get("vertices"), data.get("triangles")
        if not isinstance(V, dict) or not isinstance(T, dict) or not V:
            raise DocumentError("vertices", "expected a non-empty mapping of surface name -> (V, 3) array")
        if set(V) != set(T):
            raise DocumentError("triangles", f"names {sorted(T)} differ from the vertices' {sorted(V)}")
        verts, tris = {}, {}
        for name in V:
            v = np.asarray(V[name], dtype=np.float64)
            t = np.asarray(T[name])
            if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3 or not np.all(np.isfinite(v)):
                raise DocumentError(f"vertices.{name}", f"expected finite (V >= 3, 3) values, got {v.shape}")
            if t.ndim != 2 or t.shape[1] != 3 or t.shape[0] == 0 or not np.issubdtype(t.dtype, np.integer):
                raise DocumentError(
                    f"triangles.{name}", f"expected a non-empty (T, 3) int array, got {t.shape}"
                )
            if t.min() < 0 or t.max() >= v.shape[0]:
                raise DocumentError(f"triangles.{name}", f"vertex index out of range [0, {v.shape[0]})")
            verts[name], tris[name] = v, t.astype(np.int64)
        meta = data.get("metadata", {})
        if not isinstance(meta, dict):
            raise DocumentError("metadata", "expected an object")
        return cls(vertices=verts, triangles=tris, metadata=meta)


def face_grid_points(mesh: MeshDocument, faces: IntArray, n: int = 6) -> FloatArray:
    """Points (k n², 3) of the Hermite surface: an n×n grid of cell centres on each face."""
    g = (np.arange(n) + 0.5) / n
    s, t = np.meshgrid(g, g, indexing="ij")
    st = np.stack([s.ravel(), t.ravel()], axis=1)
    el = np.repeat(faces[:, 0], st.shape[0])
    xi = np.vstack([face_xi(int(lf), st) for lf in faces[:, 1]])
    pts, _ = at_points(mesh.element_values(), el, xi)
    return pts


def _polygon_triangles(polygons: IntArray) -> IntArray:
    """Quads (…, 4) and triangles (-1 last) of a tessellation as (T, 3) triangles."""
    quad = polygons[:, 3] >= 0
    return np.vstack([polygons[~quad, :3], polygons[quad][:, [0, 1, 2]], polygons[quad][:, [0, 2, 3]]])


def surface_distances(
    mesh: MeshDocument, target: SurfaceTarget, samples: int = 6, names: list[str] | None = None
) -> dict[str, dict[str, float]]:
    """Distances (mm) between a mesh's face sets and the target surfaces of the same names.

    Parameters
    ----------
    mesh : MeshDocument
        Needs a face set of every name compared.
    target : SurfaceTarget
    samples : int
        Points per face and direction on the mesh side (``samples``² per face).
    names : list of str, optional
        Surfaces to compare (default: every target surface).

    Returns
    -------
    dict
        name -> ``{"rms", "max"}`` (mesh surface to target) and ``{"rms_back", "max_back"}``
        (target vertices to the mesh surface, tessellated 8×8 per face) in mm, and ``"points"``.
    """
    names = target.names if names is None else names
    out: dict[str, dict[str, float]] = {}
    X = mesh.element_values()
    for name in names:
        if name not in target.vertices:
            raise DocumentError("against", f"the target has no surface {name!r}; it has {target.names}")
        if name not in mesh.face_sets:
            raise DocumentError(
                "against", f"the mesh has no face set {name!r} for the target surface of that name"
            )
        faces = mesh.face_sets[name]
        pts = face_grid_points(mesh, faces, samples)
        _, d = project_to_mesh(pts, target.vertices[name], target.triangles[name])
        tess = tessellate(X, mesh.elements, faces, 8)
        tv, _ = at_points(X, tess.element, tess.xi)
        _, back = project_to_mesh(target.vertices[name], tv, _polygon_triangles(tess.polygons))
        out[name] = {
            "rms": float(np.sqrt(np.mean(d**2))),
            "max": float(d.max()),
            "rms_back": float(np.sqrt(np.mean(back**2))),
            "max_back": float(back.max()),
            "points": int(pts.shape[0]),
        }
    return out
