"""``hermite-heart bench land [--problems 1,2,3] [--refine K] [--json]``: the Land 2015 benchmark.

Per problem: elements, DOFs, Newton iterations, wall time (with its split into assembly,
factorisation and solve), the benchmark quantity and its error against the reference
band of ``../shared/docs/verification-benchmarks.md`` §6b. Exit status 0 only when every
problem converged with every quantity inside its band; otherwise 1, and each offender is
named on stderr (a benchmark that fails quietly is no benchmark).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from .. import land
from . import UserError


def meshes(refine: int) -> dict[int, dict]:
    """Mesh sizes per problem at refinement level ``refine`` (1 = the default)."""
    k = refine
    return {
        # P1: graded towards the clamp (land.P1_GRADING); one element across y is enough
        # (2e-4 mm against two), README "Land problem 1 convergence".
        1: {"nx": 8 * k, "ny": k, "nz": 2 * k},
        # 6x4x1 is the coarsest LV mesh inside the P2 band (-26.66 / -28.31 mm): the
        # performance goal is stated for it; --refine 2 gives 12x8x2 (-26.61 / -28.27).
        2: {"circumferential": 6 * k, "longitudinal": 4 * k, "transmural": k},
        3: {"circumferential": 6 * k, "longitudinal": 4 * k, "transmural": k},
    }


def run_problem(problem: int, refine: int = 1) -> dict:
    from ..simulate import run_simulation

    sizes = meshes(refine)[problem]
    builder = {1: land.problem1, 2: land.problem2, 3: land.problem3}[problem]
    request = builder(**sizes)
    t0 = time.perf_counter()
    sol = run_simulation(request)
    wall = time.perf_counter() - t0
    out = {
        "problem": problem,
        "mesh": sizes,
        "elements": request.mesh.n_elements,
        "dofs": sol.n_dofs,
        "converged": sol.converged,
        "steps": sol.n_steps,
        "newton_iterations": int(sol.newton_iterations.sum()),
        "wall_s": round(wall, 3),
        "timings": {k: round(v, 3) for k, v in sol.timings.items()},
        "quantities": {},
    }
    if not sol.converged:
        out["failure"] = {k: v for k, v in (sol.failure or {}).items() if k != "residuals"}
        return out
    if problem == 1:
        values = {"tip_z": sol.probes["tip"][-1, 2]}
    else:
        values = {"endo_apex_z": sol.probes["endo_apex"][-1, 2], "epi_apex_z": sol.probes["epi_apex"][-1, 2]}
    for name, value in values.items():
        ref, band = land.BANDS[problem][name]
        out["quantities"][name] = {
            "value": round(float(value), 5),
            "reference": ref,
            "band": band,
            "error": round(float(value) - ref, 5),
            "within_band": bool(abs(value - ref) <= band),
        }
    if sol.cavity_volumes:
        out["cavity_volume_mm3"] = {k: round(float(v[-1]), 2) for k, v in sol.cavity_volumes.items()}
    return out


def offenders(results: list[dict]) -> list[str]:
    """One line per problem that failed to converge or has a quantity outside its band."""
    out = []
    for r in results:
        if not r["converged"]:
            reason = r.get("failure", {}).get("reason", "?")
            out.append(f"problem {r['problem']}: did not converge ({reason})")
            continue
        for name, q in r["quantities"].items():
            if not q["within_band"]:
                out.append(
                    f"problem {r['problem']}: {name} = {q['value']:.5f} mm outside "
                    f"{q['reference']} ± {q['band']} (error {q['error']:+.5f})"
                )
    return out


def run(args: argparse.Namespace) -> int:
    if args.suite != "land":
        raise UserError(f"unknown benchmark suite {args.suite!r}; known: land")
    try:
        problems = [int(p) for p in args.problems.split(",") if p]
    except ValueError:
        raise UserError(
            f"--problems must be a comma-separated list of 1, 2, 3; got {args.problems!r}"
        ) from None
    if not problems or any(p not in (1, 2, 3) for p in problems):
        raise UserError(f"--problems must name 1, 2 and/or 3; got {args.problems!r}")
    if args.refine < 1:
        raise UserError("--refine must be >= 1")
    results = [run_problem(p, args.refine) for p in problems]
    bad = offenders(results)
    if args.json:
        print(json.dumps({"suite": "land2015", "refine": args.refine, "ok": not bad, "results": results}))
        for line in bad:
            print(f"hermite-heart bench: {line}", file=sys.stderr)
        return 1 if bad else 0
    for r in results:
        t = r["timings"]
        print(
            f"Land problem {r['problem']}: {r['elements']} elements, {r['dofs']} dofs, "
            f"{r['newton_iterations']} Newton iterations in {r['steps']} steps, {r['wall_s']:.2f} s "
            f"(assembly {t.get('assembly_s', 0):.2f} s, factorisation {t.get('factorisation_s', 0):.2f} s, "
            f"solve {t.get('solve_s', 0):.2f} s)"
        )
        if not r["converged"]:
            print(f"  FAILED: {r['failure'].get('reason')}")
        for name, q in r["quantities"].items():
            flag = "ok" if q["within_band"] else "OUTSIDE BAND"
            print(
                f"  {name} = {q['value']:.4f} mm (reference {q['reference']} ± {q['band']}, "
                f"error {q['error']:+.4f}) {flag}"
            )
    for line in bad:
        print(f"hermite-heart bench: {line}", file=sys.stderr)
    return 1 if bad else 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("bench", help="run a verification benchmark (Land et al. 2015)")
    p.add_argument("suite", help="benchmark suite: land")
    p.add_argument("--problems", default="1,2,3", help="comma-separated problem numbers (default 1,2,3)")
    p.add_argument("--refine", type=int, default=1, help="mesh refinement factor (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)
