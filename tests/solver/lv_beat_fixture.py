"""The solver tests' heartbeat request of a small human LV (the former ``examples/beat_lv.py`` request).

The solver tests (beat protocol, coupling, resume, stress fields, stability, the service's beat
jobs) measured their tolerances, step counts and valve timings on this request: the analytic
``land-helix`` fibres, Lumens with σ scale 0.6 and C_rest 0.02, R1's own circulation, full-step
Newton–Krylov. It is kept here unchanged (byte for byte) so that those tests keep testing the
solver; the product's beats (add-on, CLI, examples, reproduction) are built by
:func:`shared.documents.beat_request.build_beat_request` on :mod:`shared.physiology.defaults`.
"""

from __future__ import annotations

import json

from shared.documents.mesh_document import MeshDocument
from shared.documents.simulation_request import BEAT_STABILISATION_KPA
from shared.physiology import defaults
from shared.physiology.fibres import FIELD, Chamber, heart_frames, with_frames
from shared.templates.lv_ellipsoid import SIZES, lv_ellipsoid

HO_JAFARI = defaults.HO_JAFARI.parameters()
# the fixture's contractility: the small LV's calibration before the one physics (0.5 gave EF
# 41.3 % in beat 1, 0.6 gives 45.0 / 48.8 / 50.6 % in beats 1-3); the solver tests' tolerances
# and step counts were measured on it
FIXTURE_SIGMA_SCALE = 0.6
# Newton-Krylov (GMRES on the old factor) with rtol 1e-6: on the 8x4x1 LV, 30 systolic steps took
# 45.8 s against 100.2 s for full Newton at 1e-8 (same script; p and V identical to 4 and 5 digits).
STRATEGY, RTOL = "newton-krylov", 1e-6


def beat_request(
    mesh=(6, 3, 1),
    beats: int = 3,
    dt: float = 0.001,
    dt_max: float = 0.005,
    sigma_scale: float = FIXTURE_SIGMA_SCALE,
    prerun_beats: int = 10,
    state_every_ms: float = 10.0,
    strategy: str | None = STRATEGY,
    rtol: float = RTOL,
    mesh_doc: MeshDocument | None = None,
    stabilisation: float = BEAT_STABILISATION_KPA,
    fit: str = "first-beat",
) -> dict:
    """The request document (a dict) of the human LV heartbeat.

    ``mesh_doc`` replaces the template (then ``mesh`` is ignored): its fibres are nodal frames, its
    own or the helix rule's, because the analytic ``land-helix`` rule assumes the template's
    ellipsoids.
    """
    endo, epi, _ = SIZES["human"]
    if mesh_doc is None:
        doc = lv_ellipsoid(*mesh, size="human")
        fibres = {
            "rule": "land-helix",
            "endo_deg": 60.0,
            "epi_deg": -60.0,
            "endo": list(endo),
            "epi": list(epi),
        }
    else:
        missing = [
            f"face set {n!r}" for n in ("endocardium", "epicardium", "base") if n not in mesh_doc.face_sets
        ]
        missing += [] if "lv" in mesh_doc.cavities else ["cavity 'lv'"]
        if missing:
            raise SystemExit(f"--mesh-file: the mesh has no {', '.join(missing)} (an LV needs them)")
        doc = mesh_doc
        if FIELD not in doc.node_fields:
            R = heart_frames(doc, [Chamber("ventricle", "LV", ("endocardium",), ("epicardium",))])
            doc = with_frames(doc, R, rule={"rule": "helix", "endo_deg": 60.0, "epi_deg": -60.0})
        fibres = {"rule": "nodal"}
    return {
        "format": "hermite-heart-simulation-request",
        "version": 1,
        "mesh": json.loads(json.dumps(doc.to_dict(), default=lambda a: a.tolist())),
        "materials": [{"element_set": None, "model": "holzapfel_ogden", "parameters": HO_JAFARI}],
        # κ/2 (J − 1)² on the mixed form (the beat default, 30 kPa): without it the 12x6x1 LV's
        # volumetric modes went unstable in ejection (shared/documents/simulation_request.py)
        "incompressibility": {
            "method": "mixed",
            "pressure": "continuous",
            "stabilisation": stabilisation,
        },
        "fibres": fibres,
        "constraints": [{"face_set": "base", "components": [0, 1, 2], "labels": "face"}],
        "load_steps": {"count": 4, "max_cuts": 6},
        "solver": {"max_iterations": 20, "rtol": rtol, "linear_solver": "auto"}
        | ({} if strategy is None else {"strategy": strategy}),
        "protocol": "beat",
        "beat": {
            "version": 1,
            "heart_rate_bpm": 75,
            "beats": beats,
            "dt_s": dt,
            "dt_max_s": dt_max,
            "activation": [{"element_set": None, "onset_s": 0.0}],
            "active": {"model": "lumens", "sigma_scale": sigma_scale, "transverse_fraction": 0.3},
            # fit: the 0D LV refitted to the FE beat 1, circulation re-seeded (periodic from beat 2)
            "circulation": {"model": "R1", "prerun_beats": prerun_beats, "fit": fit},
            "fe_chambers": {"lv": "lv"},
            "output": {"state_every_ms": state_every_ms},
        },
        "metadata": {"example": "examples/beat_lv.py", "mesh": list(mesh) if mesh_doc is None else "file"},
    }
