"""Regional analysis of a beat solution, with the request's fibre rule (the kernels and the
:class:`RegionalAnalysis` are :mod:`shared.physiology.regional`, so the Blender add-on runs the same code).

:func:`analyse` picks the beat, ED and ES (:func:`shared.physiology.cycle_events.instants`: ED the state
nearest the mitral closure before the aortic opening, ES nearest the aortic closure; Voigt et
al. 2015) and the reference fibres from a request's ``fibres`` block (``land-helix``,
``uniform`` or the mesh's nodal frames; the mesh's nodal frames when no request is given), and
runs :func:`shared.physiology.regional.analyse_states`. See that module for the definitions (strains
relative to ED, peaks, the regional fibre stress-strain work of Delhaas et al. 1994).
"""

from __future__ import annotations

from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shared.documents.errors import DocumentError
from shared.documents.mesh_document import MeshDocument
from shared.documents.solution_document import SolutionDocument
from shared.physiology import regional as _regional
from shared.physiology.cycle_events import instants
from shared.physiology.regional import (  # noqa: F401 (the solver-side names of the analysis)
    QUANTITIES,
    RegionalAnalysis,
    beat_window,
    midpoint_rule,
    region_weights,
)

FloatArray = NDArray[np.float64]


def reference_fibres(
    mesh: MeshDocument, fibres: dict[str, Any] | None, xi: FloatArray, Xq: FloatArray
) -> FloatArray | None:
    """Reference fibre f₀ (E, q, 3) at points ``xi`` (q, 3) (positions ``Xq`` (E, q, 3)), or None.

    ``fibres``: a request's ``fibres`` block; None means the mesh's nodal frames if it has them.
    """
    from shared.physiology.fibres import FIELD

    from .mechanics.fibres import land_helix_frames, nodal_frames, uniform_frames

    if fibres is None:
        fibres = {"rule": "nodal", "field": FIELD} if FIELD in mesh.node_fields else {"rule": "none"}
    rule = fibres["rule"]
    if rule == "none":
        return None
    if rule == "nodal":
        R = nodal_frames(mesh, xi, fibres.get("field", FIELD), fibres.get("axis"))
    elif rule == "uniform":
        R = uniform_frames((Xq.shape[0], Xq.shape[1]), fibres["fibre"], fibres["sheet"])
    else:
        R = land_helix_frames(
            Xq, tuple(fibres["endo"]), tuple(fibres["epi"]), fibres["endo_deg"], fibres["epi_deg"]
        )
    return R[..., 0]


def analyse(
    mesh: MeshDocument,
    solution: SolutionDocument,
    fibres: dict[str, Any] | None = None,
    beat: int = -1,
    points: int | None = None,
) -> RegionalAnalysis:
    """Regional strains, thickening and work of one beat (module docstring).

    ``fibres`` is the request's ``fibres`` block (None: the mesh's nodal frames, if any).
    ``points``: analyse at the centres of ``points``³ equal sub-cells of each element (the
    midpoint rule) instead of the solver's Gauss points. A point's segment is all or nothing, so
    on a coarse mesh the Gauss points (4 per element edge, clustered towards the element ends)
    give segment volumes in uneven steps; n uniform sub-cells resolve a segment boundary to
    1/n of an element. The fibre stress is then interpolated from the solver's Gauss points
    (:mod:`shared.numerics.gauss_fields`).
    Raises :class:`~shared.documents.errors.DocumentError` when the solution is not of this mesh, not a
    beat, or lacks what is needed.
    """
    if solution.mesh_digest and solution.mesh_digest != mesh.digest():
        raise DocumentError("mesh_digest", "the solution was computed on another mesh than the one given")
    sel, number = beat_window(solution, beat)
    i_ed, i_es, events = instants(solution, sel)
    if points is not None and not 1 <= points <= 16:
        raise DocumentError("points", f"sub-cells per element edge must be 1..16, got {points}")
    return analyse_states(
        mesh,
        solution.parameters[sel],
        np.asarray(solution.time)[sel],
        i_ed,
        i_es,
        fibres=fibres,
        order=solution.gauss_order or 4,
        subcells=points,
        fibre_stress=solution.gauss_fields.get("fibre_stress"),
        stress_index=sel,
        beat=number,
        events=events,
    )


def analyse_states(
    mesh: MeshDocument,
    states: FloatArray,
    time: FloatArray,
    i_ed: int,
    i_es: int,
    *,
    fibres: dict[str, Any] | None = None,
    **kw: Any,
) -> RegionalAnalysis:
    """:func:`shared.physiology.regional.analyse_states` with the fibres of a request's ``fibres`` block
    (None: the mesh's nodal frames, if any; :func:`reference_fibres`)."""
    return _regional.analyse_states(
        mesh, states, time, i_ed, i_es, fibres=partial(reference_fibres, mesh, fibres), **kw
    )
