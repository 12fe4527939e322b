"""The heart-mesh document: a versioned tricubic-Hermite hexahedral mesh.

Format ``hermite-heart-mesh``, version 1. One :meth:`MeshDocument.to_dict` feeds both
encodings (JSON and NPZ, :mod:`shared.documents.document_files`); :meth:`MeshDocument.from_dict`
validates before it builds anything: format and version first, then every field's type,
shape, dtype, index range and finiteness, raising :class:`~shared.documents.errors.DocumentError` with
the field path.

Fields (lengths in mm):

========================  =====================  ==========================================
field                     type / shape           meaning
========================  =====================  ==========================================
``n_nodes``               int                    number of global nodes
``parameters``            float (P, 3)           global nodal parameters (x, y, z)
``parameter_node``        int (P,)               node that owns each parameter
``parameter_label``       str (P,)               one of :data:`PARAMETER_LABELS`
``parameter_version``     int (P,)               version of a derivative (§1.4), 0 default
``elements``              int (E, 8)             global nodes, xi1-fastest local order
``map_rows/params/...``   (nnz,)                 :class:`~shared.numerics.local_to_global.ElementMap`
``node_sets``             {name: int (k,)}       e.g. ``base``, ``apex_endo``
``face_sets``             {name: int (k, 2)}     (element, local face) pairs
``element_sets``          {name: int (k,)}       regions: LV, RV, LA, RA, infarct
``cavities``              {name: face set}       cavity-bounding face sets, e.g. lv→endocardium
``node_fields``           {name: float (N, ...)} optional per-node data (fibre frames later)
``metadata``              dict                   provenance only, never read by the solver
========================  =====================  ==========================================

Labels ``x, d1, d2, d12, d3, d13, d23, d123`` are a node's value and derivatives with respect
to its arc-length directions s1..s3 (binary order, §1.2); ``g1, g2, g3`` are ensemble
derivatives at an extraordinary or collapsed node (§2.3). Labels are stored by name, so the
integer slot order stays an internal matter (§1.2 "convert only at I/O, by name").

Local faces are numbered ``2 * axis + side``: 0 xi1=0, 1 xi1=1, 2 xi2=0, 3 xi2=1, 4 xi3=0,
5 xi3=1 (:mod:`shared.numerics.topology`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..numerics.local_to_global import VALUES_PER_ELEMENT, ElementMap
from .errors import DocumentError
from .validation import (  # re-exported: other documents import them from here too
    FloatArray,
    IntArray,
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

FORMAT = "hermite-heart-mesh"
SUPPORTED_VERSIONS = (1,)
PARAMETER_LABELS = ("x", "d1", "d2", "d12", "d3", "d13", "d23", "d123", "g1", "g2", "g3")
LABEL_CODE = {name: i for i, name in enumerate(PARAMETER_LABELS)}


@dataclass(frozen=True)
class MeshDocument:
    """A tricubic-Hermite hexahedral mesh with its sets; see the module docstring."""

    n_nodes: int
    parameters: FloatArray
    parameter_node: IntArray
    parameter_label: IntArray  # codes into PARAMETER_LABELS
    parameter_version: IntArray
    elements: IntArray
    element_map: ElementMap
    node_sets: dict[str, IntArray] = field(default_factory=dict)
    face_sets: dict[str, IntArray] = field(default_factory=dict)
    element_sets: dict[str, IntArray] = field(default_factory=dict)
    cavities: dict[str, str] = field(default_factory=dict)
    node_fields: dict[str, FloatArray] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ derived views
    @property
    def n_elements(self) -> int:
        return int(self.elements.shape[0])

    @property
    def n_parameters(self) -> int:
        return int(self.parameters.shape[0])

    @property
    def position_parameter(self) -> IntArray:
        """Index of each node's position parameter, shape (N,)."""
        idx = np.flatnonzero(self.parameter_label == LABEL_CODE["x"])
        out = np.empty(self.n_nodes, dtype=np.int64)
        out[self.parameter_node[idx]] = idx
        return out

    @property
    def node_positions(self) -> FloatArray:
        """Node coordinates (mm), shape (N, 3)."""
        return self.parameters[self.position_parameter]

    @property
    def collapsed_nodes(self) -> IntArray:
        """Nodes that some element names at two or more of its corners (e.g. an apex), sorted."""
        el = np.sort(self.elements, axis=1)
        dup = el[:, 1:] == el[:, :-1]
        return np.unique(el[:, 1:][dup])

    @property
    def extraordinary_nodes(self) -> IntArray:
        """Extraordinary nodes: ensemble (g1..g3) derivatives, not collapsed; sorted."""
        ens = self.parameter_label >= LABEL_CODE["g1"]
        return np.setdiff1d(np.unique(self.parameter_node[ens]), self.collapsed_nodes)

    def element_values(self, parameters: FloatArray | None = None) -> FloatArray:
        """Element values (E, 64, 3) of ``parameters`` (default: the reference geometry)."""
        par = self.parameters if parameters is None else parameters
        return self.element_map.element_values(par, self.n_elements)

    def with_parameters(self, parameters: FloatArray) -> MeshDocument:
        """The same mesh with other global parameters (e.g. a deformed state)."""
        from dataclasses import replace

        par = np.asarray(parameters, dtype=np.float64)
        if par.shape != self.parameters.shape:
            raise DocumentError("parameters", f"expected shape {self.parameters.shape}, got {par.shape}")
        return replace(self, parameters=par)

    # ------------------------------------------------------------------ encoding
    def to_dict(self) -> dict[str, Any]:
        """Plain dict: scalars, strings, dicts and numpy arrays (encoded by document_files)."""
        return {
            "format": FORMAT,
            "version": SUPPORTED_VERSIONS[-1],
            "units": {"length": "mm"},
            "basis": "tricubic-hermite",
            "n_nodes": int(self.n_nodes),
            "parameters": self.parameters,
            "parameter_node": self.parameter_node,
            "parameter_label": np.asarray([PARAMETER_LABELS[c] for c in self.parameter_label]),
            "parameter_version": self.parameter_version,
            "elements": self.elements,
            "map_rows": self.element_map.rows,
            "map_params": self.element_map.params,
            "map_weights": self.element_map.weights,
            "node_sets": dict(self.node_sets),
            "face_sets": dict(self.face_sets),
            "element_sets": dict(self.element_sets),
            "cavities": dict(self.cavities),
            "node_fields": dict(self.node_fields),
            "metadata": dict(self.metadata),
        }

    @classmethod
    def from_dict(cls, data: Any) -> MeshDocument:
        """Validate and build a document from :meth:`to_dict` output (or its JSON form)."""
        return _parse(data)

    def digest(self) -> str:
        """SHA-256 of the canonical content (metadata excluded): a mesh identity."""
        h = hashlib.sha256()
        d = self.to_dict()
        d.pop("metadata")
        hash_into(h, d)
        return h.hexdigest()


