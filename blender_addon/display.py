"""The smooth preview: the tessellated Hermite surface of a heart-mesh document as a mesh object.

The vertices are fixed (element, xi) samples (:func:`shared.numerics.tessellation.tessellate`), so every
state of the same mesh is drawn on the same vertices and can become a shape key
(:mod:`.playback`; ``../shared/docs/ecosystem.md`` §(c) "Cubic-Hermite note"). The object keeps
its document and resolution, so the samples are rebuilt exactly after a save/reload.
"""

from __future__ import annotations

import bpy
import numpy as np

from . import document_blob
from .mesh_bridge import DOCUMENT_PROP, KIND_PROP
from .shared.documents.mesh_document import MeshDocument
from .shared.numerics.tessellation import Tessellation, tessellate
from .state_sampler import StateSampler

RESOLUTION_PROP = "hermite_resolution"
SOURCE_PROP = "hermite_source"  # name of the object the preview was derived from


def tessellation_of(doc: MeshDocument, resolution: int) -> Tessellation:
    """All exterior faces of the reference geometry, ``resolution`` samples per face edge."""
    return tessellate(doc.element_values(), doc.elements, resolution=resolution)


def _polygon_lists(tess: Tessellation) -> list[list[int]]:
    polys = tess.polygons
    quads = polys[:, 3] >= 0
    return [row if q else row[:3] for row, q in zip(polys.tolist(), quads.tolist(), strict=True)]


def preview_object(
    doc: MeshDocument,
    name: str,
    resolution: int = 4,
    source: str = "",
    collection: bpy.types.Collection | None = None,
) -> bpy.types.Object:
    """Create or replace the preview object ``name`` for ``doc`` (its reference geometry)."""
    tess = tessellation_of(doc, resolution)
    positions = tess.positions(doc.element_values())
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(positions.tolist(), [], _polygon_lists(tess))
    mesh.update()
    mesh.shade_smooth()
    el = mesh.attributes.new("hermite_element", "INT", "POINT")
    el.data.foreach_set("value", tess.element.astype(np.int32))
    xi = mesh.attributes.new("hermite_xi", "FLOAT_VECTOR", "POINT")
    xi.data.foreach_set("vector", tess.xi.astype(np.float32).reshape(-1))
    obj = bpy.data.objects.get(name)
    if obj is None or obj.type != "MESH":
        obj = bpy.data.objects.new(name, mesh)
        (collection or bpy.context.scene.collection).objects.link(obj)
    else:
        old = obj.data
        obj.shape_key_clear()
        obj.data = mesh
        if old.users == 0:
            bpy.data.meshes.remove(old)
        mesh.name = name
    obj[DOCUMENT_PROP] = document_blob.encode(doc.to_dict())
    obj[KIND_PROP] = "preview"
    obj[RESOLUTION_PROP] = int(resolution)
    obj[SOURCE_PROP] = source
    return obj


def preview_document(obj: bpy.types.Object) -> MeshDocument:
    """The heart-mesh document a preview object shows."""
    if obj.get(KIND_PROP) != "preview":
        raise ValueError(f"object {obj.name!r} is not a Hermite Heart preview")
    return MeshDocument.from_dict(document_blob.decode(obj[DOCUMENT_PROP]))


def sampler_of(obj: bpy.types.Object) -> StateSampler:
    """The parameters→vertices map of a preview object, rebuilt from its document and resolution."""
    doc = preview_document(obj)
    tess = tessellation_of(doc, int(obj[RESOLUTION_PROP]))
    if tess.n_vertices != len(obj.data.vertices):
        raise ValueError(
            f"preview {obj.name!r} has {len(obj.data.vertices)} vertices but its document "
            f"tessellates to {tess.n_vertices}; rebuild the preview"
        )
    return StateSampler.build(doc.element_map, tess.element, tess.xi)
