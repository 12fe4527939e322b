"""Load stepping's start of each step and its loose load path (mechanics/load_stepping.py):
the passive inflation of a beat keeps only the state at the full load, so its steps short of
it are solved to a loose tolerance from the better of two starts; the end state must be the
one of the tight path."""

from __future__ import annotations

import numpy as np
import pytest
from test_patch import affine_displacement, patch  # noqa: F401  (the exact affine patch)

from shared.templates import beam
from solver_service.mechanics import load_stepping
from solver_service.mechanics.linear_solver import LinearSolver
from solver_service.mechanics.newton import NewtonOptions, NewtonResult


def _patch_problem():
    from shared.documents.simulation_request import SimulationRequest
    from solver_service.simulate import build

    mesh = beam(length=3.0, width=2.0, height=2.0, nx=2, ny=2, nz=2)
    req = SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": mesh.to_dict(),
            "materials": [{"model": "neo_hookean", "parameters": {"mu": 10.0}}],
            "incompressibility": {"method": "penalty", "bulk_modulus": 100.0},
            "constraints": [
                {"face_set": f, "components": [0, 1, 2], "labels": "face"}
                for f in ["x0", "x1", "y0", "y1", "z0", "z1"]
            ],
            "load_steps": {"count": 5, "max_cuts": 3},
            "quadrature": {"order": 4},
        }
    )
    pr = build(req).problem
    exact = affine_displacement(mesh).reshape(-1)
    pr.prescribed = np.zeros(pr.n_dofs)
    pr.prescribed[: pr.dofmap.n_u] = exact
    return pr, exact


def _run(pr, predictor, path_options):
    steps = []
    out = load_stepping.run(
        pr,
        np.zeros(pr.n_dofs),
        0.0,
        5,
        3,
        LinearSolver(),
        NewtonOptions(rtol=1e-12, strategy="secant"),
        lambda lam, res: steps.append((lam, res)),
        predictor=predictor,
        path_options=path_options,
    )
    assert out.outcome == "converged"
    return out, steps


def test_a_loose_path_from_the_best_start_ends_at_the_tight_paths_state():
    pr, exact = _patch_problem()
    free = pr.dofmap.free[: pr.dofmap.n_u]
    tight, tight_steps = _run(pr, "secant", None)
    loose, loose_steps = _run(pr, "best", NewtonOptions(rtol=1e-3, strategy="secant"))
    scale = np.abs(exact).max()
    for out in (tight, loose):
        # the exact affine solution to round-off (test_patch.py: condition ~1e7, so 1e-9)
        assert np.abs(out.x[: pr.dofmap.n_u] - exact)[free].max() <= 1e-9 * scale
    # the steps short of the full load stop at the loose tolerance, the last at the tight one
    assert [lam for lam, _ in loose_steps] == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0])
    # (the tolerance refers to the full load's residual, the same in both runs)
    ends = [[res.residuals[-1] for _, res in s] for s in (tight_steps, loose_steps)]
    assert all(b > 1e3 * a for a, b in zip(ends[0][:-1], ends[1][:-1], strict=True))


def test_an_unknown_predictor_is_refused():
    pr, _ = _patch_problem()
    with pytest.raises(ValueError, match="predictor"):
        load_stepping.run(
            pr,
            np.zeros(pr.n_dofs),
            0.0,
            2,
            1,
            LinearSolver(),
            NewtonOptions(),
            lambda *a: None,
            predictor="x",
        )


