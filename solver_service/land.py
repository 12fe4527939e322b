"""Requests for the Land et al. (2015) benchmark problems and the exact sphere tests.

Definitions, reference values and bands: ``../shared/docs/verification-benchmarks.md`` §2,
§3.2, §6 and §6b. Each builder returns a :class:`SimulationRequest` whose probes are the
benchmark points, so ``run_simulation`` reports the benchmark quantity directly.
"""

from __future__ import annotations

from typing import Any

from shared.documents.simulation_request import SimulationRequest
from shared.templates import beam, lv_ellipsoid, sphere_shell

# §6b acceptance bands: (reference, half-width) in mm.
BANDS = {
    1: {"tip_z": (4.17, 0.02)},
    2: {"endo_apex_z": (-26.60, 0.15), "epi_apex_z": (-28.30, 0.15)},
    3: {"endo_apex_z": (-12.1, 0.4), "epi_apex_z": (-15.2, 0.4)},
}
GUCCIONE_P1 = {"C": 2.0, "bf": 8.0, "bt": 2.0, "bfs": 4.0}
GUCCIONE_P2 = {"C": 10.0, "bf": 1.0, "bt": 1.0, "bfs": 1.0}


# Stabilising penalty added to the mixed form on the LV (zero at J = 1;
# solver_service/fem/assembly.py): 3 times the material C keeps the Guccione tangent
# definite in the radial compression of the inflated wall (without it Newton stalls at
# 2.5 kPa on the LV and on the exact sphere alike). Larger values lock: on the P1 beam
# κ = 10 C moved the tip by −0.06 mm, so P1 (no compression instability) uses none.
STAB_FACTOR = 3.0


def _request(mesh, material: dict[str, Any], stab: float = 0.0, **kw: Any) -> SimulationRequest:
    if "incompressibility" not in kw:
        kw["incompressibility"] = {
            "method": "mixed",
            "pressure": "continuous",
            "stabilisation": stab * material["parameters"]["C"],
        }
    return SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": mesh.to_dict(),
            "materials": [{"element_set": None, **material}],
            **kw,
        }
    )


# Land P1 mesh grading towards the clamp (shared/templates/beam.py: x_i = L (i/n)^g). The
# clamped end of an incompressible beam is a stress singularity (on the clamped face J = 1
# forces du_x/dx = 0 against the bending strain; README "Land problem 1 convergence"):
# uniform meshes converge at an observed order below 1 (8x2x2 +0.018 mm, 24x6x6 +0.0097 mm
# against the peer's 4.1706). Graded with g = 3 the tip converges in a few elements (8x1x2:
# 4.16897; every mesh up to 24x1x4 / 16x2x4 / 16x1x6 lies in 4.1682-4.1690).
P1_GRADING = 3.0


def problem1(
    nx: int = 8, ny: int = 1, nz: int = 2, steps: int = 2, grading: float = P1_GRADING
) -> SimulationRequest:
    """Bending beam: clamp x = 0, follower pressure 0.004 kPa on z = 0, probe (10, 0.5, 1).

    ``grading`` power-grades the x nodes towards the clamp (1 = the uniform mesh used
    before; see :data:`P1_GRADING`). Two load steps reach the same end state as four or
    eight (to 1e-6 mm, measured), the Newton iteration count being the cost.
    """
    mesh = beam(nx=nx, ny=ny, nz=nz, grading=grading)
    return _request(
        mesh,
        {"model": "guccione", "parameters": GUCCIONE_P1},
        fibres={"rule": "uniform", "fibre": [1, 0, 0], "sheet": [0, 1, 0]},
        loads=[{"type": "pressure", "face_set": "z0", "value": 0.004}],
        constraints=[{"face_set": "x0", "components": [0, 1, 2], "labels": "face"}],
        load_steps={"count": steps, "max_cuts": 6},
        probes=[{"name": "tip", "point": [10.0, 0.5, 1.0]}],
        metadata={"benchmark": "land2015-problem1"},
    )


def _lv(circumferential: int, longitudinal: int, transmural: int):
    return lv_ellipsoid(circumferential=circumferential, longitudinal=longitudinal, transmural=transmural)


def problem2(
    circumferential: int = 6, longitudinal: int = 4, transmural: int = 1, steps: int = 2
) -> SimulationRequest:
    """LV inflation: base fixed, endocardial follower pressure 10 kPa, isotropic Guccione C = 10."""
    mesh = _lv(circumferential, longitudinal, transmural)
    return _request(
        mesh,
        {"model": "guccione", "parameters": GUCCIONE_P2},
        stab=STAB_FACTOR,
        loads=[{"type": "pressure", "face_set": "endocardium", "value": 10.0}],
        constraints=[{"face_set": "base", "components": [0, 1, 2], "labels": "face"}],
        load_steps={"count": steps, "max_cuts": 6},
        probes=[
            {"name": "endo_apex", "point": [0.0, 0.0, -17.0]},
            {"name": "epi_apex", "point": [0.0, 0.0, -20.0]},
        ],
        metadata={"benchmark": "land2015-problem2"},
    )


def problem3(
    circumferential: int = 6, longitudinal: int = 4, transmural: int = 1, steps: int = 10
) -> SimulationRequest:
    """LV inflation 15 kPa plus active tension 60 kPa along the helix fibres (+90° → −90°)."""
    mesh = _lv(circumferential, longitudinal, transmural)
    return _request(
        mesh,
        {"model": "guccione", "parameters": GUCCIONE_P1},
        stab=STAB_FACTOR,
        fibres={
            "rule": "land-helix",
            "endo_deg": 90.0,
            "epi_deg": -90.0,
            "endo": [7.0, 17.0],
            "epi": [10.0, 20.0],
        },
        loads=[
            {"type": "pressure", "face_set": "endocardium", "value": 15.0},
            {"type": "active_tension", "element_set": None, "value": 60.0},
        ],
        constraints=[{"face_set": "base", "components": [0, 1, 2], "labels": "face"}],
        load_steps={"count": steps, "max_cuts": 6},
        probes=[
            {"name": "endo_apex", "point": [0.0, 0.0, -17.0]},
            {"name": "epi_apex", "point": [0.0, 0.0, -20.0]},
        ],
        metadata={"benchmark": "land2015-problem3"},
    )


def sphere(
    material: dict[str, Any],
    pressure: float,
    n: int = 2,
    transmural: int | None = None,
    interp: str = "continuous",
    stab: float = 0.0,
    steps: int = 4,
    inner: float = 7.0,
    outer: float = 10.0,
    order: int = 4,
) -> SimulationRequest:
    """Octant of a thick sphere (symmetry on x0, y0, z0), inner follower pressure (§6)."""
    mesh = sphere_shell(
        inner, outer, circumferential=n, meridional=n, transmural=transmural or max(1, n // 2), octant=True
    )
    return _request(
        mesh,
        material,
        loads=[{"type": "pressure", "face_set": "inner", "value": pressure}],
        constraints=[
            {"face_set": "x0", "components": [0]},
            {"face_set": "y0", "components": [1]},
            {"face_set": "z0", "components": [2]},
        ],
        incompressibility={"method": "mixed", "pressure": interp, "stabilisation": stab},
        load_steps={"count": steps, "max_cuts": 6},
        quadrature={"order": order},
        probes=[
            {"name": "inner_pole", "point": [0.0, 0.0, inner]},
            {"name": "inner_equator", "point": [inner, 0.0, 0.0]},
        ],
        metadata={"benchmark": "exact-sphere"},
    )
