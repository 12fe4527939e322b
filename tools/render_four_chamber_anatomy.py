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
    target = Vector((0.0, 0.0, -25.0 - ROW / 2))
    _camera(scene, target, direction, 600.0)
    front = np.array([0.0, 1.0, 0.0])
    for name, mesh, shift, color in hearts:
        v, t = _surface(mesh)
        _object(f"{name} whole", v + shift, t, color)
        keep = mesh.node_positions[mesh.elements].mean(axis=1)[:, 1] <= CUT_Y[name]  # element centres
        v, t = _surface(mesh, keep)
        low = shift + np.array([0.0, 0.0, -ROW])
        _object(f"{name} cut", v + low, t, color)
        words = "idealised" if name == "idealised" else "human (fitted to scaffoldmaker)"
        _label(words, low + np.array([0.0, 0.0, -100.0]) + 40.0 * front, scene.camera)
    _label("front", np.array([0.0, 40.0, 75.0]), scene.camera)
    _label("front half cut away", np.array([0.0, 40.0, 75.0 - ROW]), scene.camera)
    _render(scene, args.out / "anatomy_4ch_side_by_side.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
