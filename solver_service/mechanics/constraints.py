"""Dirichlet constraints on node sets or face sets, per component and per derivative slot.

A constraint fixes chosen components of chosen *parameters* of the displacement field:

* ``labels="face"`` on a face set: every parameter that enters the face's trace (the
  element values of its four local nodes whose slot does not differentiate across the
  face), read off the local-to-global map with non-zero weight. Fixing those fixes the
  displacement on the whole face (for a single component too, when the face's plane is a
  coordinate plane: symmetry). At collapsed/extraordinary nodes this picks the ensemble
  g-parameters that the face actually uses.
* ``labels="all"``: every parameter of the set's nodes.
* ``labels=[...]``: named parameter labels (``x``, ``d1`` …, ``g1`` …) of the set's nodes —
  e.g. the paper's valve plane "x fixed, d/dy and d/dz of y, z zero" is two constraints.

Values: the value-slot (``x``) parameters get ``displacement`` (mm, at load fraction 1),
derivative parameters 0.

Valve planes (``{type: valve_plane, node_set, motion}``, or ``{type: valve_plane, face_set,
motion: axial}`` for a flat face that translates along its normal) are multi-point constraints, in
:mod:`solver_service.mechanics.valve_rings`; :func:`request_constraints` reads a request's list
of both kinds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shared.documents.errors import DocumentError
from shared.documents.mesh_document import LABEL_CODE, MeshDocument
from shared.numerics.topology import FACE_LOCAL_NODES

from .valve_rings import (
    MultiPointConstraints,
    ValvePlane,
    face_trace_parameters,
    ring_blocked_modes,
    ring_modes,
    valve_planes,
)


@dataclass(frozen=True)
class Constraint:
    """One Dirichlet constraint; see the module docstring."""

    node_set: str | None = None
    face_set: str | None = None
    components: tuple[int, ...] = (0, 1, 2)
    labels: str | tuple[str, ...] = "face"
    displacement: tuple[float, float, float] = (0.0, 0.0, 0.0)


def constrained_parameters(mesh: MeshDocument, c: Constraint, path: str) -> NDArray[np.int64]:
    """Parameter indices a constraint applies to; DocumentError (naming ``path``) on bad input."""
    if (c.node_set is None) == (c.face_set is None):
        raise DocumentError(path, "give exactly one of node_set or face_set")
    if c.face_set is not None:
        if c.face_set not in mesh.face_sets:
            raise DocumentError(
                f"{path}.face_set", f"unknown face set {c.face_set!r}; the mesh has {sorted(mesh.face_sets)}"
            )
        faces = mesh.face_sets[c.face_set]
        if c.labels == "face":
            return face_trace_parameters(mesh, faces)
        nodes = np.unique(mesh.elements[faces[:, 0][:, None], FACE_LOCAL_NODES[faces[:, 1]]])
    else:
        if c.node_set not in mesh.node_sets:
            raise DocumentError(
                f"{path}.node_set", f"unknown node set {c.node_set!r}; the mesh has {sorted(mesh.node_sets)}"
            )
        if c.labels == "face":
            raise DocumentError(
                f"{path}.labels", "'face' needs a face_set; use 'all' or a list of labels on a node set"
            )
        nodes = mesh.node_sets[c.node_set]
    on = np.isin(mesh.parameter_node, nodes)
    if c.labels == "all":
        return np.flatnonzero(on)
    if isinstance(c.labels, str):
        raise DocumentError(f"{path}.labels", f"expected 'face', 'all' or a list of labels, got {c.labels!r}")
    codes = []
    for i, name in enumerate(c.labels):
        if name not in LABEL_CODE:
            raise DocumentError(
                f"{path}.labels[{i}]", f"unknown parameter label {name!r}; known: {list(LABEL_CODE)}"
            )
        codes.append(LABEL_CODE[name])
    return np.flatnonzero(on & np.isin(mesh.parameter_label, codes))


def dirichlet(
    mesh: MeshDocument, constraints: Sequence[Constraint], path: str = "constraints", first_index: int = 0
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Fixed-dof mask (3P,) and prescribed values (3P,) at load fraction 1.

    Errors name ``{path}[first_index + k]`` for the k-th constraint.
    """
    P = mesh.n_parameters
    fixed = np.zeros(3 * P, dtype=bool)
    value = np.zeros(3 * P)
    is_x = mesh.parameter_label == LABEL_CODE["x"]
    for k, c in enumerate(constraints, start=first_index):
        where = f"{path}[{k}]"
        for i, comp in enumerate(c.components):
            if comp not in (0, 1, 2):
                raise DocumentError(f"{where}.components[{i}]", f"component must be 0, 1 or 2, got {comp!r}")
        params = constrained_parameters(mesh, c, where)
        for comp in c.components:
            dof = 3 * params + comp
            fixed[dof] = True
            value[dof] = np.where(is_x[params], c.displacement[comp], 0.0)
    return fixed, value


def request_constraints(
    mesh: MeshDocument, constraints: Sequence[dict[str, Any]], path: str = "constraints"
) -> tuple[NDArray[np.bool_], NDArray[np.float64], MultiPointConstraints]:
    """Dirichlet mask and values (3P,) and the multi-point constraints of a request's list.

    Plain entries are :class:`Constraint` (Dirichlet); ``type: valve_plane`` ones
    :class:`ValvePlane`. A valve ring's dofs may not also be Dirichlet-constrained.
    """
    P = mesh.n_parameters
    fixed = np.zeros(3 * P, dtype=bool)
    value = np.zeros(3 * P)
    owner = np.full(3 * P, -1)
    planes = []
    for k, c in enumerate(constraints):
        if c.get("type") == "valve_plane":
            plane = ValvePlane(node_set=c.get("node_set"), motion=c["motion"], face_set=c.get("face_set"))
            planes.append((k, plane))
            continue
        labels = c.get("labels", "face" if c.get("face_set") is not None else "all")  # the parser's defaults
        one = Constraint(
            node_set=c.get("node_set"),
            face_set=c.get("face_set"),
            components=tuple(c.get("components", (0, 1, 2))),
            labels=labels if isinstance(labels, str) else tuple(labels),
            displacement=tuple(c.get("displacement", (0.0, 0.0, 0.0))),
        )
        f, v = dirichlet(mesh, [one], path, first_index=k)
        fixed |= f
        value[f] = v[f]
        owner[f] = k
    mpc, ring_fixed = valve_planes(mesh, planes, path)
    for k, _name, _motion, _m0, _m, dofs in mpc.rings:  # a ring's slaves (an axial plane's: normal only)
        hit = owner[dofs] >= 0
        if hit.any():
            node = int(mesh.parameter_node[dofs[hit][0] // 3])
            raise DocumentError(
                f"{path}[{k}].node_set",
                f"node {node} of the valve plane is also fixed by {path}[{int(owner[dofs[hit][0]])}]; "
                "a ring's "
                "parameters are either Dirichlet-constrained or move with the ring, not both",
            )
    return fixed | ring_fixed, value, mpc


# The valve-ring names are re-exported: a request's constraint list mixes both kinds, and callers
# (the job checks, tests, benchmarks) import them from here.
__all__ = [
    "Constraint",
    "MultiPointConstraints",
    "ValvePlane",
    "constrained_parameters",
    "dirichlet",
    "face_trace_parameters",
    "request_constraints",
    "ring_blocked_modes",
    "ring_modes",
    "valve_planes",
]
