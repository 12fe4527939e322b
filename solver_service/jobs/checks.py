"""Physical consistency of a parsed request: what would make a solve fail, refused at submission.

Each check raises :class:`~shared.documents.errors.DocumentError` naming the field (issue 14: "422 at
submission, not a failed job"). They run in the validator after
:func:`solver_service.simulate.validate_request` (set names, inverted elements) and cost a
few milliseconds for the heart meshes:

* fibre frames: a ``uniform`` rule whose sheet is zero or parallel to the fibre, and any rule
  whose frames at the element centres are not finite orthonormal triads (e.g. a helix rule
  with equal endo- and epicardial ellipsoids);
* cavities that enclose no volume (a face set that bounds nothing: a flat patch, a sheet);
* Dirichlet constraints that leave a rigid-body motion free: the six rigid motions of the
  parameter field (translations move the ``x`` parameters; a rotation ``w`` maps every
  parameter ``p`` to ``w x p``, derivatives included) restricted to the fixed dofs must have
  rank 6, or the tangent stiffness is singular at the first Newton step.
"""

from __future__ import annotations

import numpy as np

from shared.documents.errors import DocumentError
from shared.documents.mesh_document import LABEL_CODE, MeshDocument
from shared.documents.simulation_request import SimulationRequest
from shared.numerics.cavity import cavity_volume
from shared.numerics.geometry import at_points

# Constraint fields of a plain Dirichlet constraint; any other kind (springs, a valve plane
# coupling, …) may remove rigid motions in ways this check does not model, so it then stays out.
DIRICHLET_KEYS = {"node_set", "face_set", "components", "labels", "displacement"}
PARALLEL_TOL = 1e-6  # |f x s| / (|f| |s|) below this: parallel to round-off of typed-in vectors
FRAME_TOL = 1e-6  # orthonormality of the frames the solver would use
VOLUME_TOL = 1e-9  # |V| / (bounding-box diagonal)^3 below this: no volume
RANK_TOL = 1e-9  # singular value / largest one, columns scaled to unit norm
MODE_NAMES = (
    "translation along x",
    "translation along y",
    "translation along z",
    "rotation about x",
    "rotation about y",
    "rotation about z",
)


def check_fibre_rule(request: SimulationRequest) -> None:
    """Cheap checks of the fibre rule itself (before any mesh work)."""
    f = request.fibres
    if f.get("rule") != "uniform":
        return
    fib = np.asarray(f["fibre"], dtype=float)
    sheet = np.asarray(f["sheet"], dtype=float)
    if not np.any(sheet):
        raise DocumentError("fibres.sheet", "must not be zero")
    cross = np.linalg.norm(np.cross(fib, sheet))
    if cross <= PARALLEL_TOL * np.linalg.norm(fib) * np.linalg.norm(sheet):
        raise DocumentError(
            "fibres.sheet",
            f"is parallel to fibres.fibre ({list(f['sheet'])} vs {list(f['fibre'])}); the sheet "
            "direction must have a component across the fibre",
        )


def _centres(mesh: MeshDocument) -> np.ndarray:
    E = mesh.n_elements
    X = mesh.element_values()
    pts, _ = at_points(X, np.arange(E), np.full((E, 3), 0.5))
    return pts


