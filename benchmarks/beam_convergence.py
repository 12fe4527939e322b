"""Land et al. (2015) Problem 1 (bending beam) under refinement: tip z, error, DOFs, wall time.

The beam of ``../shared/docs/verification-benchmarks.md`` §2 (10 x 1 x 1 mm, Guccione
C = 2 kPa, clamped at x = 0, follower pressure 0.004 kPa on z = 0, tip z at (10, 0.5, 1)),
tricubic-Hermite displacement with the continuous trilinear pressure, on two mesh families:

* ``uniform``: the meshes used before (nx x ny x nz, equal elements);
* ``graded``: x nodes power-graded towards the clamp, x_i = L (i/n)^g
  (``shared/templates/beam.py``; the fix for the clamped-end singularity).

Errors are against the peer's finest value (fenicsx-pulse Q2/Q1 60 x 6 x 6, 4.170553 mm,
§4.2) and against this study's own finest graded value (``self``), with the observed order
in nx against the latter. ``L2(J-1)`` is the volume-weighted RMS of J - 1 over the beam and
``clamp share`` the fraction of its integral of (J - 1)^2 within 1 mm of the clamp: where the
incompressibility is violated. ``--inf-sup`` also prints the discrete inf-sup constant of the
pressure spaces on unit cubes of n^3 elements clamped on one face
(:mod:`solver_service.fem.inf_sup`). Run:
``PYTHONPATH=. python benchmarks/beam_convergence.py [--set graded,uniform,cross,fine|all]
[--inf-sup] [--json]``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time

import numpy as np

from shared.templates import beam
from solver_service import land
from solver_service.fem.inf_sup import inf_sup
from solver_service.mechanics.constraints import Constraint, dirichlet
from solver_service.simulate import build, run_simulation

PEER = 4.170553  # fenicsx-pulse 0.12, Q2/Q1 60 x 6 x 6 (verification-benchmarks.md §4.2)

SETS = {
    # (nx, ny, nz, grading)
    "graded": [(4, 1, 2, 3.0), (6, 1, 2, 3.0), (8, 1, 2, 3.0), (12, 1, 2, 3.0), (16, 1, 2, 3.0)],
    "uniform": [(4, 2, 2, 1.0), (8, 2, 2, 1.0), (16, 2, 2, 1.0), (8, 4, 4, 1.0)],
    # cross-section at fixed graded x: what ny, nz do once the clamp is resolved
    "cross": [(8, 1, 1, 3.0), (8, 2, 2, 3.0), (8, 1, 4, 3.0), (16, 1, 4, 3.0)],
    # the finest graded meshes (30-45 s each here): where the graded limit 4.1685 comes from
    "fine": [(16, 1, 6, 3.0), (16, 2, 4, 3.0), (24, 1, 4, 3.0)],
}


def volume_error(request, sol) -> tuple[float, float]:
    """(RMS of J - 1 over the beam, share of its square within x < 1 mm)."""
    from solver_service.fem.kinematics import deformation_gradient, det3

    setup = build(request)
    sp = setup.problem.space
    ue = setup.mesh.element_values(sol.parameters[-1]) - sp.X
    J = det3(deformation_gradient(sp.G, ue))
    sq = (J - 1.0) ** 2 * sp.dV
    near = sp.Xq[..., 0] < 1.0  # quadrature points within 1 mm of the clamp (a tenth of the beam)
    return float(np.sqrt(sq.sum() / sp.dV.sum())), float(sq[near].sum() / sq.sum())


def run_case(nx: int, ny: int, nz: int, grading: float, pressure: str = "continuous") -> dict:
    req = land.problem1(nx, ny, nz, grading=grading)
    if pressure != "continuous":
        d = req.to_dict()
        d["incompressibility"]["pressure"] = pressure
        req = type(req).from_dict(d)
    t0 = time.perf_counter()
    sol = run_simulation(req)
    wall = time.perf_counter() - t0
    z = float(sol.probes["tip"][-1, 2])
    rms, share = volume_error(req, sol)
    return {
        "mesh": f"{nx}x{ny}x{nz}",
        "nx": nx,
        "grading": grading,
        "pressure": pressure,
        "elements": req.mesh.n_elements,
        "dofs": sol.n_dofs,
        "converged": sol.converged,
        "tip_z": z,
        "error_peer": z - PEER,
        "newton_iterations": int(sol.newton_iterations.sum()),
        "wall_s": round(wall, 2),
        "l2_J_minus_1": rms,
        "clamp_share": share,
    }


def inf_sup_rows(levels=(1, 2, 3)) -> list[dict]:
    rows = []
    for pressure in ("continuous", "discontinuous"):
        for n in levels:
            mesh = beam(length=1.0, width=1.0, height=1.0, nx=n, ny=n, nz=n)
            fixed, _ = dirichlet(mesh, [Constraint(face_set="x0")])
            t0 = time.perf_counter()
            r = inf_sup(mesh, fixed, pressure)
            rows.append(
                {
                    "pressure": pressure,
                    "n": n,
                    "beta": r.beta,
                    "n_u": r.n_u,
                    "n_p": r.n_p,
                    "wall_s": round(time.perf_counter() - t0, 2),
                }
            )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--set", default="graded", help="comma-separated: graded, uniform, cross, fine; or all")
    ap.add_argument("--pressure", default="continuous", help="continuous or discontinuous")
    ap.add_argument("--inf-sup", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    names = list(SETS) if args.set == "all" else args.set.split(",")
    rows = []
    for name in names:
        block = []
        for nx, ny, nz, g in SETS[name]:
            row = run_case(nx, ny, nz, g, args.pressure)
            row["set"] = name
            block.append(row)
            if not args.json:
                print(
                    f"{name:8s} {row['mesh']:>7s} g={g:.0f} E={row['elements']:3d} dofs={row['dofs']:5d} "
                    f"tip z={row['tip_z']:.5f} err(peer)={row['error_peer']:+.5f} "
                    f"L2(J-1)={row['l2_J_minus_1']:.2e} clamp share={row['clamp_share']:.2f} "
                    f"its={row['newton_iterations']} {row['wall_s']} s",
                    flush=True,
                )
        if name == "graded" and len(block) > 2:
            ref = block[-1]["tip_z"]
            head = block[:-1]  # the finest value is the reference
            for prev, row in itertools.pairwise(head):
                e0, e1 = abs(prev["tip_z"] - ref), abs(row["tip_z"] - ref)
                if e0 > 0 and e1 > 0:
                    row["observed_order_self"] = math.log(e0 / e1) / math.log(row["nx"] / prev["nx"])
            if not args.json:
                parts = [
                    f"nx={r['nx']}: {r['tip_z'] - ref:+.1e}"
                    f" (order {r.get('observed_order_self', math.nan):.1f})"
                    for r in head
                ]
                print(f"graded, error against its finest value (nx = {block[-1]['nx']}): " + ", ".join(parts))
        rows += block
    out = {"cases": rows}
    if args.inf_sup:
        out["inf_sup"] = inf_sup_rows()
        if not args.json:
            for r in out["inf_sup"]:
                print(
                    f"inf-sup {r['pressure']:13s} cube n={r['n']} beta={r['beta']:.4f} "
                    f"n_u={r['n_u']} n_p={r['n_p']} {r['wall_s']} s"
                )
    if args.json:
        print(json.dumps(out))


if __name__ == "__main__":
    main()
