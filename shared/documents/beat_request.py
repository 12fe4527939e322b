"""The heartbeat request: the user's choices (:class:`BeatChoices`) and the one builder of its document.

:func:`build_beat_request` turns a heart mesh and the choices into the versioned
``protocol: beat`` simulation request (validated by
:class:`shared.documents.simulation_request.SimulationRequest`). The add-on's Simulate panel
(``blender_addon/request_builder.py``), the CLI (``hermite-heart beat-request``),
``examples/beat_lv.py``, ``tools/main_job.py`` and the reproduction
(``solver_service/reproduction/protocol.py``) all build their beats here, so the same heart with
the same choices gives the same request (same :meth:`SimulationRequest.digest`), and every
physiological default comes from :mod:`shared.physiology.defaults`.

The physics (``../shared/docs/physiology.md`` §0–§3, ``docs/physiology-defaults.md``):

- reduced Holzapfel–Ogden everywhere (:data:`~shared.physiology.defaults.HO_JAFARI`), atria
  (element sets ``LA``/``RA``) stiffer by ``ATRIAL_STIFFENING`` and activated ``ATRIAL_ONSET_S``
  before the ventricles; optional per-region laws on top;
- Lumens active stress (:data:`~shared.physiology.defaults.ACTIVE`), the contractility of an
  infarct's element set scaled by ``INFARCT_SCALE``;
- nodal fibre frames (:func:`with_beat_fibres`: the mesh's own, else the helix rule of its
  chambers, +60° → −60°);
- the valve plane held: the face set :func:`valve_plane_face_set` (the lv-ellipsoid and
  biventricular ``base``, the four-chamber ``av_plane``, on which the ``mitral_annulus``,
  ``tricuspid_annulus``, ``aortic_orifice`` and ``pulmonary_orifice`` node sets lie) fixed by
  its face trace (positions and in-plane derivatives: the paper's rigid base; on the
  four-chamber heart the ventricles hang below it and the atria stand on it, both free to turn
  about it). Not ``{type: valve_plane}`` on the annulus node sets: the templates' annuli are
  rims of one flat plane, whose other nodes would then float;
- the R1 closed loop with the FE heart's overrides
  (:data:`~shared.physiology.defaults.R1_OVERRIDES`), every cavity named lv/rv/la/ra an FE chamber;
- the step policy of :data:`~shared.physiology.defaults.TIME_STEPS` and the coupled secant in
  the coupled steps (modified Newton with a multisecant memory kept across steps and cost-based
  refactorisation, solver_service/mechanics/coupled_secant.py) at a relative residual of 1e-3
  (the volume criterion stays 1e-6): the beat's metrics move linearly with it and by little
  (biventricular beat, 1e-5 -> 1e-3: 903 -> 447 iterations, EDV/ESV within 6e-4 mL, peak
  pressures and work within 0.0002 %, a hundredth of a tenth of issue 21's bounds); on the
  four-chamber beat 15 instead of 110 factorisations and 643 instead of 1 410 iterations against
  modified Newton at 1e-8 (docs/performance.md, "Third pass").
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..physiology import defaults, fibres
from .errors import DocumentError
from .mesh_document import MeshDocument
from .simulation_request import FORMAT, SimulationRequest
from .valve_plane import valve_plane_constraints, valve_plane_face_set

FE_CHAMBER_NAMES = ("lv", "rv", "la", "ra")
# the atria's element sets: stiffer (beat_materials) and activated earlier (build_beat_request)
ATRIAL_SETS = ("LA", "RA")
# CPU seconds per element per time step of a beat (one core, the coupled secant, one BLAS
# thread): one-beat CPU time over elements x steps of benchmarks/beat_speed.py's beats on these
# defaults, quiet (docs/performance.md, "Quiet rerun, seventh session"): four-chamber coarse
# 46.7 s / (230 elements x 214 steps) = 0.95 ms, biventricular coarse 14.6 s / (63 x 194) = 1.19 ms
# (a smaller mesh carries the same per-step overhead). The estimate uses 1.1 ms: within about 15 %
# of both; wall time on a loaded machine is longer.
CPU_S_PER_ELEMENT_STEP = 0.0011
# Coupled-step solver: the coupled secant (see the module docstring), relative residual 1e-3.
SOLVER = {"max_iterations": 20, "rtol": 1e-3, "linear_solver": "auto", "strategy": "secant"}


@dataclass(frozen=True)
class BeatChoices:
    """What a user chooses for a heartbeat; every default is :mod:`shared.physiology.defaults`'.

    Attributes
    ----------
    beats : int
        Beats to run (the run stops earlier at a periodic steady state).
    heart_rate_bpm : float
        Heart rate (beats/min), within ``HEART_RATE.min_bpm`` .. ``max_bpm``.
    dt_s, dt_max_s, relaxed_after_s : float
        Time-step policy (s), see :class:`~shared.physiology.defaults.TimeSteps`.
    sigma_scale, c_rest : float
        Lumens σ_act scale and diastolic contractility (dimensionless).
    infarct_set : str or None
        Element set whose contractility is scaled by ``infarct_scale`` (None: a healthy heart).
    infarct_scale : float
        Contractility scale in the infarct (dimensionless, 0.1: the paper's acute infarct).
    fixed_face_set : str or None
        Face set held fixed; None: the mesh's valve plane (:func:`valve_plane_face_set`).
    valve_plane : str
        How that face set is held, one of :data:`VALVE_PLANE_MOTIONS` (:func:`valve_plane_constraints`).
    fe_chambers : dict or None
        ``{chamber: cavity}``; None: every cavity named lv, rv, la or ra.
    prerun_beats : int
        0D beats of R1 before the FE beat.
    fit : str
        ``beat.circulation.fit``: ``none``, ``first-beat`` or ``every-beat``.
    circulation : dict or None
        R1 overrides (nested field names); None: ``R1_OVERRIDES``; ``{}``: R1's own parameters.
    state_every_ms : float
        Playback states every so many ms.
    materials : tuple of (element set, parameters)
        Per-region Holzapfel–Ogden laws on top of the defaults (kPa and exponents).
    helix_deg : (float, float)
        Fibre helix angle (degrees) at the endocardium and the epicardium.
    transverse_directions : str
        Cross-fibre directions of the active stress's transverse fraction: ``sheet_and_normal``
        or ``sheet`` (the in-plane cross-fibre direction only; ``beat.active``).
    pericardium_kpa_per_mm : float
        Stiffness (kPa/mm) of the pericardium's normal spring on the face set ``epicardium``
        (``beat.pericardium``); 0: none.
    base_spring_kpa_per_mm : float
        Stiffness (kPa/mm) of a normal spring on the valve plane (``beat.base_spring``), with
        ``valve_plane`` ``free``: a spring-held base; 0: none.
    base_tether_kpa_per_mm : float
        Stiffness (kPa/mm) of a spring in the valve plane's own directions
        (``beat.base_tether``): the atria and the aortic root holding the base in its plane while
        it moves along the axis (with ``valve_plane`` ``translating``); 0: none.
    pericardium_taper : (float, float)
        ``(full_to, zero_from)``: the stiffness is full up to that fraction of the apex → base
        height and zero from the second, linear between; ``(1, 1)``: uniform.
    lid_load : bool
        The closed valves' lid (``beat.lid_load``): each FE cavity's pressure on its orifice,
        carried by the rim, so that a free or spring-held base is in equilibrium; False: the
        base's constraint carries it.
    annulus_stiffness_n : float
        Hoop stiffness ``EA`` (N) of the fibrous annulus along each FE cavity's rim
        (``beat.annulus``); 0: none.
    steady_state_ml : float or None
        ``beat.steady_state_ml``: the run stops once every FE chamber's EDV changed by less than
        this (mL) from the previous beat; None: the parser's default (1 mL), not written.
    steady_state_pct : float or None
        ``beat.steady_state_pct``: a stricter steady state, also every FE chamber's stroke work
        and peak pressure within this (%) of the previous beat's; None: no such criterion.
    metadata : dict
        Provenance written into the request (not part of its digest).
    """

    beats: int = 1
    heart_rate_bpm: float = defaults.HEART_RATE.default_bpm
    dt_s: float = defaults.TIME_STEPS.dt_s
    dt_max_s: float = defaults.TIME_STEPS.dt_max_s
    relaxed_after_s: float = defaults.TIME_STEPS.relaxed_after_s
    sigma_scale: float = defaults.ACTIVE.sigma_scale
    c_rest: float = defaults.ACTIVE.c_rest
    infarct_set: str | None = None
    infarct_scale: float = defaults.INFARCT_SCALE
    fixed_face_set: str | None = None
    valve_plane: str = "fixed"
    fe_chambers: dict[str, str] | None = None
    prerun_beats: int = defaults.PRERUN_BEATS
    fit: str = "first-beat"
    circulation: dict[str, Any] | None = None
    state_every_ms: float = 10.0
    materials: tuple[tuple[str, dict[str, float]], ...] = ()
    helix_deg: tuple[float, float] = (60.0, -60.0)
    transverse_directions: str = defaults.ACTIVE.transverse_directions
    pericardium_kpa_per_mm: float = 0.0
    pericardium_taper: tuple[float, float] = (1.0, 1.0)
    base_spring_kpa_per_mm: float = 0.0
    base_tether_kpa_per_mm: float = 0.0
    lid_load: bool = False
    annulus_stiffness_n: float = 0.0
    steady_state_ml: float | None = None
    steady_state_pct: float | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def with_(self, **changes: Any) -> BeatChoices:
        """A copy with some choices changed."""
        return replace(self, **changes)


def with_beat_fibres(mesh: MeshDocument, helix_deg: tuple[float, float] = (60.0, -60.0)) -> MeshDocument:
    """The mesh with nodal fibre frames: its own if it has them, else the helix rule of its chambers.

    The chambers are those of its template (``metadata.template.name``), else recognised by their
    element and face sets (:data:`shared.physiology.fibres.TEMPLATE_CHAMBERS`: an LV with
    ``endocardium``/``epicardium``, a biventricular or four-chamber heart by its ``lv_``/``rv_``/
    ``la_``/``ra_endocardium``); an LV-only mesh without an ``LV`` element set gets one (all its
    elements). Deterministic: the same mesh and angles give the same frames.
    """
    if fibres.FIELD in mesh.node_fields:
        return mesh
    rule = fibres.HelixRule(endo_deg=float(helix_deg[0]), epi_deg=float(helix_deg[1]))
    template = mesh.metadata.get("template")
    if isinstance(template, dict) and template.get("name") in fibres.TEMPLATE_CHAMBERS:
        return fibres.with_template_fibres(mesh, rule)
    if "LV" not in mesh.element_sets and all(f in mesh.face_sets for f in ("endocardium", "epicardium")):
        # an LV-only mesh whose element set is not named: every element is the LV
        mesh = replace(mesh, element_sets={**mesh.element_sets, "LV": np.arange(mesh.n_elements)})
    for chambers in fibres.TEMPLATE_CHAMBERS.values():
        if all(
            ch.element_set in mesh.element_sets and all(f in mesh.face_sets for f in (*ch.endo, *ch.epi))
            for ch in chambers
        ):
            frames = fibres.heart_frames(mesh, chambers, rule)
            meta = {
                "helix_endo_deg": rule.endo_deg,
                "helix_epi_deg": rule.epi_deg,
                "chambers": [c.element_set for c in chambers],
            }
            return fibres.with_frames(mesh, frames, rule.long_axis, meta)
    raise DocumentError(
        "fibres",
        "no fibre rule for this mesh: give it face sets endocardium/epicardium (LV) or "
        "lv_endocardium/rv_endocardium/epicardium (biventricular), or nodal fibre frames",
    )


def steps_per_beat(choices: BeatChoices, atria: bool = False) -> int:
    """Time steps of one beat under the step policy (an estimate: valve events add a few).

    The step is ``dt_s`` while an activation is younger than ``relaxed_after_s`` (the atria's,
    ``atria``, starts ``-ATRIAL_ONSET_S`` earlier) and ``dt_max_s`` for the rest of the cycle.
    Measured: 194 steps per beat on the LV and biventricular hearts at 75 bpm (formula 192).
    """
    cycle = defaults.cycle_length_s(choices.heart_rate_bpm)
    held = min(cycle, choices.relaxed_after_s + (-defaults.ATRIAL_ONSET_S if atria else 0.0))
    # ceil, less a round-off's worth: 0.45 s / 6 ms is 75.00000000000001 in floating point
    return int(np.ceil(held / choices.dt_s - 1e-9) + np.ceil((cycle - held) / choices.dt_max_s - 1e-9))


def estimated_cpu_s(n_elements: int, choices: BeatChoices, atria: bool = False) -> float:
    """Estimated CPU seconds of the FE beats (:data:`CPU_S_PER_ELEMENT_STEP` x elements x steps)."""
    return CPU_S_PER_ELEMENT_STEP * n_elements * steps_per_beat(choices, atria) * choices.beats


def _chambers(mesh: MeshDocument, choices: BeatChoices) -> dict[str, str]:
    if not mesh.cavities:
        raise DocumentError("cavities", "the mesh has no cavity to couple (mark its endocardial face set)")
    given = choices.fe_chambers
    chambers = dict(given) if given else {k: k for k in mesh.cavities if k in FE_CHAMBER_NAMES}
    if not chambers:
        raise DocumentError(
            "fe_chambers", f"no cavity named lv, rv, la or ra; the mesh has {sorted(mesh.cavities)}"
        )
    for chamber, cavity in chambers.items():
        if cavity not in mesh.cavities:
            raise DocumentError(
                f"fe_chambers.{chamber}", f"unknown cavity {cavity!r}; the mesh has {sorted(mesh.cavities)}"
            )
    return chambers


def _check_choices(mesh: MeshDocument, choices: BeatChoices) -> str:
    """The face set to fix; DocumentError naming the first bad choice."""
    rate = defaults.HEART_RATE
    if (
        not rate.min_bpm <= choices.heart_rate_bpm
        or defaults.cycle_length_s(choices.heart_rate_bpm) < rate.min_cycle_s
    ):
        raise DocumentError(
            "beat.heart_rate_bpm",
            f"must be in [{rate.min_bpm:g}, {rate.max_bpm:g}] bpm, got {choices.heart_rate_bpm!r}",
        )
    problem = defaults.TIME_STEPS.problem(choices.dt_s, choices.dt_max_s)
    if problem is not None:
        raise DocumentError(*problem)
    fixed = valve_plane_face_set(mesh) if choices.fixed_face_set is None else choices.fixed_face_set
    if fixed not in mesh.face_sets:
        raise DocumentError(
            "constraints", f"face set {fixed!r} to fix is missing; the mesh has {sorted(mesh.face_sets)}"
        )
    if choices.infarct_set is not None and choices.infarct_set not in mesh.element_sets:
        raise DocumentError(
            "infarct_set",
            f"unknown region {choices.infarct_set!r}; the mesh has {sorted(mesh.element_sets)} "
            "(mark one from a selection)",
        )
    if choices.valve_plane in ("free", "translating") and not (
        choices.pericardium_kpa_per_mm > 0.0 or choices.base_spring_kpa_per_mm > 0.0
    ):
        raise DocumentError(
            "beat.valve_plane",
            f"a {choices.valve_plane} valve plane needs a pericardium or a base spring "
            "(pericardium_kpa_per_mm or "
            "base_spring_kpa_per_mm > 0) to hold the heart along its axis",
        )
    if choices.pericardium_kpa_per_mm > 0.0 and "epicardium" not in mesh.face_sets:
        raise DocumentError(
            "beat.pericardium.face_set",
            f"the pericardium acts on face set 'epicardium'; the mesh has {sorted(mesh.face_sets)}",
        )
    for region, _ in choices.materials:
        if region not in mesh.element_sets:
            raise DocumentError(
                "materials", f"unknown region {region!r}; the mesh has {sorted(mesh.element_sets)}"
            )
    return fixed


def _plain(a: Any) -> Any:
    if isinstance(a, np.ndarray):
        return a.tolist()
    if isinstance(a, np.generic):
        return a.item()
    raise TypeError(type(a))


def beat_materials(
    mesh: MeshDocument, regions: tuple[tuple[str, dict[str, float]], ...] = ()
) -> list[dict[str, Any]]:
    """The beat's passive laws of ``mesh``: its request's ``materials`` list.

    Reduced Holzapfel–Ogden :data:`~shared.physiology.defaults.HO_JAFARI` everywhere, the
    element sets :data:`ATRIAL_SETS` the mesh has stiffened by ``ATRIAL_STIFFENING``, then the
    per-region laws ``regions`` ((element set, HO parameters in kPa), :attr:`BeatChoices.materials`)
    on top: a later entry governs the elements it covers. The beat and the unloading
    (:func:`solver_service.unloading.unload.passive_model`) both take their laws from here, so an
    unloaded reference is the reference of the heart that beats.
    """
    ho = defaults.HO_JAFARI
    mats = [{"element_set": None, "model": "holzapfel_ogden", "parameters": ho.parameters()}]
    for atrium in ATRIAL_SETS:
        if atrium in mesh.element_sets:
            stiff = ho.stiffened(defaults.ATRIAL_STIFFENING).parameters()
            mats.append({"element_set": atrium, "model": "holzapfel_ogden", "parameters": stiff})
    for region, params in regions:
        mats.append({"element_set": region, "model": "holzapfel_ogden", "parameters": dict(params)})
    return mats


def build_beat_request(mesh: MeshDocument, choices: BeatChoices | None = None) -> dict[str, Any]:
    """The validated ``protocol: beat`` request mapping of a heart mesh and the user's choices.

    Parameters
    ----------
    mesh : MeshDocument
        With cavities (lv/rv/la/ra become FE chambers unless ``choices.fe_chambers`` says
        otherwise), the face set to fix (default its valve plane) and the element sets named in
        the choices.
    choices : BeatChoices, optional
        Default :class:`BeatChoices()`: one healthy beat on the defaults.

    Returns
    -------
    dict
        ``SimulationRequest.from_dict(...).to_dict()``: JSON-ready apart from numpy arrays.

    Raises
    ------
    DocumentError
        Naming the field (``beat.dt_max_s``, ``infarct_set``, ``constraints``, …) of a bad choice.
    """
    choices = BeatChoices() if choices is None else choices
    fixed = _check_choices(mesh, choices)
    chambers = _chambers(mesh, choices)
    circ = json.loads(
        json.dumps(defaults.r1_overrides() if choices.circulation is None else choices.circulation)
    )
    fibred = with_beat_fibres(mesh, choices.helix_deg)
    constraints, pins = valve_plane_constraints(mesh, fixed, choices.valve_plane)
    if pins:
        fibred = replace(fibred, node_sets={**fibred.node_sets, **pins})
    mats = beat_materials(mesh, choices.materials)
    activation: list[dict[str, Any]] = [{"element_set": None, "onset_s": defaults.VENTRICULAR_ONSET_S}]
    for atrium in ATRIAL_SETS:
        if atrium in mesh.element_sets:
            activation.append({"element_set": atrium, "onset_s": defaults.ATRIAL_ONSET_S})
    active: dict[str, Any] = {
        "model": "lumens",
        "parameters": {"c_rest": float(choices.c_rest)},
        "sigma_scale": float(choices.sigma_scale),
        "transverse_fraction": defaults.ACTIVE.transverse_fraction,
    }
    if choices.transverse_directions != defaults.ACTIVE.transverse_directions:
        active["transverse_directions"] = choices.transverse_directions
    if choices.infarct_set is not None:
        active["contractility"] = [
            {"element_set": choices.infarct_set, "scale": float(choices.infarct_scale)}
        ]
    data = {
        "format": FORMAT,
        "version": 1,
        "mesh": json.loads(json.dumps(fibred.to_dict(), default=_plain)),
        "materials": mats,
        "incompressibility": {"method": "mixed", "pressure": "continuous"},
        "fibres": {"rule": "nodal"},
        "constraints": constraints,
        "load_steps": {"count": 4, "max_cuts": 6},
        "solver": dict(SOLVER),
        "protocol": "beat",
        "beat": {
            "version": 1,
            "heart_rate_bpm": float(choices.heart_rate_bpm),
            "beats": int(choices.beats),
            "dt_s": float(choices.dt_s),
            "dt_max_s": float(choices.dt_max_s),
            "relaxed_after_s": float(choices.relaxed_after_s),
            "activation": activation,
            "active": active,
            "circulation": {
                "model": "R1",
                "prerun_beats": int(choices.prerun_beats),
                "fit": str(choices.fit),
                "parameters": circ,
            },
            "fe_chambers": chambers,
            "output": {"state_every_ms": float(choices.state_every_ms)},
            **(
                {
                    "pericardium": {
                        "face_set": "epicardium",
                        "stiffness_kpa_per_mm": float(choices.pericardium_kpa_per_mm),
                        "full_to": float(choices.pericardium_taper[0]),
                        "zero_from": float(choices.pericardium_taper[1]),
                    }
                }
                if choices.pericardium_kpa_per_mm > 0.0
                else {}
            ),
            **(
                {
                    "base_spring": {
                        "face_set": fixed,
                        "stiffness_kpa_per_mm": float(choices.base_spring_kpa_per_mm),
                    }
                }
                if choices.base_spring_kpa_per_mm > 0.0
                else {}
            ),
            **(
                {
                    "base_tether": {
                        "face_set": fixed,
                        "stiffness_kpa_per_mm": float(choices.base_tether_kpa_per_mm),
                    }
                }
                if choices.base_tether_kpa_per_mm > 0.0
                else {}
            ),
            **({"lid_load": True} if choices.lid_load else {}),
            **(
                {"annulus": {"stiffness_n": float(choices.annulus_stiffness_n)}}
                if choices.annulus_stiffness_n > 0.0
                else {}
            ),
            # only when chosen: the requests written before them keep their digest
            **{
                k: float(v)
                for k, v in (
                    ("steady_state_ml", choices.steady_state_ml),
                    ("steady_state_pct", choices.steady_state_pct),
                )
                if v is not None
            },
        },
        "metadata": {
            **choices.metadata,
            "valve_planes": (
                f"face set {fixed!r} fixed (positions and in-plane derivatives)"
                if choices.valve_plane == "fixed"
                else f"face set {fixed!r} sliding (normal component held; apex and one node pinned in plane)"
                if choices.valve_plane == "sliding"
                else f"face set {fixed!r} translating (flat, one axial unknown; apex and two nodes pinned)"
                if choices.valve_plane == "translating"
                else f"face set {fixed!r} free (apex and one node pinned in plane)"
            ),
        },
    }
    return SimulationRequest.from_dict(data).to_dict()


__all__ = [
    "CPU_S_PER_ELEMENT_STEP",
    "SOLVER",
    "BeatChoices",
    "build_beat_request",
    "estimated_cpu_s",
    "steps_per_beat",
    "with_beat_fibres",
]