def check_frames(request: SimulationRequest, mesh: MeshDocument) -> None:
    """The frames of the request's rule at every element centre are finite orthonormal triads."""
    if request.fibres.get("rule", "none") == "none":
        return
    from solver_service.mechanics.setup import _frames_at

    with np.errstate(all="ignore"):
        E = mesh.n_elements
        frames = _frames_at(_centres(mesh)[:, None, :], request, mesh, np.arange(E), np.full((E, 3), 0.5))
    if frames is None:
        return
    frames = np.asarray(frames).reshape(-1, 3, 3)
    gram = np.einsum("kji,kjl->kil", frames, frames)
    err = np.abs(gram - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero(~np.isfinite(err) | (err > FRAME_TOL))
    if bad.size:
        e = int(bad[0])
        raise DocumentError(
            "fibres",
            f"the {request.fibres['rule']} rule gives a degenerate fibre frame at the centre of "
            f"element {e} (not an orthonormal triad: fibre, sheet or normal is zero, parallel or "
            "not finite); check the rule's parameters",
        )


def check_cavities(mesh: MeshDocument) -> None:
    """Every named cavity encloses a volume."""
    if not mesh.cavities:
        return
    pos = mesh.node_positions
    diag = float(np.linalg.norm(pos.max(axis=0) - pos.min(axis=0)))
    X = mesh.element_values()
    for name, face_set in mesh.cavities.items():
        faces = mesh.face_sets[face_set]
        vol = float(cavity_volume(mesh.elements, X, faces)) if faces.size else 0.0
        if not np.isfinite(vol) or abs(vol) <= VOLUME_TOL * diag**3:
            raise DocumentError(
                f"mesh.cavities.{name}",
                f"face set {face_set!r} encloses no volume (V = {vol:.3g} mm^3); a cavity must "
                "bound a chamber",
            )


def rigid_modes(mesh: MeshDocument) -> np.ndarray:
    """The six rigid motions of the parameter field, (3 P, 6), columns of unit norm."""
    P = mesh.n_parameters
    is_x = mesh.parameter_label == LABEL_CODE["x"]
    modes = np.zeros((P, 3, 6))
    for i in range(3):
        modes[is_x, i, i] = 1.0
        w = np.zeros(3)
        w[i] = 1.0
        modes[:, :, 3 + i] = np.cross(w, mesh.parameters)
    modes = modes.reshape(3 * P, 6)
    norms = np.linalg.norm(modes, axis=0)
    return modes / np.where(norms > 0, norms, 1.0)


def free_rigid_modes(
    mesh: MeshDocument, fixed: np.ndarray, extra_rows: np.ndarray | None = None
) -> list[str]:
    """Names (or a description) of the rigid motions that the fixed dofs (3 P,) leave free.

    ``extra_rows`` (k, 6): further linear conditions on the six mode amplitudes (a valve ring's
    part of a mode that its multi-point constraint does not allow).
    """
    restricted = rigid_modes(mesh)[np.asarray(fixed, dtype=bool)]
    if extra_rows is not None and extra_rows.size:
        restricted = np.vstack([restricted, extra_rows])
    if restricted.shape[0] == 0:
        return list(MODE_NAMES)
    _, s, vt = np.linalg.svd(restricted, full_matrices=True)
    s = np.concatenate([s, np.zeros(6 - s.size)])
    null = vt[s <= RANK_TOL * max(s.max(), 1.0)]
    names = []
    for v in null:
        k = int(np.argmax(np.abs(v)))
        names.append(MODE_NAMES[k] if abs(v[k]) > 0.999 else "a combination of rigid motions")
    return names


def check_rigid_modes(request: SimulationRequest, mesh: MeshDocument) -> None:
    """Dirichlet constraints and valve planes together must remove all six rigid motions."""
    if any(set(c) - DIRICHLET_KEYS and c.get("type") != "valve_plane" for c in request.constraints):
        return
    from solver_service.mechanics.constraints import request_constraints, ring_blocked_modes

    fixed, _, mpc = request_constraints(mesh, request.constraints)
    free = free_rigid_modes(mesh, fixed, ring_blocked_modes(mpc, rigid_modes(mesh)))
    if free:
        raise DocumentError(
            "constraints",
            f"the constraints leave {len(free)} rigid-body motion(s) free ({', '.join(free)}), so "
            "the stiffness matrix is singular; fix more components (e.g. the base in all three)",
        )


def check_physics(request: SimulationRequest) -> None:
    """Every check of this module, cheapest first (the mesh must be inline)."""
    check_fibre_rule(request)
    mesh = request.mesh
    if mesh is None:
        return
    check_rigid_modes(request, mesh)
    check_cavities(mesh)
    check_frames(request, mesh)
