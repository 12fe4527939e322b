"""Bounds on every size, count, order and depth of the request and mesh documents, in one place.

A document is checked against :class:`Limits` *before* any expensive work (issue 14): the
JSON text first (:func:`solver_service.json_text.parse_json`: UTF-8, nesting depth, integer
digits, no NaN tokens),
then the raw dict (:func:`check_request`, :func:`check_mesh`: counts, declared sizes against
the actual array lengths, string lengths, metadata depth and size, and an estimated cost
against a per-job budget). Only then does ``from_dict`` convert arrays and the solver build
its setup. Every refusal is a :class:`~shared.documents.errors.DocumentError` naming the field path.

The defaults fit the heart meshes of this project with a wide margin (the largest template,
a subdivided biventricular mesh, has a few thousand elements); the solver service raises
them with ``HERMITE_HEART_LIMITS='{"max_elements": 200000}'`` (solver_service/settings.py).

Estimated cost (``max_cost``): ``unknowns x steps x Newton estimate``, where unknowns are
``3 P`` displacement parameters plus the pressure unknowns of the mixed form (one per node,
or eight per element when discontinuous), steps the load steps (for ``protocol: beat``:
``beats x cycle / dt_s + inflation_steps``, as if every step took the shortest ``dt_s``),
and the Newton estimate ``min(solver.max_iterations, newton_estimate)``. The unit is
"unknown-iterations"; the default budget ``2e9`` admits e.g. 25 000 load steps, or 30 beats
at 1 ms, of a 288-element LV (10^4 unknowns): many hours of one worker, but never forever.

This is the service's policy against hostile documents: it lives in solver_service/, not in
shared/ (which ships inside Blender, where no document is refused for its size).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from shared.documents.errors import DocumentError
from shared.physiology.defaults import HEART_RATE, REQUEST_DT_S, cycle_length_s

#: Mesh fields that hold arrays (checked by length here, converted by ``from_dict``).
MESH_ARRAYS = (
    "parameters",
    "parameter_node",
    "parameter_label",
    "parameter_version",
    "elements",
    "map_rows",
    "map_params",
    "map_weights",
)
MESH_SET_KINDS = ("node_sets", "face_sets", "element_sets", "cavities", "node_fields")
REQUEST_LISTS = ("materials", "loads", "constraints", "probes")


@dataclass(frozen=True)
class Limits:
    """Upper bounds of a document (all inclusive). See the module docstring for ``max_cost``."""

    # --- text (checked while parsing, before any dict exists)
    max_depth: int = 32  # JSON nesting anywhere; a mesh needs 4, a request with mesh 5
    max_integer_digits: int = 18  # every integer fits int64 (19 digits may not)
    max_string_length: int = 4096  # any string or object key
    max_name_length: int = 256  # set, probe, load names
    max_list_items: int = 4096  # any list outside the mesh arrays
    max_npz_entries: int = 4096  # arrays in one NPZ archive
    max_npz_bytes: int = 1 << 30  # total uncompressed size of an NPZ archive (zip bombs)
    # --- metadata (free provenance)
    max_metadata_depth: int = 8
    max_metadata_bytes: int = 64 * 1024  # as compact JSON
    # --- mesh
    max_nodes: int = 100_000
    max_elements: int = 50_000
    max_parameters: int = 1_000_000  # global nodal parameters (8 per ordinary node)
    max_map_triplets: int = 12_000_000  # local-to-global map entries (64+ per element)
    max_sets: int = 256  # per kind: node, face, element sets, cavities, node fields
    max_node_field_width: int = 64  # values per node of one node field
    # --- request
    max_materials: int = 64
    max_loads: int = 64
    max_constraints: int = 256
    max_probes: int = 1024
    max_load_steps: int = 10_000
    max_cuts: int = 30
    max_quadrature_order: int = 8  # Gauss points per direction (8^3 = 512 per element)
    max_newton_iterations: int = 500
    # --- protocol: beat (the heartbeat block)
    max_beats: int = 1000
    max_time_steps: int = 1_000_000  # beats x cycle / dt_s
    # --- cost
    max_cost: int = 2_000_000_000  # unknowns x steps x Newton estimate
    newton_estimate: int = 8  # iterations per step assumed by the estimate

    def with_overrides(self, overrides: dict[str, Any] | None) -> Limits:
        """A copy with some bounds changed; unknown names and non-positive values are refused.

        >>> Limits().with_overrides({"max_nodes": 5}).max_nodes
        5
        """
        if not overrides:
            return self
        known = {f.name for f in fields(self)}
        for key, value in overrides.items():
            if key not in known:
                raise ValueError(f"unknown limit {key!r}; known: {sorted(known)}")
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"limit {key} must be a positive integer, got {value!r}")
        return replace(self, **overrides)

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


DEFAULT_LIMITS = Limits()


class LimitError(DocumentError):
    """A document exceeds a limit; ``items`` lists every (path, message) pair (cost: several)."""

    def __init__(self, path: str, message: str, items: list[tuple[str, str]] | None = None) -> None:
        super().__init__(path, message)
        self.items = items or [(path, message)]

    def to_list(self) -> list[dict[str, str]]:
        return [{"path": p, "message": m} for p, m in self.items]


# ---------------------------------------------------------------------- dict checks
def _length(value: Any) -> int | None:
    """Leading extent of a list or array, or None for anything else (the parser says why)."""
    if isinstance(value, np.ndarray):
        return int(value.shape[0]) if value.ndim else None
    if isinstance(value, list):
        return len(value)
    return None


def _int(value: Any) -> int | None:
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, (int, np.integer)):
        return int(value)
    return None


def _count(value: Any, path: str, limit: int, what: str) -> None:
    n = _length(value)
    if n is not None and n > limit:
        raise LimitError(path, f"{n} {what}; the limit is {limit}")


def _at_most(value: Any, path: str, limit: int, what: str) -> None:
    v = _int(value)
    if v is not None and v > limit:
        raise LimitError(path, f"{what} {v} exceeds the limit of {limit}")


def _walk(value: Any, path: str, limits: Limits, skip: frozenset[str] = frozenset()) -> None:
    """Bound string lengths and list sizes of a JSON-like tree (iterative; arrays skipped)."""
    stack: list[tuple[Any, str]] = [(value, path)]
    while stack:
        v, where = stack.pop()
        if isinstance(v, str):
            if len(v) > limits.max_string_length:
                raise LimitError(
                    where, f"a string of {len(v)} characters; the limit is {limits.max_string_length}"
                )
        elif isinstance(v, dict):
            for k, item in v.items():
                if isinstance(k, str) and len(k) > limits.max_string_length:
                    raise LimitError(
                        where, f"a key of {len(k)} characters; the limit is {limits.max_string_length}"
                    )
                sub = f"{where}.{k}" if where else str(k)
                if where == path and k in skip:
                    continue
                stack.append((item, sub))
        elif isinstance(v, list):
            if len(v) > limits.max_list_items:
                raise LimitError(where, f"a list of {len(v)} items; the limit is {limits.max_list_items}")
            stack.extend((item, f"{where}[{i}]") for i, item in enumerate(v))


def metadata_depth(value: Any) -> int:
    """Nesting depth of dicts/lists (0 for a scalar), without recursion."""
    deepest = 0
    stack: list[tuple[Any, int]] = [(value, 0)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, (dict, list)):
            d += 1
            deepest = max(deepest, d)
            stack.extend((item, d) for item in (v.values() if isinstance(v, dict) else v))
    return deepest


def check_metadata(value: Any, path: str, limits: Limits = DEFAULT_LIMITS) -> None:
    """Free provenance: bounded depth (pickling and hashing recurse) and size."""
    depth = metadata_depth(value)
    if depth > limits.max_metadata_depth:
        raise LimitError(path, f"nested {depth} levels deep; the limit is {limits.max_metadata_depth}")
    try:
        size = len(json.dumps(value, separators=(",", ":"), default=str))
    except (TypeError, ValueError, RecursionError):
        return  # not JSON-like: the document parser names the problem
    if size > limits.max_metadata_bytes:
        raise LimitError(path, f"{size} bytes as JSON; the limit is {limits.max_metadata_bytes}")


def _name_lengths(mapping: Any, path: str, limits: Limits) -> None:
    if isinstance(mapping, dict):
        for name in mapping:
            if isinstance(name, str) and len(name) > limits.max_name_length:
                raise LimitError(
                    path, f"a name of {len(name)} characters; the limit is {limits.max_name_length}"
                )


def check_mesh(d: Any, limits: Limits = DEFAULT_LIMITS, prefix: str = "") -> None:
    """Sizes of a raw mesh dict (JSON lists or NPZ arrays) before anything is converted.

    Declared sizes are compared with the actual arrays: ``n_nodes`` cannot exceed the number
    of parameters (each node owns an ``x`` parameter), and the parallel arrays must agree in
    length, so a small document cannot make the parser allocate for 10^9 nodes.
    """
    if not isinstance(d, dict):
        return
    p = prefix
    n_nodes = _int(d.get("n_nodes"))
    _at_most(d.get("n_nodes"), f"{p}n_nodes", limits.max_nodes, "n_nodes")
    _count(d.get("parameters"), f"{p}parameters", limits.max_parameters, "parameters")
    _count(d.get("elements"), f"{p}elements", limits.max_elements, "elements")
    for key in ("map_rows", "map_params", "map_weights"):
        _count(d.get(key), f"{p}{key}", limits.max_map_triplets, "map entries")
    n_par = _length(d.get("parameters"))
    if n_nodes is not None and n_par is not None and n_nodes > n_par:
        raise LimitError(
            f"{p}n_nodes",
            f"declares {n_nodes} nodes but the mesh has {n_par} parameters (each node needs its own 'x')",
        )
    if n_par is not None:
        for key in ("parameter_node", "parameter_label", "parameter_version"):
            n = _length(d.get(key))
            if n is not None and n != n_par:
                raise LimitError(f"{p}{key}", f"has {n} entries; there are {n_par} parameters")
    maps = [(k, _length(d.get(k))) for k in ("map_rows", "map_params", "map_weights")]
    sizes = {n for _, n in maps if n is not None}
    if len(sizes) > 1:
        raise LimitError(
            f"{p}map_params",
            "map_rows, map_params and map_weights differ in length " + str(tuple(n for _, n in maps)),
        )
    n_el = _length(d.get("elements"))
    bounds = {
        "node_sets": limits.max_nodes,
        "face_sets": 6 * limits.max_elements,
        "element_sets": limits.max_elements,
    }
    for kind in MESH_SET_KINDS:
        sets = d.get(kind)
        if not isinstance(sets, dict):
            continue
        if len(sets) > limits.max_sets:
            raise LimitError(f"{p}{kind}", f"{len(sets)} entries; the limit is {limits.max_sets}")
        _name_lengths(sets, f"{p}{kind}", limits)
        for name, value in sets.items():
            where = f"{p}{kind}.{name}"
            if kind in bounds:
                _count(value, where, bounds[kind], "entries")
            elif kind == "node_fields":
                if n_nodes is not None:
                    _count(value, where, n_nodes, "rows (one per node)")
                width = _node_field_width(value)
                if width is not None and width > limits.max_node_field_width:
                    raise LimitError(
                        where, f"{width} values per node; the limit is {limits.max_node_field_width}"
                    )
    if n_el is not None and n_el > 0:
        _count(d.get("map_rows"), f"{p}map_rows", max(64 * 64 * n_el, 1), "map entries for the elements")
    if "metadata" in d:
        check_metadata(d["metadata"], f"{p}metadata", limits)
    _walk(
        {k: v for k, v in d.items() if k not in MESH_ARRAYS and k not in MESH_SET_KINDS},
        p.rstrip("."),
        limits,
    )


def _node_field_width(value: Any) -> int | None:
    if isinstance(value, np.ndarray):
        return int(np.prod(value.shape[1:])) if value.ndim > 1 else 1
    if isinstance(value, list) and value:
        first = value[0]
        n = 1
        while isinstance(first, list):
            n *= len(first)
            first = first[0] if first else None
        return n
    return None


def _get(d: Any, *keys: str) -> Any:
    for k in keys:
        if not isinstance(d, dict):
            return None
        d = d.get(k)
    return d


def _num(value: Any) -> float | None:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        return None
    v = float(value)
    return v if v == v and abs(v) != float("inf") else None


def protocol_steps(d: dict[str, Any]) -> tuple[int, list[str]]:
    """FE steps of a ``protocol: beat`` request (None-safe on a raw dict) and the fields used.

    ``beats x ceil(cycle / dt_s) + inflation_steps``: every step at ``dt_s`` is the worst case
    (the adaptive diastolic step only shortens it). ``(0, [])`` for a static request.
    """
    if d.get("protocol") != "beat" or not isinstance(d.get("beat"), dict):
        return 0, []
    b = d["beat"]
    beats = _int(b.get("beats"))
    beats = 1 if beats is None or beats < 1 else beats
    cycle = _num(b.get("cycle_length_s"))
    if cycle is None:
        rate = _num(b.get("heart_rate_bpm"))
        cycle = cycle_length_s(rate if rate and rate > 0 else HEART_RATE.default_bpm)
    dt = _num(b.get("dt_s"))
    dt = REQUEST_DT_S if dt is None or dt <= 0 else dt
    inflation = _int(b.get("inflation_steps"))
    inflation = 4 if inflation is None or inflation < 0 else inflation
    per_beat = math.ceil(min(abs(cycle) / dt, 1e15))
    return beats * per_beat + inflation, ["beat.beats", "beat.dt_s"]


def check_protocol(d: dict[str, Any], limits: Limits) -> None:
    """Bounds of the heartbeat block: beats, time steps in all, halvings, inflation steps."""
    b = d.get("beat")
    if not isinstance(b, dict):
        return
    _at_most(b.get("beats"), "beat.beats", limits.max_beats, "beats")
    _at_most(b.get("max_cuts"), "beat.max_cuts", limits.max_cuts, "max_cuts")
    _at_most(b.get("inflation_steps"), "beat.inflation_steps", limits.max_load_steps, "inflation steps")
    _at_most(
        _get(b, "circulation", "prerun_beats"), "beat.circulation.prerun_beats", limits.max_beats, "beats"
    )
    total, _ = protocol_steps(d)
    if total > limits.max_time_steps:
        raise LimitError(
            "beat.dt_s",
            f"{total:.3g} time steps in all (beat.beats x cycle / beat.dt_s); "
            f"the limit is {limits.max_time_steps}",
        )


def estimate_cost(d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> tuple[int, list[tuple[str, str]]]:
    """``unknowns x steps x Newton estimate`` of a raw request, with the fields behind each factor."""
    mesh = d.get("mesh")
    if not isinstance(mesh, dict):
        mesh = {}  # by reference (mesh_id) or missing: no size to count here
    n_par = _length(mesh.get("parameters"))
    n_nodes = _int(mesh.get("n_nodes"))
    n_el = _length(mesh.get("elements"))
    inc = d.get("incompressibility")
    if not isinstance(inc, dict):
        inc = {}
    method = inc.get("method", "mixed")
    n_p = 0
    if method == "mixed":
        n_p = 8 * (n_el or 0) if inc.get("pressure") == "discontinuous" else (n_nodes or 0)
    unknowns = 3 * (n_par or 0) + n_p
    steps = _int(_get(d, "load_steps", "count"))
    steps = 10 if steps is None else max(steps, 1)
    step_parts = [("load_steps.count", f"{steps} load steps")]
    beat_steps, beat_fields = protocol_steps(d)
    if beat_fields:
        steps = beat_steps
        step_parts = [(f, f"{steps} time steps (beats x cycle / dt_s + inflation)") for f in beat_fields]
    its = _int(_get(d, "solver", "max_iterations"))
    newton = limits.newton_estimate if its is None else max(1, min(its, limits.newton_estimate))
    cost = unknowns * steps * newton
    parts = [
        ("mesh.parameters", f"{unknowns} unknowns (3 x {n_par or 0} parameters + {n_p} pressure)"),
        *step_parts,
        ("solver.max_iterations", f"{newton} Newton iterations per step (estimate)"),
    ]
    return cost, parts


def check_request(d: Any, limits: Limits = DEFAULT_LIMITS) -> None:
    """Every bound of a raw simulation-request dict (mesh inline or not), cheapest first."""
    if not isinstance(d, dict):
        return
    for key in REQUEST_LISTS:
        bound = getattr(limits, f"max_{key}")
        _count(d.get(key), key, bound, key)
    _at_most(_get(d, "load_steps", "count"), "load_steps.count", limits.max_load_steps, "load step count")
    _at_most(_get(d, "load_steps", "max_cuts"), "load_steps.max_cuts", limits.max_cuts, "max_cuts")
    _at_most(
        _get(d, "quadrature", "order"), "quadrature.order", limits.max_quadrature_order, "quadrature order"
    )
    _at_most(
        _get(d, "solver", "max_iterations"),
        "solver.max_iterations",
        limits.max_newton_iterations,
        "max_iterations",
    )
    check_protocol(d, limits)
    probes = d.get("probes")
    for i, p in enumerate(probes if isinstance(probes, list) else []):
        name = p.get("name") if isinstance(p, dict) else None
        if isinstance(name, str) and len(name) > limits.max_name_length:
            raise LimitError(
                f"probes[{i}].name", f"{len(name)} characters; the limit is {limits.max_name_length}"
            )
    if "metadata" in d:
        check_metadata(d["metadata"], "metadata", limits)
    if "mesh" in d:
        check_mesh(d["mesh"], limits, "mesh.")
    _walk(d, "", limits, skip=frozenset({"mesh", "metadata"}))
    cost, parts = estimate_cost(d, limits)
    if cost > limits.max_cost:
        head = (
            f"estimated cost {cost:.3g} (unknowns x steps x Newton iterations) exceeds the per-job "
            f"budget of {limits.max_cost:.3g}; use fewer load steps or a coarser mesh"
        )
        items = [(path, f"{what}: {head}") for path, what in parts]
        raise LimitError(items[1][0], items[1][1], items)