def test_a_loose_path_that_would_fail_the_run_gives_way_to_the_full_options(monkeypatch):
    # the loose path's solve is made to fail above load fraction 0.21 (as the inflation's secant
    # without its finish stalled on the k 5 dome fit at every cut: docs/anatomy.md): with it the
    # run failed after its 3 cuts (0.4, 0.3, 0.25, 0.225); the full options must take over there
    pr, exact = _patch_problem()
    free = pr.dofmap.free[: pr.dofmap.n_u]
    loose = NewtonOptions(rtol=1e-3, strategy="secant")
    real = load_stepping.solve
    calls: list[tuple[float, bool]] = []

    def solve(problem, x0, lam, solver, options, *args):
        calls.append((round(lam, 9), options is loose))
        if options is loose and lam > 0.21:
            return NewtonResult(False, x0, 20, [1.0], "no convergence (planted)")
        return real(problem, x0, lam, solver, options, *args)

    monkeypatch.setattr(load_stepping, "solve", solve)
    out, steps = _run(pr, "best", loose)
    # the loose path as before up to its last cut, then that load with the full options, which
    # every later step keeps
    assert [c for c in calls if c[1]] == [(0.2, True), (0.4, True), (0.3, True), (0.25, True), (0.225, True)]
    first_full = calls.index((0.225, False))
    assert first_full == 5 and not any(loose for _, loose in calls[first_full:])
    assert [lam for lam, _ in steps][:2] == pytest.approx([0.2, 0.225]) and steps[-1][0] == pytest.approx(1.0)
    # the exact affine solution to round-off (as above)
    assert np.abs(out.x[: pr.dofmap.n_u] - exact)[free].max() <= 1e-9 * np.abs(exact).max()


def test_the_residual_element_is_the_one_whose_dofs_carry_the_residual():
    # a cantilever of three elements in a row, at rest (R = 0) but for one free dof of a node at
    # the free end, which only element 2 holds: the residual K[:, d] delta lies on element 2's dofs
    # alone, so it is that element and its norm is the whole residual's (to round-off)
    from shared.documents.simulation_request import SimulationRequest
    from solver_service.mechanics.problem import evaluate
    from solver_service.simulate import build

    mesh = beam(length=3.0, width=1.0, height=1.0, nx=3, ny=1, nz=1)
    req = SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": mesh.to_dict(),
            "materials": [{"model": "neo_hookean", "parameters": {"mu": 10.0}}],
            "incompressibility": {"method": "penalty", "bulk_modulus": 100.0},
            "constraints": [{"face_set": "x0", "components": [0, 1, 2], "labels": "face"}],
            "load_steps": {"count": 1, "max_cuts": 0},
            "quadrature": {"order": 4},
        }
    )
    pr = build(req).problem
    end = np.flatnonzero(np.isclose(mesh.node_positions[:, 0], 3.0))[0]
    d = 3 * int(np.flatnonzero((mesh.parameter_node == end) & (mesh.parameter_label == 0))[0]) + 1
    x = np.zeros(pr.n_dofs)
    x[d] = 1e-3  # 1 um along y
    element, norm = load_stepping.residual_element(pr, x, 0.0)
    total = np.linalg.norm(evaluate(pr, x, 0.0, with_tangent=False).residual[pr.dofmap.free])
    assert element == 2 and total > 0
    assert norm == pytest.approx(total, rel=1e-12)


def test_the_residual_element_counts_a_repeated_dof_once():
    # the collapsed apex of the LV template: its four elements reach the apex node's dofs through
    # several triplets each (312 triplets, 120 distinct dofs), so a norm over triplets would count
    # them several times (2.67 against 1.74 here). At rest but for the apex's x, the reference is
    # a direct per-element norm over each element's distinct free dofs; both are the same sum of
    # the same residual entries, so they agree to round-off
    from shared.documents.simulation_request import SimulationRequest
    from shared.templates import lv_ellipsoid
    from solver_service.mechanics.problem import evaluate
    from solver_service.simulate import build

    mesh = lv_ellipsoid(circumferential=4, longitudinal=2)
    req = SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": mesh.to_dict(),
            "materials": [{"model": "neo_hookean", "parameters": {"mu": 10.0}}],
            "incompressibility": {"method": "penalty", "bulk_modulus": 100.0},
            "constraints": [{"face_set": "base", "components": [2], "labels": "face"}],
            "load_steps": {"count": 1, "max_cuts": 0},
            "quadrature": {"order": 3},
        }
    )
    pr = build(req).problem
    dm = pr.dofmap
    assert any(np.unique(g[g >= 0]).size < (g >= 0).sum() for g in dm.glob)  # repeats exist
    apex = int(np.argmin(mesh.node_positions[:, 2]))
    d = 3 * int(np.flatnonzero((mesh.parameter_node == apex) & (mesh.parameter_label == 0))[0])
    x = np.zeros(pr.n_dofs)
    x[d] = 1e-3  # 1 um along x at the apex
    element, norm = load_stepping.residual_element(pr, x, 0.0)
    R = np.zeros(dm.n_dofs)
    R[dm.free] = evaluate(pr, x, 0.0, with_tangent=False).residual[dm.free]
    direct = np.array([np.linalg.norm(R[np.unique(g[g >= 0])]) for g in dm.glob])
    assert norm == pytest.approx(direct[element], rel=1e-12)
    assert norm == pytest.approx(direct.max(), rel=1e-12)


