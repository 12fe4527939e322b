"""From a client's document to a stored job: resolve ``mesh_id``, validate, hash, dedup, queue.

Validation happens here, before queuing (issue 5), cheapest first (issue 14):
:func:`solver_service.limits.check_request` bounds every size, count and order of the raw dict and
the estimated cost; :meth:`SimulationRequest.from_dict` checks the document;
:func:`solver_service.simulate.validate_request` checks it against the mesh (unknown set
names, inverted elements; no DOF map); :mod:`.checks` refuses what would fail in the
solver (degenerate fibre frames, empty cavities, free rigid-body motions). Each raises
``DocumentError(path, message)``.

Identical requests are recognised by a SHA-256 of the canonical request (sorted-key JSON of
``to_dict()`` with the mesh inline) and the solver version (ecosystem.md §d: key results by a
hash of mesh + parameters + code version). An identical request that is still queued or
running is *shared*: the submission gets its own record following that job's solve (one
solve, a record per submitter, each cancelled on its own; see :func:`submit`); one that already
succeeded is reused as a new record sharing its result.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from typing import Any

from shared.documents.document_files import loads_npz, to_jsonable
from shared.documents.errors import DocumentError
from solver_service.limits import DEFAULT_LIMITS, Limits, check_request

from .. import __version__
from .store import Job, JobStore, check_id


class QueueFull(Exception):
    """More queued jobs than the settings allow (the API answers 429)."""


def check_capacity(store: JobStore, adding: int, limit: int) -> None:
    queued = store.count("queued")
    if queued + adding > limit:
        raise QueueFull(f"{queued} jobs are queued and the limit is {limit}; try again later")


def find_non_finite(obj: Any, path: str = "") -> str | None:
    """Path of the first NaN/inf float inside nested dicts/lists, or None.

    >>> find_non_finite({"loads": [{"pressure": float("nan")}]})
    'loads[0].pressure'
    """
    stack: list[tuple[Any, str]] = [(obj, path)]
    while stack:
        value, where = stack.pop()
        if isinstance(value, float):
            if not math.isfinite(value):
                return where or "$"
        elif isinstance(value, dict):
            stack.extend((v, f"{where}.{k}" if where else str(k)) for k, v in reversed(list(value.items())))
        elif isinstance(value, list):
            stack.extend((v, f"{where}[{i}]") for i, v in reversed(list(enumerate(value))))
    return None


@dataclass(frozen=True)
class Prepared:
    request_json: bytes
    request_hash: str


def resolve_mesh(data: dict[str, Any], store: JobStore) -> dict[str, Any]:
    """Replace a ``mesh_id`` reference by the stored mesh document (the job file is self-contained)."""
    if "mesh_id" not in data or data.get("mesh") is not None:
        return data
    mesh_id = data["mesh_id"]
    try:
        check_id(mesh_id)
    except ValueError:
        raise DocumentError(
            "mesh_id", f"malformed mesh id {str(mesh_id)[:80]!r}; use the id POST /v1/meshes returned"
        ) from None
    blob = store.mesh_bytes(mesh_id)
    if blob is None:
        raise DocumentError("mesh_id", f"no mesh with id {mesh_id}")
    out = {k: v for k, v in data.items() if k != "mesh_id"}
    out["mesh"] = loads_npz(blob)
    return out


def prepare(data: dict[str, Any], store: JobStore, limits: Limits = DEFAULT_LIMITS) -> Prepared:
    """Validate a simulation request dict; returns its canonical JSON and content hash."""
    check_request(data, limits)  # before the mesh is read from disk
    return prepare_resolved(resolve_mesh(data, store), limits)


def prepare_resolved(data: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> Prepared:
    """:func:`prepare` for a request whose ``mesh_id`` is already resolved (needs no store)."""
    from shared.documents.simulation_request import SimulationRequest
    from solver_service.simulate import validate_request

    from .checks import check_fibre_rule, check_physics

    check_request(data, limits)
    request = SimulationRequest.from_dict(data)
    check_fibre_rule(request)
    validate_request(request)
    check_physics(request)
    stored = to_jsonable(request.to_dict())
    # The hash ignores metadata (provenance only, house-style §4.2); the stored request keeps it.
    content = {k: v for k, v in stored.items() if k != "metadata"}
    content["mesh"] = {k: v for k, v in content["mesh"].items() if k != "metadata"}
    try:
        text = json.dumps(stored, allow_nan=False, separators=(",", ":"))
    except ValueError:  # NaN/inf in a free-form field (metadata) of an NPZ-encoded request
        raise DocumentError(find_non_finite(stored) or "$", "is not finite (NaN or infinity)") from None
    canonical = json.dumps(content, sort_keys=True, separators=(",", ":"))
    digest = hashlib.sha256(f"hermite-heart {__version__}\n{canonical}".encode()).hexdigest()
    return Prepared(text.encode(), digest)


def submit(
    prepared: Prepared,
    store: JobStore,
    *,
    reuse: bool,
    group_id: str | None = None,
    parameters: dict[str, Any] | None = None,
) -> tuple[Job, bool]:
    """Create the job record; returns (job, needs_running).

    With ``reuse``: a finished twin (same hash, succeeded) is reused as a new record sharing
    its result file; an active twin (queued or running) is joined by a plain submission
    (``group_id`` None): a new record follows the twin's solve and no second solve is queued
    (:meth:`JobStore.join_job`). The look-up and the insert happen under one lock, so five
    identical requests at once make one solve. Sweep points always get their own record (a
    sweep lists its own jobs).
    """
    with store.submit_lock:
        if reuse:
            twin = store.find_succeeded(prepared.request_hash)
            if twin is not None:
                return store.reuse_job(
                    twin, prepared.request_json, group_id=group_id, parameters=parameters
                ), False
            if group_id is None:
                active = store.find_active(prepared.request_hash)
                if active is not None:
                    return store.join_job(active, prepared.request_json, parameters=parameters), False
        return store.create_job(
            prepared.request_json, prepared.request_hash, group_id=group_id, parameters=parameters
        ), True


# ---------------------------------------------------------------------- sweeps
def _set_path(doc: dict[str, Any], path: str, value: Any) -> None:
    """Set ``doc[a][b][0]...`` for the dotted path ``a.b.0`` (an existing field only)."""
    parts = path.split(".")
    node: Any = doc
    for i, part in enumerate(parts):
        where = f"grid.{path}"
        last = i == len(parts) - 1
        if isinstance(node, dict):
            if part not in node:
                raise DocumentError(where, f"the request has no field {'.'.join(parts[: i + 1])!r}")
            if last:
                node[part] = value
            else:
                node = node[part]
        elif isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise DocumentError(where, f"{part!r} is not an index of the list at {'.'.join(parts[:i])!r}")
            if last:
                node[int(part)] = value
            else:
                node = node[int(part)]
        else:
            raise DocumentError(where, f"{'.'.join(parts[:i])!r} is not an object or list")


def expand_grid(
    request: dict[str, Any], grid: Any, max_jobs: int
) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """The cartesian product of ``grid`` ({dotted path: [values]}) applied to ``request``.

    Returns (request variant, {path: value}) pairs. Only existing fields may be varied, so a
    typo in a path is a 422 rather than a silently ignored key.
    """
    if not isinstance(grid, dict) or not grid:
        raise DocumentError("grid", "expected a non-empty object {field path: [values]}")
    axes = []
    for path, values in grid.items():
        if not isinstance(values, list) or not values:
            raise DocumentError(f"grid.{path}", "expected a non-empty list of values")
        axes.append((path, values))
    total = 1
    for _, values in axes:
        total *= len(values)
    if total > max_jobs:
        raise DocumentError("grid", f"the grid has {total} combinations; the limit is {max_jobs}")
    out = []
    # The inline mesh is shared by every variant unless the grid varies it: 256 deep copies of
    # a large mesh would be gigabytes for one request.
    share_mesh = "mesh" in request and not any(path.split(".")[0] == "mesh" for path, _ in axes)
    for combo in itertools.product(*(values for _, values in axes)):
        if share_mesh:
            variant = copy.deepcopy({k: v for k, v in request.items() if k != "mesh"})
            variant["mesh"] = request["mesh"]
        else:
            variant = copy.deepcopy(request)
        chosen = {}
        for (path, _), value in zip(axes, combo, strict=False):
            _set_path(variant, path, value)
            chosen[path] = value
        out.append((variant, chosen))
    return out
