"""Newton's convergence verdict and the three correction strategies.

The verdict: a failed line search with a round-off step used to count as converged
whatever the residual; it is converged only at/below the target or when the residual is
itself at round-off of the load scale (newton.ROUNDOFF). Checked on a tiny synthetic
problem whose residual cannot decrease (newton.evaluate replaced), then the strategies on
a real solve.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp

from shared.documents.simulation_request import DEFAULT_SOLVER, SimulationRequest
from solver_service import land
from solver_service.mechanics import newton
from solver_service.mechanics.linear_solver import LinearSolver
from solver_service.mechanics.problem import Evaluation
from solver_service.simulate import run_simulation


def _stalled(monkeypatch, level: float):
    """R(x) = level·(1, 1, 1) for every x, tangent 1e12·I: Newton steps are ~1e-12·level, the
    line search can never decrease ‖R‖."""
    n = 3

    def evaluate(problem, x, lam, with_tangent=True):
        K = sp.csr_matrix(1e12 * np.eye(n)) if with_tangent else None
        return Evaluation(np.full(n, level), K, np.ones(1), 0.0)

    monkeypatch.setattr(newton, "evaluate", evaluate)
    # a DOF map with every dof free and no valve rings: expand is the identity, a step adds
    dofmap = SimpleNamespace(
        free=np.ones(n, dtype=bool), expand=lambda x: x, step=lambda x, dx, alpha=1.0: x + alpha * dx
    )
    return SimpleNamespace(dofmap=dofmap)


@pytest.mark.parametrize("strategy", newton.STRATEGIES)
def test_line_search_failure_with_a_large_residual_is_not_convergence(monkeypatch, strategy):
    problem = _stalled(monkeypatch, 1.0)
    opts = newton.NewtonOptions(strategy=strategy, max_iterations=5)
    res = newton.solve(problem, np.zeros(3), 1.0, LinearSolver("dense"), opts, scale=1.0)
    assert not res.converged
    assert "round-off step" in res.reason and res.residuals[-1] == pytest.approx(np.sqrt(3))


def test_line_search_failure_at_round_off_of_the_load_scale_is_convergence(monkeypatch):
    """‖R‖ = 1.7e-14 with a load scale of 1 cannot be reduced by any step (round-off of the
    assembly), even though it is above an over-tight target rtol·scale = 1e-16."""
    problem = _stalled(monkeypatch, 1e-14)
    opts = newton.NewtonOptions(rtol=1e-16, atol=1e-20, max_iterations=5)
    res = newton.solve(problem, np.zeros(3), 1.0, LinearSolver("dense"), opts, scale=1.0)
    assert res.converged and res.residuals[-1] > 1e-16


def test_auto_is_newton_krylov_with_the_fixed_forcing():
    assert newton.resolve_strategy("auto", 10) == "newton-krylov"
    assert newton.resolve_strategy("modified-newton", 10) == "modified-newton"
    o = newton.resolve_options(newton.NewtonOptions(strategy="auto", krylov_adaptive=True))
    assert (o.strategy, o.krylov_adaptive) == ("newton-krylov", False)
    explicit = newton.NewtonOptions(strategy="newton-krylov")
    assert newton.resolve_options(explicit) is explicit  # explicit choices keep their forcing


def test_unknown_strategy_is_refused():
    with pytest.raises(ValueError, match="unknown Newton strategy"):
        newton.NewtonOptions(strategy="bfgs")


@pytest.fixture(scope="module")
def sphere_solutions():
    out = {}
    for strategy in newton.STRATEGIES:
        d = land.sphere({"model": "neo_hookean", "parameters": {"mu": 10.0}}, 2.0, n=2, steps=4).to_dict()
        d["solver"] = {"strategy": strategy, "rtol": 1e-11}
        out[strategy] = run_simulation(SimulationRequest.from_dict(d))
    return out


def test_strategies_reach_the_same_states(sphere_solutions):
    """Same convergence criterion, so the same states: to 1e-8 mm with rtol 1e-11 (the
    tangent's conditioning turns a residual of 1e-11·scale into ~1e-10 mm here)."""
    ref = sphere_solutions["newton"]
    for strategy, sol in sphere_solutions.items():
        assert sol.converged, strategy
        assert np.abs(sol.parameters - ref.parameters).max() < 1e-8, strategy


def test_reuse_strategies_factorise_less(sphere_solutions):
    t = {k: v.timings for k, v in sphere_solutions.items()}
    its = {k: int(v.newton_iterations.sum()) for k, v in sphere_solutions.items()}
    # full Newton: one factorisation per iteration (and per failed attempt)
    assert t["newton"]["factorisations"] >= its["newton"] and t["newton"]["krylov_iterations"] == 0
    # Newton–Krylov: the factor survives iterations and load steps; Krylov does the rest
    assert t["newton-krylov"]["factorisations"] < its["newton-krylov"] / 2
    assert t["newton-krylov"]["krylov_iterations"] > 0
    # the adaptive GMRES tolerance (loose far from the solution) costs at most one extra
    # Newton iteration per load step over full Newton
    assert its["newton"] <= its["newton-krylov"] <= its["newton"] + sphere_solutions["newton"].n_steps
    # modified Newton: back-solves only between refactorisations, more (cheaper) iterations
    assert t["modified-newton"]["factorisations"] < its["modified-newton"] / 2
    assert t["modified-newton"]["krylov_iterations"] == 0
    # secant: back-solves between refactorisations and one finishing GMRES per load step
    assert t["secant"]["factorisations"] < its["secant"] / 2
    assert 0 < t["secant"]["krylov_iterations"]


@pytest.mark.parametrize(
    ("solver", "path"),
    [
        ({"strategy": "bfgs"}, "solver.strategy"),
        ({"krylov_max": 0}, "solver.krylov_max"),
        ({"refactor_after": 1.5}, "solver.refactor_after"),
        ({"krylov_rtol": 1.0}, "solver.krylov_rtol"),
        ({"krylov_rtol": -1e-8}, "solver.krylov_rtol"),
        ({"refactor_rate": 1.2}, "solver.refactor_rate"),
        ({"krylov": 3}, "solver.krylov"),
        ({"anderson": -1}, "solver.anderson"),
        ({"krylov_adaptive": 1}, "solver.krylov_adaptive"),
        ({"secant_window": 0}, "solver.secant_window"),
        ({"secant_factor_cost": 2.5}, "solver.secant_factor_cost"),
        ({"secant_finish": -1.0}, "solver.secant_finish"),
        ({"secant_finish": "high"}, "solver.secant_finish"),
    ],
)
def test_solver_block_validation_names_the_field(solver, path):
    from shared.documents.errors import DocumentError

    d = land.problem1(nx=1, ny=1, nz=1).to_dict()
    d["solver"] = solver
    with pytest.raises(DocumentError) as err:
        SimulationRequest.from_dict(d)
    assert err.value.path == path


def test_solver_block_defaults_and_round_trip():
    d = land.problem1(nx=1, ny=1, nz=1).to_dict()
    d["solver"] = {"strategy": "modified-newton", "refactor_rate": 0.5, "krylov_max": 20}
    req = SimulationRequest.from_dict(d)
    assert req.solver["strategy"] == "modified-newton" and req.solver["refactor_rate"] == 0.5
    assert SimulationRequest.from_dict(req.to_dict()).solver == req.solver
    d["solver"] = {"strategy": "secant", "secant_window": 10, "secant_finish": 0}
    req = SimulationRequest.from_dict(d)
    assert (req.solver["secant_window"], req.solver["secant_finish"]) == (10, 0.0)
    assert req.solver["secant_factor_cost"] == DEFAULT_SOLVER["secant_factor_cost"]
    assert SimulationRequest.from_dict({**d, "solver": {}}).solver["strategy"] == DEFAULT_SOLVER["strategy"]
