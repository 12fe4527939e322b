"""Render the human four-chamber fit over its target (bpy wheel, Workbench).

Usage::

    hermite-heart anatomy target --heart four-chamber --out human_4ch.npz
    hermite-heart anatomy fit --heart four-chamber --target human_4ch.npz --out human_4ch_control.json
    python tools/render_four_chamber_fit.py human_4ch_control.json human_4ch.npz [--out docs/images]
    hermite-heart template four-chamber --anatomy human --control --out h4.json
    python tools/render_four_chamber_fit.py h4.json human_4ch.npz --prefix anatomy_4ch_human

Writes (``--prefix`` changes the ``anatomy_4ch_fit`` part) ``anatomy_4ch_fit_front.png`` (seen
from +y), ``anatomy_4ch_fit_back.png`` (from -y) and
``anatomy_4ch_fit_cut.png`` (the elements whose centre has y > -5 mm removed, seen from +y):
the fitted mesh's exterior in red, the target's five surfaces (epicardium and the four
endocardia) as a grey wireframe, so that where the target has no surface of ours near it (the
aortic root, the RV outflow tract, the RA's IVC side) shows as bare wire. The drawing helpers
are those of ``tools/render_anatomy.py``.

``--error`` writes ``PREFIX_error_{front,back,cut}.png`` instead: each face of the fitted surfaces
coloured by its largest surface -> target distance (``tools/four_chamber_error_map.py``'s, 36
samples a face): blue under 1 mm, green 1-3, yellow 3-6, orange 6-10, red over 10 mm; the
orifices' rims (not fitted) grey. The target is not drawn.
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

from render_anatomy import _camera, _clear, _object, _render, _setup, _surface  # noqa: E402

from shared.documents import document_files  # noqa: E402
from shared.modelling.surface_target import SurfaceTarget  # noqa: E402
from shared.subdivision.control_mesh import ControlMesh  # noqa: E402
from shared.subdivision.derive import derive  # noqa: E402

RED, GREY = (0.80, 0.32, 0.30, 1.0), (0.2, 0.2, 0.22, 1.0)
# the --error picture's bins (mm, a face's largest distance) and their colours
ERROR_BINS = (1.0, 3.0, 6.0, 10.0)
ERROR_COLOURS = (
    (0.20, 0.35, 0.85, 1.0),
    (0.25, 0.70, 0.30, 1.0),
    (0.95, 0.85, 0.20, 1.0),
    (0.95, 0.50, 0.10, 1.0),
    (0.85, 0.10, 0.10, 1.0),
)
RIM = (0.6, 0.6, 0.62, 1.0)


def _error_objects(mesh, target: SurfaceTarget, keep=None) -> None:
    """The exterior faces of the (kept) elements, one object per distance bin (ERROR_BINS)."""
    from four_chamber_error_map import face_map

    from shared.numerics.geometry import at_points
    from shared.numerics.tessellation import tessellate
    from shared.numerics.topology import exterior_faces

    worst = {(r["element"], r["face"]): r["max"] for r in face_map(mesh, target)}
    els = np.arange(mesh.n_elements) if keep is None else np.flatnonzero(keep)
    faces = exterior_faces(mesh.elements[els])
    faces = np.stack([els[faces[:, 0]], faces[:, 1]], axis=1)
    d = np.array([worst.get((int(e), int(f)), -1.0) for e, f in faces])
    X = mesh.element_values()
    groups = [(d < 0, RIM)] + [
        ((d >= lo) & (d < hi), c)
        for lo, hi, c in zip((0.0, *ERROR_BINS), (*ERROR_BINS, np.inf), ERROR_COLOURS, strict=True)
    ]
    for i, (pick, colour) in enumerate(groups):
        if pick.any():
            t = tessellate(X, mesh.elements, faces[pick], 6)
            v, _ = at_points(X, t.element, t.xi)
            _object(f"error {i}", v, t.triangles(), colour)


def _wire(target: SurfaceTarget, keep_y: float | None = None) -> None:
    """Every target surface as a wireframe (only triangles with centre y <= keep_y if given)."""
    for name in target.names:
        V, T = target.vertices[name], target.triangles[name]
        if keep_y is not None:
            T = T[V[T].mean(axis=1)[:, 1] <= keep_y]
        obj = _object(f"target {name}", V, T, GREY)
        mod = obj.modifiers.new("wire", "WIREFRAME")
        mod.thickness, mod.use_replace = 0.25, True


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("control", type=Path, help="fitted control mesh (anatomy fit --heart four-chamber)")
    p.add_argument("target", type=Path, help="its target (anatomy target --heart four-chamber)")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    p.add_argument("--prefix", default="anatomy_4ch_fit", help="file names PREFIX_{front,back,cut}.png")
    p.add_argument("--error", action="store_true", help="colour the faces by distance (module docstring)")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    mesh, report = derive(ControlMesh.from_dict(document_files.load(args.control)))
    if not report.ok:
        print(f"{args.control}: derived elements {report.inverted} are inverted", file=sys.stderr)
        return 2
    target = SurfaceTarget.from_dict(document_files.load(args.target))
    scene = bpy.context.scene
    _setup(scene)
    centre = Vector((8.0, 0.0, -20.0))
    if args.error:
        return _error_pictures(scene, mesh, target, centre, args.out / f"{args.prefix}_error")
    for view, direction in (("front", Vector((0.0, 1.0, 0.3))), ("back", Vector((0.0, -1.0, 0.3)))):
        _clear(scene)
        v, t = _surface(mesh)
        _object("fit", v, t, RED)
        _wire(target)
        _camera(scene, centre, direction, 420.0)
        _render(scene, args.out / f"{args.prefix}_{view}.png")
    _clear(scene)
    keep = mesh.node_positions[mesh.elements].mean(axis=1)[:, 1] <= -5.0  # element centres
    v, t = _surface(mesh, keep)
    _object("fit cut", v, t, RED)
    _wire(target, keep_y=-5.0)
    _camera(scene, centre, Vector((0.0, 1.0, 0.45)), 420.0)
    _render(scene, args.out / f"{args.prefix}_cut.png")
    return 0


def _error_pictures(scene, mesh, target: SurfaceTarget, centre: Vector, stem: Path) -> int:
    for view, direction in (("front", Vector((0.0, 1.0, 0.3))), ("back", Vector((0.0, -1.0, 0.3)))):
        _clear(scene)
        _error_objects(mesh, target)
        _camera(scene, centre, direction, 420.0)
        _render(scene, Path(f"{stem}_{view}.png"))
    _clear(scene)
    _error_objects(mesh, target, mesh.node_positions[mesh.elements].mean(axis=1)[:, 1] <= -5.0)
    _camera(scene, centre, Vector((0.0, 1.0, 0.45)), 420.0)
    _render(scene, Path(f"{stem}_cut.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
