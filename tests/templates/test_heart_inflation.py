"""Passive inflation of the heart templates with valve-plane constraints (examples/passive_inflation.py).

Reduced Holzapfel–Ogden (Jafari 2019), atria twice as stiff, nodal helix/atrial fibres, LV 1 kPa,
RV/LA/RA 0.5 kPa; four-chamber annuli rigid and vein orifices in plane, the BiV's base plane in
plane and apex clamped; every ring moves exactly rigidly (in plane). The full-size
runs take minutes on 2 cores (benchmark-marked); the coarse BiV (42 elements) runs in the default
suite (slow-marked).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_SPEC = importlib.util.spec_from_file_location(
    "passive_inflation", Path(__file__).resolve().parents[2] / "examples" / "passive_inflation.py"
)
example = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(example)


def _check_ring(mesh, u, constraints, name, motion):
    """The ring's parameters move exactly rigidly (in plane): they are the motion of the ring state
    fitted to them, every distance between its nodes and every length and angle of its derivative
    vectors are those of the reference (to round-off, at any angle); returns (translation (3,) mm,
    rotation angle rad)."""
    from solver_service.mechanics.constraints import request_constraints

    _, _, mpc = request_constraints(mesh, constraints)
    ring = next(r for r in mpc.kinematics if r.node_set == name)
    z = mpc.fit(u.reshape(-1))
    assert np.abs(mpc.displacements(z, u.size).reshape(-1, 3)[ring.params] - u[ring.params]).max() < 1e-9, (
        name
    )
    y = mesh.parameters[ring.params] + u[ring.params]
    y[ring.is_x] -= y[ring.is_x].mean(axis=0)
    ref = ring.ref - np.where(ring.is_x[:, None], ring.ref[ring.is_x].mean(axis=0), 0.0)
    # all pairwise dot products (mm², entries up to ~1e3): distances, lengths, angles
    assert np.abs(y @ y.T - ref @ ref.T).max() < 1e-8, name
    zr = z[ring.m0 : ring.m0 + ring.m]
    a, _ = ring.rotation(zr)
    if motion == "in_plane":  # no normal motion at all
        assert np.abs(u[ring.params] @ ring.frame[2]).max() < 1e-9, name
    return a, float(np.linalg.norm(zr[3:]) if motion == "rigid" else abs(zr[2]))


@pytest.mark.slow
def test_coarse_biventricular_inflation_with_valve_planes_converges_and_the_base_ring_moves_rigidly():
    from solver_service.simulate import run_simulation

    mesh, loads, constraints, materials = example.heart("biventricular", k=2, rows=3, insertion="regular")
    assert {c["node_set"]: c.get("motion") for c in constraints} == {
        "base": "in_plane",
        "lv_apex": None,
    }
    sol = run_simulation(example.request(mesh, loads, constraints, materials, steps=2))
    assert sol.converged
    for cav, v0 in sol.reference_cavity_volumes.items():
        assert v0 < sol.cavity_volumes[cav][-1] < 2.5 * v0, cav
    u = np.asarray(sol.parameters[-1]) - mesh.parameters  # (P, 3)
    a, angle = _check_ring(mesh, u, constraints, "base", "in_plane")
    # the largest change of a node distance: measured 2.8e-14 mm (the small-rotation constraint
    # stretched this 103.6 mm ring by 2.30 mm, turning it by a spurious 12 deg)
    assert example.ring_distortion(mesh, sol, constraints)["base"] < 1e-8
    # it really moves, slides and twists (the constraint is not a clamp): measured 1.06 mm, 2.0 deg
    assert np.linalg.norm(a) > 0.1 and angle > np.radians(0.5)
    # Newton as before (measured 15, 17 iterations; the small-rotation constraint took 12, 16),
    # quadratic to the end: r_k+1 <= C r_k² with C ~ 1e-2 in the last iteration
    assert np.ravel(sol.newton_iterations).sum() <= 40
    for h in sol.residuals:
        assert h[-1] <= 0.1 * h[-2] ** 2, h


@pytest.mark.benchmark
@pytest.mark.parametrize("name", ["lv-human", "biventricular", "four-chamber"])
def test_passive_inflation_converges(name):
    from solver_service.simulate import run_simulation

    mesh, loads, constraints, materials = example.heart(name)
    sol = run_simulation(example.request(mesh, loads, constraints, materials, steps=4))
    assert sol.converged
    for cav, v0 in sol.reference_cavity_volumes.items():
        # every cavity fills under its pressure, by less than a factor 2.5 at <= 1 kPa
        assert v0 < sol.cavity_volumes[cav][-1] < 2.5 * v0, cav
    u = np.asarray(sol.parameters[-1]) - mesh.parameters
    for c in constraints:
        if c.get("type") == "valve_plane":
            _check_ring(mesh, u, constraints, c["node_set"], c["motion"])
            assert example.ring_distortion(mesh, sol, constraints)[c["node_set"]] < 1e-8
