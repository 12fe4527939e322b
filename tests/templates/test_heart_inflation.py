"""Passive inflation of the heart templates with valve-plane constraints (examples/passive_inflation.py).

Reduced Holzapfel–Ogden (Jafari 2019), atria twice as stiff, nodal helix/atrial fibres, LV 1 kPa,
RV/LA/RA 0.5 kPa; four-chamber annuli rigid and vein orifices in plane, the BiV's base plane in
plane and apex clamped. The full-size
runs take minutes on 2 cores (benchmark-marked); the coarse BiV (42 elements) runs in the default
suite (slow-marked).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from shared.mesh_document import LABEL_CODE

_SPEC = importlib.util.spec_from_file_location(
    "passive_inflation", Path(__file__).resolve().parents[2] / "examples" / "passive_inflation.py"
)
example = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(example)


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _check_ring(mesh, u, name, motion):
    """The ring's parameters move as the linearised rigid (or in-plane) motion of its MPC; returns
    (a, w). Its node distances then change by 0 <= change <= |d| (sqrt(1 + |w|^2) - 1): with
    u = a + w x (X - c), |x_p - x_q|^2 = |d|^2 + |w x d|^2 (the constraint's exact tolerance)."""
    is_x = mesh.parameter_label == LABEL_CODE["x"]
    nodes = np.unique(mesh.node_sets[name])
    on = np.isin(mesh.parameter_node, nodes)
    X = mesh.node_positions[nodes]
    c = X.mean(axis=0)
    # fit u_p = a + w x (X_p - c) at the positions; the MPC makes it exact (linear in a, w)
    A = np.concatenate([np.tile(np.eye(3), (nodes.size, 1)), -np.concatenate([_skew(x) for x in X - c])], 1)
    ux = u[on & is_x][np.argsort(mesh.parameter_node[on & is_x])]  # node order, as X
    z, *_ = np.linalg.lstsq(A, ux.reshape(-1), rcond=None)
    a, w = z[:3], z[3:]
    assert np.abs(A @ z - ux.reshape(-1)).max() < 1e-9 * max(1.0, np.abs(ux).max()), name
    # derivative parameters rotate with the ring: u_d = w x d
    d = mesh.parameters[on & ~is_x]
    assert np.abs(u[on & ~is_x] - d @ _skew(w).T).max() < 1e-9 * max(1.0, np.abs(d).max()), name
    if motion == "in_plane":  # no normal translation, rotation about the normal only
        _, _, vt = np.linalg.svd(X - c)
        assert abs(a @ vt[2]) < 1e-9 and np.linalg.norm(np.cross(w, vt[2])) < 1e-12, (name, a, w)
    x1 = X + ux
    d0 = np.linalg.norm(X[:, None] - X[None], axis=-1)
    change = np.linalg.norm(x1[:, None] - x1[None], axis=-1) - d0
    assert change.min() > -1e-9, name
    assert (change <= d0 * (np.sqrt(1 + np.dot(w, w)) - 1) + 1e-9).all(), name
    return a, w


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
    a, w = _check_ring(mesh, u, "base", "in_plane")
    # it really moves, slides and twists (the constraint is not a clamp): measured 2.6 mm, 12.1
    # deg, which stretches the 103.6 mm ring by 2.30 mm (the bound: the linearisation)
    assert np.linalg.norm(a) > 0.1 and abs(w[2]) > 1e-3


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
            _check_ring(mesh, u, c["node_set"], c["motion"])
