"""The simulation-request document: what crosses from a client to the solver service.

Format ``hermite-heart-simulation-request``, version 1 (numpy + stdlib only: this module is
copied into the Blender add-on). Units: mm, kPa. Fields:

==================  ==========================================================================
``mesh``            an inline mesh document (``hermite-heart-mesh`` dict), or
``mesh_id``         a reference the service resolves (exactly one of the two)
``materials``       list of ``{element_set (null = all), model, parameters}``; models and
                    their parameters in :data:`MATERIAL_PARAMETERS`; later entries override
``incompressibility`` ``{method: mixed | penalty, pressure: continuous | discontinuous (mixed),
                    stabilisation (kPa, mixed: extra κ (J − 1 − ln J), zero at J = 1; default 0,
                    :data:`BEAT_STABILISATION_KPA` with ``protocol: beat``),
                    bulk_modulus (kPa, penalty only)}``
``fibres``          ``{rule: none}``, ``{rule: uniform, fibre, sheet}`` or
                    ``{rule: land-helix, endo_deg, epi_deg, endo: [rs, rl], epi: [rs, rl]}`` or
                    ``{rule: nodal, field: fibre_frame, axis: [x, y, z] | null}`` (the mesh's
                    nodal frames, log-Euclidean interpolated; shared/fibres.py)
``loads``           ``{type: pressure, face_set, value}`` (follower, kPa) and
                    ``{type: active_tension, element_set (null = all), value, transverse_fraction}``
``constraints``     ``{node_set | face_set, components [0..2], labels: face | all | [names],
                    displacement [mm x3]}`` (Dirichlet) or ``{type: valve_plane, node_set,
                    motion: rigid | in_plane | fixed}`` (see solver_service/mechanics/constraints.py)
``load_steps``      ``{count, max_cuts}``: equal load-fraction steps, each cut in half on failure
``probes``          ``{name, point [x, y, z]}`` in the reference configuration (mm)
``quadrature``      ``{order}`` Gauss points per direction (default 4)
``solver``          ``{max_iterations, rtol, linear_solver, line_search, strategy: auto | newton |
                    newton-krylov | modified-newton | secant, krylov_max, krylov_rtol, krylov_adaptive,
                    refactor_after, refactor_rate, anderson, secant_window, secant_factor_cost,
                    secant_finish}`` (solver_service/mechanics/newton.py; a beat's coupled steps run
                    the bordered analogue of the strategy, mechanics/coupling.py, secant:
                    mechanics/coupled_secant.py)
``metadata``        free provenance
``protocol``        ``static`` (default: load stepping to the loads above) or ``beat`` (a
                    heartbeat coupled to a closed-loop circulation; needs ``beat``)
``beat``            the heartbeat block (:data:`BEAT_VERSION`; see :func:`_beat` for fields,
                    units s, mmHg, mL inside ``circulation``); only with ``protocol: beat``
==================  ==========================================================================
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from .document_files import to_jsonable
from .errors import DocumentError
from .mesh_document import MeshDocument, check_header, require_mapping
from .physiology.bounds import check_beat
from .physiology.defaults import (
    ACTIVE,
    HEART_RATE,
    PRERUN_BEATS,
    REQUEST_DT_MAX_S,
    REQUEST_DT_S,
    REQUEST_RELAXED_AFTER_S,
    TIME_STEPS,
    cycle_length_s,
)

FORMAT = "hermite-heart-simulation-request"
SUPPORTED_VERSIONS = (1,)

MATERIAL_PARAMETERS: dict[str, tuple[str, ...]] = {
    "neo_hookean": ("mu",),
    "mooney_rivlin": ("c1", "c2"),
    "guccione": ("C", "bf", "bt", "bfs"),
    "holzapfel_ogden": ("a", "b", "af", "bf"),
}
FIBRE_RULES = ("none", "uniform", "land-helix", "nodal")
# Default mixed-form stabilisation κ (kPa) of a heartbeat: in ejection the wall's hydrostatic
# pressure (up to ~30 kPa) and the stiff Lumens tangent make the volumetric modes that the
# trilinear pressure cannot see unstable (negative stiffness on the discrete divergence-free
# space): on the 12x6x1 human LV Newton stalled at t = 0.195 s at every step cut. κ/2 (J − 1)²
# is zero at J = 1 (the continuum solution is unchanged) and gives those modes κ ∫ δJ².
# 30 kPa ~ the peak wall pressure; README "Heartbeat" has the measurements.
BEAT_STABILISATION_KPA = 30.0
# backends of solver_service.mechanics.linear_solver (a named one must be installed where the
# request is solved: solver_service.simulate.build checks it; only 'auto' chooses among them)
VALVE_MOTIONS = ("rigid", "in_plane", "fixed")
LINEAR_SOLVERS = ("auto", "dense", "superlu", "pardiso", "mumps", "umfpack")
# The request's fields besides its header and mesh, in document order.
BODY_FIELDS = ("materials", "incompressibility", "fibres", "loads", "constraints", "load_steps",
               "probes", "quadrature", "solver", "metadata")
DEFAULT_SOLVER = {"max_iterations": 25, "rtol": 1e-9, "linear_solver": "auto", "line_search": True,
                  "strategy": "auto", "krylov_max": 40, "krylov_rtol": 1e-8, "krylov_adaptive": True,
                  "refactor_after": 12, "refactor_rate": 0.25, "anderson": 0,
                  "secant_window": 20, "secant_factor_cost": 48, "secant_finish": 1e3}
# solver_service/mechanics/newton.py STRATEGIES (auto: Newton-Krylov with the fixed forcing krylov_rtol in
# static load stepping, full Newton in a beat)
NEWTON_STRATEGIES = ("auto", "newton", "newton-krylov", "modified-newton", "secant")
PROTOCOLS = ("static", "beat")
BEAT_VERSION = 1
# Lumens 2009 sarcomere model parameters (../shared/docs/physiology.md §2.1 names)
LUMENS_PARAMETERS = ("sigma_act", "lsc0", "lse_iso", "v_max", "tau_r", "tau_d", "tau_sc", "c_rest", "ls_ref")
ACTIVE_MODELS = ("lumens", "none")
# beat.active.transverse_directions (solver_service/mechanics/active_stress.py)
TRANSVERSE_DIRECTIONS = ("sheet_and_normal", "sheet")
CIRCULATION_MODELS = ("R1",)
FE_CHAMBERS = ("lv", "rv", "la", "ra")


@dataclass(frozen=True)
class SimulationRequest:
    """A validated request; see the module docstring. Nested specs are plain, validated dicts."""

    materials: list[dict[str, Any]]
    mesh: MeshDocument | None = None
    mesh_id: str | None = None
    incompressibility: dict[str, Any] = field(default_factory=lambda: {"method": "mixed"})
    fibres: dict[str, Any] = field(default_factory=lambda: {"rule": "none"})
    loads: list[dict[str, Any]] = field(default_factory=list)
    constraints: list[dict[str, Any]] = field(default_factory=list)
    load_steps: dict[str, Any] = field(default_factory=lambda: {"count": 10, "max_cuts": 6})
    probes: list[dict[str, Any]] = field(default_factory=list)
    quadrature: dict[str, Any] = field(default_factory=lambda: {"order": 4})
    solver: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_SOLVER))
    metadata: dict[str, Any] = field(default_factory=dict)
    protocol: str = "static"
    beat: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "format": FORMAT,
            "version": SUPPORTED_VERSIONS[-1],
            "units": {"length": "mm", "stress": "kPa"},
        }
        if self.mesh is not None:
            d["mesh"] = self.mesh.to_dict()
        else:
            d["mesh_id"] = self.mesh_id
        for key in BODY_FIELDS:
            d[key] = json.loads(json.dumps(to_jsonable(getattr(self, key))))
        if self.protocol != "static":  # static documents (and their digests) stay as they were
            d["protocol"] = self.protocol
            d["beat"] = json.loads(json.dumps(to_jsonable(self.beat)))
        return d

    @classmethod
    def from_dict(cls, data: Any) -> SimulationRequest:
        return _parse(data)

    def with_mesh(self, mesh: MeshDocument) -> SimulationRequest:
        """The same request with its ``mesh_id`` resolved to an inline mesh."""
        from dataclasses import replace

        return replace(self, mesh=mesh, mesh_id=None)

    def digest(self) -> str:
        text = json.dumps(
            to_jsonable({k: v for k, v in self.to_dict().items() if k != "metadata"}), sort_keys=True
        )
        return hashlib.sha256(text.encode()).hexdigest()


# ---------------------------------------------------------------------- validation helpers
def _number(value: Any, path: str, positive: bool = False, minimum: float | None = None) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or value != value
        or value in (float("inf"), float("-inf"))
    ):
        raise DocumentError(path, f"must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise DocumentError(path, f"must be positive, got {value!r}")
    if minimum is not None and value < minimum:
        raise DocumentError(path, f"must be >= {minimum}, got {value!r}")
    return float(value)


def _integer(value: Any, path: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise DocumentError(path, f"must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _name(value: Any, path: str, optional: bool = False) -> str | None:
    if value is None and optional:
        return None
    if not isinstance(value, str) or not value:
        raise DocumentError(path, f"must be a non-empty string, got {value!r}")
    return value


def _vector(value: Any, path: str, n: int = 3) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise DocumentError(path, f"must be a list of {n} numbers, got {value!r}")
    return [_number(v, f"{path}[{i}]") for i, v in enumerate(value)]


def _list(d: dict[str, Any], key: str) -> list[Any]:
    value = d.get(key, [])
    if not isinstance(value, list):
        raise DocumentError(key, f"must be a list, got {type(value).__name__}")
    return value


def _unknown_keys(d: dict[str, Any], allowed: set[str], path: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise DocumentError(f"{path}.{extra[0]}", f"unknown field; allowed: {sorted(allowed)}")


def _material(m: Any, path: str) -> dict[str, Any]:
    m = require_mapping(m, path)
    _unknown_keys(m, {"element_set", "model", "parameters"}, path)
    model = m.get("model")
    if not isinstance(model, str) or model not in MATERIAL_PARAMETERS:
        raise DocumentError(
            f"{path}.model", f"unknown material {model!r}; known: {sorted(MATERIAL_PARAMETERS)}"
        )
    params = require_mapping(m.get("parameters", {}), f"{path}.parameters")
    names = MATERIAL_PARAMETERS[model]
    for k in params:
        if k not in names:
            raise DocumentError(
                f"{path}.parameters.{k}", f"not a parameter of {model}; expected {list(names)}"
            )
    out = {}
    for k in names:
        if k not in params:
            raise DocumentError(
                f"{path}.parameters.{k}", f"missing (kPa or dimensionless); {model} needs {list(names)}"
            )
        out[k] = _number(params[k], f"{path}.parameters.{k}", minimum=0.0)
    return {
        "element_set": _name(m.get("element_set"), f"{path}.element_set", optional=True),
        "model": model,
        "parameters": out,
    }


def _load(ld: Any, path: str) -> dict[str, Any]:
    ld = require_mapping(ld, path)
    kind = ld.get("type")
    if kind == "pressure":
        _unknown_keys(ld, {"type", "face_set", "value", "name"}, path)
        return {
            "type": kind,
            "face_set": _name(ld.get("face_set"), f"{path}.face_set"),
            "value": _number(ld.get("value"), f"{path}.value"),
            "name": _name(ld.get("name", ld.get("face_set")), f"{path}.name"),
        }
    if kind == "active_tension":
        _unknown_keys(ld, {"type", "element_set", "value", "transverse_fraction"}, path)
        return {
            "type": kind,
            "element_set": _name(ld.get("element_set"), f"{path}.element_set", optional=True),
            "value": _number(ld.get("value"), f"{path}.value"),
            "transverse_fraction": _number(
                ld.get("transverse_fraction", 0.0), f"{path}.transverse_fraction", minimum=0.0
            ),
        }
    raise DocumentError(f"{path}.type", f"unknown load type {kind!r}; known: pressure, active_tension")


def _valve_plane(c: dict[str, Any], path: str) -> dict[str, Any]:
    """``{type: valve_plane, node_set, motion: rigid | in_plane | fixed}``; the set and the ring's
    geometry (3+ nodes, not collinear) are checked against the mesh by the solver
    (solver_service/mechanics/constraints.py), naming this path."""
    _unknown_keys(c, {"type", "node_set", "motion"}, path)
    if "node_set" not in c:
        raise DocumentError(f"{path}.node_set", "a valve plane needs the node set of its annulus")
    motion = c.get("motion")
    if motion not in VALVE_MOTIONS:
        raise DocumentError(f"{path}.motion", f"must be one of {list(VALVE_MOTIONS)}, got {motion!r}")
    return {"type": "valve_plane", "node_set": _name(c["node_set"], f"{path}.node_set"), "motion": motion}


def _constraint(c: Any, path: str) -> dict[str, Any]:
    c = require_mapping(c, path)
    if "type" in c:
        if c["type"] != "valve_plane":
            raise DocumentError(
                f"{path}.type",
                f"unknown constraint type {c['type']!r}; known: valve_plane (or no type: Dirichlet)",
            )
        return _valve_plane(c, path)
    _unknown_keys(c, {"node_set", "face_set", "components", "labels", "displacement"}, path)
    if ("node_set" in c) == ("face_set" in c):
        raise DocumentError(path, "give exactly one of node_set or face_set")
    comps = c.get("components", [0, 1, 2])
    if (
        not isinstance(comps, list)
        or not comps
        or any(isinstance(k, bool) or not isinstance(k, int) or k not in (0, 1, 2) for k in comps)
    ):
        raise DocumentError(f"{path}.components", f"must be a non-empty list of 0, 1, 2; got {comps!r}")
    labels = c.get("labels", "face" if "face_set" in c else "all")
    if isinstance(labels, list):
        labels = [_name(v, f"{path}.labels[{i}]") for i, v in enumerate(labels)]
    elif labels not in ("face", "all"):
        raise DocumentError(f"{path}.labels", f"must be 'face', 'all' or a list of labels, got {labels!r}")
    out = {
        "components": sorted(set(comps)),
        "labels": labels,
        "displacement": _vector(c.get("displacement", [0.0, 0.0, 0.0]), f"{path}.displacement"),
    }
    key = "node_set" if "node_set" in c else "face_set"
    out[key] = _name(c[key], f"{path}.{key}")
    return out


def _fibres(f: Any) -> dict[str, Any]:
    f = require_mapping(f, "fibres")
    rule = f.get("rule", "none")
    if rule not in FIBRE_RULES:
        raise DocumentError("fibres.rule", f"unknown rule {rule!r}; known: {list(FIBRE_RULES)}")
    if rule == "none":
        return {"rule": rule}
    if rule == "uniform":
        fib = _vector(f.get("fibre", [1, 0, 0]), "fibres.fibre")
        sheet = _vector(f.get("sheet", [0, 1, 0]), "fibres.sheet")
        if sum(v * v for v in fib) == 0:
            raise DocumentError("fibres.fibre", "must not be zero")
        return {"rule": rule, "fibre": fib, "sheet": sheet}
    if rule == "nodal":  # the mesh's node_fields[field] (N, 3, 3), log-Euclidean (shared/fibres.py)
        out = {"rule": rule, "field": _name(f.get("field", "fibre_frame"), "fibres.field")}
        if f.get("axis") is not None:
            axis = _vector(f["axis"], "fibres.axis")
            if sum(v * v for v in axis) == 0:
                raise DocumentError("fibres.axis", "must not be zero")
            out["axis"] = axis
        return out
    return {
        "rule": rule,
        "endo_deg": _number(f.get("endo_deg", 90.0), "fibres.endo_deg"),
        "epi_deg": _number(f.get("epi_deg", -90.0), "fibres.epi_deg"),
        "endo": _vector(f.get("endo", [7.0, 17.0]), "fibres.endo", 2),
        "epi": _vector(f.get("epi", [10.0, 20.0]), "fibres.epi", 2),
    }


def _parse(data: Any) -> SimulationRequest:
    d = require_mapping(data, "")
    check_header(d, FORMAT, SUPPORTED_VERSIONS)
    _unknown_keys(
        d,
        {
            "format",
            "version",
            "units",
            "mesh",
            "mesh_id",
            *BODY_FIELDS,
            "protocol",
            "beat",
        },
        "$",
    )
    units = d.get("units", {"length": "mm", "stress": "kPa"})
    if units != {"length": "mm", "stress": "kPa"}:
        raise DocumentError("units", f"only mm and kPa are supported, got {units!r}")
    if ("mesh" in d) == ("mesh_id" in d):
        raise DocumentError("mesh", "give exactly one of mesh (inline) or mesh_id")
    mesh = None
    mesh_id = None
    if "mesh" in d:
        try:
            mesh = MeshDocument.from_dict(d["mesh"])
        except DocumentError as exc:
            raise DocumentError(f"mesh.{exc.path}", exc.message) from None
    else:
        mesh_id = _name(d["mesh_id"], "mesh_id")
    materials = [_material(m, f"materials[{i}]") for i, m in enumerate(_list(d, "materials"))]
    if not materials:
        raise DocumentError("materials", "at least one material is needed")
    inc = require_mapping(d.get("incompressibility", {"method": "mixed"}), "incompressibility")
    method = inc.get("method", "mixed")
    stab_default = BEAT_STABILISATION_KPA if d.get("protocol") == "beat" else 0.0
    if method == "mixed":
        interp = inc.get("pressure", "continuous")
        if interp not in ("continuous", "discontinuous"):
            raise DocumentError(
                "incompressibility.pressure", f"must be 'continuous' or 'discontinuous', got {interp!r}"
            )
        inc = {
            "method": "mixed",
            "pressure": interp,
            "stabilisation": _number(
                inc.get("stabilisation", stab_default), "incompressibility.stabilisation", minimum=0.0
            ),
        }
    elif method == "penalty":
        inc = {
            "method": "penalty",
            "bulk_modulus": _number(
                inc.get("bulk_modulus", 1000.0), "incompressibility.bulk_modulus", positive=True
            ),
        }
    else:
        raise DocumentError("incompressibility.method", f"must be 'mixed' or 'penalty', got {method!r}")
    loads = [_load(x, f"loads[{i}]") for i, x in enumerate(_list(d, "loads"))]
    constraints = [_constraint(x, f"constraints[{i}]") for i, x in enumerate(_list(d, "constraints"))]
    steps = require_mapping(d.get("load_steps", {}), "load_steps")
    steps = {
        "count": _integer(steps.get("count", 10), "load_steps.count", 1),
        "max_cuts": _integer(steps.get("max_cuts", 6), "load_steps.max_cuts", 0),
    }
    probes = []
    seen = set()
    for i, p in enumerate(_list(d, "probes")):
        p = require_mapping(p, f"probes[{i}]")
        name = _name(p.get("name"), f"probes[{i}].name")
        if name in seen:
            raise DocumentError(f"probes[{i}].name", f"duplicate probe name {name!r}")
        seen.add(name)
        probes.append({"name": name, "point": _vector(p.get("point"), f"probes[{i}].point")})
    quad = require_mapping(d.get("quadrature", {}), "quadrature")
    quad = {"order": _integer(quad.get("order", 4), "quadrature.order", 2)}
    solver = dict(DEFAULT_SOLVER)
    sv = require_mapping(d.get("solver", {}), "solver")
    _unknown_keys(sv, set(DEFAULT_SOLVER), "solver")
    if "max_iterations" in sv:
        solver["max_iterations"] = _integer(sv["max_iterations"], "solver.max_iterations", 1)
    if "rtol" in sv:
        solver["rtol"] = _number(sv["rtol"], "solver.rtol", positive=True)
    if "linear_solver" in sv:
        if sv["linear_solver"] not in LINEAR_SOLVERS:
            raise DocumentError(
                "solver.linear_solver",
                f"must be one of {', '.join(LINEAR_SOLVERS)}, got {sv['linear_solver']!r}",
            )
        solver["linear_solver"] = sv["linear_solver"]
    if "line_search" in sv:
        if not isinstance(sv["line_search"], bool):
            raise DocumentError("solver.line_search", "must be true or false")
        solver["line_search"] = sv["line_search"]
    if "strategy" in sv:
        if sv["strategy"] not in NEWTON_STRATEGIES:
            raise DocumentError(
                "solver.strategy", f"must be one of {', '.join(NEWTON_STRATEGIES)}, got {sv['strategy']!r}"
            )
        solver["strategy"] = sv["strategy"]
    for key in ("krylov_max", "refactor_after", "secant_window", "secant_factor_cost"):
        if key in sv:
            solver[key] = _integer(sv[key], f"solver.{key}", 1)
    if "anderson" in sv:
        solver["anderson"] = _integer(sv["anderson"], "solver.anderson", 0)
    if "krylov_adaptive" in sv:
        if not isinstance(sv["krylov_adaptive"], bool):
            raise DocumentError("solver.krylov_adaptive", "must be true or false")
        solver["krylov_adaptive"] = sv["krylov_adaptive"]
    if "krylov_rtol" in sv:
        solver["krylov_rtol"] = _number(sv["krylov_rtol"], "solver.krylov_rtol", positive=True)
        if solver["krylov_rtol"] >= 1.0:
            raise DocumentError("solver.krylov_rtol", f"must be < 1, got {sv['krylov_rtol']!r}")
    if "refactor_rate" in sv:
        rate = _number(sv["refactor_rate"], "solver.refactor_rate", positive=True)
        if rate >= 1.0:
            raise DocumentError("solver.refactor_rate", f"must be in (0, 1), got {sv['refactor_rate']!r}")
        solver["refactor_rate"] = rate
    if "secant_finish" in sv:  # 0: no finishing Newton-Krylov correction
        solver["secant_finish"] = _number(sv["secant_finish"], "solver.secant_finish", minimum=0.0)
    meta = d.get("metadata", {})
    if not isinstance(meta, dict):
        raise DocumentError("metadata", "must be an object")
    protocol = d.get("protocol", "static")
    if protocol not in PROTOCOLS:
        raise DocumentError("protocol", f"must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")
    beat = None
    if protocol == "beat":
        if "beat" not in d:
            raise DocumentError("beat", "a beat request needs the beat block")
        if loads:
            raise DocumentError("loads", "a beat request takes its loads from the circulation; give none")
        beat = _beat(d["beat"])
    elif "beat" in d:
        raise DocumentError("beat", "only with protocol: beat")
    return SimulationRequest(
        materials=materials,
        mesh=mesh,
        mesh_id=mesh_id,
        incompressibility=inc,
        fibres=_fibres(d.get("fibres", {"rule": "none"})),
        loads=loads,
        constraints=constraints,
        load_steps=steps,
        probes=probes,
        quadrature=quad,
        solver=solver,
        metadata=dict(meta),
        protocol=protocol,
        beat=beat,
    )


def _numbers(value: Any, path: str) -> dict[str, float]:
    """A flat or nested mapping of names to finite numbers (circulation overrides)."""
    value = require_mapping(value, path)
    out: dict[str, Any] = {}
    for k, v in value.items():
        out[k] = _numbers(v, f"{path}.{k}") if isinstance(v, dict) else _number(v, f"{path}.{k}")
    return out


def _pericardium(p: Any) -> dict[str, Any]:
    """``beat.pericardium``: ``{face_set (epicardium), stiffness_kpa_per_mm}`` (kPa/mm; its
    bounds in physiology/bounds.py)."""
    p = require_mapping(p, "beat.pericardium")
    _unknown_keys(p, {"face_set", "stiffness_kpa_per_mm", "full_to", "zero_from"}, "beat.pericardium")
    if "stiffness_kpa_per_mm" not in p:
        raise DocumentError("beat.pericardium.stiffness_kpa_per_mm", "missing (kPa/mm)")
    out = {
        "face_set": _name(p.get("face_set", "epicardium"), "beat.pericardium.face_set"),
        "stiffness_kpa_per_mm": _number(
            p["stiffness_kpa_per_mm"], "beat.pericardium.stiffness_kpa_per_mm", minimum=0.0
        ),
        "full_to": _number(p.get("full_to", 1.0), "beat.pericardium.full_to"),
        "zero_from": _number(p.get("zero_from", 1.0), "beat.pericardium.zero_from"),
    }
    if out["full_to"] > out["zero_from"]:
        raise DocumentError(
            "beat.pericardium.full_to",
            f"the full stiffness must end ({out['full_to']:g}) at or below where it reaches zero "
            f"(zero_from {out['zero_from']:g})",
        )
    return out


def _base_spring(p: Any) -> dict[str, Any]:
    """``beat.base_spring``: ``{face_set (base), stiffness_kpa_per_mm}``, a normal spring on the
    valve plane (kPa/mm; its bounds in physiology/bounds.py)."""
    p = require_mapping(p, "beat.base_spring")
    _unknown_keys(p, {"face_set", "stiffness_kpa_per_mm"}, "beat.base_spring")
    if "stiffness_kpa_per_mm" not in p:
        raise DocumentError("beat.base_spring.stiffness_kpa_per_mm", "missing (kPa/mm)")
    return {
        "face_set": _name(p.get("face_set", "base"), "beat.base_spring.face_set"),
        "stiffness_kpa_per_mm": _number(
            p["stiffness_kpa_per_mm"], "beat.base_spring.stiffness_kpa_per_mm", minimum=0.0
        ),
    }


def _beat(b: Any) -> dict[str, Any]:
    """The ``beat`` block, version 1 (times s; lengths µm in ``active``; kPa; mmHg/mL in
    ``circulation``). Fields and defaults:

    ``version``            1
    ``heart_rate_bpm`` | ``cycle_length_s``  one of them (default 75 bpm, 0.8 s); the cycle
                           must be >= 8 tau_r = 0.384 s (physiology.md §2.1 timing)
    ``beats``              beats to run (1); the run stops earlier at a periodic steady state,
                           ``steady_state_ml`` (1.0 mL) change of every FE chamber's EDV
    ``dt_s``               time step (0.001) wherever an activation rises or a valve moves
    ``dt_max_s``           diastolic step (0.005, = dt_s disables adaptivity): the step doubles
                           (up to dt_max_s) after a step in which no valve changed state while
                           every activation is older than ``relaxed_after_s`` (0.55 s, local
                           time since onset); otherwise it is dt_s. Steps end exactly on every
                           activation onset (FE element sets and 0D chambers) and beat boundary
    ``max_cuts``           step halvings after a failed step before the run fails (4)
    ``activation``         ``[{element_set (null = all), onset_s}]`` (ventricles 0, atria
                           −0.120 s); later entries override
    ``active``             ``{model: lumens | none, parameters: {LUMENS_PARAMETERS},
                           sigma_scale (1), transverse_fraction (0.3),
                           contractility: [{element_set, scale}], c_update: euler | exact}``
                           (scale 0.1 = infarct; c_update: the Lumens C step,
                           solver_service/mechanics/lumens.py, default euler as §2.3)
    ``circulation``        ``{model: R1, parameters: {overrides}, initial_state: {overrides},
                           prerun_beats (10), fit: none | first-beat}``; ``first-beat``: after
                           beat 1 each FE chamber's 0D law is fitted to its FE beat and the
                           circulation re-run to periodicity with it (protocols/beat.py
                           ``fit_elastance``, ``reseed``), so later beats start near the
                           periodic state
    ``fe_chambers``        ``{chamber (lv|rv|la|ra): mesh cavity name}`` (at least one); the
                           other chambers stay 0D elastances
    ``inflation_steps``    load steps of the passive inflation to the pre-run's EDP (4)
    ``output``             ``{state_every_ms (10): playback states}``; scalars every step
    ``pericardium``        ``{face_set (epicardium), stiffness_kpa_per_mm, full_to (1),
                           zero_from (1)}``: a normal spring ``t = −k s(ζ) (u·N) N`` on that
                           face set, s = 1 up to the height fraction ``full_to`` (apex 0, base
                           1), 0 from ``zero_from``, linear between (solver_service/mechanics/
                           pericardium.py); absent: none
    ``base_spring``        ``{face_set (base), stiffness_kpa_per_mm}``: the same normal spring on
                           the valve plane (a spring-held base); absent: none
    """
    b = require_mapping(b, "beat")
    allowed = {"version", "heart_rate_bpm", "cycle_length_s", "beats", "dt_s", "dt_max_s",
               "relaxed_after_s", "max_cuts", "activation", "active", "circulation", "fe_chambers",
               "inflation_steps", "steady_state_ml", "output", "pericardium", "base_spring"}
    _unknown_keys(b, allowed, "beat")
    version = b.get("version", BEAT_VERSION)
    if version != BEAT_VERSION:
        raise DocumentError("beat.version", f"unsupported beat block version {version!r}; supported: 1")
    if "heart_rate_bpm" in b and "cycle_length_s" in b:
        raise DocumentError("beat.cycle_length_s", "give heart_rate_bpm or cycle_length_s, not both")
    if "cycle_length_s" in b:
        cycle = _number(b["cycle_length_s"], "beat.cycle_length_s", positive=True)
        where = "beat.cycle_length_s"
    else:
        rate = _number(b.get("heart_rate_bpm", HEART_RATE.default_bpm), "beat.heart_rate_bpm", positive=True)
        cycle = cycle_length_s(rate)
        where = "beat.heart_rate_bpm"
    if cycle < HEART_RATE.min_cycle_s:
        raise DocumentError(
            where, f"cycle length {cycle:.4g} s is below 8 tau_r = {HEART_RATE.min_cycle_s:g} s (Lumens rise)"
        )
    dt = _number(b.get("dt_s", REQUEST_DT_S), "beat.dt_s", positive=True)
    dt_max = _number(b.get("dt_max_s", REQUEST_DT_MAX_S), "beat.dt_max_s", positive=True)
    problem = TIME_STEPS.problem(dt, dt_max)  # the one rule, also the panel's and the builder's
    if problem is not None:
        raise DocumentError(*problem)
    activation = []
    for i, a in enumerate(b.get("activation", [{"element_set": None, "onset_s": 0.0}])):
        a = require_mapping(a, f"beat.activation[{i}]")
        _unknown_keys(a, {"element_set", "onset_s"}, f"beat.activation[{i}]")
        onset = _number(a.get("onset_s", 0.0), f"beat.activation[{i}].onset_s")
        if abs(onset) >= cycle:
            raise DocumentError(f"beat.activation[{i}].onset_s", f"must lie within one cycle ({cycle} s)")
        activation.append(
            {"element_set": _name(a.get("element_set"), f"beat.activation[{i}].element_set", optional=True),
             "onset_s": onset}
        )
    act = require_mapping(b.get("active", {}), "beat.active")
    _unknown_keys(act, {"model", "parameters", "sigma_scale", "transverse_fraction",
                        "transverse_directions", "contractility", "c_update"}, "beat.active")
    directions = act.get("transverse_directions", ACTIVE.transverse_directions)
    if directions not in TRANSVERSE_DIRECTIONS:
        raise DocumentError("beat.active.transverse_directions",
                            f"must be one of {list(TRANSVERSE_DIRECTIONS)}, got {directions!r}")
    c_update = act.get("c_update", "euler")
    if c_update not in ("euler", "exact"):
        raise DocumentError("beat.active.c_update", f"must be 'euler' or 'exact', got {c_update!r}")
    model = act.get("model", "lumens")
    if model not in ACTIVE_MODELS:
        raise DocumentError("beat.active.model", f"must be one of {', '.join(ACTIVE_MODELS)}, got {model!r}")
    params = require_mapping(act.get("parameters", {}), "beat.active.parameters")
    for k in params:
        if k not in LUMENS_PARAMETERS:
            raise DocumentError(
                f"beat.active.parameters.{k}", f"not a Lumens parameter; known: {list(LUMENS_PARAMETERS)}"
            )
    params = {k: _number(v, f"beat.active.parameters.{k}", positive=k != "c_rest", minimum=0.0)
              for k, v in params.items()}
    eta = _number(
        act.get("transverse_fraction", ACTIVE.transverse_fraction),
        "beat.active.transverse_fraction",
        minimum=0.0,
    )
    if eta > 1.0:
        raise DocumentError("beat.active.transverse_fraction", f"must be in [0, 1], got {eta!r}")
    contractility = []
    for i, c in enumerate(act.get("contractility", [])):
        c = require_mapping(c, f"beat.active.contractility[{i}]")
        _unknown_keys(c, {"element_set", "scale"}, f"beat.active.contractility[{i}]")
        contractility.append(
            {"element_set": _name(c.get("element_set"), f"beat.active.contractility[{i}].element_set"),
             "scale": _number(c.get("scale"), f"beat.active.contractility[{i}].scale", minimum=0.0)}
        )
    circ = require_mapping(b.get("circulation", {}), "beat.circulation")
    _unknown_keys(circ, {"model", "parameters", "initial_state", "prerun_beats", "fit"}, "beat.circulation")
    fit = circ.get("fit", "none")
    if fit not in ("none", "first-beat", "every-beat"):
        raise DocumentError(
            "beat.circulation.fit", f"must be 'none', 'first-beat' or 'every-beat', got {fit!r}"
        )
    cmodel = circ.get("model", "R1")
    if cmodel not in CIRCULATION_MODELS:
        raise DocumentError(
            "beat.circulation.model", f"must be one of {list(CIRCULATION_MODELS)}, got {cmodel!r}"
        )
    fe = require_mapping(b.get("fe_chambers", {"lv": "lv"}), "beat.fe_chambers")
    if not fe:
        raise DocumentError("beat.fe_chambers", "name at least one FE chamber (e.g. {lv: lv})")
    for k, v in fe.items():
        if k not in FE_CHAMBERS:
            raise DocumentError(f"beat.fe_chambers.{k}", f"unknown chamber; known: {list(FE_CHAMBERS)}")
        _name(v, f"beat.fe_chambers.{k}")
    out = require_mapping(b.get("output", {}), "beat.output")
    _unknown_keys(out, {"state_every_ms"}, "beat.output")
    block = {
        "version": BEAT_VERSION,
        "cycle_length_s": cycle,
        "beats": _integer(b.get("beats", 1), "beat.beats", 1),
        "dt_s": dt,
        "dt_max_s": dt_max,
        "relaxed_after_s": _number(
            b.get("relaxed_after_s", REQUEST_RELAXED_AFTER_S), "beat.relaxed_after_s", minimum=0.0
        ),
        "max_cuts": _integer(b.get("max_cuts", 4), "beat.max_cuts", 0),
        "activation": activation,
        "active": {
            "model": model,
            "parameters": params,
            "sigma_scale": _number(act.get("sigma_scale", 1.0), "beat.active.sigma_scale", minimum=0.0),
            "transverse_fraction": eta,
            "contractility": contractility,
            "c_update": c_update,
            # only when chosen: the requests written before the option keep their digest
            **({} if directions == ACTIVE.transverse_directions else {"transverse_directions": directions}),
        },
        "circulation": {
            "model": cmodel,
            "parameters": _numbers(circ.get("parameters", {}), "beat.circulation.parameters"),
            "initial_state": _numbers(circ.get("initial_state", {}), "beat.circulation.initial_state"),
            "prerun_beats": _integer(
                circ.get("prerun_beats", PRERUN_BEATS), "beat.circulation.prerun_beats", 0
            ),
            "fit": fit,
        },
        "fe_chambers": dict(fe),
        "inflation_steps": _integer(b.get("inflation_steps", 4), "beat.inflation_steps", 1),
        "steady_state_ml": _number(b.get("steady_state_ml", 1.0), "beat.steady_state_ml", positive=True),
        "output": {"state_every_ms": _number(out.get("state_every_ms", 10.0), "beat.output.state_every_ms",
                                             positive=True)},
    }
    if "pericardium" in b:  # only when given: the requests written before it keep their digest
        block["pericardium"] = _pericardium(b["pericardium"])
    if "base_spring" in b:
        block["base_spring"] = _base_spring(b["base_spring"])
    check_beat(block)  # physical bounds of every number, distinct cavities (physiology/bounds.py)
    return block