def test_a_state_stuck_at_the_tolerance_fails_instead_of_crawling(monkeypatch):
    # above load fraction 0.3 the planted solve meets the tolerance at its predictor when the
    # increment is under 0.004 (0 iterations) and fails in one iteration otherwise, as the human
    # four-chamber fit's preload inflation did at 0.096 (its residual pinned at the tolerance).
    # The loose path's 3 cuts (0.2 .. 0.025) and then the full options' (0.025 .. 0.003125)
    # reach such an increment, under the smallest the cuts alone reach (0.2 / 2**3). Were such a
    # "success" to reset the cuts, the run would crawl on by 0.003125 a step (456 solves here,
    # measured; for hours there); it must end failed where it stuck, after its cuts
    pr, _ = _patch_problem()
    real = load_stepping.solve
    loose = NewtonOptions(rtol=1e-3, strategy="secant")
    state = {"lam": 0.0, "calls": 0}

    def solve(problem, x0, lam, solver, options, *args):
        state["calls"] += 1
        if lam <= 0.3 + 1e-12:
            out = real(problem, x0, lam, solver, options, *args)
        elif lam - state["lam"] < 0.004:
            out = NewtonResult(True, x0, 0, [1.0])
        else:
            return NewtonResult(False, x0, 1, [1.0, 1.0], "line search failed (planted)")
        state["lam"] = lam
        return out

    monkeypatch.setattr(load_stepping, "solve", solve)
    full = NewtonOptions(rtol=1e-12, strategy="secant")
    out = load_stepping.run(
        pr, np.zeros(pr.n_dofs), 0.0, 5, 3, LinearSolver(), full, lambda lam, res: None, path_options=loose
    )
    assert out.outcome == "failed" and state["calls"] < 30, (out.outcome, state)
    assert out.failure["last_converged_load_fraction"] == pytest.approx(0.303125)
    assert out.failure["reason"] == "line search failed (planted)" and out.failure["cuts"] == 3


def test_a_secant_that_would_fail_the_run_gives_way_to_full_newton(monkeypatch):
    # the secant's solve is made to fail above load fraction 0.21, with or without the loose
    # path (as the human four-chamber fit's preload secant stalled at 0.096 where full Newton
    # converges): once both have spent their cuts the run must go on with full Newton from the
    # last converged state (0.2), the increment afresh, and end at the exact affine solution
    pr, exact = _patch_problem()
    free = pr.dofmap.free[: pr.dofmap.n_u]
    real = load_stepping.solve
    calls: list[tuple[float, str]] = []

    def solve(problem, x0, lam, solver, options, *args):
        calls.append((round(lam, 9), options.strategy))
        if options.strategy == "secant" and lam > 0.21:
            return NewtonResult(False, x0, 1, [1.0, 1.0], "line search failed (planted)")
        return real(problem, x0, lam, solver, options, *args)

    monkeypatch.setattr(load_stepping, "solve", solve)
    out, steps = _run(pr, "best", NewtonOptions(rtol=1e-3, strategy="secant"))
    first = [s for _, s in calls].index("newton")
    assert all(s == "secant" for _, s in calls[:first]) and all(s == "newton" for _, s in calls[first:])
    assert calls[first][0] == pytest.approx(0.4)  # from 0.2 with the whole increment again
    assert steps[0][0] == pytest.approx(0.2) and steps[-1][0] == pytest.approx(1.0)
    assert np.abs(out.x[: pr.dofmap.n_u] - exact)[free].max() <= 1e-9 * np.abs(exact).max()
