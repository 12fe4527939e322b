"""The run_simulation / validate_request contract on small real problems."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from shared.templates import beam
from solver_service import land
from solver_service.fem.faces import face_groups, follower_pressure
from solver_service.mechanics.problem import evaluate
from solver_service.simulate import build, run_simulation, validate_request


def small_request(**changes):
    """Octant of the neo-Hookean thick sphere, 4 elements, 2 kPa in 4 steps (about 1 s)."""
    d = land.sphere({"model": "neo_hookean", "parameters": {"mu": 10.0}}, 2.0, n=2, steps=4).to_dict()
    d.update(changes)
    return SimulationRequest.from_dict(d)


@pytest.fixture(scope="module")
def solved():
    seen = []
    sol = run_simulation(small_request(), progress=seen.append)
    return sol, seen


def test_run_simulation_converges_and_reports(solved):
    sol, seen = solved
    assert sol.converged and sol.failure is None
    assert sol.n_steps == 4 and sol.load_fraction[-1] == pytest.approx(1.0)
    assert np.all(np.diff(sol.load_fraction) > 0)
    assert set(seen[0]) == {"step", "load_fraction", "newton_iteration", "residual", "elapsed_s"}
    pole = sol.probes["inner_pole"][-1]
    assert pole[2] == pytest.approx(7.68589, rel=3e-3)  # exact a, verification-benchmarks.md §6
    assert sol.parameters.shape == (sol.n_steps, small_request().mesh.n_parameters, 3)


def test_every_step_converged_to_the_tolerance_used(solved):
    """Each step's last reported residual is at or below the target Newton used,
    max(atol, rtol · scale) with scale = ‖R(start state, λ = 1)‖ (load_stepping's residual
    scale), and re-evaluating the residual at the stored states gives the same: the reported
    figure is the real one, not a stale or optimistic number."""
    sol, _ = solved
    req = small_request()
    pr = build(req).problem
    free, n_u = pr.dofmap.free, pr.dofmap.n_u
    start = np.zeros(pr.n_dofs)
    start[~free] = pr.prescribed[~free]
    r1 = evaluate(pr, start, 1.0, with_tangent=False).residual[free]
    r0 = evaluate(pr, start, 0.0, with_tangent=False).residual[free]
    scale = max(np.linalg.norm(r1), np.linalg.norm(r1 - r0))
    target = max(1e-10, req.solver["rtol"] * scale)  # NewtonOptions.atol = 1e-10
    assert scale > 1e-3  # a real load, so the target is a real bar
    for s, hist in enumerate(sol.residuals):
        assert hist[-1] <= target, (s, hist)
        x = np.concatenate([(sol.parameters[s] - req.mesh.parameters).reshape(-1), sol.pressure_field[s]])
        x[~free] = sol.load_fraction[s] * pr.prescribed[~free]
        r = evaluate(pr, x, float(sol.load_fraction[s]), with_tangent=False).residual[free]
        # re-evaluation: round-off of the state's storage only (same arithmetic otherwise)
        assert np.linalg.norm(r) <= target * (1 + 1e-6) + 1e-12 * scale, s
    assert x.shape == (pr.n_dofs,) and n_u < pr.n_dofs


def test_timings_report_factorisations_back_solves_and_krylov(solved):
    sol, _ = solved
    t = sol.timings
    assert t["factorisations"] >= 1 and t["back_solves"] >= t["factorisations"]
    # every Newton correction is a back-solve (direct) or a Krylov solve with >= 1 back-solve
    assert t["back_solves"] >= int(sol.newton_iterations.sum())
    assert t["krylov_iterations"] >= 0 and t["factorisations"] <= int(sol.newton_iterations.sum())


def test_should_stop_cancels_between_steps():
    sol = run_simulation(small_request(), should_stop=lambda: True)
    assert sol.outcome == "cancelled" and sol.n_steps == 0


def test_resume_from_continues(solved):
    sol, _ = solved
    first = run_simulation(small_request(), should_stop=_stop_after(1))
    assert first.outcome == "cancelled" and first.n_steps == 1
    rest = run_simulation(small_request(), resume_from=first)
    assert rest.converged and rest.n_steps >= 2 and rest.load_fraction[0] == first.load_fraction[0]
    np.testing.assert_allclose(rest.parameters[-1], sol.parameters[-1], atol=1e-8)


def _stop_after(n):
    calls = [0]

    def stop():
        calls[0] += 1
        return calls[0] > n

    return stop


def test_diverging_solve_returns_structured_failure():
    # 50 kPa is far beyond the neo-Hookean limit point (0.436 μ = 4.36 kPa): no solution exists
    req = small_request(
        loads=[{"type": "pressure", "face_set": "inner", "value": 50.0}],
        load_steps={"count": 1, "max_cuts": 1},
        solver={"max_iterations": 3},
    )
    sol = run_simulation(req)
    assert sol.outcome == "failed" and not sol.converged
    f = sol.failure
    assert {"step", "load_fraction", "reason", "residuals", "worst_element", "worst_min_J"} <= set(f)
    assert 0 <= f["worst_element"] < req.mesh.n_elements and len(f["residuals"]) >= 1
    # where the unconverged residual sits (load_stepping.residual_element)
    assert 0 <= f["residual_element"] < req.mesh.n_elements and f["residual_element_norm"] > 0


@pytest.mark.parametrize(
    "changes, path",
    [
        ({"loads": [{"type": "pressure", "face_set": "nowhere", "value": 1.0}]}, "loads[0].face_set"),
        ({"constraints": [{"face_set": "x9"}]}, "constraints[0].face_set"),
        ({"constraints": [{"node_set": "x9"}]}, "constraints[0].node_set"),
        (
            {"materials": [{"element_set": "atria", "model": "neo_hookean", "parameters": {"mu": 1.0}}]},
            "materials[0].element_set",
        ),
        ({"probes": [{"name": "far", "point": [50.0, 0.0, 0.0]}]}, "probes[0].point"),
        (
            {
                "materials": [
                    {"model": "holzapfel_ogden", "parameters": {"a": 1.0, "b": 1.0, "af": 1.0, "bf": 1.0}}
                ]
            },
            "materials[0].model",
        ),
        ({"loads": [{"type": "active_tension", "value": 10.0}]}, "loads[0]"),
    ],
)
def test_validate_request_names_the_problem(changes, path):
    with pytest.raises(DocumentError) as info:
        validate_request(small_request(**changes))
    assert info.value.path == path


def test_validate_request_rejects_inverted_element():
    mesh = beam(nx=2, ny=1, nz=1)
    par = mesh.parameters.copy()
    # push node 1 (x = 5) past node 2 (x = 10): element 1 turns inside out
    par[mesh.position_parameter[1], 0] = 12.0
    d = small_request().to_dict()
    d["mesh"] = mesh.with_parameters(par).to_dict()
    d["probes"] = []
    with pytest.raises(DocumentError, match="element 1 is inverted"):
        validate_request(SimulationRequest.from_dict(d))


def test_tangent_matches_finite_differences():
    """Whole tangent (volume, mixed pressure, stabilisation, follower pressure) vs central differences."""
    pr = build(land.problem2(circumferential=4, longitudinal=2, transmural=1)).problem
    dm = pr.dofmap
    rng = np.random.default_rng(1)
    x = np.zeros(pr.n_dofs)
    x[dm.free] = 1e-2 * rng.normal(size=dm.n_free)
    K = evaluate(pr, x, 1.0).tangent
    v = rng.normal(size=dm.n_free)
    h = 1e-6
    xp, xm = x.copy(), x.copy()
    xp[dm.free] += h * v
    xm[dm.free] -= h * v
    fd = (evaluate(pr, xp, 1.0, False).residual - evaluate(pr, xm, 1.0, False).residual)[dm.free] / (2 * h)
    # central differences: error ~h² R''' ≈ 1e-12 relative; round-off ~1e-16 |R| / h ≈ 1e-10 relative
    assert np.abs(K @ v - fd).max() <= 1e-7 * np.abs(fd).max()


def test_follower_pressure_total_force_on_closed_surface_vanishes():
    """∮ n da = 0: the pressure resultant on the whole closed boundary of a beam is zero."""
    mesh = beam(length=2.0, nx=2, ny=1, nz=1)
    X = mesh.element_values()
    total = np.zeros(3)
    for name in ("x0", "x1", "y0", "y1", "z0", "z1"):
        for g in face_groups(mesh.face_sets[name]):
            R, _ = follower_pressure(g, X[g.elements], 1.0, with_tangent=False)
            # the value slots of the basis sum to one (partition of unity), so Σ_a R[a] = ∫ n da
            total += R.reshape(-1, 64, 3)[:, [8 * n for n in range(8)], :].sum(axis=(0, 1))
    assert np.allclose(total, 0.0, atol=1e-12)


def test_run_simulation_holds_the_mumps_openblas_to_one_thread():
    # threadpool_limits covers only libraries loaded when it is set; python-mumps brings its own
    # OpenBLAS, loaded by the first MUMPS factorisation inside the solve. A fresh process (here
    # MUMPS may be loaded already) records that library's threads during a solve.
    import subprocess
    import sys
    from pathlib import Path

    from solver_service.mechanics.linear_solver import preload_mumps

    if not preload_mumps():  # not installed, or a wheel built for another numpy (ImportError)
        pytest.skip("python-mumps does not import here")
    code = (
        "import json\n"
        "from threadpoolctl import threadpool_info\n"
        "from solver_service import land\n"
        "from solver_service.simulate import run_simulation\n"
        "seen = []\n"
        "def progress(p):\n"
        "    seen.extend(i['num_threads'] for i in threadpool_info() if 'openblasp' in i['filepath'])\n"
        "from shared.documents.simulation_request import SimulationRequest\n"
        "d = land.sphere({'model': 'neo_hookean', 'parameters': {'mu': 10.0}}, 2.0, n=2, steps=1).to_dict()\n"
        "d['solver']['linear_solver'] = 'mumps'\n"
        "run_simulation(SimulationRequest.from_dict(d), progress=progress)\n"
        "print(json.dumps(seen))\n"
    )
    root = Path(__file__).resolve().parents[2]
    env = {**__import__("os").environ, "PYTHONPATH": str(root), "HERMITE_HEART_BLAS_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    threads = json.loads(out.stdout.strip().splitlines()[-1])
    assert threads and set(threads) == {1}, threads
