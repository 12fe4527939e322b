"""The solution document: what the solver returns for a simulation request.

Format ``hermite-heart-solution``, version 2 (numpy + stdlib only; version 1 documents, which
lack the beat fields, are still read). Per converged load step ``s`` (S steps; lengths mm,
pressures kPa, volumes mm³); for a ``protocol: beat`` run the steps are the sampled playback
states (every ``beat.output.state_every_ms``) and ``load_fraction`` is t / (beats × T):

=========================  ==================  ===============================================
``mesh_digest``            str                 :meth:`MeshDocument.digest` of the reference mesh
``request_digest``         str                 digest of the request (provenance)
``outcome``                str                 ``converged`` | ``failed`` | ``cancelled``
``converged``              bool                every requested step converged
``failure``                dict or null        step, load_fraction, reason, residuals,
                                               worst_element, worst_min_J (smallest det F);
                                               load steps also residual_element(_norm)
``n_dofs``                 int                 unknowns (displacement + pressure)
``load_fraction``          float (S,)
``parameters``             float (S, P, 3)     deformed global parameters of each step
``pressure_field``         float (S, N)        nodal hydrostatic pressure (mixed form), else (S, 0)
``loads``                  {name: (S,)}        applied load values (kPa)
``cavity_volumes``         {name: (S,)}        deformed cavity volumes
``probes``                 {name: (S, 3)}      deformed probe positions
``probe_strain``           {name: (S, 3, 3)}   Green–Lagrange strain at probes
``probe_stress``           {name: (S, 3, 3)}   Cauchy stress at probes (kPa; hydrostatic
                                               pressure of the mixed form included)
``probe_pk2``              {name: (S, 3, 3)}   second Piola–Kirchhoff stress at probes (kPa)
``newton_iterations``      int (S,)
``residuals``              list of lists       residual-norm history per step
``reference_cavity_volumes`` {name: float}
``timings``                dict                seconds: total, assembly, factorisation, solve, setup
``time``                   float (S,)          time of each state (s; beat runs, else empty)
``series``                 {name: (n,) | (n,m)} beat runs: scalars at every accepted time step n:
                                               ``t``, ``dt`` (s), ``<chamber>.p_kpa``,
                                               ``<chamber>.v_ml``, ``<chamber>.v0d_ml``,
                                               ``volumes_ml``, ``pressures_mmhg``,
                                               ``flows_ml_s`` (n, 8; order ``beat.compartments``
                                               / ``beat.flows``), ``valves`` (n, 4; 1 open),
                                               ``newton_iterations``, ``factorisations``,
                                               ``krylov_iterations``, ``residual``,
                                               ``volume_error`` (max |V_FE − V_0D| / V_FE)
``beat``                   dict or null        beat runs: ``version``, ``cycle_length_s``,
                                               ``chambers`` {chamber: cavity}, ``compartments``,
                                               ``flows``, ``valves``, ``beats`` (per beat: t_start,
                                               t_end, wall_s, steps, newton_iterations,
                                               factorisations, peak_memory_mb, ``chambers``
                                               {name: edv, esv, sv, ef, peak_pressure (mmHg), edp,
                                               work_mmhg_ml, work_kpa_ml, fe}), ``prerun``,
                                               ``inflation``, ``sigma_scale``, ``strategies``
                                               {static, coupled}: the Newton strategies that
                                               ran (inflation; coupled steps); a stopped
                                               (``cancelled``) run's ``resume`` block (below)
=========================  ==================  ===============================================

``gauss_order``            int                 n of the n³ Gauss points of ``gauss_fields`` (0: none)
``gauss_fields``           {name: (S, E, n³)}  beat runs: fields at the solver's Gauss points
                                               (:func:`shared.numerics.quadrature.gauss_tensor` order,
                                               ξ₁ fastest; evaluate anywhere with
                                               :func:`shared.numerics.gauss_fields.evaluate`):
                                               ``active_tension`` T_a (kPa), the Lumens fibre
                                               stress σ_f of S_act = σ_f((1 − η) f₀⊗f₀ + η I);
                                               ``fibre_stress`` f·σ·f (kPa), the Cauchy stress
                                               (passive + active + hydrostatic) along the
                                               current fibre f = F f₀/|F f₀|. Optional (added
                                               in version 2 without a bump; older documents
                                               have none)

``beat.resume`` (version 2; version 1 is read too) is what a beat run stopped between time
steps needs to go on exactly as if it had not stopped (``run_beat(..., resume_from=partial)``):
the time loop's scalars ``t``, ``step``, ``dt_prev``, ``dt_last`` (null before the first step), ``cut`` (null
or the halved step after a failed attempt), ``cuts``, ``valve_changed``, ``next_sample``,
``scale`` (the residual scale of the coupled Newton), the current beat's accumulators
``beat_index``, ``beat_steps``, ``beat_newton_iterations``, ``beat_factorisations``,
``beat_wall_s``, ``phase`` {chamber: phase}; arrays ``x`` (n_dofs,) and ``P`` (k,) kPa (the
unknowns and cavity pressures), ``x_prev``/``P_prev`` (the previous step's, for the
predictor; null before the first step), optionally ``x_prev2``/``P_prev2``/``dt_last2`` (the
state before those, for the quadratic predictor; null or absent when it does not apply) and
``smooth`` (steps since the last valve event), optionally ``beat_newton_rescues`` (the beat's
steps a failed secant solve left to full Newton), optionally ``volumes_prev`` (the 0D volumes at
t − dt_last) and ``i4`` ((E, q), the Lumens fibre invariant at t; both for ``beat.time_scheme``
bdf2, null or absent otherwise), ``lumens`` {``lsc``, ``c``: (E, q)} (Lumens history;
null without Lumens) and ``circulation`` {``t``, ``volumes``, ``pressures``, ``flows``
(len(compartments) / len(flows)), ``valves`` (len(valves), bools)}; version 2 adds ``ejected``
{chamber: s} (the last state with each chamber's outflow valve open; a version-1 reader rebuilds
it from the valve series); optionally ``solver`` (null or absent: none): the linear solver's
factor by its origin ``stage`` (``beat``: ``x``, ``P``, ``t``, ``dt``, ``lumens`` of the step
whose tangent it is; ``static``: the inflation's ``x`` and load fraction ``lam``), ``stale``,
``stale_reason``, ``load_solves`` (n_free, k) and ``secant`` {``window``, ``dX``, ``dF`` (m, n_free + k),
``cycle_cost``, ``cycle_solves``}, so that a resumed run refactorises the same tangent and
goes on with the same secant memory. The series, states and per-beat metrics so far are the document's own
fields (solver_service/protocols/beat_state.py writes and reads the block).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import DocumentError
from .mesh_document import check_header, float_array, int_array, require_mapping

FORMAT = "hermite-heart-solution"
SUPPORTED_VERSIONS = (1, 2)
OUTCOMES = ("converged", "failed", "cancelled")


@dataclass(frozen=True)
class SolutionDocument:
    """A solver result; see the module docstring."""

    mesh_digest: str
    outcome: str
    n_dofs: int
    load_fraction: NDArray[np.float64]
    parameters: NDArray[np.float64]
    pressure_field: NDArray[np.float64]
    newton_iterations: NDArray[np.int64]
    residuals: list[list[float]]
    loads: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    cavity_volumes: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    probes: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    probe_strain: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    probe_stress: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    probe_pk2: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    reference_cavity_volumes: dict[str, float] = field(default_factory=dict)
    failure: dict[str, Any] | None = None
    timings: dict[str, float] = field(default_factory=dict)
    request_digest: str = ""
    metadata: dict[str, Any] = field(default_factory=dict)
    time: NDArray[np.float64] | None = None
    series: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    beat: dict[str, Any] | None = None
    gauss_order: int = 0
    gauss_fields: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return self.outcome == "converged"

    @property
    def n_steps(self) -> int:
        return int(self.load_fraction.shape[0])

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": SUPPORTED_VERSIONS[-1],
            "units": {"length": "mm", "stress": "kPa"},
            "mesh_digest": self.mesh_digest,
            "request_digest": self.request_digest,
            "outcome": self.outcome,
            "converged": self.converged,
            "failure": self.failure,
            "n_dofs": int(self.n_dofs),
            "load_fraction": self.load_fraction,
            "parameters": self.parameters,
            "pressure_field": self.pressure_field,
            "newton_iterations": self.newton_iterations,
            "residuals": [[float(r) for r in h] for h in self.residuals],
            "loads": dict(self.loads),
            "cavity_volumes": dict(self.cavity_volumes),
            "probes": dict(self.probes),
            "probe_strain": dict(self.probe_strain),
            "probe_stress": dict(self.probe_stress),
            "probe_pk2": dict(self.probe_pk2),
            "reference_cavity_volumes": {k: float(v) for k, v in self.reference_cavity_volumes.items()},
            "timings": {k: float(v) for k, v in self.timings.items()},
            "metadata": dict(self.metadata),
            "time": np.zeros(0) if self.time is None else self.time,
            "series": dict(self.series),
            "beat": self.beat,
            "gauss_order": int(self.gauss_order),
            "gauss_fields": dict(self.gauss_fields),
        }

    @classmethod
    def from_dict(cls, data: Any) -> SolutionDocument:
        return _parse(data)


def _series(
    d: dict[str, Any], key: str, n_steps: int, tail: tuple[int, ...]
) -> dict[str, NDArray[np.float64]]:
    value = d.get(key, {})
    if not isinstance(value, dict):
        raise DocumentError(key, "expected an object mapping names to arrays")
    out = {}
    for name, arr in value.items():
        a = float_array(arr, f"{key}.{name}")
        if n_steps == 0:
            a = a.reshape((0, *tail))
        if a.shape != (n_steps, *tail):
            raise DocumentError(f"{key}.{name}", f"must have shape {(n_steps, *tail)}, got {a.shape}")
        out[name] = a
    return out


def _parse(data: Any) -> SolutionDocument:
    d = require_mapping(data, "")
    check_header(d, FORMAT, SUPPORTED_VERSIONS)
    for key in ("mesh_digest", "outcome", "n_dofs", "load_fraction", "parameters", "newton_iterations"):
        if key not in d:
            raise DocumentError(key, "missing required field")
    if not isinstance(d["mesh_digest"], str):
        raise DocumentError("mesh_digest", "must be a string")
    if d["outcome"] not in OUTCOMES:
        raise DocumentError("outcome", f"must be one of {list(OUTCOMES)}, got {d['outcome']!r}")
    if "converged" in d and bool(d["converged"]) != (d["outcome"] == "converged"):
        raise DocumentError("converged", "contradicts outcome")
    lf = float_array(d["load_fraction"], "load_fraction", (None,))
    S = lf.shape[0]
    par = float_array(d["parameters"], "parameters")
    if S == 0:
        par = par.reshape(0, par.shape[1] if par.ndim == 3 else 0, 3)
    if par.ndim != 3 or par.shape[0] != S or par.shape[2] != 3:
        raise DocumentError("parameters", f"must have shape ({S}, P, 3), got {par.shape}")
    pf = float_array(d.get("pressure_field", np.zeros((S, 0))), "pressure_field")
    if S == 0 or pf.size == 0:
        pf = pf.reshape(S, -1) if pf.size else np.zeros((S, 0))
    if pf.ndim != 2 or pf.shape[0] != S:
        raise DocumentError("pressure_field", f"must have shape ({S}, N), got {pf.shape}")
    its = int_array(d["newton_iterations"], "newton_iterations", 1) if S else np.zeros(0, dtype=np.int64)
    if its.shape != (S,):
        raise DocumentError("newton_iterations", f"needs {S} entries, got {its.shape}")
    res = d.get("residuals", [[] for _ in range(S)])
    if not isinstance(res, list) or len(res) != S:
        raise DocumentError("residuals", f"must be a list of {S} lists")
    residuals = [
        [float(v) for v in float_array(h, f"residuals[{i}]", (None,))] if len(h) else []
        for i, h in enumerate(res)
    ]
    n_dofs = d["n_dofs"]
    if isinstance(n_dofs, bool) or not isinstance(n_dofs, (int, np.integer)) or n_dofs < 0:
        raise DocumentError("n_dofs", f"must be a non-negative integer, got {n_dofs!r}")
    failure = d.get("failure")
    if failure is not None and not isinstance(failure, dict):
        raise DocumentError("failure", "must be an object or null")
    timings = require_mapping(d.get("timings", {}), "timings")
    ref = require_mapping(d.get("reference_cavity_volumes", {}), "reference_cavity_volumes")
    times = float_array(d.get("time", np.zeros(0)), "time", (None,))
    if times.size and times.shape != (S,):
        raise DocumentError("time", f"needs {S} entries (one per state), got {times.shape}")
    series_raw = require_mapping(d.get("series", {}) or {}, "series")
    series = {name: float_array(arr, f"series.{name}") for name, arr in series_raw.items()}
    lengths = {a.shape[0] if a.ndim else -1 for a in series.values()}
    if len(lengths) > 1:
        raise DocumentError("series", f"every series needs the same number of steps, got {sorted(lengths)}")
    beat = d.get("beat")
    if beat is not None:
        beat = require_mapping(beat, "beat")
        if not isinstance(beat.get("beats", []), list):
            raise DocumentError("beat.beats", "must be a list of per-beat metrics")
        if beat.get("resume") is not None:
            beat = {**beat, "resume": check_resume(beat, int(n_dofs))}
    gauss_order, gauss = _gauss_fields(d, S)
    return SolutionDocument(
        mesh_digest=d["mesh_digest"],
        outcome=d["outcome"],
        n_dofs=int(n_dofs),
        load_fraction=lf,
        parameters=par,
        pressure_field=pf,
        newton_iterations=its,
        residuals=residuals,
        loads=_series(d, "loads", S, ()),
        cavity_volumes=_series(d, "cavity_volumes", S, ()),
        probes=_series(d, "probes", S, (3,)),
        probe_strain=_series(d, "probe_strain", S, (3, 3)),
        probe_stress=_series(d, "probe_stress", S, (3, 3)),
        probe_pk2=_series(d, "probe_pk2", S, (3, 3)),
        reference_cavity_volumes={k: float(v) for k, v in ref.items()},
        failure=failure,
        timings={k: float(v) for k, v in timings.items()},
        request_digest=str(d.get("request_digest", "")),
        metadata=dict(d.get("metadata", {}) or {}),
        time=times if times.size else None,
        series=series,
        beat=beat,
        gauss_order=gauss_order,
        gauss_fields=gauss,
    )


GAUSS_FIELDS = {"active_tension": "kPa", "fibre_stress": "kPa"}


def _gauss_fields(d: dict[str, Any], n_steps: int) -> tuple[int, dict[str, NDArray[np.float64]]]:
    """``gauss_order`` and ``gauss_fields``: known names, (S, E, n³) each, one E for all."""
    raw = require_mapping(d.get("gauss_fields", {}) or {}, "gauss_fields")
    order = d.get("gauss_order", 0)
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise DocumentError("gauss_order", f"must be a non-negative integer, got {order!r}")
    order = int(order)
    if raw and order < 1:
        raise DocumentError("gauss_order", "must be at least 1 when gauss_fields are given")
    out, n_el = {}, None
    for name, arr in raw.items():
        path = f"gauss_fields.{name}"
        if name not in GAUSS_FIELDS:
            raise DocumentError(path, f"unknown field; known: {sorted(GAUSS_FIELDS)}")
        a = float_array(arr, path)
        if a.ndim != 3 or a.shape[0] != n_steps or a.shape[2] != order**3:
            raise DocumentError(path, f"must have shape ({n_steps}, E, {order**3}), got {a.shape}")
        if n_el is not None and a.shape[1] != n_el:
            raise DocumentError(path, f"has {a.shape[1]} elements, the other Gauss fields {n_el}")
        n_el = a.shape[1]
        out[name] = a
    return order, out


RESUME_VERSION = 2
RESUME_VERSIONS = (1, 2)  # version 1: before issue 27 (no ``ejected``)
_RESUME_INTS = ("step", "cuts", "beat_index", "beat_steps", "beat_newton_iterations", "beat_factorisations")
_RESUME_FLOATS = ("t", "dt_prev", "next_sample", "beat_wall_s")
_RESUME_OPTIONAL = ("dt_last", "cut", "scale")


def check_resume(beat: dict[str, Any], n_dofs: int) -> dict[str, Any]:
    """Validate ``beat.resume`` (see the module docstring) and return it with numpy arrays."""
    path = "beat.resume"
    r = require_mapping(beat["resume"], path)
    version = r.get("version")
    if isinstance(version, bool) or version not in RESUME_VERSIONS:
        raise DocumentError(f"{path}.version", f"must be one of {list(RESUME_VERSIONS)}, got {version!r}")
    chambers = require_mapping(beat.get("chambers", {}), "beat.chambers")
    k = len(chambers)
    out: dict[str, Any] = {"version": int(version)}
    for key in _RESUME_INTS:
        v = r.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise DocumentError(f"{path}.{key}", f"must be a non-negative integer, got {v!r}")
        out[key] = int(v)
    for key in _RESUME_FLOATS + _RESUME_OPTIONAL:
        v = r.get(key)
        if v is None and key in _RESUME_OPTIONAL:
            out[key] = None
            continue
        out[key] = float(float_array(v, f"{path}.{key}", ()))
    if not isinstance(r.get("valve_changed"), bool):
        raise DocumentError(f"{path}.valve_changed", "must be true or false")
    out["valve_changed"] = r["valve_changed"]
    phase = require_mapping(r.get("phase"), f"{path}.phase")
    if set(phase) != set(chambers) or not all(isinstance(v, str) for v in phase.values()):
        raise DocumentError(f"{path}.phase", f"must map each FE chamber {sorted(chambers)} to a phase name")
    out["phase"] = dict(phase)
    if version >= 2:
        ejected = require_mapping(r.get("ejected"), f"{path}.ejected")
        if set(ejected) != set(chambers):
            raise DocumentError(f"{path}.ejected", f"must map each FE chamber {sorted(chambers)} to a time")
        out["ejected"] = {ch: float(float_array(v, f"{path}.ejected.{ch}", ())) for ch, v in ejected.items()}
    for key, n in (("x", n_dofs), ("P", k)):
        out[key] = float_array(r.get(key), f"{path}.{key}", (n,))
        prev = r.get(f"{key}_prev")
        out[f"{key}_prev"] = None if prev is None else float_array(prev, f"{path}.{key}_prev", (n,))
    given = {out["x_prev"] is None, out["P_prev"] is None, out["dt_last"] is None}
    if len(given) > 1:
        raise DocumentError(f"{path}.x_prev", "x_prev, P_prev and dt_last are all null or all given")
    # optional (added without a version bump): the quadratic predictor's third state
    for key, n in (("x_prev2", n_dofs), ("P_prev2", k)):
        v = r.get(key)
        out[key] = None if v is None else float_array(v, f"{path}.{key}", (n,))
    v = r.get("dt_last2")
    out["dt_last2"] = None if v is None else float(float_array(v, f"{path}.dt_last2", ()))
    if len({out["x_prev2"] is None, out["P_prev2"] is None, out["dt_last2"] is None}) > 1:
        raise DocumentError(f"{path}.x_prev2", "x_prev2, P_prev2 and dt_last2 are all null or all given")
    v = r.get("smooth", 0)
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
        raise DocumentError(f"{path}.smooth", f"must be a non-negative integer, got {v!r}")
    out["smooth"] = int(v)
    # optional (added without a version bump): the beat's steps rescued by full Newton
    v = r.get("beat_newton_rescues", 0)
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
        raise DocumentError(f"{path}.beat_newton_rescues", f"must be a non-negative integer, got {v!r}")
    out["beat_newton_rescues"] = int(v)
    lum = r.get("lumens")
    if lum is not None:
        lum = require_mapping(lum, f"{path}.lumens")
        lsc = float_array(lum.get("lsc"), f"{path}.lumens.lsc", (None, None))
        c = float_array(lum.get("c"), f"{path}.lumens.c", lsc.shape)
        lum = {"lsc": lsc, "c": c}
    out["lumens"] = lum
    circ = require_mapping(r.get("circulation"), f"{path}.circulation")
    n_c = len(beat.get("compartments", [])) or None
    n_f = len(beat.get("flows", [])) or None
    n_v = len(beat.get("valves", [])) or None
    out["circulation"] = {
        "t": float(float_array(circ.get("t"), f"{path}.circulation.t", ())),
        "volumes": float_array(circ.get("volumes"), f"{path}.circulation.volumes", (n_c,)),
        "pressures": float_array(circ.get("pressures"), f"{path}.circulation.pressures", (n_c,)),
        "flows": float_array(circ.get("flows"), f"{path}.circulation.flows", (n_f,)),
    }
    valves = np.asarray(circ.get("valves"))
    if valves.dtype != np.bool_ or valves.ndim != 1 or (n_v is not None and valves.shape != (n_v,)):
        raise DocumentError(f"{path}.circulation.valves", f"must be {n_v or 'a list of'} booleans")
    out["circulation"]["valves"] = valves
    # optional (added without a version bump): beat.time_scheme bdf2's 0D volumes at t − dt_last
    # and the Lumens I4 at t
    v = r.get("volumes_prev")
    out["volumes_prev"] = None if v is None else float_array(v, f"{path}.volumes_prev", (n_c,))
    v = r.get("i4")
    out["i4"] = None if v is None else float_array(v, f"{path}.i4", (None, None))
    # optional (added without a version bump): the linear solver's memory
    out["solver"] = (
        None if r.get("solver") is None else _check_solver(r["solver"], f"{path}.solver", n_dofs, k)
    )
    return out


def _check_solver(v: Any, path: str, n_dofs: int, k: int) -> dict[str, Any]:
    """``beat.resume.solver``: the factor's origin, K⁻¹B and the secant memory (module docstring)."""
    b = require_mapping(v, path)
    stage = b.get("stage")
    if stage not in ("beat", "static"):
        raise DocumentError(f"{path}.stage", f"must be 'beat' or 'static', got {stage!r}")
    out: dict[str, Any] = {"stage": stage, "x": float_array(b.get("x"), f"{path}.x", (n_dofs,))}
    if stage == "beat":
        out["P"] = float_array(b.get("P"), f"{path}.P", (k,))
        out["t"] = float(float_array(b.get("t"), f"{path}.t", ()))
        out["dt"] = float(float_array(b.get("dt"), f"{path}.dt", ()))
        lum = b.get("lumens")
        if lum is not None:
            lum = require_mapping(lum, f"{path}.lumens")
            lsc = float_array(lum.get("lsc"), f"{path}.lumens.lsc", (None, None))
            i4 = lum.get("i4")  # optional: I4 at t (beat.time_scheme bdf2)
            lum = {"lsc": lsc, "c": float_array(lum.get("c"), f"{path}.lumens.c", lsc.shape)}
            if i4 is not None:
                lum["i4"] = float_array(i4, f"{path}.lumens.i4", lsc.shape)
        out["lumens"] = lum
    else:
        out["lam"] = float(float_array(b.get("lam"), f"{path}.lam", ()))
    if not isinstance(b.get("stale"), bool):
        raise DocumentError(f"{path}.stale", "must be true or false")
    out["stale"] = b["stale"]
    why = b.get("stale_reason")
    if why is not None and not isinstance(why, str):
        raise DocumentError(f"{path}.stale_reason", "must be a string or null")
    out["stale_reason"] = why
    kept = b.get("load_solves")
    out["load_solves"] = None if kept is None else float_array(kept, f"{path}.load_solves", (None, k))
    sec = b.get("secant")
    if sec is not None:
        sec = require_mapping(sec, f"{path}.secant")
        counts: dict[str, int] = {}
        for key in ("window", "cycle_solves"):
            val = sec.get(key)
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 0:
                raise DocumentError(f"{path}.secant.{key}", f"must be a non-negative integer, got {val!r}")
            counts[key] = int(val)
        dX = sec.get("dX")
        dX = None if dX is None else float_array(dX, f"{path}.secant.dX", (None, None))
        dF = None if dX is None else float_array(sec.get("dF"), f"{path}.secant.dF", dX.shape)
        cost = float(float_array(sec.get("cycle_cost"), f"{path}.secant.cycle_cost", ()))
        sec = {"window": counts["window"], "dX": dX, "dF": dF, "cycle_cost": cost}
        sec["cycle_solves"] = counts["cycle_solves"]
    out["secant"] = sec
    return out
