"""The heartbeat protocol: FE chambers coupled to the R1 closed loop, beat after beat.

Sequence (``../shared/docs/physiology.md`` §2–§3, §5.1):

1. **0D pre-run** (§3.1 recommendation): R1 alone with its elastance ventricles for
   ``circulation.prerun_beats`` beats from its initial state, ending at a ventricular onset
   (t = 0 of the FE run, end diastole).
2. **Passive inflation**: each FE cavity is load-stepped to the pre-run's end-diastolic
   pressure of its chamber, with the Lumens rest tension (C = C_rest, Lsc = Ls − Lse_iso,
   §2.1 "initial state") along the fibres. The 0D chamber volumes are then set to the FE
   volumes, the difference taken from the systemic veins so that the total blood volume is
   unchanged, and the Lumens history starts from the inflated state.
3. **Time loop**: every step solves the bordered 3D–0D Newton
   (:mod:`solver_service.mechanics.coupling`, scheme C of §3.4) with the Lumens stress at
   every Gauss point (:mod:`solver_service.mechanics.lumens`, history committed only on a
   converged step) and the backward-Euler R1 step inside. A failed step is discarded (FE
   state, Lumens history, 0D state) and retried with half the step, ``max_cuts`` times in a
   row, then the run fails with a structured report (step, t, residuals, worst element).
   Step size: ``dt_s`` while any activation is younger than ``relaxed_after_s`` or a valve
   changed state in the last step; otherwise the step doubles up to ``dt_max_s``; steps
   never cross an activation onset (FE element sets or the 0D atria) or a beat boundary.
4. **Beats**: metrics per beat and chamber (EDV, ESV, SV, EF, peak p, EDP, W = −∮ p dV);
   the run stops after ``beats`` or when every FE chamber's EDV changed by less than
   ``steady_state_ml`` from the previous beat.
5. **Fit** (``circulation.fit: first-beat``): the pre-run's elastance LV is not the FE heart
   (R1's LV fills to 129 mL and ejects 71 mL; the human FE LV 79 and 35), so the 0D RV
   out-pumps the FE LV and EDV drifts beat after beat. After beat 1 each FE ventricle's
   §3.1 law (emin through its ED point, eact over φ > 0.5, v0 kept) is fitted to its FE beat
   (:func:`fit_elastance`) and R1 is re-run ``prerun_beats`` beats from the current
   volumes with the fitted chambers (:func:`reseed`); its end state, with the FE volumes
   and pressures put back (blood volume conserved), starts beat 2.

Progress dicts (between Newton iterations and after every accepted step): ``beat``, ``t``,
``cycle_time``, ``phase`` (the first FE chamber's label, :func:`_phase`: filling, diastasis,
isovolumic contraction, ejection, isovolumic relaxation; atrial for an FE atrium), ``step``,
``newton_iteration``, ``residual``, ``volume_error``, ``cavities`` ({chamber: {p_mmHg,
V_mL}}), ``accepted``, ``elapsed_s``. ``should_stop`` is polled between steps.
"""

from __future__ import annotations

import dataclasses
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from shared.cavity import cavity_plan, volume
from shared.errors import DocumentError
from shared.simulation_request import SimulationRequest
from shared.solution_document import SolutionDocument

from ..circulation import r1
from ..circulation.metrics import MMHG_TO_KPA, chamber_metrics
from ..circulation.parameters import R1Parameters
from ..fem.faces import face_groups
from ..fem.kinematics import deformation_gradient
from ..mechanics import load_stepping, step_control
from ..mechanics import lumens as lm
from ..mechanics.active_stress import fibre_invariant
from ..mechanics.coupling import CouplingOptions, FEBody, solve_step
from ..mechanics.linear_solver import LinearSolver
from ..mechanics.newton import NewtonOptions
from ..mechanics.problem import PressureLoad
from .zero_d import ML_TO_MM3, CirculationStep

Progress = Callable[[dict], None]
IN_VALVE = {"lv": "mv", "rv": "tv"}
RESEED_BEATS = 30  # R1 alone with fitted chambers: within 0.01 mL of periodic after 20 beats
OUT_VALVE = {"lv": "av", "rv": "pvv"}


@dataclass
class BeatModel:
    """Everything fixed of a beat run (built once from the request; see :func:`build_beat`)."""

    setup: object  # solver_service.mechanics.setup.Setup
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

    setup = build(request)
    mesh, problem = setup.mesh, setup.problem
    beat = request.beat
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
    )