def _parse(data: Any) -> MeshDocument:
    d = require_mapping(data, "")
    check_header(d, FORMAT, SUPPORTED_VERSIONS)
    units = d.get("units", {"length": "mm"})
    if not isinstance(units, dict) or units.get("length") != "mm":
        raise DocumentError("units.length", f"only 'mm' is supported, got {units!r}")
    if d.get("basis", "tricubic-hermite") != "tricubic-hermite":
        raise DocumentError("basis", f"only 'tricubic-hermite' is supported, got {d.get('basis')!r}")
    for key in (
        "n_nodes",
        "parameters",
        "parameter_node",
        "parameter_label",
        "elements",
        "map_rows",
        "map_params",
        "map_weights",
    ):
        if key not in d:
            raise DocumentError(key, "missing required field")

    n_nodes = d["n_nodes"]
    if isinstance(n_nodes, bool) or not isinstance(n_nodes, (int, np.integer)) or n_nodes < 1:
        raise DocumentError("n_nodes", f"must be a positive integer, got {n_nodes!r}")
    n_nodes = int(n_nodes)

    parameters = float_array(d["parameters"], "parameters", (None, 3))
    n_par = parameters.shape[0]
    if n_nodes > n_par:  # each node owns an 'x' parameter; refused before any per-node array
        raise DocumentError("n_nodes", f"declares {n_nodes} nodes but the mesh has only {n_par} parameters")
    pnode = int_array(d["parameter_node"], "parameter_node", 1)
    if pnode.shape[0] != n_par:
        raise DocumentError(
            "parameter_node", f"needs {n_par} entries (one per parameter), got {pnode.shape[0]}"
        )
    check_range(pnode, "parameter_node", n_nodes, "node")

    labels_raw = d["parameter_label"]
    labels_list = labels_raw.tolist() if isinstance(labels_raw, np.ndarray) else labels_raw
    if not isinstance(labels_list, list) or len(labels_list) != n_par:
        raise DocumentError("parameter_label", f"needs a list of {n_par} label names")
    codes = np.empty(n_par, dtype=np.int64)
    for i, name in enumerate(labels_list):
        if not isinstance(name, str) or name not in LABEL_CODE:
            raise DocumentError(
                f"parameter_label[{i}]", f"unknown label {name!r}; known: {list(PARAMETER_LABELS)}"
            )
        codes[i] = LABEL_CODE[name]
    version = int_array(d.get("parameter_version", np.zeros(n_par, dtype=np.int64)), "parameter_version", 1)
    if version.shape[0] != n_par:
        raise DocumentError("parameter_version", f"needs {n_par} entries, got {version.shape[0]}")

    # Exactly one position parameter per node.
    is_x = codes == LABEL_CODE["x"]
    count = np.bincount(pnode[is_x], minlength=n_nodes)
    bad = np.flatnonzero(count != 1)
    if bad.size:
        raise DocumentError(
            "parameter_label",
            f"node {int(bad[0])} has {int(count[bad[0]])} 'x' parameters; each node needs exactly one",
        )
    triples = np.stack([pnode, codes, version], axis=1)
    uniq, first = np.unique(triples, axis=0, return_index=True)
    if uniq.shape[0] != n_par:
        dup = np.setdiff1d(np.arange(n_par), first)[0]
        raise DocumentError(f"parameter_label[{int(dup)}]", "duplicate (node, label, version) triple")

    elements = int_array(d["elements"], "elements", 2, 8)
    n_el = elements.shape[0]
    if n_el == 0:
        raise DocumentError("elements", "the mesh has no elements")
    check_range(elements, "elements", n_nodes, "node")

    rows = int_array(d["map_rows"], "map_rows", 1)
    cols = int_array(d["map_params"], "map_params", 1)
    weights = float_array(d["map_weights"], "map_weights", (None,))
    if not (rows.shape == cols.shape == weights.shape):
        raise DocumentError(
            "map_params",
            f"map_rows, map_params and map_weights differ in length "
            f"({rows.shape[0]}, {cols.shape[0]}, {weights.shape[0]})",
        )
    check_range(rows, "map_rows", n_el * VALUES_PER_ELEMENT, "element value")
    check_range(cols, "map_params", n_par, "parameter")
    el_of = rows // VALUES_PER_ELEMENT
    local = rows % VALUES_PER_ELEMENT
    owner = elements[el_of, local // 8]
    # A value may read a parameter of any node of its element, not only its own corner's: an
    # imported Lagrange-linear direction is a difference of two corners (shared.formats.ex_reader).
    wrong = np.flatnonzero((pnode[cols][:, None] != elements[el_of]).all(axis=1))
    if wrong.size:
        t = int(wrong[0])
        raise DocumentError(
            f"map_params[{t}]",
            f"element {int(el_of[t])} local node {int(local[t] // 8)} is node {int(owner[t])}, "
            f"but parameter {int(cols[t])} belongs to node {int(pnode[cols[t]])}, not a node of the element",
        )
    # Positions must be C0: slot 0 of every local node is exactly its node's 'x' parameter.
    xpar = np.empty(n_nodes, dtype=np.int64)
    xpar[pnode[is_x]] = np.flatnonzero(is_x)
    pos_rows = (local % 8) == 0
    ok = pos_rows & (cols == xpar[owner]) & (weights == 1.0)
    if np.count_nonzero(ok) != np.count_nonzero(pos_rows) or np.count_nonzero(pos_rows) != n_el * 8:
        first_bad = np.flatnonzero(pos_rows & ~ok)
        where = f"map_params[{int(first_bad[0])}]" if first_bad.size else "map_rows"
        raise DocumentError(
            where,
            "each element's local position value must map to its node's 'x' parameter with weight 1, once",
        )

    node_sets, face_sets, element_sets, cavities = parse_sets(d, n_nodes, n_el)
    node_fields = {}
    for name, value in named_mapping(d, "node_fields").items():
        arr = float_array(value, f"node_fields.{name}")
        if arr.ndim < 1 or arr.shape[0] != n_nodes:
            raise DocumentError(
                f"node_fields.{name}", f"first dimension must be n_nodes={n_nodes}, got shape {arr.shape}"
            )
        node_fields[name] = arr
    metadata = parse_metadata(d)

    return MeshDocument(
        n_nodes=n_nodes,
        parameters=parameters,
        parameter_node=pnode,
        parameter_label=codes,
        parameter_version=version,
        elements=elements,
        element_map=ElementMap(rows=rows, params=cols, weights=weights),
        node_sets=node_sets,
        face_sets=face_sets,
        element_sets=element_sets,
        cavities=cavities,
        node_fields=node_fields,
        metadata=metadata,
    )
