"""Patch test: a homogeneous deformation is reproduced to round-off.

Every exterior face is given the exact affine displacement u = (A − I) X + b (value and
derivative parameters alike: the map is linear in the parameters, so the affine image of a
mesh is the mesh of the affine image); the interior must then come out affine too. The
material (compressible neo-Hookean by penalty) has a uniform stress under a uniform F, so
the interior residual is Σ_q P : Grad N dV, which vanishes exactly when the quadrature
integrates the divergence terms exactly: 4³ Gauss points on the affine beam, 5³ on the
curved LV (degree ≤ 9 per direction, ``solver_service/fem/space.py``). On the LV the
apex is a row of collapsed nodes with ensemble g-parameters (``shared/templates/parametric.py``).
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents.mesh_document import LABEL_CODE
from shared.documents.simulation_request import SimulationRequest
from shared.templates import beam, lv_ellipsoid
from solver_service.mechanics import load_stepping
from solver_service.mechanics.linear_solver import LinearSolver
from solver_service.mechanics.newton import NewtonOptions
from solver_service.simulate import build

A = np.array([[1.08, 0.03, -0.02], [0.01, 0.95, 0.04], [-0.03, 0.02, 1.05]])
SHIFT = np.array([0.2, -0.1, 0.3])


def affine_displacement(mesh) -> np.ndarray:
    """Displacement parameters (P, 3) of x = A X + b."""
    u = mesh.parameters @ (A - np.eye(3)).T
    is_x = mesh.parameter_label == LABEL_CODE["x"]
    u[is_x] += SHIFT
    return u


def patch(mesh, faces, order):
    req = SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": mesh.to_dict(),
            "materials": [{"model": "neo_hookean", "parameters": {"mu": 10.0}}],
            "incompressibility": {"method": "penalty", "bulk_modulus": 100.0},
            "constraints": [{"face_set": f, "components": [0, 1, 2], "labels": "face"} for f in faces],
            "load_steps": {"count": 5, "max_cuts": 3},
            "quadrature": {"order": order},
        }
    )
    setup = build(req)
    pr = setup.problem
    exact = affine_displacement(mesh).reshape(-1)
    pr.prescribed = np.zeros(pr.n_dofs)
    pr.prescribed[: pr.dofmap.n_u] = exact
    steps = []
    out = load_stepping.run(
        pr,
        np.zeros(pr.n_dofs),
        0.0,
        5,
        3,
        LinearSolver(),
        NewtonOptions(rtol=1e-12),
        lambda lam, res: steps.append(res),
    )
    assert out.outcome == "converged"
    free = pr.dofmap.free[: pr.dofmap.n_u]
    assert free.sum() > 0
    return np.abs(out.x[: pr.dofmap.n_u] - exact)[free].max(), np.abs(exact).max()


def test_patch_ordinary_mesh():
    mesh = beam(length=3.0, width=2.0, height=2.0, nx=3, ny=3, nz=3)
    err, scale = patch(mesh, ["x0", "x1", "y0", "y1", "z0", "z1"], order=4)
    # round-off: the tangent's condition number is ~1e7 (dense check), so the attainable
    # relative accuracy is ~1e7 x 1e-16 = 1e-9; a missing term would be off by O(|A - I|) = 1e-1
    assert err <= 1e-9 * scale


@pytest.mark.parametrize("order", [5])
def test_patch_collapsed_apex_mesh(order):
    mesh = lv_ellipsoid(circumferential=6, longitudinal=3, transmural=2)
    err, scale = patch(mesh, ["endocardium", "epicardium", "base"], order=order)
    # the interior row of apex nodes (collapsed, ensemble parameters) is free here
    assert err <= 1e-9 * scale
