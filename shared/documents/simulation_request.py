"""The simulation-request document: what crosses from a client to the solver service.

Format ``hermite-heart-simulation-request``, version 1 (numpy + stdlib only: this module is
copied into the Blender add-on). Units: mm, kPa. Fields:

==================  ==========================================================================
``mesh``            an inline mesh document (``hermite-heart-mesh`` dict), or
``mesh_id``         a reference the service resolves (exactly one of the two)
``materials``       list of ``{element_set (null = all), model, parameters}``; models and
                    (:data:`shared.documents.request_sections.MATERIAL_PARAMETERS`); later entries override
``incompressibility`` ``{method: mixed | penalty, pressure: continuous | discontinuous (mixed),
                    stabilisation (kPa, mixed: extra κ (J − 1 − ln J), zero at J = 1; default 0,
                    :data:`BEAT_STABILISATION_KPA` with ``protocol: beat``),
                    bulk_modulus (kPa, penalty only)}``
``fibres``          ``{rule: none}``, ``{rule: uniform, fibre, sheet}`` or
                    ``{rule: land-helix, endo_deg, epi_deg, endo: [rs, rl], epi: [rs, rl]}`` or
                    ``{rule: nodal, field: fibre_frame, axis: [x, y, z] | null}`` (the mesh's
                    nodal frames, log-Euclidean interpolated; shared/physiology/fibres.py)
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
``beat``            the heartbeat block (version 1; see
:func:`shared.documents.request_beat.beat_block` for fields,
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
from .request_beat import beat_block
from .request_fields import finite_number, integer_at_least, list_field, nonempty_name, unknown_keys, vector
from .request_sections import constraint_spec, fibres_spec, load_spec, material_spec

FORMAT = "hermite-heart-simulation-request"
SUPPORTED_VERSIONS = (1,)

# Default mixed-form stabilisation κ (kPa) of a heartbeat: in ejection the wall's hydrostatic
# pressure (up to ~30 kPa) and the stiff Lumens tangent make the volumetric modes that the
# trilinear pressure cannot see unstable (negative stiffness on the discrete divergence-free
# space): on the 12x6x1 human LV Newton stalled at t = 0.195 s at every step cut. κ/2 (J − 1)²
# is zero at J = 1 (the continuum solution is unchanged) and gives those modes κ ∫ δJ².
# 30 kPa ~ the peak wall pressure; README "Heartbeat" has the measurements.
BEAT_STABILISATION_KPA = 30.0
# backends of solver_service.mechanics.linear_solver (a named one must be installed where the
# request is solved: solver_service.simulate.build checks it; only 'auto' chooses among them)
LINEAR_SOLVERS = ("auto", "dense", "superlu", "pardiso", "mumps", "umfpack")
# The request's fields besides its header and mesh, in document order.
BODY_FIELDS = (
    "materials",
    "incompressibility",
    "fibres",
    "loads",
    "constraints",
    "load_steps",
    "probes",
    "quadrature",
    "solver",
    "metadata",
)
DEFAULT_SOLVER = {
    "max_iterations": 25,
    "rtol": 1e-9,
    "linear_solver": "auto",
    "line_search": True,
    "strategy": "auto",
    "krylov_max": 40,
    "krylov_rtol": 1e-8,
    "krylov_adaptive": True,
    "refactor_after": 12,
    "refactor_rate": 0.25,
    "anderson": 0,
    "secant_window": 20,
    "secant_factor_cost": 48,
    "secant_finish": 1e3,
}
# solver.factor_precision, optional and kept only when given (older requests keep their digest):
# solver_service/mechanics/linear_solver.py PRECISIONS, and auto, the default
# (newton_options.resolve_precision: single for the modified strategies in a beat)
FACTOR_PRECISIONS = ("auto", "double", "single")
# solver_service/mechanics/newton.py STRATEGIES (auto: Newton-Krylov with the fixed forcing krylov_rtol in
# static load stepping, full Newton in a beat)
NEWTON_STRATEGIES = ("auto", "newton", "newton-krylov", "modified-newton", "secant")
PROTOCOLS = ("static", "beat")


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


def _parse(data: Any) -> SimulationRequest:
    d = require_mapping(data, "")
    check_header(d, FORMAT, SUPPORTED_VERSIONS)
    unknown_keys(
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
        mesh_id = nonempty_name(d["mesh_id"], "mesh_id")
    materials = [material_spec(m, f"materials[{i}]") for i, m in enumerate(list_field(d, "materials"))]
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
            "stabilisation": finite_number(
                inc.get("stabilisation", stab_default), "incompressibility.stabilisation", minimum=0.0
            ),
        }
    elif method == "penalty":
        inc = {
            "method": "penalty",
            "bulk_modulus": finite_number(
                inc.get("bulk_modulus", 1000.0), "incompressibility.bulk_modulus", positive=True
            ),
        }
    else:
        raise DocumentError("incompressibility.method", f"must be 'mixed' or 'penalty', got {method!r}")
    loads = [load_spec(x, f"loads[{i}]") for i, x in enumerate(list_field(d, "loads"))]
    constraints = [
        constraint_spec(x, f"constraints[{i}]") for i, x in enumerate(list_field(d, "constraints"))
    ]
    steps = require_mapping(d.get("load_steps", {}), "load_steps")
    steps = {
        "count": integer_at_least(steps.get("count", 10), "load_steps.count", 1),
        "max_cuts": integer_at_least(steps.get("max_cuts", 6), "load_steps.max_cuts", 0),
    }
    probes = []
    seen = set()
    for i, p in enumerate(list_field(d, "probes")):
        p = require_mapping(p, f"probes[{i}]")
        name = nonempty_name(p.get("name"), f"probes[{i}].name")
        if name in seen:
            raise DocumentError(f"probes[{i}].name", f"duplicate probe name {name!r}")
        seen.add(name)
        probes.append({"name": name, "point": vector(p.get("point"), f"probes[{i}].point")})
    quad = require_mapping(d.get("quadrature", {}), "quadrature")
    quad = {"order": integer_at_least(quad.get("order", 4), "quadrature.order", 2)}
    solver: dict[str, Any] = dict(DEFAULT_SOLVER)
    sv = require_mapping(d.get("solver", {}), "solver")
    unknown_keys(sv, {*DEFAULT_SOLVER, "factor_precision"}, "solver")
    if "max_iterations" in sv:
        solver["max_iterations"] = integer_at_least(sv["max_iterations"], "solver.max_iterations", 1)
    if "rtol" in sv:
        solver["rtol"] = finite_number(sv["rtol"], "solver.rtol", positive=True)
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
    if "factor_precision" in sv:
        if sv["factor_precision"] not in FACTOR_PRECISIONS:
            raise DocumentError(
                "solver.factor_precision",
                f"must be one of {', '.join(FACTOR_PRECISIONS)}, got {sv['factor_precision']!r}",
            )
        solver["factor_precision"] = sv["factor_precision"]
    for key in ("krylov_max", "refactor_after", "secant_window", "secant_factor_cost"):
        if key in sv:
            solver[key] = integer_at_least(sv[key], f"solver.{key}", 1)
    if "anderson" in sv:
        solver["anderson"] = integer_at_least(sv["anderson"], "solver.anderson", 0)
    if "krylov_adaptive" in sv:
        if not isinstance(sv["krylov_adaptive"], bool):
            raise DocumentError("solver.krylov_adaptive", "must be true or false")
        solver["krylov_adaptive"] = sv["krylov_adaptive"]
    if "krylov_rtol" in sv:
        solver["krylov_rtol"] = finite_number(sv["krylov_rtol"], "solver.krylov_rtol", positive=True)
        if solver["krylov_rtol"] >= 1.0:
            raise DocumentError("solver.krylov_rtol", f"must be < 1, got {sv['krylov_rtol']!r}")
    if "refactor_rate" in sv:
        rate = finite_number(sv["refactor_rate"], "solver.refactor_rate", positive=True)
        if rate >= 1.0:
            raise DocumentError("solver.refactor_rate", f"must be in (0, 1), got {sv['refactor_rate']!r}")
        solver["refactor_rate"] = rate
    if "secant_finish" in sv:  # 0: no finishing Newton-Krylov correction
        solver["secant_finish"] = finite_number(sv["secant_finish"], "solver.secant_finish", minimum=0.0)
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
        beat = beat_block(d["beat"])
    elif "beat" in d:
        raise DocumentError("beat", "only with protocol: beat")
    return SimulationRequest(
        materials=materials,
        mesh=mesh,
        mesh_id=mesh_id,
        incompressibility=inc,
        fibres=fibres_spec(d.get("fibres", {"rule": "none"})),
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
