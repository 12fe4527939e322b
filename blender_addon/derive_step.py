"""Documents by kind: templates, validation, and the derive step (control mesh → heart mesh).

No bpy: objects are only read through their ID properties (mapping access), so this glue is
testable with plain pytest. The subdivision itself is ``shared.subdivision``
(``../shared/docs/hermite-subdivision.md`` §4.6).
"""

from __future__ import annotations

import time
from typing import Any

from . import document_blob
from .shared.documents.errors import DocumentError
from .shared.documents.mesh_document import FORMAT as MESH_FORMAT
from .shared.documents.mesh_document import MeshDocument
from .shared.subdivision.control_mesh import CONTROL_FORMAT, ControlMesh
from .shared.templates import TEMPLATES, template_control_mesh

DERIVED_PROP = "hermite_derived"


def validated(data: dict[str, Any]) -> dict[str, Any]:
    """Parse a heart-mesh or control-mesh mapping (raising DocumentError) and return its ``to_dict()``."""
    if data.get("format") == MESH_FORMAT:
        return MeshDocument.from_dict(data).to_dict()
    if data.get("format") == CONTROL_FORMAT:
        return ControlMesh.from_dict(data).to_dict()
    raise DocumentError(
        "format", f"expected {MESH_FORMAT!r} or {CONTROL_FORMAT!r}, got {data.get('format')!r}"
    )


def template_document(name: str, options: dict[str, Any]) -> dict[str, Any]:
    """A template's control mesh (apex poles capped by grid patches; hermite-subdivision.md §4.6)."""
    if name not in TEMPLATES:
        raise DocumentError("template", f"unknown template {name!r}; choose from {sorted(TEMPLATES)}")
    try:
        return template_control_mesh(name, **options).to_dict()
    except (TypeError, ValueError) as exc:
        if isinstance(exc, DocumentError):
            raise
        raise DocumentError("template", str(exc)) from None


DERIVED_FROM_PROP = "hermite_derived_from"  # digest of the control mesh the derived mesh came from


def derive(control_data: dict[str, Any], levels: int) -> tuple[MeshDocument, Any, float]:
    """Derive the Hermite mesh of a control mesh: (mesh, quality report, seconds)."""
    from .shared.subdivision.derive import derive as derive_mesh

    control = ControlMesh.from_dict(control_data)
    t0 = time.perf_counter()
    mesh, report = derive_mesh(control, levels=levels)
    return mesh, report, time.perf_counter() - t0


def quality_summary(report: Any, seconds: float) -> str:
    """One line per fact, '; '-separated, for the panel."""
    sj = report.min_scaled_jacobian
    return "; ".join(
        [
            f"{report.n_elements} elements, {report.n_extraordinary} extraordinary nodes, "
            f"{seconds * 1000:.0f} ms",
            f"min scaled Jacobian {float(sj.min()):.3f}",
            f"inverted {len(report.inverted)}, skewed {len(report.skewed)}",
            f"G1 max {report.g1_ordinary_max_deg:.2f} deg ordinary, "
            f"{report.g1_extraordinary_max_deg:.2f} deg extraordinary",
        ]
    )


def store_derived(obj: Any, control_data: dict[str, Any], mesh: MeshDocument) -> None:
    obj[DERIVED_PROP] = document_blob.encode(mesh.to_dict())
    obj[DERIVED_FROM_PROP] = ControlMesh.from_dict(control_data).digest()


def derived_document(obj: Any, current_control: dict[str, Any] | None = None) -> MeshDocument:
    """The heart-mesh document last derived onto a control-mesh object.

    With ``current_control`` (the object's control mesh as it is now), a derive made before the
    latest edit is refused rather than silently used.
    """
    name = getattr(obj, "name", "object")
    if DERIVED_PROP not in obj:
        raise DocumentError(name, "not derived yet: run Derive first")
    if current_control is not None and ControlMesh.from_dict(current_control).digest() != obj.get(
        DERIVED_FROM_PROP
    ):
        raise DocumentError(name, "the control mesh was edited after the last Derive: run Derive again")
    return MeshDocument.from_dict(document_blob.decode(obj[DERIVED_PROP]))
