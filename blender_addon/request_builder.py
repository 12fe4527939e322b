"""Simulation requests from the panel's choices (protocol, pressure, steps) and a heart-mesh document.

Passive inflation is Land et al. (2015) Problem 2 (``../shared/docs/verification-benchmarks.md``
§2): isotropic Guccione (C = 10 kPa, b_f = b_t = b_fs = 1), incompressible (mixed form), the base
face set fixed, a follower pressure on the cavity's face set ramped over equal load steps. The
result is validated by :class:`shared.simulation_request.SimulationRequest`, so a bad choice
(an unknown set) is reported before anything is sent. No bpy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .shared.errors import DocumentError
from .shared.mesh_document import MeshDocument
from .shared.simulation_request import FORMAT, SimulationRequest

GUCCIONE_ISOTROPIC = {"C": 10.0, "bf": 1.0, "bt": 1.0, "bfs": 1.0}  # kPa, -, -, - (Land 2015 Problem 2)


def passive_inflation(
    mesh: MeshDocument,
    pressure_kpa: float,
    steps: int,
    *,
    cavity: str | None = None,
    fixed_face_set: str = "base",
) -> dict[str, Any]:
    """A validated passive-inflation request mapping for ``mesh``.

    Parameters
    ----------
    mesh : MeshDocument
        Needs a cavity (default: its first) and the face set ``fixed_face_set``.
    pressure_kpa : float
        End-diastolic cavity pressure (kPa), reached at the last step.
    steps : int
        Equal load steps (each halved on a failed Newton solve, up to 6 times).
    """
    if not mesh.cavities:
        raise DocumentError("cavities", "the mesh has no cavity to inflate (mark its endocardial face set)")
    name = cavity or next(iter(mesh.cavities))
    if name not in mesh.cavities:
        raise DocumentError("cavity", f"unknown cavity {name!r}; the mesh has {sorted(mesh.cavities)}")
    if fixed_face_set not in mesh.face_sets:
        raise DocumentError(
            "constraints",
            f"face set {fixed_face_set!r} to fix is missing; the mesh has {sorted(mesh.face_sets)}",
        )
    data = {
        "format": FORMAT,
        "version": 1,
        "mesh": mesh.to_dict(),
        "materials": [{"element_set": None, "model": "guccione", "parameters": dict(GUCCIONE_ISOTROPIC)}],
        "incompressibility": {"method": "mixed"},
        "loads": [{"type": "pressure", "face_set": mesh.cavities[name], "value": float(pressure_kpa)}],
        "constraints": [{"face_set": fixed_face_set, "components": [0, 1, 2], "labels": "face"}],
        "load_steps": {"count": int(steps), "max_cuts": 6},
        "metadata": {
            "generator": "hermite-heart blender add-on",
            "protocol": "passive_inflation",
            "cavity": name,
        },
    }
    return SimulationRequest.from_dict(data).to_dict()


# Reduced Holzapfel–Ogden of Jafari et al. 2019 (kPa; ../shared/docs/physiology.md §1.2); atria
# twice as stiff (§3.3). The Lumens σ_act scale: the calibration of examples/beat_lv.py.
HO_JAFARI = {"a": 0.684, "b": 9.726, "af": 0.51, "bf": 15.779}
ATRIAL_STIFFENING = 2.0
SIGMA_SCALE = 0.6  # examples/beat_lv.py: EF 45-51 % over three beats of the human LV
ATRIAL_ONSET_S = -0.120  # atria activated 120 ms before the ventricles (Jafari 2019)


def with_beat_fibres(mesh: MeshDocument, endo_deg: float = 60.0, epi_deg: float = -60.0) -> MeshDocument:
    """The mesh with nodal fibre frames: its own if it has them, else the rule of its chambers.

    Ventricles get the helix rule (``endo_deg`` at the endocardium to ``epi_deg`` at the
    epicardium, linear across the wall); the chambers are recognised by their element and face
    sets (an LV with ``endocardium``/``epicardium``, a biventricular mesh with
    ``lv_endocardium``/``rv_endocardium``). Deterministic: the same mesh gives the same frames.
    """
    from .shared import fibres

    if fibres.FIELD in mesh.node_fields:
        return mesh
    rule = fibres.HelixRule(endo_deg=endo_deg, epi_deg=epi_deg)
    for name, chambers in fibres.TEMPLATE_CHAMBERS.items():
        sets_ok = all(
            ch.element_set in mesh.element_sets and all(f in mesh.face_sets for f in (*ch.endo, *ch.epi))
            for ch in chambers
        )
        if sets_ok:
            frames = fibres.heart_frames(mesh, chambers, rule)
            return fibres.with_frames(
                mesh,
                frames,
                rule.long_axis,
                {"helix_endo_deg": endo_deg, "helix_epi_deg": epi_deg, "rule_of": name},
            )
    if "LV" not in mesh.element_sets:
        # an LV-only mesh whose element set is not named: every element is the LV
        from dataclasses import replace

        mesh = replace(mesh, element_sets={**mesh.element_sets, "LV": np.arange(mesh.n_elements)})
        if all(f in mesh.face_sets for f in ("endocardium", "epicardium")):
            return with_beat_fibres(mesh, endo_deg, epi_deg)
    raise DocumentError(
        "fibres",
        "no fibre rule for this mesh: give it face sets endocardium/epicardium (LV) or "
        "lv_endocardium/rv_endocardium/epicardium (biventricular), or nodal fibre frames",
    )


def heartbeat(
    mesh: MeshDocument,
    *,
    heart_rate_bpm: float = 75.0,
    beats: int = 3,
    sigma_scale: float = SIGMA_SCALE,
    fe_chambers: dict[str, str] | None = None,
    fixed_face_set: str = "base",
    infarct_set: str = "",
    infarct_scale: float = 0.1,
    materials: dict[str, dict[str, float]] | None = None,
    helix_deg: tuple[float, float] = (60.0, -60.0),
    dt_s: float = 0.001,
    state_every_ms: float = 10.0,
    prerun_beats: int = 10,
) -> dict[str, Any]:
    """A validated heartbeat (``protocol: beat``) request mapping for ``mesh``.

    Parameters
    ----------
    mesh : MeshDocument
        With cavities; every cavity named lv, rv, la or ra becomes an FE chamber unless
        ``fe_chambers`` says otherwise (the other chambers stay 0D elastances of R1).
    heart_rate_bpm, beats : float, int
        Cycle and number of beats (the run stops earlier at a periodic steady state).
    sigma_scale : float
        Scale of the Lumens σ_act (120 kPa): the contractility calibration.
    fixed_face_set : str
        Face set held fixed (the base plane).
    infarct_set, infarct_scale : str, float
        An element set (a region marked by selection) whose contractility is scaled (0.1: the
        paper's acute infarct); empty for a healthy heart.
    materials : {element set: HO parameters}, optional
        Per-region passive materials on top of the paper's reduced HO everywhere (atria, if
        the mesh has element sets LA/RA, twice as stiff).
    """
    if not mesh.cavities:
        raise DocumentError("cavities", "the mesh has no cavity to couple (mark its endocardial face set)")
    chambers = dict(fe_chambers or {k: k for k in mesh.cavities if k in ("lv", "rv", "la", "ra")})
    if not chambers:
        raise DocumentError(
            "fe_chambers", f"no cavity named lv, rv, la or ra; the mesh has {sorted(mesh.cavities)}"
        )
    for chamber, cavity in chambers.items():
        if cavity not in mesh.cavities:
            raise DocumentError(
                f"fe_chambers.{chamber}", f"unknown cavity {cavity!r}; the mesh has {sorted(mesh.cavities)}"
            )
    if fixed_face_set not in mesh.face_sets:
        raise DocumentError(
            "constraints",
            f"face set {fixed_face_set!r} to fix is missing; the mesh has {sorted(mesh.face_sets)}",
        )
    if infarct_set and infarct_set not in mesh.element_sets:
        raise DocumentError(
            "infarct_set",
            f"unknown region {infarct_set!r}; the mesh has "
            f"{sorted(mesh.element_sets)} (mark one from a selection)",
        )
    fibred = with_beat_fibres(mesh, *helix_deg)
    mats = [{"element_set": None, "model": "holzapfel_ogden", "parameters": dict(HO_JAFARI)}]
    for atrium in ("LA", "RA"):
        if atrium in mesh.element_sets:
            stiff = {k: (v * ATRIAL_STIFFENING if k in ("a", "af") else v) for k, v in HO_JAFARI.items()}
            mats.append({"element_set": atrium, "model": "holzapfel_ogden", "parameters": stiff})
    for region, params in (materials or {}).items():
        mats.append({"element_set": region, "model": "holzapfel_ogden", "parameters": dict(params)})
    activation = [{"element_set": None, "onset_s": 0.0}]
    for atrium in ("LA", "RA"):
        if atrium in mesh.element_sets:
            activation.append({"element_set": atrium, "onset_s": ATRIAL_ONSET_S})
    active: dict[str, Any] = {
        "model": "lumens",
        "sigma_scale": float(sigma_scale),
        "transverse_fraction": 0.3,
    }
    if infarct_set:
        active["contractility"] = [{"element_set": infarct_set, "scale": float(infarct_scale)}]
    data = {
        "format": FORMAT,
        "version": 1,
        "mesh": fibred.to_dict(),
        "materials": mats,
        "incompressibility": {"method": "mixed", "pressure": "continuous"},
        "fibres": {"rule": "nodal"},
        "constraints": [{"face_set": fixed_face_set, "components": [0, 1, 2], "labels": "face"}],
        "load_steps": {"count": 4, "max_cuts": 6},
        "solver": {"max_iterations": 20, "rtol": 1e-8, "linear_solver": "auto"},
        "protocol": "beat",
        "beat": {
            "version": 1,
            "heart_rate_bpm": float(heart_rate_bpm),
            "beats": int(beats),
            "dt_s": float(dt_s),
            "activation": activation,
            "active": active,
            "circulation": {"model": "R1", "prerun_beats": int(prerun_beats)},
            "fe_chambers": chambers,
            "output": {"state_every_ms": float(state_every_ms)},
        },
        "metadata": {
            "generator": "hermite-heart blender add-on",
            "protocol": "heartbeat",
            "infarct": infarct_set or None,
        },
    }
    return SimulationRequest.from_dict(data).to_dict()
