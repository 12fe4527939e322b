"""T16, solver half: linear displacement boundary conditions on a *derived* mesh with
extraordinary nodes give the exact linear field and a constant strain (§5 T16).

The mesh is the derived solid ball (``cube_ball(2)``: a 2 x 2 x 2 core whose 8 corners are
interior extraordinary nodes, wrapped by a layer of hexes whose 8 surface corners have valence 3),
so both kinds of extraordinary node carry ensemble parameters g1..g3 through the map of §2.3.
The whole exterior (face set ``outer``) gets u = (A - I) X + b on every parameter of its trace
(``labels="face"``: at extraordinary nodes the g-parameters the faces use); the solver must put
the interior, extraordinary nodes included, on the same affine map. Approach and public API as
``tests/solver/test_patch.py`` (request -> ``simulate.build`` -> ``load_stepping.run``); 5^3 Gauss
points, because on a curved tricubic element the residual of a uniform stress, P : sum_q
dN/dxi cof(J) w_q, has degree <= 9 per direction.
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents.mesh_document import LABEL_CODE
from shared.numerics.geometry import at_points
from shared.numerics.quadrature import gauss_tensor
from shared.numerics.topology import FACE_LOCAL_NODES
from shared.subdivision import derive
from shared.templates import control_meshes as cm

simulate = pytest.importorskip("solver_service.simulate")
load_stepping = pytest.importorskip("solver_service.mechanics.load_stepping")
from shared.documents.simulation_request import SimulationRequest  # noqa: E402
from solver_service.mechanics.linear_solver import LinearSolver  # noqa: E402
from solver_service.mechanics.newton import NewtonOptions  # noqa: E402

A = np.array([[1.06, 0.02, -0.03], [0.01, 0.97, 0.02], [-0.02, 0.03, 1.04]])
SHIFT = np.array([0.1, -0.2, 0.05])


def test_t16_linear_displacement_on_a_derived_mesh_with_extraordinary_nodes():
    mesh, report = derive(cm.cube_ball(2))
    assert report.ok
    g = np.isin(mesh.parameter_label, [LABEL_CODE[k] for k in ("g1", "g2", "g3")])
    ev = np.unique(mesh.parameter_node[g])
    assert ev.size == report.n_extraordinary  # measured 28: the core's 8 corners and 12 edge
    # midpoints inside, the wrapper's 8 valence-3 corners on the sphere
    outer = mesh.face_sets["outer"]
    on_outer = np.unique(mesh.elements[outer[:, 0][:, None], FACE_LOCAL_NODES[outer[:, 1]]])
    inner_ev = np.setdiff1d(ev, on_outer)
    assert inner_ev.size == 20
    exact = mesh.parameters @ (A - np.eye(3)).T  # the map is linear in the parameters
    exact[mesh.parameter_label == LABEL_CODE["x"]] += SHIFT

    req = SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": mesh.to_dict(),
            "materials": [{"model": "neo_hookean", "parameters": {"mu": 10.0}}],
            "incompressibility": {"method": "penalty", "bulk_modulus": 100.0},
            "constraints": [{"face_set": "outer", "components": [0, 1, 2], "labels": "face"}],
            "load_steps": {"count": 4, "max_cuts": 3},
            "quadrature": {"order": 5},
        }
    )
    pr = simulate.build(req).problem
    n_u = pr.dofmap.n_u
    pr.prescribed = np.zeros(pr.n_dofs)
    pr.prescribed[:n_u] = exact.reshape(-1)
    out = load_stepping.run(
        pr, np.zeros(pr.n_dofs), 0.0, 4, 3, LinearSolver(), NewtonOptions(rtol=1e-12), lambda lam, res: None
    )
    assert out.outcome == "converged"
    free = pr.dofmap.free[:n_u].reshape(-1, 3).any(axis=1)
    # every parameter of the interior extraordinary nodes is free: the solver finds them
    assert free[np.isin(mesh.parameter_node, inner_ev)].all()
    u = out.x[:n_u].reshape(-1, 3)
    scale = np.abs(exact).max()
    # Parameters: values and first derivatives (x, d1..d3, g1..g3) to 1e-10 of the displacement
    # (measured 1.0e-11 / 0.24 = 4e-11); the cross derivatives d12..d123 enter the field only
    # through products of 2-3 small scale factors, so the stiffness hardly sees them and they
    # carry the Newton tolerance amplified (measured 2.4e-10 on d123): they are checked through
    # the field below instead.
    first = np.isin(mesh.parameter_label, [LABEL_CODE[k] for k in ("x", "d1", "d2", "d3", "g1", "g2", "g3")])
    assert np.abs(u - exact)[free & first].max() <= 1e-10 * scale

    # the exact linear field and a constant strain everywhere: at 5^3 points of every element,
    # x = A X + b (measured 1.8e-12 on a unit ball) and F = dx/dxi (dX/dxi)^-1 = A (measured 1.5e-11)
    q = gauss_tensor(5, 3)
    E = mesh.n_elements
    el = np.repeat(np.arange(E), len(q.points))
    xi = np.tile(q.points, (E, 1))
    X0, JX = at_points(mesh.element_values(), el, xi)
    x1, Jx = at_points(mesh.element_values(mesh.parameters + u), el, xi)
    assert np.abs(x1 - (X0 @ A.T + SHIFT)).max() <= 1e-10 * np.abs(X0).max()
    F = Jx @ np.linalg.inv(JX)
    assert np.abs(F - A).max() <= 1e-9
    strain = 0.5 * (np.swapaxes(F, 1, 2) @ F - np.eye(3))
    assert np.abs(strain - 0.5 * (A.T @ A - np.eye(3))).max() <= 1e-9
