"""The Jafari 2019 heartbeat request for a mesh with cavities ``lv`` (and ``rv``, ``la``, ``ra``).

:func:`jafari_request` is the reproduction's entry to the one beat-request builder
(:func:`shared.documents.beat_request.build_beat_request`, whose docstring gives the physics: the paper's
reduced Holzapfel–Ogden, stiffer and earlier atria, Lumens active stress with the infarct's
contractility scaled, nodal template fibres, the valve plane fixed by its face trace, R1 with the
FE heart's overrides). The defaults are :mod:`shared.physiology.defaults`'; the names below
(``SIGMA_SCALE``, ``C_REST``, ``CIRCULATION``, ``DT_S``, …) are read from there for the
reproduction's options and reports.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from shared.documents.beat_request import BeatChoices, build_beat_request
from shared.documents.mesh_document import MeshDocument
from shared.documents.valve_plane import VALVE_PLANE_FACE_SETS, valve_plane_face_set
from shared.physiology import defaults, fibres

from ..circulation.parameters import R1Parameters

# The paper's physics, declared in shared.physiology.defaults (read there, not repeated here).
HO_JAFARI = defaults.HO_JAFARI.parameters()  # kPa, -, kPa, - (physiology.md §1.2)
ATRIAL_ONSET_S = defaults.ATRIAL_ONSET_S
INFARCT_SCALE = defaults.INFARCT_SCALE
C_REST = defaults.ACTIVE.c_rest
SIGMA_SCALE = defaults.ACTIVE.sigma_scale
CIRCULATION: dict[str, Any] = defaults.r1_overrides()
DT_S = defaults.TIME_STEPS.dt_s
DT_MAX_S = defaults.TIME_STEPS.dt_max_s
RELAXED_AFTER_S = defaults.TIME_STEPS.relaxed_after_s
# the element set of the infarct on the reproduction's mesh (its contractility scaled by INFARCT_SCALE)
INFARCT_SET = "infarct"

__all__ = [
    "VALVE_PLANE_FACE_SETS",
    "jafari_request",
    "valve_plane_face_set",
    "with_element_set",
    "with_fibres",
]


def with_fibres(mesh: MeshDocument) -> MeshDocument:
    """The mesh with nodal fibre frames: its own, else its template's rule (helix +60/-60 deg)."""
    if fibres.FIELD in mesh.node_fields:
        return mesh
    return fibres.with_template_fibres(mesh)


def jafari_request(
    mesh: MeshDocument,
    *,
    beats: int = 7,
    infarct_set: str | None = None,
    dt_s: float = DT_S,
    dt_max_s: float = DT_MAX_S,
    relaxed_after_s: float = RELAXED_AFTER_S,
    heart_rate_bpm: float = defaults.HEART_RATE.default_bpm,
    sigma_scale: float = SIGMA_SCALE,
    c_rest: float = C_REST,
    prerun_beats: int = defaults.PRERUN_BEATS,
    fit: str = "none",
    state_every_ms: float = 10.0,
    fixed_face_set: str | None = None,
    circulation: dict[str, Any] | None = None,
    label: str = "",
    steady_state_ml: float | None = None,
    steady_state_pct: float | None = None,
) -> dict[str, Any]:
    """A validated ``protocol: beat`` request mapping:
    :func:`shared.documents.beat_request.build_beat_request`.

    The reproduction's entry to the one builder: its metadata (``reproduction``, ``case``) and
    its own defaults (7 beats, ``fit: none``); every physiological default is
    :mod:`shared.physiology.defaults`'.

    Parameters
    ----------
    mesh : MeshDocument
        Cavities ``lv`` and/or ``rv`` (``la``/``ra`` too) become FE chambers; needs the face set
        ``fixed_face_set`` (default :func:`valve_plane_face_set`).
    infarct_set : str, optional
        Element set whose contractility is scaled by :data:`INFARCT_SCALE`.
    dt_s, dt_max_s : float
        Time step (s) where activations rise or valves move, and the diastolic step (raised to
        ``dt_s`` if smaller).
    relaxed_after_s : float
        Age of an activation (s) after which it no longer holds the step at ``dt_s``.
    c_rest : float
        Lumens diastolic contractility (``beat.active.parameters.c_rest``).
    fit : str
        ``beat.circulation.fit``: ``none``, ``first-beat`` or ``every-beat``.
    circulation : dict, optional
        R1 overrides (``beat.circulation.parameters``, nested field names of
        :class:`~solver_service.circulation.parameters.R1Parameters`); default :data:`CIRCULATION`,
        ``{}`` for R1's own parameters.
    steady_state_ml, steady_state_pct : float, optional
        ``beat.steady_state_ml`` (mL) and ``beat.steady_state_pct`` (%): the periodic steady
        state that ends the run early (None: the builder's, an EDV change below 1 mL).
    """
    circ = CIRCULATION if circulation is None else circulation
    R1Parameters.from_dict(circ, path="beat.circulation.parameters")  # bad field -> DocumentError now
    choices = BeatChoices(
        beats=beats,
        heart_rate_bpm=heart_rate_bpm,
        dt_s=dt_s,
        dt_max_s=max(dt_max_s, dt_s),
        relaxed_after_s=relaxed_after_s,
        sigma_scale=sigma_scale,
        c_rest=c_rest,
        infarct_set=infarct_set,
        fixed_face_set=fixed_face_set,
        prerun_beats=prerun_beats,
        fit=fit,
        circulation=circ,
        state_every_ms=state_every_ms,
        steady_state_ml=steady_state_ml,
        steady_state_pct=steady_state_pct,
        metadata={"reproduction": "jafari2019", "case": label or ("infarct" if infarct_set else "healthy")},
    )
    return build_beat_request(mesh, choices)


def with_element_set(mesh: MeshDocument, name: str, elements) -> MeshDocument:
    """The mesh with one more element set (validated)."""
    sets = {**mesh.element_sets, name: np.asarray(sorted(int(e) for e in elements), dtype=np.int64)}
    return MeshDocument.from_dict(replace(mesh, element_sets=sets).to_dict())
