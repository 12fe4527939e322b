"""Benchmark: load one beat of a 10-beat × 100-state solution onto a ~20,000-vertex preview (issue 13: < 5 s).

Run with the bpy wheel: ``python benchmarks/beat_playback_bench.py [--beats 10] [--states 100]``.
The solution document is synthetic but complete (solution document v2 with a beat block and
per-step series; states are exact Hermite states of the LV template: a breathing affine map), so
what is timed is exactly the add-on's path: :func:`beat_playback.load_beat` (beat selection,
shape keys, fibre strain, displacement, active tension and fibre stress per state as attributes, legends,
PV base image) and then the frame-change handler per frame (colours + PV marker). Prints each stage.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

import bpy
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import build_extension  # noqa: E402


def _gauss_fields(doc, times, cycle: float) -> dict:
    """Active tension and fibre stress (S, E, 64) kPa at the order-4 Gauss points: smooth in space
    and time (a twitch), the size and layout the solver writes."""
    from hermite_heart.shared.numerics.quadrature import gauss_tensor

    pts = gauss_tensor(4).points  # (64, 3)
    E = doc.n_elements
    space = 1.0 + 0.3 * pts[None, :, 2] + 0.1 * np.sin(np.arange(E))[:, None]  # (E, 64)
    twitch = np.maximum(np.sin(2 * np.pi * times / cycle), 0.0) ** 2  # (S,)
    ta = 60.0 * twitch[:, None, None] * space[None]
    return {"active_tension": ta, "fibre_stress": ta + 5.0 * space[None]}


def synthetic_solution(doc, beats: int, states: int, cycle: float = 0.8) -> dict:
    from hermite_heart.shared.documents.mesh_document import LABEL_CODE
    from hermite_heart.shared.documents.solution_document import SolutionDocument

    is_x = doc.parameter_label == LABEL_CODE["x"]
    n = beats * states
    t = np.arange(n + 1) * cycle / states
    pars = []
    for tk in t[1:]:
        s = 1.0 + 0.1 * np.sin(2 * np.pi * tk / cycle)
        par = doc.parameters * np.array([s, s, 1.0 / s**2])
        par[is_x, 2] += 0.5 * np.sin(2 * np.pi * tk / cycle)
        pars.append(par)
    ts = np.linspace(0, beats * cycle, 8 * n + 1)
    v = 100 + 30 * np.cos(2 * np.pi * ts / cycle)
    p = 8 + 6 * np.sin(2 * np.pi * ts / cycle)
    beat_list = [
        {
            "t_start": k * cycle,
            "t_end": (k + 1) * cycle,
            "wall_s": 0.0,
            "steps": 8 * states,
            "chambers": {
                "lv": {
                    "edv": 130.0,
                    "esv": 70.0,
                    "sv": 60.0,
                    "ef": 0.46,
                    "peak_pressure": 105.0,
                    "edp": 9.0,
                    "work_mmhg_ml": 5000.0,
                    "work_kpa_ml": 666.0,
                    "fe": True,
                }
            },
        }
        for k in range(beats)
    ]
    sol = SolutionDocument(
        mesh_digest=doc.digest(),
        outcome="converged",
        n_dofs=3 * doc.n_parameters,
        load_fraction=t[1:] / t[-1],
        parameters=np.stack(pars),
        pressure_field=np.zeros((n, 0)),
        newton_iterations=np.ones(n, dtype=np.int64),
        residuals=[[0.0]] * n,
        time=t[1:],
        series={"t": ts, "lv.v_ml": v, "lv.p_kpa": p},
        beat={"version": 1, "cycle_length_s": cycle, "chambers": {"lv": "lv"}, "beats": beat_list},
        gauss_order=4,
        gauss_fields=_gauss_fields(doc, t[1:], cycle),
    )
    return sol.to_dict()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--beats", type=int, default=10)
    parser.add_argument("--states", type=int, default=100)
    parser.add_argument("--resolution", type=int, default=9)
    args = parser.parse_args(argv)

    stage = Path(tempfile.mkdtemp())
    build_extension.stage(stage)
    sys.path.insert(0, str(stage))
    from hermite_heart import beat_playback, display
    from hermite_heart.request_builder import with_beat_fibres
    from hermite_heart.shared.templates import lv_ellipsoid

    doc = with_beat_fibres(lv_ellipsoid(16, 8, 1))
    obj = display.preview_object(doc, "bench.preview", resolution=args.resolution)
    solution = synthetic_solution(doc, args.beats, args.states)
    t0 = time.perf_counter()
    bs = beat_playback.load_beat(bpy.context, obj, doc, solution, beat=-1, speed=0.25)
    t1 = time.perf_counter()
    frames = range(bpy.context.scene.frame_start, bpy.context.scene.frame_end + 1, 7)
    for f in frames:
        bpy.context.scene.frame_set(f)
    t2 = time.perf_counter()
    print(
        f"machine: {platform.processor() or platform.machine()}, {args.beats} beats x {args.states} states, "
        f"{len(obj.data.vertices)} preview vertices"
    )
    print(f"load the last beat ({bs.times.size} states, shape keys + 4 fields + PV): {t1 - t0:.2f} s")
    print(f"frame change (colours + PV marker): {1000 * (t2 - t1) / len(frames):.1f} ms per frame")
    return 0


if __name__ == "__main__":
    sys.exit(main())
