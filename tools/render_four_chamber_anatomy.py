"""Render the idealised and the human four-chamber heart side by side in one image (bpy wheel).

Usage: ``python tools/render_four_chamber_anatomy.py [--out docs/images]``. Writes
``anatomy_4ch_side_by_side.png``: the idealised four-chamber template (left, pink) and the human
one (right, red), bases aligned at z = 0, seen from the front (+y) and a little above; the top
row whole, the bottom row with the front of each heart cut away (the elements whose centre lies
in front of the plane y = ``CUT_Y`` of that heart), which opens the LV, RV, LA and RA.

One camera sees all four hearts, so the two rows are the same view and the same scale (mm).
The drawing helpers are ``tools/render_anatomy.py``'s (Workbench, the Hermite surfaces
tessellated 6 x 6 per exterior face).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from render_anatomy import _camera, _clear, _label, _object, _render, _setup, _surface  # noqa: E402

from shared.templates import TEMPLATES  # noqa: E402
from shared.templates.anatomical import anatomical  # noqa: E402

GAP = 150.0  # mm between the two hearts' axes
ROW = 190.0  # mm between the whole row and the cut-away row
# the cut plane of each heart (mm): the idealised capsule's cavities straddle y = 0; the human
# atria lie behind it (their centres at y -8 and -14 mm), so its cut is a little further back
CUT_Y = {"idealised": 0.0, "human": -5.0}
PINK, RED = (0.86, 0.55, 0.52, 1.0), (0.80, 0.32, 0.30, 1.0)
# the atria's elements in a lighter shade of their heart's colour: the cut opens the mitral and
# tricuspid orifices, so each atrium's cavity runs on into its ventricle's
ATRIAL = {PINK: (0.95, 0.80, 0.70, 1.0), RED: (0.92, 0.62, 0.45, 1.0)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    ideal = TEMPLATES["four-chamber"]()
    human = anatomical("four-chamber", "human")
    hearts = (
        # seen from +y, +x is on the viewer's left: the idealised heart left, as labelled
        ("idealised", ideal, np.array([GAP / 2, 0.0, -float(ideal.metadata["template"]["base_z"])]), PINK),
        ("human", human, np.array([-GAP / 2, 0.0, 0.0]), RED),
    )
    scene = bpy.context.scene
    _setup(scene)
    scene.render.resolution_x, scene.render.resolution_y = 1000, 1000
    _clear(scene)
    direction = Vector((0.0, 1.0, 0.3))
    target = Vector((0.0, 0.0, -15.0 - ROW / 2))
    _camera(scene, target, direction, 640.0)
    # labels brought towards the camera along its own line of sight: in front of every wall, and
    # drawn where the point they name is seen
    front = np.array(direction.normalized().to_tuple())
    for name, mesh, shift, color in hearts:
        v, t = _surface(mesh)
        _object(f"{name} whole", v + shift, t, color)
        centres = mesh.node_positions[mesh.elements].mean(axis=1)
        keep = centres[:, 1] <= CUT_Y[name]
        atrial = np.isin(
            np.arange(mesh.n_elements), np.concatenate([mesh.element_sets[s] for s in ("LA", "RA")])
        )
        low = shift + np.array([0.0, 0.0, -ROW])
        for part, shade in ((keep & ~atrial, color), (keep & atrial, ATRIAL[color])):
            v, t = _surface(mesh, part)
            _object(f"{name} cut", v + low, t, shade)
        for cavity in ("LV", "RV", "LA", "RA"):  # at each chamber's element centroid, brought forward
            at = centres[mesh.element_sets[cavity]].mean(axis=0)
            _label(cavity, low + np.array([at[0], 0.0, at[2]]) + 80.0 * front, scene.camera, size=8.0)
        words = "idealised" if name == "idealised" else "human (fitted to scaffoldmaker)"
        # both captions on one line under the cut row, whatever each heart's own height
        _label(words, np.array([shift[0], 0.0, -ROW - 105.0]) + 80.0 * front, scene.camera)
    _label("front", np.array([0.0, 0.0, 70.0]) + 80.0 * front, scene.camera)
    _label("front half cut away", np.array([0.0, 0.0, 70.0 - ROW]) + 80.0 * front, scene.camera)
    _render(scene, args.out / "anatomy_4ch_side_by_side.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