def fibre_stretch_invariant(problem, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """I4 = f·C f (E, q) at full unknowns x."""
    E = problem.space.n_elements
    ue = problem.dofmap.gather(x)[:, :192].reshape(E, 64, 3)
    F = deformation_gradient(problem.space.G, ue)
    return fibre_invariant(problem.frames, np.einsum("eqkI,eqkJ->eqIJ", F, F))


def rest_law(lp: lm.LumensParameters, contractility: NDArray[np.float64]):
    """Lumens at rest (C = C_rest, Lsc = Ls − Lse_iso): σ = σ_act s C_rest (Ls − Lse_iso − Lsc0)."""

    def law(i4):
        stretch = np.sqrt(i4)
        ls = lp.ls_ref * stretch
        k = lp.sigma_act * lp.sigma_scale * lp.c_rest * contractility
        on = ls - lp.lse_iso > lp.lsc0
        sigma = np.where(on, k * (ls - lp.lse_iso - lp.lsc0), 0.0)
        return sigma, np.where(on, k, 0.0) * lp.ls_ref / (2.0 * stretch)

    return law


def _newton_options(sv: dict) -> NewtonOptions:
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


def _inflation_options(sv: dict) -> NewtonOptions:
    """The passive inflation's Newton options: the request's (:func:`_newton_options`), except
    that ``modified-newton`` runs as ``secant``, its static form with the multisecant memory
    and cost-based refactorisation (newton.py). Modified Newton's per-iteration contraction
    test refactorised the inflating four-chamber heart 22 times in 4 load steps (50
    iterations); secant reached the same state (cavity volumes equal to 1e-6 mL) with 5
    factorisations and 62 iterations, 8.8 s of CPU instead of 22.4 s. The inflation runs once
    per run, before the time loop (a resumed run skips it), so no state carries over."""
    opts = _newton_options(sv)
    if opts.strategy == "modified-newton":
        opts = dataclasses.replace(opts, strategy="secant")
    return opts


def _coupling_options(sv: dict) -> CouplingOptions:
    """The coupled steps' options of the request's ``solver`` block: its strategy, each the
    bordered analogue of newton.py's (secant: :mod:`~..mechanics.coupled_secant`); auto is full
    Newton, as in the static parts of a beat (see :func:`_newton_options`)."""
    strategy = sv.get("strategy", "auto")
    if strategy == "auto":
        strategy = "newton"
    extra = {
        k: sv[k] for k in ("refactor_rate", "anderson", "secant_window", "secant_factor_cost") if k in sv
    }
    return CouplingOptions(max_iterations=sv["max_iterations"], rtol=sv["rtol"], strategy=strategy, **extra)


def _prerun(params: R1Parameters, beats: int, cycle: float) -> tuple[r1.R1State, dict]:
    n = max(1, round(cycle / 1e-3))
    dt = cycle / n
    state = r1.initial_state(params)
    info = {"beats": beats, "dt_s": dt}
    if beats:
        tr = r1.run(params, beats=beats, dt=dt, scheme="be")
        state = r1.state_from_volumes(tr.volumes[-1], 0.0, params)
        from ..circulation.metrics import loop_summary

        last = loop_summary(tr, beats - 1)
        info["last_beat"] = {k: float(v) for k, v in last.items() if k.startswith(("lv_", "rv_"))}
    return state, info


def fit_elastance(t, v_ml, p_mmhg, block, cycle: float) -> dict[str, float]:
    """The §3.1 chamber law p = (emin + eact·φ(t))·(V − v0) fitted to one FE beat (mmHg, mL).

    ``v0`` stays the block's (R1's 10 mL for the LV): the FE heart's end-systolic volume lies
    below its unloaded cavity volume, so a line through the FE EDPVR's own intercept would put
    end systole at V < v0. ``emin`` is the secant through the FE end-diastolic point (the
    beat's last sample, t = kT: the next beat's ventricular onset): EDP/(EDV − v0), so the fitted
    chamber fills to the FE EDV at the FE EDP. ``eact``: least squares of
    p − emin·(V − v0) = eact·φ(t)·(V − v0) over the samples with φ > 0.5 (the ESPVR side), φ
    the block's own activation pulse. Arrays (n,) of one beat; ``block`` an
    :class:`~solver_service.circulation.parameters.Elastance`.
    """
    from ..circulation.activation import activation

    t, v, p = (np.asarray(a, dtype=float) for a in (t, v_ml, p_mmhg))
    v0 = float(block.v0)
    if not (v[-1] > v0 and p[-1] > 0):
        raise ValueError(f"the end-diastolic point ({v[-1]!r} mL, {p[-1]!r} mmHg) is not above v0 = {v0} mL")
    emin = float(p[-1] / (v[-1] - v0))
    phi = activation(t, block.onset, block.contraction, block.relaxation, cycle)
    act = phi > 0.5
    a = phi[act] * (v[act] - v0)
    eact = float(np.dot(a, p[act] - emin * (v[act] - v0)) / np.dot(a, a))
    if not eact > 0:
        raise ValueError(f"the fitted active elastance is not positive ({eact!r} mmHg/mL)")
    return {"emin": emin, "eact": eact, "v0": v0}


def reseed(
    state: r1.R1State, params: R1Parameters, fits: dict, beats: int, cycle: float, chambers, v_ml, p_mmhg
):
    """The circulation re-initialised for the fitted FE chambers (the ``fit: first-beat`` rule).

    R1 runs ``beats`` beats from the current compartment volumes with each FE chamber replaced
    by its fitted elastance law (:func:`fit_elastance`); its end state (a beat boundary) gets
    the FE chamber volumes and pressures back, the volume difference taken from the systemic
    veins, so the total blood volume is unchanged (:func:`_with_fe_chambers`).
    """
    over = params.to_dict()
    for ch, f in fits.items():
        over[ch] = {**over[ch], **f}
    fitted = R1Parameters.from_dict(over, path="beat.circulation.fit")
    n = max(1, round(cycle / 1e-3))
    tr = r1.run(
        fitted,
        beats=beats,
        dt=cycle / n,
        scheme="be",
        state0=r1.state_from_volumes(state.volumes, 0.0, fitted),
    )
    seeded = r1.state_from_volumes(tr.volumes[-1], state.t, params)
    return _with_fe_chambers(seeded, params, chambers, v_ml, p_mmhg)


def _with_fe_chambers(state: r1.R1State, params, chambers, v_ml, p_mmhg) -> r1.R1State:
    """The 0D state with FE chamber volumes (conserving total blood volume through SV) and pressures."""
    v = state.volumes.copy()
    for ch, vol in zip(chambers, v_ml, strict=True):
        k = r1.COMPARTMENTS.index(ch)
        v[r1.COMPARTMENTS.index("sv")] -= vol - v[k]
        v[k] = vol
    p = r1.pressures(v, state.t, params)
    for ch, pr in zip(chambers, p_mmhg, strict=True):
        p[r1.COMPARTMENTS.index(ch)] = pr
    q = r1.flows(p, params)
    return r1.R1State(state.t, v, p, q, q[[0, 1, 4, 5]] > 0.0)


PHASES = ("filling", "diastasis", "isovolumic contraction", "ejection", "isovolumic relaxation", "atrial")


def _phase(ch: str, valves: NDArray[np.bool_], last: str, activated: bool) -> str:
    """The phase label of FE chamber ``ch`` (one of :data:`PHASES`) after a step.

    ``valves`` (4,) bool, order :data:`~..circulation.r1.VALVES`, of the new state; ``last`` the
    chamber's label before the step; ``activated`` whether the chamber's own activation has begun
    since its last ejection (:func:`_activation_begun`). Inflow valve open: "filling"; outflow
    open: "ejection"; both closed after ejection: "isovolumic relaxation"; both closed after
    filling: "isovolumic contraction" once the activation has begun, otherwise "diastasis" (the
    inflow valve shut in late diastole before the atrial kick, which a four-chamber beat shows:
    atria activated 120 ms before the ventricles) until it reopens or the onset comes. An FE
    atrium is "atrial" throughout.
    """
    if ch not in IN_VALVE:
        return "atrial"
    vi, vo = r1.VALVES.index(IN_VALVE[ch]), r1.VALVES.index(OUT_VALVE[ch])
    if valves[vi]:
        return "filling"
    if valves[vo]:
        return "ejection"
    if last == "isovolumic contraction" or (last in ("filling", "diastasis") and activated):
        return "isovolumic contraction"
    if last in ("filling", "diastasis"):
        return "diastasis"
    return "isovolumic relaxation"


def _activation_begun(t: float, onset: float, cycle: float, since: float) -> bool:
    """Whether the chamber's latest activation onset before the state at ``t`` lies at or after
    ``since`` (its last ejection, or the run's start 0): onsets at ``onset`` mod ``cycle`` (s).

    An onset exactly at ``t`` has not begun: the step ending there ran with the activation of its
    start (steps end on every onset, :func:`_next_dt`), so its state carries none of the new one.
    """
    latest = onset + cycle * np.floor((t - onset - 1e-9) / cycle)
    return bool(latest >= since - 1e-9)


def _advance_phase(
    ch: str, valves: NDArray[np.bool_], t: float, last: str, ejected: float, onset: float, cycle: float
) -> tuple[str, float]:
    """(label, last ejection time) of chamber ``ch`` for its new state at ``t`` (s), from its label
    ``last`` and last ejection ``ejected`` before the step; ``onset`` its activation onset within
    the cycle (:attr:`BeatModel.chamber_onset`). The time loop's phase bookkeeping (:func:`_phase`)."""
    if ch in OUT_VALVE and valves[r1.VALVES.index(OUT_VALVE[ch])]:
        ejected = t
    return _phase(ch, valves, last, _activation_begun(t, onset, cycle, ejected)), ejected


def _last_ejection(series: dict, ch: str) -> float:
    """The time (s) of the last recorded state with the outflow valve of ``ch`` open (0: none)."""
    if ch not in OUT_VALVE or not series["t"]:
        return 0.0
    vo = r1.VALVES.index(OUT_VALVE[ch])
    open_ = np.asarray(series["valves"])[:, vo] > 0.5
    return float(np.asarray(series["t"])[open_][-1]) if open_.any() else 0.0


def _onsets(model: BeatModel) -> NDArray[np.float64]:
    """Activation onsets within a cycle (s, in [0, T)): FE element sets and the 0D chambers."""
    T = model.cycle
    fe = np.unique(np.mod(model.onset, T))
    zd = [
        np.mod(getattr(model.params, c).onset, T) for c in ("la", "lv", "ra", "rv") if c not in model.chambers
    ]
    return np.unique(np.concatenate([fe, np.array(zd), [0.0]]))


def _next_dt(model, beat, t, dt_prev, valve_changed, cut, proposal=None) -> float:
    """The step size rule of the module docstring (never across an onset or a beat boundary);
    ``proposal``: the adaptive step (``beat.step_control``, mechanics/step_control.py) instead."""
    T = model.cycle
    tloc = np.mod(t - model.onset, T)
    busy = bool(np.any(tloc < beat["relaxed_after_s"] - 1e-12)) or valve_changed
    dt = beat["dt_s"] if busy else min(beat["dt_max_s"], 2.0 * dt_prev)
    if proposal is not None:
        dt = proposal
    if cut is not None:
        dt = min(dt, cut)
    # stop at the next onset (incl. the next beat's t = kT)
    phase = np.mod(t, T)
    ahead = np.mod(_onsets(model) - phase, T)
    ahead = ahead[ahead > 1e-9]
    gap = float(ahead.min()) if ahead.size else T - phase
    if gap < dt + 1e-9:
        dt = gap
    elif gap < 2 * dt:  # no sliver step just before an onset
        dt = 0.5 * gap if gap > 1.5 * beat["dt_s"] else dt
    return dt


def _predictor_weights(dt: float, dt1: float, dt2: float | None) -> NDArray[np.float64]:
    """Weights of the extrapolated start of a step of ``dt`` (s) from the last states.

    (w0, w1) on (x_n, x_{n-1}) with ``dt1`` = t_n − t_{n-1}: the secant (linear) predictor;
    with ``dt2`` = t_{n-1} − t_{n-2} also given, (w0, w1, w2) on (x_n, x_{n-1}, x_{n-2}): the
    quadratic through the three states (Lagrange weights at t_n + dt), whose start error is
    O(dt³) instead of O(dt²), so the (linearly converging) modified Newton needs fewer
    iterations to the same tolerance.
    """
    if dt2 is None:
        r = dt / dt1
        return np.array([1.0 + r, -r])
    t0, t1, t2, s = 0.0, -dt1, -dt1 - dt2, dt
    return np.array(
        [
            (s - t1) * (s - t2) / ((t0 - t1) * (t0 - t2)),
            (s - t0) * (s - t2) / ((t1 - t0) * (t1 - t2)),
            (s - t0) * (s - t1) / ((t2 - t0) * (t2 - t1)),
        ]
    )


def run_beat(
    request: SimulationRequest,
    *,
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
    resume_from: SolutionDocument | None = None,
) -> SolutionDocument:
    """Run a ``protocol: beat`` request; see the module docstring. Never raises for a diverging
    solve (``outcome = "failed"`` with ``failure``); raises DocumentError for a bad request."""
    resume = _resume_block(resume_from)
    t_wall = time.perf_counter()
    model = build_beat(request)
    beat = request.beat
    setup = model.setup
    mesh, problem, body = setup.mesh, setup.problem, model.body
    dm = problem.dofmap
    sv = request.solver
    solver = LinearSolver(sv["linear_solver"])
    copts = _coupling_options(sv)
    chambers = model.chambers
    T = model.cycle
    lp = model.lumens
    problem.active_eta = model.eta

    if resume is None:
        # 1. 0D pre-run
        state, prerun = _prerun(model.params, beat["circulation"]["prerun_beats"], T)
        edp_mmhg = np.array([state.pressure(c) for c in chambers])
        prerun["edp_mmHg"] = edp_mmhg.tolist()

        # 2. passive inflation to the pre-run EDP (rest tension on)
        x = np.zeros(dm.n_dofs)
        if problem.prescribed is not None:
            x[~dm.free] = problem.prescribed[~dm.free]
        if lp is not None:
            problem.active_law = rest_law(lp, model.contractility)
        base_loads = list(problem.pressures)
        problem.pressures = [
            dataclasses.replace(
                ld, value=float(edp_mmhg[chambers.index(ld.name.split(".", 1)[1])] * MMHG_TO_KPA)
            )
            if ld.name.startswith("cavity.")
            else ld
            for ld in base_loads
        ]
        t_inf = time.perf_counter()
        f0 = solver.factorisations
        inflation = load_stepping.run(
            problem,
            x,
            0.0,
            beat["inflation_steps"],
            request.load_steps["max_cuts"],
            solver,
            _inflation_options(sv),
            lambda lam, res: None,
            None,
            should_stop,
        )
        problem.pressures = base_loads
        ref_vol = {c: volume(p, problem.space.X) for c, p in zip(chambers, body.plans, strict=True)}
        inflation_info = {
            "outcome": inflation.outcome,
            "wall_s": time.perf_counter() - t_inf,
            "factorisations": solver.factorisations - f0,
            "pressure_mmHg": edp_mmhg.tolist(),
        }
        if inflation.outcome != "converged":
            failure = dict(inflation.failure or {}, stage="inflation")
            return _document(
                request,
                model,
                [],
                {},
                [],
                {},
                ref_vol,
                inflation.outcome,
                failure,
                t_wall,
                solver,
                {"prerun": prerun, "inflation": inflation_info},
            )
        x = inflation.x
        v_fe = body.volumes(x)
        inflation_info["volume_ml"] = (v_fe / ML_TO_MM3).tolist()
        state = _with_fe_chambers(state, model.params, chambers, v_fe / ML_TO_MM3, edp_mmhg)
        P = edp_mmhg * MMHG_TO_KPA
        hist = None
        if lp is not None:
            i4 = fibre_stretch_invariant(problem, x)
            hist = lm.initial_state(lp.ls_ref * np.sqrt(i4), lp)
    else:  # a stopped run goes on from its checkpoint (no pre-run, no inflation)
        prerun, inflation_info = resume_from.beat["prerun"], resume_from.beat["inflation"]
        ref_vol = {c: volume(p, problem.space.X) for c, p in zip(chambers, body.plans, strict=True)}
        x, P, hist = resume["x"].copy(), resume["P"].copy(), None
        c = resume["circulation"]
        state = r1.R1State(c["t"], c["volumes"].copy(), c["pressures"].copy(), c["flows"].copy(), c["valves"])
        if lp is not None:
            hist = lm.LumensState(resume["lumens"]["lsc"].copy(), resume["lumens"]["c"].copy())

    # 3. time loop
    series: dict[str, list] = {
        key: []
        for key in (
            "t",
            "dt",
            "newton_iterations",
            "factorisations",
            "krylov_iterations",
            "residual",
            "volume_error",
            "volumes_ml",
            "pressures_mmhg",
            "flows_ml_s",
            "valves",
        )
    }
    for ch in chambers:
        for key in ("p_kpa", "v_ml", "v0d_ml"):
            series[f"{ch}.{key}"] = []
    samples: list[dict] = []

    def record(t, dt_, res, st, x_, P_, v_, v0d_):
        series["t"].append(t)
        series["dt"].append(dt_)
        series["newton_iterations"].append(0 if res is None else res.iterations)
        series["factorisations"].append(0 if res is None else res.factorisations)
        series["krylov_iterations"].append(0 if res is None else res.krylov_iterations)
        series["residual"].append(0.0 if res is None else res.residuals[-1])
        series["volume_error"].append(float(np.max(np.abs(v_ - v0d_) / v_)))
        series["volumes_ml"].append(st.volumes.copy())
        series["pressures_mmhg"].append(st.pressures.copy())
        series["flows_ml_s"].append(st.flows.copy())
        series["valves"].append(st.valves.astype(float))
        for j, ch in enumerate(chambers):
            series[f"{ch}.p_kpa"].append(float(P_[j]))
            series[f"{ch}.v_ml"].append(float(v_[j] / ML_TO_MM3))
            series[f"{ch}.v0d_ml"].append(float(v0d_[j] / ML_TO_MM3))

    def sample(t, x_, res, sigma_f):
        samples.append(
            {
                **_gauss_sample(problem, x_, sigma_f),
                "t": t,
                # valve-plane slaves from their masters; pressures only (masters follow them)
                "par": mesh.parameters + dm.expand(x_)[: dm.n_u].reshape(-1, 3),
                "pf": x_[dm.n_u : dm.n_u + dm.n_p].copy(),
                "its": 0 if res is None else res.iterations,
                "res": [] if res is None else list(res.residuals),
                "vol": {model.cavities[c]: float(v) for c, v in zip(chambers, body.volumes(x_), strict=True)},
            }
        )

    if resume is None:
        record(0.0, 0.0, None, state, x, P, v_fe, v_fe)
        sample(0.0, x, None, None if lp is None else rest_law(lp, model.contractility)(i4)[0])
    every = beat["output"]["state_every_ms"] * 1e-3
    next_sample = every
    t, dt_prev, step = 0.0, beat["dt_s"], 0
    cut, cuts, valve_changed = None, 0, False
    x_prev = P_prev = None
    dt_last = None
    # the state before x_prev (quadratic predictor); None until two steps of one valve regime
    x_prev2 = P_prev2 = dt_last2 = None
    smooth = 0  # accepted steps since the last valve event
    beats_out: list[dict] = []
    beat_index, beat_start = (
        0,
        {"wall": time.perf_counter(), "steps": 0, "its": 0, "fact": solver.factorisations},
    )
    t_end = beat["beats"] * T
    outcome, failure = "converged", None
    phase = {ch: "filling" for ch in chambers}
    ejected = {ch: 0.0 for ch in chambers}  # the last state with the outflow valve open (s)
    t_loop = time.perf_counter()
    control, onsets = step_control.control_of(beat), _onsets(model)
    scale = None
    sigma_f = None  # the Lumens fibre stress (E, q) kPa of the last committed step
    fit_info = None
    if resume is not None:
        _restore_record(resume_from, model, series, samples, beats_out)
        r = resume
        t, dt_prev, step, cut, cuts = r["t"], r["dt_prev"], r["step"], r["cut"], r["cuts"]
        valve_changed, next_sample, scale, beat_index = (
            r["valve_changed"],
            r["next_sample"],
            r["scale"],
            r["beat_index"],
        )
        x_prev, P_prev, dt_last = r["x_prev"], r["P_prev"], r["dt_last"]
        x_prev2, P_prev2, dt_last2, smooth = r["x_prev2"], r["P_prev2"], r["dt_last2"], r["smooth"]
        phase = dict(r["phase"])
        ejected = {ch: _last_ejection(series, ch) for ch in chambers}
        fit_info = resume_from.beat.get("fit")
        beat_start = {
            "wall": time.perf_counter() - r["beat_wall_s"],
            "steps": r["beat_steps"],
            "its": r["beat_newton_iterations"],
            "fact": solver.factorisations - r["beat_factorisations"],
        }
    while t < t_end - 1e-9:
        if should_stop is not None and should_stop():
            outcome = "cancelled"
            break
        proposal = step_control.propose_from_series(control, series, chambers, onsets, T)
        dt = _next_dt(model, beat, t, dt_prev, valve_changed, cut, proposal)
        t_next = t + dt
        step += 1
        if lp is not None:
            tloc = np.mod(t - model.onset, T)
            h = hist

            def law(i4, _h=h, _t=tloc, _dt=dt):
                _, s, ds = lm.active_fibre_stress(i4, _h, _t, _dt, lp, model.contractility)
                return s, ds

            problem.active_law = law
        zd = CirculationStep(state, t_next, dt, model.params, chambers)
        x0, P0 = x, P
        if x_prev is not None and dt_last:
            w = _predictor_weights(dt, dt_last, dt_last2)
            # on the masters of valve rings too; their slaves re-derived exactly rigid
            if w.size == 3:
                x0 = dm.expand(w[0] * x + w[1] * x_prev + w[2] * x_prev2)
                P0 = w[0] * P + w[1] * P_prev + w[2] * P_prev2
            else:
                x0 = dm.expand(w[0] * x + w[1] * x_prev)
                P0 = w[0] * P + w[1] * P_prev
        cycle_t = float(np.mod(t_next, T))

        def on_it(it, rn, ge, _s=step, _t=t_next, _c=cycle_t, _b=beat_index, _P=P):
            if progress is not None:
                progress(
                    {
                        "beat": _b + 1,
                        "t": _t,
                        "cycle_time": _c,
                        "phase": phase[chambers[0]],
                        "step": _s,
                        "newton_iteration": it,
                        "residual": rn,
                        "volume_error": ge,
                        "cavities": {
                            c: {"p_mmHg": float(_P[j] / MMHG_TO_KPA)} for j, c in enumerate(chambers)
                        },
                        "accepted": False,
                        "elapsed_s": time.perf_counter() - t_wall,
                    }
                )

        if scale is None:
            scale = _residual_scale(body, x, P)
        res = solve_step(body, zd, x0, P0, solver, copts, scale=scale, on_iteration=on_it)
        if not res.converged and x0 is not x:
            res = solve_step(body, zd, x, P, solver, copts, scale=scale, on_iteration=on_it)
        if not res.converged:
            cuts += 1
            if cuts > beat["max_cuts"]:
                outcome = "failed"
                failure = {
                    "stage": "beat",
                    "step": step,
                    "t": t_next,
                    "dt": dt,
                    "last_converged_t": t,
                    "reason": res.reason,
                    "residuals": res.residuals,
                    "volume_errors": res.volume_errors,
                    "worst_element": res.worst_element,
                    "worst_min_J": res.worst_min_J,
                    "cuts": cuts - 1,
                }
                break
            cut = 0.5 * dt
            continue
        # commit: 0D state of the converged pressures, Lumens history at the converged state
        zd(res.P)
        new_state = zd.last.state
        if lp is not None:
            i4 = fibre_stretch_invariant(problem, res.x)
            hist, sigma_f = lm.active_fibre_stress(
                i4, hist, np.mod(t - model.onset, T), dt, lp, model.contractility
            )[:2]
        valve_changed = bool(np.any(new_state.valves != state.valves))
        cut, cuts = None, 0
        # the quadratic needs three states on one side of a valve event (a kink in the
        # trajectory): the last two steps moved no valve
        smooth = 0 if valve_changed else smooth + 1
        x_prev2, P_prev2, dt_last2 = (x_prev, P_prev, dt_last) if smooth >= 2 else (None, None, None)
        x_prev, P_prev, dt_last = x, P, dt
        x, P, state, t, dt_prev = res.x, res.P, new_state, t_next, dt
        for ch in chambers:
            phase[ch], ejected[ch] = _advance_phase(
                ch, state.valves, t, phase[ch], ejected[ch], model.chamber_onset.get(ch, 0.0), T
            )
        record(t, dt, res, state, x, P, res.V, res.V0D)
        beat_start["steps"] += 1
        beat_start["its"] += res.iterations
        if t >= next_sample - 1e-9 or t >= t_end - 1e-9:
            sample(t, x, res, sigma_f)
            while next_sample <= t + 1e-9:
                next_sample += every
        if progress is not None:
            progress(
                {
                    "beat": beat_index + 1,
                    "t": t,
                    "cycle_time": float(np.mod(t, T)),
                    "phase": phase[chambers[0]],
                    "step": step,
                    "newton_iteration": res.iterations,
                    "residual": res.residuals[-1],
                    "volume_error": res.volume_errors[-1],
                    "cavities": {
                        c: {"p_mmHg": float(P[j] / MMHG_TO_KPA), "V_mL": float(res.V[j] / ML_TO_MM3)}
                        for j, c in enumerate(chambers)
                    },
                    "accepted": True,
                    "elapsed_s": time.perf_counter() - t_wall,
                }
            )
        if t >= (beat_index + 1) * T - 1e-9:
            m = _beat_metrics(series, chambers, beat_index, T)
            m.update(
                wall_s=time.perf_counter() - beat_start["wall"],
                steps=beat_start["steps"],
                newton_iterations=beat_start["its"],
                factorisations=solver.factorisations - beat_start["fact"],
                peak_memory_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
                / 1024.0,  # process peak RSS
            )
            beats_out.append(m)
            rule = beat["circulation"].get("fit", "none")
            more = len(beats_out) < beat["beats"]  # no refit after the last beat
            if more and ((rule == "first-beat" and beat_index == 0) or rule == "every-beat"):
                # ventricles only: an FE atrium (four-chamber mesh) keeps R1's law in the reseed,
                # since the fit's end-diastolic point (the ventricular onset) ends its atrial
                # contraction instead of resting it; its FE volume and pressure are put back
                fits = {
                    ch: fit_elastance(
                        np.asarray(series["t"])[-m["steps"] - 1 :],
                        np.asarray(series[f"{ch}.v_ml"])[-m["steps"] - 1 :],
                        np.asarray(series[f"{ch}.p_kpa"])[-m["steps"] - 1 :] / MMHG_TO_KPA,
                        getattr(model.params, ch),
                        T,
                    )
                    for ch in chambers
                    if ch in IN_VALVE
                }
                state = reseed(
                    state,
                    model.params,
                    fits,
                    RESEED_BEATS,
                    T,
                    chambers,
                    res.V / ML_TO_MM3,
                    P / MMHG_TO_KPA,
                )
                fit_info = {"after_beat": beat_index + 1, "chambers": fits}
            beat_index += 1
            beat_start = {"wall": time.perf_counter(), "steps": 0, "its": 0, "fact": solver.factorisations}
            if len(beats_out) >= 2 and all(
                abs(beats_out[-1]["chambers"][c]["edv"] - beats_out[-2]["chambers"][c]["edv"])
                < beat["steady_state_ml"]
                for c in chambers
            ):
                break
    extra = {
        "prerun": prerun,
        "fit": fit_info,
        # what ran: the static parts' (inflation) and the coupled steps' Newton strategies
        "strategies": {"static": _inflation_options(sv).strategy, "coupled": copts.strategy},
        "inflation": inflation_info,
        "loop_wall_s": time.perf_counter() - t_loop,
        "steady_state": len(beats_out) < beat["beats"] and outcome == "converged",
        # provenance: the step each resumed segment went on from (empty for one segment)
        "resumed_at_steps": []
        if resume is None
        else [*resume_from.beat.get("resumed_at_steps", []), resume["step"]],
    }
    if outcome == "cancelled":  # stopped between steps: everything needed to go on exactly
        extra["resume"] = {
            "version": 1,
            "t": t,
            "step": step,
            "dt_prev": dt_prev,
            "dt_last": dt_last,
            "cut": cut,
            "cuts": cuts,
            "valve_changed": valve_changed,
            "next_sample": next_sample,
            "scale": scale,
            "beat_index": beat_index,
            "beat_steps": beat_start["steps"],
            "beat_newton_iterations": beat_start["its"],
            "beat_factorisations": solver.factorisations - beat_start["fact"],
            "beat_wall_s": time.perf_counter() - beat_start["wall"],
            "phase": dict(phase),
            "x": x,
            "P": P,
            "x_prev": x_prev,
            "P_prev": P_prev,
            "x_prev2": x_prev2,
            "P_prev2": P_prev2,
            "dt_last2": dt_last2,
            "smooth": smooth,
            "lumens": None if hist is None else {"lsc": hist.lsc, "c": hist.c},
            "circulation": {
                "t": state.t,
                "volumes": state.volumes,
                "pressures": state.pressures,
                "flows": state.flows,
                "valves": state.valves,
            },
        }
    doc = _document(
        request, model, samples, series, beats_out, {}, ref_vol, outcome, failure, t_wall, solver, extra
    )
    if resume is not None:  # the work of the earlier segments counts too
        before = resume_from.timings
        doc = dataclasses.replace(
            doc, timings={k: v + before.get(k, 0.0) if k != "setup_s" else v for k, v in doc.timings.items()}
        )
    return doc


def _resume_block(resume_from: SolutionDocument | None) -> dict | None:
    """The ``beat.resume`` block of a stopped beat run (None: start from scratch).

    A run stopped before its time loop (in the pre-run or the passive inflation) has no block
    and starts again; a document of another protocol cannot be resumed as a beat.
    """
    if resume_from is None:
        return None
    if resume_from.beat is None:
        raise DocumentError("resume_from", "not a beat run's solution (it has no beat block)")
    if resume_from.beat.get("resume") is None:
        return None
    from shared.solution_document import check_resume

    # checked on parse too; a document made in memory is checked here (and its arrays copied)
    return check_resume(resume_from.beat, resume_from.n_dofs)


def _restore_record(doc: SolutionDocument, model: BeatModel, series, samples, beats_out) -> None:
    """Refill the time loop's series, sampled states and per-beat metrics from a stopped run."""
    missing = sorted(set(series) - set(doc.series))
    if missing:
        raise DocumentError(f"resume_from.series.{missing[0]}", "missing from the stopped run")
    for key in series:
        series[key] = list(doc.series[key])
    for s in range(doc.n_steps):
        its = int(doc.newton_iterations[s])
        samples.append(
            {
                "t": float(doc.time[s]),
                "par": doc.parameters[s],
                "pf": doc.pressure_field[s],
                "its": its,
                "res": list(doc.residuals[s]),
                "vol": {cav: float(doc.cavity_volumes[cav][s]) for cav in model.cavities.values()},
                **{k: doc.gauss_fields[name][s] for k, name in _GAUSS.items() if name in doc.gauss_fields},
            }
        )
    beats_out.extend(doc.beat.get("beats", []))


_GAUSS = {"ta": "active_tension", "sff": "fibre_stress"}  # sample key -> gauss_fields name


def _gauss_sample(problem, x, sigma_f) -> dict:
    """A state's Gauss-point fields (E, q) kPa: T_a = σ_f (0 without Lumens) and f·σ·f (needs fibres)."""
    if problem.frames is None:
        return {}
    from ..mechanics.stress_fields import fibre_cauchy_stress

    ta = np.zeros(problem.space.dV.shape) if sigma_f is None else np.array(sigma_f, dtype=float)
    return {"ta": ta, "sff": fibre_cauchy_stress(problem, x, sigma_f)}


def _residual_scale(body: FEBody, x, P) -> float:
    """Residual norm the relative tolerance refers to: the pressure load at 1 kPa or the current P."""
    ev = body.evaluate(x, P, False)
    return float(np.linalg.norm(ev.B, axis=0).max() * max(float(np.abs(P).max()), 1.0))


def _beat_metrics(series, chambers, beat_index, T) -> dict:
    t = np.asarray(series["t"])
    sel = (t >= beat_index * T - 1e-9) & (t <= (beat_index + 1) * T + 1e-9)
    out = {"beat": beat_index + 1, "t_start": beat_index * T, "t_end": (beat_index + 1) * T, "chambers": {}}
    vols = np.asarray(series["volumes_ml"])[sel]
    prs = np.asarray(series["pressures_mmhg"])[sel]
    for ch in chambers:
        v = np.asarray(series[f"{ch}.v_ml"])[sel]
        p = np.asarray(series[f"{ch}.p_kpa"])[sel]
        out["chambers"][ch] = dict(chamber_metrics(v, p, "kPa").to_dict(), fe=True)
    for ch in ("lv", "rv", "la", "ra"):
        if ch not in chambers:
            j = r1.COMPARTMENTS.index(ch)
            out["chambers"][ch] = dict(chamber_metrics(vols[:, j], prs[:, j]).to_dict(), fe=False)
    return out


def _document(
    request, model, samples, series, beats_out, _unused, ref_vol, outcome, failure, t_wall, solver, extra
):
    setup = model.setup
    mesh, dm = setup.mesh, setup.problem.dofmap
    S = len(samples)
    P = mesh.n_parameters
    times = np.array([s["t"] for s in samples], dtype=float)
    t_total = max(request.beat["beats"] * model.cycle, 1e-30)
    arrays = {}
    for key, vals in series.items():
        arrays[key] = np.asarray(vals, dtype=float)
    gauss = {}
    if S and all(key in s for s in samples for key in _GAUSS):
        gauss = {name: np.asarray([s[key] for s in samples], dtype=float) for key, name in _GAUSS.items()}
    beat_info = {
        "version": 1,
        "cycle_length_s": model.cycle,
        "chambers": dict(model.cavities),
        "compartments": list(r1.COMPARTMENTS),
        "flows": list(r1.FLOWS),
        "valves": list(r1.VALVES),
        "beats": beats_out,
        "sigma_scale": None if model.lumens is None else model.lumens.sigma_scale,
        "circulation_parameters": model.params.to_dict(),
        **extra,
    }
    return SolutionDocument(
        mesh_digest=mesh.digest(),
        request_digest=request.digest(),
        outcome=outcome,
        n_dofs=dm.n_dofs,
        load_fraction=times / t_total,
        parameters=np.asarray([s["par"] for s in samples], dtype=float).reshape(S, P, 3),
        pressure_field=np.asarray([s["pf"] for s in samples], dtype=float).reshape(S, -1)
        if S
        else np.zeros((0, 0)),
        newton_iterations=np.asarray([s["its"] for s in samples], dtype=np.int64),
        residuals=[s["res"] for s in samples],
        cavity_volumes={
            model.cavities[c]: np.asarray([s["vol"][model.cavities[c]] for s in samples], dtype=float)
            for c in model.chambers
        },
        reference_cavity_volumes={model.cavities[c]: float(v) for c, v in ref_vol.items()},
        failure=failure,
        timings={
            "total_s": time.perf_counter() - t_wall,
            "setup_s": setup.setup_s,
            "assembly_s": getattr(setup.problem, "assembly_s", 0.0),
            "factorisation_s": solver.factor_s,
            "solve_s": solver.solve_s,
            "factorisations": solver.factorisations,
            "back_solves": solver.back_solves,
            "krylov_iterations": solver.krylov_iterations,
        },
        metadata={
            "protocol": "beat",
            "linear_solver": ",".join(sorted(solver.used)) or solver.backend,
            "n_free_dofs": dm.n_free,
        },
        time=times,
        series=arrays,
        beat=beat_info,
        gauss_order=request.quadrature["order"] if gauss else 0,
        gauss_fields=gauss,
    )
