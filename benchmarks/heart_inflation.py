"""Passive inflation of the heart templates (issue 11): reduced Holzapfel–Ogden, nodal fibres, base fixed.

Material: the paper's reduced Holzapfel–Ogden parameters (a 0.684, b 9.726, af 0.51, bf 15.779
kPa; physiology.md §1), atria twice as stiff (a and af doubled); fibres from the nodal rules
(ventricles +60 -> -60 deg, atria circumferential round their orifices; :mod:`shared.fibres`) by
log-Euclidean interpolation; mixed u-p incompressibility; follower pressure LV 1 kPa, RV, LA and
RA 0.5 kPa; the base-plane (BiV) or AV-plane (four-chamber) nodes fixed (all
components, all derivative labels: a node-set Dirichlet standing in for the valve-plane
constraints another helper is writing). Run from the repository root::

    .venv/bin/python benchmarks/heart_inflation.py biventricular --png docs/images/biventricular_inflated.png
    .venv/bin/python benchmarks/heart_inflation.py four-chamber --png docs/images/four_chamber_inflated.png
    .venv/bin/python benchmarks/heart_inflation.py lv-human

Prints one JSON object: converged, steps, Newton iterations, wall time, cavity volumes before and
after (mL).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from shared.fibres import with_template_fibres
from shared.simulation_request import SimulationRequest
from shared.templates import biventricular, four_chamber, lv_ellipsoid

HO = {"a": 0.684, "b": 9.726, "af": 0.51, "bf": 15.779}  # kPa (Jafari 2019, reduced HO)


ATRIAL_HO = {**HO, "a": 2 * HO["a"], "af": 2 * HO["af"]}  # atria twice as stiff (stress scales a, af)


def heart(name: str):
    """(mesh with nodal fibres, pressure loads [(face set, kPa)], fixed node set, materials)."""
    ventricles = [{"element_set": None, "model": "holzapfel_ogden", "parameters": HO}]
    if name == "biventricular":
        loads = [("lv_endocardium", 1.0), ("rv_endocardium", 0.5)]
        return with_template_fibres(biventricular()), loads, "base", ventricles
    if name == "lv-human":
        return with_template_fibres(lv_ellipsoid(size="human")), [("endocardium", 1.0)], "base", ventricles
    if name == "four-chamber":
        loads = [
            ("lv_endocardium", 1.0),
            ("rv_endocardium", 0.5),
            ("la_endocardium", 0.5),
            ("ra_endocardium", 0.5),
        ]
        mats = [{"element_set": s, "model": "holzapfel_ogden", "parameters": HO} for s in ("LV", "RV")]
        mats += [
            {"element_set": s, "model": "holzapfel_ogden", "parameters": ATRIAL_HO} for s in ("LA", "RA")
        ]
        return with_template_fibres(four_chamber()), loads, "av_plane", mats
    raise SystemExit(f"unknown heart {name!r}")


def request(mesh, loads, fixed: str, materials, steps: int) -> SimulationRequest:
    return SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": mesh.to_dict(),
            "materials": materials,
            "incompressibility": {"method": "mixed"},
            "fibres": {"rule": "nodal"},
            "loads": [{"type": "pressure", "face_set": fs, "value": p} for fs, p in loads],
            "constraints": [{"node_set": fixed, "components": [0, 1, 2], "labels": "all"}],
            "load_steps": {"count": steps, "max_cuts": 4},
        }
    )


def picture(mesh, sol, path: Path) -> None:
    """Reference (grey wireframe) and inflated (coloured by displacement) surfaces, matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from shared.tessellation import tessellate

    X0 = mesh.element_values()
    tess = tessellate(X0, mesh.elements, resolution=3)
    tri = tess.triangles()
    p0 = tess.positions(X0)
    p1 = tess.positions(mesh.element_values(sol.parameters[-1]))
    disp = np.linalg.norm(p1 - p0, axis=1)[tri].mean(axis=1)
    light = np.array([0.3, 0.8, 0.5]) / np.linalg.norm([0.3, 0.8, 0.5])
    fig = plt.figure(figsize=(10, 5))
    for k, (pts, title) in enumerate(((p0, "reference"), (p1, f"inflated (max |u| {disp.max():.1f} mm)"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        # the half y < 0 only, seen from +y: the cut shows the walls and the cavities
        keep = pts[tri].mean(axis=1)[:, 1] < 0
        t = pts[tri[keep]]
        nrm = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        shade = 0.35 + 0.65 * np.abs(nrm @ light)
        base = (
            plt.cm.viridis(disp[keep] / max(disp.max(), 1e-12))[:, :3]
            if k
            else np.full((t.shape[0], 3), 0.85)
        )
        col = Poly3DCollection(t, linewidths=0.0)
        col.set_facecolor(np.clip(base * shade[:, None], 0, 1))
        ax.add_collection3d(col)
        lo, hi = p1.min(axis=0), p1.max(axis=0)
        c, r = (lo + hi) / 2, (hi - lo).max() / 2
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
        ax.view_init(elev=25, azim=70)
        ax.set_title(title)
        ax.set_axis_off()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("heart", choices=("biventricular", "four-chamber", "lv-human"))
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--png", type=Path)
    args = ap.parse_args()
    from solver_service.simulate import run_simulation

    mesh, loads, fixed, materials = heart(args.heart)
    req = request(mesh, loads, fixed, materials, args.steps)
    t0 = time.perf_counter()
    sol = run_simulation(req)
    wall = time.perf_counter() - t0
    out = {
        "heart": args.heart,
        "elements": mesh.n_elements,
        "converged": bool(sol.converged),
        "steps": int(sol.n_steps),
        "n_dofs": int(sol.n_dofs),
        "newton_iterations": [int(i) for i in np.ravel(sol.newton_iterations)],
        "wall_s": round(wall, 1),
        "cavity_ml_before": {k: round(v / 1e3, 2) for k, v in sol.reference_cavity_volumes.items()},
        "cavity_ml_after": {k: round(float(v[-1]) / 1e3, 2) for k, v in sol.cavity_volumes.items()},
        "machine": "2-core shared machine, loaded by parallel work",
    }
    print(json.dumps(out))
    if args.png:
        picture(mesh, sol, args.png)
    return 0 if sol.converged else 1


if __name__ == "__main__":
    raise SystemExit(main())
