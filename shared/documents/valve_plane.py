"""The valve plane of a beat request: which face set is held, and how (:data:`VALVE_PLANE_MOTIONS`).

The lv-ellipsoid's and biventricular ``base`` and the four-chamber ``av_plane`` carry the
templates' orifices (:data:`VALVE_ANNULI`); :func:`valve_plane_constraints` writes the request's
constraints that hold it (``fixed``: the paper's rigid base; ``sliding``: flat and in place, its
ring free in the plane; ``free``: held by two in-plane pins only, with a pericardium or base
spring; ``translating``: flat, perpendicular to the axis and moving along it as one, its ring free
in the plane, with the same pins). Used by :func:`.beat_request.build_beat_request`, the add-on's
panel and the unloading.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import DocumentError
from .mesh_document import MeshDocument

# Face sets held as the valve plane, the first present: the lv-ellipsoid's and biventricular
# flat base, the four-chamber AV plane.
VALVE_PLANE_FACE_SETS = ("base", "av_plane")
# The orifices on each valve plane (node sets of the templates), for the panel and the docs.
VALVE_ANNULI = ("mitral_annulus", "tricuspid_annulus", "aortic_orifice", "pulmonary_orifice")
# How the valve plane is held (:class:`BeatChoices` ``valve_plane``): ``fixed`` holds its face
# trace (positions and in-plane derivatives, the paper's rigid base); ``sliding`` holds only its
# normal component, so the plane stays a plane where it is while its ring may contract and twist
# in it (:func:`valve_plane_constraints`).
# ``free`` holds nothing of the plane but the same in-plane pins: the base moves along the axis
# as the wall pulls it, held only by the pericardium (it needs ``pericardium_kpa_per_mm`` > 0).
# ``translating``: the sliding plane's kinematics plus one axial unknown shared by the whole
# face (``{type: valve_plane, face_set, motion: axial}``): flat and perpendicular to the axis, it
# moves along it as one (a pericardium or base spring holds it, as for ``free``).
VALVE_PLANE_MOTIONS = ("fixed", "sliding", "free", "translating")
# A sliding plane's normal must be a coordinate axis to this tolerance: the constraint holds one
# Cartesian component of every face-trace parameter (the templates' planes are z = const).
AXIS_TOLERANCE = 1e-9


def valve_plane_face_set(mesh: MeshDocument) -> str:
    """The face set held as the valve plane: the first of :data:`VALVE_PLANE_FACE_SETS` present.

    Raises
    ------
    DocumentError
        ``constraints``, naming the face sets the mesh has, when it has none of them.
    """
    for name in VALVE_PLANE_FACE_SETS:
        if name in mesh.face_sets:
            return name
    raise DocumentError(
        "constraints",
        f"no valve-plane face set ({' or '.join(VALVE_PLANE_FACE_SETS)}); "
        f"the mesh has {sorted(mesh.face_sets)}",
    )


def valve_plane_constraints(
    mesh: MeshDocument, face_set: str, motion: str = "fixed"
) -> tuple[list[dict[str, Any]], dict[str, np.ndarray]]:
    """The request's constraints that hold the valve plane ``face_set``, and the node sets they name.

    ``fixed``: the face trace, all three components (one Dirichlet entry, no node sets).

    ``sliding``: the normal component of the face trace (positions and in-plane derivatives), so
    the plane stays flat and in place but its ring may contract, expand and twist within it. That
    leaves the plane's three in-plane rigid motions, removed by a statically determinate support:
    the apex (the node furthest from the plane) held in the two in-plane directions, and the
    plane's node furthest along its first in-plane axis held along the second (tangential to the
    ring where the ring is round about the apex). Three reactions for three modes: they carry only
    the net in-plane load, which is zero for the cavity pressures, so they add no stress of their
    own (on the symmetric LV the reactions vanish and the solution is that of any other choice of
    pins, to round-off). Node sets ``valve_plane_apex`` and ``valve_plane_pin`` (one node each).

    ``free``: the same two pins, and the plane's node opposite the first pin held along the same
    direction (node set ``valve_plane_pin2``), and nothing else: the plane moves along its normal
    and bends as the wall pulls it. The second pin makes the wall's twisting reaction a couple:
    with one, it is a sideways force on the base, and the heart leans about its apex. The normal
    translation is held only by a pericardium or a base spring (the builder refuses ``free``
    without one).

    ``translating``: the face set as a valve-plane multi-point constraint ``{type: valve_plane,
    face_set, motion: axial}`` (one axial unknown: the normal component of every face-trace
    position is it, that of every in-face derivative zero, so the face stays flat and
    perpendicular to the axis wherever it moves along it), and the same three pins as ``free``.
    With the apex held along the axis and the lid loaded this is the sliding base translated
    (docs/lid-load.md); what holds it along the axis is a pericardium or a base spring.

    Raises
    ------
    DocumentError
        ``beat.valve_plane`` for an unknown motion or a sliding plane whose normal is not a
        coordinate axis (within :data:`AXIS_TOLERANCE`).
    """
    if motion not in VALVE_PLANE_MOTIONS:
        raise DocumentError(
            "beat.valve_plane", f"unknown motion {motion!r}; known: {list(VALVE_PLANE_MOTIONS)}"
        )
    if motion == "fixed":
        return [{"face_set": face_set, "components": [0, 1, 2], "labels": "face"}], {}
    from ..numerics.topology import FACE_LOCAL_NODES

    faces = np.asarray(mesh.face_sets[face_set], dtype=np.int64)
    nodes = np.unique(mesh.elements[faces[:, 0][:, None], FACE_LOCAL_NODES[faces[:, 1]]])
    X = mesh.node_positions[nodes]
    c = X.mean(axis=0)
    normal = np.linalg.svd(X - c)[2][2]
    k = int(np.argmax(np.abs(normal)))
    if abs(abs(normal[k]) - 1.0) > AXIS_TOLERANCE:
        raise DocumentError(
            "beat.valve_plane",
            f"a {motion} valve plane needs face set {face_set!r} in a coordinate plane; its normal is "
            f"{np.round(normal, 6).tolist()} (use 'fixed')",
        )
    i, j = [a for a in range(3) if a != k]
    height = (mesh.node_positions - c) @ normal
    apex = int(np.argmax(np.abs(height)))
    pin = int(nodes[np.argmax(X[:, i] - mesh.node_positions[apex, i])])
    constraints = [
        *([{"face_set": face_set, "components": [k], "labels": "face"}] if motion == "sliding" else []),
        {"node_set": "valve_plane_apex", "components": [i, j], "labels": ["x"]},
        {"node_set": "valve_plane_pin", "components": [j], "labels": ["x"]},
    ]
    if motion == "translating":
        constraints.insert(0, {"type": "valve_plane", "face_set": face_set, "motion": "axial"})
    sets = {"valve_plane_apex": np.array([apex]), "valve_plane_pin": np.array([pin])}
    if motion in ("free", "translating"):
        # a free base may lean about the apex: one tangential pin would carry the wall's twisting
        # torque as a sideways force on the base and tilt the heart; with the opposite node held
        # the same way the torque is a couple and the base stays centred (docs/lid-load.md)
        opposite = int(nodes[np.argmin(X[:, i] - mesh.node_positions[apex, i])])
        constraints.append({"node_set": "valve_plane_pin2", "components": [j], "labels": ["x"]})
        sets["valve_plane_pin2"] = np.array([opposite])
    return constraints, sets
