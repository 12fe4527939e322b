"""Valve-plane constraints: a ring (node set) moves rigidly, in its plane, or not at all, its
derivative parameters rotating with it — exactly, at finite rotations: multi-point constraints
whose state (translation, rotation) is among the unknowns, linearised per Newton iteration and
composed into the DOF map (solver_service/mechanics/constraints.py, solver_service/fem/dofmap.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.documents.mesh_document import LABEL_CODE
from shared.documents.simulation_request import SimulationRequest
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


def _rotation(axis, angle):
    K = _skew(np.asarray(axis, dtype=float) / np.linalg.norm(axis))
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _rigid_field(mesh, c, a, R):
    """Displacement (P, 3) of the whole mesh moved rigidly: X -> c + a + R (X - c), D -> R D."""
    is_x = mesh.parameter_label == LABEL_CODE["x"]
    v = mesh.parameters - np.where(is_x[:, None], c, 0.0)
    return v @ (R - np.eye(3)).T + np.where(is_x[:, None], a, 0.0)


def _rotvec(R):
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


def _ring_vectors(mesh, ring, u):
    """Current vectors (r, 3) of a ring's parameters under displacement u (P, 3): positions
    relative to their mean, derivatives as they are."""
    y = mesh.parameters[ring.params] + u[ring.params]
    y[ring.is_x] -= y[ring.is_x].mean(axis=0)
    return y


@pytest.mark.parametrize("motion,n_masters", [("rigid", 6), ("in_plane", 3)])
def test_a_rigid_motion_of_the_ring_is_admissible_and_a_deformation_is_not(motion, n_masters):
    """At the reference, T spans the ring's infinitesimal rigid (in-plane) motions: its tangent
    space, what Newton's first correction moves in."""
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


@pytest.fixture(scope="module")
def land_rigid_ring():
    """Land problem 2 (ellipsoid, Guccione, mixed u-p, 10 kPa endocardial pressure) with a rigid
    base ring and the apex clamped, at a non-trivial state: the whole mesh turned by 35 deg about a
    tilted axis and translated (the ring's masters hold that motion), plus noise on the free dofs."""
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
    ring = mpc.kinematics[0]
    R = _rotation([1.0, -2.0, 2.0], np.radians(35.0))
    a = np.array([0.8, -0.5, 1.5])
    x = np.zeros(dm.n_dofs)
    x[: dm.n_u] = _rigid_field(mesh, ring.c, a, R).reshape(-1)
    rng = np.random.default_rng(2)
    x[dm.free] += 1e-2 * rng.normal(size=dm.n_free)
    x[dm.n_u + dm.n_p :] = np.concatenate([a, _rotvec(R)])
    return mesh, pr, dm, fixed, mpc, x, R, a


