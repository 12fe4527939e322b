"""The body sections of a simulation request: materials, loads, constraints and fibres.

Each parser takes the section's JSON value and the field path, and returns the plain validated
dict the solver reads (:class:`shared.documents.simulation_request.SimulationRequest`).
"""

from __future__ import annotations

from typing import Any

from .errors import DocumentError
from .mesh_document import require_mapping
from .request_fields import finite_number, nonempty_name, unknown_keys, vector

MATERIAL_PARAMETERS: dict[str, tuple[str, ...]] = {
    "neo_hookean": ("mu",),
    "mooney_rivlin": ("c1", "c2"),
    "guccione": ("C", "bf", "bt", "bfs"),
    "holzapfel_ogden": ("a", "b", "af", "bf"),
}
FIBRE_RULES = ("none", "uniform", "land-helix", "nodal")
VALVE_MOTIONS = ("rigid", "in_plane", "fixed", "axial")


def material_spec(m: Any, path: str) -> dict[str, Any]:
    m = require_mapping(m, path)
    unknown_keys(m, {"element_set", "model", "parameters"}, path)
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
        out[k] = finite_number(params[k], f"{path}.parameters.{k}", minimum=0.0)
    return {
        "element_set": nonempty_name(m.get("element_set"), f"{path}.element_set", optional=True),
        "model": model,
        "parameters": out,
    }


def load_spec(ld: Any, path: str) -> dict[str, Any]:
    ld = require_mapping(ld, path)
    kind = ld.get("type")
    if kind == "pressure":
        unknown_keys(ld, {"type", "face_set", "value", "name"}, path)
        return {
            "type": kind,
            "face_set": nonempty_name(ld.get("face_set"), f"{path}.face_set"),
            "value": finite_number(ld.get("value"), f"{path}.value"),
            "name": nonempty_name(ld.get("name", ld.get("face_set")), f"{path}.name"),
        }
    if kind == "active_tension":
        unknown_keys(ld, {"type", "element_set", "value", "transverse_fraction"}, path)
        return {
            "type": kind,
            "element_set": nonempty_name(ld.get("element_set"), f"{path}.element_set", optional=True),
            "value": finite_number(ld.get("value"), f"{path}.value"),
            "transverse_fraction": finite_number(
                ld.get("transverse_fraction", 0.0), f"{path}.transverse_fraction", minimum=0.0
            ),
        }
    raise DocumentError(f"{path}.type", f"unknown load type {kind!r}; known: pressure, active_tension")


def valve_plane_spec(c: dict[str, Any], path: str) -> dict[str, Any]:
    """``{type: valve_plane, node_set, motion: rigid | in_plane | fixed}``, or ``{type: valve_plane,
    face_set, motion: axial}`` (a flat face that translates along its normal, its nodes free in
    the plane); the set and the ring's geometry (3+ nodes, not collinear; an axial face flat in a
    coordinate plane) are checked against the mesh by the solver
    (solver_service/mechanics/constraints.py), naming this path."""
    unknown_keys(c, {"type", "node_set", "face_set", "motion"}, path)
    motion = c.get("motion")
    if motion not in VALVE_MOTIONS:
        raise DocumentError(f"{path}.motion", f"must be one of {list(VALVE_MOTIONS)}, got {motion!r}")
    if motion == "axial":
        if "face_set" not in c or "node_set" in c:
            raise DocumentError(
                f"{path}.face_set",
                "a translating (axial) valve plane needs the face set that translates (and no node_set)",
            )
        return {
            "type": "valve_plane",
            "face_set": nonempty_name(c["face_set"], f"{path}.face_set"),
            "motion": motion,
        }
    if "face_set" in c:
        raise DocumentError(f"{path}.face_set", f"only an axial valve plane takes a face set, not {motion!r}")
    if "node_set" not in c:
        raise DocumentError(f"{path}.node_set", "a valve plane needs the node set of its annulus")
    return {
        "type": "valve_plane",
        "node_set": nonempty_name(c["node_set"], f"{path}.node_set"),
        "motion": motion,
    }


def constraint_spec(c: Any, path: str) -> dict[str, Any]:
    c = require_mapping(c, path)
    if "type" in c:
        if c["type"] != "valve_plane":
            raise DocumentError(
                f"{path}.type",
                f"unknown constraint type {c['type']!r}; known: valve_plane (or no type: Dirichlet)",
            )
        return valve_plane_spec(c, path)
    unknown_keys(c, {"node_set", "face_set", "components", "labels", "displacement"}, path)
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
        labels = [nonempty_name(v, f"{path}.labels[{i}]") for i, v in enumerate(labels)]
    elif labels not in ("face", "all"):
        raise DocumentError(f"{path}.labels", f"must be 'face', 'all' or a list of labels, got {labels!r}")
    out = {
        "components": sorted(set(comps)),
        "labels": labels,
        "displacement": vector(c.get("displacement", [0.0, 0.0, 0.0]), f"{path}.displacement"),
    }
    key = "node_set" if "node_set" in c else "face_set"
    out[key] = nonempty_name(c[key], f"{path}.{key}")
    return out


def fibres_spec(f: Any) -> dict[str, Any]:
    f = require_mapping(f, "fibres")
    rule = f.get("rule", "none")
    if rule not in FIBRE_RULES:
        raise DocumentError("fibres.rule", f"unknown rule {rule!r}; known: {list(FIBRE_RULES)}")
    if rule == "none":
        return {"rule": rule}
    if rule == "uniform":
        fib = vector(f.get("fibre", [1, 0, 0]), "fibres.fibre")
        sheet = vector(f.get("sheet", [0, 1, 0]), "fibres.sheet")
        if sum(v * v for v in fib) == 0:
            raise DocumentError("fibres.fibre", "must not be zero")
        return {"rule": rule, "fibre": fib, "sheet": sheet}
    if (
        rule == "nodal"
    ):  # the mesh's node_fields[field] (N, 3, 3), log-Euclidean (shared/physiology/fibres.py)
        out = {"rule": rule, "field": nonempty_name(f.get("field", "fibre_frame"), "fibres.field")}
        if f.get("axis") is not None:
            axis = vector(f["axis"], "fibres.axis")
            if sum(v * v for v in axis) == 0:
                raise DocumentError("fibres.axis", "must not be zero")
            out["axis"] = axis
        return out
    return {
        "rule": rule,
        "endo_deg": finite_number(f.get("endo_deg", 90.0), "fibres.endo_deg"),
        "epi_deg": finite_number(f.get("epi_deg", -90.0), "fibres.epi_deg"),
        "endo": vector(f.get("endo", [7.0, 17.0]), "fibres.endo", 2),
        "epi": vector(f.get("epi", [10.0, 20.0]), "fibres.epi", 2),
    }
