"""The fixed parts of a beat run, built once from the request (protocols/beat.py).

:class:`BeatModel` holds the FE setup with its cavity loads, the R1 parameters, the Lumens
parameters, the activation onsets and contractility per Gauss point; :func:`build_beat`
validates and assembles it (DocumentError with the field path for a bad request). The Newton
options of the inflation and of the coupled steps are read from the request's ``solver`` block
here too (:func:`newton_options`, :func:`inflation_options`, :func:`coupling_options`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from shared.numerics.cavity import cavity_plan

from ..circulation.parameters import R1Parameters
from ..fem.faces import face_groups
from ..mechanics import lumens as lm
from ..mechanics.coupled_body import FEBody
from ..mechanics.coupling import coupled_options
from ..mechanics.newton import NewtonOptions
from ..mechanics.problem import PressureLoad

if TYPE_CHECKING:
    from ..mechanics.setup import Setup


@dataclass
class BeatModel:
    """Everything fixed of a beat run (built once from the request; see :func:`build_beat`)."""

    setup: Setup
    body: FEBody
    chambers: tuple[str, ...]  # FE chambers, R1 names, request order
    cavities: dict[str, str]  # chamber -> mesh cavity name
    params: R1Parameters
    lumens: lm.LumensParameters | None
    contractility: NDArray[np.float64]  # (E, q) scale per Gauss point
    onset: NDArray[np.float64]  # (E, q) activation onset (s)
    eta: float
    cycle: float
    # chamber -> its activation onset within the cycle (s, [0, T)): the earliest of its wall
    # elements' (those of its cavity faces), so the ventricles' 0 under atria at T − 0.12 s
    chamber_onset: dict[str, float] = dataclasses.field(default_factory=dict)
    beat: dict = dataclasses.field(default_factory=dict)  # the request's (parsed) beat block


def _elements(mesh, name, path):
    if name is None:
        return np.arange(mesh.n_elements)
    if name not in mesh.element_sets:
        raise DocumentError(path, f"unknown element set {name!r}; the mesh has {sorted(mesh.element_sets)}")
    return mesh.element_sets[name]


def circulation_parameters(beat: dict) -> R1Parameters:
    """R1 parameters of a beat block: defaults, overrides, the block's heart rate and initial state."""
    circ = beat["circulation"]
    over = dict(circ["parameters"])
    if "heart_rate" in over:
        raise DocumentError(
            "beat.circulation.parameters.heart_rate", "set beat.heart_rate_bpm (or cycle_length_s) instead"
        )
    over["heart_rate"] = 60.0 / beat["cycle_length_s"]
    if circ["initial_state"]:
        over["initial"] = {**over.get("initial", {}), **circ["initial_state"]}
    return R1Parameters.from_dict(over, path="beat.circulation.parameters")


def build_beat(request: SimulationRequest) -> BeatModel:
    """Validate and assemble a beat request (raises DocumentError with the field path)."""
    from ..mechanics.setup import build

    beat = request.beat
    if beat is None:
        raise DocumentError("beat", "a beat request needs its beat block (protocol: beat)")
    setup = build(request)
    mesh, problem = setup.mesh, setup.problem
    order = request.quadrature["order"]
    chambers, cavities, plans, loads = [], {}, [], []
    for ch, cav in beat["fe_chambers"].items():
        if cav not in mesh.cavities:
            raise DocumentError(
                f"beat.fe_chambers.{ch}", f"unknown cavity {cav!r}; the mesh has {sorted(mesh.cavities)}"
            )
        faces = mesh.face_sets[mesh.cavities[cav]]
        name = f"cavity.{ch}"
        problem.pressures.append(PressureLoad(name, face_groups(faces, order), 0.0))
        chambers.append(ch)
        cavities[ch] = cav
        plans.append(cavity_plan(mesh.elements, faces))
        loads.append(name)
    E, q = problem.space.dV.shape
    onset = np.zeros((E, q))
    for i, a in enumerate(beat["activation"]):
        onset[_elements(mesh, a["element_set"], f"beat.activation[{i}].element_set")] = a["onset_s"]
    contractility = np.ones((E, q))
    for i, c in enumerate(beat["active"]["contractility"]):
        els = _elements(mesh, c["element_set"], f"beat.active.contractility[{i}].element_set")
        contractility[els] = c["scale"]
    lp = None
    if beat["active"]["model"] == "lumens":
        if problem.frames is None:
            raise DocumentError("fibres.rule", "the Lumens active stress acts along fibres; set fibres.rule")
        try:
            lp = lm.LumensParameters(
                **beat["active"]["parameters"],
                sigma_scale=beat["active"]["sigma_scale"],
                c_update=beat["active"].get("c_update", "euler"),
            )
        except ValueError as exc:
            raise DocumentError("beat.active.parameters", str(exc)) from None
    params = circulation_parameters(beat)
    cycle = beat["cycle_length_s"]
    chamber_onset = {
        ch: float(np.mod(onset[np.unique(mesh.face_sets[mesh.cavities[cav]][:, 0])], cycle).min())
        for ch, cav in cavities.items()
    }
    return BeatModel(
        setup,
        FEBody(problem, loads, plans),
        tuple(chambers),
        cavities,
        params,
        lp,
        contractility,
        onset,
        beat["active"]["transverse_fraction"],
        cycle,
        chamber_onset,
        beat,
    )


def newton_options(sv: dict) -> NewtonOptions:
    extra = {
        k: sv[k]
        for k in (
            "strategy",
            "krylov_max",
            "krylov_rtol",
            "refactor_after",
            "refactor_rate",
            "secant_window",
            "secant_factor_cost",
            "secant_finish",
        )
        if k in sv
    }
    if extra.get("strategy", "auto") == "auto":
        # full Newton in a beat: no linear-solver state carried between time steps, so a run
        # stopped and resumed repeats the uninterrupted one's iterations (tests/solver/
        # test_beat_resume.py); Newton-Krylov is the request's explicit choice there
        extra["strategy"] = "newton"
    return NewtonOptions(
        max_iterations=sv["max_iterations"], rtol=sv["rtol"], line_search=sv["line_search"], **extra
    )


def inflation_options(sv: dict) -> NewtonOptions:
    """The passive inflation's Newton options: the request's (:func:`newton_options`), except
    that ``modified-newton`` runs as ``secant``, its static form with the multisecant memory
    and cost-based refactorisation (newton.py). Modified Newton's per-iteration contraction
    test refactorised the inflating four-chamber heart 22 times in 4 load steps (50
    iterations); secant reached the same state (cavity volumes equal to 1e-6 mL) with 5
    factorisations and 62 iterations, 8.8 s of CPU instead of 22.4 s. The inflation runs once
    per run, before the time loop (a resumed run skips it), so no state carries over."""
    opts = newton_options(sv)
    if opts.strategy == "modified-newton":
        opts = dataclasses.replace(opts, strategy="secant")
    return opts


def coupling_options(sv: dict) -> NewtonOptions:
    """The coupled steps' options of the request's ``solver`` block: its strategy, each the
    bordered analogue of newton.py's (secant: :mod:`~..mechanics.coupled_secant`); auto is full
    Newton, as in the static parts of a beat (see :func:`newton_options`)."""
    strategy = sv.get("strategy", "auto")
    if strategy == "auto":
        strategy = "newton"
    extra = {
        k: sv[k] for k in ("refactor_rate", "anderson", "secant_window", "secant_factor_cost") if k in sv
    }
    return coupled_options(max_iterations=sv["max_iterations"], rtol=sv["rtol"], strategy=strategy, **extra)