@pytest.mark.parametrize("motion", ["rigid", "in_plane"])
def test_a_finite_rigid_motion_of_the_ring_is_exact_and_a_stretch_is_not_representable(motion):
    """35 deg about a tilted axis and a translation (rigid), 40 deg about the normal and an in-plane
    shift (in plane): every distance between the ring's nodes and every length and angle of its
    derivative vectors (cross derivatives too) stay those of the reference, and the state is
    recovered from the displacements; a stretch of the ring is not of that form. The small-rotation
    map T z of the same masters stretches the ring by O(θ² r)."""
    mesh = _mesh()
    mpc, _ = valve_planes(mesh, [(0, ValvePlane("base", motion))])
    ring = mpc.kinematics[0]
    n_u = 3 * mesh.n_parameters
    if motion == "rigid":
        R = _rotation([1.0, 2.0, -2.0], np.radians(35.0))
        a = np.array([1.5, -0.7, 2.0])
        z = np.concatenate([a, _rotvec(R)])
    else:
        R = _rotation(ring.frame[2], np.radians(40.0))
        a = 1.2 * ring.frame[0] - 0.4 * ring.frame[1]
        z = np.array([1.2, -0.4, np.radians(40.0)])
    u = mpc.displacements(z, n_u).reshape(-1, 3)
    # the closed form c + a + R (X − c), R D; |u| ~ 5 mm, so round-off ~1e-15 mm
    assert np.abs(u[ring.params] - _rigid_field(mesh, ring.c, a, R)[ring.params]).max() <= 1e-13
    ref = _ring_vectors(mesh, ring, np.zeros_like(u))
    cur = _ring_vectors(mesh, ring, u)
    # all pairwise dot products: node distances (via the centred positions), the derivative
    # vectors' lengths and mutual angles, and their angles to the ring (mm²; entries ~ 10-100)
    assert np.abs(cur @ cur.T - ref @ ref.T).max() <= 1e-10
    pos = ring.params[ring.is_x]
    dist = lambda w: np.linalg.norm(w[:, None] - w[None, :], axis=-1)  # noqa: E731
    X = mesh.parameters[pos]
    assert np.abs(dist(X + u[pos]) - dist(X)).max() <= 1e-10
    if motion == "in_plane":  # the base plane's normal is z: the normal part exactly zero
        assert np.abs(u[ring.params, 2]).max() == 0.0
    assert np.abs(mpc.fit(u.reshape(-1)) - z).max() <= 1e-12  # the state back from the displacements
    # the small-rotation map of the same masters: a 35-40 deg turn stretches a 10 mm ring by mm
    slaves, T = _dense_T(mpc, n_u)
    u_lin = np.zeros(n_u)
    u_lin[slaves] = T @ z
    u_lin = u_lin.reshape(-1, 3)
    assert np.abs(dist(X + u_lin[pos]) - dist(X)).max() > 0.5
    # a 5 % stretch of the ring in its plane (and of its derivatives): the nearest admissible
    # motion misses it by about the stretch itself, so it is not representable
    stretch = 0.05 * ref * np.array([1.0, 1.0, 0.0])
    u_s = np.zeros_like(u)
    u_s[ring.params] = stretch
    near = mpc.displacements(mpc.fit(u_s.reshape(-1)), n_u).reshape(-1, 3)
    miss = np.linalg.norm(near[ring.params] - u_s[ring.params]) / np.linalg.norm(stretch)
    assert miss > 0.5


def test_the_composed_dof_map_is_the_element_map_times_T(land_rigid_ring):
    """gather(x) = T_elem expand(x) with the exact rigid slaves; vector(R) = the plain scatter
    restricted by T(z)ᵀ, T linearised at the ring's state (35 deg turned); the reference and
    compiled kernels agree."""
    mesh, pr, dm, fixed, mpc, x, R, a = land_rigid_ring
    plain = build_dofmap(mesh, fixed, pressure="continuous")
    assert dm.n_m == 6 and dm.n_dofs == plain.n_dofs + 6
    rng = np.random.default_rng(3)
    full = dm.expand(x)
    ring = mpc.kinematics[0]
    exact = _rigid_field(mesh, ring.c, a, R).reshape(-1)
    # the slaves are the rigid motion itself, to round-off (|u| ~ 10 mm, eps ~ 1e-15 mm)
    assert np.abs(full[mpc.slaves] - exact[mpc.slaves]).max() <= 1e-13
    noisy = x.copy()  # whatever Newton's x holds at the slaves: gather and expand overwrite it
    noisy[mpc.slaves] = rng.normal(size=mpc.slaves.size)
    assert np.array_equal(dm.gather(noisy), dm.gather(x)) and np.array_equal(dm.expand(noisy), full)
    assert np.allclose(dm.gather(x), plain.gather(full[: plain.n_dofs]), rtol=0, atol=1e-13)
    Re = rng.normal(size=(mesh.n_elements, dm.gather(x).shape[1]))
    r_plain = plain.vector(Re, np.arange(mesh.n_elements))
    r_mpc = dm.vector(Re, np.arange(mesh.n_elements))
    slaves, T = _dense_T(replace(mpc, coef=mpc.coef_at(dm.masters(x))), plain.n_u)
    assert np.allclose(r_mpc[plain.n_dofs :], T.T @ r_plain[slaves], rtol=1e-13, atol=1e-12)
    assert np.allclose(r_mpc[slaves], r_plain[slaves], rtol=0, atol=1e-12)  # the slaves' own residual
    free_plain = np.flatnonzero(dm.free[: plain.n_dofs])
    assert np.allclose(r_mpc[free_plain], r_plain[free_plain], rtol=0, atol=1e-12)
    ev = evaluate(pr, x, 1.0)
    other = evaluate(replace(pr, kernel="reference" if pr.kernel == "compiled" else "compiled"), x, 1.0)
    assert np.abs(other.residual - ev.residual).max() <= 1e-12 * np.abs(ev.residual).max()
    assert abs(other.tangent - ev.tangent).max() <= 1e-12 * abs(ev.tangent).max()


