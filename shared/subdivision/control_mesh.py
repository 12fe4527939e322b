"""The control-mesh document: the linear hex (or quad) cage the user edits.

Format ``hermite-heart-control-mesh``, version 1. Like the heart-mesh document
(:mod:`shared.documents.mesh_document`), :meth:`ControlMesh.to_dict` feeds the JSON and NPZ encodings of
:mod:`shared.documents.document_files`, and :meth:`ControlMesh.from_dict` checks format and version first,
then every field, raising :class:`~shared.documents.errors.DocumentError` with the field path.

========================  =====================  ==========================================
field                     type / shape           meaning
========================  =====================  ==========================================
``nodes``                 float (N, 3)           control node positions (mm)
``hexes``                 int (E, 8)             hexahedra, xi1-fastest local order (as the
                                                 heart-mesh ``elements``); or empty
``quads``                 int (F, 4)             quads of a bicubic surface mesh, tensor
                                                 order (c00, c10, c01, c11); or empty
``crease_edges``          int (k, 2)             user-tagged C0 edges (must be mesh edges)
``corner_nodes``          int (k,)               user-tagged breakpoints (valve commissures)
``node_sets``             {name: int (k,)}       carried to the derived mesh
``face_sets``             {name: int (k, 2)}     (hex, local face ``2 axis + side``) pairs
``element_sets``          {name: int (k,)}       regions
``cavities``              {name: face set}       as in the heart-mesh document
``metadata``              dict                   provenance only
========================  =====================  ==========================================

Exactly one of ``hexes`` and ``quads`` is non-empty. The derived Hermite mesh has the same
nodes and elements, so every set keeps its meaning unchanged.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..documents.mesh_document import (
    MeshDocument,
    check_header,
    check_range,
    float_array,
    hash_into,
    int_array,
    named_mapping,
    parse_metadata,
    parse_sets,
    require_mapping,
)

CONTROL_FORMAT = "hermite-heart-control-mesh"
CONTROL_VERSIONS = (1,)

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ControlMesh:
    """A control mesh with its tags and sets; see the module docstring."""

    nodes: FloatArray
    hexes: IntArray = field(default_factory=lambda: np.zeros((0, 8), dtype=np.int64))
    quads: IntArray = field(default_factory=lambda: np.zeros((0, 4), dtype=np.int64))
    crease_edges: IntArray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    corner_nodes: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    node_sets: dict[str, IntArray] = field(default_factory=dict)
    face_sets: dict[str, IntArray] = field(default_factory=dict)
    element_sets: dict[str, IntArray] = field(default_factory=dict)
    cavities: dict[str, str] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def dim(self) -> int:
        """3 for a hex mesh, 2 for a quad surface."""
        return 3 if self.hexes.shape[0] else 2

    @property
    def cells(self) -> IntArray:
        return self.hexes if self.dim == 3 else self.quads

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def n_elements(self) -> int:
        return int(self.cells.shape[0])

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": CONTROL_FORMAT,
            "version": CONTROL_VERSIONS[-1],
            "units": {"length": "mm"},
            "nodes": self.nodes,
            "hexes": self.hexes,
            "quads": self.quads,
            "crease_edges": self.crease_edges,
            "corner_nodes": self.corner_nodes,
            "node_sets": dict(self.node_sets),
            "face_sets": dict(self.face_sets),
            "element_sets": dict(self.element_sets),
            "cavities": dict(self.cavities),
            "metadata": dict(self.metadata),
        }

    @classmethod
    def from_dict(cls, data: Any) -> ControlMesh:
        return _parse(data)

    def validated(self) -> ControlMesh:
        """Re-check a mesh built in code exactly as a file would be checked."""
        return _parse(self.to_dict())

    def digest(self) -> str:
        """SHA-256 of the content (metadata excluded)."""
        h = hashlib.sha256()
        d = self.to_dict()
        d.pop("metadata")
        hash_into(h, d)
        return h.hexdigest()


def _cells(d: dict[str, Any], key: str, width: int) -> IntArray:
    if key not in d:
        return np.zeros((0, width), dtype=np.int64)
    arr = np.asarray(d[key])
    if arr.size == 0:
        return np.zeros((0, width), dtype=np.int64)
    return int_array(arr, key, 2, width)


def _parse(data: Any) -> ControlMesh:
    d = require_mapping(data, "")
    check_header(d, CONTROL_FORMAT, CONTROL_VERSIONS)
    units = d.get("units", {"length": "mm"})
    if not isinstance(units, dict) or units.get("length") != "mm":
        raise DocumentError("units.length", f"only 'mm' is supported, got {units!r}")
    if "nodes" not in d:
        raise DocumentError("nodes", "missing required field")
    nodes = float_array(d["nodes"], "nodes", (None, 3))
    n = nodes.shape[0]
    if n == 0:
        raise DocumentError("nodes", "the control mesh has no nodes")
    hexes, quads = _cells(d, "hexes", 8), _cells(d, "quads", 4)
    if (hexes.shape[0] > 0) == (quads.shape[0] > 0):
        raise DocumentError("hexes", "exactly one of 'hexes' and 'quads' must be non-empty")
    key = "hexes" if hexes.shape[0] else "quads"
    cells = hexes if hexes.shape[0] else quads
    check_range(cells, key, n, "node")
    srt = np.sort(cells, axis=1)
    dup = np.flatnonzero(np.any(np.diff(srt, axis=1) == 0, axis=1))
    if dup.size:
        raise DocumentError(
            f"{key}[{int(dup[0])}]", "repeats a node (collapsed elements cannot be control cells)"
        )
    used = np.bincount(cells.reshape(-1), minlength=n)
    if np.any(used == 0):
        raise DocumentError("nodes", f"node {int(np.flatnonzero(used == 0)[0])} belongs to no element")

    creases = _cells(d, "crease_edges", 2)
    check_range(creases, "crease_edges", n, "node")
    if creases.shape[0]:
        from .classify import element_lines
        from .keys import lookup_rows, sorted_rows

        hit = lookup_rows(element_lines(cells, n).edges, sorted_rows(creases))
        if np.any(hit < 0):
            bad = int(np.flatnonzero(hit < 0)[0])
            raise DocumentError(f"crease_edges[{bad}]", "is not an edge of the mesh")
    corners = np.asarray(d.get("corner_nodes", np.zeros(0, dtype=np.int64)))
    corners = int_array(corners if corners.size else np.zeros(0, np.int64), "corner_nodes", 1)
    check_range(corners, "corner_nodes", n, "node")

    face_set_names = list(named_mapping(d, "face_sets"))
    if key == "quads" and face_set_names:
        raise DocumentError(f"face_sets.{face_set_names[0]}", "face sets need a hex mesh")
    node_sets, face_sets, element_sets, cavities = parse_sets(d, n, cells.shape[0])
    metadata = parse_metadata(d)
    return ControlMesh(
        nodes=nodes,
        hexes=hexes,
        quads=quads,
        crease_edges=creases,
        corner_nodes=corners,
        node_sets=node_sets,
        face_sets=face_sets,
        element_sets=element_sets,
        cavities=cavities,
        metadata=dict(metadata),
    )


def control_mesh_from_heart_mesh(doc: MeshDocument, *, pole_caps: bool = True) -> ControlMesh:
    """The control mesh of a heart-mesh document: its nodes (positions) and hexes, with its sets.

    A mesh with collapsed elements (a pole, like the LV template's apex) cannot be a control
    mesh as it stands; with ``pole_caps`` each closed fan of collapsed elements is replaced by a
    grid cap (:mod:`.poles`), whose new nodes are placed on the mesh's own Hermite geometry.
    """
    from .poles import cap_poles

    nodes = doc.node_positions
    hexes = doc.elements
    meta: dict[str, Any] = {
        "generator": "hermite-heart control_mesh_from_heart_mesh",
        "source_digest": doc.digest(),
    }
    if "template" in doc.metadata:
        meta["template"] = doc.metadata["template"]
    collapsed = np.any(np.diff(np.sort(hexes, axis=1), axis=1) == 0, axis=1)
    node_sets, face_sets, element_sets = dict(doc.node_sets), dict(doc.face_sets), dict(doc.element_sets)
    if np.any(collapsed):
        if not pole_caps:
            raise DocumentError("elements", "the mesh has collapsed elements; use pole_caps=True")
        nodes, hexes, node_sets, face_sets, element_sets = cap_poles(doc)
        meta["pole_caps"] = True
    return ControlMesh(
        nodes=nodes,
        hexes=hexes,
        node_sets=node_sets,
        face_sets=face_sets,
        element_sets=element_sets,
        cavities=dict(doc.cavities),
        metadata=meta,
    ).validated()
