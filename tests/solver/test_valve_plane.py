"""Valve-plane constraints: a ring (node set) moves rigidly, in its plane, or not at all, its
derivative parameters rotating with it — linear multi-point constraints composed into the DOF map
(solver_service/mechanics/constraints.py, solver_service/fem/dofmap.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from shared.errors import DocumentError
from shared.mesh_document import LABEL_CODE
from shared.simulation_request import SimulationRequest
from shared.templates import lv_ellipsoid
from solver_service.fem.dofmap import build_dofmap
from solver_service.mechanics.constraints import ValvePlane, request_constraints, ring_modes, valve_planes
from solver_service.mechanics.problem import evaluate
from solver_service.simulate import build, run_simulation


def _mesh():
    return lv_ellipsoid(circumferential=6, longitudinal=3, transmural=1)


def _dense_T(mpc, n_u):
    slaves = mpc.slaves
    T = np.zeros((slaves.size, mpc.n_masters))
    T[np.searchsorted(slaves, mpc.rows), mpc.masters] = mpc.coef
    return slaves, T


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _ring_motion(mesh, nodes, a, w, strain=0.0):
    """Displacement (P, 3) of the ring's parameters: a + w x (X - c) (+ a radial stretch) at
    positions, w x d (+ the stretch of d) at derivatives; zero elsewhere."""
    P = mesh.n_parameters
    u = np.zeros((P, 3))
    on = np.isin(mesh.parameter_node, nodes)
    c = mesh.node_positions[nodes].mean(axis=0)
    is_x = mesh.parameter_label == LABEL_CODE["x"]
    v = mesh.parameters - np.where(is_x[:, None], c, 0.0)
    u[on] = v[on] @ _skew(w).T + np.where(is_x[on, None], a, 0.0) + strain * v[on] * [1.0, 1.0, 0.0]
    return u


@pytest.mark.parametrize("motion,n_masters", [("rigid", 6), ("in_plane", 3)])
def test_a_rigid_motion_of_the_ring_is_admissible_and_a_deformation_is_not(motion, n_masters):
    mesh = _mesh()
    nodes = mesh.node_sets["base"]
    mpc, fixed = valve_planes(mesh, [(0, ValvePlane("base", motion))])
    assert mpc.n_masters == n_masters and not fixed.any()
    slaves, T = _dense_T(mpc, 3 * mesh.n_parameters)
    # the ring's every parameter (positions and all derivatives, ensemble ones included) is a slave
    on = np.flatnonzero(np.isin(mesh.parameter_node, nodes))
    assert np.array_equal(slaves, np.sort((3 * on[:, None] + np.arange(3)).reshape(-1)))

    def residual(u):
        target = u.reshape(-1)[slaves]
        z = np.linalg.lstsq(T, target, rcond=None)[0]
        return np.linalg.norm(T @ z - target) / np.linalg.norm(target)

    # the base plane is z = 5 with normal z: an in-plane motion translates in x, y and turns about z
    admissible = _ring_motion(mesh, nodes, [0.3, -0.2, 0.0], [0.0, 0.0, 0.05])
    assert residual(admissible) <= 1e-13  # exactly in the space (measured ~1e-16)
    tilt = _ring_motion(mesh, nodes, [0.0, 0.0, 0.4], [0.03, -0.02, 0.0])  # out of plane
    assert residual(tilt) <= 1e-13 if motion == "rigid" else residual(tilt) > 0.5
    for strain in (0.01, 0.1):  # a radial stretch of the ring (a deformation): never admissible
        assert residual(_ring_motion(mesh, nodes, [0, 0, 0], [0, 0, 0], strain=strain)) > 0.5
    # in-plane: the normal component of every ring parameter's displacement is zero for any masters
    if motion == "in_plane":
        z = np.random.default_rng(0).normal(size=3)
        assert np.abs((T @ z).reshape(-1, 3)[:, 2]).max() <= 1e-15


def test_the_composed_dof_map_is_the_element_map_times_T():
    """gather(x) = T_elem expand(x); vector(R) = the plain scatter restricted by Tᵀ; the tangent
    of the constrained problem matches central differences of its residual."""
    from solver_service import land

    request = land.problem2(circumferential=4, longitudinal=2, transmural=1)
    mesh = request.mesh
    d = request.to_dict()
    d["constraints"] = [
        {"type": "valve_plane", "node_set": "base", "motion": "rigid"},
        {"node_set": "apex", "components": [0, 1, 2], "labels": "all"},
    ]
    pr = build(SimulationRequest.from_dict(d)).problem
    dm = pr.dofmap
    fixed, _, mpc = request_constraints(mesh, d["constraints"])
    plain = build_dofmap(mesh, fixed, pressure="continuous")
    assert dm.n_m == 6 and dm.n_dofs == plain.n_dofs + 6
    rng = np.random.default_rng(2)
    x = np.zeros(dm.n_dofs)
    x[dm.free] = 1e-2 * rng.normal(size=dm.n_free)
    full = dm.expand(x)
    noisy = x.copy()  # whatever Newton's x holds at the slaves: no element reads it, expand overwrites it
    noisy[mpc.slaves] = rng.normal(size=mpc.slaves.size)
    assert np.array_equal(dm.gather(noisy), dm.gather(x)) and np.array_equal(dm.expand(noisy), full)
    assert np.allclose(dm.gather(x), plain.gather(full[: plain.n_dofs]), rtol=0, atol=1e-15)
    Re = rng.normal(size=(mesh.n_elements, dm.gather(x).shape[1]))
    r_plain = plain.vector(Re, np.arange(mesh.n_elements))
    r_mpc = dm.vector(Re, np.arange(mesh.n_elements))
    slaves, T = _dense_T(mpc, plain.n_u)
    assert np.allclose(r_mpc[plain.n_dofs :], T.T @ r_plain[slaves], rtol=1e-13, atol=1e-12)
    free_plain = np.flatnonzero(dm.free[: plain.n_dofs])
    assert np.allclose(r_mpc[free_plain], r_plain[free_plain], rtol=0, atol=1e-12)
    ev = evaluate(pr, x, 1.0)
    K = ev.tangent
    # the compiled kernels and the numpy reference scatter through the same composed triplets
    other = evaluate(replace(pr, kernel="reference" if pr.kernel == "compiled" else "compiled"), x, 1.0)
    assert np.abs(other.residual - ev.residual).max() <= 1e-12 * np.abs(ev.residual).max()  # measured 9e-16
    assert abs(other.tangent - K).max() <= 1e-12 * abs(K).max()
    v = rng.normal(size=dm.n_free)
    h = 1e-6
    xp, xm = x.copy(), x.copy()
    xp[dm.free] += h * v
    xm[dm.free] -= h * v
    fd = (evaluate(pr, xp, 1.0, False).residual - evaluate(pr, xm, 1.0, False).residual)[dm.free] / (2 * h)
    # central differences: truncation ~h² R''' ≈ 1e-12 relative, round-off ~1e-16 |R| / h ≈ 1e-10
    assert np.abs(K @ v - fd).max() <= 1e-7 * np.abs(fd).max()


def _lv_request(mesh, motion="rigid", pressure=1.0, steps=2):
    return SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": mesh.to_dict(),
            "materials": [{"element_set": None, "model": "neo_hookean", "parameters": {"mu": 10.0}}],
            "incompressibility": {"method": "mixed", "pressure": "continuous"},
            "loads": [{"type": "pressure", "face_set": "endocardium", "value": pressure}],
            # the apex's parameters (position and ensemble derivatives) fixed: no rigid motion is left
            "constraints": [
                {"type": "valve_plane", "node_set": "base", "motion": motion},
                {"node_set": "apex", "components": [0, 1, 2], "labels": "all"},
            ],
            "load_steps": {"count": steps, "max_cuts": 4},
        }
    )


@pytest.fixture(scope="module")
def rigid_solution():
    sol = run_simulation(_lv_request(_mesh()))
    assert sol.converged
    return sol


def test_the_ring_moves_rigidly_in_the_solution(rigid_solution):
    mesh = _mesh()
    u = rigid_solution.parameters[-1] - mesh.parameters
    nodes = mesh.node_sets["base"]
    mpc, _ = valve_planes(mesh, [(0, ValvePlane("base", "rigid"))])
    slaves, T = _dense_T(mpc, 3 * mesh.n_parameters)
    target = u.reshape(-1)[slaves]
    z = np.linalg.lstsq(T, target, rcond=None)[0]
    assert np.linalg.norm(T @ z - target) <= 1e-12 * np.linalg.norm(target)
    # the endocardial pressure on the open cup has a resultant towards the apex (the missing lid's
    # share): with the apex fixed the base ring translates along the axis (measured -2.3 mm), not sideways
    assert abs(z[2]) > 1e-2 and abs(z[2]) > 100 * max(abs(z[0]), abs(z[1]))
    # and the ring's positions moved by a + w x (X - c): same displacement of every ring node to O(|w|)
    pos = mesh.position_parameter[nodes]
    assert (
        np.ptp(u[pos, 2])
        <= 1e-6 + 10 * np.abs(z[3:]).max() * np.ptp(mesh.node_positions[nodes], axis=0).max()
    )


def test_a_rotated_reference_gives_the_rotated_solution(rigid_solution):
    mesh = _mesh()
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    angle = 0.7
    K = _skew(axis)
    R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    rotated = replace(mesh, parameters=mesh.parameters @ R.T)  # positions and derivatives rotate
    sol = run_simulation(_lv_request(rotated))
    assert sol.converged
    expect = rigid_solution.parameters[-1] @ R.T
    scale = np.abs(rigid_solution.parameters[-1] - mesh.parameters).max()
    # every step of the solve is frame-covariant (the constraint space of the rotated ring is the
    # rotated space), so the two solves agree to round-off (measured 1.8e-14 mm of 2.3 mm); 1e-8
    # leaves room for Newton stopping one iteration apart at rtol 1e-9
    assert np.abs(sol.parameters[-1] - expect).max() <= 1e-8 * scale
    for name, vol in rigid_solution.cavity_volumes.items():  # volumes are frame invariant
        assert np.allclose(sol.cavity_volumes[name], vol, rtol=1e-9)


def test_in_plane_keeps_the_normal_displacement_zero_and_fixed_equals_dirichlet(rigid_solution):
    mesh = _mesh()
    sol = run_simulation(_lv_request(mesh, motion="in_plane"))
    assert sol.converged
    u = sol.parameters[-1] - mesh.parameters
    ring = np.isin(mesh.parameter_node, mesh.node_sets["base"])
    assert np.abs(u[ring, 2]).max() <= 1e-14  # the base plane's normal is z: exactly zero
    # the rigid ring did move along the normal, so the constraint is what keeps it in plane
    u_rigid = rigid_solution.parameters[-1] - mesh.parameters
    assert np.abs(u_rigid[ring, 2]).max() > 1e-2
    assert np.abs(u[~ring]).max() > 1e-2  # and the rest of the wall deforms
    fixed = run_simulation(_lv_request(mesh, motion="fixed"))
    d = _lv_request(mesh).to_dict()
    d["constraints"][0] = {"node_set": "base", "components": [0, 1, 2], "labels": "all"}
    dirichlet = run_simulation(SimulationRequest.from_dict(d))
    assert np.abs(fixed.parameters[-1] - dirichlet.parameters[-1]).max() <= 1e-12
    assert np.abs(fixed.parameters[-1][ring] - mesh.parameters[ring]).max() == 0.0


def test_bad_valve_planes_name_the_field():
    mesh = _mesh()
    with pytest.raises(DocumentError) as info:
        ring_modes(mesh, ValvePlane("mitral"), "constraints[2]")
    assert info.value.path == "constraints[2].node_set" and "unknown node set 'mitral'" in info.value.message
    line = replace(mesh, node_sets={**mesh.node_sets, "line": mesh.node_sets["apex"]})  # 2 nodes on the axis
    with pytest.raises(DocumentError) as info:
        ring_modes(line, ValvePlane("line"), "constraints[0]")
    assert info.value.path == "constraints[0].node_set" and "3 or more" in info.value.message
    three = mesh.node_sets["base"][:3]
    par = mesh.parameters.copy()
    par[mesh.position_parameter[three]] = [[0.0, 0.0, 5.0], [1.0, 1.0, 5.0], [2.5, 2.5, 5.0]]  # on a line
    coll = replace(mesh, parameters=par, node_sets={**mesh.node_sets, "c": three})
    with pytest.raises(DocumentError) as info:
        ring_modes(coll, ValvePlane("c"), "constraints[0]")
    assert info.value.path == "constraints[0].node_set" and "collinear" in info.value.message
    with pytest.raises(DocumentError) as info:
        request_constraints(
            mesh,
            [
                {"type": "valve_plane", "node_set": "base", "motion": "rigid"},
                {"node_set": "base", "components": [2], "labels": ["x"]},
            ],
        )
    assert (
        info.value.path == "constraints[0].node_set" and "also fixed by constraints[1]" in info.value.message
    )
    with pytest.raises(DocumentError) as info:
        valve_planes(mesh, [(0, ValvePlane("base")), (1, ValvePlane("epicardium"))])
    assert info.value.path == "constraints[1].node_set" and "rings must not share nodes" in info.value.message
    d = _lv_request(mesh).to_dict()
    d["constraints"][0]["motion"] = "wobble"
    with pytest.raises(DocumentError) as info:
        SimulationRequest.from_dict(d)
    assert info.value.path == "constraints[0].motion"
    d["constraints"][0] = {"type": "spring", "node_set": "base"}
    with pytest.raises(DocumentError) as info:
        SimulationRequest.from_dict(d)
    assert info.value.path == "constraints[0].type"


@pytest.mark.parametrize(
    ("constraints", "free"),
    [
        ([{"type": "valve_plane", "node_set": "base", "motion": "rigid"}], 6),  # the ring allows them all
        ([{"type": "valve_plane", "node_set": "base", "motion": "in_plane"}], 3),  # x, y and the twist
        ([{"type": "valve_plane", "node_set": "base", "motion": "fixed"}], 0),
        # apex position fixed: a rigid ring still lets the heart spin about the axis through it
        (
            [
                {"type": "valve_plane", "node_set": "base", "motion": "rigid"},
                {"node_set": "apex", "components": [0, 1, 2], "labels": ["x"]},
            ],
            1,
        ),
        (
            [
                {"type": "valve_plane", "node_set": "base", "motion": "in_plane"},
                {"node_set": "apex", "components": [0, 1, 2], "labels": "all"},
            ],
            0,
        ),
    ],
)
def test_the_rigid_motion_check_counts_what_the_rings_allow(constraints, free):
    """The submission check (solver_service/jobs/checks.py) refuses valve-plane requests that leave
    the whole heart free to move rigidly, instead of a singular first Newton step."""
    from solver_service.jobs.checks import check_rigid_modes

    mesh = _mesh()
    d = _lv_request(mesh).to_dict()
    d["constraints"] = constraints
    request = SimulationRequest.from_dict(d)
    if free == 0:
        check_rigid_modes(request, mesh)
        return
    with pytest.raises(DocumentError) as err:
        check_rigid_modes(request, mesh)
    assert err.value.path == "constraints" and f"leave {free} rigid-body" in err.value.message