def _fd(pr, dm, x, v, h=1e-6):
    rp = evaluate(pr, dm.step(x, v, h), 1.0, False).residual
    rm = evaluate(pr, dm.step(x, v, -h), 1.0, False).residual
    return (rp - rm)[dm.free] / (2 * h)


def test_the_reduced_tangent_with_the_geometric_term_matches_central_differences(land_rigid_ring):
    """K v = (R(x ⊕ h v) − R(x ⊖ h v)) / 2h, ⊕ the step Newton takes (the spin composes the ring's
    rotation, the slaves follow), at the 35-deg state; without the geometric term the masters'
    spin rows miss it."""
    _, pr, dm, _, mpc, x, _, _ = land_rigid_ring
    rng = np.random.default_rng(4)
    ev = evaluate(pr, x, 1.0)
    K = ev.tangent
    spins = np.arange(dm.n_free - 3, dm.n_free)
    eye = np.eye(dm.n_free)
    for v in (rng.normal(size=dm.n_free), eye[spins[0]], eye[spins[2]]):
        fd = _fd(pr, dm, x, v)
        # central differences: truncation ~h² R''' ≈ 1e-12 relative, round-off ~1e-16 |R| / h ≈ 1e-10
        assert np.abs(K @ v - fd).max() <= 1e-7 * np.abs(fd).max()
    data = np.zeros(dm.nnz + 1)
    dm.add_geometric(x, ev.residual, data)
    G = dm.matrix(data)
    fd = _fd(pr, dm, x, eye[spins[1]])
    # measured 4e-1 of |fd| off without it (1e-10 with it)
    assert np.abs((K - G) @ eye[spins[1]] - fd).max() > 1e-1 * np.abs(fd).max()
    # it is the slaves' residual that drives it: far from zero at this state
    assert np.abs(ev.residual[mpc.slaves]).max() > 1.0


def _lv_request(mesh, motion="rigid", pressure=1.0, steps=2, **extra):
    """Neo-Hookean LV inflation, base ring ``motion``, apex fixed; ``extra`` top-level entries
    (fibres, further loads, solver) replace or extend the request's."""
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
            **extra,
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


