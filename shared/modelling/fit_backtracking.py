"""The surface fitter's quality backtracking: an update shortened until the derived mesh is valid.

:func:`shared.modelling.surface_fit.fit_to_surfaces` takes each update through :func:`take_step`.
The ``"global"`` rule halves the whole update; the ``"local"`` one halves it only near the
elements that fall below their floor (:func:`element_floors`), then zeroes it on growing rings
round them. :mod:`.quality_constraint` keeps the floor inside the update instead; this stays as
its safety net. An element's quality is its minimum scaled Jacobian at the quality report's Gauss
points, and with ``boundary`` (``fit_to_surfaces(boundary_quality=...)``) also on its faces and
edges (:func:`element_quality`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..subdivision.control_mesh import ControlMesh
from ..subdivision.derive import derive
from ..subdivision.quality import QualityReport, boundary_scaled_jacobians

FloatArray = NDArray[np.float64]
# how far (scaled Jacobian, -) an element already below the quality floor may fall in one update
# of the local backtracking: its neighbours' motion still reaches it through the stencil
LOCAL_SLACK = 0.02
LOCAL_HALVINGS = 20  # the update near a bad element shrinks to about 1e-6 at most
# rings of elements round a bad one whose nodes are slowed with it (three slowed too much of the
# coarse four-chamber start: its fit stalled higher)
LOCAL_RINGS = 2
# when the halvings leave an element below its bound (its value then depends on nodes outside
# the slowed ones: the stencils of extraordinary nodes reach further), the update is set to zero
# on the nodes of this many more rings round it, one ring more each try, before the fit stops
LOCAL_WIDEN = 3
# the boundary lattice of ``fit_to_surfaces(boundary_quality=True)``: 5 x 5 per face, 90 points
# an element (:func:`shared.subdivision.quality.boundary_points`), against the report's 9 (386)
BOUNDARY_LATTICE = 5


def element_quality(mesh, quality: QualityReport, boundary: int = 0) -> FloatArray:
    """Each element's quality: the minimum scaled Jacobian at the quality report's 4 x 4 x 4
    Gauss points (E,) (``quality``'s, as is, when ``boundary`` is 0) or, with ``boundary`` n > 0,
    that and the minimum over the n x n face lattice side by side (E, 2)
    (:func:`~shared.subdivision.quality.boundary_scaled_jacobians` of ``mesh``'s element values):
    an element folded on a face or an edge only passes the Gauss points. The two kinds keep
    their own floors (:func:`element_floors` works entrywise): an element that starts folded on a
    face must not let its Gauss points down to that fold (one of the human four-chamber start's
    did, to 0.025 under a floor of 0.2, while a face sat at -0.05)."""
    sj = np.asarray(quality.min_scaled_jacobian, dtype=np.float64)
    if int(boundary) <= 0:
        return sj
    return np.stack([sj, boundary_scaled_jacobians(mesh.element_values(), int(boundary))], axis=1)


def below(sj: FloatArray, floors: FloatArray) -> NDArray[np.bool_]:
    """Elements (E,) whose quality ``sj`` ((E,) or (E, 2), :func:`element_quality`) is under
    ``floors`` (of the same shape) in any of its kinds."""
    low = np.asarray(sj) < np.asarray(floors)
    return low if low.ndim == 1 else low.any(axis=1)


def element_floors(
    sj_start: FloatArray,
    sj_now: FloatArray,
    min_scaled_jacobian: float,
    backtrack: str,
    keep_floor: bool,
) -> FloatArray:
    """The scaled Jacobian that each element must keep after an update, of the shape of
    ``sj_start`` and ``sj_now``: (E,), or (E, 2) for the Gauss and boundary kinds of
    :func:`element_quality` (every rule below applies to each kind alone).

    ``"local"``: the floor, or, for an element that started the fit below it (or less than
    :data:`LOCAL_SLACK` above), :data:`LOCAL_SLACK` under its start (``sj_start`` (E,)); with
    ``keep_floor`` an element that started at or above the floor keeps the floor; never under
    1e-3 (not inverted). ``"global"``: every element the floor or the current minimum (of
    ``sj_now`` (E,)), whichever is less.
    """
    if backtrack != "local":
        now = np.asarray(sj_now).min(axis=0)  # per kind
        return np.broadcast_to(np.minimum(float(min_scaled_jacobian), now), np.shape(sj_now)).copy()
    # the subdivision stencil reaches two rings, so a still node's element still changes a little
    allowed = np.minimum(float(min_scaled_jacobian), sj_start - LOCAL_SLACK)
    if keep_floor:
        allowed = np.where(sj_start >= min_scaled_jacobian, float(min_scaled_jacobian), allowed)
    return np.maximum(allowed, 1e-3)


def take_step(
    current: ControlMesh,
    delta: FloatArray,
    quality: QualityReport,
    sj_start: FloatArray,
    min_scaled_jacobian: float,
    backtrack: str,
    keep_floor: bool,
    rings: tuple[int, int] = (LOCAL_RINGS, LOCAL_WIDEN),
    boundary: int = 0,
    sj_now: FloatArray | None = None,
):
    """The update ``delta`` (N, 3) applied with :func:`~.surface_fit.fit_to_surfaces`' quality
    backtracking: (control, mesh, quality) after it, or None when no shortened update keeps the
    bounds. ``rings``: the local backtracking's (rings slowed, widening tries). ``boundary``: the
    face lattice of :func:`element_quality` (0: Gauss points only); ``sj_now`` (E,): ``current``'s
    :func:`element_quality` (needed with ``boundary``; ``sj_start`` must be measured alike). With
    ``boundary`` the local rule lets an element that is under its floor now stay where it is."""
    N = current.n_nodes
    local_rings, local_widen = rings
    trial = replace(current, nodes=current.nodes + delta)
    t_mesh, t_quality = derive(trial)
    if sj_now is None:
        if boundary:
            raise ValueError("take_step: boundary quality needs the current mesh's sj_now")
        sj_now = np.asarray(quality.min_scaled_jacobian)
    sj_now = np.asarray(sj_now)
    floor = element_floors(sj_start, sj_now, min_scaled_jacobian, "global", keep_floor)

    def measure(m, q: QualityReport) -> FloatArray:
        return element_quality(m, q, boundary)

    def bad(m, q: QualityReport, floor: FloatArray = floor) -> bool:
        return bool(q.inverted) or bool(below(measure(m, q), floor).any())

    if backtrack == "local":
        allowed = element_floors(sj_start, sj_now, min_scaled_jacobian, backtrack, keep_floor)
        if boundary:
            # an element folded now on a face (the four-chamber layout start folds one at -0.11)
            # could only pass by unfolding in this one update, so the fit would stop at once:
            # it may instead fold no further (the constraint's rows still ask it to unfold)
            allowed = np.where(sj_now < allowed, np.minimum(allowed, sj_now), allowed)
        scale = np.ones(N)
        ok = False
        for attempt in range(LOCAL_HALVINGS + local_widen + 1):
            sj = measure(t_mesh, t_quality)
            low = np.flatnonzero(below(sj, allowed))
            if low.size == 0 and not t_quality.inverted:
                ok = True
                break
            if attempt == LOCAL_HALVINGS + local_widen:
                break
            low = np.union1d(low, np.asarray(t_quality.inverted, dtype=np.int64))
            nodes = np.unique(current.hexes[low])
            widen = max(0, attempt - LOCAL_HALVINGS + 1)
            for _ring in range(local_rings + widen):
                near = np.flatnonzero(np.isin(current.hexes, nodes).any(axis=1))
                nodes = np.unique(current.hexes[near])
            scale[nodes] = 0.0 if widen else 0.5 * scale[nodes]
            trial = replace(current, nodes=current.nodes + scale[:, None] * delta)
            t_mesh, t_quality = derive(trial)
        return (trial, t_mesh, t_quality) if ok else None
    step = 1.0
    while bad(t_mesh, t_quality) and step > 1.0 / 16:
        # keep every element valid: shorten the update until no element inverts (or drops
        # below the quality floor)
        step *= 0.5
        trial = replace(current, nodes=current.nodes + step * delta)
        t_mesh, t_quality = derive(trial)
    return None if bad(t_mesh, t_quality) else (trial, t_mesh, t_quality)
