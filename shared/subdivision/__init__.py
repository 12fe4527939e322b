"""Control mesh → cubic-Hermite mesh by Li–Kobbelt (Li–Ma–Bao) interpolatory subdivision.

``../shared/docs/hermite-subdivision.md`` §2–§5. The public entry points:

* :class:`ControlMesh` — the versioned control-mesh document (``hermite-heart-control-mesh`` v1);
  :func:`control_mesh_from_heart_mesh` makes one (and :func:`shared.templates.template_control_mesh`
  one of a built-in template);
* :func:`derive` — hex control mesh → (:class:`~shared.documents.mesh_document.MeshDocument`,
  :class:`QualityReport`); :func:`derive_surface` does the same for a quad surface;
* :func:`subdivide` / :func:`subdivided_control_mesh` — any number of levels, for inspection.

Hex meshes are refined by the layered scheme V2 where the whole mesh has transmural columns,
else by the hybrid scheme (:mod:`.blocks` finds the layered sub-blocks, :mod:`.hybrid` refines
them by V2 and the junctions by V1), else by V1; V1 points are regularised before the fit
(:mod:`.regularise`). The zinc/cmgui EX exchange format is :mod:`shared.formats.ex_format`.

Numpy only (it runs inside Blender); every kernel is vectorised over the mesh.
"""

from .control_mesh import (
    CONTROL_FORMAT,
    ControlMesh,
    control_mesh_from_heart_mesh,
)
from .derive import derive, derive_hermite, derive_surface, quality_report
from .hermite_surface import HermiteSurface
from .quality import QualityReport
from .refine import Subdivision, subdivide, subdivided_control_mesh

__all__ = [
    "CONTROL_FORMAT",
    "ControlMesh",
    "HermiteSurface",
    "QualityReport",
    "Subdivision",
    "control_mesh_from_heart_mesh",
    "derive",
    "derive_hermite",
    "derive_surface",
    "quality_report",
    "subdivide",
    "subdivided_control_mesh",
]