def test_a_rigidly_rotated_solution_is_a_solution_the_ring_turned_by_40_degrees(rigid_solution):
    """Objectivity through the rings: the LV equilibrium (follower pressure, rigid base ring)
    turned as a whole by 40 deg about a tilted axis — the ring's state then holds a 40-deg
    rotation — is again in equilibrium. The small-rotation constraint cannot even represent that
    state (its nearest admissible ring is stretched by mm)."""
    mesh = _mesh()
    setup = build(_lv_request(mesh))
    pr, dm = setup.problem, setup.problem.dofmap

    def state(params, pressure):
        x = np.zeros(dm.n_dofs)
        x[: dm.n_u] = (params - mesh.parameters).reshape(-1)
        x = dm.restrict(x)  # the ring's masters fitted: exact, the stored ring is rigid
        x[dm.n_u : dm.n_u + dm.n_p] = pressure
        return x

    par, pf = rigid_solution.parameters[-1], rigid_solution.pressure_field[-1]
    x = state(par, pf)
    Q = _rotation([1.0, 2.0, 2.0], np.radians(40.0))
    is_x = mesh.parameter_label == LABEL_CODE["x"]
    shift = np.array([3.0, -1.0, 2.0])
    turned = par @ Q.T + np.where(is_x[:, None], shift, 0.0)  # positions and derivatives turned
    y = state(turned, pf)
    # the turned ring is admissible: the fitted state reproduces it (measured 2e-15 mm of ~20 mm)
    assert np.abs(y[: dm.n_u] - (turned - mesh.parameters).reshape(-1)).max() <= 1e-12
    ring = setup.problem.dofmap.mpc.kinematics[0]
    # the solution's ring only translates (along the axis), so the turned one holds the 40 deg
    assert abs(np.degrees(np.linalg.norm(dm.masters(y)[3:])) - 40.0) < 1e-9
    r_x = evaluate(pr, x, 1.0, False).residual
    r_y = evaluate(pr, y, 1.0, False).residual
    load = np.linalg.norm(evaluate(pr, np.zeros(dm.n_dofs), 1.0, False).residual[dm.free])
    # the turned state's residual is the turned residual of the equilibrium: as small as that
    # (Newton stopped at 1.6e-15 of the load; the turned one measured 1.0e-15)
    assert np.linalg.norm(r_x[dm.free]) <= 1e-9 * load
    assert np.linalg.norm(r_y[dm.free]) <= 10 * np.linalg.norm(r_x[dm.free]) + 1e-13 * load
    # the small-rotation map T z cannot hold it: its nearest ring misses by 2.0 mm (measured)
    mpc = dm.mpc
    slaves, T = _dense_T(mpc, dm.n_u)
    u_lin = T @ np.linalg.lstsq(T, y[slaves], rcond=None)[0]
    assert np.abs(u_lin - y[slaves]).max() > 1.0
    assert ring.motion == "rigid"


#: the fibre frames' sign-alignment axis, 10 deg off the LV axis (see _twist_mesh)
_ALIGN = np.array([np.sin(np.radians(10.0)), 0.0, np.cos(np.radians(10.0))])


def _twist_mesh(Q=None):
    """The coarse LV (4 x 2 x 1) with nodal fibres at a uniform +60 deg helix (their active tension
    twists the cavity about its axis); ``Q`` turns the mesh, its fibre frames and their alignment
    axis.

    The alignment axis is tilted off the LV axis: along it, ``axis x n`` vanishes at the apex node
    and round-off picks the sign of the apex fibres
    (shared.physiology.frame_interpolation.align_to_axis), so the
    interpolated apex frames of a turned mesh were not the turned frames (measured 1.8 apart).
    """
    from shared.physiology.fibres import HelixRule, with_frames, with_template_fibres

    mesh = with_template_fibres(
        lv_ellipsoid(circumferential=4, longitudinal=2, transmural=1), HelixRule(60.0, 60.0)
    )
    frames = mesh.node_fields["fibre_frame"]
    if Q is None:
        return with_frames(mesh, frames, _ALIGN)
    return with_frames(replace(mesh, parameters=mesh.parameters @ Q.T), Q @ frames, Q @ _ALIGN)


def _twist_request(mesh, **solver):
    return _lv_request(
        mesh,
        steps=4,
        fibres={"rule": "nodal"},
        loads=[
            {"type": "pressure", "face_set": "endocardium", "value": 1.0},
            {"type": "active_tension", "element_set": None, "value": 20.0},
        ],
        **({"solver": solver} if solver else {}),
    )


