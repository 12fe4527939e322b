"""Write a stand-in for a segmented LV: ``python examples/synthetic_segmentation.py OUT_DIR``.

Real segmentations (ITK-SNAP, 3D Slicer, a U-Net) give a triangulated endocardium and epicardium,
open at the base, with voxel-scale noise. This writes two such surfaces as STL files —
``OUT_DIR/endocardium.stl`` and ``OUT_DIR/epicardium.stl`` — from truncated prolate ellipsoids
whose radii differ from the human LV template's (the "patient"), with Gaussian noise on every
vertex, so that the README's headless walkthrough (fit → derive → beat) can be run and checked
against the exact surfaces. Options: ``--endo RS RL``, ``--epi RS RL`` (mm), ``--base-z Z`` (mm, the
truncation plane), ``--noise SD`` (mm), ``--seed N``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# the patient: 2-3 mm larger in each radius than the human template (endo 19/46, epi 33.5/56 mm)
ENDO, EPI, BASE_Z, NOISE = (21.0, 49.0), (35.0, 58.5), 18.0, 0.1


def truncated_ellipsoid(rs: float, rl: float, base_z: float, n_around: int = 96, n_down: int = 64):
    """Vertices (n, 3) mm and triangles (m, 3) of a prolate ellipsoid x²/rs² + y²/rs² + z²/rl² = 1
    below the plane z = base_z, apex at (0, 0, −rl); open at the base."""
    u_top = np.arccos(np.clip(base_z / rl, -1.0, 1.0))  # polar angle of the base rim (from +z)
    u = np.linspace(u_top, np.pi, n_down + 1)[:-1]  # rim ... one ring above the apex
    v = np.linspace(0.0, 2.0 * np.pi, n_around, endpoint=False)
    U, W = np.meshgrid(u, v, indexing="ij")
    rings = np.stack([rs * np.sin(U) * np.cos(W), rs * np.sin(U) * np.sin(W), rl * np.cos(U)], -1)
    pts = np.vstack([rings.reshape(-1, 3), [[0.0, 0.0, -rl]]])
    i, j = np.meshgrid(np.arange(n_down - 1), np.arange(n_around), indexing="ij")
    a, b = i * n_around + j, i * n_around + (j + 1) % n_around
    c, d = a + n_around, b + n_around
    tris = [np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)]
    apex, last = n_down * n_around, (n_down - 1) * n_around
    jj = np.arange(n_around)
    tris.append(np.stack([np.full(n_around, apex), last + (jj + 1) % n_around, last + jj], 1))
    return pts, np.concatenate(tris)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir")
    ap.add_argument("--endo", nargs=2, type=float, default=ENDO, metavar=("RS", "RL"))
    ap.add_argument("--epi", nargs=2, type=float, default=EPI, metavar=("RS", "RL"))
    ap.add_argument("--base-z", type=float, default=BASE_Z)
    ap.add_argument("--noise", type=float, default=NOISE)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    import meshio

    out = Path(a.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(a.seed)
    for name, (rs, rl) in (("endocardium", a.endo), ("epicardium", a.epi)):
        V, T = truncated_ellipsoid(rs, rl, a.base_z)
        V = V + a.noise * rng.standard_normal(V.shape)
        meshio.write(out / f"{name}.stl", meshio.Mesh(V, [("triangle", T)]))
        print(f"wrote {out / f'{name}.stl'}: {len(V)} vertices, {len(T)} triangles (r {rs}/{rl} mm)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
