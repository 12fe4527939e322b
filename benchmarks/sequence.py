"""Factorisation reuse over a beat-like sequence of quasi-static solves.

60 steps (``--steps``) on the LV template with Holzapfel–Ogden (ventricular parameters,
``../shared/docs/physiology.md`` §1.2), mixed u–p, base fixed, and active stress along the
land-helix fibres (+90° endo → −90° epi, ``verification-benchmarks.md`` §2 Problem 3):

* phase 1 (first third): endocardial follower pressure 0 → ``--pressure``;
* phase 2: pressure held, active tension 0 → ``--tension``;
* phase 3: release, tension → 0 and pressure → half of its peak (a non-trivial end state).

The same sequence runs with each Newton strategy (``solver_service/mechanics/newton.py``:
full Newton with a fresh factorisation per iteration, Newton–Krylov preconditioned by the
last factor, modified Newton, secant), every step through the real ``Problem`` / ``evaluate`` /
``newton.solve`` built from a request by ``solver_service.simulate.build``. Printed: wall time
per step, factorisations per step, Newton and Krylov iterations per step, the speed-up over
full Newton measured in this run, the largest difference of every strategy's states
from full Newton's (displacement in mm, pressure in kPa; all converge to the same residual
tolerance, so the differences are of the order cond · tolerance), and why each strategy
factorised (``NewtonResult.refactor_reasons``, tallied).

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/sequence.py [--mesh 16,10,3] [--steps 60]
[--strategies newton,secant] [--max-iterations 100]`` (``--mesh 8,6,2`` by default: full
Newton on 16×10×3 takes ~7.5 min on a quiet core, 36 min at load 13). ``--save-reference F``
keeps the first strategy's states and counts; ``--reference F`` compares with them instead of
running it again (exploration only: the issue's ratios are measured in one run). ``--json``
writes every step's counts and residual history.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from threadpoolctl import threadpool_limits

from shared.documents.simulation_request import SimulationRequest
from shared.physiology.defaults import HO_JAFARI
from shared.templates import lv_ellipsoid
from solver_service.mechanics import newton as newton_module
from solver_service.mechanics.linear_solver import LinearSolver
from solver_service.mechanics.newton import NewtonOptions, solve
from solver_service.mechanics.problem import PressureLoad, evaluate
from solver_service.simulate import build

HO_VENTRICLE = HO_JAFARI.parameters()  # physiology.md §1.2 (kPa, -)


def request(
    mesh: tuple[int, int, int], pressure: float, tension: float, linear_solver: str
) -> SimulationRequest:
    c, l, t = mesh
    lv = lv_ellipsoid(circumferential=c, longitudinal=l, transmural=t)
    return SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": lv.to_dict(),
            "materials": [{"element_set": None, "model": "holzapfel_ogden", "parameters": HO_VENTRICLE}],
            # the stabilising penalty of the Land LV requests (solver_service/land.py: 3 x the
            # stiffness), with HO's a as the stiffness
            "incompressibility": {
                "method": "mixed",
                "pressure": "continuous",
                "stabilisation": 3 * HO_JAFARI.a,
            },
            "fibres": {
                "rule": "land-helix",
                "endo_deg": 90.0,
                "epi_deg": -90.0,
                "endo": [7, 17],
                "epi": [10, 20],
            },
            "loads": [
                {"type": "pressure", "face_set": "endocardium", "value": pressure},
                {"type": "active_tension", "element_set": None, "value": tension},
            ],
            "constraints": [{"face_set": "base", "components": [0, 1, 2], "labels": "face"}],
            "solver": {"linear_solver": linear_solver},
        }
    )


def schedule(steps: int, pressure: float, tension: float) -> list[tuple[float, float]]:
    """(pressure kPa, tension kPa) per step: ramp, contract, release (module docstring)."""
    a = steps // 3
    b = steps // 3
    c = steps - a - b
    out = [(pressure * (i + 1) / a, 0.0) for i in range(a)]
    out += [(pressure, tension * (i + 1) / b) for i in range(b)]
    out += [(pressure * (1 - 0.5 * (i + 1) / c), tension * (1 - (i + 1) / c)) for i in range(c)]
    return out


def run(setup, loads, strategy: str, linear_solver: str, rtol: float, tuning: dict) -> dict:
    problem = setup.problem
    p_load = problem.pressures[0]
    unit = problem.active_unit / setup_tension(setup)
    free = problem.dofmap.free
    solver = LinearSolver(linear_solver)
    if strategy.startswith("modified-newton+aa"):  # Anderson-accelerated modified Newton
        tuning = {**tuning, "anderson": int(strategy.removeprefix("modified-newton+aa"))}
        strategy = "modified-newton"
    if strategy.startswith("secant@"):  # secant with its own factorisation cost (iterations)
        tuning = {**tuning, "secant_factor_cost": int(strategy.removeprefix("secant@"))}
        strategy = "secant"
    options = NewtonOptions(rtol=rtol, strategy=strategy, **tuning)
    x = np.zeros(problem.n_dofs)
    # residual scale: the peak loads on the reference state (as load_stepping does)
    scale = 0.0
    for p, ta in ((max(q for q, _ in loads), 0.0), (0.0, max(t for _, t in loads))):
        set_loads(problem, p_load, unit, p, ta)
        scale = max(
            scale, float(np.linalg.norm(evaluate(problem, x, 1.0, with_tangent=False).residual[free]))
        )
    rows, states, prev = [], [], None
    counts = {"tangent": 0, "residual": 0}
    real_evaluate = newton_module.evaluate

    def counting(problem, x, lam, with_tangent=True, **kw):  # how many assemblies Newton asks for
        counts["tangent" if with_tangent else "residual"] += 1
        return real_evaluate(problem, x, lam, with_tangent, **kw)

    newton_module.evaluate = counting
    for k, (p, ta) in enumerate(loads):
        set_loads(problem, p_load, unit, p, ta)
        trial = x.copy()
        if prev is not None:  # secant predictor from the last two states (as load_stepping)
            trial[free] += x[free] - prev[free]
        f0, b0, k0 = solver.factorisations, solver.back_solves, solver.krylov_iterations
        a0, r0 = counts["tangent"], counts["residual"]
        t0 = time.perf_counter()
        res = solve(problem, trial, 1.0, solver, options, scale=scale)
        reasons = list(res.refactor_reasons)
        if not res.converged and prev is not None:  # the predictor overshot: restart from x
            reasons.append(f"(predictor failed: {res.reason})")
            res = solve(problem, x.copy(), 1.0, solver, options, scale=scale)
            reasons += res.refactor_reasons
        wall = time.perf_counter() - t0
        if not res.converged:
            raise RuntimeError(f"{strategy}: step {k + 1} (p={p:.3g}, Ta={ta:.3g}) failed: {res.reason}")
        prev, x = x, res.x
        states.append(x.copy())
        rows.append(
            {
                "wall_s": wall,
                "factorisations": solver.factorisations - f0,
                "back_solves": solver.back_solves - b0,
                "newton": res.iterations,
                "krylov": solver.krylov_iterations - k0,
                "tangents": counts["tangent"] - a0,
                "residuals": counts["residual"] - r0,
                "reasons": reasons,
                "history": [float(v) for v in res.residuals],
                "target": max(options.atol, options.rtol * scale),
            }
        )
    newton_module.evaluate = real_evaluate
    return {"rows": rows, "states": np.array(states)}


def unit_costs(setup, linear_solver: str, repeat: int = 2) -> dict[str, float]:
    """Seconds of one tangent + residual assembly, residual, factorisation, back-solve and
    tangent product on this problem (best of ``repeat``), measured in the same run: on a
    machine shared with other jobs the wall times of the three strategies, run one after the
    other, see different loads; counts × these unit costs compare them at one load."""
    pr = setup.problem
    x = np.zeros(pr.n_dofs)
    free = pr.dofmap.free
    best = {}

    def timed(key, fn):
        for _ in range(repeat):
            t0 = time.perf_counter()
            out = fn()
            best[key] = min(best.get(key, np.inf), time.perf_counter() - t0)
        return out

    ev = timed("tangent", lambda: evaluate(pr, x, 1.0))
    timed("residual", lambda: evaluate(pr, x, 1.0, with_tangent=False))
    s = LinearSolver(linear_solver)
    timed("factorisation", lambda: s.factorise(ev.tangent))
    b = ev.residual[free]
    timed("back_solve", lambda: s.back_solve(b))
    timed("matvec", lambda: ev.tangent @ b)
    return best


def modelled(rows: list[dict], unit: dict[str, float]) -> float:
    """Σ counts × unit costs (s): assemblies, factorisations, back-solves, Krylov products."""
    tot = 0.0
    for r in rows:
        tot += r["tangents"] * unit["tangent"] + r["residuals"] * unit["residual"]
        tot += r["factorisations"] * unit["factorisation"] + r["back_solves"] * unit["back_solve"]
        tot += r["krylov"] * unit["matvec"]
    return tot


def setup_tension(setup) -> float:
    return setup.tension


def set_loads(problem, p_load: PressureLoad, unit, pressure: float, tension: float) -> None:
    """Set the pressure and active tension of the next solve (evaluated at λ = 1)."""
    problem.pressures[0] = PressureLoad(p_load.name, p_load.groups, pressure)
    problem.active_unit = unit * tension


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mesh", default="8,6,2", help="circumferential,longitudinal,transmural")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--pressure", type=float, default=1.5, help="peak endocardial pressure (kPa)")
    ap.add_argument("--tension", type=float, default=20.0, help="peak active tension (kPa)")
    ap.add_argument("--rtol", type=float, default=1e-9, help="Newton tolerance (the request default)")
    ap.add_argument("--linear-solver", default="auto")
    ap.add_argument(
        "--strategies",
        default="newton,newton-krylov,modified-newton,modified-newton+aa5",
        help="comma-separated; modified-newton+aaM = Anderson acceleration of depth M; "
        "secant@C = secant with secant_factor_cost C",
    )
    ap.add_argument("--krylov-max", type=int, default=NewtonOptions.krylov_max)
    ap.add_argument("--refactor-after", type=int, default=NewtonOptions.refactor_after)
    ap.add_argument("--refactor-rate", type=float, default=NewtonOptions.refactor_rate)
    ap.add_argument("--krylov-rtol", type=float, default=NewtonOptions.krylov_rtol)
    ap.add_argument("--max-iterations", type=int, default=NewtonOptions.max_iterations)
    ap.add_argument("--secant-window", type=int, default=NewtonOptions.secant_window)
    ap.add_argument("--secant-factor-cost", type=int, default=NewtonOptions.secant_factor_cost)
    ap.add_argument("--secant-finish", type=float, default=NewtonOptions.secant_finish)
    ap.add_argument("--secant-restart", action="store_true", help="secant pairs of each solve only")
    ap.add_argument("--secant-plain-gmres", action="store_true", help="finishing GMRES with P, not H")
    ap.add_argument("--fixed-forcing", action="store_true", help="Newton-Krylov at krylov_rtol, not adaptive")
    ap.add_argument("--per-step", action="store_true", help="print every step, not only the phases")
    ap.add_argument("--json", help="also write the table to this file")
    ap.add_argument(
        "--save-reference",
        help="write the first strategy's states and per-step counts to this .npz (a reference run)",
    )
    ap.add_argument(
        "--reference",
        help="compare with the first strategy of a --save-reference file of the same mesh and flags "
        "instead of running it again (exploration only: its wall time is from another run)",
    )
    args = ap.parse_args()
    mesh = tuple(int(v) for v in args.mesh.split(","))
    loads = schedule(args.steps, args.pressure, args.tension)
    results = {}
    with threadpool_limits(limits=1):  # as run_simulation: BLAS single-threaded during a solve
        unit = unit_costs(
            build(request(mesh, args.pressure, args.tension, args.linear_solver)), args.linear_solver
        )
        print("# unit costs (s): " + ", ".join(f"{k} {v:.4f}" for k, v in unit.items()), flush=True)
        for strategy in args.strategies.split(","):
            setup = build(request(mesh, args.pressure, args.tension, args.linear_solver))
            setup.tension = args.tension
            t0 = time.perf_counter()
            tuning = {
                "krylov_max": args.krylov_max,
                "refactor_after": args.refactor_after,
                "refactor_rate": args.refactor_rate,
                "krylov_rtol": args.krylov_rtol,
                "max_iterations": args.max_iterations,
                "krylov_adaptive": not args.fixed_forcing,
                "secant_window": args.secant_window,
                "secant_factor_cost": args.secant_factor_cost,
                "secant_finish": args.secant_finish,
                "secant_keep": not args.secant_restart,
                "secant_precondition": not args.secant_plain_gmres,
            }
            results[strategy] = run(setup, loads, strategy, args.linear_solver, args.rtol, tuning)
            results[strategy]["total_s"] = time.perf_counter() - t0
            results[strategy]["n_free"] = int(setup.problem.dofmap.n_free)
            print(f"# {strategy}: {results[strategy]['total_s']:.1f} s", flush=True)
    if args.reference:
        with np.load(args.reference, allow_pickle=False) as ref_file:
            meta = json.loads(str(ref_file["meta"]))
            if meta["mesh"] != args.mesh or meta["steps"] != args.steps or meta["rtol"] != args.rtol:
                raise SystemExit(f"--reference {args.reference}: made with {meta}, not these flags")
            results = {
                f"{meta['strategy']} (ref)": {
                    "rows": meta["rows"],
                    "states": ref_file["states"],
                    "total_s": meta["total_s"],
                    "n_free": meta["n_free"],
                },
                **results,
            }
    if args.save_reference:
        name = next(iter(results))
        meta = {
            "mesh": args.mesh,
            "steps": args.steps,
            "rtol": args.rtol,
            "strategy": name,
            "rows": results[name]["rows"],
            "total_s": results[name]["total_s"],
            "n_free": results[name]["n_free"],
        }
        np.savez(args.save_reference, states=results[name]["states"], meta=json.dumps(meta))
    n_u = setup.problem.dofmap.n_u
    first = next(iter(results))
    ref = results[first]["states"]
    print(
        f"\nLV {args.mesh} ({setup.problem.space.n_elements} elements, "
        f"{results[first]['n_free']} free dofs), "
        f"HO + active stress, {args.steps} steps, rtol {args.rtol:g}, linear solver {args.linear_solver}"
    )
    if args.per_step:
        for s, res in results.items():
            for k, r in enumerate(res["rows"]):
                p, ta = loads[k]
                print(
                    f"{s:20s} step {k + 1:3d} p={p:5.3f} Ta={ta:6.2f} {r['wall_s']:7.2f} s "
                    f"fact {r['factorisations']} newton {r['newton']} krylov {r['krylov']}"
                    + (f" [{'; '.join(r['reasons'])}]" if r.get("reasons") and s != "newton" else "")
                )
    header = (
        f"{'strategy':20s} {'total s':>8s} {'s/step':>7s} {'speed-up':>8s} {'fact/step':>9s} "
        f"{'newton/step':>11s} {'krylov/step':>11s} {'max |du| mm':>12s} {'max |dp| kPa':>12s} "
        f"{'model s':>8s} {'model x':>7s}"
    )
    print(header)
    table = []
    for s, res in results.items():
        rows = res["rows"]
        n = len(rows)
        du = float(np.abs(res["states"][:, :n_u] - ref[:, :n_u]).max())
        dp = (
            float(np.abs(res["states"][:, n_u:] - ref[:, n_u:]).max())
            if res["states"].shape[1] > n_u
            else 0.0
        )
        row = {
            "strategy": s,
            "total_s": res["total_s"],
            "s_per_step": res["total_s"] / n,
            "speedup_vs_first": results[first]["total_s"] / res["total_s"],
            "factorisations_per_step": sum(r["factorisations"] for r in rows) / n,
            "newton_per_step": sum(r["newton"] for r in rows) / n,
            "krylov_per_step": sum(r["krylov"] for r in rows) / n,
            "max_du_mm": du,
            "max_dp_kPa": dp,
            "end_du_mm": float(np.abs(res["states"][-1, :n_u] - ref[-1, :n_u]).max()),
            "tangents_per_step": sum(r["tangents"] for r in rows) / n,
            "back_solves_per_step": sum(r["back_solves"] for r in rows) / n,
            "residuals_per_step": sum(r["residuals"] for r in rows) / n,
            "modelled_s": modelled(rows, unit),
            "modelled_speedup_vs_first": modelled(results[first]["rows"], unit) / modelled(rows, unit),
        }
        table.append(row)
        print(
            f"{s:20s} {row['total_s']:8.1f} {row['s_per_step']:7.2f} {row['speedup_vs_first']:7.2f}x "
            f"{row['factorisations_per_step']:9.2f} {row['newton_per_step']:11.2f} "
            f"{row['krylov_per_step']:11.2f} "
            f"{du:12.2e} {dp:12.2e} {row['modelled_s']:8.1f} {row['modelled_speedup_vs_first']:6.2f}x"
        )
    # per phase (ramp / contract / release) for the reuse strategies
    a = args.steps // 3
    phases = {
        "pressure ramp": slice(0, a),
        "active ramp": slice(a, 2 * a),
        "release": slice(2 * a, args.steps),
    }
    for s, res in results.items():
        parts = []
        for name, sl in phases.items():
            rows = res["rows"][sl]
            parts.append(
                f"{name}: {sum(r['wall_s'] for r in rows) / len(rows):.2f} s/step, "
                f"{sum(r['factorisations'] for r in rows) / len(rows):.2f} fact/step"
            )
        print(f"{s:20s} " + "; ".join(parts))
    for s, res in results.items():  # why the reuse strategies factorised
        tally: dict[str, int] = {}
        for r in res["rows"]:
            for why in r.get("reasons", []):
                tally[why] = tally.get(why, 0) + 1
        if s.split()[0] != "newton" and tally:
            print(f"{s:20s} factorisations: " + ", ".join(f"{v} {k}" for k, v in sorted(tally.items())))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "mesh": args.mesh,
                    "steps": args.steps,
                    "unit_s": unit,
                    "table": table,
                    "rows": {s: res["rows"] for s, res in results.items()},
                },
                fh,
            )


if __name__ == "__main__":
    main()