@pytest.fixture(scope="module")
def twist_solution():
    sol = run_simulation(_twist_request(_twist_mesh()))
    assert sol.converged
    return sol


def _ring_state(mesh, sol):
    mpc, _ = valve_planes(mesh, [(0, ValvePlane("base", "rigid"))])
    u = sol.parameters[-1] - mesh.parameters
    return mpc, mpc.kinematics[0], mpc.fit(u.reshape(-1)), u


def test_an_active_twist_turns_the_rigid_ring_by_30_degrees_and_it_stays_rigid(twist_solution):
    """Active tension along +60 deg fibres with the apex clamped twists the base ring by 30 deg
    (measured 30.2; the small-rotation constraint, at the same load, stretched it by 0.56 mm):
    its nodes and derivatives are the exact rigid motion of the ring state, node distances kept
    to round-off, and Newton is quadratic to the end of every load step."""
    mesh = _twist_mesh()
    mpc, ring, z, u = _ring_state(mesh, twist_solution)
    assert np.degrees(np.linalg.norm(z[3:])) > 25.0
    assert np.abs(mpc.displacements(z, u.size).reshape(-1, 3)[ring.params] - u[ring.params]).max() <= 1e-12
    ref = _ring_vectors(mesh, ring, np.zeros_like(u))
    cur = _ring_vectors(mesh, ring, u)
    assert np.abs(cur @ cur.T - ref @ ref.T).max() <= 1e-10  # mm², entries ~ 10-100
    for h in twist_solution.residuals:  # last contraction quadratic: r_k+1 <= C r_k², C ~ 1e-3..1e-2
        assert h[-1] <= 0.1 * h[-2] ** 2, h


def test_a_rotated_reference_gives_the_rotated_twist(twist_solution):
    """The twisting LV, its mesh and fibre frames turned by 40 deg about a tilted axis: the
    solution is the turned one, the ring's 30-deg rotation included (its state is Q R Qᵀ). Frame
    covariance holds step by step, so the two agree to round-off amplified by the Newton
    iterations (measured 1e-12 of the 10 mm displacement); 1e-8 allows Newton stopping one
    iteration apart at rtol 1e-9."""
    mesh = _twist_mesh()
    Q = _rotation([1.0, 2.0, 2.0], np.radians(40.0))
    turned = _twist_mesh(Q)
    sol = run_simulation(_twist_request(turned))
    assert sol.converged
    scale = np.abs(twist_solution.parameters[-1] - mesh.parameters).max()
    assert np.abs(sol.parameters[-1] - twist_solution.parameters[-1] @ Q.T).max() <= 1e-8 * scale
    _, _, z, _ = _ring_state(mesh, twist_solution)
    _, _, zq, _ = _ring_state(turned, sol)
    R = _rotation(z[3:], np.linalg.norm(z[3:]))
    Rq = _rotation(zq[3:], np.linalg.norm(zq[3:]))
    assert np.abs(Rq - Q @ R @ Q.T).max() <= 1e-8


@pytest.mark.parametrize("strategy", ["newton", "modified-newton"])
def test_every_newton_strategy_gives_the_same_twisted_ring(twist_solution, strategy):
    """Full Newton and Anderson-accelerated modified Newton reach the auto (Newton–Krylov)
    solution: the ring's rotation is retracted the same way whichever correction is taken."""
    mesh = _twist_mesh()
    extra = {"anderson": 5} if strategy == "modified-newton" else {}
    sol = run_simulation(_twist_request(mesh, strategy=strategy, **extra))
    assert sol.converged
    scale = np.abs(twist_solution.parameters[-1] - mesh.parameters).max()
    # all stop at rtol 1e-9 of the load: the states agree to ~1e-9 of the displacement
    assert np.abs(sol.parameters[-1] - twist_solution.parameters[-1]).max() <= 1e-7 * scale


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
