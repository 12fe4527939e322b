"""Benchmark: load 100 solver states as shape keys onto a ~20,000-vertex preview mesh (target < 3 s).

Run with the bpy wheel: ``python benchmarks/shape_keys_bench.py [--states 100] [--resolution 9]``.
Prints the time of each stage (sampler build, positions of all states, shape keys with
``foreach_set``, keyframes) and the total, which is what issue 6 bounds. The states are
affine maps of the LV template's parameters (exact Hermite states of the same mesh).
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=100)
    parser.add_argument("--resolution", type=int, default=9)
    parser.add_argument("--circumferential", type=int, default=16)
    parser.add_argument("--longitudinal", type=int, default=8)
    args = parser.parse_args(argv)

    stage = Path(tempfile.mkdtemp())
    build_extension.stage(stage)
    sys.path.insert(0, str(stage))
    from hermite_heart import display, playback
    from hermite_heart.shared.documents.mesh_document import LABEL_CODE
    from hermite_heart.shared.templates import lv_ellipsoid
    from hermite_heart.state_sampler import StateSampler

    doc = lv_ellipsoid(args.circumferential, args.longitudinal, 1)
    obj = display.preview_object(doc, "bench.preview", resolution=args.resolution)
    n_vert = len(obj.data.vertices)
    is_x = doc.parameter_label == LABEL_CODE["x"]
    states = []
    for k in range(args.states):
        s = 1.0 + 0.2 * np.sin(2 * np.pi * k / args.states)
        par = doc.parameters * np.array([s, s, 1.0 / s**2])
        par[is_x, 2] += 0.01 * k
        states.append(par)

    t0 = time.perf_counter()
    tess = display.tessellation_of(doc, args.resolution)
    sampler = StateSampler.build(doc.element_map, tess.element, tess.xi)
    t1 = time.perf_counter()
    positions = sampler.positions_of_states(np.stack(states))
    t2 = time.perf_counter()
    playback.load_positions(obj, positions, frame_start=1, frame_step=2)
    t3 = time.perf_counter()

    print(f"machine: {platform.processor() or platform.machine()}, bpy {bpy.app.version_string}")
    print(f"preview mesh: {n_vert} vertices, {len(obj.data.polygons)} polygons; {args.states} states")
    print(f"  tessellate + sampler build: {t1 - t0:7.3f} s  ({sampler.weight.size} triplets)")
    print(f"  positions of all states:    {t2 - t1:7.3f} s")
    print(f"  shape keys + keyframes:     {t3 - t2:7.3f} s")
    print(f"  total:                      {t3 - t0:7.3f} s  (target < 3 s)")
    return 0 if t3 - t0 < 3.0 else 1


if __name__ == "__main__":
    sys.exit(main())
