"""Passive inflation of the heart templates with valve-plane constraints (issue 11).

Material: the paper's reduced Holzapfel–Ogden parameters (a 0.684, b 9.726, af 0.51, bf 15.779
kPa; physiology.md §1), atria twice as stiff (a and af doubled); fibres from the nodal rules
(ventricles +60 -> -60 deg, atria circumferential round their orifices; :mod:`shared.physiology.fibres`) by
log-Euclidean interpolation; mixed u-p incompressibility; follower pressure LV 1 kPa, RV, LA and
RA 0.5 kPa.

Valve planes (``{type: valve_plane, node_set, motion}``, multi-point constraints in the
DOF map; :mod:`solver_service.mechanics.constraints`):

* four-chamber: every valve annulus (mitral, tricuspid, aortic, pulmonary) moves **rigidly**:
  the annulus is part of the fibrous skeleton, which in vivo translates along the long axis
  (AV-plane excursion), twists and tilts but hardly deforms; in-plane motion would forbid the
  excursion, the largest motion of the AV plane. The vein orifices (four pulmonary veins, SVC,
  IVC) move **in their plane** (the veins are tethered along their axes by the pericardial
  reflections); their normals span all three directions and no two are parallel, so together
  they remove every rigid-body motion;
* biventricular: the mesh is cut at the base, so the base plane (node set ``base``: the mitral
  and tricuspid rings and the wall between them) *is* the fibrous skeleton; it moves **in its
  plane** as one ring. Two separate rigid annuli leave the epicardial base rim free and its edge
  folds (the coarse BiV stalls at 70 % of the load); a rigid base lets the heart tip over about
  the apex (the coarse BiV's base then swung 30 mm, and the former small-rotation ring
  constraint stretched the ring by 8 mm). Both annuli lie in that plane and the mesh has no veins, so the
  base alone leaves the in-plane motions free; the LV apex node (``lv_apex``, position and
  derivatives) is clamped as well, the apex being the point of the heart that moves least in
  vivo. The request check (:mod:`solver_service.jobs.checks`) confirms that no rigid mode is
  free.

The ring constraints are exact for finite rotations (each ring's state is a translation and a
rotation; its nodes and their derivatives follow it rigidly at any angle):
``ring_distance_change_mm`` in the output stays at round-off although the rings turn and
``ring_rotation_deg`` reports by how much.

Run from the repository root::

    python examples/passive_inflation.py biventricular --png docs/images/biventricular_inflated.png
    python examples/passive_inflation.py four-chamber --png docs/images/four_chamber_inflated.png
    python examples/passive_inflation.py lv-human
    python examples/passive_inflation.py biventricular --write-request biv_inflation.json

(the last writes the request document instead, for ``hermite-heart solve``). Prints one JSON
object: converged, steps, Newton iterations, wall time, cavity volumes before and after (mL), and
for every valve ring the largest change of a distance between two of its nodes (mm), its rotation
angle (deg) and translation (mm), and the residual history of every load step.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from shared.documents.simulation_request import SimulationRequest
from shared.physiology.defaults import ATRIAL_STIFFENING, HO_JAFARI
from shared.physiology.fibres import with_template_fibres
from shared.templates import biventricular, four_chamber, lv_ellipsoid

HO = HO_JAFARI.parameters()  # kPa (Jafari 2019, reduced HO; shared.physiology.defaults)
ATRIAL_HO = HO_JAFARI.stiffened(ATRIAL_STIFFENING).parameters()  # atria twice as stiff (a, af)


ANNULI = ("mitral_annulus", "tricuspid_annulus", "aortic_orifice", "pulmonary_orifice")
VEINS = ("pv_1", "pv_2", "pv_3", "pv_4", "svc", "ivc")


def heart(name: str, **template):
    """(mesh with nodal fibres, pressure loads [(face set, kPa)], constraints, materials).

    ``template``: keyword arguments of the template (e.g. ``k=2, rows=3, insertion="regular"``
    for a coarse BiV).
    """
    ventricles = [{"element_set": None, "model": "holzapfel_ogden", "parameters": HO}]
    if name == "lv-human":
        mesh = with_template_fibres(lv_ellipsoid(size="human", **template))
        fixed = [{"node_set": "base", "components": [0, 1, 2], "labels": "all"}]
        return mesh, [("endocardium", 1.0)], fixed, ventricles
    if name == "biventricular":
        mesh = with_template_fibres(biventricular(**template))
        loads = [("lv_endocardium", 1.0), ("rv_endocardium", 0.5)]
        return mesh, loads, valve_constraints(mesh, biventricular=True), ventricles
    if name == "four-chamber":
        mesh = with_template_fibres(four_chamber(**template))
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
        return mesh, loads, valve_constraints(mesh, biventricular=False), mats
    raise SystemExit(f"unknown heart {name!r}")


def valve_constraints(mesh, biventricular: bool) -> list[dict]:
    """The valve planes of the module docstring, as request constraint entries."""
    if biventricular:
        return [
            {"type": "valve_plane", "node_set": "base", "motion": "in_plane"},
            {"node_set": "lv_apex", "components": [0, 1, 2], "labels": "all"},
        ]
    out: list[dict] = [
        {"type": "valve_plane", "node_set": s, "motion": "rigid"} for s in ANNULI if s in mesh.node_sets
    ]
    out += [
        {"type": "valve_plane", "node_set": s, "motion": "in_plane"} for s in VEINS if s in mesh.node_sets
    ]
    return out


def request(mesh, loads, constraints, materials, steps: int) -> SimulationRequest:
    return SimulationRequest.from_dict(
        {
            "format": "hermite-heart-simulation-request",
            "version": 1,
            "mesh": mesh.to_dict(),
            "materials": materials,
            "incompressibility": {"method": "mixed"},
            "fibres": {"rule": "nodal"},
            "loads": [{"type": "pressure", "face_set": fs, "value": p} for fs, p in loads],
            "constraints": constraints,
            "load_steps": {"count": steps, "max_cuts": 4},
        }
    )


def ring_distortion(mesh, sol, constraints) -> dict[str, float]:
    """Per valve ring, the largest change (mm) of a distance between two of its nodes."""
    out = {}
    for c in constraints:
        if c.get("type") != "valve_plane":
            continue
        nodes = np.unique(mesh.node_sets[c["node_set"]])
        X0 = mesh.node_positions[nodes]
        x1 = X0 + displacement_at_nodes(mesh, sol.parameters[-1])[nodes]
        d0 = np.linalg.norm(X0[:, None] - X0[None], axis=-1)
        d1 = np.linalg.norm(x1[:, None] - x1[None], axis=-1)
        out[c["node_set"]] = float(np.abs(d1 - d0).max())
    return out


def ring_motions(mesh, sol, constraints) -> dict[str, dict[str, float]]:
    """Per rigid / in-plane valve ring: rotation angle (deg) and translation (mm) of its state."""
    from solver_service.mechanics.constraints import request_constraints

    _, _, mpc = request_constraints(mesh, constraints)
    z = mpc.fit((sol.parameters[-1] - mesh.parameters).reshape(-1))
    out = {}
    for ring in mpc.kinematics:
        zr = z[ring.m0 : ring.m0 + ring.m]
        a, _ = ring.rotation(zr)
        angle = np.linalg.norm(zr[3:]) if ring.motion == "rigid" else abs(zr[2])
        out[ring.node_set] = {
            "rotation_deg": round(float(np.degrees(angle)), 2),
            "translation_mm": round(float(np.linalg.norm(a)), 2),
        }
    return out


def displacement_at_nodes(mesh, parameters) -> np.ndarray:
    """Nodal position displacement (N, 3) of the deformed parameters (P, 3)."""
    from shared.documents.mesh_document import LABEL_CODE

    is_x = mesh.parameter_label == LABEL_CODE["x"]
    u = np.zeros((mesh.n_nodes, 3))
    u[mesh.parameter_node[is_x]] = (np.asarray(parameters) - mesh.parameters)[is_x]
    return u


def picture(mesh, sol, path: Path) -> None:
    """Reference (grey wireframe) and inflated (coloured by displacement) surfaces, matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from shared.numerics.tessellation import tessellate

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
    ap.add_argument("--write-request", type=Path, help="write the request document (JSON) and stop")
    args = ap.parse_args()
    from solver_service.simulate import run_simulation

    mesh, loads, constraints, materials = heart(args.heart)
    req = request(mesh, loads, constraints, materials, args.steps)
    if args.write_request:
        from shared.documents.document_files import save

        save(req.to_dict(), args.write_request)
        print(f"wrote {args.write_request}")
        return 0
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
        "ring_distance_change_mm": {
            k: float(f"{v:.3g}") for k, v in ring_distortion(mesh, sol, constraints).items()
        },
        "ring_motion": ring_motions(mesh, sol, constraints),
        "residuals": [[float(f"{r:.2g}") for r in h] for h in sol.residuals],
        "load_average": round(os.getloadavg()[0], 1),
    }
    print(json.dumps(out))
    if args.png:
        picture(mesh, sol, args.png)
    return 0 if sol.converged else 1


if __name__ == "__main__":
    raise SystemExit(main())
