"""One heartbeat of the biventricular template with valve-plane constraints (issue 11).

``python benchmarks/beat_valve_planes.py [--k 2 --rows 3] [--beats 1] [--dt 0.004]
[--sigma-scale S] [--json OUT]``

The Jafari 2019 beat request (:func:`solver_service.reproduction.protocol.jafari_request`:
reduced Holzapfel–Ogden, Lumens active stress, R1 closed loop, nodal fibres) on the BiV template
(coarse by default: ``k = 2, rows = 3``, 42 elements, with the regular insertion that k < 4
needs), with the valve planes of
``examples/passive_inflation.py`` instead of the fixed base face set: the base plane moves in
its plane (``{type: valve_plane, node_set: base, motion: in_plane}``, a multi-point
constraint in the DOF map) and the LV apex node is clamped. Prints whether the beat converged,
per chamber EDV, ESV, EF and peak pressure, the base ring's largest in-plane translation and
rotation over the beat and the largest change of a distance between two ring nodes (round-off:
the ring constraint is exact for finite rotations), wall time and the load average.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shared.documents.mesh_document import LABEL_CODE  # noqa: E402
from shared.documents.simulation_request import SimulationRequest  # noqa: E402
from shared.templates import biventricular  # noqa: E402

_SPEC = importlib.util.spec_from_file_location(
    "passive_inflation", ROOT / "examples" / "passive_inflation.py"
)
inflation = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(inflation)


def beat_request(
    k: int, rows: int, beats: int, dt: float, sigma_scale: float, prerun: int
) -> SimulationRequest:
    """The Jafari beat request on the BiV with valve planes (module docstring)."""
    from solver_service.reproduction.protocol import jafari_request

    mesh = biventricular(k=k, rows=rows, insertion="junction" if k >= 4 else "regular")
    data = jafari_request(
        mesh, beats=beats, dt_s=dt, dt_max_s=max(dt, 0.01), sigma_scale=sigma_scale, prerun_beats=prerun
    )
    data["constraints"] = inflation.valve_constraints(mesh, biventricular=True)
    data["metadata"]["valve_planes"] = "base plane in_plane (valve_plane MPC), LV apex node clamped"
    return SimulationRequest.from_dict(data)


def ring_motion(mesh, parameters) -> dict[str, float]:
    """Largest in-plane translation (mm), rotation (deg) and node-distance change (mm) of the base
    over the stored states (translation and angle: the ring's exact in-plane state fitted to its
    nodes, :meth:`~solver_service.mechanics.constraints.MultiPointConstraints.fit`)."""
    from solver_service.mechanics.constraints import ValvePlane, valve_planes

    mpc, _ = valve_planes(mesh, [(0, ValvePlane("base", "in_plane"))])
    ring = mpc.kinematics[0]
    nodes = np.unique(mesh.node_sets["base"])
    X = mesh.node_positions[nodes]
    is_x = mesh.parameter_label == LABEL_CODE["x"]
    pos = np.empty(mesh.n_nodes, dtype=np.int64)
    pos[mesh.parameter_node[is_x]] = np.flatnonzero(is_x)
    d0 = np.linalg.norm(X[:, None] - X[None], axis=-1)
    trans = rot = stretch = 0.0
    for par in parameters:
        par = np.asarray(par)
        z = mpc.fit((par - mesh.parameters).reshape(-1))
        x = par[pos[nodes]]
        d1 = np.linalg.norm(x[:, None] - x[None], axis=-1)
        trans = max(trans, float(np.linalg.norm(ring.rotation(z)[0])))
        rot = max(rot, abs(float(np.degrees(z[2]))))
        stretch = max(stretch, float(np.abs(d1 - d0).max()))
    return {"translation_mm": trans, "rotation_deg": rot, "distance_change_mm": stretch}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=int, default=2)
    ap.add_argument("--rows", type=int, default=3)
    ap.add_argument("--beats", type=int, default=1)
    ap.add_argument("--dt", type=float, default=0.004, help="time step (s) where activations rise")
    ap.add_argument("--sigma-scale", type=float, default=1.0)
    ap.add_argument("--prerun", type=int, default=5, help="0D pre-run beats")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    from solver_service.simulate import run_simulation

    req = beat_request(a.k, a.rows, a.beats, a.dt, a.sigma_scale, a.prerun)
    t0 = time.perf_counter()
    sol = run_simulation(req)
    wall = time.perf_counter() - t0
    out = {
        "mesh": f"biventricular k={a.k} rows={a.rows} ({req.mesh.n_elements} elements)",
        "outcome": sol.outcome,
        "converged": bool(sol.converged),
        "failure": None
        if sol.failure is None
        else {k: v for k, v in sol.failure.items() if k != "residuals"},
        "beats": [
            {
                "beat": b["beat"],
                "steps": b["steps"],
                "chambers": {
                    name: {
                        "edv_ml": round(c["edv"], 2),
                        "esv_ml": round(c["esv"], 2),
                        "ef_percent": round(100 * c["ef"], 1),
                        "peak_mmHg": round(c["peak_pressure"], 1),
                    }
                    for name, c in b["chambers"].items()
                },
            }
            for b in (sol.beat or {}).get("beats", [])
        ],
        "base_ring": ring_motion(req.mesh, sol.parameters),
        "wall_s": round(wall, 1),
        "load_average": round(os.getloadavg()[0], 1),
    }
    text = json.dumps(out, indent=1, default=str)
    print(text)
    if a.json:
        a.json.write_text(text)
    return 0 if sol.converged else 1


if __name__ == "__main__":
    raise SystemExit(main())
